-- fleet_kpis: one row of headline figures for the trips matching the filters.
-- Grain: one row. Units: distance [km], energy [kWh], consumption [kWh/100 km]
-- (distance-weighted over trips with battery data; n_trips_battery of them).
-- Parameters: 1 vehicle_id, 2 start date, 3 end date (inclusive), 4 lower (exclusive) and 5 upper
-- (inclusive) PKE bound [m/s^2] of the style class, each null for no filter: the arguments of filtered_trips.sql.
with filtered as (
    select * from filtered_trips($1, $2, $3, $4, $5)
),
final as (
    select
        count(*)                                        as n_trips,
        count(distinct vehicle_id)                      as n_vehicles,
        coalesce(sum(distance_km), 0)                   as distance_km,
        sum(energy_kwh_measured)                        as energy_kwh_measured,
        count(energy_kwh_measured)                      as n_trips_battery,
        100 * sum(energy_kwh_measured) / nullif(sum(distance_km) filter (where energy_kwh_measured is not null), 0)
                                                        as kwh_per_100km,
        sum(n_samples)                                  as n_samples
    from filtered
)
select * from final
