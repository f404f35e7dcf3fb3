"""results.json and estimates.csv of a simulated drive: the file pandas would write, the
in-memory table that reads the same as the file, and the typed document that reads back as
written."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from vahead_cli.errors import ResultsError
from vahead_cli.estimation.methods import get_estimator
from vahead_cli.estimation.pipeline import analyze_frame
from vahead_cli.estimation.types import DriveResult
from vahead_cli.readers import read_drive
from vahead_cli.runfolder.document import ResultsDocument
from vahead_cli.runfolder.files import json_text
from vahead_cli.runfolder.results import read_results, write_results_json, write_run
from vahead_cli.runfolder.schemas import RESULTS_SCHEMA
from vahead_cli.runfolder.truth import load_truth
from vahead_cli.simulate import load_scenario, simulate, write_drive


@pytest.fixture(scope="module")
def simulated(tmp_path_factory: pytest.TempPathFactory) -> tuple[DriveResult, Path]:
    folder = tmp_path_factory.mktemp("sim")
    written = write_drive(simulate(load_scenario("short"), seed=3), folder / "d.mcap")
    assert written.truth_json is not None
    frame = read_drive([written.path])
    return analyze_frame(frame, estimator=get_estimator("robust")), written.truth_json


@pytest.fixture(scope="module")
def drive_result(simulated: tuple[DriveResult, Path]) -> DriveResult:
    return simulated[0]


def test_estimates_csv_is_what_pandas_writes(drive_result: DriveResult, tmp_path: Path) -> None:
    run = write_run(tmp_path, drive_result, method="robust")
    table = drive_result.estimates_table()
    text = (tmp_path / "estimates.csv").read_bytes()
    assert text == table.to_csv(index=False, float_format="%.10g").encode("utf-8")
    assert np.isfinite(table["kappa"]).sum() > 100  # the drive has estimated samples
    assert json.loads((tmp_path / "results.json").read_text()) == run.document.to_json()


def test_the_table_as_written_reads_as_the_file(drive_result: DriveResult, tmp_path: Path) -> None:
    run = write_run(tmp_path, drive_result, method="robust")
    back = pd.read_csv(tmp_path / "estimates.csv", dtype={"target_id": "string"})
    assert list(run.estimates.columns) == list(back.columns)
    for name in back.columns:
        if run.estimates[name].dtype == np.float64:
            np.testing.assert_array_equal(run.estimates[name], back[name], err_msg=name)
    # rounded to ten digits, not the full doubles
    kappa = drive_result.estimates_table()["kappa"].to_numpy()
    assert not np.array_equal(run.estimates["kappa"].to_numpy(), kappa, equal_nan=True)
    np.testing.assert_allclose(run.estimates["kappa"], kappa, rtol=1e-9)


def test_results_json_of_a_simulated_drive_reads_back_as_the_typed_document(
    simulated: tuple[DriveResult, Path], tmp_path: Path
) -> None:
    result, truth_path = simulated
    truth = load_truth(truth_path)
    run = write_run(tmp_path, result, method="robust", truth=truth)
    back = read_results(tmp_path / "results.json")
    assert back == run.document
    assert (tmp_path / "results.json").read_text() == json_text(back.to_json())
    assert [t.target_id for t in back.targets] == [r.track.target_id for r in result.tracks]
    for target, res in zip(back.targets, result.tracks, strict=True):
        assert target.method == "robust" and "c_air" in target.method_keys
        assert target.t_start_s == res.track.t_s[0] and target.t_end_s == res.track.t_s[-1]
        measured = res.samples["critical_grade_pct_measured"]
        finite = measured[np.isfinite(measured)]
        assert target.critical_grade.measured == (finite[-1] if finite.size else None)
    assert back.truth is not None and back.truth.to_json() == json.loads(truth_path.read_text())
    assert set(back.truth.targets) <= {t.target_id for t in back.targets}
    assert back.to_json()["schema"] == RESULTS_SCHEMA and back.duration_s == pytest.approx(
        float(result.frame.t_s[-1] - result.frame.t_s[0])
    )


def test_the_thesis_method_writes_no_method_keys(drive_result: DriveResult, tmp_path: Path) -> None:
    thesis = analyze_frame(drive_result.frame)
    run = write_run(tmp_path, thesis, method="thesis")
    written = json.loads((tmp_path / "results.json").read_text())
    assert [list(t)[-1] for t in written["targets"]] == ["full_power_intervals"] * len(
        thesis.tracks
    )
    assert all(t.method is None and not t.method_keys for t in run.document.targets)


def test_a_results_file_that_is_not_json_or_holds_nan_is_refused(tmp_path: Path) -> None:
    doc = ResultsDocument(input=("x.mcap",), vahead_version="0", method="thesis", detector=None,
                          subject="targets")  # fmt: skip
    path = tmp_path / "results.json"
    write_results_json(path, doc)
    assert read_results(path) == doc
    path.write_text(path.read_text().replace('"detector": null', '"detector": NaN'))
    with pytest.raises(ResultsError, match=r"results\.json: NaN is not JSON"):
        read_results(path)
    path.write_text("[1, ")
    with pytest.raises(ResultsError, match="not valid JSON at line 1"):
        read_results(path)
    with pytest.raises(ResultsError, match="not found; a run folder holds"):
        read_results(tmp_path / "none.json")
