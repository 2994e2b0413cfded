-- diagnosis_locations: where the residual energy sits along one dimension, before and after the findings.
-- Grain: one row per bin of the dimension; beyond the $2 bins of largest |residual before| the
-- rest are summed into one 'other (N bins)' row, so the rows always add up to the stored totals.
-- Units: residual_kwh_* [kWh] (measured - predicted battery energy), share_*_pct [%], n_samples.
-- Parameters: $1 dimension (phase, speed_band, ..., trip), $2 the number of bins kept.
with bins as (
    select
        bin, residual_kwh_before, residual_kwh_after, share_before_pct, share_after_pct, n_samples,
        row_number() over (order by abs(residual_kwh_before) desc, bin) as size_rank
    from diagnosis_locations
    where dimension = $1
),
kept as (
    select bin, residual_kwh_before, residual_kwh_after, share_before_pct, share_after_pct, n_samples, false as is_other
    from bins
    where size_rank <= $2
),
rest as (
    select
        'other (' || count(*) || ' bins)' as bin,
        sum(residual_kwh_before)          as residual_kwh_before,
        sum(residual_kwh_after)           as residual_kwh_after,
        sum(share_before_pct)             as share_before_pct,
        sum(share_after_pct)              as share_after_pct,
        sum(n_samples)                    as n_samples,
        true                              as is_other
    from bins
    where size_rank > $2
    having count(*) > 0
),
final as (
    select * from kept
    union all
    select * from rest
)
select * from final
