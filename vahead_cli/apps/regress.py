"""CI regression of the estimators' accuracy on stored logs (``vahead regress``, issue 6).

Every log in the searched folders that has a truth file beside it (``<log>.truth.json``, see
:func:`vahead_cli.apps.jobs.truth_beside`) is analysed by the one code path of ``vahead analyze``
(:func:`vahead_cli.apps.jobs.analyze_log`) into a temporary folder, and by ``validate`` where the
log
carries own-vehicle truth and :mod:`vahead_cli.apps.validation` is installed. Its error metrics
(:data:`METRICS`, computed by :func:`vahead_cli.evaluate.summary_metrics`) are compared with a
stored baseline; a metric worse than its tolerance is a regression.

Baseline file (JSON, schema ``vahead.regress-baseline/1``; keys of ``logs`` are log paths
relative to the baseline file's folder, with ``/``)::

    {"schema": "vahead.regress-baseline/1", "vahead_version": "0.1.0",
     "method": "vahead", "detector": "thesis",
     "logs": {"sim/drive.mcap": {
         "mass_error_pct": {"value": 0.38, "tolerance": 2.0, "direction": "lower_is_better"},
         "coasting_recall": {"value": 0.91, "tolerance": 0.05,
                             "direction": "higher_is_better"}}}}

Verdict of one metric (``value`` = baseline, ``now`` = this run, both may be ``null``):

- ``regressed`` (fails): worse than ``value`` by more than ``tolerance``;
- ``vanished`` (fails): a number in the baseline, ``null`` now (the estimate was lost);
- ``improved``: better by more than ``tolerance`` (consider ``--update-baseline``);
- ``appeared``: ``null`` in the baseline, a number now (consider ``--update-baseline``);
- ``new``: the baseline entry of the log lacks the metric;
- ``ok``: otherwise (within tolerance, or ``null`` in both).

A log that cannot be read or analysed fails with its reason and does not stop the others; a
log in the baseline that no longer exists on disk fails; a log without baseline entry is
reported. Nothing is written (baseline, JUnit) before every log has been run.
"""

from __future__ import annotations

import json
import os
import tempfile
import time
import traceback
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from datetime import datetime, timezone
from pathlib import Path, PurePath
from typing import Any, Final, Literal

import pandas as pd

from vahead_cli import __version__
from vahead_cli.apps.executor import DEFAULT_EXECUTOR, ExecutorSettings, execute, one_line
from vahead_cli.apps.jobs import analyze_log
from vahead_cli.apps.logs import truth_beside, walk_logs, walk_truths
from vahead_cli.apps.options import JobOptions, detector_of
from vahead_cli.apps.regress_junit import junit_bytes
from vahead_cli.apps.text import metric_text, text_table
from vahead_cli.apps.validation import validate_log
from vahead_cli.errors import InputFileError, ResultsError, VaheadError
from vahead_cli.estimation.names import ALIASES, method_name
from vahead_cli.estimation.types import AnalysisSettings
from vahead_cli.evaluate import (
    Confusion,
    detector_confusions,
    error_pct,
    interval_errors,
    summary_metrics,
    target_errors,
)
from vahead_cli.frame.schema import VALIDATE_COLUMNS
from vahead_cli.runfolder.files import check_output_file, write_bytes_atomic, write_json_atomic
from vahead_cli.runfolder.parse import parse_number
from vahead_cli.runfolder.results import read_results
from vahead_cli.runfolder.tables import read_estimates
from vahead_cli.runfolder.validation import read_validation

BASELINE_SCHEMA: Final = "vahead.regress-baseline/1"
#: Default baseline file name inside the first searched folder.
BASELINE_NAME: Final = "baseline.json"

Direction = Literal["lower_is_better", "higher_is_better"]
Verdict = Literal["ok", "regressed", "vanished", "improved", "appeared", "new"]
DIRECTIONS: Final[tuple[Direction, ...]] = ("lower_is_better", "higher_is_better")
#: Relative slack of the tolerance test: float rounding of the values, not a tolerance.
ROUNDING_SLACK: Final = 1e-9
#: Verdicts that fail the run.
FAILING: Final[frozenset[str]] = frozenset({"regressed", "vanished"})


@dataclass(frozen=True, kw_only=True)
class MetricSpec:
    """One regression metric: where it comes from, which way is better, its default tolerance.

    Attributes
    ----------
    name
        Metric name in the baseline and the tables.
    source
        Key of :func:`vahead_cli.evaluate.summary_metrics` (analysis metrics) or of
        :func:`validation_metrics` (own-vehicle metrics, names starting ``own_``).
    direction
        ``"lower_is_better"`` or ``"higher_is_better"``.
    tolerance
        Default allowed worsening, in the metric's unit, before it counts as a regression.
    unit
        Unit of the value (``"%"``, ``"pp"``, ``"s"``, ``"-"``).
    meaning
        One line for the docs and ``--help``.
    """

    name: str
    source: str
    direction: Direction
    tolerance: float
    unit: str
    meaning: str


_LOWER: Final = "lower_is_better"
_HIGHER: Final = "higher_is_better"

