"""Error metrics of a run against ground truth: pure numerics on numpy and pandas.

Used by the report (error tables) and by ``vahead regress`` (the flat metric dict of
:func:`summary_metrics`). The inputs are the typed per-target records of ``results.json``
(:class:`~vahead_cli.runfolder.document.TargetRecord`), the truth
(:class:`~vahead_cli.runfolder.truth.TargetTruth` per target id) and the per-sample
``estimates.csv`` table, all read by :mod:`vahead_cli.runfolder`.

Definitions (also in ``docs/report.md``):

- error [%] = 100 · (estimated − true) / true; undefined (``None``) where either is unknown or
  the true value is 0. MAE = mean of |error| over the targets (or intervals) where it is defined.
- critical-grade error [pp] = estimated − true critical uphill grade, both in percent, where
  the truth file gives the target's ``critical_grade_pct``; else estimated − measured (the
  steepest grade climbed at 80 km/h so far, a lower bound of the true one). Each target says
  which (:attr:`TargetError.critical_grade_reference`).
- time to first estimate [s] = time of the first sample with an estimate minus the segment start.
- detector confusion: sample-wise over the samples that have a target (non-empty ``target_id``)
  and a known true state; tp = detected and true, fp = detected and not true, fn = not detected
  and true; precision = tp / (tp + fp), recall = tp / (tp + fn), ``None`` when the denominator
  is 0.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Final

import numpy as np
import numpy.typing as npt
import pandas as pd

from vahead_cli.arrays import FloatArray
from vahead_cli.runfolder.document import TargetRecord
from vahead_cli.runfolder.truth import TargetTruth, truth_for

#: The two situation detectors of the thesis: F_w = 0 (chapter 4) and F_w = F_w,max (chapter 5).
DETECTORS: Final = ("coasting", "full_power")


@dataclass(frozen=True, kw_only=True)
class TargetError:
    """Estimate, truth and error of one target."""

    target_id: str
    t_start_s: float
    t_end_s: float
    mass_kg_estimated: float | None
    mass_kg_true: float | None
    mass_error_pct: float | None
    max_power_w_estimated: float | None
    max_power_w_true: float | None
    max_power_error_pct: float | None
    critical_grade_pct_estimated: float | None
    critical_grade_pct_measured: float | None
    #: The truth file's critical uphill grade [%], when it gives one.
    critical_grade_pct_true: float | None
    #: What the critical-grade error is against: ``"true"``, ``"measured"`` or ``None``.
    critical_grade_reference: str | None
    critical_grade_error_pp: float | None
    time_to_first_mass_s: float | None
    time_to_first_power_s: float | None


@dataclass(frozen=True, kw_only=True)
class IntervalError:
    """The mass estimate of one coasting interval against the target's true mass."""

    target_id: str
    #: Position of the interval within its target (0 = first).
    index: int
    t_start_s: float
    t_end_s: float
    accepted: bool
    kappa_mean: float | None
    mass_kg_estimated: float | None
    mass_kg_true: float | None
    mass_error_pct: float | None


@dataclass(frozen=True, kw_only=True)
class Confusion:
    """Sample-wise confusion counts of one detector against the true state."""

    tp: int
    fp: int
    fn: int
    #: ``None`` when only tp/fp/fn are known (a score stated by validation.json).
    tn: int | None = None

    @property
    def samples(self) -> int | None:
        """Number of samples compared; ``None`` when tn is unknown."""
        return None if self.tn is None else self.tp + self.fp + self.fn + self.tn

    @property
    def precision(self) -> float | None:
        """tp / (tp + fp); ``None`` when nothing was detected."""
        return self.tp / (self.tp + self.fp) if self.tp + self.fp > 0 else None

    @property
    def recall(self) -> float | None:
        """tp / (tp + fn); ``None`` when the true state never occurred."""
        return self.tp / (self.tp + self.fn) if self.tp + self.fn > 0 else None


# --------------------------------------------------------------------------- metrics


def error_pct(estimated: float | None, true: float | None) -> float | None:
    """Relative error [%] = 100 · (estimated − true) / true; ``None`` if undefined.

    Parameters
    ----------
    estimated, true
        The two values in the same unit; ``None`` or NaN = unknown.
    """
    if estimated is None or true is None or not math.isfinite(estimated):
        return None
    if not math.isfinite(true) or true == 0.0:
        return None
    return 100.0 * (estimated - true) / true


def time_to_first_s(
    t_s: FloatArray, values: FloatArray, t_start_s: float, t_end_s: float
) -> float | None:
    """Time [s] from the segment start to the first finite value within the segment.

    Parameters
    ----------
    t_s
        Sample times [s].
    values
        The estimate per sample (NaN = not known yet).
    t_start_s, t_end_s
        Segment bounds [s], inclusive.
    """
    inside = (t_s >= t_start_s) & (t_s <= t_end_s) & np.isfinite(values)
    if not np.any(inside):
        return None
    return float(t_s[np.argmax(inside)] - t_start_s)


