"""MCAP logs, read with the ``mcap`` library.

Decoders: ROS 2 CDR (``mcap_ros2``), ROS 1 (``mcap_ros1``), protobuf (``mcap_protobuf``) and
JSON (``json.loads``), chosen per channel from its message encoding and schema. A fresh set
of decoder factories is built for every file: the factories cache decoders by schema id, and
schema ids are only unique within one file.

Two ways through a file:

indexed
    A file with a summary section and chunk indexes is read with ``make_reader`` and
    ``validate_crcs=True``: only chunks holding mapped topics are decompressed, and a chunk
    whose CRC does not match raises :class:`CorruptLogError`.
streaming
    A file without a summary (unindexed), or whose summary cannot be read (truncated or
    unfinished), is read record by record with ``StreamReader(emit_chunks=True)``, checking
    each chunk's CRC. A truncated file raises :class:`CorruptLogError` saying how many
    messages in how many intact chunks are recoverable; with ``recover=True`` those are read
    (and corrupt chunks skipped) and a warning says what was lost.

Channels and schemas are taken wherever the file has them: from the summary, or, when the
summary does not repeat them (the specification allows that; the mcap Writer with
``repeat_channels=False`` writes such files), from the chunks' own records, or else by a
streaming pass. The third-party conformance suite (``tests/test_mcap_conformance.py``)
checks every layout.

With ``check=True`` (``inspect``'s default) the whole file is verified first
(:func:`check_integrity`): every record length against the bytes that remain, the CRC of
every chunk and attachment, the data section CRC in DataEnd and the summary CRC in the
Footer. Damage raises :class:`CorruptLogError` naming its byte offset; with ``recover=True``
it becomes a warning and the intact chunks are read.
"""

from __future__ import annotations

import io
import json
import struct
import zlib
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from typing import IO, Any, Final

import numpy as np
import numpy.typing as npt
from mcap.data_stream import ReadDataStream
from mcap.decoder import DecoderFactory
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.reader import SeekingReader
from mcap.records import (
    Attachment,
    Channel,
    Chunk,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    Message,
    MessageIndex,
    Metadata,
    Schema,
)
from mcap.stream_reader import CRCValidationError, StreamReader, breakup_chunk
from mcap.summary import Summary
from mcap.well_known import MessageEncoding, SchemaEncoding
from mcap_protobuf.decoder import DecoderFactory as ProtobufDecoderFactory
from mcap_ros1.decoder import DecoderFactory as Ros1DecoderFactory
from mcap_ros2.decoder import DecoderFactory as Ros2DecoderFactory

from vahead_cli.arrays import IntArray
from vahead_cli.errors import CorruptLogError, InputFileError
from vahead_cli.readers.collect import FileCollector, FileInventory
from vahead_cli.readers.fastcdr import CdrPlan, compile_plan
from vahead_cli.readers.lengths import bounded_stream
from vahead_cli.readers.mcapcheck import (
    CODEC_ERRORS,
    McapIntegrity,
    check_integrity,
    decompress_records,
)
from vahead_cli.readers.progress import Progress

#: What the mcap library raises on a damaged or truncated file (it has no single base class:
#: short reads raise EndOfFile, bad lengths struct.error, bad text UnicodeDecodeError, bad
#: compressed data the codec's own errors, which derive from Exception directly).
_DAMAGE: Final = (
    McapError,
    struct.error,
    ValueError,
    EOFError,
    OSError,
    KeyError,
    IndexError,
    RuntimeError,
    MemoryError,
    OverflowError,
)
_ALL_DAMAGE: Final = _DAMAGE + CODEC_ERRORS
_RECORD_HEAD: Final = 1 + 8  # opcode byte + record length


class _JsonDecoderFactory(DecoderFactory):
    """Decodes channels with message encoding ``json`` into dicts and lists."""

    def decoder_for(
        self, message_encoding: str, schema: Schema | None
    ) -> Callable[[bytes], Any] | None:
        if message_encoding != "json":
            return None
        return json.loads


