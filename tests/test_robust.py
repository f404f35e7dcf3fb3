"""The robust method (--method vahead): each behaviour pinned on a constructed drive."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from synth import SynthTruck, make_frame
from vahead_cli.estimation.methods import get_estimator
from vahead_cli.estimation.pipeline import analyze_frame
from vahead_cli.estimation.types import AnalysisSettings, RobustSettings, TrackResult
from vahead_cli.frame import DriveFrame

ROBUST = get_estimator("vahead")
# The synthetic world of tests/synth.py uses the thesis's ρ = 1.125 and C_dA = 7 m²: give the
# prior the same values so mass errors here measure the method, not the prior.
SETTINGS = replace(AnalysisSettings(), robust=replace(AnalysisSettings().robust, rho_kg_m3=1.125))
# Set speed 76 km/h: coasts stay below the 88 km/h overspeed retarder of the synthetic driver.
BASE = SynthTruck(inertia=0.03, set_speed_mps=76 / 3.6)
#: Gravity of the method's nominal vehicle [m/s²].
G = AnalysisSettings().vehicle.g_mps2


def _robust(frame: DriveFrame) -> TrackResult:
    return analyze_frame(frame, SETTINGS, estimator=ROBUST).tracks[0]


def _c_air_true(truck: SynthTruck) -> float:
    return 1.125 * 7.0 / (2 * truck.mass_kg)


def _spliced(downhill: str, window: tuple[float, float]) -> tuple[DriveFrame, np.ndarray]:
    """A coasting drive whose descents inside ``window`` are driven with ``downhill``."""
    coast, coast_truth = make_frame(BASE, duration_s=1800.0)
    other, other_truth = make_frame(replace(BASE, downhill=downhill), duration_s=1800.0)
    t = coast.t_s
    inside = (t >= window[0]) & (t < window[1])
    data = coast.data.copy()
    for col in ("ego_speed_mps", "target_range_m", "target_range_rate_mps", "road_grade_pct"):
        data.loc[inside, col] = other.data.loc[inside, col].to_numpy()
    state = np.where(inside, other_truth["state"], coast_truth["state"])
    return DriveFrame(data=data, meta=coast.meta), state


@pytest.mark.parametrize("window", [(0.0, 900.0), (900.0, 1800.0)])
def test_speed_holding_on_descents_is_rejected(window: tuple[float, float]) -> None:
    """A retarder or throttle holding the set speed on half the descents (early or late).

    The thesis median cannot tell them apart when they come first; the hold test can (a held
    speed has no trend and no vote): no held sample is accepted, and C_air is the truck's
    within 5 %.
    """
    frame, state = _spliced("hold", window)
    res = _robust(frame)
    accepted = res.samples["coasting"] > 0
    assert accepted.sum() > 200
    assert not np.any(state[accepted] == 3)
    # The few cruise samples are the ends of accepted coasts: κ̂ needs about one filter time
    # constant (≈ 3 s) to leave its gates after the synthetic driver resumes cruising.
    assert np.mean(state[accepted] == 1) > 0.95
    assert res.summary["c_air"] == pytest.approx(_c_air_true(BASE), rel=0.05)


def test_speed_holding_alone_gives_no_estimate() -> None:
    """A truck that never coasts (holds its speed on every descent): nothing is made up."""
    frame, _ = make_frame(replace(BASE, downhill="hold"), duration_s=1200.0)
    res = _robust(frame)
    assert np.all(np.isnan(res.samples["mass_kg"]))
    assert res.summary["c_air"] is None and res.summary["mass_kg_interval"] is None


def test_thesis_method_accepts_the_early_speed_holding() -> None:
    """The contrast: the thesis median locks onto early braking-held descents."""
    frame, state = _spliced("hold", (0.0, 900.0))
    res = analyze_frame(frame, SETTINGS).tracks[0]
    accepted = res.samples["coasting"] > 0
    assert np.mean(state[accepted] == 1) < 0.9


@pytest.mark.parametrize("drag_n", [600.0, 1200.0])
def test_in_gear_coasting_does_not_bias_c_air(drag_n: float) -> None:
    """Engine drag adds a near-constant force: the effective c_r takes it, not C_air — the
    in-gear and the freewheel drive both give the true C_air within 5 %."""
    free = _robust(make_frame(BASE, duration_s=1800.0)[0])
    geared = _robust(make_frame(replace(BASE, coast_drag_n=drag_n), duration_s=1800.0)[0])
    assert free.summary["c_air"] == pytest.approx(_c_air_true(BASE), rel=0.05)
    assert geared.summary["c_air"] == pytest.approx(_c_air_true(BASE), rel=0.05)
    assert geared.summary["c_r"] > free.summary["c_r"] + 0.5 * drag_n / (BASE.mass_kg * 9.82)
    # The thesis method puts the drag into κ: its mass is far too low.
    thesis = analyze_frame(make_frame(replace(BASE, coast_drag_n=drag_n))[0], SETTINGS)
    assert thesis.tracks[0].final("mass_kg") < 0.85 * BASE.mass_kg


def test_no_trap_at_31_t() -> None:
    """Trucks of 29–33 t: the estimate follows the truth, with no jump at 31 t (the thesis's
    c_r switch moves κ by ≈ 4e-5 1/m there, a 20 % step in mass)."""
    masses = [29_000.0, 30_500.0, 31_500.0, 33_000.0]
    est = []
    for m in masses:
        truck = replace(BASE, mass_kg=m, max_force_n=15_000.0)
        est.append(_robust(make_frame(truck, duration_s=1800.0)[0]).final("mass_kg"))
    ratio = np.array(est) / np.array(masses)
    assert np.all(np.diff(est) > 0)
    assert np.all(np.abs(ratio - 1) < 0.05)
    # Across 31 t the ratio moves no more than between its neighbours on either side.
    steps = np.abs(np.diff(ratio))
    assert steps[1] <= max(steps[0], steps[2]) + 0.01


def test_critical_grade_needs_no_cda_prior() -> None:
    """The critical grade depends on the lumped values only: a C_dA prior off by 30 % moves
    mass and power by 30 % and leaves the critical grade where it was — and right."""
    power_w = 250_000.0
    truck = replace(BASE, full_load_power_w=power_w, max_force_n=40_000.0)
    frame, _ = make_frame(truck, duration_s=1800.0)
    nominal = _robust(frame)
    off = analyze_frame(
        frame, replace(SETTINGS, vehicle=replace(SETTINGS.vehicle, cd=0.91)), estimator=ROBUST
    ).tracks[0]
    assert off.final("mass_kg") == pytest.approx(1.3 * nominal.final("mass_kg"), rel=1e-6)
    assert off.final("critical_grade_pct_estimated") == pytest.approx(
        nominal.final("critical_grade_pct_estimated"), abs=1e-9
    )
    v, m = 80 / 3.6, truck.mass_kg
    true_cg = 100 * (power_w / (v * m * 9.82) - 1.125 * 7 * v**2 / (2 * m * 9.82) - truck.cr)
    assert nominal.final("critical_grade_pct_estimated") == pytest.approx(true_cg, abs=0.3)
    assert nominal.final("max_power_w") == pytest.approx(power_w, rel=0.15)


def test_results_carry_the_robust_keys(tmp_path: Path) -> None:
    from vahead_cli.runfolder.results import write_run

    frame, _ = make_frame(BASE, duration_s=1200.0, noise=True)
    res = analyze_frame(frame, SETTINGS, estimator=ROBUST)
    doc = write_run(tmp_path, res, method="robust").document.to_json()
    tgt = json.loads((tmp_path / "results.json").read_text())["targets"][0]
    assert doc["method"] == "robust" and tgt["method"] == "robust"
    for key in ("c_air", "c_r", "force_per_mass_max_mps2", "mass_kg_interval",
                "max_power_w_interval", "trusted_from_s"):  # fmt: skip
        assert key in tgt
    lo, hi = tgt["mass_kg_interval"]
    assert lo < tgt["mass_kg"] < hi


def test_intervals_cover_the_truth_on_simulated_drives_at_the_stated_rate(tmp_path: Path) -> None:
    """On independent simulated drives (scripts/accuracy.py's generator, six of them, 25 min)
    the mass and power intervals cover the truth in at least 70 % of the estimated truck
    segments — the rate docs/accuracy.md states (measured 77–92 %)."""
    import sys

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))
    import accuracy

    rows = []
    for sc in accuracy.scenarios(10, seed=7)[:6]:
        rows += accuracy.evaluate(tmp_path, replace(sc, duration_s=1500.0), 3)
    robust = [r for r in rows if r["method"] == "robust"]
    mass = [r["mass_kg_cov90"] for r in robust if r["mass_kg_cov90"] is not None]
    power = [r["max_power_w_cov90"] for r in robust if r["max_power_w_cov90"] is not None]
    assert len(mass) >= 8 and len(power) >= 8
    assert np.mean(mass) >= 0.7
    assert np.mean(power) >= 0.7


def test_information_study_hands_the_method_exactly_the_truth() -> None:
    """scripts/accuracy.py --given: each given replaces one unknown with the simulated truth
    and leaves the rest of the drive and the settings alone."""
    import sys

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))
    import accuracy

    base, settings = accuracy.scenarios(10)[3], AnalysisSettings()
    assert accuracy.given_variant(base, settings, set()) == (base, settings)
    sc, given = accuracy.given_variant(base, settings, set(accuracy.STUDY_GIVENS))
    tgt, env = base.target, base.environment
    assert sc.environment.wind_mean_mps == sc.environment.wind_gust_mps == 0.0
    assert sc.target.coast_mode == "freewheel" and base.target.coast_mode == "in_gear"
    assert replace(sc.target, coast_mode=tgt.coast_mode) == tgt
    cr_80 = tgt.cr0 * (1 + tgt.cr_speed_slope_spm * 80 / 3.6)
    assert given.robust.cr_prior == pytest.approx(cr_80) and 0.005 <= cr_80 <= 0.009
    assert given.robust.cr_prior_sd == settings.robust.known_cr_prior_sd
    assert given.vehicle.drag_area_m2 == pytest.approx(tgt.cd * tgt.front_area_m2)
    rho = env.pressure_pa / (287.05 * (env.temperature_c + 273.15))
    assert given.robust.rho_kg_m3 == pytest.approx(rho) and 1.15 <= rho <= 1.30
    assert given.estimator == settings.estimator and given.coasting == settings.coasting


def _envelope_by_every_point(
    p: np.ndarray, enabled: np.ndarray, lost: np.ndarray, start: int, stop: int
) -> tuple[np.ndarray, np.ndarray]:
    """The envelope evaluated afresh at every point: what the incremental form must equal."""
    from vahead_cli.estimation.robust import _full_power_weights, sustained_power

    rs, dt = RobustSettings(), 0.05
    out = np.full(stop - start, np.nan)
    min_run = int(np.ceil(rs.full_power_min_duration_s / dt))
    held = sustained_power(p, enabled, min_run)
    weights = np.zeros(p.size)
    step = max(round(1.0 / dt), 1)
    for s_idx in np.unique(np.append(np.arange(start, stop, step), stop - 1)):
        w, value = _full_power_weights(p, (enabled, lost), held, s_idx + 1, min_run, rs, G)
        out[s_idx - start :] = value
        weights = w
    return out, weights


def _envelope(
    p: np.ndarray, enabled: np.ndarray, lost: np.ndarray | None = None, start: int = 0
) -> tuple[np.ndarray, np.ndarray]:
    """The robust method's envelope over all of ``p`` (20 Hz, every climb lost speed unless
    ``lost`` says otherwise)."""
    from vahead_cli.estimation.robust import _envelope_power

    lost = np.ones(p.size, dtype=bool) if lost is None else lost
    return _envelope_power(p, enabled, lost, (start, p.size), RobustSettings(), 0.05, G)


@settings(max_examples=150, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    n=st.integers(2, 600),
    start_share=st.floats(0.0, 0.9),
    enabled_share=st.floats(0.0, 1.0),
)
# Found by hypothesis: a run of enabled samples ended between two evaluations, without a new
# record or a sample near one, and the incremental form kept the earlier NaN.
@example(seed=600, n=597, start_share=0.0, enabled_share=0.9375)
# Found by hypothesis in a fresh clone: the climb with the highest sustained p had not lost
# speed (no plateau), so a threshold from it missed samples that changed the plateaus that did
# count (P/m 10.37 kept where 9.97 was due, and a NaN kept).
@example(seed=1, n=550, start_share=0.0, enabled_share=1.0)
@example(seed=10408661, n=592, start_share=0.0, enabled_share=1.0)
@example(seed=85, n=599, start_share=0.0, enabled_share=1.0)
def test_envelope_power_equals_evaluating_every_point(
    seed: int, n: int, start_share: float, enabled_share: float
) -> None:
    from vahead_cli.estimation.robust import speed_lost

    rng = np.random.default_rng(seed)
    # Plateaus and records: the specific power of pulls at several levels, with noise.
    p = np.repeat(rng.uniform(-2.0, 12.0, size=n // 60 + 1), 60)[:n] + rng.normal(0, 0.3, n)
    p[rng.random(n) < 0.02] = np.nan
    enabled = (rng.random(n) < enabled_share) & np.isfinite(p)
    speed = 22.0 + np.cumsum(rng.normal(0.0, 0.05, n))
    lost = speed_lost(speed, enabled, RobustSettings().full_power_min_speed_loss_mps)
    start = int(start_share * (n - 1))
    got = _envelope(p, enabled, lost, start)
    want = _envelope_by_every_point(p, enabled, lost, start, n)
    np.testing.assert_array_equal(got[0], want[0])
    np.testing.assert_array_equal(got[1], want[1])


def test_envelope_power_follows_each_new_record() -> None:
    """Two pulls, the second stronger: P/m is the first pull's level until the second one has
    lasted the minimum run, then the second's — as evaluating every point gives."""
    p = np.concatenate(
        [np.full(200, 2.0), np.full(100, 8.0), np.full(200, 3.0), np.full(100, 10.0)]
    )
    enabled = np.ones(p.size, dtype=bool)
    lost = np.ones(p.size, dtype=bool)
    got, weights = _envelope(p, enabled)
    want, want_weights = _envelope_by_every_point(p, enabled, lost, 0, p.size)
    np.testing.assert_array_equal(got, want)
    np.testing.assert_array_equal(weights, want_weights)
    assert got[280] == 8.0 and got[-1] == 10.0
    assert (weights[-100:] == 1).all() and not weights[:500].any()


