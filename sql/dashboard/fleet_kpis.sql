-- fleet_kpis: one row of headline figures for the trips matching the filters.
-- Grain: one row. Units: distance [km], energy [kWh], consumption [kWh/100 km]
-- (distance-weighted over trips with battery data).
-- Parameters: 1 vehicle_id or null (all), 2 start date or null, 3 end date or null (inclusive),
-- 4 lower PKE bound [m/s^2] (exclusive) or null, 5 upper PKE bound [m/s^2] (inclusive) or null:
-- the style class filter, bounds from dashboards.analysis.style_pke_bounds.
with filtered as (
    select * from trips
    where ($1 is null or vehicle_id = $1)
      and ($2 is null or start_time >= cast($2 as date))
      and ($3 is null or start_time < cast($3 as date) + interval 1 day)
      and ($4 is null or pke_mps2 > $4)
      and ($5 is null or pke_mps2 <= $5)
),
final as (
    select
        count(*)                                        as n_trips,
        count(distinct vehicle_id)                      as n_vehicles,
        coalesce(sum(distance_km), 0)                   as distance_km,
        sum(energy_kwh_measured)                        as energy_kwh_measured,
        100 * sum(energy_kwh_measured) / nullif(sum(distance_km) filter (where energy_kwh_measured is not null), 0)
                                                        as kwh_per_100km,
        sum(n_samples)                                  as n_samples
    from filtered
)
select * from final
