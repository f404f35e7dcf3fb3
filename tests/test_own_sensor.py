"""The own-vehicle observer against the simulator's truth (issue 22, docs/own_sensor.md)."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest

from _helpers import quiet_thesis_drive, write_quiet_drive
from vahead_cli.estimation.own_sensor import (
    AirEstimate,
    GradeCorrection,
    OwnSensorResult,
    OwnSensorSettings,
    OwnSignals,
    OwnVehicleModel,
    air_density_kg_m3,
    map_window_sd_pct,
    observe_own,
    own_balance,
    own_model_from_params,
    own_signals_available,
    own_signals_from_frame,
    wind_level_mps,
)
from vahead_cli.frame.drive import DriveFrame
from vahead_cli.physics import VehicleParams
from vahead_cli.readers import read_drive
from vahead_cli.simulate import MODES, write_drive
from vahead_cli.simulate.can import write_can_blf
from vahead_cli.simulate.simulation import SimulatedDrive


def _drive(tmp_path: Path, changes: dict[str, Any], seed: int) -> tuple[SimulatedDrive, DriveFrame]:
    drive, path = write_quiet_drive(tmp_path, changes, seed)
    return drive, read_drive([path])


def _true_model(drive: SimulatedDrive) -> OwnVehicleModel:
    """The own truck's parameters as a vehicle file would give them (c_r at 80 km/h)."""
    own = drive.scenario.own
    return OwnVehicleModel(
        drag_area_m2=own.cd * own.front_area_m2,
        drag_area_sd_m2=0.03 * own.cd * own.front_area_m2,
        drag_area_known=True,
        cr=own.cr0 * (1.0 + own.cr_speed_slope_spm * 80.0 / 3.6),
        cr_sd=0.0003,
        driveline_efficiency=own.driveline_efficiency,
        driveline_efficiency_sd=0.01,
        rho_kg_m3=drive.scenario.environment.rho_kg_m3,
        g_mps2=9.818,
    )


