"""Run a Great Expectations suite from ``expectations/<name>.json`` over a pandas DataFrame.

One validation pass covers many partitions: the frame carries a partition column, row-level
failures are mapped back to their partitions through GX's unexpected index list, and each
expectation's ``mostly`` is judged per partition (a bad day must not hide inside a good month).
Table-level expectations (a column missing, a row count) fail every partition of the pass.

GX is imported lazily: its import costs seconds, and Dagster loads these definitions often. A short
``ev-energy run`` (one day, the schedule's run) would still wait for it in its first validation, on
one core while the other idles; inside :func:`validation_process` every validation goes to one
separate process instead, which imports GX and builds its context and suites at once, while this
process starts Dagster and builds the day. GX evaluates the suites there as here: the frame is
pickled over, the outcome back.
"""

from __future__ import annotations

import json
import logging
import multiprocessing
import os
from collections.abc import Callable, Iterator
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from contextlib import contextmanager
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeVar

from pipelines.settings import expectations_dir
from pipelines.workers import exit_with, forkserver_context

if TYPE_CHECKING:
    import pandas as pd

_EXAMPLES = 5
T = TypeVar("T")
_log = logging.getLogger(__name__)
# The process of validation_process, while one is open: every validate_frame goes there.
_validator: ProcessPoolExecutor | None = None


@dataclass(frozen=True)
class ExpectationFailure:
    """One expectation that did not hold, with enough detail to read without opening GX."""

    expectation: str
    column: str | None
    unexpected_count: int | None
    unexpected_fraction: float | None
    examples: list[Any] = field(default_factory=list)
    error: str | None = None

    def describe(self) -> str:
        where = f" on {self.column}" if self.column else ""
        if self.error:
            return f"{self.expectation}{where}: raised {self.error}"
        if self.unexpected_count is None:
            return f"{self.expectation}{where} failed"
        share = f" ({self.unexpected_fraction:.1%})" if self.unexpected_fraction is not None else ""
        return f"{self.expectation}{where}: {self.unexpected_count} unexpected{share}, e.g. {self.examples}"


@dataclass(frozen=True)
class ValidationOutcome:
    """The verdict of one pass: overall, and per partition when a partition column was given."""

    suite: str
    rows: int
    failures: list[ExpectationFailure]
    partition_failures: dict[Any, list[ExpectationFailure]]
    partitions: list[Any]

    @property
    def success(self) -> bool:
        return not self.failures and not self.partition_failures

    @property
    def passed_partitions(self) -> list[Any]:
        return [p for p in self.partitions if p not in self.partition_failures]

    def report(self, partition: Any = None) -> str:
        """A readable multi-line report (of one partition, or of the whole pass)."""
        items = self.partition_failures.get(partition, []) if partition is not None else self.failures
        if not items:
            return f"{self.suite}: all expectations met"
        return "\n".join(f"{self.suite}: {f.describe()}" for f in items)


def suite_path(name: str) -> Path:
    return expectations_dir() / f"{name}.json"


@cache
def load_suite(name: str) -> dict[str, Any]:
    """The suite's JSON (GX 1.x ExpectationSuite layout)."""
    path = suite_path(name)
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        raise FileNotFoundError(f"expectation suite {name!r} not found at {path}") from None
    except json.JSONDecodeError as exc:
        raise ValueError(f"expectation suite {path} is not valid JSON: {exc}") from None


@cache
def _context_and_batch_definition() -> tuple[Any, Any]:
    os.environ.setdefault("GX_ANALYTICS_ENABLED", "false")
    import great_expectations as gx

    context = gx.get_context(mode="ephemeral")
    _quiet_progress_bars(context)
    batch_definition = (
        context.data_sources.add_pandas("ev_energy")
        .add_dataframe_asset("frame")
        .add_batch_definition_whole_dataframe("whole")
    )
    return context, batch_definition


def _quiet_progress_bars(context: Any) -> None:
    try:
        from great_expectations.data_context.types.base import ProgressBarsConfig

        context.variables.progress_bars = ProgressBarsConfig(globally=False)
    except Exception:
        pass


