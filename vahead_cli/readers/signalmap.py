"""The signal map: which topic/field or CSV column is which canonical signal.

Format (``/work/shared/DESIGN.md``, "Files the CLI reads"; every key in ``docs/readers.md``)::

    time = "log"                     # "log" (MCAP/bag log time) or "header" (header.stamp)

    [signals.ego_speed_mps]
    topic = "/vehicle/twist"         # MCAP/bag topic
    field = "twist.linear.x"         # dotted path; [i] indexes arrays, negative from the end
    scale = 1.0                      # optional: value*scale + offset
    offset = 0.0
    time = "header"                  # optional per-signal override of the time source
    align = "linear"                 # "linear" | "hold" | "nearest" onto the common clock
    tolerance_s = 0.25               # beyond this gap the aligned value is NaN

    [signals.target_range_m]
    column = "radar_dist"            # CSV input names a column instead of topic/field

    [signals.ego_engine_speed_rpm]
    message = "EEC1"                 # CAN logs (MDF/BLF/ASC/candump): a DBC message ...
    signal = "EngineSpeed"           # ... and its signal, decoded with --dbc files
    pgn = 61444                      # optional: J1939 PGN (checked; or instead of message)
    source_address = 0x00            # optional: only frames from this J1939 source address

    [csv]                            # extension: how a CSV's time column reads
    time_column = "t_s"
    time_scale = 1e-3                # e.g. milliseconds -> seconds

The built-in map (:func:`builtin_signal_map`) reads the project's reference topics
(:data:`vahead_cli.messages.BUILTIN_FIELDS`), from CSV the canonical column names, and from CAN
logs the standard J1939 parameters of :mod:`vahead_cli.readers.can.builtin_map`. One entry may
name several sources (topic/field, message/signal, column); each kind of log reads its own,
and where a CAN log and a message log both give a signal the CAN log's is used (``docs/can.md``).

A user's map extends the built-in map (:func:`load_signal_map`): a signal it names replaces
that signal's built-in entry only; every other signal keeps its built-in entry. What the
user's map names is strict (its topic, field or column must exist and yield samples); the
built-in entries stay lenient (absent when the log lacks them). Its ``time`` applies to its
own signals, its ``[csv]`` table to the CSV file. :meth:`SignalMap.origin` says which map
each signal came from (``inspect`` shows it).
"""

from __future__ import annotations

import math
import sys
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Final, Literal

from vahead_cli.errors import SignalMapError
from vahead_cli.frame.schema import CANONICAL_NAMES, COLUMN_BY_NAME, STRING_COLUMNS
from vahead_cli.messages import BUILTIN_FIELDS
from vahead_cli.readers.fieldpath import FieldPath, parse_field_path

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

TimeSource = Literal["log", "header"]

TIME_SOURCES: Final[tuple[str, ...]] = ("log", "header")
ALIGN_RULES: Final[tuple[str, ...]] = ("linear", "hold", "nearest")
TOP_KEYS: Final[tuple[str, ...]] = ("csv", "signals", "time")
SIGNAL_KEYS: Final[tuple[str, ...]] = (
    "align",
    "column",
    "field",
    "message",
    "offset",
    "pgn",
    "scale",
    "signal",
    "source_address",
    "time",
    "tolerance_s",
    "topic",
)
#: Largest J1939 PGN (18 bits) and source address (254 = null, 255 = global are no senders).
MAX_PGN: Final = 0x3FFFF
MAX_SOURCE_ADDRESS: Final = 253
CSV_KEYS: Final[tuple[str, ...]] = ("time_column", "time_scale")
BUILTIN: Final = "builtin"


