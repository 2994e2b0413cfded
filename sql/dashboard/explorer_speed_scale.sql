-- explorer_speed_scale: the speed scale `evpipe fit` used for one vehicle (table speed_calibration,
-- pipeline/models/speed_scale.py); no row before a fit.
-- Grain: one row or none.
-- Parameters: $1 vehicle_id.
with final as (
    select speed_scale as vehicle_speed_scale, status as vehicle_speed_status
    from speed_calibration
    where vehicle_id = $1
)
select * from final
