-- trip_dates: the first and last day a trip of the fleet starts on (UTC dates; nulls without trips).
-- The date filters open their calendar on the first (a calendar opening on today's month showed
-- a fleet logged months ago as nothing to pick).
select cast(min(start_time) as date) as first_day, cast(max(start_time) as date) as last_day
from trips
