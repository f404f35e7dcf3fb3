"""Vehicle physics of chapter 3 against hand-computed values."""

from __future__ import annotations

import numpy as np
import pytest

from vahead_cli.physics import (
    VehicleParams,
    critical_grade_pct,
    grade_to_rad,
    kappa_per_m,
    mass_from_kappa_kg,
    max_power_w,
    own_net_wheel_power_w,
    wheel_force_n,
)

P = VehicleParams()


def test_kappa_of_a_coasting_truck_is_minus_half_rho_cda_over_m() -> None:
    """With F_w = 0, (3.7) gives a = −(½ρC_dA v² + m g c_r cos α + m g sin α)/m; κ = −ρC_dA/2m."""
    m, v, grade = 21_120.0, 22.0, -2.0
    alpha = np.arctan(grade / 100)
    a = -(P.half_rho_cda_kg_m * v**2 + m * P.g_mps2 * (0.007 * np.cos(alpha) + np.sin(alpha))) / m
    k = kappa_per_m(v, a, grade, 0.007, P.g_mps2)
    assert float(k) == pytest.approx(-0.5 * 1.125 * 0.7 * 10 / m, rel=1e-12)
    assert mass_from_kappa_kg(float(k), P) == pytest.approx(m, rel=1e-12)


def test_wheel_force_inverts_the_model() -> None:
    m, v, a, grade = 40_000.0, 20.0, 0.1, 3.0
    alpha = np.arctan(0.03)
    expected = (
        m * a + P.half_rho_cda_kg_m * v**2 + m * 9.82 * (0.009 * np.cos(alpha) + np.sin(alpha))
    )
    assert float(wheel_force_n(m, v, a, grade, 0.009, P)) == pytest.approx(expected, rel=1e-12)


def test_critical_grade_by_hand() -> None:
    """(5.9): 12 kN, 20 t, c_r 0.007 at 80 km/h."""
    f, m = 12_000.0, 20_000.0
    v = 80 / 3.6
    expected = 100 * (f / (m * 9.82) - 1.125 * 0.7 * 10 * v**2 / (2 * m * 9.82) - 0.007)
    assert float(critical_grade_pct(f, m, 0.007, P)) == pytest.approx(expected, rel=1e-12)
    assert np.isnan(critical_grade_pct(np.nan, m, 0.007, P))


def test_power_at_80_kmh() -> None:
    assert float(max_power_w(10_000.0)) == pytest.approx(10_000 * 80 / 3.6)


def test_cr_switch_at_31_t() -> None:
    assert P.cr_for_mass(None) == 0.007
    assert P.cr_for_mass(31_000.0) == 0.007
    assert P.cr_for_mass(31_001.0) == 0.009
    assert P.cr_for_mass(float("nan")) == 0.007


def test_own_net_wheel_power_eq_3_6() -> None:
    """(2000 − 100) N·m at 1200 rpm with η = 0.9: 1900 · 125.66 · 0.9 W."""
    p = own_net_wheel_power_w(2000.0, 100.0, 1200.0, 0.9)
    assert float(p) == pytest.approx(1900 * 2 * np.pi * 1200 / 60 * 0.9, rel=1e-12)


def test_grade_conversion() -> None:
    assert float(grade_to_rad(100.0)) == pytest.approx(np.pi / 4)
