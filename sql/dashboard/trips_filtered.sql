-- trips_filtered: the latest trips matching the filters, for the overview's trip table.
-- Grain: one row per trip, newest first, at most $6 rows. Units as in the trips table.
-- Parameters: 1 vehicle_id or null (all), 2 start date or null, 3 end date or null (inclusive),
-- 4 lower PKE bound [m/s^2] (exclusive) or null, 5 upper PKE bound [m/s^2] (inclusive) or null,
-- 6 row limit.
with filtered as (
    select * from trips
    where ($1 is null or vehicle_id = $1)
      and ($2 is null or start_time >= cast($2 as date))
      and ($3 is null or start_time < cast($3 as date) + interval 1 day)
      and ($4 is null or pke_mps2 > $4)
      and ($5 is null or pke_mps2 <= $5)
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