#: The metrics of the targets of a log. Aggregation over a log's targets is that of
#: summary_metrics: the mean of |error| over the targets where estimate and truth both exist
#: (MAE), the mean time to first estimate over the targets that got one, and sample-wise
#: detector scores over all samples with a target.
TARGET_METRICS: Final[tuple[MetricSpec, ...]] = (
    MetricSpec(
        name="mass_error_pct",
        source="mass_error_pct_mae",
        direction=_LOWER,
        # 2 pp: a tenth of the thesis's "mostly within 20 %" band (chapter 7); the analysis is
        # deterministic, so a smaller move is numerics (library versions), not method.
        tolerance=2.0,
        unit="%",
        meaning="mean |mass error| over the targets with true and estimated mass",
    ),
    MetricSpec(
        name="max_power_error_pct",
        source="max_power_error_pct_mae",
        direction=_LOWER,
        # 2 pp, as for mass: power is estimated to the same relative accuracy (chapter 7).
        tolerance=2.0,
        unit="%",
        meaning="mean |max-power error| over the targets with true and estimated power",
    ),
    MetricSpec(
        name="critical_grade_error_pp",
        source="critical_grade_error_pp_mae",
        direction=_LOWER,
        # 0.1 pp: the resolution of the map grade the estimate is checked against (one
        # decimal of percent on the reference map topic).
        tolerance=0.1,
        unit="pp",
        meaning=(
            "mean |estimated − true critical uphill grade| over the targets (against the "
            "measured grade where the truth has none)"
        ),
    ),
    MetricSpec(
        name="time_to_first_mass_s",
        source="time_to_first_mass_s_mean",
        direction=_LOWER,
        # 30 s: the length of a typical coasting interval on a descent; a shift by less is
        # the same hill, a shift by more is a hill earlier or later.
        tolerance=30.0,
        unit="s",
        meaning="mean time from a target's start to its first mass estimate",
    ),
    MetricSpec(
        name="time_to_first_power_s",
        source="time_to_first_power_s_mean",
        direction=_LOWER,
        # 30 s, as for mass: about one full-power climb.
        tolerance=30.0,
        unit="s",
        meaning="mean time from a target's start to its first max-power estimate",
    ),
    MetricSpec(
        name="targets_mass_estimated",
        source="targets_mass_estimated",
        direction=_HIGHER,
        # 0: a target that loses its mass estimate is a regression the mean errors hide.
        tolerance=0.0,
        unit="-",
        meaning="number of targets with a mass estimate",
    ),
    MetricSpec(
        name="targets_power_estimated",
        source="targets_power_estimated",
        direction=_HIGHER,
        # 0, as for mass.
        tolerance=0.0,
        unit="-",
        meaning="number of targets with a max-power estimate",
    ),
    MetricSpec(
        name="coasting_precision",
        source="coasting_precision",
        direction=_HIGHER,
        # 0.05: one sample in twenty; below that, interval edges moving by a sample or two.
        tolerance=0.05,
        unit="-",
        meaning="coasting detector precision against the true engine/brake state, samplewise",
    ),
    MetricSpec(
        name="coasting_recall",
        source="coasting_recall",
        direction=_HIGHER,
        # 0.05, as for precision.
        tolerance=0.05,
        unit="-",
        meaning="coasting detector recall against the true engine/brake state, samplewise",
    ),
    MetricSpec(
        name="full_power_precision",
        source="full_power_precision",
        direction=_HIGHER,
        # 0.05, as for coasting.
        tolerance=0.05,
        unit="-",
        meaning="full-power detector precision against the true engine state, samplewise",
    ),
    MetricSpec(
        name="full_power_recall",
        source="full_power_recall",
        direction=_HIGHER,
        # 0.05, as for coasting.
        tolerance=0.05,
        unit="-",
        meaning="full-power detector recall against the true engine state, samplewise",
    ),
)
#: Own-vehicle metric (``validate``, thesis 7.1) -> meaning; same quantity as the target's
#: metric of the name without ``own_``, against the own vehicle's CAN truth.
_OWN_MEANINGS: Final[dict[str, str]] = {
    "mass_error_pct": "|mass error| of the own vehicle against its CAN mass",
    "max_power_error_pct": "|max-power error| of the own vehicle against its CAN power",
    "critical_grade_error_pp": "|estimated − measured critical grade| of the own vehicle",
    "coasting_precision": "coasting detector precision on the own vehicle against CAN",
    "coasting_recall": "coasting detector recall on the own vehicle against CAN",
    "full_power_precision": "full-power detector precision on the own vehicle against CAN",
    "full_power_recall": "full-power detector recall on the own vehicle against CAN",
}
#: The own-vehicle metrics, with the tolerances of the target's (same quantities, same reasons).
OWN_METRICS: Final[tuple[MetricSpec, ...]] = tuple(
    replace(spec, name=f"own_{spec.name}", source=f"own_{spec.name}", meaning=meaning)
    for spec in TARGET_METRICS
    if (meaning := _OWN_MEANINGS.get(spec.name)) is not None
)
METRICS: Final[tuple[MetricSpec, ...]] = TARGET_METRICS + OWN_METRICS
METRIC_BY_NAME: Final[dict[str, MetricSpec]] = {m.name: m for m in METRICS}
#: The metrics every analysed log has (own_* only where validate ran).
ANALYSIS_METRICS: Final[tuple[str, ...]] = tuple(m.name for m in TARGET_METRICS)


# --------------------------------------------------------------------------- discovery


@dataclass(frozen=True, kw_only=True)
class LogCase:
    """One log to run: where it is, its truth file, and its baseline key."""

    #: The log file or ROS 2 bag folder (absolute).
    path: Path
    #: Its truth file ``<log>.truth.json`` (absolute).
    truth: Path
    #: Path relative to the baseline file's folder, with ``/`` (the baseline key).
    key: str


