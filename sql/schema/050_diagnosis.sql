-- Results of `evpipe diagnose` (diagnosis_report.md): the latest diagnosis replaces these rows.

-- diagnosis_findings: one row per accepted finding, ordered by rank.
create table if not exists diagnosis_findings (
    rank                            integer not null,
    effect                          varchar not null,   -- id from physics_catalogue.md
    explanation                     varchar,
    parameters_json                 varchar,            -- fitted values, units in the names
    share_of_residual_energy_pct    double,
    location_where                  varchar,
    location_trips_json             varchar,            -- ["vehicle/trip", ...]
    heldout_before_mape_pct         double,
    heldout_before_power_rmse_w     double,
    heldout_after_mape_pct          double,
    heldout_after_power_rmse_w      double,
    improvement_pct                 double,             -- held-out block SSE gain of the term
    null_improvement_pct            double,             -- the same for its scrambled null
    p_value                         double,
    alternatives_json               varchar,            -- confusable effects the data cannot tell apart
    intervals_95pct_json            varchar,            -- {parameter: [low, high]} (the JSON's evidence.intervals_95pct)
    improvement_by_vehicle_json     varchar             -- {vehicle: held-out gain %} (evidence.improvement_by_vehicle)
);

-- diagnosis_locations: where the residual energy sits, before and after the findings.
-- residual_kwh_*: net (signed) measured - model energy of the bin's samples with battery data, the model
-- being the per-sample baseline of sample_predictions (fitted on every trip, as the trip explorer shows
-- it; trip_predictions' 'baseline' rows are held out, so their sums differ) and, after, that baseline plus
-- the findings' correction (equal to before when nothing was found).
-- share_*_pct: the bin's share of the absolute residual energy, |measured - model| summed sample by
-- sample, so that over- and under-prediction in one bin do not cancel.
create table if not exists diagnosis_locations (
    dimension               varchar not null,   -- phase, speed_band, soc_band, temperature_band, surface, road_condition, heading, vehicle, trip, route_position
    bin                     varchar not null,
    residual_kwh_before     double,
    residual_kwh_after      double,
    share_before_pct        double,
    share_after_pct         double,
    n_samples               bigint
);

-- diagnosis_runs: one row per `evpipe diagnose`, with the report as JSON and Markdown.
create table if not exists diagnosis_runs (
    diagnosed_at        timestamptz not null,
    dataset             varchar,
    n_trips             integer,
    n_findings          integer,
    report_json         varchar,
    summary_md          varchar,
    fit_id              bigint      -- the fit it diagnosed: the report is out of date once fit_runs has a later one
);

-- Databases made before these columns: added empty (their reports' JSON in diagnosis_runs has the content).
alter table diagnosis_findings add column if not exists intervals_95pct_json varchar;
alter table diagnosis_findings add column if not exists improvement_by_vehicle_json varchar;
alter table diagnosis_runs add column if not exists fit_id bigint;
