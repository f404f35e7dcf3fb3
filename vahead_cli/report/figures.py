"""The thesis's figures for any run, one function each.

Every function draws into the given Axes (``ax=``) or empty Figure (``fig=``), or a new one,
and returns the Figure. Only :class:`matplotlib.figure.Figure` is used (no pyplot state), so
rendering is headless and thread-safe; saving goes through the Agg/SVG canvases.

Estimates restart at each target segment, so every per-segment series is drawn segment by
segment (no line joins two targets) and truth is drawn over each segment it applies to.
"""

from __future__ import annotations

import io
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Final

import numpy as np
import numpy.typing as npt
import pandas as pd
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from vahead_cli.arrays import BoolArray, FloatArray
from vahead_cli.report.decimate import decimate
from vahead_cli.report.load import RunData
from vahead_cli.report.tables import INTERVAL_LEVELS, RunExtras, truth_value
from vahead_cli.runfolder.document import TargetRecord
from vahead_cli.runfolder.sensitivity import Sensitivity
from vahead_cli.runfolder.truth import truth_for

#: Raster resolution [dots per inch]: 10 in wide figures become 1000 px, readable in a browser.
DPI: Final = 100
WIDTH_IN: Final = 10.0
#: Figure heights [in] by number of stacked panels (≈ 2.6 in per panel plus title room).
HEIGHT_IN: Final = {1: 4.0, 2: 6.5, 4: 11.0}
#: One metric horsepower (PS) [W]; Scania rates its engines in metric hp (thesis Table 7.1).
HP_W: Final = 735.49875
#: κ window of a heavy vehicle coasting (thesis section 4.1): −5e-4 < κ < −5e-5 [1/m].
KAPPA_BAND_PER_M: Final = (-5e-4, -5e-5)

#: Lines of more points are drawn decimated (first, last, min and max per bucket,
#: :mod:`vahead_cli.report.decimate`): 20 k points is 20 per pixel column, past any detail.
DECIMATE_ABOVE: Final = 20_000
#: Buckets across the time axis: two per pixel column of a figure (WIDTH_IN x DPI pixels).
LINE_BUCKETS: Final = int(2 * WIDTH_IN * DPI)

#: One colour per quantity, the same in every figure (and the page's cards).
PALETTE: Final = {
    "mass": "tab:blue",
    "power": "tab:purple",
    "force": "tab:purple",
    "critical_grade": "tab:orange",
    "grade_measured": "tab:brown",
    "road_own": "tab:brown",
    "road_target": "tab:cyan",
    "kappa": "tab:cyan",
    "kappa_raw": "0.72",
    "coasting": "tab:green",
    "rejected": "0.45",
    "full_power": "tab:red",
    "truth": "black",
    "torque": "tab:olive",
    "brakes": "0.45",
    "speed": "0.35",
    "prediction": "tab:pink",
}
COASTING_COLOR: Final = PALETTE["coasting"]
FULL_POWER_COLOR: Final = PALETTE["full_power"]
ESTIMATE_COLOR: Final = PALETTE["mass"]
TRUTH_COLOR: Final = PALETTE["truth"]
SHADE_ALPHA: Final = 0.18
#: Fill opacity of the 90 % and the 50 % interval bands (the 50 % band sits on the 90 %).
BAND_ALPHA: Final = {"90": 0.13, "50": 0.22}
#: Head room above the highest value drawn, as a share of the y span: room for the target ids.
HEAD_ROOM: Final = 0.2
#: Per-target zoom figures drawn at most (the first heavy targets in time order): the report's
#: cost must not grow with the drive's length (issue 20).
MAX_TARGET_FIGURES: Final = 6
#: A segment's id is written on it when it spans at least this share of the time axis.
MIN_LABEL_SHARE: Final = 0.025


@dataclass(frozen=True, kw_only=True)
class FigureSpec:
    """One drawn figure with its file stem, title and a caption saying how to read it."""

    name: str
    title: str
    caption: str
    figure: Figure


# --------------------------------------------------------------------------- helpers


def _new_figure(fig: Figure | None, panels: int) -> Figure:
    if fig is not None:
        return fig
    return Figure(figsize=(WIDTH_IN, HEIGHT_IN[panels]), dpi=DPI, layout="constrained")


def _axes_figure(ax: Axes | None) -> tuple[Figure, Axes]:
    if ax is None:
        fig = _new_figure(None, 1)
        return fig, fig.add_subplot()
    root = ax.get_figure(root=True)
    if not isinstance(root, Figure):
        raise ValueError("the Axes given belongs to no Figure")
    return root, ax


def _stack(fig: Figure, panels: int) -> list[Axes]:
    axes = fig.subplots(panels, 1, sharex=True, squeeze=False)
    return [axes[i, 0] for i in range(panels)]


def _line(
    ax: Axes,
    x: FloatArray,
    y: FloatArray,
    x_range: tuple[float, float],
    **style: object,
) -> None:
    """``ax.plot(x, y, **style)``, decimated on a grid over ``x_range`` when long."""
    if x.size > DECIMATE_ABOVE:
        x, y = decimate(x, y, buckets=LINE_BUCKETS, x_range=x_range)
    ax.plot(x, y, **style)  # type: ignore[arg-type]


def _span(t_s: FloatArray) -> tuple[float, float]:
    """(first, last) time [s] of a run: the bucket grid of its decimated lines."""
    return (float(t_s[0]), float(t_s[-1])) if t_s.size else (0.0, 1.0)


def _column(frame: pd.DataFrame, name: str) -> FloatArray:
    if name not in frame:
        return np.full(len(frame), np.nan)
    return frame[name].to_numpy(dtype=np.float64)


def _has_values(run: RunData, name: str) -> bool:
    return name in run.estimates and bool(run.estimates[name].notna().any())


def _time(run: RunData) -> FloatArray:
    return run.t_s