@cache
def _suite(name: str) -> Any:
    import great_expectations as gx

    context, _ = _context_and_batch_definition()
    spec = load_suite(name)
    known = _registered_expectations()
    unknown = sorted({e.get("type", "?") for e in spec["expectations"]} - known)
    if unknown:
        # GX only logs an unknown type and drops the expectation: a typo would silently weaken a suite.
        raise ValueError(f"{suite_path(name)}: unknown expectation type(s) {', '.join(unknown)}")
    return context.suites.add(gx.ExpectationSuite(name=spec["name"], expectations=spec["expectations"]))


@cache
def _registered_expectations() -> frozenset[str]:
    from great_expectations.expectations.registry import list_registered_expectation_implementations

    return frozenset(list_registered_expectation_implementations())


@contextmanager
def validation_process(start: str = "fork") -> Iterator[None]:
    """Within the block, :func:`validate_frame` (and :func:`submit`) runs in one separate process,
    started now, that imports GX and builds the context and every suite of ``expectations/`` before
    it is asked.

    For a short run (``ev-energy run`` over a few days): the import overlaps the caller's start
    instead of delaying its first validation. It costs a process of about 300 MiB for the block's
    length, so a long run validates in its own process, or in one of its own for a stage
    (:func:`own_validation_process`). The process ends with the block, or with this process. Should
    it die, validation falls back to this process. ``start``: ``fork`` (enter the block before this
    process starts threads) or ``forkserver`` (the workers' fork server, :mod:`pipelines.workers`:
    at any time).
    """
    global _validator
    if start == "fork":
        # fork, at once (the process starts on the first submit, below): entered before the caller
        # starts threads (ev-energy run: before Dagster is imported), the child copies little and,
        # unlike spawn, does not run the caller's main module again
        context = multiprocessing.get_context("fork")
    elif start == "forkserver":
        context = forkserver_context()
    else:
        raise ValueError(f"validation process start {start!r}: expected fork or forkserver")
    pool = ProcessPoolExecutor(
        max_workers=1, mp_context=context, initializer=exit_with, initargs=(os.getpid(),)
    )
    pool.submit(_warm_up)  # starts the process now
    previous, _validator = _validator, pool
    try:
        yield
    finally:
        _validator = previous
        if start == "forkserver":
            # A fork server's child ends in milliseconds once idle, and an unclean end would leave
            # its pool's locks to the resource tracker, which reports them leaked at exit.
            pool.shutdown(wait=True, cancel_futures=True)
        else:
            processes = list((pool._processes or {}).values())
            pool.shutdown(wait=False, cancel_futures=True)
            for process in processes:
                # It holds nothing to save, and its interpreter's teardown of GX and pandas would
                # keep this process waiting for seconds at exit (the pool joins it).
                process.terminate()


@contextmanager
def own_validation_process() -> Iterator[None]:
    """Within the block, validations run in a process of their own, started now from the workers'
    fork server, unless a :func:`validation_process` is open already (it serves them).

    For a stage whose worker processes have just finished: GX imported here (about 150 MiB, and
    what a pass leaves of its heap) would stay in this process through the next stage's workers,
    where the run's memory peaks; in a process of its own it is gone with the block.
    """
    if _validator is not None:
        yield
        return
    with validation_process(start="forkserver"):
        yield


def _warm_up() -> None:
    """GX imported, its context and every suite built (in the validation process)."""
    _context_and_batch_definition()
    for path in sorted(expectations_dir().glob("*.json")):
        _suite(path.stem)


def submit(fn: Callable[..., T], *args: Any, what: str = "") -> Callable[[], T]:
    """``fn(*args)`` (a validation; ``fn`` importable by name), started now in the validation process
    (:func:`validation_process`), so the caller goes on with other work meanwhile; call the result
    for its value. Without the process, or once it has died, it runs here when asked for. ``what``:
    what it validates, for the log.
    """
    name = what or fn.__qualname__
    future = None
    if _validator is not None:
        try:
            future = _validator.submit(fn, *args)
        except BrokenProcessPool:
            _validation_process_died(name)

    def outcome() -> T:
        if future is not None:
            try:
                return future.result()
            except BrokenProcessPool:
                _validation_process_died(name)
        return fn(*args)

    return outcome


