"""The types every estimation method shares: settings, results and the method protocol.

Settings are frozen, keyword-only dataclasses with every threshold's source; variants via
:func:`dataclasses.replace`. A method (:mod:`~vahead_cli.estimation.thesis`,
:mod:`~vahead_cli.estimation.robust`, :mod:`~vahead_cli.estimation.slettengren`) is a
:class:`TrackEstimator`: a track and the settings in, a :class:`TrackResult` out. The methods
share this module (and physics, filters, detect) and nothing of each other.
"""

from __future__ import annotations

from collections.abc import Callable
from collections.abc import Set as AbstractSet
from dataclasses import dataclass, field, replace
from typing import Protocol

import numpy as np
import pandas as pd

from vahead_cli.arrays import FloatArray
from vahead_cli.estimation.ambient import OwnSensorUse
from vahead_cli.estimation.filters import KalmanSettings
from vahead_cli.frame.drive import DriveFrame
from vahead_cli.frame.normalise import NormaliseSettings, Track
from vahead_cli.physics import VehicleParams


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


@dataclass(frozen=True, kw_only=True)
class RobustSettings:
    """The robust method (``--method robust``, formerly ``vahead``; docs/accuracy.md): physics
    tests, lumped fit.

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
        0.020). Applied as a soft gate (issue 18: a hard test flips on rounding noise): the
        interval's weight rises from 0 to 1 over ``hold_max_accel_mps2`` (1 ± ``hold_ramp_rel``).
    hold_ramp_rel
        Half-width of that ramp, relative: 0.5 (0.005–0.015 m/s²). The trend of a 20 s
        interval from a 1 mm/s-rounded speed moves by ≈ 1e-4 m/s², so the ramp is a hundred
        times wider than the rounding; the retarder-held intervals measured above lie
        below 0.010 for 90 %, below 0.005 for the half of them that the ramp still fully
        drops.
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
        CoastingSettings.accept_rel_tol).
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
        over all candidates so far. Soft (issue 18): membership and share are tapered, see
        the next three fields.
    consensus_taper_rel
        The cluster window's membership is 1 within ``consensus_rel_tol`` − this of the centre,
        0 beyond ``consensus_rel_tol`` + this, a half cosine between: 0.1 (0.15–0.35; one
        half at the old hard edge 0.25). Narrower than the spread of one vehicle's coasts
        (wind ±3 m/s: ±27 % of the air force), wide enough that the κ̄ change of a rounded
        log (≈ 1e-3 relative) moves a weight by < 1 %.
    consensus_share_ramp
        A centre is acceptable to the degree its window's vote share reaches
        ``consensus_min_share``: a ramp ± this around it, 0.05 (0.30–0.40). Between the
        0.2 / 0.35 / 0.5 studied above; one candidate's vote near the threshold moves the
        choice gradually instead of switching it.
    centre_min_vote_mps
        A candidate is a possible cluster centre to the degree its own vote reaches this
        [m/s]: 0.1 — the speed change of a 3 s interval (the detector's shortest) at the
        coasts' median trend 0.02 m/s² is 0.06 m/s: a candidate at the detection limit,
        which appears or not with a rounding, cannot move the centre.
    full_weight_duration_s
        A candidate's samples count in the fit with a weight rising from 0 at 0 s to 1 at
        this duration [s]: 6, twice the detector's 3 s minimum
        (``CoastingSettings.min_duration_s``), so a run that just passes or just fails that
        gate changes the fit only a little.
    plausible_mass_kg
        Implied mass range [kg] (through the prior C_dA and ρ) for an interval to count at
        all: 3.5–80 t — from the lightest truck to a heavy combination. The mass interval is
        clipped to it too (where the C_air interval reaches towards 0, its upper bound would
        otherwise be hundreds of tonnes). Applied as a soft gate with ``plausible_taper_rel``.
    plausible_taper_rel
        The implied-mass gate's weight falls from 1 to 0 over plausible_mass_kg (1 ± this):
        0.1 (e.g. 72–88 t at the upper end) — the prior's own C_dA spread is ±40 %, so a
        hard edge there is not physics.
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
        Seconds dropped from the end of every candidate interval, for the fit and the coasting
        flags: 3. An interval that ended because κ̂ left its gates while speed and acceleration
        still passed ends about one filter time constant (3 s) after the situation changed —
        the samples after a cruise controller resumes are not a coast. Without a downhill
        gate (``coast_max_grade_pct``) this is how most coasts end; on the constructed drives
        of tests/test_robust.py it removes a +3 % C_air bias, on the simulated set it is
        neutral (mass MAE 27.4 / 28.2 % without / with, seed 1). Dropped from every interval,
        not only from those that ended on κ̂ (issue 18): that yes/no switched 4.6 s of a
        coast in or out when κ̂ left its gate 1.6 s earlier or later, and moved drive dsc1's
        mass by 1.6 % between its CSV and its MCAP (0.3 % with every interval trimmed).
    noise_correlation_s
        Residuals within this time [s] count as one observation in the covariance: 2 s, half
        the acceleration smoothing window (its noise is correlated over that time).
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
    full_power_min_speed_loss_mps
        The envelope's P/m is the engine's limit only once the truck has lost this much speed
        [m/s] on a climb (within one run of the full-power search's uphill gates, from the
        run's highest speed): 0.5 (1.8 km/h). A truck that keeps its speed on every climb may
        never have used its full power, and the highest p it showed is a lower bound, not P/m
        (issue 18: a 14 W/kg truck cruising over ≤ 1.3 % climbs gave 7.6 W/kg, the critical
        grade −3.6 pp). A cruise controller holds the set speed as long as the power allows:
        the varied set's cruising-only segment (gear0) lost 0.15 m/s with the sensors' noise,
        its segments with full-power climbs 1.5–5 m/s; a truck on a climb only just above its
        critical grade loses little (tests/synth.py's 250 kW truck, 0.3 % above: 0.95 m/s),
        so the threshold sits between the noise and that.
    """

    rho_kg_m3: float = 1.225
    rho_range_kg_m3: tuple[float, float] = (1.14, 1.34)
    cda_range_m2: tuple[float, float] = (5.76, 13.2)
    known_rho_rel_tol: float = 0.035
    known_cda_rel_tol: float = 0.10
    hold_max_accel_mps2: float = 0.01
    hold_ramp_rel: float = 0.5
    coast_max_grade_pct: float = 3.0
    consensus_rel_tol: float = 0.25
    consensus_min_share: float = 0.35
    consensus_taper_rel: float = 0.1
    consensus_share_ramp: float = 0.05
    centre_min_vote_mps: float = 0.1
    full_weight_duration_s: float = 6.0
    plausible_mass_kg: tuple[float, float] = (3_500.0, 80_000.0)
    plausible_taper_rel: float = 0.1
    cr_prior: float = 0.0075
    cr_prior_sd: float = 0.0015
    known_cr_prior_sd: float = 0.0005
    inertia_prior: float = 0.03
    inertia_prior_sd: float = 0.015
    fit_tail_trim_s: float = 3.0
    noise_correlation_s: float = 2.0
    full_power_min_grade_pct: float = 0.4
    full_power_min_speed_mps: float = 60.0 / 3.6
    full_power_rel_tol: float = 0.08
    full_power_min_duration_s: float = 2.0
    full_power_min_speed_loss_mps: float = 0.5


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
class PosteriorSettings:
    """The posterior behind the robust fit (:mod:`~vahead_cli.estimation.posterior`): the
    distributions of what the log cannot show, each from physics or the literature — none is
    fitted to the simulated drives (docs/accuracy.md, "Calibrated intervals").

    Attributes
    ----------
    cda_median_m2, cda_log_sd
        C_d·A of tractor-semitrailers, lognormal: median 7.0 m², log-sd 0.15. The median is
        Table 4.1's 0.7 · 10 m² (the EPA GHG rule's average conventional high-roof tractor-
        trailer has C_d 0.69, NRC 2010 "Technologies and Approaches to Reducing the Fuel
        Consumption of Medium- and Heavy-Duty Vehicles", Table G-1). The spread: Table G-1's
        C_d of current tractor-trailers runs from 0.55 (advanced SmartWay) to 0.77 (a classic
        conventional without aero features), ln(0.77/0.55)/2 = 0.17 as the 90 % half-range
        (σ 0.10); frontal areas of 9–12 m² (Table 7.2) as a uniform log spread (σ 0.08):
        together σ 0.13, rounded up to 0.15 for crosswind yaw (+5–15 % C_d at 5–10°). Table
        7.2's C_d 0.64–1.1 (Wong 2008) includes rigid trucks with drawbar trailers and older
        cab-overs: its upper end lies at +2.3 σ.
    known_cda_log_sd
        Log-sd of C_d·A when a vehicle file gives C_d and A: 0.06 (a zero-yaw data-sheet value;
        crosswind yaw of 5–10° adds 5–15 %, RobustSettings.known_cda_rel_tol).
    rho_kg_m3, rho_sd_kg_m3
        Road air density, normal: 1.225 ± 0.055 kg/m³ — ISA sea level at 15 °C; road air at
        −10…+35 °C and 0–500 m spans 1.14–1.34 (RobustSettings.rho_range_kg_m3), a uniform
        spread over it has σ 0.058.
    known_rho_rel_sd
        Relative sd of ρ when a vehicle file gives it: 0.02, a temperature known within ±6 K
        (6 K / 288 K) at 1σ.
    wind_sd_mps
        Wind along the road (head wind positive), normal: sd 2.0 m/s. Mean 10 m wind speed over
        European land is 3–5 m/s; at a truck's 2–3 m height the log profile (z0 ≈ 0.1 m) keeps
        ≈ 0.75 of it, and the along-road component of a wind of random direction has the rms
        U/√2: 1.6–2.6 m/s.
    grade_bias_sd_pct
        Bias of the map grade over the coasts and pulls, normal: sd 0.15 %. GPS/map road-grade
        profiles of heavy-vehicle studies agree with surveyed grades to ≈ 0.2–0.3 % rms, with
        errors correlated over 1–3 km (the map-bias class of docs/accuracy.md: 0.15 and 0.30 %
        over 3 and 2 km); the full-power pulls of a drive, which set the critical grade, span
        ≥ 3 such stretches: 0.25 / √3 ≈ 0.15. It cannot be a constant offset of the whole map:
        over 10 km a 0.15 % offset is a 15 m height error.
    in_gear_probability
        Probability that the target coasts in gear rather than freewheeling: 0.5. Eco-roll /
        freewheel functions come with most new European long-haul trucks since 2012 (Volvo
        I-Roll, Scania Eco-roll, Mercedes EcoRoll), older trucks and drivers who keep the gear
        coast with the engine's drag: no fleet share is known, so even odds.
    friction_torque_nm, friction_speed_rpm
        Engine friction torque of a 13 l diesel, linear in engine speed: 120 N·m at 600 rpm to
        300 N·m at 1900 rpm (measured friction maps, issue 18).
    top_gear_rpm_at_80kmh
        Engine speed in top gear at 80 km/h: 1200 rpm (a 2.7 axle on 0.5 m wheels with a direct
        top gear: 22.2 m/s / 0.5 m · 2.7 = 120 rad/s). With the friction map that is ≈ 1.15 kN
        at the wheels at 80 km/h, growing ≈ 42 N per m/s.
    friction_scale_range
        The friction of an in-gear coast relative to the 13 l map, uniform: 0.7–1.3 (engines of
        9–16 l; friction mean effective pressure is roughly the same, friction torque scales
        with the displacement).
    fit_covariance_scale
        Factor on the fit's covariance: 1.0. The fit already counts samples within
        RobustSettings.noise_correlation_s as one; the calibration (docs/accuracy.md) checks
        that this is neither too narrow nor too wide.
    draws_log2, sobol_seed
        2**12 = 4096 quasi-random draws (scrambled Sobol, fixed seed 18): the 5 % quantile
        then rests on ≈ 200 draws; fixed, so the same input gives the same interval.
    levels_pct
        Central interval levels [%] of the summary's ``intervals``: 50 and 90 (DESIGN.md).
    trusted_rel_halfwidth
        ``trusted_from_s`` is the first time the 90 % mass interval lies within the mass
        estimate ± this fraction: 0.25 (issue 18).
    """

    cda_median_m2: float = 7.0
    cda_log_sd: float = 0.15
    known_cda_log_sd: float = 0.06
    rho_kg_m3: float = 1.225
    rho_sd_kg_m3: float = 0.055
    known_rho_rel_sd: float = 0.02
    wind_sd_mps: float = 2.0
    grade_bias_sd_pct: float = 0.15
    in_gear_probability: float = 0.5
    friction_torque_nm: tuple[float, float] = (120.0, 300.0)
    friction_speed_rpm: tuple[float, float] = (600.0, 1900.0)
    top_gear_rpm_at_80kmh: float = 1200.0
    friction_scale_range: tuple[float, float] = (0.7, 1.3)
    fit_covariance_scale: float = 1.0
    draws_log2: int = 12
    sobol_seed: int = 18
    levels_pct: tuple[str, ...] = ("50", "90")
    trusted_rel_halfwidth: float = 0.25


