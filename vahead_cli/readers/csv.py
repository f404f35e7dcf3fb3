"""CSV drives, read with pandas.

One row per time stamp; the time column (``t_s`` unless the map's ``[csv] time_column``
says otherwise, times ``[csv] time_scale`` to get seconds) and one column per signal: the
canonical names (built-in map) or any names through ``column =`` entries. The sparse layout
works: one row per distinct sensor time stamp, empty where that sensor did not sample; each
column's non-empty rows are its samples. The delimiter (``,``, ``;`` or tab) is taken from
the header line. Only the time column and the mapped columns are parsed; the file is read in
chunks, so memory grows with the mapped columns, not the file.

``t_s`` is relative time and is taken as it is, unless it looks like epoch time (a first
value that would be a drive of more than :data:`EPOCH_MIN_S` seconds): then it is absolute
time in seconds, milliseconds, microseconds or nanoseconds (whichever puts it between 1973
and 5138), ``t_s`` counts from the first sample, the file's start is that sample's calendar
time, and a warning says so. gzip, bzip2, xz and zstd compressed CSV files
(``drive.csv.gz``) are read as they are.
"""

from __future__ import annotations

import io
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Final

import numpy as np
import numpy.typing as npt
import pandas as pd

from vahead_cli.errors import CorruptLogError, InputFileError, SignalMapError, first_line
from vahead_cli.frame.schema import STRING_COLUMNS
from vahead_cli.readers.collect import FileInventory, TopicInfo
from vahead_cli.readers.compressed import DAMAGE, damage_error, open_decompressed
from vahead_cli.readers.detect import Compression
from vahead_cli.readers.progress import Progress
from vahead_cli.readers.signalmap import SignalMap, SignalSpec

#: Rows parsed at a time. The parser holds ~150 B per row and column in flight (text, field
#: offsets, the chunk's frame): 200 k rows of 12 columns are ~0.2 GB less than 1 M rows,
#: and cost no time (measured on the simulated 10 h drive, benchmarks/bench_pipeline.py).
CHUNK_ROWS: Final = 200_000
_DELIMITERS: Final = (",", ";", "\t")
_TRUE_FALSE: Final = {"true": 1.0, "false": 0.0}
#: Bytes kept of a file's end to see its last line [B]; a data line is far shorter.
_END_BYTES: Final = 1 << 20
#: A first time stamp above this [s] is epoch time, not time since the log start: 1e8 s
#: are 3.2 years (no recorded drive is that long; epoch seconds passed 1e8 in 1973).
EPOCH_MIN_S: Final = 1e8
#: Epoch seconds stay below this until the year 5138: what tells s from ms, µs and ns.
_EPOCH_MAX_S: Final = 1e11
_EPOCH_UNITS: Final = (("seconds", 1.0), ("milliseconds", 1e-3), ("microseconds", 1e-6))


@dataclass(kw_only=True)
class CsvSignal:
    """The samples of one mapped column (its non-empty rows)."""

    spec: SignalSpec
    t_s: npt.NDArray[np.float64]
    values: npt.NDArray[np.float64] | npt.NDArray[np.object_]
    problem: str | None = None