@dataclass(frozen=True, kw_only=True)
class SignalSpec:
    """Where one canonical signal comes from.

    Parameters
    ----------
    name
        Canonical column name.
    topic, field
        Topic and parsed field path (message formats); both or neither.
    column
        CSV column name.
    scale, offset
        Unit conversion: canonical value = raw value * scale + offset.
    time
        Time source override (``"log"``/``"header"``); None = the map's ``time``.
    align
        Alignment rule; None = the column's default from the schema.
    tolerance_s
        Largest gap [s] bridged when aligning; None = derived from the signal's rate.
    message, signal
        DBC message and signal name (CAN logs); ``signal`` with ``message`` or ``pgn``.
    pgn
        J1939 PGN of the message (checked against the DBC), or the message by PGN alone.
    source_address
        Only frames from this J1939 source address; None = any (the busiest when several).
    """

    name: str
    topic: str | None = None
    field: FieldPath | None = None
    column: str | None = None
    scale: float = 1.0
    offset: float = 0.0
    time: TimeSource | None = None
    align: str | None = None
    tolerance_s: float | None = None
    message: str | None = None
    signal: str | None = None
    pgn: int | None = None
    source_address: int | None = None

    @property
    def has_can(self) -> bool:
        """The entry names a CAN source (a DBC signal)."""
        return self.signal is not None

    @property
    def can_source(self) -> str:
        """``EEC1.EngineSpeed`` (or ``PGN 61444.EngineSpeed``), for messages."""
        head = self.message if self.message is not None else f"PGN {self.pgn}"
        return f"{head}.{self.signal}"

    @property
    def source(self) -> str:
        """A short description for messages: ``/radar/target: range_m`` or ``column x``."""
        if self.topic is not None and self.field is not None:
            return f"{self.topic}: {self.field.text}"
        if self.column is None and self.has_can:
            return self.can_source
        return f"column {self.column}"


@dataclass(frozen=True, kw_only=True)
class CsvSettings:
    """How a CSV file's time column is read (signal-map table ``[csv]``)."""

    #: Name of the time column.
    time_column: str = "t_s"
    #: Factor from the time column's unit to seconds (1e-3 for milliseconds).
    time_scale: float = 1.0


@dataclass(frozen=True, kw_only=True)
class SignalMap:
    """A loaded signal map.

    ``builtin`` (no user map at all): lenient, a signal whose topic, field or column the log
    lacks is simply absent. Otherwise the signals in ``user`` came from the user's map file
    and are strict (everything they name must exist and yield samples); the others are the
    built-in entries the user's map extends, and stay lenient.
    """

    source: str
    time: TimeSource = "log"
    signals: Mapping[str, SignalSpec] = field(default_factory=dict)
    csv: CsvSettings = field(default_factory=CsvSettings)
    builtin: bool = False
    #: Signals named by the user's map file (all of them for a map parsed on its own).
    user: frozenset[str] = frozenset()

    def is_user(self, name: str) -> bool:
        """Whether ``name`` comes from the user's map (strict), not the built-in map."""
        return name in self.user

    def origin(self, name: str) -> str:
        """The map a signal comes from: the user's map file or ``builtin``."""
        return self.source if name in self.user else BUILTIN

    def user_signals(self) -> tuple[SignalSpec, ...]:
        """The entries of the user's map (strict), in map order."""
        return tuple(s for s in self.signals.values() if s.name in self.user)

    def time_of(self, spec: SignalSpec) -> TimeSource:
        """The time source of one signal: its own ``time`` or the map's."""
        return spec.time if spec.time is not None else self.time

    def topics(self) -> tuple[str, ...]:
        """The topics this map reads, in first-mention order."""
        return tuple(dict.fromkeys(s.topic for s in self.signals.values() if s.topic))


def builtin_signal_map() -> SignalMap:
    """The built-in map: reference topics for message logs, canonical names for CSV."""
    signals: dict[str, SignalSpec] = {}
    for name in CANONICAL_NAMES:
        topic_field = BUILTIN_FIELDS.get(name)
        signals[name] = SignalSpec(
            name=name,
            topic=topic_field[0] if topic_field else None,
            field=parse_field_path(topic_field[1]) if topic_field else None,
            column=name,
        )
    return SignalMap(source=BUILTIN, signals=signals, builtin=True)


