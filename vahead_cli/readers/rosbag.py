"""ROS 1 bags and ROS 2 bags (sqlite3 and mcap storage), read with ``rosbags``.

Accepted inputs: a ROS 1 ``.bag``; a ROS 2 bag folder (or its ``metadata.yaml``); a single
ROS 2 ``.db3`` storage file. (A single ``.mcap`` storage file is MCAP and goes to
:mod:`vahead_cli.readers.mcap`.)

Opening follows ``rosbags.highlevel.AnyReader``: message definitions come from the
connections, and a bag without embedded definitions (older sqlite3 bags) is decoded with a
default typestore (ROS 2: ``Stores.LATEST``; ROS 1 bags always embed their definitions).
Two behaviours of rosbags 0.11 on real bags are worked around:

* ``AnyReader`` refuses a whole bag when one definition does not parse (service-event
  channels carry ``.srv`` definitions). The bag is then opened again with the same readers
  and a typestore built connection by connection: the channels whose definition fails are
  counted as undecodable, the others read normally.
* ``AnyReader`` on a bag *folder* whose ``metadata.yaml`` QoS differs from the storage file
  yields zero messages while ``message_count`` is non-zero. The count read is compared with
  the count declared; when it falls short, the storage files are opened directly instead.
"""

from __future__ import annotations

import contextlib
import heapq
import importlib
import struct
from collections.abc import Iterator, Sequence
from pathlib import Path, PurePath
from typing import Any, Final

from rosbags.highlevel import AnyReader, AnyReaderError
from rosbags.interfaces import Connection, MessageDefinitionFormat
from rosbags.rosbag1 import Reader as Reader1
from rosbags.rosbag1 import ReaderError as Reader1Error
from rosbags.rosbag2 import Reader as Reader2
from rosbags.rosbag2 import ReaderError as Reader2Error
from rosbags.typesys import Stores, get_types_from_idl, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

from vahead_cli.errors import CorruptLogError, InputFileError, first_line
from vahead_cli.readers.collect import FileCollector, FileInventory
from vahead_cli.readers.detect import MCAP_MAGIC, ROS1_MAGIC
from vahead_cli.readers.lengths import check_mcap_framing, check_ros1_framing
from vahead_cli.readers.progress import Progress
from vahead_cli.readers.quiet import quiet_libraries

#: Typestore for ROS 2 bags without embedded definitions: the newest distribution's types
#: (standard message types are stable across distributions).
ROS2_DEFAULT_STORE: Final = Stores.LATEST
#: ROS 1 bags embed every definition; Noetic is the fallback should one lack it.
ROS1_DEFAULT_STORE: Final = Stores.ROS1_NOETIC
_IDL_SEPARATOR: Final = "=" * 80 + "\n"
#: Errors of the storage libraries under rosbags on damaged data (sqlite3 through apsw or
#: the standard module, zstd chunks of MCAP storage), by module and name: present or not.
_STORAGE_ERRORS: Final = (
    ("apsw", "Error"),
    ("sqlite3", "Error"),
    ("backports.zstd", "ZstdError"),
    ("compression.zstd", "ZstdError"),
    ("zstandard", "ZstdError"),
)


def _bag_errors() -> tuple[type[BaseException], ...]:
    """What rosbags and its storage raise on damaged bags (MemoryError, OverflowError: a
    length the framing walk of :mod:`.lengths` does not see, e.g. inside a chunk)."""
    found: list[type[BaseException]] = [
        AnyReaderError,
        Reader1Error,
        Reader2Error,
        OSError,
        ValueError,
        KeyError,
        IndexError,
        RuntimeError,
        AssertionError,
        TypeError,
        struct.error,
        OverflowError,
        MemoryError,
        EOFError,
    ]
    for module, name in _STORAGE_ERRORS:
        try:
            found.append(getattr(importlib.import_module(module), name))
        except (ImportError, AttributeError):
            continue
    return tuple(found)


_BAG_ERRORS: Final = _bag_errors()