def read_csv(
    path: str,
    signal_map: SignalMap,
    *,
    strict: bool,
    progress: bool = False,
    scan_all: bool = False,
    compression: Compression | None = None,
    chunk_rows: int = CHUNK_ROWS,
) -> tuple[FileInventory, dict[str, CsvSignal]]:
    """Read the mapped columns of one CSV file.

    Parameters
    ----------
    path
        The CSV file.
    signal_map
        Which column is which signal; ``[csv]`` gives the time column and its scale.
    strict
        A mapped column that does not exist raises (user map) instead of being absent.
    progress
        Show a row counter on a terminal.
    scan_all
        Also count the values and first/last time of every column (``inspect``).
    compression
        ``"gzip"``, ``"bz2"``, ``"xz"`` or ``"zstd"`` for a compressed file, else None.
    chunk_rows
        Rows parsed at a time (memory of the parse; the result does not depend on it).

    Returns
    -------
    tuple
        The inventory (one "topic" per column; times relative [ns from t_s = 0]) and the
        samples per canonical signal.

    Raises
    ------
    InputFileError
        Not a readable CSV, no time column, or text in a number column (names row and value).
    SignalMapError
        A strict map names a column that does not exist (lists those that do), or a signal
        without ``column``.
    """
    sep, header_line = _delimiter(path, compression)
    raw_names = _header(path, sep, compression)
    columns = [c.strip() for c in raw_names]
    time_column = signal_map.csv.time_column
    _check_header(path, signal_map, columns, header_line.rstrip("\r\n").split(sep))
    signals, wanted = _mapped_signals(path, signal_map, columns, strict=strict)
    plan = _plan(time_column, wanted, columns, scan_all=scan_all)
    inventory = FileInventory(
        path=path, format="csv", library="pandas", compression=compression or "none"
    )
    stats = {c: TopicInfo(name=c, encoding="csv", count=0) for c in columns if c != time_column}
    collected = {name: _Collected() for name in wanted}
    bar = Progress(path, total=None, enabled=progress, unit="row")
    rows = 0
    t_lo, t_hi = np.inf, -np.inf
    clock = _Clock(path, time_column, signal_map.csv.time_scale)
    with bar:
        text_raw = [r for r, c in zip(raw_names, columns, strict=True) if c in plan.text_columns]
        chunks = _chunks(
            path, sep, plan.read_columns, text_raw, compression, chunk_rows, len(raw_names)
        )
        for chunk in chunks:
            t = clock.seconds(_numbers(chunk[time_column], path, time_column, rows))
            finite = t[np.isfinite(t)]
            if finite.size:
                t_lo, t_hi = min(t_lo, float(finite.min())), max(t_hi, float(finite.max()))
            numbers, texts = _count_chunk(plan, path, chunk, t, stats, rows)
            _collect_chunk(plan, path, chunk, t, (numbers, texts), collected, rows)
            del chunk, numbers, texts
            rows += len(t)
            bar.update(len(t))
    signals.update(_joined(wanted, collected))
    inventory.topics = stats
    if t_lo <= t_hi:
        inventory.start_ns = round(t_lo * 1e9)
        inventory.end_ns = round(t_hi * 1e9)
    inventory.rows = rows
    inventory.relative_time = True
    inventory.notes.append(f"time column {time_column!r} x {clock.scale:g} s")
    if clock.epoch_ns is not None:
        inventory.epoch_ns = clock.epoch_ns
        inventory.warnings.append(clock.describe())
    return inventory, signals


@dataclass(frozen=True, kw_only=True)
class _Plan:
    """Which columns one CSV read parses, and as what."""

    time_column: str
    #: The mapped signals that name an existing column, by signal name.
    wanted: dict[str, SignalSpec]
    #: The columns parsed: the time column, the mapped ones (and every column with scan_all).
    read_columns: list[str]
    #: The mapped columns read as numbers, and those kept as text.
    wanted_columns: set[str | None]
    text_columns: set[str | None]


def _plan(
    time_column: str, wanted: dict[str, SignalSpec], columns: list[str], *, scan_all: bool
) -> _Plan:
    """The columns to parse for the mapped signals ``wanted`` (all ``columns`` with scan_all)."""
    read_columns = list(
        dict.fromkeys([time_column, *(s.column for s in wanted.values() if s.column)])
    )
    if scan_all:
        read_columns = list(dict.fromkeys([*read_columns, *columns]))
    return _Plan(
        time_column=time_column,
        wanted=wanted,
        read_columns=read_columns,
        wanted_columns={s.column for s in wanted.values()},
        text_columns={s.column for s in wanted.values() if s.column and s.name in STRING_COLUMNS},
    )


