"""The thesis method (figures 4.3 and 5.1): one kernel, scalar code over plain arrays.

The kernel is written once (pvlib ``spa.py`` style): :func:`~vahead_cli.physics.jit` compiles
it with numba when numba is installed and ``VAHEAD_JIT`` is not ``0``; otherwise the same
source runs as plain Python — the per-sample reference the tests hold the compiled kernel
equal to. Per track it does, in order:

1. a *pass* from its start sample to the track's end with one c_r: per sample the specific
   road load, κ (4.1) and F_nom (5.2), one predict/update step of both constant-velocity
   Kalman blocks (gains from ``filters.gain_table``, indexed by the measurement count, the
   last entry from then on; a missing measurement pauses both blocks), the coasting gates
   (situation and κ̂ gate), the full-power detector's enabling gates, the running maximum of
   F̂_nom and the runs of both masks at least their minimum length;
2. the *events* of the pass: full-power intervals before the next coasting interval's end
   update the max-force RLS (5.8) with the mass of the time; at a coasting interval's end the
   median test, the mass RLS (4.7) and, when the accepted mass moves c_r across the 31 t
   switch, a new pass from there with the filter state carried over;
3. the per-sample outputs: the mass of the time, the held max force, P_max, the estimated
   and the measured critical grade.

The RLS run in their closed form for λ = 1 (θ = (θ0/P0 + Σφy)/(1/P0 + Σφ²)), summed in sample
order. Every threshold comes in through :class:`ThesisConstants`, built from the settings
dataclasses in one place (:func:`thesis_constants`); the kernel holds none.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from vahead_cli.arrays import BoolArray, FloatArray, IntArray
from vahead_cli.estimation.detect import (
    coasting_kappa_gate,
    coasting_situation,
    full_power_enabled,
    measured_critical_grade_pct,
)
from vahead_cli.estimation.filters import gain_table, kalman_with_step
from vahead_cli.estimation.types import (
    SAMPLE_COLUMNS,
    AnalysisSettings,
    CoastingInterval,
    FullPowerInterval,
    TrackResult,
    empty_samples,
)
from vahead_cli.frame.normalise import Track
from vahead_cli.physics import (
    HIGHWAY_SPEED_MPS,
    critical_grade_pct,
    hold_last_finite,
    jit,
    kappa_per_m,
    mass_from_kappa_kg,
    max_power_w,
    rolling_resistance,
    specific_road_load_mps2,
    wheel_force_n,
)

#: The per-sample columns the kernel writes (rows of its output), in this order: every column
#: of estimates.csv after the three the track itself gives (speed, acceleration, grade).
KERNEL_COLUMNS = SAMPLE_COLUMNS[3:]
(
    KAPPA,
    KAPPA_FILTERED,
    KAPPA_RATE,
    F_NOMINAL,
    COASTING,
    FULL_POWER,
    MASS,
    MAX_FORCE,
    MAX_POWER,
    CRITICAL_ESTIMATED,
    CRITICAL_MEASURED,
) = range(len(KERNEL_COLUMNS))

#: Filter state of a pass: [κ, κ̇, F_nom, Ḟ_nom] predicted, the measurement count, the
#: running maximum of F̂_nom.
_XK0, _XK1, _XF0, _XF1, _COUNT, _RMAX = range(6)
#: Estimator state: mass RLS θ = 1/m, P, samples; max-force RLS θ, P, samples; the mass [kg].
_THETA_M, _P_M, _COUNT_M, _THETA_F, _P_F, _COUNT_F, _MASS = range(7)
#: Counters: stored κ means, coasting records, full-power records.
_N_STORED, _N_COASTS, _N_FULLS = range(3)

#: Columns of the coasting records :func:`thesis_kernel` returns.
COAST_COLUMNS = ("lo", "hi", "kappa_mean", "accepted", "mass_kg")
#: Columns of its full-power records.
FULL_COLUMNS = ("lo", "hi", "max_force_n")


class ThesisInput(NamedTuple):
    """The arrays of one track the kernel reads (contiguous float64 / bool)."""

    speed_mps: FloatArray
    accel_mps2: FloatArray
    grade_pct: FloatArray
    #: Where speed, acceleration and grade all exist.
    valid: BoolArray
    #: Gain tables (m, 2) of the κ and the F_nom block (``filters.gain_table``): row k is the
    #: gain of measurement k + 1 from P0, the last row the steady gain.
    gains_kappa: FloatArray
    gains_force: FloatArray
    #: Initial predicted state [κ, κ̇, F_nom, Ḟ_nom] [1/m, 1/(m·s), N, N/s].
    x0: FloatArray


class ThesisConstants(NamedTuple):
    """Every number the kernel uses, as plain scalars (see :func:`thesis_constants`)."""

    sample_time_s: float
    g_mps2: float
    half_rho_cda_kg_m: float
    cr_light: float
    cr_heavy: float
    heavy_mass_kg: float
    highway_speed_mps: float
    #: ½ρC_dA v² at the highway speed [N].
    drag_highway_n: float
    nominal_mass_kg: float
    mass_initial_kg: float
    mass_p0: float
    force_initial_n: float
    force_p0: float
    measured_min_speed_mps: float
    coast_max_grade_pct: float
    coast_min_accel_mps2: float
    coast_min_speed_mps: float
    coast_kappa_min_per_m: float
    coast_kappa_max_per_m: float
    coast_max_abs_rate_per_m_s: float
    coast_min_samples: int
    coast_accept_rel_tol: float
    full_min_grade_pct: float
    full_min_speed_mps: float
    full_running_max_rel_tol: float
    full_max_abs_rate_n_s: float
    full_min_samples: int


def thesis_constants(settings: AnalysisSettings, sample_time_s: float) -> ThesisConstants:
    """The kernel's numbers from the settings, with T = ``sample_time_s`` [s]."""
    veh, est = settings.vehicle, settings.estimator
    cs, fs = settings.coasting, settings.full_power
    return ThesisConstants(
        sample_time_s=float(sample_time_s),
        g_mps2=float(veh.g_mps2),
        half_rho_cda_kg_m=float(veh.half_rho_cda_kg_m),
        cr_light=float(veh.cr_light),
        cr_heavy=float(veh.cr_heavy),
        heavy_mass_kg=float(veh.heavy_mass_kg),
        highway_speed_mps=HIGHWAY_SPEED_MPS,
        drag_highway_n=float(veh.half_rho_cda_kg_m * HIGHWAY_SPEED_MPS**2),
        nominal_mass_kg=float(est.nominal_mass_kg),
        mass_initial_kg=float(est.mass_initial_kg),
        mass_p0=float(est.mass_p0),
        force_initial_n=float(est.force_initial_n),
        force_p0=float(est.force_p0),
        measured_min_speed_mps=float(est.measured_min_speed_mps),
        coast_max_grade_pct=float(cs.max_grade_pct),
        coast_min_accel_mps2=float(cs.min_accel_mps2),
        coast_min_speed_mps=float(cs.min_speed_mps),
        coast_kappa_min_per_m=float(cs.kappa_min_per_m),
        coast_kappa_max_per_m=float(cs.kappa_max_per_m),
        coast_max_abs_rate_per_m_s=float(cs.max_abs_kappa_rate_per_m_s),
        coast_min_samples=max(int(np.ceil(cs.min_duration_s / sample_time_s)), 1),
        coast_accept_rel_tol=float(cs.accept_rel_tol),
        full_min_grade_pct=float(fs.min_grade_pct),
        full_min_speed_mps=float(fs.min_speed_mps),
        full_running_max_rel_tol=float(fs.running_max_rel_tol),
        full_max_abs_rate_n_s=float(fs.max_abs_force_rate_n_s),
        full_min_samples=max(int(np.ceil(fs.min_duration_s / sample_time_s)), 1),
    )


