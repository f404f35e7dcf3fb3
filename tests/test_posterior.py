"""The posterior behind the robust fit: quantiles against closed forms, widening with the
priors, determinism, the summary keys and ``trusted_from_s`` on simulated drives, and the
calibration of the 90 % intervals on a few seeded simulated drives."""

from __future__ import annotations

import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from scipy.stats import norm

from synth import SynthTruck, make_frame
from vahead_cli.estimation.methods import get_estimator
from vahead_cli.estimation.pipeline import analyze_frame
from vahead_cli.estimation.posterior import (
    FitMoments,
    PowerMoments,
    central_intervals,
    friction_force_coefficients_n,
    mass_interval_narrowing,
    posterior_draws,
)
from vahead_cli.estimation.types import AnalysisSettings, PosteriorSettings
from vahead_cli.frame import DriveFrame
from vahead_cli.physics import HIGHWAY_SPEED_MPS

G = 9.82
MASS_RANGE = (3_500.0, 80_000.0)
#: Only the C_dA prior: every other nuisance switched off.
CDA_ONLY = PosteriorSettings(
    rho_sd_kg_m3=0.0, wind_sd_mps=0.0, grade_bias_sd_pct=0.0, in_gear_probability=0.0
)


def _fit(c_air: float = 1.2e-4, cov_scale: float = 0.0) -> FitMoments:
    # data that inform c_r (sd 0.0008 below the prior's 0.0015), correlated with C_air
    sd = np.array([0.1 * c_air, 0.0008, 0.01])
    corr = np.array([[1.0, -0.8, 0.0], [-0.8, 1.0, 0.0], [0.0, 0.0, 1.0]])
    cov = cov_scale * corr * np.outer(sd, sd)
    return FitMoments(
        theta=np.array([c_air, 0.0075, 0.03]),
        covariance=cov,
        prior_precision=np.array([0.0, 0.0015**-2, 0.015**-2]),
        coast_speed_mps=21.0,
    )


def _power(p_w_kg: float = 12.0, sd: float = 0.0) -> PowerMoments:
    return PowerMoments(
        power_per_mass_w_kg=p_w_kg,
        sd_w_kg=sd,
        theta=np.array([1.2e-4, 0.0075, 0.03]),
        sensitivity=np.array([21.0**3, G * 21.0, 0.0]),
        speed_mps=21.0,
    )


def _intervals(fit: FitMoments, ps: PosteriorSettings, power: PowerMoments | None = None):
    draws = posterior_draws(fit, power, ps, G, MASS_RANGE)
    return central_intervals(draws, ("50", "90"))


def test_mass_quantiles_of_the_cda_prior_alone_are_lognormal() -> None:
    """With only the C_dA lognormal, m = ½ρC_dA/C_air: its quantiles are the lognormal's."""
    fit = _fit()
    iv = _intervals(fit, CDA_ONLY)
    median = 0.5 * CDA_ONLY.rho_kg_m3 * CDA_ONLY.cda_median_m2 / fit.theta[0]
    for level in ("50", "90"):
        z = norm.ppf(0.5 + float(level) / 200)
        expect = median * np.exp(np.array([-z, z]) * CDA_ONLY.cda_log_sd)
        assert iv["mass_kg"][level] == pytest.approx(expect, rel=0.005)
    # the power is m · P/m exactly, the C_air and critical grade do not depend on C_dA
    iv = _intervals(fit, CDA_ONLY, _power())
    assert iv["max_power_w"]["90"] == pytest.approx(12.0 * np.array(iv["mass_kg"]["90"]))
    lo, hi = iv["c_air"]["90"]
    assert lo == pytest.approx(hi) == pytest.approx(fit.theta[0])
    cg = 100 * (12.0 / (HIGHWAY_SPEED_MPS * G) - 0.0075 - 1.2e-4 * HIGHWAY_SPEED_MPS**2 / G)
    assert iv["critical_grade_pct"]["90"] == pytest.approx([cg, cg])


