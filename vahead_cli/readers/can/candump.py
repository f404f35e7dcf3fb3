"""candump's screen formats and ``-L`` logs without interface, which python-can does not read.

python-can's ``CanutilsLogReader`` reads ``candump -l`` / ``-L`` logs
(``(1436509052.249713) can0 0CF00400#FFFFFF7D0000F0FF``). What ``candump`` prints on the
screen — the format of public J1939 truck datasets — is read here:

==================  =====================================================================
``candump -t a``    `` (1436509052.249713)  can0  0CF00400   [8]  FF FF FF 7D 00 00 F0 FF``
``candump -t z``    `` (000.000000)  can0  ...`` (seconds since the first frame)
``candump -t d``    `` (000.019880)  can0  ...`` (seconds since the previous frame)
``candump -t A``    `` (2015-07-10 06:17:32.249713)  can0  ...`` (local date and time)
``candump``         ``  can0  0CF00400   [8]  FF FF ...`` (no time: frames 1 ms apart)
``-L`` variants     ``(1436509052.249713) 0CF00400#FF...`` (no interface), ``##`` CAN FD
==================  =====================================================================

Every form may lack the interface (bus 1 then), carry ``-x`` direction columns
(``RX - -``), candump's ``-a`` ASCII column, ``remote request`` or a CAN FD length
(``[12]``). Identifiers of more than three hex digits are 29-bit (candump prints 11-bit
ones with three); one with bit 29 set is an error frame. The line pattern is
:data:`vahead_cli.readers.detect.CANDUMP_PATTERN`, also used to detect the format.

Clock: epoch seconds (``-t a``, ``-l``) and dates (``-t A``, read as local time of the
machine, as candump writes them) are absolute; seconds from the start (``-t z``) are
relative; ``-t d`` gaps (recognised by a time that decreases among the first lines) are
summed. A line that does not parse, or whose ``[len]`` differs from the bytes it lists (a
line cut in half), raises :class:`~vahead_cli.errors.CorruptLogError` naming the line;
with ``recover`` the frames before it are read and a warning says so.
"""

from __future__ import annotations

import re
from collections.abc import Iterator
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path
from typing import Final

from vahead_cli.readers.can.frames import EARLIEST_CLOCK_NS, SourceInfo
from vahead_cli.readers.detect import CANDUMP_PATTERN

_LINE: Final = re.compile(CANDUMP_PATTERN)
#: Timed lines looked at to tell ``-t d`` gaps from ``-t z`` times.
_CLOCK_LINES: Final = 1000
#: Frame spacing of a log without times [ns] (a made-up clock: 1 ms).
_UNTIMED_STEP_NS: Final = 1_000_000
#: Digits of whole seconds a time may have (epoch seconds have 10 until the year 2286).
_MAX_SECONDS_DIGITS: Final = 11
#: Extended identifiers have 29 bits; bit 29 marks a SocketCAN error frame.
_ERROR_FLAG: Final = 0x20000000


@dataclass(frozen=True, kw_only=True)
class CandumpFrame:
    """One line as the attributes the python-can readers' messages have."""

    timestamp: float
    t_ns: int
    channel: str | None
    arbitration_id: int
    is_extended_id: bool
    is_error_frame: bool
    is_remote_frame: bool
    data: bytes


def read_candump_lines(path: Path, info: SourceInfo) -> Iterator[CandumpFrame]:
    """The frames of a candump screen or interface-less log (clock: module docstring).

    Raises
    ------
    ValueError
        A line that does not parse (the caller's guard makes it a CorruptLogError, or a
        warning when recovering).
    """
    deltas = _has_gaps(path)
    info.profile = "candump -t d" if deltas else "candump (screen)"
    total_ns = 0
    first = True
    with path.open("r", encoding="utf-8", errors="replace") as f:
        for number, line in enumerate(f, start=1):
            if not line.strip() or line.startswith("\t"):
                continue
            m = _LINE.match(line.rstrip("\r\n"))
            if m is None:
                raise _LineError(f"line {number} is not a candump frame: {line[:80]!r}")
            ns = _time_ns(m.group("time"), number)
            if deltas:
                total_ns += ns
                ns = total_ns
            if first:
                info.relative = m.group("time") is None or ns < EARLIEST_CLOCK_NS
                first = False
            yield _frame(m, ns, number)


class _LineError(ValueError):
    """A damaged line (the reader's guard makes it a CorruptLogError naming the file)."""


def _frame(m: re.Match[str], ns: int, number: int) -> CandumpFrame:
    ident = m.group("id")
    value = int(ident, 16)
    remote = False
    if m.group("len") is not None:
        listed = bytes.fromhex(m.group("bytes") or "")
        remote = "remote request" in (m.group("rest") or "")
        if not remote and len(listed) != int(m.group("len")):
            raise _LineError(
                f"line {number}: [{m.group('len')}] bytes declared, {len(listed)} "
                "listed (a line cut short?)"
            )
        payload = listed
    else:
        text = m.group("hex") if m.group("hex") is not None else m.group("fdhex")
        remote = text.upper().startswith("R")
        if not remote and len(text) % 2:
            raise _LineError(f"line {number}: odd number of hex digits in {text!r}")
        payload = b"" if remote else bytes.fromhex(text)
    return CandumpFrame(
        timestamp=ns / 1e9,
        t_ns=ns,
        channel=m.group("iface"),
        arbitration_id=value & 0x1FFFFFFF,
        is_extended_id=len(ident) > 3,
        is_error_frame=bool(value & _ERROR_FLAG),
        is_remote_frame=remote,
        data=payload,
    )


def is_candump_log(path: Path) -> bool:
    """The first frame line is a ``-l``/``-L`` log line with interface (python-can reads it)."""
    with path.open("r", encoding="utf-8", errors="replace") as f:
        for line in f:
            m = _LINE.match(line.rstrip("\r\n"))
            if m is None:
                continue
            time = m.group("time")
            has_time = time is not None and "-" not in time
            return has_time and m.group("iface") is not None and m.group("len") is None
    return False


def _time_ns(text: str | None, number: int) -> int:
    """A candump time in ns: ``seconds.fraction`` exactly, a local date, or the line's
    place (no time)."""
    if text is None:
        return number * _UNTIMED_STEP_NS
    if "-" in text:
        when = datetime.strptime(
            text, "%Y-%m-%d %H:%M:%S.%f" if "." in text else "%Y-%m-%d %H:%M:%S"
        )
        whole = int(when.replace(microsecond=0).timestamp())  # local time, as candump -t A
        return whole * 1_000_000_000 + when.microsecond * 1000
    seconds, _, fraction = text.partition(".")
    if len(seconds) > _MAX_SECONDS_DIGITS:
        raise _LineError(f"line {number}: time {text[:40]!r} s is beyond any clock")
    return int(seconds) * 1_000_000_000 + int((fraction + "000000000")[:9])


def _has_gaps(path: Path) -> bool:
    """A relative time that decreases among the first lines: ``-t d`` gaps."""
    previous = -1
    seen = 0
    with path.open("r", encoding="utf-8", errors="replace") as f:
        for line in f:
            m = _LINE.match(line.rstrip("\r\n"))
            text = m.group("time") if m is not None else None
            if text is None or "-" in text:
                continue
            ns = _time_ns(text, 0)
            if ns >= EARLIEST_CLOCK_NS:
                return False
            if ns < previous:
                return True
            previous = ns
            seen += 1
            if seen >= _CLOCK_LINES:
                break
    return False
