"""results.json and estimates.csv of a simulated drive: the file pandas would write, and the
in-memory table that reads the same as the file."""

from __future__ import annotations

import json
import stat
from pathlib import Path
from typing import BinaryIO

import numpy as np
import pandas as pd
import pytest

from vahead_cli.errors import OutputError
from vahead_cli.estimation.methods import get_estimator
from vahead_cli.estimation.pipeline import analyze_frame
from vahead_cli.estimation.types import DriveResult
from vahead_cli.readers import read_drive
from vahead_cli.runfolder import results
from vahead_cli.runfolder.results import (
    SCHEMA,
    check_output_file,
    check_run_dir,
    write_csv_atomic,
    write_json_atomic,
    write_results,
    write_run,
)
from vahead_cli.simulate import load_scenario, simulate, write_drive


@pytest.fixture(scope="module")
def drive_result(tmp_path_factory: pytest.TempPathFactory) -> DriveResult:
    folder = tmp_path_factory.mktemp("sim")
    written = write_drive(simulate(load_scenario("short"), seed=3), folder / "d.mcap")
    frame = read_drive([written.path])
    return analyze_frame(frame, estimator=get_estimator("vahead"))


def test_estimates_csv_is_what_pandas_writes(drive_result: DriveResult, tmp_path: Path) -> None:
    run = write_run(tmp_path, drive_result, method="vahead")
    table = drive_result.estimates_table()
    text = (tmp_path / "estimates.csv").read_bytes()
    assert text == table.to_csv(index=False, float_format="%.10g").encode("utf-8")
    assert np.isfinite(table["kappa"]).sum() > 100  # the drive has estimated samples
    assert run.document["schema"] == SCHEMA
    assert json.loads((tmp_path / "results.json").read_text()) == run.document


def test_the_table_as_written_reads_as_the_file(drive_result: DriveResult, tmp_path: Path) -> None:
    run = write_run(tmp_path, drive_result, method="vahead")
    back = pd.read_csv(tmp_path / "estimates.csv", dtype={"target_id": "string"})
    assert list(run.estimates.columns) == list(back.columns)
    for name in back.columns:
        if run.estimates[name].dtype == np.float64:
            np.testing.assert_array_equal(run.estimates[name], back[name], err_msg=name)
    # rounded to ten digits, not the full doubles
    kappa = drive_result.estimates_table()["kappa"].to_numpy()
    assert not np.array_equal(run.estimates["kappa"].to_numpy(), kappa, equal_nan=True)
    np.testing.assert_allclose(run.estimates["kappa"], kappa, rtol=1e-9)


def test_write_results_returns_the_document(drive_result: DriveResult, tmp_path: Path) -> None:
    doc = write_results(tmp_path / "new", drive_result, method="thesis")
    assert doc["method"] == "thesis"
    assert (tmp_path / "new" / "estimates.csv").is_file()


def test_csv_files_are_replaced_whole_with_the_users_permissions(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = tmp_path / "t.csv"
    path.write_text("old")
    frame = pd.DataFrame({"t_s": [0.0, 0.05], "x": [1 / 3, np.nan]})
    floats = write_csv_atomic(path, frame)
    assert path.read_text() == "t_s,x\n0,0.3333333333\n0.05,\n"
    np.testing.assert_array_equal(floats["x"], [0.3333333333, np.nan])
    assert [p.name for p in tmp_path.iterdir()] == ["t.csv"]
    assert stat.S_IMODE(path.stat().st_mode) & 0o044  # not mkstemp's 0600

    def half_then_fail(handle: BinaryIO, table: pd.DataFrame) -> dict[str, np.ndarray]:
        handle.write(b"t_s,x\n0,")
        raise OSError("disk full")

    monkeypatch.setattr(results, "write_csv", half_then_fail)
    with pytest.raises(OutputError, match=r"t\.csv: cannot write \(disk full\)"):
        write_csv_atomic(path, frame)
    assert path.read_text() == "t_s,x\n0,0.3333333333\n0.05,\n"
    assert [p.name for p in tmp_path.iterdir()] == ["t.csv"]


def test_a_run_folder_is_checked_before_any_work(tmp_path: Path) -> None:
    check_run_dir(tmp_path / "new" / "run", ("slettengren",))  # may be created: fine
    assert not (tmp_path / "new").exists()  # and the check wrote nothing
    (tmp_path / "file").write_text("x")
    with pytest.raises(OutputError, match=r"file is a file, not a folder"):
        check_run_dir(tmp_path / "file" / "run")
    with pytest.raises(OutputError, match=r"file: exists and is not a folder"):
        check_run_dir(tmp_path / "file")
    run = tmp_path / "run"
    (run / "results.json").mkdir(parents=True)
    with pytest.raises(OutputError, match=r"results\.json: is in the way \(vahead writes a file"):
        check_run_dir(run)
    (run / "results.json").rmdir()
    (run / "figures").write_text("")
    with pytest.raises(OutputError, match=r"figures: is in the way \(vahead writes a folder"):
        check_run_dir(run)
    (run / "figures").unlink()
    (run / "slettengren").write_text("")
    check_run_dir(run)
    with pytest.raises(OutputError, match=r"slettengren: exists and is not a folder"):
        check_run_dir(run, ("slettengren",))


def test_an_unwritable_folder_is_named(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # As root, chmod does not stop writes; os.access is what answers for a read-only disk.
    monkeypatch.setattr(results.os, "access", lambda path, mode: False)
    with pytest.raises(OutputError, match=r"the folder is not writable"):
        check_run_dir(tmp_path)
    with pytest.raises(OutputError, match=rf"--junit {tmp_path}/j\.xml: cannot create"):
        check_output_file(tmp_path / "j.xml", "--junit")


def test_an_output_file_path_that_is_a_folder(tmp_path: Path) -> None:
    with pytest.raises(OutputError, match=r"--baseline .*: is a folder, expected a file path"):
        check_output_file(tmp_path, "--baseline")
    (tmp_path / "file").write_text("x")
    with pytest.raises(OutputError, match=r"file is a file, not a folder"):
        check_output_file(tmp_path / "file" / "b.json", "--baseline")
    with pytest.raises(OutputError, match=r"file: cannot create the folder \(File exists\)"):
        write_json_atomic(tmp_path / "file" / "b.json", {})
