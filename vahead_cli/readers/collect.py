"""Turning decoded messages into samples of canonical signals, one file at a time.

Format modules (``mcap``, ``rosbag``) iterate their files and hand every decoded message of a
mapped topic to :meth:`FileCollector.add`; the collector follows each mapped field path, picks
the time (log time or ``header.stamp``), converts the value (number or text, then
``value*scale + offset``) and appends it to compact arrays, so memory grows with the mapped
signals, not with the file. The format modules also fill a :class:`FileInventory` (topics,
types, counts, times) that ``inspect`` prints and the map checks use.

A strict collector (a user's signal map) raises :class:`SignalMapError` at the first message
that shows the map is wrong: a field that does not exist (listing the fields that do), text
where a number is expected, a path that ends at a nested message. A lenient collector (the
built-in map, ``inspect``) records the reason on the signal instead and stops collecting it.
"""

from __future__ import annotations

import math
from array import array
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, Final

import numpy as np
import numpy.typing as npt

from vahead_cli.errors import SignalMapError
from vahead_cli.frame.schema import STRING_COLUMNS
from vahead_cli.readers.fieldpath import (
    LOOKUP_ERRORS,
    FieldPath,
    compile_getter,
    field_names,
    is_scalar,
    resolve,
)
from vahead_cli.readers.signalmap import SignalMap, SignalSpec, TimeSource


@dataclass(kw_only=True)
class TopicInfo:
    """One topic of a log: type, encoding, message count and first/last log time."""

    name: str
    msgtype: str = ""
    encoding: str = ""
    #: Messages on the topic; None when unknown without a scan.
    count: int | None = None
    first_ns: int | None = None
    last_ns: int | None = None
    #: Count the file's own metadata declares, when it differs from ``count``.
    declared: int | None = None
    #: Messages that could not be decoded (only counted for mapped topics).
    undecodable: int = 0

    def see(self, log_ns: int) -> None:
        """Count one message at log time ``log_ns`` [ns]."""
        self.count = (self.count or 0) + 1
        if self.first_ns is None or log_ns < self.first_ns:
            self.first_ns = log_ns
        if self.last_ns is None or log_ns > self.last_ns:
            self.last_ns = log_ns


@dataclass(kw_only=True)
class FileInventory:
    """What a file holds, as far as the reader learned it."""

    path: str
    format: str
    #: Writer library / profile / storage, for ``inspect``.
    library: str = ""
    profile: str = ""
    compression: str = ""
    chunks: int | None = None
    #: Absolute log time of the first and last message [ns since the epoch]; None = unknown.
    start_ns: int | None = None
    end_ns: int | None = None
    topics: dict[str, TopicInfo] = field(default_factory=dict)
    undecodable: int = 0
    #: Informational notes (``inspect`` prints them).
    notes: list[str] = field(default_factory=list)
    #: Things the user must know about the data read (go into ``FrameMeta.warnings``).
    warnings: list[str] = field(default_factory=list)
    #: Times are relative (CSV ``t_s``), not absolute log time.
    relative_time: bool = False
    #: Rows of a CSV file.
    rows: int | None = None
    #: Size of the file(s) [B]; None = not measured.
    size_bytes: int | None = None
    #: Attachment and metadata records (MCAP); None = unknown or not in this format.
    attachments: int | None = None
    metadata: int | None = None
    #: Bytes of the chunks as stored and uncompressed [B] (MCAP; compression ratio).
    stored_bytes: int | None = None
    uncompressed_bytes: int | None = None
    #: Result of the integrity check ("ok (12 CRCs match)"); "" = not checked.
    integrity: str = ""
    #: A CSV whose time column holds epoch time: its first sample [ns since the epoch]
    #: (its times are then counted from that sample).
    epoch_ns: int | None = None

    def count_undecodable(self, topic: str) -> None:
        """Count one message of ``topic`` that could not be decoded."""
        self.undecodable += 1
        self.topic(topic).undecodable += 1

    def topic(self, name: str, msgtype: str = "", encoding: str = "") -> TopicInfo:
        """The TopicInfo of ``name``, created on first use."""
        info = self.topics.get(name)
        if info is None:
            info = TopicInfo(name=name, msgtype=msgtype, encoding=encoding)
            self.topics[name] = info
        return info

    @property
    def message_count(self) -> int | None:
        """Messages in the file; None when some topic's count is unknown."""
        counts = [t.count for t in self.topics.values()]
        if any(c is None for c in counts):
            return None
        return sum(c for c in counts if c is not None)


