-- The model stage's tables (pipelines/models via pipelines/model_stage.py): screening, fits,
-- coefficients, predictions, accuracy. Each run replaces their rows in one transaction
-- (DELETE then INSERT BY NAME); the columns here are exactly the DataFrames pipelines.models.fit_all
-- returns, and tests/test_model_tables.py fails if the two drift apart.
-- Scope columns everywhere: model (macro, hybrid, micro_2min, micro_5min, micro_10min), year (NULL =
-- all years), vehicle_id (NULL = fleet-pooled). Provenance everywhere: fingerprint, data_start,
-- data_end, run_id, code_version, models_version.

CREATE TABLE IF NOT EXISTS screening (
    trip_id         VARCHAR NOT NULL,
    iteration       BIGINT NOT NULL,
    candidate       BOOLEAN,
    rule            VARCHAR,
    std_resid       DOUBLE,
    cooks_d         DOUBLE,
    evidence        VARCHAR,
    evidence_json   VARCHAR,
    decision        VARCHAR NOT NULL,
    decided_by      VARCHAR,
    reason          VARCHAR,
    model           VARCHAR NOT NULL,
    year            BIGINT,
    vehicle_id      VARCHAR,
    fingerprint     VARCHAR,
    data_start      VARCHAR,
    data_end        VARCHAR,
    run_id          VARCHAR,
    code_version    VARCHAR,
    models_version  VARCHAR
);
COMMENT ON TABLE screening IS 'Outlier screening (paper section 3): every candidate of every fit (|standardized residual| > 2 or Cook''s distance > 1) per iteration, the evidence found in its own data, the decision and its reason. Trips are never deleted: excluded trips stay in trips, with their reason here.';
COMMENT ON COLUMN screening.trip_id IS 'Candidate trip (trips.trip_id)';
COMMENT ON COLUMN screening.iteration IS 'Screening round of the fit-screen-refit loop (1 = first fit), count';
COMMENT ON COLUMN screening.candidate IS 'True when the statistical rule flagged the trip in this round';
COMMENT ON COLUMN screening.rule IS 'Which rule flagged it: std_resid, cooks_d, both, or analyst';
COMMENT ON COLUMN screening.std_resid IS 'Standardized residual of the trip (micro: of its summed segments), dimensionless';
COMMENT ON COLUMN screening.cooks_d IS 'Cook''s distance of the trip (micro: largest of its segments), dimensionless';
COMMENT ON COLUMN screening.evidence IS 'Data-quality evidence found in the trip, human-readable (lapses, GPS loss, jumps, speed spikes, dropped frames, integration error)';
COMMENT ON COLUMN screening.evidence_json IS 'The same evidence as JSON, with the measured values';
COMMENT ON COLUMN screening.decision IS 'exclude or keep';
COMMENT ON COLUMN screening.decided_by IS 'evidence (the pipeline''s rule on the trip''s own data) or analyst (expectations/screening_decisions.toml)';
COMMENT ON COLUMN screening.reason IS 'Why the decision was taken';
COMMENT ON COLUMN screening.model IS 'Model of the fit';
COMMENT ON COLUMN screening.year IS 'Calendar year of the fit; NULL = all years';
COMMENT ON COLUMN screening.vehicle_id IS 'Vehicle of the fit; NULL = fleet-pooled';
COMMENT ON COLUMN screening.fingerprint IS 'Content fingerprint of the fit''s inputs (rows, decisions, rules)';
COMMENT ON COLUMN screening.data_start IS 'First local day of the fit''s data, YYYY-MM-DD';
COMMENT ON COLUMN screening.data_end IS 'Last local day of the fit''s data, YYYY-MM-DD';
COMMENT ON COLUMN screening.run_id IS 'Dagster run that wrote the row';
COMMENT ON COLUMN screening.code_version IS 'ev-energy version';
COMMENT ON COLUMN screening.models_version IS 'Version of the model definitions';