# --------------------------------------------------------------------------- the kernel


@jit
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


@jit
def _signals(inp: ThesisInput, c: ThesisConstants, i: int, cr: float) -> tuple[float, float, float]:
    """Specific road load [m/s²], κ [1/m] and F_nom [N] of sample ``i`` with ``cr``.

    κ is NaN unless the sample is valid with v > 0, F_nom NaN unless it is valid.
    """
    v = inp.speed_mps[i]
    ok = inp.valid[i]
    load = specific_road_load_mps2(inp.accel_mps2[i], inp.grade_pct[i], cr, c.g_mps2)
    kappa = kappa_per_m(load, v) if ok and v > 0 else np.nan
    fnom = wheel_force_n(c.nominal_mass_kg, load, v, c.half_rho_cda_kg_m) if ok else np.nan
    return load, kappa, fnom


#: The filter state of a pass as scalars (kept in registers in the per-sample loop):
#: [κ, κ̇, F_nom, Ḟ_nom] predicted, the measurement count, the running maximum of F̂_nom.
FilterState = tuple[float, float, float, float, float, float]


@jit
def _kalman_step(
    x: FilterState, inp: ThesisInput, dt: float, kappa: float, fnom: float
) -> tuple[FilterState, tuple[float, float, float, float]]:
    """One update and time step of both blocks from state ``x``: the new state and the
    filtered [κ̂, κ̂̇, F̂_nom, F̂̇_nom] — NaN, and the state held, when a measurement is
    missing."""
    if not (math.isfinite(kappa) and math.isfinite(fnom)):
        return x, (np.nan, np.nan, np.nan, np.nan)
    count = int(x[_COUNT])
    jk = min(count, inp.gains_kappa.shape[0] - 1)
    jf = min(count, inp.gains_force.shape[0] - 1)
    innovation = kappa - x[_XK0]
    k_f = x[_XK0] + inp.gains_kappa[jk, 0] * innovation
    k_r = x[_XK1] + inp.gains_kappa[jk, 1] * innovation
    innovation = fnom - x[_XF0]
    f_f = x[_XF0] + inp.gains_force[jf, 0] * innovation
    f_r = x[_XF1] + inp.gains_force[jf, 1] * innovation
    state = (k_f + dt * k_r, k_r, f_f + dt * f_r, f_r, float(count + 1), x[_RMAX])
    return state, (k_f, k_r, f_f, f_r)


