"""Integrity of an MCAP file: every CRC the format carries, each damage with its byte offset.

The mcap library checks chunk CRCs of the chunks it reads (``validate_crcs=True``) but not
the summary CRC, and the data section CRC only when it streams the whole file. A damaged
summary then reads as "undecodable" and a damaged chunk of a topic nobody reads passes.
:func:`check_integrity` walks the file once, record by record, and checks (MCAP
specification, "Records"):

- every record length against the bytes that remain (nothing is allocated before that);
- each Chunk: its records decompress to ``uncompressed_size`` bytes with ``uncompressed_crc``;
- each Attachment: its ``crc`` over the fields before it;
- DataEnd: ``data_section_crc`` over every byte from the magic up to the DataEnd record;
- Footer: ``summary_crc`` over the summary section (or, without one, from the Footer) up to
  the CRC field itself, and the closing magic.

A CRC of 0 means "not computed" in the specification and is not checked. It also counts what
``mcap info`` shows: chunks, their compressed and uncompressed bytes, attachments, metadata.
"""

from __future__ import annotations

import io
import struct
import zlib
from dataclasses import dataclass, field
from typing import IO, Any, Final

from mcap.opcode import Opcode

try:  # the codecs and their error classes, when installed (they ship with mcap's extras)
    import zstandard

    _ZSTD: Any = zstandard
    #: What the codecs raise on bad data (they derive from Exception directly).
    CODEC_ERRORS: tuple[type[BaseException], ...] = (zstandard.ZstdError,)
except ImportError:  # pragma: no cover
    _ZSTD = None
    CODEC_ERRORS = ()
try:
    import lz4.frame

    _LZ4: Any = lz4.frame
except ImportError:  # pragma: no cover
    _LZ4 = None

MAGIC: Final = b"\x89MCAP0\r\n"
#: Opcode (1) + record length (8).
RECORD_HEAD: Final = 9
#: Footer record: head + summary_start (8) + summary_offset_start (8) + summary_crc (4).
FOOTER_RECORD: Final = RECORD_HEAD + 8 + 8 + 4
#: Chunk fields before the compression string: start, end, uncompressed size, CRC.
_CHUNK_FIXED: Final = struct.Struct("<QQQI")


@dataclass(kw_only=True)
class McapIntegrity:
    """What :func:`check_integrity` found. ``damage``: one text per problem, offset first."""

    size_bytes: int = 0
    chunks: int = 0
    #: Bytes of the chunks' records as stored and uncompressed [B].
    compressed_bytes: int = 0
    uncompressed_bytes: int = 0
    attachments: int = 0
    metadata: int = 0
    #: CRCs that were non-zero and compared (chunks, attachments, data section, summary).
    crcs_checked: int = 0
    damage: list[str] = field(default_factory=list)
    #: The file ends early (a record, DataEnd or the Footer is cut off or missing).
    truncated: bool = False


def check_integrity(stream: IO[bytes]) -> McapIntegrity:
    """Walk an MCAP file record by record and verify its CRCs (see the module docstring).

    Parameters
    ----------
    stream
        The file, seekable, opened in binary mode.

    Returns
    -------
    McapIntegrity
        Counts and the damage found (empty when the file is intact). The walk stops at the
        first record whose length cannot be right: what follows cannot be located. The
        stream is left at its start.
    """
    try:
        return _walk(stream)
    finally:
        stream.seek(0, io.SEEK_SET)


def _walk(stream: IO[bytes]) -> McapIntegrity:
    out = McapIntegrity(size_bytes=stream.seek(0, io.SEEK_END))
    stream.seek(0, io.SEEK_SET)
    magic = stream.read(len(MAGIC))
    if magic != MAGIC:
        out.damage.append("byte 0: no MCAP magic")
        return out
    crc = zlib.crc32(magic)
    offset = len(MAGIC)
    data_end = False
    while offset < out.size_bytes:
        head = stream.read(RECORD_HEAD)
        if len(head) < RECORD_HEAD:
            out.damage.append(f"byte {offset}: the file ends inside a record header")
            out.truncated = True
            return out
        opcode, length = struct.unpack("<BQ", head)
        left = out.size_bytes - offset - RECORD_HEAD
        if length > left:
            out.damage.append(
                f"byte {offset}: record (opcode 0x{opcode:02x}) of {length} bytes, but only "
                f"{left} bytes remain"
            )
            out.truncated = True
            return out
        body = stream.read(length)
        if opcode == Opcode.DATA_END:
            _check_data_end(out, offset, body, crc)
            data_end = True
            break
        if opcode == Opcode.FOOTER:
            break
        crc = zlib.crc32(body, zlib.crc32(head, crc))
        if opcode == Opcode.CHUNK:
            _check_chunk(out, offset, body)
        elif opcode == Opcode.ATTACHMENT:
            _check_attachment(out, offset, body)
        elif opcode == Opcode.METADATA:
            out.metadata += 1
        offset += RECORD_HEAD + length
    if not data_end:
        out.damage.append(f"byte {offset}: the data section ends without a DataEnd record")
        out.truncated = True
    _check_footer(out, stream)
    return out