CREATE TABLE IF NOT EXISTS fits (
    model               VARCHAR NOT NULL,
    year                BIGINT,
    vehicle_id          VARCHAR,
    status              VARCHAR NOT NULL,
    why                 VARCHAR,
    n                   BIGINT,
    n_trips             BIGINT,
    adj_r2              DOUBLE,
    r2                  DOUBLE,
    sigma2              DOUBLE,
    df                  DOUBLE,
    df_resid            DOUBLE,
    within_trip_rho     DOUBLE,
    trip_var_json       VARCHAR,
    var_model_json      VARCHAR,
    cov_type            VARCHAR,
    params_json         VARCHAR,
    cov_json            VARCHAR,
    cov_classical_json  VARCHAR,
    se_json             VARCHAR,
    se_hc3_json         VARCHAR,
    se_cluster_json     VARCHAR,
    vif_json            VARCHAR,
    input_ranges_json   VARCHAR,
    dropped_terms       VARCHAR,
    n_excluded          BIGINT,
    fingerprint         VARCHAR,
    data_start          VARCHAR,
    data_end            VARCHAR,
    run_id              VARCHAR,
    code_version        VARCHAR,
    models_version      VARCHAR
);
-- A warehouse made before this column existed gets it here (every run rewrites the whole table).
ALTER TABLE fits ADD COLUMN IF NOT EXISTS var_model_json VARCHAR;
COMMENT ON TABLE fits IS 'One OLS fit per model, year (NULL = all years) and vehicle (NULL = fleet), after screening, with everything a prediction needs: coefficients, their covariance, residual variance, degrees of freedom, the within-trip error correlation of micro fits, and the range of every input seen.';
COMMENT ON COLUMN fits.model IS 'macro, hybrid, micro_2min, micro_5min or micro_10min';
COMMENT ON COLUMN fits.year IS 'Calendar year of the fit; NULL = all years';
COMMENT ON COLUMN fits.vehicle_id IS 'Vehicle of the fit; NULL = fleet-pooled';
COMMENT ON COLUMN fits.status IS 'ok, unsound (fewer than five trips per parameter: published but marked) or not_estimable (nothing published)';
COMMENT ON COLUMN fits.why IS 'Why the fit is marked or missing';
COMMENT ON COLUMN fits.n IS 'Observations fitted (trips; segments for micro models), count';
COMMENT ON COLUMN fits.n_trips IS 'Trips fitted, count';
COMMENT ON COLUMN fits.adj_r2 IS 'Adjusted R^2';
COMMENT ON COLUMN fits.r2 IS 'R^2';
COMMENT ON COLUMN fits.sigma2 IS 'Residual variance, kWh^2';
COMMENT ON COLUMN fits.df IS 'Degrees of freedom used for prediction intervals (micro: trip clusters - 1)';
COMMENT ON COLUMN fits.df_resid IS 'Residual degrees of freedom of the OLS fit';
COMMENT ON COLUMN fits.within_trip_rho IS 'Correlation of segment errors within a trip (micro), used to widen trip intervals; 0 for trip models';
COMMENT ON COLUMN fits.trip_var_json IS 'JSON: per-trip error variance model of micro fits (sum of segment errors), used by screening';
COMMENT ON COLUMN fits.var_model_json IS 'JSON: variance of a whole trip''s error, kWh^2 = constant + distance_km*km + duration_h*h + aux*(degC*h), fitted on this fit''s residuals; the prediction intervals use it';
COMMENT ON COLUMN fits.cov_type IS 'Covariance used for prediction: nonrobust, or cluster (by trip) for micro fits';
COMMENT ON COLUMN fits.params_json IS 'JSON {term: B}, kWh per unit of the term';
COMMENT ON COLUMN fits.cov_json IS 'JSON covariance matrix of B used for prediction, terms in params_json order';
COMMENT ON COLUMN fits.cov_classical_json IS 'JSON classical (nonrobust) covariance matrix of B';
COMMENT ON COLUMN fits.se_json IS 'JSON classical standard errors per term';
COMMENT ON COLUMN fits.se_hc3_json IS 'JSON heteroskedasticity-robust (HC3) standard errors per term';
COMMENT ON COLUMN fits.se_cluster_json IS 'JSON trip-clustered standard errors per term (micro fits)';
COMMENT ON COLUMN fits.vif_json IS 'JSON variance inflation factor per term (distance and aero are near-collinear)';
COMMENT ON COLUMN fits.input_ranges_json IS 'JSON {input: [min, max]} seen in the fit: predictions outside it are extrapolations';
COMMENT ON COLUMN fits.dropped_terms IS 'Terms that could not be estimated (no variation), comma-separated';
COMMENT ON COLUMN fits.n_excluded IS 'Trips excluded by screening, count';
COMMENT ON COLUMN fits.fingerprint IS 'Content fingerprint of the inputs: an unchanged fingerprint reuses the fit';
COMMENT ON COLUMN fits.data_start IS 'First local day of the fit''s data';
COMMENT ON COLUMN fits.data_end IS 'Last local day of the fit''s data';
COMMENT ON COLUMN fits.run_id IS 'Dagster run that made the fit';
COMMENT ON COLUMN fits.code_version IS 'ev-energy version';
COMMENT ON COLUMN fits.models_version IS 'Version of the model definitions';

