"""Diagnostics of the robust method: where an assumption looks violated or the answer is set by
the prior (issue 18 item 4).

Each diagnostic reads what the fit already used — the accepted coasts' samples, the final
road-load fit, the consensus's candidates and the C_air interval — and returns
:class:`~vahead_cli.estimation.types.WarningRecord` records (a stable code and one sentence).
They change no estimate.

Codes:

- ``in_gear_coast``: the coasts' fit residual falls with speed, or the effective c_r lies far
  above its prior: a drag growing with speed besides the air (engine friction of an in-gear
  coast rises with the engine speed) or a large speed-independent one — the fitted C_air then
  holds engine drag and the mass comes out low;
- ``few_coasts``: too little accepted coasting time for the fit to check itself;
- ``small_speed_span``: the accepted coasts span too small a speed range to separate C_air v²
  from g c_r, and the fit's covariance says the c_r prior alone moves C_air (and the mass)
  by more than the issue's ±35 %;
- ``light_throttle``: the least-negative-κ consensus decided on a minority of the vote while a
  more negative cluster holds more (a light throttle makes κ less negative, as a free coast
  against braking; the mass then comes out high), or the effective c_r lies far below its
  prior (a propulsive force in the coasts);
- ``prior_dominated``: the final 90 % mass interval is wider than the trusted ±25 %
  (``PosteriorSettings.trusted_rel_halfwidth``): the log does not fix the mass, and the
  sentence names the unknowns whose knowledge would narrow the interval most
  (:func:`~vahead_cli.estimation.posterior.mass_interval_narrowing`) and what gives each.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from vahead_cli.arrays import BoolArray, FloatArray
from vahead_cli.estimation.posterior import within_rel
from vahead_cli.estimation.types import WarningRecord
from vahead_cli.physics import sin_cos_grade


@dataclass(frozen=True, kw_only=True)
class DiagnosticSettings:
    """Thresholds of the robust method's diagnostics (measured on the varied set of
    scripts/accuracy.py: docs/accuracy.md, "Warnings").

    Attributes
    ----------
    residual_slope_z
        ``in_gear_coast`` when the least-squares slope of the fit residual against speed is
        below −this × its standard error: 3.0. At 2.0 it fired on 10 of 75 segments of the
        varied set, 6 of 29 in gear and 4 of 46 freewheel: the slope's z lies within ±2.8 on
        freewheel and in-gear segments alike (the map grade's error, correlated over hundreds
        of metres, is larger than the 2 s correlation the standard error assumes). Over the
        1–5 km/h a coast spans, a drag ∝ v that C_air v² + g c_r absorb leaves a residual of
        ≈ 2·10⁻⁴ m/s² (a 40 t truck's 1.2 kN of engine drag), thirty times below the map's
        grade noise: one-sided 3 σ keeps the test for long coasts over a wide speed range.
    cr_excess_z
        ``in_gear_coast`` when the fitted effective c_r exceeds the prior mean by more than
        this many prior standard deviations; ``light_throttle`` when it falls as far below:
        2.0. An in-gear coast's engine friction (≈ 120–300 N·m, ≈ 1–1.5 kN at the wheels in
        top gear) adds 0.005–0.0075 to a 20 t truck's c_r, 3–5 prior σ (0.0015); tyre c_r
        alone stays within ≈ ±1 σ of 0.0075 (0.005–0.009).
    min_coast_time_s
        ``few_coasts`` below this much accepted coasting time [s]: 15. The fit's samples are
        correlated over ``noise_correlation_s`` (2 s), so 15 s are ≈ 7 independent
        observations for three parameters and the noise — the fewest that leave a check of
        the fit and of which intervals are coasts. Measured on the varied set at seeds 1
        and 2 (150 segments): 10 s flags 22 of the 53 mass errors beyond 30 % at 27 false
        alarms of 97, 15 s 27 at 35, 20 s 30 at 40; the first rule (fewer than 2 coasts or
        less than 30 s) fired on 42 of 75 segments.
    split_halfwidth
        ``small_speed_span`` when the c_r prior alone moves C_air by more than this share
        at 90 %: 0.5 — its lower bound then halves C_air and so doubles the mass: the mass
        is not known. Measured from the fit's covariance: the part of C_air's posterior
        standard deviation that is its correlation with c_r, |ρ(C_air, c_r)| σ(C_air) / C_air,
        × 1.645. The accepted coasts span 1–5 km/h on most segments, so ρ ≈ −0.95…−0.99
        nearly everywhere (the c_r prior separates them); what singles a segment out is how
        far that moves its C_air (a heavy truck's or a tail wind's small air term against
        g c_r). The error it predicts is a mass too high (C_air too low): on the varied set at
        seeds 1 and 2, 0.35 (the issue's median half-width) flags 19 of the 20 masses more
        than 30 % high at 49 false alarms of 120, 0.5 14 at 17, 0.7 6 at 1.
    light_throttle_max_share
        ``light_throttle`` when the accepted cluster holds less than this share of the
        plausible candidates' vote while a more negative cluster holds more: 0.5 (the
        consensus accepts from ``RobustSettings.consensus_min_share`` = 0.35 on; below a
        majority its choice rests on the assumption that no interval is throttled).
    named_min_share
        ``prior_dominated`` names an unknown when knowing it alone narrows the 90 % mass
        interval's log-width by at least this share: 0.1 — less would not bring an
        untrusted interval near ±25 %, so it is not worth a vehicle-file entry; at most
        ``named_max`` = 3 are named, the largest first.
    """

    residual_slope_z: float = 3.0
    cr_excess_z: float = 2.0
    min_coast_time_s: float = 15.0
    split_halfwidth: float = 0.5
    light_throttle_max_share: float = 0.5
    named_min_share: float = 0.1
    named_max: int = 3


#: Two-sided 90 % normal quantile.
Z90 = 1.645


@dataclass(frozen=True, kw_only=True)
class CoastEvidence:
    """What the robust fit used, for the diagnostics.

    Attributes
    ----------
    speed_mps, accel_mps2, grade_pct
        The accepted coasts' samples the fit used.
    coast_durations_s
        Duration of each accepted coast [s].
    kappa_mean_per_m
        κ̄ [1/m] of each plausible candidate.
    vote_mps
        Each plausible candidate's vote in the consensus [m/s].
    accepted
        Whether each plausible candidate is accepted.
    """

    speed_mps: FloatArray
    accel_mps2: FloatArray
    grade_pct: FloatArray
    coast_durations_s: FloatArray
    kappa_mean_per_m: FloatArray
    vote_mps: FloatArray
    accepted: BoolArray


@dataclass(frozen=True, kw_only=True)
class FitView:
    """The final road-load fit and its context.

    Attributes
    ----------
    c_air_per_m, cr, inertia
        Fitted C_air [1/m], effective c_r [-] and δ [-].
    covariance
        Posterior covariance of (C_air, c_r, δ) [1/m, -, -].
    c_air_interval_per_m
        The C_air interval behind the mass interval [1/m].
    cr_prior, cr_prior_sd
        The c_r prior [-].
    g_mps2
        Gravity [m/s²].
    noise_correlation_s, sample_time_s
        Residual correlation time and sample time [s].
    """

    c_air_per_m: float
    cr: float
    inertia: float
    covariance: FloatArray
    c_air_interval_per_m: tuple[float, float]
    cr_prior: float
    cr_prior_sd: float
    g_mps2: float
    noise_correlation_s: float
    sample_time_s: float


def diagnose(
    evidence: CoastEvidence, fit: FitView, settings: DiagnosticSettings
) -> list[WarningRecord]:
    """Every diagnostic's warnings, in the order of the module docstring."""
    out = _in_gear(evidence, fit, settings)
    out += _few_coasts(evidence, settings)
    out += _speed_span(evidence, fit, settings)
    out += _light_throttle(evidence, fit, settings)
    return out


