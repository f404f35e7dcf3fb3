"""Estimators of the thesis: mass RLS (4.7), max-force RLS (5.8), critical grade (5.9).

Mass: y = κ, φ = −½ρC_dA, θ = 1/m, λ = 1, over the samples of accepted coasting intervals.
Max force: y = m̂(a + g sin α + c_r g cos α) + ½ρC_dA v², φ = 1, θ0 = 12 000 N, P0 = 4, over
full-power samples once a mass estimate exists. P_max = F_w,max · 80/3.6.
"""

from __future__ import annotations

from collections.abc import Set as AbstractSet
from dataclasses import dataclass, replace

import numpy as np
import numpy.typing as npt

from vahead_cli.estimation.filters import RecursiveLeastSquares, rls_scalar_batch
from vahead_cli.physics import VehicleParams, specific_road_load_mps2

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]


@dataclass(frozen=True, kw_only=True)
class EstimatorSettings:
    """Starting values of the estimators and the nominal mass of F_nom.

    Attributes
    ----------
    nominal_mass_kg
        m_nom of F_nom (5.2) [kg]: 30 t, the middle of the 15–60 t range of heavy vehicles
        (section 4.1). Only the *time* of F_nom's maximum matters (section 5.1), which holds
        for any positive m_nom; a central value keeps F_nom's scale realistic for the
        Kalman tuning of eq. (5.4).
    mass_initial_kg
        Mass whose inverse starts the mass RLS (θ0 = 1/m) [kg]: the nominal mass.
    mass_p0
        P0 of the mass RLS: 1. One sample carries the information φ² = (½ρC_dA)² ≈ 15.5, so the
        start value weighs 1/15 of a single sample: the first interval's data decide at once,
        and no estimate is reported before an interval is accepted anyway.
    force_initial_n
        θ0 of the max-force RLS [N]: 12 000 (section 5.2).
    force_p0
        P0 of the max-force RLS: 4 (section 5.2).
    measured_min_speed_mps
        The measured critical grade (running maximum of the grade held with a ≥ 0) counts only
        above this speed [m/s]: 70 km/h, the full-power detector's speed limit. The estimated
        value is for 80 km/h; a grade held at 50 km/h in a low gear says little about it.
    """

    nominal_mass_kg: float = 30_000.0
    mass_initial_kg: float = 30_000.0
    mass_p0: float = 1.0
    force_initial_n: float = 12_000.0
    force_p0: float = 4.0
    measured_min_speed_mps: float = 70.0 / 3.6


class MassEstimator:
    """RLS on y = κ = −½ρC_dA · (1/m) (4.7), with snapshot/restore for rejected intervals."""

    def __init__(self, params: VehicleParams, settings: EstimatorSettings) -> None:
        self.phi = -params.half_rho_cda_kg_m
        self.settings = settings
        self.rls = RecursiveLeastSquares(
            theta0=np.array([1.0 / settings.mass_initial_kg]), p0=np.array([[settings.mass_p0]])
        )

    def reset(self) -> None:
        """Forget everything (a new target)."""
        self.rls.reset()

    def step(self, kappa_per_m: float) -> float:
        """Add one coasting sample; returns the running mass [kg] (NaN if θ ≤ 0)."""
        theta = float(self.rls.step(self.phi, kappa_per_m)[0])
        return 1.0 / theta if theta > 0 else float("nan")

    def update_interval(self, kappa_per_m: FloatArray) -> float:
        """Add an interval's κ samples at once (closed form of λ = 1); returns the mass [kg]."""
        k = np.asarray(kappa_per_m, dtype=np.float64)
        k = k[np.isfinite(k)]
        if k.size == 0:
            return self.mass_kg
        theta0 = float(self.rls.theta[0])
        p0 = float(self.rls.p[0, 0])
        theta, p = rls_scalar_batch(theta0, p0, np.full(k.size, self.phi), k)
        self.rls.theta = np.array([theta[-1]])
        self.rls.p = np.array([[p[-1]]])
        self.rls.n += int(k.size)
        return self.mass_kg

    @property
    def mass_kg(self) -> float:
        """Current estimate 1/θ [kg]; NaN before any sample or if θ ≤ 0."""
        theta = float(self.rls.theta[0])
        return 1.0 / theta if self.rls.n > 0 and theta > 0 else float("nan")


