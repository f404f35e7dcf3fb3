"""Tests of vahead_cli.report: loading run folders, figures, error tables, HTML, CLI."""

from __future__ import annotations

import base64
import io
import json
import os
import shutil
import subprocess
import warnings
from html.parser import HTMLParser
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner
from matplotlib.figure import Figure
from PIL import Image

from vahead_cli.apps.jobs import analyze_log
from vahead_cli.errors import ResultsError
from vahead_cli.estimation.types import SAMPLE_COLUMNS
from vahead_cli.report import figures as figs
from vahead_cli.report import load_run, render_run
from vahead_cli.report.tables import NA, error_tables, errors_csv, run_warnings
from vahead_cli.runfolder.files import write_csv_atomic
from vahead_cli.runfolder.tables import estimates_as_read, read_estimates
from vahead_cli.simulate import load_scenario, simulate, write_drive

RATE_HZ = 10.0
DURATION_S = 600.0
# Two target segments with a gap (no target) between them, as after a cut-in.
SEGMENTS = (("17", 5.0, 340.0), ("23", 360.0, 595.0))
TRUE_MASS_KG = {"17": 21120.0, "23": 40000.0}
TRUE_POWER_W = {"17": 300000.0, "23": 400000.0}
EST_MASS_KG = {"17": 20000.0, "23": 44000.0}
EST_POWER_W = {"17": 310000.0, "23": None}
# Coasting intervals: (t_start, t_end, kappa_mean, accepted, mass_kg)
INTERVALS = {
    "17": [
        (40.0, 60.0, -1.6e-4, True, 19000.0),
        (120.0, 135.0, -3.0e-4, False, None),
        (200.0, 220.0, -1.5e-4, True, 20000.0),
    ],
    "23": [(400.0, 420.0, -0.9e-4, True, 44000.0)],
}
FULL_POWER = {"17": [(250.0, 270.0, 13950.0)], "23": []}
CRIT_GRADE = {"17": (3.1, 2.6), "23": (None, 1.2)}
TTF_MASS_S = {"17": 55.0, "23": None}  # "23" left null: computed from estimates.csv


def _time() -> np.ndarray:
    return np.round(np.arange(0.0, DURATION_S, 1.0 / RATE_HZ), 6)


def _coasting_mask(t: np.ndarray, tid: str) -> np.ndarray:
    mask = np.zeros(t.size, dtype=bool)
    for t0, t1, *_ in INTERVALS[tid]:
        mask |= (t >= t0) & (t <= t1)
    return mask


def make_estimates(*, validation: bool = False, seed: int = 1) -> pd.DataFrame:
    """A synthetic estimates.csv: two targets, noisy κ, estimates appearing at interval ends."""
    rng = np.random.default_rng(seed)
    t = _time()
    n = t.size
    grade = 2.5 * np.sin(2 * np.pi * t / 180.0)
    frame = pd.DataFrame(
        {
            "t_s": t,
            "target_id": [""] * n,
            "target_speed_mps": np.nan,
            "target_accel_mps2": np.nan,
            "target_grade_pct": np.nan,
            "kappa": np.nan,
            "kappa_filtered": np.nan,
            "kappa_rate": np.nan,
            "f_nominal_n": np.nan,
            "coasting": 0,
            "full_power": 0,
            "mass_kg": np.nan,
            "max_force_n": np.nan,
            "max_power_w": np.nan,
            "critical_grade_pct_estimated": np.nan,
            "critical_grade_pct_measured": np.nan,
            "ego_speed_mps": 22.0 + rng.normal(0.0, 0.2, n),
            "road_grade_pct": grade,
            "target_range_m": np.nan,
        }
    )
    for tid, t0, t1 in SEGMENTS:
        seg = (t >= t0) & (t <= t1)
        k = int(seg.sum())
        frame.loc[seg, "target_id"] = tid
        frame.loc[seg, "target_speed_mps"] = 22.5 + rng.normal(0.0, 0.3, k)
        frame.loc[seg, "target_accel_mps2"] = rng.normal(0.0, 0.05, k)
        frame.loc[seg, "target_grade_pct"] = np.interp(t[seg] + 2.0, t, grade)
        kappa = -1.5e-4 + rng.normal(0.0, 2e-5, k)
        frame.loc[seg, "kappa"] = kappa + rng.normal(0.0, 1e-4, k)
        frame.loc[seg, "kappa_filtered"] = kappa
        frame.loc[seg, "kappa_rate"] = rng.normal(0.0, 1e-6, k)
        frame.loc[seg, "f_nominal_n"] = 8000.0 + rng.normal(0.0, 500.0, k)
        frame.loc[seg, "target_range_m"] = 60.0 + rng.normal(0.0, 1.0, k)
        frame.loc[seg & _coasting_mask(t, tid), "coasting"] = 1
        for f0, f1, _ in FULL_POWER[tid]:
            frame.loc[seg & (t >= f0) & (t <= f1), "full_power"] = 1
        first = next(iv for iv in INTERVALS[tid] if iv[3])
        known = seg & (t >= first[1])
        frame.loc[known, "mass_kg"] = EST_MASS_KG[tid]
        if EST_POWER_W[tid] is not None:
            p_known = seg & (t >= FULL_POWER[tid][0][1])
            frame.loc[p_known, "max_power_w"] = EST_POWER_W[tid]
            frame.loc[p_known, "max_force_n"] = EST_POWER_W[tid] / (80 / 3.6)
            frame.loc[p_known, "critical_grade_pct_estimated"] = CRIT_GRADE[tid][0]
        frame.loc[seg, "critical_grade_pct_measured"] = np.minimum(
            np.maximum.accumulate(np.clip(frame.loc[seg, "target_grade_pct"], 0, None)),
            CRIT_GRADE[tid][1],
        )
    if validation:
        frame["true_coasting"] = 0
        frame["true_full_power"] = 0
        frame["engine_torque_pct"] = np.clip(40 + 50 * np.sin(2 * np.pi * t / 90.0), 0, 100)
        frame["brake_active"] = (np.sin(2 * np.pi * t / 70.0) > 0.95).astype(int)
        frame["true_mass_kg"] = 21120.0
        frame["true_max_power_w"] = 300000.0
    return frame


