"""Truck physics of the simulator: engine, driveline, resistances and derived truth values.

Richer than the estimator's model (thesis eq. 3.7): a full-load torque curve with a rated
power, engine friction vs. engine speed, a 12-speed gearbox with a final drive, driveline
efficiency, rotational inertia reflected through the current gear, speed-dependent rolling
resistance, wind, service and auxiliary brakes. Written from scratch: the simulator shares no
code with ``vahead_cli.physics``.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from typing import Final, Literal

import numpy as np

from vahead_cli.arrays import FloatArray

CoastMode = Literal["freewheel", "in_gear"]
COAST_MODES: Final = ("freewheel", "in_gear")

#: Normal gravity at 59° N (Södertälje, the thesis's test route) [m/s²], Somigliana formula.
GRAVITY_MPS2: Final = 9.818
#: Specific gas constant of dry air [J/(kg·K)].
R_AIR_J_PER_KG_K: Final = 287.05
#: Reference speed of the thesis's power and critical-grade definitions (section 5.2) [m/s].
SPEED_80_KMH_MPS: Final = 80.0 / 3.6
#: rad/s per rpm.
RPM_TO_RADPS: Final = 2.0 * math.pi / 60.0

#: A 12-speed automated truck gearbox (Volvo I-Shift AT2412-like ratios, 14.94 ... 1.00).
GEARBOX_12_SPEED: Final = (14.94, 11.73, 9.04, 7.09, 5.54, 4.35, 3.44, 2.70, 2.08, 1.63, 1.27, 1.00)
#: Motoring friction map of a 13 l truck diesel, T_f = c0 + c1·n + c2·n² [N·m], n in 1000 rpm:
#: the quadratic through 120 N·m at 600 rpm, 185 N·m at 1200 rpm and 300 N·m at 1900 rpm
#: (measured heavy-duty friction maps, e.g. Chen–Flynn FMEP fits, rise about quadratically;
#: 13 l: FMEP ≈ 1.2 bar at idle to 2.9 bar at rated speed, T_f = FMEP·V_d/(4π)).
FRICTION_13L_NM: Final = (86.0, 30.9, 43.0)


@dataclass(frozen=True, kw_only=True)
class VehicleParams:
    """One truck: mass, engine, driveline, body and brakes (SI units).

    Parameters
    ----------
    mass_kg
        Static (total) mass [kg].
    rated_power_w
        Engine rated power at ``rated_speed_rpm`` [W] (flywheel, net of engine friction).
    max_torque_nm
        Plateau torque of the full-load curve [N·m]; ``None`` = the torque at which the
        rated power is reached at ``torque_plateau_end_rpm``.
    """

    #: Static mass [kg] (a loaded 40 t tractor + semitrailer).
    mass_kg: float = 40000.0
    #: Rated engine power [W] (350 kW ≈ 480 hp, a common long-haul rating).
    rated_power_w: float = 350e3
    #: Plateau torque [N·m]; absent = rated power / engine speed at the plateau's end.
    max_torque_nm: float | None = None
    #: Start of the full-load torque plateau [rpm] (DC13/DC16 curves: ~1000 rpm).
    torque_plateau_start_rpm: float = 1000.0
    #: End of the plateau, start of the constant-power falloff [rpm] (DC13/DC16: ~1400 rpm).
    torque_plateau_end_rpm: float = 1400.0
    #: Rated engine speed [rpm] (Scania DC13/DC16: 1900 rpm).
    rated_speed_rpm: float = 1900.0
    #: Governor cut-off: full-load torque falls linearly to 0 here [rpm].
    governor_cutoff_rpm: float = 2100.0
    #: Idle speed [rpm]; full-load torque there is half the plateau (turbo not spooled).
    idle_speed_rpm: float = 600.0
    #: Engine friction T_f = T_max·(f0 + f1·n + f2·n²), n in 1000 rpm; defaults give ~0.05·T_max
    #: at idle and ~0.10·T_max at rated speed (motoring ~15 % of rated power, a typical diesel).
    friction_f0: float = 0.03
    friction_f1: float = 0.02
    friction_f2: float = 0.01
    #: Absolute friction map T_f = c0 + c1·n + c2·n² [N·m], n in 1000 rpm; replaces the
    #: f0–f2 fractions when given (e.g. :data:`FRICTION_13L_NM`, 120 → 300 N·m).
    friction_map_nm: tuple[float, float, float] | None = None
    #: Engine + flywheel rotational inertia [kg·m²] (13–16 l truck diesel: 3–4 kg·m²).
    engine_inertia_kgm2: float = 3.5
    #: First-order time constant of a rising engine torque [s] (turbo lag); cuts are instant.
    torque_time_constant_s: float = 0.15
    #: Gearbox ratios, lowest gear first.
    gear_ratios: tuple[float, ...] = GEARBOX_12_SPEED
    #: Final (axle) drive ratio (long-haul trucks: 2.5–3.4).
    final_drive_ratio: float = 2.85
    #: Dynamic wheel radius [m] (315/70R22.5: ~0.49 m).
    wheel_radius_m: float = 0.5
    #: Driveline efficiency gearbox + axle (thesis eq. 3.6 uses ~0.9; trucks 0.9–0.95).
    driveline_efficiency: float = 0.92
    #: Rotational inertia of all wheels and brake drums [kg·m²] (10 wheels × ~12 kg·m²).
    wheel_inertia_kgm2: float = 120.0
    #: Propeller shaft + gearbox output inertia at the axle input [kg·m²].
    driveline_inertia_kgm2: float = 1.0
    #: Gear-shift torque interruption [s] (automated manual gearbox: 0.5–1 s).
    shift_duration_s: float = 0.7
    #: Eco-roll: on downhills the clutch opens (``freewheel``) or the truck stays in gear with
    #: the fuel cut and the engine's drag acting (``in_gear``).
    coast_mode: CoastMode = "freewheel"
    #: Aerodynamic drag coefficient [-] (tractor + semitrailer 0.55–0.7, thesis nominal 0.7).
    cd: float = 0.6
    #: Frontal area [m²] (thesis nominal 10 m²).
    front_area_m2: float = 10.0
    #: Rolling resistance at standstill [-]; c_r(v) = cr0·(1 + cr_speed_slope_spm·v).
    cr0: float = 0.0055
    #: Speed slope of the rolling resistance [s/m] (0.006 s/m: +13 % at 80 km/h).
    cr_speed_slope_spm: float = 0.006
    #: Vehicle length [m], front to rear (tractor + semitrailer: 16.5 m).
    length_m: float = 16.5
    #: Largest service-brake deceleration [m/s²] (EU heavy trucks: ≥ 5 m/s²).
    service_brake_max_decel_mps2: float = 5.0
    #: Auxiliary brake (retarder) force limit [N] (~4000 N·m at the propshaft).
    aux_brake_max_force_n: float = 22000.0
    #: Auxiliary brake power limit [W] (hydraulic retarders: 350–500 kW).
    aux_brake_max_power_w: float = 400e3
    #: Brake force build-up/release rate [N/s] (retarder fill ~0.5–1 s).
    brake_rate_nps: float = 40000.0

    @property
    def plateau_torque_nm(self) -> float:
        """Plateau (maximum) torque of the full-load curve [N·m]."""
        if self.max_torque_nm is not None:
            return self.max_torque_nm
        return self.rated_power_w / (self.torque_plateau_end_rpm * RPM_TO_RADPS)

    @property
    def top_gear(self) -> int:
        """Index of the highest gear (0-based)."""
        return len(self.gear_ratios) - 1

    def problems(self) -> list[str]:
        """Values that make no physical sense, as ``"key = value (expected ...)"`` lines."""
        out: list[str] = []
        positive = (
            "mass_kg",
            "rated_power_w",
            "final_drive_ratio",
            "wheel_radius_m",
            "cd",
            "front_area_m2",
            "length_m",
            "engine_inertia_kgm2",
            "torque_time_constant_s",
            "service_brake_max_decel_mps2",
            "brake_rate_nps",
            "idle_speed_rpm",
        )
        for name in positive:
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                out.append(f"{name} = {value!r} (expected a number > 0)")
        non_negative = (
            "wheel_inertia_kgm2",
            "driveline_inertia_kgm2",
            "shift_duration_s",
            "cr0",
            "cr_speed_slope_spm",
            "aux_brake_max_force_n",
            "aux_brake_max_power_w",
            "friction_f0",
            "friction_f1",
            "friction_f2",
        )
        for name in non_negative:
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                out.append(f"{name} = {value!r} (expected a number >= 0)")
        # Road vehicles: a small car to a 200 t road train, 10 kW to 2 MW; beyond, a typo.
        if (
            self.mass_kg > 0
            and math.isfinite(self.mass_kg)
            and not 500.0 <= self.mass_kg <= 200_000.0
        ):
            out.append(f"mass_kg = {self.mass_kg!r} (expected 500 to 200000)")
        if (
            self.rated_power_w > 0
            and math.isfinite(self.rated_power_w)
            and not 1e4 <= self.rated_power_w <= 2e6
        ):
            out.append(f"rated_power_w = {self.rated_power_w!r} (expected 10000 to 2000000)")
        if not 0.5 <= self.driveline_efficiency <= 1.0:
            out.append(f"driveline_efficiency = {self.driveline_efficiency!r} (expected 0.5 to 1)")
        speeds = (
            self.idle_speed_rpm,
            self.torque_plateau_start_rpm,
            self.torque_plateau_end_rpm,
            self.rated_speed_rpm,
            self.governor_cutoff_rpm,
        )
        if any(b <= a for a, b in itertools.pairwise(speeds)):
            out.append(
                "idle_speed_rpm < torque_plateau_start_rpm < torque_plateau_end_rpm < "
                f"rated_speed_rpm < governor_cutoff_rpm expected, got {speeds}"
            )
        if self.max_torque_nm is not None and not self.max_torque_nm > 0:
            out.append(f"max_torque_nm = {self.max_torque_nm!r} (expected > 0 or absent)")
        ratios = self.gear_ratios
        if (
            not ratios
            or any(not r > 0 for r in ratios)
            or list(ratios) != sorted(ratios, reverse=True)
        ):
            out.append(f"gear_ratios = {list(ratios)} (expected positive, decreasing)")
        if self.friction_map_nm is not None and not all(
            math.isfinite(c) and c >= 0 for c in self.friction_map_nm
        ):
            out.append(f"friction_map_nm = {list(self.friction_map_nm)} (expected numbers >= 0)")
        if self.coast_mode not in COAST_MODES:
            out.append(f"coast_mode = {self.coast_mode!r} (expected one of {COAST_MODES})")
        if self.cr0 * (1.0 + self.cr_speed_slope_spm * 40.0) > 0.05:
            out.append(f"cr0 = {self.cr0!r} (expected a rolling resistance below 0.05)")
        return out


class EngineMap:
    """Tabulated full-load and friction torque of one engine, for fast scalar look-ups.

    Parameters
    ----------
    vehicle
        The truck whose engine is tabulated.
    """

    #: Table resolution [rpm].
    STEP_RPM: Final = 1.0

    def __init__(self, vehicle: VehicleParams) -> None:
        self.max_rpm = vehicle.governor_cutoff_rpm + 400.0
        rpm = np.arange(0.0, self.max_rpm + 2.0, self.STEP_RPM)
        self.full_load_nm: list[float] = full_load_torque_nm(vehicle, rpm).tolist()
        self.friction_nm: list[float] = friction_torque_nm(vehicle, rpm).tolist()
        self._last = len(self.full_load_nm) - 2

    def full_load(self, rpm: float) -> float:
        """Full-load (net flywheel) torque [N·m] at ``rpm`` [rpm]."""
        i = int(rpm)
        if i >= self._last:
            return 0.0
        if i < 0:
            return self.full_load_nm[0]
        tab = self.full_load_nm
        return tab[i] + (rpm - i) * (tab[i + 1] - tab[i])

    def friction(self, rpm: float) -> float:
        """Engine friction torque [N·m] at ``rpm`` [rpm]."""
        i = int(rpm)
        if i >= self._last:
            i = self._last
        elif i < 0:
            i = 0
        tab = self.friction_nm
        return tab[i] + (rpm - i) * (tab[i + 1] - tab[i])


def full_load_torque_nm(vehicle: VehicleParams, rpm: FloatArray | float) -> FloatArray:
    """Full-load net flywheel torque [N·m] vs. engine speed [rpm].

    Half the plateau at idle, linear rise to the plateau, constant-power falloff from the
    plateau's end to the rated speed, linear governor falloff to zero at the cut-off. Below
    idle and above the cut-off the engine delivers nothing.
    """
    n = np.asarray(rpm, dtype=np.float64)
    t_max = vehicle.plateau_torque_nm
    t_rated = vehicle.rated_power_w / (vehicle.rated_speed_rpm * RPM_TO_RADPS)
    knots_rpm = [
        vehicle.idle_speed_rpm,
        vehicle.torque_plateau_start_rpm,
        vehicle.torque_plateau_end_rpm,
    ]
    knots_nm = [0.5 * t_max, t_max, t_max]
    torque = np.interp(n, knots_rpm, knots_nm)
    # Constant power between the plateau's end and the rated speed (capped by the plateau).
    power_region = (n > vehicle.torque_plateau_end_rpm) & (n <= vehicle.rated_speed_rpm)
    with np.errstate(divide="ignore"):
        constant_power = vehicle.rated_power_w / (np.maximum(n, 1.0) * RPM_TO_RADPS)
    torque = np.where(power_region, np.minimum(constant_power, t_max), torque)
    governor = (n > vehicle.rated_speed_rpm) & (n < vehicle.governor_cutoff_rpm)
    fall = (vehicle.governor_cutoff_rpm - n) / (
        vehicle.governor_cutoff_rpm - vehicle.rated_speed_rpm
    )
    torque = np.where(governor, min(t_rated, t_max) * fall, torque)
    torque = np.where(
        (n < vehicle.idle_speed_rpm) | (n >= vehicle.governor_cutoff_rpm), 0.0, torque
    )
    return np.asarray(torque, dtype=np.float64)


def friction_torque_nm(vehicle: VehicleParams, rpm: FloatArray | float) -> FloatArray:
    """Engine friction (drag) torque [N·m] vs. engine speed [rpm]; a quadratic in rpm."""
    n_k = np.asarray(rpm, dtype=np.float64) / 1000.0
    if vehicle.friction_map_nm is not None:
        c0, c1, c2 = vehicle.friction_map_nm
        return np.asarray(c0 + c1 * n_k + c2 * n_k**2, dtype=np.float64)
    value = vehicle.plateau_torque_nm * (
        vehicle.friction_f0 + vehicle.friction_f1 * n_k + vehicle.friction_f2 * n_k**2
    )
    return np.asarray(value, dtype=np.float64)


def air_density_kg_m3(temperature_c: float, pressure_pa: float) -> float:
    """Dry-air density [kg/m³] from temperature [°C] and pressure [Pa] (ideal gas)."""
    return pressure_pa / (R_AIR_J_PER_KG_K * (temperature_c + 273.15))


def rolling_coefficient(vehicle: VehicleParams, speed_mps: float) -> float:
    """Rolling-resistance coefficient c_r(v) = cr0·(1 + k·v) [-] at ``speed_mps`` [m/s]."""
    return vehicle.cr0 * (1.0 + vehicle.cr_speed_slope_spm * speed_mps)


def engine_speed_rpm(vehicle: VehicleParams, speed_mps: float, gear: int) -> float:
    """Engine speed [rpm] with the clutch closed in ``gear`` (0-based) at ``speed_mps``."""
    total = vehicle.gear_ratios[gear] * vehicle.final_drive_ratio
    return speed_mps / vehicle.wheel_radius_m * total / RPM_TO_RADPS


def effective_mass_kg(vehicle: VehicleParams, gear: int | None) -> float:
    """Static mass plus rotating inertia reflected to the wheels [kg].

    Parameters
    ----------
    vehicle
        The truck.
    gear
        Engaged gear (0-based), or ``None`` with the clutch open (engine decoupled).
    """
    r2 = vehicle.wheel_radius_m**2
    mass = (
        vehicle.mass_kg
        + (
            vehicle.wheel_inertia_kgm2
            + vehicle.driveline_inertia_kgm2 * vehicle.final_drive_ratio**2
        )
        / r2
    )
    if gear is not None:
        total = vehicle.gear_ratios[gear] * vehicle.final_drive_ratio
        mass += vehicle.engine_inertia_kgm2 * total**2 / r2
    return mass


def max_wheel_force_n(vehicle: VehicleParams, speed_mps: float) -> tuple[float, int]:
    """Largest net wheel force [N] at ``speed_mps`` over all gears, and that gear (0-based).

    Full-load torque at the gear's engine speed × gear × final drive × efficiency / radius.
    """
    best, best_gear = 0.0, vehicle.top_gear
    for gear in range(len(vehicle.gear_ratios)):
        rpm = engine_speed_rpm(vehicle, speed_mps, gear)
        torque = float(full_load_torque_nm(vehicle, rpm))
        total = vehicle.gear_ratios[gear] * vehicle.final_drive_ratio
        force = torque * total * vehicle.driveline_efficiency / vehicle.wheel_radius_m
        if force > best:
            best, best_gear = force, gear
    return best, best_gear


def critical_grade_pct(
    vehicle: VehicleParams, *, rho_kg_m3: float, wind_mps: float, speed_mps: float
) -> float:
    """Steepest grade [%] on which the truck holds ``speed_mps`` at full load.

    Solves F_max = ½ρC_dA(v + w)² + m g c_r(v) cos α + m g sin α for α, with the head wind
    ``wind_mps`` [m/s] and the speed-dependent rolling resistance; returns 100·tan α.
    """
    force, _ = max_wheel_force_n(vehicle, speed_mps)
    v_air = speed_mps + wind_mps
    drag = 0.5 * rho_kg_m3 * vehicle.cd * vehicle.front_area_m2 * v_air * abs(v_air)
    weight = vehicle.mass_kg * GRAVITY_MPS2
    ratio = (force - drag) / weight
    cr = rolling_coefficient(vehicle, speed_mps)
    # c cos α + sin α = ratio  <=>  sqrt(1 + c²) sin(α + atan c) = ratio
    amplitude = math.hypot(1.0, cr)
    alpha = math.asin(max(-1.0, min(1.0, ratio / amplitude))) - math.atan(cr)
    return 100.0 * math.tan(alpha)