@jit
def _sample_situations(
    inp: ThesisInput,
    c: ThesisConstants,
    i: int,
    filtered: tuple[float, float, float, float],
    rm: float,
) -> tuple[bool, bool, float]:
    """Whether sample ``i`` is a coasting and a full-power candidate, and the running maximum
    of F̂_nom [N] after it (``rm`` before)."""
    k_f, k_r, f_f, f_r = filtered
    v, a, grade, ok = inp.speed_mps[i], inp.accel_mps2[i], inp.grade_pct[i], inp.valid[i]
    coast = coasting_situation(
        v, a, grade, ok, c.coast_max_grade_pct, c.coast_min_accel_mps2, c.coast_min_speed_mps
    ) and coasting_kappa_gate(
        k_f, k_r, c.coast_kappa_min_per_m, c.coast_kappa_max_per_m, c.coast_max_abs_rate_per_m_s
    )
    enabled = full_power_enabled(v, grade, ok, c.full_min_grade_pct, c.full_min_speed_mps)
    if enabled and math.isfinite(f_f) and f_f > rm:
        rm = f_f
    full = (
        enabled
        and math.isfinite(rm)
        and f_f >= rm - c.full_running_max_rel_tol * abs(rm)
        and abs(f_r) < c.full_max_abs_rate_n_s
    )
    return coast, full, rm


