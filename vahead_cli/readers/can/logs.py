"""Vector BLF and ASC and SocketCAN candump ``.log`` files, read with python-can.

python-can's ``BLFReader``, ``ASCReader`` and ``CanutilsLogReader`` yield one ``can.Message``
per frame; they are gathered into :class:`~.frames.FrameChunk` arrays here. Remote and error
frames are counted, not decoded. Bus channels are numbered from 1 as Vector and MDF number
them (python-can counts BLF/ASC channels from 0); candump interface names (``can0``) get the
numbers 1, 2, ... in order of appearance.

Clocks (``docs/can.md``):

BLF
    The header's start time (a SYSTEMTIME, ms; python-can reads it as UTC) plus each
    object's offset. python-can hands times as float epoch seconds, which hold ~0.2 µs, so
    offsets are rounded to whole microseconds (a CAN frame lasts ≥ 47 µs at 1 Mbit/s). A
    header without a start time (all zero) is no calendar clock: times are relative.
ASC
    The ``Begin Triggerblock`` time, else the ``date`` line (as python-can and CANoe read
    them: local time of the machine running vahead, English or German month names), plus
    each line's time [s]. ``base ... timestamps relative`` means each time is the gap to the
    previous event; they are summed. An ASC file without a date is relative.
candump ``-l``
    The epoch seconds in parentheses, to the microsecond. Stamps before 2001 (``candump
    -t z``/``-t d`` style, or a clock never set) are relative. The screen formats of
    ``candump -t a|d|z|A`` and logs without interface: :mod:`.candump`.

Damage: a BLF file shorter than its header declares (a cut-off recording) or with a broken
object raises :class:`CorruptLogError`; with ``recover`` the frames before the damage are
read and a warning says so. A text line python-can cannot parse raises
:class:`CorruptLogError` naming the line number.
"""

from __future__ import annotations

import math
import re
import struct
import zlib
from collections.abc import Iterable, Iterator
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, Final

from vahead_cli.errors import CorruptLogError, first_line
from vahead_cli.readers.can import candump
from vahead_cli.readers.can.candump import is_candump_log
from vahead_cli.readers.can.frames import (
    CHUNK_FRAMES,
    EARLIEST_CLOCK_NS,
    FrameChunk,
    SourceInfo,
    chunk_from_lists,
    import_python_can,
)
from vahead_cli.readers.lengths import bounded_stream

#: Lines of an ASC header searched for its date, base and trigger block.
_ASC_HEADER_LINES: Final = 64
_ASC_DATE: Final = re.compile(r"^\s*date\s+\w+\s+(?P<when>.+?)\s*$", re.IGNORECASE)
_ASC_TRIGGER: Final = re.compile(
    r"^\s*begin\s+triggerblock\s+\w+\s+(?P<when>.+?)\s*$", re.IGNORECASE
)
_ASC_BASE: Final = re.compile(
    r"^\s*base\s+(hex|dec)(?:\s+timestamps\s+(?P<mode>absolute|relative))?", re.IGNORECASE
)
#: Month names in ASC dates: English, and the German ones that differ (CANoe writes the
#: locale's names), as python-can's ASCReader accepts them.
_MONTHS: Final = {
    "jan": 1, "feb": 2, "mar": 3, "apr": 4, "may": 5, "jun": 6, "jul": 7, "aug": 8,
    "sep": 9, "oct": 10, "nov": 11, "dec": 12, "mär": 3, "mrz": 3, "mai": 5, "okt": 10,
    "dez": 12,
}  # fmt: skip
#: Largest frame time a reader accepts [s]: int64 nanoseconds hold 9.2e9 s (year 2262).
_MAX_STAMP_S: Final = 9.2e9
#: A frame stamped this much before an earlier one [ns] counts as out of time order (1 s:
#: loggers buffer per channel, but not for seconds).
_BACKWARDS_NS: Final = 1_000_000_000
_ASC_FORMATS: Final = (
    "%m %d %I:%M:%S.%f %p %Y",
    "%m %d %I:%M:%S %p %Y",
    "%m %d %H:%M:%S.%f %Y",
    "%m %d %H:%M:%S %Y",
)


def _python_can(info: SourceInfo, reader: str, profile: str) -> Any:
    """python-can, with ``info`` naming its ``reader`` class and the file's ``profile``."""
    can = import_python_can()
    info.library = f"python-can {can.__version__} {reader}"
    info.profile = profile
    return can


