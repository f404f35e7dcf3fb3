"""Write a simulated drive as a log through the real libraries, plus its truth files.

Formats: canonical CSV (optionally gzip'ed), MCAP with ROS 2 CDR messages
(``mcap_ros2.writer``), MCAP with JSON messages (``mcap.writer`` + JSON Schema), ROS 1 bag
(``rosbags.rosbag1``) and ROS 2 bags with sqlite3 or MCAP storage (``rosbags.rosbag2``); and
the own vehicle's J1939 CAN bus only, as ASAM MDF 4 (``mf4``) or Vector BLF (``blf``), see
:mod:`vahead_cli.simulate.can`.
Topics and message definitions are those of :mod:`vahead_cli.messages`; header stamp and
log time are both the sensor's sample time (scenario start epoch + t).

Everything is first written into a temporary folder beside the output and moved into place
only when complete, so an error leaves nothing partial behind.
"""

from __future__ import annotations

import gzip
import json
import os
import shutil
import tempfile
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

import numpy as np
import pandas as pd

from vahead_cli.errors import OutputError
from vahead_cli.messages import (
    REFERENCE_TOPICS,
    ROS2_HEADER_DEFINITION,
    ROS2_TIME_DEFINITION,
    ReferenceTopic,
)
from vahead_cli.simulate.sensors import TopicData
from vahead_cli.simulate.simulation import SimulatedDrive
from vahead_cli.simulate.truth import truth_dict, truth_frame

FORMATS: Final = ("csv", "mcap-ros2", "mcap-json", "ros1", "ros2-sqlite3", "ros2-mcap")
#: Formats of the own vehicle's CAN bus alone (no radar, camera or map): a drive needs them
#: together with one of :data:`FORMATS` (``vahead validate bus.mf4 drive.mcap``).
CAN_FORMATS: Final = ("mf4", "blf")
#: Formats written as a folder (ROS 2 bags).
FOLDER_FORMATS: Final = frozenset({"ros2-sqlite3", "ros2-mcap"})
#: MCAP chunk size [bytes]: large chunks compress noisy float data a little better.
MCAP_CHUNK_BYTES: Final = 4 * 1024 * 1024
#: rosbag2 metadata version written (8: readable by ROS 2 Iron and newer, and by rosbags).
ROSBAG2_VERSION: Final = 8
_SEPARATOR: Final = "=" * 80
_BAG_FILES: Final = (".db3", ".mcap", ".yaml", ".db3-shm", ".db3-wal")


@dataclass(frozen=True, kw_only=True)
class WrittenDrive:
    """What :func:`write_drive` wrote."""

    format: str
    path: Path
    truth_json: Path
    truth_csv: Path

    @property
    def files(self) -> tuple[Path, ...]:
        """The log and its truth files."""
        return (self.path, self.truth_json, self.truth_csv)


def format_for_path(path: str | Path, fmt: str | None = None) -> str:
    """The output format: ``fmt`` if given, else from ``path``'s suffix.

    ``.csv`` / ``.csv.gz`` → ``csv``, ``.mcap`` → ``mcap-ros2``, ``.bag`` → ``ros1``, no
    suffix (a folder) → ``ros2-sqlite3``, ``.mf4`` → ``mf4``, ``.blf`` → ``blf`` (the own
    vehicle's CAN bus only).
    """
    if fmt is not None:
        if fmt not in FORMATS + CAN_FORMATS:
            raise OutputError(
                f"unknown format {fmt!r}: expected one of {', '.join(FORMATS + CAN_FORMATS)}"
            )
        _check_suffix(path, fmt)
        return fmt
    name = Path(path).name.lower()
    suffix = Path(name).suffix
    if name.endswith((".csv", ".csv.gz")):
        return "csv"
    if suffix == ".mcap":
        return "mcap-ros2"
    if suffix == ".bag":
        return "ros1"
    if suffix == "":
        return "ros2-sqlite3"
    if suffix in (".mf4", ".blf"):
        return suffix[1:]
    raise OutputError(
        f"{path}: cannot tell the format from the suffix {suffix!r}: use .csv, .csv.gz, .mcap, "
        f".bag, .mf4, .blf, a folder name, or --format {{{','.join(FORMATS + CAN_FORMATS)}}}"
    )


