"""Reproducible outlier screening (paper section 3): flag, look for evidence, decide, refit, repeat.

After each fit, trips with |standardised residual| > 2 or Cook's distance > 1 are *candidates*. A
candidate is excluded only when its own data gives a reason (long time lapses, GPS loss, position
jumps, speed spikes, dropped frames, energy that does not integrate) or when an analyst's recorded
decision says so; an analyst's ``keep`` overrides the evidence. Then the model is refitted on the rest,
until no new trip is excluded. Flagged is not excluded: a mountain drive or a heavily loaded car has a
large residual but clean data and stays. One defect excludes a trip even unflagged: a time lapse of a
minute or more (``severe_lapse_s``), because energy and distance then go missing together and the residual
cannot show it (beyond the paper; the simulator's rejected trips look like that). Every candidate goes to the ``screening`` table with its evidence,
the decision and the reason.
"""

from __future__ import annotations

import json
import tomllib
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from pipelines.models.fit import FitResult, fit_ols
from pipelines.models.terms import is_micro

# The trip columns whose values a candidate's ``evidence_json`` reports, in that order.
EVIDENCE_VALUE_COLUMNS: tuple[str, ...] = (
    "lapse_count",
    "longest_lapse_s",
    "gps_loss_s",
    "position_jumps",
    "speed_spikes",
    "dropped_frames",
    "energy_kwh",
    "traction_kwh",
    "regen_kwh",
    "soc_start_pct",
    "soc_end_pct",
)
# Every trips column screening weighs: the values above and what qualifies them (per-second rates,
# GPS speed only, lapse fragments, each vehicle's SOC capacity). trip_evidence reads nothing else, and
# the fit fingerprint hashes exactly these, so no evidence can change without a refit.
EVIDENCE_COLUMNS: tuple[str, ...] = (
    *EVIDENCE_VALUE_COLUMNS,
    "duration_h",
    "speed_source",
    "split_by_lapse",  # proposed trips column (not yet in docs/contracts.md), see trip_evidence
    "vehicle_id",
)


@dataclass(frozen=True)
class ScreeningRules:
    """Thresholds of the candidate rule and of what counts as data-quality evidence.

    The evidence thresholds are deliberately above what a normal trip shows: the paper found that 70-85 %
    of trips have some lapse > 3 s without systematic effect, so a single short lapse is not a reason.
    """

    resid_threshold: float = 2.0
    cooks_threshold: float = 1.0
    max_longest_lapse_s: float = 30.0  # one lapse longer than this can hide real energy flow
    # A lapse this long makes the trip's energy unreliable whatever its residual: energy and distance
    # go missing together, so the residual rule cannot see it. Excluded without being a candidate
    # (beyond the paper; None = off).
    severe_lapse_s: float | None = 60.0
    max_lapse_count: int = 20
    max_gps_loss_s: float = 60.0
    # GPS defects (loss, jumps, spikes) corrupt the regressors only where speed and distance come from
    # GPS; with CAN speed they are evidence only for trips whose speed_source is "gps".
    gps_evidence_only_for_gps_speed: bool = True
    max_position_jumps: int = 0
    max_speed_spikes: int = 0
    max_dropped_frames_per_s: float = 5.0  # of ~760 EV-CAN frames/s on a Leaf
    energy_balance_tol_kwh: float = 0.02  # |energy − (traction − regen)|
    # Energy per 100 % SOC for the SOC cross-check: "auto" = the vehicle's median over its trips (packs
    # differ and fade), a number = fixed, None = no SOC check.
    soc_capacity_kwh: float | str | None = "auto"
    soc_min_drop_pct: float = 5.0  # trips used to calibrate "auto"
    soc_tol_kwh: float = 1.0  # SOC is coarse (1 % ≈ 0.2 kWh) and the pack has internal losses
    soc_tol_rel: float = 0.25
    max_iterations: int = 10


