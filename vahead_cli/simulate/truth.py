"""Ground truth of a simulated drive: the truth file (``vahead.truth/1``) and the per-step table.

Definitions (thesis section 5.2; all at v = 80 km/h):

- ``max_force_n``: largest net wheel force over all gears, full-load torque × gear × final
  drive × driveline efficiency / wheel radius;
- ``max_power_w`` = ``max_force_n`` · 80/3.6 — the net wheel power the thesis estimates;
- ``critical_grade_pct``: the grade on which that force just holds 80 km/h, with the mean head
  wind, the true air density and c_r(80 km/h);
- ``cr``: c_r at 80 km/h (``cr0`` and ``cr_speed_slope_spm`` give c_r(v));
- ``c_air`` = ρC_dA/(2m) [1/m] with the true ρ and the static mass;
- ``effective_mass_kg``: static mass plus rotating inertia in top gear.

Drives that use the conditions added for the trust issue (an ACC leader of the target, a
downhill PI, an absolute friction map, a weather front, a map bias) also record per target
``driver`` (``"cruise"``, ``"cruise_dsc"`` or ``"acc_following"``), ``time_gap_s``,
``friction_force_80kmh_n`` (the engine's drag at the wheels in top gear at 80 km/h, what an
in-gear coast adds), ``map_bias_pct``, and, when a front passes, ``rho_kg_m3`` and ``wind_mps``
as the means over the target's track (``critical_grade_pct`` with those). Other drives' truth
files stay as they were.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pandas as pd

from vahead_cli.runfolder.schemas import TRUTH_SCHEMA as TRUTH_SCHEMA
from vahead_cli.simulate.scenario import Environment, Scenario
from vahead_cli.simulate.sensors import TRUCK_LEAD
from vahead_cli.simulate.simulation import SimulatedDrive
from vahead_cli.simulate.truck import MODES, VehicleTrace
from vahead_cli.simulate.vehicle import (
    SPEED_80_KMH_MPS,
    VehicleParams,
    critical_grade_pct,
    effective_mass_kg,
    engine_speed_rpm,
    friction_torque_nm,
    max_wheel_force_n,
    rolling_coefficient,
)


def vehicle_truth(
    vehicle: VehicleParams,
    environment: Environment,
    *,
    rho_kg_m3: float | None = None,
    wind_mps: float | None = None,
) -> dict[str, Any]:
    """The truth keys of one truck (see the module docstring for the definitions).

    ``rho_kg_m3`` and ``wind_mps`` replace the environment's start values (a front's means).
    """
    force_n, gear = max_wheel_force_n(vehicle, SPEED_80_KMH_MPS)
    rho = environment.rho_kg_m3 if rho_kg_m3 is None else rho_kg_m3
    wind = environment.wind_mean_mps if wind_mps is None else wind_mps
    mass = vehicle.mass_kg
    return {
        "mass_kg": mass,
        "max_power_w": force_n * SPEED_80_KMH_MPS,
        "cd": vehicle.cd,
        "front_area_m2": vehicle.front_area_m2,
        "cr": rolling_coefficient(vehicle, SPEED_80_KMH_MPS),
        "cr0": vehicle.cr0,
        "cr_speed_slope_spm": vehicle.cr_speed_slope_spm,
        "c_air": rho * vehicle.cd * vehicle.front_area_m2 / (2.0 * mass),
        "critical_grade_pct": critical_grade_pct(
            vehicle,
            rho_kg_m3=rho,
            wind_mps=wind,
            speed_mps=SPEED_80_KMH_MPS,
        ),
        "coast_mode": vehicle.coast_mode,
        "rho_kg_m3": rho,
        "wind_mps": wind,
        "rated_power_w": vehicle.rated_power_w,
        "max_torque_nm": vehicle.plateau_torque_nm,
        "max_force_n": force_n,
        "force_per_mass_max_mps2": force_n / mass,
        "effective_mass_kg": effective_mass_kg(vehicle, vehicle.top_gear),
        "best_gear_80kmh": gear + 1,
        "driveline_efficiency": vehicle.driveline_efficiency,
    }


def truth_dict(drive: SimulatedDrive) -> dict[str, Any]:
    """The truth file's content: one entry per radar track id of the target truck.

    Cut-in cars are not listed. Each target entry adds ``vehicle_class``, ``t_start_s`` and
    ``t_end_s`` of its track; ``"ego"`` holds the same keys for the own truck.
    """
    scenario = drive.scenario
    target = vehicle_truth(scenario.target, scenario.environment)
    extended = uses_extended_conditions(scenario)
    targets = {}
    for track in drive.truck_tracks:
        entry = target
        if extended:
            track_truth = _track_truth(scenario, track.t_start_s, track.t_end_s)
            entry = {**track_truth, **conditions(scenario)}
        targets[track.track_id] = {
            **entry,
            "vehicle_class": "truck",
            "t_start_s": track.t_start_s,
            "t_end_s": track.t_end_s,
        }
    return {
        "schema": TRUTH_SCHEMA,
        "targets": targets,
        "ego": vehicle_truth(scenario.own, scenario.environment),
        "scenario": scenario.name,
        "seed": drive.seed,
        "duration_s": drive.duration_s,
        "start_time": scenario.start_time,
    }


def uses_extended_conditions(scenario: Scenario) -> bool:
    """Whether the drive uses a condition whose truth keys older truth files lack."""
    return (
        scenario.traffic.target_leader
        or scenario.target_driver.dsc_ki_per_s2 > 0.0
        or scenario.target.friction_map_nm is not None
        or scenario.environment.front_time_s is not None
        or scenario.sensors.map_bias_pct > 0.0
    )


def conditions(scenario: Scenario) -> dict[str, Any]:
    """The target's driver, its engine drag at the wheels and the map bias (truth keys)."""
    vehicle = scenario.target
    driver = scenario.target_driver
    if scenario.traffic.target_leader:
        kind = "acc_following"
    elif driver.dsc_ki_per_s2 > 0.0:
        kind = "cruise_dsc"
    else:
        kind = "cruise"
    top = vehicle.top_gear
    rpm = engine_speed_rpm(vehicle, SPEED_80_KMH_MPS, top)
    ratio = vehicle.gear_ratios[top] * vehicle.final_drive_ratio
    drag_n = (
        float(friction_torque_nm(vehicle, rpm))
        * ratio
        / (vehicle.wheel_radius_m * vehicle.driveline_efficiency)
    )
    return {
        "driver": kind,
        "time_gap_s": driver.time_gap_s,
        "dsc_offset_mps": driver.dsc_offset_mps,
        "friction_force_80kmh_n": drag_n,
        "map_bias_pct": scenario.sensors.map_bias_pct,
    }