def _segment_slice(run: RunData, target: TargetRecord) -> slice:
    """The rows between a target's start and end [s] (times increase: two binary searches)."""
    t_s = _time(run)
    first = int(np.searchsorted(t_s, target.t_start_s, side="left"))
    last = int(np.searchsorted(t_s, target.t_end_s, side="right"))
    return slice(first, last)


def _segment_mask(run: RunData, target: TargetRecord) -> BoolArray:
    """The samples of a target's segment: its id, within its start and end [s].

    Only the samples between start and end are compared by id (comparing a whole 10 h
    column of ids per target took 10 ms each).
    """
    rows = _segment_slice(run, target)
    mask = np.zeros(_time(run).size, dtype=bool)
    mask[rows] = run.target_ids[rows] == target.target_id
    return mask


def _runs(t_s: FloatArray, mask: BoolArray) -> list[tuple[float, float]]:
    """(start [s], width [s]) of every run of True samples, each one sample step wide more."""
    if t_s.size == 0 or not np.any(mask):
        return []
    step = float(np.median(np.diff(t_s))) if t_s.size > 1 else 1.0
    edges = np.diff(np.concatenate(([0], mask.astype(np.int8), [0])))
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1) - 1
    return [
        (float(t_s[a]), float(t_s[b] - t_s[a]) + step) for a, b in zip(starts, ends, strict=True)
    ]


def _bars(ax: Axes, spans: Sequence[tuple[float, float]], **style: object) -> None:
    """Full-height shaded spans (start [s], width [s]) in one artist."""
    if spans:
        ax.broken_barh(
            spans,
            (0.0, 1.0),
            transform=ax.get_xaxis_transform(),
            linewidth=0,
            **style,  # type: ignore[arg-type]
        )


def _shade_situations(ax: Axes, run: RunData, *, labels: bool) -> None:
    t_s = _time(run)
    for name, color, label in (
        ("coasting", PALETTE["coasting"], "detected coasting (F_w = 0)"),
        ("full_power", PALETTE["full_power"], "detected full power (F_w = F_w,max)"),
    ):
        mask = _column(run.estimates, name) > 0.5
        style = {"color": color, "alpha": SHADE_ALPHA, "label": label if labels else None}
        _bars(ax, _runs(t_s, mask), **style)


def _legend(ax: Axes, *, right_axis: bool = False) -> None:
    """The legend outside the axes on the right (past a right-hand axis), never over data."""
    handles, labels = ax.get_legend_handles_labels()
    if handles:
        ax.legend(
            handles,
            labels,
            loc="upper left",
            bbox_to_anchor=(1.1 if right_axis else 1.01, 1.0),
            fontsize="small",
            frameon=False,
        )


def _note(ax: Axes, text: str) -> None:
    ax.text(
        0.5,
        0.5,
        text,
        transform=ax.transAxes,
        ha="center",
        va="center",
        color="0.35",
        fontsize="medium",
        bbox={"facecolor": "white", "edgecolor": "0.7", "boxstyle": "round"},
    )


def _zero_based(ax: Axes) -> tuple[float, float]:
    """Y from 0 (or the lowest value below it) to :data:`HEAD_ROOM` above the highest drawn.

    Zero-based like the thesis's figures, so the size of a difference reads true. Called
    after the estimates, the truth and the marks are drawn and before any interval band, so
    the axes are set by the estimates and the truth, never by an interval's bounds.

    Returns
    -------
    tuple of float
        The limits set.
    """
    bottom, top = float(ax.dataLim.y0), float(ax.dataLim.y1)
    if not (np.isfinite(top) and np.isfinite(bottom)):
        ax.set_ylim(0.0, 1.0)
        return 0.0, 1.0
    low, high = min(bottom, 0.0), max(top, 0.0)
    span = high - low if high > low else 1.0
    limits = (low - (0.05 * span if low < 0 else 0.0), high + HEAD_ROOM * span)
    ax.set_ylim(*limits)
    return limits


def _time_limits(ax: Axes, run: RunData) -> None:
    t_s = _time(run)
    if t_s.size > 1:
        ax.set_xlim(float(t_s[0]), float(t_s[-1]))


def _first_full_power_end(target: TargetRecord) -> float | None:
    """End [s] of a target's first full-power interval: its max force is estimated from then."""
    ends = [iv.t_end_s for iv in target.full_power_intervals]
    return min(ends) if ends else None


def _segment_values(
    run: RunData, target: TargetRecord, column: str, *, scale: float, after_full_power: bool
) -> tuple[FloatArray, FloatArray]:
    """A target's times [s] and values of one column, NaN before the estimate exists."""
    mask = _segment_mask(run, target)
    t_s, values = _time(run)[mask], _column(run.estimates, column)[mask] * scale
    if after_full_power:
        start = _first_full_power_end(target)
        values = np.where(t_s >= start, values, np.nan) if start is not None else values * np.nan
    return t_s, values


def _plot_segments(
    ax: Axes,
    run: RunData,
    column: str,
    *,
    scale: float,
    label: str,
    color: str,
    linestyle: str = "-",
    after_full_power: bool = False,
) -> bool:
    """Plot one estimate column segment by segment; True when anything finite was drawn.

    With ``after_full_power`` a target's values are drawn only from the end of its first
    full-power interval (max force, power and critical grade exist only from then).
    """
    drawn = False
    span = _span(_time(run))
    for target in run.targets:
        t_s, values = _segment_values(
            run, target, column, scale=scale, after_full_power=after_full_power
        )
        if not np.any(np.isfinite(values)):
            continue
        _line(
            ax,
            t_s,
            values,
            span,
            color=color,
            linestyle=linestyle,
            linewidth=1.6,
            label=None if drawn else label,
        )
        drawn = True
    return drawn


