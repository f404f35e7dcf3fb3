"""End to end on drives synthesised from eq. (3.7): the thesis method against known truth."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pandas as pd
import pytest

from synth import SynthTruck, make_frame
from vahead_cli.estimation.pipeline import analyze_frame, analyze_own
from vahead_cli.estimation.thesis import estimate_track
from vahead_cli.estimation.types import AnalysisSettings
from vahead_cli.frame import DriveFrame
from vahead_cli.frame.normalise import target_tracks

TRUCK = SynthTruck()
TRUE_POWER_W = TRUCK.max_force_n * 80 / 3.6


@pytest.fixture(scope="module")
def clean_result():  # type: ignore[no-untyped-def]
    frame, truth = make_frame(TRUCK, noise=False)
    return analyze_frame(frame.validate()).tracks[0], truth


def test_mass_within_2_pct_after_first_accepted_interval_null_before(clean_result) -> None:  # type: ignore[no-untyped-def]
    res, _ = clean_result
    first = next(c for c in res.coasting_intervals if c.accepted)
    t = res.track.t_s
    mass = res.samples["mass_kg"]
    assert np.all(np.isnan(mass[t < first.t_end_s]))
    after = mass[t > first.t_end_s + 0.1]
    assert np.all(np.isfinite(after))
    np.testing.assert_allclose(after, TRUCK.mass_kg, rtol=0.02)


def test_power_within_3_pct_null_before_first_full_power(clean_result) -> None:  # type: ignore[no-untyped-def]
    res, _ = clean_result
    assert res.full_power_intervals
    first = res.full_power_intervals[0]
    t = res.track.t_s
    power = res.samples["max_power_w"]
    assert np.all(np.isnan(power[t < first.t_start_s]))
    np.testing.assert_allclose(power[t > first.t_end_s], TRUE_POWER_W, rtol=0.03)


def test_critical_grade_estimated_matches_eq_3_7(clean_result) -> None:  # type: ignore[no-untyped-def]
    res, _ = clean_result
    m, f = TRUCK.mass_kg, TRUCK.max_force_n
    v = 80 / 3.6
    true_cg = 100 * (f / (m * 9.82) - 1.125 * 7 * v**2 / (2 * m * 9.82) - 0.007)
    assert res.final("critical_grade_pct_estimated") == pytest.approx(true_cg, abs=0.15)
    measured = res.final("critical_grade_pct_measured")
    assert 0 < measured < true_cg + 1.0


def test_detected_situations_are_the_true_ones(clean_result) -> None:  # type: ignore[no-untyped-def]
    res, truth = clean_result
    state = truth["state"]
    coasting = res.samples["coasting"] > 0
    full = res.samples["full_power"] > 0
    assert coasting.sum() > 1000
    assert np.mean(state[coasting] == 1) > 0.97
    assert np.mean(state[full] == 2) > 0.8


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_noisy_radar_mass_within_5_pct(seed: int) -> None:
    frame, _ = make_frame(TRUCK, noise=True, seed=seed)
    res = analyze_frame(frame.validate()).tracks[0]
    assert res.final("mass_kg") == pytest.approx(TRUCK.mass_kg, rel=0.05)
    assert res.final("max_power_w") == pytest.approx(TRUE_POWER_W, rel=0.05)


@pytest.mark.parametrize("downhill", ["brake", "throttle"])
def test_median_test_rejects_braking_or_throttle_downhill(downhill: str) -> None:
    """The truck brakes (2 kN) or keeps a light throttle (1.5 kN) on one descent.

    The earlier descents are true coasts. On the altered one (600–700 s) κ differs from the
    stored median by far more than the tolerance, so its intervals are rejected and their
    updates discarded: the mass stays right.
    """
    coast_frame, _ = make_frame(TRUCK, duration_s=1200.0, noise=False)
    other_frame, _ = make_frame(replace(TRUCK, downhill=downhill), duration_s=1200.0)
    t = coast_frame.t_s
    data = coast_frame.data.copy()
    window = (t >= 600.0) & (t < 700.0)
    for col in ("ego_speed_mps", "target_range_m", "target_range_rate_mps", "road_grade_pct"):
        data.loc[window, col] = other_frame.data.loc[window, col].to_numpy()
    res = analyze_frame(DriveFrame(data=data, meta=coast_frame.meta)).tracks[0]
    true_kappa = -1.125 * 7.0 / (2 * TRUCK.mass_kg)
    altered = [
        c
        for c in res.coasting_intervals
        if 610.0 < c.t_start_s < 700.0 and abs(c.kappa_mean / true_kappa - 1) > 0.3
    ]
    assert altered, "the altered descent must still give candidate intervals"
    assert not any(c.accepted for c in altered)
    assert any(c.accepted for c in res.coasting_intervals if c.t_start_s > 700.0)
    assert res.final("mass_kg") == pytest.approx(TRUCK.mass_kg, rel=0.02)


def test_new_target_resets_everything() -> None:
    """Two targets: the second starts with no mass and no power."""
    frame, _ = make_frame(TRUCK, noise=False)
    data = frame.data.copy()
    t = frame.t_s
    data.loc[t >= 700.0, "target_id"] = "18"
    res = analyze_frame(DriveFrame(data=data, meta=frame.meta))
    assert [r.track.target_id for r in res.tracks] == ["17", "18"]
    second = res.tracks[1]
    first_acc = next(c for c in second.coasting_intervals if c.accepted)
    t2 = second.track.t_s
    assert np.all(np.isnan(second.samples["mass_kg"][t2 < first_acc.t_end_s]))
    assert second.final("mass_kg") == pytest.approx(TRUCK.mass_kg, rel=0.02)


def test_radar_dropout_pauses_instead_of_resetting() -> None:
    frame, _ = make_frame(TRUCK, noise=False)
    data = frame.data.copy()
    t = frame.t_s
    gap = (t > 500.0) & (t < 503.0)
    data.loc[gap, ["target_range_m", "target_range_rate_mps"]] = np.nan
    res = analyze_frame(DriveFrame(data=data, meta=frame.meta))
    assert len(res.tracks) == 1
    tr = res.tracks[0]
    assert np.all(np.isnan(tr.samples["kappa_filtered"][gap]))
    after = (t > 503.0) & (t < 505.0)
    # The filter resumed where it stopped: no return to x0 = 0.
    assert np.all(tr.samples["kappa_filtered"][after] != 0.0)
    assert np.nanmax(np.abs(np.diff(tr.samples["kappa_filtered"][after]))) < 5e-5


def test_car_is_not_estimated_and_misclassification_burst_is_ignored() -> None:
    frame, _ = make_frame(TRUCK, noise=False)
    data = frame.data.copy()
    t = frame.t_s
    burst = (t > 100.0) & (t < 100.8)
    data.loc[burst, "target_class"] = "car"
    res = analyze_frame(DriveFrame(data=data, meta=frame.meta))
    assert len(res.tracks) == 1 and res.tracks[0].track.vehicle_class == "truck"
    data["target_class"] = "car"
    res = analyze_frame(DriveFrame(data=data, meta=frame.meta))
    assert not res.tracks[0].track.estimated
    assert np.all(np.isnan(res.tracks[0].samples["mass_kg"]))


def test_estimates_table_has_design_columns(clean_result) -> None:  # type: ignore[no-untyped-def]
    frame, _ = make_frame(TRUCK, duration_s=300.0)
    table = analyze_frame(frame).estimates_table()
    expected = [
        "t_s", "target_id", "target_speed_mps", "target_accel_mps2", "target_grade_pct",
        "kappa", "kappa_filtered", "kappa_rate", "f_nominal_n", "coasting", "full_power",
        "mass_kg", "max_force_n", "max_power_w", "critical_grade_pct_estimated",
        "critical_grade_pct_measured",
    ]  # fmt: skip
    assert list(table.columns[: len(expected)]) == expected
    assert len(table) == len(frame.data)


def test_own_vehicle_track_estimates_the_own_truck() -> None:
    """validate's path: the target's signals are used as if they were the own vehicle's."""
    frame, truth = make_frame(TRUCK, noise=False)
    tr = target_tracks(frame)[0]
    own = pd.DataFrame(
        {"ego_speed_mps": truth["speed_mps"], "road_grade_pct": tr.grade_pct},
        index=frame.data.index,
    )
    res = analyze_own(DriveFrame(data=own, meta=frame.meta))
    assert res.tracks[0].final("mass_kg") == pytest.approx(TRUCK.mass_kg, rel=0.03)


def test_settings_flat_lists_every_threshold() -> None:
    flat = AnalysisSettings().flat()
    assert flat["coasting.max_grade_pct"] == -0.9
    assert flat["estimator.force_initial_n"] == 12_000.0
    assert flat["kalman.q"] == [1e-8, 1e-4, 1e-4, 1e-3]


def test_short_or_empty_track_gives_nulls() -> None:
    frame, _ = make_frame(TRUCK, duration_s=2.0)
    tr = target_tracks(frame)[0]
    res = estimate_track(tr, AnalysisSettings())
    assert np.all(np.isnan(res.samples["mass_kg"]))
    assert not res.coasting_intervals