class MaxForceEstimator:
    """RLS on y = m̂(a + g sin α + c_r g cos α) + ½ρC_dA v² = F_w,max (5.8)."""

    def __init__(self, settings: EstimatorSettings) -> None:
        self.rls = RecursiveLeastSquares(
            theta0=np.array([settings.force_initial_n]), p0=np.array([[settings.force_p0]])
        )

    def reset(self) -> None:
        """Forget everything (a new target)."""
        self.rls.reset()

    def update_samples(self, force_n: FloatArray) -> FloatArray:
        """Add full-power samples of the force y [N]; returns θ after each sample [N]."""
        y = np.asarray(force_n, dtype=np.float64)
        out = np.full(y.size, np.nan)
        finite = np.isfinite(y)
        if not np.any(finite):
            return out
        theta0 = float(self.rls.theta[0])
        p0 = float(self.rls.p[0, 0])
        theta, p = rls_scalar_batch(theta0, p0, np.ones(int(finite.sum())), y[finite])
        out[finite] = theta
        out = _hold_forward(out, theta0 if self.rls.n > 0 else np.nan)
        self.rls.theta = np.array([theta[-1]])
        self.rls.p = np.array([[p[-1]]])
        self.rls.n += int(finite.sum())
        return out

    @property
    def max_force_n(self) -> float:
        """Current F_w,max [N]; NaN before the first full-power sample."""
        return float(self.rls.theta[0]) if self.rls.n > 0 else float("nan")


def full_power_force_n(
    mass_kg: float,
    speed_mps: FloatArray,
    accel_mps2: FloatArray,
    grade_pct: FloatArray,
    cr: float,
    params: VehicleParams,
) -> FloatArray:
    """The max-force RLS observation (5.8) [N] with the estimated mass."""
    v = np.asarray(speed_mps, dtype=np.float64)
    return (
        mass_kg * specific_road_load_mps2(accel_mps2, grade_pct, cr, params.g_mps2)
        + params.half_rho_cda_kg_m * v * v
    )


def measured_critical_grade_pct(
    grade_pct: FloatArray,
    accel_mps2: FloatArray,
    speed_mps: FloatArray,
    valid: BoolArray,
    min_speed_mps: float,
) -> FloatArray:
    """Running maximum of the grade [%] on which the vehicle kept a ≥ 0 (section 5.3).

    Counts uphill samples only (a grade ≤ 0 says nothing about engine power); NaN until the
    first such sample.
    """
    with np.errstate(invalid="ignore"):
        ok = valid & (accel_mps2 >= 0) & (speed_mps >= min_speed_mps) & (grade_pct > 0)
    v = np.where(ok, grade_pct, -np.inf)
    out = np.maximum.accumulate(v) if v.size else v
    return np.where(np.isfinite(out), out, np.nan)


def _hold_forward(x: FloatArray, initial: float) -> FloatArray:
    """Replace NaN by the last finite value before it (``initial`` before the first)."""
    idx = np.where(np.isfinite(x), np.arange(x.size), -1)
    idx = np.maximum.accumulate(idx)
    out = np.where(idx >= 0, x[np.maximum(idx, 0)], initial)
    return np.asarray(out, dtype=np.float64)


