"""vahead sensitivity: Table 7.2 variants, what moves and what does not, files and CLI."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest

from vahead_cli.apps.jobs import render_report
from vahead_cli.apps.sensitivity import (
    SensitivityResult,
    SensitivityStudy,
    run_sensitivity,
    variants,
)
from vahead_cli.cli.main import main
from vahead_cli.frame import DriveFrame
from vahead_cli.physics import VehicleParams
from vahead_cli.report.load import load_run


def test_variants_one_at_a_time_and_grid() -> None:
    nominal = VehicleParams()
    single = variants(nominal, grid=False)
    assert [v.label for v in single] == [
        "nominal",
        "cd_min",
        "A_min",
        "cr_min",
        "cr_max",
        "A_max",
        "cd_max",
    ]
    by = {v.label: v.vehicle for v in single}
    assert by["nominal"] == nominal  # keeps the 31 t switch 0.007/0.009
    assert (by["cd_min"].cd, by["cd_max"].cd) == (0.64, 1.1)
    assert (by["A_min"].front_area_m2, by["A_max"].front_area_m2) == (9.0, 12.0)
    assert by["cr_min"].cr_light == by["cr_min"].cr_heavy == 0.006
    assert by["cr_max"].cr_light == by["cr_max"].cr_heavy == 0.01
    assert by["cd_max"].cr_light == 0.007 and by["cd_max"].cr_heavy == 0.009
    grid = variants(nominal, grid=True)
    labels = [v.label for v in grid]
    assert len(grid) == 27 == len(set(labels)) and labels[0] == "nominal"
    assert "cd_max+A_min+cr_max" in labels
    corners = {(v.vehicle.cd, v.vehicle.front_area_m2, v.vehicle.cr_light) for v in grid}
    assert len(corners) == 27


@pytest.fixture(scope="module")
def truck_b(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, DriveFrame]:
    """Thesis 7.2 ran the sensitivity on truck B: the simulated truck B (seed 1) as a CSV log."""
    from vahead_cli.readers import read_drive
    from vahead_cli.simulate import load_scenario, simulate, write_drive

    folder = tmp_path_factory.mktemp("truck-b")
    written = write_drive(simulate(load_scenario("truck-b"), seed=1), folder / "truck-b.csv")
    return Path(written.path), read_drive([written.path])


@pytest.fixture(scope="module")
def own_runs(truck_b: tuple[Path, DriveFrame]) -> dict[str, SensitivityResult]:
    return {
        method: run_sensitivity(truck_b[1], SensitivityStudy(own=True, grid=False), method=method)
        for method in ("thesis", "slettengren", "robust")
    }


@pytest.mark.parametrize("method", ["thesis", "slettengren"])
def test_mass_scales_with_cda_while_the_critical_grade_stays(
    method: str, own_runs: dict[str, SensitivityResult]
) -> None:
    # κ and F_w,max/m do not depend on the assumed C_dA, so m = ½ρC_dA/(−κ) scales with it and
    # the critical grade (5.9) stays — as long as the 31 t c_r switch does not change κ.
    result = own_runs[method]
    nominal = result.nominal
    assert np.isfinite(nominal.mass_kg) and np.isfinite(nominal.critical_grade_pct)
    heavy_kg = nominal.variant.vehicle.heavy_mass_kg
    checked = 0
    for run in result.runs[1:]:
        ratio = run.variant.vehicle.drag_area_m2 / 7.0
        if run.variant.levels["cr"] != "nominal" or nominal.mass_kg * ratio > heavy_kg:
            continue
        assert run.mass_kg == pytest.approx(nominal.mass_kg * ratio, rel=0.02), run.variant.label
        assert run.critical_grade_pct == pytest.approx(nominal.critical_grade_pct, abs=0.05)
        checked += 1
    assert checked == 4  # cd_min, A_min, A_max, cd_max: truck B stays below 31 t


@pytest.mark.parametrize("method", ["thesis", "slettengren"])
def test_critical_grade_moves_far_less_than_the_mass(
    method: str, own_runs: dict[str, SensitivityResult]
) -> None:
    doc = own_runs[method].document
    mass, grade = doc["spread"]["mass_kg"], doc["spread"]["critical_grade_pct"]
    assert mass["rel_spread"] > 0.5  # C_d 0.64–1.1 alone moves the mass by two thirds
    assert grade["rel_spread"] < 0.5 * mass["rel_spread"]
    assert grade["abs_spread_pp"] == pytest.approx(grade["max"] - grade["min"])
    assert "moves far less than the mass" in doc["finding"]


def test_robust_method_mass_is_exactly_proportional_to_cda_and_grade_ignores_it(
    own_runs: dict[str, SensitivityResult],
) -> None:
    """The robust method fits C_air and c_r without any C_dA: m = ρC_dA/(2 C_air) scales
    exactly with the assumed C_dA and the critical grade, from the lumped values alone, does
    not change at all; a c_r variant is a known c_r (prior centre, σ of a measured tyre)."""
    result = own_runs["robust"]
    nominal = result.nominal
    assert np.isfinite(nominal.mass_kg) and np.isfinite(nominal.critical_grade_pct)
    by = {r.variant.label: r for r in result.runs}
    for label in ("cd_min", "A_min", "A_max", "cd_max"):
        ratio = by[label].variant.vehicle.drag_area_m2 / nominal.variant.vehicle.drag_area_m2
        assert by[label].mass_kg == pytest.approx(nominal.mass_kg * ratio, rel=1e-9)
        assert by[label].critical_grade_pct == pytest.approx(nominal.critical_grade_pct, abs=1e-9)
    runs = {r["label"]: r for r in result.document["runs"]}
    assert runs["nominal"]["cr"] == 0.0075 and runs["nominal"]["cr_prior_sd"] == 0.0015
    assert runs["cr_min"]["cr"] == 0.006 and runs["cr_max"]["cr"] == 0.01
    assert runs["cr_max"]["cr_prior_sd"] == 0.0005
    # A larger c_r leaves less of the coast's road load to air: smaller C_air, larger mass.
    assert by["cr_min"].mass_kg < nominal.mass_kg < by["cr_max"].mass_kg
    grade = result.document["spread"]["critical_grade_pct"]
    assert grade["abs_spread_pp"] < 0.2
    assert "moves far less than the mass" in result.document["finding"]


def test_sensitivity_cli_files_and_report(
    truck_b: tuple[Path, DriveFrame], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "sens"
    args = ["sensitivity", str(truck_b[0]), "--own", "--one-at-a-time", "--method"]
    main([*args, "slettengren", "--no-report", "--out", str(out)])
    text = capsys.readouterr().out
    assert "cd_max" in text and "moves" in text and "sensitivity of the own vehicle" in text
    doc: dict[str, Any] = json.loads((out / "sensitivity.json").read_text())
    assert doc["schema"] == "vahead.sensitivity/1" and len(doc["runs"]) == 7
    assert doc["method"] == "slettengren" == doc["detector"]
    assert doc["nominal"] == {
        "cd": 0.7,
        "front_area_m2": 10.0,
        "cr": 0.007,
        "cr_heavy": 0.009,
        "heavy_mass_kg": 31_000.0,
    }
    table = pd.read_csv(out / "sensitivity.csv")
    assert list(table.columns) == ["t_s", *(r["label"] for r in doc["runs"])]
    last = table.iloc[-1]
    for r in doc["runs"]:
        assert last[r["label"]] == pytest.approx(r["mass_kg"])
    run = load_run(out)  # the report engineer's reader accepts the folder
    assert run.sensitivity is not None and len(run.sensitivity.runs) == 7
    render_report(out)
    assert (out / "figures" / "sensitivity.png").stat().st_size > 10_000


def test_target_mode_picks_a_target_and_bad_input_exits_2(
    truck_b: tuple[Path, DriveFrame], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    result = run_sensitivity(truck_b[1], SensitivityStudy(grid=False), method="slettengren")
    chosen = [r.track for r in result.runs]
    assert len({(t.track.target_id, t.track.start) for t in chosen}) == 1
    assert result.document["subject"] == "targets" and result.target_id == chosen[0].track.target_id
    for args, fragment in (
        ([str(tmp_path / "none.csv")], "none.csv: no such file"),
        ([str(truck_b[0]), "--target", "9999"], f"{truck_b[0]}: target '9999' not in the drive"),
        ([str(truck_b[0]), "--own", "--target", "17"], "--target 17 names a vehicle ahead"),
    ):
        out = tmp_path / "out"
        with pytest.raises(SystemExit) as exit_info:
            main(["sensitivity", *args, "--one-at-a-time", "--out", str(out)])
        assert exit_info.value.code == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and fragment in err and "Traceback" not in err
        assert not out.exists()


def test_sensitivity_takes_the_nominal_parameters_from_a_vehicle_file(
    truck_b: tuple[Path, DriveFrame], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """``--vehicle`` (the same option as analyze's and validate's) sets the nominal set."""
    vehicle = tmp_path / "vehicle.toml"
    vehicle.write_text("cd = 0.8\nfront_area_m2 = 9.5\n")
    out = tmp_path / "sens"
    main(["sensitivity", str(truck_b[0]), "--own", "--one-at-a-time", "--vehicle",
          str(vehicle), "--no-report", "--out", str(out)])  # fmt: skip
    capsys.readouterr()
    doc = json.loads((out / "sensitivity.json").read_text())
    assert (doc["nominal"]["cd"], doc["nominal"]["front_area_m2"]) == (0.8, 9.5)
    assert json.loads((out / "results.json").read_text())["vehicle_file"] == str(vehicle)
