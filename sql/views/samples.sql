-- samples: one row per cleaned sample of every current trip, with derived columns.
-- Grain: (vehicle_id, trip_id, sample_index). The bulk lives in immutable Parquet
-- files (one per trip content), Hive-partitioned as
-- <db>.samples/vehicle_id=<v>/month=<YYYY-MM>/<trip>__<hash>.parquet, written
-- before the database that lists them is published; the semi join keeps only
-- files of the trips' current content, so a file left by an interrupted run is
-- never seen. A filter on vehicle_id (or month) reads only those folders.
-- {samples_glob} is filled in by pipeline/store/db.py with the absolute glob.
create or replace view samples as
with files as (
    select * from read_parquet('{samples_glob}', union_by_name = true, hive_partitioning = true, hive_types_autocast = false)
),
final as (
    select f.* from files f
    semi join trips t using (vehicle_id, trip_id, content_hash)
)
select * from final