@dataclass(frozen=True, kw_only=True)
class Discovery:
    """What the searched folders hold."""

    logs: tuple[Path, ...]
    #: Truth files without a log beside them (reported, not run).
    orphan_truths: tuple[Path, ...]


def discover_logs(roots: Sequence[Path]) -> Discovery:
    """Every log with a truth file beside it under ``roots``, searched recursively.

    The logs are those :func:`vahead_cli.apps.logs.walk_logs` finds (as ``vahead batch``)
    that have ``<name without suffix>.truth.json`` beside them
    (:func:`vahead_cli.apps.logs.truth_beside`); whether the readers accept a log is found
    out when it is run, so a damaged log is reported rather than silently skipped. A root
    may itself be a log.

    Parameters
    ----------
    roots
        Folders (or logs) to search.

    Returns
    -------
    Discovery
        Logs sorted by path, without duplicates, and the truth files no log claimed.

    Raises
    ------
    InputFileError
        A root does not exist, or is a file without a truth file beside it.
    """
    logs: dict[Path, None] = {}
    truths: dict[Path, None] = {}
    for root in map(Path, roots):
        if not root.exists():
            raise InputFileError(f"{root}: no such folder to search for logs")
        if truth_beside(root) is not None:
            logs[root.resolve()] = None
            continue
        if not root.is_dir():
            raise InputFileError(
                f"{root}: not a folder, and no truth file {root.stem}.truth.json beside it"
            )
        for log in walk_logs(root):
            if truth_beside(log) is not None:
                logs[log.resolve()] = None
        truths.update(dict.fromkeys(t.resolve() for t in walk_truths(root)))
    claimed = {p.resolve() for log in logs if (p := truth_beside(log)) is not None}
    orphans = sorted(t for t in truths if t not in claimed)
    return Discovery(logs=tuple(sorted(logs)), orphan_truths=tuple(orphans))


def log_key(log: Path, baseline_dir: Path) -> str:
    """The baseline key of a log: its path relative to the baseline's folder, with ``/``."""
    return PurePath(os.path.relpath(Path(log).resolve(), Path(baseline_dir).resolve())).as_posix()


# --------------------------------------------------------------------------- one log


@dataclass(frozen=True, kw_only=True)
class RunSpec:
    """How every log is analysed (passed to the worker processes, so it pickles)."""

    #: Estimation method of analyze and validate
    #: (:data:`~vahead_cli.estimation.names.METHOD_NAMES`).
    method: str = "robust"
    #: None = the defaults of :class:`~vahead_cli.estimation.pipeline.AnalysisSettings`.
    settings: AnalysisSettings | None = None

    @property
    def options(self) -> JobOptions:
        """The job options of every run: no report (regress reads the numbers only)."""
        return JobOptions(method=self.method, settings=self.settings, report=False)


@dataclass(frozen=True, kw_only=True)
class LogRun:
    """The outcome of one log: its metrics, or why it could not be run."""

    key: str
    path: Path
    #: Metric name -> value (``None`` = not defined on this log).
    metrics: Mapping[str, float | None] = field(default_factory=dict)
    #: One line naming the log and what went wrong, or None.
    error: str | None = None
    #: The error's class name (``CorruptLogError``; ``internal`` for a crash).
    error_type: str | None = None
    #: Longer text of the error (a traceback for a crash), for the JUnit file.
    error_detail: str | None = None
    #: The method ``validate`` scored the own vehicle with (as its validation.json says),
    #: None when the log has no own-vehicle truth (no own-vehicle metrics).
    validated_method: str | None = None
    #: Time the log took [s] (JUnit ``time``).
    duration_s: float = 0.0


def _read_csv(path: Path) -> pd.DataFrame:
    try:
        frame = pd.read_csv(path, dtype={"target_id": "string"})
    except (OSError, ValueError, pd.errors.ParserError) as err:
        raise ResultsError(f"{path}: cannot be read as CSV ({one_line(err)})") from err
    if "target_id" in frame:
        frame["target_id"] = frame["target_id"].astype("string").fillna("").str.strip()
    return frame


def truth_samples_beside(truth: Path) -> Path | None:
    """The simulator's per-sample truth beside a truth file: ``X.truth.csv`` or ``X.truth.csv.gz``.

    ``jobs.analyze_log`` copies only the plain CSV into the run folder; regress reads either.
    """
    base = truth.name.removesuffix(".truth.json")
    for suffix in (".truth.csv", ".truth.csv.gz"):
        candidate = truth.with_name(base + suffix)
        if candidate.is_file():
            return candidate
    return None


