"""The compiled thesis pass (:mod:`vahead_cli.estimation.fused`) gives the numpy path's results.

The numpy path of :func:`vahead_cli.estimation.pipeline.estimate_track` is the reference: same
intervals
and verdicts, same coasting and full-power samples, same NaN pattern, every other column
equal to rounding (1e-12 of its scale) — on simulated drives (scenarios ``short``, ``thesis``,
``truck-b``) with radar dropouts and grade gaps, on a 40 t truck whose first accepted mass
switches c_r to the heavy value, and on random tracks and settings (hypothesis). The numpy
path itself stays equal to the per-sample reference of ``benchmarks/reference.py`` (the
compiled one is, through tests/test_reference_equal.py, whenever numba is installed).
"""

from __future__ import annotations

import dataclasses
import math
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

pytest.importorskip("numba")

from synth import SynthTruck, make_frame
from test_reference_equal import assert_same
from vahead_cli.errors import MissingExtraError
from vahead_cli.estimation import fused, pipeline
from vahead_cli.estimation.pipeline import AnalysisSettings, TrackResult, estimate_track
from vahead_cli.frame import DriveFrame
from vahead_cli.frame.normalise import Track, target_tracks
from vahead_cli.readers import read_drive
from vahead_cli.simulate import builtin_scenario, simulate, write_drive

sys.path.insert(0, str(Path(__file__).parents[1] / "benchmarks"))
from reference import reference_track

#: Relative tolerance of the rounded columns (filter rounding: prefix scan and IIR against
#: the predict/update recursion).
RTOL = 1e-12
#: Columns that must be equal exactly: inputs and the detectors' verdicts.
EXACT = ("target_speed_mps", "target_accel_mps2", "target_grade_pct", "coasting", "full_power")


def assert_paths_equal(compiled: TrackResult, numpy_path: TrackResult) -> None:
    """Same intervals, verdicts, masks and NaN pattern; the rest equal to ``RTOL``."""
    got, want = compiled.coasting_intervals, numpy_path.coasting_intervals
    assert [(c.t_start_s, c.t_end_s, c.accepted) for c in got] == [
        (c.t_start_s, c.t_end_s, c.accepted) for c in want
    ]
    for a, b in zip(got, want, strict=True):
        np.testing.assert_allclose(a.kappa_mean, b.kappa_mean, rtol=RTOL)
        np.testing.assert_allclose(a.mass_kg, b.mass_kg, rtol=RTOL)
    got_f, want_f = compiled.full_power_intervals, numpy_path.full_power_intervals
    assert [(f.t_start_s, f.t_end_s) for f in got_f] == [(f.t_start_s, f.t_end_s) for f in want_f]
    for fa, fb in zip(got_f, want_f, strict=True):
        np.testing.assert_allclose(fa.max_force_n, fb.max_force_n, rtol=RTOL)
    assert compiled.summary == numpy_path.summary
    assert list(compiled.samples) == list(numpy_path.samples)
    for name, x in compiled.samples.items():
        y = numpy_path.samples[name]
        assert x.dtype == y.dtype == np.float64, name
        if name in EXACT:
            np.testing.assert_array_equal(x, y, err_msg=name)
            continue
        np.testing.assert_array_equal(np.isnan(x), np.isnan(y), err_msg=name)
        scale = float(np.nanmax(np.abs(y), initial=0.0))
        if name == "kappa_rate":
            # A rate is a difference of filtered values over T: its rounding is theirs / T.
            dt = numpy_path.track.sample_time_s
            kappa = numpy_path.samples["kappa_filtered"]
            scale = max(scale, float(np.nanmax(np.abs(kappa), initial=0.0)) / dt)
        np.testing.assert_allclose(x, y, rtol=RTOL, atol=RTOL * scale, err_msg=name)


def both(track: Track, analysis: AnalysisSettings) -> tuple[TrackResult, TrackResult]:
    """The track through the compiled and through the numpy path."""
    return (
        estimate_track(track, analysis, compiled=True),
        estimate_track(track, analysis, compiled=False),
    )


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


