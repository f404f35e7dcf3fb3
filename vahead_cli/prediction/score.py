"""Hindsight scoring of predictions: the log holds what the target did next.

The actual speed is the target's measured speed (its track speed from radar range rate and own
speed) at t + horizon, same target id; with a simulator's per-step truth the true target speed
too. A sample is a *climb sample* when the target, at t + horizon, is on one of the climbs of
climbs.csv for it. Baselines: constant speed (the speed at t held), and any other prediction
table (the same predictor fed the thesis method's estimates).
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import numpy.typing as npt
import pandas as pd

from vahead_cli.arrays import FloatArray
from vahead_cli.errors import VaheadError
from vahead_cli.estimation.types import DriveResult
from vahead_cli.prediction.predict import (
    PREDICTION_COLUMNS,
    DrivePrediction,
    target_positions_m,
    value_at,
)

#: m/s to km/h, for printed tables only (the issue's targets are in km/h).
KMH_PER_MPS = 3.6
#: Columns of :func:`error_table`.
ERROR_COLUMNS = ("predictor", "horizon_s", "samples", "n", "mae_mps", "band_coverage")
#: Columns of :func:`hindsight_scores` (DIR/prediction_scores.csv): :data:`ERROR_COLUMNS`
#: under the speed they are scored against, plus the climbs' median place error.
SCORE_COLUMNS = ("reference", *ERROR_COLUMNS, "place_error_median_m")
#: ``reference`` values: the log's measured target speed, a simulator's true target speed.
REFERENCES = {"measured": "actual_speed_mps", "true": "true_speed_mps"}
#: ``samples`` value of the minimum-speed rows (one per predictor; ``horizon_s`` empty).
CLIMB_MINIMUM = "climb minimum"
#: Name of the constant-speed baseline row.
CONSTANT_SPEED = "constant speed"


def _track_lookup(
    result: DriveResult,
) -> dict[str, list[tuple[FloatArray, FloatArray, FloatArray]]]:
    """Per target id: (t, measured speed, position) of each of its segments."""
    pos = target_positions_m(result)
    out: dict[str, list[tuple[FloatArray, FloatArray, FloatArray]]] = {}
    for res in result.tracks:
        tr = res.track
        speed = np.where(tr.valid, tr.speed_mps, np.nan)
        out.setdefault(tr.target_id, []).append((tr.t_s, speed, pos[tr.start : tr.stop]))
    return out


def hindsight_samples(
    predictions: pd.DataFrame,
    climbs: pd.DataFrame,
    result: DriveResult,
    truth_samples: pd.DataFrame | None = None,
) -> pd.DataFrame:
    """The prediction rows with what happened: start, actual and true speed, climb flag.

    Columns added: ``start_speed_mps`` (measured at t), ``actual_speed_mps`` (measured at
    t + horizon), ``true_speed_mps`` (truth at t + horizon where the truth's target is this
    id and a truck; NaN without truth), ``on_climb`` (bool).

    Raises
    ------
    VaheadError
        A table lacks a column of its contract.
    """
    missing = [c for c in PREDICTION_COLUMNS if c not in predictions.columns]
    if missing:
        raise VaheadError(f"predictions table: missing columns {', '.join(missing)}")
    out = predictions.copy()
    t = out["t_s"].to_numpy(dtype=np.float64)
    at = t + out["horizon_s"].to_numpy(dtype=np.float64)
    ids = out["target_id"].astype(str).to_numpy(dtype=object)
    start = np.full(t.size, np.nan)
    actual = np.full(t.size, np.nan)
    where = np.full(t.size, np.nan)
    for tid, segments in _track_lookup(result).items():
        rows = ids == tid
        if not rows.any():
            continue
        for seg_t, speed, pos in segments:
            start[rows] = np.fmax(start[rows], value_at(seg_t, speed, t[rows]))
            actual[rows] = np.fmax(actual[rows], value_at(seg_t, speed, at[rows]))
            where[rows] = np.fmax(where[rows], value_at(seg_t, pos, at[rows]))
    on_climb = np.zeros(t.size, dtype=bool)
    for row in climbs.itertuples(index=False):
        rows = ids == str(row.target_id)
        with np.errstate(invalid="ignore"):
            on_climb |= rows & (where >= row.climb_start_m) & (where <= row.climb_end_m)
    out["start_speed_mps"] = start
    out["actual_speed_mps"] = actual
    out["true_speed_mps"] = _true_speed(truth_samples, ids, at)
    out["on_climb"] = on_climb
    return out


#: The per-sample truth columns the true-speed scores need (a simulator's truth has them;
#: DESIGN.md's truth samples need only the detector states, so they are optional).
TRUE_SPEED_COLUMNS: tuple[str, ...] = ("t_s", "target_id", "target_is_truck", "target_speed_mps")


def with_true_speed(truth: pd.DataFrame | None) -> pd.DataFrame | None:
    """``truth`` if it carries the true target speed (:data:`TRUE_SPEED_COLUMNS`), else None:
    a truth file without it is scored against the measured speed only."""
    if truth is None or any(c not in truth.columns for c in TRUE_SPEED_COLUMNS):
        return None
    return truth


def _true_speed(
    truth: pd.DataFrame | None, ids: npt.NDArray[np.object_], at: FloatArray
) -> FloatArray:
    """True target speed at ``at`` where the truth's radar id is the row's and a truck."""
    if truth is None:
        return np.full(at.size, np.nan)
    tt = truth["t_s"].to_numpy(dtype=np.float64)
    k = np.clip(np.searchsorted(tt, at - 1e-6), 0, tt.size - 1)
    truth_ids = truth["target_id"].astype(str).to_numpy()
    same = (truth_ids[k] == ids) & (truth["target_is_truck"].to_numpy()[k] == 1)
    inside = at <= tt[-1] + 1e-6
    speed = truth["target_speed_mps"].to_numpy(dtype=np.float64)[k]
    return np.where(same & inside, speed, np.nan)


def error_table(
    samples: Mapping[str, pd.DataFrame], reference: str = "actual_speed_mps"
) -> pd.DataFrame:
    """MAE [m/s] by predictor, horizon and sample set (all / climb) against ``reference``.

    ``samples``: predictor name -> :func:`hindsight_samples` output. A ``constant speed`` row
    is added from the first predictor's start speeds. Band coverage is the share of samples
    whose reference lies within [low, high].
    """
    rows = []
    named = dict(samples)
    first = next(iter(named.values()), None)
    if first is not None:
        const = first.copy()
        const["predicted_speed_mps"] = const["start_speed_mps"]
        const["predicted_speed_low_mps"] = np.nan
        const["predicted_speed_high_mps"] = np.nan
        named[CONSTANT_SPEED] = const
    for name, df in named.items():
        ref = df[reference].to_numpy(dtype=np.float64)
        err = np.abs(df["predicted_speed_mps"].to_numpy(dtype=np.float64) - ref)
        inside = (df["predicted_speed_low_mps"].to_numpy() <= ref) & (
            ref <= df["predicted_speed_high_mps"].to_numpy()
        )
        for horizon in sorted(df["horizon_s"].unique()):
            at_h = df["horizon_s"].to_numpy() == horizon
            for subset, mask in (("all", at_h), ("climb", at_h & df["on_climb"].to_numpy())):
                ok = mask & np.isfinite(err)
                has_band = np.isfinite(df["predicted_speed_low_mps"].to_numpy()[ok])
                rows.append(
                    {
                        "predictor": name,
                        "horizon_s": float(horizon),
                        "samples": subset,
                        "n": int(ok.sum()),
                        "mae_mps": float(err[ok].mean()) if ok.any() else np.nan,
                        "band_coverage": (
                            float(inside[ok].mean()) if ok.any() and has_band.all() else np.nan
                        ),
                    }
                )
    return pd.DataFrame(rows, columns=list(ERROR_COLUMNS))


def climb_errors(climbs: pd.DataFrame) -> dict[str, float]:
    """Climb minimum-speed MAE [m/s] and median |place error| [m] over climbs with both."""
    pred = climbs["predicted_min_speed_mps"].to_numpy(dtype=np.float64)
    act = climbs["actual_min_speed_mps"].to_numpy(dtype=np.float64)
    ok = np.isfinite(pred) & np.isfinite(act)
    place = np.abs(
        climbs["predicted_min_at_m"].to_numpy(dtype=np.float64)
        - climbs["actual_min_at_m"].to_numpy(dtype=np.float64)
    )
    return {
        "climbs": float(ok.sum()),
        "min_speed_mae_mps": float(np.abs(pred - act)[ok].mean()) if ok.any() else np.nan,
        "place_median_m": float(np.median(place[ok])) if ok.any() else np.nan,
    }


def hindsight_scores(
    result: DriveResult,
    prediction: DrivePrediction,
    *,
    name: str = "vahead",
    thesis: tuple[DriveResult, DrivePrediction] | None = None,
    truth_samples: pd.DataFrame | None = None,
) -> pd.DataFrame:
    """The prediction scores of one drive, in hindsight (DIR/prediction_scores.csv).

    Parameters
    ----------
    result, prediction
        The analysed drive and its :func:`~vahead_cli.prediction.predict_drive` output.
    name
        The predictor's name in the table (the method that fed it).
    thesis
        The thesis method's result of the same frame and its prediction: the baseline of
        the same predictor fed the thesis method's estimates (None: no such rows).
    truth_samples
        A simulator's per-step truth (truth_samples.csv): adds the rows scored against the
        true target speed where it has :data:`TRUE_SPEED_COLUMNS` (else it is ignored).

    Returns
    -------
    pandas.DataFrame
        :data:`SCORE_COLUMNS`: per ``reference`` ("measured"; "true" with truth), predictor
        (``name``, "thesis", "constant speed"), horizon and sample set ("all", "climb")
        the :func:`error_table` row; then per predictor one "climb minimum" row (reference
        "measured": climbs.csv's actual minimum) with the minimum-speed MAE in ``mae_mps``,
        the climbs scored in ``n`` and the median place error. Climb samples are those of
        ``prediction``'s climbs for every predictor (the same road).
    """
    truth_samples = with_true_speed(truth_samples)
    samples = {
        name: hindsight_samples(prediction.predictions, prediction.climbs, result, truth_samples)
    }
    climbs = {name: prediction.climbs}
    if thesis is not None:
        t_result, t_pred = thesis
        samples["thesis"] = hindsight_samples(
            t_pred.predictions, prediction.climbs, t_result, truth_samples
        )
        climbs["thesis"] = t_pred.climbs
    parts = []
    for reference, column in REFERENCES.items():
        if reference == "true" and truth_samples is None:
            continue
        parts.append(error_table(samples, column).assign(reference=reference))
    minimum = []
    for predictor, table in climbs.items():
        errors = climb_errors(table)
        minimum.append(
            {
                "reference": "measured",
                "predictor": predictor,
                "horizon_s": np.nan,
                "samples": CLIMB_MINIMUM,
                "n": int(errors["climbs"]),
                "mae_mps": errors["min_speed_mae_mps"],
                "band_coverage": np.nan,
                "place_error_median_m": errors["place_median_m"],
            }
        )
    parts.append(pd.DataFrame(minimum))
    table = pd.concat(parts, ignore_index=True).reindex(columns=list(SCORE_COLUMNS))
    floats = ("horizon_s", "mae_mps", "band_coverage", "place_error_median_m")
    return table.astype({**{c: np.float64 for c in floats}, "n": np.int64})
