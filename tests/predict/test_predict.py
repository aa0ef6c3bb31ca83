"""``ev-energy predict`` and ``pipelines.predict`` against what the model stage published.

One session fixture: two simulated months across New Year (so there are 2013 and 2014 fits and
year-ahead predictions) run through the whole pipeline. Everything else reads that run, read-only.
"""

from __future__ import annotations

import json
from datetime import date
from pathlib import Path

import duckdb
import numpy as np
import pandas as pd
import pytest

from pipelines.cli import main
from pipelines.models.screening import ScreeningRules, decisions_frame, trip_evidence
from pipelines.models.terms import MODELS, is_micro, key_mask
from pipelines.models.validation import accuracy, blind_test_trips
from pipelines.predict import (
    FitNotUsableError,
    load_fit,
    macro_trips,
    predict_macro,
    predict_trace,
    predict_trips,
    read_fits,
    trace_regressors,
)

COMPARE = ["predicted", "se_mean", "se_pred", "lower", "upper", "extrapolated"]
MACRO = ["--distance-km", "12", "--duration-min", "25", "--ambient-c", "5", "--hvac-share", "0.8"]
MACRO += ["--climb-m", "60", "--descent-m", "55"]


@pytest.fixture(scope="session")
def run(tmp_path_factory: pytest.TempPathFactory) -> dict:
    """A finished pipeline run on Dec 2013 - Jan 2014, and its tables loaded once."""
    import dagster

    from assets.runner import run_pipeline
    from pipelines.simulate import simulate

    root = tmp_path_factory.mktemp("predict_run")
    landing, home = root / "landing", root / "home"
    simulate(landing, root / "truth", start=date(2013, 12, 8), end=date(2014, 1, 24), seed=3, progress=False)
    outcome = run_pipeline(landing, home, instance=dagster.DagsterInstance.ephemeral())
    assert outcome.success
    con = duckdb.connect(str(home / "warehouse.duckdb"), read_only=True)
    tables = {
        name: con.execute(f"SELECT * FROM {name}").df()
        for name in ("trips", "segments", "predictions", "accuracy", "screening")
    }
    lake = con.execute("SELECT value FROM warehouse_info WHERE key = 'lake_root'").fetchone()[0]
    tables["telemetry"] = con.execute(
        "SELECT ts, speed_kmh, alt_m, alt_smooth_m, ambient_c, hvac_on FROM read_parquet(?, hive_partitioning = true)",
        [f"{lake}/telemetry_1hz/*/*/*.parquet"],
    ).df()
    con.close()
    tables["trips"]["year"] = pd.to_datetime(tables["trips"]["date"]).dt.year
    return {"home": home, "fits_parquet": home / "published" / "fits.parquet", **tables}


def _snapshot(home: Path) -> dict[str, tuple[int, int]]:
    return {str(p): (p.stat().st_size, p.stat().st_mtime_ns) for p in home.rglob("*") if p.is_file()}


def _trace_of(run: dict, trip: pd.Series) -> pd.DataFrame:
    tel = run["telemetry"]
    rows = tel[(tel["ts"] >= trip["start_ts"]) & (tel["ts"] <= trip["end_ts"])].sort_values("ts")
    return rows.rename(columns={"ts": "time"})


def _inputs(model: str, trips: pd.DataFrame) -> pd.DataFrame:
    if model != "macro":
        return trips
    # Only the six basic inputs: aero_macro and aux are recomputed from them.
    return macro_trips(
        trips["distance_km"],
        trips["duration_h"],
        trips["mean_ambient_c"],
        trips["hvac_share"],
        trips["climb_m"],
        trips["descent_m"],
        trip_id=trips["trip_id"].to_numpy(),
        driving_h=trips["driving_h"],
    )


