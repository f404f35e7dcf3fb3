"""One simulated truck: driver, engine, gearbox, brakes and the longitudinal dynamics.

:class:`Truck` steps with a fixed step (the CAN rate, 0.02 s). Each step records the state
at the step's start and the constant acceleration applied over it, so that exactly

    m_eff · a = F_w − F_air − F_roll − F_grade,   v[k+1] = v[k] + a[k]·dt,

with F_w the wheel force of engine and brakes, F_air = ½ρC_dA(v + w)|v + w| with the head
wind w, F_roll = m g c_r(v) cos α, F_grade = m g sin α, α the mean slope under the truck
and m_eff the static mass plus the rotating inertia reflected through the engaged gear.
The scalar loop is written for speed (plain floats, local look-ups): an hour of two trucks
takes a few seconds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Final

import numpy as np
import numpy.typing as npt

from vahead_cli.arrays import FloatArray
from vahead_cli.simulate.driver import DriverParams
from vahead_cli.simulate.road import SPACING_M, RoadProfile
from vahead_cli.simulate.vehicle import (
    GRAVITY_MPS2,
    RPM_TO_RADPS,
    EngineMap,
    VehicleParams,
    effective_mass_kg,
)

#: Driving modes recorded per step (``VehicleTrace.mode``), index = code.
MODES: Final = (
    "cruise",
    "full_power",
    "coast_freewheel",
    "coast_in_gear",
    "aux_brake",
    "service_brake",
    "shift",
)
_CRUISE, _FULL, _FREEWHEEL, _IN_GEAR, _AUX, _SERVICE, _SHIFT = range(7)

#: Full power needs the actual torque within this fraction of the full-load torque (the
#: torque lags the pedal by ~3 time constants after a shift or a pedal step).
FULL_LOAD_FRACTION: Final = 0.97
#: Time constant of the engine speed falling to idle with the clutch open [s].
ENGINE_SPEED_TIME_CONSTANT_S: Final = 0.5
#: Limits of the PI integrator [-] (anti-windup).
INTEGRATOR_LIMITS: Final = (-0.3, 1.0)
#: Safety margin above the downshift speed when choosing a gear [rpm].
GEAR_MARGIN_RPM: Final = 60.0
#: Order of the values recorded per step (the fields of VehicleTrace).
_RECORD_FIELDS: Final = (
    "position_m", "speed_mps", "accel_mps2", "grade_pct", "wheel_force_n", "drive_force_n",
    "brake_force_n", "air_force_n", "roll_force_n", "grade_force_n", "effective_mass_kg",
    "wind_mps", "gear", "engine_speed_rpm", "engine_torque_nm", "friction_torque_nm",
    "brake_active", "coasting", "full_power", "mode",
)  # fmt: skip


@dataclass(frozen=True, kw_only=True)
class VehicleTrace:
    """Everything a truck did, one value per simulation step (state at the step's start).

    Forces [N] are positive forwards for ``wheel_force_n`` / ``drive_force_n`` and positive
    as resistances for the others; ``accel_mps2`` is the constant acceleration of the step.
    """

    position_m: FloatArray
    speed_mps: FloatArray
    accel_mps2: FloatArray
    #: Mean grade under the truck [%] (the slope of the grade force).
    grade_pct: FloatArray
    wheel_force_n: FloatArray
    drive_force_n: FloatArray
    brake_force_n: FloatArray
    air_force_n: FloatArray
    roll_force_n: FloatArray
    grade_force_n: FloatArray
    effective_mass_kg: FloatArray
    wind_mps: FloatArray
    #: Engaged (or preselected) gear, 1 = lowest.
    gear: npt.NDArray[np.int64]
    engine_speed_rpm: FloatArray
    #: Actual (indicated) engine torque [N·m]; net flywheel torque = this − friction.
    engine_torque_nm: FloatArray
    friction_torque_nm: FloatArray
    brake_active: npt.NDArray[np.bool_]
    coasting: npt.NDArray[np.bool_]
    full_power: npt.NDArray[np.bool_]
    #: Index into :data:`MODES`.
    mode: npt.NDArray[np.int64]


class Truck:
    """A truck with its driver, stepped by :meth:`step` once per ``dt_s``.

    Parameters
    ----------
    vehicle, driver
        The truck and its driver.
    road
        The road (long enough for the whole drive).
    wind_mps
        Head-wind component per step [m/s] (mean + gusts), at least ``n_steps`` values.
    rho_kg_m3
        Air density per step [kg/m³], at least ``n_steps`` values.
    dt_s
        Step [s].
    n_steps
        Number of steps to record.
    x0_m, v0_mps
        Initial front position [m] and speed [m/s].
    """

    def __init__(
        self,
        *,
        vehicle: VehicleParams,
        driver: DriverParams,
        road: RoadProfile,
        wind_mps: list[float],
        rho_kg_m3: list[float],
        dt_s: float,
        n_steps: int,
        x0_m: float,
        v0_mps: float,
    ) -> None:
        self.vehicle = vehicle
        self.driver = driver
        self.engine = EngineMap(vehicle)
        self._elev: list[float] = road.elevation_m.tolist()
        self._elev_last = len(self._elev) - 2
        self._wind = wind_mps
        self._dt = dt_s
        self._n = n_steps
        self._k = 0
        m = vehicle.mass_kg
        self._m = m
        self._mg = m * GRAVITY_MPS2
        cd, area = vehicle.cd, vehicle.front_area_m2
        self._half_rho_cda = [0.5 * rho * cd * area for rho in rho_kg_m3]
        self._length = vehicle.length_m
        self._total_ratio = [g * vehicle.final_drive_ratio for g in vehicle.gear_ratios]
        # rpm per m/s in each gear
        self._rpm_per_mps = [t / vehicle.wheel_radius_m / RPM_TO_RADPS for t in self._total_ratio]
        self._force_per_nm = [t / vehicle.wheel_radius_m for t in self._total_ratio]
        self._m_eff_open = effective_mass_kg(vehicle, None)
        self._m_eff_gear = [effective_mass_kg(vehicle, g) for g in range(len(self._total_ratio))]
        self._alpha_torque = 1.0 - math.exp(-dt_s / vehicle.torque_time_constant_s)
        self._alpha_rpm = 1.0 - math.exp(-dt_s / ENGINE_SPEED_TIME_CONSTANT_S)
        self._freewheel = vehicle.coast_mode == "freewheel"
        # state
        self.x = x0_m
        self.v = v0_mps
        self.gear = self._part_load_gear(v0_mps)
        self.rpm = self._rpm_per_mps[self.gear] * v0_mps
        self._shift_left = 0.0
        self._shift_from_rpm = 0.0
        self._shift_to = self.gear
        self._hold = driver.shift_hold_s
        self._coast_timer = 0.0
        self._coasting = False
        self._f_aux = 0.0
        self._f_srv = 0.0
        self._dsc_integ = 0.0
        self.last_accel = 0.0
        self.torque_nm, self._integ = self._steady_torque(rho_kg_m3[0])
        # records: one tuple per step, in the order of _RECORD_FIELDS
        self._rows: list[tuple[float, ...]] = []

    @property
    def n_steps(self) -> int:
        """Number of steps the truck records."""
        return self._n

    def _steady_torque(self, rho_kg_m3: float) -> tuple[float, float]:
        """Engine torque [N·m] and throttle [-] that hold the initial speed (no transient)."""
        veh = self.vehicle
        v = self.v
        sine = self._sine(self.x)
        v_air = v + self._wind[0]
        resistance = (
            0.5 * rho_kg_m3 * veh.cd * veh.front_area_m2 * v_air * abs(v_air)
            + self._mg * veh.cr0 * (1.0 + veh.cr_speed_slope_spm * v) * math.sqrt(1 - sine**2)
            + self._mg * sine
        )
        friction = self.engine.friction(self.rpm)
        full_load = self.engine.full_load(self.rpm)
        if resistance <= 0.0:
            return 0.0, 0.0
        net = resistance / (self._force_per_nm[self.gear] * veh.driveline_efficiency)
        throttle = min(1.0, (net + friction) / (full_load + friction))
        return throttle * (full_load + friction), throttle

    def _part_load_gear(self, speed_mps: float) -> int:
        """Highest gear whose engine speed stays above the part-load downshift speed."""
        floor_rpm = self.driver.downshift_part_rpm + GEAR_MARGIN_RPM
        for gear in range(len(self._rpm_per_mps) - 1, -1, -1):
            if self._rpm_per_mps[gear] * speed_mps >= floor_rpm:
                return gear
        return 0

    def _sine(self, x_front_m: float) -> float:
        """Sine of the mean slope under the truck with its front at ``x_front_m`` [-]."""
        elev = self._elev
        last = self._elev_last
        xf = x_front_m / SPACING_M
        i = int(xf)
        i = 0 if i < 0 else (last if i > last else i)
        h_front = elev[i] + (xf - i) * (elev[i + 1] - elev[i])
        xr = xf - self._length / SPACING_M
        j = int(xr)
        j = 0 if j < 0 else (last if j > last else j)
        h_rear = elev[j] + (xr - j) * (elev[j + 1] - elev[j])
        return (h_front - h_rear) / self._length

    def _reference_speed(self, v: float, gap_m: float, lead_speed_mps: float) -> float:
        """Cruise set speed, or the ACC's reference behind the vehicle ahead [m/s]."""
        drv = self.driver
        v_set = drv.set_speed_mps
        v_ref = v_set
        if gap_m < math.inf:
            desired_gap = drv.standstill_gap_m + drv.time_gap_s * v
            v_ref = lead_speed_mps + drv.gap_gain_per_s * (gap_m - desired_gap)
            if v_ref > v_set:
                v_ref = v_set
            elif v_ref < 0.0:
                v_ref = 0.0
        return v_ref

    def _brake_demand(self, v: float, v_ref: float) -> float:
        """Deceleration demand [m/s²]: downhill speed control and ACC overspeed."""
        drv = self.driver
        decel = 0.0
        over = v - drv.set_speed_mps - drv.dsc_offset_mps
        if drv.dsc_ki_per_s2 > 0.0:
            integ = self._dsc_integ + over * self._dt
            self._dsc_integ = integ if integ > 0.0 else 0.0
            demand = drv.dsc_gain_per_s * over + drv.dsc_ki_per_s2 * self._dsc_integ
            if demand > 0.0:
                decel = demand
        elif over > 0.0:
            decel = drv.dsc_gain_per_s * over
        over = v - v_ref - drv.acc_brake_margin_mps
        if over > 0.0:
            acc_decel = drv.acc_brake_gain_per_s * over
            if acc_decel > decel:
                decel = acc_decel
        return decel

    def _throttle(self, error: float, braking: bool, shifting: bool) -> float:
        """Throttle [-]: PI with conditional integration, eco-roll coasting."""
        drv = self.driver
        dt = self._dt
        if braking:
            throttle = 0.0
            self._coasting = False
            self._coast_timer = 0.0
            if self._integ > 0.0:
                self._integ = 0.0
        elif self._coasting:
            throttle = 0.0
            if error > drv.coast_exit_error_mps:
                self._coasting = False
                self._coast_timer = 0.0
                self._integ = 0.0
                throttle = min(1.0, max(0.0, drv.kp_per_mps * error))
        else:
            raw = drv.kp_per_mps * error + self._integ
            if not shifting and not ((raw >= 1.0 and error > 0.0) or (raw <= 0.0 and error < 0.0)):
                integ = self._integ + drv.ki_per_m * error * dt
                lo, hi = INTEGRATOR_LIMITS
                self._integ = hi if integ > hi else (lo if integ < lo else integ)
                raw = drv.kp_per_mps * error + self._integ
            throttle = 1.0 if raw > 1.0 else (0.0 if raw < 0.0 else raw)
            if raw <= 0.0:
                self._coast_timer += dt
                if self._coast_timer >= drv.coast_entry_delay_s:
                    self._coasting = True
                    throttle = 0.0
            else:
                self._coast_timer = 0.0
        return throttle

    def _gearbox(
        self, v: float, throttle: float, shifting: bool, freewheel: bool
    ) -> tuple[float, bool, bool]:
        """Engine speed [rpm], clutch closed, shifting: shifts with a torque interruption,
        preselection while freewheeling."""
        veh = self.vehicle
        drv = self.driver
        dt = self._dt
        rpm_per_mps = self._rpm_per_mps
        if shifting:
            self._shift_left -= dt
            target_rpm = rpm_per_mps[self._shift_to] * v
            progress = 1.0 - max(self._shift_left, 0.0) / veh.shift_duration_s
            rpm = self._shift_from_rpm + progress * (target_rpm - self._shift_from_rpm)
            if self._shift_left <= 1e-12:
                self._shift_left = 0.0
                self.gear = self._shift_to
                self._hold = 0.0
            return rpm, False, shifting
        if freewheel:
            self.gear = self._part_load_gear(v)
            rpm = self.rpm + (veh.idle_speed_rpm - self.rpm) * self._alpha_rpm
            return rpm, False, shifting
        gear = self.gear
        rpm = rpm_per_mps[gear] * v
        self._hold += dt
        full = throttle >= 0.95
        up_rpm = drv.upshift_full_rpm if full else drv.upshift_part_rpm
        down_rpm = drv.downshift_full_rpm if full else drv.downshift_part_rpm
        target = gear
        if self._hold >= drv.shift_hold_s or rpm < veh.idle_speed_rpm + 100.0:
            if rpm > up_rpm and gear < len(rpm_per_mps) - 1:
                if rpm_per_mps[gear + 1] * v >= down_rpm + GEAR_MARGIN_RPM:
                    target = gear + 1
            elif rpm < down_rpm and gear > 0:
                target = gear - 1
                while target > 0 and rpm_per_mps[target] * v < down_rpm + GEAR_MARGIN_RPM:
                    target -= 1
        if target != gear and veh.shift_duration_s > 0.0:
            self._shift_left = veh.shift_duration_s
            self._shift_from_rpm = rpm
            self._shift_to = target
            return rpm, False, True
        self.gear = target
        return rpm_per_mps[target] * v, True, shifting

    def _brake_forces(self, braking: bool, decel: float, v: float) -> tuple[float, float]:
        """Retarder and service-brake forces [N], rate limited towards their commands."""
        veh = self.vehicle
        f_aux = self._f_aux
        f_srv = self._f_srv
        if braking or f_aux > 0.0 or f_srv > 0.0:
            aux_cmd = srv_cmd = 0.0
            if braking:
                demand = decel * self._m
                aux_cap = min(veh.aux_brake_max_force_n, veh.aux_brake_max_power_w / max(v, 1.0))
                aux_cmd = min(demand, aux_cap)
                srv_cmd = min(demand - aux_cmd, veh.service_brake_max_decel_mps2 * self._m)
            step_n = veh.brake_rate_nps * self._dt
            if aux_cmd > f_aux:
                f_aux = min(aux_cmd, f_aux + step_n)
            else:
                f_aux = max(aux_cmd, f_aux - step_n)
            if srv_cmd > f_srv:
                f_srv = min(srv_cmd, f_srv + step_n)
            else:
                f_srv = max(srv_cmd, f_srv - step_n)
            self._f_aux, self._f_srv = f_aux, f_srv
        return f_aux, f_srv

    def step(self, gap_m: float, lead_speed_mps: float) -> None:
        """Advance one step with the vehicle ahead at ``gap_m`` [m] (``inf`` = none)."""
        k = self._k
        if k >= self._n:
            raise IndexError(f"truck stepped beyond its {self._n} recorded steps")
        veh = self.vehicle
        dt = self._dt
        v = self.v
        sine = self._sine(self.x)
        cosine = math.sqrt(1.0 - sine * sine)

        v_ref = self._reference_speed(v, gap_m, lead_speed_mps)
        error = v_ref - v
        decel = self._brake_demand(v, v_ref)
        braking = decel > 0.0
        shifting = self._shift_left > 0.0
        throttle = self._throttle(error, braking, shifting)
        freewheel = self._coasting and self._freewheel
        rpm, clutch, shifting = self._gearbox(v, throttle, shifting, freewheel)
        engine = self.engine

        # --- engine torque
        friction = engine.friction(rpm)
        gear = self.gear
        full_power = False
        if clutch:
            full_load = engine.full_load(rpm)
            command = throttle * (full_load + friction)
            # rising torque lags (turbo, fuel limiter); a cut is immediate (injection stops)
            torque = self.torque_nm
            torque = (
                command if command <= torque else torque + (command - torque) * self._alpha_torque
            )
            net = torque - friction
            if net >= 0.0:
                drive = net * self._force_per_nm[gear] * veh.driveline_efficiency
            else:
                drive = net * self._force_per_nm[gear] / veh.driveline_efficiency
            full_power = throttle >= 1.0 and torque >= FULL_LOAD_FRACTION * (full_load + friction)
            m_eff = self._m_eff_gear[gear]
        else:
            torque = friction  # the engine holds its speed: zero net flywheel torque
            drive = 0.0
            m_eff = self._m_eff_open
        self.torque_nm = torque
        self.rpm = rpm

        f_aux, f_srv = self._brake_forces(braking, decel, v)
        brake = f_aux + f_srv

        # --- resistances and the step
        wind = self._wind[k]
        v_air = v + wind
        f_air = self._half_rho_cda[k] * v_air * abs(v_air)
        f_roll = self._mg * veh.cr0 * (1.0 + veh.cr_speed_slope_spm * v) * cosine
        f_grade = self._mg * sine
        wheel = drive - brake
        accel = (wheel - f_air - f_roll - f_grade) / m_eff

        if f_srv > 0.0:
            mode = _SERVICE
        elif f_aux > 0.0:
            mode = _AUX
        elif shifting:
            mode = _SHIFT
        elif not clutch:
            mode = _FREEWHEEL
        elif throttle <= 0.0:
            mode = _IN_GEAR
        elif full_power:
            mode = _FULL
        else:
            mode = _CRUISE

        self._rows.append(
            (
                self.x, v, accel, 100.0 * sine / cosine, wheel, drive, brake, f_air, f_roll,
                f_grade, m_eff, wind, gear + 1, rpm, torque, friction, brake > 0.0,
                drive == 0.0 and brake == 0.0, full_power, mode,
            )
        )  # fmt: skip

        self.x += v * dt + 0.5 * accel * dt * dt
        self.v = v + accel * dt
        self.last_accel = accel
        self._k = k + 1

    def trace(self) -> VehicleTrace:
        """The recorded steps as arrays."""
        if self._k != self._n:
            raise RuntimeError(f"truck recorded {self._k} of {self._n} steps")
        table = np.array(self._rows, dtype=np.float64).reshape(self._n, len(_RECORD_FIELDS))
        values: dict[str, npt.NDArray[np.generic]] = {}
        for name, col in zip(_RECORD_FIELDS, table.T, strict=True):
            if name in ("gear", "mode"):
                values[name] = col.astype(np.int64)
            elif name in ("brake_active", "coasting", "full_power"):
                values[name] = col != 0.0
            else:
                values[name] = np.ascontiguousarray(col)
        return VehicleTrace(**values)  # type: ignore[arg-type]
