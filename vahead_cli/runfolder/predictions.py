"""DIR/predictions.csv and DIR/climbs.csv: the one writer and reader of both formats.

Columns (DESIGN.md, never renamed): predictions.csv ``t_s, target_id, horizon_s,
predicted_speed_mps, predicted_speed_low_mps, predicted_speed_high_mps``; climbs.csv
``target_id, climb_start_m, climb_end_m, issued_t_s, predicted_min_speed_mps,
predicted_min_at_m, actual_min_speed_mps, actual_min_at_m``. Floats as ``%.10g``, NaN as an
empty field (the writer of estimates.csv), written atomically.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from vahead_cli.errors import ResultsError
from vahead_cli.prediction.predict import CLIMB_COLUMNS, PREDICTION_COLUMNS, DrivePrediction
from vahead_cli.runfolder.files import make_run_dir, write_csv_atomic

PREDICTIONS_FILE = "predictions.csv"
CLIMBS_FILE = "climbs.csv"


def _contract(table: pd.DataFrame, columns: tuple[str, ...], label: str) -> pd.DataFrame:
    missing = [c for c in columns if c not in table.columns]
    if missing:
        raise ResultsError(
            f"{label}: missing columns {', '.join(missing)}; expected {', '.join(columns)}"
        )
    out = table.loc[:, list(columns)].copy()
    out["target_id"] = out["target_id"].astype(str)
    for c in columns:
        if c != "target_id":
            out[c] = pd.to_numeric(out[c], errors="raise").astype(np.float64)
    return out


def write_predictions(out_dir: Path, prediction: DrivePrediction) -> tuple[Path, Path]:
    """Write predictions.csv and climbs.csv into ``out_dir``; returns their paths.

    Raises
    ------
    ResultsError
        A table lacks a column of its contract.
    OutputError
        A file cannot be written.
    """
    preds = _contract(prediction.predictions, PREDICTION_COLUMNS, "predictions table")
    climbs = _contract(prediction.climbs, CLIMB_COLUMNS, "climbs table")
    make_run_dir(out_dir)
    p_path, c_path = out_dir / PREDICTIONS_FILE, out_dir / CLIMBS_FILE
    write_csv_atomic(p_path, preds)
    write_csv_atomic(c_path, climbs)
    return p_path, c_path


def _read(path: Path, columns: tuple[str, ...]) -> pd.DataFrame:
    try:
        table = pd.read_csv(path, dtype={"target_id": str}, keep_default_na=True)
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
