"""The Slettengren (2006) baseline: fixed limits, lumped C_air and ψ, results.json keys."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from synth import AREA, CD, RHO, SynthTruck, make_frame
from vahead_cli.estimation.detect import coasting_situation
from vahead_cli.estimation.methods import get_estimator
from vahead_cli.estimation.pipeline import analyze_frame
from vahead_cli.estimation.slettengren import SlettengrenSettings, estimate_track_slettengren
from vahead_cli.estimation.thesis import estimate_track
from vahead_cli.estimation.types import AnalysisSettings
from vahead_cli.frame.normalise import Track
from vahead_cli.physics import HIGHWAY_SPEED_MPS, critical_grade_pct
from vahead_cli.runfolder.results import results_document

G = 9.82
#: A weak synthetic truck: on every grade above 2 % its full-load force (7 kN) is below the
#: road load at 80 km/h (≈ 7.5 kN at 2 %), so it pulls at full load wherever the baseline
#: assumes it does — the baseline's model is then exactly true.
WEAK = SynthTruck(max_force_n=7000.0)


@pytest.fixture(scope="module")
def weak_run():  # type: ignore[no-untyped-def]
    frame, truth = make_frame(WEAK, duration_s=800.0, noise=False)
    result = analyze_frame(frame.validate(), estimator=estimate_track_slettengren)
    return result.tracks[0], truth, frame


def _track(n: int, *, speed: float, accel: float, grade: float, dt: float = 0.05) -> Track:
    return Track(
        target_id="1",
        vehicle_class="truck",
        estimated=True,
        start=0,
        stop=n,
        t_s=np.arange(n) * dt,
        speed_mps=np.full(n, speed),
        accel_mps2=np.full(n, accel),
        grade_pct=np.full(n, grade),
        valid=np.ones(n, dtype=bool),
    )


def test_registry_resolves_the_baseline() -> None:
    assert get_estimator("slettengren") is estimate_track_slettengren


def test_fixed_coasting_limits_gate_each_condition() -> None:
    cfg = SlettengrenSettings()
    speed = np.array([80, 80, 80, 80, 45]) / 3.6
    accel = np.array([0.0, -0.019, -0.021, 0.0, 0.0])
    grade = np.array([-1.31, -2.0, -2.0, -1.29, -2.0])
    mask = coasting_situation(
        speed,
        accel,
        grade,
        np.ones(5, bool),
        cfg.coast_max_grade_pct,
        cfg.coast_min_accel_mps2,
        cfg.coast_min_speed_mps,
    )
    assert mask.tolist() == [True, True, False, False, False]


def test_more_than_two_seconds_is_needed() -> None:
    # 40 samples of 50 ms last exactly 2 s: not "more than 2 s"; 41 do.
    settings = AnalysisSettings()
    for n, expected in ((40, 0), (41, 1)):
        track = _track(n, speed=22.0, accel=0.0, grade=-2.0)
        res = estimate_track_slettengren(track, settings)
        assert len(res.coasting_intervals) == expected
        assert res.samples["coasting"].sum() == (n if expected else 0)


def test_c_air_is_the_least_squares_solution_of_one_coast() -> None:
    # F_w = 0 at constant speed: a + g sin α + g c_r cos α = −C_air v², so C_air follows from
    # the grade alone; with grade −2 % and c_r 0.007 (light: no mass yet) at 22 m/s:
    alpha = math.atan(-0.02)
    c_air = -(G * math.sin(alpha) + G * 0.007 * math.cos(alpha)) / 22.0**2
    res = estimate_track_slettengren(
        _track(100, speed=22.0, accel=0.0, grade=-2.0), AnalysisSettings()
    )
    assert res.summary["c_air"] == pytest.approx(c_air, rel=1e-12)
    half_rho_cda = 0.5 * RHO * CD * AREA
    assert res.final("mass_kg") == pytest.approx(half_rho_cda / c_air, rel=1e-12)
    assert res.coasting_intervals[0].accepted
    assert res.coasting_intervals[0].mass_kg == pytest.approx(half_rho_cda / c_air, rel=1e-12)


def test_mass_and_lumped_values_on_an_exact_model_drive(weak_run) -> None:  # type: ignore[no-untyped-def]
    res, truth, _ = weak_run
    assert len(res.coasting_intervals) >= 3 and len(res.full_power_intervals) >= 2
    c_air_true = RHO * CD * AREA / (2 * WEAK.mass_kg)
    assert res.summary["c_air"] == pytest.approx(c_air_true, rel=0.03)
    assert res.final("mass_kg") == pytest.approx(WEAK.mass_kg, rel=0.03)
    # ψ = F_w/m − g c_r: the truck is at full load on every uphill sample the baseline uses.
    used = res.samples["full_power"] > 0
    assert np.all(truth["state"][used] == 2)
    psi_true = WEAK.max_force_n / WEAK.mass_kg - G * WEAK.cr
    assert res.summary["force_per_mass_minus_g_cr_mps2"] == pytest.approx(psi_true, rel=0.03)
    assert res.final("max_power_w") == pytest.approx(WEAK.max_force_n * HIGHWAY_SPEED_MPS, rel=0.05)


def test_critical_grade_is_eq_5_9_and_free_of_nominal_values(weak_run) -> None:  # type: ignore[no-untyped-def]
    res, _, frame = weak_run
    veh = AnalysisSettings().vehicle
    s = res.samples
    np.testing.assert_allclose(
        s["critical_grade_pct_estimated"],
        critical_grade_pct(
            s["max_force_n"],
            s["mass_kg"],
            veh.cr_light,
            veh.g_mps2,
            veh.half_rho_cda_kg_m * HIGHWAY_SPEED_MPS**2,
        ),
        rtol=1e-9,
    )
    # Another nominal C_dA (the mass stays below the 31 t switch): the mass scales with it,
    # the critical grade does not move.
    other = replace(AnalysisSettings(), vehicle=replace(veh, cd=0.64, front_area_m2=12.0))
    res2 = analyze_frame(frame, other, estimator=estimate_track_slettengren).tracks[0]
    assert res2.final("mass_kg") == pytest.approx(res.final("mass_kg") * 7.68 / 7.0, rel=1e-9)
    assert res2.final("critical_grade_pct_estimated") == pytest.approx(
        res.final("critical_grade_pct_estimated"), abs=1e-9
    )
    # α_c = (ψ − C_air v²)/g from the summary's lumped values alone.
    psi, c_air = res.summary["force_per_mass_minus_g_cr_mps2"], res.summary["c_air"]
    lumped = 100.0 * (psi - c_air * HIGHWAY_SPEED_MPS**2) / G
    assert res.final("critical_grade_pct_estimated") == pytest.approx(float(lumped), abs=1e-9)


def test_speed_held_by_brakes_is_taken_for_coasting() -> None:
    # The baseline's known weakness (thesis 6.2.1): a truck whose retarder holds 86 km/h on a
    # −4 % descent has a = 0 > −0.02 m/s², so the fixed limits call it F_w = 0 and C_air
    # absorbs the braking force: κ = (g sin α + g c_r cos α)/v² ≈ −5.6e-4 1/m, a 7 t "truck"
    # whatever its mass. The thesis detector's κ band (−5e-4 … −5e-5) rejects the same samples.
    track = _track(2000, speed=24.0, accel=0.0, grade=-4.0)
    baseline = estimate_track_slettengren(track, AnalysisSettings())
    assert baseline.samples["coasting"].sum() == 2000
    assert baseline.final("mass_kg") < 8000.0
    thesis = estimate_track(track, AnalysisSettings())
    assert not any(c.accepted for c in thesis.coasting_intervals)
    assert np.all(np.isnan(thesis.samples["mass_kg"]))


def test_results_document_carries_the_lumped_keys(weak_run) -> None:  # type: ignore[no-untyped-def]
    result = analyze_frame(weak_run[2], estimator=get_estimator("slettengren"))
    doc = results_document(result, method="thesis", detector="slettengren").to_json()
    target = doc["targets"][0]
    assert target["method"] == "slettengren" and doc["detector"] == "slettengren"
    assert target["c_air"] == pytest.approx(result.tracks[0].summary["c_air"])
    assert target["force_per_mass_max_mps2"] == pytest.approx(
        target["force_per_mass_minus_g_cr_mps2"] + G * target["c_r"]
    )
    assert all(iv["accepted"] for iv in target["coasting_intervals"])


def test_not_estimated_track_gives_nan_and_null_keys() -> None:
    track = replace(_track(100, speed=22.0, accel=0.0, grade=-2.0), estimated=False)
    res = estimate_track_slettengren(track, AnalysisSettings())
    assert not res.coasting_intervals and np.all(np.isnan(res.samples["mass_kg"]))
    assert math.isnan(res.summary["c_air"])  # type: ignore[arg-type]