def _truth_lines(
    ax: Axes, run: RunData, value_of: Callable[[str], float | None], *, scale: float, label: str
) -> bool:
    """Dashed truth over each segment whose target has one; True when any was drawn."""
    values, starts, ends = [], [], []
    for target in run.targets:
        value = value_of(target.target_id)
        if value is not None:
            values.append(value * scale)
            starts.append(target.t_start_s)
            ends.append(target.t_end_s)
    if values:
        ax.hlines(values, starts, ends, colors=TRUTH_COLOR, linestyles="--", linewidth=1.4)
        ax.plot([], [], color=TRUTH_COLOR, linestyle="--", label=label)
    return bool(values)


def _true_of(run: RunData, quantity: str) -> Callable[[str], float | None]:
    """Target id -> its truth's ``quantity`` (``mass_kg``, ``max_power_w``: a field of
    :class:`~vahead_cli.runfolder.truth.TargetTruth`); None without truth for the target."""

    def value(target_id: str) -> float | None:
        truth = truth_for(run.truth, target_id)
        known: float | None = None if truth is None else getattr(truth, quantity)
        return known

    return value


def _true_from(values: Mapping[str, float]) -> Callable[[str], float | None]:
    def value(target_id: str) -> float | None:
        return truth_value(values, target_id)

    return value


def _interval_marks(ax: Axes, run: RunData) -> None:
    """Each coasting interval's mass [t] at its end: filled if accepted, hollow if rejected."""
    for accepted in (True, False):
        points = [
            (iv.t_end_s, iv.mass_kg / 1000.0)
            for target in run.targets
            for iv in target.coasting_intervals
            if iv.accepted is accepted and iv.mass_kg is not None
        ]
        if points:
            x, y = zip(*points, strict=True)
            ax.plot(
                x,
                y,
                "o",
                linestyle="none",
                markersize=5,
                markeredgecolor=PALETTE["coasting"],
                markerfacecolor=PALETTE["coasting"] if accepted else "none",
                label="accepted coast's mass" if accepted else "rejected coast's mass",
            )


def _band_start(
    run: RunData, target: TargetRecord, column: str, *, after_full_power: bool
) -> float | None:
    """First time [s] a target's estimate in ``column`` is drawn (its band starts there)."""
    t_s, values = _segment_values(run, target, column, scale=1.0, after_full_power=after_full_power)
    finite = np.flatnonzero(np.isfinite(values))
    return float(t_s[finite[0]]) if finite.size else None


def _bands(
    ax: Axes,
    run: RunData,
    extras: RunExtras,
    quantity: str,
    *,
    column: str,
    scale: float,
    color: str,
    after_full_power: bool = False,
) -> None:
    """The final 50 % and 90 % intervals of each target as shaded bands, clipped to the axes.

    A band spans the time from the target's first estimate to its segment's end; call after
    the y limits are set (:func:`_zero_based`): the bands never move them.
    """
    low_lim, high_lim = ax.get_ylim()
    labelled: set[str] = set()
    for target in run.targets:
        card = extras.cards.get(target.target_id)
        start = _band_start(run, target, column, after_full_power=after_full_power)
        if card is None or start is None:
            continue
        for level in INTERVAL_LEVELS[::-1]:
            pair = card.interval(quantity, level)
            if pair is None:
                continue
            lo = float(np.clip(pair[0] * scale, low_lim, high_lim))
            hi = float(np.clip(pair[1] * scale, low_lim, high_lim))
            ax.fill_between(
                [start, target.t_end_s],
                [lo, lo],
                [hi, hi],
                color=color,
                alpha=BAND_ALPHA[level],
                linewidth=0,
                label=None if level in labelled else f"{level} % interval (final)",
            )
            labelled.add(level)
    ax.set_ylim(low_lim, high_lim)


def _segment_ids(ax: Axes, run: RunData) -> None:
    """Each target's id written on its segment (top of the axes), with faint boundaries."""
    t_s = _time(run)
    if t_s.size < 2 or not run.targets:
        return
    width = float(t_s[-1] - t_s[0]) or 1.0
    for target in run.targets:
        if not (np.isfinite(target.t_start_s) and np.isfinite(target.t_end_s)):
            continue
        ax.axvline(target.t_start_s, color="0.85", linewidth=0.6, zorder=0)
        if (target.t_end_s - target.t_start_s) / width < MIN_LABEL_SHARE:
            continue
        ax.text(
            (target.t_start_s + target.t_end_s) / 2,
            0.97,
            target.target_id,
            transform=ax.get_xaxis_transform(),
            ha="center",
            va="top",
            fontsize="small",
            color="0.2" if target.estimated else "0.6",
            clip_on=True,
        )


def _kw_to_hp(power_kw: npt.ArrayLike) -> FloatArray:
    return np.asarray(power_kw, dtype=np.float64) * (1000.0 / HP_W)


def _hp_to_kw(power_hp: npt.ArrayLike) -> FloatArray:
    return np.asarray(power_hp, dtype=np.float64) * (HP_W / 1000.0)


def _hp_axis(ax: Axes) -> None:
    secondary = ax.secondary_yaxis("right", functions=(_kw_to_hp, _hp_to_kw))
    secondary.set_ylabel("max power [hp]")


def _torque_brakes(ax: Axes, run: RunData) -> None:
    """Engine torque [% of full load] and brakes (−100 % while applied), thesis figs 4.1/7.1."""
    t_s = _time(run)
    torque = _column(run.estimates, "engine_torque_pct")
    brakes = _column(run.estimates, "brake_active")
    drawn = False
    if np.any(np.isfinite(torque)):
        style = {"color": PALETTE["torque"], "linewidth": 1.0, "label": "engine torque"}
        _line(ax, t_s, torque, _span(t_s), **style)
        drawn = True
    if np.any(np.isfinite(brakes)):
        applied = np.asarray(-100.0 * (brakes > 0.5), dtype=np.float64)
        style = {"color": PALETTE["brakes"], "linewidth": 1.0, "label": "brakes"}
        _line(ax, t_s, applied, _span(t_s), **style)
        drawn = True
    _shade_situations(ax, run, labels=True)
    ax.axhline(0.0, color="0.6", linewidth=0.6)
    ax.set_ylim(-110.0, 110.0)
    ax.set_ylabel("torque / brakes [%]")
    ax.set_title("Internal forces of the own vehicle (brakes shown as −100 % while applied)")
    if not drawn:
        _note(ax, "no engine-torque or brake columns in estimates.csv")
    _legend(ax)