def truth_paths(path: str | Path) -> tuple[Path, Path]:
    """``PATH`` without its suffix (``.csv.gz`` counts as one) + ``.truth.json`` / ``.csv``."""
    p = Path(path)
    name = p.name
    for suffix in (".csv.gz", ".csv", ".mcap", ".bag"):
        if name.lower().endswith(suffix):
            name = name[: -len(suffix)]
            break
    else:
        name = p.stem if p.suffix else name
    return p.with_name(name + ".truth.json"), p.with_name(name + ".truth.csv")


#: The formats a file name's ending stands for (a reader detects the format by content, but
#: a user and ``vahead inspect`` go by the name).
_SUFFIX_FORMATS: Final = {
    ".csv": ("csv",),
    ".csv.gz": ("csv",),
    ".mcap": ("mcap-ros2", "mcap-json"),
    ".bag": ("ros1",),
    ".mf4": ("mf4",),
    ".blf": ("blf",),
}


def _check_suffix(path: str | Path, fmt: str) -> None:
    """Refuse a ``--format`` that contradicts the file name's ending (a ROS 1 bag named .csv)."""
    name = Path(path).name.lower()
    for ending, formats in _SUFFIX_FORMATS.items():
        if name.endswith(ending) and fmt not in formats:
            raise OutputError(
                f"{path}: --format {fmt} does not write a {ending} file (that ending is "
                f"{' or '.join(formats)}); name the output for its format"
            )


def write_drive(
    drive: SimulatedDrive,
    path: str | Path,
    fmt: str | None = None,
    *,
    gzip_truth_csv: bool = False,
) -> WrittenDrive:
    """Write ``drive`` to ``path`` and its truth files beside it.

    Parameters
    ----------
    drive
        The simulated drive.
    path
        Output file (or folder for ROS 2 bags); parent folders are created.
    fmt
        One of :data:`FORMATS` or :data:`CAN_FORMATS`; ``None`` = from the suffix
        (:func:`format_for_path`).
    gzip_truth_csv
        Write the per-step truth as ``.truth.csv.gz`` (it is large: 50 rows per second).

    Returns
    -------
    WrittenDrive
        The paths written. An existing file is replaced; an existing folder only when it is
        a ROS 2 bag. :class:`~vahead_cli.errors.OutputError` if it cannot be written.
    """
    path = Path(path)
    fmt = format_for_path(path, fmt)
    truth_json, truth_csv = truth_paths(path)
    if gzip_truth_csv:
        truth_csv = truth_csv.with_name(truth_csv.name + ".gz")
    writer = _WRITERS[fmt]
    truth_text = json.dumps(truth_dict(drive), indent=2) + "\n"
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        _check_target(path, folder=fmt in FOLDER_FORMATS)
        with tempfile.TemporaryDirectory(prefix=".vahead-", dir=path.parent) as tmp:
            staged = Path(tmp) / path.name
            writer(drive, staged)
            staged_json = Path(tmp) / truth_json.name
            staged_json.write_text(truth_text, encoding="utf-8")
            staged_csv = Path(tmp) / truth_csv.name
            _write_table(
                truth_frame(drive),
                staged_csv,
                time_decimals=_decimals(drive),
                formats=_TRUTH_FORMATS,
            )
            _move(staged, path)
            os.replace(staged_json, truth_json)
            os.replace(staged_csv, truth_csv)
    except OSError as err:
        raise OutputError(f"{path}: cannot write the {fmt} log ({err})") from err
    return WrittenDrive(format=fmt, path=path, truth_json=truth_json, truth_csv=truth_csv)


def _check_target(path: Path, *, folder: bool) -> None:
    if not path.exists():
        return
    if path.is_dir():
        if not folder:
            raise OutputError(f"{path}: is a folder; expected a file path for this format")
        foreign = [p.name for p in path.iterdir() if not p.name.endswith(_BAG_FILES)]
        if foreign or not (path / "metadata.yaml").exists():
            raise OutputError(f"{path}: folder exists and is not a ROS 2 bag; not overwriting it")
    elif folder:
        raise OutputError(f"{path}: is a file; a ROS 2 bag is written as a folder")


