"""The Kalman filter and RLS: batch forms equal the step-by-step references."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from vahead_cli.estimation.filters import (
    KalmanFilter,
    KalmanSettings,
    RecursiveLeastSquares,
    kalman_filter_batch,
    rls_scalar_batch,
    rls_update,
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


finite = st.floats(min_value=-1e3, max_value=1e3, allow_nan=False, allow_infinity=False)


@settings(max_examples=60, deadline=None)
@given(
    phi=arrays(np.float64, st.integers(1, 60), elements=st.floats(0.1, 10.0)),
    theta_true=st.floats(-100, 100),
    seed=st.integers(0, 2**31 - 1),
)
def test_rls_equals_batch_least_squares(phi: np.ndarray, theta_true: float, seed: int) -> None:
    """RLS with λ = 1 and a diffuse start equals the batch least-squares solution.

    P0 = 1e8 is diffuse (the prior shifts θ by ~1e-8 relative) without the cancellation the
    covariance update (3.13c) suffers from at P0 ≳ 1e12 in float64.
    """
    rng = np.random.default_rng(seed)
    y = phi * theta_true + rng.normal(0, 1, phi.size)
    rls = RecursiveLeastSquares(theta0=np.array([0.0]), p0=np.array([[1e8]]))
    for p, yy in zip(phi, y, strict=True):
        rls.step(p, yy)
    lstsq = float(np.dot(phi, y) / np.dot(phi, phi))
    assert rls.theta[0] == pytest.approx(lstsq, rel=1e-5, abs=1e-6)


@settings(max_examples=60, deadline=None)
@given(
    theta0=finite,
    p0=st.floats(1e-3, 1e3),
    phi=arrays(np.float64, st.integers(1, 80), elements=st.floats(-10, 10)),
    seed=st.integers(0, 2**31 - 1),
)
def test_rls_closed_form_equals_stepping(
    theta0: float, p0: float, phi: np.ndarray, seed: int
) -> None:
    y = np.random.default_rng(seed).normal(0, 5, phi.size)
    theta, p = rls_scalar_batch(theta0, p0, phi, y)
    th, pp = np.array([theta0]), np.array([[p0]])
    for k in range(phi.size):
        th, pp = rls_update(th, pp, np.array([phi[k]]), float(y[k]))
        assert theta[k] == pytest.approx(th[0], rel=1e-8, abs=1e-8)
        assert p[k] == pytest.approx(pp[0, 0], rel=1e-8, abs=1e-12)


def test_rls_vector_recovers_two_parameters() -> None:
    rng = np.random.default_rng(3)
    phi = rng.normal(size=(500, 2))
    y = phi @ np.array([2.0, -0.5]) + rng.normal(0, 0.01, 500)
    rls = RecursiveLeastSquares(theta0=np.zeros(2), p0=np.eye(2) * 1e6)
    for row, yy in zip(phi, y, strict=True):
        rls.step(row, yy)
    np.testing.assert_allclose(rls.theta, [2.0, -0.5], atol=2e-3)


def test_rls_snapshot_restore_discards_updates() -> None:
    rls = RecursiveLeastSquares(theta0=np.array([1.0]), p0=np.array([[4.0]]))
    rls.step(1.0, 3.0)
    snap = rls.snapshot()
    before = rls.theta.copy()
    rls.step(1.0, 100.0)
    assert rls.theta[0] != before[0]
    rls.restore(snap)
    np.testing.assert_array_equal(rls.theta, before)
    assert rls.n == 1
