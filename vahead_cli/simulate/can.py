"""The own truck's J1939 CAN bus of a simulated drive, as ASAM MDF 4 or Vector BLF.

The frames carry exactly the samples of the ``/vehicle/ego`` topic (50 Hz), encoded with the
J1939 DBC vahead ships (``vahead_cli/data/j1939_vahead.dbc``):

=====  ======  ==  ========  =====================================================
group  PGN     SA  rate      contents
=====  ======  ==  ========  =====================================================
EEC1   61444   00  50 Hz     actual engine percent torque (SPN 513), engine speed
EEC3   65247   00  50 Hz     nominal friction percent torque (SPN 514)
CCVS1  65265   17  50 Hz     wheel-based vehicle speed (SPN 84), brake switch (597)
EBC1   61441   0B  50 Hz     EBS brake switch (SPN 1121)
CVW    65136   0B  1 Hz      gross combination vehicle weight (SPN 1760)
AMB    65269   17  1 Hz      barometric pressure (SPN 108), ambient air temperature
                             (SPN 171): the drive's air, across its front
EC1    65251   00  0.2 Hz    reference torque (SPN 544) and the engine map points,
                             39 bytes as a TP BAM: TP.CM, then 6 TP.DT 50 ms apart
=====  ======  ==  ========  =====================================================

Every frame of one 20 ms cycle carries the cycle's stamp, so the log decodes to the very
samples the MCAP holds (a real bus would spread them over the cycle); J1939's nominal rates
(CCVS1 100 ms, EEC3 250 ms) are exceeded for the same reason. Fields the simulator does not
model are sent as J1939 "not available" (all ones).

Percent torques are relative to the reference torque, which J1939 gives in whole N·m: the
plateau torque rounded. With an integer plateau torque (``max_torque_nm``) the decoded
torques equal the ``/vehicle/ego`` ones to float precision; otherwise they differ by the
rounding, at most 0.5 N·m / plateau (≤ 0.03 % for trucks). Speed (1/256 km/h), engine speed
(0.125 rpm), torque (1 %) and mass (10 kg) resolutions are those the CAN sensor model already
quantises to.

Writers: asammdf for MDF 4.10 bus logging (``CAN_DataFrame`` records in one ASAM
bus-logging channel group; the DBC is not attached, since asammdf would then also store every
signal it decodes with canmatrix), python-can's ``BLFWriter`` for BLF.
"""

from __future__ import annotations

from dataclasses import dataclass
from datetime import datetime, timezone
from importlib import resources
from pathlib import Path
from typing import Any, Final

import numpy as np
import numpy.typing as npt

from vahead_cli.arrays import ByteArray, FloatArray, IntArray
from vahead_cli.errors import MissingExtraError
from vahead_cli.simulate.simulation import SimulatedDrive
from vahead_cli.simulate.vehicle import RPM_TO_RADPS

DBC_NAME: Final = "j1939_vahead.dbc"
#: Source addresses (J1939 preferred addresses): engine #1, instrument cluster, brakes.
ENGINE_SA: Final = 0x00
CLUSTER_SA: Final = 0x17
BRAKES_SA: Final = 0x0B
#: Period of CVW [ns] (1 s) and of the EC1 broadcast [ns] (5 s, a common engine setting).
CVW_PERIOD_NS: Final = 1_000_000_000
#: Period of AMB [ns] (J1939-71: 1 s).
AMB_PERIOD_NS: Final = 1_000_000_000
EC1_PERIOD_NS: Final = 5_000_000_000
#: Gap between BAM packets [ns] (J1939-21: 50–200 ms).
BAM_GAP_NS: Final = 50_000_000
#: Bus channel the frames are logged on (MDF/BLF count from 1).
BUS_CHANNEL: Final = 1
_TP_CM: Final = 0x1CECFF00 | ENGINE_SA
_TP_DT: Final = 0x1CEBFF00 | ENGINE_SA