class _Samples:
    """estimates.csv as arrays, converted once for all targets."""

    def __init__(self, estimates: pd.DataFrame | None) -> None:
        self.frame = estimates
        self.ids = None if estimates is None else _ids(estimates)
        self.t_s = None if estimates is None else estimates["t_s"].to_numpy(dtype=np.float64)

    def time_to_first_s(self, target: TargetRecord, column: str) -> float | None:
        if self.frame is None or self.ids is None or self.t_s is None or column not in self.frame:
            return None
        mine = self.ids == target.target_id
        values = self.frame[column].to_numpy(dtype=np.float64)
        return time_to_first_s(self.t_s[mine], values[mine], target.t_start_s, target.t_end_s)


def target_errors(
    targets: Sequence[TargetRecord],
    truth: Mapping[str, TargetTruth],
    estimates: pd.DataFrame | None = None,
) -> list[TargetError]:
    """Estimate, truth and error of every target.

    Parameters
    ----------
    targets
        The targets of results.json.
    truth
        Target id (or ``"*"``) -> truth.
    estimates
        estimates.csv; used for the time to first estimate when results.json lacks it.

    Returns
    -------
    list of TargetError
        One per target, in the order given.
    """
    rows = []
    samples = _Samples(estimates)
    for target in targets:
        true = truth_for(truth, target.target_id)
        mass_true = None if true is None else true.mass_kg
        power_true = None if true is None else true.max_power_w
        est, meas = target.critical_grade_pct_estimated, target.critical_grade_pct_measured
        grade_true = None if true is None else true.critical_grade_pct
        reference, grade_error = grade_error_pp(est, meas, grade_true)
        ttf_mass = target.time_to_first_mass_s
        if ttf_mass is None:
            ttf_mass = samples.time_to_first_s(target, "mass_kg")
        ttf_power = target.time_to_first_power_s
        if ttf_power is None:
            ttf_power = samples.time_to_first_s(target, "max_power_w")
        rows.append(
            TargetError(
                target_id=target.target_id,
                t_start_s=target.t_start_s,
                t_end_s=target.t_end_s,
                **_mass_fields(target.mass_kg, mass_true),
                max_power_w_estimated=target.max_power_w,
                max_power_w_true=power_true,
                max_power_error_pct=error_pct(target.max_power_w, power_true),
                critical_grade_pct_estimated=est,
                critical_grade_pct_measured=meas,
                critical_grade_pct_true=grade_true,
                critical_grade_reference=reference,
                critical_grade_error_pp=grade_error,
                time_to_first_mass_s=ttf_mass,
                time_to_first_power_s=ttf_power,
            )
        )
    return rows


def grade_error_pp(
    estimated_pct: float | None, measured_pct: float | None, true_pct: float | None
) -> tuple[str | None, float | None]:
    """What a critical-grade error is against and the error [pp]: the true grade where known,
    else the measured one (a lower bound of the true grade); ``(None, None)`` without either
    or without an estimate."""
    if estimated_pct is None:
        return None, None
    if true_pct is not None and math.isfinite(true_pct):
        return "true", estimated_pct - true_pct
    if measured_pct is not None:
        return "measured", estimated_pct - measured_pct
    return None, None


def _mass_fields(estimated_kg: float | None, true_kg: float | None) -> dict[str, float | None]:
    """The mass columns of :class:`TargetError` and :class:`IntervalError`."""
    return {
        "mass_kg_estimated": estimated_kg,
        "mass_kg_true": true_kg,
        "mass_error_pct": error_pct(estimated_kg, true_kg),
    }


def interval_errors(
    targets: Sequence[TargetRecord], truth: Mapping[str, TargetTruth]
) -> list[IntervalError]:
    """The mass estimate of every coasting interval (accepted or not, grouped by target in
    the order given) against its target's true mass (``targets``, ``truth``: as
    :func:`target_errors`)."""
    rows = []
    for target in targets:
        true = truth_for(truth, target.target_id)
        mass_true = None if true is None else true.mass_kg
        for i, iv in enumerate(target.coasting_intervals):
            rows.append(
                IntervalError(
                    target_id=target.target_id,
                    index=i,
                    t_start_s=iv.t_start_s,
                    t_end_s=iv.t_end_s,
                    accepted=iv.accepted,
                    kappa_mean=iv.kappa_mean,
                    **_mass_fields(iv.mass_kg, mass_true),
                )
            )
    return rows