CREATE TABLE IF NOT EXISTS coefficients (
    model             VARCHAR NOT NULL,
    year              BIGINT,
    vehicle_id        VARCHAR,
    term              VARCHAR NOT NULL,
    term_status       VARCHAR,
    b                 DOUBLE,
    se                DOUBLE,
    se_hc3            DOUBLE,
    se_cluster        DOUBLE,
    beta              DOUBLE,
    p_value           DOUBLE,
    p_value_cluster   DOUBLE,
    contribution_pct  DOUBLE,
    vif               DOUBLE,
    adj_r2            DOUBLE,
    n                 BIGINT,
    n_trips           BIGINT,
    status            VARCHAR,
    why               VARCHAR,
    fingerprint       VARCHAR,
    data_start        VARCHAR,
    data_end          VARCHAR,
    run_id            VARCHAR,
    code_version      VARCHAR,
    models_version    VARCHAR,
    n_terms           BIGINT,
    n_terms_model     BIGINT
);
-- A warehouse made before this column existed gets it here (every run rewrites the whole table).
ALTER TABLE coefficients ADD COLUMN IF NOT EXISTS p_value_cluster DOUBLE;
COMMENT ON TABLE coefficients IS 'The published coefficient tables (paper Tables 1 and 2): per model, year and vehicle, n and adjusted R^2, and per term B, SE, standardized beta, p-value and relative average contribution.';
COMMENT ON COLUMN coefficients.model IS 'macro, hybrid, micro_2min, micro_5min or micro_10min';
COMMENT ON COLUMN coefficients.year IS 'Calendar year of the fit; NULL = all years';
COMMENT ON COLUMN coefficients.vehicle_id IS 'Vehicle of the fit; NULL = fleet-pooled';
COMMENT ON COLUMN coefficients.term IS 'constant, distance, aero, aux, kinetic, kinetic_pos, kinetic_neg, climb or descent';
COMMENT ON COLUMN coefficients.term_status IS 'estimated, or why the term is missing';
COMMENT ON COLUMN coefficients.b IS 'Coefficient B in kWh per unit of the term: distance km, aero (km/h)^2*km, aux degC*h, kinetic (km/h)^2, climb/descent m; constant kWh per trip (micro: per segment)';
COMMENT ON COLUMN coefficients.se IS 'Classical standard error of B, unit of b';
COMMENT ON COLUMN coefficients.se_hc3 IS 'Heteroskedasticity-robust (HC3) standard error of B, unit of b';
COMMENT ON COLUMN coefficients.se_cluster IS 'Trip-clustered standard error of B (micro fits), unit of b';
COMMENT ON COLUMN coefficients.beta IS 'Standardized beta B*sd(x)/sd(dE), dimensionless';
COMMENT ON COLUMN coefficients.p_value IS 'Two-sided p-value of B (classical)';
COMMENT ON COLUMN coefficients.p_value_cluster IS 'Two-sided p-value of B from the trip-clustered SE, t with trips - 1 df (micro fits; the paper-layout tables show it for micro)';
COMMENT ON COLUMN coefficients.contribution_pct IS 'Relative average contribution sum(B*x)/sum(dE), % (constant: n*B/sum dE)';
COMMENT ON COLUMN coefficients.vif IS 'Variance inflation factor of the term, dimensionless';
COMMENT ON COLUMN coefficients.adj_r2 IS 'Adjusted R^2 of the fit';
COMMENT ON COLUMN coefficients.n IS 'Observations in the fit (trips; segments for micro), count';
COMMENT ON COLUMN coefficients.n_trips IS 'Trips in the fit, count';
COMMENT ON COLUMN coefficients.status IS 'ok, unsound (marked: too few trips per parameter) or not_estimable';
COMMENT ON COLUMN coefficients.why IS 'Why the fit is marked or missing';
COMMENT ON COLUMN coefficients.fingerprint IS 'Content fingerprint of the fit''s inputs';
COMMENT ON COLUMN coefficients.data_start IS 'First local day of the fit''s data';
COMMENT ON COLUMN coefficients.data_end IS 'Last local day of the fit''s data';
COMMENT ON COLUMN coefficients.run_id IS 'Dagster run that made the fit';
COMMENT ON COLUMN coefficients.code_version IS 'ev-energy version';
COMMENT ON COLUMN coefficients.models_version IS 'Version of the model definitions';
COMMENT ON COLUMN coefficients.n_terms IS 'Terms estimated in this fit, count';
COMMENT ON COLUMN coefficients.n_terms_model IS 'Terms the model defines, count';