def read_blf_frames(
    path: Path, where: str, info: SourceInfo, *, recover: bool
) -> Iterator[FrameChunk]:
    """Yield the data frames of a Vector BLF file in chunks (clock: module docstring)."""
    can = _python_can(info, "BLFReader", "BLF")
    from can.io.blf import BLFParseError

    try:
        # a damaged object size then reads short instead of allocating gigabytes
        reader = can.BLFReader(bounded_stream(path.open("rb")))
    except (BLFParseError, struct.error, OSError) as err:
        raise CorruptLogError(f"{where}: not a readable BLF file: {first_line(err)}") from err
    try:
        start_s = float(reader.start_timestamp or 0.0)
        info.declared_frames = int(reader.object_count) or None
        info.relative = start_s * 1e9 < EARLIEST_CLOCK_NS
        start_ns = 0 if info.relative else round(start_s * 1000) * 1_000_000
        info.header_start_ns = None if info.relative else start_ns
        size = path.stat().st_size
        declared_size = int(reader.file_size)
        cut = declared_size > size
        if cut:
            text = (
                f"{where}: truncated BLF: {size} bytes of the {declared_size} its header declares"
            )
            if not recover:
                raise CorruptLogError(f"{text}; --recover reads the frames before the cut")
            info.warnings.append(f"{text}; read the frames before the cut (--recover)")

        def stamp(message: Any) -> int:
            offset_us = round((float(message.timestamp) - start_s) * 1e6)
            return start_ns + offset_us * 1000

        damage = (BLFParseError, struct.error, zlib.error, ValueError)
        seen = [0]
        yield from _chunks(
            _guarded(reader, where, damage, info, recover or cut, seen),
            stamp,
            info,
            one_based=True,
            where=where,
        )
        if seen[0] == 0 and info.declared_frames and not recover:
            raise CorruptLogError(
                f"{where}: BLF header declares {info.declared_frames} objects but none is readable"
            )
        if 0 < seen[0] < (info.declared_frames or 0) and not cut:
            info.warnings.append(
                f"{where}: read {seen[0]} of the {info.declared_frames} objects the BLF header "
                "declares (objects that are not CAN messages, or a damaged object size)"
            )
    finally:
        reader.stop()


def read_asc_frames(
    path: Path, where: str, info: SourceInfo, *, recover: bool
) -> Iterator[FrameChunk]:
    """Yield the data frames of a Vector ASC file in chunks (clock: module docstring)."""
    can = _python_can(info, "ASCReader", "ASC")
    start_ns, deltas = _asc_header(path, where, info)
    info.relative = start_ns is None
    info.header_start_ns = start_ns
    base = start_ns or 0
    total = [0.0]

    def stamp(message: Any) -> int:
        seconds = float(message.timestamp)
        if deltas:
            total[0] += seconds
            seconds = total[0]
        return base + round(seconds * 1e9)

    reader = can.ASCReader(str(path), relative_timestamp=True)
    yield from _text_log_chunks(reader, stamp, info, where=where, recover=recover, one_based=True)


def read_candump_frames(
    path: Path, where: str, info: SourceInfo, *, recover: bool
) -> Iterator[FrameChunk]:
    """Yield the data frames of a candump log in chunks (clock: module docstring).

    ``-l``/``-L`` logs with interface are read by python-can, the screen formats and logs
    without interface by :mod:`.candump`.
    """
    if not is_candump_log(path):
        info.library = "vahead candump reader"
        frames = candump.read_candump_lines(path, info)
        yield from _chunks(
            _guarded(frames, where, (ValueError,), info, recover),
            lambda frame: frame.t_ns,
            info,
            one_based=False,
            where=where,
        )
        return
    can = _python_can(info, "CanutilsLogReader", "candump -l")
    reader = can.CanutilsLogReader(str(path))
    first: list[bool] = []

    def stamp(message: Any) -> int:
        ns = round(float(message.timestamp) * 1e6) * 1000
        if not first:
            first.append(True)
            info.relative = ns < EARLIEST_CLOCK_NS
        return ns

    yield from _text_log_chunks(reader, stamp, info, where=where, recover=recover, one_based=False)


def _text_log_chunks(
    reader: Any, stamp: Any, info: SourceInfo, *, where: str, recover: bool, one_based: bool
) -> Iterator[FrameChunk]:
    """The frames of a python-can text-log reader (ASC, candump -l) in chunks; its parse
    errors (ValueError, IndexError) are damage; the reader is stopped at the end."""
    try:
        yield from _chunks(
            _guarded(reader, where, (ValueError, IndexError), info, recover),
            stamp,
            info,
            one_based=one_based,
            where=where,
        )
    finally:
        reader.stop()


def _guarded(
    messages: Iterable[Any],
    where: str,
    damage: tuple[type[BaseException], ...],
    info: SourceInfo,
    recover: bool,
    seen: list[int] | None = None,
) -> Iterator[Any]:
    """The reader's messages; its parse errors become CorruptLogError (or end, recovering).

    ``seen[0]`` counts the messages yielded.
    """
    iterator = iter(messages)
    count = 0
    while True:
        try:
            message = next(iterator)
        except StopIteration:
            return
        except damage as err:
            text = f"{where}: damaged after {count} frames: {first_line(err)}"
            if not recover:
                raise CorruptLogError(
                    f"{text}; --recover reads the {count} frames before it"
                ) from err
            info.warnings.append(f"{text}; read the {count} frames before it (--recover)")
            return
        count += 1
        if seen is not None:
            seen[0] = count
        yield message