def _kappa_gates(run: RunData) -> tuple[float, float]:
    """The coasting detector's κ window [1/m]: the run's parameters, else thesis 4.1."""
    params = run.info.params
    low, high = params.get("coasting.kappa_min_per_m"), params.get("coasting.kappa_max_per_m")
    if isinstance(low, int | float) and isinstance(high, int | float):
        return float(low), float(high)
    return KAPPA_BAND_PER_M


# --------------------------------------------------------------------------- figures


def road_grade_figure(run: RunData, *, ax: Axes | None = None) -> Figure:
    """Road grade [%] along the drive: at the own vehicle and at the target (thesis fig 6.2).

    The own vehicle's grade is drawn wide and light, the target's thin and dashed on top, so
    both stay visible where they agree (the target's is the own one's, a range later).

    Parameters
    ----------
    run
        The run.
    ax
        Axes to draw into; a new figure when ``None``.

    Returns
    -------
    Figure
        The figure holding the axes.
    """
    fig, ax = _axes_figure(ax)
    t_s = _time(run)
    own, target = (
        _column(run.estimates, "road_grade_pct"),
        _column(run.estimates, "target_grade_pct"),
    )
    span = _span(t_s)
    if np.any(np.isfinite(own)):
        style = {"color": PALETTE["road_own"], "linewidth": 3.0, "alpha": 0.55}
        _line(ax, t_s, own, span, label="road grade at the own vehicle", **style)
    if np.any(np.isfinite(target)):
        style = {"color": PALETTE["road_target"], "linewidth": 1.0, "linestyle": "--"}
        _line(ax, t_s, target, span, label="road grade at the target", **style)
    if not (np.any(np.isfinite(own)) or np.any(np.isfinite(target))):
        _note(ax, "no road grade in estimates.csv")
    ax.axhline(0.0, color="0.6", linewidth=0.6)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("road grade [%] (+ uphill)")
    ax.set_title("Road grade along the drive (thesis fig. 6.2)")
    ax.grid(True, alpha=0.3)
    _time_limits(ax, run)
    _legend(ax)
    return fig


def _kappa_limits(kappa: FloatArray, marks: Sequence[float]) -> tuple[float, float]:
    finite = kappa[np.isfinite(kappa)]
    points = [*KAPPA_BAND_PER_M, 0.0, *marks]
    if finite.size:
        lo, hi = np.quantile(finite, [0.01, 0.99])
        points += [float(lo), float(hi)]
    lo, hi = min(points), max(points)
    pad = 0.1 * (hi - lo)
    return lo - pad, hi + pad


def _recurrent_kappa(target: TargetRecord) -> float | None:
    """Median of a target's accepted intervals' mean κ [1/m] (the recurrent coasting value)."""
    accepted = [iv.kappa_mean for iv in target.coasting_intervals if iv.accepted and iv.kappa_mean]
    return float(np.median(accepted)) if accepted else None


def _kappa_axes(ax: Axes, run: RunData) -> None:
    t_s = _time(run)
    raw, filtered = _column(run.estimates, "kappa"), _column(run.estimates, "kappa_filtered")
    _shade_situations(ax, run, labels=True)
    span = _span(t_s)
    style = {"color": PALETTE["kappa_raw"], "linewidth": 0.6}
    _line(ax, t_s, raw, span, label="κ measured (eq. 4.1)", **style)
    style = {"color": PALETTE["kappa"], "linewidth": 1.2}
    _line(ax, t_s, filtered, span, label="κ̂ Kalman filtered", **style)
    values, starts, ends = [], [], []
    for target in run.targets:
        recurrent = _recurrent_kappa(target)
        if recurrent is not None:
            values.append(recurrent)
            starts.append(target.t_start_s)
            ends.append(target.t_end_s)
    if values:
        ax.hlines(values, starts, ends, colors="black", linestyles="--", linewidth=1.4)
        ax.plot([], [], "k--", label="recurrent coasting κ (median of accepted intervals)")
    for bound in _kappa_gates(run):
        ax.axhline(bound, color="0.4", linestyle=":", linewidth=0.8)
    ax.plot([], [], color="0.4", linestyle=":", label="coasting κ gate (thesis 4.1)")
    ax.set_ylim(*_kappa_limits(filtered, values))
    ax.ticklabel_format(axis="y", style="sci", scilimits=(0, 0))
    ax.set_xlabel("time [s]")
    ax.set_ylabel("κ [1/m]")
    ax.set_title("The signal κ over time (thesis figs. 4.1/4.2)")
    ax.grid(True, alpha=0.3)
    if not np.any(np.isfinite(filtered)) and not np.any(np.isfinite(raw)):
        _note(ax, "no κ values in estimates.csv")
    _segment_ids(ax, run)
    _legend(ax)


def kappa_figure(run: RunData, *, fig: Figure | None = None) -> Figure:
    """κ over time with the recurrent coasting value and the detected situations shaded.

    With own-vehicle truth (a validate run) a panel above shows the engine torque [%] and the
    brakes, as in thesis figs 4.1/4.2.

    Parameters
    ----------
    run
        The run.
    fig
        An empty Figure to draw into; a new one when ``None``.

    Returns
    -------
    Figure
        One panel, or two with own-vehicle truth.
    """
    own = run.has_own_truth
    fig = _new_figure(fig, 2 if own else 1)
    axes = _stack(fig, 2 if own else 1)
    if own:
        _torque_brakes(axes[0], run)
    _kappa_axes(axes[-1], run)
    for ax in axes:
        _time_limits(ax, run)
    return fig


