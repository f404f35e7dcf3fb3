"""Canonical signals of a DriveFrame (../shared/DESIGN.md, "Canonical signals").

Every column name ends in its unit. Times are seconds from the log start; missing values are
NaN; grades are percent, positive uphill.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Final, Literal

Kind = Literal["float", "str", "flag"]
Align = Literal["linear", "hold", "nearest"]


@dataclass(frozen=True, kw_only=True)
class Column:
    """One canonical column: unit, kind, whether required, and its default alignment."""

    name: str
    unit: str
    kind: Kind
    meaning: str
    #: "yes", "no", "grade" (one of road/target grade) or "validate" (own-vehicle truth).
    required: Literal["yes", "no", "grade", "validate"]
    #: Default alignment onto the common clock: linear for continuous quantities, hold for
    #: ids, classes and flags (a flag interpolated to 0.5 would be a made-up state).
    align: Align
    #: Plausible physical range [lo, hi] in the column's unit, for unit checks; None = none.
    plausible: tuple[float, float] | None = None


COLUMNS: Final[tuple[Column, ...]] = (
    Column(
        name="ego_speed_mps",
        unit="m/s",
        kind="float",
        required="yes",
        align="linear",
        meaning="own vehicle speed",
        plausible=(-1.0, 45.0),
    ),
    Column(
        name="ego_accel_mps2",
        unit="m/s²",
        kind="float",
        required="no",
        align="linear",
        meaning="own longitudinal acceleration",
        plausible=(-10.0, 5.0),
    ),
    Column(
        name="ego_distance_m",
        unit="m",
        kind="float",
        required="no",
        align="linear",
        meaning="own travelled distance",
    ),
    Column(
        name="road_grade_pct",
        unit="%",
        kind="float",
        required="grade",
        align="linear",
        meaning="road grade at the own vehicle",
        plausible=(-20.0, 20.0),
    ),
    Column(
        name="target_grade_pct",
        unit="%",
        kind="float",
        required="grade",
        align="linear",
        meaning="road grade at the target",
        plausible=(-20.0, 20.0),
    ),
    Column(
        name="target_id",
        unit="",
        kind="str",
        required="yes",
        align="hold",
        meaning="track id of the vehicle directly ahead",
    ),
    Column(
        name="target_range_m",
        unit="m",
        kind="float",
        required="yes",
        align="linear",
        meaning="distance own front to target rear",
        plausible=(0.0, 300.0),
    ),
    Column(
        name="target_range_rate_mps",
        unit="m/s",
        kind="float",
        required="yes",
        align="linear",
        meaning="target speed minus own speed",
        plausible=(-45.0, 45.0),
    ),
    Column(
        name="target_class",
        unit="",
        kind="str",
        required="no",
        align="hold",
        meaning="camera class: truck, bus, car, motorcycle, unknown",
    ),
    Column(
        name="ego_mass_kg",
        unit="kg",
        kind="float",
        required="validate",
        align="hold",
        meaning="own mass from CAN",
        plausible=(1000.0, 100000.0),
    ),
    Column(
        name="ego_engine_torque_nm",
        unit="N·m",
        kind="float",
        required="validate",
        align="linear",
        meaning="actual engine output torque",
        plausible=(-1000.0, 5000.0),
    ),
    Column(
        name="ego_engine_friction_torque_nm",
        unit="N·m",
        kind="float",
        required="no",
        align="linear",
        meaning="engine friction torque",
        plausible=(-500.0, 1000.0),
    ),
    Column(
        name="ego_engine_speed_rpm",
        unit="rpm",
        kind="float",
        required="validate",
        align="linear",
        meaning="engine speed",
        plausible=(0.0, 4000.0),
    ),
    Column(
        name="ego_brake_active",
        unit="0/1",
        kind="flag",
        required="validate",
        align="hold",
        meaning="any service or auxiliary brake applied",
        plausible=(0, 1),
    ),
    Column(
        name="ego_engine_torque_pct",
        unit="%",
        kind="float",
        required="no",
        align="linear",
        meaning="actual torque as percent of reference",
        plausible=(-125.0, 125.0),
    ),
    Column(
        name="ambient_temperature_c",
        unit="°C",
        kind="float",
        required="no",
        align="linear",
        meaning="outside air temperature (J1939 AMB, PGN 65269, SPN 171)",
        plausible=(-60.0, 60.0),
    ),
    Column(
        name="ambient_pressure_pa",
        unit="Pa",
        kind="float",
        required="no",
        align="linear",
        meaning="barometric pressure (J1939 AMB, PGN 65269, SPN 108)",
        plausible=(50_000.0, 110_000.0),
    ),
)

COLUMN_BY_NAME: Final[dict[str, Column]] = {c.name: c for c in COLUMNS}
CANONICAL_NAMES: Final[tuple[str, ...]] = tuple(c.name for c in COLUMNS)
REQUIRED: Final[tuple[str, ...]] = tuple(c.name for c in COLUMNS if c.required == "yes")
GRADE_COLUMNS: Final[tuple[str, ...]] = ("road_grade_pct", "target_grade_pct")
VALIDATE_COLUMNS: Final[tuple[str, ...]] = tuple(
    c.name for c in COLUMNS if c.required == "validate"
)
STRING_COLUMNS: Final[frozenset[str]] = frozenset(c.name for c in COLUMNS if c.kind == "str")
HEAVY_CLASSES: Final[frozenset[str]] = frozenset({"truck", "bus"})
KNOWN_CLASSES: Final[frozenset[str]] = frozenset({"truck", "bus", "car", "motorcycle", "unknown"})
