-- explorer_diagnosed: one trip's per-sample diagnosed battery power (baseline + accepted findings)
-- from the latest diagnosis (sample_diagnosed; empty before `evpipe diagnose` or after a re-fit).
-- Grain: one row per sample_index; row order unspecified. Units: kW, + = out of the pack.
-- Parameters: $1 vehicle_id, $2 trip_id.
with diagnosed as (
    select sample_index, power_diagnosed_w
    from sample_diagnosed
    where vehicle_id = $1 and trip_id = $2
),
final as (
    select sample_index, power_diagnosed_w / 1000.0 as diagnosed_power_kw
    from diagnosed
)
select * from final
