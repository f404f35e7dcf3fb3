"""Scenario files: TOML parsing, built-ins, and one-line errors for bad scenarios."""

from __future__ import annotations

from pathlib import Path

import pytest

from vahead_cli.errors import ScenarioError
from vahead_cli.simulate import (
    BUILTIN_SCENARIOS,
    HP_W,
    builtin_scenario,
    load_scenario,
    scenario_from_toml,
)


def _write(tmp_path: Path, text: str, name: str = "s.toml") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def test_toml_overrides_a_builtin_base(tmp_path: Path) -> None:
    path = _write(
        tmp_path,
        """
base = "truck-a"
name = "windy-a"
duration_s = 300
start_time = "2026-03-01T06:30:00Z"

[environment]
temperature_c = -5.0
wind_mean_mps = 4

[route]
length_m = 20000
hilliness_pct = 3.5
seed = 9

[own]
mass_kg = 44000
coast_mode = "in_gear"
gear_ratios = [12.0, 9.0, 6.0, 4.0, 2.5, 1.6, 1.0]

[own.driver]
set_speed_mps = 22.0

[traffic]
cut_ins = 2
cut_in_duration_s = [10, 20]
""",
    )
    scenario = load_scenario(path)
    base = builtin_scenario("truck-a")
    assert scenario.name == "windy-a" and scenario.duration_s == 300.0
    assert scenario.start_time_ns == (1772346600) * 10**9
    assert scenario.environment.temperature_c == -5.0
    assert scenario.environment.wind_mean_mps == 4.0
    assert scenario.environment.pressure_pa == base.environment.pressure_pa
    assert scenario.route.name is None and scenario.route.hilliness_pct == 3.5
    assert scenario.own.mass_kg == 44000.0 and scenario.own.coast_mode == "in_gear"
    assert scenario.own.gear_ratios == (12.0, 9.0, 6.0, 4.0, 2.5, 1.6, 1.0)
    assert scenario.own.rated_power_w == base.own.rated_power_w
    assert scenario.own_driver.set_speed_mps == 22.0
    assert scenario.own_driver.time_gap_s == base.own_driver.time_gap_s
    assert scenario.traffic.cut_in_duration_s == (10.0, 20.0)
    assert scenario.target == base.target


def test_route_segments_in_toml(tmp_path: Path) -> None:
    path = _write(tmp_path, "[route]\nsegments = [[500, 0], [1500, 4.5], [800, -3]]\n")
    scenario = scenario_from_toml(path)
    assert scenario.route.segments == ((500.0, 0.0), (1500.0, 4.5), (800.0, -3.0))


def test_builtins_are_valid_and_match_table_7_1() -> None:
    for name in BUILTIN_SCENARIOS:
        assert builtin_scenario(name).problems() == []
    from vahead_cli.simulate import vehicle_truth

    for name, mass_t, net_hp in (("truck-a", 42, 490), ("truck-b", 15, 270), ("truck-c", 57, 560)):
        scenario = builtin_scenario(name)
        truth = vehicle_truth(scenario.own, scenario.environment)
        assert truth["mass_kg"] == mass_t * 1000
        assert truth["max_power_w"] == pytest.approx(net_hp * HP_W, rel=0.005)
        assert 15 * 60 <= scenario.duration_s <= 25 * 60
    thesis = builtin_scenario("thesis")
    assert thesis.target.mass_kg == 21120.0 and thesis.traffic.cut_ins == 5
    assert 3 * 60 <= builtin_scenario("short").duration_s <= 5 * 60


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("duration_s = -3", r"duration_s = -3\.0 \(expected 10 to"),
        ("durations = 3", r"unknown key 'durations' \(expected one of"),
        ("[own]\nmass = 3", r"own: unknown key 'mass' \(expected one of .*mass_kg"),
        ("[own]\nmass_kg = 'heavy'", r"own\.mass_kg = 'heavy' \(expected a number\)"),
        ("[own]\nmass_kg = true", r"own\.mass_kg = True \(expected a number\)"),
        ("[target]\nmass_kg = 1e12", r"target\.mass_kg = 1000000000000\.0 \(expected 500 to"),
        ("[own]\nrated_power_w = 5e7", r"own\.rated_power_w = 50000000\.0 \(expected 10000"),
        ("[target]\ncoast_mode = 'glide'", r"coast_mode = 'glide' \(expected one of"),
        ("[target]\ngear_ratios = [1.0, 2.0]", r"target\.gear_ratios = \[1\.0, 2\.0\]"),
        ("[target.driver]\nset_speed_mps = 80", r"target\.driver\.set_speed_mps = 80\.0"),
        ("[route]\nname = 'moon'", r"route\.name = 'moon' \(expected one of"),
        ("[traffic]\ncut_in_duration_s = [5]", r"cut_in_duration_s = \[5\] \(expected 2 values\)"),
        ("[traffic]\ncut_ins = 1.5", r"traffic\.cut_ins = 1\.5 \(expected an integer\)"),
        ("base = 'nope'", r"base = 'nope': unknown scenario 'nope'"),
        ("start_time = '2026-01-01T08:00:00'", r"start_time = .*\(expected a time zone"),
        ("environment = 3", r"\[environment\] must be a table"),
        ("duration_s = ", r"not valid TOML"),
    ],
)
def test_bad_scenario_files_name_file_and_key(tmp_path: Path, text: str, message: str) -> None:
    path = _write(tmp_path, text + "\n")
    with pytest.raises(ScenarioError, match=message) as info:
        load_scenario(path)
    assert str(info.value).startswith(str(path))
    assert "\n" not in str(info.value)


def test_unknown_name_and_missing_file() -> None:
    with pytest.raises(ScenarioError, match="unknown scenario 'truck-z': expected one of thesis"):
        load_scenario("truck-z")
    with pytest.raises(ScenarioError, match=r"nope\.toml: scenario file not found"):
        load_scenario("nope.toml")


def test_many_problems_are_summarised(tmp_path: Path) -> None:
    path = _write(tmp_path, "[own]\nmass_kg = -1\ncd = -1\nfront_area_m2 = 0\nlength_m = 0\n")
    with pytest.raises(ScenarioError, match=r"\(and 1 more\)"):
        load_scenario(path)
