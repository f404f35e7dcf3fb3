"""The thesis pass written the plain way: one loop over the samples, scalar math.

This is what :func:`vahead_cli.estimation.pipeline.estimate_track` computes, without any of its
batch
machinery: per sample κ (4.1) and F_nom (5.2) from the current c_r, one predict/update step
of each constant-velocity Kalman block (the logic of ``KalmanFilter.step`` on Python floats),
the coasting and full-power gates, the median test at the end of each coasting run, and one
RLS step (3.13, λ = 1) per sample of an accepted coast or a full-power run. It exists to be
the yardstick of ``benchmarks/bench_pipeline.py`` (ratio b) and the reference that
``tests/test_reference_equal.py`` holds the batch pass equal to.

The event order is the batch pass's: a coasting run ends at the first sample that fails a
gate; if its median test accepts and the new mass moves c_r across the 31 t switch, that
sample is computed again with the new c_r from the filter state before it (the batch pass
starts its next segment there). Full-power runs update the max-force RLS when they end,
with the mass of the time, once they are at least ``min_duration_s`` long.
"""

from __future__ import annotations

import math
import statistics
from dataclasses import replace

import numpy as np

from vahead_cli.estimation.pipeline import (
    SAMPLE_COLUMNS,
    AnalysisSettings,
    CoastingInterval,
    FullPowerInterval,
    TrackResult,
)
from vahead_cli.frame.normalise import Track
from vahead_cli.physics import HIGHWAY_SPEED_MPS

NAN = float("nan")


class ScalarCvBlock:
    """One constant-velocity Kalman block [value, rate] on floats (eqs. 3.9a–d, C = [1, 0])."""

    __slots__ = ("p00", "p01", "p10", "p11", "q0", "q1", "r", "t", "x0", "x1")

    def __init__(
        self,
        sample_time_s: float,
        q: tuple[float, float],
        r: float,
        p0: tuple[float, float],
        x0: tuple[float, float],
    ) -> None:
        self.t = sample_time_s
        self.q0, self.q1 = q
        self.r = r
        self.x0, self.x1 = x0
        self.p00, self.p01, self.p10, self.p11 = p0[0], 0.0, 0.0, p0[1]

    def state(self) -> tuple[float, ...]:
        """Predicted state and covariance, to return to after a tentative step."""
        return (self.x0, self.x1, self.p00, self.p01, self.p10, self.p11)

    def restore(self, saved: tuple[float, ...]) -> None:
        """Back to a :meth:`state`."""
        self.x0, self.x1, self.p00, self.p01, self.p10, self.p11 = saved

    def step(self, y: float) -> tuple[float, float]:
        """Measurement update with y, then time update; returns the filtered [value, rate]."""
        p00, p01, p10, p11, t = self.p00, self.p01, self.p10, self.p11, self.t
        s = p00 + self.r
        k0 = p00 / s
        k1 = p10 / s
        innovation = y - self.x0
        x0 = self.x0 + k0 * innovation
        x1 = self.x1 + k1 * innovation
        f00 = p00 - k0 * p00
        f01 = p01 - k0 * p01
        f10 = p10 - k1 * p00
        f11 = p11 - k1 * p01
        self.x0 = x0 + t * x1
        self.x1 = x1
        a00 = f00 + t * f10
        a01 = f01 + t * f11
        self.p00 = a00 + t * a01 + self.q0
        self.p01 = a01
        self.p10 = f10 + t * f11
        self.p11 = f11 + self.q1
        return x0, x1