def test_reproduces_the_predictions_table(run: dict) -> None:
    """Every in-sample and year-ahead prediction, from the published fits.parquet and the trips' aggregates (to 1e-12)."""
    fits, _ = read_fits(coefficients=run["fits_parquet"])
    preds = run["predictions"]
    preds = preds[preds["method"].isin(["in_sample", "year_ahead", "year_back"])]
    checked = 0
    for fit in fits[fits["status"] != "not_estimable"].itertuples():
        year = None if pd.isna(fit.year) else int(fit.year)
        vehicle = None if pd.isna(fit.vehicle_id) else str(fit.vehicle_id)
        f = load_fit(fit.model, year, vehicle, fits=fits)
        sel = preds[
            key_mask(preds, "model", fit.model)
            & key_mask(preds, "year", year)
            & key_mask(preds, "vehicle_id", vehicle)
        ]
        for _, table in sel.groupby("method"):
            trips = run["trips"][run["trips"]["trip_id"].isin(table["trip_id"])]
            ours = predict_trips(f, _inputs(fit.model, trips), run["segments"])
            m = table.merge(ours, on="trip_id", suffixes=("", "_ours"), validate="one_to_one")
            assert len(m) == len(table)
            for c in COMPARE:
                # To 1e-12, not to the bit: DuckDB sums a micro trip's segments in whatever order its
                # threads finish, so the same sum can differ in the last bit between two evaluations.
                ours_c = m[f"{c}_ours"].to_numpy(dtype=float)
                assert np.allclose(m[c].to_numpy(dtype=float), ours_c, rtol=1e-12, atol=0, equal_nan=True), (
                    fit.model,
                    year,
                    vehicle,
                    c,
                )
            checked += len(m)
    assert checked > 500


def test_year_ahead_error_and_coverage_match_the_accuracy_table(run: dict) -> None:
    """2013 fleet fit on the residual-blind 2014 trips: the same MAPE, WAPE, bias and coverage as `accuracy`."""
    fits, _ = read_fits(home=run["home"])
    trips = run["trips"]
    evidence = trip_evidence(trips, ScreeningRules())
    test = blind_test_trips(trips[trips["year"] == 2014], evidence, decisions_frame(None))
    for model in MODELS:
        f = load_fit(model, 2013, None, fits=fits)
        ours = predict_trips(f, _inputs(model, test), run["segments"])
        ours["measured_kwh"] = test.set_index("trip_id")["energy_kwh"].reindex(ours["trip_id"]).to_numpy()
        ours["rel_error"] = (ours["measured_kwh"] - ours["predicted"]) / ours["measured_kwh"]
        ours["df"] = f.df
        got = accuracy(ours.assign(model=model), ["model"]).iloc[0]
        ref = run["accuracy"].query("model == @model and method == 'year_ahead' and subset == 'all'").iloc[0]
        assert ref["n_test"] == len(test)
        for c in ("n", "mape_pct", "wape_pct", "bias_pct", "coverage_90", "coverage_95", "coverage_99"):
            assert got[c] == pytest.approx(ref[c], rel=1e-12, abs=1e-12), (model, c)


