-- What the trips asset reports after a run: the whole table's size, distance and energy.
SELECT count(*) AS row_count,
       coalesce(sum(distance_km), 0) AS km,
       coalesce(sum(energy_kwh), 0) AS kwh
FROM trips;