def trip_evidence(trips: pd.DataFrame, rules: ScreeningRules) -> pd.DataFrame:
    """Data-quality evidence per trip, from the quality columns of ``trips``.

    Returns a frame indexed by ``trip_id`` with ``evidence`` (comma-separated reason codes, "" if none),
    ``evidence_json`` (the values looked at), ``unreliable`` (any reason found) and ``severe`` (a defect
    that excludes the trip even when the fit does not flag it: a lapse of ``severe_lapse_s`` or more). Missing columns are
    treated as no evidence: a source that cannot see a defect gives no reason to exclude for it.
    """
    # Only the listed columns: what is read here is what the fingerprint hashes (EVIDENCE_COLUMNS).
    trips = trips[["trip_id", *(c for c in EVIDENCE_COLUMNS if c in trips.columns)]]

    def col(name: str, default: float = 0.0) -> pd.Series:
        if name not in trips:
            return pd.Series(default, index=trips.index, dtype=float)
        return pd.to_numeric(trips[name], errors="coerce").astype(float)

    duration_s = (col("duration_h") * 3600.0).clip(lower=1.0)
    energy = col("energy_kwh", np.nan)
    gps_speed = pd.Series(True, index=trips.index)
    if rules.gps_evidence_only_for_gps_speed and "speed_source" in trips:
        gps_speed = trips["speed_source"].astype("string").fillna("gps").ne("can").astype(bool)
    reasons: dict[str, pd.Series] = {
        "time_lapse": (col("longest_lapse_s") > rules.max_longest_lapse_s)
        | (col("lapse_count") > rules.max_lapse_count),
        "gps_loss": (col("gps_loss_s") > rules.max_gps_loss_s) & gps_speed,
        "position_jump": (col("position_jumps") > rules.max_position_jumps) & gps_speed,
        "speed_spike": (col("speed_spikes") > rules.max_speed_spikes) & gps_speed,
        "dropped_frames": col("dropped_frames") / duration_s > rules.max_dropped_frames_per_s,
        "energy_not_finite": ~np.isfinite(energy),
        # Proposed trips column (not yet in docs/contracts.md): the trip starts or ends at a logger
        # lapse while driving, so it is a fragment of a longer trip and its energy/distance are partial.
        "split_by_lapse": col("split_by_lapse") > 0,
    }
    if {"traction_kwh", "regen_kwh"} <= set(trips.columns):
        balance = energy - (col("traction_kwh", np.nan) - col("regen_kwh", np.nan))
        reasons["energy_balance"] = balance.abs() > rules.energy_balance_tol_kwh
    if rules.soc_capacity_kwh is not None and {"soc_start_pct", "soc_end_pct"} <= set(trips.columns):
        drop = (col("soc_start_pct", np.nan) - col("soc_end_pct", np.nan)) / 100.0
        capacity = _soc_capacity(trips, energy, drop, rules)
        soc_kwh = drop * capacity
        tol = np.maximum(rules.soc_tol_kwh, rules.soc_tol_rel * soc_kwh.abs())
        reasons["energy_vs_soc"] = ((energy - soc_kwh).abs() > tol).fillna(False)
    flags = pd.DataFrame({k: v.fillna(False).astype(bool) for k, v in reasons.items()})
    evidence = flags.apply(lambda r: ",".join(k for k, v in r.items() if v), axis=1)
    looked = [c for c in EVIDENCE_VALUE_COLUMNS if c in trips]
    values = trips[looked].astype(float).round(6)
    ev_json = [
        json.dumps({k: (None if pd.isna(v) else v) for k, v in row.items()})
        for row in values.to_dict("records")
    ]
    severe = pd.Series(False, index=trips.index)
    if rules.severe_lapse_s is not None:
        severe = (col("longest_lapse_s") >= rules.severe_lapse_s).fillna(False)
    severe = severe | flags["split_by_lapse"]
    out = pd.DataFrame(
        {
            "evidence": evidence.to_numpy(),
            "evidence_json": ev_json,
            "unreliable": flags.any(axis=1).to_numpy(),
            "severe": severe.to_numpy(bool),
        },
        index=trips["trip_id"].to_numpy(),
    )
    out.index.name = "trip_id"
    return out


def _soc_capacity(
    trips: pd.DataFrame, energy: pd.Series, drop: pd.Series, rules: ScreeningRules
) -> pd.Series:
    """Energy per unit SOC per trip: fixed, or each vehicle's median energy/SOC-drop (robust to outliers)."""
    if rules.soc_capacity_kwh != "auto":
        return pd.Series(float(rules.soc_capacity_kwh), index=trips.index)
    ratio = (energy / drop).where(drop * 100.0 >= rules.soc_min_drop_pct)
    vehicle = trips["vehicle_id"] if "vehicle_id" in trips else pd.Series("", index=trips.index)
    return ratio.groupby(vehicle).transform("median")


# --- analyst decisions -------------------------------------------------------------------------------