def load_signal_map(path: str | Path | None = None) -> SignalMap:
    """Load and check a signal map, extending the built-in map; ``None`` gives the built-in map.

    Parameters
    ----------
    path
        A TOML file in the format of the module docstring, or None.

    Returns
    -------
    SignalMap
        The checked map: the built-in entries, each signal the file names replaced by its
        entry (:func:`extend_builtin`).

    Raises
    ------
    SignalMapError
        The file is missing or unreadable, not TOML, or has unknown keys or canonical names,
        bad values, or a signal without a topic/field or column. The message names the file
        and the key and lists the valid choices.
    """
    if path is None:
        return builtin_signal_map()
    where = str(path)
    try:
        text = Path(path).read_text(encoding="utf-8")
    except FileNotFoundError as err:
        raise SignalMapError(f"{where}: signal map not found") from err
    except (OSError, UnicodeDecodeError) as err:
        raise SignalMapError(f"{where}: cannot read the signal map: {err}") from err
    try:
        document = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise SignalMapError(f"{where}: not valid TOML: {err}") from err
    return extend_builtin(parse_signal_map(document, source=where))


def extend_builtin(user: SignalMap) -> SignalMap:
    """The built-in map with the entries of ``user`` in place of the signals it names.

    The built-in entries keep their own time source (``log``); ``user``'s ``time`` applies
    to its own signals, its ``[csv]`` settings to the file.
    """
    base = builtin_signal_map()
    signals = {
        name: spec if spec.time is not None else replace(spec, time=user.time)
        for name, spec in user.signals.items()
    }
    merged = {name: signals.get(name, spec) for name, spec in base.signals.items()}
    return SignalMap(
        source=user.source,
        time=base.time,
        signals=merged,
        csv=user.csv,
        user=frozenset(user.signals),
    )


def parse_signal_map(document: Mapping[str, Any], *, source: str) -> SignalMap:
    """Check a decoded TOML document and build its :class:`SignalMap` (see `load_signal_map`)."""
    _check_keys(document, TOP_KEYS, source, "top level")
    time = _time_source(document.get("time", "log"), source, "time")
    raw_signals = document.get("signals")
    if not isinstance(raw_signals, Mapping) or not raw_signals:
        raise SignalMapError(
            f"{source}: no [signals.<name>] tables; expected at least one of "
            f"{', '.join(CANONICAL_NAMES)}"
        )
    signals: dict[str, SignalSpec] = {}
    for name, entry in raw_signals.items():
        if name not in COLUMN_BY_NAME:
            raise SignalMapError(
                f"{source}: unknown signal [signals.{name}]; valid names: "
                f"{', '.join(CANONICAL_NAMES)}"
            )
        if not isinstance(entry, Mapping):
            raise SignalMapError(f"{source}: signals.{name} must be a table, got {entry!r}")
        signals[name] = _signal_spec(name, entry, source)
    csv = _csv_settings(document.get("csv", {}), source)
    return SignalMap(source=source, time=time, signals=signals, csv=csv, user=frozenset(signals))


