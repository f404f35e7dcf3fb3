"""Longitudinal vehicle physics of the thesis (chapter 3), the nominal parameters and the switch
that compiles the scalar kernels.

Each relation is written once, as a function of plain scalars (pvlib ``temperature.py`` style)
that the compiled thesis kernel calls per sample; written with arithmetic and numpy ufuncs only,
the same functions take arrays too (the robust method and the Slettengren baseline call them
so). Grades enter in percent (the DriveFrame unit); the road angle α = atan(grade/100) exists
only here, through sin α = u/√(1 + u²) and cos α = 1/√(1 + u²) with u = grade/100.

Model (3.7): F_w − ½ρC_dA v² − m g c_r cos α − m g sin α = m a.

:func:`jit` compiles a kernel with numba when numba is installed and ``VAHEAD_JIT`` is not
``0``; that choice is made once, when this module is imported, and kept in :data:`JIT`.
Without it the same source runs as plain Python (the per-sample reference of the tests).
"""

from __future__ import annotations

import importlib.util
import math
import os
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Final, TypeVar, cast

import numpy as np

from vahead_cli.arrays import FloatArray

#: A scalar or an array of one quantity: every relation here takes either.
Num = TypeVar("Num", float, FloatArray)
_F = TypeVar("_F", bound=Callable[..., Any])

#: The environment variable that turns compilation off (``VAHEAD_JIT=0``), read once at import.
JIT_ENV: Final = "VAHEAD_JIT"


def _jit_wanted() -> bool:
    """Numba installed and ``VAHEAD_JIT`` not ``0``."""
    if os.environ.get(JIT_ENV, "1").strip() == "0":
        return False
    return importlib.util.find_spec("numba") is not None


#: Whether :func:`jit` compiles (decided once, at import; see the module docstring).
JIT: Final = _jit_wanted()


def jit(fn: _F) -> _F:
    """``numba.njit`` (on-disk cache, IEEE division: x/0 → ±inf or NaN) when :data:`JIT`, else
    ``fn`` itself: the same source runs compiled or as plain Python."""
    if not JIT:
        return fn
    import numba

    return cast(_F, numba.njit(cache=True, error_model="numpy", nogil=True)(fn))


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

    def cr_for_mass(self, mass_kg: float) -> float:
        """Rolling resistance coefficient [-] chosen from the last mass estimate (section 4.2).

        Before any estimate exists (NaN) the light value applies.
        """
        return rolling_resistance(mass_kg, self.cr_light, self.cr_heavy, self.heavy_mass_kg)


@jit
def rolling_resistance(
    mass_kg: float, cr_light: float, cr_heavy: float, heavy_mass_kg: float
) -> float:
    """c_r [-] of the 31 t switch (section 4.2): ``cr_heavy`` above ``heavy_mass_kg`` [kg],
    ``cr_light`` at most that or while the mass is unknown (NaN)."""
    return cr_heavy if math.isfinite(mass_kg) and mass_kg > heavy_mass_kg else cr_light


@jit
def sin_cos_grade(grade_pct: Num) -> tuple[Num, Num]:
    """sin α and cos α of the road angle α = atan(grade/100), grade [%] positive uphill.

    sin(atan u) = u/√(1 + u²), cos(atan u) = 1/√(1 + u²): the same values as three library
    calls, without them.
    """
    u = grade_pct / 100.0
    cos_a = 1.0 / np.sqrt(1.0 + u * u)
    return u * cos_a, cos_a


@jit
def specific_road_load_mps2(accel_mps2: Num, grade_pct: Num, cr: float | Num, g_mps2: float) -> Num:
    """a + g sin α + g c_r cos α [m/s²]: the known part of (3.7) divided by mass."""
    sin_a, cos_a = sin_cos_grade(grade_pct)
    return accel_mps2 + g_mps2 * (sin_a + cr * cos_a)


@jit
def kappa_per_m(road_load_mps2: Num, speed_mps: Num) -> Num:
    """κ = (a + g sin α + g c_r cos α) / v² [1/m], eq. (4.1), from the specific road load.

    Equals −ρC_dA/(2m) whenever the wheel force F_w is zero. Defined for v ≠ 0 only: the
    caller keeps v = 0 out.
    """
    return road_load_mps2 / (speed_mps * speed_mps)


@jit
def wheel_force_n(
    mass_kg: float | Num, road_load_mps2: Num, speed_mps: Num, half_rho_cda_kg_m: float
) -> Num:
    """F_w = m(a + g sin α + g c_r cos α) + ½ρC_dA v² [N], eq. (5.1).

    With m_nom it is F_nom (5.2), with the estimated mass the max-force observation (5.8).
    """
    return mass_kg * road_load_mps2 + half_rho_cda_kg_m * (speed_mps * speed_mps)


@jit
def mass_from_kappa_kg(kappa_per_m: float, half_rho_cda_kg_m: float) -> float:
    """Mass [kg] implied by a coasting κ [1/m]: m = −ρC_dA / (2κ), from (4.1) with F_w = 0.

    NaN unless κ is finite and negative.
    """
    if math.isfinite(kappa_per_m) and kappa_per_m < 0:
        return -half_rho_cda_kg_m / kappa_per_m
    return math.nan


@jit
def critical_grade_pct(
    max_force_n: Num, mass_kg: float | Num, cr: float | Num, g_mps2: float, drag_n: float | Num
) -> Num:
    """Critical uphill grade [%], eq. (5.9), small-angle form.

    α_c = F_w,max/(m g) − ½ρC_dA v²/(m g) − c_r: the steepest grade on which the vehicle can
    still hold a non-negative acceleration at full power; ``drag_n`` is the air drag ½ρC_dA v²
    [N] at the speed of interest (80 km/h). Per unit mass (``mass_kg`` = 1) it is the lumped
    form of the robust method and the Slettengren baseline. Defined for m > 0 only: the caller
    keeps other masses out; NaN where an input is NaN.
    """
    mg = mass_kg * g_mps2
    return 100.0 * (max_force_n / mg - drag_n / mg - cr)


@jit
def max_power_w(max_force_n: Num, speed_mps: float) -> Num:
    """P_max = F_w,max · v [W]; the thesis states it at 80 km/h (section 5.2)."""
    return max_force_n * speed_mps


@jit
def hold_last_finite(values: FloatArray, initial: float) -> None:
    """Replace, in place, each non-finite value by the last finite one before it (``initial``
    before the first)."""
    held = initial
    for i in range(values.size):
        if math.isfinite(values[i]):
            held = values[i]
        else:
            values[i] = held


def with_last_finite_held(values: FloatArray) -> FloatArray:
    """A copy of ``values`` with the last finite value carried forward (NaN before the first)."""
    out = np.array(values, dtype=np.float64)
    hold_last_finite(out, math.nan)
    return out


def own_net_wheel_power_w(
    engine_torque_nm: FloatArray,
    friction_torque_nm: FloatArray,
    engine_speed_rpm: FloatArray,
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