@pytest.fixture(scope="module")
def simulated_tracks(tmp_path_factory: pytest.TempPathFactory) -> dict[str, list[Track]]:
    """Target tracks of three simulated drives, as read back from MCAP, and with gaps."""
    out: dict[str, list[Track]] = {}
    folder = tmp_path_factory.mktemp("fused")
    for seed, (name, duration_s) in enumerate(
        (("short", None), ("thesis", 900.0), ("truck-b", None))
    ):
        scenario = builtin_scenario(name)
        if duration_s is not None:
            scenario = dataclasses.replace(scenario, duration_s=duration_s)
        path = write_drive(simulate(scenario, seed=seed), folder / f"{name}.mcap").path
        frame = read_drive([path])
        out[name] = target_tracks(frame)
        out[f"{name}+gaps"] = target_tracks(_with_gaps(frame, seed).validate())
    return out


@pytest.mark.parametrize(
    "name", ["short", "short+gaps", "thesis", "thesis+gaps", "truck-b", "truck-b+gaps"]
)
def test_compiled_equals_numpy_on_simulated_drives(
    simulated_tracks: dict[str, list[Track]], name: str
) -> None:
    analysis = AnalysisSettings()
    tracks = simulated_tracks[name]
    assert any(t.estimated for t in tracks)
    if "gaps" in name:
        assert not all(bool(t.valid.all()) for t in tracks if t.estimated)
    for track in tracks:
        assert_paths_equal(*both(track, analysis))


def test_simulated_drives_exercise_both_detectors(
    simulated_tracks: dict[str, list[Track]],
) -> None:
    """The drives above test little unless they hold coasts (accepted and not) and pulls."""
    results = [
        estimate_track(t, AnalysisSettings(), compiled=True)
        for name in ("thesis", "truck-b")
        for t in simulated_tracks[name]
    ]
    verdicts = {c.accepted for r in results for c in r.coasting_intervals}
    assert verdicts == {True, False}
    assert any(r.full_power_intervals for r in results)


def _heavy_tracks() -> list[Track]:
    """A 40 t truck with a radar dropout, then a second target (everything resets)."""
    frame, _ = make_frame(SynthTruck(mass_kg=40_000.0, max_force_n=20_000.0), duration_s=900.0)
    data = frame.data.copy()
    t = frame.t_s
    data.loc[(t > 300.0) & (t < 302.5), ["target_range_m", "target_range_rate_mps"]] = np.nan
    data.loc[t >= 600.0, "target_id"] = "18"
    return target_tracks(DriveFrame(data=data, meta=frame.meta).validate())


def test_compiled_equals_numpy_across_the_cr_switch() -> None:
    """The first accepted mass is above 31 t: c_r switches and a new pass starts there."""
    analysis = AnalysisSettings()
    tracks = _heavy_tracks()
    assert len(tracks) == 2
    heavy = 0
    for track in tracks:
        compiled, numpy_path = both(track, analysis)
        assert_paths_equal(compiled, numpy_path)
        heavy += bool(np.nanmax(compiled.samples["mass_kg"], initial=0.0) > 31_000.0)
    assert heavy, "the test needs an estimate above the 31 t c_r switch"


def test_numpy_path_still_equals_the_reference() -> None:
    """The numpy path against benchmarks/reference.py (tests/test_reference_equal.py holds
    the default path, the compiled one where numba is installed, to it)."""
    analysis = AnalysisSettings()
    for track in _heavy_tracks():
        numpy_path = estimate_track(track, analysis, compiled=False)
        assert_same(numpy_path, reference_track(track, analysis))


# --------------------------------------------------------------------------- random tracks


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