@dataclass(frozen=True, kw_only=True)
class RobustSettings:
    """The robust method (``--method vahead``, docs/accuracy.md): physics tests, lumped fit.

    Attributes
    ----------
    rho_kg_m3
        Air density [kg/m³] to turn C_air into mass, with the nominal C_d·A of
        :class:`~vahead_cli.physics.VehicleParams` (7.0 m², Table 4.1): 1.225, the ISA
        sea-level value at 15 °C. Table 4.1's 1.125 corresponds to ≈ 40 °C; road air at
        −10…+35 °C spans 1.15–1.34.
    rho_range_kg_m3
        Range of ρ for the mass interval [kg/m³]: 1.14–1.34 (sea level, −10…+35 °C).
    cda_range_m2
        Range of C_d·A for the mass interval [m²]: 0.64 · 9 = 5.76 to 1.1 · 12 = 13.2, the
        limits of Table 7.2.
    known_rho_rel_tol
        Where a vehicle file gives ρ: the interval's ρ range is ρ (1 ± this): 0.035, the
        density change of ±10 K around the given temperature (ρ ∝ 1/T, 10 K / 288 K).
    known_cda_rel_tol
        Where a vehicle file gives C_d and A: the interval's C_d·A range is C_d·A (1 ± this):
        0.10. A data-sheet or wind-tunnel C_d·A holds at zero yaw; a crosswind yaw of 5–10°
        raises a truck's C_d by about 5–15 %.
    hold_max_accel_mps2
        An interval whose speed trend (least-squares slope of v over t) stays within ± this
        [m/s²] is speed-held, not informative: 0.01. A retarder or cruise controller holds the
        speed whatever the grade, while a free coast only keeps its speed where the grade
        equals the vehicle's equilibrium coasting grade; |a| < 0.01 m/s² needs the grade
        within ±0.1 % of it (g · 0.001 ≈ 0.01 m/s²), the map's own resolution-level noise. On
        such an interval coast and hold give the same κ = a + g sin α ≈ g sin α, so it tells
        nothing about the vehicle either way. Measured on the simulated set's candidates:
        retarder-held intervals 0.000–0.024 (90 % below 0.010), coasts 0.000–0.098 (median
        0.020).
    coast_max_grade_pct
        Grade gate of the coasting candidates [%]: 3.0, replacing the thesis's −0.9 % (a
        downhill). The thesis needs a downhill because its κ-only acceptance cannot tell a
        decelerating coast from a braking or throttled one; here the hold test and the
        least-negative consensus do. A coast on a flat road or a climb decelerates through
        80–70 km/h, the speed range that separates C_air v² from g c_r (on the simulated set
        mass MAE 40 → 36 %, C_air MAE 41 → 32 %); above ≈ 2.5 % a coasting truck decelerates
        faster than the −0.35 m/s² acceleration gate, so a higher limit changes nothing.
    consensus_rel_tol
        Width of a κ̄ cluster, relative: 0.25 (as the thesis method's "close enough", see
        detect.CoastingSettings.accept_rel_tol).
    consensus_min_share
        The coast is the least negative κ̄ cluster holding at least this share of the
        plausible candidates' vote: 0.35. Each candidate votes with its speed change |Δv|
        [m/s] (least-squares trend × duration), not its duration: a held speed carries no
        evidence of a coast, a free coast on any grade but the equilibrium one changes its
        speed (measured on the simulated candidates: precision of the accepted set 0.64 with
        duration votes, 0.74 with |Δv|). Braking only ever makes κ more negative than the
        coast, so on drives where retarder intervals outnumber true coasts the median would
        pick the braking value; a light throttle makes κ *less* negative, and one such
        interval must not decide alone: with a third of the vote (measured with 0.2 / 0.35 /
        0.5 on the simulated set, seeds 1–3: mass MAE 28–42 / 25–26 / 25–27 %) a single
        throttle interval no longer outvotes two coasts. Re-decided at every interval end
        over all candidates so far.
    plausible_mass_kg
        Implied mass range [kg] (through the prior C_dA and ρ) for an interval to count at
        all: 3.5–80 t — from the lightest truck to a heavy combination. The mass interval is
        clipped to it too (where the C_air interval reaches towards 0, its upper bound would
        otherwise be hundreds of tonnes).
    cr_prior, cr_prior_sd
        Prior of the effective rolling-resistance coefficient: 0.0075 ± 0.0015. Truck tyres
        give 0.005–0.009 at highway speed (a uniform spread over that range has σ ≈ 0.0012;
        thesis 3.1: 0.006–0.01); engine drag of an in-gear coast adds up to ≈ 0.004 (150 N·m
        friction through a 2.7 axle ratio on a 0.5 m wheel is ≈ 0.8 kN, 0.004 of a 20 t
        truck's weight), which the data then show. Coasts span a narrow speed range, so C_air
        and c_r trade off along C_air v̄² + g c_r = const; the prior keeps that trade-off
        physical (measured: sd 0.003 gave a C_air MAE of 78 %, 0.0015 73 %, docs/accuracy.md).
    known_cr_prior_sd
        Standard deviation of the c_r prior when the vehicle file gives the truck's own c_r
        (``vahead validate``): 0.0005. A measured tyre c_r still moves by ≈ ±7 % with tyre
        temperature and speed (c_r(v) rises ≈ 10 % from 70 to 90 km/h), and an in-gear coast
        adds the engine's drag on top.
    inertia_prior, inertia_prior_sd
        Prior of δ, the rotational-inertia share of the mass (m_eff = m (1 + δ)): 0.03 ±
        0.015. Wheels and axles of a truck reflect ≈ 0.7–1 t of equivalent mass (12 wheels ×
        ≈ 15 kg·m² / r², r ≈ 0.5 m), the engine in top gear < 0.1 t: δ ≈ 0.04 at 20 t and
        ≈ 0.015 at 60 t. Coasting accelerations are small and correlate with v², so a free δ
        would trade off with C_air; its physical range is narrow.
    fit_tail_trim_s
        Seconds dropped from the end of an accepted interval, for the fit and the coasting
        flags, when the interval ended because κ̂ left its gates while speed and acceleration
        still passed: 3. Such an interval ends about one filter time constant (3 s) after the
        situation changed — the samples after a cruise controller resumes are not a coast.
        Without a downhill gate (``coast_max_grade_pct``) this is how most coasts end; on the
        constructed drives of tests/test_robust.py it removes a +3 % C_air bias, on the
        simulated set it is neutral (mass MAE 27.4 / 28.2 % without / with, seed 1).
    noise_correlation_s
        Residuals within this time [s] count as one observation in the covariance: 2 s, half
        the acceleration smoothing window (its noise is correlated over that time).
    trusted_rel_halfwidth
        ``trusted_from_s`` is the first time the 95 % interval of C_air is within this
        fraction of it: 0.15 (the prior's C_dA spread is added to mass and power on top).
    full_power_min_grade_pct, full_power_min_speed_mps
        Full-power search only uphill (> 0.4 %, thesis 5.1) and above 60 km/h: the specific
        power envelope does not depend on the gear, so slower pulls count too.
    full_power_rel_tol
        A sample is at full power when its specific power p = F_w v / m lies within this
        fraction of the running maximum of the *sustained* p (p's least value over the last
        ``full_power_min_duration_s``): 0.08 (p's noise about a full-power plateau reaches
        3–4σ ≈ 7 %). The sustained p, because a single high sample is not what the engine
        holds and, as the maximum, would leave no run near it (docs/accuracy.md).
    full_power_min_duration_s
        Shortest full-power run [s], and how long p must be held to count for the maximum: 2.
    """

    rho_kg_m3: float = 1.225
    rho_range_kg_m3: tuple[float, float] = (1.14, 1.34)
    cda_range_m2: tuple[float, float] = (5.76, 13.2)
    known_rho_rel_tol: float = 0.035
    known_cda_rel_tol: float = 0.10
    hold_max_accel_mps2: float = 0.01
    coast_max_grade_pct: float = 3.0
    consensus_rel_tol: float = 0.25
    consensus_min_share: float = 0.35
    plausible_mass_kg: tuple[float, float] = (3_500.0, 80_000.0)
    cr_prior: float = 0.0075
    cr_prior_sd: float = 0.0015
    known_cr_prior_sd: float = 0.0005
    inertia_prior: float = 0.03
    inertia_prior_sd: float = 0.015
    fit_tail_trim_s: float = 3.0
    noise_correlation_s: float = 2.0
    trusted_rel_halfwidth: float = 0.15
    full_power_min_grade_pct: float = 0.4
    full_power_min_speed_mps: float = 60.0 / 3.6
    full_power_rel_tol: float = 0.08
    full_power_min_duration_s: float = 2.0


