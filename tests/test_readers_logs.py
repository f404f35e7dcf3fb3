"""One synthetic drive, written with the real writer libraries in every supported format.

Used by the reader, inspect and external-log tests (no tests in here). The drive has the
project's four reference topics at their own rates and phase offsets, header stamps a fixed
latency before log time, a track-id change half way and a camera class; ``write_drive_as``
writes it as CSV (sparse layout), MCAP ROS 2 (mcap_ros2 Writer), MCAP ROS 1, MCAP JSON, MCAP
protobuf (mcap Writer / mcap_protobuf Writer), ROS 1 bag and ROS 2 bags in sqlite3 and mcap
storage (rosbags Writers).
"""

from __future__ import annotations

import json
from collections.abc import Callable, Iterator
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from mcap.writer import CompressionType, IndexType
from mcap.writer import Writer as McapWriter

from vahead_cli.messages import (
    CAMERA,
    EGO,
    MAP,
    RADAR,
    REFERENCE_TOPICS,
    ROS1_HEADER_DEFINITION,
    ROS2_HEADER_DEFINITION,
    ROS2_TIME_DEFINITION,
    ReferenceTopic,
)

#: Absolute log time of the first message [ns]: 2023-11-14T22:13:20Z.
T0_NS = 1_700_000_000_000_000_000
#: Header stamps lag log time by this much [ns] (sensor-to-logger latency).
LATENCY_NS = 7_000_000
SEPARATOR = "=" * 80

FORMATS = (
    "csv",
    "mcap-ros2",
    "mcap-ros1",
    "mcap-json",
    "mcap-protobuf",
    "ros1",
    "ros2-sqlite3",
    "ros2-mcap",
)


@dataclass(frozen=True, kw_only=True)
class Sample:
    """One message: topic, log time and header stamp [ns], and its field values."""

    topic: str
    log_ns: int
    header_ns: int
    fields: dict[str, Any]


def with_empty_field(samples: list[Sample], topic: str, name: str) -> list[Sample]:
    """``samples`` with the field ``name`` of every ``topic`` message empty (None)."""
    return [replace(s, fields={**s.fields, name: None}) if s.topic == topic else s for s in samples]


def drive_samples(duration_s: float = 20.0, *, seed: int = 7) -> list[Sample]:
    """The synthetic drive's messages in log-time order.

    Parameters
    ----------
    duration_s
        Length of the drive [s].
    seed
        Seed of the small noise on the signals.
    """
    rng = np.random.default_rng(seed)
    out: list[Sample] = []
    # phase offsets [s]: sensors do not sample together
    offsets = {EGO.topic: 0.0, RADAR.topic: 0.013, CAMERA.topic: 0.031, MAP.topic: 0.047}
    for ref in REFERENCE_TOPICS:
        n = int(duration_s * ref.rate_hz)
        for k in range(n):
            t_s = offsets[ref.topic] + k / ref.rate_hz
            log_ns = T0_NS + round(t_s * 1e9)
            out.append(
                Sample(
                    topic=ref.topic,
                    log_ns=log_ns,
                    header_ns=log_ns - LATENCY_NS,
                    fields=_fields(ref, t_s, duration_s, rng),
                )
            )
    out.sort(key=lambda s: (s.log_ns, s.topic))
    return out


def _fields(ref: ReferenceTopic, t_s: float, duration_s: float, rng: Any) -> dict[str, Any]:
    track = "17" if t_s < duration_s / 2 else "23"
    if ref is EGO:
        return {
            "speed_mps": 22.0 + 2.0 * np.sin(0.3 * t_s) + 0.01 * rng.standard_normal(),
            "engine_torque_nm": 1500.0 + 300.0 * np.cos(0.2 * t_s),
            "engine_friction_torque_nm": 120.0,
            "engine_speed_rpm": 1300.0 + 50.0 * np.sin(0.3 * t_s),
            "brake_active": bool(int(t_s) % 7 == 3),
            "mass_kg": 40_000.0,
        }
    if ref is RADAR:
        return {
            "track_id": track,
            "range_m": 45.0 + 5.0 * np.sin(0.1 * t_s),
            "range_rate_mps": 0.5 * np.cos(0.1 * t_s),
        }
    if ref is CAMERA:
        return {"track_id": track, "class_name": "truck" if track == "17" else "bus"}
    return {"grade_pct": 2.5 * np.sin(0.05 * t_s)}


# --- CSV ---------------------------------------------------------------------------------

