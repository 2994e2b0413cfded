-- The steepest sustained climbs: per trip and minute, the grade over the distance driven
-- (climb / distance, so a car standing on a slope for a minute does not rank), top 5 of the
-- minutes that covered at least 200 m.
with minutes as (
    select vehicle_id, trip_id, time_bucket(interval 1 minute, timestamp) as minute,
           sum(grade_pct * speed_mps * dt_s) / nullif(sum(speed_mps * dt_s), 0) as grade_pct,
           sum(speed_mps * dt_s) as distance_m,
           3.6 * sum(speed_mps * dt_s) / nullif(sum(dt_s), 0) as speed_kmh,
           sum(battery_power_w * dt_s) / nullif(sum(dt_s), 0) / 1000 as power_kw
    from samples
    group by all
)
select vehicle_id, trip_id, minute, round(grade_pct, 1) as grade_pct, round(distance_m) as distance_m,
       round(speed_kmh) as speed_kmh, round(power_kw, 1) as power_kw
from minutes
where distance_m >= 200
order by grade_pct desc, vehicle_id, trip_id, minute
limit 5
