"""Detectors: interval finding, gates, running maximum, median acceptance."""

from __future__ import annotations

import numpy as np
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from vahead_cli.estimation.detect import (
    CoastingAcceptance,
    CoastingSettings,
    FullPowerSettings,
    close_to_median,
    coasting_candidates,
    full_power_candidates,
    full_power_enabled,
    intervals,
    running_maximum,
)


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


def _coast(**over: float) -> np.ndarray:
    base = dict(speed_mps=22.0, accel_mps2=0.05, grade_pct=-2.0, k=-2e-4, kr=0.0)
    base.update(over)
    a = lambda x: np.array([x])  # noqa: E731
    return coasting_candidates(
        speed_mps=a(base["speed_mps"]),
        accel_mps2=a(base["accel_mps2"]),
        grade_pct=a(base["grade_pct"]),
        kappa_filtered_per_m=a(base["k"]),
        kappa_rate_per_m_s=a(base["kr"]),
        valid=np.array([True]),
        settings=CoastingSettings(),
    )


def test_each_coasting_gate() -> None:
    assert _coast()[0]
    assert not _coast(grade_pct=-0.5)[0]
    assert not _coast(accel_mps2=-0.4)[0]
    assert not _coast(speed_mps=40 / 3.6)[0]
    assert not _coast(k=-6e-4)[0]
    assert not _coast(k=-4e-5)[0]
    assert not _coast(kr=2e-5)[0]


def test_running_maximum_only_over_enabled_samples() -> None:
    v = np.array([5.0, 9.0, 3.0, 7.0, 10.0])
    en = np.array([True, False, True, True, False])
    np.testing.assert_array_equal(running_maximum(v, en, -np.inf), [5, 5, 5, 7, 7])
    np.testing.assert_array_equal(running_maximum(v, en, 8.0), [8, 8, 8, 8, 8])


def test_full_power_needs_uphill_speed_max_and_flat_force() -> None:
    s = FullPowerSettings()
    en = full_power_enabled(
        speed_mps=np.array([22.0, 22.0, 15.0]),
        grade_pct=np.array([2.0, 0.2, 2.0]),
        valid=np.ones(3, bool),
        settings=s,
    )
    np.testing.assert_array_equal(en, [True, False, False])
    f = np.array([10_000.0, 9_600.0, 9_000.0, 10_000.0])
    cand = full_power_candidates(
        enabled=np.ones(4, bool),
        force_filtered_n=f,
        force_rate_n_s=np.array([0.0, 0.0, 0.0, 900.0]),
        running_max_n=running_maximum(f, np.ones(4, bool), -np.inf),
        settings=s,
    )
    # 9 600 is within 5 % of the 10 000 record, 9 000 is not; 900 N/s is not flat.
    np.testing.assert_array_equal(cand, [True, True, False, False])


def test_median_acceptance_first_interval_and_tolerance() -> None:
    acc = CoastingAcceptance(rel_tol=0.25)
    assert acc.step(-2e-4)  # nothing stored: accepted
    assert acc.step(-2.2e-4)
    assert not acc.step(-4e-4)  # braking-like: rejected but stored
    assert acc.stored_kappa_per_m == [-2e-4, -2.2e-4, -4e-4]
    assert acc.step(-2.1e-4)
    assert not close_to_median(float("nan"), [-2e-4], 0.25)
    acc.reset()
    assert acc.stored_kappa_per_m == []
