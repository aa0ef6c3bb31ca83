-- The rows of the previous run's predictions a rerun can reuse (pipelines.models.stage.
-- previous_predictions): the in-sample rows of the fit keys kept unchanged
-- (registered as _reused_keys: model, year, vehicle_id; NULL = all years / the fleet) and the
-- cross-validated rows of the all-years fleet fits of the models in _reused_cv (model). The rest of
-- the table is never read: in the 20-vehicle fleet it was 464 000 rows, 200 MiB in the stage's process.
-- In storage order, as a whole-table read gives it (the table has no key): the fits' sums over these
-- rows (accuracy) follow their order, and the semi-join alone does not keep it.
SELECT * FROM predictions
WHERE (
    method = 'in_sample'
    AND EXISTS (
        SELECT 1 FROM _reused_keys AS k
        WHERE k.model = predictions.model
          AND k.year IS NOT DISTINCT FROM predictions.year
          AND k.vehicle_id IS NOT DISTINCT FROM predictions.vehicle_id
    )
)
OR (
    method IN ('kfold', 'loto')
    AND year IS NULL
    AND vehicle_id IS NULL
    AND model IN (SELECT model FROM _reused_cv)
)
ORDER BY rowid
