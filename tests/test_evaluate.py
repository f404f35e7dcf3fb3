"""Tests of vahead_cli.evaluate: error metrics and detector confusion on typed results."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vahead_cli.evaluate import (
    Confusion,
    align_nearest,
    detector_confusion,
    detector_confusions,
    error_pct,
    interval_errors,
    summary_metrics,
    target_errors,
    time_to_first_s,
    truth_tolerance_s,
)
from vahead_cli.runfolder.document import TargetRecord
from vahead_cli.runfolder.truth import TargetTruth


def _target(**overrides: Any) -> dict[str, Any]:
    doc: dict[str, Any] = {
        "target_id": "7",
        "vehicle_class": "truck",
        "t_start_s": 10.0,
        "t_end_s": 110.0,
        "estimated": True,
        "mass_kg": 30000.0,
        "max_force_n": 15000.0,
        "max_power_w": 333333.0,
        "critical_grade_pct": {"estimated": 2.0, "measured": 2.5},
        "time_to_first_mass_s": 30.0,
        "time_to_first_power_s": None,
        "coasting_intervals": [
            {
                "t_start_s": 20,
                "t_end_s": 40,
                "kappa_mean": -1.2e-4,
                "accepted": True,
                "mass_kg": 27000,
            },
            {
                "t_start_s": 50,
                "t_end_s": 60,
                "kappa_mean": -4e-4,
                "accepted": False,
                "mass_kg": None,
            },
        ],
        "full_power_intervals": [{"t_start_s": 70, "t_end_s": 80, "max_force_n": 15000}],
    }
    doc.update(overrides)
    return doc


def parse_targets(objects: list[dict[str, Any]]) -> tuple[TargetRecord, ...]:
    return tuple(TargetRecord.from_json(o, f"r.json: targets[{i}]") for i, o in enumerate(objects))


def test_error_pct_is_relative_to_truth() -> None:
    assert error_pct(22000.0, 20000.0) == pytest.approx(10.0)
    assert error_pct(18000.0, 20000.0) == pytest.approx(-10.0)
    assert error_pct(None, 20000.0) is None
    assert error_pct(20000.0, None) is None
    assert error_pct(math.nan, 20000.0) is None
    assert error_pct(1.0, 0.0) is None


def test_target_errors_by_hand() -> None:
    targets = parse_targets([_target(), _target(target_id="8", mass_kg=None, max_power_w=None)])
    truth = {"7": TargetTruth(mass_kg=25000.0, max_power_w=300000.0)}
    first, second = target_errors(targets, truth)
    assert first.mass_error_pct == pytest.approx(100 * (30000 - 25000) / 25000)
    assert first.max_power_error_pct == pytest.approx(100 * (333333 - 300000) / 300000)
    assert first.critical_grade_error_pp == pytest.approx(2.0 - 2.5)
    assert first.time_to_first_mass_s == 30.0
    # Target 8 has no truth and no estimate: nothing made up.
    assert second.mass_kg_true is None and second.mass_error_pct is None
    assert second.max_power_error_pct is None


def test_critical_grade_is_scored_against_the_true_grade_where_the_truth_has_it() -> None:
    targets = parse_targets([_target(), _target(target_id="8")])
    truth = {"7": TargetTruth(critical_grade_pct=2.1), "8": TargetTruth(mass_kg=25000.0)}
    first, second = target_errors(targets, truth)
    # Target 7: estimated 2.0 against the true 2.1, not the measured 2.5 (a lower bound).
    assert first.critical_grade_reference == "true"
    assert first.critical_grade_error_pp == pytest.approx(2.0 - 2.1)
    assert second.critical_grade_reference == "measured"
    assert second.critical_grade_error_pp == pytest.approx(2.0 - 2.5)
    m = summary_metrics([first, second], [], {})
    assert m["critical_grade_error_pp_mae"] == pytest.approx((0.1 + 0.5) / 2)
    assert (m["critical_grade_scored_true"], m["critical_grade_scored_measured"]) == (1.0, 1.0)


def test_target_errors_time_to_first_from_estimates() -> None:
    (target,) = parse_targets([_target(time_to_first_mass_s=None, time_to_first_power_s=None)])
    t = np.arange(0.0, 120.0, 0.5)
    mass = np.where(t >= 42.5, 30000.0, np.nan)
    power = np.where((t >= 81.0) & (t <= 110.0), 3e5, np.nan)
    estimates = pd.DataFrame(
        {"t_s": t, "target_id": np.where(t >= 10.0, "7", ""), "mass_kg": mass, "max_power_w": power}
    )
    (row,) = target_errors([target], {}, estimates)
    assert row.time_to_first_mass_s == pytest.approx(42.5 - 10.0)
    assert row.time_to_first_power_s == pytest.approx(81.0 - 10.0)


def test_time_to_first_ignores_samples_outside_the_segment() -> None:
    t = np.arange(10.0)
    values = np.array([1, np.nan, np.nan, np.nan, 5, 6, 7, np.nan, np.nan, np.nan])
    assert time_to_first_s(t, values, 2.0, 9.0) == pytest.approx(2.0)
    assert time_to_first_s(t, values, 7.0, 9.0) is None


def test_interval_errors_by_hand() -> None:
    targets = parse_targets([_target()])
    rows = interval_errors(targets, {"*": TargetTruth(mass_kg=25000.0)})
    assert [r.index for r in rows] == [0, 1]
    assert rows[0].mass_error_pct == pytest.approx(100 * (27000 - 25000) / 25000)
    assert rows[0].accepted and not rows[1].accepted
    assert rows[1].mass_error_pct is None


def test_detector_confusion_counts() -> None:
    detected = np.array([1, 1, 0, 0, 1, 0, 1])
    true = np.array([1, 0, 1, 0, np.nan, 0, 1])
    valid = np.array([1, 1, 1, 1, 1, 1, 0], dtype=bool)
    conf = detector_confusion(detected, true, valid)
    # Sample 4 has no truth, sample 6 no target: 6 - 1 = 5 compared.
    assert (conf.tp, conf.fp, conf.fn, conf.tn) == (1, 1, 1, 2)
    assert conf.samples == 5
    assert conf.precision == pytest.approx(0.5) and conf.recall == pytest.approx(0.5)


def test_confusion_undefined_ratios_are_none() -> None:
    conf = detector_confusion(np.zeros(4), np.zeros(4))
    assert conf.precision is None and conf.recall is None and conf.tn == 4
    assert Confusion(tp=1, fp=0, fn=0).samples is None


@settings(max_examples=60, deadline=None)
@given(
    st.lists(
        st.tuples(st.booleans(), st.sampled_from([0.0, 1.0, math.nan]), st.booleans()),
        min_size=0,
        max_size=60,
    )
)
def test_confusion_counts_every_valid_known_sample_once(
    rows: list[tuple[bool, float, bool]],
) -> None:
    detected = np.array([r[0] for r in rows], dtype=np.float64)
    true = np.array([r[1] for r in rows], dtype=np.float64)
    valid = np.array([r[2] for r in rows], dtype=bool)
    conf = detector_confusion(detected, true, valid)
    assert conf.samples == int(np.sum(valid & np.isfinite(true)))
    for ratio in (conf.precision, conf.recall):
        assert ratio is None or 0.0 <= ratio <= 1.0


def test_align_nearest_respects_tolerance() -> None:
    src_t = np.array([0.0, 0.02, 0.04, 0.06, 0.5])
    src_v = np.array([0.0, 1.0, 2.0, 3.0, 4.0])
    tol = truth_tolerance_s(src_t)
    assert tol == pytest.approx(0.03)
    out = align_nearest(np.array([0.011, 0.029, 0.3, 0.49, 0.7]), src_t, src_v, tol)
    assert out[0] == 1.0 and out[1] == 1.0 and out[3] == 4.0
    assert np.isnan(out[2]) and np.isnan(out[4])


def test_detector_confusions_from_truth_samples_at_another_rate() -> None:
    rng = np.random.default_rng(4)
    t_est = np.round(np.arange(0.0, 20.0, 0.1), 6)
    t_true = np.round(np.arange(0.0, 20.0, 0.02), 6)
    true_state = (np.sin(t_true) > 0.3).astype(float)
    detected = (np.sin(t_est) > 0.3) & (rng.random(t_est.size) > 0.2)
    detected[:10] = True  # false alarms before truth says coasting (sin < 0.3 there)
    ids = np.where(t_est < 15.0, "9", "")
    estimates = pd.DataFrame(
        {"t_s": t_est, "target_id": ids, "coasting": detected.astype(int), "full_power": 0}
    )
    truth = pd.DataFrame(
        {"t_s": t_true, "target_id": "9", "target_coasting": true_state, "target_full_power": 0}
    )
    conf = detector_confusions(estimates, truth)["coasting"]
    # Every estimate time is also a truth time (50 Hz ⊃ 10 Hz): count directly.
    expected_true = np.sin(t_est) > 0.3
    has = ids != ""
    assert conf.tp == int(np.sum(detected & expected_true & has))
    assert conf.fp == int(np.sum(detected & ~expected_true & has))
    assert conf.fn == int(np.sum(~detected & expected_true & has))
    assert conf.samples == int(has.sum())
    assert detector_confusions(estimates, truth)["full_power"].tp == 0


def test_detector_confusions_skip_samples_of_another_vehicle() -> None:
    t = np.arange(0.0, 10.0, 0.5)
    estimates = pd.DataFrame({"t_s": t, "target_id": "4", "coasting": 1, "full_power": 0})
    truth = pd.DataFrame(
        {"t_s": t, "target_id": np.where(t < 5.0, "4", "5"), "target_coasting": 1.0}
    )
    conf = detector_confusions(estimates, truth)["coasting"]
    assert conf.tp == int(np.sum(t < 5.0)) and conf.samples == int(np.sum(t < 5.0))
    assert "full_power" not in detector_confusions(estimates, truth)


def test_detector_confusions_prefer_own_truth_columns() -> None:
    t = np.arange(6.0)
    estimates = pd.DataFrame(
        {
            "t_s": t,
            "target_id": "own",
            "coasting": [1, 1, 0, 0, 1, 0],
            "full_power": [0, 0, 0, 1, 0, 0],
            "true_coasting": [1, 0, 0, 0, 1, 1],
            "true_full_power": [0, 0, 0, 1, 1, 0],
        }
    )
    result = detector_confusions(estimates, None)
    assert (result["coasting"].tp, result["coasting"].fp, result["coasting"].fn) == (2, 1, 1)
    assert (result["full_power"].tp, result["full_power"].fn) == (1, 1)
    assert detector_confusions(estimates.drop(columns=["true_coasting", "true_full_power"])) == {}


def test_summary_metrics_by_hand() -> None:
    targets = parse_targets(
        [
            _target(),
            _target(target_id="8", mass_kg=20000.0, max_power_w=None),
            _target(target_id="9", mass_kg=None, coasting_intervals=[]),
        ]
    )
    truth = {"*": TargetTruth(mass_kg=25000.0, max_power_w=300000.0)}
    conf = {"coasting": Confusion(tp=3, fp=1, fn=2, tn=10)}
    m = summary_metrics(target_errors(targets, truth), interval_errors(targets, truth), conf)
    assert m["mass_error_pct_mae"] == pytest.approx((20.0 + 20.0) / 2)
    assert m["mass_error_pct_mean"] == pytest.approx(0.0)
    assert m["mass_error_pct_max_abs"] == pytest.approx(20.0)
    power_err = 100 * (333333 - 300000) / 300000
    assert m["max_power_error_pct_mae"] == pytest.approx(2 * power_err / 2)
    assert m["critical_grade_error_pp_mae"] == pytest.approx(0.5)
    assert m["targets_total"] == 3 and m["targets_mass_estimated"] == 2
    assert m["intervals_total"] == 4 and m["intervals_accepted"] == 2
    assert m["interval_mass_error_pct_mae"] == pytest.approx(8.0)
    assert m["coasting_precision"] == pytest.approx(0.75)
    assert m["coasting_recall"] == pytest.approx(0.6)
    assert m["full_power_precision"] is None and m["full_power_tp"] is None


def test_summary_metrics_keys_do_not_depend_on_the_data() -> None:
    empty = summary_metrics([], [], {})
    targets = parse_targets([_target()])
    full = summary_metrics(
        target_errors(targets, {}),
        interval_errors(targets, {}),
        {"coasting": Confusion(tp=1, fp=0, fn=0)},
    )
    assert set(empty) == set(full)
    assert empty["mass_error_pct_mae"] is None and empty["targets_total"] == 0


def test_detector_confusions_of_the_own_vehicle_use_ego_truth() -> None:
    t = np.arange(0.0, 4.0, 0.5)
    estimates = pd.DataFrame({"t_s": t, "target_id": "own", "coasting": 1, "full_power": 0})
    truth = pd.DataFrame(
        {
            "t_s": t,
            "target_id": "17",  # the vehicle ahead: irrelevant to the own vehicle's truth
            "target_coasting": 0.0,
            "ego_coasting": np.where(t < 2.0, 1.0, 0.0),
        }
    )
    own = detector_confusions(estimates, truth, own=True)["coasting"]
    assert (own.tp, own.fp, own.samples) == (4, 4, 8)
    ahead = detector_confusions(estimates, truth)["coasting"]
    assert ahead.samples == 0  # ids "own" vs "17" never match: the truth is another vehicle
