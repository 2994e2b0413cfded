-- surface_coverage: why the surface page may have nothing to show.
-- One row: trips with battery data and a consumption, those of them with logged surface shares,
-- and those with logged road-condition shares. Parameters: as surface_trips.sql (the arguments of filtered_trips.sql).
select
    count(*) filter (where has_battery_data and kwh_per_100km is not null and isfinite(kwh_per_100km) and distance_km > 0) as n_battery,
    count(*) filter (where has_battery_data and kwh_per_100km is not null and isfinite(kwh_per_100km) and distance_km > 0
                       and share_highway_pct is not null) as n_with_surface,
    count(*) filter (where has_battery_data and kwh_per_100km is not null and isfinite(kwh_per_100km) and distance_km > 0
                       and share_dry_pct is not null) as n_with_condition
from filtered_trips($1, $2, $3, $4, $5)
