"""Situation detectors: no internal force (coasting), full engine power, a held climb.

Coasting (thesis section 4.1, figure 4.3): a candidate while the target grade is below −0.9 %,
the acceleration above −0.35 m/s², the speed above 50 km/h, the filtered κ within the plausible
band −5e-4 < κ̂ < −5e-5 and κ̂ constant (κ̂̇ ≈ 0). Full power (section 5.1, figure 5.1): the
detector runs while the target grade is above 0.4 % and the speed above 70 km/h.

The gates are functions of plain scalars (thresholds from the settings of
:mod:`vahead_cli.estimation.types`, which explain them), compiled like the thesis kernel that
calls them per sample; written with ``&`` and comparisons only, they take arrays too (the
robust method and the Slettengren baseline). NaN fails every comparison.
"""

from __future__ import annotations

import math
from typing import Any, overload

import numpy as np

from vahead_cli.arrays import BoolArray, FloatArray
from vahead_cli.physics import jit


def intervals(mask: BoolArray, min_samples: int = 1) -> list[tuple[int, int]]:
    """[start, stop) index pairs of the runs of True in ``mask`` at least ``min_samples`` long."""
    m = np.asarray(mask, dtype=np.int8)
    edges = np.diff(np.concatenate([[0], m, [0]]))
    starts = np.flatnonzero(edges == 1)
    stops = np.flatnonzero(edges == -1)
    keep = (stops - starts) >= max(min_samples, 1)
    return list(zip(starts[keep].tolist(), stops[keep].tolist(), strict=True))


@overload
def coasting_situation(
    speed_mps: float,
    accel_mps2: float,
    grade_pct: float,
    valid: bool,
    max_grade_pct: float,
    min_accel_mps2: float,
    min_speed_mps: float,
) -> bool: ...
@overload
def coasting_situation(
    speed_mps: FloatArray,
    accel_mps2: FloatArray,
    grade_pct: FloatArray,
    valid: BoolArray,
    max_grade_pct: float,
    min_accel_mps2: float,
    min_speed_mps: float,
) -> BoolArray: ...
@jit
def coasting_situation(
    speed_mps: Any,
    accel_mps2: Any,
    grade_pct: Any,
    valid: Any,
    max_grade_pct: float,
    min_accel_mps2: float,
    min_speed_mps: float,
) -> Any:
    """The road and motion gates of coasting: downhill (grade below ``max_grade_pct`` [%]), no
    distinct braking (acceleration above ``min_accel_mps2`` [m/s²]), speed above
    ``min_speed_mps`` [m/s], on valid samples. Scalars or arrays."""
    return (
        valid
        & (grade_pct < max_grade_pct)
        & (accel_mps2 > min_accel_mps2)
        & (speed_mps > min_speed_mps)
    )


@overload
def coasting_kappa_gate(
    kappa_filtered_per_m: float,
    kappa_rate_per_m_s: float,
    kappa_min_per_m: float,
    kappa_max_per_m: float,
    max_abs_rate_per_m_s: float,
) -> bool: ...
@overload
def coasting_kappa_gate(
    kappa_filtered_per_m: FloatArray,
    kappa_rate_per_m_s: FloatArray,
    kappa_min_per_m: float,
    kappa_max_per_m: float,
    max_abs_rate_per_m_s: float,
) -> BoolArray: ...
@jit
def coasting_kappa_gate(
    kappa_filtered_per_m: Any,
    kappa_rate_per_m_s: Any,
    kappa_min_per_m: float,
    kappa_max_per_m: float,
    max_abs_rate_per_m_s: float,
) -> Any:
    """The filter gates of coasting: κ̂ within (``kappa_min_per_m``, ``kappa_max_per_m``)
    [1/m] and |κ̂̇| below ``max_abs_rate_per_m_s`` [1/(m·s)]. Scalars or arrays."""
    return (
        (kappa_filtered_per_m > kappa_min_per_m)
        & (kappa_filtered_per_m < kappa_max_per_m)
        & (np.abs(kappa_rate_per_m_s) < max_abs_rate_per_m_s)
    )


@overload
def full_power_enabled(
    speed_mps: float, grade_pct: float, valid: bool, min_grade_pct: float, min_speed_mps: float
) -> bool: ...
@overload
def full_power_enabled(
    speed_mps: FloatArray,
    grade_pct: FloatArray,
    valid: BoolArray,
    min_grade_pct: float,
    min_speed_mps: float,
) -> BoolArray: ...
@jit
def full_power_enabled(
    speed_mps: Any, grade_pct: Any, valid: Any, min_grade_pct: float, min_speed_mps: float
) -> Any:
    """Where a full-power detector runs: uphill (grade above ``min_grade_pct`` [%]) at highway
    speed (above ``min_speed_mps`` [m/s]), on valid samples. Scalars or arrays."""
    return valid & (grade_pct > min_grade_pct) & (speed_mps > min_speed_mps)


@jit
def measured_critical_grade_pct(
    grade_pct: FloatArray,
    accel_mps2: FloatArray,
    speed_mps: FloatArray,
    valid: BoolArray,
    min_speed_mps: float,
) -> FloatArray:
    """Running maximum of the grade [%] on which the vehicle kept a ≥ 0 (section 5.3).

    Counts valid uphill samples at ``min_speed_mps`` [m/s] or faster only (a grade ≤ 0 says
    nothing about engine power); NaN until the first such sample.
    """
    out = np.empty(grade_pct.size)
    measured = -np.inf
    for i in range(grade_pct.size):
        grade = grade_pct[i]
        if (
            valid[i]
            and accel_mps2[i] >= 0
            and speed_mps[i] >= min_speed_mps
            and grade > 0
            and grade > measured
        ):
            measured = grade
        out[i] = measured if math.isfinite(measured) else np.nan
    return out