def known_posterior(
    posterior: PosteriorSettings, params: VehicleParams, known: AbstractSet[str]
) -> PosteriorSettings:
    """The posterior's priors where the vehicle's parameters ``known`` are given (as
    :func:`known_priors`): ``rho_kg_m3`` centres ρ with ``known_rho_rel_sd``, ``cd`` with
    ``front_area_m2`` centre C_d·A on ``params.drag_area_m2`` with ``known_cda_log_sd``."""
    if "rho_kg_m3" in known:
        rho = params.rho_kg_m3
        posterior = replace(posterior, rho_kg_m3=rho, rho_sd_kg_m3=rho * posterior.known_rho_rel_sd)
    if {"cd", "front_area_m2"} <= known:
        posterior = replace(
            posterior, cda_median_m2=params.drag_area_m2, cda_log_sd=posterior.known_cda_log_sd
        )
    return posterior


#: Per-sample columns of estimates.csv after t_s and target_id (DESIGN.md order).
SAMPLE_COLUMNS: tuple[str, ...] = (
    "target_speed_mps",
    "target_accel_mps2",
    "target_grade_pct",
    "kappa",
    "kappa_filtered",
    "kappa_rate",
    "f_nominal_n",
    "coasting",
    "full_power",
    "mass_kg",
    "max_force_n",
    "max_power_w",
    "critical_grade_pct_estimated",
    "critical_grade_pct_measured",
)


