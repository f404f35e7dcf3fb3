"""The simulator's drivers, engines and weather of issues 18 and 22, against known states.

ACC-following targets, the downhill speed controller, in-gear coasting with an absolute
friction map, head and tail wind, a weather front and the map bias along the road; every
drive seeded.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np
import pytest

from vahead_cli.errors import ScenarioError
from vahead_cli.simulate import (
    MODES,
    DriverParams,
    Environment,
    RouteSpec,
    Scenario,
    SensorParams,
    SimulatedDrive,
    Traffic,
    VehicleParams,
    builtin_scenario,
    scenario_from_dict,
    simulate,
    truth_dict,
)
from vahead_cli.simulate.sensors import map_error_pct
from vahead_cli.simulate.truth import uses_extended_conditions
from vahead_cli.simulate.vehicle import FRICTION_13L_NM, air_density_kg_m3

MODE = np.asarray(MODES)
#: Calm air: no gusts, so forces follow the mean wind exactly.
CALM = Environment(wind_gust_mps=0.0)


def _scenario(route: RouteSpec, duration_s: float, **parts: Any) -> Scenario:
    """A target-only study drive (no cut-ins, no slower traffic) with ``parts`` replaced."""
    base = Scenario(
        name="study",
        duration_s=duration_s,
        route=route,
        environment=CALM,
        traffic=Traffic(cut_ins=0),
        target=VehicleParams(mass_kg=40000.0),
    )
    return dataclasses.replace(base, **parts)


# ------------------------------------------------------------------------ ACC following


@pytest.fixture(scope="module")
def following() -> SimulatedDrive:
    scenario = _scenario(
        RouteSpec(name="flat"),
        900.0,
        traffic=Traffic(cut_ins=0, target_leader=True, leader_speed_sd_mps=1.5),
        target=VehicleParams(mass_kg=30000.0, coast_mode="in_gear"),
        # set speed above the leader's fastest: the ACC, not the cruise, sets the speed
        target_driver=DriverParams(time_gap_s=1.8, set_speed_mps=95.0 / 3.6),
    )
    return simulate(scenario, seed=4)


def test_acc_target_keeps_its_time_gap(following: SimulatedDrive) -> None:
    leader = following.leader
    assert leader is not None
    target = following.target
    settled = slice(round(60 / following.dt_s), None)  # after closing the initial gap
    gap_m = np.asarray(leader.rear_m) - target.position_m
    time_gap_s = (gap_m - DriverParams().standstill_gap_m) / target.speed_mps
    assert np.all(gap_m > 0)
    assert np.median(time_gap_s[settled]) == pytest.approx(1.8, abs=0.2)
    assert np.percentile(time_gap_s[settled], 2) > 1.2
    assert np.percentile(time_gap_s[settled], 98) < 2.6
    # the leader really slows and speeds up (±1.5 m/s), and the target follows it
    speed = np.asarray(leader.speed_mps)
    assert np.std(speed) > 0.8
    assert np.corrcoef(speed[settled], target.speed_mps[settled])[0, 1] > 0.9


def test_acc_target_modulates_coasts_and_retards(following: SimulatedDrive) -> None:
    target = following.target
    modes = MODE[target.mode]
    assert (modes == "cruise").mean() > 0.5
    assert (modes == "coast_in_gear").mean() > 0.02
    assert (modes == "aux_brake").mean() > 0.01
    # light load: the engine's torque while cruising is mostly far from full load
    cruising = modes == "cruise"
    load = target.engine_torque_nm[cruising] / VehicleParams().plateau_torque_nm
    assert np.median(load) < 0.5
    # the retarder engages when closing in on the leader, not when falling back
    leader = following.leader
    assert leader is not None
    closing = np.asarray(leader.speed_mps) - target.speed_mps
    assert np.median(closing[modes == "aux_brake"]) < -0.3


# -------------------------------------------------------------------- downhill control


def _descent(ki_per_s2: float) -> SimulatedDrive:
    route = RouteSpec(name=None, segments=((1500.0, 0.0), (6000.0, -4.0), (1500.0, 0.0)))
    # no cruise overspeed brake before the downhill controller's set speed
    driver = DriverParams(
        dsc_offset_mps=5.0 / 3.6, dsc_ki_per_s2=ki_per_s2, acc_brake_margin_mps=3.0
    )
    return simulate(_scenario(route, 400.0, target_driver=driver), seed=1)


def test_downhill_controller_holds_its_set_speed() -> None:
    pi, p_only = _descent(0.05), _descent(0.0)
    brake_set_mps = DriverParams().set_speed_mps + 5.0 / 3.6
    for drive in (pi, p_only):
        assert drive.target.grade_pct.min() < -3.9
    steep = pi.target.grade_pct < -3.95
    held = steep & (MODE[pi.target.mode] == "aux_brake")
    late = np.flatnonzero(held)[len(np.flatnonzero(held)) // 3 :]  # settled
    assert len(late) > 1000
    assert np.max(np.abs(pi.target.speed_mps[late] - brake_set_mps)) < 0.1
    # the proportional controller alone settles above its set speed
    steep = p_only.target.grade_pct < -3.95
    over = p_only.target.speed_mps[steep] - brake_set_mps
    assert np.max(over) > 0.3


# ------------------------------------------------------------------- engine friction


def _friction_nm(rpm: np.ndarray) -> np.ndarray:
    c0, c1, c2 = FRICTION_13L_NM
    n_k = rpm / 1000.0
    return c0 + c1 * n_k + c2 * n_k**2


def test_friction_map_of_a_13_litre_engine() -> None:
    rpm = np.array([600.0, 1900.0])
    np.testing.assert_allclose(_friction_nm(rpm), [120.0, 300.0], rtol=0.005)


def test_in_gear_coast_decelerates_by_the_friction_force() -> None:
    route = RouteSpec(name=None, segments=((2000.0, 0.0), (3000.0, -2.0), (2000.0, 0.0)))
    vehicle = VehicleParams(mass_kg=40000.0, friction_map_nm=FRICTION_13L_NM)
    traces = {}
    for mode in ("freewheel", "in_gear"):
        target = dataclasses.replace(vehicle, coast_mode=mode)
        traces[mode] = simulate(_scenario(route, 300.0, target=target), seed=2).target
    free, in_gear = traces["freewheel"], traces["in_gear"]
    free_coast = (MODE[free.mode] == "coast_freewheel") & (np.abs(free.grade_pct + 2.0) < 0.01)
    gear_coast = (MODE[in_gear.mode] == "coast_in_gear") & (np.abs(in_gear.grade_pct + 2.0) < 0.01)
    gear_coast &= in_gear.gear == len(vehicle.gear_ratios)
    assert free_coast.sum() > 100 and gear_coast.sum() > 100
    # same road, same speed: the only difference of the balance is the engine's drag
    order = np.argsort(free.speed_mps[free_coast])
    speed = in_gear.speed_mps[gear_coast]
    inside = (speed > free.speed_mps[free_coast].min()) & (speed < free.speed_mps[free_coast].max())
    assert inside.sum() > 50
    v = speed[inside]
    # m_eff·a + m g sin α: what is left of the balance without the grade (identical roads,
    # but not at identical points of the vertical curves)
    free_force = free.accel_mps2 * free.effective_mass_kg + free.grade_force_n
    force_free = np.interp(v, free.speed_mps[free_coast][order], free_force[free_coast][order])
    gear_force = in_gear.accel_mps2 * in_gear.effective_mass_kg + in_gear.grade_force_n
    force_gear = gear_force[gear_coast][inside]
    ratio = vehicle.gear_ratios[-1] * vehicle.final_drive_ratio
    rpm = v / vehicle.wheel_radius_m * ratio * 60.0 / (2.0 * math.pi)
    expected = _friction_nm(rpm) * ratio / (vehicle.wheel_radius_m * vehicle.driveline_efficiency)
    np.testing.assert_allclose(force_free - force_gear, expected, rtol=0.02)
    assert 1000.0 < expected.mean() < 1500.0  # ≈ 1–1.5 kN at the wheels in top gear (issue 18)
    # so the in-gear deceleration exceeds the freewheel one by about F_friction / m
    m_free = free.effective_mass_kg[free_coast].mean()
    m_gear = in_gear.effective_mass_kg[gear_coast].mean()
    decel_excess = force_free / m_free - force_gear / m_gear
    np.testing.assert_allclose(decel_excess, expected / vehicle.mass_kg, rtol=0.05)


def test_friction_map_is_in_the_truth() -> None:
    scenario = _scenario(
        RouteSpec(name="short"),
        60.0,
        target=VehicleParams(coast_mode="in_gear", friction_map_nm=FRICTION_13L_NM),
    )
    entry = next(iter(truth_dict(simulate(scenario, seed=0))["targets"].values()))
    vehicle = scenario.target
    ratio = vehicle.gear_ratios[-1] * vehicle.final_drive_ratio
    rpm = 80 / 3.6 / vehicle.wheel_radius_m * ratio * 60.0 / (2.0 * math.pi)
    force = float(_friction_nm(np.array([rpm]))[0]) * ratio / (0.5 * 0.92)
    assert entry["friction_force_80kmh_n"] == pytest.approx(force)
    assert entry["coast_mode"] == "in_gear" and entry["driver"] == "cruise"


# ------------------------------------------------------------------------------ wind


@pytest.mark.parametrize("wind_mps", [5.0, -5.0])
def test_head_and_tail_wind_change_the_steady_power(wind_mps: float) -> None:
    powers = {}
    for wind in (0.0, wind_mps):
        env = dataclasses.replace(CALM, wind_mean_mps=wind)
        trace = simulate(_scenario(RouteSpec(name="flat"), 240.0, environment=env), seed=0).target
        steady = slice(round(120 / 0.02), None)
        assert np.ptp(trace.speed_mps[steady]) < 0.01
        powers[wind] = (trace.wheel_force_n * trace.speed_mps)[steady].mean()
        speed = trace.speed_mps[steady].mean()
    vehicle = VehicleParams()
    half_rho_cda = 0.5 * CALM.rho_kg_m3 * vehicle.cd * vehicle.front_area_m2
    expected = half_rho_cda * ((speed + wind_mps) ** 2 - speed**2) * speed
    assert powers[wind_mps] - powers[0.0] == pytest.approx(expected, rel=0.01)


def test_weather_front_changes_wind_and_air_density() -> None:
    env = Environment(
        wind_gust_mps=0.0,
        wind_mean_mps=-2.0,
        front_time_s=100.0,
        front_ramp_s=50.0,
        front_wind_change_mps=6.0,
        front_temperature_change_c=-8.0,
        front_pressure_change_pa=300.0,
    )
    drive = simulate(_scenario(RouteSpec(name="flat"), 240.0, environment=env), seed=0)
    trace = drive.target
    t = drive.t_s
    np.testing.assert_allclose(trace.wind_mps[t < 100.0], -2.0)
    np.testing.assert_allclose(trace.wind_mps[t >= 150.0], 4.0)
    assert trace.wind_mps[np.searchsorted(t, 125.0)] == pytest.approx(1.0)
    v_air = trace.speed_mps + trace.wind_mps
    rho = trace.air_force_n / (0.5 * 6.0 * v_air * np.abs(v_air))
    np.testing.assert_allclose(rho[t < 100.0], env.rho_kg_m3)
    after = air_density_kg_m3(15.0 - 8.0, 101325.0 + 300.0)
    np.testing.assert_allclose(rho[t >= 150.0], after)
    assert after / env.rho_kg_m3 == pytest.approx(1.031, abs=0.002)
    # the truth holds the means over the target's track and the grade they give
    entry = truth_dict(drive)["targets"]["17"]
    assert entry["wind_mps"] == pytest.approx(np.mean([env.mean_wind_mps(s) for s in range(240)]))
    assert env.rho_kg_m3 < entry["rho_kg_m3"] < after


def test_gusts_are_a_seeded_filtered_process() -> None:
    env = Environment(wind_mean_mps=1.0, wind_gust_mps=1.2, wind_gust_time_constant_s=5.0)
    scenario = _scenario(RouteSpec(name="flat"), 1200.0, environment=env)
    wind = simulate(scenario, seed=5).target.wind_mps
    np.testing.assert_array_equal(wind, simulate(scenario, seed=5).target.wind_mps)
    assert wind.mean() == pytest.approx(1.0, abs=0.2)
    assert wind.std() == pytest.approx(1.2, rel=0.15)
    lag = round(5.0 / 0.02)
    gust = wind - wind.mean()
    correlation = np.mean(gust[:-lag] * gust[lag:]) / gust.var()
    assert correlation == pytest.approx(math.exp(-1.0), abs=0.1)


# ------------------------------------------------------------------------- map bias


def test_map_bias_process_has_the_requested_rms_and_length() -> None:
    rng = np.random.default_rng(11)
    step_m = 10.0
    bias = map_error_pct(rng, 200_000, 0.3, 3000.0)  # 2000 km
    assert np.sqrt(np.mean(bias**2)) == pytest.approx(0.3, rel=0.05)
    lag = round(3000.0 / step_m)
    correlation = np.mean(bias[:-lag] * bias[lag:]) / np.mean(bias**2)
    assert correlation == pytest.approx(math.exp(-1.0), abs=0.05)


def test_map_bias_adds_a_smooth_error_and_leaves_other_draws() -> None:
    route = RouteSpec(name=None, length_m=40_000.0, hilliness_pct=2.0, seed=3)
    grades, ranges = {}, {}
    for bias_pct in (0.0, 0.3):
        sensors = SensorParams(
            map_bias_pct=bias_pct, map_bias_length_m=1000.0, map_resolution_pct=0.0
        )
        drive = simulate(_scenario(route, 1500.0, sensors=sensors), seed=8)
        grades[bias_pct] = drive.map_topic.fields["grade_pct"]
        ranges[bias_pct] = drive.radar_topic.fields["range_m"]
    np.testing.assert_array_equal(ranges[0.3], ranges[0.0])
    difference = grades[0.3] - grades[0.0]
    # ≈ 30 km of road, 30 correlation lengths: the RMS within ±35 % of the requested
    assert np.sqrt(np.mean(difference**2)) == pytest.approx(0.3, rel=0.35)
    assert np.max(np.abs(np.diff(difference))) < 0.05  # smooth: 10 Hz samples ~2 m apart


# --------------------------------------------------------------------- scenarios, truth


def test_new_options_from_a_scenario_dict() -> None:
    scenario = scenario_from_dict(
        {
            "base": "short",
            "environment": {"front_time_s": 60.0, "front_temperature_change_c": -5.0},
            "traffic": {"target_leader": True, "leader_accel_limits_mps2": [-1.5, 0.5]},
            "sensors": {"map_bias_pct": 0.2},
            "target": {
                "friction_map_nm": list(FRICTION_13L_NM),
                "coast_mode": "in_gear",
                "driver": {"time_gap_s": 1.5, "dsc_ki_per_s2": 0.05},
            },
        }
    )
    assert scenario.target.friction_map_nm == FRICTION_13L_NM
    assert scenario.traffic.target_leader and scenario.traffic.leader_accel_limits_mps2 == (
        -1.5,
        0.5,
    )
    assert scenario.target_driver.dsc_ki_per_s2 == 0.05
    assert uses_extended_conditions(scenario)
    entry = next(iter(truth_dict(simulate(scenario, seed=0))["targets"].values()))
    assert entry["driver"] == "acc_following" and entry["time_gap_s"] == 1.5
    assert entry["map_bias_pct"] == 0.2


@pytest.mark.parametrize(
    ("table", "message"),
    [
        ({"traffic": {"leader_accel_limits_mps2": [0.5, 1.0]}}, "leader_accel_limits_mps2"),
        ({"environment": {"front_time_s": -1.0}}, "front_time_s"),
        (
            {"environment": {"front_time_s": 10.0, "front_temperature_change_c": -90.0}},
            "after the front",
        ),
        ({"target": {"friction_map_nm": [1.0, -2.0, 0.0]}}, "friction_map_nm"),
        ({"target": {"driver": {"dsc_ki_per_s2": -0.1}}}, "dsc_ki_per_s2"),
    ],
)
def test_invalid_new_options_are_named(table: dict[str, Any], message: str) -> None:
    with pytest.raises(ScenarioError, match=message):
        scenario_from_dict({"base": "short", **table})


def test_default_truth_has_no_new_keys() -> None:
    scenario = builtin_scenario("short")
    assert not uses_extended_conditions(scenario)
    entry = next(iter(truth_dict(simulate(scenario, seed=0))["targets"].values()))
    assert "driver" not in entry


def test_own_truck_of_truck_a_acc_follows_with_acc() -> None:
    scenario = builtin_scenario("truck-a-acc")
    assert scenario.own.mass_kg == 42000.0 and scenario.traffic.target_leader
    drive = simulate(scenario, seed=0)
    time_gap_s = (drive.range_m - 5.0) / drive.own.speed_mps
    following = np.isfinite(time_gap_s) & (time_gap_s < 3.0)
    assert following.mean() > 0.8
    modes = MODE[drive.own.mode]
    coasting = np.isin(modes, ("coast_freewheel", "coast_in_gear")).mean()
    assert coasting < 0.15 and (modes == "aux_brake").mean() > 0.05
