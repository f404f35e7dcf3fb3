"""The own sensor in the target's estimate (estimation/ambient.py, issue 22) against the
simulator's truth: the corrected grade at the target's position, the air speed, ρ, and a
drive without the own CAN signals."""

from __future__ import annotations

import json
import subprocess
import sys
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest

from _helpers import write_quiet_drive
from vahead_cli.estimation.ambient import (
    OWN_SENSOR_UNAVAILABLE,
    OwnSensorUse,
    applied_record,
    grade_used,
    narrowed_posterior,
    narrowing,
    observe_drive,
    rho_for_track,
    track_with_ambient,
    wind_used,
)
from vahead_cli.estimation.own_sensor import air_density_kg_m3
from vahead_cli.estimation.pipeline import analyze_frame
from vahead_cli.estimation.robust import estimate_track_robust
from vahead_cli.estimation.types import AnalysisSettings
from vahead_cli.frame.normalise import target_tracks
from vahead_cli.readers import read_drive
from vahead_cli.simulate.scenario import Scenario

#: The columns of the own truck's CAN (what a log without them lacks).
OWN_CAN = ("ego_mass_kg", "ego_engine_torque_nm", "ego_engine_friction_torque_nm",
           "ego_engine_speed_rpm", "ego_brake_active")  # fmt: skip


def _write(tmp_path: Path, changes: dict[str, Any], seed: int, ambient: bool) -> tuple[
    Scenario, Path
]:  # fmt: skip
    drive, path = write_quiet_drive(tmp_path, changes, seed)
    if ambient:
        _accuracy_script().with_ambient_columns(path, drive.scenario)
    return drive.scenario, path


def _accuracy_script() -> Any:
    """scripts/accuracy.py: the own truck's vehicle file and the AMB columns of its drives."""
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))
    import accuracy

    return accuracy


def _smooth(t_s: np.ndarray, x: np.ndarray, window_s: float) -> np.ndarray:
    """Centred box mean over ``window_s`` (NaN-free input)."""
    n = max(1, round(window_s / float(np.median(np.diff(t_s)))))
    return np.convolve(x, np.ones(n) / n, mode="same")


def test_corrected_grade_at_the_target_follows_a_map_bias(tmp_path: Path) -> None:
    """A navigation map off by 0.3 % over 3 km: the corrected grade at the target's position
    is closer to the true grade there (smoothed over 1000 m, drive means removed)."""
    scenario, path = _write(tmp_path, {"sensors": {"map_bias_pct": 0.3}}, seed=3, ambient=False)
    frame = read_drive([path])
    truth = pd.read_csv(path.with_name("drive.truth.csv"))
    use = OwnSensorUse(model=_accuracy_script().own_vehicle_model(scenario))
    ambient = observe_drive(frame, use)
    assert ambient is not None
    track = max(target_tracks(frame), key=lambda tr: tr.n)
    corrected = track_with_ambient(track, frame, ambient, use)
    # without the own truck's vehicle data neither the grade nor the wind is corrected
    priors = OwnSensorUse()
    assert not grade_used(priors)
    observed = observe_drive(frame, priors)
    assert observed is not None
    assert track_with_ambient(track, frame, observed, priors) is track
    true_grade = np.interp(track.t_s, truth["t_s"], truth["target_grade_pct"])
    ok = np.isfinite(track.grade_pct) & np.isfinite(corrected.grade_pct)
    t = track.t_s[ok]
    # 1000 m at the drive's ≈ 22 m/s
    map_err = _smooth(t, track.grade_pct[ok] - true_grade[ok], 45.0)
    new_err = _smooth(t, corrected.grade_pct[ok] - true_grade[ok], 45.0)
    inner = slice(1000, -1000)  # away from the convolution's edges
    map_rms = float(np.std(map_err[inner]))
    new_rms = float(np.std(new_err[inner]))
    assert map_rms > 0.1
    assert new_rms < 0.6 * map_rms