def _check_header(
    path: str, signal_map: SignalMap, columns: list[str], header_fields: list[str]
) -> None:
    """Raise when a mapped column repeats in the header or the time column is missing."""
    time_column = signal_map.csv.time_column
    # pandas renames a repeated header to name.1: which copy is the signal is then a guess
    named = [c.strip().strip('"') for c in header_fields]
    mapped = {time_column, *(s.column for s in signal_map.signals.values() if s.column)}
    repeated = sorted(c for c in mapped if named.count(c) > 1)
    if repeated:
        raise InputFileError(
            f"{path}: column {repeated[0]!r} appears {named.count(repeated[0])} times in the "
            "header; which one is the signal is ambiguous — rename or drop the others"
        )
    if time_column not in columns:
        raise InputFileError(
            f"{path}: no time column {time_column!r} (columns: {', '.join(columns) or 'none'}); "
            'name it in the signal map: [csv] time_column = "..."'
        )


def _mapped_signals(
    path: str, signal_map: SignalMap, columns: list[str], *, strict: bool
) -> tuple[dict[str, CsvSignal], dict[str, SignalSpec]]:
    """The map's signals without a usable column (empty, with the problem) and the others.

    Raises
    ------
    SignalMapError
        ``strict`` and a signal names no column or one that does not exist.
    """
    signals: dict[str, CsvSignal] = {}
    wanted: dict[str, SignalSpec] = {}
    for spec in signal_map.signals.values():
        problem = None
        if spec.column is None:
            problem = f'{spec.name} names no CSV column (give column = "...")'
        elif spec.column not in columns:
            problem = f"column {spec.column!r} not in the CSV"
            if strict:
                raise SignalMapError(
                    f"{path}: column {spec.column!r} (signal {spec.name} in "
                    f"{signal_map.source}) does not exist; columns: {', '.join(columns)}"
                )
        if problem is not None:
            if strict:
                raise SignalMapError(f"{path}: {problem}; the input is CSV")
            signals[spec.name] = CsvSignal(
                spec=spec, t_s=np.zeros(0), values=np.zeros(0), problem=problem
            )
            continue
        wanted[spec.name] = spec
    return signals, wanted


_ChunkColumns = tuple[dict[str, npt.NDArray[np.float64]], dict[str, npt.NDArray[np.object_]]]


def _count_chunk(
    plan: _Plan,
    path: str,
    chunk: pd.DataFrame,
    t: npt.NDArray[np.float64],
    stats: dict[str, TopicInfo],
    rows: int,
) -> _ChunkColumns:
    """Count one chunk's values per column into ``stats``; its number and text columns.

    ``rows`` is the number of rows before this chunk (for error messages).
    """
    numbers: dict[str, npt.NDArray[np.float64]] = {plan.time_column: t}
    texts: dict[str, npt.NDArray[np.object_]] = {}
    for name in plan.read_columns:
        if name == plan.time_column:
            continue
        column = chunk[name]
        if name in plan.text_columns:
            texts[name] = column.to_numpy(dtype=object)
            present = ~np.asarray(pd.isna(texts[name]), dtype=bool)
            info_type = "text"
        elif name in plan.wanted_columns:
            numbers[name] = _numbers(column, path, name, rows)
            present = ~np.isnan(numbers[name])
            info_type = "number"
        else:
            present = column.notna().to_numpy()
            info_type = str(column.dtype)
        info = stats[name]
        _count(info, t, present)
        info.msgtype = info.msgtype or info_type
    return numbers, texts


def _collect_chunk(
    plan: _Plan,
    path: str,
    chunk: pd.DataFrame,
    t: npt.NDArray[np.float64],
    parsed: _ChunkColumns,
    collected: dict[str, _Collected],
    rows: int,
) -> None:
    """Append one chunk's non-empty samples of every wanted signal to ``collected``."""
    numbers, texts = parsed
    times = _SharedTimes(t)
    for name, spec in plan.wanted.items():
        assert spec.column is not None
        kept = collected[name]
        if spec.name in STRING_COLUMNS:
            raw = texts.get(spec.column)
            if raw is None:
                raw = chunk[spec.column].to_numpy(dtype=object)
            keep = ~np.asarray(pd.isna(raw), dtype=bool)
            stripped = np.empty(int(keep.sum()), dtype=object)
            stripped[:] = [str(v).strip() for v in raw[keep]]
            kept.values.append(stripped)
        else:
            number = numbers.get(spec.column)
            if number is None:
                number = _numbers(chunk[spec.column], path, spec.column, rows)
            keep = ~np.isnan(number)
            kept.values.append(number[keep] * spec.scale + spec.offset)
        group, t_kept = times.of(keep)
        kept.groups.append(group)
        kept.t_s.append(t_kept)