def test_knowing_an_unknown_removes_its_share_of_the_mass_interval() -> None:
    """With only the C_dA prior, knowing C_dA leaves a point: it holds the whole interval; with
    only C_dA and ρ (log sd 0.15 and 0.045), knowing C_dA leaves ρ's width, 1 − 0.045/√(0.15² +
    0.045²) = 71 % narrower, knowing ρ 4 %; the coast type and wind, switched off, hold none."""
    shares = mass_interval_narrowing(_fit(), CDA_ONLY, G, MASS_RANGE)
    assert shares["cda"] == pytest.approx(1.0, abs=1e-6)
    assert shares["coast_type"] == pytest.approx(0.0, abs=1e-6)
    assert "full_power" not in shares
    rho_rel = 0.045
    both = replace(CDA_ONLY, rho_sd_kg_m3=rho_rel * CDA_ONLY.rho_kg_m3)
    shares = mass_interval_narrowing(_fit(), both, G, MASS_RANGE)
    total = np.hypot(CDA_ONLY.cda_log_sd, rho_rel)
    assert shares["cda"] == pytest.approx(1 - rho_rel / total, abs=0.02)
    assert shares["rho"] == pytest.approx(1 - CDA_ONLY.cda_log_sd / total, abs=0.02)
    assert shares["wind"] == shares["coast_type"] == pytest.approx(0.0, abs=1e-6)
    # the coast-type mixture on: knowing it narrows the interval, and the shares stay in [0, 1]
    mixed = mass_interval_narrowing(_fit(), replace(both, in_gear_probability=0.5), G, MASS_RANGE)
    assert 0.05 < mixed["coast_type"] < 1.0
    assert all(0.0 <= x <= 1.0 for x in mixed.values())


def test_the_critical_grade_is_in_the_head_wind_the_estimate_carries() -> None:
    """With the own sensor's mean head wind (+3 m/s) in the estimate, the critical grade's
    interval is centred on (P/m)/(g v₈₀) − c_r − C_air (v₈₀ + 3)²/g, the point estimate's
    formula, not on the calm-air value (0.17 pp higher at C_air 1.2e-4), and the
    posterior's wind is what is left around it."""
    fit, ps = _fit(), replace(CDA_ONLY, wind_sd_mps=0.5)
    v80 = HIGHWAY_SPEED_MPS
    calm = _intervals(fit, ps, _power())["critical_grade_pct"]
    windy_power = replace(_power(), highway_air_speed_mps=v80 + 3.0)
    windy = _intervals(fit, ps, windy_power)["critical_grade_pct"]
    base = 100 * (12.0 / (v80 * G) - 0.0075)
    expect = base - 100 * 1.2e-4 * (v80 + 3.0) ** 2 / G
    assert np.mean(windy["50"]) == pytest.approx(expect, abs=0.005)
    assert np.mean(calm["50"]) == pytest.approx(base - 100 * 1.2e-4 * v80**2 / G, abs=0.005)
    assert np.mean(calm["50"]) - np.mean(windy["50"]) == pytest.approx(0.174, abs=0.01)


def test_in_gear_friction_lowers_the_true_c_air_by_its_share() -> None:
    """Every coast in gear (no other nuisance, no c_r leak): the true C_air is the fitted one
    minus the friction's v² share F1/(2 v̄ m), solved for m."""
    ps = replace(CDA_ONLY, cda_log_sd=0.0, in_gear_probability=1.0, friction_scale_range=(1, 1))
    fit = replace(_fit(), prior_precision=np.zeros(3))
    f0, f1 = friction_force_coefficients_n(ps)
    assert 1_000 < f0 + f1 * HIGHWAY_SPEED_MPS < 1_300  # ≈ 1.15 kN at 80 km/h (issue 18)
    half = 0.5 * ps.rho_kg_m3 * ps.cda_median_m2
    c_true = fit.theta[0] / (1 + f1 / (2 * fit.coast_speed_mps * half))
    draws = posterior_draws(fit, None, ps, G, MASS_RANGE)
    assert np.allclose(draws["c_air"], c_true)