DECISION_COLUMNS = ["trip_id", "action", "reason", "analyst", "date"]


def load_decisions(path: str | Path | None) -> pd.DataFrame:
    """Read ``expectations/screening_decisions.toml`` (``[[decision]]`` tables) into a DataFrame.

    Each decision: ``trip_id``, ``action`` (``exclude`` or ``keep``), ``reason``, ``analyst``, ``date``.
    A missing file means no decisions. The last decision for a trip wins (the file is append-only history).
    """
    if path is None or not Path(path).exists():
        return pd.DataFrame(columns=DECISION_COLUMNS)
    with open(path, "rb") as fh:
        data = tomllib.load(fh)
    return decisions_frame(data.get("decision", []))


def decisions_frame(decisions: list[dict] | pd.DataFrame | None) -> pd.DataFrame:
    """Validate and normalise analyst decisions (list of dicts or a DataFrame)."""
    if decisions is None:
        return pd.DataFrame(columns=DECISION_COLUMNS)
    frame = decisions.copy() if isinstance(decisions, pd.DataFrame) else pd.DataFrame(list(decisions))
    if frame.empty:
        return pd.DataFrame(columns=DECISION_COLUMNS)
    for c in DECISION_COLUMNS:
        if c not in frame:
            frame[c] = None
    bad = ~frame["action"].isin(["exclude", "keep"])
    if bad.any():
        raise ValueError(
            f"screening decisions: action must be 'exclude' or 'keep': {frame.loc[bad, 'trip_id'].tolist()}"
        )
    if frame["reason"].isna().any() or (frame["reason"].astype(str).str.strip() == "").any():
        raise ValueError("screening decisions: every decision needs a reason")
    frame["date"] = frame["date"].astype(str)
    return frame[DECISION_COLUMNS].drop_duplicates("trip_id", keep="last").reset_index(drop=True)


# --- the screening loop -------------------------------------------------------------------------------


def trip_diagnostics(fit: FitResult, rows: pd.DataFrame) -> pd.DataFrame:
    """Per-trip standardised residual and Cook's distance of a fit.

    Trip models: internally studentised residual and Cook's distance of the trip's row. Micro models: the
    trip's summed segment residual over its standard deviation (the fit's trip variance function), and the largest
    Cook's distance among its segments (a segment model judges whole trips: evidence is per trip).
    """
    trip_id = rows.loc[fit.resid.index, "trip_id"].to_numpy()
    if not is_micro(fit.model):
        return pd.DataFrame(
            {"std_resid": fit.std_resid.to_numpy(), "cooks_d": fit.cooks.to_numpy()}, index=trip_id
        )
    frame = pd.DataFrame({"e": fit.resid.to_numpy(), "c": fit.cooks.to_numpy(), "t": trip_id})
    g = frame.groupby("t", sort=False)
    k = g.size().astype(float)
    tv = fit.trip_var or {"tau2": 0.0, "per_segment": fit.sigma2, "pair": fit.sigma2 * fit.within_trip_rho}
    sd = np.sqrt(tv["tau2"] + tv["per_segment"] * k + tv["pair"] * k * (k - 1.0))
    return pd.DataFrame({"std_resid": g["e"].sum() / sd, "cooks_d": g["c"].max()})