@dataclass(frozen=True, kw_only=True)
class CanFrames:
    """The own vehicle's frames in time order."""

    #: Frame times [ns from the drive start].
    t_ns: IntArray
    #: 29-bit identifiers.
    can_id: npt.NDArray[np.uint32]
    #: Payloads (frames, 8).
    data: ByteArray

    def __len__(self) -> int:
        return len(self.t_ns)


def dbc_path() -> Path:
    """The J1939 DBC the frames are encoded with."""
    return Path(str(resources.files("vahead_cli") / "data" / DBC_NAME))


def reference_torque_nm(drive: SimulatedDrive) -> int:
    """EC1 reference torque [N·m]: the plateau torque, in whole N·m as J1939 sends it."""
    return round(drive.scenario.own.plateau_torque_nm)


def own_can_frames(drive: SimulatedDrive) -> CanFrames:
    """Encode the drive's ``/vehicle/ego`` samples as J1939 frames (module docstring)."""
    cantools = _import("cantools", "writing CAN logs")
    db = cantools.database.load_file(str(dbc_path()))
    ego = drive.ego_topic
    t = ego.t_ns.astype(np.int64)
    ref = float(reference_torque_nm(drive))
    fields = ego.fields
    torque_pct = np.round(np.asarray(fields["engine_torque_nm"], dtype=np.float64) / ref * 100.0)
    friction_pct = np.round(
        np.asarray(fields["engine_friction_torque_nm"], dtype=np.float64) / ref * 100.0
    )
    brake = np.asarray(fields["brake_active"], dtype=np.float64)
    speed_kmh = np.asarray(fields["speed_mps"], dtype=np.float64) * 3.6
    parts: list[tuple[IntArray, int, ByteArray]] = [
        (
            t,
            _frame_id(db, "EEC1", ENGINE_SA),
            _encode(
                db.get_message_by_name("EEC1"),
                {
                    "ActualEnginePercentTorque": torque_pct,
                    "EngineSpeed": np.asarray(fields["engine_speed_rpm"], dtype=np.float64),
                },
                len(t),
            ),
        ),
        (
            t,
            _frame_id(db, "EEC3", ENGINE_SA),
            _encode(
                db.get_message_by_name("EEC3"),
                {"NominalFrictionPercentTorque": friction_pct},
                len(t),
            ),
        ),
        (
            t,
            _frame_id(db, "CCVS1", CLUSTER_SA),
            _encode(
                db.get_message_by_name("CCVS1"),
                {"WheelBasedVehicleSpeed": speed_kmh, "BrakeSwitch": brake},
                len(t),
            ),
        ),
        (
            t,
            _frame_id(db, "EBC1", BRAKES_SA),
            _encode(db.get_message_by_name("EBC1"), {"EBSBrakeSwitch": brake}, len(t)),
        ),
    ]
    end_ns = int(t[-1]) + 1 if len(t) else 0
    cvw_t = np.arange(0, end_ns, CVW_PERIOD_NS, dtype=np.int64)
    mass = np.asarray(fields["mass_kg"], dtype=np.float64)
    cvw_mass = mass[np.minimum(np.searchsorted(t, cvw_t), len(t) - 1)] if len(t) else mass
    parts.append(
        (
            cvw_t,
            _frame_id(db, "CVW", BRAKES_SA),
            _encode(
                db.get_message_by_name("CVW"),
                {"GrossCombinationVehicleWeight": cvw_mass},
                len(cvw_t),
            ),
        )
    )
    parts.append(_amb(db, drive, end_ns))
    parts.extend(_ec1_bam(db, drive, ref, end_ns))
    times = np.concatenate([p[0] for p in parts])
    ids = np.concatenate([np.full(len(p[0]), p[1], dtype=np.uint32) for p in parts])
    data = np.concatenate([p[2] for p in parts])
    order = np.argsort(times, kind="stable")
    return CanFrames(t_ns=times[order], can_id=ids[order], data=data[order])