CSV_COLUMNS = {
    EGO.topic: {
        "speed_mps": "ego_speed_mps",
        "engine_torque_nm": "ego_engine_torque_nm",
        "engine_friction_torque_nm": "ego_engine_friction_torque_nm",
        "engine_speed_rpm": "ego_engine_speed_rpm",
        "brake_active": "ego_brake_active",
        "mass_kg": "ego_mass_kg",
    },
    RADAR.topic: {
        "track_id": "target_id",
        "range_m": "target_range_m",
        "range_rate_mps": "target_range_rate_mps",
    },
    CAMERA.topic: {"class_name": "target_class"},
    MAP.topic: {"grade_pct": "road_grade_pct"},
}


def drive_table(samples: list[Sample]) -> pd.DataFrame:
    """The drive in the sparse CSV layout: one row per distinct time stamp [s from T0]."""
    rows: dict[int, dict[str, Any]] = {}
    for s in samples:
        row = rows.setdefault(s.log_ns, {"t_s": (s.log_ns - T0_NS) / 1e9})
        for field, column in CSV_COLUMNS[s.topic].items():
            value = s.fields[field]
            row[column] = float(value) if isinstance(value, bool) else value
    table = pd.DataFrame([rows[k] for k in sorted(rows)])
    for column in ("target_id", "target_class"):
        table[column] = table[column].astype(object)
    return table


def write_csv(path: Path, samples: list[Sample]) -> Path:
    """Write the drive with pandas ``to_csv`` (sparse layout)."""
    drive_table(samples).to_csv(path, index=False)
    return path


# --- ROS definitions -----------------------------------------------------------------------


def ros2_schema_text(ref: ReferenceTopic) -> str:
    """Full ``ros2msg`` text of a reference type with its dependencies."""
    return (
        f"{ref.definition}{SEPARATOR}\nMSG: std_msgs/Header\n{ROS2_HEADER_DEFINITION}"
        f"{SEPARATOR}\nMSG: builtin_interfaces/Time\n{ROS2_TIME_DEFINITION}"
    )


def ros1_schema_text(ref: ReferenceTopic) -> str:
    """Full ``ros1msg`` text of a reference type (ROS 1 ``Header`` with ``seq``)."""
    body = ref.definition.replace("std_msgs/Header header", "Header header")
    return f"{body}{SEPARATOR}\nMSG: std_msgs/Header\n{ROS1_HEADER_DEFINITION}"


def ros1_name(ref: ReferenceTopic) -> str:
    """ROS 1 type name (``vahead_msgs/EgoState``)."""
    return ref.msgtype.replace("/msg/", "/")


