"""``vahead analyze`` end to end through the console entry point: outputs and bad input."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

from synth import SynthTruck, make_frame

DESIGN_COLUMNS = [
    "t_s", "target_id", "target_speed_mps", "target_accel_mps2", "target_grade_pct", "kappa",
    "kappa_filtered", "kappa_rate", "f_nominal_n", "coasting", "full_power", "mass_kg",
    "max_force_n", "max_power_w", "critical_grade_pct_estimated", "critical_grade_pct_measured",
]  # fmt: skip


def vahead(*args: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "vahead_cli.cli.main", *args],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=300,
    )


@pytest.fixture(scope="module")
def drive_csv(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("drive") / "drive.csv"
    frame, _ = make_frame(SynthTruck(), duration_s=900.0, noise=True)
    frame.data.to_csv(path, index_label="t_s")
    return path


@pytest.mark.parametrize("method", ["thesis", "robust"])
def test_analyze_csv_writes_the_design_outputs(
    drive_csv: Path, tmp_path: Path, method: str
) -> None:
    out = tmp_path / "run"
    res = vahead("analyze", str(drive_csv), "--method", method, "--out", str(out), cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    row = next(line.split() for line in res.stdout.splitlines() if line.startswith("17 "))
    assert row[1] == "truck"  # the console table: one line per heavy target
    doc = json.loads((out / "results.json").read_text())
    mass_t = doc["targets"][0]["mass_kg"] / 1000
    assert row[4] == f"{mass_t:.1f}"
    if method == "robust":  # the mass interval on screen, as in results.json
        lo, hi = (v / 1000 for v in doc["targets"][0]["mass_kg_interval"])
        assert row[5] == f"{lo:.1f}–{hi:.1f}"
    else:
        assert row[5] == "—"
    doc = json.loads((out / "results.json").read_text())
    assert doc["schema"] == "vahead.results/1" and doc["method"] == method
    tgt = doc["targets"][0]
    for key in ("target_id", "vehicle_class", "t_start_s", "t_end_s", "mass_kg", "max_force_n",
                "max_power_w", "critical_grade_pct", "coasting_intervals",
                "full_power_intervals"):  # fmt: skip
        assert key in tgt
    assert set(tgt["critical_grade_pct"]) == {"estimated", "measured"}
    assert tgt["mass_kg"] == pytest.approx(21_120, rel=0.25)
    table = pd.read_csv(out / "estimates.csv")
    assert list(table.columns[: len(DESIGN_COLUMNS)]) == DESIGN_COLUMNS
    # null before the first estimate: empty CSV fields, never a made-up 0
    assert table["mass_kg"].isna().iloc[0]
    assert (out / "report.html").exists() and (out / "figures").is_dir()


def test_json_prints_only_the_summary_and_quiet_nothing(drive_csv: Path, tmp_path: Path) -> None:
    res = vahead("analyze", str(drive_csv), "--json", "--out", str(tmp_path / "a"), cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    summary = json.loads(res.stdout)
    doc = json.loads((tmp_path / "a" / "results.json").read_text())
    assert [s["target_id"] for s in summary] == [t["target_id"] for t in doc["targets"]]
    assert summary[0]["mass_kg"] == doc["targets"][0]["mass_kg"]
    res = vahead("analyze", str(drive_csv), "--quiet", "--out", str(tmp_path / "q"), cwd=tmp_path)
    assert res.returncode == 0 and res.stdout == "", res.stderr
    assert (tmp_path / "q" / "results.json").is_file()


def test_truth_gives_error_tables(drive_csv: Path, tmp_path: Path) -> None:
    truth = tmp_path / "truth.json"
    truth.write_text(
        json.dumps(
            {
                "schema": "vahead.truth/1",
                "targets": {"17": {"mass_kg": 21120.0, "max_power_w": 11250.0 * 80 / 3.6}},
            }
        )
    )
    out = tmp_path / "run"
    res = vahead("analyze", str(drive_csv), "--truth", str(truth), "--out", str(out), cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    assert (out / "errors.md").exists() and (out / "errors.csv").exists()
    assert "mass" in res.stdout.lower()


def test_a_truth_naming_no_target_of_the_drive_is_said(drive_csv: Path, tmp_path: Path) -> None:
    truth = tmp_path / "truth.json"
    truth.write_text(json.dumps({"schema": "vahead.truth/1", "targets": {"999": {"mass_kg": 2e4}}}))
    out = tmp_path / "run"
    res = vahead("analyze", str(drive_csv), "--truth", str(truth), "--out", str(out), cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    said = "the truth names targets 999; the drive has 17: no target is scored against it"
    assert f"warning: {said}" in res.stdout
    assert said in json.loads((out / "results.json").read_text())["warnings"]


@pytest.mark.parametrize(
    "args, method, detector",
    [
        (["--method", "vahead"], "robust", "thesis"),  # the robust method's old name
        (["--method", "slettengren"], "slettengren", "slettengren"),
        (["--detector", "slettengren"], "slettengren", "slettengren"),  # deprecated spelling
        (["--method", "thesis", "--detector", "thesis"], "thesis", "thesis"),
    ],
)
def test_method_names_say_what_ran(
    drive_csv: Path, tmp_path: Path, args: list[str], method: str, detector: str
) -> None:
    out = tmp_path / "run"
    res = vahead("analyze", str(drive_csv), *args, "--no-report", "--out", str(out), cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    doc = json.loads((out / "results.json").read_text())
    assert (doc["method"], doc["detector"]) == (method, detector)
    assert {t["method"] for t in doc["targets"] if "method" in t} <= {method, "vahead"}
    assert ("--detector is deprecated" in res.stderr) == ("--detector" in args)


def test_help_lists_the_methods_not_the_old_names(tmp_path: Path) -> None:
    res = vahead("analyze", "--help", cwd=tmp_path)
    assert "[robust|thesis|slettengren]" in " ".join(res.stdout.split())
    assert "--detector" not in res.stdout
    for command in ("analyze", "validate", "sensitivity", "batch"):
        text = vahead(command, "--help", cwd=tmp_path).stdout
        for option in ("--map", "--dbc", "--vehicle", "--method", "--recover", "--out",
                       "--no-report", "--svg"):  # fmt: skip
            assert option in text, (command, option)


def _bad(path: Path, content: bytes) -> Path:
    path.write_bytes(content)
    return path


@pytest.mark.parametrize(
    "make, expect",
    [
        (lambda d: d / "missing.csv", "missing.csv"),
        (lambda d: _bad(d / "empty.csv", b""), "empty.csv"),
        (lambda d: _bad(d / "garbage.csv", bytes(range(256)) * 20), "garbage.csv"),
        (lambda d: _bad(d / "cols.csv", b"t_s,ego_speed_mps\n0,20\n0.05,20\n"), "cols.csv"),
        (lambda d: _bad(d / "noise.bin", b"\x89XYZ not a log at all" * 50), "noise.bin"),
    ],
    ids=["missing", "empty", "garbage", "missing-column", "unknown-format"],
)
def test_bad_input_exits_2_with_one_line_and_writes_nothing(
    tmp_path: Path, make: object, expect: str
) -> None:
    path = make(tmp_path)  # type: ignore[operator]
    out = tmp_path / "run"
    res = vahead("analyze", str(path), "--out", str(out), cwd=tmp_path)
    assert res.returncode == 2
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, res.stderr
    assert expect in lines[0] and "Traceback" not in res.stderr
    assert not (out / "results.json").exists()


@pytest.mark.parametrize(
    "in_the_way, named",
    [("results.json", "results.json: is in the way"), ("figures", "figures: is in the way")],
)
def test_an_output_in_the_way_exits_2_before_anything_is_written(
    drive_csv: Path, tmp_path: Path, in_the_way: str, named: str
) -> None:
    out = tmp_path / "run"
    out.mkdir()
    if in_the_way == "figures":
        (out / "figures").write_text("")  # a file where the figures folder goes
    else:
        (out / in_the_way).mkdir()  # a folder where a file goes
    res = vahead("analyze", str(drive_csv), "--out", str(out), cwd=tmp_path)
    assert res.returncode == 2
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and named in lines[0], res.stderr
    assert sorted(p.name for p in out.iterdir()) == [in_the_way]  # no half-written run


@pytest.mark.parametrize(
    "args, message",
    [
        (["--out", ""], "Invalid value for '--out': empty path"),
        (["--method", "astrology"], "Invalid value for '--method'"),
        (["--no-such-option"], "No such option '--no-such-option'"),
    ],
)
def test_usage_errors_are_one_line_too(
    drive_csv: Path, tmp_path: Path, args: list[str], message: str
) -> None:
    res = vahead("analyze", str(drive_csv), *args, cwd=tmp_path)
    assert res.returncode == 2
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert lines == [f"vahead analyze: error: {lines[0].split(': error: ', 1)[1]}"]
    assert message in lines[0] and "vahead analyze --help" in lines[0]
    assert list(tmp_path.iterdir()) == []


def test_debug_shows_the_traceback(tmp_path: Path) -> None:
    res = vahead("--debug", "analyze", str(tmp_path / "missing.csv"), cwd=tmp_path)
    assert res.returncode != 0 and "Traceback" in res.stderr
    # a log (or an option's value) called --debug is not the flag: still one line
    res = vahead("analyze", "--", "--debug", cwd=tmp_path)
    assert (
        res.returncode == 2
        and res.stderr.strip() == "vahead: error: --debug: no such file or folder"
    )


def test_analyze_without_log_uses_the_bundled_sample(tmp_path: Path) -> None:
    res = vahead("analyze", "--no-report", "--out", str(tmp_path / "run"), cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    doc = json.loads((tmp_path / "run" / "results.json").read_text())
    assert doc["input"][0].endswith("thesis_route.mcap")
    assert doc["truth"]["schema"] == "vahead.truth/1"
    assert len([t for t in doc["targets"] if t["vehicle_class"] == "truck"]) >= 5


def test_simulated_drive_with_its_truth_scores_the_detectors(tmp_path: Path) -> None:
    """simulate → analyze --truth: the per-sample truth (with its text mode columns) is read
    and the detectors are scored against it."""
    sim = vahead("simulate", "--scenario", "short", "--seed", "3", "--out", "d.mcap", cwd=tmp_path)
    assert sim.returncode == 0, sim.stderr
    out = tmp_path / "run"
    res = vahead("analyze", "d.mcap", "--truth", "d.truth.json", "--out", str(out), cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    assert (out / "truth_samples.csv").exists()
    errors = (out / "errors.md").read_text()
    assert "precision" in errors.lower()


@pytest.mark.parametrize("method", ["robust", "thesis"])
def test_vehicle_file_gives_the_targets_road_load(tmp_path: Path, method: str) -> None:
    """A truck on tyres of c_r 0.005, below both methods' nominal c_r (0.0075 prior, 0.007):
    from the nominal values its mass comes out ≈ 25 % high; told its c_r, ρ and C_d·A by a
    vehicle file, within 3 %, and the robust method's mass interval narrows around it. Its
    power: the thesis method's within 3 %; the robust method's P/m is the mean of the climbs
    within a map-grade error of the best (docs/accuracy.md), which on this exact map takes in
    pulls below the peak: measured 238 kW (−4.8 %), within 5 % and its 50 % interval."""
    frame, _ = make_frame(SynthTruck(cr=0.005), duration_s=900.0, noise=True, seed=3)
    drive = tmp_path / "drive.csv"
    frame.data.to_csv(drive, index_label="t_s")
    vehicle = tmp_path / "truck.toml"
    vehicle.write_text("cr = 0.005\nrho_kg_m3 = 1.125\ncd = 0.7\nfront_area_m2 = 10.0\n")
    docs = {}
    for name, extra in (("nominal", []), ("known", ["--vehicle", str(vehicle)])):
        out = tmp_path / name
        args = ("analyze", str(drive), "--method", method, "--no-report", "--out", str(out))
        res = vahead(*args, *extra, cwd=tmp_path)
        assert res.returncode == 0, res.stderr
        docs[name] = json.loads((out / "results.json").read_text())
    nominal, known = (docs[k]["targets"][0] for k in ("nominal", "known"))
    assert nominal["mass_kg"] > 1.15 * 21_120
    assert known["mass_kg"] == pytest.approx(21_120, rel=0.03)
    assert known["max_power_w"] == pytest.approx(250_000, rel=0.03 if method == "thesis" else 0.05)
    assert docs["known"]["vehicle_file"] == str(vehicle) and docs["nominal"]["vehicle_file"] is None
    params = docs["known"]["params"]
    assert params["vehicle.cr_light"] == params["vehicle.cr_heavy"] == 0.005
    if method == "robust":
        assert params["robust.cr_prior"] == 0.005 and params["robust.rho_kg_m3"] == 1.125
        p_lo, p_hi = known["intervals"]["max_power_w"]["50"]
        assert p_lo < 250_000 < p_hi
        lo, hi = known["mass_kg_interval"]
        wide_lo, wide_hi = nominal["mass_kg_interval"]
        # the file narrows C_d·A and ρ; wind, coast type and map bias stay (docs/accuracy.md)
        assert lo < 21_120 < hi and hi - lo < 0.9 * (wide_hi - wide_lo)


@pytest.mark.parametrize(
    "text, expect",
    [(None, "vehicle file not found"), ("cr = 'low'\n", "expected a number"),
     ("mass_kg = 20000\n", "unknown key 'mass_kg'")],
    ids=["missing", "bad-value", "unknown-key"],
)  # fmt: skip
def test_bad_vehicle_file_exits_2_naming_it(
    drive_csv: Path, tmp_path: Path, text: str | None, expect: str
) -> None:
    vehicle = tmp_path / "truck.toml"
    if text is not None:
        vehicle.write_text(text)
    out = tmp_path / "run"
    res = vahead(
        "analyze", str(drive_csv), "--vehicle", str(vehicle), "--out", str(out), cwd=tmp_path
    )
    assert res.returncode == 2
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and str(vehicle) in lines[0] and expect in lines[0], res.stderr
    assert not (out / "results.json").exists()
