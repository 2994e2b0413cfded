-- diagnosis_trip_residuals: per-trip residual energy before (baseline) and after (diagnosed) the findings.
-- Grain: (vehicle_id, trip_id), trips with measured battery energy and a baseline prediction.
-- Units: energy_kwh_* and residual_kwh_* [kWh], residual = measured - predicted;
-- residual_pct_* [%] = 100 (measured - predicted) / measured; the *_after columns are null
-- until `evpipe diagnose` has run. Unordered (the figures need no order). No parameters.
with wide as (
    select
        vehicle_id, trip_id,
        any_value(energy_kwh_measured)                                       as energy_kwh_measured,
        max(energy_kwh_predicted) filter (where model = 'baseline')          as energy_kwh_baseline,
        max(energy_kwh_predicted) filter (where model = 'diagnosed')         as energy_kwh_diagnosed
    from trip_predictions
    where energy_kwh_measured is not null
    group by vehicle_id, trip_id
),
final as (
    select
        w.vehicle_id,
        w.trip_id,
        w.vehicle_id || '/' || w.trip_id                                                    as trip_key,
        t.start_time,
        t.mean_ambient_temp_c,
        t.distance_km,
        t.mean_speed_kmh,
        w.energy_kwh_measured,
        w.energy_kwh_baseline,
        w.energy_kwh_diagnosed,
        w.energy_kwh_measured - w.energy_kwh_baseline                                       as residual_kwh_before,
        w.energy_kwh_measured - w.energy_kwh_diagnosed                                      as residual_kwh_after,
        100 * (w.energy_kwh_measured - w.energy_kwh_baseline) / nullif(w.energy_kwh_measured, 0)  as residual_pct_before,
        100 * (w.energy_kwh_measured - w.energy_kwh_diagnosed) / nullif(w.energy_kwh_measured, 0) as residual_pct_after
    from wide w
    join trips t using (vehicle_id, trip_id)
    where w.energy_kwh_baseline is not null
)
select * from final