class _Bag:
    """An open bag: AnyReader, or the same rosbags readers with a tolerant typestore."""

    def __init__(self, paths: Sequence[Path], *, is2: bool) -> None:
        self.paths = list(paths)
        self.is2 = is2
        self.stack = contextlib.ExitStack()
        self.readers: list[Any] = []
        self.connections: list[Connection] = []
        self.undecodable_types: dict[str, str] = {}
        self.tolerant = False
        self._any: AnyReader | None = None
        self._store: Typestore | None = None

    def open(self, where: str) -> None:
        default = _default_types(self.paths, is2=self.is2)
        try:
            reader = AnyReader(self.paths, default_typestore=default)
            reader.open()
        except _BAG_ERRORS:
            self._open_tolerant(where, default)
            return
        self.stack.callback(reader.close)
        self._any = reader
        self.readers = list(reader.readers)
        self.connections = list(reader.connections)

    def _open_tolerant(self, where: str, default: Any) -> None:
        try:
            readers = [Reader2(p) if self.is2 else Reader1(p) for p in self.paths]
            for r in readers:
                r.open()
                self.stack.callback(r.close)
        except _BAG_ERRORS as err:
            self.close()
            raise _bag_error(where, err) from err
        self.tolerant = True
        self.readers = readers
        self.connections = [c for r in readers for c in r.connections]
        typs: dict[str, Any] = {}
        if any(c.msgdef.format == MessageDefinitionFormat.NONE for c in self.connections):
            typs.update(default.fielddefs)
        for conn in self.connections:
            if conn.msgdef.format == MessageDefinitionFormat.NONE:
                if conn.msgtype not in typs:
                    self.undecodable_types[conn.msgtype] = "no definition in bag or typestore"
                continue
            try:
                typs.update(_parse_definition(conn))
            except Exception as err:  # rosbags' parser raises several error types
                why = f"definition does not parse: {first_line(err)}"
                self.undecodable_types[conn.msgtype] = why
        store = get_typestore(Stores.EMPTY)
        try:
            store.register(typs)
        except Exception as err:  # code generation from the bag's definitions failed
            self.close()
            raise CorruptLogError(f"{where}: the bag's message definitions: {err}") from err
        self._store = store

    def messages(
        self, connections: Sequence[Connection]
    ) -> Iterator[tuple[Connection, int, bytes]]:
        """(connection, log time [ns], raw bytes) of the given connections, in time order."""
        if self._any is not None:
            yield from self._any.messages(connections=connections)
            return
        groups: dict[int, tuple[Any, list[Connection]]] = {}
        for conn in connections:
            groups.setdefault(id(conn.owner), (conn.owner, []))[1].append(conn)
        generators = [owner.messages(conns) for owner, conns in groups.values()]
        yield from heapq.merge(*generators, key=lambda x: x[1])

    def deserialize(self, raw: bytes, msgtype: str) -> object:
        """Decode one message."""
        if msgtype in self.undecodable_types:
            raise KeyError(self.undecodable_types[msgtype])
        if self._any is not None:
            return self._any.deserialize(raw, msgtype)
        assert self._store is not None
        if self.is2:
            return self._store.deserialize_cdr(raw, msgtype)
        return self._store.deserialize_ros1(raw, msgtype)

    @property
    def start_ns(self) -> int | None:
        starts = [r.start_time for r in self.readers]
        start = min(starts) if starts else 2**63 - 1
        return None if start >= 2**63 - 1 else int(start)

    @property
    def end_ns(self) -> int | None:
        ends = [r.end_time for r in self.readers]
        end = max(ends) if ends else 0
        return None if end <= 0 or self.start_ns is None else int(end) - 1

    def close(self) -> None:
        self.stack.close()


def read_bag(
    path: Path,
    given: str,
    collector: FileCollector,
    *,
    progress: bool = False,
    scan_all: bool = False,
) -> FileInventory:
    """Read the mapped topics of one bag into ``collector``.

    Parameters
    ----------
    path
        A ROS 1 ``.bag``, a ROS 2 bag folder or a ``.db3`` storage file.
    given
        The path as the user gave it, for messages.
    collector
        Receives the decoded messages of the mapped topics.
    progress
        Show a progress bar on a terminal.
    scan_all
        Also count every message per topic with first/last time (``inspect``).

    Returns
    -------
    FileInventory
        Topics, declared and read counts, times, storage and compression.

    Raises
    ------
    InputFileError, CorruptLogError
        The bag cannot be opened (not indexed, unsupported serialization or storage) or is
        damaged while reading.
    """
    warnings = _check_framing(path, given)
    with quiet_libraries():
        inventory = _read_bag(path, given, collector, progress=progress, scan_all=scan_all)
    inventory.warnings.extend(warnings)
    return inventory


