-- trip_overview: trips with their vehicle's model and what cleaning did to their current content.
-- Grain: (vehicle_id, trip_id).
-- n_cleaning_rules: distinct rules with an event for the trip's current content. cleaning_events
--   holds one row per event, and a rule can record several for one trip (bad_row one per kind of
--   bad value), so count(*) counted events, not rules.
-- n_samples_cleaned: stored samples a rule repaired, nulled or flagged, at most n_samples. Each
--   event counts the samples its rule touched, and one sample can be touched by several rules
--   (a trip with its current sign flipped has every sample repaired, and some again by other
--   rules): the sum counted a sample once per rule and gave 1398 of 1357 samples. Capped at
--   n_samples, it is an upper bound of the distinct samples touched; dropped rows are not stored
--   samples (n_rows_in - n_samples counts them) and filtering (speed_lowpass) touches them all.
create or replace view trip_overview as
with events as (
    select
        e.vehicle_id,
        e.trip_id,
        count(distinct e.rule) as n_rules,
        sum(e.n_samples) filter (where e.action in ('repaired', 'nulled', 'flagged')) as n_samples_touched
    from cleaning_events e
    join trips t on t.vehicle_id = e.vehicle_id and t.trip_id = e.trip_id and t.run_id = e.run_id
    group by all
),
final as (
    select
        t.*,
        v.model,
        coalesce(ev.n_rules, 0) as n_cleaning_rules,
        least(coalesce(ev.n_samples_touched, 0), t.n_samples) as n_samples_cleaned
    from trips t
    left join vehicles v using (vehicle_id)
    left join events ev using (vehicle_id, trip_id)
)
select * from final
