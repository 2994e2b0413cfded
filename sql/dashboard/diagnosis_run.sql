-- diagnosis_run: the latest `evpipe diagnose` run, with its report (JSON) and Markdown summary.
-- Grain: one row, none when the diagnosis never ran. No parameters.
-- report_json follows ../shared/spec/diagnosis_report.md (evidence.intervals_95pct per finding).
-- trips_now / trips_ingested_after: the trips the database holds now and those ingested after
-- the run, and fits_after: fits finished after it (a re-fit clears the 'diagnosed' predictions),
-- so the page can say when the diagnosis is out of date.
with runs as (
    select diagnosed_at, dataset, n_trips, n_findings, report_json, summary_md
    from diagnosis_runs
),
latest as (
    select * from runs
    order by diagnosed_at desc
    limit 1
),
final as (
    select
        latest.*,
        (select count(*) from trips) as trips_now,
        (select count(*) from trips where trips.ingested_at > latest.diagnosed_at) as trips_ingested_after,
        (select count(*) from fit_runs where fit_runs.finished_at is not null and fit_runs.started_at > latest.diagnosed_at) as fits_after
    from latest
)
select * from final
