"""Length fields checked against the bytes that remain, before a library allocates them.

rosbags, python-can and asammdf read a record by its declared length (``f.read(n)``), and
Python allocates ``n`` bytes before it reads: one flipped bit in a length field of a 100 kB
file makes them ask for 4 GB or 16 EB (``MemoryError``, ``OverflowError``, or a machine
that swaps). The walks here read only the record framing of a file — a few bytes per
record, never a payload — and refuse a file whose lengths or offsets point beyond its end,
naming the byte offset; bytes after the last record (something appended) are reported as a
warning. They run before the library opens the file.

========  ===========================================================================
format    framing walked
========  ===========================================================================
ROS 1     records ``u32 header_len, header, u32 data_len, data`` from byte 13; the bag
          header's ``index_pos``, ``conn_count``, ``chunk_count``; every chunk info's
          ``chunk_pos`` must be a chunk record of the walk
MCAP      records ``u8 opcode, u64 length, body`` from byte 8 to the footer and the
          closing magic; every chunk index must name a chunk record of the walk with its
          length and compressed size
BLF       the file handed to python-can is a :class:`BoundedReader`
========  ===========================================================================
"""

from __future__ import annotations

import io
import os
import struct
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any, Final, cast

from vahead_cli.errors import CorruptLogError
from vahead_cli.readers.detect import MCAP_MAGIC, ROS1_MAGIC

_ROS1_START: Final = len(ROS1_MAGIC)
_ROS1_BAG_HEADER: Final = 0x03
_ROS1_CHUNK: Final = 0x05
_ROS1_CHUNK_INFO: Final = 0x06
_MCAP_START: Final = len(MCAP_MAGIC)
_MCAP_FOOTER: Final = 0x02
_MCAP_CHUNK: Final = 0x06
_MCAP_CHUNK_INDEX: Final = 0x08
#: Records walked at most (a 10 GB bag of 4 MB chunks has ~5 000); more is not a log.
_MAX_RECORDS: Final = 10_000_000


@dataclass(kw_only=True)
class Framing:
    """What a walk found: record starts by kind, and warnings for the reader to pass on."""

    #: Offset of each record of a kind (ROS 1 op / MCAP opcode) -> its total length [bytes].
    records: dict[int, dict[int, int]] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)


class BoundedReader(io.BufferedIOBase):
    """A read-only file whose ``read(n)`` never asks for more than the bytes that remain.

    A library reading a record by a damaged length then gets a short read (and reports it)
    instead of allocating the declared size. It is a buffered stream, not a raw one: the mcap
    library wraps raw streams in ``io.BufferedReader``, whose ``read(n)`` allocates ``n``.
    ``owns``: closing it closes ``file``.
    """

    def __init__(self, file: IO[bytes], *, owns: bool = True) -> None:
        super().__init__()
        self._file = file
        self._owns = owns
        at = file.tell()
        self._size = file.seek(0, os.SEEK_END)
        file.seek(at)

    def readable(self) -> bool:
        return True

    def seekable(self) -> bool:
        return True

    def seek(self, offset: int, whence: int = os.SEEK_SET) -> int:
        return self._file.seek(offset, whence)

    def tell(self) -> int:
        return self._file.tell()

    def read(self, size: int | None = -1) -> bytes:
        remaining = max(0, self._size - self._file.tell())
        if size is None or size < 0 or size > remaining:
            size = remaining
        return self._file.read(size)

    def read1(self, size: int | None = -1) -> bytes:
        return self.read(size)

    def readinto(self, buffer: Any) -> int:
        data = self.read(len(buffer))
        buffer[: len(data)] = data
        return len(data)

    def close(self) -> None:
        # not owning: stay open too (a library's buffered wrapper closes its raw file when
        # it is collected, while the caller still reads through another)
        if self._owns:
            self._file.close()
            super().close()


def bounded_stream(file: IO[bytes], *, owns: bool = True) -> IO[bytes]:
    """``file`` as a :class:`BoundedReader`, typed as the binary file libraries expect."""
    return cast(IO[bytes], BoundedReader(file, owns=owns))


def check_ros1_framing(path: Path, where: str) -> Framing:
    """Walk a ROS 1 bag's records (module docstring); CorruptLogError when one overruns."""
    framing = Framing()
    headers: dict[int, dict[str, bytes]] = {}
    with path.open("rb") as f:
        size = os.fstat(f.fileno()).st_size
        at = _ROS1_START
        index_pos, index_records = size, -1
        while at < size and len(headers) < _MAX_RECORDS and index_records != 0:
            header_len = _u32(f, at, size, where, "ROS 1 record header length")
            data_at = at + 4 + header_len
            if data_at + 4 > size:
                _overrun(where, "ROS 1 record header", at, data_at + 4, size)
            data_len = _u32(f, data_at, size, where, "ROS 1 record data length")
            end = data_at + 4 + data_len
            if end > size:
                _overrun(where, "ROS 1 record", at, end, size)
            f.seek(at + 4)
            header = _ros1_fields(f.read(header_len))
            op = header.get("op", b"\xff")[0]
            framing.records.setdefault(op, {})[at] = end - at
            headers[at] = header
            if op == _ROS1_BAG_HEADER and at == _ROS1_START:
                index_pos = _ros1_int(header, "index_pos") or size
                index_records = _ros1_int(header, "conn_count") + _ros1_int(header, "chunk_count")
            elif at >= index_pos:
                index_records -= 1
            at = end
    if at < size:
        framing.warnings.append(
            f"{where}: {size - at} bytes after the ROS 1 bag's index (appended?); ignored"
        )
    _check_ros1_index(framing, headers, where)
    return framing


