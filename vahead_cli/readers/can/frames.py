"""Raw CAN frames in arrays, the form every CAN log reader yields them in.

A reader (:mod:`.mdf`, :mod:`.logs`) turns its file into :class:`FrameChunk` objects of up to
some ten thousand data frames each and fills a :class:`SourceInfo` with what the file says
about itself (clock, library, remote and error frames, damage). Decoding works on the chunks
(:mod:`.collect`), so memory holds one chunk plus the mapped signals, not the log.

Clock rule (``docs/can.md``): every reader gives frame times in ns. With a calendar clock
(:attr:`SourceInfo.relative` False) they are absolute ns since the Unix epoch, comparable with
MCAP/bag log time; without one (a logger that never had its clock set) they are ns from the
recording start.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Final

import numpy as np
import numpy.typing as npt

from vahead_cli.arrays import BoolArray, ByteArray, IntArray, UIntArray
from vahead_cli.errors import MissingExtraError

#: A clock reading before this instant [ns since the epoch] (2001-09-09T01:46:40Z, 10⁹ s) is
#: taken as "no calendar clock": loggers whose real-time clock was never set start at 0
#: (1970), 1980 or 2000, and no CAN log vahead reads predates 2001.
EARLIEST_CLOCK_NS: Final = 1_000_000_000 * 1_000_000_000
#: Frames per chunk: large enough that array work dominates per-chunk overhead, small enough
#: (a few MB) that a chunk never matters for memory.
CHUNK_FRAMES: Final = 65536
#: CAN FD data length codes 9–15 → payload bytes (ISO 11898-1).
FD_LENGTHS: Final = (12, 16, 20, 24, 32, 48, 64)


@dataclass(frozen=True, kw_only=True)
class FrameChunk:
    """Data frames in time order (within one reader's stream)."""

    #: Frame times [ns] (absolute, or from the recording start: module docstring).
    t_ns: IntArray
    #: Bus channel (1-based, as loggers and MDF number them).
    bus: IntArray
    #: Identifier without flag bits (11 or 29 bits).
    can_id: UIntArray
    #: 29-bit identifier (IDE).
    extended: BoolArray
    #: Payload length [bytes].
    lengths: IntArray
    #: Payloads, zero-padded: (frames, bytes) with at least 8 columns.
    data: ByteArray

    def __len__(self) -> int:
        return len(self.t_ns)

    def take(self, rows: npt.NDArray[np.intp] | BoolArray) -> FrameChunk:
        """The frames at ``rows``."""
        return FrameChunk(
            t_ns=self.t_ns[rows],
            bus=self.bus[rows],
            can_id=self.can_id[rows],
            extended=self.extended[rows],
            lengths=self.lengths[rows],
            data=self.data[rows],
        )


@dataclass(kw_only=True)
class SourceInfo:
    """What a CAN log says about itself; filled by its reader while it reads."""

    format: str
    library: str = ""
    profile: str = ""
    #: Absolute time [ns] of the file's own start (MDF/BLF header, ASC trigger block),
    #: None when the file gives none.
    header_start_ns: int | None = None
    #: No calendar clock: frame times count from the recording start.
    relative: bool = False
    remote_frames: int = 0
    error_frames: int = 0
    #: Frames the file says it holds, when it says (BLF object count, MDF cycle counts).
    declared_frames: int | None = None
    #: Bus channel number -> the name the log gives it (candump interface names).
    bus_names: dict[int, str] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)


def chunk_from_lists(
    t_ns: list[int],
    bus: list[int],
    can_id: list[int],
    extended: list[bool],
    payloads: list[bytes],
) -> FrameChunk:
    """A chunk from per-frame Python lists (the python-can readers' messages)."""
    n = len(t_ns)
    lengths = np.fromiter((len(p) for p in payloads), dtype=np.int64, count=n)
    width = max(8, int(lengths.max(initial=0)))
    if width == 8 and n and bool(np.all(lengths == 8)):
        data = np.frombuffer(b"".join(payloads), dtype=np.uint8).reshape(n, 8).copy()
    else:
        data = np.zeros((n, width), dtype=np.uint8)
        for i, payload in enumerate(payloads):
            if payload:
                data[i, : len(payload)] = np.frombuffer(payload, dtype=np.uint8)
    return FrameChunk(
        t_ns=np.asarray(t_ns, dtype=np.int64),
        bus=np.asarray(bus, dtype=np.int64),
        can_id=np.asarray(can_id, dtype=np.uint32),
        extended=np.asarray(extended, dtype=np.bool_),
        lengths=lengths,
        data=data,
    )


def import_python_can() -> Any:
    """The python-can module, or :class:`MissingExtraError` naming the ``[can]`` extra."""
    try:
        import can
    except ImportError as err:
        raise MissingExtraError("can", "python-can", "reading BLF, ASC and candump logs") from err
    return can


def import_asammdf() -> Any:
    """The asammdf module, or :class:`MissingExtraError` naming the ``[can]`` extra."""
    try:
        import asammdf
    except ImportError as err:
        raise MissingExtraError("can", "asammdf", "reading ASAM MDF CAN logs") from err
    return asammdf
