"""Longitudinal vehicle physics of the thesis (chapter 3) and the nominal parameters.

Pure functions of arrays. Grades enter in percent (the DriveFrame unit) and are converted to
radians here, the only place radians exist: ``alpha_rad = arctan(grade_pct / 100)``.

Model (3.7): F_w − ½ρC_dA v² − m g c_r cos α − m g sin α = m a.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]
ArrayLike = FloatArray | float

#: Speed at which the thesis evaluates power and the critical grade [m/s] (section 5.2).
HIGHWAY_SPEED_MPS = 80.0 / 3.6


@dataclass(frozen=True, kw_only=True)
class VehicleParams:
    """Nominal parameters of the estimated vehicle (thesis Table 4.1).

    Attributes
    ----------
    cd
        Aerodynamic drag coefficient [-]; Table 4.1: 0.7 (range 0.64–1.1, Table 7.2).
    front_area_m2
        Frontal area [m²]; Table 4.1: 10 (range 9–12, Table 7.2).
    rho_kg_m3
        Air density [kg/m³]; Table 4.1: 1.125.
    cr_light
        Rolling resistance coefficient [-] for a vehicle of at most ``heavy_mass_kg``;
        Table 4.1: 0.007.
    cr_heavy
        Rolling resistance coefficient [-] above ``heavy_mass_kg`` (a trailer, extra axles);
        Table 4.1: 0.009.
    heavy_mass_kg
        Mass [kg] above which ``cr_heavy`` applies; 31 t, the Swedish limit for a vehicle
        without trailer (section 4.2).
    g_mps2
        Gravitational acceleration [m/s²]; Table 4.1: 9.82.
    driveline_efficiency
        η of eq. (3.6) for the own vehicle's net wheel power [-]; 0.9 is a typical value for a
        truck gearbox and final drive together (transmission ≈ 0.96–0.98, axle ≈ 0.93–0.96).
    """

    cd: float = 0.7
    front_area_m2: float = 10.0
    rho_kg_m3: float = 1.125
    cr_light: float = 0.007
    cr_heavy: float = 0.009
    heavy_mass_kg: float = 31_000.0
    g_mps2: float = 9.82
    driveline_efficiency: float = 0.9

    @property
    def drag_area_m2(self) -> float:
        """C_d·A [m²]."""
        return self.cd * self.front_area_m2

    @property
    def half_rho_cda_kg_m(self) -> float:
        """½ρC_dA [kg/m], the air-drag force per squared speed."""
        return 0.5 * self.rho_kg_m3 * self.cd * self.front_area_m2

    def cr_for_mass(self, mass_kg: float | None) -> float:
        """Rolling resistance coefficient [-] chosen from the last mass estimate (section 4.2).

        Before any estimate exists the light value applies.
        """
        if mass_kg is not None and np.isfinite(mass_kg) and mass_kg > self.heavy_mass_kg:
            return self.cr_heavy
        return self.cr_light


def grade_to_rad(grade_pct: ArrayLike) -> FloatArray:
    """Road grade [%] (positive uphill) to the road angle α [rad]."""
    return np.arctan(np.asarray(grade_pct, dtype=np.float64) / 100.0)


def specific_road_load_mps2(
    accel_mps2: ArrayLike, grade_pct: ArrayLike, cr: ArrayLike, g_mps2: float
) -> FloatArray:
    """a + g sin α + g c_r cos α [m/s²]: the known part of (3.7) divided by mass."""
    alpha = grade_to_rad(grade_pct)
    return np.asarray(accel_mps2, dtype=np.float64) + g_mps2 * (
        np.sin(alpha) + np.asarray(cr, dtype=np.float64) * np.cos(alpha)
    )


def kappa_per_m(
    speed_mps: ArrayLike, accel_mps2: ArrayLike, grade_pct: ArrayLike, cr: ArrayLike, g_mps2: float
) -> FloatArray:
    """κ = (a + g sin α + g c_r cos α) / v² [1/m], eq. (4.1).

    Equals −ρC_dA/(2m) whenever the wheel force F_w is zero. NaN where v = 0.
    """
    v = np.asarray(speed_mps, dtype=np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        out = specific_road_load_mps2(accel_mps2, grade_pct, cr, g_mps2) / (v * v)
    return np.where(v > 0, out, np.nan)


def wheel_force_n(
    mass_kg: ArrayLike,
    speed_mps: ArrayLike,
    accel_mps2: ArrayLike,
    grade_pct: ArrayLike,
    cr: ArrayLike,
    params: VehicleParams,
) -> FloatArray:
    """F_w = m(a + g sin α + g c_r cos α) + ½ρC_dA v² [N], eq. (5.1); with m_nom it is (5.2)."""
    v = np.asarray(speed_mps, dtype=np.float64)
    return (
        np.asarray(mass_kg, dtype=np.float64)
        * specific_road_load_mps2(accel_mps2, grade_pct, cr, params.g_mps2)
        + params.half_rho_cda_kg_m * v * v
    )


def mass_from_kappa_kg(kappa: float, params: VehicleParams) -> float:
    """Mass [kg] implied by a coasting κ [1/m]: m = −ρC_dA / (2κ), from (4.1) with F_w = 0."""
    if not np.isfinite(kappa) or kappa >= 0:
        return float("nan")
    return -params.half_rho_cda_kg_m / kappa


def critical_grade_pct(
    max_force_n: ArrayLike,
    mass_kg: ArrayLike,
    cr: ArrayLike,
    params: VehicleParams,
    speed_mps: float = HIGHWAY_SPEED_MPS,
) -> FloatArray:
    """Critical uphill grade [%] at ``speed_mps``, eq. (5.9), small-angle form.

    α_c = F_w,max/(m g) − ρC_dA v²/(2 m g) − c_r: the steepest grade on which the vehicle can
    still hold a non-negative acceleration at full power. NaN where an input is unknown.
    """
    f = np.asarray(max_force_n, dtype=np.float64)
    m = np.asarray(mass_kg, dtype=np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        mg = np.where(m > 0, m, np.nan) * params.g_mps2
        alpha = f / mg - params.half_rho_cda_kg_m * speed_mps**2 / mg - np.asarray(cr)
    return np.asarray(100.0 * alpha, dtype=np.float64)


def max_power_w(max_force_n: ArrayLike, speed_mps: float = HIGHWAY_SPEED_MPS) -> FloatArray:
    """P_max = F_w,max · v [W] at the highway speed 80 km/h (section 5.2)."""
    return np.asarray(max_force_n, dtype=np.float64) * speed_mps


def own_net_wheel_power_w(
    engine_torque_nm: ArrayLike,
    friction_torque_nm: ArrayLike,
    engine_speed_rpm: ArrayLike,
    driveline_efficiency: float,
) -> FloatArray:
    """Own vehicle's net wheel power P = (M_engine − M_friction)·ω_engine·η [W], eq. (3.6).

    ω_engine = 2π·rpm/60 [rad/s]. Eq. (3.6) gives the force through the gear ratios and wheel
    radius; multiplied by the wheel speed the ratios cancel, leaving this power.
    """
    omega = 2.0 * np.pi * np.asarray(engine_speed_rpm, dtype=np.float64) / 60.0
    torque = np.asarray(engine_torque_nm, dtype=np.float64) - np.asarray(
        friction_torque_nm, dtype=np.float64
    )
    return torque * omega * driveline_efficiency