@jit
def _detect_pass(
    inp: ThesisInput,
    c: ThesisConstants,
    cr: float,
    start: int,
    filt: FloatArray,
    out: FloatArray,
    runs: tuple[IntArray, FloatArray, IntArray],
) -> tuple[int, int]:
    """A pass from ``start`` to the track's end with ``cr``: κ, the filter and both detectors.

    Writes κ, κ̂, κ̂̇ and F̂_nom from ``start`` on into ``out`` and the runs of both masks (at
    least their minimum length) into ``runs`` = (coasting [lo, hi), the filter state after
    each coasting run's last sample, full power [lo, hi)); returns how many of each.
    """
    coast_runs, coast_state, full_runs = runs
    n = inp.speed_mps.size
    n_c = n_f = 0
    c_start = f_start = -1
    x = (filt[0], filt[1], filt[2], filt[3], filt[4], filt[5])
    for i in range(start, n):
        # The state before this sample: after the last one of a run ending here.
        before = x
        _, kappa, fnom = _signals(inp, c, i, cr)
        x, filtered = _kalman_step(x, inp, c.sample_time_s, kappa, fnom)
        out[KAPPA, i] = kappa
        out[KAPPA_FILTERED, i] = filtered[0]
        out[KAPPA_RATE, i] = filtered[1]
        out[F_NOMINAL, i] = filtered[2]
        coast, full, rm = _sample_situations(inp, c, i, filtered, x[_RMAX])
        x = (x[0], x[1], x[2], x[3], x[4], rm)
        if coast:
            if c_start < 0:
                c_start = i
        elif c_start >= 0:
            if i - c_start >= c.coast_min_samples:
                coast_runs[n_c, 0], coast_runs[n_c, 1] = c_start, i
                for q in range(6):
                    coast_state[n_c, q] = before[q]
                n_c += 1
            c_start = -1
        if full:
            if f_start < 0:
                f_start = i
        elif f_start >= 0:
            if i - f_start >= c.full_min_samples:
                full_runs[n_f, 0], full_runs[n_f, 1] = f_start, i
                n_f += 1
            f_start = -1
    for q in range(6):
        filt[q] = x[q]
    if c_start >= 0 and n - c_start >= c.coast_min_samples:
        coast_runs[n_c, 0], coast_runs[n_c, 1] = c_start, n
        coast_state[n_c, :] = filt
        n_c += 1
    if f_start >= 0 and n - f_start >= c.full_min_samples:
        full_runs[n_f, 0], full_runs[n_f, 1] = f_start, n
        n_f += 1
    return n_c, n_f


@jit
def _full_power_event(
    inp: ThesisInput,
    c: ThesisConstants,
    cr: float,
    lo: int,
    hi: int,
    out: FloatArray,
    est: tuple[FloatArray, IntArray, FloatArray, FloatArray, FloatArray],
) -> None:
    """The max-force RLS (5.8) over the full-power interval [lo, hi) with the mass of the time;
    nothing while no mass estimate exists."""
    rls, tally, _, _, fulls = est
    mass = rls[_MASS]
    if not math.isfinite(mass):
        return
    theta_f, p_f, count_f = rls[_THETA_F], rls[_P_F], rls[_COUNT_F]
    inv_p0 = 1.0 / p_f
    base = theta_f / p_f
    sum_y = 0.0
    k = 0
    theta = theta_f
    info = inv_p0
    for j in range(lo, hi):
        load, _, _ = _signals(inp, c, j, cr)
        y = wheel_force_n(mass, load, inp.speed_mps[j], c.half_rho_cda_kg_m)
        if math.isfinite(y):
            sum_y = y if k == 0 else sum_y + y
            k += 1
            info = inv_p0 + float(k)
            theta = (base + sum_y) / info
            out[MAX_FORCE, j] = theta
        else:
            out[MAX_FORCE, j] = np.nan
        out[FULL_POWER, j] = 1.0
    if k > 0:
        # Non-finite observations hold the estimate before (the one before the interval at
        # its start).
        hold_last_finite(out[MAX_FORCE, lo:hi], theta_f if count_f > 0 else np.nan)
        rls[_THETA_F] = theta
        rls[_P_F] = 1.0 / info
        rls[_COUNT_F] = count_f + k
    row = tally[_N_FULLS]
    fulls[row, 0] = lo
    fulls[row, 1] = hi
    fulls[row, 2] = rls[_THETA_F] if rls[_COUNT_F] > 0 else np.nan
    tally[_N_FULLS] = row + 1