CREATE TABLE IF NOT EXISTS predictions (
    trip_id         VARCHAR NOT NULL,
    n_segments      BIGINT,
    predicted       DOUBLE,
    se_mean         DOUBLE,
    se_pred         DOUBLE,
    lower           DOUBLE,
    upper           DOUBLE,
    extrapolated    BOOLEAN,
    measured_kwh    DOUBLE,
    rel_error       DOUBLE,
    model           VARCHAR NOT NULL,
    year            BIGINT,
    vehicle_id      VARCHAR,
    method          VARCHAR NOT NULL,
    fold            BIGINT,
    level           DOUBLE,
    df              DOUBLE,
    fingerprint     VARCHAR,
    data_start      VARCHAR,
    data_end        VARCHAR,
    run_id          VARCHAR,
    code_version    VARCHAR,
    models_version  VARCHAR,
    excluded        BOOLEAN
);
COMMENT ON TABLE predictions IS 'Per trip and model: predicted battery energy, its prediction interval and the relative error, with the fit it comes from (method in_sample, year_ahead or kfold).';
COMMENT ON COLUMN predictions.trip_id IS 'Trip predicted (trips.trip_id)';
COMMENT ON COLUMN predictions.n_segments IS 'Segments summed for a micro prediction; 1 for trip models';
COMMENT ON COLUMN predictions.predicted IS 'Predicted net battery energy, kWh';
COMMENT ON COLUMN predictions.se_mean IS 'Standard error of the mean prediction, kWh';
COMMENT ON COLUMN predictions.se_pred IS 'Standard error of a new observation (micro: with within-trip error correlation), kWh';
COMMENT ON COLUMN predictions.lower IS 'Lower bound of the prediction interval at level, kWh';
COMMENT ON COLUMN predictions.upper IS 'Upper bound of the prediction interval at level, kWh';
COMMENT ON COLUMN predictions.extrapolated IS 'True when an input lies outside the range the fit saw';
COMMENT ON COLUMN predictions.measured_kwh IS 'Measured net battery energy (trips.energy_kwh), kWh';
COMMENT ON COLUMN predictions.rel_error IS 'Relative error (measured - predicted)/measured, fraction';
COMMENT ON COLUMN predictions.model IS 'Model of the fit used';
COMMENT ON COLUMN predictions.year IS 'Year of the fit used; NULL = all years';
COMMENT ON COLUMN predictions.vehicle_id IS 'Vehicle of the fit used; NULL = fleet';
COMMENT ON COLUMN predictions.method IS 'in_sample (the trip''s own fit), year_ahead (fit on year y, trip in y+1), year_back (fit on y, trip in y-1), kfold (cross-validation, folds blocked by week) or loto (leave one trip out)';
COMMENT ON COLUMN predictions.fold IS 'Cross-validation fold (kfold only)';
COMMENT ON COLUMN predictions.level IS 'Coverage of the interval, e.g. 0.99';
COMMENT ON COLUMN predictions.df IS 'Degrees of freedom of the t quantile used';
COMMENT ON COLUMN predictions.fingerprint IS 'Fingerprint of the fit used';
COMMENT ON COLUMN predictions.data_start IS 'First local day of the fit''s data';
COMMENT ON COLUMN predictions.data_end IS 'Last local day of the fit''s data';
COMMENT ON COLUMN predictions.run_id IS 'Dagster run that wrote the row';
COMMENT ON COLUMN predictions.code_version IS 'ev-energy version';
COMMENT ON COLUMN predictions.models_version IS 'Version of the model definitions';
COMMENT ON COLUMN predictions.excluded IS 'True when screening excluded the trip from its fit';