def make_results(*, truth: dict[str, Any] | None) -> dict[str, Any]:
    targets = []
    for tid, t0, t1 in SEGMENTS:
        targets.append(
            {
                "target_id": tid,
                "vehicle_class": "truck",
                "t_start_s": t0,
                "t_end_s": t1,
                "estimated": True,
                "mass_kg": EST_MASS_KG[tid],
                "max_force_n": None if EST_POWER_W[tid] is None else EST_POWER_W[tid] / (80 / 3.6),
                "max_power_w": EST_POWER_W[tid],
                "critical_grade_pct": {
                    "estimated": CRIT_GRADE[tid][0],
                    "measured": CRIT_GRADE[tid][1],
                },
                "time_to_first_mass_s": TTF_MASS_S[tid],
                "time_to_first_power_s": None,
                "coasting_intervals": [
                    {"t_start_s": a, "t_end_s": b, "kappa_mean": k, "accepted": ok, "mass_kg": m}
                    for a, b, k, ok, m in INTERVALS[tid]
                ],
                "full_power_intervals": [
                    {"t_start_s": a, "t_end_s": b, "max_force_n": f} for a, b, f in FULL_POWER[tid]
                ],
            }
        )
    return {
        "schema": "vahead.results/1",
        "input": "drive <synthetic>.mcap",
        "vahead_version": "0.1.0",
        "method": "thesis",
        "detector": "thesis",
        "params": {"cd": 0.7, "front_area_m2": 10.0, "rho_kgpm3": 1.125, "cr": 0.007},
        "drive": {
            "duration_s": DURATION_S,
            "source": ["drive.mcap"],
            "format": "mcap",
            "signal_map": "builtin",
            "start_time_ns": 1_700_000_000_000_000_000,
        },
        "warnings": ["radar dropped out for 3.2 s at t = 100 s"],
        "truth": truth,
        "targets": targets,
    }


def default_truth() -> dict[str, Any]:
    return {
        "schema": "vahead.truth/1",
        "targets": {
            tid: {"mass_kg": TRUE_MASS_KG[tid], "max_power_w": TRUE_POWER_W[tid]}
            for tid in TRUE_MASS_KG
        },
    }


def write_run(
    run_dir: Path,
    *,
    truth: dict[str, Any] | None = None,
    validation: bool = False,
    sensitivity: bool = False,
    truth_samples: pd.DataFrame | None = None,
    estimates: pd.DataFrame | None = None,
) -> Path:
    run_dir.mkdir(parents=True, exist_ok=True)
    (run_dir / "results.json").write_text(json.dumps(make_results(truth=truth), indent=1))
    est = make_estimates(validation=validation) if estimates is None else estimates
    est.to_csv(run_dir / "estimates.csv", index=False)
    if truth_samples is not None:
        truth_samples.to_csv(run_dir / "truth_samples.csv", index=False)
    if validation:
        doc = {
            "schema": "vahead.validation/1",
            "mass_kg": {"estimated": 20000.0, "true": 21120.0, "error_pct": -5.3},
            "max_power_w": {"estimated": 310000.0, "true": 300000.0, "error_pct": 3.33},
            "critical_grade_pct": {"estimated": 3.1, "measured": 2.6},
            "detectors": {
                "coasting": {"precision": 0.9, "recall": 0.8, "tp": 9, "fp": 1, "fn": 2},
                "full_power": {"precision": 1.0, "recall": 0.5, "tp": 5, "fp": 0, "fn": 5},
            },
        }
        (run_dir / "validation.json").write_text(json.dumps(doc))
    if sensitivity:
        write_sensitivity(run_dir)
    return run_dir


SENS_RUNS = (
    ("nominal", 0.7, 10.0, 0.007),
    ("cda_min", 0.64, 9.0, 0.007),
    ("cda_max", 1.1, 12.0, 0.007),
    ("cr_min", 0.7, 10.0, 0.006),
    ("cr_max", 0.7, 10.0, 0.01),
    ("all_max", 1.1, 12.0, 0.01),
)


#: The 27 runs of ``vahead sensitivity``'s default grid (Table 7.2 limits and the nominal set).
SENS_GRID = tuple(
    (
        "+".join(f"{n}_{lvl}" for n, lvl in (("cd", a), ("A", b), ("cr", c)) if lvl) or "nominal",
        cd,
        area,
        cr,
    )
    for a, cd in (("", 0.7), ("min", 0.64), ("max", 1.1))
    for b, area in (("", 10.0), ("min", 9.0), ("max", 12.0))
    for c, cr in (("", 0.007), ("min", 0.006), ("max", 0.01))
)


