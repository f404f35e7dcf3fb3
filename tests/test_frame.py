"""DriveFrame validation: required columns, time stamps, units by range."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from synth import SynthTruck, make_frame
from vahead_cli.errors import FrameValidationError, MissingSignalError
from vahead_cli.frame import DriveFrame, FrameMeta
from vahead_cli.frame.drive import grade_looks_like_fraction


def _frame(**changes: object) -> DriveFrame:
    frame, _ = make_frame(SynthTruck(), duration_s=60.0)
    data = frame.data.copy()
    for k, v in changes.items():
        data[k] = v
    return DriveFrame(data=data, meta=FrameMeta(source=("drive.csv",)))


def test_valid_frame_passes() -> None:
    frame = _frame()
    assert frame.validate() is frame


def test_missing_required_column_names_it_and_what_exists() -> None:
    frame = _frame()
    data = frame.data.drop(columns=["target_range_rate_mps"])
    with pytest.raises(MissingSignalError, match=r"drive.csv.*target_range_rate_mps.*present"):
        DriveFrame(data=data, meta=frame.meta).validate()


def test_one_grade_column_suffices_none_does_not() -> None:
    frame = _frame()
    data = frame.data.rename(columns={"road_grade_pct": "target_grade_pct"})
    DriveFrame(data=data, meta=frame.meta).validate()
    with pytest.raises(MissingSignalError, match="road_grade_pct or target_grade_pct"):
        DriveFrame(data=frame.data.drop(columns=["road_grade_pct"]), meta=frame.meta).validate()


def test_all_nan_required_column_is_missing() -> None:
    with pytest.raises(MissingSignalError, match="target_range_m"):
        _frame(target_range_m=np.nan).validate()


def test_duplicated_time_stamp() -> None:
    frame = _frame()
    t = frame.t_s.copy()
    t[10] = t[9]
    data = frame.data.set_axis(pd.Index(t, name="t_s"))
    with pytest.raises(FrameValidationError, match="duplicated time stamp"):
        DriveFrame(data=data, meta=frame.meta).validate()


def test_non_monotonic_time() -> None:
    frame = _frame()
    t = frame.t_s.copy()
    t[10], t[11] = t[11], t[10]
    data = frame.data.set_axis(pd.Index(t, name="t_s"))
    with pytest.raises(FrameValidationError, match="not increasing"):
        DriveFrame(data=data, meta=frame.meta).validate()


def test_kmh_in_mps_column_is_caught_with_a_hint() -> None:
    frame = _frame()
    with pytest.raises(FrameValidationError, match="looks like km/h"):
        _frame(ego_speed_mps=frame.data["ego_speed_mps"] * 3.6).validate()


def test_grade_fraction_detector() -> None:
    rng = np.random.default_rng(0)
    pct = 3 * np.sin(np.linspace(0, 20, 2000)) + rng.normal(0, 0.05, 2000)
    assert not grade_looks_like_fraction(pct)
    assert grade_looks_like_fraction(pct / 100)


def test_empty_frame() -> None:
    empty = pd.DataFrame(columns=["ego_speed_mps"], index=pd.Index([], name="t_s", dtype=float))
    with pytest.raises(MissingSignalError, match="no samples"):
        DriveFrame(data=empty).validate()


def test_infinite_values_are_named_and_counted() -> None:
    speed = _frame().data["ego_speed_mps"].to_numpy().copy()
    speed[[3, 50, 700]] = [np.inf, -np.inf, np.inf]
    with pytest.raises(FrameValidationError) as caught:
        _frame(ego_speed_mps=speed).validate()
    assert str(caught.value) == (
        f"drive.csv: ego_speed_mps: 3 of {speed.size} samples are infinite (±inf); expected "
        "finite values [m/s] (an empty cell or NaN = no sample)"
    )
    # a column without a plausible range too
    with pytest.raises(FrameValidationError, match=r"drive\.csv: ego_distance_m: \d+ of"):
        _frame(ego_distance_m=np.inf).validate()