def _track_truth(scenario: Scenario, t_start_s: float, t_end_s: float) -> dict[str, Any]:
    """:func:`vehicle_truth` with ρ and the mean wind averaged over ``[t_start_s, t_end_s)``."""
    env = scenario.environment
    if env.front_time_s is None:
        return vehicle_truth(scenario.target, env)
    t = np.arange(t_start_s, t_end_s, 1.0)
    rho = float(np.mean([env.rho_at_kg_m3(x) for x in t]))
    wind = float(np.mean([env.mean_wind_mps(x) for x in t]))
    return vehicle_truth(scenario.target, env, rho_kg_m3=rho, wind_mps=wind)


def truth_frame(drive: SimulatedDrive) -> pd.DataFrame:
    """Per simulation step: the radar's target id and the true state of both trucks.

    ``target_*`` columns always describe the target truck (also while a cut-in car is what
    the radar tracks: then ``target_is_truck`` is 0). ``*_coasting`` is 1 when neither engine nor
    brakes act on the wheels (clutch open, no brake); ``*_full_power`` is 1 at full load with
    the clutch closed, not shifting and the torque within 3 % of the full-load curve.
    """
    columns: dict[str, Any] = {
        "t_s": drive.t_s,
        "target_id": drive.track_id,
        "target_is_truck": (drive.lead_key == TRUCK_LEAD).astype(np.int8),
    }
    for prefix, trace in (("target", drive.target), ("ego", drive.own)):
        columns.update(_vehicle_columns(prefix, trace))
    return pd.DataFrame(columns)


def _vehicle_columns(prefix: str, trace: VehicleTrace) -> dict[str, Any]:
    modes = np.asarray(MODES, dtype=object)
    return {
        f"{prefix}_speed_mps": trace.speed_mps,
        f"{prefix}_accel_mps2": trace.accel_mps2,
        f"{prefix}_grade_pct": trace.grade_pct,
        f"{prefix}_wheel_force_n": trace.wheel_force_n,
        f"{prefix}_coasting": trace.coasting.astype(np.int8),
        f"{prefix}_full_power": trace.full_power.astype(np.int8),
        f"{prefix}_brake_active": trace.brake_active.astype(np.int8),
        f"{prefix}_gear": trace.gear,
        f"{prefix}_mode": modes[trace.mode],
    }