class _Decoders:
    """Per-file decoders, one per channel, from fresh factories."""

    def __init__(self, extra: Sequence[Callable[[], DecoderFactory]] = ()) -> None:
        self._factories: list[DecoderFactory] = [
            *(make() for make in extra),
            Ros2DecoderFactory(),
            Ros1DecoderFactory(),
            ProtobufDecoderFactory(),
            _JsonDecoderFactory(),
        ]
        self._by_channel: dict[int, Callable[[bytes], Any] | None] = {}
        self.problems: dict[str, str] = {}

    def decode(self, schema: Schema | None, channel: Channel, data: bytes) -> tuple[bool, Any]:
        """(True, message) or (False, None) when the message cannot be decoded."""
        if channel.id not in self._by_channel:
            self._by_channel[channel.id] = self._make(schema, channel)
        decoder = self._by_channel[channel.id]
        if decoder is None:
            return False, None
        try:
            return True, decoder(data)
        except Exception as err:  # any decoder failure means: this message is undecodable
            self.problems.setdefault(channel.topic, f"{type(err).__name__}: {err}")
            return False, None

    def _make(self, schema: Schema | None, channel: Channel) -> Callable[[bytes], Any] | None:
        for factory in self._factories:
            try:
                decoder = factory.decoder_for(channel.message_encoding, schema)
            except Exception as err:  # a schema the factory cannot parse (e.g. a .srv)
                self.problems[channel.topic] = f"schema {schema.name if schema else '?'}: {err}"
                return None
            if decoder is not None:
                return decoder
        encoding = schema.encoding if schema else "no schema"
        self.problems[channel.topic] = (
            f"no decoder for message encoding {channel.message_encoding!r} ({encoding})"
        )
        return None


@dataclass(kw_only=True)
class _StreamCounts:
    chunks: int = 0
    bad_chunks: int = 0
    messages: int = 0
    data_complete: bool = False
    footer: bool = False


def read_mcap(
    path: str,
    collector: FileCollector,
    *,
    recover: bool = False,
    progress: bool = False,
    scan_all: bool = False,
    check: bool = False,
    decoders: Sequence[Callable[[], DecoderFactory]] = (),
) -> FileInventory:
    """Read the mapped topics of one MCAP file into ``collector``.

    Parameters
    ----------
    path
        The MCAP file.
    collector
        Receives the decoded messages of the mapped topics.
    recover
        Read the intact part of a truncated file and skip corrupt chunks, instead of raising.
    progress
        Show a progress bar on a terminal.
    scan_all
        Also count every message per topic with first/last time (``inspect``); from the
        message indexes when the file has them, else by a scan.
    check
        Verify the whole file's integrity first (:func:`check_integrity`): CRCs of every
        chunk and attachment, of the data section and of the summary.
    decoders
        Makers of extra decoder factories (e.g. a ``DecoderFactory`` subclass), called once
        per file and consulted before the built-in ones.

    Returns
    -------
    FileInventory
        Topics, counts, times, profile, library and compression.

    Raises
    ------
    InputFileError
        The file cannot be opened.
    CorruptLogError
        Truncated file, corrupt chunk, or (with ``check``) any CRC that does not match, with
        its byte offset (without ``recover``).
    """
    try:
        stream: IO[bytes] = open(path, "rb")  # noqa: SIM115 - closed below
    except OSError as err:
        raise InputFileError(f"{path}: cannot open: {err.strerror or err}") from err
    with stream:
        inventory = FileInventory(path=path, format="mcap")
        integrity = _checked(stream, path, recover) if check else None
        header, summary, problem = _open(stream, path)
        inventory.profile = header.profile if header else ""
        inventory.library = header.library if header else ""
        if summary is not None and summary.chunk_indexes and problem is None:
            problem = _complete_summary(stream, path, summary)
        if summary is not None and summary.chunk_indexes and problem is None:
            _inventory_from_summary(inventory, summary)
            collector.topics_known(inventory.topics)
            try:
                _read_indexed(stream, path, summary, collector, inventory, progress, decoders)
                if scan_all:
                    _times_from_indexes(stream, path, summary, inventory)
                return _with_integrity(inventory, integrity)
            except CorruptLogError:
                if not recover:
                    raise
                collector.reset()
                inventory.notes.append("corrupt chunk: read again by streaming (--recover)")
        fresh = FileInventory(
            path=path,
            format="mcap",
            profile=inventory.profile,
            library=inventory.library,
            notes=inventory.notes,
            warnings=inventory.warnings,
        )
        _read_streaming(
            stream,
            path,
            collector,
            fresh,
            _StreamOptions(
                recover=recover,
                progress=progress,
                problem=problem,
                has_summary=summary is not None,
                decoders=tuple(decoders),
            ),
        )
        return _with_integrity(fresh, integrity)