def no_fit_diagnoses(n_candidates: int) -> list[WarningRecord]:
    """The warning of a target without a usable road-load fit: no mass."""
    return [
        WarningRecord(
            code="few_coasts",
            message=(
                f"{n_candidates} coasting candidate(s) and no usable road-load fit: "
                "the mass is not known."
            ),
        )
    ]


def residual_speed_slope(evidence: CoastEvidence, fit: FitView) -> tuple[float, float]:
    """Least-squares slope of the fit residual against speed [1/s] and its standard error.

    The residual is y − ŷ with y = a + g sin α and ŷ = −C_air v² − g c_r cos α − δ a;
    samples within ``noise_correlation_s`` count as one. NaN when it cannot be computed.
    """
    v = np.asarray(evidence.speed_mps, dtype=np.float64)
    a = np.asarray(evidence.accel_mps2, dtype=np.float64)
    sin_a, cos_a = sin_cos_grade(np.asarray(evidence.grade_pct, dtype=np.float64))
    ok = np.isfinite(v) & np.isfinite(a) & np.isfinite(sin_a)
    if ok.sum() < 10:
        return math.nan, math.nan
    v, a, sin_a, cos_a = v[ok], a[ok], sin_a[ok], cos_a[ok]
    g = fit.g_mps2
    resid = a + g * sin_a + fit.c_air_per_m * v**2 + g * fit.cr * cos_a + fit.inertia * a
    vc = v - v.mean()
    sxx = float(vc @ vc)
    if not sxx > 0:
        return math.nan, math.nan
    slope = float(vc @ (resid - resid.mean())) / sxx
    sigma2 = float(np.mean((resid - resid.mean() - slope * vc) ** 2))
    n_corr = max(fit.noise_correlation_s / fit.sample_time_s, 1.0)
    return slope, math.sqrt(sigma2 * n_corr / sxx)


