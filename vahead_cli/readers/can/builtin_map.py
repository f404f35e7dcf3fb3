"""The built-in J1939 signal map: the standard parameters a truck's CAN bus carries.

Every parameter is named by its PGN and SPN (SAE J1939-71), so it is found in any J1939 DBC
that carries SPN attributes, and in vahead's own ``j1939_vahead.dbc`` under the signal name
given here. Frames are matched by PGN whatever their priority and source address; when one
parameter group arrives from several source addresses the one with the most frames is read.

=============================  ================================================  =========
canonical signal               from                                              unit rule
=============================  ================================================  =========
ego_speed_mps                  CCVS1 (65265) SPN 84 wheel-based vehicle speed    km/h ÷ 3.6
ego_engine_speed_rpm           EEC1 (61444) SPN 190 engine speed                 rpm
ego_engine_torque_pct          EEC1 SPN 513 actual engine percent torque         %
ego_engine_torque_nm           SPN 513 × EC1 (65251) SPN 544 reference torque    % × N·m / 100
ego_engine_friction_torque_nm  EEC3 (65247) SPN 514 × SPN 544                    % × N·m / 100
ego_brake_active               CCVS1 SPN 597 brake switch = 1, or EBC1 (61441)   any of them
                               SPN 1121 EBS brake switch = 1, or ERC1 (61440)
                               SPN 520 actual retarder percent torque ≠ 0
ego_mass_kg                    CVW (65136) SPN 1760 gross combination weight     kg
ambient_temperature_c          AMB (65269) SPN 171 ambient air temperature       °C
ambient_pressure_pa            AMB SPN 108 barometric pressure                   kPa × 1000
=============================  ================================================  =========

SPN 513 and 514 are *indicated* torques, as percent of the engine's reference torque SPN 544
(J1939-71): net flywheel torque is their difference, which is exactly what eq. (3.6) of the
thesis takes (engine torque minus friction torque). EC1 is 28 or 39 bytes long and travels as
a multi-packet (TP BAM) message, usually every 5 s or on request; the reference torque is an
engine constant, so the value of the nearest EC1 (the last before, or the first after) is used
for every EEC1/EEC3 frame. EEC1 carries no friction torque: without EEC3 the friction column
is absent (validation then counts it as 0).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Final, Literal

Rule = Literal["linear", "percent_of_reference", "any_active"]
Active = Literal["on", "nonzero"]


@dataclass(frozen=True, kw_only=True)
class J1939Parameter:
    """One standard parameter: its group, SPN, and its signal in vahead's DBC."""

    #: Parameter group acronym (the message name in vahead's DBC).
    group: str
    pgn: int
    spn: int
    #: Signal name in ``j1939_vahead.dbc``.
    signal: str
    #: Unit of the DBC value.
    unit: str

    @property
    def label(self) -> str:
        """``CCVS1.WheelBasedVehicleSpeed (PGN 65265 SPN 84)``."""
        return f"{self.group}.{self.signal} (PGN {self.pgn} SPN {self.spn})"


def _parameter(group: str, pgn: int, spn: int, signal: str, unit: str) -> J1939Parameter:
    """One row of the table below: group, PGN, SPN, DBC signal name, DBC unit."""
    return J1939Parameter(group=group, pgn=pgn, spn=spn, signal=signal, unit=unit)


WHEEL_SPEED: Final = _parameter("CCVS1", 65265, 84, "WheelBasedVehicleSpeed", "km/h")
BRAKE_SWITCH: Final = _parameter("CCVS1", 65265, 597, "BrakeSwitch", "")
ENGINE_SPEED: Final = _parameter("EEC1", 61444, 190, "EngineSpeed", "rpm")
ACTUAL_TORQUE: Final = _parameter("EEC1", 61444, 513, "ActualEnginePercentTorque", "%")
FRICTION_TORQUE: Final = _parameter("EEC3", 65247, 514, "NominalFrictionPercentTorque", "%")
REFERENCE_TORQUE: Final = _parameter("EC1", 65251, 544, "EngineReferenceTorque", "Nm")
EBS_BRAKE_SWITCH: Final = _parameter("EBC1", 61441, 1121, "EBSBrakeSwitch", "")
RETARDER_TORQUE: Final = _parameter("ERC1", 61440, 520, "ActualRetarderPercentTorque", "%")
COMBINATION_WEIGHT: Final = _parameter("CVW", 65136, 1760, "GrossCombinationVehicleWeight", "kg")

AMBIENT_TEMPERATURE: Final = _parameter("AMB", 65269, 171, "AmbientAirTemperature", "°C")
BAROMETRIC_PRESSURE: Final = _parameter("AMB", 65269, 108, "BarometricPressure", "kPa")


@dataclass(frozen=True, kw_only=True)
class BuiltinRule:
    """How one canonical signal follows from J1939 parameters.

    ``linear``: the first input divided by ``divisor``. ``percent_of_reference``: input 1 [%]
    times input 2 (the reference) / 100. ``any_active``: 1 while any input is active (its
    ``active`` entry: ``on`` = the 2-bit state is 1, ``nonzero`` = the value is not 0), 0 while
    all inputs with a value are inactive.
    """

    name: str
    rule: Rule
    inputs: tuple[J1939Parameter, ...]
    #: linear: canonical = DBC value / divisor (km/h -> m/s: 3.6, exact as the simulator's).
    divisor: float = 1.0
    #: any_active: per input, when it counts as active.
    active: tuple[Active, ...] = ()


BUILTIN_RULES: Final[tuple[BuiltinRule, ...]] = (
    BuiltinRule(name="ego_speed_mps", rule="linear", inputs=(WHEEL_SPEED,), divisor=3.6),
    BuiltinRule(name="ego_engine_speed_rpm", rule="linear", inputs=(ENGINE_SPEED,)),
    BuiltinRule(name="ego_engine_torque_pct", rule="linear", inputs=(ACTUAL_TORQUE,)),
    BuiltinRule(
        name="ego_engine_torque_nm",
        rule="percent_of_reference",
        inputs=(ACTUAL_TORQUE, REFERENCE_TORQUE),
    ),
    BuiltinRule(
        name="ego_engine_friction_torque_nm",
        rule="percent_of_reference",
        inputs=(FRICTION_TORQUE, REFERENCE_TORQUE),
    ),
    BuiltinRule(
        name="ego_brake_active",
        rule="any_active",
        inputs=(BRAKE_SWITCH, EBS_BRAKE_SWITCH, RETARDER_TORQUE),
        active=("on", "on", "nonzero"),
    ),
    BuiltinRule(name="ego_mass_kg", rule="linear", inputs=(COMBINATION_WEIGHT,)),
    BuiltinRule(name="ambient_temperature_c", rule="linear", inputs=(AMBIENT_TEMPERATURE,)),
    # kPa -> Pa
    BuiltinRule(
        name="ambient_pressure_pa", rule="linear", inputs=(BAROMETRIC_PRESSURE,), divisor=0.001
    ),
)

BUILTIN_BY_NAME: Final[dict[str, BuiltinRule]] = {r.name: r for r in BUILTIN_RULES}
#: Parameter groups the built-in map reads, for messages.
BUILTIN_GROUPS: Final[tuple[tuple[str, int], ...]] = tuple(
    dict.fromkeys((p.group, p.pgn) for r in BUILTIN_RULES for p in r.inputs)
)
