-- overview_vehicles: per-vehicle summary of the trips matching the filters.
-- Grain: vehicle_id. Units: distance [km], energy [kWh], consumption [kWh/100 km]
-- (distance-weighted over trips with battery data), temperature [degC], PKE [m/s^2].
-- Parameters: 1 vehicle_id, 2 start date, 3 end date (inclusive), 4 lower (exclusive) and 5 upper
-- (inclusive) PKE bound [m/s^2] of the style class, each null for no filter: the arguments of filtered_trips.sql.
with filtered as (
    select * from filtered_trips($1, $2, $3, $4, $5)
),
per_vehicle as (
    select
        vehicle_id,
        count(*)                                        as n_trips,
        sum(distance_km)                                as distance_km,
        sum(energy_kwh_measured)                        as energy_kwh_measured,
        100 * sum(energy_kwh_measured) / nullif(sum(distance_km) filter (where energy_kwh_measured is not null), 0)
                                                        as kwh_per_100km,
        avg(mean_ambient_temp_c)                        as mean_ambient_temp_c,
        median(pke_mps2)                                as median_pke_mps2
    from filtered
    group by vehicle_id
),
final as (
    select p.*, v.model
    from per_vehicle p left join vehicles v using (vehicle_id)
)
select * from final order by vehicle_id
