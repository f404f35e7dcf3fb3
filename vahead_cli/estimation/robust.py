"""The robust method (``--method robust``, formerly ``vahead``): physics-tested coasts and
identifiable lumped values.

What the physics identifies when the target's force is unknown (docs/accuracy.md):

- coasting determines the lumped road load: C_air = ρC_dA/(2m) and an effective c_r (which
  also absorbs the engine drag of an in-gear coast), jointly, with the rotational inertia;
- full power determines the specific power P/m (and F_max/m at 80 km/h);
- those alone fix the critical uphill grade — no C_dA prior is involved;
- mass and power follow only through a C_dA (and ρ) prior, so they carry its interval.

The pass, per target:

1. coasting candidates from the thesis gates (the detect gates on the thesis Kalman
   filter) without the thesis's downhill gate (a coast on a flat road or a climb
   decelerates: the speed range that separates C_air from c_r), with c_r fixed at its light
   value — no 31 t switch, no trap;
2. per interval, physics tests as soft gates (0…1): the implied mass must be plausible, and
   the speed must not be held (a retarder or cruise control holds it whatever the grade; a
   free coast changes it);
3. consensus: at every interval end, all intervals so far vote with their speed change |Δv|
   — the evidence an interval carries against speed holding — and each gets a coast weight
   0…1 from the least negative κ̄ cluster with enough of the vote (braking only makes κ more
   negative), tapered so that the weights are continuous in the data (issue 18);
4. joint Bayesian fit of (C_air, c_r, δ) on the candidates' samples, weighted by them;
5. full power on the specific-power envelope p = v (a (1+δ) + g sin α + g c_r cos α + C_air v²):
   per climb the median of p over the samples near its highest sustained p, P/m the mean of
   the climbs' values within a map grade error of the best one (a local map error averages
   out);
6. critical grade from the lumped values; mass and power through the prior; central 50 / 90 %
   intervals of all of them from the posterior (:mod:`~vahead_cli.estimation.posterior`),
   evaluated at every refit for ``trusted_from_s``.

Every estimate at time t uses only data up to t.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.ndimage import minimum_filter1d

from vahead_cli.arrays import BoolArray, FloatArray
from vahead_cli.estimation.detect import (
    coasting_kappa_gate,
    coasting_situation,
    full_power_enabled,
    intervals,
    measured_critical_grade_pct,
)
from vahead_cli.estimation.diagnostics import (
    CoastEvidence,
    DiagnosticSettings,
    FitView,
    diagnose,
    no_fit_diagnoses,
    prior_dominated,
)
from vahead_cli.estimation.filters import initial_states, kalman_filter_batch, kalman_with_step
from vahead_cli.estimation.posterior import (
    FitMoments,
    PowerMoments,
    central_intervals,
    mass_interval_narrowing,
    posterior_draws,
    within_rel,
)
from vahead_cli.estimation.types import (
    AnalysisSettings,
    CoastingInterval,
    FullPowerInterval,
    RobustSettings,
    TrackResult,
    empty_samples,
    unestimated_result,
)
from vahead_cli.frame.normalise import Track
from vahead_cli.physics import (
    HIGHWAY_SPEED_MPS,
    critical_grade_pct,
    kappa_per_m,
    mass_from_kappa_kg,
    sin_cos_grade,
    specific_road_load_mps2,
    wheel_force_n,
    with_last_finite_held,
)

#: Half-width of a two-sided 95 % normal interval, in standard deviations.
Z95 = 1.96
#: Thresholds of the warnings (they change no estimate, so they are not analysis parameters).
DIAGNOSTICS = DiagnosticSettings()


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
    weights: FloatArray | None = None,
    air_speed_mps: FloatArray | None = None,
) -> RoadLoadFit | None:
    """Bayesian least squares of (C_air, c_r, δ) on coasting samples; None without data.

    The prior on C_air is flat; c_r and δ have the priors of ``settings``. The noise variance
    comes from the residuals, and samples within ``noise_correlation_s`` count as one.
    ``weights`` (0…1 per sample, default 1) scale each sample's information: a sample of
    weight w counts as w of an observation (the soft coast membership of its interval). The
    air term is C_air v_air|v_air| with ``air_speed_mps`` (None: the ground speed).
    """
    v = np.asarray(speed_mps, dtype=np.float64)
    a = np.asarray(accel_mps2, dtype=np.float64)
    w = np.ones(v.size) if weights is None else np.asarray(weights, dtype=np.float64)
    sin_a, cos_a = sin_cos_grade(np.asarray(grade_pct, dtype=np.float64))
    air2 = _air_speed_squared(v, air_speed_mps)
    ok = np.isfinite(v) & np.isfinite(a) & np.isfinite(sin_a) & np.isfinite(air2)
    ok &= np.isfinite(w) & (w > 0)
    if ok.sum() < 10:
        return None
    a, sin_a, cos_a, air2, w = a[ok], sin_a[ok], cos_a[ok], air2[ok], w[ok]
    y = a + g_mps2 * sin_a
    x = np.column_stack([-air2, -g_mps2 * cos_a, -a])
    prior_mean = np.array([0.0, settings.cr_prior, settings.inertia_prior])
    prior_prec = np.diag([0.0, 1 / settings.cr_prior_sd**2, 1 / settings.inertia_prior_sd**2])
    n_corr = max(settings.noise_correlation_s / sample_time_s, 1.0)
    # Two passes: the noise variance from a fit without the prior, then the posterior.
    root_w = np.sqrt(w)
    theta = np.linalg.lstsq(x * root_w[:, None], y * root_w, rcond=None)[0]
    sigma2 = max(float(np.sum(w * (y - x @ theta) ** 2) / np.sum(w)), 1e-8)
    info = x.T @ (x * w[:, None]) / (sigma2 * n_corr) + prior_prec
    rhs = x.T @ (y * w) / (sigma2 * n_corr) + prior_prec @ prior_mean
    cov = np.linalg.inv(info)
    theta = cov @ rhs
    return RoadLoadFit(
        c_air_per_m=float(theta[0]),
        cr=float(theta[1]),
        inertia=float(theta[2]),
        covariance=np.asarray(cov, dtype=np.float64),
        n_samples=int(ok.sum()),
    )


@dataclass(frozen=True, kw_only=True)
class _Candidate:
    lo: int
    hi: int
    #: End of the samples the fit uses (the tail after a κ̂-ended interval is dropped).
    fit_hi: int
    kappa_mean: float
    #: Implied mass plausible and speed not held (both soft gates above one half).
    plausible: bool
    #: Its vote in the consensus: the speed change over the interval [m/s], |trend| × duration,
    #: times the soft gates (plausible mass, speed not held).
    weight_mps: float
    #: Its vote as a possible centre of the coast cluster [m/s]: over the fit's samples only.
    centre_vote_mps: float
    #: The factor (0…1) on its samples' weight in the fit: the soft gates and the duration ramp.
    fit_gate: float


def estimate_track_robust(track: Track, settings: AnalysisSettings) -> TrackResult:
    """The robust method on one track; same per-sample columns as the thesis pass."""
    n = track.n
    summary: dict[str, object] = {"method": "robust"}
    if not track.estimated or n < 2:
        return unestimated_result(track, summary | _null_summary())
    out = empty_samples(track)

    veh, rs = settings.vehicle, settings.robust
    kalman = kalman_with_step(settings.kalman, track.sample_time_s)
    dt = kalman.sample_time_s
    v, a, g, valid, t = track.speed_mps, track.accel_mps2, track.grade_pct, track.valid, track.t_s
    load = specific_road_load_mps2(a, g, veh.cr_light, veh.g_mps2)
    with np.errstate(divide="ignore", invalid="ignore"):
        kappa = np.where(valid & (v > 0), kappa_per_m(load, v), np.nan)
    m_nom = settings.estimator.nominal_mass_kg
    fnom = np.where(valid, wheel_force_n(m_nom, load, v, veh.half_rho_cda_kg_m), np.nan)
    x, _ = kalman_filter_batch(kalman, np.column_stack([kappa, fnom]), initial_states(kalman))
    out["kappa"], out["kappa_filtered"], out["kappa_rate"] = kappa, x[:, 0], x[:, 1]
    out["f_nominal_n"] = x[:, 2]
    cs = settings.coasting
    # The gates other than κ̂'s, and κ̂'s: every run's last fit_tail_trim_s are trimmed (a run
    # that ends because κ̂ left its gates ended ≈ one filter time constant late).
    outer = coasting_situation(
        v, a, g, valid, rs.coast_max_grade_pct, cs.min_accel_mps2, cs.min_speed_mps
    )
    mask = outer & coasting_kappa_gate(
        x[:, 0], x[:, 1], cs.kappa_min_per_m, cs.kappa_max_per_m, cs.max_abs_kappa_rate_per_m_s
    )
    half_rho_cda = 0.5 * rs.rho_kg_m3 * veh.drag_area_m2
    runs = intervals(mask, int(np.ceil(cs.min_duration_s / dt)))
    cands = _candidates(track, kappa, runs, rs, dt, half_rho_cda)
    fits = _road_load_fits(track, cands, rs, veh.g_mps2, dt)

    coasts = _coasting_records(cands, set(fits[-1][2]) if fits else set(), t, half_rho_cda)
    for c, record in zip(cands, coasts, strict=True):
        if record.accepted:
            out["coasting"][c.lo : c.fit_hi] = 1.0

    c_air = np.full(n, np.nan)
    p_per_m = np.full(n, np.nan)
    cr_t = np.full(n, np.nan)
    fp_intervals: list[FullPowerInterval] = []
    full_mask_final = np.zeros(n, dtype=bool)
    events: list[_PosteriorEvent] = []
    power: PowerMoments | None = None
    limit_from = full_power_evidence_index(track, rs)
    for e, (start, fit, accepted) in enumerate(fits):
        stop = fits[e + 1][0] if e + 1 < len(fits) else n
        span = slice(start, stop)
        c_air[span], cr_t[span] = fit.c_air_per_m, fit.cr
        p, enabled = _full_power(track, fit, settings)
        lost = speed_lost(track.speed_mps, enabled, rs.full_power_min_speed_loss_mps)
        p_per_m[span], fp_weights = _envelope_power(
            p, enabled, lost, (start, stop), rs, dt, veh.g_mps2
        )
        if fp_weights.any():
            # The full-power samples behind the last reported P/m.
            full_mask_final = fp_weights > 0
            spread = _climb_spread_w_kg(p, fp_weights, enabled)
            power = _power_moments(
                track, fit, (fp_weights, float(p_per_m[stop - 1]), spread), veh.g_mps2, rs
            )
        events.append(
            _PosteriorEvent(
                start=start,
                fit=_fit_moments(track, cands, fit, accepted, rs),
                power=power if limit_from < stop else None,
            )
        )
    p_per_m = _shown_power_per_mass(p_per_m, limit_from)
    if limit_from >= n:
        full_mask_final[:] = False
    for lo, hi in intervals(full_mask_final, 1):
        out["full_power"][lo:hi] = 1.0
        fp_intervals.append(
            FullPowerInterval(
                t_start_s=float(t[lo]),
                t_end_s=float(t[hi - 1]),
                max_force_n=float("nan"),
            )
        )

    with np.errstate(invalid="ignore", divide="ignore"):
        mass = half_rho_cda / c_air
        f_per_m_80 = p_per_m / HIGHWAY_SPEED_MPS
        power_w = mass * p_per_m
        force = mass * f_per_m_80
        # (5.9) per unit mass: the lumped values alone, no nominal C_dA.
        cg = critical_grade_pct(f_per_m_80, 1.0, cr_t, veh.g_mps2, c_air * _highway_air2(track))
    out["mass_kg"], out["max_power_w"], out["max_force_n"] = mass, power_w, force
    out["critical_grade_pct_estimated"] = cg
    out["critical_grade_pct_measured"] = measured_critical_grade_pct(
        g, a, v, valid, settings.estimator.measured_min_speed_mps
    )
    fp_intervals = [
        FullPowerInterval(
            t_start_s=f.t_start_s, t_end_s=f.t_end_s, max_force_n=_value_at(force, t, f.t_end_s)
        )
        for f in fp_intervals
    ]

    summary |= _final_summary(t, p_per_m, settings, half_rho_cda, fits, events)
    no_power = [_no_full_power_warning(rs)] if limit_from >= n else []
    summary["warnings"] = (
        _warnings(track, cands, fits, settings, dt)
        + _prior_dominated_warnings(settings, events, half_rho_cda, summary["mass_kg_interval"])
        + no_power
    )
    return TrackResult(
        track=track,
        samples=out,
        coasting_intervals=tuple(coasts),
        full_power_intervals=tuple(fp_intervals),
        summary=summary,
    )


def _coasting_records(
    cands: list[_Candidate], accepted: set[int], t_s: FloatArray, half_rho_cda_kg_m: float
) -> list[CoastingInterval]:
    """results.json's coasting intervals: every candidate, ``accepted`` those of the final fit,
    each with the mass its κ̄ implies through ``half_rho_cda_kg_m``."""
    return [
        CoastingInterval(
            t_start_s=float(t_s[c.lo]),
            t_end_s=float(t_s[c.hi - 1]),
            kappa_mean=c.kappa_mean,
            accepted=j in accepted,
            mass_kg=mass_from_kappa_kg(c.kappa_mean, half_rho_cda_kg_m),
        )
        for j, c in enumerate(cands)
    ]


def _candidates(
    track: Track,
    kappa: FloatArray,
    runs: list[tuple[int, int]],
    rs: RobustSettings,
    dt: float,
    half_rho_cda_kg_m: float,
) -> list[_Candidate]:
    """The coasting candidates of the runs [lo, hi) with their physics tests as soft gates
    (0…1, continuous in the data): a plausible implied mass (through ``half_rho_cda_kg_m``)
    and a speed that is not held. Every run's fit samples end ``fit_tail_trim_s`` early."""
    t, v = track.t_s, track.speed_mps
    trim = round(rs.fit_tail_trim_s / dt)
    m_lo, m_hi = rs.plausible_mass_kg
    taper, hold = rs.plausible_taper_rel, rs.hold_max_accel_mps2
    cands: list[_Candidate] = []
    for lo, hi in runs:
        k_mean = float(np.nanmean(kappa[lo:hi]))
        trend = _speed_trend_mps2(t[lo:hi], v[lo:hi])
        moving = _ramp_up(abs(trend), hold * (1 - rs.hold_ramp_rel), hold * (1 + rs.hold_ramp_rel))
        mass = -half_rho_cda_kg_m / k_mean if k_mean < 0 else np.inf
        in_range = _ramp_up(mass, m_lo * (1 - taper), m_lo * (1 + taper)) * (
            1.0 - _ramp_up(mass, m_hi * (1 - taper), m_hi * (1 + taper))
        )
        duration_s = (hi - lo) * dt
        long_enough = _ramp_up(duration_s, 0.0, rs.full_weight_duration_s)
        fit_hi = max(hi - trim, lo + 1)
        cands.append(
            _Candidate(
                lo=lo,
                hi=hi,
                fit_hi=fit_hi,
                kappa_mean=k_mean,
                plausible=moving > 0.5 and in_range > 0.5,
                weight_mps=abs(trend) * duration_s * moving * in_range,
                # A centre must carry evidence in the samples the fit uses (the trimmed tail
                # is the driver resuming): a run at the detection limit keeps a fraction of a
                # second after the trim.
                centre_vote_mps=abs(trend) * (fit_hi - lo) * dt * moving * in_range,
                fit_gate=moving * in_range * long_enough,
            )
        )
    return cands


