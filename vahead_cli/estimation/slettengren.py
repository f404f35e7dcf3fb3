"""The Slettengren (2006) baseline: fixed-limit situations and lumped estimates (thesis 6.2.1).

Slettengren identifies the situations of no internal force by fixed limits alone — road grade
below −1.3 % and acceleration above −0.02 m/s² for more than 2 s — without the Kalman filter,
the κ band or the median test of the thesis. During those intervals he estimates the lumped air
drag C_air = ρC_dA/(2m) [1/m] instead of the mass: with F_w = 0, (3.7) divided by m reads

    y = a + g sin α + g c_r cos α = −C_air · v²,

a least-squares problem y = φθ with φ = −v², θ = C_air (RLS with λ = 1, no prior: the running
least-squares solution). On steep enough uphills at highway speed the vehicle is assumed to pull
at full load, and the driving force over mass minus rolling resistance is estimated:

    ψ = F_w/m − g c_r cos α = a + g sin α + C_air · v²,

the running mean of those samples (least squares with φ = 1). Both are lumped ratios that need
no nominal value. To report what the thesis reports, the nominal ρC_dA turns them into
m = ρC_dA/(2 C_air), F_w,max = m (ψ + g c_r), P_max = F_w,max · 80/3.6, and the critical grade
α_c = (ψ − C_air v²)/g at 80 km/h, which is eq. (5.9) with these values and — unlike mass and
power — depends on no nominal parameter at all.

The c_r inside y follows the thesis's 31 t switch (section 4.2): the light value until the mass
implied by C_air exceeds 31 t, fixed per interval from the estimate before it. The limits the
thesis does not give (speed gates, the uphill grade) are in :class:`SlettengrenSettings` with
their reasons; ``docs/validation.md`` compares the baseline with the thesis method.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vahead_cli.arrays import FloatArray
from vahead_cli.estimation.detect import (
    coasting_situation,
    full_power_enabled,
    intervals,
    measured_critical_grade_pct,
)
from vahead_cli.estimation.types import (
    AnalysisSettings,
    CoastingInterval,
    FullPowerInterval,
    TrackResult,
    empty_samples,
)
from vahead_cli.frame.normalise import Track
from vahead_cli.physics import (
    HIGHWAY_SPEED_MPS,
    VehicleParams,
    critical_grade_pct,
    kappa_per_m,
    mass_from_kappa_kg,
    max_power_w,
    sin_cos_grade,
    specific_road_load_mps2,
    with_last_finite_held,
)

METHOD_NAME = "slettengren"


@dataclass(frozen=True, kw_only=True)
class SlettengrenSettings:
    """Fixed limits of the Slettengren (2006) baseline.

    Attributes
    ----------
    coast_max_grade_pct
        Coasting only while the grade is below this [%]: −1.3 (Slettengren 2006, as quoted in
        thesis section 6.2.1).
    coast_min_accel_mps2
        Coasting only while the acceleration is above this [m/s²]: −0.02 (idem): a vehicle
        that decelerates harder on such a downhill is braking.
    coast_min_duration_s
        A coasting interval must last more than this [s]: 2 (idem).
    coast_min_speed_mps
        Coasting only above this speed [m/s]: 50 km/h, the operating domain of the whole
        project (thesis section 1.4) and the thesis detector's gate, so both detectors are
        scored on the same samples.
    uphill_min_grade_pct
        Driving force over mass is estimated only where the grade exceeds this [%]: 2. The
        thesis (section 5.1, after Slettengren) puts the grade at which a 420 hp truck can no
        longer accelerate at 80 km/h at about 4 % for 20 t and 2 % for 40 t: above 2 % a
        loaded truck at highway speed is at full load. A light truck is not, and the
        baseline then underestimates its power — its known weakness, kept on purpose.
    uphill_min_speed_mps
        ... and the speed exceeds this [m/s]: 70 km/h, the thesis's full-power speed gate
        (section 5.1); P_max is stated at 80 km/h, so a pull far below it says little.
    uphill_min_duration_s
        An uphill interval must last more than this [s]: 2, the same persistence Slettengren
        asks of a coast; shorter runs are map-grade noise at the 2 % edge.
    """

    coast_max_grade_pct: float = -1.3
    coast_min_accel_mps2: float = -0.02
    coast_min_duration_s: float = 2.0
    coast_min_speed_mps: float = 50.0 / 3.6
    uphill_min_grade_pct: float = 2.0
    uphill_min_speed_mps: float = 70.0 / 3.6
    uphill_min_duration_s: float = 2.0


def _min_samples(duration_s: float, dt_s: float) -> int:
    """Samples needed for a run to last *more than* ``duration_s`` (n samples span n·dt)."""
    return int(np.floor(duration_s / dt_s + 1e-9)) + 1


def estimate_track_slettengren(
    track: Track,
    settings: AnalysisSettings,
    baseline: SlettengrenSettings | None = None,
) -> TrackResult:
    """The Slettengren baseline on one track; same per-sample columns as the thesis pass.

    Parameters
    ----------
    track
        The vehicle being estimated (a target segment, or the own vehicle).
    settings
        Analysis settings; only ``settings.vehicle`` (nominal ρ, C_d, A, c_r, g) and
        ``settings.estimator.measured_min_speed_mps`` are used.
    baseline
        The fixed limits (default :class:`SlettengrenSettings`).

    Returns
    -------
    TrackResult
        Per-sample columns of ``types.SAMPLE_COLUMNS``: ``kappa`` is the raw κ (4.1) with
        the c_r in effect, ``kappa_filtered``, ``kappa_rate`` and ``f_nominal_n`` are NaN (no
        filter), ``coasting``/``full_power`` mark the samples used, ``mass_kg`` [kg] is
        ½ρC_dA/C_air of the running C_air estimate; every coasting interval is "accepted"
        (there is no acceptance test); ``summary`` holds C_air, ψ and c_r (:func:`_summary`).
    """
    cfg = baseline or SlettengrenSettings()
    veh = settings.vehicle
    out = empty_samples(track)
    n = track.n
    if not track.estimated or n < 2:
        return TrackResult(
            track=track,
            samples=out,
            coasting_intervals=(),
            full_power_intervals=(),
            summary=_summary(float("nan"), float("nan"), veh.cr_light, veh.g_mps2),
        )
    dt = track.sample_time_s
    v, a, g, valid, t = track.speed_mps, track.accel_mps2, track.grade_pct, track.valid, track.t_s

    # --- coasting: C_air by least squares over every interval, c_r switched per interval
    coasting = coasting_situation(
        v, a, g, valid, cfg.coast_max_grade_pct, cfg.coast_min_accel_mps2, cfg.coast_min_speed_mps
    )
    coast_ivs = intervals(coasting, _min_samples(cfg.coast_min_duration_s, dt))
    c_air, cr_now, coasts = _coasting_c_air(track, coast_ivs, veh)
    for c_lo, c_hi in coast_ivs:
        out["coasting"][c_lo:c_hi] = 1.0
    with np.errstate(divide="ignore", invalid="ignore"):
        mass_track = np.where(c_air > 0, veh.half_rho_cda_kg_m / c_air, np.nan)
        load = specific_road_load_mps2(a, g, cr_now, veh.g_mps2)
        out["kappa"] = np.where(valid & (v > 0), kappa_per_m(load, v), np.nan)
    out["mass_kg"] = mass_track

    # --- uphill: ψ = a + g sin α + C_air v², the running mean, once C_air exists
    up = full_power_enabled(
        v, g, valid, cfg.uphill_min_grade_pct, cfg.uphill_min_speed_mps
    ) & np.isfinite(c_air)
    psi_track = np.full(n, np.nan)
    sum_psi, count = 0.0, 0
    fulls: list[FullPowerInterval] = []
    for lo, hi in intervals(up, _min_samples(cfg.uphill_min_duration_s, dt)):
        sin_a, _ = sin_cos_grade(g[lo:hi])
        psi = a[lo:hi] + veh.g_mps2 * sin_a + c_air[lo:hi] * v[lo:hi] ** 2
        cum = sum_psi + np.cumsum(psi)
        psi_track[lo:hi] = cum / (count + np.arange(1, hi - lo + 1))
        sum_psi, count = float(cum[-1]), count + (hi - lo)
        out["full_power"][lo:hi] = 1.0
        m_end = float(mass_track[hi - 1])
        fulls.append(
            FullPowerInterval(
                t_start_s=float(t[lo]),
                t_end_s=float(t[hi - 1]),
                max_force_n=m_end * (sum_psi / count + veh.g_mps2 * float(cr_now[hi - 1])),
            )
        )
    psi_track = with_last_finite_held(psi_track)
    force_per_mass = psi_track + veh.g_mps2 * cr_now
    force = mass_track * force_per_mass
    out["max_force_n"] = force
    out["max_power_w"] = max_power_w(force, HIGHWAY_SPEED_MPS)
    # (5.9) per unit mass: α_c = (ψ − C_air v²)/g, no nominal value involved.
    out["critical_grade_pct_estimated"] = critical_grade_pct(
        force_per_mass, 1.0, cr_now, veh.g_mps2, c_air * HIGHWAY_SPEED_MPS**2
    )
    out["critical_grade_pct_measured"] = measured_critical_grade_pct(
        g, a, v, valid, settings.estimator.measured_min_speed_mps
    )
    return TrackResult(
        track=track,
        samples=out,
        coasting_intervals=tuple(coasts),
        full_power_intervals=tuple(fulls),
        summary=_summary(_last_finite(c_air), _last_finite(psi_track), cr_now[-1], veh.g_mps2),
    )


def _coasting_c_air(
    track: Track, coast_ivs: list[tuple[int, int]], veh: VehicleParams
) -> tuple[FloatArray, FloatArray, list[CoastingInterval]]:
    """C_air [1/m] by least squares over every coasting interval (held from its last value),
    the c_r in effect per sample (switched at each interval's end from the new mass) and the
    intervals' records."""
    v, a, g, t = track.speed_mps, track.accel_mps2, track.grade_pct, track.t_s
    cr_now = np.full(track.n, veh.cr_light)
    c_air = np.full(track.n, np.nan)
    sum_phi_y = 0.0
    sum_phi2 = 0.0
    coasts: list[CoastingInterval] = []
    for lo, hi in coast_ivs:
        cr = float(cr_now[lo])
        phi = -(v[lo:hi] ** 2)
        y = specific_road_load_mps2(a[lo:hi], g[lo:hi], cr, veh.g_mps2)
        cum_phi_y = sum_phi_y + np.cumsum(phi * y)
        cum_phi2 = sum_phi2 + np.cumsum(phi * phi)
        c_air[lo:hi] = cum_phi_y / cum_phi2
        sum_phi_y, sum_phi2 = float(cum_phi_y[-1]), float(cum_phi2[-1])
        # m = ρC_dA/(2 C_air), as the mass of a coast with κ = −C_air.
        mass = mass_from_kappa_kg(-sum_phi_y / sum_phi2, veh.half_rho_cda_kg_m)
        cr_now[hi:] = veh.cr_for_mass(mass)
        coasts.append(
            CoastingInterval(
                t_start_s=float(t[lo]),
                t_end_s=float(t[hi - 1]),
                kappa_mean=float(np.mean(y / v[lo:hi] ** 2)),
                accepted=True,
                mass_kg=mass,
            )
        )
    return with_last_finite_held(c_air), cr_now, coasts


def _summary(c_air_per_m: float, psi_mps2: float, cr: float, g_mps2: float) -> dict[str, object]:
    """The baseline's extra per-target keys of results.json (NaN becomes null there).

    ``c_air`` = ρC_dA/(2m) [1/m], ``force_per_mass_minus_g_cr_mps2`` = ψ = F_w/m − g c_r
    [m/s²] (Slettengren's quantity), ``force_per_mass_max_mps2`` = F_w,max/m = ψ + g c_r
    [m/s²], ``c_r`` the value in effect at the end [-].
    """
    return {
        "method": METHOD_NAME,
        "c_air": float(c_air_per_m),
        "c_r": float(cr),
        "force_per_mass_minus_g_cr_mps2": float(psi_mps2),
        "force_per_mass_max_mps2": float(psi_mps2 + g_mps2 * cr),
    }


def _last_finite(x: FloatArray) -> float:
    finite = np.flatnonzero(np.isfinite(x))
    return float(x[finite[-1]]) if finite.size else float("nan")