def _signal_spec(name: str, entry: Mapping[str, Any], source: str) -> SignalSpec:
    where = f"signals.{name}"
    _check_keys(entry, SIGNAL_KEYS, source, f"[{where}]")
    topic = _optional_str(entry, "topic", source, where)
    field_text = _optional_str(entry, "field", source, where)
    column = _optional_str(entry, "column", source, where)
    if (topic is None) != (field_text is None):
        missing = "field" if field_text is None else "topic"
        raise SignalMapError(f"{source}: {where} needs both topic and field; {missing} is missing")
    message = _optional_str(entry, "message", source, where)
    signal = _optional_str(entry, "signal", source, where)
    pgn = _optional_int(entry, "pgn", MAX_PGN, source, where)
    address = _optional_int(entry, "source_address", MAX_SOURCE_ADDRESS, source, where)
    if signal is None and (message is not None or pgn is not None or address is not None):
        raise SignalMapError(f'{source}: {where} names a CAN message but no signal = "..."')
    if signal is not None and message is None and pgn is None:
        raise SignalMapError(
            f'{source}: {where}.signal = {signal!r} needs message = "..." or pgn = ... (CAN)'
        )
    if topic is None and column is None and signal is None:
        raise SignalMapError(
            f"{source}: {where} names no source; give topic + field (message logs), "
            "message + signal (CAN logs) or column (CSV)"
        )
    path: FieldPath | None = None
    if field_text is not None:
        try:
            path = parse_field_path(field_text)
        except SignalMapError as err:
            raise SignalMapError(f"{source}: {where}.field: {err}") from err
    is_string = name in STRING_COLUMNS
    scale = _number(entry, "scale", 1.0, source, where)
    if scale == 0:
        raise SignalMapError(f"{source}: {where}.scale = 0 makes every value the offset")
    offset = _number(entry, "offset", 0.0, source, where)
    if is_string and ("scale" in entry or "offset" in entry):
        raise SignalMapError(f"{source}: {where} is text; scale and offset do not apply")
    align = entry.get("align")
    if align is not None:
        if align not in ALIGN_RULES:
            raise SignalMapError(
                f"{source}: {where}.align = {align!r}; expected one of {', '.join(ALIGN_RULES)}"
            )
        if is_string and align == "linear":
            raise SignalMapError(
                f"{source}: {where}.align = 'linear' cannot interpolate text; use hold or nearest"
            )
    tolerance: float | None = None
    if "tolerance_s" in entry:
        tolerance = _number(entry, "tolerance_s", 0.0, source, where)
        if tolerance <= 0:
            raise SignalMapError(f"{source}: {where}.tolerance_s = {tolerance}; expected > 0 s")
    time = _time_source(entry["time"], source, f"{where}.time") if "time" in entry else None
    return SignalSpec(
        name=name,
        topic=topic,
        field=path,
        column=column,
        scale=scale,
        offset=offset,
        time=time,
        align=align,
        tolerance_s=tolerance,
        message=message,
        signal=signal,
        pgn=pgn,
        source_address=address,
    )


def _csv_settings(raw: Any, source: str) -> CsvSettings:
    if not isinstance(raw, Mapping):
        raise SignalMapError(f"{source}: [csv] must be a table, got {raw!r}")
    _check_keys(raw, CSV_KEYS, source, "[csv]")
    column = _optional_str(raw, "time_column", source, "csv") or "t_s"
    scale = _number(raw, "time_scale", 1.0, source, "csv")
    if scale <= 0:
        raise SignalMapError(f"{source}: csv.time_scale = {scale}; expected > 0 (s per unit)")
    return CsvSettings(time_column=column, time_scale=scale)


def _check_keys(table: Mapping[str, Any], valid: tuple[str, ...], source: str, where: str) -> None:
    for key in table:
        if key not in valid:
            raise SignalMapError(
                f"{source}: unknown key {key!r} in {where}; valid keys: {', '.join(valid)}"
            )


def _time_source(value: Any, source: str, where: str) -> TimeSource:
    if value == "log":
        return "log"
    if value == "header":
        return "header"
    raise SignalMapError(f'{source}: {where} = {value!r}; expected "log" or "header"')


def _optional_str(table: Mapping[str, Any], key: str, source: str, where: str) -> str | None:
    value = table.get(key)
    if value is None:
        return None
    if not isinstance(value, str) or not value.strip():
        raise SignalMapError(f"{source}: {where}.{key} = {value!r}; expected a non-empty string")
    return value


def _optional_int(
    table: Mapping[str, Any], key: str, largest: int, source: str, where: str
) -> int | None:
    value = table.get(key)
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value <= largest:
        raise SignalMapError(
            f"{source}: {where}.{key} = {value!r}; expected an integer 0..{largest} (0x{largest:X})"
        )
    return value


def _number(table: Mapping[str, Any], key: str, default: float, source: str, where: str) -> float:
    value = table.get(key, default)
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise SignalMapError(f"{source}: {where}.{key} = {value!r}; expected a finite number")
    return float(value)