def write_sensitivity(
    run_dir: Path, runs_spec: tuple[tuple[str, float, float, float], ...] = SENS_RUNS
) -> None:
    t = _time()
    runs, columns = [], {"t_s": t}
    for label, cd, area, cr in runs_spec:
        mass = 20000.0 * (cd * area / 7.0) * (0.007 / cr) ** 0.5
        runs.append(
            {
                "label": label,
                "cd": cd,
                "front_area_m2": area,
                "cr": cr,
                "mass_kg": mass,
                "max_power_w": 300000.0,
                "critical_grade_pct": 3.0,
            }
        )
        columns[label] = np.where(t > 60.0, mass, np.nan)
    doc = {
        "schema": "vahead.sensitivity/1",
        "nominal": {"cd": 0.7, "front_area_m2": 10.0, "cr": 0.007},
        "runs": runs,
        "spread": {"mass_kg": [15000.0, 35000.0]},
    }
    (run_dir / "sensitivity.json").write_text(json.dumps(doc))
    pd.DataFrame(columns).to_csv(run_dir / "sensitivity.csv", index=False)


# --------------------------------------------------------------------------- helpers


def _png_array(data: bytes) -> np.ndarray:
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    return np.asarray(Image.open(io.BytesIO(data)).convert("RGB"))


def _assert_picture(data: bytes, fig: Figure) -> None:
    """A PNG of the figure's pixel size that is not blank."""
    pixels = _png_array(data)
    width_in, height_in = fig.get_size_inches()
    assert pixels.shape == (round(height_in * figs.DPI), round(width_in * figs.DPI), 3)
    assert pixels.std() > 5.0


class _Page(HTMLParser):
    def __init__(self) -> None:
        super().__init__()
        self.images: list[str] = []
        self.cells: list[str] = []
        self.rows: list[list[str]] = []
        self.tags: list[str] = []
        self.items: list[str] = []
        self._in: str | None = None

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        self.tags.append(tag)
        if tag == "img":
            self.images.append(dict(attrs)["src"] or "")
        if tag == "tr":
            self.rows.append([])
        if tag in ("td", "li"):
            self._in = tag
            (self.cells if tag == "td" else self.items).append("")
            if tag == "td":
                self.rows[-1].append("")

    def handle_endtag(self, tag: str) -> None:
        if tag == self._in:
            self._in = None

    def handle_data(self, data: str) -> None:
        if self._in == "td":
            self.cells[-1] += data
            self.rows[-1][-1] += data
        elif self._in == "li":
            self.items[-1] += data


def _parse(path: Path) -> _Page:
    page = _Page()
    page.feed(path.read_text(encoding="utf-8"))
    page.close()
    return page


@pytest.fixture(scope="module")
def full_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A run with truth, truth samples and sensitivity, rendered once."""
    run_dir = tmp_path_factory.mktemp("full") / "run"
    t = np.round(np.arange(0.0, DURATION_S, 0.02), 6)
    samples = pd.DataFrame(
        {
            "t_s": t,
            "target_id": np.where(t < 350.0, "17", "23"),
            "target_coasting": ((t >= 45.0) & (t <= 65.0)) | ((t >= 400.0) & (t <= 420.0)),
            "target_full_power": (t >= 250.0) & (t <= 280.0),
        }
    ).astype({"target_coasting": int, "target_full_power": int})
    write_run(run_dir, truth=default_truth(), sensitivity=True, truth_samples=samples)
    render_run(run_dir)
    return run_dir


# --------------------------------------------------------------------------- loading


def test_load_run_reads_every_file(full_run: Path) -> None:
    run = load_run(full_run)
    assert [t.target_id for t in run.targets] == ["17", "23"]
    assert run.info.input == "drive <synthetic>.mcap" and run.info.method == "thesis"
    assert run.truth["17"].mass_kg == TRUE_MASS_KG["17"]
    assert run.estimates["target_id"].iloc[0] == ""
    assert run.truth_samples is not None and run.sensitivity is not None
    assert [r.label for r in run.sensitivity.runs] == [r[0] for r in SENS_RUNS]
    assert run.validation is None and not run.has_own_truth


def edit_results(run_dir: Path, change: Any) -> None:
    """Rewrite the run folder's results.json with ``change`` applied to its document."""
    path = run_dir / "results.json"
    doc = json.loads(path.read_text())
    change(doc)
    path.write_text(json.dumps(doc))


def _break_estimates(run_dir: Path, change: Any) -> None:
    path = run_dir / "estimates.csv"
    frame = pd.read_csv(path, dtype={"target_id": "string"})
    path.write_text(change(frame).to_csv(index=False))


def _cut_inside_last_line(path: Path) -> None:
    """The file as if the copy had stopped inside its last row (before its last field)."""
    data = path.read_bytes().rstrip(b"\n")
    path.write_bytes(data[: data.rfind(b",")])