def analysis_metrics(
    run_dir: Path, *, truth_samples: Path | None = None
) -> dict[str, float | None]:
    """The analysis metrics (:data:`ANALYSIS_METRICS`) of a run folder of ``vahead analyze``.

    Reads results.json (targets and truth), estimates.csv and the per-sample truth, and
    computes them with :func:`vahead_cli.evaluate.summary_metrics`: the same numbers as the
    report's error tables.

    Parameters
    ----------
    run_dir
        The run folder.
    truth_samples
        The per-sample truth table (CSV, may be gzipped); None = the run folder's
        truth_samples.csv when present.

    Returns
    -------
    dict
        Metric name -> value, ``None`` where undefined (no truth, no estimate, no detection).

    Raises
    ------
    ResultsError
        A file is missing or does not match its schema.
    """
    doc = read_results(run_dir / "results.json")
    targets = doc.targets
    truth = {} if doc.truth is None else doc.truth.targets
    estimates = read_estimates(run_dir / "estimates.csv")
    samples_path = truth_samples if truth_samples is not None else run_dir / "truth_samples.csv"
    samples = _read_csv(samples_path) if samples_path.is_file() else None
    summary = summary_metrics(
        target_errors(targets, truth, estimates),
        interval_errors(targets, truth),
        detector_confusions(estimates, samples),
    )
    return {name: summary[METRIC_BY_NAME[name].source] for name in ANALYSIS_METRICS}


def _abs(value: float | None) -> float | None:
    return None if value is None else abs(value)


def validation_metrics(path: Path) -> dict[str, float | None]:
    """The own-vehicle metrics (``own_*``) of a ``validation.json`` (``vahead.validation/1``).

    Mass and power errors are |:func:`vahead_cli.evaluate.error_pct`| of the stated estimate
    and truth; the grade error is |estimated − measured|; detector precision/recall come from
    the stated tp/fp/fn (:class:`vahead_cli.evaluate.Confusion`), else the stated scores.

    Raises
    ------
    ResultsError
        Unreadable file, another schema, or a value that is not a number or null.
    """
    doc = read_validation(path)
    grade_est, grade_meas = doc.critical_grade_pct_estimated, doc.critical_grade_pct_measured
    out: dict[str, float | None] = {
        "own_mass_error_pct": _abs(error_pct(doc.mass_kg_estimated, doc.mass_kg_true)),
        "own_max_power_error_pct": _abs(error_pct(doc.max_power_w_estimated, doc.max_power_w_true)),
        "own_critical_grade_error_pp": None
        if grade_est is None or grade_meas is None
        else abs(grade_est - grade_meas),
    }
    for name in ("coasting", "full_power"):
        score = doc.detectors.get(name)
        precision = recall = None
        if score is not None and None not in (score.tp, score.fp, score.fn):
            conf = Confusion(tp=int(score.tp or 0), fp=int(score.fp or 0), fn=int(score.fn or 0))
            precision, recall = conf.precision, conf.recall
        elif score is not None:
            precision, recall = score.precision, score.recall
        out[f"own_{name}_precision"] = precision
        out[f"own_{name}_recall"] = recall
    return out


def run_case(case: LogCase, spec: RunSpec) -> LogRun:
    """Analyse (and validate) one log in a temporary folder and compute its metrics.

    A log whose frame has the own vehicle's CAN truth (:data:`VALIDATE_COLUMNS`) is also
    validated (:func:`vahead_cli.apps.validation.validate_log`) with the same method. A
    top-level function so that it runs in spawned worker processes. Never raises for a broken
    log: a :class:`~vahead_cli.errors.VaheadError` becomes ``error`` (one line), any other
    exception an ``internal`` error with its traceback in ``error_detail``.

    Parameters
    ----------
    case
        The log.
    spec
        Method and settings.

    Returns
    -------
    LogRun
        Metrics, or the error.
    """
    start = time.perf_counter()
    try:
        with tempfile.TemporaryDirectory(prefix="vahead-regress-") as tmp:
            run_dir = Path(tmp) / "analyze"
            job = analyze_log([case.path], run_dir, spec.options, truth=case.truth)
            metrics = analysis_metrics(run_dir, truth_samples=truth_samples_beside(case.truth))
            validated_method = None
            if all(job.result.frame.has(c) for c in VALIDATE_COLUMNS):
                own = validate_log([case.path], Path(tmp) / "validate", spec.options)
                path = own.out_dirs[0] / "validation.json"
                metrics.update(validation_metrics(path))
                validated_method = own.methods[0]
    except VaheadError as err:
        return _failed_run(case, one_line(err), type(err).__name__, start=start)
    except Exception as err:
        return _failed_run(
            case,
            f"internal error: {type(err).__name__}: {one_line(err)}",
            "internal",
            start=start,
            detail=traceback.format_exc(),
        )
    return LogRun(
        key=case.key,
        path=case.path,
        metrics=metrics,
        validated_method=validated_method,
        duration_s=time.perf_counter() - start,
    )


def _failed_run(
    case: LogCase, error: str, error_type: str, *, start: float | None = None, detail: str = ""
) -> LogRun:
    """The run of a log that could not be run (``detail``: a traceback, else ``error``)."""
    return LogRun(
        key=case.key,
        path=case.path,
        error=error,
        error_type=error_type,
        error_detail=detail or error,
        duration_s=0.0 if start is None else time.perf_counter() - start,
    )


ProgressFn = Callable[[int, int, LogRun], None]