def _taper(x: FloatArray, full_to: float, zero_from: float) -> FloatArray:
    """1 up to ``full_to``, 0 from ``zero_from``, a half cosine between (continuous, smooth)."""
    inner = np.clip((np.asarray(x, dtype=np.float64) - full_to) / (zero_from - full_to), 0, 1)
    out: FloatArray = 0.5 * (1.0 + np.cos(np.pi * inner))
    return out


def _ramp_up(x: float, zero_to: float, full_from: float) -> float:
    """0 up to ``zero_to``, 1 from ``full_from``, a half cosine between."""
    return 1.0 - float(_taper(np.array(x), zero_to, full_from))


def _road_load_fits(
    track: Track, cands: list[_Candidate], rs: RobustSettings, g_mps2: float, dt: float
) -> list[tuple[int, RoadLoadFit, list[int]]]:
    """Events: each interval end re-weighs the candidates so far and refits the road load.

    Returns (first sample of the estimate, the fit, the accepted candidates — weight above
    one half, else the heaviest) per usable fit.
    """
    v, a, g = track.speed_mps, track.accel_mps2, track.grade_pct
    fits: list[tuple[int, RoadLoadFit, list[int]]] = []
    for k, cand in enumerate(cands):
        so_far = cands[: k + 1]
        weight = _consensus(so_far, rs) * np.array([c.fit_gate for c in so_far])
        used = np.flatnonzero(weight > 0)
        if not used.size:
            continue
        idx = np.concatenate([np.arange(cands[j].lo, cands[j].fit_hi) for j in used])
        sample_w = np.concatenate([np.full(cands[j].fit_hi - cands[j].lo, weight[j]) for j in used])
        air = None if track.air_speed_mps is None else track.air_speed_mps[idx]
        fit = fit_road_load(
            v[idx], a[idx], g[idx], g_mps2, rs, dt, weights=sample_w, air_speed_mps=air
        )
        # A fit is an estimate only if its 95 % interval excludes a C_air of 0: one that does
        # not says nothing about the mass (a C_air of 1e-7 1/m, i.e. 50 000 t, was reported
        # on a 5 Hz radar, docs/accuracy.md).
        if fit is not None and fit.c_air_per_m > Z95 * fit.c_air_sd_per_m:
            accepted = [int(j) for j in used if weight[j] > 0.5] or [int(np.argmax(weight))]
            # The estimate exists from the interval's last sample on.
            fits.append((cand.hi - 1, fit, accepted))
    return fits