def _in_gear(evidence: CoastEvidence, fit: FitView, s: DiagnosticSettings) -> list[WarningRecord]:
    slope, se = residual_speed_slope(evidence, fit)
    cr_z = (fit.cr - fit.cr_prior) / fit.cr_prior_sd
    reasons = []
    if math.isfinite(slope) and se > 0 and slope < -s.residual_slope_z * se:
        reasons.append(
            f"the coasts' residual falls with speed ({slope:.2g} ± {se:.1g} m/s² per m/s)"
        )
    if cr_z > s.cr_excess_z:
        reasons.append(
            f"the effective c_r {fit.cr:.4f} lies {cr_z:.1f} σ above its prior {fit.cr_prior:.4f}"
        )
    if not reasons:
        return []
    return [
        WarningRecord(
            code="in_gear_coast",
            message=(
                _sentence(reasons)
                + ": the coasts may be in gear (engine drag growing with speed mimics air "
                "drag), so C_air may hold engine drag and the mass may be low."
            ),
        )
    ]


def _sentence(reasons: list[str]) -> str:
    text = "; ".join(reasons)
    return text[:1].upper() + text[1:]


def _few_coasts(evidence: CoastEvidence, s: DiagnosticSettings) -> list[WarningRecord]:
    n = int(evidence.coast_durations_s.size)
    total = float(np.sum(evidence.coast_durations_s))
    if total >= s.min_coast_time_s:
        return []
    return [
        WarningRecord(
            code="few_coasts",
            message=(
                f"{n} accepted coast(s), {total:.0f} s in all (at least "
                f"{s.min_coast_time_s:.0f} s needed): the fit rests on a few independent "
                "samples and nothing checks which intervals are coasts."
            ),
        )
    ]


def cr_split_share(fit: FitView) -> tuple[float, float]:
    """How much the c_r prior moves C_air: (|ρ(C_air, c_r)| σ(C_air) / C_air, ρ).

    From the fit's posterior covariance: the part of C_air's relative standard deviation
    that is its correlation with c_r (NaN when it cannot be computed).
    """
    cov = np.asarray(fit.covariance, dtype=np.float64)
    var_c, var_r = float(cov[0, 0]), float(cov[1, 1])
    if not (var_c > 0 and var_r > 0 and fit.c_air_per_m > 0):
        return math.nan, math.nan
    rho = float(cov[0, 1]) / math.sqrt(var_c * var_r)
    return abs(rho) * math.sqrt(var_c) / fit.c_air_per_m, rho