def submit_validation(
    df: pd.DataFrame, suite_name: str, partition_column: str | None = None
) -> Callable[[], ValidationOutcome]:
    """:func:`validate_frame`, started now in the validation process (:func:`validation_process`),
    so the caller goes on with other work meanwhile; call the result for the outcome. Without
    the process, or once it has died, the validation runs here when the outcome is asked for.
    """
    return submit(_validate_here, df, suite_name, partition_column, what=suite_name)


def _validation_process_died(what: str) -> None:
    """Validate in this process from now on (until the block of :func:`validation_process` ends)."""
    global _validator
    _log.warning("the validation process died; validating %s in this process", what)
    _validator = None


def validate_frame(
    df: pd.DataFrame, suite_name: str, partition_column: str | None = None
) -> ValidationOutcome:
    """Validate ``df`` against ``expectations/<suite_name>.json``.

    With ``partition_column``, row-level failures are attributed to the partitions whose rows
    failed, ``mostly`` is applied per partition, and table-level failures fail every partition.
    An expectation that raised counts as failed. Inside :func:`validation_process`, GX runs there.
    """
    return submit_validation(df, suite_name, partition_column)()


def _validate_here(
    df: pd.DataFrame, suite_name: str, partition_column: str | None = None
) -> ValidationOutcome:
    frame = df.reset_index(drop=True)
    _, batch_definition = _context_and_batch_definition()
    suite = _suite(suite_name)
    result_format = {"result_format": "COMPLETE" if partition_column else "SUMMARY"}
    batch = batch_definition.get_batch(batch_parameters={"dataframe": frame})
    result = batch.validate(suite, result_format=result_format)

    partitions = list(dict.fromkeys(frame[partition_column].tolist())) if partition_column else []
    failures: list[ExpectationFailure] = []
    per_partition: dict[Any, list[ExpectationFailure]] = {}
    for item in result.results:
        config = item.expectation_config
        kwargs = dict(config.kwargs)
        column = kwargs.get("column") or (
            ",".join(kwargs["column_list"]) if "column_list" in kwargs else None
        )
        raised = bool(item.exception_info and item.exception_info.get("raised_exception"))
        res = item.result or {}
        index_list = res.get("unexpected_index_list")
        if partition_column and index_list is not None and not raised:
            for key, failure in _per_partition(frame, partition_column, config.type, column, kwargs, res):
                per_partition.setdefault(key, []).append(failure)
            continue
        if item.success and not raised:
            continue
        failure = ExpectationFailure(
            expectation=config.type,
            column=column,
            unexpected_count=res.get("unexpected_count"),
            unexpected_fraction=_fraction(res.get("unexpected_percent")),
            examples=list(res.get("partial_unexpected_list") or [])[:_EXAMPLES],
            error=(item.exception_info or {}).get("exception_message") if raised else None,
        )
        failures.append(failure)
        for key in partitions:
            per_partition.setdefault(key, []).append(failure)
    return ValidationOutcome(suite_name, len(frame), failures, per_partition, partitions)


def _per_partition(
    frame: pd.DataFrame,
    partition_column: str,
    expectation: str,
    column: str | None,
    kwargs: dict[str, Any],
    res: dict[str, Any],
) -> list[tuple[Any, ExpectationFailure]]:
    index = res["unexpected_index_list"]
    if not index:
        return []
    mostly = float(kwargs.get("mostly", 1.0))
    base_col = kwargs.get("column")
    keys = frame[partition_column]
    # GX's ``mostly`` counts non-null values of the column (but every row when nulls are what it
    # looks for); judge each partition the same way.
    if base_col is not None and base_col in frame and expectation != "expect_column_values_to_not_be_null":
        denominators = frame[base_col].notna().groupby(keys).sum()
    else:
        denominators = keys.value_counts()
    sizes = keys.value_counts()
    bad_rows = frame.loc[index]
    out = []
    for key, rows in bad_rows.groupby(partition_column, sort=False):
        count = len(rows)
        total = max(int(denominators.get(key, 0)), 1)
        if 1.0 - count / total >= mostly:
            continue
        shown = (
            rows[base_col].head(_EXAMPLES).tolist() if base_col in frame else rows.index[:_EXAMPLES].tolist()
        )
        failure = ExpectationFailure(expectation, column, count, count / int(sizes[key]), shown)
        out.append((key, failure))
    return out


def _fraction(percent: float | None) -> float | None:
    return None if percent is None else float(percent) / 100.0