def _ros1_int(header: dict[str, bytes], name: str) -> int:
    return int.from_bytes(header.get(name, b""), "little")


def _check_ros1_index(framing: Framing, headers: dict[int, dict[str, bytes]], where: str) -> None:
    chunks = framing.records.get(_ROS1_CHUNK, {})
    for at in framing.records.get(_ROS1_CHUNK_INFO, {}):
        raw = headers[at].get("chunk_pos", b"")
        pos = int.from_bytes(raw, "little") if len(raw) == 8 else -1
        if pos not in chunks:
            raise CorruptLogError(
                f"{where}: damaged ROS 1 bag index: the chunk info at byte {at} points at byte "
                f"{pos}, where no chunk record starts"
            )


def _ros1_fields(header: bytes) -> dict[str, bytes]:
    """The ``name=value`` fields of a ROS 1 record header (damaged fields end the parse)."""
    fields: dict[str, bytes] = {}
    at = 0
    while at + 4 <= len(header):
        (length,) = struct.unpack_from("<I", header, at)
        entry = header[at + 4 : at + 4 + length]
        name, sep, value = entry.partition(b"=")
        if not sep:
            break
        fields[name.decode("ascii", "replace")] = value
        at += 4 + length
    return fields


def check_mcap_framing(path: Path, where: str) -> Framing:
    """Walk an MCAP file's records (module docstring); CorruptLogError when one overruns."""
    framing = Framing()
    with path.open("rb") as f:
        size = os.fstat(f.fileno()).st_size
        at = _MCAP_START
        count = 0
        while count < _MAX_RECORDS:
            if at + 9 > size:
                raise CorruptLogError(
                    f"{where}: truncated MCAP: the data ends at byte {size} inside the record "
                    f"at byte {at}, before the footer"
                )
            f.seek(at)
            opcode = f.read(1)[0]
            (length,) = struct.unpack("<Q", f.read(8))
            end = at + 9 + length
            if end > size:
                _overrun(where, f"MCAP record (opcode 0x{opcode:02x})", at, end, size)
            framing.records.setdefault(opcode, {})[at] = 9 + length
            if opcode == _MCAP_CHUNK_INDEX:
                _check_chunk_index(f, at, framing, where)
            count += 1
            at = end
            if opcode == _MCAP_FOOTER:
                break
        extra = size - at - _MCAP_START
        if extra < 0:
            raise CorruptLogError(f"{where}: truncated MCAP: no closing magic after the footer")
        if extra:
            framing.warnings.append(
                f"{where}: {extra} bytes after the MCAP's closing magic (appended?); ignored"
            )
    return framing


def _check_chunk_index(f: IO[bytes], at: int, framing: Framing, where: str) -> None:
    """A chunk index (summary) must name a chunk record of the walk, with its sizes."""
    length = framing.records[_MCAP_CHUNK_INDEX][at]
    f.seek(at + 9)
    body = f.read(length - 9)
    chunks = framing.records.get(_MCAP_CHUNK, {})
    try:
        start, chunk_length = struct.unpack_from("<QQ", body, 16)
        (map_len,) = struct.unpack_from("<I", body, 32)
        (name_len,) = struct.unpack_from("<I", body, 36 + map_len + 8)
        (compressed,) = struct.unpack_from("<Q", body, 40 + map_len + 8 + name_len)
    except struct.error as err:
        raise CorruptLogError(f"{where}: damaged MCAP chunk index at byte {at}: {err}") from err
    if chunks.get(start) != chunk_length:
        raise CorruptLogError(
            f"{where}: damaged MCAP summary: the chunk index at byte {at} names a chunk of "
            f"{chunk_length} bytes at byte {start}, where the file has none"
        )
    f.seek(start + 9 + 28)
    head = f.read(4)
    real = -1
    if len(head) == 4:
        f.seek(int.from_bytes(head, "little"), os.SEEK_CUR)
        tail = f.read(8)
        real = int.from_bytes(tail, "little") if len(tail) == 8 else -1
    if real != compressed:
        raise CorruptLogError(
            f"{where}: damaged MCAP summary: the chunk index at byte {at} gives {compressed} "
            f"compressed bytes for the chunk at byte {start}, which holds {real}"
        )


def _u32(f: IO[bytes], at: int, size: int, where: str, what: str) -> int:
    if at + 4 > size:
        raise CorruptLogError(f"{where}: truncated: the file ends at byte {size} inside a {what}")
    f.seek(at)
    return int(struct.unpack("<I", f.read(4))[0])


def _overrun(where: str, what: str, at: int, end: int, size: int) -> None:
    raise CorruptLogError(
        f"{where}: damaged or truncated: the {what} at byte {at} declares {end - at} bytes; "
        f"{size - at} remain in the file"
    )
