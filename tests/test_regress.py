"""``vahead regress``: discovery, metrics, baseline comparison, JUnit, exit codes.

Logs are written in ``tmp_path`` with the real writers (pandas CSV, the mcap writer) from drives
synthesised by ``tests/synth.py`` (the thesis model itself), 400 s long: long enough for a mass
and a power estimate, short enough to keep the whole file fast.
"""

from __future__ import annotations

import json
import shutil
import sys
import xml.etree.ElementTree as ET
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest
from mcap.writer import Writer

from _helpers import exit_status
from vahead_cli.apps.executor import ExecutorSettings
from vahead_cli.apps.jobs import analyze_log
from vahead_cli.apps.options import JobOptions
from vahead_cli.apps.regress import (
    ANALYSIS_METRICS,
    BASELINE_SCHEMA,
    METRIC_BY_NAME,
    LogCase,
    RunSpec,
    analysis_metrics,
    discover_logs,
    load_baseline,
    log_key,
    regress,
    run_cases,
    truth_samples_beside,
    validation_metrics,
    verdict,
)
from vahead_cli.apps.validation import validate_log
from vahead_cli.errors import InputFileError, VaheadError
from vahead_cli.estimation.types import AnalysisSettings
from vahead_cli.messages import CAMERA, EGO, MAP, RADAR

sys.path.insert(0, str(Path(__file__).parent))
from synth import SynthTruck, make_frame

DURATION_S = 300.0
MASS_A_KG = 21_120.0
MASS_B_KG = 25_000.0


def _truth(path: Path, truck: SynthTruck, target_id: str = "17") -> None:
    doc = {
        "schema": "vahead.truth/1",
        "targets": {
            target_id: {"mass_kg": truck.mass_kg, "max_power_w": truck.max_force_n * 80 / 3.6}
        },
    }
    path.write_text(json.dumps(doc), encoding="utf-8")


def _truth_samples(path: Path, tgt: dict[str, Any], target_id: str = "17") -> None:
    """The per-sample true state: synth states 1 = coasting, 2 = full load."""
    state = tgt["state"]
    pd.DataFrame(
        {
            "t_s": tgt["t_s"],
            "target_id": target_id,
            "target_coasting": (state == 1).astype(np.int8),
            "target_full_power": (state == 2).astype(np.int8),
        }
    ).to_csv(path, index=False)


def write_csv_log(folder: Path, name: str, truck: SynthTruck, seed: int) -> Path:
    """A canonical CSV log with its truth file and truth samples beside it."""
    folder.mkdir(parents=True, exist_ok=True)
    frame, tgt = make_frame(truck, duration_s=DURATION_S, noise=True, seed=seed)
    log = folder / f"{name}.csv"
    frame.data.to_csv(log, index_label="t_s")
    _truth(folder / f"{name}.truth.json", truck)
    _truth_samples(folder / f"{name}.truth.csv", tgt)
    return log


def write_mcap_log(folder: Path, name: str, truck: SynthTruck, seed: int) -> Path:
    """An MCAP log (JSON messages on the reference topics) with its truth file beside it."""
    folder.mkdir(parents=True, exist_ok=True)
    frame, tgt = make_frame(truck, duration_s=DURATION_S, noise=True, seed=seed)
    log = folder / f"{name}.mcap"
    t0_ns = 1_700_000_000_000_000_000
    with log.open("wb") as handle:
        writer = Writer(handle)
        writer.start()
        channels = {}
        for topic in (EGO, RADAR, CAMERA, MAP):
            schema = writer.register_schema(name=topic.msgtype, encoding="jsonschema", data=b"{}")
            channels[topic.topic] = writer.register_channel(
                topic=topic.topic, message_encoding="json", schema_id=schema
            )
        for t_s, row in zip(frame.data.index, frame.data.itertuples(), strict=True):
            ns = t0_ns + round(t_s * 1e9)
            for topic, msg in (
                (EGO.topic, {"speed_mps": row.ego_speed_mps}),
                (
                    RADAR.topic,
                    {
                        "track_id": row.target_id,
                        "range_m": row.target_range_m,
                        "range_rate_mps": row.target_range_rate_mps,
                    },
                ),
                (CAMERA.topic, {"track_id": row.target_id, "class_name": row.target_class}),
                (MAP.topic, {"grade_pct": row.road_grade_pct}),
            ):
                writer.add_message(
                    channel_id=channels[topic],
                    log_time=ns,
                    publish_time=ns,
                    data=json.dumps(msg).encode(),
                )
        writer.finish()
    _truth(folder / f"{name}.truth.json", truck)
    _truth_samples(folder / f"{name}.truth.csv", tgt)
    return log