def _joined(
    wanted: dict[str, SignalSpec], collected: dict[str, _Collected]
) -> dict[str, CsvSignal]:
    """Each wanted signal's chunks joined; signals kept at the same rows share one time array."""
    signals: dict[str, CsvSignal] = {}
    shared: dict[tuple[int, ...], npt.NDArray[np.float64]] = {}
    for name, spec in wanted.items():
        kept = collected.pop(name)
        key = tuple(kept.groups)
        t_s = shared.get(key)
        if t_s is None:
            t_s = np.concatenate(kept.t_s) if kept.t_s else np.zeros(0)
            shared[key] = t_s
        kept.t_s.clear()
        values: npt.NDArray[np.float64] | npt.NDArray[np.object_]
        if kept.values:
            values = np.concatenate(kept.values)
        elif spec.name in STRING_COLUMNS:
            values = np.empty(0, dtype=object)
        else:
            values = np.zeros(0)
        signals[name] = CsvSignal(spec=spec, t_s=t_s, values=values)
    return signals


class _Clock:
    """A CSV's time column to seconds: relative as it is, or epoch time from its first sample.

    The first finite value decides (module docstring): below :data:`EPOCH_MIN_S` seconds it
    is relative time; above, the unit that makes it a calendar time after 1973 and before
    5138 is taken, and every time is counted from that first value (subtracted in the
    column's own unit, so integer milliseconds stay exact).
    """

    def __init__(self, path: str, column: str, scale: float) -> None:
        self.path = path
        self.column = column
        #: Seconds per unit of the column.
        self.scale = scale
        self.decided = False
        self.unit = ""
        self.first = 0.0
        self.epoch_ns: int | None = None

    def seconds(self, raw: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
        """The times of one chunk [s]."""
        if not self.decided:
            finite = raw[np.isfinite(raw)]
            if not finite.size:
                return raw * self.scale
            self.decided = True
            first_s = float(finite[0]) * self.scale
            if abs(first_s) >= EPOCH_MIN_S:
                self._epoch(float(finite[0]), first_s)
        if self.epoch_ns is None:
            return raw * self.scale
        return (raw - self.first) * self.scale

    def _epoch(self, first: float, first_s: float) -> None:
        unit, factor = next(
            ((u, f) for u, f in _EPOCH_UNITS if EPOCH_MIN_S <= first_s * f < _EPOCH_MAX_S),
            ("nanoseconds", 1e-9),
        )
        self.unit = unit
        self.first = first
        self.scale *= factor
        self.epoch_ns = round(first * self.scale * 1e9)

    def describe(self) -> str:
        """The warning for an epoch time column."""
        assert self.epoch_ns is not None
        start = pd.Timestamp(self.epoch_ns, unit="ns", tz="UTC").isoformat()
        return (
            f"{self.path}: time column {self.column!r} looks like epoch {self.unit} (first "
            f"sample {start}); read as absolute time, t_s counted from the first sample"
        )


@dataclass(kw_only=True)
class _Collected:
    """One signal's kept samples, chunk by chunk."""

    t_s: list[npt.NDArray[np.float64]] = field(default_factory=list)
    values: list[Any] = field(default_factory=list)
    #: Per chunk, which of that chunk's distinct row sets the samples are on.
    groups: list[int] = field(default_factory=list)


class _SharedTimes:
    """The times of a chunk's rows selected by a mask, one array per distinct mask.

    Signals sampled on the same rows (one sensor's columns) then share one time array.
    """

    def __init__(self, t_s: npt.NDArray[np.float64]) -> None:
        self._t_s = t_s
        self._seen: list[tuple[npt.NDArray[np.bool_], npt.NDArray[np.float64]]] = []

    def of(self, keep: npt.NDArray[np.bool_]) -> tuple[int, npt.NDArray[np.float64]]:
        """(index of the distinct mask, times of its rows)."""
        for i, (mask, t_s) in enumerate(self._seen):
            if np.array_equal(mask, keep):
                return i, t_s
        selected = self._t_s if bool(keep.all()) else self._t_s[keep]
        self._seen.append((keep, selected))
        return len(self._seen) - 1, selected


def _count(info: TopicInfo, t: npt.NDArray[np.float64], present: npt.NDArray[np.bool_]) -> None:
    times = t[present & np.isfinite(t)]
    info.count = (info.count or 0) + int(present.sum())
    if times.size:
        lo, hi = round(float(times.min()) * 1e9), round(float(times.max()) * 1e9)
        info.first_ns = lo if info.first_ns is None else min(info.first_ns, lo)
        info.last_ns = hi if info.last_ns is None else max(info.last_ns, hi)


def _delimiter(path: str, compression: Compression | None) -> tuple[str, str]:
    """The delimiter, taken from the header line, and that line."""
    with _reading(path, compression), _open_binary(path, compression) as f:
        first = f.readline().decode("utf-8-sig", errors="replace")
    counts = {d: first.count(d) for d in _DELIMITERS}
    best = max(counts, key=lambda d: counts[d])
    return (best if counts[best] else ","), first


@contextmanager
def _reading(path: str, compression: Compression | None) -> Iterator[None]:
    """Turn what reading the file's bytes raises into one-line errors.

    Raises
    ------
    InputFileError
        The file cannot be read.
    CorruptLogError
        A compressed file is damaged or truncated.
    """
    try:
        yield
    except DAMAGE as err:
        if compression is not None:
            raise damage_error(path, compression, err) from err
        raise InputFileError(f"{path}: cannot read: {err}") from err


def _open_binary(path: str, compression: Compression | None) -> io.BufferedIOBase:
    """The file's bytes, decompressed."""
    if compression is None:
        return Path(path).open("rb")
    return open_decompressed(path, compression)


def _header(path: str, sep: str, compression: Compression | None) -> list[str]:
    try:
        with _reading(path, compression), _open_binary(path, compression) as f:
            frame = pd.read_csv(f, sep=sep, nrows=0, encoding="utf-8-sig")
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError, ValueError) as err:
        raise InputFileError(f"{path}: not a readable CSV file: {first_line(err)}") from err
    return [str(c) for c in frame.columns]