def _check_framing(path: Path, given: str) -> list[str]:
    """Walk the record framing of the bag's files (:mod:`.lengths`) before rosbags reads
    them; the warnings it has (bytes appended)."""
    files = sorted(path.iterdir()) if path.is_dir() else [path]
    warnings: list[str] = []
    for file in files:
        with file.open("rb") as f:
            head = f.read(16)
        where = given if file == path else f"{given}: {file.name}"
        if head.startswith(ROS1_MAGIC):
            warnings += check_ros1_framing(file, where).warnings
        elif head.startswith(MCAP_MAGIC):
            warnings += check_mcap_framing(file, where).warnings
    return warnings


def _read_bag(
    path: Path, given: str, collector: FileCollector, *, progress: bool, scan_all: bool
) -> FileInventory:
    is2 = path.is_dir() or path.suffix != ".bag"
    inventory, complete = _read_once(
        [path], given, collector, is2=is2, progress=progress, scan_all=scan_all
    )
    if complete or not path.is_dir():
        return inventory
    storage = _storage_files(path)
    if not storage:
        inventory.notes.append(
            "fewer messages read than metadata.yaml declares, and the storage files are "
            "compressed; cannot reopen them directly"
        )
        return inventory
    collector.reset()
    collector.check_topics_early = False
    direct, _ = _read_once(
        storage, given, collector, is2=True, progress=progress, scan_all=scan_all
    )
    direct.format, direct.library = inventory.format, inventory.library
    direct.compression = inventory.compression
    for name, info in direct.topics.items():
        first = inventory.topics.get(name)
        if first is None:
            continue
        declared = first.declared if first.declared is not None else first.count
        info.declared = declared if declared != info.count else None
    direct.notes.append(
        "metadata.yaml does not match the storage (e.g. its QoS); read the storage files directly"
    )
    return direct


def _read_once(
    paths: Sequence[Path],
    given: str,
    collector: FileCollector,
    *,
    is2: bool,
    progress: bool,
    scan_all: bool,
) -> tuple[FileInventory, bool]:
    """Read once; also say whether every declared message of the read connections came."""
    bag = _Bag(paths, is2=is2)
    bag.open(given)
    try:
        inventory = _inventory(bag, paths[0], given, scan_all=scan_all)
        collector.topics_known(inventory.topics)
        # a ROS 1 bag's index has every message's time: inspect need not read them
        indexed = _ros1_index_times(bag) if scan_all and not bag.is2 else None
        scan = scan_all and indexed is None
        chosen = [c for c in bag.connections if scan or collector.wants(c.topic)]
        declared = sum(max(c.msgcount, 0) for c in chosen)
        got: dict[str, int] = {}
        times: dict[str, list[int]] = {}
        if chosen:
            bar = Progress(given, total=declared or None, enabled=progress)
            with bar:
                for conn, log_ns, raw in _guard(bag.messages(chosen), given):
                    bar.update()
                    got[conn.topic] = got.get(conn.topic, 0) + 1
                    if scan:
                        span = times.setdefault(conn.topic, [log_ns, log_ns])
                        span[0], span[1] = min(span[0], log_ns), max(span[1], log_ns)
                    if not collector.wants(conn.topic):
                        continue
                    try:
                        message = bag.deserialize(raw, conn.msgtype)
                    except Exception:  # any decode failure: the message is undecodable
                        inventory.count_undecodable(conn.topic)
                        continue
                    collector.add(conn.topic, log_ns, message, conn.msgtype)
        if indexed is not None:
            got, times = indexed
        if scan_all:
            for name, info in inventory.topics.items():
                info.declared = info.count
                info.count = got.get(name, 0)
                seen = times.get(name)
                info.first_ns, info.last_ns = (seen[0], seen[1]) if seen else (None, None)
                if info.declared == info.count:
                    info.declared = None
        for msgtype, reason in bag.undecodable_types.items():
            topics = sorted({c.topic for c in bag.connections if c.msgtype == msgtype})
            inventory.notes.append(f"{', '.join(topics)}: undecodable ({msgtype}: {reason})")
        complete = sum(got.values()) >= declared
        return inventory, complete
    finally:
        bag.close()


