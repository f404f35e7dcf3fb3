"""The thesis's figures for any run, one function each.

Every function draws into the given Axes (``ax=``) or empty Figure (``fig=``), or a new one,
and returns the Figure. Only :class:`matplotlib.figure.Figure` is used (no pyplot state), so
rendering is headless and thread-safe; saving goes through the Agg/SVG canvases.

Estimates restart at each target segment, so every per-segment series is drawn segment by
segment (no line joins two targets) and truth is drawn over each segment it applies to.
"""

from __future__ import annotations

import io
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Final

import numpy as np
import numpy.typing as npt
import pandas as pd
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from vahead_cli.report.decimate import decimate
from vahead_cli.report.load import RunData
from vahead_cli.runfolder.document import TargetRecord
from vahead_cli.runfolder.sensitivity import Sensitivity
from vahead_cli.runfolder.truth import truth_for

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]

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

COASTING_COLOR: Final = "tab:green"
FULL_POWER_COLOR: Final = "tab:red"
ESTIMATE_COLOR: Final = "tab:blue"
TRUTH_COLOR: Final = "black"
SHADE_ALPHA: Final = 0.18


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


def _segment_mask(run: RunData, target: TargetRecord) -> BoolArray:
    """The samples of a target's segment: its id, within its start and end [s].

    The times are increasing, so only the samples between start and end are compared by id
    (comparing a whole 10 h column of ids per target took 10 ms each).
    """
    t_s = _time(run)
    first = int(np.searchsorted(t_s, target.t_start_s, side="left"))
    last = int(np.searchsorted(t_s, target.t_end_s, side="right"))
    mask = np.zeros(t_s.size, dtype=bool)
    mask[first:last] = run.target_ids[first:last] == target.target_id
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


def _shade(ax: Axes, t_s: FloatArray, mask: BoolArray, color: str, label: str | None) -> None:
    spans = _runs(t_s, mask)
    if spans:
        ax.broken_barh(
            spans,
            (0.0, 1.0),
            transform=ax.get_xaxis_transform(),
            color=color,
            alpha=SHADE_ALPHA,
            linewidth=0,
            label=label,
        )


def _shade_situations(ax: Axes, run: RunData, *, labels: bool) -> None:
    t_s = _time(run)
    for name, color, label in (
        ("coasting", COASTING_COLOR, "detected coasting (F_w = 0)"),
        ("full_power", FULL_POWER_COLOR, "detected full power (F_w = F_w,max)"),
    ):
        mask = _column(run.estimates, name) > 0.5
        _shade(ax, t_s, mask, color, label if labels else None)