def _warnings(
    track: Track,
    cands: list[_Candidate],
    fits: list[tuple[int, RoadLoadFit, list[int]]],
    settings: AnalysisSettings,
    dt: float,
) -> list[dict[str, str]]:
    """The diagnostics' warnings of the final fit (:mod:`~vahead_cli.estimation.diagnostics`)."""
    if not fits:
        return [d.to_json() for d in no_fit_diagnoses(len(cands))]
    rs = settings.robust
    _, fit, accepted = fits[-1]
    idx = np.concatenate([np.arange(cands[j].lo, cands[j].fit_hi) for j in accepted])
    plausible = [j for j, c in enumerate(cands) if c.plausible]
    evidence = CoastEvidence(
        speed_mps=track.speed_mps[idx],
        accel_mps2=track.accel_mps2[idx],
        grade_pct=track.grade_pct[idx],
        coast_durations_s=np.array([(cands[j].fit_hi - cands[j].lo) * dt for j in accepted]),
        kappa_mean_per_m=np.array([cands[j].kappa_mean for j in plausible]),
        vote_mps=np.array([cands[j].weight_mps for j in plausible]),
        accepted=np.array([j in accepted for j in plausible], dtype=bool),
    )
    view = FitView(
        c_air_per_m=fit.c_air_per_m,
        cr=fit.cr,
        inertia=fit.inertia,
        covariance=fit.covariance,
        c_air_interval_per_m=_c_air_interval(fit),
        cr_prior=rs.cr_prior,
        cr_prior_sd=rs.cr_prior_sd,
        g_mps2=settings.vehicle.g_mps2,
        noise_correlation_s=rs.noise_correlation_s,
        sample_time_s=dt,
    )
    return [d.to_json() for d in diagnose(evidence, view, DIAGNOSTICS)]


