-- sample_diagnosed: per-sample battery power of the latest diagnosis (baseline + accepted findings).
-- Grain: (vehicle_id, trip_id, sample_index); power_diagnosed_w in W (+ = out of the pack).
-- Bulk in immutable Parquet files that `evpipe diagnose` writes before it publishes the
-- database (pipeline/diagnose/report.py); {diagnosed_glob} is filled in by pipeline/store/db.py.
-- Only the files of the latest diagnosis count, and only while the fit it built on is
-- still the latest (a re-fit deletes the 'diagnosed' rows of trip_predictions too).
create or replace view sample_diagnosed as
with files as (
    select * from read_parquet('{diagnosed_glob}', union_by_name = true)
),
latest as (
    select
        (select max(diagnosed_at) from diagnosis_runs) as diagnosed_at,
        (select max(fit_id) from fit_runs where finished_at is not null) as fit_id
),
-- and only for trips that still have their 'diagnosed' row: an ingest that replaced or
-- removed a trip's content deleted it (pipeline/store/writes.py)
diagnosed as (
    select vehicle_id, trip_id from trip_predictions where model = 'diagnosed'
),
final as (
    select f.*
    from files f
    semi join latest l on f.diagnosed_at = l.diagnosed_at and f.fit_id = l.fit_id
    semi join diagnosed d on f.vehicle_id = d.vehicle_id and f.trip_id = d.trip_id
)
select * from final
