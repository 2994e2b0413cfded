-- explorer_vehicles: the vehicles that have trips, for the explorer's vehicle dropdown.
-- Grain: one row per vehicle_id in trips. Units: counts.
-- Parameters: none.
with trip_counts as (
    select vehicle_id, count(*) as n_trips
    from trips
    group by vehicle_id
),
final as (
    select c.vehicle_id, v.model, c.n_trips
    from trip_counts c
    left join vehicles v using (vehicle_id)
)
select * from final order by vehicle_id
