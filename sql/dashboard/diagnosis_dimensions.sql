-- diagnosis_dimensions: the dimensions the residual energy was located along, with totals.
-- Grain: (dimension). Units: kWh of measured - baseline (before) and measured - diagnosed
-- (after) battery energy summed over the dimension's bins. No parameters.
with locations as (
    select dimension, bin, residual_kwh_before, residual_kwh_after
    from diagnosis_locations
),
final as (
    select
        dimension,
        count(*)                    as n_bins,
        sum(residual_kwh_before)    as residual_kwh_before,
        sum(residual_kwh_after)     as residual_kwh_after
    from locations
    group by dimension
)
select * from final order by dimension
