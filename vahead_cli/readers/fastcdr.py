"""Decoding a whole channel of ROS 2 CDR messages at once with numpy (the fast path).

The mcap library's ROS 2 decoder builds one Python object per message and per nested field.
Most sensor topics, though, share one byte layout message after message: primitives at
offsets that only the lengths of the strings before them can move (a ``std_msgs/Header``'s
``frame_id``). This module compiles a message definition into a flat walk over its fields
and runs it over all messages of a batch (one MCAP chunk) at once: a cursor per message,
aligned and advanced with array arithmetic, the mapped values gathered with a structured
``np.frombuffer``-style view of the bytes at those offsets, the string lengths read the same
way. Nothing that is not mapped is decoded; the fields after the last mapped one are still
walked, so a batch is accepted only where the library would decode every message.

The walk follows ``mcap_ros2`` exactly — its message-definition parser (so the same types,
including its ``builtin_interfaces/Time``), XCDR1 alignment counted from the 4-byte
encapsulation header, ``bool`` as a byte ≠ 0, a string as a ``uint32`` length with its NUL,
decoded as strict UTF-8 — and :func:`compile_plan` refuses what it cannot treat as a block:
sequences of messages, arrays of strings, ``wstring``, a mapped path that ends at an array or
message, text mapped to a number field or the reverse. :meth:`CdrPlan.decode` returns None
for a batch with anything unexpected (another encapsulation kind, a message too short for
its layout, invalid UTF-8); the caller then decodes that batch message by message with the
library, so the fast path never changes a result — ``tests/test_fastcdr.py`` checks that.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Final, Literal

import numpy as np
import numpy.typing as npt

from vahead_cli.arrays import ByteArray, IntArray
from vahead_cli.readers.fieldpath import FieldPath

try:  # the library's own message-definition parsing, so both paths agree on every type
    from mcap_ros2 import _dynamic as _ros2_dynamic

    _LIBRARY_PARSER: Any = (_ros2_dynamic.TimeDefinition, _ros2_dynamic._for_each_msgdef)
except (ImportError, AttributeError):  # pragma: no cover - another mcap_ros2: no fast path
    _LIBRARY_PARSER = None


#: ROS 2 primitive type -> its numpy type (the size [bytes] is the type's ``itemsize``).
_PRIMITIVES: Final[dict[str, np.dtype[Any]]] = {
    name: np.dtype(code)
    for name, code in {
        "bool": "u1",
        "byte": "u1",
        "char": "i1",
        "int8": "i1",
        "uint8": "u1",
        "int16": "i2",
        "uint16": "u2",
        "int32": "i4",
        "uint32": "u4",
        "int64": "i8",
        "uint64": "u8",
        "float32": "f4",
        "float64": "f8",
    }.items()
}
_INTEGERS: Final = frozenset(k for k, dtype in _PRIMITIVES.items() if dtype.kind in "iu")
#: Largest fixed array of messages that is unrolled into the walk.
_MAX_UNROLL: Final = 64
#: Encapsulation kinds taken: CDR big endian (0) and little endian (1).
_KINDS: Final[dict[int, Literal["<", ">"]]] = {0: ">", 1: "<"}


@dataclass(frozen=True, kw_only=True)
class _Op:
    """One step of the walk: a primitive, a string, a fixed array or a sequence of primitives."""

    kind: str  # "prim" | "string" | "array" | "seq"
    type: str
    size: int
    count: int
    path: tuple[str | int, ...]


@dataclass(frozen=True, kw_only=True)
class _Output:
    """Where a mapped value lives: the op and, for an array, the element."""

    op: int
    element: int
    text: bool


@dataclass(frozen=True, kw_only=True)
class Columns:
    """The mapped values of a batch of messages, in message order."""

    #: Per field path text: float64 values (numbers) or an object array of str (text).
    values: dict[str, npt.NDArray[Any]]
    #: ``header.stamp`` [ns], when the plan was compiled with ``header=True``.
    header_ns: IntArray | None


@dataclass(frozen=True, kw_only=True)
class CdrPlan:
    """A compiled walk over one message type and the outputs it gathers."""

    schema_name: str
    ops: tuple[_Op, ...]
    outputs: dict[str, _Output]
    header: tuple[_Output, _Output] | None

    def decode(self, data: bytes, starts: IntArray, lengths: IntArray) -> Columns | None:
        """Decode the messages ``data[starts[i] : starts[i] + lengths[i]]``.

        Parameters
        ----------
        data
            The bytes holding the messages (an MCAP chunk's records).
        starts, lengths
            Offset and length [bytes] of each message's CDR payload in ``data``.

        Returns
        -------
        Columns or None
            None when any message is not what the plan expects; decode those with the
            library instead.
        """
        m = int(starts.size)
        if m == 0:
            return Columns(
                values={k: _empty(o.text) for k, o in self.outputs.items()},
                header_ns=np.zeros(0, dtype=np.int64) if self.header else None,
            )
        buf = np.frombuffer(data, dtype=np.uint8)
        starts = np.asarray(starts, dtype=np.int64)
        lengths = np.asarray(lengths, dtype=np.int64)
        if np.any(lengths < 4) or np.any(starts + lengths > buf.size):
            return None
        kinds = buf[starts + 1]
        if np.any(kinds != kinds[0]) or int(kinds[0]) not in _KINDS or np.any(buf[starts] != 0):
            return None
        order = _KINDS[int(kinds[0])]
        wanted: dict[int, list[tuple[str, _Output]]] = {}
        for key, out in self.outputs.items():
            wanted.setdefault(out.op, []).append((key, out))
        stamp_ops = {o.op for o in self.header} if self.header else set()
        gathered: dict[int, npt.NDArray[Any]] = {}
        texts: dict[int, list[str]] = {}
        cursor = np.full(m, 4, dtype=np.int64)
        for index, op in enumerate(self.ops):
            if op.kind in ("prim", "array"):
                cursor = _align(cursor, op.size)
                end = cursor + op.size * op.count
                if np.any(end > lengths):
                    return None
                if index in wanted or index in stamp_ops:
                    gathered[index] = _gather(buf, starts + cursor, op, order)
                cursor = end
            elif op.kind == "string":
                cursor = _align(cursor, 4)
                if np.any(cursor + 4 > lengths):
                    return None
                size = _gather_u4(buf, starts + cursor, order)
                content = starts + cursor + 4
                cursor = cursor + 4 + size
                if np.any(cursor > lengths):
                    return None
                chars = np.where(size > 1, size - 1, 0)
                if index in wanted:
                    decoded = _strings(data, content, chars)
                    if decoded is None:
                        return None
                    texts[index] = decoded
                elif not _valid_utf8(data, buf, content, chars):
                    return None
            else:  # "seq": uint32 count, then the elements, aligned only if there are any
                cursor = _align(cursor, 4)
                if np.any(cursor + 4 > lengths):
                    return None
                count = _gather_u4(buf, starts + cursor, order)
                cursor = cursor + 4
                if op.size > 1:
                    cursor = np.where(count > 0, _align(cursor, op.size), cursor)
                cursor = cursor + count * op.size
                if np.any(cursor > lengths):
                    return None
        values: dict[str, npt.NDArray[Any]] = {}
        for key, out in self.outputs.items():
            if out.text:
                values[key] = np.array(texts[out.op], dtype=object)
            else:
                values[key] = _as_float(gathered[out.op][:, out.element], self.ops[out.op].type)
        header_ns = None
        if self.header is not None:
            sec_out, nsec_out = self.header
            sec = gathered[sec_out.op][:, sec_out.element].astype(np.int64)
            nsec = gathered[nsec_out.op][:, nsec_out.element].astype(np.int64)
            header_ns = sec * 1_000_000_000 + nsec
        return Columns(values=values, header_ns=header_ns)


def compile_plan(
    schema_name: str, schema_text: str, fields: Sequence[tuple[FieldPath, bool]], *, header: bool
) -> CdrPlan | None:
    """Compile the walk of a ``ros2msg`` schema for the mapped field paths.

    Parameters
    ----------
    schema_name
        The schema's name (``vahead_msgs/msg/RadarTarget``).
    schema_text
        Its concatenated ``.msg`` definition, as embedded in MCAP.
    fields
        The mapped field paths and whether each is a text signal.
    header
        Also gather ``header.stamp`` (a signal with ``time = "header"``).

    Returns
    -------
    CdrPlan or None
        None when the layout or a path is not one the fast path handles (the library then
        decodes the channel and reports any map mistake).
    """
    msgdefs = _msgdefs(schema_name, schema_text)
    if msgdefs is None or schema_name not in msgdefs:
        return None
    ops: list[_Op] = []
    sizes: dict[tuple[str | int, ...], int] = {}
    if not _flatten(msgdefs[schema_name], msgdefs, (), ops, sizes):
        return None
    by_path = {op.path: i for i, op in enumerate(ops) if op.kind in ("prim", "string", "array")}
    outputs: dict[str, _Output] = {}
    for path, text in fields:
        out = _locate(path.steps, ops, by_path, sizes, text)
        if out is None:
            return None
        outputs[path.text] = out
    stamps: tuple[_Output, _Output] | None = None
    if header:
        sec = _locate(("header", "stamp", "sec"), ops, by_path, sizes, False)
        nsec = _locate(("header", "stamp", "nanosec"), ops, by_path, sizes, False)
        if sec is None or nsec is None:
            return None
        if ops[sec.op].type not in _INTEGERS or ops[nsec.op].type not in _INTEGERS:
            return None
        stamps = (sec, nsec)
    return CdrPlan(schema_name=schema_name, ops=tuple(ops), outputs=outputs, header=stamps)


# --------------------------------------------------------------------------- compiling


def _msgdefs(schema_name: str, schema_text: str) -> dict[str, Any] | None:
    """Message definitions by name, built as ``mcap_ros2.generate_dynamic`` builds them."""
    if _LIBRARY_PARSER is None:
        return None
    time_definition, for_each_msgdef = _LIBRARY_PARSER
    msgdefs: dict[str, Any] = {
        "builtin_interfaces/Time": time_definition,
        "builtin_interfaces/Duration": time_definition,
    }

    def handle(name: str, short_name: str, msgdef: Any) -> None:
        msgdefs[name] = msgdef
        msgdefs[short_name] = msgdef

    try:
        for_each_msgdef(schema_name, schema_text, handle)
    except Exception:  # a definition the parser rejects: the library reports it
        return None
    return msgdefs


def _flatten(
    msgdef: Any,
    msgdefs: dict[str, Any],
    prefix: tuple[str | int, ...],
    ops: list[_Op],
    sizes: dict[tuple[str | int, ...], int],
) -> bool:
    """Append the walk of one message to ``ops``; False if a field cannot be walked as a block."""
    if not msgdef.fields:
        # An empty message carries one uint8 (ROS 2's structure_needs_at_least_one_member).
        ops.append(_Op(kind="prim", type="uint8", size=1, count=1, path=(*prefix, "")))
        return True
    for fld in msgdef.fields:
        ftype = fld.type
        path = (*prefix, fld.name)
        # The library's test: a fixed array has its size, anything else a uint32 count.
        fixed = (
            bool(ftype.is_array and ftype.is_fixed_size_array()) and ftype.array_size is not None
        )
        if not ftype.is_primitive_type():
            nested = msgdefs.get(f"{ftype.pkg_name}/{ftype.type}")
            if nested is None:
                return False
            if not ftype.is_array:
                if not _flatten(nested, msgdefs, path, ops, sizes):
                    return False
                continue
            if not fixed or ftype.array_size > _MAX_UNROLL:
                return False  # a sequence of messages: element layouts vary per message
            sizes[path] = int(ftype.array_size)
            for j in range(int(ftype.array_size)):
                if not _flatten(nested, msgdefs, (*path, j), ops, sizes):
                    return False
            continue
        if ftype.type == "string":
            if ftype.is_array:
                return False
            ops.append(_Op(kind="string", type="string", size=0, count=1, path=path))
            continue
        if ftype.type not in _PRIMITIVES:
            return False  # wstring: the library cannot decode it either
        size = _PRIMITIVES[ftype.type].itemsize
        if not ftype.is_array:
            ops.append(_Op(kind="prim", type=ftype.type, size=size, count=1, path=path))
        elif fixed:
            sizes[path] = int(ftype.array_size)
            ops.append(
                _Op(
                    kind="array", type=ftype.type, size=size, count=int(ftype.array_size), path=path
                )
            )
        else:
            ops.append(_Op(kind="seq", type=ftype.type, size=size, count=0, path=path))
    return True


def _locate(
    steps: tuple[str | int, ...],
    ops: list[_Op],
    by_path: dict[tuple[str | int, ...], int],
    sizes: dict[tuple[str | int, ...], int],
    text: bool,
) -> _Output | None:
    """The output of a field path, or None when it does not end at a single value."""
    prefix: tuple[str | int, ...] = ()
    for step in steps:
        if isinstance(step, int):
            size = sizes.get(prefix)
            if size is None:
                return None
            index = step + size if step < 0 else step
            if not 0 <= index < size:
                return None
            prefix = (*prefix, index)
        else:
            prefix = (*prefix, step)
    if prefix in by_path:
        op = ops[by_path[prefix]]
        if op.kind == "array":
            return None  # the whole array is not a value
        if (op.kind == "string") != text:
            return None  # text in a number signal or a number in a text signal: library path
        return _Output(op=by_path[prefix], element=0, text=text)
    parent = prefix[:-1]
    last = prefix[-1] if prefix else None
    if text or not isinstance(last, int) or parent not in by_path:
        return None
    op = ops[by_path[parent]]
    if op.kind != "array" or op.type in ("uint8", "byte"):
        return None  # the library gives bytes there, which a path cannot index
    return _Output(op=by_path[parent], element=last, text=False)


# --------------------------------------------------------------------------- running


def _align(cursor: IntArray, size: int) -> IntArray:
    """Align offsets to ``size`` counted from the end of the 4-byte encapsulation header."""
    if size <= 1:
        return cursor
    return 4 + (cursor - 4 + (size - 1)) // size * size


def _gather(buf: ByteArray, pos: IntArray, op: _Op, order: Literal["<", ">"]) -> npt.NDArray[Any]:
    """The (m, count) values of one op at byte offsets ``pos``."""
    item = _PRIMITIVES[op.type]
    size = item.itemsize
    width = size * op.count
    idx = pos[:, None] + np.arange(width, dtype=np.int64)
    raw = np.ascontiguousarray(buf[idx])
    dtype = item.newbyteorder(order) if size > 1 else item
    return raw.view(dtype).reshape(pos.size, op.count)


def _gather_u4(buf: ByteArray, pos: IntArray, order: Literal["<", ">"]) -> IntArray:
    idx = pos[:, None] + np.arange(4, dtype=np.int64)
    raw = np.ascontiguousarray(buf[idx])
    return raw.view(np.dtype("u4").newbyteorder(order)).reshape(pos.size).astype(np.int64)


def _strings(data: bytes, starts: IntArray, chars: IntArray) -> list[str] | None:
    """The strings at ``starts`` of ``chars`` bytes each; None if one is not valid UTF-8.

    Equal byte strings give one shared str object: a track id or class repeats over
    thousands of messages, and a 10 h drive would otherwise hold millions of copies.
    """
    memo: dict[bytes, str] = {}
    out: list[str] = []
    try:
        for s, n in zip(starts.tolist(), chars.tolist(), strict=True):
            raw = data[s : s + n]
            text = memo.get(raw)
            if text is None:
                text = memo[raw] = raw.decode("utf-8")
            out.append(text)
    except UnicodeDecodeError:
        return None
    return out


def _valid_utf8(data: bytes, buf: ByteArray, starts: IntArray, chars: IntArray) -> bool:
    """Whether every string decodes (only those with a byte ≥ 0x80 are tried)."""
    total = int(chars.sum())
    if total == 0:
        return True
    ends = np.cumsum(chars)
    owner = np.repeat(np.arange(chars.size), chars)
    offsets = np.arange(total, dtype=np.int64) - np.repeat(ends - chars, chars) + starts[owner]
    high = np.flatnonzero(buf[offsets] >= 0x80)
    if high.size == 0:
        return True
    which = np.unique(owner[high])
    return _strings(data, starts[which], chars[which]) is not None


def _as_float(values: npt.NDArray[Any], ros_type: str) -> npt.NDArray[np.float64]:
    """Numbers as the collector stores them: float(value), bool as 0/1."""
    if ros_type == "bool":
        return np.asarray(values != 0, dtype=np.float64)
    return np.asarray(values, dtype=np.float64)


def _empty(text: bool) -> npt.NDArray[Any]:
    return np.zeros(0, dtype=object) if text else np.zeros(0)
