"""Compiled kernels of the thesis pass: one loop over the samples instead of many array passes.

The batch pass of :mod:`vahead_cli.estimation.pipeline` is some 60–80 numpy passes over each
track, four
IIR filters and a prefix scan, and a Python loop over the events; each array pass is cheap,
but together they cost ≈ 170 ns per sample. :func:`thesis_track` does the same work in
compiled loops (numba, the optional ``fast`` extra: ``pip install 'vahead_cli[fast]'``), in
the numpy path's order:

1. a *pass* from its start sample to the track's end with one c_r: the specific road load,
   κ (4.1), F_nom (5.2), both constant-velocity Kalman blocks, the coasting gates (situation
   and κ̂ gate), the full-power detector's enabling gates, the running maximum of F̂_nom and
   the full-power candidates, the runs of both masks at least their minimum length — what
   ``pipeline._track_data`` and ``pipeline._compute_pass`` compute;
2. the *events* of ``pipeline.estimate_track``: full-power intervals before the next coasting
   interval's end update the max-force RLS (5.8) with the mass of the time; at a coasting
   interval's end the median test, the mass RLS (4.7) and, when the accepted mass moves c_r
   across the 31 t switch, a new pass from there with the filter state carried over;
3. the per-sample outputs: the mass of the time, the held max force, P_max, the estimated
   and the measured critical grade.

They follow the numpy path step by step and are tested equal to it (tests/test_fused.py):
the same Kalman gains (``filters._gain_table``, indexed by the measurement count, the last
entry from then on), a missing measurement pauses both blocks (state and count held, output
NaN), the same gates with NaN failing every comparison, and the RLS closed forms summed in
the order of ``np.cumsum``. What differs is rounding only: the Kalman states are the
predict/update recursion itself instead of a prefix scan and IIRs, sin α and cos α of
α = atan(grade/100) are u/√(1 + u²) and 1/√(1 + u²) (u = grade/100; the same values without
three library calls per sample), and an interval's mean κ is summed in sample order instead
of numpy's pairwise order.

Every threshold comes in as a plain float from the settings dataclasses (the one source of
every value); the kernels hold none. They are compiled on first use and cached on disk
(``cache=True``); ``VAHEAD_JIT=0`` makes :mod:`vahead_cli.estimation.pipeline` keep the numpy path.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, TypeVar, cast

import numba
import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]

_F = TypeVar("_F", bound=Callable[..., Any])

#: Columns of the coasting records :func:`thesis_track` returns.
COAST_COLUMNS = ("lo", "hi", "kappa_mean", "accepted", "mass_kg")
#: Columns of its full-power records.
FULL_COLUMNS = ("lo", "hi", "max_force_n")


def _jit(fn: _F) -> _F:
    """``numba.njit`` with the on-disk cache and IEEE division (x/0 → ±inf or NaN, no raise)."""
    return cast(_F, numba.njit(cache=True, error_model="numpy", nogil=True)(fn))


@_jit
def uniform_step_s(t_s: FloatArray) -> tuple[bool, float]:
    """The median of the time differences [s] when they take at most four distinct values.

    The differences of a uniform clock take a few values (the rounding of one step), so
    they are counted instead of sorted. Returns (True, median) — NaN when a difference is
    NaN, as :func:`numpy.median` — or (False, NaN) for fewer than two samples or more than
    four distinct differences (the caller then takes :func:`numpy.median`).
    """
    m = t_s.size - 1
    if m < 1:
        return False, np.nan
    values = np.empty(4)
    counts = np.zeros(4, dtype=np.int64)
    k = 0
    for i in range(m):
        step = t_s[i + 1] - t_s[i]
        if math.isnan(step):
            return True, np.nan
        j = 0
        while j < k and values[j] != step:
            j += 1
        if j == k:
            if k == values.size:
                return False, np.nan
            values[k] = step
            k += 1
        counts[j] += 1
    # Sort the distinct values (with their counts) by insertion.
    for j in range(1, k):
        value, count = values[j], counts[j]
        i = j - 1
        while i >= 0 and values[i] > value:
            values[i + 1], counts[i + 1] = values[i], counts[i]
            i -= 1
        values[i + 1], counts[i + 1] = value, count
    # The difference of rank m // 2 and, for an even count, the one before it.
    lower = upper = np.nan
    seen = 0
    for j in range(k):
        if seen <= (m - 1) // 2 < seen + counts[j]:
            lower = values[j]
        if seen <= m // 2 < seen + counts[j]:
            upper = values[j]
        seen += counts[j]
    return True, upper if m % 2 == 1 else (lower + upper) / 2


@_jit
def _signals(
    speed_mps: float,
    accel_mps2: float,
    grade_pct: float,
    ok: bool,
    cr: float,
    g_mps2: float,
    half_rho_cda_kg_m: float,
    nominal_mass_kg: float,
) -> tuple[float, float, float]:
    """Specific road load [m/s²], κ [1/m] and F_nom [N] of one sample, as the numpy path.

    κ is NaN unless the sample is valid with v > 0, F_nom NaN unless it is valid.
    """
    # sin α and cos α of α = atan(u), u = grade/100, without three library calls:
    # sin(atan u) = u/√(1 + u²), cos(atan u) = 1/√(1 + u²).
    u = grade_pct / 100.0
    cos_a = 1.0 / math.sqrt(1.0 + u * u)
    load = accel_mps2 + g_mps2 * (u * cos_a + cr * cos_a)
    v2 = speed_mps * speed_mps
    kappa = load / v2 if ok and speed_mps > 0 else np.nan
    fnom = nominal_mass_kg * load + half_rho_cda_kg_m * v2 if ok else np.nan
    return load, kappa, fnom


@_jit
def _grow(records: FloatArray) -> FloatArray:
    """The same records in an array of twice the rows."""
    out = np.empty((2 * records.shape[0], records.shape[1]))
    for i in range(records.shape[0]):
        for j in range(records.shape[1]):
            out[i, j] = records[i, j]
    return out


@_jit
def thesis_track(
    speed_mps: FloatArray,
    accel_mps2: FloatArray,
    grade_pct: FloatArray,
    valid: BoolArray,
    gains_kappa: FloatArray,
    gains_force: FloatArray,
    x0: FloatArray,
    sample_time_s: float,
    g_mps2: float,
    half_rho_cda_kg_m: float,
    cr_light: float,
    cr_heavy: float,
    heavy_mass_kg: float,
    highway_speed_mps: float,
    drag_highway_n: float,
    nominal_mass_kg: float,
    mass_initial_kg: float,
    mass_p0: float,
    force_initial_n: float,
    force_p0: float,
    measured_min_speed_mps: float,
    coast_max_grade_pct: float,
    coast_min_accel_mps2: float,
    coast_min_speed_mps: float,
    coast_kappa_min_per_m: float,
    coast_kappa_max_per_m: float,
    coast_max_abs_rate_per_m_s: float,
    coast_min_samples: int,
    coast_accept_rel_tol: float,
    full_min_grade_pct: float,
    full_min_speed_mps: float,
    full_running_max_rel_tol: float,
    full_max_abs_rate_n_s: float,
    full_min_samples: int,
    kappa_out: FloatArray,
    kappa_filtered_out: FloatArray,
    kappa_rate_out: FloatArray,
    f_nominal_out: FloatArray,
    coasting_out: FloatArray,
    full_power_out: FloatArray,
    mass_out: FloatArray,
    max_force_out: FloatArray,
    max_power_out: FloatArray,
    critical_estimated_out: FloatArray,
    critical_measured_out: FloatArray,
) -> tuple[FloatArray, FloatArray]:
    """The thesis method on one track (figures 4.3 and 5.1), as ``pipeline.estimate_track``.

    Parameters
    ----------
    speed_mps, accel_mps2, grade_pct, valid
        The track: v [m/s], a [m/s²], grade [%] and where all three exist (n,).
    gains_kappa, gains_force
        Gain tables (m, 2) of the κ and the F_nom block (``filters._gain_table``): row k is
        the gain of measurement k + 1 from P0, the last row the steady gain.
    x0
        Initial predicted state [κ, κ̇, F_nom, Ḟ_nom] [1/m, 1/(m·s), N, N/s].
    sample_time_s
        T of the Kalman transition [s].
    g_mps2, half_rho_cda_kg_m, cr_light, cr_heavy, heavy_mass_kg
        Vehicle parameters: g [m/s²], ½ρC_dA [kg/m], c_r at most / above the heavy mass [-]
        and that mass [kg].
    highway_speed_mps, drag_highway_n
        Speed of P_max and of the critical grade [m/s] and the air drag ½ρC_dA v² there [N].
    nominal_mass_kg, mass_initial_kg, mass_p0, force_initial_n, force_p0
        m_nom of F_nom [kg]; θ0 = 1/m [1/kg] comes from the initial mass [kg]; P0 of the
        mass RLS; θ0 [N] and P0 of the max-force RLS.
    measured_min_speed_mps
        Speed above which the measured critical grade counts [m/s].
    coast_max_grade_pct, coast_min_accel_mps2, coast_min_speed_mps
        Situation gates of coasting: grade below [%], acceleration above [m/s²], speed
        above [m/s].
    coast_kappa_min_per_m, coast_kappa_max_per_m, coast_max_abs_rate_per_m_s
        κ̂ band [1/m] and the bound on |κ̂̇| [1/(m·s)].
    coast_min_samples
        Shortest coasting interval [samples] (≥ 1).
    coast_accept_rel_tol
        Relative tolerance of the median test [-].
    full_min_grade_pct, full_min_speed_mps
        Enabling gates of the full-power detector: grade above [%], speed above [m/s].
    full_running_max_rel_tol, full_max_abs_rate_n_s
        Tolerance below the running maximum of F̂_nom [-] and bound on |F̂̇_nom| [N/s].
    full_min_samples
        Shortest full-power interval [samples] (≥ 1).
    kappa_out, kappa_filtered_out, kappa_rate_out, f_nominal_out
        Outputs (n,): κ [1/m], κ̂ [1/m], κ̂̇ [1/(m·s)], F̂_nom [N]; NaN where missing.
    coasting_out, full_power_out
        Outputs (n,): 1 on accepted coasting samples / on the samples of full-power
        intervals that updated the max-force RLS, else 0.
    mass_out, max_force_out, max_power_out
        Outputs (n,): the mass estimate of the time [kg], F_w,max held from its last value
        [N], P_max at the highway speed [W]; NaN before the first.
    critical_estimated_out, critical_measured_out
        Outputs (n,): the critical grade (5.9) from F_w,max and the mass [%], the running
        maximum of the grade held with a ≥ 0 [%]; NaN before the first.

    Returns
    -------
    coasts
        One row per finished coasting interval, columns :data:`COAST_COLUMNS`: first and
        stop sample, mean κ [1/m], 1 if accepted, the mass after the update or (rejected)
        the mass the mean κ implies [kg].
    fulls
        One row per full-power interval met with a mass estimate (the others are skipped),
        columns :data:`FULL_COLUMNS`: first and stop sample, F_w,max after it [N].
    """
    n = speed_mps.size
    nan = np.nan
    last_gk = gains_kappa.shape[0] - 1
    last_gf = gains_force.shape[0] - 1
    for i in range(n):
        coasting_out[i] = 0.0
        full_power_out[i] = 0.0
        max_force_out[i] = nan  # the max-force RLS after each full-power sample, held below
    # The runs of both masks in the current pass (at least their minimum length, so at most
    # n // min + 1 of them), and per coasting run the filter state [κ, κ̇, F, Ḟ], measurement
    # count and running maximum after its last sample: where a new pass from its end starts.
    cap = n // coast_min_samples + 1
    coast_lo = np.empty(cap, dtype=np.int64)
    coast_hi = np.empty(cap, dtype=np.int64)
    coast_state = np.empty((cap, 4))
    coast_count = np.empty(cap, dtype=np.int64)
    coast_rmax = np.empty(cap)
    full_lo = np.empty(n // full_min_samples + 1, dtype=np.int64)
    full_hi = np.empty(full_lo.size, dtype=np.int64)
    # Finished coasting intervals never overlap, so there are at most ``cap`` of them.
    coasts = np.empty((cap, 5))
    fulls = np.empty((8, 3))
    n_coasts = 0
    n_fulls = 0
    stored = np.empty(cap)  # the κ means of finished intervals, sorted, for the median test
    n_stored = 0
    # Mass RLS (4.7): y = κ, φ = −½ρC_dA, θ = 1/m; max-force RLS (5.8): φ = 1, θ = F_w,max.
    phi_m = -half_rho_cda_kg_m
    theta_m, p_m, count_m = 1.0 / mass_initial_kg, mass_p0, 0
    theta_f, p_f, count_f = force_initial_n, force_p0, 0
    mass = nan
    cr = cr_light
    start = 0
    xk0, xk1, xf0, xf1 = x0[0], x0[1], x0[2], x0[3]
    count = 0
    rm = -np.inf
    while True:
        # ---------------------------------------------------------------- a pass from start
        n_c = 0
        n_f = 0
        c_start = -1
        f_start = -1
        for i in range(start, n):
            # The state before this sample: after the last one of a run ending here.
            b_k0, b_k1, b_f0, b_f1, b_count, b_rm = xk0, xk1, xf0, xf1, count, rm
            v = speed_mps[i]
            grade = grade_pct[i]
            ok = valid[i]
            _, kap, fn = _signals(
                v, accel_mps2[i], grade, ok, cr, g_mps2, half_rho_cda_kg_m, nominal_mass_kg
            )
            if math.isfinite(kap) and math.isfinite(fn):
                jk = min(count, last_gk)
                jf = min(count, last_gf)
                count += 1
                innovation = kap - xk0
                k_f = xk0 + gains_kappa[jk, 0] * innovation
                k_r = xk1 + gains_kappa[jk, 1] * innovation
                innovation = fn - xf0
                f_f = xf0 + gains_force[jf, 0] * innovation
                f_r = xf1 + gains_force[jf, 1] * innovation
                xk0 = k_f + sample_time_s * k_r
                xk1 = k_r
                xf0 = f_f + sample_time_s * f_r
                xf1 = f_r
            else:
                k_f = k_r = f_f = f_r = nan
            kappa_out[i] = kap
            kappa_filtered_out[i] = k_f
            kappa_rate_out[i] = k_r
            f_nominal_out[i] = f_f
            coast = (
                ok
                and grade < coast_max_grade_pct
                and accel_mps2[i] > coast_min_accel_mps2
                and v > coast_min_speed_mps
                and k_f > coast_kappa_min_per_m
                and k_f < coast_kappa_max_per_m
                and abs(k_r) < coast_max_abs_rate_per_m_s
            )
            if coast:
                if c_start < 0:
                    c_start = i
            elif c_start >= 0:
                if i - c_start >= coast_min_samples:
                    coast_lo[n_c] = c_start
                    coast_hi[n_c] = i
                    coast_state[n_c, 0] = b_k0
                    coast_state[n_c, 1] = b_k1
                    coast_state[n_c, 2] = b_f0
                    coast_state[n_c, 3] = b_f1
                    coast_count[n_c] = b_count
                    coast_rmax[n_c] = b_rm
                    n_c += 1
                c_start = -1
            enabled = ok and grade > full_min_grade_pct and v > full_min_speed_mps
            if enabled and math.isfinite(f_f) and f_f > rm:
                rm = f_f
            full = (
                enabled
                and math.isfinite(rm)
                and f_f >= rm - full_running_max_rel_tol * abs(rm)
                and abs(f_r) < full_max_abs_rate_n_s
            )
            if full:
                if f_start < 0:
                    f_start = i
            elif f_start >= 0:
                if i - f_start >= full_min_samples:
                    full_lo[n_f] = f_start
                    full_hi[n_f] = i
                    n_f += 1
                f_start = -1
        if c_start >= 0 and n - c_start >= coast_min_samples:
            coast_lo[n_c] = c_start
            coast_hi[n_c] = n
            coast_state[n_c, 0] = xk0
            coast_state[n_c, 1] = xk1
            coast_state[n_c, 2] = xf0
            coast_state[n_c, 3] = xf1
            coast_count[n_c] = count
            coast_rmax[n_c] = rm
            n_c += 1
        if f_start >= 0 and n - f_start >= full_min_samples:
            full_lo[n_f] = f_start
            full_hi[n_f] = n
            n_f += 1
        # ---------------------------------------------------------------- its events
        next_c = 0
        next_f = 0
        i = start  # first sample not yet handled
        new_pass = False
        while i < n:
            event = next_c < n_c
            stop = coast_hi[next_c] if event else n  # the end of the next coasting interval
            for j in range(i, stop):
                mass_out[j] = mass
            # Full-power intervals before it, with the mass of the time.
            while next_f < n_f and full_lo[next_f] < stop:
                lo, hi = full_lo[next_f], full_hi[next_f]
                next_f += 1
                if not math.isfinite(mass):
                    continue
                # The max-force RLS over the interval's observations (5.8) in the closed form
                # of filters.rls_scalar_batch, summed in np.cumsum's order; the road load
                # again exactly as the pass formed it.
                inv_p0 = 1.0 / p_f
                base = theta_f / p_f
                sum_y = 0.0
                k = 0
                theta = theta_f
                info = inv_p0
                for j in range(lo, hi):
                    load, _, _ = _signals(
                        speed_mps[j],
                        accel_mps2[j],
                        grade_pct[j],
                        valid[j],
                        cr,
                        g_mps2,
                        half_rho_cda_kg_m,
                        nominal_mass_kg,
                    )
                    y = mass * load + half_rho_cda_kg_m * (speed_mps[j] * speed_mps[j])
                    if math.isfinite(y):
                        sum_y = y if k == 0 else sum_y + y
                        k += 1
                        info = inv_p0 + float(k)
                        theta = (base + sum_y) / info
                        max_force_out[j] = theta
                    else:
                        max_force_out[j] = nan
                    full_power_out[j] = 1.0
                if k > 0:
                    # Non-finite values hold the one before (the estimate before the interval
                    # at its start), as estimate.MaxForceEstimator.update_samples.
                    prev = theta_f if count_f > 0 else nan
                    for j in range(lo, hi):
                        if math.isfinite(max_force_out[j]):
                            prev = max_force_out[j]
                        else:
                            max_force_out[j] = prev
                    theta_f = theta
                    p_f = 1.0 / info
                    count_f += k
                if n_fulls == fulls.shape[0]:
                    fulls = _grow(fulls)
                fulls[n_fulls, 0] = lo
                fulls[n_fulls, 1] = hi
                fulls[n_fulls, 2] = theta_f if count_f > 0 else nan
                n_fulls += 1
            if not event:
                break
            lo, hi = coast_lo[next_c], coast_hi[next_c]
            next_c += 1
            total = 0.0
            for j in range(lo, hi):
                total += kappa_out[j]
            kappa_mean = total / (hi - lo)
            # The median test (detect.close_to_median); the value is stored either way.
            if not math.isfinite(kappa_mean):
                accepted = False
            elif n_stored == 0:
                accepted = True
            else:
                # The median as statistics.median forms it.
                half = n_stored // 2
                pair = (stored[half - 1] + stored[half]) / 2 if n_stored > 1 else stored[0]
                med = stored[half] if n_stored % 2 == 1 else pair
                accepted = abs(kappa_mean - med) <= coast_accept_rel_tol * abs(med)
            if math.isfinite(kappa_mean):
                j = n_stored
                while j > 0 and stored[j - 1] > kappa_mean:
                    stored[j] = stored[j - 1]
                    j -= 1
                stored[j] = kappa_mean
                n_stored += 1
            if accepted:
                # The mass RLS over the interval's finite κ (closed form, cumsum order).
                sum_phi_y = 0.0
                sum_phi2 = 0.0
                k = 0
                for j in range(lo, hi):
                    coasting_out[j] = 1.0
                    kj = kappa_out[j]
                    if math.isfinite(kj):
                        if k == 0:
                            sum_phi_y = phi_m * kj
                            sum_phi2 = phi_m * phi_m
                        else:
                            sum_phi_y += phi_m * kj
                            sum_phi2 += phi_m * phi_m
                        k += 1
                if k > 0:
                    info = 1.0 / p_m + sum_phi2
                    theta_m = (theta_m / p_m + sum_phi_y) / info
                    p_m = 1.0 / info
                    count_m += k
                mass = 1.0 / theta_m if count_m > 0 and theta_m > 0 else nan
                mass_out[hi - 1] = mass
                interval_mass = mass
            elif math.isfinite(kappa_mean) and kappa_mean < 0:
                interval_mass = -half_rho_cda_kg_m / kappa_mean
            else:
                interval_mass = nan
            coasts[n_coasts, 0] = lo
            coasts[n_coasts, 1] = hi
            coasts[n_coasts, 2] = kappa_mean
            coasts[n_coasts, 3] = 1.0 if accepted else 0.0
            coasts[n_coasts, 4] = interval_mass
            n_coasts += 1
            i = hi
            new_cr = cr_heavy if math.isfinite(mass) and mass > heavy_mass_kg else cr_light
            if new_cr != cr:
                # c_r changes κ and F_nom from here on: a new pass from the interval's end,
                # with the filter state and running maximum after its last sample.
                cr = new_cr
                start = hi
                xk0, xk1 = coast_state[next_c - 1, 0], coast_state[next_c - 1, 1]
                xf0, xf1 = coast_state[next_c - 1, 2], coast_state[next_c - 1, 3]
                count = coast_count[next_c - 1]
                rm = coast_rmax[next_c - 1]
                new_pass = True
                break
        if not new_pass:
            break
    # -------------------------------------------------------------------- per-sample outputs
    held = nan
    measured = -np.inf
    for i in range(n):
        f = max_force_out[i]
        if math.isfinite(f):
            held = f
        max_force_out[i] = held
        max_power_out[i] = held * highway_speed_mps
        m = mass_out[i]
        if m > 0:
            mg = m * g_mps2
            cr_i = cr_heavy if m > heavy_mass_kg else cr_light
            critical_estimated_out[i] = 100.0 * (held / mg - drag_highway_n / mg - cr_i)
        else:
            critical_estimated_out[i] = nan
        grade = grade_pct[i]
        if (
            valid[i]
            and accel_mps2[i] >= 0
            and speed_mps[i] >= measured_min_speed_mps
            and grade > 0
            and grade > measured
        ):
            measured = grade
        critical_measured_out[i] = measured if math.isfinite(measured) else nan
    return coasts[:n_coasts], fulls[:n_fulls]