def _prior_dominated_warnings(
    settings: AnalysisSettings,
    events: list[_PosteriorEvent],
    half_rho_cda_kg_m: float,
    mass_90_kg: object,
) -> list[dict[str, str]]:
    """``prior_dominated`` of the final posterior (:func:`~vahead_cli.estimation.diagnostics.
    prior_dominated`), with what would narrow its 90 % mass interval."""
    if not events or not isinstance(mass_90_kg, list):
        return []
    ps, fit = settings.posterior, events[-1].fit
    narrowing = mass_interval_narrowing(
        fit, ps, settings.vehicle.g_mps2, settings.robust.plausible_mass_kg
    )
    lo, hi = mass_90_kg
    records = prior_dominated(
        half_rho_cda_kg_m / float(fit.theta[0]),
        (float(lo), float(hi)),
        narrowing,
        ps.trusted_rel_halfwidth,
        DIAGNOSTICS,
    )
    return [r.to_json() for r in records]


def _speed_trend_mps2(t_s: FloatArray, speed_mps: FloatArray) -> float:
    """Least-squares slope of speed over time [m/s²] (NaN samples ignored)."""
    ok = np.isfinite(t_s) & np.isfinite(speed_mps)
    if ok.sum() < 2:
        return 0.0
    tc = t_s[ok] - t_s[ok].mean()
    return float(tc @ (speed_mps[ok] - speed_mps[ok].mean()) / (tc @ tc))