@jit
def _median_test(kappa_mean: float, stored: FloatArray, n_stored: int, rel_tol: float) -> bool:
    """The median test of figure 4.3: ``kappa_mean`` within ``rel_tol`` of the median of the
    sorted ``stored[:n_stored]`` (the median as :func:`statistics.median` forms it).

    With nothing stored yet the interval is accepted: it already passed every gate, including
    the plausible κ band, and the thesis gives no earlier value to compare with.
    """
    if not math.isfinite(kappa_mean):
        return False
    if n_stored == 0:
        return True
    half = n_stored // 2
    pair = (stored[half - 1] + stored[half]) / 2 if n_stored > 1 else stored[0]
    med = stored[half] if n_stored % 2 == 1 else pair
    return bool(abs(kappa_mean - med) <= rel_tol * abs(med))


@jit
def _mass_update(c: ThesisConstants, lo: int, hi: int, out: FloatArray, rls: FloatArray) -> None:
    """The mass RLS (4.7: y = κ, φ = −½ρC_dA, θ = 1/m) over the finite κ of the accepted
    interval [lo, hi); flags it as coasting and writes the mass from its last sample on."""
    phi = -c.half_rho_cda_kg_m
    sum_phi_y = 0.0
    sum_phi2 = 0.0
    k = 0
    for j in range(lo, hi):
        out[COASTING, j] = 1.0
        kj = out[KAPPA, j]
        if math.isfinite(kj):
            if k == 0:
                sum_phi_y = phi * kj
                sum_phi2 = phi * phi
            else:
                sum_phi_y += phi * kj
                sum_phi2 += phi * phi
            k += 1
    if k > 0:
        info = 1.0 / rls[_P_M] + sum_phi2
        rls[_THETA_M] = (rls[_THETA_M] / rls[_P_M] + sum_phi_y) / info
        rls[_P_M] = 1.0 / info
        rls[_COUNT_M] += k
    theta_m = rls[_THETA_M]
    rls[_MASS] = 1.0 / theta_m if rls[_COUNT_M] > 0 and theta_m > 0 else np.nan
    out[MASS, hi - 1] = rls[_MASS]


@jit
def _coast_event(
    c: ThesisConstants,
    lo: int,
    hi: int,
    out: FloatArray,
    est: tuple[FloatArray, IntArray, FloatArray, FloatArray, FloatArray],
) -> None:
    """The end of the coasting interval [lo, hi): its mean κ, the median test (the mean is
    stored either way), the mass update if accepted, and its record."""
    rls, tally, stored, coasts, _ = est
    total = 0.0
    for j in range(lo, hi):
        total += out[KAPPA, j]
    kappa_mean = total / (hi - lo)
    n_stored = tally[_N_STORED]
    accepted = _median_test(kappa_mean, stored, n_stored, c.coast_accept_rel_tol)
    if math.isfinite(kappa_mean):
        j = n_stored
        while j > 0 and stored[j - 1] > kappa_mean:
            stored[j] = stored[j - 1]
            j -= 1
        stored[j] = kappa_mean
        tally[_N_STORED] = n_stored + 1
    if accepted:
        _mass_update(c, lo, hi, out, rls)
        interval_mass = rls[_MASS]
    else:
        interval_mass = mass_from_kappa_kg(kappa_mean, c.half_rho_cda_kg_m)
    row = tally[_N_COASTS]
    coasts[row, 0] = lo
    coasts[row, 1] = hi
    coasts[row, 2] = kappa_mean
    coasts[row, 3] = 1.0 if accepted else 0.0
    coasts[row, 4] = interval_mass
    tally[_N_COASTS] = row + 1


