"""Error tables and summaries of a run: ``errors.md``, ``errors.csv`` and terminal text.

The numbers come from :mod:`vahead_cli.evaluate`; this module only chooses the truth source,
formats (unknown values are ``—``, never 0) and writes the plain warnings of a run.

``errors.csv`` is tidy: one row per number, columns ``table, target_id, interval, t_start_s,
t_end_s, metric, value, unit`` with ``table`` one of ``target``, ``interval``, ``detector``,
``summary``; values in SI units (kg, W, s, %, pp), empty where unknown.
"""

from __future__ import annotations

import csv
import io
import math
import re
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Final

import numpy as np
import pandas as pd

from vahead_cli.errors import ResultsError
from vahead_cli.estimation.types import WarningRecord
from vahead_cli.evaluate import (
    DETECTORS,
    Confusion,
    IntervalError,
    TargetError,
    detector_confusions,
    interval_errors,
    summary_metrics,
    target_errors,
)
from vahead_cli.report.load import RunData
from vahead_cli.runfolder.document import (
    METHOD_FIELDS,
    ResultsDocument,
    TargetRecord,
)
from vahead_cli.runfolder.document import Interval as DocumentInterval
from vahead_cli.runfolder.parse import finite_or_none
from vahead_cli.runfolder.truth import ANY_TARGET

#: Shown for every value that is unknown or not estimable.
NA: Final = "—"
#: One metric horsepower [W] (thesis Table 7.1 rates engines in metric hp).
HP_W: Final = 735.49875

DETECTOR_TITLES: Final = {"coasting": "coasting (F_w = 0)", "full_power": "full power (F_w,max)"}


@dataclass(frozen=True, kw_only=True)
class DetectorRow:
    """One detector's confusion with where its truth came from."""

    name: str
    confusion: Confusion
    #: ``estimates.csv`` (own-vehicle truth), ``truth_samples.csv`` or ``validation.json``.
    truth_source: str


@dataclass(frozen=True, kw_only=True)
class ErrorTables:
    """All error numbers of a run with truth."""

    targets: list[TargetError]
    intervals: list[IntervalError]
    detectors: list[DetectorRow]
    metrics: dict[str, float | None]
    #: Where the mass/power truth came from (for the table heading).
    truth_source: str
    notes: list[str] = field(default_factory=list)


# --------------------------------------------------------------------------- formatting


def fmt(value: float | None, digits: int = 1, *, scale: float = 1.0, signed: bool = False) -> str:
    """A number with fixed decimals, or :data:`NA` for ``None``/NaN.

    Parameters
    ----------
    value
        The value in SI units.
    digits
        Decimals shown.
    scale
        Multiplier before formatting (``1e-3`` for kg -> t).
    signed
        Show a ``+`` on positive values (errors).
    """
    if value is None or not math.isfinite(value):
        return NA
    scaled = value * scale
    if round(scaled, digits) == 0.0:
        return f"{0.0:.{digits}f}"  # no "-0.0" nor "+0.0"
    sign = "+" if signed else ""
    return f"{scaled:{sign}.{digits}f}"


def fmt_sci(value: float | None) -> str:
    """A small number such as κ [1/m] in scientific notation, or :data:`NA`."""
    if value is None or not math.isfinite(value):
        return NA
    return f"{value:.3e}"


def _fmt_ratio(value: float | None) -> str:
    return fmt(value, 3)


def _fmt_count(value: int | None) -> str:
    return NA if value is None else str(value)


