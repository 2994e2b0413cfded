-- explorer_trips: one vehicle's trips, for the explorer's (searchable) trip dropdown.
-- Grain: one row per (vehicle_id, trip_id). Units: start_time UTC, distance_km [km].
-- Parameters: $1 vehicle_id.
with vehicle_trips as (
    select vehicle_id, trip_id, start_time, distance_km, has_battery_data, gps_available
    from trips
    where vehicle_id = $1
),
final as (
    select vehicle_id || '/' || trip_id as trip_key, *
    from vehicle_trips
)
select * from final order by start_time, trip_id
