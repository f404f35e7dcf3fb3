"""The fast paths give the results of the plain ones.

* The batch thesis pass (:func:`vahead_cli.estimation.pipeline.estimate_track`) against the
per-sample
  Python reference of ``benchmarks/reference.py``: same intervals and verdicts, per-sample
  columns equal to rounding, on drives synthesised from eq. (3.7) (light and heavy trucks, so
  the 31 t c_r switch recomputes the pass), with radar dropouts and noise, and on a drive of
  the independent simulator.
* The reference's scalar Kalman block against :class:`vahead_cli.estimation.filters.KalmanFilter`.
* The batch Kalman filter from a state of unknown history (the covariance recursion run
  anew) against the one from the cached gain table.
"""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

import numpy as np
import pytest

from synth import SynthTruck, make_frame
from vahead_cli.estimation.filters import (
    CvState,
    KalmanFilter,
    KalmanSettings,
    initial_states,
    kalman_filter_batch,
)
from vahead_cli.estimation.pipeline import AnalysisSettings, TrackResult, estimate_track
from vahead_cli.frame import DriveFrame
from vahead_cli.frame.normalise import Track, target_tracks
from vahead_cli.readers import read_drive
from vahead_cli.simulate import builtin_scenario, simulate, write_drive

sys.path.insert(0, str(Path(__file__).parents[1] / "benchmarks"))
from reference import ScalarCvBlock, reference_track

#: Per-column scale for the absolute comparison: values this small are rounding noise.
SCALE = {
    "kappa": 1e-4,
    "kappa_filtered": 1e-4,
    "kappa_rate": 1e-5,
    "f_nominal_n": 1e4,
    "mass_kg": 1e4,
    "max_force_n": 1e4,
    "max_power_w": 1e5,
    "critical_grade_pct_estimated": 1.0,
}


def assert_same(fast: TrackResult, ref: TrackResult) -> None:
    """Same intervals, verdicts and NaN pattern; every column equal to rounding."""
    assert [(c.t_start_s, c.t_end_s, c.accepted) for c in fast.coasting_intervals] == [
        (c.t_start_s, c.t_end_s, c.accepted) for c in ref.coasting_intervals
    ]
    assert [(f.t_start_s, f.t_end_s) for f in fast.full_power_intervals] == [
        (f.t_start_s, f.t_end_s) for f in ref.full_power_intervals
    ]
    for a, b in zip(fast.coasting_intervals, ref.coasting_intervals, strict=True):
        assert a.kappa_mean == pytest.approx(b.kappa_mean, rel=1e-9)
        np.testing.assert_allclose(a.mass_kg, b.mass_kg, rtol=1e-8)
    for fa, fb in zip(fast.full_power_intervals, ref.full_power_intervals, strict=True):
        assert fa.max_force_n == pytest.approx(fb.max_force_n, rel=1e-8)
    assert fast.samples.keys() == ref.samples.keys()
    for name, x in fast.samples.items():
        y = ref.samples[name]
        np.testing.assert_array_equal(np.isnan(x), np.isnan(y), err_msg=name)
        scale = SCALE.get(name, max(float(np.nanmax(np.abs(y), initial=0.0)), 1.0))
        np.testing.assert_allclose(x / scale, y / scale, rtol=0, atol=1e-8, err_msg=name)


def _tracks(frame: DriveFrame) -> list[Track]:
    return target_tracks(frame.validate())


@pytest.mark.parametrize(
    ("truck", "noise", "seed"),
    [
        (SynthTruck(), False, 0),
        (SynthTruck(), True, 1),
        (SynthTruck(mass_kg=40_000.0, max_force_n=20_000.0), True, 2),
        (SynthTruck(downhill="hold"), True, 3),
    ],
)
def test_batch_pass_equals_reference_on_synthetic_drives(
    truck: SynthTruck, noise: bool, seed: int
) -> None:
    frame, _ = make_frame(truck, duration_s=900.0, noise=noise, seed=seed)
    settings = AnalysisSettings()
    tracks = _tracks(frame)
    results = [(estimate_track(t, settings), reference_track(t, settings)) for t in tracks]
    assert any(f.coasting_intervals for f, _ in results), "a drive without events tests little"
    for fast, ref in results:
        assert_same(fast, ref)