def reference_track(track: Track, settings: AnalysisSettings) -> TrackResult:
    """The thesis method on one track, sample by sample; the batch pass's results."""
    n = track.n
    v = track.speed_mps.tolist()
    acc = track.accel_mps2.tolist()
    grade = track.grade_pct.tolist()
    valid = track.valid.tolist()
    t_s = track.t_s.tolist()
    out = {c: [NAN] * n for c in SAMPLE_COLUMNS}
    out["target_speed_mps"] = list(v)
    out["target_accel_mps2"] = list(acc)
    out["target_grade_pct"] = list(grade)
    out["coasting"] = [0.0] * n
    out["full_power"] = [0.0] * n
    if not track.estimated or n < 2:
        return _result(track, out, [], [])

    veh, est = settings.vehicle, settings.estimator
    cs, fs = settings.coasting, settings.full_power
    kalman = settings.kalman
    dt = track.sample_time_s
    if math.isfinite(dt) and dt > 0 and abs(dt - kalman.sample_time_s) > 1e-9:
        kalman = replace(kalman, sample_time_s=dt)
    dt = kalman.sample_time_s
    min_coast = max(math.ceil(cs.min_duration_s / dt), 1)
    min_full = max(math.ceil(fs.min_duration_s / dt), 1)
    g_mps2 = veh.g_mps2
    half_rho_cda = veh.half_rho_cda_kg_m
    m_nom = est.nominal_mass_kg
    blocks = [
        ScalarCvBlock(
            kalman.sample_time_s,
            (kalman.q[2 * b], kalman.q[2 * b + 1]),
            kalman.r[b],
            (kalman.p0[2 * b], kalman.p0[2 * b + 1]),
            (kalman.x0[2 * b], kalman.x0[2 * b + 1]),
        )
        for b in range(2)
    ]
    # Mass RLS (4.7): y = κ, φ = −½ρC_dA, θ = 1/m.
    phi_mass = -half_rho_cda
    theta_m, p_m, n_m = 1.0 / est.mass_initial_kg, est.mass_p0, 0
    # Max-force RLS (5.8): φ = 1, θ = F_w,max.
    theta_f, p_f, n_f = est.force_initial_n, est.force_p0, 0
    stored: list[float] = []
    mass = NAN
    cr = veh.cr_light
    f_max = -math.inf
    coast_start = -1
    full_start = -1
    coasts: list[CoastingInterval] = []
    fulls: list[FullPowerInterval] = []
    force = [NAN] * n
    kappa_out, kf_out, kr_out, ff_out = (
        out["kappa"],
        out["kappa_filtered"],
        out["kappa_rate"],
        out["f_nominal_n"],
    )
    mass_out = out["mass_kg"]

    def signals(k: int, cr: float) -> tuple[float, float, float]:
        """(κ, F_nom, specific road load) of sample k; NaN when it is not valid."""
        if not valid[k] or not v[k] > 0:
            return NAN, NAN, NAN
        alpha = math.atan(grade[k] / 100.0)
        load = acc[k] + g_mps2 * (math.sin(alpha) + cr * math.cos(alpha))
        vk2 = v[k] * v[k]
        return load / vk2, m_nom * load + half_rho_cda * vk2, load

    def filtered(kappa: float, fnom: float) -> tuple[float, float, float, float]:
        """One step of both blocks (a pause when a measurement is missing)."""
        if math.isnan(kappa) or math.isnan(fnom):
            return NAN, NAN, NAN, NAN
        k_f, k_rate = blocks[0].step(kappa)
        f_f, f_rate = blocks[1].step(fnom)
        return k_f, k_rate, f_f, f_rate

    def coasting(k: int, k_f: float, k_rate: float) -> bool:
        return (
            valid[k]
            and grade[k] < cs.max_grade_pct
            and acc[k] > cs.min_accel_mps2
            and v[k] > cs.min_speed_mps
            and cs.kappa_min_per_m < k_f < cs.kappa_max_per_m
            and abs(k_rate) < cs.max_abs_kappa_rate_per_m_s
        )

    def end_coast(lo: int, hi: int) -> None:
        """The median test and mass update of the coasting run [lo, hi)."""
        nonlocal theta_m, p_m, n_m, mass
        values = [kappa_out[j] for j in range(lo, hi)]
        kappa_mean = math.fsum(values) / len(values)
        if not stored:
            accepted = True
        else:
            med = statistics.median(stored)
            accepted = abs(kappa_mean - med) <= cs.accept_rel_tol * abs(med)
        stored.append(kappa_mean)
        if accepted:
            for j in range(lo, hi):
                out["coasting"][j] = 1.0
                p_phi = p_m * phi_mass
                denom = 1.0 + phi_mass * p_phi
                theta_m += p_phi / denom * (kappa_out[j] - phi_mass * theta_m)
                p_m -= p_phi * p_phi / denom
                n_m += 1
            mass = 1.0 / theta_m if theta_m > 0 else NAN
            mass_out[hi - 1] = mass
            interval_mass = mass
        else:
            interval_mass = -half_rho_cda / kappa_mean if kappa_mean < 0 else NAN
        coasts.append(
            CoastingInterval(
                t_start_s=t_s[lo],
                t_end_s=t_s[hi - 1],
                kappa_mean=kappa_mean,
                accepted=accepted,
                mass_kg=interval_mass,
            )
        )

    def end_full(lo: int, hi: int) -> None:
        """The max-force RLS over the full-power run [lo, hi) with the mass of the time."""
        nonlocal theta_f, p_f, n_f
        if hi - lo < min_full or math.isnan(mass):
            return
        for j in range(lo, hi):
            alpha = math.atan(grade[j] / 100.0)
            load = acc[j] + g_mps2 * (math.sin(alpha) + cr * math.cos(alpha))
            y = mass * load + half_rho_cda * v[j] * v[j]
            denom = 1.0 + p_f
            theta_f += p_f / denom * (y - theta_f)
            p_f -= p_f * p_f / denom
            n_f += 1
            force[j] = theta_f
            out["full_power"][j] = 1.0
        fulls.append(FullPowerInterval(t_start_s=t_s[lo], t_end_s=t_s[hi - 1], max_force_n=theta_f))

    for k in range(n):
        saved = (blocks[0].state(), blocks[1].state())
        kappa, fnom, _ = signals(k, cr)
        k_f, k_rate, f_f, f_rate = filtered(kappa, fnom)
        is_coast = coasting(k, k_f, k_rate)
        if not is_coast and coast_start >= 0:
            if k - coast_start >= min_coast:
                end_coast(coast_start, k)
                new_cr = veh.cr_heavy if mass > veh.heavy_mass_kg else veh.cr_light
                if new_cr != cr:
                    # c_r changed: this sample again, from the filter state before it.
                    cr = new_cr
                    blocks[0].restore(saved[0])
                    blocks[1].restore(saved[1])
                    kappa, fnom, _ = signals(k, cr)
                    k_f, k_rate, f_f, f_rate = filtered(kappa, fnom)
                    is_coast = coasting(k, k_f, k_rate)
            coast_start = -1
        if is_coast and coast_start < 0:
            coast_start = k
        kappa_out[k], kf_out[k], kr_out[k], ff_out[k] = kappa, k_f, k_rate, f_f
        mass_out[k] = mass
        enabled = valid[k] and grade[k] > fs.min_grade_pct and v[k] > fs.min_speed_mps
        if enabled and not math.isnan(f_f):
            f_max = max(f_max, f_f)
        is_full = (
            enabled
            and math.isfinite(f_max)
            and f_f >= f_max - fs.running_max_rel_tol * abs(f_max)
            and abs(f_rate) < fs.max_abs_force_rate_n_s
        )
        if is_full and full_start < 0:
            full_start = k
        elif not is_full and full_start >= 0:
            end_full(full_start, k)
            full_start = -1
    if coast_start >= 0 and n - coast_start >= min_coast:
        end_coast(coast_start, n)
    if full_start >= 0:
        end_full(full_start, n)

    held = NAN
    mass_heavy, cr_light, cr_heavy = veh.heavy_mass_kg, veh.cr_light, veh.cr_heavy
    drag_80 = half_rho_cda * HIGHWAY_SPEED_MPS**2
    measured = -math.inf
    for k in range(n):
        if not math.isnan(force[k]):
            held = force[k]
        out["max_force_n"][k] = held
        out["max_power_w"][k] = held * HIGHWAY_SPEED_MPS
        m = mass_out[k]
        if m > 0:
            mg = m * g_mps2
            cr_k = cr_heavy if m > mass_heavy else cr_light
            out["critical_grade_pct_estimated"][k] = 100.0 * (held / mg - drag_80 / mg - cr_k)
        if (
            valid[k]
            and acc[k] >= 0
            and v[k] >= est.measured_min_speed_mps
            and grade[k] > 0
            and grade[k] > measured
        ):
            measured = grade[k]
        out["critical_grade_pct_measured"][k] = measured if math.isfinite(measured) else NAN
    return _result(track, out, coasts, fulls)


def _result(
    track: Track,
    out: dict[str, list[float]],
    coasts: list[CoastingInterval],
    fulls: list[FullPowerInterval],
) -> TrackResult:
    return TrackResult(
        track=track,
        samples={c: np.array(out[c], dtype=np.float64) for c in SAMPLE_COLUMNS},
        coasting_intervals=tuple(coasts),
        full_power_intervals=tuple(fulls),
    )
