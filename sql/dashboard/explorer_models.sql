-- explorer_models: one trip's energy measured vs predicted by every stored model, with the errors.
-- Grain: one row per model (baseline, regression, physics_residual from `evpipe fit`;
-- diagnosed from `evpipe diagnose`). Units: kWh, %, W. Errors are predicted - measured,
-- null for trips without battery data; power_rmse_w only where the fit stored it.
-- Only predictions of a fit that started after the trip's current content was ingested: a trip
-- replaced since (new content under the same ids) has none until `evpipe fit` runs again.
-- Parameters: $1 vehicle_id, $2 trip_id.
with current_trip as (
    select ingested_at
    from trips
    where vehicle_id = $1 and trip_id = $2
),
predictions as (
    select p.model, p.energy_kwh_measured, p.energy_kwh_predicted, p.heldout
    from trip_predictions p
    left join fit_runs f using (fit_id)
    cross join current_trip t
    where p.vehicle_id = $1 and p.trip_id = $2
      -- rows of `evpipe diagnose` carry no fit id: the latest diagnosis's time stands for them
      and coalesce(f.started_at, (select max(diagnosed_at) from diagnosis_runs)) >= t.ingested_at
),
stats as (
    select model, power_rmse_w
    from trip_model_stats
    where vehicle_id = $1 and trip_id = $2
),
final as (
    select
        p.model,
        p.energy_kwh_measured,
        p.energy_kwh_predicted,
        p.energy_kwh_predicted - p.energy_kwh_measured                                      as energy_error_kwh,
        100 * (p.energy_kwh_predicted - p.energy_kwh_measured) / nullif(p.energy_kwh_measured, 0) as energy_error_pct,
        s.power_rmse_w,
        p.heldout
    from predictions p
    left join stats s using (model)
)
select * from final
order by case model when 'baseline' then 1 when 'regression' then 2 when 'physics_residual' then 3 when 'diagnosed' then 4 else 5 end, model