#: One signal's samples: (log time [ns], sample time [ns], values: float64 or object).
SampleArrays = tuple[
    npt.NDArray[np.int64],
    npt.NDArray[np.int64],
    npt.NDArray[np.float64] | npt.NDArray[np.object_],
]
#: Header stamp of a message that has none (a sample without a time: dropped).
_NO_STAMP: Final = np.iinfo(np.int64).min


@dataclass(kw_only=True)
class _TopicRows:
    """Per mapped topic: the log time (and header stamp) of every message taken."""

    log_ns: array[int] = field(default_factory=lambda: array("q"))
    header_ns: array[int] = field(default_factory=lambda: array("q"))
    needs_header: bool = False


@dataclass(kw_only=True)
class SignalSamples:
    """Samples of one canonical signal collected from one file.

    While collecting, ``numbers``/``texts`` hold one raw value per message of the topic (the
    topic's times are kept once, in ``_TopicRows``); :meth:`arrays` turns them into time
    stamps and converted values.
    """

    spec: SignalSpec
    time: TimeSource
    rows: _TopicRows
    is_text: bool
    #: Raw numbers (float signals), one per message; scale/offset applied in :meth:`arrays`.
    numbers: array[float] = field(default_factory=lambda: array("d"))
    #: Raw text values (target_id, target_class); None = no sample, "" = none.
    texts: list[Any] = field(default_factory=list)
    #: Why the signal yields nothing (lenient mode), or None.
    problem: str | None = None
    #: Values that could not be converted (text in a number field, ...), left as NaN.
    invalid: int = 0
    #: Messages without the field (after earlier ones had it), left without a sample.
    missing: int = 0
    #: The field path resolved at least once (so a later miss is a message without it).
    validated: bool = False
    #: Fast getter compiled on the first message the path resolved on.
    getter: Callable[[Any], Any] | None = None

    @property
    def messages(self) -> int:
        """Messages of the topic that reached this signal."""
        return len(self.texts) if self.is_text else len(self.numbers)

    def arrays(self) -> SampleArrays:
        """(log time [ns], sample time [ns], values) of the samples, in message order.

        Sample time is the log time or the header stamp (``time``); messages without a
        stamp are dropped. Values are float64 (``raw*scale + offset``, NaN = no sample) or
        object (text; None = no sample).
        """
        n = self.messages
        log = np.frombuffer(self.rows.log_ns, dtype=np.int64)[:n].copy() if n else _NO_TIMES
        if self.time == "header":
            stamps = np.frombuffer(self.rows.header_ns, dtype=np.int64)[:n] if n else _NO_TIMES
        else:
            stamps = log
        values: npt.NDArray[np.float64] | npt.NDArray[np.object_]
        if self.is_text:
            text = np.empty(n, dtype=object)
            text[:] = [v if type(v) is str else _to_text(v) for v in self.texts]
            values = text
        else:
            raw = np.frombuffer(self.numbers, dtype=np.float64) if n else np.zeros(0)
            values = raw * self.spec.scale + self.spec.offset
        keep = stamps != _NO_STAMP
        if not keep.all():
            return log[keep], stamps[keep].copy(), values[keep]
        return log, stamps.copy(), values


_NO_TIMES: Final = np.zeros(0, dtype=np.int64)


