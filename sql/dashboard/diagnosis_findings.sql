-- diagnosis_findings: the findings of the latest diagnosis, one row per accepted finding.
-- Grain: (rank). Units in the column names: % of residual energy, held-out trip-energy
-- MAPE [%] and per-sample power RMSE [W] before and after the finding, block SSE gains [%].
-- parameters_json, location_trips_json and alternatives_json are JSON text. No parameters.
with findings as (
    select
        rank, effect, explanation, parameters_json, share_of_residual_energy_pct,
        location_where, location_trips_json,
        heldout_before_mape_pct, heldout_after_mape_pct,
        heldout_before_power_rmse_w, heldout_after_power_rmse_w,
        improvement_pct, null_improvement_pct, p_value, alternatives_json
    from diagnosis_findings
),
final as (
    select * from findings
)
select * from final order by rank