def _consensus(cands: list[_Candidate], rs: RobustSettings) -> FloatArray:
    """The coast weight (0…1) of each candidate so far, continuous in the data.

    Each candidate with a vote (its speed change times its soft gates) is a possible centre
    of the coast's κ̄ cluster. A centre's window (within ``consensus_rel_tol`` of it, with a
    cosine taper of ``consensus_taper_rel`` either side) holds a share of the vote; the
    centre is acceptable to the degree that share reaches ``consensus_min_share`` (a ramp of
    ± ``consensus_share_ramp``) and its own vote reaches ``centre_min_vote_mps``. Braking only
    ever makes κ more negative than the coast, throttle or brakes that hold the speed have no
    vote: so the coast is the *least negative* acceptable centre — softly, each centre taking
    what the less negative ones left (W_j = a_j Π (1 − a_k) over the k less negative). Each
    centre is moved to the vote-weighted geometric mean κ̄ of its window, and a candidate's
    weight is the W-weighted sum of its memberships (the same tapered window) about them.
    """
    n = len(cands)
    k = np.array([c.kappa_mean for c in cands])
    e = np.array([c.weight_mps for c in cands])
    e_centre = np.array([c.centre_vote_mps for c in cands])
    out = np.zeros(n)
    ok = (e > 0) & (k < 0)
    if not ok.any():
        return out
    k_ok, e_ok, e_centre_ok = k[ok], e[ok], e_centre[ok]
    tol, taper = rs.consensus_rel_tol, rs.consensus_taper_rel
    window = _membership(k_ok[:, None] / k_ok[None, :], tol, taper)  # [member, centre]
    share = (e_ok[:, None] * window).sum(axis=0) / e_ok.sum()
    ramp = rs.consensus_share_ramp
    lo_share, hi_share = rs.consensus_min_share - ramp, rs.consensus_min_share + ramp
    accept = (1.0 - _taper(share, lo_share, hi_share)) * (
        1.0 - _taper(e_centre_ok, 0.0, rs.centre_min_vote_mps)
    )
    vote = e_ok[:, None] * window
    centre = -np.exp((vote * np.log(-k_ok)[:, None]).sum(axis=0) / vote.sum(axis=0))
    members = _membership(k_ok[:, None] / centre[None, :], tol, taper)
    left = 1.0
    chosen = np.zeros(k_ok.size)
    for j in np.argsort(-k_ok, kind="stable"):  # least negative first
        chosen[j] = accept[j] * left
        left *= 1.0 - accept[j]
    out[ok] = members @ chosen
    return out


def _membership(ratio: FloatArray, rel_tol: float, taper_rel: float) -> FloatArray:
    """Membership of κ̄ in a cluster, from ``ratio`` = κ̄ / centre: 1 within
    ``rel_tol − taper_rel`` of 1, 0 beyond ``rel_tol + taper_rel``, a half cosine between
    (one half at ``rel_tol``, the old hard window's edge)."""
    return _taper(np.abs(ratio - 1.0), rel_tol - taper_rel, rel_tol + taper_rel)


def _full_power(
    track: Track, fit: RoadLoadFit, settings: AnalysisSettings
) -> tuple[FloatArray, BoolArray]:
    """Specific power p [W/kg] with the fitted road load, and where the search is enabled."""
    rs, g0 = settings.robust, settings.vehicle.g_mps2
    v, a = track.speed_mps, track.accel_mps2
    sin_a, cos_a = sin_cos_grade(track.grade_pct)
    air2 = _air_speed_squared(v, track.air_speed_mps)
    f_per_m = a * (1 + fit.inertia) + g0 * sin_a + g0 * fit.cr * cos_a + fit.c_air_per_m * air2
    p = f_per_m * v
    enabled = full_power_enabled(
        v, track.grade_pct, track.valid, rs.full_power_min_grade_pct, rs.full_power_min_speed_mps
    ) & np.isfinite(p)
    return p, enabled


def _air_speed_squared(speed_mps: FloatArray, air_speed_mps: FloatArray | None) -> FloatArray:
    """v_air|v_air| [m²/s²] of the air term: the ground speed's v² without an air speed."""
    if air_speed_mps is None:
        return np.asarray(speed_mps**2, dtype=np.float64)
    air = np.asarray(air_speed_mps, dtype=np.float64)
    return np.asarray(air * np.abs(air), dtype=np.float64)


def _highway_air_speed_mps(track: Track) -> float:
    """The air speed [m/s] at 80 km/h: with the track's mean head wind where it has an air
    speed (the critical grade in the wind the target drives in)."""
    if track.air_speed_mps is None:
        return HIGHWAY_SPEED_MPS
    wind = track.air_speed_mps - track.speed_mps
    finite = wind[np.isfinite(wind)]
    return HIGHWAY_SPEED_MPS + (float(np.mean(finite)) if finite.size else 0.0)


def _highway_air2(track: Track) -> float:
    """v_air|v_air| [m²/s²] at 80 km/h (:func:`_highway_air_speed_mps`)."""
    air = _highway_air_speed_mps(track)
    return air * abs(air)


def _shown_power_per_mass(p_per_m: FloatArray, limit_from: int) -> FloatArray:
    """P/m [W/kg] per sample from the refits' envelopes, NaN before sample ``limit_from``.

    A refit whose envelope has no full power yet keeps the last P/m found (with the road load
    of its time): the power then follows the current mass, as the thesis's RLS holds. Before
    the truck has shown that it cannot hold its speed on a climb
    (:func:`full_power_evidence_index`) the envelope is a lower bound of P/m: unknown.
    """
    held = with_last_finite_held(p_per_m)
    held[:limit_from] = np.nan
    return held


