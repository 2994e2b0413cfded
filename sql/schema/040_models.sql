-- Results of `evpipe fit`: the latest fit replaces these tables' rows; fit_runs keeps history.

-- fit_runs: one row per `evpipe fit`.
create table if not exists fit_runs (
    fit_id          bigint primary key,
    started_at      timestamptz not null,
    finished_at     timestamptz,
    n_trips         integer,
    n_trips_battery integer,
    n_samples       bigint,
    folds           integer,
    identify        varchar,    -- missing | all | none
    message         varchar
);

-- vehicle_parameters: the baseline parameters each vehicle was modelled with.
-- Grain: (vehicle_id, parameter). source: vehicle_table | identified | default.
create table if not exists vehicle_parameters (
    fit_id          bigint not null,
    vehicle_id      varchar not null,
    parameter       varchar not null,   -- mass_kg, rolling_coefficient, drag_area_m2, drivetrain_efficiency, regen_efficiency, auxiliary_power_w
    value           double,
    source          varchar not null,
    ci_low          double,             -- 95 % interval (identified only)
    ci_high         double,
    stderr          double,
    table_value     double,             -- what the vehicle table says, for comparison
    n_trips         integer,            -- battery trips it was identified on
    warnings        varchar
);

-- trip_predictions: one row per trip and model (diagnosis_report.md contract).
create table if not exists trip_predictions (
    vehicle_id              varchar not null,
    trip_id                 varchar not null,
    model                   varchar not null,   -- baseline | regression | physics_residual | diagnosed
    energy_kwh_measured     double,             -- null for trips without battery data
    energy_kwh_predicted    double,
    heldout                 boolean not null,   -- the trip was not used to fit this model's parameters
    fit_id                  bigint
);

-- trip_model_stats: per trip and model, how the prediction compares with the measurement.
create table if not exists trip_model_stats (
    vehicle_id          varchar not null,
    trip_id             varchar not null,
    model               varchar not null,
    energy_error_kwh    double,     -- predicted - measured
    energy_error_pct    double,
    power_rmse_w        double,     -- per-sample, where the model predicts power
    residual_mean_w     double,     -- mean of measured - predicted power
    fit_id              bigint
);

-- model_summary: held-out accuracy of each model over the fleet (vehicle_id null) and per vehicle.
create table if not exists model_summary (
    model                   varchar not null,
    vehicle_id              varchar,
    n_trips                 integer,    -- held-out trips with battery data
    trip_energy_mape_pct    double,
    median_abs_error_pct    double,
    max_abs_error_pct       double,
    energy_rmse_kwh         double,
    power_rmse_w            double,
    fit_id                  bigint
);

-- regression_coefficients: the trip-level regression (HC3 standard errors).
create table if not exists regression_coefficients (
    term        varchar not null,
    estimate    double,
    stderr      double,
    ci_low      double,
    ci_high     double,
    p_value     double,
    unit        varchar,
    fit_id      bigint
);

-- battery_fits: the 1-RC pack model identified per trip with battery data (seeds 000, 004).
create table if not exists battery_fits (
    vehicle_id              varchar not null,
    trip_id                 varchar not null,
    r0_ohm                  double,
    r1_ohm                  double,
    tau_s                   double,
    voltage_rmse_v          double,
    voc_degree              integer,
    soc_range_low_pct       double,
    soc_range_high_pct      double,
    discharge_efficiency    double,
    charge_efficiency       double,
    round_trip_efficiency   double,
    ohmic_loss_kwh          double,
    warnings                varchar,
    fit_id                  bigint
);
-- voc_coefficients_v: Voc(s) [V] of the pack, s = soc_pct / 100, highest power first
-- (numpy.polyval order; voc_degree + 1 entries), valid over soc_range_low_pct..soc_range_high_pct.
-- Added after the table: databases created before it get the column here (NULL in old rows).
alter table battery_fits add column if not exists voc_coefficients_v double[];

-- speed_calibration: each vehicle's wheel speed against GPS distance, pooled over its trips'
-- straight 10 s windows (pipeline/models/speed_scale.py). Where status = 'applied', the trips
-- the ingest left as logged (trips.speed_scale = 1) are modelled on speed x speed_scale by
-- `evpipe fit` and `evpipe diagnose`; the samples keep what the ingest stored.
-- Grain: vehicle_id.
create table if not exists speed_calibration (
    fit_id              bigint not null,
    vehicle_id          varchar not null,
    n_trips             integer,
    gps_windows         bigint,     -- straight 10 s windows over all its trips
    gps_chord_km        double,     -- their summed GPS chord
    gps_travel_km       double,     -- and the distance the logged speed integrates to over them
    speed_scale         double,     -- gps_chord_km / gps_travel_km
    n_trips_own_scale   integer,    -- trips the ingest put on their own GPS scale (left as they are)
    n_trips_scaled      integer,    -- trips modelled on this vehicle's scale
    status              varchar     -- applied | own_scales_only | within_tolerance | too_few_windows | implausible
);
