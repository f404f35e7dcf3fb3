"""vahead batch: discovery, the task, local pool and Dask give one fleet table, resume, faults."""

from __future__ import annotations

import dataclasses
import fcntl
import gzip
import io
import json
import os
import shutil
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest
from hypothesis import given
from hypothesis import strategies as st

from synth import SynthTruck, make_frame
from vahead_cli.apps.batch import (
    FAILURE_COLUMNS,
    TARGET_COLUMNS,
    BatchOptions,
    BatchResult,
    BatchSettings,
    LogTask,
    discover_logs,
    fleet_table,
    load_manifest,
    run_batch,
    run_log,
    run_name,
    target_rows,
)
from vahead_cli.apps.executor import ExecutorSettings
from vahead_cli.apps.jobs import analyze_log
from vahead_cli.apps.options import JobOptions
from vahead_cli.cli.batch import BatchProgress
from vahead_cli.cli.main import main
from vahead_cli.errors import InputFileError, MissingExtraError, ResultsError, VaheadError
from vahead_cli.report.fleet import (
    estimates_per_hour_figure,
    failures_figure,
    mass_distribution_figure,
    render_fleet,
)
from vahead_cli.runfolder.document import ResultsDocument

NO_QUIET = JobOptions(report=False)
NO_REPORT = BatchOptions(job=NO_QUIET)
#: The synthetic drives: (sub folder, file, true mass [kg], seed). 300 s hold two hills, so
#: every truck gets a mass estimate.
SYNTH_LOGS = (
    ("truck1", "a.csv", 21_120.0, 1),
    ("truck1", "b.csv", 35_000.0, 2),
    ("truck2/2024", "c.csv", 15_000.0, 3),
)
BAD_LOGS = ("truck2/truncated.mcap", "truck2/empty.csv")


def _write_synth(path: Path, mass_kg: float, seed: int, *, duration_s: float = 300.0) -> None:
    frame, _ = make_frame(SynthTruck(mass_kg=mass_kg), duration_s=duration_s, noise=True, seed=seed)
    path.parent.mkdir(parents=True, exist_ok=True)
    frame.data.to_csv(path, index_label="t_s")


def _write_simulated(path: Path, seed: int) -> None:
    from vahead_cli.simulate import load_scenario, simulate, write_drive

    scenario = dataclasses.replace(load_scenario("short"), duration_s=60.0)
    path.parent.mkdir(parents=True, exist_ok=True)
    write_drive(simulate(scenario, seed=seed), path)