def run_cases(
    cases: Sequence[LogCase],
    spec: RunSpec,
    *,
    jobs: int | None = None,
    progress: ProgressFn | None = None,
    settings: ExecutorSettings = DEFAULT_EXECUTOR,
) -> list[LogRun]:
    """Run every log, in parallel over worker processes when ``jobs`` > 1.

    Parameters
    ----------
    cases
        The logs.
    spec
        Method and settings for all of them.
    jobs
        Worker processes; None = :func:`vahead_cli.apps.executor.default_jobs`; 1 runs in
        this process.
    progress
        Called as ``progress(done, total, run)`` after each log.
    settings
        The executor's (e.g. ``start_method="spawn"``, as macOS and Windows start workers).

    Returns
    -------
    list of LogRun
        One per case, in the order of ``cases``.
    """
    tasks = [_Task(index=i, case=case, spec=spec) for i, case in enumerate(cases)]
    runs: dict[int, LogRun] = {}
    run = execute(tasks, _run_task, _failed_task, jobs=jobs, settings=settings)
    for task, log_run in run.finished:
        runs[task.index] = log_run
        if progress is not None:
            progress(len(runs), len(cases), log_run)
    return [runs[i] for i in range(len(cases))]


@dataclass(frozen=True, kw_only=True)
class _Task:
    """One log for the executor: its place in the list, the log and the spec."""

    index: int
    case: LogCase
    spec: RunSpec


def _run_task(task: _Task) -> LogRun:
    return run_case(task.case, task.spec)


def _failed_task(task: _Task, reason: str, error_type: str) -> LogRun:
    return _failed_run(task.case, f"worker process failed: {one_line(reason)}", "internal")


# --------------------------------------------------------------------------- baseline


@dataclass(frozen=True, kw_only=True)
class MetricBaseline:
    """The stored value of one metric of one log."""

    value: float | None
    tolerance: float
    direction: Direction


@dataclass(frozen=True, kw_only=True)
class Baseline:
    """A baseline file: per log key, per metric, the stored value."""

    path: Path
    logs: Mapping[str, Mapping[str, MetricBaseline]]
    method: str | None = None
    detector: str | None = None
    vahead_version: str | None = None


