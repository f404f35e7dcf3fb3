"""Field paths into decoded messages.

A field path names one value inside a decoded message, in the syntax of Foxglove message
paths without the topic: ``twist.linear.x``, ``tracks[0].id``, ``tracks[-1].id`` (negative
indexes count from the end). PlotJuggler's slash form is accepted as an alias and means the
same: ``/twist/linear/x``, ``/tracks[-1]/id`` or ``/tracks/-1/id`` (a purely numeric segment is
an index, since ROS field names cannot start with a digit).

The same path works on every decoded form the readers meet: ROS 2 and ROS 1 messages from
the mcap decoders (``__slots__`` objects), rosbags messages (dataclasses), protobuf messages
and JSON objects (dicts and lists).
"""

from __future__ import annotations

import dataclasses
import operator
import re
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Final

import numpy as np

from vahead_cli.errors import SignalMapError

_NAME: Final = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")
_INDEX: Final = re.compile(r"\[\s*(-?\d+)\s*\]")
_INT: Final = re.compile(r"-?\d+")
_MISSING: Final = object()


@dataclass(frozen=True, kw_only=True)
class FieldPath:
    """A parsed field path: a sequence of attribute names (str) and array indexes (int).

    Parameters
    ----------
    text
        The path as written in the signal map.
    steps
        Attribute names and indexes, in order.
    """

    text: str
    steps: tuple[str | int, ...]

    def describe(self, upto: int) -> str:
        """The path text of the first ``upto`` steps, dotted (``tracks[-1].id``)."""
        return _render(self.steps[:upto])


@dataclass(frozen=True, kw_only=True)
class Resolved:
    """Outcome of :func:`resolve`: the value, or where and why the path did not reach one.

    ``status`` is ``"ok"``, ``"no-field"`` (an attribute does not exist; ``fields`` lists those
    that do at that level) or ``"no-index"`` (an index lies outside a shorter array: an empty
    track list is a message without a sample, not a wrong map).
    """

    status: str
    value: Any = None
    #: Number of path steps that resolved before the failure.
    depth: int = 0
    fields: tuple[str, ...] = ()


def parse_field_path(text: str) -> FieldPath:
    """Parse a field path in dotted (Foxglove) or slash (PlotJuggler) form.

    Parameters
    ----------
    text
        ``"twist.linear.x"``, ``"tracks[-1].id"``, ``"/twist/linear/x"``, ...

    Returns
    -------
    FieldPath
        The parsed path.

    Raises
    ------
    SignalMapError
        When the text is empty or not a valid path; the message shows where it fails.
    """
    raw = text.strip()
    if not raw:
        raise SignalMapError("field path is empty; expected e.g. 'twist.linear.x'")
    if raw.startswith("/"):
        segments = raw[1:].split("/")
        separator = "/"
    else:
        segments = raw.split(".")
        separator = "."
    steps: list[str | int] = []
    for segment in segments:
        if separator == "/" and _INT.fullmatch(segment.strip()):
            steps.append(int(segment))
            continue
        match = _NAME.match(segment)
        if match is None:
            raise SignalMapError(
                f"field path {text!r}: segment {segment!r} does not start with a field name "
                "(expected e.g. 'twist.linear.x', 'tracks[-1].id' or '/twist/linear/x')"
            )
        steps.append(match.group(0))
        rest = segment[match.end() :]
        while rest:
            index = _INDEX.match(rest)
            if index is None:
                raise SignalMapError(
                    f"field path {text!r}: cannot read {rest!r} after {match.group(0)!r} "
                    "(expected an index such as [0] or [-1])"
                )
            steps.append(int(index.group(1)))
            rest = rest[index.end() :]
    return FieldPath(text=text, steps=tuple(steps))