CREATE TABLE IF NOT EXISTS accuracy (
    model           VARCHAR NOT NULL,
    method          VARCHAR NOT NULL,
    subset          VARCHAR NOT NULL,
    n_test          BIGINT,
    n               BIGINT,
    mape_pct        DOUBLE,
    wape_pct        DOUBLE,
    median_ape_pct  DOUBLE,
    bias_pct        DOUBLE,
    mae_kwh         DOUBLE,
    rmse_kwh        DOUBLE,
    coverage_90     DOUBLE,
    coverage_95     DOUBLE,
    coverage_99     DOUBLE,
    data_start      VARCHAR,
    data_end        VARCHAR,
    run_id          VARCHAR,
    code_version    VARCHAR,
    models_version  VARCHAR
);
-- A warehouse made before these columns existed gets them here (every run rewrites the whole table).
ALTER TABLE accuracy ADD COLUMN IF NOT EXISTS subset VARCHAR;
ALTER TABLE accuracy ADD COLUMN IF NOT EXISTS n_test BIGINT;
ALTER TABLE accuracy ADD COLUMN IF NOT EXISTS wape_pct DOUBLE;
COMMENT ON TABLE accuracy IS 'Prediction accuracy per model, method (in_sample, year_ahead, year_back, kfold, loto) and subset of trips, fleet fits: beyond the paper, which judged its models on the data it fitted. Out-of-sample methods score one residual-blind test set per method, the same for every model; each training set is screened on its own.';
COMMENT ON COLUMN accuracy.model IS 'Model';
COMMENT ON COLUMN accuracy.method IS 'in_sample (each model''s own screened trips), year_ahead (fit on y, predict y+1), year_back (fit on y+1, predict y), kfold (folds blocked by calendar week) or loto (leave one trip out, fits of fewer than 100 trips)';
COMMENT ON COLUMN accuracy.subset IS 'Trips scored: all, energy < 1 kWh / 1-2.5 / 2.5-5 / > 5 kWh (measured trip energy), or T < 5 / 5-15 / 15-25 / >= 25 degC (mean ambient temperature)';
COMMENT ON COLUMN accuracy.n_test IS 'Trips in the method''s test set within the subset (the same for every model), count';
COMMENT ON COLUMN accuracy.n IS 'Trips scored, count (below n_test when the model could not predict some)';
COMMENT ON COLUMN accuracy.mape_pct IS 'Mean absolute percentage error over trips of at least 0.05 kWh, %';
COMMENT ON COLUMN accuracy.wape_pct IS 'Weighted absolute percentage error sum(|measured - predicted|)/sum(|measured|), every trip, %';
COMMENT ON COLUMN accuracy.median_ape_pct IS 'Median absolute percentage error, %';
COMMENT ON COLUMN accuracy.bias_pct IS 'Mean relative error (measured - predicted)/measured, %';
COMMENT ON COLUMN accuracy.mae_kwh IS 'Mean absolute error, kWh';
COMMENT ON COLUMN accuracy.rmse_kwh IS 'Root mean square error, kWh';
COMMENT ON COLUMN accuracy.coverage_90 IS 'Share of trips inside their 90 % prediction interval';
COMMENT ON COLUMN accuracy.coverage_95 IS 'Share of trips inside their 95 % prediction interval';
COMMENT ON COLUMN accuracy.coverage_99 IS 'Share of trips inside their 99 % prediction interval';
COMMENT ON COLUMN accuracy.data_start IS 'First local day scored';
COMMENT ON COLUMN accuracy.data_end IS 'Last local day scored';
COMMENT ON COLUMN accuracy.run_id IS 'Dagster run that wrote the row';
COMMENT ON COLUMN accuracy.code_version IS 'ev-energy version';
COMMENT ON COLUMN accuracy.models_version IS 'Version of the model definitions';