def load_baseline(path: Path) -> Baseline:
    """Read and check a baseline file (schema ``vahead.regress-baseline/1``).

    Raises
    ------
    InputFileError
        Missing or unreadable file, invalid JSON, another schema, an unknown metric name, a
        direction other than the metric's, or a value/tolerance that is not a number.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError as err:
        raise InputFileError(
            f"{path}: baseline not found; create it with vahead regress --update-baseline"
        ) from err
    except (OSError, UnicodeDecodeError) as err:
        raise InputFileError(f"{path}: cannot read the baseline ({one_line(err)})") from err
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as err:
        raise InputFileError(
            f"{path}: baseline is not JSON ({err.msg} at line {err.lineno} column {err.colno})"
        ) from err
    if not isinstance(doc, dict) or doc.get("schema") != BASELINE_SCHEMA:
        found = doc.get("schema") if isinstance(doc, dict) else type(doc).__name__
        raise InputFileError(f"{path}: expected schema {BASELINE_SCHEMA!r}, found {found!r}")
    raw_logs = doc.get("logs")
    if not isinstance(raw_logs, dict):
        raise InputFileError(
            f"{path}: 'logs' is {type(raw_logs).__name__}, expected an object of log -> metrics"
        )
    logs: dict[str, dict[str, MetricBaseline]] = {}
    for key, entry in raw_logs.items():
        if not isinstance(entry, dict):
            raise InputFileError(
                f"{path}: logs[{key!r}] is {type(entry).__name__}, expected object"
            )
        logs[str(key)] = {
            str(name): _metric_baseline(path, str(key), str(name), raw)
            for name, raw in entry.items()
        }
    return Baseline(
        path=path,
        logs=logs,
        method=_text_or_none(doc, "method", path),
        detector=_text_or_none(doc, "detector", path),
        vahead_version=_text_or_none(doc, "vahead_version", path),
    )


def _text_or_none(doc: Mapping[str, Any], key: str, path: Path) -> str | None:
    value = doc.get(key)
    if value is not None and not isinstance(value, str):
        raise InputFileError(f"{path}: {key} is {value!r}, expected text or null")
    return value


def _metric_baseline(path: Path, key: str, name: str, raw: Any) -> MetricBaseline:
    at = f"{path}: logs[{key!r}].{name}"
    spec = METRIC_BY_NAME.get(name)
    if spec is None:
        raise InputFileError(f"{at}: unknown metric; known: {', '.join(METRIC_BY_NAME)}")
    if not isinstance(raw, dict) or raw.keys() != {"value", "tolerance", "direction"}:
        raise InputFileError(f"{at} is {raw!r}, expected {{'value', 'tolerance', 'direction'}}")
    try:
        value = parse_number(raw["value"], f"{at}.value")
        tolerance = parse_number(raw["tolerance"], f"{at}.tolerance")
    except ResultsError as err:
        raise InputFileError(str(err)) from err
    if tolerance is None or tolerance < 0:
        raise InputFileError(f"{at}.tolerance is {raw['tolerance']!r}, expected a number >= 0")
    if raw["direction"] != spec.direction:
        raise InputFileError(
            f"{at}.direction is {raw['direction']!r}, expected {spec.direction!r} for this metric"
        )
    return MetricBaseline(value=value, tolerance=tolerance, direction=spec.direction)


def baseline_document(
    runs: Sequence[LogRun],
    old: Baseline | None,
    *,
    method: str,
) -> dict[str, Any]:
    """A new baseline from this run's metrics, keeping the tolerances of ``old``.

    Metrics new to a log get the default tolerance of :data:`METRICS`.

    Parameters
    ----------
    runs
        Runs without error.
    old
        The previous baseline, or None.
    method
        Recorded in the file, with the situation detector it runs.
    """
    logs: dict[str, dict[str, dict[str, Any]]] = {}
    for run in sorted(runs, key=lambda r: r.key):
        previous = {} if old is None else old.logs.get(run.key, {})
        entry: dict[str, dict[str, Any]] = {}
        for spec in METRICS:
            if spec.name not in run.metrics:
                continue
            kept = previous.get(spec.name)
            entry[spec.name] = {
                "value": run.metrics[spec.name],
                "tolerance": spec.tolerance if kept is None else kept.tolerance,
                "direction": spec.direction,
            }
        logs[run.key] = entry
    return {
        "schema": BASELINE_SCHEMA,
        "vahead_version": __version__,
        "method": method,
        "detector": detector_of(method),
        "logs": logs,
    }


# --------------------------------------------------------------------------- comparison


@dataclass(frozen=True, kw_only=True)
class MetricRow:
    """One metric of one log against its baseline."""

    log: str
    metric: str
    baseline: float | None
    now: float | None
    #: None for a metric without baseline entry.
    tolerance: float | None
    direction: Direction
    verdict: Verdict

    @property
    def delta(self) -> float | None:
        """now − baseline, or None when either is null."""
        if self.baseline is None or self.now is None:
            return None
        return self.now - self.baseline

    @property
    def failed(self) -> bool:
        """True for a regression or a lost value."""
        return self.verdict in FAILING


def verdict(
    baseline: float | None, now: float | None, tolerance: float, direction: Direction
) -> Verdict:
    """The verdict of one metric (module docstring).

    Parameters
    ----------
    baseline, now
        The stored and the current value (None = null).
    tolerance
        Allowed move in the worse direction, in the metric's unit (>= 0).
    direction
        Which way is better.
    """
    if baseline is None and now is None:
        return "ok"
    if now is None:
        return "vanished"
    if baseline is None:
        return "appeared"
    worsening = now - baseline if direction == "lower_is_better" else baseline - now
    # A move of exactly the tolerance is within it, also after rounding (0.9 − 0.7 > 0.2).
    limit = tolerance + ROUNDING_SLACK * max(1.0, abs(baseline), abs(now))
    if worsening > limit:
        return "regressed"
    if -worsening > limit:
        return "improved"
    return "ok"


def compare_run(run: LogRun, entry: Mapping[str, MetricBaseline] | None) -> list[MetricRow]:
    """Rows of one run against its baseline entry (None = a log new to the baseline).

    Baseline metrics the run did not compute count as null now (e.g. own-vehicle metrics when
    validate could not run).
    """
    rows = []
    for spec in METRICS:
        stored = None if entry is None else entry.get(spec.name)
        if spec.name not in run.metrics and stored is None:
            continue
        now = run.metrics.get(spec.name)
        judged: Verdict = "new"
        baseline: float | None = None
        tolerance: float | None = None
        if stored is not None:
            baseline, tolerance = stored.value, stored.tolerance
            judged = verdict(stored.value, now, stored.tolerance, spec.direction)
        rows.append(
            MetricRow(
                log=run.key,
                metric=spec.name,
                baseline=baseline,
                now=now,
                tolerance=tolerance,
                direction=spec.direction,
                verdict=judged,
            )
        )
    return rows


@dataclass(frozen=True, kw_only=True)
class RegressReport:
    """Everything one ``vahead regress`` found."""

    baseline_path: Path
    runs: tuple[LogRun, ...]
    rows: tuple[MetricRow, ...]
    #: Baseline keys whose log no longer exists on disk (fail).
    missing: tuple[str, ...] = ()
    #: Baseline keys that exist but have no truth file beside them any more (fail).
    untruthed: tuple[str, ...] = ()
    #: Baseline keys outside the searched folders (not run, not failed).
    unsearched: tuple[str, ...] = ()
    orphan_truths: tuple[Path, ...] = ()
    notes: tuple[str, ...] = ()
    method: str = "robust"
    #: Logs in the baseline file (0 without one).
    baseline_logs: int = 0
    #: True with --allow-new: a log without baseline entry is accepted (a first run).
    allow_new: bool = False
    #: True when --update-baseline wrote the baseline file.
    baseline_written: bool = False
    #: Why --update-baseline did not write, or None.
    baseline_refused: str | None = None
    duration_s: float = 0.0
    timestamp: str = ""

    @property
    def errors(self) -> tuple[LogRun, ...]:
        """Logs that could not be run."""
        return tuple(r for r in self.runs if r.error is not None)

    @property
    def regressions(self) -> tuple[MetricRow, ...]:
        """Rows that fail the run."""
        return tuple(r for r in self.rows if r.failed)

    @property
    def new_logs(self) -> tuple[str, ...]:
        """Keys of logs run without a baseline entry."""
        keys = {r.log for r in self.rows if r.verdict == "new"}
        known = {r.log for r in self.rows if r.verdict != "new"}
        return tuple(sorted(keys - known))

    @property
    def rejected_new(self) -> tuple[str, ...]:
        """New logs that fail the run: every new log, unless ``allow_new``."""
        return () if self.allow_new else self.new_logs

    @property
    def compared(self) -> int:
        """Metrics compared with a baseline value."""
        return sum(r.verdict != "new" for r in self.rows)

    @property
    def compared_nothing(self) -> bool:
        """A baseline was given, but no metric of it was compared (and not ``allow_new``)."""
        return self.baseline_logs > 0 and self.compared == 0 and not self.allow_new

    @property
    def failed_logs(self) -> int:
        """Logs that fail the run: not run, gone, without truth, or new without --allow-new."""
        lost = len(self.missing) + len(self.untruthed) + len(self.rejected_new)
        return len(self.errors) + lost + (len(self.unsearched) if self.compared_nothing else 0)

    @property
    def passed(self) -> bool:
        """No regression, no failed log, something compared (or the baseline written)."""
        if self.baseline_written:
            return True
        return not (self.regressions or self.failed_logs or self.compared_nothing)

    @property
    def exit_code(self) -> int:
        """0 pass (or baseline written), 1 regression or failed log."""
        if self.baseline_refused is not None:
            return 1
        return 0 if self.passed else 1

    def moved(self, *, verbose: bool = False) -> list[MetricRow]:
        """Rows to show: every row with ``verbose``, else those not ``ok`` of known logs."""
        if verbose:
            return list(self.rows)
        new_logs = set(self.new_logs)
        return [r for r in self.rows if r.verdict != "ok" and r.log not in new_logs]

    def render_text(self, *, verbose: bool = False) -> str:
        """The terminal report: what moved, failed logs, notes, and the summary line."""
        lines: list[str] = []
        rows = self.moved(verbose=verbose)
        if rows:
            lines.append(_table(rows))
            lines.append("")
        for run in self.errors:
            lines.append(f"ERROR {run.key}: {run.error}")
        for key in self.missing:
            lines.append(f"ERROR {key}: in the baseline but not found on disk")
        for key in self.untruthed:
            lines.append(f"ERROR {key}: in the baseline but no truth file beside it any more")
        for key in self.new_logs:
            if self.allow_new:
                lines.append(f"new log {key}: no baseline entry (accepted: --allow-new)")
            else:
                lines.append(
                    f"ERROR {key}: new log without baseline entry (accept it with "
                    "--allow-new, or add it with --update-baseline)"
                )
        if self.compared_nothing:
            lines.append(
                f"ERROR compared no metric: none of the {self.baseline_logs} log(s) of "
                f"{self.baseline_path} is among the logs run"
            )
            lines.extend(
                f"ERROR baseline log {key} missing: not searched" for key in self.unsearched
            )
        else:
            lines.extend(
                f"note: {key} is in the baseline but outside the searched folders"
                for key in self.unsearched
            )
        for truth in self.orphan_truths:
            lines.append(f"note: {truth}: truth file without a log beside it")
        lines.extend(f"note: {n}" for n in self.notes)
        if any(r.verdict in ("improved", "appeared") for r in self.rows):
            lines.append("improved: consider --update-baseline")
        lines.append(self.summary())
        return "\n".join(lines)

    def summary(self) -> str:
        """One line: counts and the overall verdict."""
        improved = sum(r.verdict in ("improved", "appeared") for r in self.rows)
        parts = [
            f"{len(self.runs)} log(s)",
            f"{self.compared} metric(s) compared",
            f"{len(self.regressions)} regressed",
            f"{improved} improved",
            f"{self.failed_logs} log(s) failed",
            f"{len(self.new_logs)} new",
        ]
        if self.baseline_written:
            outcome = f"baseline written to {self.baseline_path}"
        elif self.baseline_refused is not None:
            outcome = f"FAIL: baseline not updated ({self.baseline_refused})"
        else:
            outcome = "PASS" if self.passed else "FAIL"
        return f"regress: {', '.join(parts)}: {outcome}"


_LABELS: Final[dict[str, str]] = {
    "ok": "ok",
    "regressed": "REGRESSED",
    "vanished": "REGRESSED (now null)",
    "improved": "improved",
    "appeared": "improved (was null)",
    "new": "new metric",
}


def _table(rows: Sequence[MetricRow]) -> str:
    headers = ("log", "metric", "baseline", "now", "Δ", "tolerance", "verdict")
    cells = [
        (
            r.log,
            r.metric,
            "—" if r.verdict == "new" else metric_text(r.baseline),
            metric_text(r.now),
            metric_text(r.delta, signed=True) if r.delta is not None else "—",
            "—" if r.tolerance is None else f"±{r.tolerance:.3f}",
            _LABELS[r.verdict],
        )
        for r in rows
    ]
    return text_table(headers, cells, left=frozenset({0, 1, 6}))


# --------------------------------------------------------------------------- the runner


def regress(
    dirs: Sequence[Path],
    *,
    baseline: Path | None = None,
    jobs: int | None = None,
    junit: Path | None = None,
    update_baseline: bool = False,
    allow_new: bool = False,
    method: str = "robust",
    settings: AnalysisSettings | None = None,
    progress: ProgressFn | None = None,
) -> RegressReport:
    """``vahead regress``: run every log with truth under ``dirs`` and compare with a baseline.

    Parameters
    ----------
    dirs
        Folders to search recursively (or logs).
    baseline
        The baseline file; default ``<first dir>/baseline.json``.
    jobs
        Worker processes; None = the number of usable cores; 1 = in this process.
    junit
        Write a JUnit XML file here.
    update_baseline
        Rewrite the baseline with this run's values, keeping tolerances. Refused (nothing
        written, exit code 1) when a log could not be run.
    allow_new
        Accept logs without baseline entry (and a missing baseline file): a first run.
        Otherwise a new log fails, and so does a run that compared no metric.
    method
        As ``vahead analyze --method``; also the method ``validate`` scores the own vehicle by.
    settings
        Analysis settings for every log (e.g. a perturbed C_d); None = the defaults.
    progress
        Called as ``progress(done, total, run)`` after each log.

    Returns
    -------
    RegressReport
        Its ``exit_code`` is 0 (pass) or 1 (regression or failed log).

    Raises
    ------
    VaheadError
        Bad input: no folder given, a folder missing, no log with truth found, unknown
        method, missing or malformed baseline (exit 2).
    """
    start = time.perf_counter()
    timestamp = datetime.now(timezone.utc).replace(microsecond=0).isoformat()
    if not dirs:
        raise InputFileError("no folder given to search for logs")
    method = method_name(method)
    baseline_path = _baseline_path(dirs, baseline)
    if junit is not None:
        check_output_file(Path(junit), "--junit")
    if update_baseline:
        check_output_file(baseline_path, "--baseline")
    found = discover_logs(dirs)
    if not found.logs:
        raise InputFileError(
            f"no log with a truth file (<log>.truth.json) beside it in {', '.join(map(str, dirs))}"
        )
    first_run = update_baseline or allow_new
    old = None if first_run and not baseline_path.exists() else load_baseline(baseline_path)
    cases = [
        LogCase(path=log, truth=_truth_of(log), key=log_key(log, baseline_path.parent))
        for log in found.logs
    ]
    runs = run_cases(cases, RunSpec(method=method, settings=settings), jobs=jobs, progress=progress)
    rows: list[MetricRow] = []
    for run in runs:
        if run.error is None:
            rows.extend(compare_run(run, None if old is None else old.logs.get(run.key)))
    missing, untruthed, unsearched = _baseline_logs_not_run(old, runs, dirs)
    report = RegressReport(
        baseline_path=baseline_path,
        runs=tuple(runs),
        rows=tuple(rows),
        missing=missing,
        untruthed=untruthed,
        unsearched=unsearched,
        orphan_truths=found.orphan_truths,
        notes=_method_notes(old, method),
        method=method,
        baseline_logs=0 if old is None else len(old.logs),
        allow_new=allow_new,
        duration_s=time.perf_counter() - start,
        timestamp=timestamp,
    )
    if update_baseline:
        report = _update(report, old)
    if junit is not None:
        write_bytes_atomic(Path(junit), junit_bytes(report))
    return report


def _baseline_path(dirs: Sequence[Path], baseline: Path | None) -> Path:
    """``--baseline``, or ``baseline.json`` in the first searched folder."""
    if baseline is not None:
        return Path(baseline)
    first = Path(dirs[0])
    return (first if first.is_dir() else first.parent) / BASELINE_NAME


def _method_notes(old: Baseline | None, method: str) -> tuple[str, ...]:
    """A note when the baseline was made with another method than this run's."""
    if old is None or old.method is None:
        return ()
    made_with = ALIASES.get(old.method, old.method)
    if made_with == method:
        return ()
    return (f"the baseline was made with method {old.method!r}; this run used {method!r}",)