def typestore(ros1: bool) -> Any:
    """A rosbags typestore with the reference types registered."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    types: dict[str, Any] = {}
    for ref in REFERENCE_TOPICS:
        types.update(get_types_from_msg(ref.definition, ref.msgtype))
    store.register(types)
    return store


def rosbags_message(store: Any, sample: Sample, ref: ReferenceTopic, *, ros1: bool) -> Any:
    """The sample as a rosbags message object."""
    time_cls = store.types["builtin_interfaces/msg/Time"]
    header_cls = store.types["std_msgs/msg/Header"]
    sec, nsec = divmod(sample.header_ns, 1_000_000_000)
    stamp = time_cls(sec=sec, nanosec=nsec)
    header = (
        header_cls(seq=0, stamp=stamp, frame_id="")
        if ros1
        else header_cls(stamp=stamp, frame_id="")
    )
    return store.types[ref.msgtype](header=header, **_plain(sample.fields))


def _plain(fields: dict[str, Any]) -> dict[str, Any]:
    return {k: (float(v) if isinstance(v, np.floating) else v) for k, v in fields.items()}


def _refs() -> dict[str, ReferenceTopic]:
    return {r.topic: r for r in REFERENCE_TOPICS}


# --- MCAP ----------------------------------------------------------------------------------


def write_mcap_ros2(path: Path, samples: list[Sample], **writer_args: Any) -> Path:
    """Write the drive with the mcap_ros2 Writer (CDR, ``ros2msg`` schemas)."""
    from mcap_ros2.writer import Writer

    refs = _refs()
    with path.open("wb") as f:
        writer = Writer(f, **writer_args)
        schemas = {
            r.topic: writer.register_msgdef(r.msgtype, ros2_schema_text(r)) for r in refs.values()
        }
        for s in samples:
            sec, nsec = divmod(s.header_ns, 1_000_000_000)
            message = {"header": {"stamp": {"sec": sec, "nanosec": nsec}, "frame_id": ""}}
            message.update(_plain(s.fields))
            writer.write_message(
                s.topic, schemas[s.topic], message, log_time=s.log_ns, publish_time=s.log_ns
            )
        writer.finish()
    return path


def _raw_mcap(
    path: Path,
    samples: list[Sample],
    *,
    profile: str,
    schema_encoding: str,
    message_encoding: str,
    schema_of: Callable[[ReferenceTopic], tuple[str, bytes]],
    encode: Callable[[Sample, ReferenceTopic], bytes],
    **writer_args: Any,
) -> Path:
    refs = _refs()
    with path.open("wb") as f:
        writer = McapWriter(f, **writer_args)
        writer.start(profile=profile, library="vahead tests")
        channels: dict[str, int] = {}
        for ref in refs.values():
            name, data = schema_of(ref)
            schema_id = writer.register_schema(name=name, encoding=schema_encoding, data=data)
            channels[ref.topic] = writer.register_channel(
                topic=ref.topic, message_encoding=message_encoding, schema_id=schema_id
            )
        for s in samples:
            writer.add_message(
                channel_id=channels[s.topic],
                log_time=s.log_ns,
                publish_time=s.log_ns,
                data=encode(s, refs[s.topic]),
            )
        writer.finish()
    return path


def write_mcap_ros1(path: Path, samples: list[Sample], **writer_args: Any) -> Path:
    """Write the drive as ROS 1 messages in MCAP (mcap Writer, rosbags serialisation)."""
    store = typestore(ros1=True)

    def encode(s: Sample, ref: ReferenceTopic) -> bytes:
        return bytes(store.serialize_ros1(rosbags_message(store, s, ref, ros1=True), ref.msgtype))

    return _raw_mcap(
        path,
        samples,
        profile="ros1",
        schema_encoding="ros1msg",
        message_encoding="ros1",
        schema_of=lambda r: (ros1_name(r), ros1_schema_text(r).encode()),
        encode=encode,
        **writer_args,
    )


def json_message(s: Sample) -> dict[str, Any]:
    """The sample as a JSON object (header stamp as sec/nanosec)."""
    sec, nsec = divmod(s.header_ns, 1_000_000_000)
    message: dict[str, Any] = {"header": {"stamp": {"sec": sec, "nanosec": nsec}, "frame_id": ""}}
    message.update(_plain(s.fields))
    return message


def write_mcap_json(path: Path, samples: list[Sample], **writer_args: Any) -> Path:
    """Write the drive as JSON messages in MCAP (mcap Writer, ``jsonschema`` schemas)."""

    def schema_of(ref: ReferenceTopic) -> tuple[str, bytes]:
        schema = {"type": "object", "title": ref.msgtype}
        return ref.msgtype, json.dumps(schema).encode()

    return _raw_mcap(
        path,
        samples,
        profile="",
        schema_encoding="jsonschema",
        message_encoding="json",
        schema_of=schema_of,
        encode=lambda s, _ref: json.dumps(json_message(s)).encode(),
        **writer_args,
    )


def protobuf_classes() -> dict[str, Any]:
    """Protobuf message classes of the reference types, built from their ROS definitions."""
    from google.protobuf import descriptor_pb2, descriptor_pool
    from google.protobuf.message_factory import GetMessageClass

    fdp = descriptor_pb2.FileDescriptorProto(
        name="vahead_msgs.proto", package="vahead_msgs", syntax="proto3"
    )
    kinds = {
        "float64": descriptor_pb2.FieldDescriptorProto.TYPE_DOUBLE,
        "string": descriptor_pb2.FieldDescriptorProto.TYPE_STRING,
        "bool": descriptor_pb2.FieldDescriptorProto.TYPE_BOOL,
        "int32": descriptor_pb2.FieldDescriptorProto.TYPE_INT32,
        "uint32": descriptor_pb2.FieldDescriptorProto.TYPE_UINT32,
    }

    def add(name: str, definition: str) -> None:
        message = fdp.message_type.add(name=name)
        for number, line in enumerate(definition.strip().splitlines(), start=1):
            kind, field = line.split()
            entry = message.field.add(
                name=field, number=number, label=descriptor_pb2.FieldDescriptorProto.LABEL_OPTIONAL
            )
            if kind in kinds:
                entry.type = kinds[kind]
            else:
                entry.type = descriptor_pb2.FieldDescriptorProto.TYPE_MESSAGE
                entry.type_name = ".vahead_msgs." + kind.split("/")[-1]

    add("Time", ROS2_TIME_DEFINITION)
    add("Header", ROS2_HEADER_DEFINITION)
    for ref in REFERENCE_TOPICS:
        add(ref.msgtype.split("/")[-1], ref.definition)
    pool = descriptor_pool.DescriptorPool()
    pool.Add(fdp)
    return {
        ref.topic: GetMessageClass(
            pool.FindMessageTypeByName("vahead_msgs." + ref.msgtype.split("/")[-1])
        )
        for ref in REFERENCE_TOPICS
    }


def write_mcap_protobuf(path: Path, samples: list[Sample], **writer_args: Any) -> Path:
    """Write the drive as protobuf messages (mcap_protobuf Writer)."""
    from mcap_protobuf.writer import Writer

    classes = protobuf_classes()
    with path.open("wb") as f:
        writer = Writer(f, **writer_args)
        for s in samples:
            message = classes[s.topic](**_plain(s.fields))
            sec, nsec = divmod(s.header_ns, 1_000_000_000)
            message.header.stamp.sec = sec
            message.header.stamp.nanosec = nsec
            writer.write_message(s.topic, message, log_time=s.log_ns, publish_time=s.log_ns)
        writer.finish()
    return path


def write_unindexed_mcap(path: Path, samples: list[Sample]) -> Path:
    """MCAP JSON without summary section or indexes (like a streaming recorder's output)."""
    return write_mcap_json(
        path,
        samples,
        index_types=IndexType.NONE,
        repeat_channels=False,
        repeat_schemas=False,
        use_statistics=False,
        use_summary_offsets=False,
    )


# --- bags ----------------------------------------------------------------------------------


def _write_bag_messages(writer: Any, samples: list[Sample], *, ros1: bool) -> None:
    """Every sample through an open rosbags writer, serialised as ROS 1 or as CDR (ROS 2)."""
    store = typestore(ros1=ros1)
    refs = _refs()
    serialize = store.serialize_ros1 if ros1 else store.serialize_cdr
    connections = {
        r.topic: writer.add_connection(r.topic, r.msgtype, typestore=store) for r in refs.values()
    }
    for s in samples:
        ref = refs[s.topic]
        data = serialize(rosbags_message(store, s, ref, ros1=ros1), ref.msgtype)
        writer.write(connections[s.topic], s.log_ns, data)


def write_ros1_bag(path: Path, samples: list[Sample], compression: str | None = None) -> Path:
    """Write the drive as a ROS 1 bag with the rosbags rosbag1 Writer."""
    from rosbags.rosbag1 import Writer

    writer = Writer(path)
    if compression is not None:
        writer.set_compression(getattr(Writer.CompressionFormat, compression.upper()))
    with writer:
        _write_bag_messages(writer, samples, ros1=True)
    return path


def write_ros2_bag(path: Path, samples: list[Sample], storage: str = "sqlite3") -> Path:
    """Write the drive as a ROS 2 bag folder with the rosbags rosbag2 Writer."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    with Writer(path, version=9, storage_plugin=plugin) as writer:
        _write_bag_messages(writer, samples, ros1=False)
    return path


SUFFIX = {
    "csv": ".csv",
    "mcap-ros2": ".mcap",
    "mcap-ros1": ".mcap",
    "mcap-json": ".mcap",
    "mcap-protobuf": ".mcap",
    "ros1": ".bag",
    "ros2-sqlite3": "",
    "ros2-mcap": "",
}


def write_drive_as(fmt: str, folder: Path, samples: list[Sample], name: str = "drive") -> Path:
    """Write ``samples`` in format ``fmt`` (one of :data:`FORMATS`) below ``folder``."""
    path = folder / f"{name}-{fmt}{SUFFIX[fmt]}"
    writers: dict[str, Callable[[Path, list[Sample]], Path]] = {
        "csv": write_csv,
        "mcap-ros2": write_mcap_ros2,
        "mcap-ros1": write_mcap_ros1,
        "mcap-json": write_mcap_json,
        "mcap-protobuf": write_mcap_protobuf,
        "ros1": write_ros1_bag,
        "ros2-sqlite3": lambda p, s: write_ros2_bag(p, s, "sqlite3"),
        "ros2-mcap": lambda p, s: write_ros2_bag(p, s, "mcap"),
    }
    return writers[fmt](path, samples)


def topic_samples(samples: list[Sample], topic: str) -> Iterator[Sample]:
    """The samples of one topic."""
    return (s for s in samples if s.topic == topic)


def uncompressed() -> dict[str, Any]:
    """Writer arguments for MCAP chunks without compression (to corrupt bytes precisely)."""
    return {"compression": CompressionType.NONE}