def _own_truth_line(ax: Axes, run: RunData, column: str, label: str) -> bool:
    """The own vehicle's CAN truth [t or kW] over time, dashed; True when drawn."""
    if not (run.has_own_truth and _has_values(run, column)):
        return False
    t_s = _time(run)
    true = _column(run.estimates, column) / 1000.0
    _line(ax, t_s, true, _span(t_s), color=TRUTH_COLOR, linestyle="--", label=label)
    return True


def _mass_axes(ax: Axes, run: RunData, extras: RunExtras) -> None:
    color = PALETTE["mass"]
    drawn = _plot_segments(ax, run, "mass_kg", scale=1e-3, label="estimated mass", color=color)
    if not _own_truth_line(ax, run, "true_mass_kg", "true mass (CAN)"):
        _truth_lines(ax, run, _true_of(run, "mass_kg"), scale=1e-3, label="true mass")
    _interval_marks(ax, run)
    if not drawn:
        _note(ax, "no mass estimate in this run")
    ax.set_ylabel("mass [t]")
    _zero_based(ax)
    _bands(ax, run, extras, "mass_kg", column="mass_kg", scale=1e-3, color=color)
    ax.grid(True, alpha=0.3)
    _segment_ids(ax, run)
    _legend(ax)


def _power_axes(ax: Axes, run: RunData, extras: RunExtras) -> None:
    color = PALETTE["power"]
    drawn = _plot_segments(
        ax,
        run,
        "max_power_w",
        scale=1e-3,
        label="estimated max power",
        color=color,
        after_full_power=True,
    )
    if not _own_truth_line(ax, run, "true_max_power_w", "true max power (CAN)"):
        _truth_lines(ax, run, _true_of(run, "max_power_w"), scale=1e-3, label="true max power")
    if not drawn:
        _note(ax, "no max-power estimate in this run")
    ax.set_ylabel("max power [kW]")
    _zero_based(ax)
    _bands(
        ax,
        run,
        extras,
        "max_power_w",
        column="max_power_w",
        scale=1e-3,
        color=color,
        after_full_power=True,
    )
    _hp_axis(ax)
    ax.grid(True, alpha=0.3)
    _segment_ids(ax, run)
    _legend(ax, right_axis=True)


def mass_power_figure(
    run: RunData, *, fig: Figure | None = None, extras: RunExtras | None = None
) -> Figure:
    """Mass [t] and max power [kW, hp] per target segment against truth (thesis fig 6.3).

    Dots mark each coasting interval's mass at its end (filled = accepted, hollow = rejected);
    the dashed line is the truth of the segment's target (by id or ``"*"``); shaded bands are
    each target's final 50 % and 90 % intervals (from ``extras``), clipped to the axes.

    Parameters
    ----------
    run
        The run.
    fig
        An empty Figure to draw into; a new one when ``None``.
    extras
        Cards (intervals) of the run; no bands when ``None``.

    Returns
    -------
    Figure
        Two panels: mass above, max power below.
    """
    extras = extras or RunExtras()
    fig = _new_figure(fig, 2)
    mass_ax, power_ax = _stack(fig, 2)
    _mass_axes(mass_ax, run, extras)
    mass_ax.set_title("Mass estimate per target segment (thesis fig. 6.3, top)")
    _power_axes(power_ax, run, extras)
    power_ax.set_title("Max engine power estimate (net, at 80 km/h) per segment (fig. 6.3, bottom)")
    power_ax.set_xlabel("time [s]")
    for ax in (mass_ax, power_ax):
        _time_limits(ax, run)
    return fig


def _grade_axes(ax: Axes, run: RunData, extras: RunExtras) -> None:
    measured = _plot_segments(
        ax,
        run,
        "critical_grade_pct_measured",
        scale=1.0,
        label="measured (steepest grade still accelerating)",
        color=PALETTE["grade_measured"],
    )
    estimated = _plot_segments(
        ax,
        run,
        "critical_grade_pct_estimated",
        scale=1.0,
        label="estimated (eq. 5.9, at 80 km/h)",
        color=PALETTE["critical_grade"],
        after_full_power=True,
    )
    truth = _true_from(extras.true_critical_grade_pct)
    _truth_lines(ax, run, truth, scale=1.0, label="true critical grade")
    if not (measured or estimated):
        _note(ax, "no critical grade in this run")
    _zero_based(ax)
    _bands(
        ax,
        run,
        extras,
        "critical_grade_pct",
        column="critical_grade_pct_estimated",
        scale=1.0,
        color=PALETTE["critical_grade"],
        after_full_power=True,
    )
    ax.set_ylabel("critical uphill grade [%]")
    ax.grid(True, alpha=0.3)
    _segment_ids(ax, run)
    _legend(ax)


def critical_grade_figure(
    run: RunData, *, ax: Axes | None = None, extras: RunExtras | None = None
) -> Figure:
    """Estimated vs measured (and true) critical uphill grade [%] per segment (thesis fig 6.4).

    Parameters
    ----------
    run
        The run.
    ax
        Axes to draw into; a new figure when ``None``.
    extras
        The truth file's critical grade and the cards' intervals; none when ``None``.

    Returns
    -------
    Figure
        The figure holding the axes.
    """
    fig, ax = _axes_figure(ax)
    _grade_axes(ax, run, extras or RunExtras())
    ax.set_xlabel("time [s]")
    ax.set_title("Critical uphill grade: estimated vs measured (thesis fig. 6.4)")
    _time_limits(ax, run)
    return fig


