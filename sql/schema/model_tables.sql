-- Model outputs written by pipelines/models (another stage): screening, coefficients, predictions.
-- Columns follow docs/contracts.md §3 and ../shared/docs/model.md (fits per model, per year
-- (NULL = all years) and per vehicle (NULL = fleet-pooled); screening records every candidate with
-- its evidence and decision). The model code owns the rows; this file only fixes the shape.

CREATE TABLE IF NOT EXISTS screening (
    run_id           VARCHAR NOT NULL,
    model            VARCHAR NOT NULL,
    year             INTEGER,
    vehicle_id       VARCHAR,
    iteration        INTEGER NOT NULL,
    trip_id          VARCHAR NOT NULL,
    std_residual     DOUBLE,
    cooks_distance   DOUBLE,
    flagged          BOOLEAN NOT NULL,
    evidence         VARCHAR,
    decision         VARCHAR NOT NULL,
    reason           VARCHAR,
    decided_by       VARCHAR,
    recorded_at      TIMESTAMPTZ DEFAULT current_timestamp
);
COMMENT ON TABLE screening IS 'Outlier screening (paper section 3): one row per candidate trip per fit scope and iteration, with the evidence found and the decision. Nothing is deleted from trips: excluded trips stay, with their reason here.';
COMMENT ON COLUMN screening.run_id IS 'Pipeline run that made the fit';
COMMENT ON COLUMN screening.model IS 'macro, hybrid, micro_2min, micro_5min or micro_10min';
COMMENT ON COLUMN screening.year IS 'Calendar year of the fit; NULL = all years';
COMMENT ON COLUMN screening.vehicle_id IS 'Vehicle of the fit; NULL = fleet-pooled fit';
COMMENT ON COLUMN screening.iteration IS 'Screening round (0 = first fit), count';
COMMENT ON COLUMN screening.trip_id IS 'Candidate trip (trips.trip_id)';
COMMENT ON COLUMN screening.std_residual IS 'Standardized residual of the trip in this fit, dimensionless';
COMMENT ON COLUMN screening.cooks_distance IS 'Cook''s distance of the trip in this fit, dimensionless';
COMMENT ON COLUMN screening.flagged IS 'True when |std_residual| > 2 or cooks_distance > 1';
COMMENT ON COLUMN screening.evidence IS 'JSON: data-quality evidence found in the trip (lapses, GPS loss, jumps, spikes, dropped frames, integration error)';
COMMENT ON COLUMN screening.decision IS 'keep or exclude';
COMMENT ON COLUMN screening.reason IS 'Why the decision was taken (human-readable)';
COMMENT ON COLUMN screening.decided_by IS 'rule (the pipeline''s evidence rule) or analyst (a trip_notes decision)';
COMMENT ON COLUMN screening.recorded_at IS 'When the row was written, UTC';