@pytest.mark.parametrize(
    "field, small, large, quantity",
    [("cda_log_sd", 0.05, 0.25, "mass_kg"), ("wind_sd_mps", 0.5, 3.0, "c_air"),
     ("grade_bias_sd_pct", 0.05, 0.4, "c_r"), ("rho_sd_kg_m3", 0.01, 0.1, "mass_kg"),
     ("fit_covariance_scale", 0.5, 4.0, "c_air")],
)  # fmt: skip
def test_intervals_widen_with_the_prior_spread(
    field: str, small: float, large: float, quantity: str
) -> None:
    fit = _fit(cov_scale=1.0)
    widths = []
    for value in (small, large):
        iv = _intervals(fit, replace(PosteriorSettings(), **{field: value}))
        widths.append([np.diff(iv[quantity][level])[0] for level in ("50", "90")])
    assert widths[1][0] > widths[0][0] and widths[1][1] > widths[0][1]
    assert all(w > 0 for w in widths[0])


def test_the_posterior_is_deterministic_and_continuous() -> None:
    fit, ps = _fit(cov_scale=1.0), PosteriorSettings()
    a = _intervals(fit, ps, _power(sd=0.5))
    b = _intervals(fit, ps, _power(sd=0.5))
    assert a == b
    nudged = _intervals(replace(fit, theta=fit.theta * (1 + 1e-6)), ps, _power(sd=0.5))
    for quantity, levels in a.items():
        for level, (lo, hi) in levels.items():
            n_lo, n_hi = nudged[quantity][level]
            assert n_lo == pytest.approx(lo, rel=1e-4, abs=1e-6)
            assert n_hi == pytest.approx(hi, rel=1e-4, abs=1e-6)


def test_a_map_grade_bias_enters_the_critical_grade_once() -> None:
    """Only the grade-bias prior, and coasts that determine c_r (no prior leak): a bias b
    lowers the fitted c_r by b, which raises the envelope's p by g v b, and the map's
    overstated grade lowers it by g v b — P/m does not depend on b, and the critical grade
    (P/m)/(g v₈₀) − c_r − C_air v₈₀²/g moves by b once: its quantiles are ± z σ_b."""
    ps = replace(CDA_ONLY, cda_log_sd=0.0, grade_bias_sd_pct=0.15)
    fit = replace(_fit(), prior_precision=np.zeros(3))
    draws = posterior_draws(fit, _power(), ps, G, MASS_RANGE)
    assert np.allclose(draws["max_power_w"] / draws["mass_kg"], 12.0)
    cg = 100 * (12.0 / (HIGHWAY_SPEED_MPS * G) - 0.0075 - 1.2e-4 * HIGHWAY_SPEED_MPS**2 / G)
    iv = central_intervals(draws, ("50", "90"))["critical_grade_pct"]
    for level in ("50", "90"):
        z = norm.ppf(0.5 + float(level) / 200)
        assert iv[level] == pytest.approx([cg - z * 0.15, cg + z * 0.15], abs=0.003)


def test_a_map_offset_moves_the_estimated_critical_grade_by_the_offset() -> None:
    """The simulated drive of tests/synth.py with its map grade off by b = ±0.2 % everywhere:
    the robust method's c_r absorbs −b, P/m stays (to 0.1 %), and the critical grade and both
    ends of its intervals move by b — the estimate carries the bias once, as the posterior
    above assumes (the truth's critical grade does not move)."""
    truck = SynthTruck(inertia=0.03, set_speed_mps=76 / 3.6)
    frame, _ = make_frame(truck, duration_s=1800.0)
    settings = AnalysisSettings()
    results = {}
    for bias_pct in (0.0, 0.2, -0.2):
        data = frame.data.copy()
        data["road_grade_pct"] = data["road_grade_pct"] + bias_pct
        shifted = DriveFrame(data=data, meta=frame.meta)
        track = analyze_frame(shifted, settings, estimator=get_estimator("robust")).tracks[0]
        results[bias_pct] = track
    base = results[0.0]
    for bias_pct in (0.2, -0.2):
        res = results[bias_pct]
        moved = res.final("critical_grade_pct_estimated") - base.final(
            "critical_grade_pct_estimated"
        )
        assert moved == pytest.approx(bias_pct, abs=0.01)
        assert res.summary["c_r"] - base.summary["c_r"] == pytest.approx(-bias_pct / 100, abs=2e-4)
        p_m, p_m0 = res.summary["power_per_mass_max_w_kg"], base.summary["power_per_mass_max_w_kg"]
        assert p_m == pytest.approx(p_m0, rel=1e-3)
        for level in ("50", "90"):
            got = res.summary["intervals"]["critical_grade_pct"][level]
            want = base.summary["intervals"]["critical_grade_pct"][level]
            assert np.array(got) - np.array(want) == pytest.approx([bias_pct] * 2, abs=0.01)


