"""What a log holds and how the signal map covers it, like ``mcap info`` / ``ros2 bag info``.

:func:`inspect_log` reads a log once: every message is counted per topic (from the file's
statistics and message indexes where it has them, by a scan where it has not), and the
mapped topics are decoded to see which canonical signals resolve. An MCAP file's integrity
is verified first (every CRC; ``check=False`` skips it). Per mapped signal the coverage
gives min / max / NaN share / rate of the values after scale and offset, which map the
entry came from, and warns where a canonical signal's range is implausible
(:class:`PlausibleRanges`): a km/h speed mapped as m/s, a grade as a fraction, a 0–255
brake amount mapped as the 0/1 flag. The result is an :class:`InspectReport` with a text
rendering (:meth:`InspectReport.render`) and JSON (:meth:`InspectReport.to_json`). No click
here: ``vahead inspect`` only prints it.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, Final

import numpy as np

from vahead_cli.frame.schema import COLUMN_BY_NAME, GRADE_COLUMNS, REQUIRED, STRING_COLUMNS
from vahead_cli.readers.collect import TopicInfo
from vahead_cli.readers.read import MergedRead, MergedSignal, read_signals, why_empty
from vahead_cli.readers.signalmap import SignalMap, load_signal_map

SCHEMA: Final = "vahead.inspect/1"
_COVERAGE_HEAD: Final = (
    "signal",
    "required",
    "status",
    "values",
    "min",
    "max",
    "NaN",
    "rate",
    "map",
    "source",
    "detail",
)


@dataclass(frozen=True, kw_only=True)
class TopicRow:
    """One topic (message log) or column (CSV).

    ``first_s``/``last_s`` are seconds from the log start; ``rate_hz`` = (count − 1)/(last −
    first), None with fewer than two messages.
    """

    name: str
    type: str
    encoding: str
    count: int | None
    rate_hz: float | None
    first_s: float | None
    last_s: float | None
    #: Count declared by the file's own metadata, when it differs from ``count``.
    declared: int | None = None
    undecodable: int = 0


@dataclass(frozen=True, kw_only=True)
class CoverageRow:
    """How one canonical signal of the map resolves.

    ``status``: ``"ok"`` (has values), ``"all-nan"`` (samples, but every value empty/NaN),
    ``"undecodable"`` (its messages cannot be decoded) or ``"missing"`` (topic, field or
    column absent, or not mapped for this kind of log).
    """

    signal: str
    required: str
    source: str
    status: str
    samples: int
    values: int
    first_s: float | None = None
    last_s: float | None = None
    detail: str = ""
    #: The map the entry comes from: the user's map file or ``builtin``.
    map: str = ""
    #: Smallest and largest value after scale and offset (numbers only).
    minimum: float | None = None
    maximum: float | None = None
    #: Share of the samples without a value (NaN / empty), 0..1; None without samples.
    nan_share: float | None = None
    #: Rate of the samples with a value [Hz]: (values − 1)/(last − first).
    rate_hz: float | None = None
    #: Every value is 0 or 1 (what a flag must hold).
    flag_like: bool = True


@dataclass(frozen=True, kw_only=True)
class PlausibleRanges:
    """Ranges of canonical signals beyond which ``inspect`` warns (the map's scale, offset or
    field is then likely wrong). Thresholds from issue 21 ("inspect that checks")."""

    #: Own speed [m/s]: no truck drives 216 km/h; a negative speed is a sign error, a
    #: value above 60 most often km/h mapped without scale = 1/3.6.
    speed_mps: tuple[float, float] = (0.0, 60.0)
    #: Road grade [%]: public roads stay within about ±20 %; beyond that it is per mille
    #: or a wrong scale (a fraction stays far inside and is flagged by the frame check).
    grade_pct: float = 20.0
    #: Own mass [kg]: 1 t (an empty light truck) to 100 t (the heaviest road trains).
    mass_kg: tuple[float, float] = (1_000.0, 100_000.0)


@dataclass(frozen=True, kw_only=True)
class InspectReport:
    """The inspection of one log (see the module docstring)."""

    path: str
    format: str
    library: str
    profile: str
    compression: str
    chunks: int | None
    messages: int | None
    start_ns: int | None
    end_ns: int | None
    duration_s: float | None
    relative_time: bool
    signal_map: str
    topics: tuple[TopicRow, ...]
    coverage: tuple[CoverageRow, ...]
    #: Required signals (and a grade) the map does not resolve; empty = a drive can be read.
    missing_required: tuple[str, ...]
    notes: tuple[str, ...] = ()
    warnings: tuple[str, ...] = ()
    #: Size of the file(s) [B].
    size_bytes: int | None = None
    #: Attachment and metadata records (MCAP); None = not this format or unknown.
    attachments: int | None = None
    metadata: int | None = None
    #: Uncompressed / stored bytes of the chunks (MCAP); None = unknown.
    compression_ratio: float | None = None
    #: Integrity check: "ok (N CRCs match)", "N damaged (--recover)"; "" = not checked.
    integrity: str = ""

    def to_dict(self) -> dict[str, Any]:
        """Plain dict for JSON: the fields plus ``schema`` and ISO 8601 start/end."""
        out: dict[str, Any] = {"schema": SCHEMA}
        out.update(asdict(self))
        out["start_iso"] = _iso(self.start_ns) if not self.relative_time else None
        out["end_iso"] = _iso(self.end_ns) if not self.relative_time else None
        return out

    def to_json(self) -> str:
        """The report as JSON text (schema ``vahead.inspect/1``)."""
        return json.dumps(self.to_dict(), indent=2)

    def render(self) -> str:
        """Human-readable text: key/value header, topic table, coverage table."""
        ratio = f", ratio {self.compression_ratio:.2f}" if self.compression_ratio else ""
        lines = [
            _kv("file", self.path),
            _kv("size", _size(self.size_bytes)),
            _kv("format", self.format),
            _kv("library", " / ".join(x for x in (self.library, self.profile) if x) or "-"),
            _kv("rows" if self.format == "csv" else "messages", _int(self.messages)),
            _kv("duration", f"{self.duration_s:.3f} s" if self.duration_s is not None else "-"),
            _kv("start", self._time(self.start_ns)),
            _kv("end", self._time(self.end_ns)),
            _kv(
                "compression",
                (self.compression or "-")
                + (f" ({self.chunks} chunks{ratio})" if self.chunks is not None else ""),
            ),
            *(
                [_kv("attachments", _int(self.attachments)), _kv("metadata", _int(self.metadata))]
                if self.attachments is not None or self.metadata is not None
                else []
            ),
            _kv("integrity", self.integrity or "not checked"),
            _kv("signal map", self.signal_map),
            "",
            _listing_title(self.format),
        ]
        table: list[tuple[str, ...]] = [
            ("name", "type", "encoding", "count", "rate", "first [s]", "last [s]")
        ]
        for t in self.topics:
            count = _int(t.count) + (f" (declared {t.declared})" if t.declared is not None else "")
            if t.undecodable:
                count += f" ({t.undecodable} undecodable)"
            table.append(
                (
                    t.name,
                    t.type or "-",
                    t.encoding or "-",
                    count,
                    f"{t.rate_hz:.2f} Hz" if t.rate_hz is not None else "-",
                    _sec(t.first_s),
                    _sec(t.last_s),
                )
            )
        lines += _table(table)
        lines += ["", "signal map coverage:"]
        cover: list[tuple[str, ...]] = [_COVERAGE_HEAD]
        for c in self.coverage:
            cover.append(
                (
                    c.signal,
                    c.required,
                    c.status,
                    str(c.values),
                    _num(c.minimum),
                    _num(c.maximum),
                    f"{c.nan_share:.0%}" if c.nan_share is not None else "-",
                    f"{c.rate_hz:.2f} Hz" if c.rate_hz is not None else "-",
                    c.map or "-",
                    c.source or "-",
                    c.detail,
                )
            )
        lines += _table(cover)
        lines.append("")
        if self.missing_required:
            lines.append("missing for a drive: " + ", ".join(self.missing_required))
        else:
            lines.append("all required signals resolve")
        lines += [f"note: {n}" for n in self.notes]
        lines += [f"warning: {w}" for w in self.warnings]
        return "\n".join(lines)

    def __str__(self) -> str:
        return self.render()

    def _time(self, ns: int | None) -> str:
        if ns is None:
            return "-"
        if self.relative_time:
            return f"t_s = {ns / 1e9:.3f} s (relative time)"
        return f"{_iso(ns)} ({ns // 1_000_000_000}.{ns % 1_000_000_000:09d})"


def inspect_log(
    path: str | Path,
    signal_map: str | Path | None = None,
    *,
    recover: bool = False,
    progress: bool = False,
    dbc: Sequence[str | Path] = (),
    check: bool = True,
) -> InspectReport:
    """Inspect one log: header, topics, and the coverage of the signal map.

    For a CAN log the "topics" are its identifiers per bus: count, rate, first/last time,
    PGN and source address of 29-bit ids, the DBC message each decodes as (and how many of
    its frames are too short to decode), and the reassembled multi-packet messages (``TP``).

    Parameters
    ----------
    path
        An MCAP file, ROS 1 bag, ROS 2 bag (folder, ``metadata.yaml`` or ``.db3``), a folder
        of split parts, a CSV file, or a CAN log (MDF 4, BLF, ASC, candump).
    signal_map
        A signal-map TOML file; None = the built-in map.
    recover
        Show the intact part of a truncated MCAP or CAN log instead of failing.
    progress
        Show a progress bar on stderr when it is a terminal.
    dbc
        CAN databases for a CAN log, before vahead's J1939 DBC.
    check
        Verify an MCAP file's integrity first (every chunk, attachment, data section and
        summary CRC); damage raises naming its byte offset (a warning with ``recover``).

    Returns
    -------
    InspectReport
        The report.

    Raises
    ------
    VaheadError
        On bad input (the same errors as :func:`~vahead_cli.readers.read_drive`), but map
        problems are reported in the coverage, not raised.
    """
    smap = load_signal_map(signal_map)
    merged = read_signals(
        [path], smap, recover=recover, progress=progress, scan_all=True, dbc=dbc, check=check
    )
    return _report(str(path), merged, smap)


def _report(
    path: str, merged: MergedRead, smap: SignalMap, ranges: PlausibleRanges | None = None
) -> InspectReport:
    inventories = [f.inventory for f in merged.files]
    first = inventories[0]
    origin = merged.origin_ns if not merged.relative_time else 0
    topics = _topic_rows(merged.files, origin or 0)
    counts = [t.count for t in topics if not _transported(t.name, merged)]
    messages = None if any(c is None for c in counts) else sum(c for c in counts if c is not None)
    if merged.relative_time:
        rows = [i.rows for i in inventories]
        messages = None if any(r is None for r in rows) else sum(r or 0 for r in rows)
    starts = [i.start_ns for i in inventories if i.start_ns is not None]
    ends = [i.end_ns for i in inventories if i.end_ns is not None]
    start = min(starts) if starts else None
    end = max(ends) if ends else None
    coverage = tuple(
        _coverage(name, signal, smap.origin(name)) for name, signal in merged.signals.items()
    )
    checks = range_warnings(coverage, ranges or PlausibleRanges())
    ok = {c.signal for c in coverage if c.status == "ok"}
    missing = [n for n in REQUIRED if n not in ok]
    if not ok & set(GRADE_COLUMNS):
        missing.append(" or ".join(GRADE_COLUMNS))
    return InspectReport(
        path=path,
        format="+".join(dict.fromkeys(i.format for i in inventories)),
        library=first.library,
        profile=first.profile,
        compression=", ".join(dict.fromkeys(i.compression for i in inventories if i.compression)),
        chunks=None
        if any(i.chunks is None for i in inventories)
        else sum(i.chunks or 0 for i in inventories),
        messages=messages,
        start_ns=start,
        end_ns=end,
        duration_s=(end - start) / 1e9 if start is not None and end is not None else None,
        relative_time=merged.relative_time or merged.relative_clock,
        signal_map=smap.source,
        topics=topics,
        coverage=coverage,
        missing_required=tuple(missing),
        notes=tuple(n for i in inventories for n in i.notes),
        warnings=tuple(w for i in inventories for w in i.warnings) + checks,
        size_bytes=_total([i.size_bytes for i in inventories]) or _size_on_disk(path),
        attachments=_total([i.attachments for i in inventories]),
        metadata=_total([i.metadata for i in inventories]),
        compression_ratio=_ratio(inventories),
        integrity="; ".join(dict.fromkeys(i.integrity for i in inventories if i.integrity)),
    )


def _total(values: list[int | None]) -> int | None:
    """Sum, None when any is unknown."""
    return None if not values or any(v is None for v in values) else sum(v or 0 for v in values)


def _ratio(inventories: list[Any]) -> float | None:
    stored = _total([i.stored_bytes for i in inventories])
    uncompressed = _total([i.uncompressed_bytes for i in inventories])
    return uncompressed / stored if stored and uncompressed else None


def _size_on_disk(path: str) -> int | None:
    """Bytes of a file, or of every file below a folder (a ROS 2 bag); None if unreadable."""
    where = Path(path)
    try:
        if where.is_dir():
            return sum(p.stat().st_size for p in where.rglob("*") if p.is_file())
        return where.stat().st_size
    except OSError:
        return None


def range_warnings(coverage: Sequence[CoverageRow], ranges: PlausibleRanges) -> tuple[str, ...]:
    """Warnings for mapped canonical signals whose values are implausible (see
    :class:`PlausibleRanges`); each names the signal, its range and its source."""
    out = []
    for c in coverage:
        if c.minimum is None or c.maximum is None:
            continue
        lo, hi = c.minimum, c.maximum
        problem = ""
        kind = COLUMN_BY_NAME[c.signal].kind
        if (
            c.signal == "ego_speed_mps"
            and not ranges.speed_mps[0] <= lo <= hi <= ranges.speed_mps[1]
        ):
            problem = f"outside {ranges.speed_mps[0]:g}..{ranges.speed_mps[1]:g} m/s" + (
                " (km/h? scale = 0.2777778)" if hi > ranges.speed_mps[1] else ""
            )
        elif c.signal in GRADE_COLUMNS and max(abs(lo), abs(hi)) > ranges.grade_pct:
            problem = f"beyond ±{ranges.grade_pct:g} %"
        elif c.signal == "ego_mass_kg" and not ranges.mass_kg[0] <= lo <= hi <= ranges.mass_kg[1]:
            problem = f"outside {ranges.mass_kg[0] / 1e3:g}..{ranges.mass_kg[1] / 1e3:g} t"
        elif kind == "flag" and not c.flag_like:
            problem = "a 0/1 flag with other values (an amount or a state enum? map the flag)"
        if problem:
            out.append(f"{c.signal} ({c.source}): values {lo:g}..{hi:g}, {problem}")
    return tuple(out)


def _topic_rows(files: list[Any], origin_ns: int) -> tuple[TopicRow, ...]:
    merged: dict[str, TopicInfo] = {}
    for f in files:
        for name, info in f.inventory.topics.items():
            have = merged.get(name)
            if have is None:
                merged[name] = TopicInfo(**asdict(info))
                continue
            have.count = (
                None if have.count is None or info.count is None else have.count + info.count
            )
            if info.declared is not None or have.declared is not None:
                have.declared = (have.declared or 0) + (info.declared or 0)
            have.undecodable += info.undecodable
            for attr, pick in (("first_ns", min), ("last_ns", max)):
                a, b = getattr(have, attr), getattr(info, attr)
                setattr(have, attr, b if a is None else a if b is None else pick(a, b))
    rows = []
    for name in sorted(merged):
        t = merged[name]
        first_s = (t.first_ns - origin_ns) / 1e9 if t.first_ns is not None else None
        last_s = (t.last_ns - origin_ns) / 1e9 if t.last_ns is not None else None
        rate = None
        if (
            t.count
            and t.count > 1
            and first_s is not None
            and last_s is not None
            and last_s > first_s
        ):
            rate = (t.count - 1) / (last_s - first_s)
        rows.append(
            TopicRow(
                name=name,
                type=t.msgtype,
                encoding=t.encoding,
                count=t.count,
                rate_hz=rate,
                first_s=first_s,
                last_s=last_s,
                declared=t.declared,
                undecodable=t.undecodable,
            )
        )
    return tuple(rows)


def _coverage(name: str, signal: MergedSignal, origin: str) -> CoverageRow:
    column = COLUMN_BY_NAME[name]
    source = signal.source
    mask = signal.valid()
    values = int(mask.sum())
    samples = len(signal.values)
    nan_share = 1.0 - values / samples if samples else None
    if values:
        times = signal.t_s[mask]
        minimum = maximum = rate = None
        flag_like = True
        if name not in STRING_COLUMNS:
            kept = np.asarray(signal.values, dtype=np.float64)[mask]
            minimum, maximum = float(kept.min()), float(kept.max())
            flag_like = bool(np.isin(kept, (0.0, 1.0)).all())
        span = float(times[-1] - times[0])
        if values > 1 and span > 0:
            rate = (values - 1) / span
        return CoverageRow(
            signal=name,
            required=column.required,
            source=source,
            status="ok",
            samples=samples,
            values=values,
            first_s=float(times[0]),
            last_s=float(times[-1]),
            map=origin,
            minimum=minimum,
            maximum=maximum,
            nan_share=nan_share,
            rate_hz=rate,
            flag_like=flag_like,
        )
    if signal.undecodable and not signal.messages:
        status = "undecodable"
    elif samples:
        status = "all-nan"
    else:
        status = "missing"
    return CoverageRow(
        signal=name,
        required=column.required,
        source=source,
        status=status,
        samples=samples,
        values=0,
        detail=why_empty(signal),
        map=origin,
        nan_share=nan_share,
    )


def _transported(name: str, merged: MergedRead) -> bool:
    """A CAN log's reassembled multi-packet row (its frames are counted as TP.DT already)."""
    return name.endswith(" TP") and any(f.kind == "can" for f in merged.files)


