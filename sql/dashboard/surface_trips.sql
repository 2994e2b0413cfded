-- surface_trips: per-trip consumption with its surface and road-condition shares and the route covariates.
-- Grain: one row per trip with battery data, a consumption and logged surface and condition shares.
-- Units: consumption [kWh/100 km], shares [% of distance], speed [km/h], climb [m per km driven],
-- temperature [degC] (null when not logged), PKE [m/s^2], distance [km].
-- Parameters: 1 vehicle_id, 2 start date, 3 end date (inclusive), 4 lower (exclusive) and 5 upper
-- (inclusive) PKE bound [m/s^2] of the style class, each null for no filter: the arguments of filtered_trips.sql.
with filtered as (
    select * from filtered_trips($1, $2, $3, $4, $5)
    where has_battery_data and kwh_per_100km is not null and isfinite(kwh_per_100km)
      and distance_km > 0 and mean_speed_kmh is not null
      and share_highway_pct is not null and share_dry_pct is not null and pke_mps2 is not null
),
final as (
    select
        kwh_per_100km, distance_km, mean_speed_kmh,
        coalesce(elevation_gain_m, 0) / distance_km     as climb_m_per_km,
        mean_ambient_temp_c, pke_mps2,
        share_highway_pct, share_city_smooth_pct, share_rural_smooth_pct, share_rural_coarse_pct, share_cobblestone_pct,
        share_dry_pct, share_wet_pct, share_snow_pct, share_ice_pct
    from filtered
)
select * from final
