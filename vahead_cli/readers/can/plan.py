"""Which DBC signals a signal map needs from CAN logs, resolved once per read.

A :class:`Target` is one canonical signal and the rule that makes it from one or more
:class:`Parameter` (a DBC message's signal plus how frames are chosen for it). A user map's
entry ``message = "EEC1"``, ``signal = "EngineSpeed"`` is a ``linear`` target of one parameter
whose frames are those the database stack assigns to that message (:meth:`CanDatabase.lookup
<vahead_cli.readers.can.dbc.CanDatabase.lookup>`); ``pgn = ...`` without a message picks
frames by PGN. The built-in map's targets follow :mod:`.builtin_map`; their parameters are
found by PGN and SPN in the stack and pick frames by PGN.

A user map that names a message, PGN or signal no database has raises
:class:`~vahead_cli.errors.SignalMapError` listing what the databases hold; in lenient mode
(``inspect``) the target records the reason instead.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Final

from vahead_cli.errors import SignalMapError
from vahead_cli.readers.can.builtin_map import BUILTIN_RULES, Active, J1939Parameter, Rule
from vahead_cli.readers.can.dbc import CanDatabase, MessageRef
from vahead_cli.readers.signalmap import SignalMap, SignalSpec

#: At most this many names per database in a "what exists" listing.
_LISTED: Final = 40


@dataclass(frozen=True, kw_only=True)
class Parameter:
    """One DBC signal to collect and how its frames are chosen."""

    ref: MessageRef
    #: The cantools signal.
    signal: Any
    #: Frames by PGN (any priority/source address) instead of by the stack's lookup.
    by_pgn: bool
    #: Only frames from this source address; None = any (the busiest is used).
    source_address: int | None = None

    @property
    def key(self) -> tuple[str, str, str, bool, int | None]:
        """Identity of the collected series."""
        return (*self.ref.key, str(self.signal.name), self.by_pgn, self.source_address)

    @property
    def selection(self) -> tuple[str, str, bool, int | None]:
        """Parameters with equal selection are decoded from the same frames."""
        return (*self.ref.key, self.by_pgn, self.source_address)

    @property
    def label(self) -> str:
        """``EEC1.EngineSpeed``."""
        return f"{self.ref.name}.{self.signal.name}"

    def describe(self) -> str:
        """``EEC1.EngineSpeed (PGN 61444, truck.dbc)``."""
        ident = f"PGN {self.ref.pgn}" if self.ref.pgn is not None else f"0x{self.ref.frame_id:03X}"
        sa = f" SA 0x{self.source_address:02X}" if self.source_address is not None else ""
        return f"{self.label} ({ident}{sa}, {self.ref.dbc.label})"


@dataclass(frozen=True, kw_only=True)
class Target:
    """A canonical signal from CAN: rule, inputs and unit conversion."""

    spec: SignalSpec
    rule: Rule
    #: The inputs; None where no database defines the parameter.
    inputs: tuple[Parameter | None, ...]
    #: User map: canonical = value * scale + offset.
    scale: float = 1.0
    offset: float = 0.0
    #: Built-in map: canonical = value / divisor.
    divisor: float = 1.0
    active: tuple[Active, ...] = ()
    #: For messages and ``signal_sources``.
    source: str = ""
    #: Why it can yield nothing (lenient resolution), or None.
    problem: str | None = None

    @property
    def name(self) -> str:
        """Canonical name."""
        return self.spec.name


@dataclass(frozen=True, kw_only=True)
class CanPlan:
    """Everything a read needs to decode its CAN logs."""

    database: CanDatabase
    targets: Mapping[str, Target]

    @property
    def parameters(self) -> tuple[Parameter, ...]:
        """Every parameter any target reads, once."""
        found: dict[tuple[str, str, str, bool, int | None], Parameter] = {}
        for target in self.targets.values():
            for p in target.inputs:
                if p is not None:
                    found.setdefault(p.key, p)
        return tuple(found.values())


def plan_signals(smap: SignalMap, database: CanDatabase, *, strict: bool) -> CanPlan:
    """Resolve the map's CAN entries (module docstring).

    Parameters
    ----------
    smap
        The signal map; a built-in map gets the J1939 targets of :mod:`.builtin_map`.
    database
        The database stack.
    strict
        Raise on an entry the databases cannot resolve (user maps) instead of recording it.
    """
    targets: dict[str, Target] = {}
    for rule in BUILTIN_RULES:
        if smap.is_user(rule.name):  # a user's map extends the built-in one (signalmap.py)
            continue
        spec = smap.signals.get(rule.name) or SignalSpec(name=rule.name)
        inputs = tuple(find_parameter(p, database) for p in rule.inputs)
        first = inputs[0]
        problem = (
            None
            if first is not None
            else f"no CAN database defines {rule.inputs[0].label} ({database.labels})"
        )
        targets[rule.name] = Target(
            spec=spec,
            rule=rule.rule,
            inputs=inputs,
            divisor=rule.divisor,
            active=rule.active,
            source=_builtin_source(rule.rule, rule.inputs, rule.divisor),
            problem=problem,
        )
    for spec in smap.user_signals():
        if not spec.has_can:
            continue
        try:
            parameter = _resolve(spec, smap, database)
        except SignalMapError as err:
            if strict:
                raise
            targets[spec.name] = Target(
                spec=spec, rule="linear", inputs=(None,), source=spec.can_source, problem=str(err)
            )
            continue
        targets[spec.name] = Target(
            spec=spec,
            rule="linear",
            inputs=(parameter,),
            scale=spec.scale,
            offset=spec.offset,
            source=parameter.label,
        )
    return CanPlan(database=database, targets=targets)


def find_parameter(parameter: J1939Parameter, database: CanDatabase) -> Parameter | None:
    """A standard parameter in the stack: by PGN and SPN, or by name in vahead's DBC."""
    for ref in database.with_pgn(parameter.pgn):
        for signal in ref.message.signals:
            if signal.spn == parameter.spn or (ref.dbc.shipped and signal.name == parameter.signal):
                return Parameter(ref=ref, signal=signal, by_pgn=True)
    return None