def _move(staged: Path, path: Path) -> None:
    if staged.is_dir():
        if path.exists():
            shutil.rmtree(path)
        os.replace(staged, path)
    else:
        os.replace(staged, path)


def _decimals(drive: SimulatedDrive) -> int:
    """Decimals that print every stamp of the drive exactly (10 ms grid → 2)."""
    stamps = np.concatenate([t.t_ns for t in drive.topics])
    for decimals in range(0, 10):
        if np.all(stamps % 10 ** (9 - decimals) == 0):
            return decimals
    return 9


# ----------------------------------------------------------------------------------- CSV

#: Number formats of the truth table, by column-name ending: what its physics resolves.
_TRUTH_FORMATS: Final = (
    ("_speed_mps", ".4f"),
    ("_accel_mps2", ".4f"),
    ("_grade_pct", ".3f"),
    ("_force_n", ".0f"),
)
#: Format of the other float columns: six significant digits cover every sensor resolution.
_DEFAULT_FORMAT: Final = ".6g"


def _write_table(
    frame: pd.DataFrame,
    path: Path,
    *,
    time_decimals: int,
    formats: tuple[tuple[str, str], ...] = (),
) -> None:
    """CSV: ``t_s`` at fixed decimals, floats per ``formats`` (else ``%.6g``), NaN empty.

    Written as ``.gz`` (with a zero time stamp, so equal tables give equal bytes) when the
    name ends in ``.gz``.
    """
    cols: list[list[str]] = []
    for name in frame.columns:
        values = frame[name].to_numpy()
        if name == "t_s":
            spec = f".{time_decimals}f"
        else:
            spec = next((f for end, f in formats if str(name).endswith(end)), _DEFAULT_FORMAT)
        cols.append(_format_column(values, spec))
    header = ",".join(str(c) for c in frame.columns)
    text = header + "\n" + "\n".join(map(",".join, zip(*cols, strict=True))) + "\n"
    data = text.encode("utf-8")
    if path.name.endswith(".gz"):
        with (
            path.open("wb") as raw,
            gzip.GzipFile(filename="", mode="wb", fileobj=raw, mtime=0, compresslevel=6) as gz,
        ):
            gz.write(data)
    else:
        path.write_bytes(data)


def _format_column(values: np.ndarray[Any, Any], spec: str) -> list[str]:
    if values.dtype.kind == "O":
        return ["" if v is None or (isinstance(v, float) and v != v) else str(v) for v in values]
    if values.dtype.kind in "iub":
        return [str(v) for v in values.astype(np.int64).tolist()]
    floats = values.astype(np.float64)
    out = [format(v, spec) for v in floats.tolist()]
    for i in np.flatnonzero(~np.isfinite(floats)).tolist():
        out[i] = ""
    return out


def _write_csv(drive: SimulatedDrive, path: Path) -> None:
    _write_table(drive.to_frame(), path, time_decimals=_decimals(drive))


# ------------------------------------------------------------------------------ messages


def _fields(topic: ReferenceTopic) -> list[tuple[str, str]]:
    """``(type, name)`` of a definition's fields, without the header."""
    out = []
    for line in topic.definition.splitlines():
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        typ, name = line.split()[:2]
        if name != "header":
            out.append((typ, name))
    return out


def _ordered(drive: SimulatedDrive) -> Iterator[tuple[int, int, int]]:
    """``(topic index, message index, absolute ns)`` over all topics in time order."""
    topics = drive.topics
    t = np.concatenate([tp.t_ns for tp in topics])
    which = np.concatenate([np.full(len(tp), i) for i, tp in enumerate(topics)])
    index = np.concatenate([np.arange(len(tp)) for tp in topics])
    order = np.lexsort((which, t))
    start = drive.start_time_ns
    yield from zip(
        which[order].tolist(), index[order].tolist(), (t[order] + start).tolist(), strict=True
    )


def _columns(topic: TopicData, fields: list[tuple[str, str]]) -> list[list[Any]]:
    cols: list[list[Any]] = []
    for typ, name in fields:
        values = topic.fields[name]
        if typ == "bool":
            cols.append([bool(v) for v in values.tolist()])
        elif typ == "string":
            cols.append([str(v) for v in values.tolist()])
        else:
            cols.append([float(v) for v in values.tolist()])
    return cols