@st.composite
def random_settings(draw: st.DrawFn) -> AnalysisSettings:
    """The defaults with the detectors' thresholds, the Kalman start and T varied."""
    base = AnalysisSettings()
    coasting = dataclasses.replace(
        base.coasting,
        min_duration_s=draw(st.sampled_from([0.05, 1.0, 3.0])),
        accept_rel_tol=draw(st.sampled_from([0.05, 0.25, 1.0])),
        max_abs_kappa_rate_per_m_s=draw(st.sampled_from([1e-5, 1e-4])),
        # Up to +1 %: gates that overlap the full-power ones, an order the thesis excludes.
        max_grade_pct=draw(st.sampled_from([-0.9, -0.3, 1.0])),
    )
    full_power = dataclasses.replace(
        base.full_power,
        min_duration_s=draw(st.sampled_from([0.05, 2.0])),
        running_max_rel_tol=draw(st.sampled_from([0.05, 0.2])),
        max_abs_force_rate_n_s=draw(st.sampled_from([500.0, 5000.0])),
    )
    x0 = draw(st.sampled_from([(0.0, 0.0, 0.0, 0.0), (-1e-4, 1e-6, 2e4, -10.0)]))
    kalman = dataclasses.replace(
        base.kalman, x0=x0, r=draw(st.sampled_from([(1.0, 1.0), (1e-6, 1e3)]))
    )
    vehicle = dataclasses.replace(
        base.vehicle, heavy_mass_kg=draw(st.sampled_from([31_000.0, 15_000.0]))
    )
    return dataclasses.replace(
        base, coasting=coasting, full_power=full_power, kalman=kalman, vehicle=vehicle
    )


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    seed=st.integers(0, 2**32 - 1),
    n=st.integers(0, 4000),
    dt=st.sampled_from([0.05, 0.1, 0.02]),
    mass_kg=st.sampled_from([15_000.0, 28_000.0, 45_000.0]),
    gap_share=st.sampled_from([0.0, 0.002, 0.05]),
    estimated=st.sampled_from([True, True, True, False]),
    analysis=random_settings(),
)
def test_compiled_equals_numpy_on_random_tracks(
    seed: int,
    n: int,
    dt: float,
    mass_kg: float,
    gap_share: float,
    estimated: bool,
    analysis: AnalysisSettings,
) -> None:
    track = _random_track(seed, n, dt, mass_kg, gap_share, estimated)
    assert_paths_equal(*both(track, analysis))


def test_random_tracks_hold_events() -> None:
    """The generator of the property test makes coasts, pulls and the c_r switch happen."""
    analysis = dataclasses.replace(
        AnalysisSettings(),
        vehicle=dataclasses.replace(AnalysisSettings().vehicle, heavy_mass_kg=15_000.0),
    )
    result = estimate_track(_random_track(4, 4000, 0.05, 45_000.0, 0.002, True), analysis)
    assert {c.accepted for c in result.coasting_intervals} == {True, False}
    assert result.full_power_intervals
    assert np.nanmax(result.samples["mass_kg"]) > 15_000.0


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
    counted, got = fused.uniform_step_s(t)
    if t.size < 2 or np.unique(np.diff(t)).size > 4:
        assert not counted
        return
    assert counted
    assert got == float(np.median(np.diff(t)))


def test_uniform_step_nan_as_numpy() -> None:
    t = np.array([0.0, 0.05, np.nan, 0.15])
    counted, got = fused.uniform_step_s(t)
    assert counted
    assert math.isnan(got)
    assert math.isnan(float(np.median(np.diff(t))))


# --------------------------------------------------------------------------- choosing the path


@pytest.fixture
def track() -> Track:
    return _random_track(5, 1500, 0.05, 28_000.0, 0.002, True)


def test_without_numba_the_numpy_path_runs(monkeypatch: pytest.MonkeyPatch, track: Track) -> None:
    numpy_path = estimate_track(track, AnalysisSettings(), compiled=False)
    monkeypatch.setattr(pipeline, "_fused_module", lambda: None)
    assert not pipeline.jit_available()
    assert_same_exactly(estimate_track(track, AnalysisSettings()), numpy_path)
    with pytest.raises(MissingExtraError, match=r"vahead_cli\[fast\]"):
        estimate_track(track, AnalysisSettings(), compiled=True)


def test_vahead_jit_0_keeps_the_numpy_path(monkeypatch: pytest.MonkeyPatch, track: Track) -> None:
    numpy_path = estimate_track(track, AnalysisSettings(), compiled=False)

    def refuse(*args: object) -> None:
        raise AssertionError("the compiled kernel ran")

    monkeypatch.setattr(fused, "thesis_track", refuse)
    monkeypatch.setenv(pipeline.JIT_ENV, "0")
    pipeline._jit_default.cache_clear()
    try:
        assert_same_exactly(estimate_track(track, AnalysisSettings()), numpy_path)
        monkeypatch.setenv(pipeline.JIT_ENV, "1")
        assert not pipeline._jit_default(), "VAHEAD_JIT is read once"
        with pytest.raises(AssertionError, match="compiled kernel ran"):
            estimate_track(track, AnalysisSettings(), compiled=True)
    finally:
        pipeline._jit_default.cache_clear()


def assert_same_exactly(a: TrackResult, b: TrackResult) -> None:
    """Bit-identical results (the same path twice)."""
    assert a.coasting_intervals == b.coasting_intervals
    assert a.full_power_intervals == b.full_power_intervals
    for name, x in a.samples.items():
        np.testing.assert_array_equal(x, b.samples[name], err_msg=name)