@dataclass(frozen=True, kw_only=True)
class AnalysisSettings:
    """Every parameter of one analysis; variants via :func:`dataclasses.replace`."""

    vehicle: VehicleParams = field(default_factory=VehicleParams)
    kalman: KalmanSettings = field(default_factory=KalmanSettings)
    coasting: CoastingSettings = field(default_factory=CoastingSettings)
    full_power: FullPowerSettings = field(default_factory=FullPowerSettings)
    estimator: EstimatorSettings = field(default_factory=EstimatorSettings)
    normalise: NormaliseSettings = field(default_factory=NormaliseSettings)
    robust: RobustSettings = field(default_factory=RobustSettings)
    posterior: PosteriorSettings = field(default_factory=PosteriorSettings)
    #: The own truck as a sensor (issue 22; ``--no-own-sensor`` sets ``enabled`` False).
    own_sensor: OwnSensorUse = field(default_factory=OwnSensorUse)

    def flat(self) -> dict[str, float | str]:
        """All parameters as one flat ``section.name -> value`` dict (results.json "params")."""
        out: dict[str, float | str] = {}
        sections = (
            "vehicle",
            "kalman",
            "coasting",
            "full_power",
            "estimator",
            "normalise",
            "robust",
            "posterior",
        )
        for section in sections:
            obj = getattr(self, section)
            for name, value in vars(obj).items():
                out[f"{section}.{name}"] = (
                    list(value) if isinstance(value, tuple) else value  # type: ignore[assignment]
                )
        return out