def _reference(drive: SimulatedDrive) -> list[tuple[ReferenceTopic, TopicData]]:
    by_topic = {t.topic: t for t in drive.topics}
    return [(ref, by_topic[ref.topic]) for ref in REFERENCE_TOPICS]


def _topic_order_check(drive: SimulatedDrive, refs: list[tuple[ReferenceTopic, TopicData]]) -> None:
    if [t.topic for t in drive.topics] != [r.topic for r, _ in refs]:
        raise OutputError("simulated topics do not match vahead_cli.messages.REFERENCE_TOPICS")


def ros2_msgdef(topic: ReferenceTopic) -> str:
    """Full ROS 2 ``.msg`` definition with its dependencies, as embedded in MCAP/bag files."""
    return (
        f"{topic.definition}{_SEPARATOR}\nMSG: std_msgs/Header\n{ROS2_HEADER_DEFINITION}"
        f"{_SEPARATOR}\nMSG: builtin_interfaces/Time\n{ROS2_TIME_DEFINITION}"
    )


def _write_mcap_ros2(drive: SimulatedDrive, path: Path) -> None:
    from mcap.writer import CompressionType
    from mcap_ros2.writer import Writer

    refs = _reference(drive)
    _topic_order_check(drive, refs)
    with path.open("wb") as f:
        writer = Writer(f, chunk_size=MCAP_CHUNK_BYTES, compression=CompressionType.ZSTD)
        schemas = [writer.register_msgdef(ref.msgtype, ros2_msgdef(ref)) for ref, _ in refs]
        fields = [_fields(ref) for ref, _ in refs]
        cols = [_columns(data, f) for (_, data), f in zip(refs, fields, strict=True)]
        names = [[name for _, name in f] for f in fields]
        topics = [ref.topic for ref, _ in refs]
        for i, j, ns in _ordered(drive):
            msg: dict[str, Any] = {
                "header": {"stamp": {"sec": ns // 10**9, "nanosec": ns % 10**9}, "frame_id": ""}
            }
            for name, col in zip(names[i], cols[i], strict=True):
                msg[name] = col[j]
            writer.write_message(
                topics[i], schemas[i], msg, log_time=ns, publish_time=ns, sequence=0
            )
        writer.finish()


_JSON_TYPES: Final = {"bool": "boolean", "string": "string"}


def json_schema(topic: ReferenceTopic) -> dict[str, Any]:
    """JSON Schema of a reference message (floats may be ``null`` = NaN)."""
    props: dict[str, Any] = {
        "header": {
            "type": "object",
            "properties": {
                "stamp": {
                    "type": "object",
                    "properties": {"sec": {"type": "integer"}, "nanosec": {"type": "integer"}},
                },
                "frame_id": {"type": "string"},
            },
        }
    }
    for typ, name in _fields(topic):
        json_type = _JSON_TYPES.get(typ)
        props[name] = {"type": json_type} if json_type else {"type": ["number", "null"]}
    return {"title": topic.msgtype, "type": "object", "properties": props}


def _write_mcap_json(drive: SimulatedDrive, path: Path) -> None:
    from mcap.writer import CompressionType, Writer

    refs = _reference(drive)
    _topic_order_check(drive, refs)
    with path.open("wb") as f:
        writer = Writer(f, chunk_size=MCAP_CHUNK_BYTES, compression=CompressionType.ZSTD)
        writer.start(profile="", library="vahead-simulate")
        channels = []
        for ref, _ in refs:
            schema_id = writer.register_schema(
                name=ref.msgtype,
                encoding="jsonschema",
                data=json.dumps(json_schema(ref)).encode(),
            )
            channels.append(
                writer.register_channel(
                    topic=ref.topic, message_encoding="json", schema_id=schema_id
                )
            )
        fields = [_fields(ref) for ref, _ in refs]
        cols = [_columns(data, f) for (_, data), f in zip(refs, fields, strict=True)]
        floats = [[typ not in _JSON_TYPES for typ, _ in f] for f in fields]
        names = [[name for _, name in f] for f in fields]
        dumps = json.JSONEncoder(separators=(",", ":"), allow_nan=False).encode
        for i, j, ns in _ordered(drive):
            msg: dict[str, Any] = {
                "header": {"stamp": {"sec": ns // 10**9, "nanosec": ns % 10**9}, "frame_id": ""}
            }
            for name, col, is_float in zip(names[i], cols[i], floats[i], strict=True):
                value = col[j]
                msg[name] = None if is_float and value != value else value
            writer.add_message(
                channel_id=channels[i],
                log_time=ns,
                publish_time=ns,
                sequence=0,
                data=dumps(msg).encode(),
            )
        writer.finish()


def _typestore(ros_version: int) -> Any:
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS1_NOETIC if ros_version == 1 else Stores.ROS2_HUMBLE)
    types: dict[str, Any] = {}
    for ref in REFERENCE_TOPICS:
        types.update(get_types_from_msg(ref.definition, ref.msgtype))
    store.register(types)
    return store


def _rosbags_messages(
    drive: SimulatedDrive, store: Any, ros_version: int
) -> Iterator[tuple[int, int, memoryview]]:
    """``(topic index, absolute ns, serialised message)`` in time order."""
    refs = _reference(drive)
    _topic_order_check(drive, refs)
    header_cls = store.types["std_msgs/msg/Header"]
    time_cls = store.types["builtin_interfaces/msg/Time"]
    classes = [store.types[ref.msgtype] for ref, _ in refs]
    fields = [_fields(ref) for ref, _ in refs]
    cols = [_columns(data, f) for (_, data), f in zip(refs, fields, strict=True)]
    names = [[name for _, name in f] for f in fields]
    msgtypes = [ref.msgtype for ref, _ in refs]
    serialize: Callable[[object, str], memoryview] = (
        store.serialize_ros1 if ros_version == 1 else store.serialize_cdr
    )
    seq = [0] * len(refs)
    for i, j, ns in _ordered(drive):
        stamp = time_cls(sec=ns // 10**9, nanosec=ns % 10**9)
        if ros_version == 1:
            header = header_cls(seq=seq[i], stamp=stamp, frame_id="")
        else:
            header = header_cls(stamp=stamp, frame_id="")
        values = {name: col[j] for name, col in zip(names[i], cols[i], strict=True)}
        seq[i] += 1
        yield i, ns, serialize(classes[i](header=header, **values), msgtypes[i])


def _write_ros1(drive: SimulatedDrive, path: Path) -> None:
    from rosbags.rosbag1 import Writer

    store = _typestore(1)
    writer = Writer(path)
    writer.set_compression(Writer.CompressionFormat.LZ4)
    _fill_bag(writer, drive, store, 1)


def _write_ros2(drive: SimulatedDrive, path: Path, *, storage: str) -> None:
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.rosbag2.enums import CompressionFormat, CompressionMode

    store = _typestore(2)
    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    writer = Writer(path, version=ROSBAG2_VERSION, storage_plugin=plugin)
    if storage == "mcap":
        writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
    _fill_bag(writer, drive, store, 2)


def _fill_bag(writer: Any, drive: SimulatedDrive, store: Any, ros_version: int) -> None:
    """Open the rosbags ``writer`` (ROS 1 or 2), one connection per reference topic, write
    every message of the drive and close it."""
    with writer:
        conns = [
            writer.add_connection(ref.topic, ref.msgtype, typestore=store)
            for ref in REFERENCE_TOPICS
        ]
        for i, ns, data in _rosbags_messages(drive, store, ros_version):
            writer.write(conns[i], ns, data)


_WRITERS: Final[dict[str, Callable[[SimulatedDrive, Path], None]]] = {
    "csv": _write_csv,
    "mcap-ros2": _write_mcap_ros2,
    "mcap-json": _write_mcap_json,
    "ros1": _write_ros1,
    "ros2-sqlite3": lambda d, p: _write_ros2(d, p, storage="sqlite3"),
    "ros2-mcap": lambda d, p: _write_ros2(d, p, storage="mcap"),
    "mf4": lambda d, p: _can_writers().write_can_mf4(d, p),
    "blf": lambda d, p: _can_writers().write_can_blf(d, p),
}


def _can_writers() -> Any:
    """The CAN writers (imported only when used: they need the ``[can]`` extra)."""
    from vahead_cli.simulate import can

    return can