def test_air_speed_carries_a_known_head_wind(tmp_path: Path) -> None:
    """4 m/s of head wind, the own truck's vehicle file and ambient T/p in the log: the
    target's air speed is its ground speed + ≈ 4 m/s, and the mass uses the log's ρ."""
    env = {"wind_mean_mps": 4.0, "wind_gust_mps": 0.8, "temperature_c": -5.0}
    scenario, path = _write(tmp_path, {"environment": env}, seed=5, ambient=True)
    frame = read_drive([path])
    settings = AnalysisSettings()
    use = replace(settings.own_sensor, model=_accuracy_script().own_vehicle_model(scenario))
    ambient = observe_drive(frame, use)
    assert ambient is not None
    assert ambient.mean_wind_mps == pytest.approx(4.0, abs=1.0)
    # With the Table 4.1 priors for the own truck the wind knows no more than its prior.
    with_priors = observe_drive(frame, settings.own_sensor)
    assert with_priors is not None and not wind_used(with_priors, settings.own_sensor)
    track = max(target_tracks(frame), key=lambda tr: tr.n)
    air = track_with_ambient(track, frame, ambient, use).air_speed_mps
    assert air is not None
    assert np.nanmedian(air - track.speed_mps) == pytest.approx(4.0, abs=1.0)
    rho = float(air_density_kg_m3(-5.0, scenario.environment.pressure_pa))
    assert narrowing(ambient, use).wind_sd_mps < 2.5  # below the wind prior's 1σ
    measured_rho = rho_for_track(track, ambient)
    assert measured_rho is not None and measured_rho[0] == pytest.approx(rho, rel=1e-9)
    posterior = narrowed_posterior(settings.posterior, ambient, use, measured_rho)
    assert posterior.rho_kg_m3 == pytest.approx(rho, rel=1e-9)
    # AMB's exact ρ still keeps the 1 % floor of its range (the sensors' resolution).
    assert posterior.rho_sd_kg_m3 == pytest.approx(0.01 * rho / 1.96)
    assert posterior.wind_sd_mps < settings.posterior.wind_sd_mps
    result = analyze_frame(
        frame, replace(settings, own_sensor=use), estimator=estimate_track_robust
    )
    for tr in result.tracks:
        c_air = tr.summary.get("c_air")
        if isinstance(c_air, float):
            mass = tr.samples["mass_kg"][-1]
            assert mass == pytest.approx(0.5 * rho * settings.vehicle.drag_area_m2 / c_air)


def test_a_calm_drive_reads_calm_air(tmp_path: Path) -> None:
    """No mean wind (gusts 0.8 m/s), the own truck's vehicle file and AMB: the observer's
    drive mean is calm air to a fraction of its 1σ (which holds the map's unobservable bias),
    and the target's air term takes it (ground speed + that mean) with the corrected grade."""
    env = {"wind_mean_mps": 0.0, "wind_gust_mps": 0.8}
    scenario, path = _write(tmp_path, {"environment": env}, seed=6, ambient=True)
    frame = read_drive([path])
    settings = AnalysisSettings()
    use = replace(settings.own_sensor, model=_accuracy_script().own_vehicle_model(scenario))
    ambient = observe_drive(frame, use)
    assert ambient is not None and ambient.rho_kg_m3 is not None
    assert abs(ambient.mean_wind_mps) < 0.5
    assert 0.5 < ambient.mean_wind_sd_mps < use.max_wind_sd_mps
    assert wind_used(ambient, use)
    track = max(target_tracks(frame), key=lambda tr: tr.n)
    corrected = track_with_ambient(track, frame, ambient, use)
    assert corrected.air_speed_mps is not None
    wind = corrected.air_speed_mps - track.speed_mps
    np.testing.assert_allclose(wind[np.isfinite(wind)], ambient.mean_wind_mps)
    assert not np.array_equal(corrected.grade_pct, track.grade_pct, equal_nan=True)
    # The correction at the target's position, blended with the map by their 1σ.
    at_m = (
        ambient.distance_m[track.start : track.stop]
        + frame.column("target_range_m")[track.start : track.stop]
    )
    blended, _ = ambient.observed.grade.blended_at(at_m)
    np.testing.assert_allclose(corrected.grade_pct, track.grade_pct + np.nan_to_num(blended))
    whole, _ = ambient.observed.grade.at(at_m)
    assert np.nanmax(np.abs(np.nan_to_num(whole) - np.nan_to_num(blended))) > 1e-4
    record = applied_record(ambient, use, rho_for_track(track, ambient))
    assert record["grade_corrected"] and record["head_wind_mps"] == ambient.mean_wind_mps


