-- The steepest sustained climbs: 1-minute mean grade per trip, top 5.
with minutes as (
    select vehicle_id, trip_id, time_bucket(interval 1 minute, timestamp) as minute,
           avg(grade_pct) as grade_pct, avg(speed_kmh) as speed_kmh, avg(battery_power_w) / 1000 as power_kw
    from samples
    group by all
)
select vehicle_id, trip_id, minute, round(grade_pct, 1) as grade_pct, round(speed_kmh) as speed_kmh, round(power_kw, 1) as power_kw
from minutes
order by grade_pct desc, vehicle_id, trip_id, minute
limit 5
