-- What cleaning did to the current data: rules, samples touched, trips affected.
select rule, action, sum(n_samples) as samples, count(distinct vehicle_id || '/' || trip_id) as trips
from current_cleaning_events
group by all
order by samples desc, rule
