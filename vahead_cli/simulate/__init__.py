"""Simulated drives with exact ground truth: an own truck following a target truck.

The physics is richer than the estimator's model (thesis eq. 3.7) and written from scratch:
engine map with a friction map, 12-speed gearbox with shift interruptions, rotating inertia,
driveline losses, wind with gusts and fronts, speed-dependent rolling resistance, brakes, a
cruise/ACC/eco-roll driver with downhill speed control, targets that follow their own
leader, cut-ins, and noisy radar, camera, map (with a bias along the road) and CAN sensors.
See ``docs/simulator.md``.

>>> from vahead_cli.simulate import load_scenario, simulate, write_drive
>>> drive = simulate(load_scenario("short"), seed=1)            # doctest: +SKIP
>>> write_drive(drive, "out/short.mcap")                       # doctest: +SKIP
"""

from pathlib import Path

from vahead_cli.simulate.driver import DriverParams
from vahead_cli.simulate.road import RoadProfile, RouteSpec, build_route
from vahead_cli.simulate.scenario import (
    BUILTIN_SCENARIOS,
    HP_W,
    Environment,
    Scenario,
    SensorParams,
    Traffic,
    builtin_scenario,
    load_scenario,
    scenario_from_dict,
    scenario_from_toml,
)
from vahead_cli.simulate.simulation import Leader, SimulatedDrive, Track, simulate
from vahead_cli.simulate.truck import MODES, VehicleTrace
from vahead_cli.simulate.truth import TRUTH_SCHEMA, truth_dict, truth_frame, vehicle_truth
from vahead_cli.simulate.vehicle import FRICTION_13L_NM, VehicleParams
from vahead_cli.simulate.writers import (
    FORMATS,
    WrittenDrive,
    format_for_path,
    truth_paths,
    write_drive,
)

__all__ = [
    "BUILTIN_SCENARIOS",
    "FORMATS",
    "FRICTION_13L_NM",
    "HP_W",
    "MODES",
    "TRUTH_SCHEMA",
    "DriverParams",
    "Environment",
    "Leader",
    "RoadProfile",
    "RouteSpec",
    "Scenario",
    "SensorParams",
    "SimulatedDrive",
    "Track",
    "Traffic",
    "VehicleParams",
    "VehicleTrace",
    "WrittenDrive",
    "build_route",
    "builtin_scenario",
    "format_for_path",
    "load_scenario",
    "sample_drive_path",
    "scenario_from_dict",
    "scenario_from_toml",
    "simulate",
    "truth_dict",
    "truth_frame",
    "truth_paths",
    "vehicle_truth",
    "write_drive",
]


def sample_drive_path() -> Path:
    """Path of the bundled sample drive (the thesis route as MCAP ROS 2)."""
    from vahead_cli.sample import SAMPLE_DRIVE

    return SAMPLE_DRIVE
