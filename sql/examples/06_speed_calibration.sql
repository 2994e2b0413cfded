-- Each vehicle's wheel speed against GPS distance (pooled over its trips' straight 10 s windows),
-- and how many of its trips the models put on that scale: status applied | within_tolerance |
-- too_few_windows | implausible | own_scales_only (see README, "Speed against GPS distance").
select vehicle_id, n_trips, gps_windows, round(gps_travel_km, 1) as checked_km,
       round(100 * (speed_scale - 1), 2) as gps_minus_speed_pct,
       n_trips_own_scale, n_trips_scaled, status
from speed_calibration
order by vehicle_id