def _listing_title(fmt: str) -> str:
    if fmt == "csv":
        return "columns:"
    kinds = set(fmt.split("+"))
    if kinds <= {"mdf", "blf", "asc", "candump"}:
        return "CAN identifiers (per bus; TP = reassembled multi-packet):"
    return "topics:"


def _iso(ns: int | None) -> str | None:
    if ns is None:
        return None
    seconds, rest = divmod(ns, 1_000_000_000)
    stamp = datetime.fromtimestamp(seconds, tz=timezone.utc).strftime("%Y-%m-%dT%H:%M:%S")
    return f"{stamp}.{rest:09d}Z"


def _kv(key: str, value: str | None) -> str:
    return f"{key + ':':<13}{value if value is not None else '-'}"


def _int(value: int | None) -> str:
    return "-" if value is None else str(value)


def _num(value: float | None) -> str:
    return "-" if value is None else f"{value:.4g}"


def _size(value: int | None) -> str:
    if value is None:
        return "-"
    for unit, factor in (("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if value >= factor:
            return f"{value / factor:.1f} {unit} ({value} B)"
    return f"{value} B"


def _sec(value: float | None) -> str:
    return "-" if value is None else f"{value:.3f}"


def _table(rows: list[tuple[str, ...]]) -> list[str]:
    if len(rows) == 1:
        return ["  (none)"]
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    return [
        "  " + "  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)).rstrip() for r in rows
    ]
