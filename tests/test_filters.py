"""The Kalman filter: the batch form equals the step-by-step reference (3.9)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vahead_cli.estimation.filters import (
    KalmanFilter,
    KalmanSettings,
    kalman_filter_batch,
)


def _step_all(settings: KalmanSettings, y: np.ndarray) -> np.ndarray:
    kf = KalmanFilter(settings)
    return np.array([kf.step(row) for row in y])


def _measurements(rng: np.random.Generator, n: int, dropout: bool) -> np.ndarray:
    kappa = -2e-4 + 3e-5 * rng.standard_normal(n) + 1e-4 * np.sin(np.arange(n) / 200)
    force = 15_000 + 600 * rng.standard_normal(n) + 3000 * np.sin(np.arange(n) / 90)
    y = np.column_stack([kappa, force])
    if dropout:
        lo = n // 3
        y[lo : lo + 37] = np.nan
    return y


@pytest.mark.parametrize("n", [1, 5, 400, 2500])
@pytest.mark.parametrize("dropout", [False, True])
def test_batch_kalman_equals_stepping(n: int, dropout: bool) -> None:
    rng = np.random.default_rng(n)
    y = _measurements(rng, n, dropout and n > 100)
    settings = KalmanSettings()
    ref = _step_all(settings, y)
    batch, _ = kalman_filter_batch(settings, y)
    np.testing.assert_array_equal(np.isnan(ref), np.isnan(batch))
    scale = np.array([1e-4, 1e-5, 1e4, 1e3])
    np.testing.assert_allclose(batch / scale, ref / scale, rtol=0, atol=1e-9)


@settings(max_examples=30, deadline=None)
@given(
    n=st.integers(min_value=2, max_value=3000),
    split=st.floats(min_value=0.05, max_value=0.95),
    seed=st.integers(min_value=0, max_value=2**31 - 1),
    t=st.sampled_from([0.02, 0.05, 0.1]),
)
def test_batch_kalman_continues_exactly(n: int, split: float, seed: int, t: float) -> None:
    """Filtering in two calls with the carried state equals one call and equals stepping."""
    rng = np.random.default_rng(seed)
    y = _measurements(rng, n, dropout=n > 200)
    settings = KalmanSettings(sample_time_s=t)
    k = max(1, int(n * split))
    first, state = kalman_filter_batch(settings, y[:k])
    second, _ = kalman_filter_batch(settings, y[k:], state)
    joined = np.vstack([first, second])
    ref = _step_all(settings, y)
    scale = np.array([1e-4, 1e-5, 1e4, 1e3])
    np.testing.assert_allclose(joined / scale, ref / scale, rtol=0, atol=1e-9)


def test_kalman_pause_holds_state() -> None:
    """A NaN measurement neither moves the state nor the covariance (radar dropout)."""
    kf = KalmanFilter()
    for _ in range(50):
        kf.step(np.array([-2e-4, 1e4]))
    x_pred, p_pred = kf.x_pred.copy(), kf.p_pred.copy()
    out = kf.step(np.array([np.nan, np.nan]))
    assert np.all(np.isnan(out))
    np.testing.assert_array_equal(kf.x_pred, x_pred)
    np.testing.assert_array_equal(kf.p_pred, p_pred)


def test_kalman_tracks_a_ramp_rate() -> None:
    """The constant-velocity model recovers the slope of a ramp in κ (units per second)."""
    settings = KalmanSettings()
    n = 4000
    t = np.arange(n) * settings.sample_time_s
    y = np.column_stack([-3e-4 + 2e-6 * t, 1e4 + 50.0 * t])
    x, _ = kalman_filter_batch(settings, y)
    assert x[-1, 1] == pytest.approx(2e-6, rel=0.02)
    assert x[-1, 3] == pytest.approx(50.0, rel=0.02)
