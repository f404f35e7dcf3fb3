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

from vahead_cli import results
from vahead_cli.methods import get_estimator
from vahead_cli.pipeline import DriveResult, analyze_frame
from vahead_cli.readers import read_drive
from vahead_cli.results import SCHEMA, write_csv_atomic, write_results, write_run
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
    with pytest.raises(OSError, match="disk full"):
        write_csv_atomic(path, frame)
    assert path.read_text() == "t_s,x\n0,0.3333333333\n0.05,\n"
    assert [p.name for p in tmp_path.iterdir()] == ["t.csv"]