def test_climbs_at_full_power_average_out_the_map_error() -> None:
    """Three climbs at full power (8 W/kg at 80 km/h) whose map grade is off by +0.15, 0
    and −0.15 %, each adding g v b to p: P/m is their mean, not the most overstated climb's; a
    climb held below full power (cruise at 5 W/kg) and one that never lost speed do not
    count."""
    v, level = 80 / 3.6, 8.0
    climbs = [level + G * v * b for b in (0.0015, 0.0, -0.0015)] + [5.0, 9.5]
    gap = np.full(100, -1.0)
    p = np.concatenate([np.concatenate([np.full(300, c), gap]) for c in climbs])
    enabled = p > 0
    lost = enabled.copy()
    lost[-400:] = False  # the last climb held its speed: no evidence of full power
    got, weights = _envelope(p, enabled, lost)
    assert got[-1] == pytest.approx(level, rel=1e-9)
    assert (weights[:1200][enabled[:1200]] == 1).all() and not weights[1200:].any()
    # Before the later climbs, the first one's overstated value.
    assert got[350] == pytest.approx(climbs[0], rel=1e-9)


def test_a_climb_off_by_more_than_a_map_error_does_not_count() -> None:
    """A climb whose plateau lies more than ``full_power_climb_grade_pct``'s upper value
    below the best one (as critical grade at 80 km/h) has no weight; between the two values
    its weight tapers."""
    full, zero = RobustSettings().full_power_climb_grade_pct
    scale = G * 80 / 3.6 / 100
    gap = np.full(100, -1.0)
    for below_pct, weight in ((zero + 0.05, 0.0), (0.5 * (full + zero), 0.5), (full, 1.0)):
        low = 9.0 - below_pct * scale
        p = np.concatenate([np.full(300, 9.0), gap, np.full(300, low), gap])
        got, weights = _envelope(p, p > 0)
        assert weights[450] == pytest.approx(weight, abs=1e-12)
        want = (9.0 + weight * low) / (1 + weight)
        assert got[-1] == pytest.approx(want, rel=1e-12)