def detector_confusion(
    detected: npt.ArrayLike, true: npt.ArrayLike, valid: npt.ArrayLike | None = None
) -> Confusion:
    """Sample-wise confusion counts of a detector.

    Parameters
    ----------
    detected
        Detected state per sample (0/1 or bool).
    true
        True state per sample (0/1 or bool; NaN = unknown, such samples are not counted).
    valid
        Samples to count (e.g. those with a target); all when ``None``.

    Returns
    -------
    Confusion
        tp, fp, fn, tn over the valid samples with a known true state.
    """
    det = np.asarray(detected, dtype=np.float64)
    tru = np.asarray(true, dtype=np.float64)
    if det.shape != tru.shape:
        raise ValueError(f"detected has shape {det.shape}, true has {tru.shape}")
    use = np.isfinite(tru) & np.isfinite(det)
    if valid is not None:
        use &= np.asarray(valid, dtype=bool)
    d, t = det[use] > 0.5, tru[use] > 0.5
    return Confusion(
        tp=int(np.sum(d & t)),
        fp=int(np.sum(d & ~t)),
        fn=int(np.sum(~d & t)),
        tn=int(np.sum(~d & ~t)),
    )


def align_nearest(
    t_s: FloatArray, src_t_s: FloatArray, src_values: FloatArray, tolerance_s: float
) -> FloatArray:
    """Values of a sampled signal at times ``t_s``, by the nearest sample within a tolerance.

    Parameters
    ----------
    t_s
        Target times [s].
    src_t_s
        Source sample times [s], increasing.
    src_values
        Source values.
    tolerance_s
        Largest distance [s] to the nearest source sample; farther gives NaN.

    Returns
    -------
    ndarray
        One value per ``t_s`` (NaN where no source sample is near enough).
    """
    out = np.full(t_s.shape, np.nan)
    if src_t_s.size == 0:
        return out
    right = np.clip(np.searchsorted(src_t_s, t_s), 0, src_t_s.size - 1)
    left = np.clip(right - 1, 0, src_t_s.size - 1)
    take_left = np.abs(t_s - src_t_s[left]) <= np.abs(src_t_s[right] - t_s)
    nearest = np.where(take_left, left, right)
    close = np.abs(src_t_s[nearest] - t_s) <= tolerance_s
    out[close] = src_values[nearest[close]]
    return out


def truth_tolerance_s(src_t_s: FloatArray) -> float:
    """Tolerance [s] for :func:`align_nearest`: 1.5 sample steps of the source clock.

    1.5 steps: every target time lies within half a step of some sample on a regular clock; the
    margin admits jitter, while a dropout of two samples or more leaves the state unknown.
    """
    steps = np.diff(src_t_s)
    steps = steps[steps > 0]
    return 1.5 * float(np.median(steps)) if steps.size else 0.0


def _ids(frame: pd.DataFrame) -> npt.NDArray[np.object_]:
    if "target_id" not in frame:
        return np.full(len(frame), "", dtype=object)
    ids: npt.NDArray[np.object_] = (
        frame["target_id"].astype("string").fillna("").str.strip().to_numpy(dtype=object)
    )
    return ids


def detector_confusions(
    estimates: pd.DataFrame, truth_samples: pd.DataFrame | None = None, *, own: bool = False
) -> dict[str, Confusion]:
    """Confusion of the coasting and full-power detectors against the true states.

    The true state comes from estimates.csv's own-vehicle columns ``true_coasting`` /
    ``true_full_power`` (``vahead validate``) or else from truth_samples.csv, aligned onto the
    estimates' clock by the nearest sample (:func:`align_nearest`): its ``target_coasting`` /
    ``target_full_power``, or ``ego_coasting`` / ``ego_full_power`` when the estimated
    vehicle is the own one. Counted are samples with a target; where both files name a target
    id and they differ, the truth describes another vehicle and the sample is not counted
    (target runs only: the own vehicle is always the same one).

    Parameters
    ----------
    estimates
        estimates.csv (``t_s``, ``target_id``, ``coasting``, ``full_power``, ...).
    truth_samples
        truth_samples.csv, or ``None``.
    own
        True when the run estimated the own vehicle (``vahead validate``).

    Returns
    -------
    dict
        ``"coasting"`` / ``"full_power"`` -> Confusion, for each detector whose truth exists.
    """
    ids = _ids(estimates)
    has_target = ids != ""
    t_s = estimates["t_s"].to_numpy(dtype=np.float64)
    result = {}
    for name in DETECTORS:
        if name not in estimates:
            continue
        detected = estimates[name].to_numpy(dtype=np.float64)
        own_column = f"true_{name}"
        if own_column in estimates and estimates[own_column].notna().any():
            true = estimates[own_column].to_numpy(dtype=np.float64)
            result[name] = detector_confusion(detected, true, has_target)
            continue
        column = f"{'ego' if own else 'target'}_{name}"
        if truth_samples is None or column not in truth_samples:
            continue
        src_t = truth_samples["t_s"].to_numpy(dtype=np.float64)
        tol = truth_tolerance_s(src_t)
        true = align_nearest(t_s, src_t, truth_samples[column].to_numpy(dtype=np.float64), tol)
        valid = has_target
        if not own and "target_id" in truth_samples:
            src_ids = _ids(truth_samples)
            codes = align_nearest(t_s, src_t, np.arange(src_ids.size, dtype=np.float64), tol)
            # Index -1 picks the appended "" where no truth sample is near enough.
            picked = np.where(np.isfinite(codes), codes, -1.0).astype(np.int64)
            true_ids = np.append(src_ids, "")[picked]
            valid = has_target & ((true_ids == "") | (true_ids == ids))
        result[name] = detector_confusion(detected, true, valid)
    return result


