-- samples: one row per cleaned sample of every current trip, with derived columns.
-- Grain: (vehicle_id, trip_id, sample_index). The bulk lives in immutable Parquet
-- files (one per trip content), Hive-partitioned as
-- <db>.samples/vehicle_id=<v>/month=<YYYY-MM>/<trip>__<hash>.parquet, written
-- before the database that lists them is published; the semi join keeps only
-- files of the trips' current content, so a file left by an interrupted run is
-- never seen. A filter on vehicle_id (or month) reads only those folders.
-- {samples_glob} is filled in by pipeline/store/db.py with the absolute glob and
-- {sample_columns} with pipeline.schema.SAMPLE_COLUMNS, content_hash and month.
-- Every file holds those columns with those types (sample_files.write_samples),
-- so the reader binds on the first file's footer alone: union_by_name would read
-- every footer each time the view is bound (every dashboard request and every
-- published batch), 0.5 s and a growing heap at 5 000 trips. A log's unknown
-- extra columns stay in its trip's file (trips.samples_file), outside this view.
create or replace view samples as
with files as (
    select {sample_columns} from read_parquet('{samples_glob}', hive_partitioning = true, hive_types_autocast = false)
),
final as (
    select f.* from files f
    semi join trips t using (vehicle_id, trip_id, content_hash)
)
select * from final
