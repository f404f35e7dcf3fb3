"""The robust method's diagnostics: each warning against drives whose state is known."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from synth import SynthTruck, make_frame
from vahead_cli.estimation.ambient import OWN_SENSOR_UNAVAILABLE
from vahead_cli.estimation.diagnostics import (
    CoastEvidence,
    DiagnosticSettings,
    FitView,
    diagnose,
    prior_dominated,
    residual_speed_slope,
)
from vahead_cli.estimation.methods import get_estimator
from vahead_cli.estimation.pipeline import analyze_frame
from vahead_cli.estimation.types import AnalysisSettings, TrackResult
from vahead_cli.frame import DriveFrame

ROBUST = get_estimator("robust")
# As tests/test_robust.py: the synthetic world's ρ = 1.125 for the prior.
SETTINGS = replace(AnalysisSettings(), robust=replace(AnalysisSettings().robust, rho_kg_m3=1.125))
BASE = SynthTruck(inertia=0.03, set_speed_mps=76 / 3.6)
CODES = {"in_gear_coast", "few_coasts", "small_speed_span", "light_throttle", "prior_dominated"}
#: Written by the robust method itself (a segment without a climb it could not hold).
CODES |= {"no_full_power"}


def _codes(frame: DriveFrame, settings: AnalysisSettings = SETTINGS) -> list[str]:
    res: TrackResult = analyze_frame(frame, settings, estimator=ROBUST).tracks[0]
    return [w["code"] for w in res.summary["warnings"]]  # type: ignore[attr-defined]


def test_a_freewheel_coaster_raises_no_violated_assumption() -> None:
    codes = _codes(make_frame(BASE, duration_s=1800.0, noise=True)[0])
    assert not {"in_gear_coast", "few_coasts", "light_throttle"} & set(codes)


@pytest.mark.parametrize("drag_n", [1200.0, 1500.0])
def test_in_gear_engine_drag_raises_in_gear_coast(drag_n: float) -> None:
    """1.2–1.5 kN of engine drag on a 21 t truck (a 13 l engine in top gear) lifts the
    effective c_r by 0.006–0.007, beyond two prior σ: flagged."""
    codes = _codes(make_frame(replace(BASE, coast_drag_n=drag_n), duration_s=1800.0)[0])
    assert "in_gear_coast" in codes


def test_a_light_throttle_on_the_descents_raises_light_throttle() -> None:
    codes = _codes(make_frame(replace(BASE, downhill="throttle"), duration_s=1800.0)[0])
    assert "light_throttle" in codes


def test_a_short_coast_raises_few_coasts() -> None:
    """A drive that ends 10 s into its first coast (≈ 5 independent samples) is flagged; the
    same drive with that coast complete (48 s) is not."""
    assert "few_coasts" in _codes(make_frame(BASE, duration_s=118.0)[0])
    assert "few_coasts" not in _codes(make_frame(BASE, duration_s=400.0)[0])


def test_the_prior_dominates_with_table_7_2s_range() -> None:
    """Table 7.2's C_d·A range (×2.3 at 90 %) and ρ's alone make the mass interval of a well
    measured C_air wider than ±25 %: flagged, and the sentence names C_d·A first."""
    res = analyze_frame(make_frame(BASE, duration_s=1800.0)[0], SETTINGS, estimator=ROBUST)
    warnings = res.tracks[0].summary["warnings"]
    flagged = [w for w in warnings if w["code"] == "prior_dominated"]  # type: ignore[attr-defined]
    assert len(flagged) == 1
    assert "Known alone, each would narrow it: C_d·A" in flagged[0]["message"]


def test_prior_dominated_fires_beyond_the_trusted_width_and_names_the_largest_shares() -> None:
    """Within ±25 % of the estimate: no warning; beyond: the shares of at least 10 % are
    named, largest first, at most three; none that large: said so."""
    s = DiagnosticSettings()
    shares = {"fit": 0.12, "cda": 0.4, "rho": 0.05, "wind": 0.2, "coast_type": 0.15}
    assert prior_dominated(30e3, (23e3, 37e3), shares, 0.25, s) == []
    (warning,) = prior_dominated(30e3, (20e3, 60e3), shares, 0.25, s)
    assert warning.code == "prior_dominated"
    assert "20.0–60.0 t (-33…+100 %)" in warning.message
    named = warning.message.split("narrow it: ")[1]
    assert named.index("C_d·A") < named.index("wind") < named.index("in-gear or freewheel")
    assert "vehicle file: cr" not in named and "ρ" not in named
    (none,) = prior_dominated(30e3, (20e3, 60e3), {"cda": 0.05}, 0.25, s)
    assert "No single unknown decides it" in none.message
    assert prior_dominated(float("nan"), (20e3, 60e3), shares, 0.25, s) == []


def test_the_c_r_prior_deciding_the_split_raises_small_speed_span() -> None:
    """A C_air whose 1 σ is 40 % of it, nearly all through its correlation with c_r (ρ −0.98):
    the c_r prior alone moves it by ±64 % at 90 % — flagged; at 20 % (±32 %) not."""
    v = np.linspace(23.0, 22.0, 400)
    evidence = _evidence(v, -1e-4 * v**2 - 9.81 * 0.0075)
    settings = DiagnosticSettings()

    def view(rel_sd: float) -> FitView:
        sd_c, sd_r = rel_sd * 1e-4, 0.0015
        cov = np.diag([sd_c**2, sd_r**2, 0.015**2])
        cov[0, 1] = cov[1, 0] = -0.98 * sd_c * sd_r
        return replace(_view(1e-4, 0.0075), covariance=cov)

    flagged = diagnose(evidence, view(0.4), settings)
    assert [d.code for d in flagged] == ["small_speed_span"]
    assert "±64 %" in flagged[0].message
    assert diagnose(evidence, view(0.2), settings) == []


def _evidence(speed_mps: np.ndarray, accel_mps2: np.ndarray) -> CoastEvidence:
    return CoastEvidence(
        speed_mps=speed_mps,
        accel_mps2=accel_mps2,
        grade_pct=np.zeros_like(speed_mps),
        coast_durations_s=np.array([60.0, 60.0]),
        kappa_mean_per_m=np.array([-1e-4, -1.05e-4]),
        vote_mps=np.array([3.0, 3.0]),
        accepted=np.array([True, True]),
    )


def _view(c_air_per_m: float, cr: float) -> FitView:
    return FitView(
        c_air_per_m=c_air_per_m,
        cr=cr,
        inertia=0.0,
        covariance=np.diag([(0.05 * c_air_per_m) ** 2, 0.0015**2, 0.015**2]),
        c_air_interval_per_m=(0.9 * c_air_per_m, 1.1 * c_air_per_m),
        cr_prior=0.0075,
        cr_prior_sd=0.0015,
        g_mps2=9.81,
        noise_correlation_s=2.0,
        sample_time_s=0.05,
    )


def test_a_residual_falling_with_speed_raises_in_gear_coast() -> None:
    """Coasts from 90 to 60 km/h with a drag of 60 N per m/s (friction rising with engine
    speed) the fit does not hold: the residual slope is found and flagged; without that drag
    the same samples raise nothing."""
    rng = np.random.default_rng(3)
    v = np.linspace(25.0, 16.7, 1200)
    c_air, cr, mass = 1e-4, 0.0075, 20_000.0
    free = -c_air * v**2 - 9.81 * cr + rng.normal(0.0, 0.005, v.size)
    geared = free - 60.0 * (v - v.mean()) / mass
    view = _view(c_air, cr)
    slope, se = residual_speed_slope(_evidence(v, geared), view)
    assert slope == pytest.approx(-60.0 / mass, rel=0.1)
    assert se > 0
    settings = DiagnosticSettings()
    assert [d.code for d in diagnose(_evidence(v, geared), view, settings)] == ["in_gear_coast"]
    assert diagnose(_evidence(v, free), view, settings) == []


def test_results_json_carries_the_warnings_of_the_robust_method_only(tmp_path: Path) -> None:
    from vahead_cli.runfolder.results import read_results, write_run

    frame = make_frame(BASE, duration_s=118.0, noise=True)[0]
    write_run(tmp_path / "r", analyze_frame(frame, SETTINGS, estimator=ROBUST), method="robust")
    write_run(tmp_path / "t", analyze_frame(frame, SETTINGS), method="thesis")
    (target,) = read_results(tmp_path / "r" / "results.json").targets
    assert target.warnings is not None
    # the diagnostics' codes, and the pipeline's note that the synthetic log has no own CAN
    assert {w.code for w in target.warnings} <= CODES | {OWN_SENSOR_UNAVAILABLE}
    assert "few_coasts" in {w.code for w in target.warnings}
    assert all(w.message.endswith(".") for w in target.warnings)
    raw = json.loads((tmp_path / "t" / "results.json").read_text())
    assert "warnings" not in raw["targets"][0]