def _checked(stream: IO[bytes], path: str, recover: bool) -> McapIntegrity:
    """The file's integrity (:func:`check_integrity`); damage raises unless ``recover`` or
    the file is truncated (the read then says what is recoverable).

    Raises
    ------
    CorruptLogError
        A record length or CRC that does not match, naming the byte offset.
    """
    try:
        integrity = check_integrity(stream)
    except OSError as err:
        raise InputFileError(f"{path}: cannot read: {err.strerror or err}") from err
    # a truncated file: the read says how much is recoverable (and reads it with recover)
    if integrity.damage and not recover and not integrity.truncated:
        more = len(integrity.damage) - 1
        raise CorruptLogError(
            f"{path}: damaged MCAP at {integrity.damage[0]}"
            + (f" (and {more} more)" if more else "")
            + "; rerun with --recover to read the intact chunks"
        )
    return integrity


def _with_integrity(inventory: FileInventory, integrity: McapIntegrity | None) -> FileInventory:
    """The inventory with the counts and damage of the integrity check, if one was made."""
    if integrity is None:
        return inventory
    inventory.size_bytes = integrity.size_bytes
    inventory.attachments = integrity.attachments
    inventory.metadata = integrity.metadata
    inventory.stored_bytes = integrity.compressed_bytes
    inventory.uncompressed_bytes = integrity.uncompressed_bytes
    inventory.integrity = (
        f"{len(integrity.damage)} damaged (--recover)"
        if integrity.damage
        else f"ok ({integrity.crcs_checked} CRCs match)"
    )
    inventory.warnings.extend(f"{inventory.path}: damaged at {d}" for d in integrity.damage)
    return inventory


def _open(stream: IO[bytes], path: str) -> tuple[Header | None, Summary | None, str | None]:
    """Header, summary (None when unindexed) and a problem reading the summary, if any."""
    try:
        # bounded: a damaged summary length reads short instead of allocating gigabytes
        reader = SeekingReader(bounded_stream(stream, owns=False), validate_crcs=True)
    except _ALL_DAMAGE as err:
        raise InputFileError(f"{path}: not a readable MCAP file: {err}") from err
    header: Header | None
    try:
        header = reader.get_header()
    except _ALL_DAMAGE:
        header = None
    try:
        return header, reader.get_summary(), None
    except _ALL_DAMAGE as err:
        return header, None, f"{type(err).__name__}: {err}" if str(err) else type(err).__name__


def _complete_summary(stream: IO[bytes], path: str, summary: Summary) -> str | None:
    """Add the channels and schemas the summary does not repeat, from the chunks' records.

    The specification lets a summary index chunks without repeating the Channel and Schema
    records; they are then only inside the chunks. The chunks are read in file order until
    every channel the indexes and statistics name (and its schema) is known; without
    statistics or message indexes, all chunks. Returns None when complete, else why not
    (the file is then read by streaming).

    Raises
    ------
    CorruptLogError
        A chunk read for this cannot be decoded or fails its CRC.
    """
    if _summary_complete(summary) is True:
        return None
    for chunk_index in summary.chunk_indexes:
        try:
            for record in breakup_chunk(_chunk_at(stream, chunk_index), validate_crc=True):
                if isinstance(record, Schema):
                    summary.schemas.setdefault(record.id, record)
                elif isinstance(record, Channel):
                    summary.channels.setdefault(record.id, record)
        except _ALL_DAMAGE as err:
            raise CorruptLogError(
                f"{path}: damaged MCAP chunk at byte {chunk_index.chunk_start_offset} "
                f"({type(err).__name__}: {err}); rerun with --recover to skip damaged chunks"
            ) from err
        if _summary_complete(summary) is True:
            return None
    if _summary_complete(summary) is False:
        return "channels or schemas in neither the summary nor the chunks"
    return None