@dataclass(frozen=True, kw_only=True)
class CoastingInterval:
    """One finished coasting candidate interval (figure 4.3)."""

    t_start_s: float
    t_end_s: float
    kappa_mean: float
    accepted: bool
    #: Accepted: the mass estimate after its update [kg]. Rejected: the mass its own κ mean
    #: implies (−½ρC_dA/κ̄), shown for diagnosis; the update was discarded.
    mass_kg: float


@dataclass(frozen=True, kw_only=True)
class FullPowerInterval:
    """One full-power interval and the max-force estimate after it."""

    t_start_s: float
    t_end_s: float
    max_force_n: float


@dataclass(frozen=True, kw_only=True)
class WarningRecord:
    """A violated assumption or a prior-dominated answer of one target (results.json's
    ``warnings``, DESIGN.md): what the methods' diagnostics give and the run folder reads and
    writes."""

    #: Stable identifier for scripts (``"prior_dominated"``).
    code: str
    #: One sentence for people.
    message: str

    def to_json(self) -> dict[str, str]:
        """``{"code", "message"}``: the object of results.json (and of a method's summary)."""
        return {"code": self.code, "message": self.message}


@dataclass(frozen=True, kw_only=True)
class TrackResult:
    """Estimates of one target segment: per-sample arrays and the summary."""

    track: Track
    samples: dict[str, FloatArray]
    coasting_intervals: tuple[CoastingInterval, ...]
    full_power_intervals: tuple[FullPowerInterval, ...]
    #: Method-specific summary keys for results.json (the robust method's c_air, c_r, ...).
    summary: dict[str, object] = field(default_factory=dict)

    def final(self, name: str) -> float:
        """Last finite value of a per-sample column (NaN if none)."""
        x = self.samples[name]
        finite = np.flatnonzero(np.isfinite(x))
        return float(x[finite[-1]]) if finite.size else float("nan")

    def time_to_first_s(self, name: str) -> float:
        """Seconds from the segment start to the first finite value of a column (NaN if none)."""
        finite = np.flatnonzero(np.isfinite(self.samples[name]))
        if not finite.size:
            return float("nan")
        return float(self.track.t_s[finite[0]] - self.track.t_s[0])