class FileCollector:
    """Collects the samples of every mapped signal from the messages of one file.

    Parameters
    ----------
    signal_map
        The map; only its signals with a topic and field are collected here.
    where
        The file, for messages.
    strict
        Raise :class:`SignalMapError` on map mistakes (user map) instead of recording them.
    check_topics
        Check the map's topics as soon as a format reader knows the file's topics (a
        single-file read); see :meth:`topics_known`.
    """

    def __init__(
        self, signal_map: SignalMap, where: str, *, strict: bool, check_topics: bool = False
    ) -> None:
        self.where = where
        self.strict = strict
        self.check_topics_early = check_topics
        self.signal_map = signal_map
        self.samples: dict[str, SignalSamples] = {}
        self._rows: dict[str, _TopicRows] = {}
        self._active: dict[str, list[SignalSamples]] = {}
        self._build()

    def _build(self) -> None:
        self.samples.clear()
        self._rows.clear()
        self._active.clear()
        for spec in self.signal_map.signals.values():
            if spec.topic is None or spec.field is None:
                continue
            rows = self._rows.setdefault(spec.topic, _TopicRows())
            time = self.signal_map.time_of(spec)
            rows.needs_header = rows.needs_header or time == "header"
            samples = SignalSamples(
                spec=spec, time=time, rows=rows, is_text=spec.name in STRING_COLUMNS
            )
            self.samples[spec.name] = samples
            self._active.setdefault(spec.topic, []).append(samples)

    def reset(self) -> None:
        """Forget every sample and problem collected so far (to read the file again)."""
        self._build()

    @property
    def topics(self) -> tuple[str, ...]:
        """Topics with at least one mapped signal still being collected."""
        return tuple(t for t, group in self._active.items() if group)

    def wants(self, topic: str) -> bool:
        """True when messages of ``topic`` should be decoded."""
        return bool(self._active.get(topic))

    def add(self, topic: str, log_ns: int, message: Any, msgtype: str) -> None:
        """Take one decoded message of a mapped topic.

        Parameters
        ----------
        topic
            Its topic.
        log_ns
            Its log time [ns].
        message
            The decoded message.
        msgtype
            Its type name, for messages.
        """
        group = self._active.get(topic)
        if not group:
            return
        rows = self._rows[topic]
        if rows.needs_header:
            stamp = header_stamp_ns(message)
            if stamp is None:
                for samples in [s for s in group if s.time == "header" and not s.validated]:
                    self._fail(
                        samples,
                        f'time = "header" but {topic} ({msgtype}) has no header.stamp '
                        f'(fields: {_fields_text(message)}); use time = "log"',
                    )
                group = self._active[topic]
                if not group:
                    return
            rows.header_ns.append(_NO_STAMP if stamp is None else stamp)
        rows.log_ns.append(log_ns)
        for samples in group:
            getter = samples.getter
            if getter is not None:
                try:
                    if samples.is_text:
                        samples.texts.append(getter(message))
                    else:
                        samples.numbers.append(getter(message))
                    continue
                except LOOKUP_ERRORS:  # also TypeError: a value array("d") cannot hold
                    pass
            self._take_checked(samples, topic, msgtype, message)
        if len(group) != len(self._active[topic]):
            self._trim(topic)

    def fields_of(self, topic: str) -> list[tuple[FieldPath, bool]]:
        """The field paths still collected from ``topic``, each with whether it is text."""
        out = []
        for samples in self._active.get(topic, []):
            assert samples.spec.field is not None
            out.append((samples.spec.field, samples.is_text))
        return out

    def needs_header(self, topic: str) -> bool:
        """Whether a signal of ``topic`` takes its time from ``header.stamp``."""
        rows = self._rows.get(topic)
        return rows is not None and rows.needs_header and bool(self._active.get(topic))

    def add_columns(
        self,
        topic: str,
        log_ns: npt.NDArray[np.int64],
        values: Mapping[str, npt.NDArray[Any]],
        header_ns: npt.NDArray[np.int64] | None = None,
    ) -> None:
        """Take a batch of messages of ``topic`` decoded column-wise (the fast CDR path).

        The same as :meth:`add` for each message, for a batch whose every mapped path
        resolved to a value of the right kind (the fast path checks that on the schema).

        Parameters
        ----------
        topic
            The topic.
        log_ns
            Log time of each message [ns].
        values
            Per field path text of the topic's active signals: float64 values, or str
            objects for text signals, one per message.
        header_ns
            ``header.stamp`` of each message [ns]; required when :meth:`needs_header`.
        """
        group = self._active.get(topic)
        if not group:
            return
        rows = self._rows[topic]
        if rows.needs_header:
            if header_ns is None:
                raise ValueError(f"{topic}: a header stamp is needed for the batch")
            rows.header_ns.frombytes(np.ascontiguousarray(header_ns, dtype=np.int64).tobytes())
        rows.log_ns.frombytes(np.ascontiguousarray(log_ns, dtype=np.int64).tobytes())
        for samples in group:
            assert samples.spec.field is not None
            column = values[samples.spec.field.text]
            if samples.is_text:
                samples.texts.extend(column.tolist())
            else:
                samples.numbers.frombytes(np.ascontiguousarray(column, dtype=np.float64).tobytes())
            if len(column):
                samples.validated = True

    def _take_checked(self, samples: SignalSamples, topic: str, msgtype: str, message: Any) -> None:
        """The careful path: resolve step by step, explain map mistakes, compile a getter.

        Appends exactly one value (or disables the signal), so the signal's values stay one
        per message of the topic.
        """
        spec = samples.spec
        assert spec.field is not None
        found = resolve(message, spec.field)
        value: Any = None
        if found.status == "ok":
            value = found.value
            if not is_scalar(value):
                self._fail(
                    samples,
                    f"{topic}: field {spec.field.text!r} of {msgtype} is a "
                    f"{_kind(value)}, not a value; choose one of its fields: "
                    f"{_fields_text(value)}",
                )
                return
        elif found.status == "no-field":
            if samples.validated:
                samples.missing += 1
            else:
                level = spec.field.describe(found.depth)
                missing = spec.field.steps[found.depth]
                inside = f" in {level}" if level else ""
                self._fail(
                    samples,
                    f"{topic}: no field {missing!r}{inside} of {msgtype} for {spec.name} "
                    f"(field = {spec.field.text!r}); fields there: "
                    f"{', '.join(found.fields) or 'none'}",
                )
                return
        if samples.is_text:
            samples.texts.append(_to_text(value))
        else:
            number = _to_number(value)
            if number is None:
                if not samples.validated:
                    self._fail(
                        samples,
                        f"{topic}: field {spec.field.text!r} of {msgtype} holds text "
                        f"({value!r}), but {spec.name} needs a number",
                    )
                    return
                samples.invalid += 1
                number = math.nan
            samples.numbers.append(number)
        if found.status == "ok":
            samples.validated = True
            if samples.getter is None:
                samples.getter = compile_getter(spec.field, message)

    def skipped(self) -> list[str]:
        """Warnings on the values left out of messages that decoded, one per topic and field.

        A value that is not a number where a number is expected, and a field missing from a
        message (once earlier messages had it), leave that message without a sample of the
        signal; the read goes on, and these warnings say how many messages it concerns.
        """
        out: dict[tuple[str, str], str] = {}
        for samples in self.samples.values():
            topic, path = samples.spec.topic, samples.spec.field
            assert topic is not None and path is not None
            for count, what in (
                (samples.invalid, f"a non-numeric {path.text!r}"),
                (samples.missing, f"no field {path.text!r}"),
            ):
                if count:
                    out.setdefault(
                        (topic, what),
                        f"{self.where}: {topic}: {count} of {samples.messages} messages have "
                        f"{what} — skipped",
                    )
        return list(out.values())

    def _fail(self, samples: SignalSamples, reason: str) -> None:
        if self.strict and self.signal_map.is_user(samples.spec.name):
            raise SignalMapError(f"{self.where}: {reason}")
        samples.problem = reason
        samples.numbers = array("d")
        samples.texts = []
        samples.getter = None
        topic = samples.spec.topic
        assert topic is not None
        self._active[topic] = [s for s in self._active[topic] if s is not samples]

    def _trim(self, topic: str) -> None:
        """Drop the log times of a topic none of whose signals is still collected."""
        if not self._active[topic]:
            rows = self._rows[topic]
            rows.log_ns, rows.header_ns = array("q"), array("q")

    def topics_known(self, present: Mapping[str, TopicInfo]) -> None:
        """Called by a format reader that knows the file's topics before reading messages.

        A strict collector for a single-file read raises :class:`SignalMapError` at once
        when the map names a topic the file lacks, instead of after reading the file.
        """
        if self.strict and self.check_topics_early:
            check_topics(self.signal_map, present, self.where)


