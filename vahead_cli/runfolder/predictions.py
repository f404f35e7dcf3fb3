"""DIR/predictions.csv, DIR/climbs.csv and DIR/prediction_scores.csv: the one writer and
reader of these formats.

Columns (DESIGN.md, never renamed): predictions.csv ``t_s, target_id, horizon_s,
predicted_speed_mps, predicted_speed_low_mps, predicted_speed_high_mps``; climbs.csv
``target_id, climb_start_m, climb_end_m, issued_t_s, predicted_min_speed_mps,
predicted_min_at_m, actual_min_speed_mps, actual_min_at_m``; prediction_scores.csv (the
hindsight scores, docs/prediction.md) ``reference, predictor, horizon_s, samples, n, mae_mps,
band_coverage, place_error_median_m``. Floats as ``%.10g``, NaN as an empty field (the writer
of estimates.csv), written atomically.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from vahead_cli.errors import ResultsError
from vahead_cli.prediction.predict import CLIMB_COLUMNS, PREDICTION_COLUMNS, DrivePrediction
from vahead_cli.prediction.score import SCORE_COLUMNS
from vahead_cli.runfolder.files import make_run_dir, write_csv_atomic

PREDICTIONS_FILE = "predictions.csv"
CLIMBS_FILE = "climbs.csv"
SCORES_FILE = "prediction_scores.csv"
#: The text columns of the three tables; every other column is a float.
TEXT_COLUMNS = ("target_id", "reference", "predictor", "samples")


def _contract(table: pd.DataFrame, columns: tuple[str, ...], label: str) -> pd.DataFrame:
    missing = [c for c in columns if c not in table.columns]
    if missing:
        raise ResultsError(
            f"{label}: missing columns {', '.join(missing)}; expected {', '.join(columns)}"
        )
    out = table.loc[:, list(columns)].copy()
    for c in columns:
        if c in TEXT_COLUMNS:
            out[c] = out[c].astype(str)
        else:
            out[c] = pd.to_numeric(out[c], errors="raise").astype(np.float64)
    return out


def write_predictions(
    out_dir: Path, prediction: DrivePrediction, scores: pd.DataFrame | None = None
) -> tuple[Path, ...]:
    """Write predictions.csv and climbs.csv (and prediction_scores.csv) into ``out_dir``.

    ``scores``: :func:`vahead_cli.prediction.score.hindsight_scores` of the prediction.
    Returns the paths written.

    Raises
    ------
    ResultsError
        A table lacks a column of its contract.
    OutputError
        A file cannot be written.
    """
    tables = {
        PREDICTIONS_FILE: _contract(
            prediction.predictions, PREDICTION_COLUMNS, "predictions table"
        ),
        CLIMBS_FILE: _contract(prediction.climbs, CLIMB_COLUMNS, "climbs table"),
    }
    if scores is not None:
        tables[SCORES_FILE] = _contract(scores, SCORE_COLUMNS, "prediction scores table")
    make_run_dir(out_dir)
    for name, table in tables.items():
        write_csv_atomic(out_dir / name, table)
    return tuple(out_dir / name for name in tables)


def _read(path: Path, columns: tuple[str, ...]) -> pd.DataFrame:
    try:
        text = {c: str for c in columns if c in TEXT_COLUMNS}
        table = pd.read_csv(path, dtype=text, keep_default_na=True)
    except FileNotFoundError as err:
        raise ResultsError(f"{path}: no such file") from err
    except (OSError, ValueError, pd.errors.ParserError) as err:
        raise ResultsError(f"{path}: cannot be read as CSV ({err})") from err
    missing = [c for c in columns if c not in table.columns]
    if missing or list(table.columns) != list(columns):
        what = f"column(s) {', '.join(missing)} missing" if missing else "columns in another order"
        raise ResultsError(
            f"{path}: {what}; has {', '.join(map(str, table.columns))}, "
            f"expected {', '.join(columns)}"
        )
    try:
        return _contract(table, columns, str(path))
    except ValueError as err:
        raise ResultsError(f"{path}: a value is not a number ({err})") from err


def read_predictions(run_dir: Path) -> DrivePrediction:
    """predictions.csv and climbs.csv of a run folder.

    Raises
    ------
    ResultsError
        A file is missing, unreadable or its columns differ from the contract.
    """
    return DrivePrediction(
        predictions=_read(run_dir / PREDICTIONS_FILE, PREDICTION_COLUMNS),
        climbs=_read(run_dir / CLIMBS_FILE, CLIMB_COLUMNS),
    )


def read_scores(run_dir: Path) -> pd.DataFrame:
    """prediction_scores.csv of a run folder (:data:`~vahead_cli.prediction.score.SCORE_COLUMNS`).

    Raises
    ------
    ResultsError
        The file is missing, unreadable or its columns differ from the contract.
    """
    return _read(run_dir / SCORES_FILE, SCORE_COLUMNS)