BROKEN = {
    "no results.json": (lambda d: (d / "results.json").unlink(), "results.json: not found"),
    "no estimates.csv": (lambda d: (d / "estimates.csv").unlink(), "estimates.csv: not found"),
    "not JSON": (lambda d: (d / "results.json").write_text("{oops"), "not valid JSON at line 1"),
    "wrong schema": (
        lambda d: edit_results(d, lambda doc: doc.update(schema="vahead.results/0")),
        "schema is 'vahead.results/0', expected 'vahead.results/1'",
    ),
    "no targets": (
        lambda d: edit_results(d, lambda doc: doc.pop("targets")),
        "key 'targets' missing",
    ),
    "mass is text": (
        lambda d: edit_results(d, lambda doc: doc["targets"][1].update(mass_kg="40 t")),
        "targets[1].mass_kg is '40 t', expected a number or null",
    ),
    "negative mass": (
        lambda d: edit_results(d, lambda doc: doc["targets"][1].update(mass_kg=-5)),
        "results.json: targets[1].mass_kg is -5, expected a positive number or null",
    ),
    "NaN in JSON": (
        # json.dumps writes NaN for a float NaN; vahead writes null
        lambda d: edit_results(d, lambda doc: doc["targets"][1].update(mass_kg=float("nan"))),
        "NaN is not JSON",
    ),
    "truncated estimates": (
        lambda d: _cut_inside_last_line(d / "estimates.csv"),
        "estimates.csv: truncated: the last line has",
    ),
    "truncated sensitivity csv": (
        lambda d: _cut_inside_last_line(d / "sensitivity.csv"),
        "sensitivity.csv: truncated",
    ),
    "missing column": (
        lambda d: _break_estimates(d, lambda f: f.drop(columns=["kappa_filtered"])),
        "column(s) missing: kappa_filtered",
    ),
    "text in a number column": (
        lambda d: _break_estimates(d, lambda f: f.assign(mass_kg="heavy")),
        "column 'mass_kg' holds non-numeric values",
    ),
    "time goes back": (
        lambda d: _break_estimates(d, lambda f: f.assign(t_s=f["t_s"][::-1].to_numpy())),
        "t_s not strictly increasing at row 2",
    ),
    "flag not 0/1": (
        lambda d: _break_estimates(d, lambda f: f.assign(coasting=2)),
        "column 'coasting' is 2 at row 2, expected 0, 1 or empty",
    ),
    "empty estimates": (
        lambda d: (d / "estimates.csv").write_text(""),
        "estimates.csv: empty file",
    ),
    "bad validation": (
        lambda d: (d / "validation.json").write_text('{"schema": "x"}'),
        "schema is 'x', expected 'vahead.validation/1'",
    ),
    "sensitivity without csv": (
        lambda d: (d / "sensitivity.csv").unlink(),
        "sensitivity.csv: not found, but sensitivity.json exists beside it",
    ),
    "sensitivity csv lacks a run": (
        lambda d: (d / "sensitivity.csv").write_text("t_s,nominal\n0,1\n"),
        "no column for run(s) cda_min",
    ),
}


@pytest.mark.parametrize("case", sorted(BROKEN))
def test_broken_run_folders_raise_one_line_and_write_nothing(tmp_path: Path, case: str) -> None:
    run_dir = write_run(tmp_path / "run", truth=default_truth(), sensitivity=True)
    breaker, message = BROKEN[case]
    breaker(run_dir)
    with pytest.raises(ResultsError) as info:
        render_run(run_dir)
    assert message in str(info.value)
    assert "\n" not in str(info.value)
    assert not (run_dir / "report.html").exists() and not (run_dir / "figures").exists()
    assert not (run_dir / "errors.md").exists()


def test_a_complete_last_line_without_line_end_is_read(tmp_path: Path) -> None:
    run_dir = write_run(tmp_path / "run", truth=default_truth(), sensitivity=True)
    for name in ("estimates.csv", "sensitivity.csv"):
        path = run_dir / name
        path.write_bytes(path.read_bytes().rstrip(b"\n"))  # an editor dropped the line end
    render_run(run_dir)
    assert (run_dir / "report.html").exists()


def test_not_a_folder(tmp_path: Path) -> None:
    with pytest.raises(ResultsError, match="not a folder"):
        render_run(tmp_path / "absent")


# --------------------------------------------------------------------------- figures


FIGURE_FUNCTIONS = {
    "road_grade": figs.road_grade_figure,
    "kappa": figs.kappa_figure,
    "mass_power": figs.mass_power_figure,
    "critical_grade": figs.critical_grade_figure,
    "validation": figs.validation_figure,
    "sensitivity": figs.sensitivity_figure,
}


@pytest.fixture(scope="module")
def validation_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    run_dir = tmp_path_factory.mktemp("val") / "run"
    return write_run(run_dir, validation=True, sensitivity=True)


@pytest.mark.parametrize("name", sorted(FIGURE_FUNCTIONS))
def test_every_figure_is_a_picture_of_its_size(validation_run: Path, name: str) -> None:
    run = load_run(validation_run)
    fig = FIGURE_FUNCTIONS[name](run)
    assert isinstance(fig, Figure)
    _assert_picture(figs.figure_bytes(fig, "png"), fig)
    assert figs.figure_bytes(fig, "svg").lstrip().startswith(b"<?xml")


@pytest.mark.parametrize(("name", "panels"), [("kappa", 2), ("validation", 4), ("mass_power", 2)])
def test_panel_counts(validation_run: Path, name: str, panels: int) -> None:
    fig = FIGURE_FUNCTIONS[name](load_run(validation_run))
    assert (
        len([ax for ax in fig.axes if ax.get_ylabel() and "[hp]" not in ax.get_ylabel()]) == panels
    )