def _speed_span(
    evidence: CoastEvidence, fit: FitView, s: DiagnosticSettings
) -> list[WarningRecord]:
    rel_sd, rho = cr_split_share(fit)
    if not (math.isfinite(rel_sd) and Z90 * rel_sd > s.split_halfwidth):
        return []
    v = evidence.speed_mps[np.isfinite(evidence.speed_mps)]
    lo, hi = np.percentile(v, [5.0, 95.0]) if v.size else (math.nan, math.nan)
    return [
        WarningRecord(
            code="small_speed_span",
            message=(
                f"The coasts span {(hi - lo) * 3.6:.0f} km/h ({lo * 3.6:.0f}–{hi * 3.6:.0f} "
                f"km/h), too little to separate C_air from c_r (correlation {rho:.2f}): the c_r "
                "prior and map-grade errors of a few 0.01 % decide the split, and the c_r "
                f"prior alone (±{fit.cr_prior_sd:.4f}) moves C_air and the mass by "
                f"±{100 * Z90 * rel_sd:.0f} % at 90 %; the mass may be far too high."
            ),
        )
    ]


def _light_throttle(
    evidence: CoastEvidence, fit: FitView, s: DiagnosticSettings
) -> list[WarningRecord]:
    reasons = []
    w, acc = evidence.vote_mps, evidence.accepted
    total = float(w.sum())
    if total > 0 and acc.any():
        share = float(w[acc].sum()) / total
        more_negative = ~acc & (evidence.kappa_mean_per_m < evidence.kappa_mean_per_m[acc].min())
        if share < s.light_throttle_max_share and w[more_negative].sum() > w[acc].sum():
            reasons.append(
                f"the accepted coasts hold {100 * share:.0f} % of the vote and more negative "
                f"intervals {100 * w[more_negative].sum() / total:.0f} %"
            )
    cr_z = (fit.cr - fit.cr_prior) / fit.cr_prior_sd
    if cr_z < -s.cr_excess_z:
        reasons.append(
            f"the effective c_r {fit.cr:.4f} lies {-cr_z:.1f} σ below its prior {fit.cr_prior:.4f}"
        )
    if not reasons:
        return []
    return [
        WarningRecord(
            code="light_throttle",
            message=(
                _sentence(reasons)
                + ": the accepted intervals may be on a light throttle, so the mass may be high."
            ),
        )
    ]


#: What tells the method each unknown of the mass interval (keys of
#: :data:`~vahead_cli.estimation.posterior.SOURCES`), for ``prior_dominated``'s sentence.
SOURCE_REMEDIES: dict[str, str] = {
    "fit": "the coasts' road load and its air/tyre split (vehicle file: cr)",
    "cda": "C_d·A (vehicle file: cd, front_area_m2)",
    "rho": "ρ (vehicle file: rho_kg_m3, or the own truck's AMB)",
    "wind": "the wind (the own truck's CAN as a sensor)",
    "grade_bias": "the map grade's bias (the own truck's CAN as a sensor)",
    "coast_type": "in-gear or freewheel coasting",
}


def prior_dominated(
    mass_kg: float,
    mass_90_kg: tuple[float, float],
    narrowing: dict[str, float],
    trusted_rel_halfwidth: float,
    s: DiagnosticSettings,
) -> list[WarningRecord]:
    """``prior_dominated`` when the final 90 % mass interval ``mass_90_kg`` [kg] is not within
    ``mass_kg`` (1 ± ``trusted_rel_halfwidth``); ``narrowing`` = each unknown's share of
    the interval's log-width
    (:func:`~vahead_cli.estimation.posterior.mass_interval_narrowing`)."""
    lo, hi = mass_90_kg
    if not (mass_kg > 0 and hi >= lo > 0):
        return []
    if within_rel(mass_90_kg, mass_kg, trusted_rel_halfwidth):
        return []
    named = sorted(
        ((share, name) for name, share in narrowing.items() if share >= s.named_min_share),
        reverse=True,
    )[: s.named_max]
    if named:
        what = "Known alone, each would narrow it: " + ", ".join(
            f"{SOURCE_REMEDIES[name]} {100 * share:.0f} %" for share, name in named
        )
    else:
        what = "No single unknown decides it"
    return [
        WarningRecord(
            code="prior_dominated",
            message=(
                f"The 90 % mass interval {lo / 1000:.1f}–{hi / 1000:.1f} t "
                f"({100 * (lo / mass_kg - 1):+.0f}…{100 * (hi / mass_kg - 1):+.0f} %) is wider "
                f"than ±{100 * trusted_rel_halfwidth:.0f} %: the log does not fix the mass. "
                f"{what}."
            ),
        )
    ]