def _resolve(spec: SignalSpec, smap: SignalMap, database: CanDatabase) -> Parameter:
    where = f"{smap.source}: signals.{spec.name}"
    assert spec.signal is not None
    ref: MessageRef | None
    if spec.message is not None:
        ref = database.message(spec.message)
        if ref is None:
            raise SignalMapError(
                f"{where}.message = {spec.message!r} is in none of the CAN databases; "
                f"they hold: {_listing(database)}"
            )
        if spec.pgn is not None and ref.pgn != spec.pgn:
            has = f"PGN {ref.pgn}" if ref.pgn is not None else "an 11-bit id (no PGN)"
            raise SignalMapError(
                f"{where}: {ref.name} in {ref.dbc.label} has {has}, but pgn = {spec.pgn}"
            )
    else:
        assert spec.pgn is not None
        candidates = database.with_pgn(spec.pgn)
        if not candidates:
            raise SignalMapError(
                f"{where}.pgn = {spec.pgn}: no message with this PGN in the CAN databases; "
                f"they hold: {_listing(database)}"
            )
        ref = next((r for r in candidates if _signal(r, spec.signal) is not None), candidates[0])
    signal = _signal(ref, spec.signal)
    if signal is None:
        names = ", ".join(s.name for s in ref.message.signals) or "none"
        raise SignalMapError(
            f"{where}.signal = {spec.signal!r}: {ref.name} in {ref.dbc.label} has no such "
            f"signal; its signals: {names}"
        )
    if spec.source_address is not None and not ref.extended:
        raise SignalMapError(
            f"{where}.source_address: {ref.name} in {ref.dbc.label} is an 11-bit message; "
            "source addresses are J1939 (29-bit) only"
        )
    return Parameter(
        ref=ref,
        signal=signal,
        by_pgn=spec.message is None,
        source_address=spec.source_address,
    )


def _signal(ref: MessageRef, name: str) -> Any:
    for signal in ref.message.signals:
        if signal.name == name:
            return signal
    return None


def _listing(database: CanDatabase) -> str:
    parts = []
    for dbc in database.dbcs:
        names = sorted(m.name for m in dbc.database.messages)
        shown = ", ".join(names[:_LISTED]) + (
            f", ... ({len(names)})" if len(names) > _LISTED else ""
        )
        parts.append(f"{dbc.label}: {shown or 'none'}")
    return "; ".join(parts)


def _builtin_source(rule: Rule, inputs: tuple[J1939Parameter, ...], divisor: float) -> str:
    names = [f"{p.group}.{p.signal}" for p in inputs]
    if rule == "percent_of_reference":
        return f"{names[0]} × {names[1]} / 100"
    if rule == "any_active":
        return " or ".join(names)
    return names[0] + (f" / {divisor:g}" if divisor != 1.0 else "")