def _chunks(
    path: str,
    sep: str,
    columns: list[str],
    text_columns: list[str],
    compression: Compression | None,
    chunk_rows: int,
    fields: int,
) -> Iterator[pd.DataFrame]:
    """The chunks of the wanted columns; text columns as raw strings (ids keep leading
    zeros), the others as pandas parses them (fast C float parsing; anything else falls
    back to cell-by-cell conversion in :func:`_numbers`).

    A file that ends inside a line with fewer than ``fields`` fields (the header's) is
    truncated and raises :class:`CorruptLogError` (:func:`_check_end`) before the values of
    its cut line are parsed: a plain file before parsing, from its last bytes; a compressed
    one before its last chunk is handed out, as only decompressing it all reaches its end.
    """
    dtypes: dict[str, Any] = dict.fromkeys(text_columns, object)
    options: dict[str, Any] = {
        "sep": sep,
        "usecols": lambda c: str(c).strip() in columns,
        "dtype": dtypes,
        "encoding": "utf-8-sig",
        "chunksize": chunk_rows,
        "skipinitialspace": True,
    }
    try:
        with _reading(path, compression):
            if compression is None:
                with Path(path).open("rb") as f:
                    _check_end(path, sep, fields, *_last_line(f))
                yield from _renamed(pd.read_csv(path, **options))
                return
            with _LineEnd(open_decompressed(path, compression)) as stream:
                for chunk in _renamed(pd.read_csv(stream, **options)):
                    if stream.ended:  # the last chunk: check the end before its values
                        _check_end(path, sep, fields, stream.last, lambda: stream.lines)
                    yield chunk
                _check_end(path, sep, fields, stream.last, lambda: stream.lines)
    except (pd.errors.ParserError, UnicodeDecodeError, ValueError) as err:
        raise InputFileError(f"{path}: not a readable CSV file: {first_line(err)}") from err


