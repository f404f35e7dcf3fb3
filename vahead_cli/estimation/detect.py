"""Situation detectors of the thesis: no internal force (coasting) and full engine power.

Coasting (section 4.1, figure 4.3): a candidate while the target grade is below −0.9 %, the
acceleration above −0.35 m/s², the speed above 50 km/h, the filtered κ within the plausible
band −5e-4 < κ̂ < −5e-5 and κ̂ constant (κ̂̇ ≈ 0). At the interval's end its mean κ is compared
with the median of the κ values stored from earlier intervals: close enough ⇒ F_w was 0 and the
interval's mass update is kept; otherwise it is discarded. The value is stored either way.

Full power (section 5.1, figure 5.1): a candidate while the target grade is above 0.4 %, the
speed above 70 km/h, the filtered F_nom at its running maximum and F̂̇_nom ≈ 0.

The thresholds the thesis leaves open ("≈ 0", "close enough", minimum duration) are in the
settings below with their reasons; docs/method.md explains them.
"""

from __future__ import annotations

import statistics
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]


@dataclass(frozen=True, kw_only=True)
class CoastingSettings:
    """Gates of the coasting (F_w = 0) detector.

    Attributes
    ----------
    max_grade_pct
        Target grade must be below this [%]: −0.9 (section 4.1).
    min_accel_mps2
        Target acceleration must be above this [m/s²]: −0.35, rules out distinct braking
        (section 4.1).
    min_speed_mps
        Target speed must exceed this [m/s]: 50 km/h (section 1.4).
    kappa_min_per_m, kappa_max_per_m
        Plausible band of the filtered κ [1/m]: −5e-4 … −5e-5, from a 15 t/12 m²/C_d 1.1 and a
        60 t/9 m²/c_r 0.006 truck (section 4.1).
    max_abs_kappa_rate_per_m_s
        "κ̂̇ ≈ 0" [1/(m·s)]: 1e-5. A coast of a 40 t truck sits at κ ≈ −1e-4; over the Kalman
        filter's ≈ 3 s time constant this rate moves κ̂ by 3e-5, a third of that value, while the
        switch between driving and coasting (F_w of some kN over m v² ≈ 2e7 kg·m²/s²) moves κ
        by ~1e-4 per second — ten times more.
    min_duration_s
        An interval shorter than this [s] is ignored: 3 s, about the Kalman filter's time
        constant (its eigenvalues 0.984 per 50 ms sample); a shorter run is the filter's own
        transient, not a situation.
    accept_rel_tol
        "Close enough" to the median of the stored κ values, relative: 0.25. True coasts of one
        vehicle differ by the wind (±3 m/s on 22 m/s changes the air force by ±27 %), the
        speed dependence of rolling resistance and map grade errors; a light throttle or
        retarder torque of 1–2 kN on a 20 t truck at 80 km/h shifts κ by 50–100 %.
    """

    max_grade_pct: float = -0.9
    min_accel_mps2: float = -0.35
    min_speed_mps: float = 50.0 / 3.6
    kappa_min_per_m: float = -5e-4
    kappa_max_per_m: float = -5e-5
    max_abs_kappa_rate_per_m_s: float = 1e-5
    min_duration_s: float = 3.0
    accept_rel_tol: float = 0.25


@dataclass(frozen=True, kw_only=True)
class FullPowerSettings:
    """Gates of the full-power (F_w = F_w,max) detector.

    Attributes
    ----------
    min_grade_pct
        Target grade must be above this [%]: 0.4 (section 5.1).
    min_speed_mps
        Target speed must exceed this [m/s]: 70 km/h (section 5.1).
    running_max_rel_tol
        F̂_nom counts as "at its running maximum" within this fraction below it: 0.05. The
        record is set by the filtered F_nom's noise peaks: with σ ≈ 300 N on ≈ 15 kN its
        extreme over a climb lies 3–4σ ≈ 7 % above the mean of short excursions, the steady
        level about 5 % below the record. Exactly "≥ max" would only ever hold on the rising
        edge of a new record. At constant power the force also varies as 1/v: a pull that
        loses 5 % of its speed gains 5 % of force.
    max_abs_force_rate_n_s
        "F̂̇_nom ≈ 0" [N/s]: 500. At full power on a climb F = P/v rises as the truck slows:
        300 kW at 22 m/s losing 0.2 m/s² gives +125 N/s, and the filtered rate's own noise
        reaches ≈ 400 N/s (90th percentile at σ_a ≈ 0.01 m/s²), while opening or closing the
        throttle changes the force by tens of kN within seconds.
    min_duration_s
        Shorter runs are ignored [s]: 2 s, the shortest full-load pull worth an RLS update.
    """

    min_grade_pct: float = 0.4
    min_speed_mps: float = 70.0 / 3.6
    running_max_rel_tol: float = 0.05
    max_abs_force_rate_n_s: float = 500.0
    min_duration_s: float = 2.0


# --------------------------------------------------------------------------- array work


def intervals(mask: BoolArray, min_samples: int = 1) -> list[tuple[int, int]]:
    """[start, stop) index pairs of the runs of True in ``mask`` at least ``min_samples`` long."""
    m = np.asarray(mask, dtype=np.int8)
    edges = np.diff(np.concatenate([[0], m, [0]]))
    starts = np.flatnonzero(edges == 1)
    stops = np.flatnonzero(edges == -1)
    keep = (stops - starts) >= max(min_samples, 1)
    return list(zip(starts[keep].tolist(), stops[keep].tolist(), strict=True))