def _summary_complete(summary: Summary) -> bool | None:
    """True: every channel and schema needed is known; False: some is not; None: cannot tell
    (no statistics, no message indexes), only a pass over all chunks can."""
    stats = summary.statistics
    needed = {i for c in summary.chunk_indexes for i in c.message_index_offsets}
    if stats is not None:
        needed |= {i for i, n in stats.channel_message_counts.items() if n}
    schemas = {c.schema_id for c in summary.channels.values() if c.schema_id}
    if not needed <= set(summary.channels) or not schemas <= set(summary.schemas):
        return False
    if stats is not None:
        return (
            len(summary.channels) >= stats.channel_count
            and len(summary.schemas) >= stats.schema_count
        )
    if all(c.message_index_offsets for c in summary.chunk_indexes) or summary.channels:
        return True
    return None


def _chunk_at(stream: IO[bytes], chunk_index: ChunkIndex) -> Chunk:
    """The Chunk record a chunk index points at."""
    stream.seek(chunk_index.chunk_start_offset + _RECORD_HEAD, io.SEEK_SET)
    chunk: Chunk = Chunk.read(ReadDataStream(stream))
    return chunk


def _inventory_from_summary(inventory: FileInventory, summary: Summary) -> None:
    stats = summary.statistics
    counts: dict[int, int] = dict(stats.channel_message_counts) if stats else {}
    for channel in summary.channels.values():
        schema = summary.schemas.get(channel.schema_id)
        info = inventory.topic(
            channel.topic, schema.name if schema else "", channel.message_encoding
        )
        if stats is not None:
            info.count = (info.count or 0) + counts.get(channel.id, 0)
    compressions = sorted({c.compression or "none" for c in summary.chunk_indexes})
    inventory.compression = ", ".join(compressions)
    inventory.chunks = len(summary.chunk_indexes)
    inventory.stored_bytes = sum(c.compressed_size for c in summary.chunk_indexes)
    inventory.uncompressed_bytes = sum(c.uncompressed_size for c in summary.chunk_indexes)
    inventory.attachments = stats.attachment_count if stats else len(summary.attachment_indexes)
    inventory.metadata = stats.metadata_count if stats else len(summary.metadata_indexes)
    if stats is not None and stats.message_count:
        inventory.start_ns = stats.message_start_time
        inventory.end_ns = stats.message_end_time
    elif summary.chunk_indexes:
        inventory.start_ns = min(c.message_start_time for c in summary.chunk_indexes)
        inventory.end_ns = max(c.message_end_time for c in summary.chunk_indexes)


def _read_indexed(
    stream: IO[bytes],
    path: str,
    summary: Summary,
    collector: FileCollector,
    inventory: FileInventory,
    progress: bool,
    decoders: Sequence[Callable[[], DecoderFactory]] = (),
) -> None:
    """Read the chunks holding mapped topics, one at a time, in file order.

    Per chunk, the messages of each mapped channel are located through the chunk's message
    index (array work, no record objects) and, when the channel's layout allows it, decoded
    all at once by :mod:`vahead_cli.readers.fastcdr`; otherwise, or when the index does not
    match the chunk, message by message with the library's decoder. Only one chunk is held
    in memory at a time.
    """
    wanted = [t for t in collector.topics if t in inventory.topics]
    if not wanted:
        return
    stats = summary.statistics
    wanted_ids = [c.id for c in summary.channels.values() if c.topic in wanted]
    total: int | None = None
    if stats is not None:
        total = sum(stats.channel_message_counts.get(i, 0) for i in wanted_ids)
    before = (inventory.undecodable, {n: t.undecodable for n, t in inventory.topics.items()})
    reader = _ChunkReader(stream, summary, collector, inventory, set(wanted_ids), decoders)
    _read_chunks(reader, path, total, progress)
    if stats is not None and any(
        reader.located.get(i, 0) < stats.channel_message_counts.get(i, 0) for i in wanted_ids
    ):
        # The message indexes list fewer messages than the statistics count: read again
        # record by record, as the library would.
        collector.reset()
        inventory.undecodable = before[0]
        for name, info in inventory.topics.items():
            info.undecodable = before[1].get(name, 0)
        reader = _ChunkReader(stream, summary, collector, inventory, set(wanted_ids), decoders)
        reader.use_index = False
        _read_chunks(reader, path, total, progress)
    _note_problems(inventory, reader.decoders)


