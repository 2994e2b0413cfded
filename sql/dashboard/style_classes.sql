-- style_classes: consumption and style metrics per style class (fleet PKE terciles).
-- Grain: style_class (calm, normal, aggressive). Units: consumption [kWh/100 km],
-- distance-weighted over trips with battery data; PKE, RMS acceleration [m/s^2];
-- hard braking share [% of driving time]; distance [km].
-- Parameters: 1 vehicle_id, 2 start date, 3 end date (inclusive), each null for no filter (the
-- arguments of filtered_trips.sql; every class is shown, so no PKE bounds), 4 calm_max_pke_mps2,
-- 5 normal_max_pke_mps2 (from style_thresholds.sql).
with filtered as (
    select * from filtered_trips($1, $2, $3, null, null)
    where pke_mps2 is not null and isfinite(pke_mps2)
),
classed as (
    select
        *,
        case when pke_mps2 <= $4 then 'calm' when pke_mps2 <= $5 then 'normal' else 'aggressive' end as style_class
    from filtered
),
final as (
    select
        style_class,
        count(*)                                    as n_trips,
        sum(distance_km)                            as distance_km,
        100 * sum(energy_kwh_measured) / nullif(sum(distance_km) filter (where energy_kwh_measured is not null), 0)
                                                    as kwh_per_100km,
        median(pke_mps2)                            as median_pke_mps2,
        median(rms_accel_mps2)                      as median_rms_accel_mps2,
        avg(hard_brake_share_pct)                   as mean_hard_brake_share_pct,
        avg(mean_speed_kmh)                         as mean_speed_kmh
    from classed
    group by style_class
)
select * from final
order by case style_class when 'calm' then 1 when 'normal' then 2 else 3 end
