-- What the segments asset reports after a run: the number of segments of each length.
SELECT segment_minutes, count(*) AS n
FROM segments
GROUP BY ALL
ORDER BY segment_minutes;
