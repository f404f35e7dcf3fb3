"""What the predictor needs from a target's own history up to t: lumped values and driver speeds.

Lumped values come from the per-sample estimates of either method (estimates.csv's columns):
with K = ½ρC_dA the method's drag constant, C_air = K/m, f80 = F_max/m, p = f80 · 80 km/h and
the effective c_r from the critical-grade identity (5.9), c_r = f80/g − C_air v80²/g − α_c.
The robust method reports exactly these (its mass *is* K/C_air), the thesis method its
nominal-C_dA equivalents, so one conversion serves both.

Driver speeds are running medians over the target's 1 Hz history up to t (causal):

- set speed: speeds held (|a| small) on grades where a truck cruises under power, at least
  every speed at which it accelerated uphill (under power below what it wanted);
- hold speed: speeds held where coasting would accelerate it — only brakes hold those;
- climbing power: the specific power where it loses speed uphill below its set speed — what
  "full power" means for this driver and gearbox on a climb (shift gaps, the torque curve
  between shift points, a controller that does not floor the pedal), where the estimate's p
  is the sustained peak of the envelope.

The driver's response (its speed controller's time constant and how fast its force follows
the road load) is chosen from a grid by the target's own past predictions: the pair whose
predictions resolved before the issue time erred least (:func:`chosen_response`).
"""

from __future__ import annotations

import bisect
from dataclasses import dataclass

import numpy as np

from vahead_cli.arrays import BoolArray, FloatArray, IntArray
from vahead_cli.estimation.robust import Z95
from vahead_cli.estimation.types import AnalysisSettings, TrackResult
from vahead_cli.physics import HIGHWAY_SPEED_MPS, sin_cos_grade
from vahead_cli.prediction.model import PredictionSettings, full_power_w_kg, road_load_mps2


@dataclass(frozen=True, kw_only=True)
class TrackLumped:
    """Per-sample lumped values of one track (NaN before they are estimated)."""

    c_air_per_m: FloatArray
    cr: FloatArray
    power_per_mass_w_kg: FloatArray
    #: Relative standard deviation of C_air [-] (one value for the track).
    c_air_rel_sd: float


def drag_constant_kg_m(result: TrackResult, analysis: AnalysisSettings) -> float:
    """½ρC_dA [kg/m] that turned the method's C_air into its mass."""
    veh = analysis.vehicle
    if result.summary.get("method") == "vahead":
        return 0.5 * analysis.robust.rho_kg_m3 * veh.drag_area_m2
    return veh.half_rho_cda_kg_m


def track_lumped(
    result: TrackResult, analysis: AnalysisSettings, settings: PredictionSettings
) -> TrackLumped:
    """C_air, c_r and p per sample from a track's estimates (module docstring)."""
    s = result.samples
    g = analysis.vehicle.g_mps2
    with np.errstate(invalid="ignore", divide="ignore"):
        mass = np.where(s["mass_kg"] > 0, s["mass_kg"], np.nan)
        c_air = drag_constant_kg_m(result, analysis) / mass
        f80 = s["max_force_n"] / mass
        cr = f80 / g - c_air * HIGHWAY_SPEED_MPS**2 / g - s["critical_grade_pct_estimated"] / 100
        p = f80 * HIGHWAY_SPEED_MPS
        ok = (c_air > 0) & (p > 0) & np.isfinite(cr)
    interval = result.summary.get("c_air_interval")
    c_final = result.summary.get("c_air")
    rel_sd = settings.c_air_rel_sd_default
    if isinstance(interval, list | tuple) and isinstance(c_final, float) and c_final > 0:
        rel_sd = float(interval[1] - interval[0]) / (2 * Z95 * c_final)
    nan = np.full(c_air.shape, np.nan)
    return TrackLumped(
        c_air_per_m=np.where(ok, c_air, nan),
        cr=np.where(ok, cr, nan),
        power_per_mass_w_kg=np.where(ok, p, nan),
        c_air_rel_sd=rel_sd,
    )