def validation_figure(
    run: RunData, *, fig: Figure | None = None, extras: RunExtras | None = None
) -> Figure:
    """The four-panel validation figure of thesis figs 7.1–7.3 (own vehicle vs CAN truth).

    Panels: mass vs true; max power vs true; engine torque and brakes with the detected
    situations shaded; critical grade estimated vs measured. Intervals as in
    :func:`mass_power_figure`.

    Parameters
    ----------
    run
        A validate run (validation.json or own-vehicle truth columns).
    fig
        An empty Figure to draw into; a new one when ``None``.
    extras
        Cards (intervals) of the run; no bands when ``None``.

    Returns
    -------
    Figure
        Four stacked panels.
    """
    extras = extras or RunExtras()
    fig = _new_figure(fig, 4)
    mass_ax, power_ax, force_ax, grade_ax = _stack(fig, 4)
    _mass_axes(mass_ax, run, extras)
    mass_ax.set_title("Mass estimation for the own vehicle (thesis figs. 7.1–7.3)")
    _power_axes(power_ax, run, extras)
    power_ax.set_title("Maximum engine power estimation for the own vehicle")
    _torque_brakes(force_ax, run)
    _grade_axes(grade_ax, run, extras)
    grade_ax.set_title("Critical uphill grade: estimated vs measured")
    grade_ax.set_xlabel("time [s]")
    for ax in (mass_ax, power_ax, force_ax, grade_ax):
        _time_limits(ax, run)
    return fig


# --------------------------------------------------------------------------- per target


def _coast_spans(target: TargetRecord, accepted: bool) -> list[tuple[float, float]]:
    return [
        (iv.t_start_s, iv.t_end_s - iv.t_start_s)
        for iv in target.coasting_intervals
        if iv.accepted is accepted
    ]


def _target_kappa(ax: Axes, run: RunData, target: TargetRecord) -> None:
    """κ of one target with the detector's gates and its accepted and rejected coasts."""
    rows = _segment_slice(run, target)
    t_s = _time(run)[rows]
    raw = _column(run.estimates, "kappa")[rows]
    filtered = _column(run.estimates, "kappa_filtered")[rows]
    span = (target.t_start_s, target.t_end_s)
    _bars(
        ax,
        _coast_spans(target, True),
        color=PALETTE["coasting"],
        alpha=0.28,
        label="accepted coast",
    )
    _bars(
        ax,
        _coast_spans(target, False),
        facecolor="none",
        edgecolor=PALETTE["rejected"],
        hatch="///",
        label="rejected coast",
    )
    _line(ax, t_s, raw, span, color=PALETTE["kappa_raw"], linewidth=0.6, label="κ measured")
    _line(ax, t_s, filtered, span, color=PALETTE["kappa"], linewidth=1.3, label="κ̂ filtered")
    means = [(iv, iv.kappa_mean) for iv in target.coasting_intervals if iv.kappa_mean is not None]
    for iv, kappa in means:
        color = PALETTE["coasting"] if iv.accepted else PALETTE["rejected"]
        ax.hlines(kappa, iv.t_start_s, iv.t_end_s, colors=color, linewidth=2.4)
    recurrent = _recurrent_kappa(target)
    if recurrent is not None:
        ax.axhline(
            recurrent, color="black", linestyle="--", linewidth=1.2, label="recurrent coasting κ"
        )
    for bound in _kappa_gates(run):
        ax.axhline(bound, color="0.4", linestyle=":", linewidth=0.9)
    ax.plot([], [], color="0.4", linestyle=":", label="coasting κ gate")
    ax.set_ylim(*_kappa_limits(filtered, [k for _, k in means]))
    ax.ticklabel_format(axis="y", style="sci", scilimits=(0, 0))
    ax.set_ylabel("κ [1/m]")
    ax.grid(True, alpha=0.3)
    if not np.any(np.isfinite(filtered)):
        _note(ax, "no κ for this target")
    _legend(ax)


def _target_force(ax: Axes, run: RunData, target: TargetRecord, extras: RunExtras) -> None:
    """F_nom and the max-force estimate of one target with its full-power runs."""
    rows = _segment_slice(run, target)
    t_s = _time(run)[rows]
    span = (target.t_start_s, target.t_end_s)
    spans = [(iv.t_start_s, iv.t_end_s - iv.t_start_s) for iv in target.full_power_intervals]
    _bars(ax, spans, color=PALETTE["full_power"], alpha=SHADE_ALPHA, label="full-power run")
    nominal = _column(run.estimates, "f_nominal_n")[rows] / 1000.0
    style = {"color": PALETTE["force"], "linewidth": 0.6, "alpha": 0.45}
    _line(ax, t_s, nominal, span, label="F_nom (eq. 5.2)", **style)
    _, force = _segment_values(run, target, "max_force_n", scale=1e-3, after_full_power=True)
    mask = _segment_mask(run, target)[rows]
    force_t = t_s[mask]
    _line(
        ax,
        force_t,
        force,
        span,
        color=PALETTE["force"],
        linewidth=1.8,
        label="estimated max force F_w,max",
    )
    for iv in target.full_power_intervals:
        if iv.max_force_n is not None:
            ax.hlines(
                iv.max_force_n / 1000.0,
                iv.t_start_s,
                iv.t_end_s,
                colors=PALETTE["full_power"],
                linewidth=2.4,
            )
    true = truth_value(extras.true_max_force_n, target.target_id)
    if true is not None:
        ax.axhline(true / 1000.0, color=TRUTH_COLOR, linestyle="--", label="true max force")
    finite = nominal[np.isfinite(nominal)]
    marks = [v for v in (*force[np.isfinite(force)], (true or 0.0) / 1000.0)]
    if finite.size:
        marks += [float(v) for v in np.quantile(finite, [0.01, 0.99])]
    high = max([0.0, *marks]) or 1.0
    low = min([0.0, *marks])
    ax.set_ylim(low - 0.05 * (high - low), high + 0.12 * (high - low))
    ax.set_ylabel("force [kN]")
    ax.set_xlabel("time [s]")
    ax.grid(True, alpha=0.3)
    _legend(ax)


