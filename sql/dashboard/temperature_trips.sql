-- temperature_trips: per-trip consumption and ambient temperature for the curve fit and the scatter.
-- Grain: one row per trip with battery data, a consumption and a temperature.
-- Units: consumption [kWh/100 km], temperature [degC], speed [km/h], distance [km], PKE [m/s^2].
-- Every row feeds the fit; only rows with shown = true (about $6, a deterministic
-- pseudo-random subsample by hash of the trip) carry trip_key and become markers.
-- dominant_surface is the surface with the largest distance share ('not logged' when none).
-- Parameters: 1 vehicle_id, 2 start date, 3 end date (inclusive), 4 lower (exclusive) and 5 upper
-- (inclusive) PKE bound [m/s^2] of the style class, each null for no filter: the arguments of filtered_trips.sql,
-- 6 maximum number of markers.
with filtered as (
    select * from filtered_trips($1, $2, $3, $4, $5)
    where has_battery_data and kwh_per_100km is not null and isfinite(kwh_per_100km)
      and mean_ambient_temp_c is not null and isfinite(mean_ambient_temp_c)
),
ranked as (
    select
        vehicle_id, trip_id,
        -- a trip is drawn when its hash falls in the first $6 / n of the hash range: about $6
        -- markers, always the same trips for the same selection, no sort of 100 k rows
        (hash(vehicle_id, trip_id) % 1000003) < 1000003.0 * $6 / count(*) over () as shown,
        kwh_per_100km, mean_ambient_temp_c, mean_speed_kmh, distance_km, pke_mps2,
        case greatest(share_highway_pct, share_city_smooth_pct, share_rural_smooth_pct, share_rural_coarse_pct, share_cobblestone_pct)
            when share_highway_pct then 'highway'
            when share_city_smooth_pct then 'city_smooth'
            when share_rural_smooth_pct then 'rural_smooth'
            when share_rural_coarse_pct then 'rural_coarse'
            when share_cobblestone_pct then 'cobblestone'
            else 'not logged'
        end as dominant_surface
    from filtered
),
final as (
    select
        shown,
        case when shown then vehicle_id || '/' || trip_id end as trip_key,
        kwh_per_100km, mean_ambient_temp_c, mean_speed_kmh, distance_km, pke_mps2, dominant_surface
    from ranked
)
select * from final