def resolve(message: Any, path: FieldPath) -> Resolved:
    """Follow ``path`` into a decoded message.

    Parameters
    ----------
    message
        A decoded message (object with attributes, dataclass, protobuf message or dict).
    path
        The parsed field path.

    Returns
    -------
    Resolved
        ``status == "ok"`` with the value, or the failure and the depth it happened at.
    """
    value = message
    for depth, step in enumerate(path.steps):
        if isinstance(step, int):
            if isinstance(value, (str, bytes, Mapping)) or not _is_sequence(value):
                return Resolved(status="no-field", depth=depth, fields=field_names(value))
            length = len(value)
            if not -length <= step < length:
                return Resolved(status="no-index", depth=depth)
            value = value[step]
            continue
        if isinstance(value, Mapping):
            if step not in value:
                return Resolved(status="no-field", depth=depth, fields=field_names(value))
            value = value[step]
            continue
        found = _MISSING if _is_sequence(value) else getattr(value, step, _MISSING)
        if found is _MISSING or step.startswith("_") or callable(found):
            return Resolved(status="no-field", depth=depth, fields=field_names(value))
        value = found
    return Resolved(status="ok", value=value, depth=len(path.steps))


#: What a compiled getter raises when a message does not fit the path it was compiled on.
LOOKUP_ERRORS: Final = (AttributeError, KeyError, IndexError, TypeError)


def compile_getter(path: FieldPath, example: Any) -> Callable[[Any], Any]:
    """A fast getter for ``path``, specialised on how it resolves in ``example``.

    ``resolve`` checks every step; once a path has resolved on a message, later messages of
    the same topic have the same structure, so each step becomes a plain attribute or item
    access (``operator.attrgetter``/``itemgetter``). The getter raises one of
    :data:`LOOKUP_ERRORS` on a message that does not fit (an empty track list, a JSON object
    without the key); callers then fall back to :func:`resolve`.

    Parameters
    ----------
    path
        The parsed path.
    example
        A message on which ``resolve(example, path)`` succeeded.
    """
    getters: list[Callable[[Any], Any]] = []
    value = example
    for step in path.steps:
        if isinstance(step, int) or isinstance(value, Mapping):
            getters.append(operator.itemgetter(step))
            value = value[step]
        else:
            getters.append(operator.attrgetter(step))
            value = getattr(value, step)
    if all(isinstance(g, operator.attrgetter) for g in getters):
        return operator.attrgetter(".".join(str(s) for s in path.steps))
    if len(getters) == 1:
        return getters[0]

    def get(message: Any) -> Any:
        for getter in getters:
            message = getter(message)
        return message

    return get


def field_names(value: Any) -> tuple[str, ...]:
    """The field names of a decoded message at one level (empty for scalars and arrays)."""
    if isinstance(value, Mapping):
        return tuple(str(k) for k in value)
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return tuple(f.name for f in dataclasses.fields(value))
    descriptor = getattr(type(value), "DESCRIPTOR", None)
    fields_by_name = getattr(descriptor, "fields_by_name", None)
    if fields_by_name is not None:
        return tuple(str(k) for k in fields_by_name)
    slots: list[str] = []
    for klass in type(value).__mro__:
        own = klass.__dict__.get("__slots__", ())
        slots.extend([own] if isinstance(own, str) else list(own))
    names = [s for s in slots if not s.startswith("_")]
    if names:
        return tuple(dict.fromkeys(names))
    if hasattr(value, "__dict__") and not isinstance(value, type):
        return tuple(k for k in vars(value) if not k.startswith("_"))
    return ()


def is_scalar(value: Any) -> bool:
    """True for values a signal can hold: numbers, bools, strings, bytes and None."""
    return value is None or isinstance(value, (bool, int, float, str, bytes, np.generic))


def _is_sequence(value: Any) -> bool:
    if isinstance(value, np.ndarray):
        return True
    if isinstance(value, (str, bytes, bytearray, Mapping)):
        return False
    if isinstance(value, Sequence):
        return True
    # protobuf repeated fields are sequences without registering as such
    return hasattr(value, "__len__") and hasattr(value, "__getitem__") and not field_names(value)


def _render(steps: Sequence[str | int]) -> str:
    out = ""
    for step in steps:
        if isinstance(step, int):
            out += f"[{step}]"
        else:
            out += ("." if out else "") + step
    return out