def _mean(values: Sequence[float | None], *, absolute: bool = False) -> float | None:
    known = [abs(v) if absolute else v for v in values if v is not None]
    return float(np.mean(known)) if known else None


def _max_abs(values: Sequence[float | None]) -> float | None:
    known = [abs(v) for v in values if v is not None]
    return max(known) if known else None


def summary_metrics(
    targets: Sequence[TargetError],
    intervals: Sequence[IntervalError],
    confusions: Mapping[str, Confusion],
) -> dict[str, float | None]:
    """One flat dict of metric name -> value (``None`` = undefined), for tables and regress.

    Parameters
    ----------
    targets
        From :func:`target_errors`.
    intervals
        From :func:`interval_errors`.
    confusions
        From :func:`detector_confusions`.

    Returns
    -------
    dict
        Keys (always present): ``targets_total``, ``targets_with_truth``,
        ``targets_mass_estimated``, ``targets_power_estimated``, ``mass_error_pct_mae``,
        ``mass_error_pct_mean``, ``mass_error_pct_max_abs``, the same three for
        ``max_power_error_pct``, ``critical_grade_error_pp_mae``, ``critical_grade_error_pp_mean``,
        ``critical_grade_scored_true`` and ``critical_grade_scored_measured`` (how many
        targets' grade error is against the true and against the measured grade),
        ``time_to_first_mass_s_mean``, ``time_to_first_power_s_mean``, ``intervals_total``,
        ``intervals_accepted``, ``interval_mass_error_pct_mae`` (accepted intervals),
        ``interval_mass_error_pct_mae_all``, and per detector ``<name>_precision``,
        ``<name>_recall``, ``<name>_tp``, ``<name>_fp``, ``<name>_fn``.
    """
    mass = [t.mass_error_pct for t in targets]
    power = [t.max_power_error_pct for t in targets]
    grade = [t.critical_grade_error_pp for t in targets]
    accepted = [iv for iv in intervals if iv.accepted]
    metrics: dict[str, float | None] = {
        "targets_total": float(len(targets)),
        "targets_with_truth": float(
            sum(t.mass_kg_true is not None or t.max_power_w_true is not None for t in targets)
        ),
        "targets_mass_estimated": float(sum(t.mass_kg_estimated is not None for t in targets)),
        "targets_power_estimated": float(sum(t.max_power_w_estimated is not None for t in targets)),
        "mass_error_pct_mae": _mean(mass, absolute=True),
        "mass_error_pct_mean": _mean(mass),
        "mass_error_pct_max_abs": _max_abs(mass),
        "max_power_error_pct_mae": _mean(power, absolute=True),
        "max_power_error_pct_mean": _mean(power),
        "max_power_error_pct_max_abs": _max_abs(power),
        "critical_grade_error_pp_mae": _mean(grade, absolute=True),
        "critical_grade_error_pp_mean": _mean(grade),
        "critical_grade_scored_true": float(
            sum(t.critical_grade_reference == "true" for t in targets)
        ),
        "critical_grade_scored_measured": float(
            sum(t.critical_grade_reference == "measured" for t in targets)
        ),
        "time_to_first_mass_s_mean": _mean([t.time_to_first_mass_s for t in targets]),
        "time_to_first_power_s_mean": _mean([t.time_to_first_power_s for t in targets]),
        "intervals_total": float(len(intervals)),
        "intervals_accepted": float(len(accepted)),
        "interval_mass_error_pct_mae": _mean([iv.mass_error_pct for iv in accepted], absolute=True),
        "interval_mass_error_pct_mae_all": _mean(
            [iv.mass_error_pct for iv in intervals], absolute=True
        ),
    }
    for name in DETECTORS:
        conf = confusions.get(name)
        metrics[f"{name}_precision"] = None if conf is None else conf.precision
        metrics[f"{name}_recall"] = None if conf is None else conf.recall
        for count in ("tp", "fp", "fn"):
            metrics[f"{name}_{count}"] = None if conf is None else float(getattr(conf, count))
    return metrics