def _truth_of(log: Path) -> Path:
    truth = truth_beside(log)
    if truth is None:  # discover_logs only returns logs with truth; a race with a deletion
        raise InputFileError(f"{log}: its truth file disappeared while regress was running")
    return truth


def _baseline_logs_not_run(
    old: Baseline | None, runs: Sequence[LogRun], dirs: Sequence[Path]
) -> tuple[tuple[str, ...], tuple[str, ...], tuple[str, ...]]:
    if old is None:
        return (), (), ()
    ran = {r.key for r in runs}
    roots = [Path(d).resolve() for d in dirs]
    missing, untruthed, unsearched = [], [], []
    for key in sorted(old.logs):
        if key in ran:
            continue
        path = (old.path.parent / key).resolve()
        if not path.exists():
            missing.append(key)
        elif any(path == root or path.is_relative_to(root) for root in roots):
            untruthed.append(key)
        else:
            unsearched.append(key)
    return tuple(missing), tuple(untruthed), tuple(unsearched)


def _update(report: RegressReport, old: Baseline | None) -> RegressReport:
    if report.errors:
        return replace(
            report,
            baseline_refused=f"{len(report.errors)} log(s) could not be run; fix or remove them",
        )
    kept = list(report.runs)
    if old is not None:
        # Logs outside the searched folders keep their entries: this run did not look at them.
        for key in report.unsearched:
            kept.append(
                LogRun(
                    key=key,
                    path=old.path.parent / key,
                    metrics={name: m.value for name, m in old.logs[key].items()},
                )
            )
    doc = baseline_document(kept, old, method=report.method)
    write_json_atomic(report.baseline_path, doc)
    return replace(report, baseline_written=True)


__all__ = [
    "ANALYSIS_METRICS",
    "BASELINE_SCHEMA",
    "METRICS",
    "METRIC_BY_NAME",
    "OWN_METRICS",
    "TARGET_METRICS",
    "Baseline",
    "Discovery",
    "LogCase",
    "LogRun",
    "MetricBaseline",
    "MetricRow",
    "MetricSpec",
    "RegressReport",
    "RunSpec",
    "analysis_metrics",
    "baseline_document",
    "compare_run",
    "discover_logs",
    "load_baseline",
    "log_key",
    "regress",
    "run_case",
    "run_cases",
    "truth_samples_beside",
    "validation_metrics",
    "verdict",
]