@pytest.fixture(scope="module")
def logs_template(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Two good logs (CSV and MCAP) and their baseline, built once per module."""
    root = tmp_path_factory.mktemp("logs")
    write_csv_log(root / "sim", "a", SynthTruck(mass_kg=MASS_A_KG), seed=1)
    write_mcap_log(root / "sim", "b", SynthTruck(mass_kg=MASS_B_KG), seed=2)
    report = regress([root], update_baseline=True, jobs=1)
    assert report.baseline_written
    return root


@pytest.fixture
def logs(logs_template: Path, tmp_path: Path) -> Path:
    """A private copy of the template folder, baseline included."""
    dest = tmp_path / "logs"
    shutil.copytree(logs_template, dest)
    return dest


def _baseline(root: Path) -> dict[str, Any]:
    doc: dict[str, Any] = json.loads((root / "baseline.json").read_text(encoding="utf-8"))
    return doc


def _save_baseline(root: Path, doc: dict[str, Any]) -> None:
    (root / "baseline.json").write_text(json.dumps(doc), encoding="utf-8")


def perturbed_cd() -> AnalysisSettings:
    """Nominal C_d at the top of the thesis's sensitivity range (Table 7.2), instead of 0.7."""
    nominal = AnalysisSettings()
    return replace(nominal, vehicle=replace(nominal.vehicle, cd=1.1))


# --------------------------------------------------------------------------- metrics


def test_metrics_are_the_errors_of_the_run_folder(tmp_path: Path) -> None:
    log = write_csv_log(tmp_path, "drive", SynthTruck(mass_kg=MASS_A_KG), seed=4)
    truth = tmp_path / "drive.truth.json"
    job = analyze_log([log], tmp_path / "run", JobOptions(report=False), truth=truth)
    metrics = analysis_metrics(tmp_path / "run")
    assert set(metrics) == set(ANALYSIS_METRICS)
    (target,) = job.document["targets"]
    true_power_w = SynthTruck().max_force_n * 80 / 3.6
    assert target["mass_kg"] is not None and target["max_power_w"] is not None
    assert metrics["mass_error_pct"] == pytest.approx(
        abs(100 * (target["mass_kg"] - MASS_A_KG) / MASS_A_KG)
    )
    assert metrics["max_power_error_pct"] == pytest.approx(
        abs(100 * (target["max_power_w"] - true_power_w) / true_power_w)
    )
    grade = target["critical_grade_pct"]
    assert metrics["critical_grade_error_pp"] == pytest.approx(
        abs(grade["estimated"] - grade["measured"])
    )
    assert metrics["time_to_first_mass_s"] == pytest.approx(target["time_to_first_mass_s"])
    assert metrics["targets_mass_estimated"] == 1.0
    # Detector scores by hand: estimates.csv and the truth samples share the 20 Hz clock.
    est = pd.read_csv(tmp_path / "run" / "estimates.csv")
    true = pd.read_csv(tmp_path / "drive.truth.csv")
    assert np.allclose(est["t_s"], true["t_s"])
    for name in ("coasting", "full_power"):
        det = est[name].to_numpy() > 0
        tru = true[f"target_{name}"].to_numpy() > 0
        tp = np.sum(det & tru)
        assert metrics[f"{name}_precision"] == pytest.approx(tp / np.sum(det))
        assert metrics[f"{name}_recall"] == pytest.approx(tp / np.sum(tru))
    # The simulator may gzip the truth table (--gzip-truth), which the run folder lacks.
    (tmp_path / "run" / "truth_samples.csv").unlink()
    (tmp_path / "drive.truth.csv").unlink()
    true.to_csv(tmp_path / "drive.truth.csv.gz", index=False)
    gz = truth_samples_beside(tmp_path / "drive.truth.json")
    assert gz == tmp_path / "drive.truth.csv.gz"
    assert analysis_metrics(tmp_path / "run", truth_samples=gz) == metrics
    assert analysis_metrics(tmp_path / "run")["coasting_precision"] is None


def test_validation_metrics_from_the_validation_file(tmp_path: Path) -> None:
    path = tmp_path / "validation.json"
    path.write_text(
        json.dumps(
            {
                "schema": "vahead.validation/1",
                "mass_kg": {"estimated": 39_000.0, "true": 40_000.0, "error_pct": -2.5},
                "max_power_w": {"estimated": 330_000.0, "true": 300_000.0, "error_pct": 10.0},
                "critical_grade_pct": {"estimated": 3.0, "measured": None},
                "detectors": {
                    "coasting": {"precision": 0.5, "recall": 0.5, "tp": 30, "fp": 10, "fn": 20},
                    "full_power": {"precision": 0.75, "recall": None},
                },
            }
        ),
        encoding="utf-8",
    )
    own = validation_metrics(path)
    assert own["own_mass_error_pct"] == pytest.approx(2.5)
    assert own["own_max_power_error_pct"] == pytest.approx(10.0)
    assert own["own_critical_grade_error_pp"] is None
    # Counts win over the stated scores; without counts the stated scores are used.
    assert own["own_coasting_precision"] == pytest.approx(30 / 40)
    assert own["own_coasting_recall"] == pytest.approx(30 / 50)
    assert own["own_full_power_precision"] == pytest.approx(0.75)
    assert own["own_full_power_recall"] is None
    assert set(own) == {m for m in METRIC_BY_NAME if m.startswith("own_")}


@pytest.mark.parametrize(
    ("baseline", "now", "direction", "expected"),
    [
        (1.0, 3.0, "lower_is_better", "ok"),  # exactly at the tolerance: not beyond it
        (1.0, 3.5, "lower_is_better", "regressed"),
        (5.0, 2.5, "lower_is_better", "improved"),
        (0.9, 0.7, "higher_is_better", "ok"),
        (0.9, 0.5, "higher_is_better", "regressed"),
        (0.5, 0.9, "higher_is_better", "improved"),
        (None, None, "lower_is_better", "ok"),
        (1.0, None, "lower_is_better", "vanished"),
        (None, 1.0, "higher_is_better", "appeared"),
    ],
)
def test_verdict(baseline: float | None, now: float | None, direction: Any, expected: str) -> None:
    assert verdict(baseline, now, 2.0 if direction == "lower_is_better" else 0.2, direction) == (
        expected
    )


# --------------------------------------------------------------------------- discovery


def test_discovery_finds_logs_with_truth_only(tmp_path: Path) -> None:
    (tmp_path / "deep" / "er").mkdir(parents=True)
    for rel in ("one.csv", "deep/er/two.mcap", "deep/three.bag"):
        (tmp_path / rel).write_text("x")
        (tmp_path / rel).with_name(Path(rel).stem + ".truth.json").write_text("{}")
    (tmp_path / "one.truth.csv").write_text("t_s\n0\n")  # truth samples, not a log
    (tmp_path / "no_truth.csv").write_text("t_s\n0\n")
    bag = tmp_path / "deep" / "ros2bag"
    bag.mkdir()
    (bag / "metadata.yaml").write_text("rosbag2_bagfile_information: {}\n")
    (bag / "inner.truth.json").write_text("{}")  # inside a bag folder: not searched
    (tmp_path / "deep" / "ros2bag.truth.json").write_text("{}")
    (tmp_path / ".hidden").mkdir()
    (tmp_path / ".hidden" / "h.csv").write_text("x")
    (tmp_path / ".hidden" / "h.truth.json").write_text("{}")
    (tmp_path / "orphan.truth.json").write_text("{}")
    found = discover_logs([tmp_path, tmp_path / "deep"])  # overlapping roots: no duplicates
    names = [p.relative_to(tmp_path.resolve()).as_posix() for p in found.logs]
    assert names == sorted(["one.csv", "deep/er/two.mcap", "deep/three.bag", "deep/ros2bag"])
    assert [p.name for p in found.orphan_truths] == ["orphan.truth.json"]


def test_discovery_bad_roots(tmp_path: Path) -> None:
    with pytest.raises(InputFileError, match="no such folder"):
        discover_logs([tmp_path / "absent"])
    (tmp_path / "lonely.csv").write_text("t_s\n0\n")
    with pytest.raises(InputFileError, match=r"lonely\.truth\.json"):
        discover_logs([tmp_path / "lonely.csv"])


# --------------------------------------------------------------------------- regress


def test_unchanged_estimator_passes_against_its_own_baseline(logs: Path) -> None:
    doc = _baseline(logs)
    assert doc["schema"] == BASELINE_SCHEMA
    assert sorted(doc["logs"]) == ["sim/a.csv", "sim/b.mcap"]
    for entry in doc["logs"].values():
        assert set(entry) == set(ANALYSIS_METRICS)
        for name, stored in entry.items():
            assert stored["tolerance"] == METRIC_BY_NAME[name].tolerance
            assert stored["direction"] == METRIC_BY_NAME[name].direction
        assert entry["mass_error_pct"]["value"] is not None
    report = regress([logs], jobs=1)
    assert report.exit_code == 0
    assert report.passed and not report.errors
    assert len(report.rows) == 2 * len(ANALYSIS_METRICS)
    assert {r.verdict for r in report.rows} == {"ok"}
    assert report.moved() == []
    assert report.render_text().splitlines()[-1].endswith(": PASS")


def test_perturbed_drag_coefficient_fails_with_the_metric_named(logs: Path) -> None:
    report = regress([logs], jobs=1, settings=perturbed_cd())
    assert report.exit_code == 1
    regressed = {(r.log, r.metric) for r in report.regressions}
    # m = −ρC_dA/(2κ): C_d 1.1 instead of 0.7 scales every mass estimate by 1.1/0.7.
    assert {("sim/a.csv", "mass_error_pct"), ("sim/b.mcap", "mass_error_pct")} <= regressed
    row = next(r for r in report.rows if (r.log, r.metric) == ("sim/a.csv", "mass_error_pct"))
    assert row.now is not None and row.now > 30.0
    table = report.render_text()
    header = table.splitlines()[0].split()
    assert header == ["log", "metric", "baseline", "now", "Δ", "tolerance", "verdict"]
    line = next(x for x in table.splitlines() if x.split()[:2] == ["sim/a.csv", "mass_error_pct"])
    assert "REGRESSED" in line and f"{row.baseline:.3f}" in line and f"{row.now:.3f}" in line
    assert f"{row.delta:+.3f}" in line and "±2.000" in line
    assert table.splitlines()[-1].endswith(": FAIL")


def test_corrupt_logs_fail_with_their_reason_and_do_not_stop_the_others(logs: Path) -> None:
    good = (logs / "sim" / "b.mcap").read_bytes()
    (logs / "sim" / "broken.mcap").write_bytes(good[: len(good) // 2])
    shutil.copy(logs / "sim" / "b.truth.json", logs / "sim" / "broken.truth.json")
    (logs / "garbage.csv").write_bytes(b"\x00\x01garbage\xff\xfe not a log at all\n")
    shutil.copy(logs / "sim" / "a.truth.json", logs / "garbage.truth.json")
    junit = logs / "out" / "junit.xml"
    report = regress([logs], jobs=2, junit=junit)  # two worker processes
    assert report.exit_code == 1
    errors = {r.key: r for r in report.errors}
    assert set(errors) == {"sim/broken.mcap", "garbage.csv"}
    assert "truncated" in (errors["sim/broken.mcap"].error or "")
    assert errors["sim/broken.mcap"].error_type == "CorruptLogError"
    assert "garbage.csv" in (errors["garbage.csv"].error or "")
    for run in errors.values():
        assert "\n" not in (run.error or "")
    # The good logs ran and still match their baseline.
    assert {r.log for r in report.rows} == {"sim/a.csv", "sim/b.mcap"}
    assert {r.verdict for r in report.rows} == {"ok"}
    text = report.render_text()
    assert f"ERROR sim/broken.mcap: {errors['sim/broken.mcap'].error}" in text
    root = ET.parse(junit).getroot()
    error_cases = {
        tc.get("classname"): tc.find("error")
        for tc in root.iter("testcase")
        if tc.find("error") is not None
    }
    assert set(error_cases) == {"sim/broken.mcap", "garbage.csv"}
    assert error_cases["sim/broken.mcap"].get("type") == "CorruptLogError"  # type: ignore[union-attr]


def test_spawned_workers_give_the_numbers_of_the_in_process_run(logs: Path) -> None:
    """``run_case`` is spawn-safe (macOS/Windows start workers so); a bad log fails alone."""
    (logs / "sim" / "bad.csv").write_text("t_s,speed\n0,fast\n")
    shutil.copy(logs / "sim" / "a.truth.json", logs / "sim" / "bad.truth.json")
    cases = [
        LogCase(path=log, truth=log.with_name(log.stem + ".truth.json"), key=log_key(log, logs))
        for log in (logs / "sim" / "a.csv", logs / "sim" / "bad.csv")
    ]
    spec = RunSpec(settings=perturbed_cd())
    seen: list[tuple[int, int]] = []
    spawned = run_cases(
        cases,
        spec,
        jobs=2,
        settings=ExecutorSettings(start_method="spawn"),
        progress=lambda d, n, _: seen.append((d, n)),
    )
    in_process = run_cases(cases[:1], spec, jobs=1)
    assert [r.key for r in spawned] == ["sim/a.csv", "sim/bad.csv"]
    assert spawned[0].error is None and spawned[1].error is not None
    assert dict(spawned[0].metrics) == dict(in_process[0].metrics)
    assert sorted(seen) == [(1, 2), (2, 2)]


def test_a_crash_on_one_log_is_its_error_with_the_traceback(
    logs: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import vahead_cli.apps.regress as regress_module

    real = regress_module.analyze_log

    def analyze_log(paths: list[Path], out_dir: Path, *args: Any, **kwargs: Any) -> Any:
        if paths[0].name == "a.csv":
            raise ZeroDivisionError("a bug in an estimator")
        return real(paths, out_dir, *args, **kwargs)

    monkeypatch.setattr(regress_module, "analyze_log", analyze_log)
    junit = logs / "junit.xml"
    report = regress([logs], jobs=1, junit=junit)
    (crashed,) = report.errors
    assert crashed.key == "sim/a.csv" and crashed.error_type == "internal"
    assert crashed.error == "internal error: ZeroDivisionError: a bug in an estimator"
    assert {r.log for r in report.rows} == {"sim/b.mcap"}
    assert report.exit_code == 1
    error = next(tc for tc in ET.parse(junit).getroot().iter("testcase")).find("error")
    assert error is not None and "Traceback" in (error.text or "")


def _check_junit_shape(root: ET.Element) -> dict[str, int]:
    """The common JUnit schema shape (Jenkins/Ant junit.xsd): counts must add up."""
    assert root.tag == "testsuites"
    suites = root.findall("testsuite")
    assert len(suites) == 1
    suite = suites[0]
    for element in (root, suite):
        for attr in ("tests", "failures", "errors"):
            assert int(element.get(attr, "x")) >= 0
        assert float(element.get("time", "x")) >= 0.0
    assert suite.get("name") and suite.get("timestamp")
    cases = suite.findall("testcase")
    for tc in cases:
        assert tc.get("classname") and tc.get("name")
        assert float(tc.get("time", "x")) >= 0.0
        assert set(child.tag for child in tc) <= {"failure", "error", "skipped", "system-out"}
        for child in tc:
            if child.tag in ("failure", "error", "skipped"):
                assert child.get("message")
    counts = {
        "tests": len(cases),
        "failures": sum(tc.find("failure") is not None for tc in cases),
        "errors": sum(tc.find("error") is not None for tc in cases),
        "skipped": sum(tc.find("skipped") is not None for tc in cases),
    }
    for element in (root, suite):
        assert {k: int(element.get(k, "-1")) for k in counts} == counts
    assert [c.tag for c in suite if c.tag != "testcase"] == ["properties"]
    return counts


def test_junit_file_has_the_common_schema_shape(logs: Path) -> None:
    (logs / "sim" / "c.csv").write_text("not,a\nlog,\x01\n")
    shutil.copy(logs / "sim" / "a.truth.json", logs / "sim" / "c.truth.json")
    junit = logs / "junit.xml"
    report = regress([logs], jobs=1, junit=junit, settings=perturbed_cd())
    root = ET.parse(junit).getroot()
    counts = _check_junit_shape(root)
    assert counts["failures"] == len(report.regressions) > 0
    assert counts["errors"] == 1
    assert counts["tests"] == len(report.rows) + 1
    failure = next(
        tc
        for tc in root.iter("testcase")
        if (tc.get("classname"), tc.get("name")) == ("sim/b.mcap", "mass_error_pct")
    ).find("failure")
    assert failure is not None and "mass_error_pct regressed" in (failure.get("message") or "")
    names = {(tc.get("classname"), tc.get("name")) for tc in root.iter("testcase")}
    assert {("sim/a.csv", m) for m in ANALYSIS_METRICS} <= names
    assert ("sim/c.csv", "log") in names


def test_improvements_and_null_changes_are_reported(logs: Path) -> None:
    doc = _baseline(logs)
    entry = doc["logs"]["sim/a.csv"]
    entry["mass_error_pct"]["value"] += 10.0  # the estimator is now 10 pp better than that
    entry["coasting_precision"]["value"] = None  # was null, is a number now
    del entry["full_power_recall"]  # the entry lacks a metric
    _save_baseline(logs, doc)
    report = regress([logs], jobs=1)
    verdicts = {(r.log, r.metric): r.verdict for r in report.rows}
    assert verdicts[("sim/a.csv", "mass_error_pct")] == "improved"
    assert verdicts[("sim/a.csv", "coasting_precision")] == "appeared"
    assert verdicts[("sim/a.csv", "full_power_recall")] == "new"
    assert report.exit_code == 0
    assert "improved: consider --update-baseline" in report.render_text()

    # A value in the baseline that is null now (here: own-vehicle metrics that this log
    # cannot give) fails.
    entry["own_mass_error_pct"] = {"value": 1.5, "tolerance": 2.0, "direction": "lower_is_better"}
    _save_baseline(logs, doc)
    report = regress([logs], jobs=1)
    (row,) = report.regressions
    assert (row.log, row.metric, row.verdict, row.now) == (
        "sim/a.csv",
        "own_mass_error_pct",
        "vanished",
        None,
    )
    assert report.exit_code == 1


def test_missing_log_fails_and_new_log_fails_unless_allowed(logs: Path) -> None:
    doc = _baseline(logs)
    doc["logs"]["sim/gone.csv"] = doc["logs"]["sim/a.csv"]
    _save_baseline(logs, doc)
    write_csv_log(logs / "new", "c", SynthTruck(), seed=5)
    junit = logs / "junit.xml"
    report = regress([logs], jobs=1, junit=junit)
    assert report.missing == ("sim/gone.csv",)
    assert report.new_logs == report.rejected_new == ("new/c.csv",)
    assert report.exit_code == 1
    text = report.render_text()
    assert "ERROR sim/gone.csv: in the baseline but not found on disk" in text
    assert "ERROR new/c.csv: new log without baseline entry" in text
    root = ET.parse(junit).getroot()
    _check_junit_shape(root)
    skipped = [tc for tc in root.iter("testcase") if tc.get("classname") == "new/c.csv"]
    assert len(skipped) == len(ANALYSIS_METRICS) + 1  # its metrics, and the log's error
    assert sum(tc.find("skipped") is not None for tc in skipped) == len(ANALYSIS_METRICS)

    # Without the stale entry the new log fails alone, and passes with --allow-new.
    del doc["logs"]["sim/gone.csv"]
    _save_baseline(logs, doc)
    assert regress([logs], jobs=1).exit_code == 1
    allowed = regress([logs], jobs=1, allow_new=True)
    assert allowed.exit_code == 0
    assert "new log new/c.csv: no baseline entry (accepted: --allow-new)" in allowed.render_text()


def test_a_baseline_of_other_logs_compares_nothing_and_fails(
    logs: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """issue 21: a baseline none of whose logs is among the logs run must not pass."""
    other = tmp_path / "other"
    write_csv_log(other, "x", SynthTruck(), seed=7)
    baseline = str(logs / "baseline.json")
    code, out, _ = _cli(["regress", str(other), "--baseline", baseline, "-j", "1"], capsys)
    assert code == 1
    assert "ERROR compared no metric: none of the 2 log(s)" in out
    assert "ERROR baseline log sim/a.csv missing" in out and out.rstrip().endswith("FAIL")
    # --allow-new: a first run of new logs against that baseline is accepted.
    code, out, _ = _cli(
        ["regress", str(other), "--baseline", baseline, "-j", "1", "--allow-new"], capsys
    )
    assert code == 0 and "compared no metric" not in out
    # ... and so is a first run without any baseline file.
    code, _, _ = _cli(["regress", str(other), "-j", "1", "--allow-new"], capsys)
    assert code == 0 and not (other / "baseline.json").exists()


def test_update_baseline_keeps_tolerances_and_refuses_on_failed_logs(logs: Path) -> None:
    doc = _baseline(logs)
    doc["logs"]["sim/a.csv"]["mass_error_pct"]["tolerance"] = 7.5
    doc["logs"]["sim/a.csv"]["mass_error_pct"]["value"] = 99.0
    doc["logs"]["sim/gone.csv"] = doc["logs"]["sim/b.mcap"]
    _save_baseline(logs, doc)
    report = regress([logs], jobs=1, update_baseline=True, settings=perturbed_cd())
    assert report.baseline_written and report.exit_code == 0
    new = _baseline(logs)
    assert sorted(new["logs"]) == ["sim/a.csv", "sim/b.mcap"]  # the gone log is dropped
    stored = new["logs"]["sim/a.csv"]["mass_error_pct"]
    now = next(r.now for r in report.rows if (r.log, r.metric) == ("sim/a.csv", "mass_error_pct"))
    assert stored == {"value": now, "tolerance": 7.5, "direction": "lower_is_better"}
    assert new["logs"]["sim/b.mcap"]["mass_error_pct"]["tolerance"] == 2.0
    # The perturbed estimator now passes against the baseline it wrote.
    assert regress([logs], jobs=1, settings=perturbed_cd()).exit_code == 0

    before = (logs / "baseline.json").read_bytes()
    (logs / "bad.csv").write_text("t_s,oops\n1,2\n")
    shutil.copy(logs / "sim" / "a.truth.json", logs / "bad.truth.json")
    refused = regress([logs], jobs=1, update_baseline=True)
    assert not refused.baseline_written and refused.baseline_refused is not None
    assert refused.exit_code == 1
    assert (logs / "baseline.json").read_bytes() == before


@pytest.fixture(scope="module")
def own_truth_drive(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A simulator log: it carries the own vehicle's CAN truth, so regress validates it."""
    from vahead_cli.simulate import load_scenario, simulate, write_drive

    root = tmp_path_factory.mktemp("own")
    write_drive(simulate(load_scenario("short"), seed=1), root / "sim" / "short.mcap")
    return root


@pytest.mark.parametrize("method", ["robust", "thesis"])
def test_the_own_vehicle_is_scored_by_the_method_given(own_truth_drive: Path, method: str) -> None:
    """regress validates the own vehicle with its --method: the method validation.json
    records, and the numbers of ``validate --method`` itself."""
    (run,) = run_cases(
        [
            LogCase(
                path=own_truth_drive / "sim" / "short.mcap",
                truth=own_truth_drive / "sim" / "short.truth.json",
                key="sim/short.mcap",
            )
        ],
        RunSpec(method=method),
        jobs=1,
    )
    assert run.error is None and run.validated_method == method
    direct = validate_log(
        [own_truth_drive / "sim" / "short.mcap"],
        own_truth_drive / f"validate-{method}",
        JobOptions(method=method, report=False),
    )
    own = validation_metrics(direct.out_dirs[0] / "validation.json")
    assert {k: v for k, v in run.metrics.items() if k.startswith("own_")} == own


def test_simulated_drive_with_own_truth_is_validated(own_truth_drive: Path, tmp_path: Path) -> None:
    """validate adds the own_* metrics, and the settings reach it too (thesis method: on this
    short drive the robust method gives no own mass)."""
    shutil.copytree(own_truth_drive / "sim", tmp_path / "sim")
    assert regress([tmp_path], jobs=1, update_baseline=True, method="thesis").baseline_written
    entry = _baseline(tmp_path)["logs"]["sim/short.mcap"]
    assert {m for m in METRIC_BY_NAME if m.startswith("own_")} <= set(entry)
    assert entry["own_mass_error_pct"]["value"] is not None
    assert regress([tmp_path], jobs=1, method="thesis").exit_code == 0
    # The own mass estimate scales with the nominal C_d, m = −ρC_dA/(2κ), so its error moves
    # beyond the tolerance (which way depends on the drive).
    report = regress([tmp_path], jobs=1, settings=perturbed_cd(), method="thesis")
    row = next(r for r in report.rows if r.metric == "own_mass_error_pct")
    assert row.verdict in ("regressed", "improved")
    # A baseline made with another method is said.
    other = regress([tmp_path], jobs=1, method="robust")
    assert any("made with method 'thesis'; this run used 'robust'" in n for n in other.notes)


# --------------------------------------------------------------------------- CLI


def _cli(args: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    """Run ``vahead ARGS`` in process: its exit status (returned or raised), stdout, stderr."""
    code = exit_status(args)
    out, err = capsys.readouterr()
    return code, out, err


def test_cli_passes_and_writes_junit(logs: Path, capsys: pytest.CaptureFixture[str]) -> None:
    junit = logs / "ci" / "regress.xml"
    code, out, err = _cli(["regress", str(logs), "--jobs", "1", "--junit", str(junit)], capsys)
    assert code == 0, out + err
    assert out.splitlines()[-2].endswith(": PASS")
    assert err == ""  # no progress when stderr is not a terminal
    _check_junit_shape(ET.parse(junit).getroot())


def test_cli_regression_exits_1(logs: Path, capsys: pytest.CaptureFixture[str]) -> None:
    doc = _baseline(logs)
    doc["logs"]["sim/a.csv"]["mass_error_pct"]["value"] = -10.0  # no estimate is that good
    _save_baseline(logs, doc)
    code, out, _ = _cli(["regress", str(logs), "-j", "1"], capsys)
    assert code == 1
    moved = [line.split() for line in out.splitlines() if line.startswith("sim/a.csv")]
    assert [cells[:2] for cells in moved] == [["sim/a.csv", "mass_error_pct"]]
    assert moved[0][-1] == "REGRESSED"


def _one_metric(metric: str, entry: dict[str, object]) -> str:
    """A baseline document (JSON text) whose only entry is ``metric`` of sim/a.csv."""
    return json.dumps({"schema": BASELINE_SCHEMA, "logs": {"sim/a.csv": {metric: entry}}})


@pytest.mark.parametrize(
    ("content", "expected"),
    [
        ("{not json", "baseline is not JSON"),
        (json.dumps({"schema": "other/1", "logs": {}}), "expected schema"),
        (json.dumps({"schema": BASELINE_SCHEMA, "logs": []}), "'logs' is list"),
        (
            _one_metric("mass_eror_pct", {"value": 1}),
            "unknown metric",
        ),
        (
            _one_metric(
                "mass_error_pct", {"value": 1.0, "tolerance": -1, "direction": "lower_is_better"}
            ),
            "expected a number >= 0",
        ),
        (
            _one_metric(
                "coasting_recall",
                {"value": "high", "tolerance": 0.05, "direction": "higher_is_better"},
            ),
            "expected a number or null",
        ),
        (
            _one_metric(
                "coasting_recall", {"value": 0.9, "tolerance": 0.05, "direction": "lower_is_better"}
            ),
            "expected 'higher_is_better'",
        ),
        (json.dumps({"schema": BASELINE_SCHEMA, "method": 5, "logs": {}}), "method is 5"),
        (
            _one_metric(
                "coasting_recall",
                {
                    "value": 0.9,
                    "tolerance": 0.05,
                    "direction": "higher_is_better",
                    "tolerence": 0.1,
                },
            ),
            "expected {'value', 'tolerance', 'direction'}",
        ),
    ],
)
def test_cli_bad_baseline_exits_2(
    logs: Path, capsys: pytest.CaptureFixture[str], content: str, expected: str
) -> None:
    (logs / "baseline.json").write_text(content, encoding="utf-8")
    code, out, err = _cli(["regress", str(logs)], capsys)
    assert code == 2
    assert out == ""
    assert len(err.strip().splitlines()) == 1 and expected in err and "baseline.json" in err


def test_cli_bad_input_exits_2(
    tmp_path: Path, logs: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    (tmp_path / "empty").mkdir()
    cases = [
        (["regress", str(tmp_path / "empty")], "no log with a truth file"),
        (["regress", str(tmp_path / "nowhere")], "no such folder"),
        (["regress", str(logs), "--baseline", str(tmp_path / "none.json")], "--update-baseline"),
        (["regress", str(logs), "--method", "astrology"], "Invalid value for '--method'"),
        (["regress", str(logs), "--detector", "astrology"], "Invalid value for '--detector'"),
        (  # refused before the logs run, not after
            ["regress", str(logs), "--junit", str(logs / "baseline.json" / "j.xml")],
            "baseline.json is a file, not a folder",
        ),
    ]
    for args, expected in cases:
        code, _, err = _cli(args, capsys)
        assert code == 2, args
        assert len(err.strip().splitlines()) == 1 and expected in err, err


def test_regress_needs_a_folder_and_a_method(logs: Path) -> None:
    with pytest.raises(VaheadError, match="no folder given"):
        regress([])
    with pytest.raises(VaheadError, match="unknown method 'astrology'"):
        regress([logs], method="astrology")


def test_load_baseline_round_trip(logs: Path) -> None:
    loaded = load_baseline(logs / "baseline.json")
    doc = _baseline(logs)
    assert loaded.method == doc["method"] == "robust"  # the default method
    for key, entry in doc["logs"].items():
        for name, stored in entry.items():
            got = loaded.logs[key][name]
            assert (got.value, got.tolerance, got.direction) == (
                stored["value"],
                stored["tolerance"],
                stored["direction"],
            )
