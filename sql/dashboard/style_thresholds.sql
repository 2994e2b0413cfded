-- style_thresholds: the fleet's PKE terciles that define the style classes, and the calm class's median.
-- Grain: one row, over every trip with a PKE (no filters: a class means the same on every page).
-- Units: PKE, positive kinetic energy per distance [m/s^2] (derive/style.py).
-- calm: pke <= calm_max; normal: calm_max < pke <= normal_max; aggressive: pke > normal_max.
-- Parameters: 1 lower quantile (1/3), 2 upper quantile (2/3): dashboards.analysis.STYLE_CLASS_QUANTILES.
with rated as (
    select pke_mps2 from trips where pke_mps2 is not null and isfinite(pke_mps2)
),
cuts as (
    select
        count(*)                            as n_trips,
        quantile_cont(pke_mps2, $1)         as calm_max_pke_mps2,
        quantile_cont(pke_mps2, $2)         as normal_max_pke_mps2
    from rated
),
final as (
    select
        c.n_trips, c.calm_max_pke_mps2, c.normal_max_pke_mps2,
        (select median(pke_mps2) from rated where pke_mps2 <= c.calm_max_pke_mps2) as calm_median_pke_mps2
    from cuts c
)
select * from final
