-- sample_predictions: per-sample modelled power of the latest fit, beside the measurement.
-- Grain: (vehicle_id, trip_id, sample_index). Bulk in Parquet files of the fit;
-- {predictions_glob} is filled in by pipeline/store/db.py.
create or replace view sample_predictions as
with files as (
    select * from read_parquet('{predictions_glob}', union_by_name = true)
),
-- a trip whose content an ingest replaced or removed since the fit has lost its
-- trip_predictions rows (pipeline/store/writes.py): its files' rows describe content
-- that is no longer there, so they go with them until the next fit
fitted as (
    select vehicle_id, trip_id, fit_id from trip_predictions where model = 'baseline'
),
final as (
    select f.* from files f
    semi join fitted p on f.vehicle_id = p.vehicle_id and f.trip_id = p.trip_id and f.fit_id = p.fit_id
    where f.fit_id = (select max(fit_id) from fit_runs where finished_at is not null)
)
select * from final