def _ros1_index_times(bag: _Bag) -> tuple[dict[str, int], dict[str, list[int]]] | None:
    """Per topic the message count and [first, last] log time [ns] from the bag's index
    (rosbags' ``Reader.indexes``: one entry per message); None when a reader has none."""
    counts: dict[str, int] = {}
    times: dict[str, list[int]] = {}
    for reader in bag.readers:
        indexes = getattr(reader, "indexes", None)
        if not isinstance(indexes, dict):
            return None
        topics = {c.id: c.topic for c in reader.connections}
        for connection_id, entries in indexes.items():
            topic = topics.get(connection_id)
            if topic is None or not entries:
                continue
            stamps = [e.time for e in entries]
            counts[topic] = counts.get(topic, 0) + len(stamps)
            span = times.setdefault(topic, [min(stamps), max(stamps)])
            span[0], span[1] = min(span[0], min(stamps)), max(span[1], max(stamps))
    return counts, times


def _guard(
    messages: Iterator[tuple[Connection, int, bytes]], given: str
) -> Iterator[tuple[Connection, int, bytes]]:
    try:
        yield from messages
    except _BAG_ERRORS as err:
        raise CorruptLogError(f"{given}: damaged bag while reading: {_first_line(err)}") from err


def _inventory(bag: _Bag, path: Path, given: str, *, scan_all: bool) -> FileInventory:
    if bag.is2:
        first = bag.readers[0] if bag.readers else None
        storage = "sqlite3" if path.suffix == ".db3" else "mcap" if path.suffix == ".mcap" else ""
        if not storage and first is not None:
            storage = _storage_identifier(path)
        inventory = FileInventory(path=given, format=f"ros2-{storage or 'bag'}")
        inventory.library = "rosbag2" + (
            f" ({first.ros_distro})" if first is not None and first.ros_distro else ""
        )
        mode = first.compression_mode if first is not None else None
        fmt = first.compression_format if first is not None else None
        inventory.compression = f"{fmt} ({mode})" if mode else "none"
    else:
        inventory = FileInventory(path=given, format="ros1", library="rosbag 2.0")
        inventory.compression = _ros1_compression(path) if scan_all else ""
        inventory.chunks = sum(len(getattr(r, "chunk_infos", [])) for r in bag.readers)
    inventory.profile = "ros2" if bag.is2 else "ros1"
    inventory.start_ns = bag.start_ns
    inventory.end_ns = bag.end_ns
    for conn in bag.connections:
        info = inventory.topic(conn.topic, conn.msgtype, _encoding(conn, bag.is2))
        info.count = (info.count or 0) + max(conn.msgcount, 0)
    if bag.tolerant:
        inventory.notes.append("opened with a per-connection typestore (a definition failed)")
    return inventory


class _DefaultTypes:
    """The part of a default typestore that a bag needs (what AnyReader reads of it).

    AnyReader registers *every* type of its default typestore when a bag has no embedded
    definitions: ~0.3 s of code generation per open. Handing it only the bag's types and
    their dependencies gives the same decoding at a fraction of the cost.
    """

    def __init__(self, fielddefs: dict[str, Any]) -> None:
        self.fielddefs = fielddefs


