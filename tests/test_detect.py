"""Detectors: interval finding, the coasting and full-power gates, the measured critical grade."""

from __future__ import annotations

import numpy as np
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from vahead_cli.estimation.detect import (
    coasting_kappa_gate,
    coasting_situation,
    full_power_enabled,
    intervals,
    measured_critical_grade_pct,
)
from vahead_cli.estimation.types import CoastingSettings, FullPowerSettings


def test_intervals_are_runs_of_true_with_min_length() -> None:
    m = np.array([0, 1, 1, 0, 1, 1, 1, 1, 0, 1], dtype=bool)
    assert intervals(m) == [(1, 3), (4, 8), (9, 10)]
    assert intervals(m, 3) == [(4, 8)]
    assert intervals(np.zeros(0, dtype=bool)) == []


@given(arrays(np.bool_, st.integers(0, 300)))
def test_intervals_cover_exactly_the_true_samples(mask: np.ndarray) -> None:
    rebuilt = np.zeros_like(mask)
    for lo, hi in intervals(mask):
        assert hi > lo
        rebuilt[lo:hi] = True
    np.testing.assert_array_equal(rebuilt, mask)


def _coast(**over: float) -> bool:
    base = dict(speed_mps=22.0, accel_mps2=0.05, grade_pct=-2.0, k=-2e-4, kr=0.0)
    base.update(over)
    s = CoastingSettings()
    situation = coasting_situation(
        base["speed_mps"],
        base["accel_mps2"],
        base["grade_pct"],
        True,
        s.max_grade_pct,
        s.min_accel_mps2,
        s.min_speed_mps,
    )
    gate = coasting_kappa_gate(
        base["k"], base["kr"], s.kappa_min_per_m, s.kappa_max_per_m, s.max_abs_kappa_rate_per_m_s
    )
    return bool(situation and gate)


def test_each_coasting_gate() -> None:
    assert _coast()
    assert not _coast(grade_pct=-0.5)
    assert not _coast(accel_mps2=-0.4)
    assert not _coast(speed_mps=40 / 3.6)
    assert not _coast(k=-6e-4)
    assert not _coast(k=-4e-5)
    assert not _coast(kr=2e-5)
    assert not _coast(grade_pct=float("nan"))
    assert not _coast(k=float("nan"))


def test_gates_take_arrays_as_scalars() -> None:
    s = CoastingSettings()
    v = np.array([22.0, 22.0, 10.0, np.nan])
    a = np.array([0.0, -1.0, 0.0, 0.0])
    g = np.array([-2.0, -2.0, -2.0, -2.0])
    valid = np.array([True, True, True, True])
    got = coasting_situation(v, a, g, valid, s.max_grade_pct, s.min_accel_mps2, s.min_speed_mps)
    np.testing.assert_array_equal(got, [True, False, False, False])


def test_full_power_needs_uphill_and_speed() -> None:
    s = FullPowerSettings()
    en = full_power_enabled(
        np.array([22.0, 22.0, 15.0, 22.0]),
        np.array([2.0, 0.2, 2.0, 2.0]),
        np.array([True, True, True, False]),
        s.min_grade_pct,
        s.min_speed_mps,
    )
    np.testing.assert_array_equal(en, [True, False, False, False])


def test_measured_critical_grade_running_max_of_held_grades() -> None:
    grade = np.array([1.0, 3.0, 4.0, 2.0, 5.0])
    accel = np.array([0.1, 0.0, -0.1, 0.2, 0.0])
    speed = np.array([22, 22, 22, 22, 15.0])
    out = measured_critical_grade_pct(grade, accel, speed, np.ones(5, bool), 70 / 3.6)
    np.testing.assert_array_equal(out, [1, 3, 3, 3, 3])
    none = measured_critical_grade_pct(-grade, accel, speed, np.ones(5, bool), 70 / 3.6)
    assert np.all(np.isnan(none))