def test_heavy_truck_switches_cr_and_still_matches() -> None:
    """A 40 t truck: the first accepted mass moves c_r to 0.009 and the pass is recomputed."""
    frame, _ = make_frame(SynthTruck(mass_kg=40_000.0, max_force_n=20_000.0), duration_s=900.0)
    data = frame.data.copy()
    t = frame.t_s
    # A radar dropout (the filters pause) and a second target (everything resets).
    data.loc[(t > 300.0) & (t < 302.5), ["target_range_m", "target_range_rate_mps"]] = np.nan
    data.loc[t >= 600.0, "target_id"] = "18"
    settings = AnalysisSettings()
    tracks = _tracks(DriveFrame(data=data, meta=frame.meta))
    assert len(tracks) == 2
    fast = [estimate_track(tr, settings) for tr in tracks]
    heavy = [r for r in fast if np.nanmax(r.samples["mass_kg"], initial=0.0) > 31_000.0]
    assert heavy, "the test needs an estimate above the 31 t c_r switch"
    for tr, res in zip(tracks, fast, strict=True):
        assert_same(res, reference_track(tr, settings))


def test_batch_pass_equals_reference_on_a_simulated_drive(tmp_path: Path) -> None:
    scenario = dataclasses.replace(builtin_scenario("thesis"), duration_s=900.0)
    path = write_drive(simulate(scenario, seed=4), tmp_path / "drive.mcap").path
    settings = AnalysisSettings()
    tracks = target_tracks(read_drive([path]))
    assert any(t.estimated for t in tracks)
    for tr in tracks:
        assert_same(estimate_track(tr, settings), reference_track(tr, settings))


@pytest.mark.parametrize("t", [0.02, 0.05])
def test_scalar_kalman_block_equals_kalman_filter(t: float) -> None:
    rng = np.random.default_rng(7)
    settings = KalmanSettings(sample_time_s=t)
    kf = KalmanFilter(settings)
    blocks = [
        ScalarCvBlock(
            t, (settings.q[2 * b], settings.q[2 * b + 1]), settings.r[b], (0.1, 0.1), (0, 0)
        )
        for b in range(2)
    ]
    for _ in range(3000):
        y = np.array([-2e-4 + 3e-5 * rng.standard_normal(), 1.5e4 + 600 * rng.standard_normal()])
        x = kf.step(y)
        got = [*blocks[0].step(float(y[0])), *blocks[1].step(float(y[1]))]
        scale = np.array([1e-4, 1e-5, 1e4, 1e3])
        np.testing.assert_allclose(np.array(got) / scale, x / scale, rtol=0, atol=1e-11)


def test_batch_kalman_from_unknown_history_equals_gain_table() -> None:
    """A state without its measurement count recomputes the covariances: same result."""
    rng = np.random.default_rng(11)
    n = 3000
    y = np.column_stack(
        [-2e-4 + 3e-5 * rng.standard_normal(n), 1.5e4 + 600 * rng.standard_normal(n)]
    )
    y[700:740] = np.nan
    settings = KalmanSettings()
    for split in (10, 400, 1500):
        _, states = kalman_filter_batch(settings, y[:split], initial_states(settings))
        assert states[0].count is not None
        anonymous = tuple(CvState(s.x_pred, s.p_pred) for s in states)
        known, _ = kalman_filter_batch(settings, y[split:], states)
        unknown, _ = kalman_filter_batch(settings, y[split:], (anonymous[0], anonymous[1]))
        scale = np.array([1e-4, 1e-5, 1e4, 1e3])
        np.testing.assert_allclose(known / scale, unknown / scale, rtol=0, atol=1e-10)
