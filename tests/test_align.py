"""Alignment onto one clock: rules, tolerances, the clock span, strings and bad time stamps."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from _helpers import CORE_COLUMNS
from vahead_cli.errors import FrameValidationError, MissingSignalError
from vahead_cli.frame.align import ToleranceRules, align_signals, default_tolerance_s
from vahead_cli.frame.drive import FrameMeta, Signal

META = FrameMeta(source=("test.mcap",))


def sig(
    name: str,
    t: list[float] | np.ndarray,
    v: list[object] | np.ndarray,
    *,
    align: str = "linear",
    tol: float = 0.25,
) -> Signal:
    values = np.asarray(v, dtype=object if name in ("target_id", "target_class") else np.float64)
    return Signal(
        name=name,
        t_s=np.asarray(t, dtype=np.float64),
        values=values,
        align=align,
        tolerance_s=tol,
        source=f"/topic: {name}",
    )


def base_signals(t0: float = 0.0, t1: float = 10.0) -> list[Signal]:
    """Required signals covering [t0, t1] at 20 Hz."""
    t = np.arange(t0, t1 + 1e-9, 0.05)
    return [
        sig("ego_speed_mps", t, 20.0 + 0.1 * t),
        sig("target_id", t, ["7"] * len(t), align="hold"),
        sig("target_range_m", t, 50.0 + 0 * t),
        sig("target_range_rate_mps", t, 0 * t),
        sig("road_grade_pct", t, 1.0 + 0 * t),
    ]


def test_clock_spans_the_own_vehicles_signals() -> None:
    """The clock follows own speed and map grade; a radar that starts late and stops early
    leaves "no target" (NaN) at the edges instead of cutting the drive."""
    signals = base_signals(0.0, 10.0)
    signals[1] = sig("target_id", np.arange(1.013, 9.0, 0.05), ["7"] * 160, align="hold")
    signals[0] = sig("ego_speed_mps", np.arange(0.5, 9.6, 0.02), np.full(455, 20.0))
    optional = sig("target_class", [0.0, 20.0], ["truck", "truck"], align="hold", tol=30.0)
    frame = align_signals([*signals, optional], clock_hz=20.0, meta=META)
    t = frame.t_s
    assert t[0] == pytest.approx(0.5) and t[-1] == pytest.approx(9.55)
    ids = frame.data["target_id"]
    assert ids[t < 1.013].isna().all() and (ids[(t > 1.1) & (t < 8.9)] == "7").all()
    assert ids[t > 9.3].isna().all()  # held no longer than its tolerance past the last id
    # ticks on whole multiples of the step from t_s = 0
    np.testing.assert_allclose(t * 20.0, np.round(t * 20.0), atol=1e-9)
    np.testing.assert_allclose(np.diff(t), 0.05, atol=1e-12)
    assert frame.data.index.name == "t_s"
    assert list(frame.data.columns) == [*CORE_COLUMNS, "target_class"]
    assert frame.meta.signal_sources["target_class"] == "/topic: target_class"


def test_optional_signal_outside_its_span_is_nan_never_held_before_first_sample() -> None:
    late = sig("ego_engine_speed_rpm", [5.0, 6.0, 7.0], [1000.0, 1100.0, 1200.0], tol=1.0)
    held = sig("ego_mass_kg", [5.0], [40000.0], align="hold", tol=60.0)
    frame = align_signals([*base_signals(), late, held], meta=META)
    rpm = frame.column("ego_engine_speed_rpm")
    mass = frame.column("ego_mass_kg")
    t = frame.t_s
    assert np.all(np.isnan(rpm[t < 5.0])) and np.all(np.isnan(rpm[t > 7.0]))
    np.testing.assert_allclose(
        rpm[(t >= 5.0) & (t <= 7.0)], 1000.0 + 100.0 * (t[(t >= 5.0) & (t <= 7.0)] - 5.0)
    )
    assert np.all(np.isnan(mass[t < 5.0])) and np.all(mass[t >= 5.0] == 40000.0)


def test_linear_gap_beyond_tolerance_is_nan() -> None:
    t = np.r_[np.arange(0.0, 3.0, 0.1), np.arange(4.0, 10.01, 0.1)]
    speed = sig("ego_speed_mps", t, 10.0 + t, tol=0.5)
    signals = base_signals()
    signals[0] = speed
    frame = align_signals(signals, meta=META)
    v, grid = frame.column("ego_speed_mps"), frame.t_s
    gap = (grid > 2.9 + 1e-9) & (grid < 4.0 - 1e-9)
    assert np.all(np.isnan(v[gap]))
    np.testing.assert_allclose(v[~gap], 10.0 + grid[~gap], rtol=0, atol=1e-9)


def test_nan_values_are_no_sample() -> None:
    values = np.full(201, 30.0)
    values[80:120] = np.nan  # 2 s without a target
    signals = base_signals()
    signals[2] = sig("target_range_m", np.arange(0, 10.0001, 0.05), values)
    frame = align_signals(signals, meta=META)
    r, grid = frame.column("target_range_m"), frame.t_s
    assert np.all(np.isnan(r[(grid > 4.0 + 0.25 + 1e-6) & (grid < 5.95 - 0.25 - 1e-6)]))
    assert np.all(r[grid < 3.95] == 30.0)


def test_hold_and_nearest_rules_with_text() -> None:
    ids = sig(
        "target_id", [0.0, 2.0, 4.0, 4.1, 6.0], ["1", "2", "", "3", "3"], align="hold", tol=1.0
    )
    cls = sig("target_class", [0.0, 2.0], ["car", "truck"], align="nearest", tol=0.3)
    signals = base_signals(0.0, 6.0)
    signals[1] = ids
    frame = align_signals([*signals, cls], meta=META)
    data = frame.data
    assert data["target_id"].dtype == object and data["target_class"].dtype == object
    at = data["target_id"]
    assert at.loc[0.0] == "1" and at.loc[0.95] == "1" and at.loc[1.05] != at.loc[1.05]  # NaN
    assert at.loc[2.0] == "2" and at.loc[3.0] == "2"
    assert at.isna().loc[4.0] and at.isna().loc[4.05]  # "" = none
    assert at.loc[4.1] == "3" and at.loc[5.1] == "3" and at.isna().loc[5.15]
    c = data["target_class"]
    assert c.loc[0.3] == "car" and c.isna().loc[0.35]
    assert c.loc[1.7] == "truck" and c.loc[2.3] == "truck" and c.isna().loc[1.65]


def test_nearest_picks_the_closer_sample_and_the_earlier_on_a_tie() -> None:
    eng = sig("ego_engine_speed_rpm", [0.0, 0.1], [1000.0, 2000.0], align="nearest", tol=1.0)
    frame = align_signals([*base_signals(0.0, 1.0), eng], clock_hz=40.0, meta=META)
    rpm = frame.data["ego_engine_speed_rpm"]
    assert rpm.loc[0.025] == 1000.0 and rpm.loc[0.05] == 1000.0 and rpm.loc[0.075] == 2000.0


# --- property tests ----------------------------------------------------------------------

times_strategy = st.lists(st.floats(min_value=0.001, max_value=0.4), min_size=2, max_size=60).map(
    lambda steps: np.cumsum([0.0, *steps])
)


@settings(max_examples=60, deadline=None, derandomize=True)
@given(
    times_strategy,
    st.floats(-5.0, 5.0),
    st.floats(-100.0, 100.0),
    st.sampled_from([5.0, 20.0, 50.0]),
)
def test_linear_reproduces_a_linear_signal_exactly(
    t: np.ndarray, slope: float, intercept: float, clock_hz: float
) -> None:
    signal = sig("ego_speed_mps", t, intercept + slope * t, tol=0.5)
    frame = align_signals([signal], clock_hz=clock_hz, meta=META)
    grid, v = frame.t_s, frame.column("ego_speed_mps")
    assert grid.size == 0 or (grid[0] >= t[0] - 1e-9 and grid[-1] <= t[-1] + 1e-9)
    ok = ~np.isnan(v)
    np.testing.assert_allclose(v[ok], intercept + slope * grid[ok], rtol=1e-9, atol=1e-9)
    # a tick is NaN only when a neighbour lies beyond the tolerance
    right = np.searchsorted(t, grid, side="left")
    gaps = t[np.minimum(right, len(t) - 1)] - t[np.maximum(right - 1, 0)]
    assert np.all(ok[gaps <= 0.5 - 1e-9])


@settings(max_examples=60, deadline=None, derandomize=True)
@given(times_strategy, st.floats(0.01, 1.0), st.sampled_from(["hold", "nearest"]))
def test_hold_and_nearest_never_carry_a_value_farther_than_tolerance(
    t: np.ndarray, tol: float, rule: str
) -> None:
    values = np.arange(len(t), dtype=np.float64)  # value = sample index
    signal = sig("ego_brake_active", t, values, align=rule, tol=tol)
    frame = align_signals([signal], clock_hz=20.0, meta=META)
    grid, v = frame.t_s, frame.column("ego_brake_active")
    ok = ~np.isnan(v)
    src = t[v[ok].astype(int)]
    distance = grid[ok] - src
    if rule == "hold":
        assert np.all(distance >= -1e-9)  # never a sample from the future
        assert np.all(distance <= tol + 1e-9)
        # it is the latest sample at or before the tick
        latest = np.searchsorted(t, grid[ok] + 1e-9, side="right") - 1
        assert np.array_equal(latest, v[ok].astype(int))
    else:
        assert np.all(np.abs(distance) <= tol + 1e-9)
        nearest = np.min(np.abs(t[None, :] - grid[ok][:, None]), axis=1)
        np.testing.assert_allclose(np.abs(distance), nearest, atol=1e-9)


# --- tolerances ----------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("name", "rate_hz", "expected_s"),
    [
        ("ego_speed_mps", 50.0, 0.25),
        ("target_range_m", 20.0, 0.25),
        ("target_class", 10.0, 0.5),
        ("road_grade_pct", 1.0, 5.0),
        ("ego_mass_kg", 50.0, 60.0),
    ],
)
def test_default_tolerance_follows_the_rate(name: str, rate_hz: float, expected_s: float) -> None:
    rng = np.random.default_rng(3)
    t = np.arange(200) / rate_hz + rng.normal(0, 0.01 / rate_hz, 200)
    assert default_tolerance_s(name, np.sort(t)) == pytest.approx(expected_s, rel=0.02)


def test_default_tolerance_with_one_sample_and_custom_rules() -> None:
    assert default_tolerance_s("ego_speed_mps", np.array([3.0])) == 0.25
    rules = ToleranceRules(gap_intervals=2.0, min_tolerance_s=0.01, mass_tolerance_s=5.0)
    assert default_tolerance_s("ego_speed_mps", np.arange(10) * 0.1, rules) == pytest.approx(0.2)


# --- bad input -----------------------------------------------------------------------------


def test_nan_time_stamp_names_the_signal_and_source() -> None:
    signals = base_signals()
    signals[2] = sig("target_range_m", [0.0, np.nan, 1.0], [1.0, 2.0, 3.0])
    with pytest.raises(FrameValidationError) as err:
        align_signals(signals, meta=META)
    assert "target_range_m (/topic: target_range_m)" in str(err.value)
    assert "time stamp 1 is nan" in str(err.value) and "test.mcap" in str(err.value)


def test_backwards_time_names_the_signal_and_position() -> None:
    signals = base_signals()
    signals[0] = sig("ego_speed_mps", [0.0, 0.1, 0.05, 0.2], [1.0, 2.0, 3.0, 4.0])
    with pytest.raises(FrameValidationError, match=r"ego_speed_mps .*not increasing at sample 2"):
        align_signals(signals, meta=META)


def test_repeated_samples_count_once_and_conflicts_fail() -> None:
    signals = base_signals(0.0, 2.0)
    t = np.arange(0.0, 2.0001, 0.05)
    twice = sig("target_range_m", np.repeat(t, 2), np.repeat(40.0 + t, 2))
    frame = align_signals([*signals[:2], twice, *signals[3:]], meta=META)
    np.testing.assert_allclose(frame.column("target_range_m"), 40.0 + frame.t_s, atol=1e-9)
    clash = sig("target_range_m", [0.0, 1.0, 1.0, 2.0], [1.0, 2.0, 5.0, 3.0])
    with pytest.raises(FrameValidationError, match=r"two different values at t = 1\.0"):
        align_signals([*signals[:2], clash, *signals[3:]], meta=META)


def test_required_signals_that_do_not_overlap() -> None:
    signals = base_signals(0.0, 10.0)
    signals[4] = sig("road_grade_pct", [20.0, 30.0], [1.0, 2.0])
    with pytest.raises(MissingSignalError, match="do not overlap in time"):
        align_signals(signals, meta=META)


def test_invalid_arguments() -> None:
    signals = base_signals(0.0, 1.0)
    with pytest.raises(FrameValidationError, match="clock_hz"):
        align_signals(signals, clock_hz=0.0, meta=META)
    with pytest.raises(FrameValidationError, match="given twice"):
        align_signals([*signals, signals[0]], meta=META)
    with pytest.raises(FrameValidationError, match="not a canonical signal name"):
        align_signals([sig("speed", [0.0], [1.0])], meta=META)
    with pytest.raises(FrameValidationError, match="align = 'cubic'"):
        align_signals([sig("ego_speed_mps", [0.0], [1.0], align="cubic")], meta=META)
    with pytest.raises(FrameValidationError, match="text cannot be interpolated"):
        align_signals([sig("target_id", [0.0], ["1"], align="linear")], meta=META)
    with pytest.raises(FrameValidationError, match="tolerance_s"):
        align_signals([sig("ego_speed_mps", [0.0], [1.0], tol=0.0)], meta=META)
