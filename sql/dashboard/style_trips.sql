-- style_trips: per-trip driving-style metrics with consumption and the covariates of the saving model.
-- Grain: one row per trip with a PKE and a distance (battery data or not: trips without
-- battery data carry no consumption but count when the saving is extrapolated to the fleet).
-- Units: consumption [kWh/100 km], PKE and RMS acceleration [m/s^2], hard braking/acceleration
-- shares [% of driving time], speed [km/h], temperature [degC], climb [m per km], distance [km],
-- start_day [days since 1970-01-01, UTC].
-- Only rows with shown = true (about $6 trips, those with consumption among a deterministic
-- pseudo-random subsample by hash of the trip) carry trip_key and become markers.
-- Parameters: 1 vehicle_id, 2 start date, 3 end date (inclusive), 4 lower (exclusive) and 5 upper
-- (inclusive) PKE bound [m/s^2] of the style class, each null for no filter: the arguments of filtered_trips.sql,
-- 6 maximum number of markers.
with filtered as (
    select * from filtered_trips($1, $2, $3, $4, $5)
    where pke_mps2 is not null and isfinite(pke_mps2) and distance_km > 0
),
ranked as (
    select
        *,
        has_battery_data and kwh_per_100km is not null and isfinite(kwh_per_100km) as has_consumption,
        -- about $6 markers by hash of the trip (deterministic, no sort): see temperature_trips.sql
        (hash(vehicle_id, trip_id) % 1000003) < 1000003.0 * $6 / count(*) over () as in_sample
    from filtered
),
final as (
    select
        has_consumption and in_sample                               as shown,
        case when has_consumption and in_sample then vehicle_id || '/' || trip_id end as trip_key,
        has_consumption,
        case when has_consumption then kwh_per_100km end            as kwh_per_100km,
        pke_mps2, rms_accel_mps2, hard_brake_share_pct, hard_accel_share_pct,
        mean_speed_kmh, mean_ambient_temp_c,
        coalesce(elevation_gain_m, 0) / distance_km                 as climb_m_per_km,
        distance_km,
        epoch(start_time) / 86400.0                                 as start_day
    from ranked
)
select * from final
