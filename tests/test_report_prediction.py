"""The prediction in the report and on the console (vahead_cli.report.prediction).

End to end on a bundled simulated drive with its truth (``vahead analyze --truth``): the run
folder's prediction_scores.csv, the console block and report.html's section; and the climb
figure drawn from hand-written predictions.csv and climbs.csv.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

from test_report import default_truth, write_run
from test_report_figures import _lines, _outside, _renderer
from vahead_cli.cli.main import cli
from vahead_cli.errors import ResultsError
from vahead_cli.prediction.predict import PREDICTION_COLUMNS
from vahead_cli.prediction.score import SCORE_COLUMNS
from vahead_cli.report import load_run, read_extras
from vahead_cli.report.load import RunData
from vahead_cli.report.prediction import (
    MAX_CLIMB_FIGURES,
    climb_figure,
    climb_figures,
    score_lines,
)
from vahead_cli.runfolder.predictions import read_predictions, read_scores

SAMPLES = Path(__file__).resolve().parents[1] / "sample_logs"
LOG = SAMPLES / "truck_b.mcap"
TRUTH = SAMPLES / "truck_b.truth.json"


@pytest.fixture(scope="module")
def analysed(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, str]:
    """``vahead analyze`` of truck_b with its truth file: the run folder and what it printed."""
    out = tmp_path_factory.mktemp("pred") / "run"
    result = CliRunner().invoke(
        cli, ["analyze", str(LOG), "--truth", str(TRUTH), "--out", str(out)]
    )
    assert result.exit_code == 0, result.output
    return out, result.output


def test_scores_file_has_both_references_and_the_baselines(analysed: tuple[Path, str]) -> None:
    scores = read_scores(analysed[0])
    assert tuple(scores.columns) == SCORE_COLUMNS
    assert set(scores["reference"]) == {"measured", "true"}
    assert set(scores["predictor"]) == {"robust", "thesis", "constant speed"}
    rows = scores[scores["samples"] != "climb minimum"]
    assert set(rows["horizon_s"]) == {10.0, 30.0, 60.0, 120.0}
    assert scores[scores["samples"] == "climb minimum"]["horizon_s"].isna().all()


def test_true_and_measured_scores_agree_within_the_radar_noise(
    analysed: tuple[Path, str],
) -> None:
    scores = read_scores(analysed[0])
    at = scores.set_index(["reference", "predictor", "horizon_s", "samples"])
    # Predictions start once P/m is known, i.e. once the truck has lost speed on a climb:
    # on truck_b that is late in the log, leaving ≥ 50 whole seconds at 10 and 30 s, ≈ 30 at
    # 60 s and none at 120 s (the log ends first).
    for h in (10.0, 30.0):
        measured = at.loc[("measured", "robust", h, "all")]
        true = at.loc[("true", "robust", h, "all")]
        assert measured["n"] > 40 and true["n"] > 40
        # The truth is the same truck's speed: the radar's speed error (σ ≈ 0.1 m/s) and a
        # few samples without truth are all that differ.
        assert abs(measured["mae_mps"] - true["mae_mps"]) < 0.15
    assert at.loc[("true", "robust", 60.0, "all"), "n"] > 20
    # 10 s ahead the truck is where its speed and the road put it: within ≈ 1 km/h.
    assert at.loc[("true", "robust", 10.0, "all"), "mae_mps"] < 0.5


def test_console_prints_the_block_after_the_summary(analysed: tuple[Path, str]) -> None:
    out, printed = analysed
    lines = printed.splitlines()
    first = next(i for i, ln in enumerate(lines) if ln.startswith("prediction of the truck"))
    assert any(ln.startswith("17 ") for ln in lines[:first])
    assert lines[-1].startswith("results in")
    assert "against the true target speed" in printed
    scores = read_scores(out)
    robust = scores[
        (scores["reference"] == "measured")
        & (scores["predictor"] == "robust")
        & (scores["horizon_s"] == 60.0)
    ].set_index("samples")
    cell = f"{3.6 * robust.loc['all', 'mae_mps']:.1f} / {3.6 * robust.loc['climb', 'mae_mps']:.1f}"
    assert any(ln.startswith("robust ") and cell in ln for ln in lines[first:])


def test_report_puts_the_table_before_the_climb_figures(analysed: tuple[Path, str]) -> None:
    out = analysed[0]
    page = (out / "report.html").read_text(encoding="utf-8")
    section = page.index('<section id="prediction">')
    assert page.index("<h2>Figures</h2>") > section
    table = page.index("MAE against the measured target speed", section)
    assert page.index("MAE against the true target speed", section) > table
    issued = read_predictions(out).climbs["issued_t_s"].notna().sum()
    figures = re.findall(r'<figure id="fig-climb_\d+_[^"]*"', page)
    assert len(figures) == min(int(issued), MAX_CLIMB_FIGURES)
    if figures:
        assert page.index(figures[0]) > table
    assert len(list((out / "figures").glob("climb_*.png"))) == len(figures)


def test_no_scores_no_block() -> None:
    assert score_lines(None) == []
    assert score_lines(pd.DataFrame(columns=list(SCORE_COLUMNS))) == []


def _prediction_tables() -> tuple[pd.DataFrame, pd.DataFrame]:
    """A hand-written predictions.csv and climbs.csv (columns of docs/DESIGN.md)."""
    rows = []
    for issued in (100.0, 400.0):
        tid = "17" if issued < 340 else "23"
        for t in np.arange(issued - 60.0, issued + 61.0):
            for horizon in (10, 30, 60, 120):
                speed = 22.0 - 0.02 * horizon
                rows.append([t, tid, horizon, speed, speed - 1.5, speed + 40.0])
    predictions = pd.DataFrame(rows, columns=list(PREDICTION_COLUMNS))
    climbs = pd.DataFrame(
        {
            "target_id": ["17", "23", "23"],
            "climb_start_m": [2500.0, 9000.0, 12000.0],
            "climb_end_m": [3400.0, 9800.0, 12500.0],
            "issued_t_s": [100.0, 400.0, np.nan],
            "predicted_min_speed_mps": [19.6, 19.6, np.nan],
            "predicted_min_at_m": [3300.0, 9700.0, np.nan],
            "actual_min_speed_mps": [20.1, np.nan, 18.0],
            "actual_min_at_m": [3350.0, np.nan, 12400.0],
        }
    )
    return predictions, climbs


def _loaded(run_dir: Path) -> tuple[RunData, pd.DataFrame, pd.DataFrame]:
    predictions, climbs = _prediction_tables()
    predictions.to_csv(run_dir / "predictions.csv", index=False)
    climbs.to_csv(run_dir / "climbs.csv", index=False)
    return load_run(run_dir), predictions, climbs


def test_one_figure_per_predicted_climb(tmp_path: Path) -> None:
    run_dir = write_run(tmp_path / "run", truth=default_truth())
    run, _, climbs = _loaded(run_dir)
    specs = climb_figures(run, read_extras(run_dir))
    # The climb without an issued prediction has no figure.
    assert [s.name for s in specs] == ["climb_1_17", "climb_2_23"]
    for spec, (_, climb) in zip(specs, climbs.iloc[:2].iterrows(), strict=True):
        (ax,) = spec.figure.axes
        (line,) = _lines(ax, "predicted at the issue time")
        assert np.asarray(line.get_xdata(), dtype=float).tolist() == [10, 30, 60, 120]
        (sixty,) = _lines(ax, "predicted 60 s before")
        # Each 60 s prediction is drawn at the time it predicts, inside the window.
        x = np.asarray(sixty.get_xdata(), dtype=float)
        np.testing.assert_array_equal(x, np.arange(0.0, 121.0))
        low, high = ax.get_ylim()
        # Zero-based, sized by the speeds, not by the 40 m/s-wide band.
        assert low == 0.0 and 22.0 * 3.6 < high < 60.0 * 3.6
        assert float(climb["predicted_min_speed_mps"]) * 3.6 < high
        assert _outside(ax, _renderer(spec.figure)) == []


def test_climb_figure_draws_into_given_axes(tmp_path: Path) -> None:
    from matplotlib.figure import Figure

    run, predictions, climbs = _loaded(write_run(tmp_path / "run"))
    fig = Figure()
    ax = fig.add_subplot()
    assert climb_figure(run, climbs.iloc[0], predictions, ax=ax) is fig
    assert _lines(ax, "measured speed")


def test_prediction_file_without_a_column_is_one_clear_error(tmp_path: Path) -> None:
    run_dir = write_run(tmp_path / "run")
    predictions, climbs = _prediction_tables()
    predictions.to_csv(run_dir / "predictions.csv", index=False)
    climbs.drop(columns="issued_t_s").to_csv(run_dir / "climbs.csv", index=False)
    with pytest.raises(ResultsError, match=r"climbs.csv: column\(s\) issued_t_s missing"):
        read_extras(run_dir)