def _amb(db: Any, drive: SimulatedDrive, end_ns: int) -> tuple[IntArray, int, ByteArray]:
    """AMB frames every second: the scenario's ambient temperature and pressure, across its
    front (0.03125 °C and 0.5 kPa resolution; the other temperatures "not available")."""
    env = drive.scenario.environment
    amb_t = np.arange(0, end_ns, AMB_PERIOD_NS, dtype=np.int64)
    front = np.array([env.front_fraction(t / 1e9) for t in amb_t.tolist()], dtype=np.float64)
    columns = {
        "BarometricPressure": (env.pressure_pa + front * env.front_pressure_change_pa) / 1e3,
        "AmbientAirTemperature": env.temperature_c + front * env.front_temperature_change_c,
    }
    message = db.get_message_by_name("AMB")
    return amb_t, _frame_id(db, "AMB", CLUSTER_SA), _encode(message, columns, len(amb_t))


def _ec1_bam(
    db: Any, drive: SimulatedDrive, ref: float, end_ns: int
) -> list[tuple[IntArray, int, ByteArray]]:
    """EC1 every 5 s as a BAM: TP.CM announcing it, then its TP.DT packets."""
    message = db.get_message_by_name("EC1")
    own = drive.scenario.own
    rated_nm = own.rated_power_w / (own.rated_speed_rpm * RPM_TO_RADPS)
    plateau = own.plateau_torque_nm
    values = {
        "EngineSpeedAtIdlePoint1": own.idle_speed_rpm,
        "EnginePercentTorqueAtIdlePoint1": round(50.0 * plateau / ref),
        "EngineSpeedAtPoint2": own.governor_cutoff_rpm,
        "EnginePercentTorqueAtPoint2": 0.0,
        "EngineSpeedAtPoint3": own.torque_plateau_start_rpm,
        "EnginePercentTorqueAtPoint3": round(100.0 * plateau / ref),
        "EngineSpeedAtPoint4": own.torque_plateau_end_rpm,
        "EnginePercentTorqueAtPoint4": round(100.0 * plateau / ref),
        "EngineSpeedAtPoint5": own.rated_speed_rpm,
        "EnginePercentTorqueAtPoint5": round(100.0 * rated_nm / ref),
        "EngineSpeedAtHighIdlePoint6": own.governor_cutoff_rpm,
        "EngineReferenceTorque": ref,
    }
    payload = _encode(
        message, {k: np.asarray([v], dtype=np.float64) for k, v in values.items()}, 1
    )[0]
    size = int(message.length)
    packets = -(-size // 7)
    padded = np.full(packets * 7, 0xFF, dtype=np.uint8)
    padded[:size] = payload[:size]
    starts = np.arange(0, max(end_ns, 1), EC1_PERIOD_NS, dtype=np.int64)
    pgn = 65251
    cm = np.asarray(
        [32, size & 0xFF, size >> 8, packets, 0xFF, pgn & 0xFF, (pgn >> 8) & 0xFF, pgn >> 16],
        dtype=np.uint8,
    )
    out = [(starts, _TP_CM, np.tile(cm, (len(starts), 1)))]
    for k in range(packets):
        dt = np.concatenate(([k + 1], padded[7 * k : 7 * k + 7])).astype(np.uint8)
        out.append((starts + (k + 1) * BAM_GAP_NS, _TP_DT, np.tile(dt, (len(starts), 1))))
    return out


def _frame_id(db: Any, name: str, source_address: int) -> int:
    """The DBC message's identifier (priority, PGN) with this source address."""
    return (int(db.get_message_by_name(name).frame_id) & 0x1FFFFF00) | source_address


def _encode(message: Any, columns: dict[str, FloatArray], rows: int) -> ByteArray:
    """Payloads of ``rows`` frames: the given signals, every other bit 1 ("not available").

    Signals are little-endian unsigned (all of vahead's DBC) and span at most 57 bits; NaN
    is sent as all ones.
    """
    size = max(int(message.length), 8)
    data = np.full((rows, size + 8), 0xFF, dtype=np.uint8)
    for name, values in columns.items():
        signal = message.get_signal_by_name(name)
        assert signal.byte_order == "little_endian" and not signal.is_signed
        length, start = int(signal.length), int(signal.start)
        first, shift = start // 8, start % 8
        assert shift + length <= 64, "signal wider than an 8-byte window"
        top = (1 << length) - 1
        phys = np.asarray(values, dtype=np.float64)
        scaled = np.round((phys - float(signal.offset)) / float(signal.scale))
        raw = np.where(np.isfinite(scaled), np.clip(scaled, 0, top), top).astype(np.uint64)
        window = np.ascontiguousarray(data[:, first : first + 8]).view("<u8")[:, 0]
        mask = np.uint64(top << shift)
        window = (window & ~mask) | (raw << np.uint64(shift))
        data[:, first : first + 8] = window.astype("<u8").view(np.uint8).reshape(rows, 8)
    return data[:, :size]


def write_can_mf4(drive: SimulatedDrive, path: Path) -> None:
    """Write the own vehicle's frames as an ASAM MDF 4.10 bus-logging file (asammdf)."""
    asammdf = _import("asammdf", "writing MDF CAN logs")
    from asammdf.blocks.v4_blocks import SourceInformation
    from asammdf.blocks.v4_constants import BUS_TYPE_CAN, SOURCE_BUS

    frames = own_can_frames(drive)
    n = len(frames)
    dtype = np.dtype(
        [
            ("CAN_DataFrame.BusChannel", "<u1"),
            ("CAN_DataFrame.ID", "<u4"),
            ("CAN_DataFrame.IDE", "<u1"),
            ("CAN_DataFrame.DLC", "<u1"),
            ("CAN_DataFrame.DataLength", "<u1"),
            ("CAN_DataFrame.DataBytes", "(8,)u1"),
            ("CAN_DataFrame.Dir", "<u1"),
        ]
    )
    records = np.zeros(n, dtype=dtype)
    records["CAN_DataFrame.BusChannel"] = BUS_CHANNEL
    records["CAN_DataFrame.ID"] = frames.can_id
    records["CAN_DataFrame.IDE"] = 1
    records["CAN_DataFrame.DLC"] = 8
    records["CAN_DataFrame.DataLength"] = 8
    records["CAN_DataFrame.DataBytes"] = frames.data
    mdf = asammdf.MDF(version="4.10")
    try:
        mdf.header.start_time = datetime.fromtimestamp(drive.start_time_ns // 10**9, timezone.utc)
        mdf.header.abs_time = int(drive.start_time_ns)
        mdf.header.comment = f"vahead simulate: scenario {drive.scenario.name!r}, seed {drive.seed}"
        mdf.append(
            asammdf.Signal(
                name="CAN_DataFrame",
                samples=records,
                timestamps=frames.t_ns / 1e9,
                source=SourceInformation(source_type=SOURCE_BUS, bus_type=BUS_TYPE_CAN),
            ),
            acq_name="CAN1",
        )
        mdf.save(str(path), overwrite=True, compression=2)
    finally:
        mdf.close()


def write_can_blf(drive: SimulatedDrive, path: Path) -> None:
    """Write the own vehicle's frames as a Vector BLF file (python-can ``BLFWriter``)."""
    can = _import("can", "writing BLF CAN logs")
    frames = own_can_frames(drive)
    start_s = drive.start_time_ns / 1e9
    writer = can.BLFWriter(str(path))
    try:
        for t_ns, can_id, payload in zip(
            frames.t_ns.tolist(), frames.can_id.tolist(), frames.data, strict=True
        ):
            writer.on_message_received(
                can.Message(
                    timestamp=start_s + t_ns / 1e9,
                    arbitration_id=int(can_id),
                    is_extended_id=True,
                    data=bytes(payload),
                    channel=BUS_CHANNEL - 1,
                )
            )
    finally:
        writer.stop()


def _import(module: str, purpose: str) -> Any:
    import importlib

    try:
        return importlib.import_module(module)
    except ImportError as err:
        raise MissingExtraError("can", module, purpose) from err