@jit
def _pass_events(
    inp: ThesisInput,
    c: ThesisConstants,
    cr: float,
    start: int,
    runs: tuple[IntArray, FloatArray, IntArray],
    n_runs: tuple[int, int],
    out: FloatArray,
    est: tuple[FloatArray, IntArray, FloatArray, FloatArray, FloatArray],
) -> int:
    """The events of a pass in time order; the coasting run after which c_r changes (a new
    pass starts at its end), or −1 when the pass reached the track's end."""
    coast_runs, _, full_runs = runs
    n_c, n_f = n_runs
    rls = est[0]
    n = inp.speed_mps.size
    next_c = next_f = 0
    i = start  # first sample not yet handled
    while i < n:
        event = next_c < n_c
        stop = coast_runs[next_c, 1] if event else n  # the end of the next coasting interval
        out[MASS, i:stop] = rls[_MASS]
        # Full-power intervals before it, with the mass of the time.
        while next_f < n_f and full_runs[next_f, 0] < stop:
            _full_power_event(inp, c, cr, full_runs[next_f, 0], full_runs[next_f, 1], out, est)
            next_f += 1
        if not event:
            break
        _coast_event(c, coast_runs[next_c, 0], stop, out, est)
        next_c += 1
        i = stop
        if rolling_resistance(rls[_MASS], c.cr_light, c.cr_heavy, c.heavy_mass_kg) != cr:
            return next_c - 1
    return -1


@jit
def _per_sample_outputs(inp: ThesisInput, c: ThesisConstants, out: FloatArray) -> None:
    """F_w,max held from its last value, P_max, the estimated critical grade (5.9) from it and
    the mass of the time, and the measured critical grade."""
    hold_last_finite(out[MAX_FORCE], np.nan)
    for i in range(inp.speed_mps.size):
        force = out[MAX_FORCE, i]
        out[MAX_POWER, i] = max_power_w(force, c.highway_speed_mps)
        m = out[MASS, i]
        if m > 0:
            cr = rolling_resistance(m, c.cr_light, c.cr_heavy, c.heavy_mass_kg)
            out[CRITICAL_ESTIMATED, i] = critical_grade_pct(
                force, m, cr, c.g_mps2, c.drag_highway_n
            )
        else:
            out[CRITICAL_ESTIMATED, i] = np.nan
    out[CRITICAL_MEASURED, :] = measured_critical_grade_pct(
        inp.grade_pct, inp.accel_mps2, inp.speed_mps, inp.valid, c.measured_min_speed_mps
    )