def running_median(
    values: FloatArray, use: BoolArray, default: FloatArray, min_count: int = 1
) -> FloatArray:
    """At each index, the median of ``values[:i+1]`` where ``use``; ``default`` until
    ``min_count`` values are in."""
    out = np.array(default, dtype=np.float64, copy=True)
    pool: list[float] = []
    for i in range(values.size):
        if use[i]:
            bisect.insort(pool, float(values[i]))
        if len(pool) >= min_count:
            n = len(pool)
            out[i] = pool[n // 2] if n % 2 else 0.5 * (pool[n // 2 - 1] + pool[n // 2])
    return out


@dataclass(frozen=True, kw_only=True)
class LearnedDriver:
    """Driver speeds learned up to each 1 Hz sample of a track."""

    set_speed_mps: FloatArray
    hold_speed_mps: FloatArray
    #: Specific power the target climbs with [W/kg] (NaN until it has been seen).
    climb_power_w_kg: FloatArray


def learn_driver(
    speed_mps: FloatArray,
    accel_mps2: FloatArray,
    grade_pct: FloatArray,
    lumped: TrackLumped | None,
    settings: PredictionSettings,
) -> LearnedDriver:
    """Running set and hold speeds over 1 Hz samples of one target (causal).

    ``lumped`` (the same 1 Hz samples) decides where coasting would accelerate the target;
    where it is NaN (before the estimate) the nominal values of ``settings`` stand in.
    Before the first held cruise sample the set speed is NaN (no prediction).
    """
    v, a, grade = speed_mps, accel_mps2, grade_pct
    finite = np.isfinite(v) & np.isfinite(a) & np.isfinite(grade)
    with np.errstate(invalid="ignore"):
        held = finite & (np.abs(a) < settings.held_max_accel_mps2)
        lo, hi = settings.cruise_grade_pct
        cruise = held & (grade >= lo) & (grade <= hi)
        pushed = (
            finite
            & (a > settings.set_speed_push_accel_mps2)
            & (grade > settings.climb_power_min_grade_pct)
        )
    nan = np.full(v.shape, np.nan)
    # At least every speed it accelerated at uphill: under power below what it wanted.
    pushed_speed = np.fmax.accumulate(np.where(pushed, v, nan))
    median = running_median(v, cruise, nan)
    set_speed = np.where(np.isfinite(median), np.fmax(median, pushed_speed), nan)
    c_air = np.full(v.shape, settings.nominal_c_air_per_m)
    cr = np.full(v.shape, settings.nominal_cr)
    if lumped is not None:
        c_air = np.where(np.isfinite(lumped.c_air_per_m), lumped.c_air_per_m, c_air)
        cr = np.where(np.isfinite(lumped.cr), lumped.cr, cr)
    sin_a, cos_a = sin_cos_grade(grade)
    with np.errstate(invalid="ignore"):
        coast_accel = -road_load_mps2(v, sin_a, cos_a, c_air, cr, settings.g_mps2)
        descent = held & (coast_accel > settings.descent_push_mps2)
    hold = running_median(v, descent, set_speed + settings.hold_offset_default_mps)
    climb_power = np.full(v.shape, np.nan)
    if lumped is not None:
        # p from (1 + δ) a = p/v (1 − k|a|) − load (shifts included) where the target loses
        # speed uphill below its set speed: it wants the speed back, so it gives what it has.
        load = road_load_mps2(v, sin_a, cos_a, lumped.c_air_per_m, lumped.cr, settings.g_mps2)
        p = full_power_w_kg(v, a, load, settings)
        with np.errstate(invalid="ignore"):
            climbing = (
                finite
                & np.isfinite(p)
                & (grade > settings.climb_power_min_grade_pct)
                & (a < -settings.climb_power_min_decel_mps2)
                & (v < set_speed - settings.climb_power_speed_deficit_mps)
            )
        climb_power = running_median(p, climbing, climb_power, settings.climb_power_min_count)
    # A brake that held below the set speed is the set speed held downhill.
    return LearnedDriver(
        set_speed_mps=set_speed,
        hold_speed_mps=np.fmax(hold, set_speed),
        climb_power_w_kg=climb_power,
    )


def chosen_response(
    issue_t_s: FloatArray,
    resolve_t_s: FloatArray,
    abs_error_mps: FloatArray,
    default: int,
    min_count: int,
) -> IntArray:
    """Per issue time, the candidate whose predictions resolved by then erred least (causal).

    Parameters
    ----------
    issue_t_s
        Issue times [s], shape (N,).
    resolve_t_s
        When each past prediction's outcome is known (issue time + horizon) [s], shape (M,).
    abs_error_mps
        Absolute error of each past prediction under each candidate [m/s], shape (M, K); a
        row with any NaN does not count.
    default
        Candidate until ``min_count`` errors are resolved.
    min_count
        Resolved errors needed to choose.

    Returns
    -------
    numpy.ndarray
        Index of the candidate with the smallest mean absolute error of the predictions
        resolved at or before each issue time, shape (N,).
    """
    usable = np.isfinite(resolve_t_s) & np.all(np.isfinite(abs_error_mps), axis=1)
    order = np.argsort(resolve_t_s[usable], kind="stable")
    resolved = resolve_t_s[usable][order]
    total = np.cumsum(abs_error_mps[usable][order], axis=0)
    known = np.searchsorted(resolved, issue_t_s, side="right")
    best = np.argmin(total[np.maximum(known - 1, 0)], axis=1) if total.size else default
    chosen = np.where(known >= max(min_count, 1), best, default)
    return np.asarray(chosen, dtype=np.int64)