def _without_own_can(tmp_path: Path) -> Path:
    _, path = _write(tmp_path, {"duration_s": 600.0}, seed=4, ambient=False)
    table = pd.read_csv(path, dtype=str, keep_default_na=False)
    stripped = tmp_path / "no_can.csv"
    table.drop(columns=list(OWN_CAN)).to_csv(stripped, index=False)
    return stripped


def test_a_drive_without_the_own_can_runs_as_before_and_says_so(tmp_path: Path) -> None:
    frame = read_drive([_without_own_can(tmp_path)])
    settings = AnalysisSettings()
    off = replace(settings, own_sensor=replace(settings.own_sensor, enabled=False))
    assert observe_drive(frame, settings.own_sensor) is None
    on_result = analyze_frame(frame, settings, estimator=estimate_track_robust)
    off_result = analyze_frame(frame, off, estimator=estimate_track_robust)
    assert len(on_result.tracks) == len(off_result.tracks) > 0
    for on_tr, off_tr in zip(on_result.tracks, off_result.tracks, strict=True):
        assert on_tr.samples.keys() == off_tr.samples.keys()
        for name in on_tr.samples:
            assert np.array_equal(on_tr.samples[name], off_tr.samples[name], equal_nan=True)
        on_warnings = on_tr.summary["warnings"]
        assert isinstance(on_warnings, list)
        assert on_warnings[-1]["code"] == OWN_SENSOR_UNAVAILABLE
        assert {k: v for k, v in on_tr.summary.items() if k != "warnings"} == {
            k: v for k, v in off_tr.summary.items() if k != "warnings"
        }
        assert on_warnings[:-1] == off_tr.summary.get("warnings", [])


def test_cli_no_own_sensor(tmp_path: Path) -> None:
    """``--no-own-sensor``: no own-sensor warning on a log without the own CAN; without the
    flag the warning is there."""
    log = _without_own_can(tmp_path)
    codes = {}
    for flag in ((), ("--no-own-sensor",)):
        out = tmp_path / ("off" if flag else "on")
        args = ["analyze", str(log), "--no-report", "--out", str(out), *flag]
        res = subprocess.run(
            [sys.executable, "-m", "vahead_cli.cli.main", *args],
            capture_output=True,
            text=True,
            check=False,
        )
        assert res.returncode == 0, res.stderr
        doc = json.loads((out / "results.json").read_text())
        codes[bool(flag)] = [w["code"] for t in doc["targets"] for w in (t.get("warnings") or [])]
    assert OWN_SENSOR_UNAVAILABLE in codes[False]
    assert OWN_SENSOR_UNAVAILABLE not in codes[True]


def test_cli_own_vehicle_file_missing_is_one_line(tmp_path: Path) -> None:
    """``--own-vehicle FILE`` names the own truck's vehicle file; a missing one exits 2 with
    one line naming it."""
    log = Path(__file__).resolve().parents[1] / "sample_logs" / "short_json.mcap"
    missing = tmp_path / "own.toml"
    args = ["analyze", str(log), "--own-vehicle", str(missing), "--out", str(tmp_path / "o")]
    res = subprocess.run(
        [sys.executable, "-m", "vahead_cli.cli.main", *args],
        capture_output=True,
        text=True,
        check=False,
    )
    assert res.returncode == 2
    assert res.stderr.strip().count("\n") == 0 and str(missing) in res.stderr