def _legend(ax: Axes, *, right_axis: bool = False) -> None:
    """The legend outside the axes on the right (past a right-hand axis), never over data."""
    handles, labels = ax.get_legend_handles_labels()
    if handles:
        ax.legend(
            handles,
            labels,
            loc="upper left",
            bbox_to_anchor=(1.12 if right_axis else 1.01, 1.0),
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


def _zero_based(ax: Axes) -> None:
    """Y from 0 (or the lowest value below it) to 12 % above the highest value drawn.

    Zero-based like the thesis's figures, so the size of a difference reads true; the margin
    keeps a line at the top from hiding under the frame.
    """
    bottom, top = float(ax.dataLim.y0), float(ax.dataLim.y1)
    if not (np.isfinite(top) and np.isfinite(bottom)):
        ax.set_ylim(0.0, 1.0)
        return
    low, high = min(bottom, 0.0), max(top, 0.0)
    span = high - low if high > low else 1.0
    ax.set_ylim(low - (0.05 * span if low < 0 else 0.0), high + 0.12 * span)


def _time_limits(ax: Axes, run: RunData) -> None:
    t_s = _time(run)
    if t_s.size > 1:
        ax.set_xlim(float(t_s[0]), float(t_s[-1]))


def _plot_segments(
    ax: Axes,
    run: RunData,
    column: str,
    *,
    scale: float,
    label: str,
    color: str = ESTIMATE_COLOR,
    linestyle: str = "-",
) -> bool:
    """Plot one estimate column segment by segment; True when anything finite was drawn."""
    t_s, values = _time(run), _column(run.estimates, column) * scale
    drawn = False
    for target in run.targets:
        mask = _segment_mask(run, target)
        if not np.any(np.isfinite(values[mask])):
            continue
        _line(
            ax,
            t_s[mask],
            values[mask],
            _span(t_s),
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


def _true_mass(run: RunData) -> Callable[[str], float | None]:
    def value(target_id: str) -> float | None:
        truth = truth_for(run.truth, target_id)
        return None if truth is None else truth.mass_kg

    return value


def _true_power(run: RunData) -> Callable[[str], float | None]:
    def value(target_id: str) -> float | None:
        truth = truth_for(run.truth, target_id)
        return None if truth is None else truth.max_power_w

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
                markeredgecolor=COASTING_COLOR,
                markerfacecolor=COASTING_COLOR if accepted else "none",
                label="accepted interval" if accepted else "rejected interval",
            )


def _bounds_marks(ax: Axes, run: RunData, *, power: bool) -> None:
    """The robust method's [low, high] bound per target, as an error bar at the segment end."""
    x, mid, err = [], [], []
    scale = 1e-3
    for target in run.targets:
        bound = target.max_power_w_interval if power else target.mass_kg_interval
        if bound is None:
            continue
        lo, hi = bound.low * scale, bound.high * scale
        x.append(target.t_end_s)
        mid.append((lo + hi) / 2)
        err.append((hi - lo) / 2)
    if x:
        ax.errorbar(
            x, mid, yerr=err, fmt="none", ecolor="tab:purple", capsize=4, label="[low, high] bound"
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
        _line(ax, t_s, torque, _span(t_s), color="tab:orange", linewidth=1.0, label="engine torque")
        drawn = True
    if np.any(np.isfinite(brakes)):
        applied = np.asarray(-100.0 * (brakes > 0.5), dtype=np.float64)
        _line(ax, t_s, applied, _span(t_s), color="tab:gray", linewidth=1.0, label="brakes")
        drawn = True
    _shade_situations(ax, run, labels=True)
    ax.axhline(0.0, color="0.6", linewidth=0.6)
    ax.set_ylim(-110.0, 110.0)
    ax.set_ylabel("torque / brakes [%]")
    ax.set_title("Internal forces of the own vehicle (brakes shown as −100 % while applied)")
    if not drawn:
        _note(ax, "no engine-torque or brake columns in estimates.csv")
    _legend(ax)


# --------------------------------------------------------------------------- figures


def road_grade_figure(run: RunData, *, ax: Axes | None = None) -> Figure:
    """Road grade [%] along the drive: at the own vehicle and at the target (thesis fig 6.2).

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
        label = "road grade at the own vehicle"
        _line(ax, t_s, own, span, color="tab:brown", linewidth=1.2, label=label)
    if np.any(np.isfinite(target)):
        label = "road grade at the target"
        _line(ax, t_s, target, span, color=ESTIMATE_COLOR, linewidth=1.0, label=label)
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


def _kappa_axes(ax: Axes, run: RunData) -> None:
    t_s = _time(run)
    raw, filtered = _column(run.estimates, "kappa"), _column(run.estimates, "kappa_filtered")
    _shade_situations(ax, run, labels=True)
    span = _span(t_s)
    _line(ax, t_s, raw, span, color="0.7", linewidth=0.6, label="κ measured (eq. 4.1)")
    _line(ax, t_s, filtered, span, color=ESTIMATE_COLOR, linewidth=1.2, label="κ̂ Kalman filtered")
    values, starts, ends = [], [], []
    for target in run.targets:
        accepted = [
            iv.kappa_mean
            for iv in target.coasting_intervals
            if iv.accepted and iv.kappa_mean is not None
        ]
        if accepted:
            values.append(float(np.median(accepted)))
            starts.append(target.t_start_s)
            ends.append(target.t_end_s)
    if values:
        ax.hlines(values, starts, ends, colors="black", linestyles="--", linewidth=1.4)
        ax.plot([], [], "k--", label="recurrent coasting κ (median of accepted intervals)")
    for bound in KAPPA_BAND_PER_M:
        ax.axhline(bound, color="0.4", linestyle=":", linewidth=0.8)
    ax.plot([], [], color="0.4", linestyle=":", label="coasting κ window (thesis 4.1)")
    ax.set_ylim(*_kappa_limits(filtered, values))
    ax.ticklabel_format(axis="y", style="sci", scilimits=(0, 0))
    ax.set_xlabel("time [s]")
    ax.set_ylabel("κ [1/m]")
    ax.set_title("The signal κ over time (thesis figs. 4.1/4.2)")
    ax.grid(True, alpha=0.3)
    if not np.any(np.isfinite(filtered)) and not np.any(np.isfinite(raw)):
        _note(ax, "no κ values in estimates.csv")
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


def _mass_axes(ax: Axes, run: RunData, *, own_truth: bool) -> None:
    drawn = _plot_segments(ax, run, "mass_kg", scale=1e-3, label="estimated mass")
    if own_truth and _has_values(run, "true_mass_kg"):
        true = _column(run.estimates, "true_mass_kg") / 1000.0
        t_s = _time(run)
        style = {"color": TRUTH_COLOR, "linestyle": "--", "label": "true mass (CAN)"}
        _line(ax, t_s, true, _span(t_s), **style)
    else:
        _truth_lines(ax, run, _true_mass(run), scale=1e-3, label="true mass")
    _interval_marks(ax, run)
    _bounds_marks(ax, run, power=False)
    if not drawn:
        _note(ax, "no mass estimate in this run")
    ax.set_ylabel("mass [t]")
    _zero_based(ax)
    ax.grid(True, alpha=0.3)
    _legend(ax)


def _power_axes(ax: Axes, run: RunData, *, own_truth: bool) -> None:
    drawn = _plot_segments(ax, run, "max_power_w", scale=1e-3, label="estimated max power")
    if own_truth and _has_values(run, "true_max_power_w"):
        true = _column(run.estimates, "true_max_power_w") / 1000.0
        t_s = _time(run)
        style = {"color": TRUTH_COLOR, "linestyle": "--", "label": "true max power (CAN)"}
        _line(ax, t_s, true, _span(t_s), **style)
    else:
        _truth_lines(ax, run, _true_power(run), scale=1e-3, label="true max power")
    _bounds_marks(ax, run, power=True)
    if not drawn:
        _note(ax, "no max-power estimate in this run")
    ax.set_ylabel("max power [kW]")
    _zero_based(ax)
    _hp_axis(ax)
    ax.grid(True, alpha=0.3)
    _legend(ax, right_axis=True)


def mass_power_figure(run: RunData, *, fig: Figure | None = None) -> Figure:
    """Mass [t] and max power [kW, hp] per target segment against truth (thesis fig 6.3).

    Dots mark each coasting interval's mass at its end (filled = accepted, hollow = rejected);
    the dashed line is the truth of the segment's target (by id or ``"*"``).

    Parameters
    ----------
    run
        The run.
    fig
        An empty Figure to draw into; a new one when ``None``.

    Returns
    -------
    Figure
        Two panels: mass above, max power below.
    """
    fig = _new_figure(fig, 2)
    mass_ax, power_ax = _stack(fig, 2)
    _mass_axes(mass_ax, run, own_truth=False)
    mass_ax.set_title("Mass estimate per target segment (thesis fig. 6.3, top)")
    _power_axes(power_ax, run, own_truth=False)
    power_ax.set_title("Max engine power estimate (net, at 80 km/h) per segment (fig. 6.3, bottom)")
    power_ax.set_xlabel("time [s]")
    for ax in (mass_ax, power_ax):
        _time_limits(ax, run)
    return fig


def _grade_axes(ax: Axes, run: RunData) -> None:
    measured = _plot_segments(
        ax,
        run,
        "critical_grade_pct_measured",
        scale=1.0,
        label="measured",
        color="tab:orange",
    )
    estimated = _plot_segments(
        ax,
        run,
        "critical_grade_pct_estimated",
        scale=1.0,
        label="estimated (eq. 5.9, at 80 km/h)",
        color=ESTIMATE_COLOR,
        linestyle="--",
    )
    if not (measured or estimated):
        _note(ax, "no critical grade in this run")
    _zero_based(ax)
    ax.set_ylabel("critical uphill grade [%]")
    ax.grid(True, alpha=0.3)
    _legend(ax)


def critical_grade_figure(run: RunData, *, ax: Axes | None = None) -> Figure:
    """Estimated vs measured critical uphill grade [%] per segment (thesis fig 6.4).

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
    _grade_axes(ax, run)
    ax.set_xlabel("time [s]")
    ax.set_title("Critical uphill grade: estimated vs measured (thesis fig. 6.4)")
    _time_limits(ax, run)
    return fig


def validation_figure(run: RunData, *, fig: Figure | None = None) -> Figure:
    """The four-panel validation figure of thesis figs 7.1–7.3 (own vehicle vs CAN truth).

    Panels: mass vs true; max power vs true; engine torque and brakes with the detected
    situations shaded; critical grade estimated vs measured.

    Parameters
    ----------
    run
        A validate run (validation.json or own-vehicle truth columns).
    fig
        An empty Figure to draw into; a new one when ``None``.

    Returns
    -------
    Figure
        Four stacked panels.
    """
    fig = _new_figure(fig, 4)
    mass_ax, power_ax, force_ax, grade_ax = _stack(fig, 4)
    _mass_axes(mass_ax, run, own_truth=True)
    mass_ax.set_title("Mass estimation for the own vehicle (thesis figs. 7.1–7.3)")
    _power_axes(power_ax, run, own_truth=True)
    power_ax.set_title("Maximum engine power estimation for the own vehicle")
    _torque_brakes(force_ax, run)
    _grade_axes(grade_ax, run)
    grade_ax.set_title("Critical uphill grade: estimated vs measured")
    grade_ax.set_xlabel("time [s]")
    for ax in (mass_ax, power_ax, force_ax, grade_ax):
        _time_limits(ax, run)
    return fig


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
        Two panels; the nominal run is the thick green line in both.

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
                color=COASTING_COLOR if nominal else None,
                linewidth=2.6 if nominal else 1.2,
                zorder=3 if nominal else 2,
                label=f"{text} (nominal)" if nominal and label != "nominal" else text,
            )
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


def build_figures(run: RunData) -> list[FigureSpec]:
    """Every figure that applies to the run, in report order.

    Always: road grade, κ, mass/power, critical grade. With validation data: the four-panel
    validation figure. With sensitivity data: the sensitivity figure.
    """
    specs = [
        FigureSpec(
            name="road_grade",
            title="Road grade",
            caption=(
                "Road grade at the own vehicle and at the target over time; positive is uphill. "
                "The thesis method seeks coasting only below −0.9 % and full power only above "
                "+0.4 %."
            ),
            figure=road_grade_figure(run),
        ),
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
            name="mass_power",
            title="Mass and max power per target",
            caption=(
                "Estimates restart at each new target. Dashed: truth (when known). Dots: each "
                "coasting interval's mass, filled if accepted, hollow if rejected."
            ),
            figure=mass_power_figure(run),
        ),
        FigureSpec(
            name="critical_grade",
            title="Critical uphill grade",
            caption=(
                "Estimated from mass and max force at 80 km/h (eq. 5.9) vs measured: the "
                "steepest grade so far on which the target still accelerated."
            ),
            figure=critical_grade_figure(run),
        ),
    ]
    if run.validation is not None or run.has_own_truth:
        specs.append(
            FigureSpec(
                name="validation",
                title="Validation against the own vehicle's CAN truth",
                caption=(
                    "Own vehicle estimated as if it were the target: mass and max power against "
                    "CAN truth, the detected situations against torque and brakes, and the "
                    "critical grade."
                ),
                figure=validation_figure(run),
            )
        )
    if run.sensitivity is not None:
        specs.append(
            FigureSpec(
                name="sensitivity",
                title="Sensitivity to C_dA and c_r",
                caption=(
                    "The mass estimate re-run with C_d, A and c_r at their limits (Table 7.2). "
                    "Thick green: nominal values."
                ),
                figure=sensitivity_figure(run),
            )
        )
    return specs


def figure_bytes(fig: Figure, fmt: str) -> bytes:
    """The figure encoded as ``"png"`` or ``"svg"`` at :data:`DPI`, without time stamps."""
    buffer = io.BytesIO()
    metadata: dict[str, str | None] = {"Date": None} if fmt == "svg" else {"Software": None}
    fig.savefig(buffer, format=fmt, dpi=DPI, metadata=metadata)
    return buffer.getvalue()
