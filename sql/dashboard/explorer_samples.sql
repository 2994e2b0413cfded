-- explorer_samples: the per-sample series of one trip.
-- Grain: one row per cleaned sample (sample_index) of the trip; row order unspecified
-- (the caller sorts by sample_index). Units in the names: elapsed_min [min since trip
-- start, gaps included], _kmh, _pct, _kw (+ = out of the pack), _deg.
-- Only this trip's Parquet rows are read: the filter names the bound trip key.
-- Parameters: $1 vehicle_id, $2 trip_id.
with trip_samples as (
    select *
    from samples
    where vehicle_id = $1 and trip_id = $2
),
final as (
    select
        sample_index, segment_id, elapsed_s / 60.0 as elapsed_min,
        speed_kmh, speed_raw_kmh, grade_pct, battery_power_w / 1000.0 as battery_power_kw, soc_pct,
        throttle_pct, brake_pct, latitude_deg, longitude_deg,
        flag_speed_repaired, flag_pedal_conflict, flag_gps_filled, flag_altitude_repaired, flag_battery_repaired
    from trip_samples
)
select * from final