def coasting_candidates(
    *,
    speed_mps: FloatArray,
    accel_mps2: FloatArray,
    grade_pct: FloatArray,
    kappa_filtered_per_m: FloatArray,
    kappa_rate_per_m_s: FloatArray,
    valid: BoolArray,
    settings: CoastingSettings,
) -> BoolArray:
    """Samples where every coasting condition of section 4.1 holds."""
    situation = coasting_situation(
        speed_mps=speed_mps,
        accel_mps2=accel_mps2,
        grade_pct=grade_pct,
        valid=valid,
        settings=settings,
    )
    return situation & coasting_kappa_gate(
        kappa_filtered_per_m=kappa_filtered_per_m,
        kappa_rate_per_m_s=kappa_rate_per_m_s,
        settings=settings,
    )


def coasting_situation(
    *,
    speed_mps: FloatArray,
    accel_mps2: FloatArray,
    grade_pct: FloatArray,
    valid: BoolArray,
    settings: CoastingSettings,
) -> BoolArray:
    """The road and motion gates of coasting: downhill, no distinct braking, highway speed.

    They depend on the data alone, so the batch pass evaluates them once per track.
    """
    with np.errstate(invalid="ignore"):
        return np.asarray(
            valid
            & (grade_pct < settings.max_grade_pct)
            & (accel_mps2 > settings.min_accel_mps2)
            & (speed_mps > settings.min_speed_mps),
            dtype=np.bool_,
        )


def coasting_kappa_gate(
    *, kappa_filtered_per_m: FloatArray, kappa_rate_per_m_s: FloatArray, settings: CoastingSettings
) -> BoolArray:
    """The filter gates of coasting: κ̂ in the plausible band and κ̂̇ ≈ 0 (False where NaN)."""
    with np.errstate(invalid="ignore"):
        return np.asarray(
            (kappa_filtered_per_m > settings.kappa_min_per_m)
            & (kappa_filtered_per_m < settings.kappa_max_per_m)
            & (np.abs(kappa_rate_per_m_s) < settings.max_abs_kappa_rate_per_m_s),
            dtype=np.bool_,
        )


def full_power_enabled(
    *, speed_mps: FloatArray, grade_pct: FloatArray, valid: BoolArray, settings: FullPowerSettings
) -> BoolArray:
    """Samples where the full-power detector runs: uphill and highway speed (section 5.1)."""
    with np.errstate(invalid="ignore"):
        return np.asarray(
            valid & (grade_pct > settings.min_grade_pct) & (speed_mps > settings.min_speed_mps),
            dtype=np.bool_,
        )


def running_maximum(values: FloatArray, enabled: BoolArray, initial: float) -> FloatArray:
    """Running maximum of ``values`` over the enabled samples, starting from ``initial``.

    The maximum "recorded so far" of x3 = F̂_nom (section 5.1) is kept while the detector is
    enabled; disabled samples carry it unchanged.
    """
    v = np.where(enabled & np.isfinite(values), values, -np.inf)
    out = np.maximum.accumulate(np.concatenate([[initial], v]))[1:]
    return np.asarray(out, dtype=np.float64)


def full_power_candidates(
    *,
    enabled: BoolArray,
    force_filtered_n: FloatArray,
    force_rate_n_s: FloatArray,
    running_max_n: FloatArray,
    settings: FullPowerSettings,
) -> BoolArray:
    """Samples at the running maximum of F̂_nom with F̂̇_nom ≈ 0 (x3 ≥ x3,max, x4 ≈ 0)."""
    with np.errstate(invalid="ignore"):
        at_max = force_filtered_n >= running_max_n - settings.running_max_rel_tol * np.abs(
            running_max_n
        )
        return np.asarray(
            enabled
            & np.isfinite(running_max_n)
            & at_max
            & (np.abs(force_rate_n_s) < settings.max_abs_force_rate_n_s),
            dtype=np.bool_,
        )


# --------------------------------------------------------------------------- acceptance


def close_to_median(kappa_mean: float, stored: list[float], rel_tol: float) -> bool:
    """True when ``kappa_mean`` lies within ``rel_tol`` of the median of ``stored``.

    With nothing stored yet the interval is accepted: it already passed every gate, including
    the plausible κ band, and the thesis gives no earlier value to compare with.
    """
    if not np.isfinite(kappa_mean):
        return False
    if not stored:
        return True
    med = float(statistics.median(stored))
    return abs(kappa_mean - med) <= rel_tol * abs(med)


@dataclass
class CoastingAcceptance:
    """The median test of figure 4.3 as a small stateful object (reset per target)."""

    rel_tol: float
    stored_kappa_per_m: list[float] = field(default_factory=list)

    def reset(self) -> None:
        """Forget the stored values (a new target)."""
        self.stored_kappa_per_m.clear()

    def step(self, kappa_mean_per_m: float) -> bool:
        """Judge one finished interval and store its value; True = accepted (F_w was 0)."""
        accepted = close_to_median(kappa_mean_per_m, self.stored_kappa_per_m, self.rel_tol)
        if np.isfinite(kappa_mean_per_m):
            self.stored_kappa_per_m.append(float(kappa_mean_per_m))
        return accepted
