"""Figures that carry their message: axes set by the estimates and truth, nothing drawn outside
the axes, interval bands clipped, legends apart, one colour per quantity (issue 20)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
from matplotlib.artist import Artist
from matplotlib.axes import Axes
from matplotlib.backend_bases import RendererBase
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import PolyCollection
from matplotlib.figure import Figure
from matplotlib.legend import Legend
from matplotlib.lines import Line2D
from matplotlib.transforms import Bbox

from test_report import (
    EST_MASS_KG,
    EST_POWER_W,
    FULL_POWER,
    SEGMENTS,
    TRUE_MASS_KG,
    default_truth,
    edit_results,
    write_run,
)
from vahead_cli.report import figures as figs
from vahead_cli.report import load_run, read_extras
from vahead_cli.report.load import RunData
from vahead_cli.report.tables import RunExtras

#: Intervals far wider than the estimates, as the robust method gives before a target is
#: trusted (15–80 t, 190–1015 kW on the bundled drive): the axes must not follow them.
WIDE_MASS_KG = (5000.0, 90000.0)
WIDE_POWER_W = (100000.0, 1200000.0)
TRUE_GRADE_PCT = {"17": 3.4, "23": 1.9}


def _with_intervals(doc: dict[str, Any]) -> None:
    """The trust fields of results.json: 50/90 % intervals, trusted-from time, warnings."""
    for target in doc["targets"]:
        mass = target["mass_kg"]
        target["intervals"] = {
            "mass_kg": {"50": [0.95 * mass, 1.05 * mass], "90": list(WIDE_MASS_KG)},
            "max_power_w": {"90": list(WIDE_POWER_W)},
            "critical_grade_pct": {"50": [2.0, 4.0], "90": [-5.0, 40.0]},
        }
        target["trusted_from_s"] = target["t_start_s"] + 60.0
        target["warnings"] = [{"code": "prior_dominated", "message": "power rests on the prior"}]
    for tid, grade in TRUE_GRADE_PCT.items():
        doc["truth"]["targets"][tid]["critical_grade_pct"] = grade
        doc["truth"]["targets"][tid]["max_force_n"] = 14000.0


@pytest.fixture(scope="module")
def trust_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    run_dir = write_run(tmp_path_factory.mktemp("trust") / "run", truth=default_truth())
    edit_results(run_dir, _with_intervals)
    return run_dir


@pytest.fixture(scope="module")
def own_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    run_dir = write_run(tmp_path_factory.mktemp("own") / "run", validation=True)
    edit_results(run_dir, lambda doc: _with_intervals({**doc, "truth": default_truth()}))
    return run_dir


def _loaded(run_dir: Path) -> tuple[RunData, RunExtras]:
    return load_run(run_dir), read_extras(run_dir)


def _renderer(fig: Figure) -> RendererBase:
    """Lay out and draw once on an Agg canvas: the extents are then final."""
    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    return canvas.get_renderer()


def _outside(ax: Axes, renderer: RendererBase) -> list[str]:
    """The drawn artists of ``ax`` whose extent leaves the axes (1 px tolerance)."""
    box: Bbox = ax.bbox.padded(1.0)
    own = {ax.patch, ax.title, ax._left_title, ax._right_title, *ax.spines.values()}  # type: ignore[attr-defined]
    out = []
    for artist in ax.get_children():
        if artist in own or not artist.get_visible() or isinstance(artist, Legend):
            continue
        if artist in (ax.xaxis, ax.yaxis) or artist in ax.child_axes:
            continue
        extent = _extent(artist, renderer)
        if extent is None:
            continue
        inside = (
            extent.x0 >= box.x0
            and extent.x1 <= box.x1
            and extent.y0 >= box.y0
            and extent.y1 <= box.y1
        )
        if not inside:
            out.append(f"{type(artist).__name__} {artist.get_label()!r} {extent.bounds}")
    return out


def _extent(artist: Artist, renderer: RendererBase) -> Bbox | None:
    if (
        isinstance(artist, Line2D)
        and not np.isfinite(np.asarray(artist.get_ydata(), dtype=float)).any()
    ):
        return None
    extent = artist.get_window_extent(renderer)
    if not np.all(np.isfinite(extent.get_points())) or extent.width == extent.height == 0:
        return None
    return extent


def _lines(ax: Axes, label: str) -> list[Line2D]:
    return [ln for ln in ax.get_lines() if ln.get_label() == label]


def _drawn_y(ax: Axes) -> np.ndarray:
    """Every finite y of the lines and markers drawn in data coordinates."""
    values = [
        np.asarray(ln.get_ydata(), dtype=float)
        for ln in ax.get_lines()
        if ln.get_transform() == ax.transData
    ]
    values = [v[np.isfinite(v)] for v in values if v.size]
    return np.concatenate(values) if values else np.zeros(0)


def test_axes_are_set_by_estimates_and_truth_not_by_the_intervals(trust_run: Path) -> None:
    run, extras = _loaded(trust_run)
    fig = figs.mass_power_figure(run, extras=extras)
    mass_ax, power_ax = fig.axes[:2]
    low, high = mass_ax.get_ylim()
    wanted = [*EST_MASS_KG.values(), *TRUE_MASS_KG.values()]
    assert low == 0.0 and max(wanted) / 1000.0 < high < WIDE_MASS_KG[1] / 1000.0
    assert np.all((_drawn_y(mass_ax) >= low) & (_drawn_y(mass_ax) <= high))
    p_high = power_ax.get_ylim()[1]
    assert p_high < WIDE_POWER_W[1] / 1000.0 and EST_POWER_W["17"] / 1000.0 < p_high
    # The bands are there and clipped to the axes: their bounds are the axes' limits.
    bands = [c for c in mass_ax.collections if isinstance(c, PolyCollection)]
    assert {str(c.get_label()) for c in bands} >= {"90 % interval (final)", "50 % interval (final)"}
    ys = np.concatenate([p.vertices[:, 1] for c in bands for p in c.get_paths()])
    assert ys.min() >= low and ys.max() <= high


@pytest.mark.parametrize("name", ["mass_power", "critical_grade", "validation", "target"])
def test_no_artist_lies_outside_its_axes(trust_run: Path, own_run: Path, name: str) -> None:
    run, extras = _loaded(own_run if name == "validation" else trust_run)
    if name == "target":
        fig = figs.target_figure(run, run.targets[0], extras=extras)
        axes = fig.axes[1:]  # the force panel: κ's measured noise is cut at the gates on purpose
    else:
        draw = {
            "mass_power": figs.mass_power_figure,
            "critical_grade": figs.critical_grade_figure,
            "validation": figs.validation_figure,
        }[name]
        fig = draw(run, extras=extras)
        axes = [ax for ax in fig.axes if ax.get_ylabel() and "[hp]" not in ax.get_ylabel()]
    renderer = _renderer(fig)
    for ax in axes:
        assert _outside(ax, renderer) == [], ax.get_title()


@pytest.mark.parametrize("name", ["mass_power", "validation", "target", "kappa"])
def test_legends_overlap_neither_each_other_nor_an_axes(
    trust_run: Path, own_run: Path, name: str
) -> None:
    run, extras = _loaded(own_run if name == "validation" else trust_run)
    fig = {
        "mass_power": lambda: figs.mass_power_figure(run, extras=extras),
        "validation": lambda: figs.validation_figure(run, extras=extras),
        "target": lambda: figs.target_figure(run, run.targets[0], extras=extras),
        "kappa": lambda: figs.kappa_figure(run),
    }[name]()
    renderer = _renderer(fig)
    legends = [ax.get_legend() for ax in fig.axes if ax.get_legend() is not None]
    boxes = [legend.get_window_extent(renderer) for legend in legends]
    assert boxes
    figure_box = fig.bbox.padded(1.0)
    for k, box in enumerate(boxes):
        assert figure_box.containsx(box.x0) and figure_box.containsx(box.x1)
        for other in boxes[k + 1 :]:
            assert not box.overlaps(other)
        for ax in fig.axes:
            if ax.get_ylabel() and "[hp]" not in ax.get_ylabel():
                assert not box.overlaps(ax.bbox), ax.get_title()


def test_nothing_is_drawn_before_an_estimate_exists(trust_run: Path) -> None:
    run, extras = _loaded(trust_run)
    fig = figs.mass_power_figure(run, extras=extras)
    (power,) = _lines(fig.axes[1], "estimated max power")
    x = np.asarray(power.get_xdata(), dtype=float)
    y = np.asarray(power.get_ydata(), dtype=float)
    first_end = FULL_POWER["17"][0][1]
    assert np.all(~np.isfinite(y[x < first_end])) and np.isfinite(y[x >= first_end]).any()
    grade_ax = figs.critical_grade_figure(run, extras=extras).axes[0]
    (estimated,) = _lines(grade_ax, "estimated (eq. 5.9, at 80 km/h)")
    gx = np.asarray(estimated.get_xdata(), dtype=float)
    gy = np.asarray(estimated.get_ydata(), dtype=float)
    assert np.all(~np.isfinite(gy[gx < first_end]))


def test_critical_grade_shows_the_truth_file_value(trust_run: Path) -> None:
    run, extras = _loaded(trust_run)
    ax = figs.critical_grade_figure(run, extras=extras).axes[0]
    assert _lines(ax, "true critical grade")
    truth = [c for c in ax.collections if c.get_linestyle()[0][1] is not None]
    ys = {round(float(y), 9) for c in truth for s in c.get_segments() for y in s[:, 1]}
    assert ys == {round(v, 9) for v in TRUE_GRADE_PCT.values()}
    low, high = ax.get_ylim()
    assert low <= min(TRUE_GRADE_PCT.values()) and max(TRUE_GRADE_PCT.values()) < high < 40.0


def test_target_ids_are_written_on_their_segments(trust_run: Path) -> None:
    run, extras = _loaded(trust_run)
    for ax in figs.mass_power_figure(run, extras=extras).axes[:2]:
        placed = {t.get_text(): t.get_position()[0] for t in ax.texts}
        for tid, t0, t1 in SEGMENTS:
            assert t0 < placed[tid] < t1


def test_one_colour_per_quantity_across_figures(own_run: Path) -> None:
    run, extras = _loaded(own_run)
    from matplotlib.colors import to_hex

    expected = {
        "estimated mass": figs.PALETTE["mass"],
        "estimated max power": figs.PALETTE["power"],
        "estimated (eq. 5.9, at 80 km/h)": figs.PALETTE["critical_grade"],
    }
    drawn: dict[str, set[str]] = {label: set() for label in expected}
    for fig in (
        figs.mass_power_figure(run, extras=extras),
        figs.critical_grade_figure(run, extras=extras),
        figs.validation_figure(run, extras=extras),
    ):
        for ax in fig.axes:
            for line in ax.get_lines():
                if line.get_label() in drawn:
                    drawn[str(line.get_label())].add(to_hex(line.get_color()))
    assert drawn == {label: {to_hex(color)} for label, color in expected.items()}


def test_road_grade_lines_are_both_visible(trust_run: Path) -> None:
    ax = figs.road_grade_figure(load_run(trust_run)).axes[0]
    (own,) = _lines(ax, "road grade at the own vehicle")
    (target,) = _lines(ax, "road grade at the target")
    # The target's line is drawn over the own one, thinner and dashed: both show where equal.
    assert own.get_linewidth() > 2 * target.get_linewidth()
    assert target.get_linestyle() == "--" and own.get_zorder() <= target.get_zorder()


def test_sensitivity_figure_has_the_true_mass(tmp_path: Path) -> None:
    run_dir = write_run(tmp_path / "run", truth=default_truth(), sensitivity=True)
    fig = figs.sensitivity_figure(load_run(run_dir))
    for ax in fig.axes:
        assert _lines(ax, "true mass")


def test_target_zoom_marks_accepted_and_rejected_coasts(trust_run: Path) -> None:
    run, extras = _loaded(trust_run)
    target = run.targets[0]
    fig = figs.target_figure(run, target, extras=extras)
    kappa_ax, force_ax = fig.axes[:2]
    labels = {str(c.get_label()) for c in kappa_ax.collections}
    assert {"accepted coast", "rejected coast"} <= labels
    assert "full-power run" in {str(c.get_label()) for c in force_ax.collections}
    assert _lines(force_ax, "true max force")
    assert kappa_ax.get_xlim() == (target.t_start_s, target.t_end_s)


def test_zooms_are_capped_so_the_cost_does_not_grow_with_the_drive(trust_run: Path) -> None:
    run, extras = _loaded(trust_run)
    many = run.__class__(
        **{**run.__dict__, "targets": tuple(run.targets) * (figs.MAX_TARGET_FIGURES + 3)}
    )
    assert len(figs.zoom_targets(many)) == figs.MAX_TARGET_FIGURES
    names = [s.name for s in figs.build_figures(run, extras)]
    assert names[:2] == ["mass_power", "critical_grade"]
    assert names[2:4] == ["target_17", "target_23"]


def test_the_outside_check_finds_an_artist_past_the_axes() -> None:
    fig = Figure(figsize=(4.0, 3.0), dpi=figs.DPI)
    ax = fig.add_subplot()
    ax.plot([0.0, 1.0], [0.0, 1.0], label="inside")
    ax.fill_between([0.0, 1.0], [0.2, 0.2], [5.0, 5.0], label="band past the top")
    ax.set_ylim(0.0, 1.0)
    (found,) = _outside(ax, _renderer(fig))
    assert "band past the top" in found