def screen_and_fit(
    model: str,
    rows: pd.DataFrame,
    evidence: pd.DataFrame,
    decisions: pd.DataFrame,
    rules: ScreeningRules | None = None,
) -> tuple[FitResult, set[str], pd.DataFrame]:
    """Fit, screen candidates, refit without the excluded trips, until nothing changes.

    Args:
        rows: the fit's rows (trips, or segments of one duration) with ``trip_id`` and ``energy_kwh``.
        evidence: :func:`trip_evidence` for (at least) these trips.
        decisions: analyst decisions (:func:`decisions_frame`).

    Returns:
        The final fit, the excluded trip ids, and one screening record per candidate per iteration (plus
        one per analyst exclusion of a trip that was never a candidate). Exclusion is monotone, so the
        loop ends; it stops after ``rules.max_iterations`` regardless (recorded as ``not converged``).
    """
    rules = rules or ScreeningRules()
    trips_here = pd.unique(rows["trip_id"])
    analyst = decisions.set_index("trip_id") if len(decisions) else pd.DataFrame(columns=DECISION_COLUMNS[1:])
    analyst = analyst[analyst.index.isin(trips_here)]
    excluded = set(analyst.index[analyst["action"] == "exclude"])
    records: list[dict] = []
    kept_by_analyst = set(analyst.index[analyst["action"] == "keep"])
    severe = evidence.index[evidence["severe"].astype(bool)] if "severe" in evidence else []
    for trip_id in sorted(set(severe) & set(trips_here) - excluded - kept_by_analyst):
        ev = evidence.loc[trip_id]
        excluded.add(trip_id)
        records.append(
            {
                "trip_id": trip_id,
                "iteration": 0,
                "candidate": False,
                "rule": "severe_evidence",
                "std_resid": np.nan,
                "cooks_d": np.nan,
                "evidence": ev["evidence"],
                "evidence_json": ev["evidence_json"],
                "decision": "exclude",
                "decided_by": "rule",
                "reason": f"unreliable data, excluded without a residual test: {ev['evidence']}",
            }
        )
    candidates_ever: set[str] = set()
    fit = None
    for iteration in range(1, rules.max_iterations + 1):
        fit = fit_ols(model, rows[~rows["trip_id"].isin(excluded)])
        if fit.status == "not_estimable":
            break
        diag = trip_diagnostics(fit, rows)
        flagged = diag[
            (diag["std_resid"].abs() > rules.resid_threshold) | (diag["cooks_d"] > rules.cooks_threshold)
        ]
        new: set[str] = set()
        for trip_id, d in flagged.iterrows():
            candidates_ever.add(trip_id)
            ev = evidence.loc[trip_id] if trip_id in evidence.index else None
            ev_codes = "" if ev is None else ev["evidence"]
            rule = "+".join(
                n
                for n, hit in (
                    ("std_resid", abs(d["std_resid"]) > rules.resid_threshold),
                    ("cooks_d", d["cooks_d"] > rules.cooks_threshold),
                )
                if hit
            )
            if trip_id in analyst.index:
                a = analyst.loc[trip_id]
                decision, decided_by = a["action"], "analyst"
                reason = f"analyst {a['analyst'] or '?'} ({a['date']}): {a['reason']}"
            elif ev is not None and bool(ev["unreliable"]):
                decision, decided_by = "exclude", "rule"
                reason = f"unreliable data: {ev_codes}"
            else:
                decision, decided_by = "keep", "rule"
                reason = "flagged but no data-quality evidence: kept as a genuine trip"
            if decision == "exclude":
                new.add(trip_id)
            records.append(
                {
                    "trip_id": trip_id,
                    "iteration": iteration,
                    "candidate": True,
                    "rule": rule,
                    "std_resid": float(d["std_resid"]),
                    "cooks_d": float(d["cooks_d"]),
                    "evidence": ev_codes,
                    "evidence_json": None if ev is None else ev["evidence_json"],
                    "decision": decision,
                    "decided_by": decided_by,
                    "reason": reason,
                }
            )
        if not new:
            break
        excluded |= new
    else:
        for r in records:  # the loop ran out of iterations while still excluding
            if r["iteration"] == rules.max_iterations:
                r["reason"] += " (screening not converged)"

    for trip_id in sorted(set(analyst.index[analyst["action"] == "exclude"]) - candidates_ever):
        a = analyst.loc[trip_id]
        ev = evidence.loc[trip_id] if trip_id in evidence.index else None
        records.append(
            {
                "trip_id": trip_id,
                "iteration": 0,
                "candidate": False,
                "rule": "analyst",
                "std_resid": np.nan,
                "cooks_d": np.nan,
                "evidence": "" if ev is None else ev["evidence"],
                "evidence_json": None if ev is None else ev["evidence_json"],
                "decision": "exclude",
                "decided_by": "analyst",
                "reason": f"analyst {a['analyst'] or '?'} ({a['date']}): {a['reason']}",
            }
        )
    if fit is None:
        fit = fit_ols(model, rows[~rows["trip_id"].isin(excluded)])
    return fit, excluded, pd.DataFrame.from_records(records, columns=SCREENING_RECORD_COLUMNS)


SCREENING_RECORD_COLUMNS = [
    "trip_id",
    "iteration",
    "candidate",
    "rule",
    "std_resid",
    "cooks_d",
    "evidence",
    "evidence_json",
    "decision",
    "decided_by",
    "reason",
]


def rules_json(rules: ScreeningRules) -> str:
    """The rules as canonical JSON (they go into fingerprints and provenance)."""
    return json.dumps(asdict(rules), sort_keys=True)