def test_kappa_without_own_truth_is_one_panel(full_run: Path) -> None:
    fig = figs.kappa_figure(load_run(full_run))
    assert len(fig.axes) == 1
    # The recurrent value is the median of each target's accepted intervals' mean κ.
    dashed = [c for c in fig.axes[0].collections if c.get_linestyle()[0][1] is not None]
    segments = np.concatenate([np.asarray(s) for c in dashed for s in c.get_segments()])
    medians = {float(np.median([-1.6e-4, -1.5e-4])), -0.9e-4}
    assert {round(float(y), 12) for y in segments[:, 1]} == {round(m, 12) for m in medians}


def test_single_axes_figures_draw_into_a_given_axes(full_run: Path) -> None:
    run = load_run(full_run)
    host = Figure(figsize=(6.0, 3.0), dpi=figs.DPI)
    ax = host.add_subplot()
    assert figs.road_grade_figure(run, ax=ax) is host
    assert figs.critical_grade_figure(run, ax=ax) is host
    _assert_picture(figs.figure_bytes(host, "png"), host)


def test_power_axis_shows_metric_horsepower(full_run: Path) -> None:
    fig = figs.mass_power_figure(load_run(full_run))
    power_ax = fig.axes[1]
    (secondary,) = [c for c in power_ax.child_axes if "[hp]" in c.get_ylabel()]
    figs.figure_bytes(fig, "png")  # the secondary axis takes its limits when drawn
    assert secondary.get_ylim()[1] == pytest.approx(power_ax.get_ylim()[1] * 1000.0 / 735.49875)


def test_figures_of_a_run_without_estimates_still_render(tmp_path: Path) -> None:
    estimates = make_estimates()
    for column in ("mass_kg", "max_power_w", "critical_grade_pct_estimated", "kappa"):
        estimates[column] = np.nan
    run_dir = write_run(tmp_path / "run", estimates=estimates)
    run = load_run(run_dir)
    for name in ("road_grade", "kappa", "mass_power", "critical_grade"):
        fig = FIGURE_FUNCTIONS[name](run)
        _assert_picture(figs.figure_bytes(fig, "png"), fig)
    texts = [t.get_text() for ax in figs.mass_power_figure(run).axes for t in ax.texts]
    assert "no mass estimate in this run" in texts


def test_the_sensitivity_figure_of_the_full_grid_keeps_its_layout(tmp_path: Path) -> None:
    """27 runs: the legends fit beside the panels (matplotlib warned and gave up the layout,
    cutting the legend, when each entry named every parameter)."""
    run_dir = write_run(tmp_path / "run", truth=default_truth())
    write_sensitivity(run_dir, SENS_GRID)
    spec = next(f for f in figs.build_figures(load_run(run_dir)) if f.name == "sensitivity")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        figs.figure_bytes(spec.figure, "png")
    for ax in spec.figure.axes:
        assert ax.get_position().width > 0.5  # of the figure: the panel is not squeezed


def test_sensitivity_groups(validation_run: Path) -> None:
    sens = load_run(validation_run).sensitivity
    assert sens is not None
    cda, cr, both = figs.sensitivity_groups(sens)
    assert cda == ["nominal", "cda_min", "cda_max"]
    assert cr == ["nominal", "cr_min", "cr_max"]
    assert both == ["all_max"]


# --------------------------------------------------------------------------- tables


def test_error_tables_equal_the_hand_computation(full_run: Path) -> None:
    tables = error_tables(load_run(full_run))
    assert tables is not None
    by_id = {t.target_id: t for t in tables.targets}
    err17 = 100 * (EST_MASS_KG["17"] - TRUE_MASS_KG["17"]) / TRUE_MASS_KG["17"]
    err23 = 100 * (EST_MASS_KG["23"] - TRUE_MASS_KG["23"]) / TRUE_MASS_KG["23"]
    assert by_id["17"].mass_error_pct == pytest.approx(err17)
    assert by_id["23"].mass_error_pct == pytest.approx(err23)
    power17 = 100 * (310000.0 - 300000.0) / 300000.0
    assert by_id["17"].max_power_error_pct == pytest.approx(power17)
    assert by_id["23"].max_power_error_pct is None
    assert by_id["17"].critical_grade_error_pp == pytest.approx(3.1 - 2.6)
    assert by_id["23"].critical_grade_error_pp is None
    # results.json gives 55 s for 17; for 23 it is null and comes from the first mass sample.
    assert by_id["17"].time_to_first_mass_s == 55.0
    assert by_id["23"].time_to_first_mass_s == pytest.approx(420.0 - 360.0)
    m = tables.metrics
    assert m["mass_error_pct_mae"] == pytest.approx((abs(err17) + abs(err23)) / 2)
    assert m["max_power_error_pct_mae"] == pytest.approx(power17)
    intervals = [iv.mass_error_pct for iv in tables.intervals]
    expected = [100 * (19000 - 21120) / 21120, None, 100 * (20000 - 21120) / 21120, 10.0]
    assert intervals == [pytest.approx(e) if e is not None else None for e in expected]


def test_detector_table_from_truth_samples(full_run: Path) -> None:
    tables = error_tables(load_run(full_run))
    assert tables is not None
    rows = {d.name: d for d in tables.detectors}
    coasting = rows["coasting"].confusion
    assert rows["coasting"].truth_source == "truth_samples.csv"
    t = _time()
    has = np.zeros(t.size, dtype=bool)
    detected = np.zeros(t.size, dtype=bool)
    for tid, t0, t1 in SEGMENTS:
        seg = (t >= t0) & (t <= t1)
        has |= seg
        detected |= seg & _coasting_mask(t, tid)
    true = ((t >= 45.0) & (t <= 65.0)) | ((t >= 400.0) & (t <= 420.0))
    # Truth ids: 17 before 350 s, 23 after; estimate ids agree wherever both exist.
    assert coasting.tp == int(np.sum(detected & true & has))
    assert coasting.fp == int(np.sum(detected & ~true & has))
    assert coasting.fn == int(np.sum(~detected & true & has))
    assert coasting.samples == int(has.sum())


