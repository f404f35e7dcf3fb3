"""From log files to one DriveFrame: detect, read each file, merge, align, validate.

Several paths are one drive from several files (split bags, one file per sensor). They are
merged on absolute log time [ns]: each signal's samples from all files are put in log-time
order, and ``t_s = 0`` is the earliest message time of all files (or an earlier
``header.stamp`` of a mapped signal). A CSV's ``t_s`` is relative time and is taken as it
is; several CSV files are joined in the order of their first time stamps, on their own
``t_s``. CSV and absolute-time logs cannot be merged (there is no common clock).

CAN logs (MDF 4, BLF, ASC, candump; :mod:`vahead_cli.readers.can`) are decoded with the DBC
files given (``dbc``) and vahead's J1939 DBC, and merge with message logs on the same
absolute time. Where a CAN log and a message log both give a signal, the CAN log's samples
are used (the own vehicle's bus is the reference for its own signals) and the other's are
ignored, with a note. A CAN log without a calendar clock can only be read on its own.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from contextvars import ContextVar
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Literal, Protocol, cast

import numpy as np
import numpy.typing as npt

from vahead_cli.errors import InputFileError, MissingSignalError, SignalMapError
from vahead_cli.frame.align import align_signals, default_tolerance_s
from vahead_cli.frame.drive import DriveFrame, FrameMeta, Signal, grade_looks_like_fraction
from vahead_cli.frame.schema import COLUMN_BY_NAME, GRADE_COLUMNS, REQUIRED, STRING_COLUMNS
from vahead_cli.messages import REFERENCE_TOPICS
from vahead_cli.readers.collect import (
    FileCollector,
    FileInventory,
    SampleArrays,
    TopicInfo,
    check_topics,
)
from vahead_cli.readers.csv import CsvSignal, read_csv
from vahead_cli.readers.detect import CAN_FORMATS, DetectedInput, detect_inputs
from vahead_cli.readers.mcap import read_mcap
from vahead_cli.readers.rosbag import read_bag
from vahead_cli.readers.signalmap import SignalMap, SignalSpec, load_signal_map

if TYPE_CHECKING:
    from vahead_cli.readers.can import CanPlan

PathLike = str | Path
FileKind = Literal["message", "csv", "can"]

#: DBC files for reads that do not pass ``dbc`` themselves (:func:`using_dbc`).
_DEFAULT_DBC: ContextVar[tuple[str, ...]] = ContextVar("vahead_default_dbc", default=())


@contextmanager
def using_dbc(paths: Sequence[PathLike]) -> Iterator[None]:
    """Within the block, every read that gets no ``dbc`` of its own uses these DBC files.

    For callers whose job functions do not yet pass ``dbc`` through to :func:`read_drive`
    (``vahead validate`` around ``validate_log``).
    """
    token = _DEFAULT_DBC.set(tuple(str(p) for p in paths))
    try:
        yield
    finally:
        _DEFAULT_DBC.reset(token)


class Samples(Protocol):
    """Samples of one signal from one message or CAN log (``SignalSamples``,
    ``CanSignalSamples``)."""

    @property
    def spec(self) -> SignalSpec:
        """The map entry."""

    @property
    def problem(self) -> str | None:
        """Why it yields nothing, or None."""

    @property
    def messages(self) -> int:
        """Messages (frames) that reached it."""

    def arrays(self) -> SampleArrays:
        """(log time [ns], sample time [ns], values)."""


@dataclass(kw_only=True)
class FileRead:
    """What one input file gave: its inventory and the samples of the mapped signals."""

    source: DetectedInput
    inventory: FileInventory
    messages: dict[str, Samples] = field(default_factory=dict)
    columns: dict[str, CsvSignal] = field(default_factory=dict)
    kind: FileKind = "message"
    #: A CAN log without a calendar clock (times from its own start).
    relative_clock: bool = False


@dataclass(kw_only=True)
class MergedSignal:
    """One canonical signal from all files, before alignment.

    ``t_s`` [s from the log start]; ``problem`` says why it has no samples, if it has none.
    """

    spec: SignalSpec
    t_s: npt.NDArray[np.float64]
    values: npt.NDArray[np.float64] | npt.NDArray[np.object_]
    #: Where it comes from in this kind of log: ``/topic: field`` or ``column name``.
    source: str = ""
    problem: str | None = None
    messages: int = 0
    undecodable: int = 0
    #: Messages whose value is not a number, and messages without the field (message logs).
    invalid: int = 0
    missing: int = 0
    #: Where its samples came from: a message log, a CAN log or CSV.
    kind: FileKind = "message"

    def valid(self) -> npt.NDArray[np.bool_]:
        """Mask of the samples that hold a value."""
        if self.spec.name in STRING_COLUMNS:
            return np.array([v is not None and v == v for v in self.values], dtype=bool)
        return ~np.isnan(np.asarray(self.values, dtype=np.float64))


@dataclass(kw_only=True)
class MergedRead:
    """All files of one drive, merged per signal."""

    files: list[FileRead]
    signals: dict[str, MergedSignal]
    origin_ns: int | None
    relative_time: bool
    topics: dict[str, TopicInfo]
    #: The one input is a CAN log without a calendar clock.
    relative_clock: bool = False


def read_drive(
    paths: Sequence[PathLike] | PathLike,
    *,
    signal_map: PathLike | None = None,
    recover: bool = False,
    progress: bool = False,
    clock_hz: float = 20.0,
    need_truth: bool = False,
    dbc: Sequence[PathLike] = (),
) -> DriveFrame:
    """Read one drive from one or several log files into a validated DriveFrame.

    Parameters
    ----------
    paths
        Log file(s): MCAP, ROS 1 bag, ROS 2 bag (folder, ``metadata.yaml`` or ``.db3``),
        CSV, CAN logs (MDF 4, BLF, ASC, candump); several files are one drive (merge rule:
        module docstring).
    signal_map
        A signal-map TOML file; None = the built-in map (reference topics / canonical columns).
    recover
        Read the intact part of truncated or corrupt MCAP files instead of failing.
    progress
        Show a progress bar on stderr when it is a terminal.
    clock_hz
        Rate of the common clock [Hz].
    need_truth
        Also require the own-vehicle truth columns (``vahead validate``).
    dbc
        CAN databases for CAN logs, consulted in this order before vahead's J1939 DBC.

    Returns
    -------
    DriveFrame
        Aligned on one clock and validated.

    Raises
    ------
    InputFileError, CorruptLogError
        Missing, empty, unknown, damaged or truncated input.
    SignalMapError
        The map is malformed or names a topic, field or column that does not exist.
    MissingSignalError
        A mapped signal yields no samples, or a required signal is absent.
    FrameValidationError
        A signal's time stamps are NaN or go backwards, or values are implausible.
    """
    smap = load_signal_map(signal_map)
    merged = read_signals(paths, smap, recover=recover, progress=progress, dbc=dbc)
    signals = build_signals(merged, smap)
    if not merged.relative_time:
        _check_required(merged, {s.name for s in signals})
    if need_truth:
        _check_truth(merged, {s.name for s in signals})
    meta = _meta(merged, smap, paths)
    # The per-file samples are merged into the signals now; free them before alignment.
    for read in merged.files:
        read.messages = {}
        read.columns = {}
    frame = align_signals(signals, clock_hz=clock_hz, meta=meta)
    warnings = list(meta.warnings)
    for name in GRADE_COLUMNS:
        if frame.has(name) and grade_looks_like_fraction(frame.column(name)):
            warnings.append(
                f"{name} looks like a fraction, not percent; set scale = 100 in the signal map"
            )
    if len(warnings) != len(meta.warnings):
        frame = DriveFrame(data=frame.data, meta=_replace_warnings(frame.meta, warnings))
    return frame.validate(require_truth=need_truth)


def read_signals(
    paths: Sequence[PathLike] | PathLike,
    smap: SignalMap,
    *,
    recover: bool = False,
    progress: bool = False,
    scan_all: bool = False,
    dbc: Sequence[PathLike] = (),
    check: bool = False,
) -> MergedRead:
    """Read every input file through the map and merge each signal across files.

    With a built-in map, or ``scan_all`` (``inspect``), map problems are recorded on the
    signals instead of raised. ``dbc``: CAN databases for CAN logs (see :func:`read_drive`).
    ``check``: verify each MCAP file's CRCs first (:func:`~vahead_cli.readers.mcap.read_mcap`).
    """
    given = [paths] if isinstance(paths, (str, Path)) else list(paths)
    if not given:
        raise InputFileError("no input file given")
    inputs = [d for p in given for d in detect_inputs(p)]
    strict = not smap.builtin and not scan_all
    single = len(inputs) == 1
    plan = _can_plan(smap, inputs, dbc or _DEFAULT_DBC.get(), strict=strict)
    files = [
        _read_file(
            d,
            smap,
            strict=strict,
            single=single,
            recover=recover,
            progress=progress,
            scan_all=scan_all,
            plan=plan,
            check=check,
        )
        for d in inputs
    ]
    clockless = [f.source.given for f in files if f.relative_clock]
    if clockless and len(files) > 1:
        others = ", ".join(f.source.given for f in files if not f.relative_clock) or "the others"
        raise InputFileError(
            f"{', '.join(clockless)}: CAN log without a calendar clock (times count from its "
            f"start); it cannot be merged on time with {others}; read it alone"
        )
    relative = {f.inventory.relative_time for f in files}
    if len(relative) > 1:
        csvs = [f.source.given for f in files if f.inventory.relative_time]
        raise InputFileError(
            f"{', '.join(csvs)}: CSV time t_s is relative and cannot be merged with the absolute "
            "log time of the other files"
        )
    topics = _union_topics(files)
    where = ", ".join(d.given for d in inputs)
    if strict:
        _check_strict(smap, files, topics, where)
    is_relative = relative == {True}
    if is_relative:
        files.sort(key=lambda f: f.inventory.start_ns if f.inventory.start_ns is not None else 0)
        origin = _epoch_origin(files)
        signals = _merge_columns(files, smap, origin)
    else:
        origin = _origin(files)
        signals = _merge_messages(files, smap, origin)
    return MergedRead(
        files=files,
        signals=signals,
        origin_ns=origin,
        relative_time=is_relative,
        topics=topics,
        relative_clock=bool(clockless),
    )


def _can_plan(
    smap: SignalMap, inputs: list[DetectedInput], dbc: Sequence[PathLike], *, strict: bool
) -> CanPlan | None:
    """The CAN decoding plan when a CAN log (or a DBC) is given; None otherwise."""
    if not dbc and not any(d.format in CAN_FORMATS for d in inputs):
        return None
    from vahead_cli.readers.can import load_databases, plan_signals

    return plan_signals(smap, load_databases(list(dbc)), strict=strict)


def build_signals(merged: MergedRead, smap: SignalMap) -> list[Signal]:
    """Signals ready for alignment; strict maps fail on a signal without samples.

    Raises
    ------
    MissingSignalError
        A signal of a user map yields no samples (the message says why).
    """
    where = ", ".join(f.source.given for f in merged.files)
    if smap.builtin and not merged.relative_time:
        reference = {t.topic for t in REFERENCE_TOPICS}
        can_found = any(bool(s.valid().any()) for s in merged.signals.values() if s.kind == "can")
        if not reference & set(merged.topics) and not can_found:
            listing = ", ".join(sorted(merged.topics)[:20]) or "none"
            can = any(f.kind == "can" for f in merged.files)
            expected = f"the reference topics ({', '.join(sorted(reference))})"
            if can:
                from vahead_cli.readers.can import BUILTIN_GROUPS

                groups = ", ".join(f"{g} {p}" for g, p in BUILTIN_GROUPS)
                expected += f" and the J1939 parameter groups of the built-in map ({groups})"
            raise MissingSignalError(
                f"{where}: none of {expected} is in the log (it holds: {listing}); give "
                + ("its DBC with --dbc and " if can else "")
                + "a signal map with --map"
            )
    if merged.relative_time:
        _check_csv_columns(merged, smap, where)
    out: list[Signal] = []
    for name, signal in merged.signals.items():
        mask = signal.valid()
        if not mask.any():
            if smap.is_user(name):
                raise MissingSignalError(
                    f"{where}: signal {name} ({signal.source}) yields no samples: "
                    f"{why_empty(signal)}"
                )
            continue
        spec = signal.spec
        column = COLUMN_BY_NAME[name]
        tolerance = spec.tolerance_s or default_tolerance_s(name, signal.t_s[mask])
        out.append(
            Signal(
                name=name,
                t_s=signal.t_s,
                values=signal.values,
                align=spec.align or column.align,
                tolerance_s=tolerance,
                source=signal.source,
            )
        )
    return out


def _check_csv_columns(merged: MergedRead, smap: SignalMap, where: str) -> None:
    """A CSV that gives no required signal (or no grade): list its columns and what is missing.

    Raises
    ------
    MissingSignalError
        Naming the columns the file has and the canonical signals no column gives, pointing
        at ``--map`` and ``inspect``.
    """
    if not any(f.inventory.rows for f in merged.files):
        return  # a header without rows: the frame check says "no samples"
    have = {n for n, s in merged.signals.items() if bool(s.valid().any())}
    missing = [n for n in REQUIRED if n not in have]
    if not have & set(GRADE_COLUMNS):
        missing.append(" or ".join(GRADE_COLUMNS))
    if not missing:
        return
    columns = sorted({c for f in merged.files for c in f.inventory.topics})
    time_column = smap.csv.time_column
    raise MissingSignalError(
        f"{where}: no column gives {', '.join(missing)} (columns: {time_column}, "
        f"{', '.join(columns) or 'none'}); name them in a signal map "
        '([signals.<name>] column = "...") and pass it with --map; '
        f"vahead inspect {where} --map FILE shows what resolves"
    )


def why_empty(signal: MergedSignal) -> str:
    """Why a merged signal holds no value, in words."""
    if signal.problem:
        return signal.problem
    if signal.undecodable and not signal.messages:
        return f"its {signal.undecodable} messages cannot be decoded"
    if len(signal.values) == 0:
        return "no messages" if signal.spec.topic else "no rows"
    field = signal.spec.field.text if signal.spec.field else ""
    skipped = [
        f"{count} messages have {what}"
        for count, what in (
            (signal.invalid, f"a non-numeric {field!r}"),
            (signal.missing, f"no field {field!r}"),
        )
        if count
    ]
    return f"all {len(signal.values)} values are empty/NaN" + (
        f" ({', '.join(skipped)})" if skipped else ""
    )


def _check_required(merged: MergedRead, present: set[str]) -> None:
    """Say why a required signal is missing when its topic is in the message log but none of
    its messages gives a value (text where a number belongs, the field absent, all empty,
    undecodable); absent topics are left to the frame check, which lists what exists."""
    where = ", ".join(f.source.given for f in merged.files)
    for name in REQUIRED:
        signal = merged.signals.get(name)
        if name in present or signal is None or signal.kind != "message":
            continue
        if signal.spec.topic in merged.topics and (
            signal.problem or signal.messages or signal.undecodable
        ):
            raise MissingSignalError(
                f"{where}: required signal {name} ({signal.source}) yields no samples: "
                f"{why_empty(signal)}"
            )


def _check_truth(merged: MergedRead, present: set[str]) -> None:
    """Say why an own-vehicle truth column is missing when the reader knows (``validate``)."""
    from vahead_cli.frame.schema import VALIDATE_COLUMNS

    where = ", ".join(f.source.given for f in merged.files)
    for name in VALIDATE_COLUMNS:
        signal = merged.signals.get(name)
        if name not in present and signal is not None and signal.problem:
            raise MissingSignalError(
                f"{where}: own-vehicle truth {name} ({signal.source}) missing: {signal.problem}"
            )


def _read_file(
    d: DetectedInput,
    smap: SignalMap,
    *,
    strict: bool,
    single: bool,
    recover: bool,
    progress: bool,
    scan_all: bool,
    plan: CanPlan | None = None,
    check: bool = False,
) -> FileRead:
    if d.format in CAN_FORMATS:
        from vahead_cli.readers.can import read_can_file

        assert plan is not None
        can = read_can_file(
            d.path, d.format, plan, where=d.given, recover=recover, progress=progress
        )
        return FileRead(
            source=d,
            inventory=can.inventory,
            messages=dict(can.samples),
            kind="can",
            relative_clock=can.relative,
        )
    if d.format == "csv":
        inventory, columns = read_csv(
            d.given,
            smap,
            strict=False,
            progress=progress,
            scan_all=scan_all,
            compression=d.compression,
        )
        inventory.relative_time = True
        return FileRead(source=d, inventory=inventory, columns=columns, kind="csv")
    collector = FileCollector(smap, d.given, strict=strict, check_topics=single)
    if d.format == "mcap":
        inventory = read_mcap(
            str(d.path),
            collector,
            recover=recover,
            progress=progress,
            scan_all=scan_all,
            check=check,
        )
        inventory.path = d.given
        profile = inventory.profile or _encodings(inventory)
        inventory.format = f"mcap-{profile}" if profile else "mcap"
    else:
        inventory = read_bag(d.path, d.given, collector, progress=progress, scan_all=scan_all)
    if inventory.undecodable:
        reasons = [n for n in inventory.notes if "undecodable" in n]
        inventory.warnings.append(
            f"{d.given}: {inventory.undecodable} message(s) could not be decoded and were "
            f"skipped" + (f" ({'; '.join(reasons)})" if reasons else "")
        )
    inventory.warnings.extend(collector.skipped())
    samples: dict[str, Samples] = dict(collector.samples)
    return FileRead(source=d, inventory=inventory, messages=samples)


def _encodings(inventory: FileInventory) -> str:
    found = sorted({t.encoding for t in inventory.topics.values() if t.encoding})
    return "+".join(found)


def _union_topics(files: list[FileRead]) -> dict[str, TopicInfo]:
    topics: dict[str, TopicInfo] = {}
    for f in files:
        for name, info in f.inventory.topics.items():
            topics.setdefault(name, info)
    return topics


def _check_strict(
    smap: SignalMap, files: list[FileRead], topics: dict[str, TopicInfo], where: str
) -> None:
    messages = [f for f in files if f.kind == "message"]
    cans = [f for f in files if f.kind == "can"]
    csvs = [f for f in files if f.kind == "csv"]
    if messages:
        message_topics = {n: t for f in messages for n, t in f.inventory.topics.items()}
        check_topics(smap, message_topics, where)
    if messages or cans:
        for spec in smap.user_signals():
            readable = (spec.topic is not None and bool(messages)) or (spec.has_can and bool(cans))
            if readable:
                continue
            if spec.topic is None and not spec.has_can:
                raise SignalMapError(
                    f"{where}: signal {spec.name} in {smap.source} names only a CSV column "
                    f"({spec.column!r}); a message log needs topic and field, a CAN log "
                    "message and signal"
                )
            if spec.has_can:
                raise SignalMapError(
                    f"{where}: signal {spec.name} in {smap.source} names a CAN message "
                    f"({spec.can_source}) but no input is a CAN log"
                )
            raise SignalMapError(
                f"{where}: signal {spec.name} in {smap.source} names a topic ({spec.topic}) "
                "but the only inputs are CAN logs; give message and signal for it"
            )
    if csvs:
        columns = sorted({c for f in csvs for c in f.inventory.topics})
        for spec in smap.user_signals():
            if spec.column is None:
                raise SignalMapError(
                    f"{where}: signal {spec.name} in {smap.source} names no CSV column; "
                    'the input is CSV: give column = "..."'
                )
            if spec.column not in columns:
                raise SignalMapError(
                    f"{where}: column {spec.column!r} (signal {spec.name} in {smap.source}) "
                    f"does not exist; columns: {', '.join(columns)}"
                )


def _origin(files: list[FileRead]) -> int | None:
    candidates = [f.inventory.start_ns for f in files if f.inventory.start_ns is not None]
    for f in files:
        for samples in f.messages.values():
            _, stamps, _ = samples.arrays()
            if stamps.size:
                candidates.append(int(stamps.min()))
    return min(candidates) if candidates else None


def _merge_messages(
    files: list[FileRead], smap: SignalMap, origin: int | None
) -> dict[str, MergedSignal]:
    out: dict[str, MergedSignal] = {}
    base = origin or 0
    shared_times: dict[tuple[int, str, int], npt.NDArray[np.float64]] = {}
    for name, spec in smap.signals.items():
        can_pieces = [f.messages[name] for f in files if f.kind == "can" and name in f.messages]
        msg_files = [f for f in files if f.kind == "message" and name in f.messages]
        use_can = any(_has_values(p) for p in can_pieces)
        if use_can:
            ignored = [f for f in msg_files if _has_values(f.messages[name])]
            for f in ignored:
                f.inventory.notes.append(
                    f"{name}: taken from the CAN log ({_can_source(can_pieces)}); "
                    f"{spec.source} in {f.source.given} not used"
                )
        pieces: list[Samples] = (
            can_pieces if use_can or not msg_files else [f.messages[name] for f in msg_files]
        )
        kind: FileKind = "can" if use_can or (can_pieces and not msg_files) else "message"
        if kind == "can":
            source = _can_source(can_pieces)
        else:
            source = f"{spec.topic}: {spec.field.text}" if spec.topic and spec.field else ""
        if not pieces:
            out[name] = MergedSignal(
                spec=spec,
                source=source,
                t_s=np.zeros(0),
                values=_empty(name),
                problem="the map names no topic for it (a CSV column only)"
                if spec.topic is None
                else None,
            )
            continue
        t_s, values = _in_log_order(pieces, base, shared_times)
        problems = [p.problem for p in pieces if p.problem]
        if kind == "can":
            undecodable = sum(int(getattr(p, "undecodable", 0)) for p in pieces)
            present = True
        else:
            undecodable = sum(
                f.inventory.topics[spec.topic].undecodable
                for f in msg_files
                if spec.topic and spec.topic in f.inventory.topics
            )
            present = spec.topic is not None and any(
                spec.topic in f.inventory.topics for f in files if f.kind == "message"
            )
        problem = None
        if problems and len(values) == 0:
            problem = problems[0]
        elif not present:
            problem = f"topic {spec.topic} not in the log"
        out[name] = MergedSignal(
            spec=spec,
            source=source,
            t_s=t_s,
            values=values,
            problem=problem,
            messages=sum(p.messages for p in pieces),
            undecodable=undecodable,
            invalid=sum(int(getattr(p, "invalid", 0)) for p in pieces),
            missing=sum(int(getattr(p, "missing", 0)) for p in pieces),
            kind=kind,
        )
    return out


def _in_log_order(
    pieces: list[Samples],
    base: int,
    shared_times: dict[tuple[int, str, int], npt.NDArray[np.float64]],
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64] | npt.NDArray[np.object_]]:
    """A signal's sample times [s from ``base``] and values from all pieces, in log-time order.

    One piece already in log-time order (one MCAP or bag) needs no sort, and the signals of
    one topic then share one time array (``shared_times``): a 10 h drive has millions of
    samples per topic.
    """
    parts = [p.arrays() for p in pieces]
    if len(parts) == 1:
        order, times, values = parts[0]
        if order.size < 2 or bool(np.all(order[1:] >= order[:-1])):
            rows = getattr(pieces[0], "rows", None)
            key = (id(rows), str(getattr(pieces[0], "time", "")), int(times.size))
            t_s = shared_times.get(key) if rows is not None else None
            if t_s is None:
                t_s = (times - base).astype(np.float64) / 1e9
                if rows is not None:
                    shared_times[key] = t_s
            return t_s, values
    order = np.concatenate([a[0] for a in parts])
    times = np.concatenate([a[1] for a in parts])
    values = _joined([a[2] for a in parts])
    sort = np.argsort(order, kind="stable")
    return (times[sort] - base).astype(np.float64) / 1e9, values[sort]


def _joined(
    parts: Sequence[npt.NDArray[np.float64] | npt.NDArray[np.object_]],
) -> npt.NDArray[np.float64] | npt.NDArray[np.object_]:
    """Value arrays of one signal joined (float64 numbers or object text, as they are)."""
    return cast("npt.NDArray[np.float64] | npt.NDArray[np.object_]", np.concatenate(parts))


def _has_values(piece: Samples) -> bool:
    values = piece.arrays()[2]
    if values.dtype == object:
        return any(v is not None and v == v for v in values)
    return bool(np.isfinite(np.asarray(values, dtype=np.float64)).any())


def _can_source(pieces: Sequence[Samples]) -> str:
    return next((str(getattr(p, "source", "")) for p in pieces if getattr(p, "source", "")), "")


def _epoch_origin(files: list[FileRead]) -> int | None:
    """The first sample of CSV files whose time columns hold epoch time [ns], when all do;
    their files are then put in time order and their times counted from it."""
    epochs = [f.inventory.epoch_ns for f in files]
    if not epochs or any(e is None for e in epochs):
        return None
    files.sort(key=lambda f: f.inventory.epoch_ns or 0)
    return min(e for e in epochs if e is not None)


def _merge_columns(
    files: list[FileRead], smap: SignalMap, origin_ns: int | None = None
) -> dict[str, MergedSignal]:
    """Each signal from the CSV files, in file order; with ``origin_ns`` (epoch time) each
    file's times are shifted by its own first sample's offset from it."""
    out: dict[str, MergedSignal] = {}
    if origin_ns is not None:
        for f in files:
            shift_s = ((f.inventory.epoch_ns or origin_ns) - origin_ns) / 1e9
            if shift_s:
                for column in f.columns.values():
                    column.t_s = column.t_s + shift_s
    for name, spec in smap.signals.items():
        pieces = [f.columns[name] for f in files if name in f.columns]
        ok = [p for p in pieces if p.problem is None]
        source = f"column {spec.column}" if spec.column else ""
        if not ok:
            problem = pieces[0].problem if pieces else "not mapped"
            out[name] = MergedSignal(
                spec=spec, source=source, t_s=np.zeros(0), values=_empty(name), problem=problem
            )
            continue
        # One file: its arrays as they are (a copy would double the peak of a long drive).
        one = len(ok) == 1
        out[name] = MergedSignal(
            spec=spec,
            source=source,
            t_s=ok[0].t_s if one else np.concatenate([p.t_s for p in ok]),
            values=ok[0].values if one else _joined([p.values for p in ok]),
            messages=sum(len(p.t_s) for p in ok),
            kind="csv",
        )
    return out


def _empty(name: str) -> npt.NDArray[np.float64] | npt.NDArray[np.object_]:
    return np.zeros(0, dtype=object) if name in STRING_COLUMNS else np.zeros(0)


def _meta(merged: MergedRead, smap: SignalMap, paths: Sequence[PathLike] | PathLike) -> FrameMeta:
    given = [paths] if isinstance(paths, (str, Path)) else list(paths)
    formats = list(dict.fromkeys(f.inventory.format for f in merged.files))
    warnings = [w for f in merged.files for w in f.inventory.warnings]
    for name, signal in merged.signals.items():
        if not smap.is_user(name):
            topic_there = signal.spec.topic is not None and signal.spec.topic in merged.topics
            derived = signal.kind == "can" and "cannot be turned" in (signal.problem or "")
            if (
                signal.problem
                and (topic_there or derived)
                and "not in the log" not in signal.problem
            ):
                warnings.append(f"{name} absent: {signal.problem}")
    sources = {name: s.source for name, s in merged.signals.items() if bool(s.valid().any())}
    return FrameMeta(
        source=tuple(str(p) for p in given),
        start_time_ns=None if merged.relative_clock else merged.origin_ns,
        signal_map=smap.source,
        format="+".join(formats),
        undecodable_messages=sum(f.inventory.undecodable for f in merged.files),
        warnings=tuple(warnings),
        signal_sources=sources,
    )


def _replace_warnings(meta: FrameMeta, warnings: list[str]) -> FrameMeta:
    from dataclasses import replace

    return replace(meta, warnings=tuple(warnings))
