-- trips: one row per ingested trip (the latest content of each (vehicle_id, trip_id)).
-- Grain: (vehicle_id, trip_id). Energy is the time integral of measured
-- battery power (+ = out of the pack); null for trips logged without pack channels.
create table if not exists trips (
    vehicle_id                  varchar not null,
    trip_id                     varchar not null,
    content_hash                varchar not null,   -- hash of the trip's contract columns (ingest/hashing.py)
    source_file                 varchar not null,   -- file the current content came from
    samples_file                varchar not null,   -- Parquet file of its cleaned samples, relative to the samples folder
    run_id                      bigint not null,    -- ingestion run that stored this content
    ingested_at                 timestamptz not null,
    start_time                  timestamptz,
    end_time                    timestamptz,
    duration_s                  double,             -- end - start, gaps included
    driving_time_s              double,             -- sum of integration steps, gaps excluded
    n_segments                  integer,            -- 1 + number of timestamp gaps
    n_samples                   integer,
    n_rows_in                   integer,            -- rows of this trip read from the file
    sample_rate_hz              double,
    distance_km                 double,
    has_battery_data            boolean,
    energy_kwh_measured         double,
    kwh_per_100km               double,
    mean_ambient_temp_c         double,
    mean_speed_kmh              double,
    max_speed_kmh               double,
    elevation_gain_m            double,
    elevation_loss_m            double,
    net_elevation_m             double,
    grade_available             boolean,
    gps_available               boolean,
    soc_start_pct               double,
    soc_end_pct                 double,
    drive_mode                  varchar,            -- most used
    aux_power_mean_w            double,             -- measured auxiliary power, when logged
    share_highway_pct           double,             -- surface shares by distance; null when not logged
    share_city_smooth_pct       double,
    share_rural_smooth_pct      double,
    share_rural_coarse_pct      double,
    share_cobblestone_pct       double,
    share_dry_pct               double,             -- road-condition shares by distance
    share_wet_pct               double,
    share_snow_pct              double,
    share_ice_pct               double,
    mean_positive_accel_mps2    double,             -- driving style (derive/style.py)
    mean_negative_accel_mps2    double,
    rms_accel_mps2              double,
    pke_mps2                    double,
    hard_accel_share_pct        double,
    hard_brake_share_pct        double,
    idle_share_pct              double,
    mean_moving_speed_kmh       double,
    speed_scale                 double,             -- factor speed was put on GPS distance by at ingest (1 = as logged; derive/kinematics.py)
    gps_chord_m                 double,             -- the GPS speed check's straight 10 s windows, with the speed as logged:
    gps_travel_m                double,             --   summed GPS chord and integrated speed, pooled per vehicle by `evpipe fit`
    gps_windows                 integer,            --   (table speed_calibration); 0 windows when the trip had none
    primary key (vehicle_id, trip_id)
);

-- Databases made before the GPS speed check's sums were kept: the columns are added empty. Such
-- trips (null) are left out of the vehicle's pooled scale and never rescaled by it: whether the
-- ingest already put them on their own scale is not recorded. A trip whose content changes is
-- ingested again and gets them; to refresh them all, ingest the logs into a new database.
alter table trips add column if not exists speed_scale double;
alter table trips add column if not exists gps_chord_m double;
alter table trips add column if not exists gps_travel_m double;
alter table trips add column if not exists gps_windows integer;
