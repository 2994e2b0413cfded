-- explorer_trip: the summary of one trip: its trips row, the vehicle's model and how many
-- cleaning rules its current content went through (as trip_overview, for one trip only).
-- Grain: one row (or none when the trip does not exist). Units in the column names
-- (_km, _s, _kwh, _kwh_per_100km, _c, _kmh, _m, _pct, _mps2, _w).
-- Parameters: $1 vehicle_id, $2 trip_id.
with trip as (
    select *
    from trips
    where vehicle_id = $1 and trip_id = $2
),
events as (
    select count(distinct e.rule) as n_cleaning_rules  -- rules, not events: a rule may record several
    from cleaning_events e
    semi join trip t on t.vehicle_id = e.vehicle_id and t.trip_id = e.trip_id and t.run_id = e.run_id
    where e.vehicle_id = $1 and e.trip_id = $2
),
final as (
    select t.vehicle_id || '/' || t.trip_id as trip_key, t.*, v.model, ev.n_cleaning_rules
    from trip t
    left join vehicles v using (vehicle_id)
    cross join events ev
)
select * from final
