"""The thesis kernel (:mod:`vahead_cli.estimation.thesis`): compiled and plain Python agree.

The kernel is one source; :func:`vahead_cli.physics.jit` compiles it when numba is installed
and ``VAHEAD_JIT`` is not ``0`` (decided once, at import). Plain Python is the per-sample
reference: a subprocess with ``VAHEAD_JIT=0`` runs the same tracks and this process (compiled)
must give every output column, interval and verdict bit for bit — on simulated drives
(scenarios ``short``, ``thesis``, ``truck-b``) with radar dropouts and grade gaps, on a 40 t
truck whose first accepted mass switches c_r to the heavy value, and on random tracks with
random settings. The kernel's Kalman step is held to the textbook filter (3.9).
"""

from __future__ import annotations

import dataclasses
import math
import os
import pickle
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from synth import SynthTruck, make_frame
from vahead_cli import physics
from vahead_cli.estimation import thesis
from vahead_cli.estimation.filters import KalmanFilter, KalmanSettings, gain_table
from vahead_cli.estimation.thesis import estimate_track
from vahead_cli.estimation.types import AnalysisSettings, TrackResult
from vahead_cli.frame import DriveFrame
from vahead_cli.frame.normalise import Track, target_tracks
from vahead_cli.readers import read_drive
from vahead_cli.simulate import builtin_scenario, simulate, write_drive

#: Runs the pickled (track, settings) cases of argv[1] as plain Python, pickles the results.
PLAIN_PYTHON = """
import pickle, sys
from vahead_cli import physics
assert not physics.JIT, "VAHEAD_JIT=0 must turn compilation off"
from vahead_cli.estimation.thesis import estimate_track
with open(sys.argv[1], "rb") as f:
    cases = pickle.load(f)
with open(sys.argv[2], "wb") as f:
    pickle.dump([estimate_track(track, analysis) for track, analysis in cases], f)
"""


def run_plain_python(
    cases: list[tuple[Track, AnalysisSettings]], folder: Path
) -> list[TrackResult]:
    """The results of ``cases`` with the JIT off, from a fresh interpreter."""
    cases_path, results_path = folder / "cases.pickle", folder / "results.pickle"
    cases_path.write_bytes(pickle.dumps(cases))
    env = dict(os.environ, **{physics.JIT_ENV: "0"})
    subprocess.run(
        [sys.executable, "-c", PLAIN_PYTHON, str(cases_path), str(results_path)],
        env=env,
        check=True,
    )
    results: list[TrackResult] = pickle.loads(results_path.read_bytes())
    return results


def assert_identical(got: TrackResult, want: TrackResult) -> None:
    """The same intervals, verdicts and every per-sample column bit for bit (NaN as NaN)."""
    for kind in ("coasting_intervals", "full_power_intervals"):
        rows_got = [dataclasses.astuple(x) for x in getattr(got, kind)]
        rows_want = [dataclasses.astuple(x) for x in getattr(want, kind)]
        np.testing.assert_array_equal(
            np.array(rows_got, dtype=float), np.array(rows_want, dtype=float), err_msg=kind
        )
    assert list(got.samples) == list(want.samples)
    for name, x in got.samples.items():
        assert x.dtype == want.samples[name].dtype == np.float64, name
        np.testing.assert_array_equal(x, want.samples[name], err_msg=name)


def _with_gaps(frame: DriveFrame, seed: int) -> DriveFrame:
    """Radar dropouts (range and rate NaN for 0.5–4 s) and map grade gaps (1–3 s)."""
    rng = np.random.default_rng(seed)
    data = frame.data.copy()
    t = frame.t_s
    for start in rng.uniform(t[0], t[-1], size=6):
        gap = (t >= start) & (t < start + rng.uniform(0.5, 4.0))
        data.loc[gap, ["target_range_m", "target_range_rate_mps"]] = np.nan
    for start in rng.uniform(t[0], t[-1], size=4):
        data.loc[(t >= start) & (t < start + rng.uniform(1.0, 3.0)), "road_grade_pct"] = np.nan
    return DriveFrame(data=data, meta=frame.meta)


