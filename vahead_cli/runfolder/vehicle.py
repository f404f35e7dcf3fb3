"""The vehicle file (TOML, ``--vehicle FILE``, docs/validation.md): what is known about a
truck besides its log — nominal parameters, η of eq. (3.6) and the full-load torque curve.

Read and checked here; what the estimators make of it lives with them
(:func:`vahead_cli.apps.validation.with_vehicle`).
"""

from __future__ import annotations

import math
import sys
from collections.abc import Mapping
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any, Final

import numpy as np
import numpy.typing as npt

from vahead_cli.arrays import FloatArray
from vahead_cli.errors import InputFileError
from vahead_cli.physics import VehicleParams
from vahead_cli.runfolder.files import read_text_file

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib


@dataclass(frozen=True, kw_only=True)
class FullLoadCurve:
    """Full-load net flywheel torque [N·m] against engine speed [rpm], linear between knots."""

    rpm: tuple[float, ...]
    torque_nm: tuple[float, ...]
    #: "vehicle file" or "drive" (estimated from the drive's upper envelope).
    source: str

    def torque_at_nm(self, engine_speed_rpm: npt.ArrayLike) -> FloatArray:
        """Full-load torque [N·m] at each engine speed; NaN outside the curve's range."""
        x = np.asarray(engine_speed_rpm, dtype=np.float64)
        return np.interp(x, self.rpm, self.torque_nm, left=np.nan, right=np.nan)

    @property
    def peak_torque_nm(self) -> float:
        """Largest full-load torque [N·m]."""
        return float(max(self.torque_nm))


@dataclass(frozen=True, kw_only=True)
class OwnVehicle:
    """What is known about the own truck besides its CAN log (``--vehicle FILE``)."""

    #: Nominal parameters for the estimator and η of eq. (3.6).
    params: VehicleParams = field(default_factory=VehicleParams)
    #: Full-load net torque curve; None = estimate it from the drive.
    full_load: FullLoadCurve | None = None
    #: The file it came from, or "defaults".
    source: str = "defaults"
    #: Names of the ``params`` fields the file set (the rest are Table 4.1 defaults).
    given: frozenset[str] = frozenset()


_PARAM_KEYS: Final = frozenset(f.name for f in fields(VehicleParams))


#: Ranges beyond which a vehicle-file value is a typo or a unit mistake, not a vehicle: C_d
#: of road vehicles 0.2–1.5 (Table 7.2: 0.64–1.1 for trucks), frontal areas 1–15 m² (Table
#: 7.2: 9–12), air density 0.9–1.5 kg/m³ (−40…+50 °C, sea level to 2500 m), g 9.76–9.84 m/s²
#: (equator to pole, with altitude).
_PLAUSIBLE: Final = {
    "cd": (0.2, 1.5),
    "front_area_m2": (1.0, 15.0),
    "rho_kg_m3": (0.9, 1.5),
    "g_mps2": (9.76, 9.84),
}


def parse_vehicle(
    doc: Mapping[str, Any], *, where: str, base: VehicleParams | None = None
) -> OwnVehicle:
    """Build an :class:`OwnVehicle` from a parsed vehicle file.

    Keys (all optional): every field of :class:`~vahead_cli.physics.VehicleParams`
    (``driveline_efficiency``, ``cd``, ``front_area_m2``, ``rho_kg_m3``, ``cr_light``,
    ``cr_heavy``, ``heavy_mass_kg``, ``g_mps2``); ``cr`` sets both c_r values (no 31 t
    switch); ``full_load_curve`` = ``[[rpm, N·m], ...]`` of the net flywheel torque, at least
    two points with increasing engine speed; ``name`` (text, ignored).

    Raises
    ------
    InputFileError
        An unknown key, a value of the wrong type or out of its physical range.
    """
    params = base or VehicleParams()
    changes: dict[str, float] = {}
    curve: FullLoadCurve | None = None
    for key, value in doc.items():
        if key == "name":
            continue
        if key == "full_load_curve":
            curve = _parse_curve(value, f"{where}: full_load_curve")
            continue
        if key != "cr" and key not in _PARAM_KEYS:
            allowed = ", ".join(sorted({*_PARAM_KEYS, "cr", "full_load_curve", "name"}))
            raise InputFileError(f"{where}: unknown key {key!r} (expected one of {allowed})")
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise InputFileError(f"{where}: {key} = {value!r}, expected a number")
        number = float(value)
        if not (math.isfinite(number) and number > 0):
            raise InputFileError(f"{where}: {key} = {value!r}, expected a positive number")
        if key == "cr":
            changes["cr_light"] = changes["cr_heavy"] = number
        else:
            changes[key] = number
    if "driveline_efficiency" in changes and not 0.5 <= changes["driveline_efficiency"] <= 1.0:
        eta = changes["driveline_efficiency"]
        raise InputFileError(f"{where}: driveline_efficiency = {eta!r}, expected 0.5 to 1")
    for key in ("cr", "cr_light", "cr_heavy"):
        value = doc.get(key)
        if isinstance(value, int | float) and not isinstance(value, bool) and value >= 0.05:
            raise InputFileError(f"{where}: {key} = {value!r}, expected a c_r below 0.05")
    both = sorted({"cr_light", "cr_heavy"} & set(doc))
    if "cr" in doc and both:
        raise InputFileError(f"{where}: cr sets both c_r values; give it or {' and '.join(both)}")
    for key, (lo, hi) in _PLAUSIBLE.items():
        if key in changes and not lo <= changes[key] <= hi:
            raise InputFileError(f"{where}: {key} = {doc[key]!r}, expected {lo:g} to {hi:g}")
    return OwnVehicle(
        params=replace(params, **changes),
        full_load=curve,
        source=where,
        given=frozenset(changes),
    )


def _parse_curve(value: Any, where: str) -> FullLoadCurve:
    if not isinstance(value, list) or len(value) < 2:
        raise InputFileError(f"{where} = {value!r}, expected at least two [rpm, N·m] pairs")
    rpm: list[float] = []
    torque: list[float] = []
    for i, pair in enumerate(value):
        ok = (
            isinstance(pair, list)
            and len(pair) == 2
            and all(isinstance(p, int | float) and not isinstance(p, bool) for p in pair)
        )
        if not ok:
            raise InputFileError(f"{where}[{i}] = {pair!r}, expected [rpm, N·m]")
        r, m = float(pair[0]), float(pair[1])
        if not (math.isfinite(r) and math.isfinite(m) and r > 0 and m >= 0):
            raise InputFileError(f"{where}[{i}] = {pair!r}, expected rpm > 0 and N·m >= 0")
        if rpm and r <= rpm[-1]:
            raise InputFileError(
                f"{where}[{i}]: engine speed {r:g} rpm after {rpm[-1]:g} rpm, expected increasing"
            )
        rpm.append(r)
        torque.append(m)
    if max(torque) <= 0:
        raise InputFileError(f"{where}: every torque is 0, expected a full-load curve")
    return FullLoadCurve(rpm=tuple(rpm), torque_nm=tuple(torque), source="vehicle file")


def load_vehicle_file(path: Path, base: VehicleParams | None = None) -> OwnVehicle:
    """Read a vehicle file (TOML, keys: :func:`parse_vehicle`).

    Raises
    ------
    InputFileError
        Missing, unreadable, not TOML, or a key or value :func:`parse_vehicle` refuses.
    """
    text = read_text_file(path, error=InputFileError, what="vehicle file")
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise InputFileError(f"{path}: not valid TOML ({err})") from err
    return parse_vehicle(doc, where=str(path), base=base)
