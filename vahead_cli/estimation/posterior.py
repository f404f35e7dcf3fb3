"""The posterior of the truck's properties behind a lumped road-load fit (issue 18).

The robust method's fit gives the *lumped* road load θ̂ = (C_air, c_r, δ) with its Gaussian
covariance, the full-power envelope the specific power P/m. What those numbers say about the
truck depends on what the log cannot show; each enters as a distribution
(:class:`~vahead_cli.estimation.types.PosteriorSettings`, sources there):

- C_dA (lognormal) and ρ (normal) turn the true C_air = ρC_dA/(2m) into the mass;
- a wind w along the road adds C_air (2wv + w²) to every coast's drag, and C_air (v + w)² is
  what full power overcomes;
- a map grade bias b adds g·b to every coast's y = a + g sin α (it enters c_r and, over a
  small speed span, C_air), and −g v b to P/m;
- an in-gear coast adds the engine's friction at the wheels, F(v) = F0 + F1 v (growing with
  speed); a freewheel coast does not (a mixture with the in-gear probability);
- the fit's own noise (its covariance) and the spread of the full-power samples.

A nuisance term d of the coasts' y that is shaped like the regressors moves the Bayesian fit
by (I − Σ P) d (Σ the fit's covariance, P its prior precision): the C_air column passes
whole, a c_r-shaped term leaks into C_air through Σ's C_air–c_r correlation. Over the coasts'
speed range v ≈ (v² + v̄²)/(2v̄), so a term linear in v splits into a v² part (C_air) and a
constant (c_r). Wind and friction scale with the true C_air and 1/m, so given the draws of
the nuisances the true C_air solves one linear equation; the rest follows in closed form.

Deterministic: one scrambled Sobol sequence with a fixed seed (quasi–Monte Carlo), mapped
through the inverse distribution functions; the same inputs give the same quantiles, and the
quantiles move continuously with the inputs. No global random state.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy.special import ndtri
from scipy.stats import qmc

from vahead_cli.arrays import FloatArray
from vahead_cli.estimation.types import PosteriorSettings
from vahead_cli.physics import HIGHWAY_SPEED_MPS

#: Quantities the posterior reports, in the order of results.json's ``intervals``.
QUANTITIES: tuple[str, ...] = ("mass_kg", "max_power_w", "c_air", "c_r", "critical_grade_pct")
#: Dimensions of one draw: fit noise (3), P/m noise, C_dA, ρ, wind, grade bias, in gear,
#: friction size.
_DIMENSIONS = 10
#: The unknowns behind a draw by name, with the dimensions of the unit draws each holds (for
#: ``known`` of :func:`posterior_draws` and :func:`mass_interval_narrowing`).
SOURCES: dict[str, tuple[int, ...]] = {
    "fit": (0, 1, 2),
    "full_power": (3,),
    "cda": (4,),
    "rho": (5,),
    "wind": (6,),
    "grade_bias": (7,),
    "coast_type": (8, 9),
}


@dataclass(frozen=True, kw_only=True)
class FitMoments:
    """The lumped road-load fit as the posterior needs it.

    Attributes
    ----------
    theta
        (C_air [1/m], c_r [-], δ [-]), the fit's posterior mean.
    covariance
        Its 3 × 3 covariance.
    prior_precision
        Diagonal of the fit's prior precision (0 for a flat prior), same order.
    coast_speed_mps
        Mean speed of the coasting samples of the fit [m/s].
    """

    theta: FloatArray
    covariance: FloatArray
    prior_precision: FloatArray
    coast_speed_mps: float


@dataclass(frozen=True, kw_only=True)
class PowerMoments:
    """The full-power envelope's specific power and how it depends on the fit.

    Attributes
    ----------
    power_per_mass_w_kg
        P/m [W/kg] computed with the road load ``theta``.
    sd_w_kg
        Standard error of P/m from the spread of p over the full-power samples [W/kg].
    theta
        The (C_air, c_r, δ) the envelope's p was computed with.
    sensitivity
        ∂p/∂θ averaged over the full-power samples: (v³ [m³/s³], g v cos α [m²/s³], v a
        [m²/s³]).
    speed_mps
        Mean speed of the full-power samples [m/s].
    highway_air_speed_mps
        The air speed at 80 km/h of the critical grade [m/s]: 80 km/h plus the head wind the
        estimate already carries (the own sensor's mean wind; none: 80 km/h). The posterior's
        wind is what is left around it.
    """

    power_per_mass_w_kg: float
    sd_w_kg: float
    theta: FloatArray
    sensitivity: FloatArray
    speed_mps: float
    highway_air_speed_mps: float = HIGHWAY_SPEED_MPS


@lru_cache(maxsize=4)
def _unit_draws(log2_n: int, seed: int) -> tuple[FloatArray, FloatArray]:
    """2**log2_n scrambled Sobol points u in (0, 1)^_DIMENSIONS (fixed for a seed) and their
    standard normal quantiles z (both read-only, computed once)."""
    points = qmc.Sobol(d=_DIMENSIONS, scramble=True, seed=seed).random_base2(log2_n)
    eps = 0.5 / points.shape[0]
    u: FloatArray = np.clip(points, eps, 1.0 - eps)
    z: FloatArray = ndtri(u)
    u.setflags(write=False)
    z.setflags(write=False)
    return u, z


def _sqrt_covariance(cov: FloatArray) -> FloatArray:
    """A matrix L with L Lᵀ = ``cov`` (symmetric square root; tolerates a singular cov)."""
    values, vectors = np.linalg.eigh(0.5 * (cov + cov.T))
    root: FloatArray = vectors * np.sqrt(np.clip(values, 0.0, None))
    return root


def friction_force_coefficients_n(settings: PosteriorSettings) -> tuple[float, float]:
    """(F0 [N], F1 [N·s/m]) of the in-gear engine friction at the wheels, F(v) = F0 + F1 v.

    The friction torque is linear in engine speed through the two points of
    ``friction_torque_nm`` at ``friction_speed_rpm``; in top gear the engine turns at
    ω = k v with k from ``top_gear_rpm_at_80kmh``, and the power balance gives the force at
    the wheels F = T(ω) ω / v = k T(k v).
    """
    (n1, n2), (t1, t2) = settings.friction_speed_rpm, settings.friction_torque_nm
    to_rad = 2.0 * math.pi / 60.0
    slope = (t2 - t1) / ((n2 - n1) * to_rad)
    k = settings.top_gear_rpm_at_80kmh * to_rad / HIGHWAY_SPEED_MPS
    return k * (t1 - slope * n1 * to_rad), k * k * slope


def posterior_draws(
    fit: FitMoments,
    power: PowerMoments | None,
    settings: PosteriorSettings,
    g_mps2: float,
    mass_range_kg: tuple[float, float],
    known: frozenset[str] = frozenset(),
) -> dict[str, FloatArray]:
    """Equally weighted draws of :data:`QUANTITIES` given the fit (and the full power).

    Without ``power`` the power and critical-grade draws are NaN. Masses are kept within
    ``mass_range_kg`` (the masses the method considers at all). The unknowns named in
    ``known`` (keys of :data:`SOURCES`) are held at their centre: their normal draws at 0,
    the in-gear friction at its mean over the coast-type mixture.
    """
    u, z = _unit_draws(settings.draws_log2, settings.sobol_seed)
    if known:
        dims = [d for name in known for d in SOURCES[name]]
        z = z.copy()
        z[:, dims] = 0.0
    cov = settings.fit_covariance_scale * np.asarray(fit.covariance, dtype=np.float64)
    noise = z[:, :3] @ _sqrt_covariance(cov).T
    cda = settings.cda_median_m2 * np.exp(settings.cda_log_sd * z[:, 4])
    rho = np.clip(settings.rho_kg_m3 + settings.rho_sd_kg_m3 * z[:, 5], 0.5, None)
    wind = settings.wind_sd_mps * z[:, 6]
    bias = settings.grade_bias_sd_pct / 100.0 * z[:, 7]
    lo, hi = settings.friction_scale_range
    if "coast_type" in known:
        friction = np.full(u.shape[0], settings.in_gear_probability * 0.5 * (lo + hi))
    else:
        friction = np.where(u[:, 8] < settings.in_gear_probability, lo + (hi - lo) * u[:, 9], 0.0)
    f0, f1 = friction_force_coefficients_n(settings)
    v = fit.coast_speed_mps
    half_rho_cda = 0.5 * rho * cda
    # Nuisance terms of the coasts' y per unit true C_air (wind, friction) and absolute (bias).
    per_c = np.zeros((u.shape[0], 3))
    per_c[:, 0] = wind / v + friction * f1 / (2.0 * v) / half_rho_cda
    per_c[:, 1] = (wind * v + wind**2 + friction * (f0 + 0.5 * f1 * v) / half_rho_cda) / g_mps2
    absolute = np.zeros((u.shape[0], 3))
    absolute[:, 1] = -bias
    gain = np.eye(3) - np.asarray(fit.covariance) @ np.diag(fit.prior_precision)
    shift_c, shift_abs = per_c @ gain.T, absolute @ gain.T
    theta = np.asarray(fit.theta, dtype=np.float64)
    c_true = (theta[0] - shift_abs[:, 0] + noise[:, 0]) / (1.0 + shift_c[:, 0])
    c_true = np.clip(c_true, half_rho_cda / mass_range_kg[1], half_rho_cda / mass_range_kg[0])
    true = theta - c_true[:, None] * shift_c - shift_abs + noise
    true[:, 0] = c_true
    mass = half_rho_cda / c_true
    out = {"mass_kg": mass, "c_air": c_true, "c_r": true[:, 1]}
    nan = np.full(mass.size, np.nan)
    out["max_power_w"], out["critical_grade_pct"] = nan, nan
    if power is not None and math.isfinite(power.power_per_mass_w_kg):
        vp = power.speed_mps
        p = (
            power.power_per_mass_w_kg
            + (true - power.theta) @ power.sensitivity
            - g_mps2 * vp * bias
            + c_true * (2.0 * wind * vp**2 + wind**2 * vp)
            + power.sd_w_kg * z[:, 3]
        )
        v80, air80 = HIGHWAY_SPEED_MPS, power.highway_air_speed_mps + wind
        out["max_power_w"] = mass * p
        out["critical_grade_pct"] = 100.0 * (
            p / (v80 * g_mps2) - true[:, 1] - c_true * air80 * np.abs(air80) / g_mps2
        )
    return out


def central_intervals(
    draws: Mapping[str, FloatArray], levels_pct: Sequence[str]
) -> dict[str, dict[str, list[float]]]:
    """Central intervals per quantity and level (``"90"`` → the 5 % and 95 % quantiles);
    a quantity without finite draws is left out."""
    out: dict[str, dict[str, list[float]]] = {}
    for name, x in draws.items():
        finite = x[np.isfinite(x)]
        if not finite.size:
            continue
        out[name] = {}
        for level in levels_pct:
            tail = 0.5 * (1.0 - float(level) / 100.0)
            lo, hi = np.quantile(finite, [tail, 1.0 - tail])
            out[name][level] = [float(lo), float(hi)]
    return out


def mass_interval_narrowing(
    fit: FitMoments,
    settings: PosteriorSettings,
    g_mps2: float,
    mass_range_kg: tuple[float, float],
) -> dict[str, float]:
    """By how much each unknown of :data:`SOURCES` widens the central 90 % mass interval: the
    share [0…1] of its log-width that goes when that unknown alone is known (held at its
    centre, :func:`posterior_draws`), per source that bears on the mass (not the full-power
    noise). Shares need not add up to 1: the unknowns interact through 1/C_air."""

    def log_width(known: frozenset[str]) -> float:
        mass = posterior_draws(fit, None, settings, g_mps2, mass_range_kg, known)["mass_kg"]
        lo, hi = np.quantile(mass, [0.05, 0.95])
        return float(np.log(hi / lo))

    full = log_width(frozenset())
    if not full > 0:
        return {}
    return {
        name: max(0.0, 1.0 - log_width(frozenset({name})) / full)
        for name in SOURCES
        if name != "full_power"
    }


def within_rel(interval: Sequence[float], centre: float, rel: float) -> bool:
    """Whether ``interval`` lies within ``centre`` (1 ± ``rel``)."""
    lo, hi = interval
    return bool(centre * (1.0 - rel) <= lo and hi <= centre * (1.0 + rel))
