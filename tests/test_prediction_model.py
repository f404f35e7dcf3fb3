"""The speed integrator against closed-form cases (vahead_cli.prediction.model)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from vahead_cli.errors import VaheadError
from vahead_cli.prediction.model import (
    DriverModel,
    LumpedVehicle,
    PredictionSettings,
    RoadAhead,
    SpeedPredictor,
    crawl_speed_mps,
    full_power_w_kg,
    integrate_speed,
    road_ahead,
)

SETTINGS = PredictionSettings()
#: A 40 t truck: C_dA 6 m² at ρ 1.2 (C_air 9e-5 1/m), c_r 0.007, 330 kW at the wheels.
VEHICLE = LumpedVehicle(
    c_air_per_m=np.array(9e-5), cr=np.array(0.007), power_per_mass_w_kg=np.array(8.25)
)


def constant_road(grade_pct: float, length_m: float = 200_000.0) -> RoadAhead:
    d = np.array([0.0, length_m])
    return road_ahead(d, np.full(2, grade_pct))


def driver(
    set_kmh: float, hold_kmh: float, feedforward_s: float = SETTINGS.feedforward_time_s
) -> DriverModel:
    return DriverModel(
        set_speed_mps=np.array(set_kmh / 3.6),
        hold_speed_mps=np.array(hold_kmh / 3.6),
        controller_time_s=np.array(SETTINGS.controller_time_s),
        feedforward_time_s=np.array(feedforward_s),
    )


def run(
    speed0_mps: float,
    road: RoadAhead,
    drv: DriverModel,
    seconds: int,
    settings: PredictionSettings = SETTINGS,
) -> np.ndarray:
    steps = np.arange(int(seconds / settings.step_s) + 1)
    v, _ = integrate_speed(np.array(speed0_mps), np.array(0.0), VEHICLE, drv, road, steps, settings)
    return v


def test_flat_full_power_converges_to_power_balance() -> None:
    # Set speed out of reach: full power all the way, up to where p/v = C_air v² + g c_r.
    v = run(15.0, constant_road(0.0), driver(200, 210), 900)
    expected = crawl_speed_mps(0.0, VEHICLE, SETTINGS)
    assert np.all(np.diff(v) >= -1e-12)
    assert v[-1] == pytest.approx(expected, abs=0.05)
    p = float(VEHICLE.power_per_mass_w_kg)
    load = float(VEHICLE.c_air_per_m) * expected**2 + SETTINGS.g_mps2 * float(VEHICLE.cr)
    assert p / expected == pytest.approx(load, rel=1e-6)


def test_grade_steeper_than_critical_decelerates_to_crawl_speed() -> None:
    road = constant_road(4.0)
    v = run(80 / 3.6, road, driver(80, 85), 600)
    crawl = crawl_speed_mps(4.0, VEHICLE, SETTINGS)
    assert crawl < 80 / 3.6 - 5
    assert np.all(np.diff(v) <= 1e-12)
    assert v[-1] == pytest.approx(crawl, abs=0.05)


def test_cruise_holds_set_speed_where_it_can() -> None:
    v = run(80 / 3.6, constant_road(0.5), driver(80, 85), 300)
    assert np.max(np.abs(v - 80 / 3.6)) < 1e-9


def shift_k(speed_mps: float) -> float:
    """t_shift / (v ln r): the time share lost to shifts per unit of |dv/dt| [s²/m]."""
    return SETTINGS.shift_time_s / (speed_mps * np.log(SETTINGS.gear_step_ratio))


def test_below_set_speed_accelerates_at_full_power_through_the_shifts() -> None:
    v = run(60 / 3.6, constant_road(0.0), driver(80, 85), 5)
    load = float(VEHICLE.c_air_per_m) * v[0] ** 2 + SETTINGS.g_mps2 * float(VEHICLE.cr)
    f = float(VEHICLE.power_per_mass_w_kg) / v[0]
    # (1 + δ) a = f (1 − k a) − load: every gear step of speed costs one shift's force.
    full = (f - load) / (1 + SETTINGS.inertia_factor + f * shift_k(v[0]))
    assert (v[1] - v[0]) / SETTINGS.step_s == pytest.approx(full, rel=1e-9)
    no_shift = run(
        60 / 3.6, constant_road(0.0), driver(80, 85), 5, replace(SETTINGS, shift_time_s=0)
    )
    assert (no_shift[1] - no_shift[0]) / SETTINGS.step_s == pytest.approx(
        (f - load) / (1 + SETTINGS.inertia_factor), rel=1e-9
    )
    assert full < (f - load) / (1 + SETTINGS.inertia_factor)


def test_shifts_make_a_climb_cost_more_speed_but_not_the_crawl_speed() -> None:
    road = constant_road(4.0)
    v = run(80 / 3.6, road, driver(80, 85), 600)
    plain = run(80 / 3.6, road, driver(80, 85), 600, replace(SETTINGS, shift_time_s=0))
    sin_a, cos_a = np.sin(np.arctan(0.04)), np.cos(np.arctan(0.04))
    load = float(VEHICLE.c_air_per_m) * v[0] ** 2 + SETTINGS.g_mps2 * (
        float(VEHICLE.cr) * cos_a + sin_a
    )
    f = float(VEHICLE.power_per_mass_w_kg) / v[0]
    # Decelerating: (1 + δ) a = f (1 + k a) − load, a < 0.
    expected = (f - load) / (1 + SETTINGS.inertia_factor - f * shift_k(v[0]))
    assert (v[1] - v[0]) == pytest.approx(expected, rel=1e-9)
    assert np.all(v[1:60] < plain[1:60])
    assert v[-1] == pytest.approx(plain[-1], abs=0.01)


def test_climbing_power_inverts_the_full_power_motion() -> None:
    v, a = np.array([15.0, 20.0, 25.0]), np.array([-0.2, 0.0, 0.1])
    load = np.array([0.9, 0.4, 0.2])
    p = full_power_w_kg(v, a, load, SETTINGS)
    assert p[1] == pytest.approx(v[1] * load[1])
    k = SETTINGS.shift_time_s / (v * np.log(SETTINGS.gear_step_ratio))
    back = (p / v * (1 - k * np.abs(a)) - load) / (1 + SETTINGS.inertia_factor)
    assert back == pytest.approx(a, rel=1e-12)


def test_downhill_coasts_up_to_the_hold_speed_and_holds_it() -> None:
    v = run(80 / 3.6, constant_road(-4.0), driver(80, 86), 300)
    assert np.all(np.diff(v) >= -1e-12)
    assert v[-1] == pytest.approx(86 / 3.6, abs=0.02)
    # Coasting below the hold speed: F_w = 0, the closed-form acceleration.
    a = np.arctan(-0.04)
    coast = -(
        float(VEHICLE.c_air_per_m) * v[0] ** 2
        + SETTINGS.g_mps2 * (float(VEHICLE.cr) * np.cos(a) + np.sin(a))
    ) / (1 + SETTINGS.inertia_factor)
    assert (v[1] - v[0]) / SETTINGS.step_s == pytest.approx(coast, rel=1e-9)


def test_one_second_steps_agree_with_fine_steps() -> None:
    road = road_ahead(
        np.array([0.0, 2000.0, 3500.0, 6000.0, 9000.0]), np.array([0.0, 3.5, 3.5, -3.0, 0.0])
    )
    fine = replace(SETTINGS, step_s=0.1)
    coarse = run(80 / 3.6, road, driver(82, 88), 240)
    exact = run(80 / 3.6, road, driver(82, 88), 240, fine)
    # measured: 0.5 km/h at most (first order: 0.3 km/h at 0.5 s steps), in the transients
    assert np.max(np.abs(coarse - exact[::10])) * 3.6 < 0.6


def test_beyond_the_known_road_is_nan() -> None:
    v = run(22.0, constant_road(0.0, length_m=500.0), driver(80, 85), 60)
    assert np.isfinite(v[:20]).all()
    assert np.isnan(v[-1])


def test_starts_are_independent_when_vectorised() -> None:
    road = constant_road(2.0)
    speeds = np.array([15.0, 20.0, 25.0])
    steps = np.array([0, 10, 60])
    v, s = integrate_speed(speeds, np.zeros(3), VEHICLE, driver(80, 85), road, steps, SETTINGS)
    for j, v0 in enumerate(speeds):
        one = run(float(v0), road, driver(80, 85), 60)
        assert v[:, j] == pytest.approx(one[steps])
    assert np.all(s[-1] > 0)


def test_stateful_predictor_steps_like_the_batch_function() -> None:
    road = constant_road(3.0)
    pred = SpeedPredictor(VEHICLE, driver(80, 85), road)
    pred.reset(22.0, 0.0)
    stepped = [pred.step() for _ in range(30)]
    assert stepped == pytest.approx(run(22.0, road, driver(80, 85), 30)[1:])


def test_controller_takes_the_climb_over_with_its_lag() -> None:
    # 2 % is below this truck's critical grade (≈ 2.6 %): it can hold 80 km/h there, but a
    # controller that held the flat road's force first loses speed, then takes the load over.
    road = constant_road(2.0)
    flat_load = float(VEHICLE.c_air_per_m) * (80 / 3.6) ** 2 + SETTINGS.g_mps2 * float(VEHICLE.cr)

    def from_flat_force(feedforward_s: float) -> np.ndarray:
        steps = np.arange(301)
        start = (np.array(80 / 3.6), np.array(0.0))
        drv = driver(80, 85, feedforward_s)
        v, _ = integrate_speed(*start, VEHICLE, drv, road, steps, SETTINGS, np.array(flat_load))
        return v

    v = from_flat_force(SETTINGS.feedforward_time_s)
    dip_kmh = 80 - 3.6 * v.min()
    assert 0.5 < dip_kmh < 10
    assert v[-1] == pytest.approx(80 / 3.6, abs=0.05)
    v0 = from_flat_force(0.0)
    # Instantly: only the first step, with the force it started from, loses speed.
    assert np.argmin(v0) == 1
    assert 80 - 3.6 * v0.min() < 0.5 * dip_kmh
    pred = SpeedPredictor(VEHICLE, driver(80, 85), road)
    pred.reset(80 / 3.6, 0.0, flat_load)
    assert [pred.step() for _ in range(60)] == pytest.approx(v[1:61])


def test_bad_road_and_settings_raise() -> None:
    with pytest.raises(VaheadError, match="road ahead"):
        road_ahead(np.array([0.0, np.nan]), np.array([1.0, 1.0]))
    with pytest.raises(VaheadError, match="step_s"):
        PredictionSettings(step_s=0.0)
    with pytest.raises(VaheadError, match="horizons_s"):
        PredictionSettings(horizons_s=())