def _renamed(reader: Iterable[pd.DataFrame]) -> Iterator[pd.DataFrame]:
    """The chunks with their column names stripped of spaces."""
    for chunk in reader:
        chunk.columns = [str(c).strip() for c in chunk.columns]
        yield chunk


def _last_line(f: io.BufferedIOBase) -> tuple[bytes, Callable[[], int]]:
    """The text after a plain file's last line end, and a function counting its lines.

    Only the last :data:`_END_BYTES` are read; the lines are counted only when asked (for an
    error message), by reading the file again.
    """
    size = f.seek(0, io.SEEK_END)
    f.seek(max(size - _END_BYTES, 0))
    end = f.read()

    def lines() -> int:
        f.seek(0)
        return sum(block.count(b"\n") for block in iter(lambda: f.read(1 << 20), b""))

    return end[end.rfind(b"\n") + 1 :], lines


def _check_end(path: str, sep: str, fields: int, last: bytes, lines: Callable[[], int]) -> None:
    """Raise :class:`CorruptLogError` when the file ends inside a line with too few fields.

    Parameters
    ----------
    path
        The file, for the message.
    sep
        The delimiter.
    fields
        Fields of the header line.
    last
        The bytes after the file's last line end (empty when it ends with one).
    lines
        Counts the line ends before ``last`` (called only to name the line).
    """
    # "\r" alone ends lines too (old Mac files); a quoted delimiter counts as one (a
    # complete last line never has fewer)
    text = last.decode("utf-8", errors="replace").rsplit("\r", 1)[-1]
    if not text.strip():
        return
    found = text.count(sep) + 1
    if found < fields:
        raise CorruptLogError(
            f"{path}: truncated: the last line (line {lines() + 1}) has {found} of {fields} "
            "fields and no line end"
        )


class _LineEnd(io.RawIOBase):
    """A binary stream passed through, keeping what follows its last line end and counting
    its line ends (for :func:`_check_end` on a decompressed file).

    Parameters
    ----------
    inner
        The stream; closed with this one.
    """

    def __init__(self, inner: io.BufferedIOBase) -> None:
        self._inner = inner
        #: Line ends seen so far.
        self.lines = 0
        #: The bytes after the last line end so far (at most :data:`_END_BYTES`).
        self.last = b""
        #: The inner stream has reached its end.
        self.ended = False

    def readable(self) -> bool:
        """Always True: the stream is for reading."""
        return True

    def readinto(self, buffer: Any) -> int:
        """Fill ``buffer`` from the inner stream, noting line ends."""
        data = self._inner.read(len(buffer))
        n = len(data)
        self.ended = self.ended or n == 0
        memoryview(buffer).cast("B")[:n] = data
        self.lines += data.count(b"\n")
        end = data.rfind(b"\n")
        self.last = data[end + 1 :] if end >= 0 else (self.last + data)[-_END_BYTES:]
        return n

    def close(self) -> None:
        """Close the inner stream too."""
        self._inner.close()
        super().close()


def _numbers(column: pd.Series, path: str, name: str, row0: int) -> npt.NDArray[np.float64]:
    """A column as float64 (empty = NaN; true/false = 1/0); text cells raise."""
    if column.dtype.kind in "fiub":
        return column.to_numpy(dtype=np.float64, copy=True)
    raw = column.to_numpy(dtype=object)
    converted = pd.to_numeric(column, errors="coerce").to_numpy(dtype=np.float64, copy=True)
    bad = np.isnan(converted) & ~np.asarray(pd.isna(raw), dtype=bool)
    if np.any(bad):
        idx = np.flatnonzero(bad)
        lowered = np.array([str(v).strip().lower() for v in raw[idx]], dtype=object)
        flags = np.array([_TRUE_FALSE.get(v, np.nan) for v in lowered], dtype=np.float64)
        converted[idx] = flags
        still = np.isnan(flags) & (lowered != "nan")
        if np.any(still):
            first = int(idx[np.argmax(still)])
            raise InputFileError(
                f"{path}: column {name!r}, data row {row0 + first + 1}: {raw[first]!r} is "
                "not a number"
            )
    return converted