def known_priors(
    robust: RobustSettings, params: VehicleParams, known: AbstractSet[str]
) -> RobustSettings:
    """The robust method's priors where the vehicle's parameters ``known`` are given.

    ``known`` holds names of :class:`~vahead_cli.physics.VehicleParams` fields whose value in
    ``params`` is known for the vehicle (from a vehicle file, or a sensitivity variant).
    ``rho_kg_m3`` gives the mass conversion its density (the interval's range
    ``known_rho_rel_tol`` about it); ``cr_light`` centres the c_r prior there with
    ``known_cr_prior_sd``; ``cd`` with ``front_area_m2`` narrow the interval's C_d·A range to
    ``known_cda_rel_tol`` about ``params.drag_area_m2`` (the mass itself always uses it).
    """
    if "rho_kg_m3" in known:
        rho, tol = params.rho_kg_m3, robust.known_rho_rel_tol
        robust = replace(robust, rho_kg_m3=rho, rho_range_kg_m3=(rho * (1 - tol), rho * (1 + tol)))
    if {"cd", "front_area_m2"} <= known:
        cda, tol = params.drag_area_m2, robust.known_cda_rel_tol
        robust = replace(robust, cda_range_m2=(cda * (1 - tol), cda * (1 + tol)))
    if "cr_light" in known:
        robust = replace(robust, cr_prior=params.cr_light, cr_prior_sd=robust.known_cr_prior_sd)
    return robust