def test_p_per_m_noise_is_the_spread_about_each_climbs_plateau() -> None:
    """Two full-power climbs ≈ 0.23 % apart in map grade (8.0 and 8.5 W/kg) with p's noise
    σ = 0.1 W/kg: P/m is their mean, and the spread the posterior's P/m noise uses is σ —
    the climbs' difference is the map's, which the grade-bias prior carries."""
    from vahead_cli.estimation.robust import _climb_spread_w_kg

    rng = np.random.default_rng(3)
    gap = np.full(100, -1.0)
    p = np.concatenate([8.0 + rng.normal(0, 0.1, 600), gap, 8.5 + rng.normal(0, 0.1, 600)])
    enabled = p > 0
    got, weights = _envelope(p, enabled)
    assert got[-1] == pytest.approx(8.25, abs=0.02)
    assert _climb_spread_w_kg(p, weights, enabled) == pytest.approx(0.1, rel=0.15)


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    level=st.floats(2.0, 20.0),
    spike=st.floats(1.2, 50.0),
    where=st.floats(0.0, 1.0),
)
def test_one_high_sample_does_not_take_full_power_away(
    seed: int, level: float, spike: float, where: float
) -> None:
    """A pull at ``level`` W/kg with one sample ``spike`` times higher (a hold step of a slow
    radar in the acceleration): P/m is the pull's, not NaN and not the spike's."""
    rng = np.random.default_rng(seed)
    p = level + rng.normal(0.0, 0.01 * level, 400)
    p[int(where * 399)] = spike * level
    got, weights = _envelope(p, np.ones(p.size, dtype=bool))
    assert got[-1] == pytest.approx(level, rel=0.02)
    assert (weights > 0).sum() >= 390