def test_errors_csv_and_md_hold_the_same_numbers(full_run: Path) -> None:
    csv_rows = pd.read_csv(full_run / "errors.csv", dtype={"target_id": "string"})
    target = csv_rows[csv_rows["table"] == "target"]
    value = target.set_index(["target_id", "metric"])["value"]
    assert value[("17", "mass_error_pct")] == pytest.approx(100 * (20000 - 21120) / 21120)
    assert value[("17", "mass_kg_true")] == 21120.0
    assert np.isnan(value[("23", "max_power_error_pct")])  # unknown: empty, not 0
    summary = csv_rows[csv_rows["table"] == "summary"].set_index("metric")["value"]
    assert summary["mass_error_pct_mae"] == pytest.approx((5.303030 + 10.0) / 2, rel=1e-5)
    md = (full_run / "errors.md").read_text()
    assert "| 17 | 5.0–340.0 | 20.00 | 21.12 | -5.3 |" in md
    assert f"| 23 | 360.0–595.0 | 44.00 | 40.00 | +10.0 | {NA} | 400 | {NA} |" in md
    assert "## Situation detectors (sample-wise)" in md


def test_errors_csv_is_tidy(full_run: Path) -> None:
    tables = error_tables(load_run(full_run))
    assert tables is not None
    frame = pd.read_csv(io.StringIO(errors_csv(tables)))
    assert list(frame.columns) == [
        "table",
        "target_id",
        "interval",
        "t_start_s",
        "t_end_s",
        "metric",
        "value",
        "unit",
    ]
    assert set(frame["table"]) == {"target", "interval", "detector", "summary"}
    assert len(frame[frame["table"] == "interval"]) == 5 * 4


def test_no_truth_means_no_error_tables(tmp_path: Path) -> None:
    run_dir = write_run(tmp_path / "run")
    result = render_run(run_dir)
    assert result.terminal_text is None
    assert not (run_dir / "errors.md").exists() and not (run_dir / "errors.csv").exists()


def test_star_truth_applies_to_every_target(tmp_path: Path) -> None:
    truth = {"schema": "vahead.truth/1", "targets": {"*": {"mass_kg": 22000.0}}}
    tables = error_tables(load_run(write_run(tmp_path / "run", truth=truth)))
    assert tables is not None
    assert [t.mass_kg_true for t in tables.targets] == [22000.0, 22000.0]
    assert tables.targets[1].mass_error_pct == pytest.approx(100 * (44000 - 22000) / 22000)


def test_validation_run_uses_own_truth(validation_run: Path) -> None:
    run = load_run(validation_run)
    tables = error_tables(run)
    assert tables is not None
    assert tables.truth_source.startswith("validation.json")
    assert tables.targets[0].mass_kg_true == 21120.0
    assert {d.truth_source for d in tables.detectors} == {"estimates.csv"}


def test_validation_detector_counts_are_the_fallback(tmp_path: Path) -> None:
    run_dir = write_run(tmp_path / "run", validation=True)
    _break_estimates(run_dir, lambda f: f.drop(columns=["true_coasting", "true_full_power"]))
    tables = error_tables(load_run(run_dir))
    assert tables is not None
    coasting = {d.name: d for d in tables.detectors}["coasting"]
    assert coasting.truth_source == "validation.json"
    assert (coasting.confusion.tp, coasting.confusion.fp, coasting.confusion.fn) == (9, 1, 2)
    assert coasting.confusion.samples is None


def test_warnings_name_what_is_unknown(tmp_path: Path) -> None:
    run_dir = write_run(tmp_path / "run", truth={"schema": "vahead.truth/1", "targets": {"17": {}}})

    def strip(doc: dict[str, Any]) -> None:
        doc["targets"][1].update(mass_kg=None, max_power_w=None, coasting_intervals=[])
        doc["warnings"] = []

    edit_results(run_dir, strip)
    run = load_run(run_dir)
    warnings = run_warnings(run, error_tables(run))
    assert "no coasting interval found: mass unknown for target 23" in warnings
    assert "no truth for target(s) 23: their errors are not computed" in warnings
    assert len(warnings) == len(set(warnings))


# --------------------------------------------------------------------------- html


def test_html_is_self_contained_and_holds_tables_and_figures(full_run: Path) -> None:
    html_path = full_run / "report.html"
    text = html_path.read_text(encoding="utf-8")
    page = _parse(html_path)
    expected = {"road_grade", "kappa", "mass_power", "critical_grade", "sensitivity"}
    expected |= {"target_17", "target_23"}
    assert len(page.images) == len(expected)
    for src in page.images:
        assert src.startswith("data:image/png;base64,")
        _png_array(base64.b64decode(src.split(",", 1)[1]))
    for name in expected:
        assert (full_run / "figures" / f"{name}.png").is_file()
    assert not (full_run / "figures" / "validation.png").exists()
    assert "script" not in page.tags and "link" not in page.tags
    assert "http://" not in text and "https://" not in text
    # Per-target summary, error tables and nulls shown as a dash.
    assert "20.00" in page.cells and "21.12" in page.cells and "-5.3" in page.cells
    # Target 23 has no power and no estimated critical grade: dashes, never 0.
    (row23,) = [r for r in page.rows if r[:2] == ["23", "truck"]]
    assert row23[3:8] == ["44.00", NA, NA, NA, "1.20"]
    assert row23[8:10] == ["1 / 0", "0"]
    assert "radar dropped out for 3.2 s at t = 100 s" in page.items
    assert "no full-power interval found: power unknown for target 23" in page.items


