"""Vehicle physics of chapter 3 against hand-computed values; the JIT switch's helpers."""

from __future__ import annotations

import math

import numpy as np
import pytest

from vahead_cli.physics import (
    HIGHWAY_SPEED_MPS,
    VehicleParams,
    critical_grade_pct,
    hold_last_finite,
    kappa_per_m,
    mass_from_kappa_kg,
    max_power_w,
    own_net_wheel_power_w,
    sin_cos_grade,
    specific_road_load_mps2,
    wheel_force_n,
    with_last_finite_held,
)

P = VehicleParams()


def test_kappa_of_a_coasting_truck_is_minus_half_rho_cda_over_m() -> None:
    """With F_w = 0, (3.7) gives a = −(½ρC_dA v² + m g c_r cos α + m g sin α)/m; κ = −ρC_dA/2m."""
    m, v, grade = 21_120.0, 22.0, -2.0
    alpha = np.arctan(grade / 100)
    a = -(P.half_rho_cda_kg_m * v**2 + m * P.g_mps2 * (0.007 * np.cos(alpha) + np.sin(alpha))) / m
    k = kappa_per_m(specific_road_load_mps2(a, grade, 0.007, P.g_mps2), v)
    assert float(k) == pytest.approx(-0.5 * 1.125 * 0.7 * 10 / m, rel=1e-12)
    assert mass_from_kappa_kg(float(k), P.half_rho_cda_kg_m) == pytest.approx(m, rel=1e-12)
    assert math.isnan(mass_from_kappa_kg(1e-4, P.half_rho_cda_kg_m))
    assert math.isnan(mass_from_kappa_kg(math.nan, P.half_rho_cda_kg_m))


def test_wheel_force_inverts_the_model() -> None:
    m, v, a, grade = 40_000.0, 20.0, 0.1, 3.0
    alpha = np.arctan(0.03)
    expected = (
        m * a + P.half_rho_cda_kg_m * v**2 + m * 9.82 * (0.009 * np.cos(alpha) + np.sin(alpha))
    )
    load = specific_road_load_mps2(a, grade, 0.009, P.g_mps2)
    assert float(wheel_force_n(m, load, v, P.half_rho_cda_kg_m)) == pytest.approx(
        expected, rel=1e-12
    )


def test_the_relations_take_arrays_as_scalars() -> None:
    """Element by element the same values as one scalar at a time."""
    grade = np.array([-3.0, 0.0, 2.5, np.nan])
    sin_a, cos_a = sin_cos_grade(grade)
    for k, g in enumerate(grade[:3]):
        s, c = sin_cos_grade(float(g))
        assert (sin_a[k], cos_a[k]) == (s, c)
        assert s == pytest.approx(math.sin(math.atan(g / 100)), rel=1e-15, abs=1e-300)
        assert c == pytest.approx(math.cos(math.atan(g / 100)), rel=1e-15)
    assert np.isnan(sin_a[3]) and np.isnan(cos_a[3])


def test_critical_grade_by_hand() -> None:
    """(5.9): 12 kN, 20 t, c_r 0.007 at 80 km/h; per unit mass the same value."""
    f, m = 12_000.0, 20_000.0
    v = 80 / 3.6
    drag = P.half_rho_cda_kg_m * v**2
    expected = 100 * (f / (m * 9.82) - 1.125 * 0.7 * 10 * v**2 / (2 * m * 9.82) - 0.007)
    assert float(critical_grade_pct(f, m, 0.007, 9.82, drag)) == pytest.approx(expected, rel=1e-12)
    lumped = critical_grade_pct(f / m, 1.0, 0.007, 9.82, drag / m)
    assert float(lumped) == pytest.approx(expected, rel=1e-12)
    assert np.isnan(critical_grade_pct(np.nan, m, 0.007, 9.82, drag))


def test_power_at_80_kmh() -> None:
    assert float(max_power_w(10_000.0, HIGHWAY_SPEED_MPS)) == pytest.approx(10_000 * 80 / 3.6)


def test_cr_switch_at_31_t() -> None:
    assert P.cr_for_mass(31_000.0) == 0.007
    assert P.cr_for_mass(31_001.0) == 0.009
    assert P.cr_for_mass(float("nan")) == 0.007
    assert P.cr_for_mass(float("inf")) == 0.007


def test_own_net_wheel_power_eq_3_6() -> None:
    """(2000 − 100) N·m at 1200 rpm with η = 0.9: 1900 · 125.66 · 0.9 W."""
    p = own_net_wheel_power_w(np.array(2000.0), np.array(100.0), np.array(1200.0), 0.9)
    assert float(p) == pytest.approx(1900 * 2 * np.pi * 1200 / 60 * 0.9, rel=1e-12)


def test_hold_last_finite_carries_values_forward() -> None:
    x = np.array([np.nan, 2.0, np.nan, np.inf, 5.0, np.nan])
    np.testing.assert_array_equal(with_last_finite_held(x), [np.nan, 2, 2, 2, 5, 5])
    assert np.isnan(x[0]) and np.isnan(x[2]), "the copy leaves its input alone"
    hold_last_finite(x, 1.0)
    np.testing.assert_array_equal(x, [1, 2, 2, 2, 5, 5])