def target_figure(
    run: RunData,
    target: TargetRecord,
    *,
    fig: Figure | None = None,
    extras: RunExtras | None = None,
) -> Figure:
    """A zoom on one target: κ with the coasting gates and its accepted and rejected coasts,
    and the force envelope (F_nom, max force) with its full-power runs.

    Parameters
    ----------
    run
        The run.
    target
        One of ``run.targets``.
    fig
        An empty Figure to draw into; a new one when ``None``.
    extras
        The truth file's max force; none when ``None``.

    Returns
    -------
    Figure
        Two panels over the target's segment.
    """
    fig = _new_figure(fig, 2)
    kappa_ax, force_ax = _stack(fig, 2)
    kind = target.vehicle_class or "vehicle"
    _target_kappa(kappa_ax, run, target)
    kappa_ax.set_title(f"Target {target.target_id} ({kind}): κ and its coasts")
    _target_force(force_ax, run, target, extras or RunExtras())
    force_ax.set_title(f"Target {target.target_id}: driving-force envelope and full-power runs")
    if np.isfinite(target.t_start_s) and target.t_end_s > target.t_start_s:
        force_ax.set_xlim(target.t_start_s, target.t_end_s)
    return fig


def zoom_targets(run: RunData) -> list[TargetRecord]:
    """The targets that get a zoom figure: the first :data:`MAX_TARGET_FIGURES` estimated
    (heavy) targets with samples, in time order."""
    heavy = [t for t in run.targets if t.estimated and t.t_end_s > t.t_start_s]
    return heavy[:MAX_TARGET_FIGURES]


def _close(a: float, b: float) -> bool:
    return bool(np.isclose(a, b, rtol=1e-6, atol=0.0))


def sensitivity_groups(sens: Sensitivity) -> tuple[list[str], list[str], list[str]]:
    """Split the runs into C_dA variants, c_r variants and runs that vary both.

    Returns
    -------
    tuple of lists of labels
        Runs with the nominal c_r (C_dA varied; includes the nominal run), runs with the
        nominal C_dA (c_r varied; includes the nominal run), and the rest.
    """
    nominal_cda = sens.nominal_cd * sens.nominal_front_area_m2
    cda, cr, both = [], [], []
    for run in sens.runs:
        same_cr = _close(run.cr, sens.nominal_cr)
        same_cda = _close(run.cd * run.front_area_m2, nominal_cda)
        if same_cr:
            cda.append(run.label)
        if same_cda:
            cr.append(run.label)
        if not (same_cr or same_cda):
            both.append(run.label)
    return cda, cr, both


def sensitivity_figure(run: RunData, *, fig: Figure | None = None) -> Figure:
    """Mass estimate over time per C_dA variant and per c_r variant (thesis fig 7.4).

    Parameters
    ----------
    run
        A run with sensitivity.json / sensitivity.csv.
    fig
        An empty Figure to draw into; a new one when ``None``.

    Returns
    -------
    Figure
        Two panels; the nominal run is the thick blue line in both, the truth dashed.

    Raises
    ------
    ValueError
        The run has no sensitivity data.
    """
    sens = run.sensitivity
    if sens is None:
        raise ValueError(f"{run.run_dir}: no sensitivity.json, nothing to draw")
    fig = _new_figure(fig, 2)
    cda_ax, cr_ax = _stack(fig, 2)
    t_s = sens.mass_kg["t_s"].to_numpy(dtype=np.float64)
    by_label = {r.label: r for r in sens.runs}
    cda_labels, cr_labels, both = sensitivity_groups(sens)
    for ax, labels, title, varied in (
        (cda_ax, cda_labels, "Variations in C_dA (thesis fig. 7.4, top)", "cda"),
        (cr_ax, cr_labels, "Variations in c_r (thesis fig. 7.4, bottom)", "cr"),
    ):
        for label in labels:
            r = by_label[label]
            nominal = _close(r.cd * r.front_area_m2, sens.nominal_cd * sens.nominal_front_area_m2)
            nominal = nominal and _close(r.cr, sens.nominal_cr)
            mass_t = sens.mass_kg[label].to_numpy(dtype=np.float64) / 1000.0
            # only the varied parameter: the legend stays narrow enough for the panel
            value = (
                f"C_dA {r.cd * r.front_area_m2:.2f} m²" if varied == "cda" else f"c_r {r.cr:.4g}"
            )
            text = f"{label}: {value}"
            _line(
                ax,
                t_s,
                mass_t,
                _span(t_s),
                color=PALETTE["mass"] if nominal else None,
                linewidth=2.6 if nominal else 1.2,
                zorder=3 if nominal else 2,
                label=f"{text} (nominal)" if nominal and label != "nominal" else text,
            )
        if not _own_truth_line(ax, run, "true_mass_kg", "true mass (CAN)"):
            _truth_lines(ax, run, _true_of(run, "mass_kg"), scale=1e-3, label="true mass")
        if not labels:
            _note(ax, "no run varies only this parameter")
        ax.set_title(title)
        ax.set_ylabel("estimated mass [t]")
        _zero_based(ax)
        ax.grid(True, alpha=0.3)
        _legend(ax)
        if t_s.size > 1:
            ax.set_xlim(float(t_s[0]), float(t_s[-1]))
    if both:
        cr_ax.annotate(
            f"not drawn: {len(both)} runs that vary C_dA and c_r together (in sensitivity.csv)",
            (0.01, 0.02),
            xycoords="axes fraction",
            fontsize="small",
            color="0.35",
        )
    cr_ax.set_xlabel("time [s]")
    return fig