def _no_full_power_warning(rs: RobustSettings) -> dict[str, str]:
    """The warning of a segment in which the truck never lost speed on a climb."""
    return {
        "code": "no_full_power",
        "message": (
            f"the truck never lost {rs.full_power_min_speed_loss_mps:g} m/s of speed on a "
            "climb: its full power is not in the log, so power and critical grade are not "
            "known."
        ),
    }


def full_power_evidence_index(track: Track, rs: RobustSettings) -> int:
    """The first sample at which the truck has lost ``full_power_min_speed_loss_mps`` [m/s] of
    speed within one run of the full-power search's uphill gates (from the run's highest
    speed so far); ``track.n`` if it never does.

    Only a truck that cannot hold its speed on a climb shows its engine's limit: one that
    keeps it on every climb may never have used its full power.
    """
    enabled = full_power_enabled(
        track.speed_mps,
        track.grade_pct,
        track.valid,
        rs.full_power_min_grade_pct,
        rs.full_power_min_speed_mps,
    )
    lost = np.flatnonzero(speed_lost(track.speed_mps, enabled, rs.full_power_min_speed_loss_mps))
    return int(lost[0]) if lost.size else track.n


def speed_lost(speed_mps: FloatArray, enabled: BoolArray, loss_mps: float) -> BoolArray:
    """Per sample: whether its run of ``enabled`` samples has lost ``loss_mps`` [m/s] from the
    run's highest speed up to and including the sample (causal)."""
    out = np.zeros(speed_mps.size, dtype=bool)
    for lo, hi in intervals(enabled, 1):
        run = speed_mps[lo:hi]
        out[lo:hi] = np.maximum.accumulate(np.fmax.accumulate(run) - run >= loss_mps)
    return out


def _envelope_power(
    p: FloatArray,
    enabled: BoolArray,
    lost: BoolArray,
    span: tuple[int, int],
    rs: RobustSettings,
    dt: float,
    g_mps2: float,
) -> tuple[FloatArray, FloatArray]:
    """P/m [W/kg] for s in [start, stop) and the full-power samples' weights at ``stop``.

    At time s, :func:`_full_power_weights` of the enabled samples up to s (``lost``: of
    :func:`speed_lost`; ``span`` = (start, stop)). Evaluated every second and held in
    between; recomputed only where the result can change (:func:`_plateau_changes`).
    """
    start, stop = span
    out = np.full(stop - start, np.nan)
    step = max(round(1.0 / dt), 1)
    min_run = int(np.ceil(rs.full_power_min_duration_s / dt))
    tol = rs.full_power_rel_tol
    held = sustained_power(p[:stop], enabled[:stop], min_run)
    # What can change P/m: a climb that first loses speed (it starts to count), a run of
    # enabled or speed-lost samples that starts or ends, and, in a climb that counts, a sample
    # within ``tol`` of the climb's highest sustained p so far (it joins the plateau, or
    # raises that highest p and so moves the plateau).
    changes = _plateau_changes(p[:stop], held, enabled[:stop], lost[:stop], tol)
    counted = np.maximum.accumulate(lost[:stop])
    change_count = np.concatenate([[0], np.cumsum(changes)])
    weights = np.zeros(p.size)
    value = float("nan")
    cache: dict[tuple[int, int], _Plateau | None] = {}
    last = -1
    points = np.unique(np.append(np.arange(start, stop, step), stop - 1))
    for s_idx in points:
        changed = change_count[s_idx + 1] > change_count[last + 1]
        # Before any climb counts there is no P/m to find.
        if counted[s_idx] and changed:
            weights, value = _full_power_weights(
                p, (enabled, lost), held, s_idx + 1, min_run, rs, g_mps2, cache
            )
        out[s_idx - start :] = value
        last = s_idx
    return out, weights


def _plateau_changes(
    p: FloatArray, held: FloatArray, enabled: BoolArray, lost: BoolArray, rel_tol: float
) -> BoolArray:
    """Per sample: whether adding it can change a climb's plateau or which climbs count
    (:func:`_climb_plateau`, :func:`_envelope_power`)."""
    first_loss = lost & ~np.concatenate([[False], lost[:-1]])
    edge = np.concatenate([[False], enabled[1:] != enabled[:-1]])
    edge |= np.concatenate([[False], lost[1:] != lost[:-1]])
    close = np.zeros(p.size, dtype=bool)
    for lo, hi in intervals(enabled, 1):
        top = np.fmax.accumulate(held[lo:hi])
        with np.errstate(invalid="ignore"):
            close[lo:hi] = lost[lo:hi] & (p[lo:hi] >= (1 - rel_tol) * top)
    changes: BoolArray = first_loss | edge | close
    return changes


def _climb_tolerance_w_kg(rs: RobustSettings, g_mps2: float) -> tuple[float, float]:
    """The P/m difference [W/kg] from the best climb's plateau up to which a climb counts
    fully, and from which it no longer counts: ``full_power_climb_grade_pct`` as the
    critical grade at 80 km/h it moves, g v₈₀ · grade (P/m enters the critical grade as
    P/(m v₈₀ g))."""
    full, zero = rs.full_power_climb_grade_pct
    scale = g_mps2 * HIGHWAY_SPEED_MPS / 100.0
    return full * scale, zero * scale


