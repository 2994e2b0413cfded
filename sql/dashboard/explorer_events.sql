-- explorer_events: the cleaning events behind one trip's current content.
-- Grain: one row per cleaning_events row (rule, action, n_samples [count], detail) of the trip.
-- Parameters: $1 vehicle_id, $2 trip_id.
with events as (
    select rule, action, n_samples, detail
    from current_cleaning_events
    where vehicle_id = $1 and trip_id = $2
),
final as (
    select * from events
)
select * from final order by rule, detail