def markdown_table(headers: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    """A GitHub-flavoured markdown table (``|`` in cells escaped)."""

    def cell(text: str) -> str:
        return text.replace("|", "\\|").replace("\n", " ")

    lines = ["| " + " | ".join(cell(h) for h in headers) + " |"]
    lines.append("|" + "|".join("---" for _ in headers) + "|")
    lines += ["| " + " | ".join(cell(c) for c in row) + " |" for row in rows]
    return "\n".join(lines)


def text_table(headers: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    """A plain aligned table for the terminal: first column left, the others right."""
    widths = [max(len(str(r[i])) for r in [headers, *rows]) for i in range(len(headers))]

    def line(row: Sequence[str]) -> str:
        cells = [
            str(c).ljust(w) if i == 0 else str(c).rjust(w)
            for i, (c, w) in enumerate(zip(row, widths, strict=True))
        ]
        return "  ".join(cells).rstrip()

    rule = "  ".join("-" * w for w in widths)
    return "\n".join([line(headers), rule, *(line(r) for r in rows)])


# --------------------------------------------------------------------------- computing


def _detectors(run: RunData) -> list[DetectorRow]:
    computed = detector_confusions(run.estimates, run.truth_samples, own=run.is_own_vehicle)
    own = any(f"true_{n}" in run.estimates for n in DETECTORS)
    rows = []
    for name in DETECTORS:
        if name in computed:
            source = "estimates.csv" if own else "truth_samples.csv"
            rows.append(DetectorRow(name=name, confusion=computed[name], truth_source=source))
            continue
        stated = None if run.validation is None else run.validation.detectors.get(name)
        if stated is not None and None not in (stated.tp, stated.fp, stated.fn):
            confusion = Confusion(
                tp=int(stated.tp or 0), fp=int(stated.fp or 0), fn=int(stated.fn or 0)
            )
            rows.append(DetectorRow(name=name, confusion=confusion, truth_source="validation.json"))
    return rows


def error_tables(run: RunData) -> ErrorTables | None:
    """The error numbers of a run, or ``None`` when it has no truth at all.

    Truth is the results.json ``truth`` (analyze ``--truth``), else validation.json's true
    mass and power (validate); detector truth comes from the own-vehicle columns of
    estimates.csv, else truth_samples.csv, else the counts validation.json states.
    """
    detectors = _detectors(run)
    if not run.truth and not detectors:
        return None
    targets = target_errors(run.targets, run.truth, run.estimates)
    intervals = interval_errors(run.targets, run.truth)
    confusions = {row.name: row.confusion for row in detectors}
    metrics = summary_metrics(targets, intervals, confusions)
    if not run.truth:
        source = "none (detector truth only)"
    elif run.validation is not None and set(run.truth) == {ANY_TARGET} and run.has_own_truth:
        source = "validation.json (own vehicle, CAN)"
    else:
        source = run.info.truth_file or "results.json truth"
    return ErrorTables(
        targets=targets,
        intervals=intervals,
        detectors=detectors,
        metrics=metrics,
        truth_source=source,
        notes=_truth_id_notes(run, detectors),
    )


def _truth_id_notes(run: RunData, detectors: Sequence[DetectorRow]) -> list[str]:
    samples = run.truth_samples
    if samples is None or "target_id" not in samples or run.is_own_vehicle:
        return []
    if not any(d.truth_source == "truth_samples.csv" for d in detectors):
        return []
    est_ids = set(run.estimates["target_id"]) - {""}
    true_ids = set(samples["target_id"]) - {""}
    if est_ids and true_ids and not est_ids & true_ids:
        return [
            "truth_samples.csv target ids never match estimates.csv target ids, so no sample "
            "was compared: detector scores are unknown"
        ]
    return []


# --------------------------------------------------------------------------- tables


TARGET_HEADERS: Final = (
    "target",
    "segment [s]",
    "mass est. [t]",
    "mass true [t]",
    "mass error [%]",
    "power est. [kW]",
    "power true [kW]",
    "power error [%]",
    "crit. grade est. [%]",
    "crit. grade meas. [%]",
    "crit. grade true [%]",
    "crit. grade error [pp]",
    "grade error against",
    "first mass [s]",
    "first power [s]",
)
INTERVAL_HEADERS: Final = (
    "target",
    "interval",
    "time [s]",
    "accepted",
    "κ mean [1/m]",
    "mass est. [t]",
    "mass true [t]",
    "mass error [%]",
)
DETECTOR_HEADERS: Final = (
    "detector",
    "precision",
    "recall",
    "tp",
    "fp",
    "fn",
    "samples",
    "truth from",
)
SUMMARY_ROWS: Final = (
    ("mass_error_pct_mae", "mass: mean absolute error over targets [%]"),
    ("mass_error_pct_mean", "mass: mean error (bias) [%]"),
    ("mass_error_pct_max_abs", "mass: largest absolute error [%]"),
    ("max_power_error_pct_mae", "max power: mean absolute error [%]"),
    ("max_power_error_pct_mean", "max power: mean error (bias) [%]"),
    ("max_power_error_pct_max_abs", "max power: largest absolute error [%]"),
    ("critical_grade_error_pp_mae", "critical grade: mean absolute error [pp]"),
    ("time_to_first_mass_s_mean", "mean time to first mass estimate [s]"),
    ("time_to_first_power_s_mean", "mean time to first power estimate [s]"),
    ("interval_mass_error_pct_mae", "accepted intervals: mean absolute mass error [%]"),
    ("interval_mass_error_pct_mae_all", "all intervals: mean absolute mass error [%]"),
)


def _span(t0: float, t1: float) -> str:
    return f"{fmt(t0, 1)}–{fmt(t1, 1)}"


def target_rows(tables: ErrorTables) -> list[list[str]]:
    """The per-target error table as strings."""
    return [
        [
            t.target_id,
            _span(t.t_start_s, t.t_end_s),
            fmt(t.mass_kg_estimated, 2, scale=1e-3),
            fmt(t.mass_kg_true, 2, scale=1e-3),
            fmt(t.mass_error_pct, 1, signed=True),
            fmt(t.max_power_w_estimated, 0, scale=1e-3),
            fmt(t.max_power_w_true, 0, scale=1e-3),
            fmt(t.max_power_error_pct, 1, signed=True),
            fmt(t.critical_grade_pct_estimated, 2),
            fmt(t.critical_grade_pct_measured, 2),
            fmt(t.critical_grade_pct_true, 2),
            fmt(t.critical_grade_error_pp, 2, signed=True),
            t.critical_grade_reference or NA,
            fmt(t.time_to_first_mass_s, 1),
            fmt(t.time_to_first_power_s, 1),
        ]
        for t in tables.targets
    ]


def interval_rows(tables: ErrorTables) -> list[list[str]]:
    """The per-coasting-interval error table as strings."""
    return [
        [
            iv.target_id,
            str(iv.index + 1),
            _span(iv.t_start_s, iv.t_end_s),
            "yes" if iv.accepted else "no",
            fmt_sci(iv.kappa_mean),
            fmt(iv.mass_kg_estimated, 2, scale=1e-3),
            fmt(iv.mass_kg_true, 2, scale=1e-3),
            fmt(iv.mass_error_pct, 1, signed=True),
        ]
        for iv in tables.intervals
    ]


def detector_rows(tables: ErrorTables) -> list[list[str]]:
    """The detector confusion table as strings."""
    return [
        [
            DETECTOR_TITLES.get(d.name, d.name),
            _fmt_ratio(d.confusion.precision),
            _fmt_ratio(d.confusion.recall),
            str(d.confusion.tp),
            str(d.confusion.fp),
            str(d.confusion.fn),
            _fmt_count(d.confusion.samples),
            d.truth_source,
        ]
        for d in tables.detectors
    ]


def _summary_label(key: str, label: str, metrics: Mapping[str, float | None]) -> str:
    """A summary row's label; the critical grade's says what its error is against."""
    if key != "critical_grade_error_pp_mae":
        return label
    n_true = int(metrics.get("critical_grade_scored_true") or 0)
    n_measured = int(metrics.get("critical_grade_scored_measured") or 0)
    return f"{label} (against the true grade: {n_true}, the measured one: {n_measured} targets)"


def summary_rows(tables: ErrorTables) -> list[list[str]]:
    """The summary metrics as (name, value) strings."""
    m = tables.metrics
    rows = [[_summary_label(key, label, m), fmt(m.get(key), 2)] for key, label in SUMMARY_ROWS]
    rows.insert(
        0,
        [
            "targets (with truth / mass estimated / power estimated)",
            f"{int(m['targets_total'] or 0)} ({int(m['targets_with_truth'] or 0)} / "
            f"{int(m['targets_mass_estimated'] or 0)} / {int(m['targets_power_estimated'] or 0)})",
        ],
    )
    rows.append(
        [
            "coasting intervals (accepted / all)",
            f"{int(m['intervals_accepted'] or 0)} / {int(m['intervals_total'] or 0)}",
        ]
    )
    return rows


def _sections(tables: ErrorTables) -> list[tuple[str, Sequence[str], list[list[str]]]]:
    sections: list[tuple[str, Sequence[str], list[list[str]]]] = [
        ("Summary", ("metric", "value"), summary_rows(tables)),
        ("Per target", TARGET_HEADERS, target_rows(tables)),
    ]
    if tables.intervals:
        sections.append(("Per coasting interval", INTERVAL_HEADERS, interval_rows(tables)))
    if tables.detectors:
        sections.append(
            ("Situation detectors (sample-wise)", DETECTOR_HEADERS, detector_rows(tables))
        )
    return sections


def errors_markdown(tables: ErrorTables, *, title: str) -> str:
    """errors.md: the summary, per-target, per-interval and detector tables in markdown."""
    parts = [f"# Error analysis — {title}", "", f"Truth: {tables.truth_source}. Unknown: {NA}."]
    parts += [f"Note: {n}." for n in tables.notes]
    for heading, headers, rows in _sections(tables):
        parts += ["", f"## {heading}", "", markdown_table(headers, rows)]
    parts += [
        "",
        "Error = 100·(estimated − true)/true; critical-grade error = estimated − true critical "
        "grade [pp] where the truth gives it, else estimated − measured (a lower bound); "
        "detectors: sample-wise over samples with a target and a known true state "
        "(see docs/report.md).",
        "",
    ]
    return "\n".join(parts)


def errors_text(tables: ErrorTables) -> str:
    """The error tables as aligned plain text for the terminal."""
    parts = [f"Truth: {tables.truth_source}"]
    parts += [f"Note: {n}" for n in tables.notes]
    for heading, headers, rows in _sections(tables):
        parts += ["", heading, text_table(headers, rows)]
    return "\n".join(parts) + "\n"


#: errors.csv's mass metrics, the same in a target row and in a coasting-interval row:
#: attribute of :class:`TargetError` / :class:`IntervalError` (= metric name) -> unit.
_MASS_METRIC_UNITS: Final = {"mass_kg_estimated": "kg", "mass_kg_true": "kg", "mass_error_pct": "%"}
#: The metrics of a ``target`` row of errors.csv, in order: :class:`TargetError` attribute
#: (= metric name) -> unit.
_TARGET_METRIC_UNITS: Final = {
    **_MASS_METRIC_UNITS,
    "max_power_w_estimated": "W",
    "max_power_w_true": "W",
    "max_power_error_pct": "%",
    "critical_grade_pct_estimated": "%",
    "critical_grade_pct_measured": "%",
    "critical_grade_pct_true": "%",
    "critical_grade_error_pp": "pp",
    "time_to_first_mass_s": "s",
    "time_to_first_power_s": "s",
}
#: The metrics of an ``interval`` row, in order: :class:`IntervalError` attribute -> unit
#: (``accepted`` is written as 0/1).
_INTERVAL_METRIC_UNITS: Final = {"accepted": "0/1", "kappa_mean": "1/m", **_MASS_METRIC_UNITS}


def _record_metrics(
    record: TargetError | IntervalError, units: Mapping[str, str]
) -> Iterable[tuple[str, float | None, str]]:
    """(metric, value, unit) of each attribute of ``record`` named in ``units``."""
    return ((name, getattr(record, name), unit) for name, unit in units.items())


def errors_csv(tables: ErrorTables) -> str:
    """errors.csv: one tidy row per number (see the module docstring)."""
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(
        ["table", "target_id", "interval", "t_start_s", "t_end_s", "metric", "value", "unit"]
    )

    def num(value: float | None) -> str:
        return "" if value is None or not math.isfinite(value) else repr(float(value))

    def rows(where: list[Any], metrics: Iterable[tuple[str, float | None, str]]) -> None:
        """One row per metric; ``where`` fills table, target_id, interval, t_start_s, t_end_s."""
        for metric, value, unit in metrics:
            writer.writerow([*where, metric, num(value), unit])

    for t in tables.targets:
        where = ["target", t.target_id, "", num(t.t_start_s), num(t.t_end_s)]
        rows(where, _record_metrics(t, _TARGET_METRIC_UNITS))
    for iv in tables.intervals:
        where = ["interval", iv.target_id, str(iv.index), num(iv.t_start_s), num(iv.t_end_s)]
        rows(where, _record_metrics(iv, _INTERVAL_METRIC_UNITS))
    for d in tables.detectors:
        c = d.confusion
        confusion = (
            ("precision", c.precision, "1"),
            ("recall", c.recall, "1"),
            ("tp", float(c.tp), "samples"),
            ("fp", float(c.fp), "samples"),
            ("fn", float(c.fn), "samples"),
            ("tn", None if c.tn is None else float(c.tn), "samples"),
        )
        rows(["detector", "", "", "", ""], ((f"{d.name}_{m}", v, u) for m, v, u in confusion))
    rows(["summary", "", "", "", ""], ((k, v, _metric_unit(k)) for k, v in tables.metrics.items()))
    return buffer.getvalue()


def _metric_unit(key: str) -> str:
    if key.endswith(("_precision", "_recall")):
        return "1"
    if key.endswith("_s_mean"):
        return "s"
    if "_pct" in key:
        return "%"
    if "_pp" in key:
        return "pp"
    return "count"


# --------------------------------------------------------------------------- summaries


SUMMARY_HEADERS: Final = (
    "target",
    "class",
    "segment [s]",
    "mass [t]",
    "max power [kW]",
    "max power [hp]",
    "crit. grade est. [%]",
    "crit. grade meas. [%]",
    "coasting accepted / rejected",
    "full-power intervals",
    "first mass [s]",
)


def summary_table_rows(run: RunData) -> list[list[str]]:
    """The per-target summary (no truth needed): estimates with ``—`` where unknown."""
    rows = []
    errors = {t.target_id: t for t in target_errors(run.targets, {}, run.estimates)}
    for target in run.targets:
        accepted = sum(iv.accepted for iv in target.coasting_intervals)
        rejected = len(target.coasting_intervals) - accepted
        vehicle = target.vehicle_class or NA
        if not target.estimated:
            vehicle += " (not estimated)"
        rows.append(
            [
                target.target_id,
                vehicle,
                _span(target.t_start_s, target.t_end_s),
                fmt(target.mass_kg, 2, scale=1e-3),
                fmt(target.max_power_w, 0, scale=1e-3),
                fmt(target.max_power_w, 0, scale=1.0 / HP_W),
                fmt(target.critical_grade_pct_estimated, 2),
                fmt(target.critical_grade_pct_measured, 2),
                f"{accepted} / {rejected}",
                str(len(target.full_power_intervals)),
                fmt(errors[target.target_id].time_to_first_mass_s, 1),
            ]
        )
    return rows


def run_warnings(run: RunData, tables: ErrorTables | None) -> list[str]:
    """Plain warnings: results.json's own, then what the report finds missing or odd.

    The report's own findings use the pipeline's wording and are added only when results.json
    does not already say the same, so a run written by any version reads the same.
    """
    warnings = list(run.info.warnings)

    def add(text: str) -> None:
        if text not in warnings:
            warnings.append(text)

    if not run.targets:
        add("no target vehicle found in the drive: nothing to estimate")
    for target in run.targets:
        tid = target.target_id
        if not target.estimated:
            kind = target.vehicle_class or "vehicle of unknown class"
            add(f"target {tid} is a {kind}: not estimated (heavy vehicles only)")
        elif not target.coasting_intervals:
            add(f"no coasting interval found: mass unknown for target {tid}")
        elif target.mass_kg is None:
            add(f"no coasting interval accepted: mass unknown for target {tid}")
        elif target.max_power_w is None and not target.full_power_intervals:
            add(f"no full-power interval found: power unknown for target {tid}")
    if run.truth and ANY_TARGET not in run.truth:
        missing = [t.target_id for t in run.targets if t.target_id not in run.truth]
        if missing:
            add(f"no truth for target(s) {', '.join(missing)}: their errors are not computed")
    if tables is not None:
        for note in tables.notes:
            add(note)
    if run.sensitivity is not None:
        masses = run.sensitivity.mass_kg.drop(columns="t_s").to_numpy(dtype=np.float64)
        if not np.isfinite(masses).any():
            add("sensitivity.csv holds no mass estimate in any run")
    return warnings


# --------------------------------------------------------------------------- target cards


#: The quantities that may carry 50 % / 90 % intervals in results.json (``intervals``).
INTERVAL_QUANTITIES: Final = ("mass_kg", "max_power_w", "c_air", "critical_grade_pct")
#: Interval levels [%] as results.json keys them, narrow first.
INTERVAL_LEVELS: Final = ("50", "90")
#: Older per-target keys holding a central 90 % interval (robust method).
LEGACY_INTERVAL_KEYS: Final = {
    "mass_kg": "mass_kg_interval",
    "max_power_w": "max_power_w_interval",
    "c_air": "c_air_interval",
}

Interval = tuple[float, float]


@dataclass(frozen=True, kw_only=True)
class TargetCard:
    """What a reader asks first about one target, from its results.json record.

    ``None`` marks a value that is unknown (not estimable or not in the file).
    """

    target_id: str
    vehicle_class: str | None
    #: True when the target was estimated (a heavy vehicle).
    heavy: bool
    t_start_s: float | None
    t_end_s: float | None
    mass_kg: float | None
    max_power_w: float | None
    #: Critical uphill grade from eq. 5.9 [%] and the steepest grade climbed so far [%].
    critical_grade_pct: float | None
    critical_grade_pct_measured: float | None
    #: Quantity (:data:`INTERVAL_QUANTITIES`) -> level ("50"/"90") -> (low, high), SI units.
    intervals: dict[str, dict[str, Interval]]
    #: First time [s] the 90 % mass interval is within ±25 %; ``None`` = not yet / unknown.
    trusted_from_s: float | None
    warnings: tuple[WarningRecord, ...]

    @classmethod
    def of(cls, target: TargetRecord, where: str) -> TargetCard:
        """The card of one typed target record (``where`` names it in messages)."""
        return cls(
            target_id=target.target_id,
            vehicle_class=target.vehicle_class,
            heavy=target.estimated,
            t_start_s=finite_or_none(target.t_start_s),
            t_end_s=finite_or_none(target.t_end_s),
            mass_kg=target.mass_kg,
            max_power_w=target.max_power_w,
            critical_grade_pct=target.critical_grade_pct_estimated,
            critical_grade_pct_measured=target.critical_grade_pct_measured,
            intervals=_intervals(target, where),
            trusted_from_s=target.trusted_from_s,
            warnings=target.warnings or (),
        )

    def interval(self, quantity: str, level: str) -> Interval | None:
        """The (low, high) interval of ``quantity`` at ``level`` (``"50"``/``"90"``), or None."""
        return self.intervals.get(quantity, {}).get(level)


def _pair(interval: DocumentInterval | None, where: str) -> Interval | None:
    """(low, high) of an interval of the document; low above high is a broken file."""
    if interval is None:
        return None
    if interval.low > interval.high:
        raise ResultsError(f"{where} is {interval.to_json()!r}: low above high")
    return (interval.low, interval.high)


def _legacy_interval(target: TargetRecord, key: str, where: str) -> Interval | None:
    """A method's older interval key: a typed field, else one of its other keys."""
    at = f"{where}.{key}"
    if key in METHOD_FIELDS:
        return _pair(getattr(target, key), at)
    return _pair(DocumentInterval.from_json(target.extra.get(key), at), at)


def _intervals(target: TargetRecord, where: str) -> dict[str, dict[str, Interval]]:
    """The intervals of :data:`INTERVAL_QUANTITIES`; a legacy key stands for a missing 90 %."""
    given = target.intervals or {}
    out: dict[str, dict[str, Interval]] = {}
    for quantity in INTERVAL_QUANTITIES:
        levels = given.get(quantity) or {}
        at = f"{where}.intervals.{quantity}"
        found = {
            level: pair
            for level in INTERVAL_LEVELS
            if (pair := _pair(levels.get(level), f"{at}.{level}"))
        }
        legacy = LEGACY_INTERVAL_KEYS.get(quantity)
        if "90" not in found and legacy is not None:
            pair = _legacy_interval(target, legacy, where)
            if pair is not None:
                found["90"] = pair
        if found:
            out[quantity] = found
    return out


def target_cards(doc: ResultsDocument) -> list[TargetCard]:
    """One card per target of a results document, in file (time) order.

    Parameters
    ----------
    doc
        The typed document (:func:`vahead_cli.runfolder.results.read_results`).

    Returns
    -------
    list of TargetCard
        Every target; :attr:`TargetCard.heavy` tells the estimated ones.

    Raises
    ------
    ResultsError
        A target's interval is broken (not ``[low, high]``, or low above high).
    """
    return [TargetCard.of(t, f"results.json: targets[{k}]") for k, t in enumerate(doc.targets)]


def warnings_naming(target_id: str, warnings: Sequence[str]) -> list[str]:
    """The run's warnings that name target ``target_id`` ("target 17 …", "target(s) 17, 23")."""
    pattern = re.compile(rf"\btargets?(\(s\))? ([^:]*, )?{re.escape(target_id)}\b")
    return [w for w in warnings if pattern.search(w)]


def fmt_interval(
    pair: Interval | None, digits: int = 1, *, scale: float = 1.0, unit: str = ""
) -> str:
    """``low–high unit`` of an interval, or :data:`NA`."""
    if pair is None:
        return NA
    text = f"{fmt(pair[0], digits, scale=scale)}–{fmt(pair[1], digits, scale=scale)}"
    return f"{text} {unit}".rstrip()


def fmt_span(t_start_s: float | None, t_end_s: float | None) -> str:
    """A time span ``a–b s`` of whole seconds, or :data:`NA` where unknown."""
    if t_start_s is None or t_end_s is None:
        return NA
    return f"{fmt(t_start_s, 0)}–{fmt(t_end_s, 0)} s"


@dataclass(frozen=True, kw_only=True)
class RunExtras:
    """What the report reads beyond :class:`RunData`: the per-target cards, the truth file's
    quantities RunData does not carry, and the prediction files when the run has them."""

    #: Target id -> card.
    cards: Mapping[str, TargetCard] = field(default_factory=dict)
    #: Target id (or ``"*"``) -> true critical uphill grade [%] (truth file).
    true_critical_grade_pct: Mapping[str, float] = field(default_factory=dict)
    #: Target id (or ``"*"``) -> true max driving force [N] (truth file).
    true_max_force_n: Mapping[str, float] = field(default_factory=dict)
    #: Where the truth came from, as results.json names it (``None`` = not named).
    truth_file: str | None = None
    #: DIR/predictions.csv and DIR/climbs.csv (``None`` when absent).
    predictions: pd.DataFrame | None = None
    climbs: pd.DataFrame | None = None


def _truth_quantity(doc: ResultsDocument, name: str) -> dict[str, float]:
    """Target id (or ``"*"``) -> the truth's ``name`` where given."""
    truth = {} if doc.truth is None else doc.truth.targets
    values = {tid: getattr(t, name) for tid, t in truth.items()}
    return {tid: float(v) for tid, v in values.items() if v is not None}


def run_extras(
    doc: ResultsDocument,
    *,
    predictions: pd.DataFrame | None = None,
    climbs: pd.DataFrame | None = None,
) -> RunExtras:
    """The :class:`RunExtras` of a results document (and the prediction tables, if any)."""
    named = doc.truth_file
    if named is None and doc.truth is not None:
        named = doc.truth.source
    return RunExtras(
        cards={c.target_id: c for c in target_cards(doc)},
        true_critical_grade_pct=_truth_quantity(doc, "critical_grade_pct"),
        true_max_force_n=_truth_quantity(doc, "max_force_n"),
        truth_file=named,
        predictions=predictions,
        climbs=climbs,
    )


def truth_value(values: Mapping[str, float], target_id: str) -> float | None:
    """The value for ``target_id``, else the ``"*"`` value, else ``None``."""
    if target_id in values:
        return values[target_id]
    return values.get(ANY_TARGET)