def _chunks(
    messages: Iterable[Any], stamp: Any, info: SourceInfo, *, one_based: bool, where: str
) -> Iterator[FrameChunk]:
    t_ns: list[int] = []
    bus: list[int] = []
    ids: list[int] = []
    ext: list[bool] = []
    payloads: list[bytes] = []
    names: dict[str, int] = {}
    count = backwards = short = 0
    latest = -(2**63)
    for message in messages:
        if message.is_error_frame:
            info.error_frames += 1
            continue
        if message.is_remote_frame:
            info.remote_frames += 1
            continue
        dlc = getattr(message, "dlc", None)
        short += dlc is not None and not message.is_fd and len(message.data) < min(dlc, 8)
        ns = _checked_stamp(stamp, message, where, count)
        count += 1
        backwards += ns < latest - _BACKWARDS_NS
        latest = max(latest, ns)
        t_ns.append(ns)
        bus.append(_bus_number(message.channel, one_based, names, info))
        ids.append(int(message.arbitration_id) & 0x1FFFFFFF)
        ext.append(bool(message.is_extended_id))
        payloads.append(bytes(message.data))
        if len(t_ns) >= CHUNK_FRAMES:
            yield chunk_from_lists(t_ns, bus, ids, ext, payloads)
            t_ns, bus, ids, ext, payloads = [], [], [], [], []
    if t_ns:
        yield chunk_from_lists(t_ns, bus, ids, ext, payloads)
    if short:
        info.warnings.append(
            f"{where}: {short} frames list fewer data bytes than their DLC (lines cut short?)"
        )
    if backwards:
        info.warnings.append(
            f"{where}: {backwards} frames stamped more than 1 s before an earlier one "
            "(damaged time stamps?)"
        )


def _checked_stamp(stamp: Any, message: Any, where: str, count: int) -> int:
    """The frame's time [ns]; CorruptLogError for a time no clock can hold (int64 ns)."""
    seconds = float(message.timestamp)
    if not math.isfinite(seconds) or abs(seconds) > _MAX_STAMP_S:
        raise CorruptLogError(
            f"{where}: damaged time stamp {message.timestamp!r} s after {count} frames "
            f"(expected seconds below {_MAX_STAMP_S:.0e})"
        )
    return int(stamp(message))


def _bus_number(channel: Any, one_based: bool, names: dict[str, int], info: SourceInfo) -> int:
    if channel is None:
        return 1
    if isinstance(channel, int):
        return channel + 1 if one_based else channel
    text = str(channel)
    if text.isdigit():
        return int(text) + (1 if one_based else 0)
    number = names.get(text)
    if number is None:
        number = len(names) + 1
        names[text] = number
        info.bus_names[number] = text
    return number


def _asc_header(path: Path, where: str, info: SourceInfo) -> tuple[int | None, bool]:
    """(start [ns] or None, timestamps are deltas) from an ASC file's header lines."""
    date_text: str | None = None
    trigger_text: str | None = None
    deltas = False
    try:
        with path.open("r", encoding="utf-8", errors="replace") as f:
            for number, line in enumerate(f):
                if number >= _ASC_HEADER_LINES:
                    break
                if (m := _ASC_DATE.match(line)) and date_text is None:
                    date_text = m.group("when")
                elif (m := _ASC_TRIGGER.match(line)) and trigger_text is None:
                    trigger_text = m.group("when")
                elif m := _ASC_BASE.match(line):
                    deltas = (m.group("mode") or "absolute").lower() == "relative"
    except OSError as err:
        raise CorruptLogError(f"{where}: cannot read: {err.strerror or err}") from err
    for text in (trigger_text, date_text):
        if text is None:
            continue
        ns = _asc_time_ns(text)
        if ns is not None and ns >= EARLIEST_CLOCK_NS:
            return ns, deltas
        info.warnings.append(f"{where}: ASC date {text!r} not understood; times are relative")
        break
    return None, deltas


def _asc_time_ns(text: str) -> int | None:
    """An ASC date (``Sep 30 15:06:13.191 2017``, weekday removed) as local time [ns]."""
    words = text.split()
    if not words:
        return None
    month = _MONTHS.get(words[0][:3].lower()) or _MONTHS.get(words[0].lower())
    if month is None:
        return None
    value = " ".join([f"{month:02d}", *words[1:]])
    for fmt in _ASC_FORMATS:
        try:
            naive = datetime.strptime(value, fmt)
        except ValueError:
            continue
        aware = naive.astimezone()  # the machine's local zone, as python-can reads it
        delta = aware - datetime(1970, 1, 1, tzinfo=timezone.utc)
        seconds = delta.days * 86400 + delta.seconds
        return seconds * 1_000_000_000 + delta.microseconds * 1000
    return None
