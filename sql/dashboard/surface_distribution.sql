-- surface_distribution: consumption quantiles per dominant surface and per dominant road condition (raw, not normalised).
-- Grain: (grouping, category): grouping 'surface' or 'condition'; a trip counts for the surface
-- (condition) with the largest share of its distance. Units: consumption [kWh/100 km], mean speed [km/h].
-- Parameters: 1 vehicle_id, 2 start date, 3 end date (inclusive), 4 lower (exclusive) and 5 upper
-- (inclusive) PKE bound [m/s^2] of the style class, each null for no filter: the arguments of filtered_trips.sql.
with filtered as (
    select * from filtered_trips($1, $2, $3, $4, $5)
    where has_battery_data and kwh_per_100km is not null and isfinite(kwh_per_100km)
),
labelled as (
    select
        kwh_per_100km, mean_speed_kmh,
        case greatest(share_highway_pct, share_city_smooth_pct, share_rural_smooth_pct, share_rural_coarse_pct, share_cobblestone_pct)
            when share_highway_pct then 'highway'
            when share_city_smooth_pct then 'city_smooth'
            when share_rural_smooth_pct then 'rural_smooth'
            when share_rural_coarse_pct then 'rural_coarse'
            when share_cobblestone_pct then 'cobblestone'
        end as surface,
        case greatest(share_dry_pct, share_wet_pct, share_snow_pct, share_ice_pct)
            when share_dry_pct then 'dry'
            when share_wet_pct then 'wet'
            when share_snow_pct then 'snow'
            when share_ice_pct then 'ice'
        end as condition
    from filtered
),
long as (
    select 'surface' as grouping, surface as category, kwh_per_100km, mean_speed_kmh from labelled where surface is not null
    union all
    select 'condition' as grouping, condition as category, kwh_per_100km, mean_speed_kmh from labelled where condition is not null
),
final as (
    select
        grouping, category,
        count(*)                                    as n_trips,
        quantile_cont(kwh_per_100km, 0.05)          as p05_kwh_per_100km,
        quantile_cont(kwh_per_100km, 0.25)          as q1_kwh_per_100km,
        quantile_cont(kwh_per_100km, 0.5)           as median_kwh_per_100km,
        quantile_cont(kwh_per_100km, 0.75)          as q3_kwh_per_100km,
        quantile_cont(kwh_per_100km, 0.95)          as p95_kwh_per_100km,
        avg(kwh_per_100km)                          as mean_kwh_per_100km,
        avg(mean_speed_kmh)                         as mean_speed_kmh
    from long
    group by grouping, category
)
select * from final order by grouping, category