def _default_types(paths: Sequence[Path], *, is2: bool) -> Any:
    """The default typestore cut down to the message types the bag's connections use."""
    full = get_typestore(ROS2_DEFAULT_STORE if is2 else ROS1_DEFAULT_STORE)
    if not is2:
        return full  # ROS 1 bags embed every definition: AnyReader never uses it
    try:
        msgtypes: set[str] = set()
        for path in paths:
            reader = Reader2(path) if is2 else Reader1(path)
            reader.open()
            try:
                msgtypes.update(
                    c.msgtype
                    for c in reader.connections
                    if c.msgdef.format == MessageDefinitionFormat.NONE
                )
            finally:
                reader.close()
    except _BAG_ERRORS:
        return full  # the real open reports the problem
    needed: dict[str, Any] = {}
    pending = [t for t in msgtypes if t in full.fielddefs]
    while pending:
        name = pending.pop()
        if name in needed:
            continue
        needed[name] = full.fielddefs[name]
        pending.extend(_type_names(needed[name], full.fielddefs))
    return _DefaultTypes(needed)


def _type_names(tree: Any, known: dict[str, Any]) -> list[str]:
    """Type names referenced anywhere in a fielddefs entry."""
    if isinstance(tree, str):
        return [tree] if tree in known else []
    if isinstance(tree, (tuple, list)):
        return [n for item in tree for n in _type_names(item, known)]
    return []


def _encoding(conn: Connection, is2: bool) -> str:
    ext = conn.ext
    fmt = getattr(ext, "serialization_format", None)
    return str(fmt) if fmt else ("cdr" if is2 else "ros1")


def _parse_definition(conn: Connection) -> dict[str, Any]:
    if conn.msgdef.format == MessageDefinitionFormat.MSG:
        return dict(get_types_from_msg(conn.msgdef.data, conn.msgtype))
    typs: dict[str, Any] = {}
    data = conn.msgdef.data
    if data.startswith(f"{_IDL_SEPARATOR}IDL: "):
        for part in data.split(_IDL_SEPARATOR)[1:]:
            _, idl = part.split("\n", 1)
            typs.update(get_types_from_idl(idl))
    else:
        typs.update(get_types_from_idl(data))
    return typs


def _metadata(folder: Path) -> dict[str, Any]:
    from ruamel.yaml import YAML

    try:
        loaded = YAML(typ="safe").load((folder / "metadata.yaml").read_text())
    except Exception:  # unreadable metadata is reported by rosbags itself
        return {}
    info = loaded.get("rosbag2_bagfile_information", {}) if isinstance(loaded, dict) else {}
    return info if isinstance(info, dict) else {}


def _storage_identifier(folder: Path) -> str:
    return str(_metadata(folder).get("storage_identifier", ""))


def _storage_files(folder: Path) -> list[Path]:
    """The bag's storage files, when they can be opened directly (not file-compressed)."""
    info = _metadata(folder)
    if str(info.get("compression_mode", "")).lower() in ("file", "message"):
        return []
    names = info.get("relative_file_paths") or []
    files = [folder / PurePath(str(n)).name for n in names]
    return [f for f in files if f.is_file() and f.suffix in (".db3", ".mcap")]


def _ros1_compression(path: Path) -> str:
    """Chunk compressions of a ROS 1 bag, from its chunk headers."""
    from rosbags.rosbag1.reader import Header, RecordType

    found: set[str] = set()
    reader = Reader1(path)
    try:
        reader.open()
    except _BAG_ERRORS:
        return ""
    try:
        assert reader.bio is not None
        for info in reader.chunk_infos:
            reader.bio.seek(info.pos)
            found.add(Header.read(reader.bio, RecordType.CHUNK).get_string("compression"))
    except _BAG_ERRORS:
        pass
    finally:
        reader.close()
    return ", ".join(sorted(found)) or "none"


def _bag_error(where: str, err: BaseException) -> InputFileError:
    text = _first_line(err)
    if "not indexed" in text:
        return CorruptLogError(
            f"{where}: ROS 1 bag without index (recording interrupted?); rosbags cannot read "
            "it: run `rosbag reindex` on it first"
        )
    if isinstance(err, FileNotFoundError):
        return InputFileError(f"{where}: {text}")
    return CorruptLogError(f"{where}: cannot read the bag: {text}")


def _first_line(err: BaseException) -> str:
    text = " ".join(str(a) for a in err.args) if err.args else str(err)
    text = text.strip()
    return text.splitlines()[0] if text else type(err).__name__