def _read_chunks(reader: _ChunkReader, path: str, total: int | None, progress: bool) -> None:
    """One pass of ``reader`` over the chunks holding its mapped channels."""
    bar = Progress(path, total=total, enabled=progress)
    with bar:
        try:
            for chunk_index in reader.summary.chunk_indexes:
                offsets = chunk_index.message_index_offsets
                if offsets and not reader.wanted_ids.intersection(offsets):
                    continue
                bar.update(reader.read(chunk_index))
        except CRCValidationError as err:
            raise CorruptLogError(
                f"{path}: corrupt MCAP chunk at byte {chunk_index.chunk_start_offset} ({err}); "
                "rerun with --recover to skip corrupt chunks"
            ) from err
        except _ALL_DAMAGE as err:
            raise CorruptLogError(
                f"{path}: damaged MCAP chunk at byte {chunk_index.chunk_start_offset} "
                f"({type(err).__name__}: {err}); rerun with --recover to skip damaged chunks"
            ) from err


#: Message record: opcode (1), record length (8), channel id (2), sequence (4), log time (8),
#: publish time (8), then the payload.
_MESSAGE_HEAD: Final = 1 + 8 + 2 + 4 + 8 + 8
_INDEX_ENTRY: Final = np.dtype([("log_time", "<u8"), ("offset", "<u8")])