def test_trace_gives_the_warehouse_rows_and_predictions(run: dict, tmp_path: Path) -> None:
    """A trip cut from the lake as a CSV trace: same trip and segment regressors, same prediction."""
    trips = run["trips"].sort_values("start_ts")
    in_sample = run["predictions"].query("method == 'in_sample'")
    in_sample = in_sample[in_sample["year"].isna() & in_sample["vehicle_id"].isna()]
    for _, trip in trips.iloc[:: max(1, len(trips) // 4)].iterrows():
        path = tmp_path / f"{trip['trip_id'].replace(':', '_')}.csv"
        _trace_of(run, trip).drop(columns=["alt_m"]).to_csv(path, index=False)
        reg = trace_regressors(path)
        got = reg.trip.iloc[0]
        for c in (
            "distance_km",
            "duration_h",
            "aero_macro",
            "aero",
            "aux",
            "kinetic",
            "kinetic_pos",
            "climb_m",
        ):
            assert got[c] == pytest.approx(trip[c], rel=1e-9, abs=1e-9), c
        seg = run["segments"][run["segments"]["trip_id"] == trip["trip_id"]]
        seg = seg.sort_values(["segment_minutes", "segment_index"])
        assert len(reg.segments) == len(seg)
        np.testing.assert_allclose(reg.segments["kinetic_pos"], seg["kinetic_pos"], rtol=1e-9, atol=1e-9)
        for model in MODELS:
            # The extended model's inputs a trace cannot hold, the trip's own from the warehouse.
            names = ("park_h", "net_elevation_m", "regen_cap_share")
            extra = {k: float(trip[k]) for k in names} if model == "extended" else {}
            if model == "extended" and pd.isna(trip["park_h"]):
                extra["park_h"] = 12.0  # the vehicle's first trip: a night's park, as the SQL counts it
            p = predict_trace(load_fit(model, home=run["home"]), path, **extra)
            ref = in_sample[(in_sample["model"] == model) & (in_sample["trip_id"] == trip["trip_id"])]
            if len(ref):
                assert p.energy_kwh == pytest.approx(ref["predicted"].iloc[0], rel=1e-9)
                assert p.intervals[0.99] == pytest.approx(
                    (ref["lower"].iloc[0], ref["upper"].iloc[0]), rel=1e-9
                )
            assert sum(p.shares.values()) == pytest.approx(1.0)
            if is_micro(model):
                # The trip is the sum of its segments, and each segment has its own interval.
                assert p.segments["energy_kwh"].sum() == pytest.approx(p.energy_kwh, rel=1e-12)
                assert (p.segments["lower_99"] <= p.segments["energy_kwh"]).all()


def test_raw_altitude_is_smoothed_and_sub_second_samples_binned(run: dict) -> None:
    trip = run["trips"].sort_values("distance_km").iloc[-1]
    trace = _trace_of(run, trip)
    smooth = trace_regressors(trace.drop(columns=["alt_m"])).trip.iloc[0]
    raw = trace_regressors(trace.drop(columns=["alt_smooth_m"]).rename(columns={"alt_m": "altitude_m"}))
    # GPS altitude noise is not climbing: ingest's smoothing (re-run on the slice) keeps it near the lake's.
    noisy = trace["alt_m"].diff().clip(lower=0).sum()
    assert raw.trip["climb_m"].iloc[0] < 0.7 * noisy
    assert raw.trip["climb_m"].iloc[0] == pytest.approx(smooth["climb_m"], rel=0.15)
    # 10 samples per second holding the same values: the 1-second bins are the 1 Hz trace.
    ten = trace.loc[trace.index.repeat(10)].copy()
    ten["time"] = ten["time"] + pd.to_timedelta(np.tile(np.arange(10) / 10, len(trace)), unit="s")
    binned = trace_regressors(ten.drop(columns=["alt_m"])).trip.iloc[0]
    for c in ("distance_km", "kinetic", "aero", "climb_m", "aux"):
        assert binned[c] == pytest.approx(smooth[c], rel=1e-9), c


def test_cli_text_json_levels_and_both_sources(run: dict, capsys: pytest.CaptureFixture[str]) -> None:
    before = _snapshot(run["home"])
    args = ["predict", "--model", "macro", "--year", "2013", *MACRO, "--level", "90", "--json"]
    assert main([*args, "--home", str(run["home"])]) == 0
    from_home = json.loads(capsys.readouterr().out)
    assert main([*args, "--coefficients", str(run["fits_parquet"])]) == 0
    from_file = json.loads(capsys.readouterr().out)
    for key in ("energy_kwh", "intervals", "wh_per_km", "shares"):
        assert from_home[key] == from_file[key]
    api = predict_macro(
        load_fit("macro", 2013, home=run["home"]),
        distance_km=12,
        duration_min=25,
        ambient_c=5,
        hvac_share=0.8,
        climb_m=60,
        descent_m=55,
        levels=[0.9],
    )
    assert from_home["energy_kwh"] == api.energy_kwh
    assert [i["level"] for i in from_home["intervals"]] == [0.99, 0.9]
    lo99, hi99 = from_home["intervals"][0]["lower_kwh"], from_home["intervals"][0]["upper_kwh"]
    lo90, hi90 = from_home["intervals"][1]["lower_kwh"], from_home["intervals"][1]["upper_kwh"]
    assert lo99 < lo90 < from_home["energy_kwh"] < hi90 < hi99
    assert from_home["wh_per_km"] == pytest.approx(from_home["energy_kwh"] * 1000 / 12)
    assert set(from_home["shares"]) == {"constant", "distance", "aero", "aux", "climb", "descent"}
    assert main(["predict", "--home", str(run["home"]), "--model", "macro", *MACRO]) == 0
    text = capsys.readouterr().out
    assert "99 % prediction interval" in text and "Wh/km" in text and "aux" in text
    assert _snapshot(run["home"]) == before  # nothing written


def test_out_of_range_inputs_warn_with_the_fitted_range(run: dict) -> None:
    fit = load_fit("macro", 2013, home=run["home"])
    lo, hi = fit.input_ranges["distance"]
    p = predict_macro(
        fit, distance_km=300, duration_min=240, ambient_c=-25, hvac_share=1, climb_m=50, descent_m=50
    )
    text = "\n".join(p.warnings)
    assert p.extrapolated
    assert (
        f"distance: 300 km is outside the range the fit macro, year 2013, fleet saw, [{lo:.4g}, {hi:.4g}] km"
        in text
    )
    assert "ambient -25 °C" in text and "aux stays inside it only for ambient" in text
    ok = predict_macro(fit, distance_km=(lo + hi) / 2, duration_min=20, ambient_c=12, hvac_share=0.3, climb_m=40,
                       descent_m=40)  # fmt: skip
    assert not [w for w in ok.warnings if "distance:" in w]


def _fitted_trip(run: dict, model: str = "macro", year: int | None = 2013) -> pd.Series:
    """A trip the fit kept (in-sample, not excluded): inside every published range by construction."""
    p = run["predictions"].query("method == 'in_sample' and model == @model and not excluded")
    p = p[key_mask(p, "year", year) & key_mask(p, "vehicle_id", None)]
    trips = run["trips"].set_index("trip_id")
    return trips.loc[p["trip_id"].iloc[len(p) // 2]]


def _macro_args(t: pd.Series, **override: float) -> dict[str, float]:
    args = {
        "distance_km": float(t["distance_km"]),
        "duration_min": float(t["duration_h"]) * 60,
        "ambient_c": float(t["mean_ambient_c"]),
        "hvac_share": float(t["hvac_share"]),
        "climb_m": float(t["climb_m"]),
        "descent_m": float(t["descent_m"]),
    }
    return args | override


def test_fits_publish_raw_input_ranges(run: dict) -> None:
    fits, _ = read_fits(home=run["home"])
    raw = ("distance_km", "duration_h", "mean_speed_kmh", "mean_ambient_c", "hvac_share")
    for fit in fits[fits["status"] != "not_estimable"].itertuples():
        keys = set(json.loads(fit.input_ranges_json))
        assert {f"trip.{k}" for k in raw} <= keys, fit.model
        assert ({f"segment.{k}" for k in raw} <= keys) == is_micro(fit.model), fit.model


def test_cold_trip_with_climate_off_warns_about_ambient(run: dict) -> None:
    """aux = 0 at -25 °C with the climate off: no term is outside, the raw ambient range is."""
    fit = load_fit("macro", 2013, home=run["home"])
    lo, hi = fit.input_ranges["trip.mean_ambient_c"]
    assert lo > -25
    t = _fitted_trip(run)
    p = predict_macro(fit, **_macro_args(t, ambient_c=-25, hvac_share=0))
    ranged = [w for w in p.warnings if "outside the range" in w]
    assert ranged == [
        f"ambient (--ambient-c): -25 °C is outside the range the fit macro, year 2013, fleet saw, "
        f"[{lo:.4g}, {hi:.4g}] °C; the prediction extrapolates"
    ]
    assert p.extrapolated
    # The predictions-table function flags it the same way.
    trip = macro_trips(t["distance_km"], t["duration_h"], -25, 0, t["climb_m"], t["descent_m"])
    assert predict_trips(fit, trip)["extrapolated"].all()


def test_long_trip_warns_about_distance_once_and_raw_inputs(run: dict) -> None:
    fit = load_fit("macro", 2013, home=run["home"])
    ranges = fit.input_ranges
    p = predict_macro(fit, **_macro_args(_fitted_trip(run), distance_km=300, duration_min=300))
    text = "\n".join(p.warnings)
    assert len([w for w in p.warnings if w.startswith("distance")]) == 1  # the term, not again as raw input
    assert "aero = ⟨v⟩²·distance" in text
    lo, hi = ranges["trip.duration_h"]
    assert hi * 60 < 300  # a two-month simulated fleet drives no 5-hour trip
    assert (
        f"duration (--duration-min + --idle-min): 300 min is outside the range the fit macro, year 2013, fleet saw, [{lo * 60:.4g}, {hi * 60:.4g}] min"
        in text
    )


def test_in_range_trip_gives_no_warning(run: dict) -> None:
    for model, year in (("macro", 2013), ("hybrid", None), ("micro_5min", None)):
        fit = load_fit(model, year, home=run["home"])
        t = _fitted_trip(run, model, year)
        if model == "macro":
            p = predict_macro(fit, **_macro_args(t))
        else:
            p = predict_trace(fit, _trace_of(run, t).drop(columns=["alt_m"]))
        assert not [w for w in p.warnings if "outside" in w or "extrapolat" in w], (model, p.warnings)
        assert not p.extrapolated


def test_cold_trace_warns_per_trip_and_per_segment(run: dict) -> None:
    fit = load_fit("micro_5min", home=run["home"])
    trace = _trace_of(run, _fitted_trip(run, "micro_5min", None)).drop(columns=["alt_m"])
    p = predict_trace(fit, trace.assign(ambient_c=-25.0, hvac_on=False))
    text = "\n".join(p.warnings)
    assert (
        "ambient (trip.mean_ambient_c): -25 °C is outside the range the fit micro_5min, all years, fleet saw"
        in text
    )
    assert "ambient (segment.mean_ambient_c): -25 °C in " in text
    assert p.segments["outside_range"].str.contains("mean_ambient_c").all()
    assert p.extrapolated


def test_json_output_carries_the_range_warnings(run: dict, capsys: pytest.CaptureFixture[str]) -> None:
    t = _fitted_trip(run)
    args = _macro_args(t, ambient_c=-25, hvac_share=0)
    flags = [f"--{k.replace('_', '-')}" if k != "duration_min" else "--duration-min" for k in args]
    argv = ["predict", "--home", str(run["home"]), "--model", "macro", "--year", "2013", "--json"]
    for flag, v in zip(flags, args.values(), strict=True):
        argv += [flag, repr(v)]
    assert main(argv) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["extrapolated"] is True
    assert any(w.startswith("ambient (--ambient-c): -25 °C is outside the range") for w in out["warnings"])


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--model", "macro", *MACRO[:-2]], "needs --descent-m"),
        (["--model", "macro", *MACRO[:7], "1.5", *MACRO[8:]], "--hvac-share 1.5: must be in [0, 1]"),
        (["--model", "macro", "--distance-km", "-3", *MACRO[2:]], "--distance-km -3: must be > 0"),
        (
            ["--model", "macro", "--distance-km", "300", "--duration-min", "10", *MACRO[4:]],
            "mean speed of 1800",
        ),
        (["--model", "hybrid", *MACRO], "give --trace FILE"),
        (["--model", "macro", "--year", "2012", *MACRO], "no published fit for macro, year 2012, fleet"),
        (["--model", "macro", "--vehicle", "nope", *MACRO], "vehicles ['leaf01']"),
        (["--model", "hybrid", "--trace", "/nonexistent.csv"], "trace /nonexistent.csv: no such file"),
        (
            ["--model", "extended", "--trace", "/nonexistent.csv"],
            "the extended model needs, beside the trace, --park-h",
        ),
        (
            ["--model", "extended", "--trace", "t.csv", "--park-h", "9"],
            "needs, beside the trace, --soc-start-pct",
        ),
        (
            ["--model", "extended", "--trace", "t.csv", "--park-h", "-1", "--soc-start-pct", "80"],
            "--park-h -1.0: must be",
        ),
        (["--model", "hybrid", "--trace", "t.csv", "--park-h", "9"], "--park-h: only for --model extended"),
    ],
)
def test_bad_input_is_a_clear_error(
    run: dict, capsys: pytest.CaptureFixture[str], extra: list, message: str
) -> None:
    before = _snapshot(run["home"])
    assert main(["predict", "--home", str(run["home"]), *extra]) == 2
    err = capsys.readouterr().err
    assert message in err, err
    assert _snapshot(run["home"]) == before


def test_bad_traces_name_file_and_line(run: dict, tmp_path: Path) -> None:
    trip = run["trips"].sort_values("start_ts").iloc[0]
    good = _trace_of(run, trip).drop(columns=["alt_m"])
    cases = {
        "missing.csv": (good.drop(columns=["speed_kmh"]), "missing column(s) ['speed_kmh']"),
        "back.csv": (good.assign(time=good["time"].iloc[::-1].to_numpy()), "line 3: time does not increase"),
        "nan.csv": (
            good.assign(speed_kmh=good["speed_kmh"].astype(object).where(good.index != good.index[4], "x")),
            "line 6: speed_kmh 'x' is not a number",
        ),
        "neg.csv": (
            good.assign(speed_kmh=np.r_[good["speed_kmh"].iloc[:2], -1, good["speed_kmh"].iloc[3:]]),
            "line 4: speed_kmh must be a finite number >= 0",
        ),
        "noamb.csv": (good.drop(columns=["ambient_c"]), "no ambient_c column; give --ambient-c"),
        "still.csv": (good.assign(speed_kmh=0.0), "no trip in it"),
    }
    for name, (frame, message) in cases.items():
        path = tmp_path / name
        frame.to_csv(path, index=False)
        with pytest.raises(ValueError, match=None) as exc:
            trace_regressors(path)
        assert message in str(exc.value) and str(path) in str(exc.value), (name, str(exc.value))
    # Two drives 20 minutes apart are two trips by the pipeline's rule: refused, not summed.
    later = good.assign(
        time=good["time"] + (good["time"].iloc[-1] - good["time"].iloc[0]) + pd.Timedelta("20min")
    )
    path = tmp_path / "two.csv"
    pd.concat([good, later]).to_csv(path, index=False)
    with pytest.raises(ValueError, match="cuts it into 2 trips"):
        trace_regressors(path)


def test_unusable_fit_says_why(run: dict, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    fits = pd.read_parquet(run["fits_parquet"])
    mask = (fits["model"] == "micro_2min") & fits["year"].isna() & fits["vehicle_id"].isna()
    fits.loc[mask, "status"] = "not_estimable"
    fits.loc[mask, "why"] = "3 rows for 8 parameters"
    path = tmp_path / "fits.parquet"
    fits.to_parquet(path)
    with pytest.raises(FitNotUsableError, match=r"not estimable.*3 rows for 8 parameters"):
        load_fit("micro_2min", coefficients=path)
    assert main(["predict", "--coefficients", str(path), "--model", "micro_2min", "--trace", str(path)]) == 2
    assert "3 rows for 8 parameters" in capsys.readouterr().err
    with pytest.raises(FileNotFoundError, match=r"no warehouse\.duckdb"):
        load_fit("macro", home=tmp_path)


def test_long_fast_trip_names_mean_speed_by_its_flags(run: dict) -> None:
    fit = load_fit("macro", 2013, home=run["home"])
    lo, hi = fit.input_ranges["trip.mean_speed_kmh"]
    p = predict_macro(fit, **_macro_args(_fitted_trip(run), distance_km=300, duration_min=120))
    assert hi < 150
    assert (
        f"mean speed (--distance-km / --duration-min): 150 km/h is outside the range the fit macro, "
        f"year 2013, fleet saw, [{lo:.4g}, {hi:.4g}] km/h" in "\n".join(p.warnings)
    )
