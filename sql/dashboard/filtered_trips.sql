-- filtered_trips: the trips matching the analysis pages' filters, as a table macro the page queries select from.
-- Grain: one row per trip (vehicle_id, trip_id), every column of trips. Units as in the trips table.
-- Arguments, each null for no filter: vehicle_id; first and last day of the trip start, inclusive
-- (dates, start times in UTC); lower PKE bound [m/s^2] (exclusive) and upper PKE bound [m/s^2]
-- (inclusive): the style class, bounds from dashboards.analysis.style_pke_bounds.
-- A macro, not a view, because a view cannot take parameters: the queries pass their bound
-- parameters as its arguments (filtered_trips($1, $2, $3, $4, $5)), and DuckDB expands it in place,
-- so each query plans exactly as if the filter were written in it. A temp macro, created per
-- connection by dashboards.queries.common.session, because the database is attached READ_ONLY.
-- The argument names must differ from every column of trips: a macro argument shadows a column.
create or replace temp macro filtered_trips(only_vehicle_id, first_date, last_date, pke_above_mps2, pke_up_to_mps2) as table
select * from trips
where (only_vehicle_id is null or vehicle_id = only_vehicle_id)
  and (first_date is null or start_time >= cast(first_date as date))
  and (last_date is null or start_time < cast(last_date as date) + interval 1 day)
  and (pke_above_mps2 is null or pke_mps2 > pke_above_mps2)
  and (pke_up_to_mps2 is null or pke_mps2 <= pke_up_to_mps2)