# --------------------------------------------------------------------------- calibration


def reliability_figure(
    coverage: Mapping[str, Sequence[tuple[float, float]]], *, ax: Axes | None = None
) -> Figure:
    """Reliability of central intervals: nominal level [%] against the observed share [%] of
    segments whose truth lies inside, one line per quantity (``coverage``: label → pairs of
    (level, observed)); the diagonal is perfect calibration."""
    fig, ax = _axes_figure(ax)
    ax.plot([0, 100], [0, 100], color="0.6", linestyle="--", linewidth=1, label="calibrated")
    for label, pairs in coverage.items():
        if not pairs:
            continue
        level, observed = zip(*sorted(pairs), strict=True)
        ax.plot(level, observed, marker="o", label=label)
    ax.set_xlim(0, 100)
    ax.set_ylim(0, 100)
    ax.set_aspect("equal")
    ax.set_xlabel("nominal level of the central interval [%]")
    ax.set_ylabel("truth inside [% of segments]")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper left")
    return fig


# --------------------------------------------------------------------------- all


def _target_specs(run: RunData, extras: RunExtras) -> list[FigureSpec]:
    specs = []
    heavy = [t for t in run.targets if t.estimated]
    for target in zoom_targets(run):
        more = len(heavy) - MAX_TARGET_FIGURES
        specs.append(
            FigureSpec(
                name=f"target_{safe_name(target.target_id)}",
                title=f"Target {target.target_id}: coasts and full-power runs",
                caption=(
                    "Top: κ with the coasting detector's gates (dotted); green spans are "
                    "accepted coasts, hatched grey rejected ones, each with its mean κ; dashed: "
                    "the recurrent coasting κ. Bottom: F_nom and the max-force estimate (from "
                    "the end of the first full-power run) with the full-power runs in red."
                    + (
                        f" Zooms of the first {MAX_TARGET_FIGURES} heavy targets; {more} more "
                        "are in estimates.csv."
                        if more > 0
                        else ""
                    )
                ),
                figure=target_figure(run, target, extras=extras),
            )
        )
    return specs


def build_figures(run: RunData, extras: RunExtras | None = None) -> list[FigureSpec]:
    """Every figure that applies to the run, in report order.

    Mass/power and critical grade first, then a zoom per heavy target (at most
    :data:`MAX_TARGET_FIGURES`), κ and road grade over the drive; with validation data the
    four-panel validation figure, with sensitivity data the sensitivity figure. The climbs'
    prediction figures are :func:`vahead_cli.report.prediction.climb_figures`.
    """
    extras = extras or RunExtras()
    specs = [
        FigureSpec(
            name="mass_power",
            title="Mass and max power per target",
            caption=(
                "Estimates restart at each new target (its id on top). Dashed: truth (when "
                "known). Dots: each coasting interval's mass, filled if accepted, hollow if "
                "rejected. Shaded: the final 50 % (darker) and 90 % intervals, cut at the axes. "
                "Power is drawn from the end of the first full-power run."
            ),
            figure=mass_power_figure(run, extras=extras),
        ),
        FigureSpec(
            name="critical_grade",
            title="Critical uphill grade",
            caption=(
                "Estimated from mass and max force at 80 km/h (eq. 5.9), from the end of the "
                "first full-power run, vs measured: the steepest grade so far on which the "
                "target still accelerated. Dashed: the truth file's critical grade."
            ),
            figure=critical_grade_figure(run, extras=extras),
        ),
        *_target_specs(run, extras),
        FigureSpec(
            name="kappa",
            title="κ and the detected situations",
            caption=(
                "κ = (a + g sin α + g c_r cos α)/v² and its Kalman estimate. While the target "
                "coasts κ settles at −ρC_dA/(2m): the dashed line is the median of the accepted "
                "intervals' mean κ per target. Green: detected coasting, red: detected full "
                "power."
                + (" Top: the own vehicle's engine torque and brakes." if run.has_own_truth else "")
            ),
            figure=kappa_figure(run),
        ),
        FigureSpec(
            name="road_grade",
            title="Road grade",
            caption=(
                "Road grade at the own vehicle (wide) and at the target (dashed) over time; "
                "positive is uphill. The thesis method seeks coasting only below −0.9 % and "
                "full power only above +0.4 %."
            ),
            figure=road_grade_figure(run),
        ),
    ]
    if run.validation is not None or run.has_own_truth:
        specs.append(
            FigureSpec(
                name="validation",
                title="Validation against the own vehicle's CAN truth",
                caption=(
                    "Own vehicle estimated as if it were the target: mass and max power against "
                    "CAN truth with their intervals, the detected situations against torque and "
                    "brakes, and the critical grade."
                ),
                figure=validation_figure(run, extras=extras),
            )
        )
    if run.sensitivity is not None:
        specs.append(
            FigureSpec(
                name="sensitivity",
                title="Sensitivity to C_dA and c_r",
                caption=(
                    "The mass estimate re-run with C_d, A and c_r at their limits (Table 7.2). "
                    "Thick blue: nominal values; dashed: the true mass."
                ),
                figure=sensitivity_figure(run),
            )
        )
    return specs


def safe_name(text: str) -> str:
    """``text`` as a file-name part: letters, digits, ``-`` and ``_`` kept, others ``_``."""
    return "".join(c if c.isalnum() or c in "-_" else "_" for c in text) or "_"


def figure_bytes(fig: Figure, fmt: str) -> bytes:
    """The figure encoded as ``"png"`` or ``"svg"`` at :data:`DPI`, without time stamps."""
    buffer = io.BytesIO()
    metadata: dict[str, str | None] = {"Date": None} if fmt == "svg" else {"Software": None}
    fig.savefig(buffer, format=fmt, dpi=DPI, metadata=metadata)
    return buffer.getvalue()
