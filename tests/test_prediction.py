"""Predictions of a simulated drive (vahead_cli.prediction): learning, table, scoring, bands."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from vahead_cli.errors import VaheadError
from vahead_cli.estimation.methods import get_estimator
from vahead_cli.estimation.pipeline import analyze_frame, analyze_own
from vahead_cli.estimation.types import DriveResult, TrackResult
from vahead_cli.prediction import PredictionSettings, predict_drive
from vahead_cli.prediction.learn import TrackLumped, chosen_response, learn_driver, track_lumped
from vahead_cli.prediction.model import typical_power_w_kg
from vahead_cli.prediction.predict import (
    CLIMB_COLUMNS,
    PREDICTION_COLUMNS,
    DrivePrediction,
    climbing_power,
    resolved_quantiles,
)
from vahead_cli.prediction.score import (
    ERROR_COLUMNS,
    SCORE_COLUMNS,
    climb_errors,
    error_table,
    hindsight_samples,
    hindsight_scores,
)
from vahead_cli.readers import read_drive
from vahead_cli.simulate import (
    DriverParams,
    RouteSpec,
    Scenario,
    Traffic,
    VehicleParams,
    simulate,
    write_drive,
)

HP_W = 745.699872
SET_SPEED_MPS = 80.0 / 3.6
#: A hilly 40 min drive of a 40 t, 440 hp truck: climbs steeper than its critical grade.
SCENARIO = Scenario(
    name="predict",
    duration_s=2400.0,
    route=RouteSpec(name=None, length_m=60_000.0, hilliness_pct=2.5, seed=103),
    traffic=Traffic(cut_ins=0, slow_vehicles=0),
    target=VehicleParams(mass_kg=40_000.0, rated_power_w=440 * HP_W),
    target_driver=DriverParams(set_speed_mps=SET_SPEED_MPS),
    own=VehicleParams(mass_kg=25_000.0, rated_power_w=600 * HP_W),
    own_driver=DriverParams(set_speed_mps=88.0 / 3.6),
)


@pytest.fixture(scope="module")
def drive(tmp_path_factory: pytest.TempPathFactory) -> tuple[DriveResult, pd.DataFrame]:
    """The drive written as CSV by the real writer, read back and analysed (robust)."""
    out = tmp_path_factory.mktemp("predict") / "predict.csv"
    written = write_drive(simulate(SCENARIO, seed=3), out)
    frame = read_drive([Path(written.path)])
    result = analyze_frame(frame, estimator=get_estimator("vahead"))
    return result, pd.read_csv(written.truth_csv)


@pytest.fixture(scope="module")
def prediction(drive: tuple[DriveResult, pd.DataFrame]) -> DrivePrediction:
    return predict_drive(drive[0])


def test_table_follows_the_column_contract(prediction: DrivePrediction) -> None:
    table = prediction.predictions
    assert tuple(table.columns) == PREDICTION_COLUMNS
    assert tuple(prediction.climbs.columns) == CLIMB_COLUMNS
    assert len(table) > 1000
    assert set(table["horizon_s"].unique()) == {10.0, 30.0, 60.0, 120.0}
    t = table["t_s"].to_numpy()
    assert np.all(t == np.round(t))
    ok = table["predicted_speed_mps"].notna()
    v = table.loc[ok, "predicted_speed_mps"].to_numpy()
    assert np.all(table.loc[ok, "predicted_speed_low_mps"].to_numpy() <= v + 1e-12)
    assert np.all(table.loc[ok, "predicted_speed_high_mps"].to_numpy() >= v - 1e-12)


def test_no_prediction_beyond_the_road_the_log_knows(
    drive: tuple[DriveResult, pd.DataFrame], prediction: DrivePrediction
) -> None:
    table = prediction.predictions
    last_t = drive[0].frame.t_s[-1]
    late = table[(table["horizon_s"] == 120.0) & (table["t_s"] > last_t - 60.0)]
    assert len(late) > 0
    # The target is ≈ 60 m ahead: 120 s at ≈ 80 km/h reach ≈ 2.6 km past the own log's end.
    assert late["predicted_speed_mps"].isna().all()


def test_learned_set_speed_is_the_simulators(drive: tuple[DriveResult, pd.DataFrame]) -> None:
    result = drive[0]
    tr = max(result.tracks, key=lambda r: r.track.n).track
    idx = np.arange(0, tr.n, 20)  # 1 Hz of the 20 Hz clock
    learned = learn_driver(
        np.where(tr.valid[idx], tr.speed_mps[idx], np.nan),
        tr.accel_mps2[idx],
        tr.grade_pct[idx],
        None,
        PredictionSettings(),
    )
    late = learned.set_speed_mps[idx.size // 2 :]
    assert np.nanmax(np.abs(late - SET_SPEED_MPS)) * 3.6 < 1.0
    # Downhill speed control: the simulator's brake holds set speed + 5 km/h.
    hold = learned.hold_speed_mps[-1]
    assert SET_SPEED_MPS <= hold <= SET_SPEED_MPS + 6.0 / 3.6


def test_a_speed_held_behind_traffic_is_not_the_set_speed() -> None:
    # 1 Hz: 200 s held at 70 km/h behind a slower vehicle on the flat, then free: it
    # accelerates at 0.2 m/s² up a 2 % climb to 82 km/h and holds that for 60 s.
    slow, fast = 70.0 / 3.6, 82.0 / 3.6
    ramp = np.arange(slow, fast, 0.2)
    speed = np.concatenate([np.full(200, slow), ramp, np.full(60, fast)])
    accel = np.concatenate([np.zeros(200), np.full(ramp.size, 0.2), np.zeros(60)])
    grade = np.concatenate([np.zeros(200), np.full(ramp.size, 2.0), np.zeros(60)])
    learned = learn_driver(speed, accel, grade, None, PredictionSettings())
    # The held speeds' median is still 70 km/h; a truck under power uphill was below what
    # it wanted, so the set speed is at least the speed it accelerated at there.
    assert learned.set_speed_mps[199] == pytest.approx(slow)
    assert learned.set_speed_mps[-1] >= ramp[-1] - 1e-9
    # Without the climb (accelerating on the flat, e.g. after a descent's speed loss) the
    # median stands.
    flat = learn_driver(speed, accel, np.zeros_like(grade), None, PredictionSettings())
    assert flat.set_speed_mps[-1] == pytest.approx(slow)


def test_prediction_beats_constant_speed_on_climbs(
    drive: tuple[DriveResult, pd.DataFrame], prediction: DrivePrediction
) -> None:
    result, truth = drive
    samples = hindsight_samples(prediction.predictions, prediction.climbs, result, truth)
    table = error_table({"vahead": samples}, "true_speed_mps")
    at = table.set_index(["predictor", "horizon_s", "samples"])
    assert at.loc[("vahead", 60.0, "climb"), "n"] > 50
    ours = at.loc[("vahead", 60.0, "climb"), "mae_mps"]
    const = at.loc[("constant speed", 60.0, "climb"), "mae_mps"]
    assert ours < 0.5 * const
    # Band calibration is measured, not exact: it must hold most samples at every horizon.
    for h in (10.0, 30.0, 60.0, 120.0):
        assert 0.7 <= at.loc[("vahead", h, "all"), "band_coverage"] <= 1.0


def test_known_lumped_values_replace_the_estimates(
    drive: tuple[DriveResult, pd.DataFrame], prediction: DrivePrediction
) -> None:
    result, truth = drive
    # The simulator's P/m at the wheels (rated power × driveline efficiency / mass), and
    # 1.5 times it, on the same starts as the estimates.
    target = SCENARIO.target
    true_w_kg = target.rated_power_w * target.driveline_efficiency / target.mass_kg

    def with_power(w_kg: float) -> Callable[[TrackResult], TrackLumped]:
        def lumped_of(res: TrackResult) -> TrackLumped:
            est = track_lumped(res, result.settings, PredictionSettings())
            known = np.isfinite(est.power_per_mass_w_kg)
            return replace(est, power_per_mass_w_kg=np.where(known, w_kg, np.nan))

        return lumped_of

    def climb_error_mps(pred: DrivePrediction) -> pd.Series:
        samples = hindsight_samples(pred.predictions, prediction.climbs, result, truth)
        at60 = samples[(samples["horizon_s"] == 60.0) & samples["on_climb"]]
        return (at60["predicted_speed_mps"] - at60["true_speed_mps"]).dropna()

    known = climb_error_mps(predict_drive(result, lumped_of=with_power(true_w_kg)))
    strong = climb_error_mps(predict_drive(result, lumped_of=with_power(1.5 * true_w_kg)))
    assert len(known) == len(climb_error_mps(prediction)) > 50
    # With the true power the climbs are predicted within 1.5 km/h (measured 0.96; the
    # estimates 1.19); with 1.5 times it the truck is predicted to keep far more speed than
    # it does (measured +5.9 km/h).
    assert known.abs().mean() * 3.6 < 1.5
    assert strong.mean() * 3.6 > 3.0


def test_climbs_are_predicted_before_they_start(prediction: DrivePrediction) -> None:
    climbs = prediction.climbs
    assert len(climbs) >= 1
    assert np.all(climbs["climb_end_m"] - climbs["climb_start_m"] >= 300.0)
    scored = climbs.dropna()
    assert len(scored) >= 1
    # Measured on this drive: minimum-speed errors 0.1–4.5 km/h, and 14 km/h on the first
    # climb, predicted from the estimates of the drive's first two minutes.
    error_kmh = 3.6 * np.abs(scored["predicted_min_speed_mps"] - scored["actual_min_speed_mps"])
    assert np.median(error_kmh) < 5.0
    assert climb_errors(climbs)["place_median_m"] < 300.0
    assert np.all(scored["predicted_min_at_m"] >= scored["climb_start_m"])
    assert np.all(scored["predicted_min_at_m"] <= scored["climb_end_m"])


def test_residual_quantiles_are_causal() -> None:
    settings = PredictionSettings(residual_min_count=2, residual_refresh_s=1.0)
    issue = np.array([0.0, 1.0, 2.0, 3.0, 4.0])
    resolve = issue + 2.0
    residual = np.array([1.0, -1.0, 5.0, 7.0, 9.0])
    lo, hi = resolved_quantiles(issue, resolve, residual, (0.0, 1.0), settings)
    # At t = 3 only the errors resolved at 2 and 3 are known.
    assert np.isnan(lo[:3]).all()
    assert (lo[3], hi[3]) == pytest.approx((-1.0, 1.0), abs=settings.residual_bin)
    assert (lo[4], hi[4]) == pytest.approx((-1.0, 5.0), abs=settings.residual_bin)


def test_driver_response_is_chosen_by_resolved_errors_only() -> None:
    issue = np.array([0.0, 10.0, 20.0, 30.0, 40.0])
    resolve = np.array([5.0, 15.0, 25.0, 35.0, np.nan])
    # Candidate 1 erred least on the first two outcomes, candidate 0 on the later ones; a
    # row with a NaN (an outcome the log does not hold) does not count.
    error = np.array([[2.0, 1.0], [2.0, 1.0], [0.0, 9.0], [np.nan, 0.0], [0.0, 0.0]])
    pick = chosen_response(issue, resolve, error, default=0, min_count=2)
    # t = 0, 10: fewer than 2 outcomes known -> default; t = 20: outcomes at 5 and 15 -> 1;
    # t = 30, 40: the outcome at 25 too -> 0.
    assert pick.tolist() == [0, 0, 1, 0, 0]
    assert chosen_response(issue, resolve, error, default=1, min_count=9).tolist() == [1] * 5


def test_climbing_power_is_at_least_the_full_load_median_over_one_gear_step() -> None:
    settings = PredictionSettings()
    envelope = np.full(3, 8.0)
    learned = np.array([np.nan, 4.0, 7.5])
    power = climbing_power(learned, envelope, np.full(3, 6.0), settings)
    # None learned: the envelope; part load behind a slower vehicle (4 W/kg): the median of
    # p … p/r, p (1 + 1/r) / 2; a learned full-load value above it (7.5): itself.
    assert power.power_w_kg == pytest.approx([8.0, 8.0 * (1 + 1 / 1.28) / 2, 7.5])
    assert power.rel_sd == pytest.approx([settings.power_rel_sd] * 3)


def test_before_a_full_load_climb_the_power_is_at_least_a_typical_trucks() -> None:
    settings = PredictionSettings()
    c_air, cr = np.array([1.2e-4]), np.array([0.007])
    typical = typical_power_w_kg(c_air, cr, settings)
    # Holds 80 km/h on 2 %: v (C_air v² + g (c_r cos α + sin α)).
    v = 80 / 3.6
    alpha = np.arctan(0.02)
    expected = v * (1.2e-4 * v * v + 9.82 * (0.007 * np.cos(alpha) + np.sin(alpha)))
    assert typical == pytest.approx([expected])
    # An envelope that has seen only part load (2 W/kg) gives way to it, with its spread;
    # a stronger envelope, or a learned climbing power, does not.
    low = climbing_power(np.array([np.nan]), np.array([2.0]), typical, settings)
    assert low.power_w_kg == pytest.approx(typical)
    assert low.rel_sd == pytest.approx([settings.typical_power_rel_sd])
    high = climbing_power(np.array([np.nan]), typical + 1.0, typical, settings)
    assert high.power_w_kg == pytest.approx(typical + 1.0)
    weak = climbing_power(np.array([0.8 * typical[0]]), np.array([2.0]), typical, settings)
    assert weak.power_w_kg == pytest.approx(0.8 * typical)
    assert weak.rel_sd == pytest.approx([settings.power_rel_sd])


def test_a_sluggish_driver_is_learned_from_its_own_history(tmp_path: Path) -> None:
    # A cruise control with half the usual gains lets the speed sag longer on every climb.
    sluggish = replace(
        SCENARIO,
        name="sluggish",
        target_driver=DriverParams(set_speed_mps=SET_SPEED_MPS, kp_per_mps=0.2, ki_per_m=0.02),
    )
    written = write_drive(simulate(sluggish, seed=4), tmp_path / "sluggish.csv")
    result = analyze_frame(read_drive([Path(written.path)]), estimator=get_estimator("vahead"))
    truth = pd.read_csv(written.truth_csv)
    fixed = PredictionSettings(controller_time_grid_s=(5.0,), feedforward_time_grid_s=(10.0,))
    mae = {}
    for name, settings in (("learned", PredictionSettings()), ("fixed", fixed)):
        p = predict_drive(result, settings)
        samples = hindsight_samples(p.predictions, p.climbs, result, truth)
        at = error_table({name: samples}, "true_speed_mps").set_index(
            ["predictor", "horizon_s", "samples"]
        )
        mae[name] = at.loc[(name, 60.0, "all"), "mae_mps"]
    # Measured: 60 s MAE 1.97 km/h with the default response (τ 5 s, lag 10 s), 1.72 km/h
    # learned (the history chose slower responses; the best single pair of the grid: 1.69).
    assert mae["learned"] < 0.93 * mae["fixed"]


def test_own_vehicle_result_is_refused(drive: tuple[DriveResult, pd.DataFrame]) -> None:
    own = analyze_own(drive[0].frame)
    with pytest.raises(VaheadError, match="result of targets"):
        predict_drive(own)


def test_scoring_refuses_a_table_without_its_columns(
    drive: tuple[DriveResult, pd.DataFrame], prediction: DrivePrediction
) -> None:
    broken = prediction.predictions.rename(columns={"horizon_s": "h"})
    with pytest.raises(VaheadError, match="horizon_s"):
        hindsight_samples(broken, prediction.climbs, drive[0])


def test_a_drive_without_predictions_gives_empty_tables(
    drive: tuple[DriveResult, pd.DataFrame],
) -> None:
    result = drive[0]
    # Without the own vehicle's grade there is no road ahead: no prediction, no climb.
    data = result.frame.data.drop(columns=["road_grade_pct"])
    blind = replace(result, frame=replace(result.frame, data=data))
    empty = predict_drive(blind)
    assert tuple(empty.predictions.columns) == PREDICTION_COLUMNS
    assert len(empty.predictions) == 0 and len(empty.climbs) == 0
    scores = hindsight_scores(result, empty)
    assert tuple(scores.columns) == SCORE_COLUMNS
    assert set(scores["reference"]) == {"measured"}
    assert scores["n"].sum() == 0
    assert np.isnan(scores["mae_mps"]).all()
    assert (
        tuple(
            error_table(
                {"vahead": hindsight_samples(empty.predictions, empty.climbs, result)}
            ).columns
        )
        == ERROR_COLUMNS
    )