def _build_fleet(root: Path) -> Path:
    """3 synthetic CSV drives, a simulated MCAP, a simulated MCAP + MDF 4 pair, a truncated
    MCAP, an empty CSV, and files that are no logs."""
    for sub, name, mass, seed in SYNTH_LOGS:
        _write_synth(root / sub / name, mass, seed)
    _write_simulated(root / "sim" / "short.mcap", seed=4)
    # One drive in two files: radar and map in MCAP, the own truck's J1939 bus in MDF 4.
    _write_simulated(root / "can" / "drive.mcap", seed=5)
    _write_simulated(root / "can" / "drive.mf4", seed=5)
    good = (root / "sim" / "short.mcap").read_bytes()
    (root / "truck2" / "truncated.mcap").write_bytes(good[: len(good) // 3])
    (root / "truck2" / "empty.csv").write_bytes(b"")
    (root / "notes.txt").write_text("fleet, notes: not a log\n")
    (root / ".hidden").mkdir()
    shutil.copy(root / "truck1" / "a.csv", root / ".hidden" / "copy.csv")
    return root


@pytest.fixture(scope="module")
def fleet(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return _build_fleet(tmp_path_factory.mktemp("fleet") / "fleet")


@pytest.fixture(scope="module")
def reference(fleet: Path, tmp_path_factory: pytest.TempPathFactory) -> BatchResult:
    """The batch run in this process: every other runner must reproduce it."""
    return run_batch([fleet], tmp_path_factory.mktemp("ref") / "out", options=NO_REPORT, jobs=1)


def _csv(path: Path) -> str:
    return path.read_text(encoding="utf-8")


# --------------------------------------------------------------------------- discovery


def test_discovery_finds_logs_by_magic_and_suffix_only(fleet: Path, tmp_path: Path) -> None:
    root = tmp_path / "root"
    shutil.copytree(fleet, root)
    # An MCAP without suffix is a log by its magic; a ROS 2 bag folder is one log.
    shutil.copy(root / "sim" / "short.mcap", root / "sim" / "no_suffix")
    # Compressed CSV is a log; truth beside a log, in any form, is not.
    (root / "truck1" / "d.csv.gz").write_bytes(
        gzip.compress((root / "truck1" / "a.csv").read_bytes())
    )
    (root / "truck1" / "d.truth.csv.gz").write_bytes(gzip.compress(b"t_s,mass_kg\n0,1\n"))
    (root / "truck1" / "a.truth.json").write_text('{"schema": "vahead.truth/1", "targets": {}}')
    # A CAN log goes with the MCAP of its drive; one without a partner is a drive alone.
    shutil.copy(root / "can" / "drive.mf4", root / "can" / "lone.mf4")
    bag = root / "bags" / "rosbag2_x"
    bag.mkdir(parents=True)
    (bag / "metadata.yaml").write_text("rosbag2_bagfile_information: {}\n")
    (bag / "rosbag2_x_0.db3").write_bytes(b"SQLite format 3\x00" + b"\x00" * 100)
    # A vahead run folder and an output folder are not searched.
    analyze_log([root / "truck1" / "a.csv"], root / "old_run", NO_QUIET)
    out = root / "out"
    (out / "runs" / "x").mkdir(parents=True)
    shutil.copy(root / "truck1" / "a.csv", out / "runs" / "x" / "a.csv")

    logs = discover_logs([root], exclude=[out])

    assert [x.log for x in logs] == [
        "bags/rosbag2_x",
        "can/drive.mcap",
        "can/lone.mf4",
        "sim/no_suffix",
        "sim/short.mcap",
        "truck1/a.csv",
        "truck1/b.csv",
        "truck1/d.csv.gz",
        "truck2/2024/c.csv",
        "truck2/empty.csv",
        "truck2/truncated.mcap",
    ]
    assert all(x.path.is_absolute() for x in logs)
    assert len({x.name for x in logs}) == len(logs)
    pair = next(x for x in logs if x.log == "can/drive.mcap")
    assert pair.parts == (root / "can" / "drive.mcap", root / "can" / "drive.mf4")
    assert pair.size_bytes == sum(p.stat().st_size for p in pair.parts)
    bag_log = logs[0]
    assert bag_log.size_bytes == sum(p.stat().st_size for p in bag.iterdir())
    a = next(x for x in logs if x.log == "truck1/a.csv")
    assert a.size_bytes == (root / "truck1" / "a.csv").stat().st_size
    assert a.mtime_ns == (root / "truck1" / "a.csv").stat().st_mtime_ns


def test_relative_paths_come_from_the_common_folder(fleet: Path) -> None:
    files = [fleet / "truck1" / "a.csv", fleet / "truck2" / "2024" / "c.csv"]
    assert [x.log for x in discover_logs(files)] == ["truck1/a.csv", "truck2/2024/c.csv"]
    # The same file twice, and a file inside a given folder, count once.
    both = discover_logs([fleet / "truck1", fleet / "truck1" / "a.csv", fleet / "truck1"])
    assert [x.log for x in both] == ["a.csv", "b.csv"]
    # A file given by name is taken whatever its content (the batch reports it).
    assert [x.log for x in discover_logs([fleet / "notes.txt"])] == ["notes.txt"]


def test_discovery_errors(tmp_path: Path) -> None:
    with pytest.raises(InputFileError, match="no such file or folder"):
        discover_logs([tmp_path / "missing"])
    (tmp_path / "readme.txt").write_text("a, b\n")
    with pytest.raises(InputFileError, match="no logs found"):
        discover_logs([tmp_path])


def test_run_names_are_stable_safe_and_distinct() -> None:
    name = run_name("truck7/2024-05-01 morning.mcap")
    assert name == run_name("truck7/2024-05-01 morning.mcap")
    assert name.startswith("truck7__2024-05-01_morning.mcap-")
    assert run_name("a/b.csv") != run_name("a__b.csv")


@given(st.text(min_size=1, max_size=300))
def test_run_name_is_a_safe_file_name(rel: str) -> None:
    name = run_name(rel)
    assert "/" not in name and "\x00" not in name
    assert not name.startswith(".")
    assert len(name) <= BatchSettings().max_name_chars + 9
    assert all(c.isascii() and (c.isalnum() or c in "._-") for c in name)


# --------------------------------------------------------------------------- the task


def _log_task(log_path: Path, log: str, run: str, runs_dir: Path) -> LogTask:
    return LogTask(log_paths=(log_path,), log=log, run=run, runs_dir=runs_dir, options=NO_REPORT)


def test_task_writes_the_run_folder_of_analyze(fleet: Path, tmp_path: Path) -> None:
    log = fleet / "truck1" / "b.csv"
    record = run_log(_log_task(log, "truck1/b.csv", "b-run", tmp_path / "runs"))
    job = analyze_log([log], tmp_path / "direct", NO_QUIET)
    direct = job.document

    assert record["status"] == "ok" and record["error"] is None
    assert record["rows"] == target_rows(job.results, log="truck1/b.csv", run="runs/b-run")
    assert record["drive_duration_s"] == pytest.approx(direct["drive"]["duration_s"])
    written = json.loads((tmp_path / "runs" / "b-run" / "results.json").read_text())
    assert written["targets"] == json.loads(json.dumps(direct["targets"]))
    assert sorted(p.name for p in (tmp_path / "runs").iterdir()) == ["b-run"]
    # The record is small and plain: it crosses process and network boundaries.
    json.dumps(record, allow_nan=False)


def test_task_replaces_an_old_folder_and_leaves_none_on_failure(
    fleet: Path, tmp_path: Path
) -> None:
    runs = tmp_path / "runs"
    (runs / "r").mkdir(parents=True)
    (runs / "r" / "stale.txt").write_text("old")
    ok = run_log(_log_task(fleet / "truck1" / "a.csv", "a", "r", runs))
    assert ok["status"] == "ok"
    assert sorted(p.name for p in (runs / "r").iterdir()) == [
        "climbs.csv",
        "estimates.csv",
        "prediction_scores.csv",
        "predictions.csv",
        "results.json",
    ]

    bad = run_log(_log_task(fleet / "truck2" / "empty.csv", "e", "e", runs))
    assert bad["status"] == "failed"
    assert bad["error_type"] == "InputFileError"
    assert "empty.csv" in bad["error"] and "\n" not in bad["error"]
    assert sorted(p.name for p in runs.iterdir()) == ["r"]


def test_target_rows_take_the_robust_keys_when_present() -> None:
    raw = {
        "schema": "vahead.results/1",
        "method": "vahead",
        "targets": [
            {
                "target_id": 5,
                "vehicle_class": "truck",
                "t_start_s": 10.0,
                "t_end_s": 70.5,
                "estimated": True,
                "mass_kg": 30_000.0,
                "max_power_w": None,
                "c_air": 1.2e-4,
                "c_r": 0.0061,
                "trusted_from_s": 42.0,
                "method": "vahead",
                "critical_grade_pct": {"estimated": 2.5, "measured": None},
                "coasting_intervals": [
                    {"t_start_s": 20.0, "t_end_s": 30.0, "accepted": True},
                    {"t_start_s": 40.0, "t_end_s": 50.0, "accepted": False},
                    {"t_start_s": 55.0, "t_end_s": 60.0},
                ],
                "full_power_intervals": [
                    {"t_start_s": 61.0, "t_end_s": 62.0},
                    {"t_start_s": 63.0, "t_end_s": 64.0},
                ],
            },
            {"target_id": "9", "vehicle_class": "car", "estimated": False},
        ],
    }
    rows = target_rows(ResultsDocument.from_json(raw), log="x.mcap", run=None)
    assert list(rows[0]) == list(TARGET_COLUMNS)
    assert rows[0]["target_id"] == "5"
    assert rows[0]["duration_s"] == pytest.approx(60.5)
    assert (rows[0]["c_air"], rows[0]["c_r"], rows[0]["trusted_from_s"]) == (1.2e-4, 0.0061, 42.0)
    assert (rows[0]["coasting_accepted"], rows[0]["coasting_rejected"]) == (1, 2)
    assert rows[0]["full_power_intervals"] == 2
    assert rows[0]["critical_grade_pct_measured"] is None
    assert rows[1]["method"] == "vahead" and rows[1]["estimated"] is False
    assert rows[1]["mass_kg"] is None and rows[1]["duration_s"] is None
    table = fleet_table([{"log": "x.mcap", "rows": rows}])
    assert list(table.columns) == list(TARGET_COLUMNS)
    assert table["c_air"].isna().tolist() == [False, True]


# --------------------------------------------------------------------------- the batch


def test_reference_batch(reference: BatchResult, fleet: Path) -> None:
    out = reference.out_dir
    assert reference.analysed == 7 and reference.skipped == 0
    status = {r["log"]: r["status"] for r in reference.records}
    assert status == {
        "can/drive.mcap": "ok",
        "sim/short.mcap": "ok",
        "truck1/a.csv": "ok",
        "truck1/b.csv": "ok",
        "truck2/2024/c.csv": "ok",
        "truck2/empty.csv": "failed",
        "truck2/truncated.mcap": "failed",
    }
    failures = pd.read_csv(out / "failures.csv")
    assert list(failures.columns) == list(FAILURE_COLUMNS)
    assert failures["log"].tolist() == ["truck2/empty.csv", "truck2/truncated.mcap"]
    assert failures["error_type"].tolist() == ["InputFileError", "CorruptLogError"]

    table = pd.read_parquet(out / "targets.parquet")
    assert list(table.columns) == list(TARGET_COLUMNS)
    pd.testing.assert_frame_equal(
        table.reset_index(drop=True),
        pd.read_csv(out / "targets.csv").astype(table.dtypes.to_dict()),
        check_exact=False,
        rtol=1e-9,
    )
    # Every row is its run folder's results.json, and belongs to its log: the masses of the
    # three synthetic trucks (15, 21, 35 t) come out in their order.
    for log in ("truck1/a.csv", "truck1/b.csv", "truck2/2024/c.csv"):
        rows = table[table["log"] == log]
        assert len(rows) == 1
        doc = json.loads((out / rows["run"].iloc[0] / "results.json").read_text())
        for column in ("mass_kg", "max_power_w"):
            value = rows[column].iloc[0]
            assert (None if np.isnan(value) else value) == doc["targets"][0][column]
    true_mass = {f"{sub}/{name}": mass for sub, name, mass, _ in SYNTH_LOGS}
    synth = table[table["log"].isin(list(true_mass))]
    truth = synth["log"].map(true_mass).to_numpy()
    assert np.array_equal(np.argsort(synth["mass_kg"].to_numpy()), np.argsort(truth))
    assert np.all(np.abs(synth["mass_kg"].to_numpy() / truth - 1) < 0.25)
    assert table["log"].is_monotonic_increasing
    # Only complete run folders exist: one per readable log, no temporary folders.
    runs = sorted(p.name for p in (out / "runs").iterdir())
    assert runs == sorted(r["run"].removeprefix("runs/") for r in reference.records if r["run"])
    manifest = load_manifest(out / "manifest.json")
    assert set(manifest) == {str(x.path) for x in discover_logs([fleet])}
    entry = manifest[str(fleet / "truck1" / "a.csv")]
    assert entry["status"] == "ok" and entry["run"].startswith("runs/truck1__a.csv-")
    assert entry["size_bytes"] == (fleet / "truck1" / "a.csv").stat().st_size
    assert entry["mtime_ns"] == (fleet / "truck1" / "a.csv").stat().st_mtime_ns
    logs = pd.read_csv(out / "logs.csv")
    assert logs["targets"].sum() == len(table)
    pair = next(r for r in reference.records if r["log"] == "can/drive.mcap")
    pair_doc = json.loads((out / pair["run"] / "results.json").read_text())
    assert pair_doc["drive"]["format"] == "mcap-ros2+mdf"
    # Per target the robust estimator's own name (estimation/robust.py), else the run's method.
    assert table["method"].unique().tolist() in (["vahead"], ["robust"])
    assert (out / "fleet.html").exists()


def test_two_processes_give_the_same_tables(
    reference: BatchResult, fleet: Path, tmp_path: Path
) -> None:
    result = run_batch([fleet], tmp_path / "out", options=NO_REPORT, jobs=2)
    assert result.runner == "2 local processes"
    for name in ("targets.csv", "failures.csv"):
        assert _csv(tmp_path / "out" / name) == _csv(reference.out_dir / name)


def test_dask_cluster_gives_the_same_tables(
    reference: BatchResult, fleet: Path, tmp_path: Path
) -> None:
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=False, dashboard_address=":0"
    ) as cluster:
        result = run_batch(
            [fleet], tmp_path / "out", options=NO_REPORT, scheduler=cluster.scheduler_address
        )
    assert result.runner.startswith("Dask scheduler")
    for name in ("targets.csv", "failures.csv"):
        assert _csv(tmp_path / "out" / name) == _csv(reference.out_dir / name)


def test_resume_skips_complete_logs_and_redoes_changed_ones(
    reference: BatchResult, fleet: Path, tmp_path: Path
) -> None:
    root = tmp_path / "fleet"
    shutil.copytree(fleet, root)
    out = tmp_path / "out"
    run_batch([root], out, options=NO_REPORT, jobs=1)
    first = _csv(out / "targets.csv")
    first_failures = _csv(out / "failures.csv")
    assert first == _csv(reference.out_dir / "targets.csv")

    again = run_batch([root], out, options=NO_REPORT, jobs=1, resume=True)
    assert again.analysed == 0 and again.skipped == 7
    assert _csv(out / "targets.csv") == first
    assert _csv(out / "failures.csv") == first_failures

    # A changed log, a lost run folder and an interrupted run (no manifest entry) run again.
    b = root / "truck1" / "b.csv"
    st_b = b.stat()
    os.utime(b, ns=(st_b.st_atime_ns, st_b.st_mtime_ns + 1_000_000_000))
    runs = {r["log"]: r["run"] for r in again.records}
    shutil.rmtree(out / runs["truck2/2024/c.csv"])
    manifest = json.loads((out / "manifest.json").read_text())
    del manifest["logs"][str(root / "sim" / "short.mcap")]
    (out / "manifest.json").write_text(json.dumps(manifest))

    third = run_batch([root], out, options=NO_REPORT, jobs=2, resume=True)
    redone = sorted(r["log"] for r in third.records if not r["skipped"])
    assert redone == ["sim/short.mcap", "truck1/b.csv", "truck2/2024/c.csv"]
    assert _csv(out / "targets.csv") == first
    # Wanting reports now: the folders without report.html are not complete.
    with_report = run_batch(
        [root / "truck1" / "a.csv"], tmp_path / "one", options=NO_REPORT, jobs=1
    )
    assert with_report.analysed == 1
    redo = run_batch([root / "truck1" / "a.csv"], tmp_path / "one", jobs=1, resume=True)
    assert redo.analysed == 1
    assert (tmp_path / "one" / redo.records[0]["run"] / "report.html").exists()
    assert run_batch([root / "truck1" / "a.csv"], tmp_path / "one", jobs=1).analysed == 1


def test_vehicle_file_reaches_every_log_and_its_change_reruns_them(
    fleet: Path, tmp_path: Path
) -> None:
    log = fleet / "truck1" / "a.csv"
    vehicle = tmp_path / "truck.toml"
    vehicle.write_text("cr = 0.005\n")
    options = BatchOptions(job=dataclasses.replace(NO_QUIET, vehicle_file=vehicle))
    out = tmp_path / "out"
    first = run_batch([log], out, options=options, jobs=1)
    direct = analyze_log([log], tmp_path / "direct", options.job)
    nominal = analyze_log([log], tmp_path / "nominal", NO_QUIET)
    written = json.loads((out / first.records[0]["run"] / "results.json").read_text())
    assert written["targets"] == json.loads(json.dumps(direct.document["targets"]))
    assert written["params"]["robust.cr_prior"] == 0.005
    assert written["targets"][0]["mass_kg"] != nominal.document["targets"][0]["mass_kg"]

    assert run_batch([log], out, options=options, jobs=1, resume=True).analysed == 0
    vehicle.write_text("cr = 0.006\n")
    assert run_batch([log], out, options=options, jobs=1, resume=True).analysed == 1
    assert run_batch([log], out, options=NO_REPORT, jobs=1, resume=True).analysed == 1


@pytest.fixture
def in_fleet(fleet: Path) -> Any:
    cwd = os.getcwd()
    os.chdir(fleet / "sim")
    yield fleet
    os.chdir(cwd)


def test_relative_inputs_and_corrupt_manifest(in_fleet: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    out.mkdir()
    (out / "manifest.json").write_text("{not json")
    with pytest.raises(ResultsError, match="manifest"):
        run_batch(["short.mcap"], out, options=NO_REPORT, jobs=1, resume=True)
    assert sorted(p.name for p in out.iterdir()) == ["manifest.json"]
    result = run_batch(["short.mcap"], out, options=NO_REPORT, jobs=1)
    assert result.records[0]["status"] == "ok"
    assert load_manifest(out / "manifest.json")[str(in_fleet / "sim" / "short.mcap")]


def crash_on_b(task: LogTask) -> dict[str, Any]:
    """A task function whose worker process dies on one log (as on an out-of-memory kill)."""
    if task.log.endswith("b.csv"):
        os._exit(13)
    return run_log(task)


def test_a_dying_worker_costs_only_its_own_log(
    reference: BatchResult, fleet: Path, tmp_path: Path
) -> None:
    result = run_batch([fleet], tmp_path / "out", options=NO_REPORT, jobs=2, task_fn=crash_on_b)
    status = {r["log"]: (r["status"], r["error_type"]) for r in result.records}
    assert status["truck1/b.csv"] == ("error", "WorkerDied")
    others = {k: v[0] for k, v in status.items() if k != "truck1/b.csv"}
    assert others == {
        r["log"]: r["status"] for r in reference.records if r["log"] != "truck1/b.csv"
    }
    expected = reference.targets[reference.targets["log"] != "truck1/b.csv"]
    pd.testing.assert_frame_equal(
        result.targets.reset_index(drop=True), expected.reset_index(drop=True)
    )
    # An error (not bad input) is tried again on resume.
    again = run_batch([fleet], tmp_path / "out", options=NO_REPORT, jobs=1, resume=True)
    assert [r["log"] for r in again.records if not r["skipped"]] == ["truck1/b.csv"]
    assert again.failed == 2


def test_bad_options_fail_before_anything_is_written(fleet: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    with pytest.raises(VaheadError, match="unknown method"):
        run_batch([fleet], out, options=BatchOptions(job=JobOptions(method="nope")))
    with pytest.raises(VaheadError, match="signal map"):
        run_batch([fleet], out, options=BatchOptions(job=JobOptions(signal_map=tmp_path / "x")))
    with pytest.raises(InputFileError, match="no such file"):
        run_batch([fleet / "missing.mcap"], out)
    with pytest.raises(InputFileError, match=r"none\.toml: vehicle file not found"):
        run_batch(
            [fleet], out, options=BatchOptions(job=JobOptions(vehicle_file=tmp_path / "none.toml"))
        )
    (tmp_path / "file").write_text("x")
    with pytest.raises(InputFileError, match="not a folder"):
        run_batch([fleet], tmp_path / "file")
    with pytest.raises(VaheadError, match=r"not a scheduler address .*missing port"):
        run_batch([fleet], out, scheduler="notanaddress")
    with pytest.raises(VaheadError, match="no Dask scheduler answers"):
        run_batch(
            [fleet],
            out,
            scheduler="tcp://127.0.0.1:1",
            settings=BatchSettings(executor=ExecutorSettings(connect_timeout_s=0.5)),
        )
    assert not out.exists()
    (out / "failures.csv").mkdir(parents=True)  # a folder where the fleet table goes
    with pytest.raises(VaheadError, match=r"failures\.csv: is in the way"):
        run_batch([fleet], out, options=NO_REPORT, jobs=1)
    assert [p.name for p in out.iterdir()] == ["failures.csv"]  # no runs, no manifest


@pytest.mark.parametrize(
    ("module", "kwargs"), [("pyarrow", {}), ("distributed", {"scheduler": "tcp://127.0.0.1:1"})]
)
def test_missing_fleet_extra_is_named(
    module: str, kwargs: dict[str, Any], fleet: Path, tmp_path: Path, monkeypatch: Any
) -> None:
    monkeypatch.setitem(__import__("sys").modules, module, None)
    with pytest.raises(MissingExtraError, match=r"vahead_cli\[fleet\]") as info:
        run_batch([fleet], tmp_path / "out", **kwargs)
    assert info.value.module == module
    assert not (tmp_path / "out").exists()


def test_two_batches_never_write_one_folder(fleet: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    out.mkdir()
    with open(out / ".lock", "a+") as handle:
        fcntl.flock(handle, fcntl.LOCK_EX)
        with pytest.raises(ResultsError, match="another vahead batch"):
            run_batch([fleet / "truck1" / "a.csv"], out, options=NO_REPORT, jobs=1)
    assert not (out / "manifest.json").exists()


# --------------------------------------------------------------------------- CLI


def test_cli_batch_with_reports(fleet: Path, tmp_path: Path, capsys: Any) -> None:
    out = tmp_path / "out"
    main(["batch", str(fleet / "truck1"), str(fleet / "truck2"), "--out", str(out), "-j", "2"])
    text = capsys.readouterr()
    assert "batch: 5 logs: 3 ok, 2 failed, 0 skipped" in text.out
    assert "failures: 2 logs" in text.out
    assert text.err == ""  # not a terminal: no progress
    table = pd.read_csv(out / "targets.csv")
    assert table["log"].tolist() == ["truck1/a.csv", "truck1/b.csv", "truck2/2024/c.csv"]
    for run in table["run"]:
        assert (out / run / "report.html").exists()
    page = (out / "fleet.html").read_text()
    assert page.count("data:image/png;base64,") == 4
    assert "truncated.mcap" in page and "CorruptLogError" in page
    for name in ("mass_distribution", "power_distribution", "estimates_per_hour", "failures"):
        assert (out / "figures" / f"{name}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["batch", "MISSING", "--out", "OUT"], "no such file or folder"),
        (["batch", "FLEET", "--out", "OUT", "--jobs", "2", "--scheduler", "tcp://x:1"], "either"),
        (["batch", "FLEET", "--out", "OUT", "--jobs", "0"], "--jobs"),
        (["batch", "FLEET", "--out", "OUT", "--method", "nope"], "--method"),
        (["batch", "FLEET", "--out", "OUT", "--dbc", "MISSING"], "missing"),
    ],
)
def test_cli_bad_input_exits_2_with_one_line(
    args: list[str], message: str, fleet: Path, tmp_path: Path, capsys: Any
) -> None:
    subst = {"MISSING": str(tmp_path / "missing"), "FLEET": str(fleet), "OUT": str(tmp_path / "o")}
    with pytest.raises(SystemExit) as info:
        main([subst.get(a, a) for a in args])
    assert info.value.code == 2
    err = capsys.readouterr().err.strip()
    assert message in err and "Traceback" not in err
    assert not (tmp_path / "o").exists()


# --------------------------------------------------------------------------- progress


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_progress_counts_and_rate_on_a_terminal_only() -> None:
    tty = _Terminal()
    bar = BatchProgress(enabled=True, stream=tty, interval_s=0.0)
    bar.update(3, {"status": "ok"})
    bar.update(3, {"status": "failed"})
    bar.update(3, {"status": "ok", "skipped": True})
    assert bar.counts == {"ok": 1, "failed": 1, "skipped": 1}
    assert "3/3 logs (1 ok, 1 failed, 1 skipped)" in tty.getvalue()
    assert "logs/s" in tty.getvalue()
    assert "logs/s" in bar.line(2.0) and "1.00 logs/s" in bar.line(2.0)
    bar.close()
    assert tty.getvalue().endswith("\r")

    pipe = io.StringIO()
    quiet = BatchProgress(enabled=True, stream=pipe, interval_s=0.0)
    quiet.update(1, {"status": "ok"})
    quiet.close()
    assert pipe.getvalue() == ""


# --------------------------------------------------------------------------- fleet report


def test_fleet_figures_count_what_the_tables_hold(reference: BatchResult) -> None:
    targets, logs, failures = reference.targets, reference.logs, reference.failures
    mass_fig = mass_distribution_figure(targets)
    heights = sum(p.get_height() for p in mass_fig.axes[0].patches)
    assert heights == targets["mass_kg"].notna().sum()

    fail_fig = failures_figure(logs, failures)
    widths = [p.get_width() for p in fail_fig.axes[0].patches]
    assert widths == [5, 1, 1]  # analysed, CorruptLogError, InputFileError

    rate_fig = estimates_per_hour_figure(targets, logs)
    hours = logs.loc[logs["status"] == "ok", "drive_duration_s"].sum() / 3600
    bars = [p.get_height() for p in rate_fig.axes[0].patches]
    assert bars[0] == pytest.approx(targets["estimated"].sum() / hours)
    assert bars[1] == pytest.approx(targets["mass_kg"].notna().sum() / hours)

    summary = render_fleet(targets, logs, failures, title="fleet")
    assert "<td>hours of driving [h]</td><td>" + f"{hours:.2f}" in summary.html
    assert set(summary.figures) == {
        "mass_distribution",
        "power_distribution",
        "estimates_per_hour",
        "failures",
    }


def test_fleet_report_of_an_empty_fleet(reference: BatchResult) -> None:
    empty = reference.targets.iloc[0:0]
    logs = reference.logs[reference.logs["status"] != "ok"]
    summary = render_fleet(empty, logs, reference.failures, title="<b>x</b>")
    assert "no target in the fleet" in summary.html
    assert "&lt;b&gt;x&lt;/b&gt;" in summary.html
    assert all(png[:4] == b"\x89PNG" for png in summary.figures.values())
