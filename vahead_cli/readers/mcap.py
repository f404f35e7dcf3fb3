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
"""

from __future__ import annotations

import io
import json
import struct
import zlib
from collections.abc import Callable, Iterator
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
    Channel,
    Chunk,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    Message,
    MessageIndex,
    Schema,
)
from mcap.stream_reader import CRCValidationError, StreamReader, breakup_chunk
from mcap.summary import Summary
from mcap.well_known import MessageEncoding, SchemaEncoding
from mcap_protobuf.decoder import DecoderFactory as ProtobufDecoderFactory
from mcap_ros1.decoder import DecoderFactory as Ros1DecoderFactory
from mcap_ros2.decoder import DecoderFactory as Ros2DecoderFactory

from vahead_cli.errors import CorruptLogError, InputFileError
from vahead_cli.readers.collect import FileCollector, FileInventory
from vahead_cli.readers.fastcdr import CdrPlan, compile_plan
from vahead_cli.readers.lengths import bounded_stream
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
try:  # the codecs and their error classes, when installed (they ship with mcap's extras)
    import zstandard

    _ZSTD: Any = zstandard
    _CODEC_ERRORS: tuple[type[BaseException], ...] = (zstandard.ZstdError,)
except ImportError:  # pragma: no cover
    _ZSTD = None
    _CODEC_ERRORS = ()
try:
    import lz4.frame

    _LZ4: Any = lz4.frame
except ImportError:  # pragma: no cover
    _LZ4 = None
_ALL_DAMAGE: Final = _DAMAGE + _CODEC_ERRORS
_RECORD_HEAD: Final = 1 + 8  # opcode byte + record length
IntArray = npt.NDArray[np.int64]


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

    def __init__(self) -> None:
        self._factories: list[DecoderFactory] = [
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

    Returns
    -------
    FileInventory
        Topics, counts, times, profile, library and compression.

    Raises
    ------
    InputFileError
        The file cannot be opened.
    CorruptLogError
        Truncated file or corrupt chunk (without ``recover``).
    """
    try:
        stream: IO[bytes] = open(path, "rb")  # noqa: SIM115 - closed below
    except OSError as err:
        raise InputFileError(f"{path}: cannot open: {err.strerror or err}") from err
    with stream:
        inventory = FileInventory(path=path, format="mcap")
        header, summary, problem = _open(stream, path)
        inventory.profile = header.profile if header else ""
        inventory.library = header.library if header else ""
        if summary is not None and summary.chunk_indexes and problem is None:
            _inventory_from_summary(inventory, summary)
            collector.topics_known(inventory.topics)
            try:
                _read_indexed(stream, path, summary, collector, inventory, progress)
                if scan_all:
                    _times_from_indexes(stream, path, summary, inventory)
                return inventory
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
        )
        _read_streaming(
            stream,
            path,
            collector,
            fresh,
            recover=recover,
            progress=progress,
            problem=problem,
            has_summary=summary is not None,
        )
        return fresh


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
    reader = _read_chunks(stream, path, summary, collector, inventory, wanted_ids, total, progress)
    if stats is not None and any(
        reader.located.get(i, 0) < stats.channel_message_counts.get(i, 0) for i in wanted_ids
    ):
        # The message indexes list fewer messages than the statistics count: read again
        # record by record, as the library would.
        collector.reset()
        inventory.undecodable = before[0]
        for name, info in inventory.topics.items():
            info.undecodable = before[1].get(name, 0)
        reader = _read_chunks(
            stream, path, summary, collector, inventory, wanted_ids, total, progress, False
        )
    _note_problems(inventory, reader.decoders)


def _read_chunks(
    stream: IO[bytes],
    path: str,
    summary: Summary,
    collector: FileCollector,
    inventory: FileInventory,
    wanted_ids: list[int],
    total: int | None,
    progress: bool,
    use_index: bool = True,
) -> _ChunkReader:
    """One pass over the chunks holding mapped channels; returns the reader that did it."""
    reader = _ChunkReader(stream, summary, collector, inventory, set(wanted_ids), use_index)
    bar = Progress(path, total=total, enabled=progress)
    with bar:
        try:
            for chunk_index in summary.chunk_indexes:
                offsets = chunk_index.message_index_offsets
                if offsets and not reader.wanted_ids.intersection(offsets):
                    continue
                bar.update(reader.read(chunk_index))
        except CRCValidationError as err:
            raise CorruptLogError(
                f"{path}: corrupt MCAP chunk ({err}); rerun with --recover to skip corrupt chunks"
            ) from err
        except _ALL_DAMAGE as err:
            raise CorruptLogError(
                f"{path}: damaged MCAP chunk ({type(err).__name__}: {err}); rerun with "
                "--recover to skip damaged chunks"
            ) from err
    return reader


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
        use_index: bool = True,
    ) -> None:
        self.stream = stream
        self.summary = summary
        self.collector = collector
        self.inventory = inventory
        self.wanted_ids = wanted_ids
        self.use_index = use_index
        #: Messages found per mapped channel id.
        self.located: dict[int, int] = {}
        self.decoders = _Decoders()
        self._plans: dict[tuple[int, tuple[str, ...], bool], CdrPlan | None] = {}

    def read(self, chunk_index: ChunkIndex) -> int:
        """Collect the mapped messages of one chunk; returns how many were taken."""
        self.stream.seek(chunk_index.chunk_start_offset + _RECORD_HEAD, io.SEEK_SET)
        chunk = Chunk.read(ReadDataStream(self.stream))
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
    if chunk.compression == "zstd" and _ZSTD is not None:
        data: bytes = _ZSTD.decompress(chunk.data, chunk.uncompressed_size)
    elif chunk.compression == "lz4" and _LZ4 is not None:
        data = _LZ4.decompress(chunk.data)
    elif chunk.compression == "":
        data = chunk.data
    else:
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
                channel = summary.channels[channel_id]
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
    reader = SeekingReader(stream, validate_crcs=True)
    try:
        for _schema, channel, message in reader.iter_messages(log_time_order=False):
            inventory.topic(channel.topic).see(message.log_time)
    except _ALL_DAMAGE as err:
        raise CorruptLogError(f"{path}: damaged MCAP chunk ({err})") from err
    for info in inventory.topics.values():
        if info.count is None:
            info.count = 0


def _read_streaming(
    stream: IO[bytes],
    path: str,
    collector: FileCollector,
    inventory: FileInventory,
    *,
    recover: bool,
    progress: bool,
    problem: str | None,
    has_summary: bool,
) -> None:
    stream.seek(0, io.SEEK_SET)
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    decoders = _Decoders()
    counts = _StreamCounts()
    compressions: set[str] = set()
    failure: str | None = None
    records: Iterator[Any] = StreamReader(stream, emit_chunks=True).records
    bar = Progress(path, total=None, enabled=progress)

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

    with bar:
        while True:
            try:
                record = next(records)
            except StopIteration:
                break
            except _ALL_DAMAGE as err:
                failure = f"{type(err).__name__}: {err}" if str(err) else type(err).__name__
                break
            if isinstance(record, Chunk):
                compressions.add(record.compression or "none")
                try:
                    inner = breakup_chunk(record, validate_crc=True)
                except _ALL_DAMAGE as err:
                    if not recover:
                        raise CorruptLogError(
                            f"{path}: corrupt MCAP chunk {counts.chunks + counts.bad_chunks + 1} "
                            f"({err}); rerun with --recover to skip corrupt chunks"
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
        if not has_summary and problem is None:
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