def check_topics(signal_map: SignalMap, present: Mapping[str, TopicInfo], where: str) -> None:
    """Raise :class:`SignalMapError` when a strict map names a topic the log lacks.

    Parameters
    ----------
    signal_map
        The map (only the signals of the user's map are checked: the built-in entries'
        topics may simply be absent).
    present
        The topics of the log(s).
    where
        The file(s), for the message.
    """
    for spec in signal_map.user_signals():
        if spec.topic is not None and spec.topic not in present:
            listing = ", ".join(sorted(present)) or "none"
            raise SignalMapError(
                f"{where}: topic {spec.topic} (signal {spec.name} in {signal_map.source}) "
                f"does not exist; topics in the log: {listing}"
            )


def header_stamp_ns(message: Any) -> int | None:
    """``header.stamp`` of a decoded message [ns]; None when it has none.

    Accepts ROS 2 (``sec``/``nanosec``), ROS 1 (``secs``/``nsecs``, or genpy ``Time``) and
    protobuf/JSON style (``seconds``/``nanos``) stamps.
    """
    header = (
        message.get("header") if isinstance(message, Mapping) else getattr(message, "header", None)
    )
    if header is None:
        return None
    stamp = header.get("stamp") if isinstance(header, Mapping) else getattr(header, "stamp", None)
    if stamp is None:
        return None
    for sec_name, nsec_name in (("sec", "nanosec"), ("secs", "nsecs"), ("seconds", "nanos")):
        if isinstance(stamp, Mapping):
            sec, nsec = stamp.get(sec_name), stamp.get(nsec_name)
        else:
            sec, nsec = getattr(stamp, sec_name, None), getattr(stamp, nsec_name, None)
        if sec is not None and nsec is not None and _is_whole(sec) and _is_whole(nsec):
            return int(sec) * 1_000_000_000 + int(nsec)
    return None


def _is_whole(value: Any) -> bool:
    """An integer, or a float holding one (JSON writers may print 12.0 for 12)."""
    if isinstance(value, bool):
        return False
    if isinstance(value, (int, np.integer)):
        return True
    return isinstance(value, (float, np.floating)) and float(value).is_integer()


def _to_number(value: Any) -> float | None:
    if value is None:
        return math.nan
    if isinstance(value, (bool, int, float, np.bool_, np.integer, np.floating)):
        return float(value)
    return None


def _to_text(value: Any) -> object:
    if value is None:
        return None
    if isinstance(value, str):
        return value
    if isinstance(value, bytes):
        return value.decode("utf-8", errors="replace")
    if isinstance(value, (float, np.floating)):
        if math.isnan(value):
            return None
        return str(int(value)) if float(value).is_integer() else str(value)
    return str(value)


def _kind(value: Any) -> str:
    if isinstance(value, (list, tuple, np.ndarray)):
        return "array"
    return "message"


def _fields_text(value: Any) -> str:
    names = field_names(value)
    return ", ".join(names) if names else "none"