def _check_data_end(out: McapIntegrity, offset: int, body: bytes, crc: int) -> None:
    if len(body) < 4:
        out.damage.append(f"byte {offset}: DataEnd record of {len(body)} bytes (needs 4)")
        return
    (expected,) = struct.unpack_from("<I", body)
    if expected:
        out.crcs_checked += 1
        if expected != crc:
            out.damage.append(
                f"byte {offset}: data section CRC is 0x{crc:08x}, DataEnd says 0x{expected:08x}"
            )


def _check_chunk(out: McapIntegrity, offset: int, body: bytes) -> None:
    out.chunks += 1
    where = f"byte {offset}: chunk {out.chunks}"
    try:
        _, _, size, expected = _CHUNK_FIXED.unpack_from(body)
        at = _CHUNK_FIXED.size
        (name_length,) = struct.unpack_from("<I", body, at)
        compression = body[at + 4 : at + 4 + name_length].decode()
        at += 4 + name_length
        (records_length,) = struct.unpack_from("<Q", body, at)
    except (struct.error, UnicodeDecodeError) as err:
        out.damage.append(f"{where}: unreadable chunk header ({err})")
        return
    at += 8
    if records_length > len(body) - at:
        out.damage.append(
            f"{where}: records of {records_length} bytes in a chunk of {len(body)} bytes"
        )
        return
    stored = body[at : at + records_length]
    out.compressed_bytes += len(stored)
    out.uncompressed_bytes += size
    try:
        records = decompress_records(compression, stored, size)
    except Exception as err:  # the codecs' own error classes share no base class
        out.damage.append(f"{where}: {compression} data cannot be decompressed ({err})")
        return
    if records is None:
        out.damage.append(f"{where}: unknown compression {compression!r}")
        return
    if len(records) != size:
        out.damage.append(f"{where}: {len(records)} bytes uncompressed, the chunk says {size}")
        return
    if expected:
        out.crcs_checked += 1
        actual = zlib.crc32(records)
        if actual != expected:
            out.damage.append(
                f"{where}: CRC of its records is 0x{actual:08x}, the chunk says 0x{expected:08x}"
            )


def decompress_records(compression: str, data: bytes, size: int) -> bytes | None:
    """A chunk's records uncompressed (at most ``size`` bytes for zstd); None for a
    compression whose codec is not installed or unknown."""
    if compression == "":
        return data
    if compression == "zstd" and _ZSTD is not None:
        out: bytes = _ZSTD.decompress(data, max_output_size=size)
        return out
    if compression == "lz4" and _LZ4 is not None:
        records: bytes = _LZ4.decompress(data)
        return records
    return None


def _check_attachment(out: McapIntegrity, offset: int, body: bytes) -> None:
    """Attachment: log time, create time, name, media type, data, then the CRC of those
    fields (padding may follow: the record length may exceed its fields)."""
    out.attachments += 1
    try:
        at = 16
        for _ in range(2):  # name, media type
            (length,) = struct.unpack_from("<I", body, at)
            at += 4 + length
        (length,) = struct.unpack_from("<Q", body, at)
        at += 8 + length
        (expected,) = struct.unpack_from("<I", body, at)
    except struct.error:
        out.damage.append(f"byte {offset}: attachment {out.attachments}: fields overrun the record")
        return
    if expected:
        out.crcs_checked += 1
        actual = zlib.crc32(body[:at])
        if actual != expected:
            out.damage.append(
                f"byte {offset}: attachment {out.attachments}: CRC is 0x{actual:08x}, the "
                f"record says 0x{expected:08x}"
            )


def _check_footer(out: McapIntegrity, stream: IO[bytes]) -> None:
    footer_at = out.size_bytes - len(MAGIC) - FOOTER_RECORD
    if footer_at < len(MAGIC):
        out.damage.append(f"byte {out.size_bytes}: the file ends before a Footer record")
        out.truncated = True
        return
    stream.seek(footer_at, io.SEEK_SET)
    tail = stream.read(FOOTER_RECORD + len(MAGIC))
    opcode, length, summary_start, _, expected = struct.unpack_from("<BQQQI", tail)
    if opcode != Opcode.FOOTER or length != FOOTER_RECORD - RECORD_HEAD:
        out.damage.append(f"byte {footer_at}: no Footer record before the closing magic")
        out.truncated = True
        return
    if tail[FOOTER_RECORD:] != MAGIC:
        out.damage.append(f"byte {footer_at + FOOTER_RECORD}: no closing MCAP magic")
    if not expected:
        return
    start = summary_start or footer_at
    if not len(MAGIC) <= start <= footer_at:
        out.damage.append(
            f"byte {footer_at}: the Footer's summary start {summary_start} is outside the file"
        )
        return
    stream.seek(start, io.SEEK_SET)
    crc = zlib.crc32(stream.read(footer_at + FOOTER_RECORD - 4 - start))
    out.crcs_checked += 1
    if crc != expected:
        where = f"byte {summary_start}: summary section" if summary_start else f"byte {footer_at}"
        out.damage.append(f"{where}: CRC is 0x{crc:08x}, the Footer says 0x{expected:08x}")