def _robust_summary(settings: AnalysisSettings) -> tuple[dict[str, object], float]:
    truck = SynthTruck(inertia=0.03, set_speed_mps=76 / 3.6)
    frame, _ = make_frame(truck, duration_s=1200.0, noise=True)
    res = analyze_frame(frame, settings, estimator=get_estimator("robust")).tracks[0]
    return res.summary, res.time_to_first_s("mass_kg")


def test_summary_intervals_and_trusted_from_s_on_a_simulated_drive() -> None:
    """The summary's ``intervals`` (50 % inside 90 %, 90 % = ``mass_kg_interval``); with the
    synthetic world's exact map, still air, freewheel coasts, C_dA and ρ known and a quarter of
    the fit's variance, the 90 % mass interval gets within ±25 %: trusted_from_s is a time
    after the first mass; with a wide C_dA prior never."""
    base = AnalysisSettings()
    known = replace(
        base.posterior,
        rho_kg_m3=1.125,
        rho_sd_kg_m3=0.02,
        cda_median_m2=7.0,
        cda_log_sd=0.05,
        wind_sd_mps=0.0,
        grade_bias_sd_pct=0.0,
        in_gear_probability=0.0,
        fit_covariance_scale=0.25,
    )
    robust = replace(base.robust, rho_kg_m3=1.125)
    summary, first_mass_s = _robust_summary(replace(base, robust=robust, posterior=known))
    intervals = summary["intervals"]
    assert isinstance(intervals, dict)
    for quantity in ("mass_kg", "max_power_w", "c_air", "c_r", "critical_grade_pct"):
        (lo50, hi50), (lo90, hi90) = intervals[quantity]["50"], intervals[quantity]["90"]
        assert lo90 < lo50 < hi50 < hi90
    assert summary["mass_kg_interval"] == intervals["mass_kg"]["90"]
    assert summary["max_power_w_interval"] == intervals["max_power_w"]["90"]
    lo, hi = intervals["mass_kg"]["90"]
    assert lo < 20_000 < hi  # the synthetic truck's mass
    trusted = summary["trusted_from_s"]
    assert isinstance(trusted, float) and first_mass_s <= trusted < 1200.0
    wide = replace(known, cda_log_sd=0.4)
    summary, _ = _robust_summary(replace(base, robust=robust, posterior=wide))
    assert summary["trusted_from_s"] is None


def test_90_percent_intervals_cover_the_truth_on_seeded_simulated_drives(tmp_path: Path) -> None:
    """Four independent simulated drives (scripts/accuracy.py's generator, 25 min, seed 5):
    the 90 % mass, C_air and critical-grade intervals hold the truth on 75–100 % of the truck
    segments, and they are informative: median 90 % mass half-width below 60 % (Table 7.2's
    C_d·A and ρ ranges as hard bounds give at least 65 % even with an exact C_air)."""
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))
    import accuracy

    rows = []
    for sc in accuracy.scenarios(10, seed=11)[:4]:
        rows += accuracy.evaluate(tmp_path, replace(sc, duration_s=1500.0), 5)
    robust = [r for r in rows if r["method"] == "robust"]
    for key in ("mass_kg", "c_air", "critical_grade_pct"):
        hits = [r[f"{key}_cov90"] for r in robust if r[f"{key}_cov90"] is not None]
        assert len(hits) >= 6, key
        assert 0.75 <= np.mean(hits) <= 1.0, key
    widths = [r["mass_halfwidth90_pct"] for r in robust if np.isfinite(r["mass_halfwidth90_pct"])]
    assert np.median(widths) < 60.0
