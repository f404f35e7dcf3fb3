"""The fleet summary of a ``vahead batch``: figures and one self-contained HTML page.

Input is the three tables of a batch (``targets``, ``logs``, ``failures``; columns as in
:mod:`vahead_cli.apps.batch`). Every figure function draws into the given Axes or a new Figure and
returns the Figure (Figure API only, no pyplot state); :func:`render_fleet` encodes them as
PNG and builds ``fleet.html`` (inline CSS, images as data URIs, every text escaped).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Final

import numpy as np
import pandas as pd
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator

from vahead_cli.arrays import FloatArray
from vahead_cli.report.figures import DPI, ESTIMATE_COLOR, HP_W, PALETTE, WIDTH_IN, figure_bytes
from vahead_cli.report.html import (
    EmbeddedFigure,
    figure_html,
    html_document,
    html_table,
)

#: Height of a one-panel fleet figure [in].
HEIGHT_IN: Final = 4.0
#: Seconds per hour [s/h].
S_PER_H: Final = 3600.0
#: Failure rows listed in fleet.html; the rest are in failures.csv (a page of thousands of
#: rows helps nobody, the first few hundred show the pattern).
MAX_FAILURE_ROWS: Final = 200
#: Quantiles of the spread shown beside each median: the central 80 % of the fleet.
SPREAD_QUANTILES: Final = (0.1, 0.9)
POWER_COLOR: Final = PALETTE["power"]
GRADE_COLOR: Final = PALETTE["critical_grade"]
TARGET_COLOR: Final = "tab:gray"
FAILURE_COLOR: Final = "tab:red"
OK_COLOR: Final = "tab:green"
NA: Final = "—"

#: File stems of the figures, in page order, with title and caption.
FIGURES: Final[tuple[tuple[str, str, str], ...]] = (
    (
        "mass_distribution",
        "Mass of the vehicles ahead",
        "Final mass estimate of every estimated target of the fleet; a target without an "
        "accepted coasting interval has no mass and is not counted.",
    ),
    (
        "power_distribution",
        "Maximum engine power of the vehicles ahead",
        "Final estimate of the net maximum power (at 80 km/h) of every target that has one.",
    ),
    (
        "estimates_per_hour",
        "Estimates per hour of driving",
        "Heavy targets followed and estimates obtained, divided by the hours of driving in "
        "the logs that were read.",
    ),
    (
        "failures",
        "Logs by outcome",
        "Logs analysed, and logs that failed by kind of error (the reasons are in failures.csv).",
    ),
)


@dataclass(frozen=True, kw_only=True)
class FleetSummary:
    """The encoded fleet summary: page and PNG figures by file stem."""

    html: str
    figures: dict[str, bytes]


def _axes(ax: Axes | None) -> tuple[Figure, Axes]:
    if ax is not None:
        fig = ax.figure
        assert isinstance(fig, Figure)
        return fig, ax
    fig = Figure(figsize=(WIDTH_IN, HEIGHT_IN), dpi=DPI, layout="constrained")
    return fig, fig.add_subplot()


def _note(ax: Axes, text: str) -> None:
    ax.text(0.5, 0.5, text, transform=ax.transAxes, ha="center", va="center", color="0.4")


def _values(frame: pd.DataFrame, column: str) -> FloatArray:
    if column not in frame or frame.empty:
        return np.zeros(0)
    values = pd.to_numeric(frame[column], errors="coerce").to_numpy(dtype=np.float64)
    finite: FloatArray = values[np.isfinite(values)]
    return finite


def _estimated(targets: pd.DataFrame) -> pd.DataFrame:
    if "estimated" not in targets:
        return targets
    return targets[targets["estimated"].astype(bool)]


def _histogram(ax: Axes, values: FloatArray, color: str, unit: str) -> None:
    bins: Any = "auto" if np.ptp(values) > 0 else 1
    ax.hist(values, bins=bins, color=color, edgecolor="white")
    median = float(np.median(values))
    label = f"median {median:.4g} {unit}"
    ax.axvline(median, color="black", linestyle="--", linewidth=1.0, label=label)
    ax.yaxis.set_major_locator(MaxNLocator(integer=True))
    ax.legend(loc="best")


def _distribution_axes(
    ax: Axes | None, values: FloatArray, title: str, xlabel: str
) -> tuple[Figure, Axes]:
    """The panel of a histogram over the targets: ``title`` with the count of ``values``."""
    fig, ax = _axes(ax)
    ax.set_title(f"{title} ({values.size} estimates)")
    ax.set_xlabel(xlabel)
    ax.set_ylabel("targets")
    return fig, ax


def mass_distribution_figure(targets: pd.DataFrame, *, ax: Axes | None = None) -> Figure:
    """Histogram of the final mass estimates [t] of the estimated targets."""
    mass_t = _values(_estimated(targets), "mass_kg") / 1000.0
    fig, ax = _distribution_axes(ax, mass_t, "Mass of the vehicles ahead", "mass [t]")
    if mass_t.size:
        _histogram(ax, mass_t, ESTIMATE_COLOR, "t")
    else:
        _note(ax, "no mass estimate in the fleet")
    return fig


def power_distribution_figure(targets: pd.DataFrame, *, ax: Axes | None = None) -> Figure:
    """Histogram of the final maximum-power estimates [kW], with a metric-hp axis on top."""
    power_kw = _values(_estimated(targets), "max_power_w") / 1000.0
    title = "Maximum engine power of the vehicles ahead"
    fig, ax = _distribution_axes(ax, power_kw, title, "max power [kW]")
    if power_kw.size:
        _histogram(ax, power_kw, POWER_COLOR, "kW")
        top = ax.secondary_xaxis(
            "top",
            functions=(
                lambda kw: np.asarray(kw) * 1000.0 / HP_W,
                lambda hp: np.asarray(hp) * HP_W / 1000.0,
            ),
        )
        top.set_xlabel("max power [hp]")
    else:
        _note(ax, "no power estimate in the fleet")
    return fig


def driving_hours(logs: pd.DataFrame) -> float:
    """Hours of driving [h] in the logs that were read (status ok)."""
    if logs.empty:
        return 0.0
    ok = logs[logs["status"] == "ok"]
    return float(_values(ok, "drive_duration_s").sum()) / S_PER_H


def estimate_counts(targets: pd.DataFrame) -> dict[str, int]:
    """Heavy targets and the number of each kind of estimate among them."""
    est = _estimated(targets)
    return {
        "heavy targets": len(est),
        "mass": int(_values(est, "mass_kg").size),
        "max power": int(_values(est, "max_power_w").size),
        "critical grade": int(_values(est, "critical_grade_pct_estimated").size),
    }


def estimates_per_hour_figure(
    targets: pd.DataFrame, logs: pd.DataFrame, *, ax: Axes | None = None
) -> Figure:
    """Bars: heavy targets, mass, power and critical-grade estimates per hour of driving."""
    fig, ax = _axes(ax)
    hours = driving_hours(logs)
    ax.set_title(f"Estimates per hour of driving ({hours:.2f} h in {_count_ok(logs)} logs)")
    ax.set_ylabel("per hour of driving [1/h]")
    counts = estimate_counts(targets)
    if hours <= 0:
        _note(ax, "no driving time: no log was read")
        return fig
    names = list(counts)
    rates = [counts[n] / hours for n in names]
    bars = ax.bar(names, rates, color=[TARGET_COLOR, ESTIMATE_COLOR, POWER_COLOR, GRADE_COLOR])
    ax.bar_label(
        bars, labels=[f"{r:.3g}/h ({counts[n]})" for n, r in zip(names, rates, strict=True)]
    )
    ax.margins(y=0.15)
    return fig


def _count_ok(logs: pd.DataFrame) -> int:
    return int((logs["status"] == "ok").sum()) if not logs.empty else 0


def failures_figure(
    logs: pd.DataFrame, failures: pd.DataFrame, *, ax: Axes | None = None
) -> Figure:
    """Horizontal bars: logs analysed, and failed logs by error type."""
    fig, ax = _axes(ax)
    n_ok = _count_ok(logs)
    kinds = (
        failures["error_type"].fillna("unknown").astype(str).value_counts().sort_index()
        if not failures.empty
        else pd.Series([], dtype="int64")
    )
    total = n_ok + int(kinds.sum())
    ax.set_title(f"Failures: {int(kinds.sum())} of {total} logs")
    ax.set_xlabel("logs")
    labels = ["analysed", *[f"failed: {k}" for k in kinds.index]]
    counts = [n_ok, *[int(v) for v in kinds.to_numpy()]]
    colors = [OK_COLOR] + [FAILURE_COLOR] * len(kinds)
    y = np.arange(len(labels))
    bars = ax.barh(y, counts, color=colors)
    ax.set_yticks(y, labels)
    ax.invert_yaxis()
    ax.bar_label(bars, labels=[str(c) for c in counts], padding=3)
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.margins(x=0.1)
    return fig


def build_fleet_figures(
    targets: pd.DataFrame, logs: pd.DataFrame, failures: pd.DataFrame
) -> dict[str, Figure]:
    """Every fleet figure by file stem (order of :data:`FIGURES`)."""
    return {
        "mass_distribution": mass_distribution_figure(targets),
        "power_distribution": power_distribution_figure(targets),
        "estimates_per_hour": estimates_per_hour_figure(targets, logs),
        "failures": failures_figure(logs, failures),
    }


def _spread(values: FloatArray, scale: float, spec: str) -> str:
    if values.size == 0:
        return NA
    lo, hi = np.quantile(values, SPREAD_QUANTILES)
    med = float(np.median(values))
    return f"{med * scale:{spec}} ({lo * scale:{spec}}–{hi * scale:{spec}})"


def _class_rows(targets: pd.DataFrame) -> list[list[str]]:
    rows: list[list[str]] = []
    if targets.empty:
        return rows
    classes = targets["vehicle_class"].fillna("unknown").astype(str)
    for name in sorted(classes.unique()):
        sub = targets[classes == name]
        est = _estimated(sub)
        mass = _values(est, "mass_kg")
        power = _values(est, "max_power_w")
        rows.append(
            [
                name,
                str(len(sub)),
                str(len(est)),
                str(mass.size),
                _spread(mass, 1e-3, ".1f"),
                str(power.size),
                _spread(power, 1e-3, ".0f"),
            ]
        )
    return rows


def _overview(targets: pd.DataFrame, logs: pd.DataFrame, failures: pd.DataFrame) -> str:
    skipped = int(logs["skipped"].astype(bool).sum()) if not logs.empty else 0
    counts = estimate_counts(targets)
    est = _estimated(targets)
    grade = _values(est, "critical_grade_pct_estimated")
    rows = [
        ("logs", str(len(logs))),
        ("analysed", str(_count_ok(logs))),
        ("failed", str(len(failures))),
        ("taken from an earlier run (--resume)", str(skipped)),
        ("hours of driving [h]", f"{driving_hours(logs):.2f}"),
        ("targets", str(len(targets))),
        ("heavy targets (estimated)", str(counts["heavy targets"])),
        ("mass [t]: median (10–90 %)", _spread(_values(est, "mass_kg"), 1e-3, ".1f")),
        ("max power [kW]: median (10–90 %)", _spread(_values(est, "max_power_w"), 1e-3, ".0f")),
        ("critical grade [%]: median (10–90 %)", _spread(grade, 1.0, ".2f")),
    ]
    return html_table(["quantity", "value"], rows, css="kv")


def _failure_rows(failures: pd.DataFrame) -> list[list[str]]:
    rows = []
    for rec in failures.head(MAX_FAILURE_ROWS).itertuples(index=False):
        rows.append([str(rec.log), str(rec.error_type or NA), str(rec.error or NA)])
    return rows


def render_fleet_html(
    targets: pd.DataFrame,
    logs: pd.DataFrame,
    failures: pd.DataFrame,
    *,
    figures: dict[str, bytes],
    title: str,
) -> str:
    """The fleet page as one string (PNG figures embedded as data URIs).

    Parameters
    ----------
    targets, logs, failures
        The batch tables.
    figures
        PNG bytes by file stem (:data:`FIGURES`); missing ones are left out.
    title
        Shown in the heading (the batch folder's name).

    Returns
    -------
    str
        A complete HTML5 document.
    """
    head = f"vahead fleet summary — {title}"
    body = [
        '<p class="muted">Tables: <a href="targets.csv">targets.csv</a> (also targets.parquet), '
        '<a href="failures.csv">failures.csv</a>, <a href="logs.csv">logs.csv</a>; one run '
        "folder per log under runs/.</p>"
    ]
    body.append("<h2>Overview</h2>" + _overview(targets, logs, failures))
    body.append("<h2>By vehicle class</h2>")
    classes = _class_rows(targets)
    if classes:
        body.append(
            html_table(
                [
                    "class",
                    "targets",
                    "estimated",
                    "with mass",
                    "mass [t] median (10–90 %)",
                    "with power",
                    "max power [kW] median (10–90 %)",
                ],
                classes,
            )
        )
    else:
        body.append('<p class="muted">no target in the fleet</p>')
    body.append("<h2>Figures</h2>")
    body += [
        figure_html(
            EmbeddedFigure(
                name=name, title=fig_title, caption=caption, mime="image/png", data=figures[name]
            )
        )
        for name, fig_title, caption in FIGURES
        if name in figures
    ]
    body.append(f"<h2>Failures ({len(failures)})</h2>")
    if failures.empty:
        body.append('<p class="muted">none</p>')
    else:
        body.append(html_table(["log", "error type", "error"], _failure_rows(failures)))
        if len(failures) > MAX_FAILURE_ROWS:
            body.append(
                f'<p class="muted">first {MAX_FAILURE_ROWS} of {len(failures)}; all are in '
                "failures.csv</p>"
            )
    return html_document(head, body, viewport=False)


def render_fleet(
    targets: pd.DataFrame, logs: pd.DataFrame, failures: pd.DataFrame, *, title: str
) -> FleetSummary:
    """Draw and encode the fleet figures and the page (nothing is written here).

    Parameters
    ----------
    targets, logs, failures
        The batch tables.
    title
        Shown in the heading.

    Returns
    -------
    FleetSummary
        The page and the PNG bytes of each figure.
    """
    figures = {
        name: figure_bytes(fig, "png")
        for name, fig in build_fleet_figures(targets, logs, failures).items()
    }
    page = render_fleet_html(targets, logs, failures, figures=figures, title=title)
    return FleetSummary(html=page, figures=figures)


__all__ = [
    "FIGURES",
    "FleetSummary",
    "build_fleet_figures",
    "driving_hours",
    "estimate_counts",
    "estimates_per_hour_figure",
    "failures_figure",
    "mass_distribution_figure",
    "power_distribution_figure",
    "render_fleet",
    "render_fleet_html",
]