class _ChunkReader:
    """Reads the mapped channels of one chunk at a time (see :func:`_read_indexed`)."""

    def __init__(
        self,
        stream: IO[bytes],
        summary: Summary,
        collector: FileCollector,
        inventory: FileInventory,
        wanted_ids: set[int],
        decoders: Sequence[Callable[[], DecoderFactory]] = (),
    ) -> None:
        self.stream = stream
        self.summary = summary
        self.collector = collector
        self.inventory = inventory
        self.wanted_ids = wanted_ids
        #: Find messages through the message indexes (False: every record of the chunk).
        self.use_index = True
        #: Messages found per mapped channel id.
        self.located: dict[int, int] = {}
        self.decoders = _Decoders(decoders)
        self._plans: dict[tuple[int, tuple[str, ...], bool], CdrPlan | None] = {}

    def read(self, chunk_index: ChunkIndex) -> int:
        """Collect the mapped messages of one chunk; returns how many were taken."""
        chunk = _chunk_at(self.stream, chunk_index)
        ids = [i for i in chunk_index.message_index_offsets if i in self.wanted_ids]
        located = self._locate(chunk_index, chunk, ids) if ids and self.use_index else None
        if located is None:
            return self._read_records(chunk)
        data, batches = located
        taken = 0
        for channel_id, (log_ns, starts, lengths) in batches.items():
            self.located[channel_id] = self.located.get(channel_id, 0) + int(log_ns.size)
            channel = self.summary.channels[channel_id]
            if not self.collector.wants(channel.topic):
                continue
            schema = self.summary.schemas.get(channel.schema_id)
            plan = self._plan(channel, schema)
            columns = plan.decode(data, starts, lengths) if plan is not None else None
            if columns is not None:
                self.collector.add_columns(channel.topic, log_ns, columns.values, columns.header_ns)
            else:
                for t, s, n in zip(log_ns.tolist(), starts.tolist(), lengths.tolist(), strict=True):
                    self._take(schema, channel, t, data[s : s + n])
            taken += int(log_ns.size)
        return taken

    def _locate(
        self, chunk_index: ChunkIndex, chunk: Chunk, ids: list[int]
    ) -> tuple[bytes, dict[int, tuple[IntArray, IntArray, IntArray]]] | None:
        """The chunk's records and, per mapped channel, its messages from the message index.

        None when an index entry does not point at a message record of its channel (then
        the chunk is read record by record); a damaged chunk raises as in the library.
        """
        data = _chunk_records(chunk)
        if data is None:
            return None
        view = np.frombuffer(data, dtype=np.uint8)
        batches: dict[int, tuple[IntArray, IntArray, IntArray]] = {}
        for channel_id in ids:
            entries = self._message_index(chunk_index.message_index_offsets[channel_id], channel_id)
            if entries is None:
                return None
            offsets = np.sort(entries["offset"].astype(np.int64), kind="stable")
            if offsets.size and (offsets[-1] + _MESSAGE_HEAD > view.size or offsets[0] < 0):
                return None
            head = offsets[:, None] + np.arange(_MESSAGE_HEAD, dtype=np.int64)
            raw = np.ascontiguousarray(view[head])
            opcode = raw[:, 0]
            length = raw[:, 1:9].copy().view("<u8").ravel().astype(np.int64)
            channel = raw[:, 9:11].copy().view("<u2").ravel()
            log_ns = raw[:, 15:23].copy().view("<u8").ravel().astype(np.int64)
            if (
                np.any(opcode != Opcode.MESSAGE)
                or np.any(channel != channel_id)
                or np.any(length < _MESSAGE_HEAD - _RECORD_HEAD)
                or np.any(offsets + _RECORD_HEAD + length > view.size)
            ):
                return None
            batches[channel_id] = (
                log_ns,
                offsets + _MESSAGE_HEAD,
                length - (_MESSAGE_HEAD - _RECORD_HEAD),
            )
        return data, batches

    def _message_index(self, offset: int, channel_id: int) -> npt.NDArray[Any] | None:
        """The (log time, offset) entries of one message index record; None if malformed."""
        self.stream.seek(offset, io.SEEK_SET)
        head = self.stream.read(_RECORD_HEAD + 2 + 4)
        if len(head) < _RECORD_HEAD + 6 or head[0] != Opcode.MESSAGE_INDEX:
            return None
        index_channel, size = struct.unpack_from("<HI", head, _RECORD_HEAD)
        if index_channel != channel_id or size % _INDEX_ENTRY.itemsize:
            return None
        body = self.stream.read(size)
        if len(body) != size:
            return None
        return np.frombuffer(body, dtype=_INDEX_ENTRY)

    def _read_records(self, chunk: Chunk) -> int:
        """The library's way: every record of the chunk, the mapped messages decoded."""
        taken = 0
        for record in breakup_chunk(chunk, validate_crc=True):
            if not isinstance(record, Message) or record.channel_id not in self.wanted_ids:
                continue
            self.located[record.channel_id] = self.located.get(record.channel_id, 0) + 1
            channel = self.summary.channels[record.channel_id]
            if not self.collector.wants(channel.topic):
                continue
            self._take(
                self.summary.schemas.get(channel.schema_id), channel, record.log_time, record.data
            )
            taken += 1
        return taken

    def _take(self, schema: Schema | None, channel: Channel, log_ns: int, data: bytes) -> None:
        ok, decoded = self.decoders.decode(schema, channel, data)
        if not ok:
            self.inventory.count_undecodable(channel.topic)
            return
        self.collector.add(channel.topic, log_ns, decoded, schema.name if schema else "")

    def _plan(self, channel: Channel, schema: Schema | None) -> CdrPlan | None:
        """The fast plan of a channel for its active signals (cached), or None."""
        if (
            schema is None
            or channel.message_encoding != MessageEncoding.CDR
            or schema.encoding != SchemaEncoding.ROS2
        ):
            return None
        fields = self.collector.fields_of(channel.topic)
        header = self.collector.needs_header(channel.topic)
        key = (channel.id, tuple(f.text for f, _ in fields), header)
        if key not in self._plans:
            try:
                text = schema.data.decode()
            except UnicodeDecodeError:
                self._plans[key] = None
            else:
                self._plans[key] = compile_plan(schema.name, text, fields, header=header)
        return self._plans[key]


def _chunk_records(chunk: Chunk) -> bytes | None:
    """The uncompressed records of a chunk, CRC-checked as the library does.

    None for a compression this module does not handle itself (the library then reads it).
    """
    data = decompress_records(chunk.compression, chunk.data, chunk.uncompressed_size)
    if data is None:
        return None
    if chunk.uncompressed_crc != 0:
        crc = zlib.crc32(data)
        if crc != chunk.uncompressed_crc:
            raise CRCValidationError(expected=chunk.uncompressed_crc, actual=crc, record=chunk)
    return data


