"""predictions.csv and climbs.csv: writer, reader and column contract (DESIGN.md)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from vahead_cli.errors import ResultsError
from vahead_cli.prediction.predict import DrivePrediction
from vahead_cli.runfolder.predictions import read_predictions, read_scores, write_predictions

#: The header lines DESIGN.md names, verbatim.
PREDICTIONS_HEADER = (
    "t_s,target_id,horizon_s,predicted_speed_mps,predicted_speed_low_mps,predicted_speed_high_mps"
)
CLIMBS_HEADER = (
    "target_id,climb_start_m,climb_end_m,issued_t_s,predicted_min_speed_mps,predicted_min_at_m,"
    "actual_min_speed_mps,actual_min_at_m"
)


def sample_prediction(seed: int = 7) -> DrivePrediction:
    rng = np.random.default_rng(seed)
    n = 12
    v = rng.uniform(15, 25, n)
    preds = pd.DataFrame(
        {
            "t_s": np.repeat(np.arange(3.0), 4),
            "target_id": ["17"] * 8 + ["0042"] * 4,
            "horizon_s": np.tile([10.0, 30.0, 60.0, 120.0], 3),
            "predicted_speed_mps": v,
            "predicted_speed_low_mps": v - rng.uniform(0, 2, n),
            "predicted_speed_high_mps": v + rng.uniform(0, 2, n),
        }
    )
    preds.loc[11, ["predicted_speed_mps", "predicted_speed_low_mps"]] = np.nan
    climbs = pd.DataFrame(
        {
            "target_id": ["17", "0042"],
            "climb_start_m": [1200.0, 5300.0],
            "climb_end_m": [1900.0, 6100.5],
            "issued_t_s": [30.0, np.nan],
            "predicted_min_speed_mps": [16.25, np.nan],
            "predicted_min_at_m": [1750.0, np.nan],
            "actual_min_speed_mps": [16.0, 17.5],
            "actual_min_at_m": [1800.0, 6000.0],
        }
    )
    return DrivePrediction(predictions=preds, climbs=climbs)


def test_round_trip_keeps_values_ids_and_nan(tmp_path: Path) -> None:
    pred = sample_prediction()
    write_predictions(tmp_path, pred)
    back = read_predictions(tmp_path)
    for mine, theirs in ((pred.predictions, back.predictions), (pred.climbs, back.climbs)):
        assert list(theirs.columns) == list(mine.columns)
        assert theirs["target_id"].tolist() == mine["target_id"].tolist()  # "0042" stays text
        num = [c for c in mine.columns if c != "target_id"]
        np.testing.assert_allclose(
            theirs[num].to_numpy(float), mine[num].to_numpy(float), rtol=1e-9, equal_nan=True
        )


def test_header_is_the_designs(tmp_path: Path) -> None:
    write_predictions(tmp_path, sample_prediction())
    assert (tmp_path / "predictions.csv").read_text().splitlines()[0] == PREDICTIONS_HEADER
    assert (tmp_path / "climbs.csv").read_text().splitlines()[0] == CLIMBS_HEADER
    # NaN is an empty field, as in estimates.csv.
    assert (tmp_path / "climbs.csv").read_text().splitlines()[2].startswith("0042,5300,6100.5,,")


def test_writer_refuses_a_table_without_its_columns(tmp_path: Path) -> None:
    pred = sample_prediction()
    broken = DrivePrediction(
        predictions=pred.predictions.drop(columns="horizon_s"), climbs=pred.climbs
    )
    with pytest.raises(ResultsError, match="horizon_s"):
        write_predictions(tmp_path, broken)
    assert not (tmp_path / "predictions.csv").exists()


def test_reader_refuses_renamed_columns_and_missing_files(tmp_path: Path) -> None:
    with pytest.raises(ResultsError, match="no such file"):
        read_predictions(tmp_path)
    write_predictions(tmp_path, sample_prediction())
    path = tmp_path / "predictions.csv"
    text = path.read_text()
    path.write_text(text.replace("horizon_s", "horizon", 1))
    with pytest.raises(ResultsError, match="expected t_s"):
        read_predictions(tmp_path)
    path.write_text(text.replace("\n0,17,10,", "\n0,17,ten,", 1))
    with pytest.raises(ResultsError, match="not a number"):
        read_predictions(tmp_path)


SCORES_HEADER = "reference,predictor,horizon_s,samples,n,mae_mps,band_coverage,place_error_median_m"


def sample_scores() -> pd.DataFrame:
    return pd.DataFrame(
        {
            "reference": ["measured", "measured", "true", "measured"],
            "predictor": ["robust", "constant speed", "robust", "robust"],
            "horizon_s": [60.0, 60.0, 60.0, np.nan],
            "samples": ["climb", "climb", "all", "climb minimum"],
            "n": [120, 120, 900, 3],
            "mae_mps": [0.61, 3.05, 0.42, 0.8],
            "band_coverage": [0.9, np.nan, 0.88, np.nan],
            "place_error_median_m": [np.nan, np.nan, np.nan, 41.0],
        }
    )


def test_scores_round_trip_with_their_header(tmp_path: Path) -> None:
    scores = sample_scores()
    paths = write_predictions(tmp_path, sample_prediction(), scores)
    assert [p.name for p in paths] == ["predictions.csv", "climbs.csv", "prediction_scores.csv"]
    assert (tmp_path / "prediction_scores.csv").read_text().splitlines()[0] == SCORES_HEADER
    back = read_scores(tmp_path)
    assert back["predictor"].tolist() == scores["predictor"].tolist()
    np.testing.assert_allclose(back["mae_mps"], scores["mae_mps"])
    assert np.isnan(back.loc[3, "horizon_s"]) and back.loc[3, "place_error_median_m"] == 41.0


def test_scores_without_a_column_are_refused(tmp_path: Path) -> None:
    with pytest.raises(ResultsError, match="prediction scores table: missing columns n"):
        write_predictions(tmp_path, sample_prediction(), sample_scores().drop(columns="n"))
    write_predictions(tmp_path, sample_prediction())
    assert not (tmp_path / "prediction_scores.csv").exists()
    with pytest.raises(ResultsError, match=r"prediction_scores\.csv: no such file"):
        read_scores(tmp_path)
    sample_scores().rename(columns={"mae_mps": "mae_kmh"}).to_csv(
        tmp_path / "prediction_scores.csv", index=False
    )
    with pytest.raises(ResultsError, match=r"column\(s\) mae_mps missing"):
        read_scores(tmp_path)
