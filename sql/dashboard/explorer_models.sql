-- explorer_models: one trip's energy measured vs predicted by every stored model, with the errors.
-- Grain: one row per model (baseline, regression, physics_residual from `evpipe fit`;
-- diagnosed from `evpipe diagnose`). Units: kWh, %, W. Errors are predicted - measured,
-- null for trips without battery data; power_rmse_w only where the fit stored it.
-- Parameters: $1 vehicle_id, $2 trip_id.
with predictions as (
    select model, energy_kwh_measured, energy_kwh_predicted, heldout
    from trip_predictions
    where vehicle_id = $1 and trip_id = $2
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