def test_html_summary_shows_power_in_kw_and_hp(full_run: Path) -> None:
    page = _parse(full_run / "report.html")
    assert "310" in page.cells and f"{310000 / 735.49875:.0f}" in page.cells


def test_html_escapes_text_from_files(tmp_path: Path) -> None:
    run_dir = write_run(tmp_path / "run")
    edit_results(run_dir, lambda doc: doc["warnings"].append("<script>alert(1)</script> & more"))
    render_run(run_dir)
    text = (run_dir / "report.html").read_text()
    page = _parse(run_dir / "report.html")
    assert "script" not in page.tags
    assert "&lt;script&gt;alert(1)&lt;/script&gt; &amp; more" in text
    assert "vahead report — drive &lt;synthetic&gt;.mcap" in text


def test_svg_option_writes_and_embeds_svg(tmp_path: Path) -> None:
    run_dir = write_run(tmp_path / "run", validation=True)
    result = render_run(run_dir, svg=True)
    svgs = sorted(p.name for p in result.paths if p.suffix == ".svg")
    names = ("road_grade", "kappa", "mass_power", "critical_grade", "validation")
    assert svgs == sorted(f"{n}.svg" for n in (*names, "target_17", "target_23"))
    page = _parse(run_dir / "report.html")
    assert len(page.images) == 7
    for src in page.images:
        assert src.startswith("data:image/svg+xml;base64,")
        assert b"<svg" in base64.b64decode(src.split(",", 1)[1])


def test_rerender_removes_stale_outputs(tmp_path: Path) -> None:
    run_dir = write_run(tmp_path / "run", truth=default_truth(), sensitivity=True)
    render_run(run_dir, svg=True)
    assert (run_dir / "figures" / "sensitivity.svg").exists()
    (run_dir / "sensitivity.json").unlink()
    edit_results(run_dir, lambda doc: doc.pop("truth"))
    result = render_run(run_dir)
    assert not (run_dir / "figures" / "sensitivity.png").exists()
    assert not list((run_dir / "figures").glob("*.svg"))
    assert not (run_dir / "errors.md").exists()
    assert all(p.exists() for p in result.paths)


# --------------------------------------------------------------------------- cli


def test_cli_prints_paths_and_tables(full_run: Path) -> None:
    from vahead_cli.cli.report import command

    result = CliRunner().invoke(command, [str(full_run)])
    assert result.exit_code == 0, result.output
    assert f"wrote {full_run / 'report.html'}" in result.output
    assert "Per target" in result.output and "mass error [%]" in result.output
    assert "-5.3" in result.output


def test_cli_bad_folder_exits_2_with_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from vahead_cli.cli.main import main

    (tmp_path / "run").mkdir()
    with pytest.raises(SystemExit) as info:
        main(["report", str(tmp_path / "run")])
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "results.json: not found" in err
    assert "Traceback" not in err


# --------------------------------------------------------------------------- browser

CHROMIUM = Path("/usr/bin/chromium")


def test_report_renders_in_headless_chromium(full_run: Path, tmp_path: Path) -> None:
    binary = shutil.which("chromium") or (str(CHROMIUM) if CHROMIUM.exists() else None)
    if binary is None:
        pytest.skip("chromium not installed (apt-get install chromium)")
    shot = tmp_path / "shot.png"
    cmd = [
        binary,
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-quic",
        "--no-first-run",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        f"--user-data-dir={tmp_path / 'profile'}",
        f"--screenshot={shot}",
        "--window-size=1280,2000",
        (full_run / "report.html").resolve().as_uri(),
    ]
    env = {**os.environ, "HOME": str(tmp_path)}
    proc = subprocess.run(cmd, capture_output=True, timeout=120, env=env, check=False)
    assert proc.returncode == 0, proc.stderr.decode(errors="replace")[-2000:]
    pixels = np.asarray(Image.open(shot).convert("L"), dtype=np.float64)
    assert pixels.shape == (2000, 1280)
    assert pixels.std() > 10.0
    # Text and figures, not only a white page with a border: many distinct grey levels.
    assert np.unique(pixels).size > 50


def test_constant_estimates_stay_visible(tmp_path: Path) -> None:
    run = load_run(write_run(tmp_path / "run"))
    mass_ax = figs.mass_power_figure(run).axes[0]
    low, high = mass_ax.get_ylim()
    # Zero-based like the thesis, with the highest line (44 t) below the frame.
    assert low == 0.0 and 44.0 < high < 44.0 * (1.0 + figs.HEAD_ROOM) + 1e-9


def test_render_result_carries_the_terminal_tables(full_run: Path) -> None:
    result = render_run(full_run)
    assert result.paths[0] == full_run / "report.html"
    assert result.terminal_text is not None and "Per coasting interval" in result.terminal_text
    assert result.terminal_text.splitlines()[0] == "Truth: results.json truth"