def _times_from_indexes(
    stream: IO[bytes], path: str, summary: Summary, inventory: FileInventory
) -> None:
    """Per-topic first/last log time (and counts) from the message indexes, or by a scan."""
    if not all(c.message_index_offsets for c in summary.chunk_indexes):
        _scan_counts(stream, path, summary, inventory)
        return
    counts: dict[str, int] = {}
    for info in inventory.topics.values():
        info.first_ns = info.last_ns = None
    try:
        for chunk_index in summary.chunk_indexes:
            for channel_id, offset in chunk_index.message_index_offsets.items():
                stream.seek(offset + _RECORD_HEAD, io.SEEK_SET)
                index = MessageIndex.read(ReadDataStream(stream))
                channel = summary.channels.get(channel_id)
                if channel is None:
                    raise CorruptLogError(
                        f"{path}: MCAP message index at byte {offset} names channel "
                        f"{channel_id}, which has no Channel record"
                    )
                if not index.records:
                    continue
                times = [t for t, _ in index.records]
                info = inventory.topic(channel.topic)
                lo, hi = min(times), max(times)
                info.first_ns = lo if info.first_ns is None else min(info.first_ns, lo)
                info.last_ns = hi if info.last_ns is None else max(info.last_ns, hi)
                counts[channel.topic] = counts.get(channel.topic, 0) + len(times)
    except _ALL_DAMAGE as err:
        raise CorruptLogError(f"{path}: damaged MCAP message index ({err})") from err
    if summary.statistics is None:
        for topic, count in counts.items():
            inventory.topic(topic).count = count
    else:
        for topic, count in counts.items():
            info = inventory.topic(topic)
            if info.count != count:
                inventory.notes.append(
                    f"{topic}: statistics say {info.count} messages, the indexes {count}"
                )


def _scan_counts(stream: IO[bytes], path: str, summary: Summary, inventory: FileInventory) -> None:
    """Count messages and times per topic by reading every chunk (no decoding)."""
    for info in inventory.topics.values():
        info.count, info.first_ns, info.last_ns = None, None, None
    for chunk_index in summary.chunk_indexes:
        try:
            records = breakup_chunk(_chunk_at(stream, chunk_index), validate_crc=True)
        except _ALL_DAMAGE as err:
            raise CorruptLogError(
                f"{path}: damaged MCAP chunk at byte {chunk_index.chunk_start_offset} ({err})"
            ) from err
        for record in records:
            if isinstance(record, Message):
                channel = summary.channels.get(record.channel_id)
                if channel is None:
                    inventory.undecodable += 1  # no Channel record anywhere: cannot name it
                    continue
                inventory.topic(channel.topic).see(record.log_time)
    for info in inventory.topics.values():
        if info.count is None:
            info.count = 0


@dataclass(frozen=True, kw_only=True)
class _StreamOptions:
    """How :func:`_read_streaming` reads: see :func:`read_mcap`; ``problem``: why the summary
    cannot be used (None: there is none); ``has_summary``: the file claims one."""

    recover: bool
    progress: bool
    problem: str | None
    has_summary: bool
    decoders: tuple[Callable[[], DecoderFactory], ...] = ()