@dataclass(frozen=True, kw_only=True)
class RoadLoadFit:
    """Joint fit of the lumped road load over accepted coasts.

    y = a + g sin α = −C_air v² − g c_r cos α − δ a, θ = [C_air, c_r, δ] with a Gaussian prior.
    """

    c_air_per_m: float
    cr: float
    inertia: float
    covariance: FloatArray
    n_samples: int

    @property
    def c_air_sd_per_m(self) -> float:
        """Standard deviation of C_air [1/m]."""
        return float(np.sqrt(self.covariance[0, 0]))


def fit_road_load(
    speed_mps: FloatArray,
    accel_mps2: FloatArray,
    grade_pct: FloatArray,
    g_mps2: float,
    settings: RobustSettings,
    sample_time_s: float,
) -> RoadLoadFit | None:
    """Bayesian least squares of (C_air, c_r, δ) on coasting samples; None without data.

    The prior on C_air is flat; c_r and δ have the priors of ``settings``. The noise variance
    comes from the residuals, and samples within ``noise_correlation_s`` count as one.
    """
    v = np.asarray(speed_mps, dtype=np.float64)
    a = np.asarray(accel_mps2, dtype=np.float64)
    alpha = np.arctan(np.asarray(grade_pct, dtype=np.float64) / 100.0)
    ok = np.isfinite(v) & np.isfinite(a) & np.isfinite(alpha)
    if ok.sum() < 10:
        return None
    v, a, alpha = v[ok], a[ok], alpha[ok]
    y = a + g_mps2 * np.sin(alpha)
    x = np.column_stack([-(v**2), -g_mps2 * np.cos(alpha), -a])
    prior_mean = np.array([0.0, settings.cr_prior, settings.inertia_prior])
    prior_prec = np.diag([0.0, 1 / settings.cr_prior_sd**2, 1 / settings.inertia_prior_sd**2])
    n_corr = max(settings.noise_correlation_s / sample_time_s, 1.0)
    # Two passes: the noise variance from an unweighted fit, then the posterior.
    theta = np.linalg.lstsq(x, y, rcond=None)[0]
    sigma2 = max(float(np.mean((y - x @ theta) ** 2)), 1e-8)
    info = x.T @ x / (sigma2 * n_corr) + prior_prec
    rhs = x.T @ y / (sigma2 * n_corr) + prior_prec @ prior_mean
    cov = np.linalg.inv(info)
    theta = cov @ rhs
    return RoadLoadFit(
        c_air_per_m=float(theta[0]),
        cr=float(theta[1]),
        inertia=float(theta[2]),
        covariance=np.asarray(cov, dtype=np.float64),
        n_samples=int(ok.sum()),
    )