def test_outputs_follow_the_umask(tmp_path: Path) -> None:
    old = os.umask(0o022)
    try:
        result = render_run(write_run(tmp_path / "run"))
    finally:
        os.umask(old)
    assert {p.stat().st_mode & 0o777 for p in result.paths} == {0o644}
    assert not list((tmp_path / "run").rglob("*.tmp"))


# --------------------------------------------------------------------------- from memory


def _as_written(table: pd.DataFrame, path: Path) -> pd.DataFrame:
    """Write ``table`` as estimates.csv; the table with its floats as the file holds them."""
    floats = write_csv_atomic(path, table)
    return table.assign(**floats)


def test_estimates_from_memory_equal_the_file_read(tmp_path: Path) -> None:
    table = make_estimates(validation=True)
    ids = np.array(["", " 17 ", "NA", "x,y", "nan", None, "23"], dtype=object)
    table["target_id"] = ids[np.arange(len(table)) % ids.size]
    path = tmp_path / "estimates.csv"
    written = _as_written(table, path)
    from_file = read_estimates(path)
    pd.testing.assert_frame_equal(estimates_as_read(written, path), from_file, check_exact=True)
    unrounded = estimates_as_read(table, path)["kappa"]
    assert not unrounded.equals(from_file["kappa"])  # the floats must be those of the file
    assert set(read_estimates(path)["target_id"]) == {"", "17", "x,y", "23"}


@pytest.mark.parametrize("case", ["missing column", "flag not 0/1", "text in a number column"])
def test_estimates_from_memory_are_checked_as_the_file(tmp_path: Path, case: str) -> None:
    path = tmp_path / "estimates.csv"
    table = make_estimates()
    broken = {
        "missing column": lambda f: f.drop(columns=["kappa_filtered"]),
        "flag not 0/1": lambda f: f.assign(coasting=2),
        "text in a number column": lambda f: f.assign(mass_kg="heavy"),
    }[case](table)
    written = _as_written(broken, path)
    with pytest.raises(ResultsError) as from_file:
        read_estimates(path)
    with pytest.raises(ResultsError) as from_memory:
        estimates_as_read(written, path)
    assert str(from_memory.value) == str(from_file.value)


def test_a_run_drawn_from_memory_is_the_run_drawn_from_its_files(tmp_path: Path) -> None:
    """analyze draws the report from the table it just wrote; ``vahead report`` from the
    files: every output is the same, byte for byte."""
    sim = write_drive(simulate(load_scenario("short"), seed=3), tmp_path / "d.mcap")
    assert sim.truth_json is not None
    memory = tmp_path / "memory"
    analyze_log([sim.path], memory, truth=sim.truth_json)
    disk = tmp_path / "disk"
    shutil.copytree(memory, disk)
    for produced in [*disk.glob("figures/*"), disk / "report.html", disk / "errors.md"]:
        produced.unlink()
    render_run(disk)
    files = sorted(p.relative_to(memory) for p in memory.rglob("*") if p.is_file())
    assert files == sorted(p.relative_to(disk) for p in disk.rglob("*") if p.is_file())
    assert Path("figures/kappa.png") in files and Path("errors.md") in files
    for name in files:
        a, b = (memory / name).read_bytes(), (disk / name).read_bytes()
        if name == Path("report.html"):
            a = a.replace(str(memory).encode(), b"RUN")
            b = b.replace(str(disk).encode(), b"RUN")
        assert a == b, name


def test_long_lines_are_drawn_decimated_with_their_extremes(tmp_path: Path) -> None:
    rate_hz, duration_s = 50.0, 900.0
    t = np.round(np.arange(0.0, duration_s, 1.0 / rate_hz), 6)
    rng = np.random.default_rng(4)
    n = t.size
    table = pd.DataFrame({c: np.nan for c in ("t_s", "target_id", *SAMPLE_COLUMNS)}, index=range(n))
    table["t_s"] = t
    table["target_id"] = np.where(t < 700.0, "17", "")
    table["coasting"], table["full_power"] = 0, 0
    kappa = -1.5e-4 + np.cumsum(rng.normal(0.0, 2e-6, n))
    kappa[t >= 700.0] = np.nan
    kappa[20_000] = 5e-3  # one-sample spike
    table["kappa"], table["kappa_filtered"] = kappa, kappa
    table["mass_kg"] = np.where(t > 100.0, 20000.0, np.nan)
    table["road_grade_pct"] = np.sin(t / 30.0)
    run_dir = write_run(tmp_path / "run", estimates=table)
    run = load_run(run_dir)
    assert n > 2 * figs.DECIMATE_ABOVE
    fig = figs.kappa_figure(run)
    lines = [ln for ln in fig.axes[0].get_lines() if len(ln.get_xdata()) > 0]
    drawn = {str(ln.get_label()): np.asarray(ln.get_ydata(), dtype=float) for ln in lines}
    raw = drawn["κ measured (eq. 4.1)"]
    assert raw.size < 5 * figs.LINE_BUCKETS
    assert np.nanmax(raw) == 5e-3 and np.nanmin(raw) == np.nanmin(kappa)
    road = figs.road_grade_figure(run).axes[0]
    full = Figure()
    full.add_subplot().plot(t, table["road_grade_pct"])
    assert road.dataLim.bounds == pytest.approx(full.axes[0].dataLim.bounds)
