-- Bookkeeping of ingestion: runs, files, cleaning events, quarantine.

-- ingestion_runs: one row per `evpipe ingest` run, updated after every published batch.
-- rows_in = rows_stored + rows_unchanged + rows_rejected (checked by sql/checks/).
create table if not exists ingestion_runs (
    run_id              bigint primary key,
    started_at          timestamptz not null,
    finished_at         timestamptz,
    status              varchar not null,       -- running | ok | partial (exit 3: files or trips quarantined, by this run or by an earlier one and unchanged since) | failed (exit 1: files in the folder, none readable by the --source) | interrupted
    source              varchar not null,       -- adapter: native, bmw-i3-tum, ...
    root                varchar not null,
    files_seen          integer default 0,
    files_ingested      integer default 0,
    files_unchanged     integer default 0,
    files_quarantined   integer default 0,
    trips_new           integer default 0,
    trips_replaced      integer default 0,
    trips_unchanged     integer default 0,
    trips_rejected      integer default 0,
    rows_in             bigint default 0,
    rows_stored         bigint default 0,
    rows_unchanged      bigint default 0,
    rows_rejected       bigint default 0,
    samples_repaired    bigint default 0
);

-- ingested_files: one row per file and run in which it was read (not for files skipped as unchanged).
create table if not exists ingested_files (
    run_id          bigint not null,
    source_file     varchar not null,
    file_digest     varchar,
    size_bytes      bigint,
    status          varchar not null,   -- ingested | quarantined
    rows_in         bigint,
    rows_stored     bigint,
    rows_unchanged  bigint,
    rows_rejected   bigint,
    trips_new       integer,
    trips_replaced  integer,
    trips_unchanged integer,
    trips_rejected  integer,
    message         varchar
);

-- source_files: the last seen state of every file (absolute path), for incremental ingestion.
-- status: ingested | unchanged | quarantined | removed (gone from the folder at run last_run_id; its trips stay).
create table if not exists source_files (
    source_file     varchar primary key,
    size_bytes      bigint,
    mtime_ns        bigint,
    file_digest     varchar,
    last_run_id     bigint,
    status          varchar
);

-- cleaning_events: every rule that dropped, repaired, nulled, filtered or flagged data.
-- Grain: one row per event a rule recorded for a trip in a run. (run_id, vehicle_id, trip_id, rule)
-- is not a key: a rule can record several events for one trip, told apart by detail (bad_row one
-- per kind of bad value: a speed that is not a number, a missing timestamp). Count rules with
-- count(distinct rule); n_samples is per event, and one sample can be in events of several rules.
-- For the trip's current content, join on trips.run_id (or use the view current_cleaning_events).
create table if not exists cleaning_events (
    run_id          bigint not null,
    vehicle_id      varchar,
    trip_id         varchar,
    source_file     varchar not null,
    rule            varchar not null,
    action          varchar not null,   -- dropped | repaired | nulled | filtered | flagged
    n_samples       bigint not null,
    detail          varchar
);

-- quarantine: files and trips that could not be stored, with the rule and the reason.
create table if not exists quarantine (
    run_id          bigint not null,
    source_file     varchar not null,
    vehicle_id      varchar,            -- null when the whole file was quarantined
    trip_id         varchar,
    rule            varchar not null,
    reason          varchar not null,
    n_rows          bigint,
    quarantined_at  timestamptz not null
);
