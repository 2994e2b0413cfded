-- explorer_modelled: one trip's per-sample battery power from the latest fit (sample_predictions).
-- Grain: one row per sample_index the fit predicted; row order unspecified.
-- Units: kW, + = out of the pack (baseline model; physics + residual model).
-- Parameters: $1 vehicle_id, $2 trip_id.
with modelled as (
    select sample_index, power_baseline_w, power_physics_residual_w
    from sample_predictions
    where vehicle_id = $1 and trip_id = $2
),
final as (
    select sample_index, power_baseline_w / 1000.0 as baseline_power_kw, power_physics_residual_w / 1000.0 as physics_residual_power_kw
    from modelled
)
select * from final
