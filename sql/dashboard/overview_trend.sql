-- overview_trend: weekly consumption per vehicle for the trend figure.
-- Grain: (vehicle_id, week), weeks starting Monday (UTC). Units: distance [km], energy [kWh],
-- consumption [kWh/100 km] distance-weighted over the week's trips with battery data.
-- Parameters: 1 vehicle_id, 2 start date, 3 end date (inclusive), 4 lower (exclusive) and 5 upper
-- (inclusive) PKE bound [m/s^2] of the style class, each null for no filter: the arguments of filtered_trips.sql.
with filtered as (
    select * from filtered_trips($1, $2, $3, $4, $5)
),
final as (
    select
        vehicle_id,
        -- Monday of the trip's week from the epoch (1970-01-05 was a Monday): integer
        -- arithmetic, several times faster than date_trunc on timestamptz
        date '1970-01-05' + 7 * cast(floor((epoch(start_time) / 86400 - 4) / 7) as integer) as week,
        count(*)                                        as n_trips,
        sum(distance_km)                                as distance_km,
        sum(energy_kwh_measured)                        as energy_kwh_measured,
        sum(distance_km) filter (where energy_kwh_measured is not null) as battery_distance_km
    from filtered
    where start_time is not null
    group by all
)
select *, 100 * energy_kwh_measured / nullif(battery_distance_km, 0) as kwh_per_100km
from final order by week, vehicle_id
