"""Decoding the frames of one CAN log into the samples of canonical signals.

:class:`CanCollector` takes the :class:`~.frames.FrameChunk` objects of one file: it counts
every identifier (for ``inspect``), feeds J1939 transport frames to the reassembler, picks
the frames of every mapped parameter (:mod:`.plan`) and decodes only those signals, keeping
one (time, value) series per parameter and source address. :meth:`CanCollector.samples` then
applies each target's rule (linear, percent of the reference torque, any brake active).

Several source addresses sending one parameter group: the series with the most frames is
used (``source_address`` in a signal map picks another) and a note names the others.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Final

import numpy as np

from vahead_cli.arrays import FloatArray, IntArray, ObjectArray
from vahead_cli.frame.align import default_tolerance_s
from vahead_cli.frame.schema import STRING_COLUMNS
from vahead_cli.readers.can.dbc import MessageRef, decode_signal, needed_bytes
from vahead_cli.readers.can.frames import FrameChunk, SourceInfo, chunk_from_lists
from vahead_cli.readers.can.j1939 import PGN_TP_CM, PGN_TP_DT, TransportReassembler, pgn_of, pgns_of
from vahead_cli.readers.can.plan import CanPlan, Parameter, Target
from vahead_cli.readers.collect import FileInventory, SampleArrays, TopicInfo
from vahead_cli.readers.signalmap import SignalSpec

#: Source-address key of 11-bit frames (they have none).
_NO_ADDRESS: Final = -1
#: At most this many identifiers are listed in a "not in the log" message.
_LISTED_IDS: Final = 12
#: Names of the J1939-21 transport groups, shown by ``inspect``.
_TRANSPORT_NAMES: Final = {
    PGN_TP_CM: "TP.CM (J1939 transport)",
    PGN_TP_DT: "TP.DT (J1939 transport)",
}


@dataclass(kw_only=True)
class CanSignalSamples:
    """Samples of one canonical signal from one CAN log (the read layer's sample source)."""

    spec: SignalSpec
    #: Where it comes from: ``CCVS1.WheelBasedVehicleSpeed / 3.6``.
    source: str
    t_ns: IntArray
    values: FloatArray | ObjectArray
    problem: str | None = None
    #: Frames its values come from.
    frames: int = 0
    #: Frames of its messages too short to decode.
    undecodable: int = 0

    @property
    def messages(self) -> int:
        """Frames that reached this signal."""
        return self.frames

    def arrays(self) -> SampleArrays:
        """(log time [ns], sample time [ns], values); CAN frames have one time."""
        return self.t_ns, self.t_ns.copy(), self.values


@dataclass(kw_only=True)
class _IdStats:
    bus: int
    can_id: int
    extended: bool
    transported: bool
    ref: MessageRef | None
    count: int = 0
    first_ns: int = 0
    last_ns: int = 0
    short: int = 0


@dataclass(kw_only=True)
class _Series:
    t_ns: IntArray
    values: FloatArray
    address: int
    frames: int
    others: dict[int, int] = field(default_factory=dict)


class CanCollector:
    """Collects the mapped parameters of one CAN log (module docstring).

    Parameters
    ----------
    plan
        Targets, parameters and the database stack.
    where
        The file, for messages.
    """

    def __init__(self, plan: CanPlan, where: str) -> None:
        self.plan = plan
        self.where = where
        self.tp = TransportReassembler()
        self.frames = 0
        self._selections: dict[tuple[str, str, bool, int | None], list[Parameter]] = {}
        for p in plan.parameters:
            self._selections.setdefault(p.selection, []).append(p)
        self._stats: dict[tuple[int, int, bool, bool], _IdStats] = {}
        self._refs: dict[tuple[int, bool], MessageRef | None] = {}
        self._chosen: dict[tuple[int, bool], tuple[tuple[str, str, bool, int | None], ...]] = {}
        self._parts: dict[Any, dict[int, list[tuple[IntArray, FloatArray]]]] = {}

    # ------------------------------------------------------------------------- frames

    def add(self, chunk: FrameChunk) -> None:
        """Take one chunk of data frames."""
        if len(chunk) == 0:
            return
        self.frames += len(chunk)
        self._count(chunk, transported=False)
        self._reassemble(chunk)
        self._decode(chunk)

    def finish(self) -> None:
        """End of the file: unfinished transport sessions are incomplete."""
        self.tp.finish()

    def _ref(self, can_id: int, extended: bool) -> MessageRef | None:
        key = (can_id, extended)
        if key not in self._refs:
            self._refs[key] = self.plan.database.lookup(can_id, extended)
        return self._refs[key]

    def _count(self, chunk: FrameChunk, *, transported: bool) -> None:
        key = (
            (chunk.bus.astype(np.uint64) << np.uint64(33))
            | (chunk.extended.astype(np.uint64) << np.uint64(32))
            | chunk.can_id.astype(np.uint64)
        )
        unique, inverse, counts = np.unique(key, return_inverse=True, return_counts=True)
        order = np.argsort(inverse, kind="stable")
        starts = np.concatenate(([0], np.cumsum(counts)[:-1]))
        times = chunk.t_ns[order]
        first = np.minimum.reduceat(times, starts)
        last = np.maximum.reduceat(times, starts)
        needed = np.zeros(len(unique), dtype=np.int64)
        stats: list[_IdStats] = []
        for i, k in enumerate(unique.tolist()):
            bus, ext, can_id = k >> 33, bool((k >> 32) & 1), k & 0xFFFFFFFF
            entry = self._stats.get((bus, can_id, ext, transported))
            if entry is None:
                entry = _IdStats(
                    bus=bus,
                    can_id=can_id,
                    extended=ext,
                    transported=transported,
                    ref=self._ref(can_id, ext),
                    first_ns=int(first[i]),
                    last_ns=int(last[i]),
                )
                self._stats[(bus, can_id, ext, transported)] = entry
            if entry.ref is not None:
                needed[i] = max((needed_bytes(s) for s in entry.ref.message.signals), default=0)
            entry.count += int(counts[i])
            entry.first_ns = min(entry.first_ns, int(first[i]))
            entry.last_ns = max(entry.last_ns, int(last[i]))
            stats.append(entry)
        short = np.bincount(inverse, weights=chunk.lengths < needed[inverse], minlength=len(unique))
        for entry, n in zip(stats, short.tolist(), strict=True):
            entry.short += int(n)

    def _reassemble(self, chunk: FrameChunk) -> None:
        pgn = pgns_of(chunk.can_id)
        rows = np.flatnonzero(chunk.extended & ((pgn == PGN_TP_CM) | (pgn == PGN_TP_DT)))
        if rows.size == 0:
            return
        done = []
        for i in rows.tolist():
            message = self.tp.step(
                int(chunk.t_ns[i]),
                int(chunk.bus[i]),
                int(chunk.can_id[i]),
                bytes(chunk.data[i, : chunk.lengths[i]]),
            )
            if message is not None:
                done.append(message)
        if not done:
            return
        carried = chunk_from_lists(
            [m.t_ns for m in done],
            [m.bus for m in done],
            [m.can_id for m in done],
            [True] * len(done),
            [m.data for m in done],
        )
        self._count(carried, transported=True)
        self._decode(carried)

    def _selected(
        self, can_id: int, extended: bool
    ) -> tuple[tuple[str, str, bool, int | None], ...]:
        key = (can_id, extended)
        chosen = self._chosen.get(key)
        if chosen is not None:
            return chosen
        out = []
        for selection, params in self._selections.items():
            p = params[0]
            if p.source_address is not None and (not extended or can_id & 0xFF != p.source_address):
                continue
            if p.by_pgn:
                if extended and p.ref.extended and pgn_of(can_id) == p.ref.pgn:
                    out.append(selection)
            else:
                ref = self._ref(can_id, extended)
                if ref is not None and ref.key == p.ref.key:
                    out.append(selection)
        self._chosen[key] = tuple(out)
        return self._chosen[key]

    def _decode(self, chunk: FrameChunk) -> None:
        if not self._selections:
            return
        uid = (chunk.extended.astype(np.uint64) << np.uint64(32)) | chunk.can_id.astype(np.uint64)
        unique, inverse = np.unique(uid, return_inverse=True)
        wanted: dict[tuple[str, str, bool, int | None], list[int]] = {}
        for i, k in enumerate(unique.tolist()):
            for selection in self._selected(k & 0xFFFFFFFF, bool(k >> 32)):
                wanted.setdefault(selection, []).append(i)
        for selection, indices in wanted.items():
            rows = np.isin(inverse, np.asarray(indices))
            part = chunk.take(rows)
            address = np.where(part.extended, part.can_id & 0xFF, _NO_ADDRESS).astype(np.int64)
            addresses = np.unique(address)
            for p in self._selections[selection]:
                values = decode_signal(
                    p.ref.message,
                    p.signal,
                    part.data,
                    part.lengths,
                    can_id=int(part.can_id[0]),
                    extended=bool(part.extended[0]),
                )
                store = self._parts.setdefault(p.key, {})
                for a in addresses.tolist():
                    mine = address == a if addresses.size > 1 else slice(None)
                    store.setdefault(int(a), []).append((part.t_ns[mine], values[mine]))

    # ------------------------------------------------------------------------- output

    def _series(self, p: Parameter) -> _Series | None:
        parts = self._parts.get(p.key)
        if not parts:
            return None
        frames = {a: sum(len(t) for t, _ in chunks) for a, chunks in parts.items()}
        address = max(sorted(frames), key=lambda a: frames[a])
        chunks = parts[address]
        t = np.concatenate([c[0] for c in chunks])
        v = np.concatenate([c[1] for c in chunks])
        order = np.argsort(t, kind="stable")
        others = {a: n for a, n in frames.items() if a != address}
        return _Series(
            t_ns=t[order], values=v[order], address=address, frames=frames[address], others=others
        )

    def samples(self) -> dict[str, CanSignalSamples]:
        """The samples of every target (after :meth:`finish`)."""
        return {name: self._target(target) for name, target in self.plan.targets.items()}

    def notes(self) -> list[str]:
        """Source-address choices, for ``inspect``."""
        out = []
        for p in self.plan.parameters:
            s = self._series(p)
            if s is not None and s.others:
                others = ", ".join(f"0x{a:02X} ({n} frames)" for a, n in sorted(s.others.items()))
                out.append(
                    f"{p.label} arrives from several source addresses: using 0x{s.address:02X} "
                    f"({s.frames} frames), not {others}; set source_address in a signal map "
                    "to choose"
                )
        return out

    def _target(self, target: Target) -> CanSignalSamples:
        empty = CanSignalSamples(
            spec=target.spec,
            source=target.source,
            t_ns=np.zeros(0, dtype=np.int64),
            values=np.zeros(0, dtype=object if target.name in STRING_COLUMNS else np.float64),
        )
        if target.problem is not None:
            empty.problem = target.problem
            return empty
        series = [None if p is None else self._series(p) for p in target.inputs]
        undecodable = sum(self._short(p) for p in target.inputs if p is not None)
        empty.undecodable = undecodable
        if target.rule == "any_active":
            present = [(s, a) for s, a in zip(series, target.active, strict=True) if s is not None]
            if not present:
                empty.problem = self._absent(target.inputs)
                return empty
            t_ns, values = _any_active(target.name, present)
            frames = sum(s.frames for s, _ in present)
        else:
            first = series[0]
            if first is None:
                empty.problem = self._absent(target.inputs[:1])
                return empty
            t_ns, frames = first.t_ns, first.frames
            if target.rule == "percent_of_reference":
                reference = series[1]
                finite = None if reference is None else np.isfinite(reference.values)
                if reference is None or finite is None or not finite.any():
                    what = target.inputs[1]
                    label = what.describe() if what is not None else "the reference torque"
                    empty.problem = (
                        f"{label} is not in the CAN log (a multi-packet message, often sent only "
                        f"on request), so {target.inputs[0].label if target.inputs[0] else ''} "
                        "cannot be turned into N·m; give a signal map with scale = reference/100"
                    )
                    return empty
                ref_t, ref_v = reference.t_ns[finite], reference.values[finite]
                at = np.clip(np.searchsorted(ref_t, t_ns, side="right") - 1, 0, len(ref_t) - 1)
                values = first.values * (0.01 * ref_v[at])
                frames += reference.frames
            elif target.divisor != 1.0:
                values = first.values / target.divisor
            else:
                values = first.values * target.scale + target.offset
        out: FloatArray | ObjectArray = values
        if target.name in STRING_COLUMNS:
            out = _as_text(values, target.inputs[0], target)
        return CanSignalSamples(
            spec=target.spec,
            source=target.source,
            t_ns=t_ns,
            values=out,
            frames=frames,
            undecodable=undecodable,
        )

    def _short(self, p: Parameter) -> int:
        return sum(
            s.short for s in self._stats.values() if s.ref is not None and s.ref.key == p.ref.key
        )

    def _absent(self, inputs: tuple[Parameter | None, ...]) -> str:
        names = " or ".join(p.describe() for p in inputs if p is not None) or "its message"
        ids = sorted({(s.extended, s.can_id) for s in self._stats.values() if not s.transported})
        listing = ", ".join(_id_text(c, e) for e, c in ids[:_LISTED_IDS])
        more = f", ... ({len(ids)} ids)" if len(ids) > _LISTED_IDS else ""
        return f"{names} is not in the CAN log; it holds {listing or 'no frames'}{more}"

    # ---------------------------------------------------------------------- inventory

    def inventory(self, where: str, fmt: str, info: SourceInfo) -> FileInventory:
        """What the file holds, as ``inspect`` shows it."""
        topics: dict[str, TopicInfo] = {}
        for s in sorted(self._stats.values(), key=lambda x: (x.bus, x.transported, x.can_id)):
            bus = info.bus_names.get(s.bus, f"CAN{s.bus}")
            name = f"{bus} {_id_text(s.can_id, s.extended)}" + (" TP" if s.transported else "")
            if s.extended:
                pgn = pgn_of(s.can_id)
                encoding = f"J1939 PGN {pgn} SA 0x{s.can_id & 0xFF:02X}"
            else:
                encoding = "11-bit"
            if s.transported:
                encoding += ", multi-packet"
            kind = f"{s.ref.name} ({s.ref.dbc.label})" if s.ref is not None else ""
            if not kind and s.extended:
                kind = _TRANSPORT_NAMES.get(pgn_of(s.can_id), "")
            topics[name] = TopicInfo(
                name=name,
                msgtype=kind,
                encoding=encoding,
                count=s.count,
                first_ns=s.first_ns,
                last_ns=s.last_ns,
                undecodable=s.short,
            )
        starts = [s.first_ns for s in self._stats.values()]
        ends = [s.last_ns for s in self._stats.values()]
        notes = [f"decoded with {self.plan.database.labels}"]
        known = sum(
            s.count for s in self._stats.values() if s.ref is not None and not s.transported
        )
        plain = sum(s.count for s in self._stats.values() if not s.transported)
        notes.append(f"{known} of {plain} data frames belong to a DBC message")
        tp = self.tp.stats
        if tp.completed or tp.incomplete or tp.orphan_packets or tp.aborted:
            groups = ", ".join(
                f"PGN {g} SA 0x{a:02X} ×{n}" for (g, a), n in sorted(tp.by_group.items())
            )
            notes.append(
                f"J1939 transport: {tp.completed} multi-packet messages reassembled"
                + (f" ({groups})" if groups else "")
                + f", {tp.incomplete} incomplete, {tp.aborted} aborted, "
                f"{tp.orphan_packets} TP.DT packets without a TP.CM"
            )
        if info.remote_frames or info.error_frames:
            notes.append(
                f"{info.remote_frames} remote and {info.error_frames} error frames (not decoded)"
            )
        if info.bus_names:
            notes.append(
                "bus channels: "
                + ", ".join(f"{n} = {name}" for n, name in sorted(info.bus_names.items()))
            )
        if info.relative:
            notes.append("no calendar clock in the file: times are relative to its start")
        notes.extend(info.notes)
        notes.extend(self.notes())
        warnings = list(info.warnings)
        short = sum(s.short for s in self._stats.values() if self._mapped(s.ref))
        if short:
            warnings.append(
                f"{where}: {short} frame(s) of mapped CAN messages are shorter than their DBC "
                "signals need; those values are missing"
            )
        return FileInventory(
            path=where,
            format=fmt,
            library=info.library,
            profile=info.profile,
            start_ns=min(starts) if starts else None,
            end_ns=max(ends) if ends else None,
            topics=topics,
            notes=notes,
            warnings=warnings,
        )

    def _mapped(self, ref: MessageRef | None) -> bool:
        return ref is not None and any(p.ref.key == ref.key for p in self.plan.parameters)


def _id_text(can_id: int, extended: bool) -> str:
    return f"0x{can_id:08X}" if extended else f"0x{can_id:03X}"


def _any_active(name: str, present: Sequence[tuple[_Series, str]]) -> tuple[IntArray, FloatArray]:
    """1 where any source is active, 0 where all known ones are not, NaN where none is known."""
    t_all = np.unique(np.concatenate([s.t_ns for s, _ in present]))
    any_on = np.zeros(len(t_all), dtype=np.bool_)
    known = np.zeros(len(t_all), dtype=np.bool_)
    for s, active in present:
        ok = np.isfinite(s.values)
        t, v = s.t_ns[ok], s.values[ok]
        if t.size == 0:
            continue
        state = (v == 1.0) if active == "on" else (v != 0.0)
        tolerance_ns = default_tolerance_s(name, t / 1e9) * 1e9
        i = np.searchsorted(t, t_all, side="right") - 1
        fresh = (i >= 0) & (t_all - t[np.maximum(i, 0)] <= tolerance_ns)
        held = np.where(fresh, state[np.maximum(i, 0)], False)
        any_on |= held
        known |= fresh
    return t_all, np.where(any_on, 1.0, np.where(known, 0.0, np.nan))


def _as_text(values: FloatArray, p: Parameter | None, target: Target) -> ObjectArray:
    """Text values (track ids, classes): the DBC's value-table name, else the number."""
    out = np.empty(len(values), dtype=object)
    choices = dict(getattr(p.signal, "choices", None) or {}) if p is not None else {}
    scale = float(p.signal.scale) if p is not None else 1.0
    offset = float(p.signal.offset) if p is not None else 0.0
    for i, value in enumerate(values.tolist()):
        if value != value:
            out[i] = None
            continue
        if choices:
            raw = round(((value - target.offset) / target.scale - offset) / scale)
            named = choices.get(raw)
            if named is not None:
                out[i] = str(named)
                continue
        out[i] = str(int(value)) if float(value).is_integer() else str(value)
    return out