def _read_streaming(
    stream: IO[bytes],
    path: str,
    collector: FileCollector,
    inventory: FileInventory,
    options: _StreamOptions,
) -> None:
    """Read the file record by record (see the module docstring, "streaming")."""
    recover = options.recover
    stream.seek(0, io.SEEK_SET)
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    decoders = _Decoders(options.decoders)
    counts = _StreamCounts()
    compressions: set[str] = set()
    failure: str | None = None
    records: Iterator[Any] = StreamReader(stream, emit_chunks=True).records
    bar = Progress(path, total=None, enabled=options.progress)
    inventory.attachments = inventory.metadata = 0
    inventory.stored_bytes = inventory.uncompressed_bytes = 0

    def take(message: Message) -> None:
        channel = channels.get(message.channel_id)
        counts.messages += 1
        if channel is None:
            inventory.undecodable += 1  # a message before its channel: cannot even name it
            return
        inventory.topic(channel.topic).see(message.log_time)
        if not collector.wants(channel.topic):
            return
        bar.update()
        schema = schemas.get(channel.schema_id)
        ok, decoded = decoders.decode(schema, channel, message.data)
        if not ok:
            inventory.count_undecodable(channel.topic)
            return
        collector.add(channel.topic, message.log_time, decoded, schema.name if schema else "")

    def register(record: Any) -> None:
        if isinstance(record, Schema):
            schemas[record.id] = record
        elif isinstance(record, Channel):
            channels[record.id] = record
            schema = schemas.get(record.schema_id)
            info = inventory.topic(
                record.topic, schema.name if schema else "", record.message_encoding
            )
            info.count = info.count or 0
        elif isinstance(record, Message):
            take(record)
        elif isinstance(record, Attachment):
            inventory.attachments = (inventory.attachments or 0) + 1
        elif isinstance(record, Metadata):
            inventory.metadata = (inventory.metadata or 0) + 1

    with bar:
        while True:
            at = stream.tell()  # the next record's offset (records are read whole)
            try:
                record = next(records)
            except StopIteration:
                break
            except _ALL_DAMAGE as err:
                failure = f"{type(err).__name__}: {err}" if str(err) else type(err).__name__
                break
            if isinstance(record, Chunk):
                compressions.add(record.compression or "none")
                inventory.stored_bytes = (inventory.stored_bytes or 0) + len(record.data)
                inventory.uncompressed_bytes = (
                    inventory.uncompressed_bytes or 0
                ) + record.uncompressed_size
                try:
                    inner = breakup_chunk(record, validate_crc=True)
                except _ALL_DAMAGE as err:
                    if not recover:
                        raise CorruptLogError(
                            f"{path}: corrupt MCAP chunk {counts.chunks + counts.bad_chunks + 1} "
                            f"at byte {at} ({err}); rerun with --recover to skip corrupt chunks"
                        ) from err
                    counts.bad_chunks += 1
                    continue
                counts.chunks += 1
                for item in inner:
                    register(item)
            elif isinstance(record, DataEnd):
                counts.data_complete = True
            elif isinstance(record, Footer):
                counts.footer = True
            else:
                register(record)
    _note_problems(inventory, decoders)
    _close_streaming(path, inventory, counts, compressions, failure, options)


def _close_streaming(
    path: str,
    inventory: FileInventory,
    counts: _StreamCounts,
    compressions: set[str],
    failure: str | None,
    options: _StreamOptions,
) -> None:
    """Fill the inventory after a streaming read; say what was lost or raise.

    ``failure`` is the damage that stopped the read (None: the records ran to their end).

    Raises
    ------
    CorruptLogError
        The data section breaks off and ``options.recover`` is off.
    """
    recover, problem = options.recover, options.problem
    inventory.chunks = counts.chunks + counts.bad_chunks
    inventory.compression = ", ".join(sorted(compressions))
    firsts = [t.first_ns for t in inventory.topics.values() if t.first_ns is not None]
    lasts = [t.last_ns for t in inventory.topics.values() if t.last_ns is not None]
    inventory.start_ns = min(firsts) if firsts else None
    inventory.end_ns = max(lasts) if lasts else None
    if counts.bad_chunks:
        inventory.warnings.append(
            f"{path}: skipped {counts.bad_chunks} corrupt chunk(s) (--recover)"
        )
    if failure is None and counts.footer:
        if not options.has_summary and problem is None:
            inventory.notes.append("no summary section (unindexed): read by streaming")
        elif problem is not None:
            inventory.warnings.append(
                f"{path}: summary section unreadable ({problem}); the data section is complete"
            )
        return
    if counts.data_complete:
        inventory.warnings.append(
            f"{path}: summary section unreadable ({problem or failure}); the data section is "
            "complete"
        )
        return
    recoverable = f"{counts.messages} messages in {counts.chunks} intact chunks" + (
        f" ({counts.bad_chunks} corrupt)" if counts.bad_chunks else ""
    )
    if not recover:
        raise CorruptLogError(
            f"{path}: truncated, unfinished or damaged MCAP (the data section breaks off: "
            f"{failure or problem}); {recoverable} are recoverable; rerun with --recover "
            "to read them"
        )
    inventory.warnings.append(f"{path}: truncated MCAP: recovered {recoverable}; the rest is lost")


def _note_problems(inventory: FileInventory, decoders: _Decoders) -> None:
    for topic, reason in decoders.problems.items():
        inventory.notes.append(f"{topic}: undecodable messages ({reason})")
