-- diagnosis_run: the latest `evpipe diagnose` run, with its report (JSON) and Markdown summary.
-- Grain: one row, none when the diagnosis never ran. No parameters.
-- report_json follows ../shared/spec/diagnosis_report.md (evidence.intervals_95pct per finding).
with runs as (
    select diagnosed_at, dataset, n_trips, n_findings, report_json, summary_md
    from diagnosis_runs
),
final as (
    select * from runs
    order by diagnosed_at desc
    limit 1
)
select * from final