CREATE TABLE IF NOT EXISTS coefficients (
    run_id            VARCHAR NOT NULL,
    model             VARCHAR NOT NULL,
    year              INTEGER,
    vehicle_id        VARCHAR,
    term              VARCHAR NOT NULL,
    b                 DOUBLE,
    se                DOUBLE,
    beta              DOUBLE,
    t_value           DOUBLE,
    p_value           DOUBLE,
    contribution_pct  DOUBLE,
    r2                DOUBLE,
    adj_r2            DOUBLE,
    n                 INTEGER,
    n_excluded        INTEGER,
    iterations        INTEGER,
    fitted_at         TIMESTAMPTZ DEFAULT current_timestamp
);
COMMENT ON TABLE coefficients IS 'OLS fits (paper Tables 1 and 2): one row per model, fit scope and term, after screening converged.';
COMMENT ON COLUMN coefficients.run_id IS 'Pipeline run that made the fit';
COMMENT ON COLUMN coefficients.model IS 'macro, hybrid, micro_2min, micro_5min or micro_10min';
COMMENT ON COLUMN coefficients.year IS 'Calendar year of the fit; NULL = all years';
COMMENT ON COLUMN coefficients.vehicle_id IS 'Vehicle of the fit; NULL = fleet-pooled';
COMMENT ON COLUMN coefficients.term IS 'constant, distance, aero, aux, kinetic, kinetic_pos, kinetic_neg, climb or descent';
COMMENT ON COLUMN coefficients.b IS 'Coefficient B, kWh per unit of the term (km, (km/h)^2*km, degC*h, (km/h)^2, m; constant: kWh)';
COMMENT ON COLUMN coefficients.se IS 'Standard error of B, same unit as b';
COMMENT ON COLUMN coefficients.beta IS 'Standardized beta B*sd(x)/sd(dE), dimensionless';
COMMENT ON COLUMN coefficients.t_value IS 'B / SE(B), dimensionless';
COMMENT ON COLUMN coefficients.p_value IS 'Two-sided p-value of B';
COMMENT ON COLUMN coefficients.contribution_pct IS 'Relative average contribution sum(B*x)/sum(dE), % (constant: n*B/sum dE)';
COMMENT ON COLUMN coefficients.r2 IS 'R^2 of the fit';
COMMENT ON COLUMN coefficients.adj_r2 IS 'Adjusted R^2 of the fit';
COMMENT ON COLUMN coefficients.n IS 'Observations (trips or segments) in the fit, count';
COMMENT ON COLUMN coefficients.n_excluded IS 'Observations excluded by screening, count';
COMMENT ON COLUMN coefficients.iterations IS 'Screening rounds until stable, count';
COMMENT ON COLUMN coefficients.fitted_at IS 'When the fit was written, UTC';

CREATE TABLE IF NOT EXISTS predictions (
    run_id            VARCHAR NOT NULL,
    model             VARCHAR NOT NULL,
    year              INTEGER,
    vehicle_id        VARCHAR,
    trip_id           VARCHAR NOT NULL,
    measured_kwh      DOUBLE,
    predicted_kwh     DOUBLE,
    pi_low_kwh        DOUBLE,
    pi_high_kwh       DOUBLE,
    rel_error         DOUBLE,
    in_fit            BOOLEAN,
    held_out          BOOLEAN,
    predicted_at      TIMESTAMPTZ DEFAULT current_timestamp
);
COMMENT ON TABLE predictions IS 'Trip energy predictions of each fit (micro models: sum of the trip''s segment predictions), with the 99 % prediction interval.';
COMMENT ON COLUMN predictions.run_id IS 'Pipeline run that made the prediction';
COMMENT ON COLUMN predictions.model IS 'macro, hybrid, micro_2min, micro_5min or micro_10min';
COMMENT ON COLUMN predictions.year IS 'Calendar year of the fit used; NULL = all years';
COMMENT ON COLUMN predictions.vehicle_id IS 'Vehicle of the fit used; NULL = fleet-pooled';
COMMENT ON COLUMN predictions.trip_id IS 'Predicted trip (trips.trip_id)';
COMMENT ON COLUMN predictions.measured_kwh IS 'Measured net energy of the trip (trips.energy_kwh), kWh';
COMMENT ON COLUMN predictions.predicted_kwh IS 'Predicted net energy, kWh';
COMMENT ON COLUMN predictions.pi_low_kwh IS 'Lower bound of the 99 % prediction interval, kWh';
COMMENT ON COLUMN predictions.pi_high_kwh IS 'Upper bound of the 99 % prediction interval, kWh';
COMMENT ON COLUMN predictions.rel_error IS '(measured - predicted) / measured, ratio';
COMMENT ON COLUMN predictions.in_fit IS 'True when the trip was used in the fit (not excluded, not held out)';
COMMENT ON COLUMN predictions.held_out IS 'True when the trip was held out of the fit (out-of-sample error)';
COMMENT ON COLUMN predictions.predicted_at IS 'When the row was written, UTC';