def sustained_power(p: FloatArray, enabled: BoolArray, min_run: int) -> FloatArray:
    """The specific power held for ``min_run`` samples: at each sample, the least p of the
    last ``min_run`` (−inf unless all of them are enabled).

    Full power is what the engine sustains; a single high sample (a hold step of a slow radar
    in the acceleration, a gust) is not, and taken as the maximum it left no run of samples
    near it — no P/m for the rest of the drive (measured with a 5 Hz radar, docs/accuracy.md).
    """
    q = np.where(enabled, p, -np.inf)
    if min_run <= 1:
        return q
    # the window [i − min_run + 1, i]; before the first full window the padding's −inf
    held: FloatArray = minimum_filter1d(
        q, min_run, mode="constant", cval=-np.inf, origin=(min_run - 1) // 2
    )
    return held


def _full_power_weights(
    p: FloatArray,
    gates: tuple[BoolArray, BoolArray],
    held: FloatArray,
    upto: int,
    min_run: int,
    rs: RobustSettings,
    g_mps2: float,
    cache: dict[tuple[int, int], _Plateau | None] | None = None,
) -> tuple[FloatArray, float]:
    """The full-power samples up to ``upto`` as weights (0…1) and P/m [W/kg] from them.

    ``gates`` = (enabled, lost of :func:`speed_lost`). Each climb (a run of enabled samples)
    that has lost speed by ``upto`` (at full power, :func:`full_power_evidence_index`) has
    its plateau (:func:`_climb_plateau`). A map grade error b adds g v b to a climb's p: the
    highest plateau is the one whose grade the map overstates most (issue 18, bias1 37:
    +0.69 % on its envelope). So P/m is the mean of the climbs' plateaus, each with its
    number of samples and a weight tapering from 1 to 0 over the difference to the best
    plateau in :func:`_climb_tolerance_w_kg` (the map's grade error between two climbs; a
    climb held below full power by a cruise controller lies further below). ``cache`` keeps
    the plateaus of the climbs [lo, hi) already seen (for the same p, held and gates).
    """
    weights = np.zeros(p.size)
    enabled, lost = gates
    cache = {} if cache is None else cache
    plateaus = []
    for lo, hi in intervals(enabled[:upto], 1):
        if (lo, hi) not in cache:
            cache[lo, hi] = _climb_plateau(p, held, lost, (lo, hi), rs.full_power_rel_tol, min_run)
        plateau = cache[lo, hi]
        if plateau is not None:
            plateaus.append(plateau)
    if not plateaus:
        return weights, float("nan")
    values = np.array([c.value_w_kg for c in plateaus])
    counts = np.array([c.count for c in plateaus], dtype=np.float64)
    climb_weights = _taper(values.max() - values, *_climb_tolerance_w_kg(rs, g_mps2))
    for c, w in zip(plateaus, climb_weights, strict=True):
        weights[c.lo : c.lo + c.near.size][c.near] = w
    return weights, float(np.sum(climb_weights * counts * values) / np.sum(climb_weights * counts))


def _climb_spread_w_kg(p: FloatArray, weights: FloatArray, enabled: BoolArray) -> float:
    """The weighted rms [W/kg] of the full-power samples' p about their own climb's plateau
    median (:func:`_full_power_weights`): the noise of p at full power, without the climbs'
    differences (a map grade error between climbs, which the posterior's grade bias carries)."""
    sq, total = 0.0, 0.0
    for lo, hi in intervals(enabled, 1):
        w = weights[lo:hi]
        on = w > 0
        if on.any():
            x = p[lo:hi][on]
            sq += float(np.sum(w[on] * (x - np.median(x)) ** 2))
            total += float(np.sum(w[on]))
    return float(np.sqrt(sq / total)) if total > 0 else float("nan")


@dataclass(frozen=True, kw_only=True)
class _Plateau:
    """A climb's full-power plateau: ``near`` marks its samples from ``lo`` on."""

    lo: int
    near: BoolArray
    count: int
    value_w_kg: float


def _climb_plateau(
    p: FloatArray,
    held: FloatArray,
    lost: BoolArray,
    run: tuple[int, int],
    rel_tol: float,
    min_run: int,
) -> _Plateau | None:
    """The plateau of the climb ``run`` = [lo, hi) (a run of enabled samples): the runs of at
    least ``min_run`` samples within ``rel_tol`` of the climb's highest sustained p
    (``held``), and their median p [W/kg]; None unless the climb has lost speed (``lost``)
    and sustained a p > 0."""
    lo, hi = run
    top = float(np.max(held[lo:hi]))
    if not (top > 0 and lost[lo:hi].any()):
        return None
    near = np.zeros(hi - lo, dtype=bool)
    with np.errstate(invalid="ignore"):
        close = p[lo:hi] >= (1 - rel_tol) * top
    for a, b in intervals(close, min_run):
        near[a:b] = True
    if not near.any():
        return None
    return _Plateau(
        lo=lo, near=near, count=int(near.sum()), value_w_kg=float(np.median(p[lo:hi][near]))
    )


def _value_at(x: FloatArray, t: FloatArray, t_s: float) -> float:
    k = int(np.clip(np.searchsorted(t, t_s), 0, x.size - 1))
    return float(x[k])


def _null_summary() -> dict[str, object]:
    return {
        "c_air": None,
        "c_r": None,
        "force_per_mass_max_mps2": None,
        "mass_kg_interval": None,
        "max_power_w_interval": None,
        "intervals": None,
        "trusted_from_s": None,
    }