@dataclass(frozen=True, kw_only=True)
class DriveResult:
    """The analysis of a whole drive."""

    frame: DriveFrame
    settings: AnalysisSettings
    tracks: tuple[TrackResult, ...]
    #: "targets" (vehicles ahead) or "own" (validation on the own vehicle).
    subject: str = "targets"

    def estimates_table(self) -> pd.DataFrame:
        """The per-sample table of estimates.csv, one row per clock sample of the drive."""
        n = len(self.frame.data)
        table: dict[str, object] = {"t_s": self.frame.t_s}
        ids = np.full(n, "", dtype=object)
        cols = {c: np.full(n, np.nan) for c in SAMPLE_COLUMNS}
        for res in self.tracks:
            sl = slice(res.track.start, res.track.stop)
            ids[sl] = res.track.target_id
            for c in SAMPLE_COLUMNS:
                cols[c][sl] = res.samples[c]
        table["target_id"] = ids
        table.update(cols)
        for c in ("coasting", "full_power"):
            table[c] = np.nan_to_num(cols[c]).astype(np.int8)
        table["ego_speed_mps"] = self.frame.column("ego_speed_mps")
        table["road_grade_pct"] = self.frame.column("road_grade_pct")
        table["target_range_m"] = self.frame.column("target_range_m")
        return pd.DataFrame(table)


def empty_samples(track: Track) -> dict[str, FloatArray]:
    """The per-sample columns of a track before any estimate: the track's own speed,
    acceleration and grade, no situation flagged, every estimate NaN."""
    n = track.n
    out = {c: np.full(n, np.nan) for c in SAMPLE_COLUMNS}
    out["target_speed_mps"] = track.speed_mps.copy()
    out["target_accel_mps2"] = track.accel_mps2.copy()
    out["target_grade_pct"] = track.grade_pct.copy()
    out["coasting"] = np.zeros(n)
    out["full_power"] = np.zeros(n)
    return out


class TrackEstimator(Protocol):
    """An estimation method on one track: :data:`vahead_cli.estimation.methods.METHODS`."""

    def __call__(self, track: Track, settings: AnalysisSettings) -> TrackResult:
        """Estimate ``track`` with ``settings``; the per-sample columns of SAMPLE_COLUMNS."""
        ...


#: Progress of a drive's analysis: (tracks done, tracks in all).
ProgressFn = Callable[[int, int], None]