def _map_error_truth(drive: SimulatedDrive, signals: OwnSignals) -> tuple[np.ndarray, np.ndarray]:
    """True grade − map grade [%] per map sample, on the log's distance axis."""
    topic = drive.map_topic
    k = np.minimum(topic.t_ns // round(drive.dt_s * 1e9), len(drive.own.position_m) - 1)
    x = drive.own.position_m[k]
    first = signals.distance_m[np.isfinite(signals.distance_m)][0]
    return x - x[0] + first, drive.road.grade_at(x) - topic.fields["grade_pct"]


def _smoothed(x: np.ndarray, values: np.ndarray, at: np.ndarray, length_m: float) -> np.ndarray:
    """Centred box mean of ``values`` over ``length_m`` at ``at`` (the truth, smoothed alike)."""
    order = np.argsort(x)
    xs, cum = x[order], np.concatenate([[0.0], np.cumsum(values[order])])
    lo = np.searchsorted(xs, at - length_m / 2)
    hi = np.searchsorted(xs, at + length_m / 2)
    with np.errstate(invalid="ignore"):
        return np.where(hi > lo, (cum[hi] - cum[lo]) / np.maximum(hi - lo, 1), np.nan)


def _true_correction(
    drive: SimulatedDrive, signals: OwnSignals, grade: GradeCorrection
) -> tuple[np.ndarray, np.ndarray]:
    """The map error the correction estimates — true − map grade over the same 1000 m, its
    drive mean removed — in the bins where both exist, and those bins."""
    x, truth = _map_error_truth(drive, signals)
    true_smooth = _smoothed(x, truth, grade.distance_m, 1000.0)
    ok = np.isfinite(grade.correction_pct) & np.isfinite(true_smooth)
    return true_smooth[ok] - np.mean(true_smooth[ok]), ok


def _grade_errors(
    drive: SimulatedDrive, signals: OwnSignals, result: OwnSensorResult
) -> tuple[float, float, float]:
    """RMS of the true (drive-mean free) correction, RMS error, fraction within 1σ."""
    g = result.grade
    true_c, ok = _true_correction(drive, signals, g)
    err = g.correction_pct[ok] - true_c
    within = float(np.mean(np.abs(err) <= g.sd_pct[ok]))
    return float(np.sqrt(np.mean(true_c**2))), float(np.sqrt(np.mean(err**2))), within


def test_grade_correction_matches_a_map_bias_along_the_road(tmp_path: Path) -> None:
    drive, frame = _drive(tmp_path, {"sensors": {"map_bias_pct": 0.3}}, seed=3)
    assert own_signals_available(frame)
    signals = own_signals_from_frame(frame)
    model = _true_model(drive)
    offline = observe_own(signals, model)
    bias_rms, err_rms, within = _grade_errors(drive, signals, offline)
    assert bias_rms > 0.15
    assert err_rms < 0.45 * bias_rms
    assert within > 0.9
    causal = observe_own(signals, model, causal=True)
    _, causal_rms, _ = _grade_errors(drive, signals, causal)
    assert causal_rms < 0.8 * bias_rms
    # without a vehicle file (Table 4.1 priors) the constant own-parameter error is removed
    _, prior_rms, _ = _grade_errors(drive, signals, observe_own(signals))
    assert prior_rms < 0.5 * bias_rms
    # braking samples never count
    assert not np.any(offline.known & (signals.brake_active > 0.5))


@pytest.mark.parametrize(
    ("sensors", "max_share", "vs_observer"), [({"map_bias_pct": 0.3}, 0.45, 1.0), ({}, 0.9, 0.9)]
)
def test_blended_correction_errs_less_than_map_and_observer_alone(
    tmp_path: Path, sensors: dict[str, float], max_share: float, vs_observer: float
) -> None:
    # A navigation map's 0.3 % bias along the road, and the default survey map (0.08 % over
    # 400 m), where the observer's correction is about as uncertain as the map itself.
    drive, frame = _drive(tmp_path, {"sensors": sensors}, seed=3)
    signals = own_signals_from_frame(frame)
    grade = observe_own(signals, _true_model(drive)).grade
    true_c, ok = _true_correction(drive, signals, grade)
    blended, left_sd = grade.blended_at(grade.distance_m)

    def rms(x: np.ndarray) -> float:
        return float(np.sqrt(np.mean(x**2)))

    # Measured: bias 0.195 % rms, observer 0.046, blended 0.043; survey map 0.063, observer
    # 0.032, blended 0.024.
    assert rms(blended[ok] - true_c) < max_share * rms(true_c)
    # On the survey map the blend is clearly better than the whole correction.
    assert rms(blended[ok] - true_c) <= vs_observer * rms(grade.correction_pct[ok] - true_c) + 1e-3
    assert np.all(left_sd[ok] < grade.sd_pct[ok])


def test_the_map_errors_size_comes_from_the_drive(tmp_path: Path) -> None:
    """The map's window-mean error 1σ the blend weighs against (empirical Bayes) is the
    truth's on a survey map and on a navigation map's bias, without being told which map it
    is (measured: 0.070 against 0.063 %, 0.205 against 0.195 %)."""
    sizes = {}
    for name, sensors in (("survey", {}), ("navigation", {"map_bias_pct": 0.3})):
        drive, frame = _drive(tmp_path, {"sensors": sensors}, seed=3)
        signals = own_signals_from_frame(frame)
        grade = observe_own(signals, _true_model(drive)).grade
        true_c, _ = _true_correction(drive, signals, grade)
        assert grade.map_sd_pct == pytest.approx(float(np.std(true_c)), rel=0.35)
        sizes[name] = grade.map_sd_pct
    assert sizes["navigation"] > 2.0 * sizes["survey"]
    # The prior the size replaces assumes a navigation map's bias everywhere.
    assert map_window_sd_pct(OwnSensorSettings()) > sizes["navigation"]
    # On a drive too short to tell, the prior.
    short = observe_own(signals, _true_model(drive), OwnSensorSettings(min_map_windows=1e6))
    assert short.grade.map_sd_pct == map_window_sd_pct(OwnSensorSettings())


def test_rotating_parts_in_the_own_balance(tmp_path: Path) -> None:
    """F/m − (m_eff/m) a against the simulator's road load per mass in the own truck's coasts
    and at full power, where it accelerates: with the rotating parts' equivalent mass the
    balance holds, without it full power reads as a steeper grade and the coasts as a
    flatter one (measured: full power +0.0034 → −0.0003 m/s², freewheel −0.0010 →
    +0.0004 m/s²; on the varied set's descents −0.02 … −0.03 % of grade)."""
    drive, frame = _drive(tmp_path, {}, seed=3)
    signals = own_signals_from_frame(frame)
    step = np.minimum(np.round(frame.t_s / drive.dt_s).astype(np.int64), drive.t_s.size - 1)
    own, mass = drive.own, drive.scenario.own.mass_kg
    load = (own.grade_force_n + own.roll_force_n + own.air_force_n)[step] / mass
    mode = own.mode[step]

    def mean_error_mps2(model: OwnVehicleModel, name: str) -> float:
        balance = own_balance(signals, model, OwnSensorSettings())
        k = balance.known & (mode == MODES.index(name))
        assert k.sum() > 100
        inertia = 1.0 + model.rotating_mass_kg / signals.mass_kg[k]
        return float(np.mean(balance.force_mps2[k] - inertia * signals.accel_mps2[k] - load[k]))

    with_parts = _true_model(drive)
    without = replace(with_parts, rotating_mass_kg=0.0)
    # The balance's air term D takes m_eff: D without − D with = (800 kg / m) a.
    d_with = own_balance(signals, with_parts, OwnSensorSettings()).air_mps2
    d_without = own_balance(signals, without, OwnSensorSettings()).air_mps2
    k = np.isfinite(d_with)
    rotating = with_parts.rotating_mass_kg / signals.mass_kg * signals.accel_mps2
    np.testing.assert_allclose((d_without - d_with)[k], rotating[k])
    for name in ("coast_freewheel", "full_power"):
        assert abs(mean_error_mps2(with_parts, name)) < 0.001
    full_power = mean_error_mps2(without, "full_power")
    assert abs(mean_error_mps2(with_parts, "full_power")) < 0.3 * full_power


def test_force_filtered_like_the_acceleration_in_shifts_and_at_full_power(
    tmp_path: Path,
) -> None:
    """F/m − a against the simulator's F_wheel/m − a_true (the road load per mass, smooth)
    where the force steps: the same filter on both sides of the balance, not the force per
    sample against a smoothed acceleration (measured: shifts −0.46 → +0.011 m/s², full power
    +0.068 → −0.002 m/s², the cruise scatter 28 → 3 mm/s²; the rest is the rotating inertia,
    :func:`test_rotating_parts_in_the_own_balance`)."""
    drive, frame = _drive(tmp_path, {}, seed=3)
    signals = own_signals_from_frame(frame)
    assert signals.accel_smoothing is not None  # the log has no ego_accel_mps2
    model = _true_model(drive)
    step = np.minimum(np.round(frame.t_s / drive.dt_s).astype(np.int64), drive.t_s.size - 1)
    own = drive.own
    truth = own.wheel_force_n[step] / drive.scenario.own.mass_kg - own.accel_mps2[step]
    mode = own.mode[step]

    def errors_mps2(sig: OwnSignals, name: str) -> np.ndarray:
        balance = own_balance(sig, model, OwnSensorSettings())
        k = balance.known & (mode == MODES.index(name))
        assert k.sum() > 100
        return np.asarray(balance.force_mps2[k] - sig.accel_mps2[k] - truth[k])

    per_sample = replace(signals, accel_smoothing=None)
    for name in ("shift", "full_power"):
        assert abs(np.mean(errors_mps2(signals, name))) < 0.015
        assert abs(np.mean(errors_mps2(per_sample, name))) > 0.05
    assert np.std(errors_mps2(signals, "cruise")) < 0.3 * np.std(errors_mps2(per_sample, "cruise"))


def _true_wind(drive: SimulatedDrive, t_s: np.ndarray, window_s: float) -> np.ndarray:
    return _smoothed(drive.t_s, drive.own.wind_mps, t_s, window_s)


def test_head_wind_and_front_within_the_uncertainty(tmp_path: Path) -> None:
    env = {
        "wind_mean_mps": 4.0,
        "front_time_s": 600.0,
        "front_wind_change_mps": -3.0,
        "front_temperature_change_c": -6.0,
        "front_pressure_change_pa": 200.0,
    }
    drive, frame = _drive(tmp_path, {"environment": env}, seed=5)
    signals = own_signals_from_frame(frame)
    air = observe_own(signals, _true_model(drive)).air
    ok = np.isfinite(air.wind_mps)
    truth = _true_wind(drive, air.t_s, 60.0)
    err = air.wind_mps[ok] - truth[ok]
    within = np.abs(err) <= air.wind_sd_mps[ok]
    assert np.mean(within) > 0.68
    before = ok & (air.t_s < 500.0)
    after = ok & (air.t_s > 800.0)
    assert np.median(air.wind_mps[before]) == pytest.approx(4.0, abs=1.0)
    assert np.median(air.wind_mps[after]) == pytest.approx(1.0, abs=1.0)
    assert air.rho_source == "prior"


def test_rho_from_temperature_and_pressure_on_the_j1939_bus(tmp_path: Path) -> None:
    env = {
        "front_time_s": 200.0,
        "front_temperature_change_c": -8.0,
        "front_pressure_change_pa": 300.0,
    }
    drive = quiet_thesis_drive(
        {"duration_s": 400.0, "environment": env, "own": {"max_torque_nm": 2900.0}}, seed=7
    )
    mcap = write_drive(drive, tmp_path / "drive.mcap").path
    bus = tmp_path / "bus.blf"
    write_can_blf(drive, bus)  # the own bus carries AMB at 1 Hz
    frame = read_drive([bus, mcap])
    assert frame.has("ambient_temperature_c") and frame.has("ambient_pressure_pa")
    signals = own_signals_from_frame(frame)
    air = observe_own(signals, _true_model(drive)).air
    assert air.rho_source == "ambient"
    ok = np.isfinite(air.rho_kg_m3)
    # exact: the ideal gas of what the bus carried
    t_k = np.interp(air.t_s[ok], frame.t_s, signals.ambient_temperature_c) + 273.15
    p_pa = np.interp(air.t_s[ok], frame.t_s, signals.ambient_pressure_pa)
    np.testing.assert_allclose(air.rho_kg_m3[ok], p_pa / (287.05 * t_k), rtol=1e-12)
    # and the simulator's air within the bus's resolution (0.5 kPa, 1/32 °C)
    truth = np.array([drive.scenario.environment.rho_at_kg_m3(t) for t in air.t_s[ok]])
    np.testing.assert_allclose(air.rho_kg_m3[ok], truth, rtol=3e-3)
    assert np.all(air.rho_sd_kg_m3[ok] == 0.0)
    assert air_density_kg_m3(15.0, 101325.0) == pytest.approx(1.2250, abs=1e-4)


def test_rho_from_the_air_term_with_known_drag_area(tmp_path: Path) -> None:
    drive, frame = _drive(
        tmp_path, {"environment": {"wind_mean_mps": 0.0, "temperature_c": -5.0}}, seed=11
    )
    signals = own_signals_from_frame(frame)
    air = observe_own(signals, _true_model(drive)).air
    rho_true = drive.scenario.environment.rho_kg_m3
    ok = np.isfinite(air.rho_air_term_kg_m3)
    assert np.mean(ok) > 0.5
    assert np.median(air.rho_air_term_kg_m3[ok]) == pytest.approx(rho_true, rel=0.04)
    # unknown C_dA: no ρ from the air term
    assert np.all(np.isnan(observe_own(signals).air.rho_air_term_kg_m3))


def test_csv_ambient_columns_and_a_log_without_the_own_can(tmp_path: Path) -> None:
    """The CSV built-in map reads the optional ambient columns; without the own CAN signals
    the observer is not available."""
    _, path = write_quiet_drive(tmp_path, {"duration_s": 120.0}, seed=2)
    table = pd.read_csv(path)
    table["ambient_temperature_c"] = -10.0
    table["ambient_pressure_pa"] = 99_000.0
    table.to_csv(path, index=False)
    frame = read_drive([path])
    signals = own_signals_from_frame(frame)
    assert np.allclose(signals.ambient_temperature_c, -10.0)
    rho = observe_own(signals).air.rho_kg_m3
    assert np.nanmax(np.abs(rho - 99_000.0 / (287.05 * 263.15))) < 1e-12
    stripped = table.drop(columns=["ego_engine_torque_nm", "ego_mass_kg"])
    stripped.to_csv(tmp_path / "no_can.csv", index=False)
    assert not own_signals_available(read_drive([tmp_path / "no_can.csv"]))


def test_model_from_the_vehicle_file() -> None:
    params = VehicleParams(cd=0.6, front_area_m2=10.0, driveline_efficiency=0.92)
    known = own_model_from_params(params, frozenset({"cd", "front_area_m2"}))
    assert known.drag_area_known and known.drag_area_m2 == pytest.approx(6.0)
    assert known.drag_area_sd_m2 == pytest.approx(0.18)
    assert known.driveline_efficiency_sd == OwnVehicleModel().driveline_efficiency_sd
    prior = own_model_from_params(VehicleParams(), frozenset())
    assert not prior.drag_area_known and prior.drag_area_sd_m2 == pytest.approx(1.4)


def _air(wind_mps: np.ndarray, sd_mps: float, source: str) -> AirEstimate:
    t = np.arange(wind_mps.size, dtype=np.float64)
    nan = np.full(t.size, np.nan)
    return AirEstimate(
        t_s=t,
        wind_mps=wind_mps,
        wind_sd_mps=np.full(t.size, sd_mps),
        air_speed_mps=22.0 + wind_mps,
        rho_kg_m3=np.full(t.size, 1.2),
        rho_sd_kg_m3=np.zeros(t.size),
        rho_air_term_kg_m3=nan,
        rho_air_term_sd_kg_m3=nan,
        rho_source=source,
    )


def test_a_measured_head_wind_leaves_the_grade_correction(tmp_path: Path) -> None:
    """A steady 5 m/s head wind: with ρ from temperature and pressure the residual takes the
    measured mean wind, and the grade correction's error against the map's true error falls
    (measured 0.037 → 0.032 %); with ρ the same value but a prior, the still-air term stays."""
    drive, frame = _drive(tmp_path, {"environment": {"wind_mean_mps": 5.0}}, seed=3)
    signals = own_signals_from_frame(frame)
    env, n = drive.scenario.environment, signals.t_s.size
    measured = replace(
        signals,
        ambient_temperature_c=np.full(n, env.temperature_c),
        ambient_pressure_pa=np.full(n, env.pressure_pa),
    )
    model = _true_model(drive)  # its prior ρ is the drive's
    errors = {}
    for name, sig in (("prior", signals), ("measured", measured)):
        result = observe_own(sig, model)
        true_c, ok = _true_correction(drive, sig, result.grade)
        errors[name] = float(np.sqrt(np.mean((result.grade.correction_pct[ok] - true_c) ** 2)))
    assert errors["measured"] < 0.95 * errors["prior"]


def test_the_grade_residual_takes_the_measured_mean_wind_only() -> None:
    wind = np.where(np.arange(100) < 50, 2.0, 4.0)
    t = np.arange(100, dtype=np.float64)
    settings = OwnSensorSettings()
    measured = _air(wind, 1.0, "ambient")
    np.testing.assert_allclose(wind_level_mps(t, measured, settings, causal=False), 3.0)
    causal = wind_level_mps(t, measured, settings, causal=True)
    # The mean so far: 2 m/s over the first half, rising towards 3 after the change.
    np.testing.assert_allclose(causal[:50], 2.0)
    assert causal[-1] == pytest.approx(3.0) and np.all(np.diff(causal) >= -1e-12)
    # ρ at its prior, or a wind too uncertain: the residual keeps the still-air term.
    assert not np.any(wind_level_mps(t, _air(wind, 1.0, "prior"), settings, causal=False))
    uncertain = _air(wind, settings.wind_prior_sd_mps, "ambient")
    assert not np.any(wind_level_mps(t, uncertain, settings, causal=False))