def _c_air_interval(fit: RoadLoadFit) -> tuple[float, float]:
    """The 95 % interval of C_air [1/m], its lower bound kept above 5 % of C_air."""
    c, sd = fit.c_air_per_m, fit.c_air_sd_per_m
    return max(c - Z95 * sd, c * 0.05), c + Z95 * sd


@dataclass(frozen=True, kw_only=True)
class _PosteriorEvent:
    """What the posterior needs at one refit: the fit from sample ``start`` on and the full
    power found so far (None before the first)."""

    start: int
    fit: FitMoments
    power: PowerMoments | None


def _fit_moments(
    track: Track, cands: list[_Candidate], fit: RoadLoadFit, accepted: list[int], rs: RobustSettings
) -> FitMoments:
    """The fit's mean, covariance and prior precision, and its coasts' mean speed."""
    idx = np.concatenate([np.arange(cands[j].lo, cands[j].fit_hi) for j in accepted])
    v = track.speed_mps[idx]
    return FitMoments(
        theta=np.array([fit.c_air_per_m, fit.cr, fit.inertia]),
        covariance=fit.covariance,
        prior_precision=np.array([0.0, rs.cr_prior_sd**-2, rs.inertia_prior_sd**-2]),
        coast_speed_mps=float(np.nanmean(v)),
    )


def _power_moments(
    track: Track,
    fit: RoadLoadFit,
    envelope: tuple[FloatArray, float, float],
    g_mps2: float,
    rs: RobustSettings,
) -> PowerMoments:
    """P/m of the envelope (the full-power samples' weights and the P/m from them, as
    :func:`_full_power_weights`, and p's spread about its climbs' plateaus, as
    :func:`_climb_spread_w_kg`), its standard error and its derivatives by (C_air, c_r, δ)
    (from p's formula in :func:`_full_power`), weighted as the samples count in P/m.

    The standard error of a median is ≈ 1.25 σ/√n (normal samples); samples within
    ``noise_correlation_s`` count as one, as in :func:`fit_road_load`.
    """
    weights, p_per_m, spread = envelope
    mask = weights > 0
    w = weights[mask]
    v, a = track.speed_mps[mask], track.accel_mps2[mask]
    _, cos_a = sin_cos_grade(track.grade_pct[mask])
    n_eff = max(float(w.sum()) * track.sample_time_s / rs.noise_correlation_s, 1.0)
    return PowerMoments(
        power_per_mass_w_kg=p_per_m,
        sd_w_kg=1.2533 * spread / np.sqrt(n_eff),
        theta=np.array([fit.c_air_per_m, fit.cr, fit.inertia]),
        sensitivity=np.array(
            [
                np.average(v**3, weights=w),
                g_mps2 * np.average(v * cos_a, weights=w),
                np.average(v * a, weights=w),
            ],
            dtype=np.float64,
        ),
        speed_mps=float(np.average(v, weights=w)),
        highway_air_speed_mps=_highway_air_speed_mps(track),
    )


def _trusted_from_s(
    t: FloatArray,
    settings: AnalysisSettings,
    half_rho_cda_kg_m: float,
    events: list[_PosteriorEvent],
) -> float | None:
    """Seconds from the track start to the first refit whose 90 % mass interval lies within
    the mass estimate of the time ± ``PosteriorSettings.trusted_rel_halfwidth``."""
    ps, rs = settings.posterior, settings.robust
    for ev in events:
        draws = posterior_draws(ev.fit, None, ps, settings.vehicle.g_mps2, rs.plausible_mass_kg)
        mass_90 = central_intervals({"mass_kg": draws["mass_kg"]}, ("90",))["mass_kg"]["90"]
        if within_rel(mass_90, half_rho_cda_kg_m / ev.fit.theta[0], ps.trusted_rel_halfwidth):
            return float(t[ev.start] - t[0])
    return None


def _final_summary(
    t: FloatArray,
    p_per_m: FloatArray,
    settings: AnalysisSettings,
    half_rho_cda_kg_m: float,
    fits: list[tuple[int, RoadLoadFit, list[int]]],
    events: list[_PosteriorEvent],
) -> dict[str, object]:
    if not fits:
        return _null_summary()
    fit, last, ps = fits[-1][1], events[-1], settings.posterior
    finite_p = p_per_m[np.isfinite(p_per_m)]
    p_m = float(finite_p[-1]) if finite_p.size else float("nan")
    draws = posterior_draws(
        last.fit, last.power, ps, settings.vehicle.g_mps2, settings.robust.plausible_mass_kg
    )
    intervals = central_intervals(draws, ps.levels_pct)
    return {
        "c_air": fit.c_air_per_m,
        "c_r": fit.cr,
        "inertia_factor": fit.inertia,
        "c_air_interval": list(_c_air_interval(fit)),
        "force_per_mass_max_mps2": p_m / HIGHWAY_SPEED_MPS if np.isfinite(p_m) else None,
        "power_per_mass_max_w_kg": p_m if np.isfinite(p_m) else None,
        "mass_kg_interval": intervals["mass_kg"].get("90"),
        "max_power_w_interval": intervals.get("max_power_w", {}).get("90"),
        "intervals": intervals,
        "trusted_from_s": _trusted_from_s(t, settings, half_rho_cda_kg_m, events),
        "accepted_coasts": len(fits[-1][2]),
    }
