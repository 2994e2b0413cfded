-- trips_filtered: the latest trips matching the filters, for the overview's trip table.
-- Grain: one row per trip, newest first, at most $6 rows. Units as in the trips table.
-- Parameters: 1 vehicle_id, 2 start date, 3 end date (inclusive), 4 lower (exclusive) and 5 upper
-- (inclusive) PKE bound [m/s^2] of the style class, each null for no filter: the arguments of filtered_trips.sql,
-- 6 row limit.
with filtered as (
    select * from filtered_trips($1, $2, $3, $4, $5)
),
final as (
    select
        vehicle_id, trip_id, vehicle_id || '/' || trip_id as trip_key,
        start_time, distance_km, duration_s, energy_kwh_measured, kwh_per_100km,
        mean_ambient_temp_c, mean_speed_kmh, elevation_gain_m, pke_mps2,
        share_highway_pct, share_city_smooth_pct, has_battery_data
    from filtered
    order by start_time desc, vehicle_id, trip_id
    limit $6
)
select * from final