def test_a_fit_whose_c_air_interval_reaches_zero_is_no_estimate(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Every coast of the drive fitted with C_air uncertain beyond its value: no mass, power
    or critical grade (an unbounded mass is no estimate); with the real fit, all three."""
    import vahead_cli.estimation.robust as robust

    frame, _ = make_frame(BASE, duration_s=1800.0)
    real = _robust(frame)
    assert np.isfinite(real.final("mass_kg")) and np.isfinite(real.final("max_power_w"))
    fit_road_load = robust.fit_road_load

    def vague(*args: object, **kwargs: object) -> object:
        fit = fit_road_load(*args, **kwargs)  # type: ignore[arg-type]
        if fit is None:
            return None
        covariance = fit.covariance.copy()
        covariance[0, 0] = fit.c_air_per_m**2  # sd = C_air: the 95 % interval reaches 0
        return replace(fit, covariance=covariance)

    monkeypatch.setattr(robust, "fit_road_load", vague)
    res = _robust(frame)
    for name in ("mass_kg", "max_power_w", "critical_grade_pct_estimated"):
        assert np.isnan(res.samples[name]).all(), name
    assert res.summary["c_air"] is None and res.summary["mass_kg_interval"] is None


def test_a_refit_without_full_power_keeps_the_last_p_per_m(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Only the first fit whose envelope finds full power keeps it, later fits find none:
    they keep its P/m, so the reported power is the final mass times that P/m — never an
    earlier sample's power with an earlier mass."""
    import vahead_cli.estimation.robust as robust

    envelope = robust._envelope_power
    found: list[int] = []
    calls: list[int] = []

    def first_only(p: np.ndarray, enabled: np.ndarray, lost: np.ndarray, *a: object) -> object:
        out, weights = envelope(p, enabled, lost, *a)  # type: ignore[arg-type]
        calls.append(a[0][0])  # type: ignore[index]
        if found:
            return np.full_like(out, np.nan), 0 * weights
        if weights.any():
            found.append(a[0][0])  # type: ignore[index]
        return out, weights

    monkeypatch.setattr(robust, "_envelope_power", first_only)
    frame, _ = make_frame(BASE, duration_s=1800.0)
    res = _robust(frame)
    s = res.samples
    shown = int(np.flatnonzero(np.isfinite(s["max_power_w"]))[0])
    assert shown >= robust.full_power_evidence_index(res.track, SETTINGS.robust)
    assert found and calls[-1] > found[0] and np.isfinite(s["max_power_w"][shown:]).all()
    first_mass = s["mass_kg"][found[0]]
    assert res.final("mass_kg") != pytest.approx(first_mass, rel=1e-6)  # the mass did move
    assert res.final("max_power_w") == pytest.approx(
        res.final("mass_kg") * res.summary["power_per_mass_max_w_kg"], rel=1e-12
    )


@settings(max_examples=200, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    n=st.integers(0, 300),
    min_run=st.integers(1, 50),
    enabled_share=st.floats(0.0, 1.0),
)
def test_sustained_power_is_the_least_p_of_the_last_run(
    seed: int, n: int, min_run: int, enabled_share: float
) -> None:
    """At each sample, the least p of the last ``min_run`` samples, −inf unless all enabled."""
    from vahead_cli.estimation.robust import sustained_power

    rng = np.random.default_rng(seed)
    p = rng.normal(5.0, 3.0, n)
    enabled = rng.random(n) < enabled_share
    got = sustained_power(p, enabled, min_run)
    for i in range(n):
        window = slice(max(i - min_run + 1, 0), i + 1)
        full = i + 1 >= min_run and enabled[window].all()
        assert got[i] == (p[window].min() if full else -np.inf)


def test_a_truck_that_never_reaches_full_power_has_no_power_estimate() -> None:
    """A 600 kW truck holds its set speed on every climb of the synthetic road (it needs
    ≈ 290 kW on the 5 % climbs): the highest specific power in the log is its cruise power,
    half of P/m. That is no estimate of P/m or of the critical grade — unknown, with a
    warning — while the coasts still give the mass (issue 18, gear0's −3.6 pp segment)."""
    strong = replace(BASE, full_load_power_w=600_000.0, max_force_n=60_000.0)
    frame, truth = make_frame(strong, duration_s=1800.0)
    assert not (truth["state"] == 2).any()
    res = _robust(frame)
    assert np.isfinite(res.final("mass_kg"))
    assert np.isnan(res.final("max_power_w"))
    assert np.isnan(res.final("critical_grade_pct_estimated"))
    assert res.summary["power_per_mass_max_w_kg"] is None
    assert "critical_grade_pct" not in res.summary["intervals"]
    assert "no_full_power" in [w["code"] for w in res.summary["warnings"]]


def test_full_power_evidence_starts_once_the_truck_loses_speed_on_a_climb() -> None:
    """The evidence of full power comes on the first climb the truck cannot hold: its first
    sample lies inside the simulator's first full-load stretch, and a truck that keeps its
    speed everywhere has none."""
    import vahead_cli.estimation.robust as robust
    from vahead_cli.frame.normalise import target_tracks

    frame, truth = make_frame(BASE, duration_s=1800.0)
    track = target_tracks(frame, SETTINGS.normalise)[0]
    k = robust.full_power_evidence_index(track, SETTINGS.robust)
    full = np.flatnonzero(truth["state"] == 2)
    t_evidence = track.t_s[k]
    assert truth["t_s"][full[0]] < t_evidence < truth["t_s"][full[0]] + 120.0
    assert np.interp(t_evidence, truth["t_s"], (truth["state"] == 2).astype(float)) == 1.0
    strong = replace(BASE, full_load_power_w=600_000.0, max_force_n=60_000.0)
    track = target_tracks(make_frame(strong, duration_s=1800.0)[0], SETTINGS.normalise)[0]
    assert robust.full_power_evidence_index(track, SETTINGS.robust) == track.n
