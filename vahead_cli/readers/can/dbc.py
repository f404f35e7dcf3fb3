"""CAN databases (DBC) through cantools: loading, merging, frame matching and decoding.

Several databases are one stack: the user's ``--dbc`` files in the order given, then the
J1939 DBC vahead ships (``vahead_cli/data/j1939_vahead.dbc``), so the standard parameter
groups decode without any file while a truck's own DBC wins wherever it defines a frame.

Which DBC message a frame is (:meth:`CanDatabase.lookup`), database by database in stack
order, the first that answers:

1. the message with the frame's exact identifier (11- or 29-bit, IDE included);
2. for a 29-bit frame, the message with the frame's PGN (:mod:`.j1939`), whatever its
   priority and source address (and, in PDU1, destination) — when exactly one message of
   that database has this PGN. When several do (one message per sending ECU), each takes
   only its own exact identifier.

11-bit frames are never matched by PGN: their 11 bits are no J1939 identifier (asammdf's
``extract_bus_logging`` does match them, and decodes standard frames 0x001–0x0FF as TSC1,
PGN 0, on the CSS Electronics logs).

Decoding (:func:`decode_signal`) is vectorised over frames and equals
``cantools.database.Message.decode(data, decode_choices=False)`` value for value (tests prove
it on random signals and on third-party logs), except that

- a frame too short for a signal gives NaN (cantools raises, or omits it with
  ``allow_truncated``);
- in a 29-bit frame of a non-proprietary PGN, an unsigned 2-, 4-, 8-, 16-, 24- or 32-bit
  raw value in the J1939 error / not-available range (:data:`.j1939.NOT_AVAILABLE_FROM`)
  gives NaN: 0xFFFF is "engine speed not available", not 8191.875 rpm;
- a multiplexed signal is NaN in frames whose multiplexer selects another group.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any, Final

import numpy as np
import numpy.typing as npt

from vahead_cli.arrays import ByteArray, FloatArray, IntArray, U64Array
from vahead_cli.errors import InputFileError, MissingExtraError, first_line
from vahead_cli.readers.can.j1939 import is_proprietary, not_available, pgn_of

#: File name of the J1939 DBC vahead ships (package data).
SHIPPED_DBC_NAME: Final = "j1939_vahead.dbc"


def shipped_dbc_path() -> Path:
    """Path of the J1939 DBC vahead ships."""
    return Path(str(resources.files("vahead_cli") / "data" / SHIPPED_DBC_NAME))


def import_cantools() -> Any:
    """The cantools module, or :class:`MissingExtraError` naming the ``[can]`` extra."""
    try:
        import cantools
    except ImportError as err:
        raise MissingExtraError("can", "cantools", "decoding CAN logs with a DBC") from err
    return cantools


@dataclass(frozen=True, kw_only=True)
class Dbc:
    """One loaded CAN database."""

    #: The file, as given.
    path: str
    #: The cantools database.
    database: Any
    #: True for the DBC vahead ships.
    shipped: bool = False
    #: (frame id, extended) -> message.
    by_id: dict[tuple[int, bool], Any] = field(default_factory=dict)
    #: PGN -> the 29-bit messages with it.
    by_pgn: dict[int, list[Any]] = field(default_factory=dict)

    @property
    def name(self) -> str:
        """File name, for messages."""
        return Path(self.path).name

    @property
    def label(self) -> str:
        """``name`` or "vahead's j1939_vahead.dbc" for the shipped one."""
        return f"vahead's {self.name}" if self.shipped else self.name


@dataclass(frozen=True, kw_only=True)
class MessageRef:
    """A DBC message and the database it comes from."""

    dbc: Dbc
    message: Any

    @property
    def name(self) -> str:
        """Message name."""
        return str(self.message.name)

    @property
    def frame_id(self) -> int:
        """Identifier in the DBC (without the extended flag)."""
        return int(self.message.frame_id)

    @property
    def extended(self) -> bool:
        """A 29-bit message."""
        return bool(self.message.is_extended_frame)

    @property
    def pgn(self) -> int | None:
        """PGN of a 29-bit message; None for 11-bit."""
        return pgn_of(self.frame_id) if self.extended else None

    @property
    def key(self) -> tuple[str, str]:
        """Identity: (database path, message name)."""
        return (self.dbc.path, self.name)

    def describe(self) -> str:
        """``EEC1 (PGN 61444, vahead's j1939_vahead.dbc)`` or ``Foo (0x123, truck.dbc)``."""
        ident = f"PGN {self.pgn}" if self.pgn is not None else f"0x{self.frame_id:03X}"
        return f"{self.name} ({ident}, {self.dbc.label})"


@dataclass(frozen=True, kw_only=True)
class CanDatabase:
    """The stack of databases a CAN log is decoded with (module docstring)."""

    dbcs: tuple[Dbc, ...]

    @property
    def labels(self) -> str:
        """The databases, for messages."""
        return ", ".join(d.label for d in self.dbcs)

    def lookup(self, can_id: int, extended: bool) -> MessageRef | None:
        """The DBC message of a frame (module docstring), or None."""
        for dbc in self.dbcs:
            message = dbc.by_id.get((can_id, extended))
            if message is None and extended:
                candidates = dbc.by_pgn.get(pgn_of(can_id), [])
                if len(candidates) == 1:
                    message = candidates[0]
            if message is not None:
                return MessageRef(dbc=dbc, message=message)
        return None

    def message(self, name: str) -> MessageRef | None:
        """The first message called ``name`` in stack order."""
        for dbc in self.dbcs:
            for message in dbc.database.messages:
                if message.name == name:
                    return MessageRef(dbc=dbc, message=message)
        return None

    def with_pgn(self, pgn: int) -> list[MessageRef]:
        """Every 29-bit message with this PGN, in stack order."""
        return [MessageRef(dbc=d, message=m) for d in self.dbcs for m in d.by_pgn.get(pgn, [])]

    def message_names(self) -> str:
        """``file: A, B, C; file2: ...`` for messages."""
        parts = []
        for dbc in self.dbcs:
            names = sorted(m.name for m in dbc.database.messages)
            parts.append(f"{dbc.label}: {', '.join(names) or 'none'}")
        return "; ".join(parts)


def load_databases(paths: Sequence[str | Path] = (), *, shipped: bool = True) -> CanDatabase:
    """Load the user's DBC files (in order) and, last, the shipped J1939 DBC.

    Parameters
    ----------
    paths
        DBC files (any format cantools reads: DBC, ARXML, KCD, SYM by suffix).
    shipped
        Append vahead's J1939 DBC.

    Raises
    ------
    InputFileError
        A file is missing, unreadable, not a CAN database, or defines no message.
    MissingExtraError
        cantools is not installed.
    """
    dbcs = [load_dbc(p) for p in paths]
    if shipped:
        dbcs.append(_shipped())
    return CanDatabase(dbcs=tuple(dbcs))


@functools.lru_cache(maxsize=1)
def _shipped() -> Dbc:
    return load_dbc(shipped_dbc_path(), shipped=True)


def load_dbc(path: str | Path, *, shipped: bool = False) -> Dbc:
    """Load one CAN database with cantools (see :func:`load_databases`)."""
    cantools = import_cantools()
    where = str(path)
    p = Path(path)
    if not p.is_file():
        raise InputFileError(f"{where}: DBC file not found")
    try:
        database = cantools.database.load_file(str(p), strict=False)
    except (cantools.database.Error, OSError, UnicodeDecodeError, ValueError) as err:
        raise InputFileError(f"{where}: cannot read the CAN database: {first_line(err)}") from err
    if not isinstance(database, cantools.database.can.Database):
        raise InputFileError(f"{where}: not a CAN database (a {type(database).__name__})")
    if not database.messages:
        raise InputFileError(f"{where}: the CAN database defines no messages")
    by_id: dict[tuple[int, bool], Any] = {}
    by_pgn: dict[int, list[Any]] = {}
    for message in database.messages:
        extended = bool(message.is_extended_frame)
        by_id.setdefault((int(message.frame_id), extended), message)
        if extended:
            by_pgn.setdefault(pgn_of(int(message.frame_id)), []).append(message)
    return Dbc(path=where, database=database, shipped=shipped, by_id=by_id, by_pgn=by_pgn)


# ------------------------------------------------------------------------------ decoding


def signal_bytes(signal: Any) -> tuple[int, int]:
    """(first byte, bytes after it) a signal occupies in the payload."""
    start, length = int(signal.start), int(signal.length)
    if signal.byte_order == "little_endian":
        first = start // 8
        last = (start + length - 1) // 8
    else:
        msb = 8 * (start // 8) + (7 - start % 8)  # position counted from byte 0's MSB
        first = msb // 8
        last = (msb + length - 1) // 8
    return first, last - first + 1


def needed_bytes(signal: Any) -> int:
    """Payload length [bytes] a frame needs to hold the signal."""
    first, count = signal_bytes(signal)
    return first + count


def raw_values(signal: Any, data: ByteArray) -> U64Array:
    """The raw (unscaled, unsigned) bit field of ``signal`` in every row of ``data``.

    ``data`` is (frames, bytes), zero-padded; bytes beyond a frame's length read as 0 (the
    caller masks those frames).
    """
    rows = data.shape[0]
    start, length = int(signal.start), int(signal.length)
    first, count = signal_bytes(signal)
    width = data.shape[1]
    if count > 8:
        return _raw_slow(signal, data)
    window = np.zeros((rows, 8), dtype=np.uint8)
    take = max(0, min(count, width - first))
    mask = np.uint64((1 << length) - 1) if length < 64 else np.uint64(0xFFFFFFFFFFFFFFFF)
    if signal.byte_order == "little_endian":
        if take:
            window[:, :take] = data[:, first : first + take]
        packed = window.view("<u8").reshape(rows)
        return np.asarray((packed >> np.uint64(start % 8)) & mask, dtype=np.uint64)
    if take:
        window[:, 8 - count : 8 - count + take] = data[:, first : first + take]
    packed = window.view(">u8").reshape(rows).astype(np.uint64)
    msb = 8 * (start // 8) + (7 - start % 8)
    shift = (first + count) * 8 - (msb + length)
    return np.asarray((packed >> np.uint64(shift)) & mask, dtype=np.uint64)


def _raw_slow(signal: Any, data: ByteArray) -> U64Array:
    """Bit fields wider than one 8-byte window (a 64-bit signal not on a byte boundary)."""
    start, length = int(signal.start), int(signal.length)
    out = np.zeros(data.shape[0], dtype=np.uint64)
    mask = (1 << length) - 1
    for i, row in enumerate(data):
        if signal.byte_order == "little_endian":
            value = (int.from_bytes(bytes(row), "little") >> start) & mask
        else:
            total = 8 * len(row)
            msb = 8 * (start // 8) + (7 - start % 8)
            value = (int.from_bytes(bytes(row), "big") >> (total - msb - length)) & mask
        out[i] = value
    return out


def decode_signal(
    message: Any,
    signal: Any,
    data: ByteArray,
    lengths: IntArray,
    *,
    can_id: int | None = None,
    extended: bool = False,
) -> FloatArray:
    """Physical values of ``signal`` in every frame (rules: module docstring).

    Parameters
    ----------
    message
        The cantools message the signal belongs to (for its multiplexer).
    signal
        The cantools signal.
    data
        Payloads (frames, bytes), zero-padded.
    lengths
        Payload length of every frame [bytes].
    can_id, extended
        The frames' identifier (one id for all rows, or None) and IDE: a 29-bit frame of a
        non-proprietary PGN gets the J1939 not-available codes as NaN.

    Returns
    -------
    numpy.ndarray
        float64 values in the signal's DBC unit; NaN where not present.
    """
    raw = raw_values(signal, data)
    length = int(signal.length)
    values: FloatArray
    if signal.is_float:
        with np.errstate(invalid="ignore"):  # signalling NaN patterns stay NaN, scaled too
            if length == 32:
                values = raw.astype(np.uint32).view(np.float32).astype(np.float64)
            else:
                values = raw.view(np.float64).copy()
            if _scaled(signal):
                values = values * float(signal.scale) + float(signal.offset)
    elif length > _EXACT_BITS and _integral(signal):
        values = _scaled_exactly(signal, raw)
    else:
        if signal.is_signed:
            sign = np.uint64(1 << (length - 1))
            signed = ((raw ^ sign) - sign).view(np.int64)  # sign-extend, wrapping in uint64
            values = signed.astype(np.float64)
        else:
            values = raw.astype(np.float64)
        values = values * float(signal.scale) + float(signal.offset) if _scaled(signal) else values
    bad = np.asarray(lengths, dtype=np.int64) < needed_bytes(signal)
    if (
        extended
        and can_id is not None
        and not is_proprietary(pgn_of(can_id))
        and not signal.is_signed
        and not signal.is_float
    ):
        bad |= not_available(raw, length)
    mux = _multiplexer_mask(message, signal, data, lengths)
    if mux is not None:
        bad |= ~mux
    if bad.any():
        values = np.where(bad, np.nan, values)
    return values


def _scaled(signal: Any) -> bool:
    return not (float(signal.scale) == 1.0 and float(signal.offset) == 0.0)


#: Raw integers of more bits than a float64 mantissa holds exactly.
_EXACT_BITS: Final = 52


def _integral(signal: Any) -> bool:
    return float(signal.scale).is_integer() and float(signal.offset).is_integer()


def _scaled_exactly(signal: Any, raw: U64Array) -> FloatArray:
    """``raw * scale + offset`` in integers, rounded once, as cantools does for integral
    scale and offset (only wide signals need it: narrower ones are exact in float64)."""
    length = int(signal.length)
    scale, offset = int(signal.scale), int(signal.offset)
    out = np.empty(len(raw), dtype=np.float64)
    for i, value in enumerate(raw.tolist()):
        if signal.is_signed and value >= 1 << (length - 1):
            value -= 1 << length
        out[i] = float(value * scale + offset)
    return out


def _multiplexer_mask(
    message: Any, signal: Any, data: ByteArray, lengths: IntArray
) -> npt.NDArray[np.bool_] | None:
    ids = signal.multiplexer_ids
    if not ids or signal.multiplexer_signal is None:
        return None
    selector = message.get_signal_by_name(signal.multiplexer_signal)
    raw = raw_values(selector, data)
    ok = np.isin(raw, np.asarray(list(ids), dtype=np.uint64))
    parent = _multiplexer_mask(message, selector, data, lengths)
    return ok if parent is None else ok & parent


def pad_payloads(payloads: Sequence[bytes], width: int | None = None) -> tuple[ByteArray, IntArray]:
    """Stack payloads into a zero-padded (frames, width) array and their lengths."""
    lengths = np.fromiter((len(p) for p in payloads), dtype=np.int64, count=len(payloads))
    size = width if width is not None else int(lengths.max(initial=0))
    out = np.zeros((len(payloads), max(size, 8)), dtype=np.uint8)
    for i, payload in enumerate(payloads):
        out[i, : len(payload)] = np.frombuffer(payload, dtype=np.uint8)[: out.shape[1]]
    return out, lengths