@jit
def thesis_kernel(
    inp: ThesisInput, c: ThesisConstants, out: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """The thesis method on one track.

    Parameters
    ----------
    inp
        The track's arrays (n samples) and the filter's gain tables and initial state.
    c
        The numbers of the method.
    out
        Output (len(:data:`KERNEL_COLUMNS`), n), one row per column: κ [1/m], κ̂ [1/m],
        κ̂̇ [1/(m·s)], F̂_nom [N] (NaN where missing); coasting and full power (1 on accepted
        coasting samples / on the samples of full-power intervals that updated the max-force
        RLS, else 0); the mass estimate of the time [kg], F_w,max held from its last value
        [N], P_max at the highway speed [W], the estimated and the measured critical grade
        [%] (NaN before the first).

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
    n = inp.speed_mps.size
    out[COASTING, :] = 0.0
    out[FULL_POWER, :] = 0.0
    out[MAX_FORCE, :] = np.nan  # the max-force RLS after each full-power sample, held later
    # Runs are at least their minimum length, so a pass has at most n // min + 1 of each;
    # finished coasting intervals never overlap; full-power records of one pass are disjoint,
    # so there are at most n // min + 1 plus one per pass (at most one per coasting record).
    cap = n // c.coast_min_samples + 1
    cap_full = n // c.full_min_samples + 1
    runs = (np.empty((cap, 2), np.int64), np.empty((cap, 6)), np.empty((cap_full, 2), np.int64))
    est = (
        np.array(
            [1.0 / c.mass_initial_kg, c.mass_p0, 0.0, c.force_initial_n, c.force_p0, 0.0, np.nan]
        ),
        np.zeros(3, np.int64),
        np.empty(cap),  # the κ means of finished intervals, sorted, for the median test
        np.empty((cap, len(COAST_COLUMNS))),
        np.empty((cap_full + cap + 1, len(FULL_COLUMNS))),
    )
    filt = np.array([inp.x0[0], inp.x0[1], inp.x0[2], inp.x0[3], 0.0, -np.inf])
    cr = c.cr_light
    start = 0
    while True:
        n_runs = _detect_pass(inp, c, cr, start, filt, out, runs)
        row = _pass_events(inp, c, cr, start, runs, n_runs, out, est)
        if row < 0:
            break
        # c_r changes κ and F_nom from here on: a new pass from the interval's end, with the
        # filter state and running maximum after its last sample.
        start = runs[0][row, 1]
        filt[:] = runs[1][row]
        cr = rolling_resistance(est[0][_MASS], c.cr_light, c.cr_heavy, c.heavy_mass_kg)
    _per_sample_outputs(inp, c, out)
    tally = est[1]
    return est[3][: tally[_N_COASTS]], est[4][: tally[_N_FULLS]]


# --------------------------------------------------------------------------- the method


def estimate_track(track: Track, settings: AnalysisSettings) -> TrackResult:
    """The thesis method on one track (figures 4.3 and 5.1) through :func:`thesis_kernel`."""
    if not track.estimated or track.n < 2:
        return TrackResult(
            track=track,
            samples=empty_samples(track),
            coasting_intervals=(),
            full_power_intervals=(),
        )
    t = np.ascontiguousarray(track.t_s, dtype=np.float64)
    counted, dt = uniform_step_s(t)
    kalman = kalman_with_step(settings.kalman, dt if counted else track.sample_time_s)
    inp = ThesisInput(
        speed_mps=np.ascontiguousarray(track.speed_mps, dtype=np.float64),
        accel_mps2=np.ascontiguousarray(track.accel_mps2, dtype=np.float64),
        grade_pct=np.ascontiguousarray(track.grade_pct, dtype=np.float64),
        valid=np.ascontiguousarray(track.valid, dtype=np.bool_),
        gains_kappa=gain_table(kalman.block(0))[0],
        gains_force=gain_table(kalman.block(1))[0],
        x0=np.array(kalman.x0, dtype=np.float64),
    )
    out = np.empty((len(KERNEL_COLUMNS), track.n))
    coasts, fulls = thesis_kernel(inp, thesis_constants(settings, kalman.sample_time_s), out)
    samples = {
        "target_speed_mps": track.speed_mps.copy(),
        "target_accel_mps2": track.accel_mps2.copy(),
        "target_grade_pct": track.grade_pct.copy(),
        **{name: out[row] for row, name in enumerate(KERNEL_COLUMNS)},
    }
    return TrackResult(
        track=track,
        samples=samples,
        coasting_intervals=tuple(
            CoastingInterval(
                t_start_s=float(t[int(lo)]),
                t_end_s=float(t[int(hi) - 1]),
                kappa_mean=kappa_mean,
                accepted=accepted == 1.0,
                mass_kg=mass_kg,
            )
            for lo, hi, kappa_mean, accepted, mass_kg in coasts.tolist()
        ),
        full_power_intervals=tuple(
            FullPowerInterval(
                t_start_s=float(t[int(lo)]), t_end_s=float(t[int(hi) - 1]), max_force_n=force_n
            )
            for lo, hi, force_n in fulls.tolist()
        ),
    )