def _simulated_tracks(folder: Path) -> list[Track]:
    """Target tracks of three simulated drives read back from MCAP, and the same with gaps."""
    out: list[Track] = []
    for seed, (name, duration_s) in enumerate(
        (("short", None), ("thesis", 900.0), ("truck-b", None))
    ):
        scenario = builtin_scenario(name)
        if duration_s is not None:
            scenario = dataclasses.replace(scenario, duration_s=duration_s)
        path = write_drive(simulate(scenario, seed=seed), folder / f"{name}.mcap").path
        frame = read_drive([path])
        out += target_tracks(frame)
        out += target_tracks(_with_gaps(frame, seed).validate())
    return out


def _heavy_tracks() -> list[Track]:
    """A 40 t truck with a radar dropout, then a second target (everything resets)."""
    frame, _ = make_frame(SynthTruck(mass_kg=40_000.0, max_force_n=20_000.0), duration_s=900.0)
    data = frame.data.copy()
    t = frame.t_s
    data.loc[(t > 300.0) & (t < 302.5), ["target_range_m", "target_range_rate_mps"]] = np.nan
    data.loc[t >= 600.0, "target_id"] = "18"
    return target_tracks(DriveFrame(data=data, meta=frame.meta).validate())


def _moving_mean(x: np.ndarray, width: int) -> np.ndarray:
    """Centred moving mean of ``width`` samples, same length as ``x`` (zeros outside)."""
    if x.size == 0:
        return x.astype(np.float64)
    full = np.convolve(x, np.ones(width) / width)
    return full[width // 2 : width // 2 + x.size]


def _random_track(
    seed: int, n: int, dt: float, mass_kg: float, gap_share: float, estimated: bool
) -> Track:
    """A truck on segments of coasting downhill, full power uphill, cruising and braking to
    hold its speed downhill (a coast candidate the median test should reject), with noise,
    missing samples, invalid samples and the odd standstill."""
    rng = np.random.default_rng(seed)
    g_mps2, half_rho_cda, cr = 9.82, 3.9375, 0.006
    # Segments: 0 coast, 1 full power, 2 cruise, 3 braking to hold the speed downhill.
    kinds = np.resize([2, 0, 1, 3, 0, 1], n // 50 + 1)
    lengths = rng.integers(50, 800, size=kinds.size)
    kind = np.repeat(kinds, lengths)[:n]
    kind = np.pad(kind, (0, n - kind.size), constant_values=2)
    # Changes of grade and of the driver's force take some seconds (a moving mean of 5 s).
    grade_of_kind = np.array([-2.0, 1.5, 0.0, -2.0])
    grade = _moving_mean(grade_of_kind[kind], 100)
    grade = grade + np.cumsum(rng.normal(0, 0.002, n)) + rng.normal(0, 0.05, n)
    v = np.clip(23.0 + np.cumsum(rng.normal(0, 0.01, n)), 12.0, 28.0)
    alpha = np.arctan(grade / 100.0)
    road_n = half_rho_cda * v * v + mass_kg * g_mps2 * (cr * np.cos(alpha) + np.sin(alpha))
    wheel_n = np.select([kind == 0, kind == 1], [0.0, 14e3], road_n)
    wheel_n = _moving_mean(wheel_n, 100)
    # Noise of the acceleration as the 4 s smoothing of the target speed leaves it: ≈ 0.01.
    noise = _moving_mean(rng.normal(0, 0.08, n), 80)
    a = (wheel_n - road_n) / mass_kg + noise
    for x in (v, a, grade):
        x[rng.random(n) < gap_share] = np.nan
    v[rng.random(n) < gap_share / 4] = 0.0
    valid = np.isfinite(v) & np.isfinite(a) & np.isfinite(grade)
    valid[rng.random(n) < gap_share / 4] = False
    t = 1000.0 + np.arange(n, dtype=np.float64) * dt
    return Track(
        target_id="7",
        vehicle_class="truck",
        estimated=estimated,
        start=0,
        stop=n,
        t_s=t,
        speed_mps=v,
        accel_mps2=a,
        grade_pct=grade,
        valid=valid,
    )


def _random_settings(rng: np.random.Generator) -> AnalysisSettings:
    """The defaults with the detectors' thresholds, the Kalman start and T varied."""
    base = AnalysisSettings()

    def pick(*values: object) -> object:
        return values[int(rng.integers(len(values)))]

    coasting = dataclasses.replace(
        base.coasting,
        min_duration_s=pick(0.05, 1.0, 3.0),
        accept_rel_tol=pick(0.05, 0.25, 1.0),
        max_abs_kappa_rate_per_m_s=pick(1e-5, 1e-4),
        # Up to +1 %: gates that overlap the full-power ones, an order the thesis excludes.
        max_grade_pct=pick(-0.9, -0.3, 1.0),
    )
    full_power = dataclasses.replace(
        base.full_power,
        min_duration_s=pick(0.05, 2.0),
        running_max_rel_tol=pick(0.05, 0.2),
        max_abs_force_rate_n_s=pick(500.0, 5000.0),
    )
    kalman = dataclasses.replace(
        base.kalman,
        x0=pick((0.0, 0.0, 0.0, 0.0), (-1e-4, 1e-6, 2e4, -10.0)),
        r=pick((1.0, 1.0), (1e-6, 1e3)),
    )
    vehicle = dataclasses.replace(base.vehicle, heavy_mass_kg=pick(31_000.0, 15_000.0))
    return dataclasses.replace(
        base, coasting=coasting, full_power=full_power, kalman=kalman, vehicle=vehicle
    )


def _random_cases(count: int) -> list[tuple[Track, AnalysisSettings]]:
    """Random tracks (length, clock step, mass, gaps, estimated or not) with random settings."""
    rng = np.random.default_rng(2026)
    cases = []
    for k in range(count):
        track = _random_track(
            seed=k,
            n=int(rng.integers(0, 4000)),
            dt=float(rng.choice([0.05, 0.1, 0.02])),
            mass_kg=float(rng.choice([15_000.0, 28_000.0, 45_000.0])),
            gap_share=float(rng.choice([0.0, 0.002, 0.05])),
            estimated=bool(rng.random() < 0.85),
        )
        cases.append((track, _random_settings(rng)))
    return cases


@pytest.fixture(scope="module")
def cases(tmp_path_factory: pytest.TempPathFactory) -> list[tuple[Track, AnalysisSettings]]:
    """Simulated drives with and without gaps, the c_r switch, random tracks and settings."""
    analysis = AnalysisSettings()
    folder = tmp_path_factory.mktemp("drives")
    tracks = _simulated_tracks(folder) + _heavy_tracks()
    return [(t, analysis) for t in tracks] + _random_cases(16)


@pytest.mark.skipif(not physics.JIT, reason="compares the compiled kernel with plain Python")
def test_compiled_kernel_equals_plain_python(
    cases: list[tuple[Track, AnalysisSettings]], tmp_path: Path
) -> None:
    plain = run_plain_python(cases, tmp_path)
    for (track, analysis), want in zip(cases, plain, strict=True):
        assert_identical(estimate_track(track, analysis), want)


def test_the_cases_exercise_every_event(cases: list[tuple[Track, AnalysisSettings]]) -> None:
    """The comparison above tests little unless coasts (accepted and not), pulls, the c_r
    switch, gaps and tracks that are not estimated happen."""
    results = [estimate_track(t, a) for t, a in cases]
    verdicts = {c.accepted for r in results for c in r.coasting_intervals}
    assert verdicts == {True, False}
    assert any(r.full_power_intervals for r in results)
    assert any(
        np.nanmax(r.samples["mass_kg"], initial=0.0) > a.vehicle.heavy_mass_kg
        for r, (_, a) in zip(results, cases, strict=True)
    )
    assert any(not bool(t.valid.all()) for t, _ in cases if t.estimated)
    assert any(not t.estimated for t, _ in cases)


def test_vahead_jit_0_is_read_once_at_import() -> None:
    """``VAHEAD_JIT=0`` turns compilation off for the interpreter; without it numba decides."""
    probe = "from vahead_cli import physics; print(physics.JIT)"
    env = dict(os.environ)
    env.pop(physics.JIT_ENV, None)
    for value, want in (("0", "False"), (None, str(importlib_numba()))):
        if value is not None:
            env[physics.JIT_ENV] = value
        out = subprocess.run(
            [sys.executable, "-c", probe], env=env, capture_output=True, text=True, check=True
        )
        assert out.stdout.strip() == want
        env.pop(physics.JIT_ENV, None)


def importlib_numba() -> bool:
    """Whether numba is installed."""
    import importlib.util

    return importlib.util.find_spec("numba") is not None


@pytest.mark.parametrize("t", [0.02, 0.05])
def test_kernel_kalman_step_equals_kalman_filter(t: float) -> None:
    """The kernel's step (gains from the table by measurement count) is the filter (3.9)."""
    rng = np.random.default_rng(7)
    kalman = KalmanSettings(sample_time_s=t)
    kf = KalmanFilter(kalman)
    empty = np.empty(0)
    inp = thesis.ThesisInput(
        speed_mps=empty,
        accel_mps2=empty,
        grade_pct=empty,
        valid=np.empty(0, dtype=np.bool_),
        gains_kappa=gain_table(kalman.block(0))[0],
        gains_force=gain_table(kalman.block(1))[0],
        x0=np.zeros(4),
    )
    x = (0.0, 0.0, 0.0, 0.0, 0.0, -np.inf)
    scale = np.array([1e-4, 1e-5, 1e4, 1e3])
    for k in range(3000):
        y = np.array([-2e-4 + 3e-5 * rng.standard_normal(), 1.5e4 + 600 * rng.standard_normal()])
        if k % 500 == 7:
            y[1] = np.nan  # a dropout pauses both
        want = kf.step(y)
        x, filtered = thesis._kalman_step(x, inp, t, float(y[0]), float(y[1]))
        np.testing.assert_allclose(np.array(filtered) / scale, want / scale, rtol=0, atol=1e-11)


@settings(max_examples=200, deadline=None)
@given(
    steps=st.lists(
        st.sampled_from([0.05, 0.05 + 1e-12, 0.05 - 1e-12, 0.1, 0.0, 1.0, 0.03, 0.07, 0.2]),
        min_size=0,
        max_size=30,
    ),
    start=st.sampled_from([0.0, 1e3, 1.7e9]),
)
def test_uniform_step_is_the_median_step(steps: list[float], start: float) -> None:
    t = start + np.concatenate([[0.0], np.cumsum(steps)])
    counted, got = thesis.uniform_step_s(t)
    if t.size < 2 or np.unique(np.diff(t)).size > 4:
        assert not counted
        return
    assert counted
    assert got == float(np.median(np.diff(t)))


def test_uniform_step_nan_as_numpy() -> None:
    t = np.array([0.0, 0.05, np.nan, 0.15])
    counted, got = thesis.uniform_step_s(t)
    assert counted
    assert math.isnan(got)
    assert math.isnan(float(np.median(np.diff(t))))


def test_mass_update_is_the_rls_recursion() -> None:
    """The kernel's closed form (λ = 1) is the RLS recursion (3.13) over the finite κ."""
    rng = np.random.default_rng(3)
    c = thesis.thesis_constants(AnalysisSettings(), 0.05)
    n = 400
    out = np.zeros((len(thesis.KERNEL_COLUMNS), n))
    out[thesis.KAPPA] = -1.9e-4 + 2e-5 * rng.standard_normal(n)
    out[thesis.KAPPA, 17] = np.nan
    rls = np.array([1.0 / c.mass_initial_kg, c.mass_p0, 0.0, 0.0, 0.0, 0.0, np.nan])
    thesis._mass_update(c, 10, 300, out, rls)
    phi, theta, p = -c.half_rho_cda_kg_m, 1.0 / c.mass_initial_kg, c.mass_p0
    for y in out[thesis.KAPPA, 10:300]:
        if np.isfinite(y):
            gain = p * phi / (1.0 + phi * p * phi)
            theta += gain * (y - phi * theta)
            p -= gain * phi * p
    assert rls[0] == pytest.approx(theta, rel=1e-12)
    assert rls[1] == pytest.approx(p, rel=1e-9)
    assert rls[2] == 289 and rls[6] == pytest.approx(1.0 / theta, rel=1e-12)
    assert out[thesis.MASS, 299] == rls[6]
    np.testing.assert_array_equal(out[thesis.COASTING, 10:300], 1.0)
    assert not out[thesis.COASTING, :10].any() and not out[thesis.COASTING, 300:].any()


def test_median_test_first_interval_and_tolerance() -> None:
    stored = np.array([-4e-4, -2.2e-4, -2e-4, 0.0])
    assert thesis._median_test(-2e-4, stored, 0, 0.25)  # nothing stored: accepted
    assert thesis._median_test(-2.5e-4, stored, 3, 0.25)  # median −2.2e-4
    assert not thesis._median_test(-1.5e-4, stored, 3, 0.25)
    assert thesis._median_test(-3.5e-4, stored, 2, 0.25)  # median of two: −3.1e-4
    assert not thesis._median_test(float("nan"), stored, 3, 0.25)
