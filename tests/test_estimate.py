"""Mass and max-force estimators, measured critical grade."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vahead_cli.estimation.estimators import (
    EstimatorSettings,
    MassEstimator,
    MaxForceEstimator,
    measured_critical_grade_pct,
)
from vahead_cli.physics import VehicleParams

P = VehicleParams()
E = EstimatorSettings()


@settings(max_examples=50, deadline=None)
@given(mass=st.floats(10_000, 70_000), n=st.integers(20, 500), seed=st.integers(0, 10_000))
def test_mass_rls_recovers_mass_from_coasting_kappa(mass: float, n: int, seed: int) -> None:
    kappa = -P.half_rho_cda_kg_m / mass + np.random.default_rng(seed).normal(0, 2e-6, n)
    est = MassEstimator(P, E)
    assert est.update_interval(kappa) == pytest.approx(mass, rel=0.02)


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 10_000), n=st.integers(1, 200))
def test_interval_update_equals_stepping(seed: int, n: int) -> None:
    kappa = -2e-4 + np.random.default_rng(seed).normal(0, 3e-5, n)
    a, b = MassEstimator(P, E), MassEstimator(P, E)
    a.update_interval(kappa)
    for k in kappa:
        b.step(float(k))
    assert a.mass_kg == pytest.approx(b.mass_kg, rel=1e-9)


def test_mass_is_nan_before_any_sample() -> None:
    assert np.isnan(MassEstimator(P, E).mass_kg)


def test_max_force_rls_from_theta0_and_p0() -> None:
    """θ0 = 12 000, P0 = 4: after one sample of 20 000, θ = 12 000 + 4/5·8 000."""
    est = MaxForceEstimator(E)
    out = est.update_samples(np.array([20_000.0]))
    assert out[0] == pytest.approx(12_000 + 0.8 * 8_000)
    est.update_samples(np.full(500, 20_000.0))
    assert est.max_force_n == pytest.approx(20_000, rel=1e-3)


def test_max_force_nan_samples_hold_the_estimate() -> None:
    est = MaxForceEstimator(E)
    out = est.update_samples(np.array([np.nan, 20_000.0, np.nan]))
    assert np.isnan(out[0])
    assert out[2] == out[1]


def test_measured_critical_grade_running_max_of_held_grades() -> None:
    grade = np.array([1.0, 3.0, 4.0, 2.0, 5.0])
    accel = np.array([0.1, 0.0, -0.1, 0.2, 0.0])
    speed = np.array([22, 22, 22, 22, 15.0])
    out = measured_critical_grade_pct(grade, accel, speed, np.ones(5, bool), 70 / 3.6)
    np.testing.assert_array_equal(out, [1, 3, 3, 3, 3])
    none = measured_critical_grade_pct(-grade, accel, speed, np.ones(5, bool), 70 / 3.6)
    assert np.all(np.isnan(none))
