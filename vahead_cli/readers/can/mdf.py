"""ASAM MDF 4 CAN bus logging (``.mf4``), read with asammdf.

Bus-logging files (ASAM MDF 4.1 "bus logging", as CSS Electronics, Vector and python-can's
``MF4Writer`` write them) keep raw frames in channel groups holding ``CAN_DataFrame`` with the
sub-channels ``.ID``, ``.IDE``, ``.BusChannel``, ``.DataLength`` (or ``.DLC``) and
``.DataBytes``. Every such group is read in chunks of :data:`~.frames.CHUNK_FRAMES` records
(``MDF.get(..., record_offset, record_count)``); ``CAN_RemoteFrame`` and ``CAN_ErrorFrame``
groups are only counted.

Why raw frames and not ``MDF.extract_bus_logging``: on the CSS Electronics logs that
function (asammdf 8.8) decodes 11-bit frames as J1939 messages (every standard frame
0x001–0x0FF of ``2F6913DB/00000001.MF4`` becomes TSC1, PGN 0, with a J1939 DBC holding TSC1),
it does not reassemble TP (BAM) multi-packet messages (EC1 in ``FCBF0606`` yields nothing), it
decodes with canmatrix rather than cantools, and it builds every decoded signal of every DBC
message in memory. Reading the frames and decoding them here (:mod:`.dbc`, :mod:`.j1939`)
avoids all four.

Clock: the header block's start time ``abs_time`` [ns, UTC] plus each record's time
stamp [s]. A header with the "local time" flag has a wall-clock time without zone; it is read
as if it were UTC and a warning says so. A start before 2001 is no calendar clock
(:data:`~.frames.EARLIEST_CLOCK_NS`): times are then relative.

Damage: a file asammdf cannot open, or whose CAN groups hold fewer records than their
channel group declares (a truncated recording), raises :class:`CorruptLogError`; with
``recover`` the records present are read and a warning says how many are missing.
"""

from __future__ import annotations

import gc
import importlib
import traceback
from collections.abc import Iterator
from pathlib import Path
from typing import Any, Final

import numpy as np

from vahead_cli.errors import CorruptLogError, InputFileError, first_line
from vahead_cli.readers.can.frames import (
    CHUNK_FRAMES,
    EARLIEST_CLOCK_NS,
    FD_LENGTHS,
    FrameChunk,
    SourceInfo,
    import_asammdf,
)
from vahead_cli.readers.quiet import quiet_libraries

_FRAME: Final = "CAN_DataFrame"
#: asammdf's header flag: ``abs_time`` is local wall-clock time without a zone.
_LOCAL_TIME_FLAG: Final = 1


def read_mdf_frames(
    path: Path, where: str, info: SourceInfo, *, recover: bool
) -> Iterator[FrameChunk]:
    """Yield the data frames of an MDF 4 bus-logging file, group by group, in chunks.

    Parameters
    ----------
    path
        The file.
    where
        The path as given, for messages.
    info
        Filled with the clock, library and counts.
    recover
        Read what a truncated file holds instead of failing.

    Raises
    ------
    CorruptLogError
        asammdf cannot open or read the file, or it is truncated (without ``recover``).
    InputFileError
        The file has no CAN bus-logging groups.
    """
    asammdf = import_asammdf()
    _guard_vlsd_extract()
    with path.open("rb") as f:
        if f.read(8) == b"UnFinMF ":
            info.warnings.append(
                f"{where}: unfinished MDF (the logger did not close it); asammdf read "
                "what it could finalise"
            )
    mdf = _open(asammdf, path, where)
    try:
        header = mdf.header
        info.library = f"asammdf {asammdf.__version__}"
        info.profile = f"MDF {mdf.version}"
        start_ns = int(getattr(header, "abs_time", 0))
        if int(getattr(header, "time_flags", 0)) & _LOCAL_TIME_FLAG:
            info.warnings.append(
                f"{where}: the MDF start time is local wall-clock time without a time zone; "
                "it is read as UTC"
            )
        info.relative = start_ns < EARLIEST_CLOCK_NS
        info.header_start_ns = None if info.relative else start_ns
        groups = _frame_groups(mdf)
        if not groups:
            listing = ", ".join(_group_names(mdf)[:8]) or "none"
            raise InputFileError(
                f"{where}: MDF {mdf.version} without CAN bus-logging groups (CAN_DataFrame); "
                f"its channel groups: {listing}"
            )
        info.declared_frames = sum(int(mdf.groups[i].channel_group.cycles_nr) for i in groups)
        for group in mdf.groups:
            names = {str(c.name) for c in group.channels}
            cycles = int(group.channel_group.cycles_nr)
            if "CAN_RemoteFrame" in names:
                info.remote_frames += cycles
            if "CAN_ErrorFrame" in names:
                info.error_frames += cycles
        base = 0 if info.relative else start_ns
        missing = 0
        for index in groups:
            declared = int(mdf.groups[index].channel_group.cycles_nr)
            got = 0
            for chunk in _group_chunks(mdf, index, base, where):
                got += len(chunk)
                yield chunk
            missing += max(0, declared - got)
        if missing:
            text = (
                f"{where}: truncated MDF: {missing} of {info.declared_frames} CAN frames its "
                "channel groups declare are missing"
            )
            if not recover:
                raise CorruptLogError(
                    f"{text}; --recover reads the {info.declared_frames - missing} present"
                )
            info.warnings.append(f"{text}; read the frames present (--recover)")
    finally:
        mdf.close()


def _guard_vlsd_extract() -> None:
    """Check the offsets asammdf hands its C ``extract`` before it reads VLSD samples.

    ``asammdf.blocks.cutils.extract`` reads each variable-length sample (CSS Electronics
    loggers store ``CAN_DataFrame.DataBytes`` so) at an offset taken from the records,
    without bounds checks: one flipped bit in a record crashed the process with SIGSEGV.
    The offsets and the sizes they point at are checked against the signal data first.
    """
    mdf_v4: Any = importlib.import_module("asammdf.blocks.mdf_v4")
    original = mdf_v4.extract
    if getattr(original, "vahead_checked", False):
        return

    def extract(signal_data: bytes, is_byte_array: bool, *offsets: Any) -> Any:
        if offsets and offsets[0] is not None:
            _check_vlsd_offsets(signal_data, offsets[0])
        return original(signal_data, is_byte_array, *offsets)

    extract.vahead_checked = True  # type: ignore[attr-defined]  # marks the wrapper
    mdf_v4.extract = extract


def _check_vlsd_offsets(signal_data: bytes, offsets: Any) -> None:
    """ValueError unless every ``u32 size, bytes`` sample at ``offsets`` lies in the data."""
    where = np.asarray(offsets).astype(np.int64, casting="unsafe")
    if where.size == 0:
        return
    buf = np.frombuffer(signal_data, dtype=np.uint8)
    if int(where.min()) < 0 or int(where.max()) + 4 > len(buf):
        raise ValueError(f"VLSD sample offset outside the {len(buf)} bytes of signal data")
    sizes = sum(buf[where + k].astype(np.int64) << (8 * k) for k in range(4))
    if int((where + 4 + sizes).max()) > len(buf):
        raise ValueError(f"VLSD sample longer than the {len(buf)} bytes of signal data")


def _frame_groups(mdf: Any) -> list[int]:
    out = []
    for i, group in enumerate(mdf.groups):
        names = {str(c.name) for c in group.channels}
        if f"{_FRAME}.ID" in names and f"{_FRAME}.DataBytes" in names:
            out.append(i)
    return out


def _group_names(mdf: Any) -> list[str]:
    names = []
    for group in mdf.groups:
        acq = str(getattr(group.channel_group, "acq_name", "") or "")
        channels = [str(c.name) for c in group.channels[:3]]
        names.append(acq or "/".join(channels) or "(empty)")
    return names


def _group_chunks(mdf: Any, index: int, base_ns: int, where: str) -> Iterator[FrameChunk]:
    names = {str(c.name) for c in mdf.groups[index].channels}
    declared = int(mdf.groups[index].channel_group.cycles_nr)
    offset = 0
    while offset < declared:
        count = min(CHUNK_FRAMES, declared - offset)
        try:
            with quiet_libraries(stdout=True):
                chunk = _chunk(mdf, names, index, offset, count, base_ns)
        except CorruptLogError:
            raise
        except Exception as err:  # asammdf has no error base class for damaged data blocks
            raise CorruptLogError(
                f"{where}: cannot read CAN group {index}: {first_line(err)}"
            ) from err
        if chunk is None:
            return
        yield chunk
        offset += len(chunk)
        if len(chunk) < count:
            return


def _chunk(
    mdf: Any, names: set[str], index: int, offset: int, count: int, base_ns: int
) -> FrameChunk | None:
    """Records ``offset`` to ``offset + count`` of CAN group ``index`` (None: no more)."""
    ident = mdf.get(f"{_FRAME}.ID", group=index, record_offset=offset, record_count=count)
    raw_ids = np.asarray(ident.samples).astype(np.uint64)
    n = len(raw_ids)
    if n == 0:
        return None
    t_s = np.asarray(ident.timestamps, dtype=np.float64)
    data = _payloads(
        mdf.get(
            f"{_FRAME}.DataBytes", group=index, record_offset=offset, record_count=count
        ).samples,
        n,
    )
    if f"{_FRAME}.IDE" in names:
        ide = _channel(mdf, f"{_FRAME}.IDE", index, offset, count).astype(np.bool_)
    else:
        ide = (raw_ids & np.uint64(0x80000000)) != 0
    bus = (
        _channel(mdf, f"{_FRAME}.BusChannel", index, offset, count).astype(np.int64)
        if f"{_FRAME}.BusChannel" in names
        else np.ones(n, dtype=np.int64)
    )
    lengths = _lengths(mdf, names, index, offset, count, data.shape[1])
    return FrameChunk(
        t_ns=base_ns + np.round(t_s * 1e9).astype(np.int64),
        bus=bus[:n],
        can_id=(raw_ids & np.uint64(0x1FFFFFFF)).astype(np.uint32),
        extended=ide[:n],
        lengths=np.minimum(lengths[:n], data.shape[1]),
        data=data[:n],
    )


def _channel(mdf: Any, name: str, index: int, offset: int, count: int) -> np.ndarray[Any, Any]:
    return np.asarray(mdf.get(name, group=index, record_offset=offset, record_count=count).samples)


def _lengths(
    mdf: Any, names: set[str], index: int, offset: int, count: int, width: int
) -> np.ndarray[Any, Any]:
    if f"{_FRAME}.DataLength" in names:
        return _channel(mdf, f"{_FRAME}.DataLength", index, offset, count).astype(np.int64)
    if f"{_FRAME}.DLC" in names:
        dlc = _channel(mdf, f"{_FRAME}.DLC", index, offset, count).astype(np.int64)
        fd = np.asarray((0, *range(1, 9), *FD_LENGTHS), dtype=np.int64)
        out: np.ndarray[Any, Any] = fd[np.clip(dlc, 0, 15)]
        return out
    return np.full(count, width, dtype=np.int64)


def _payloads(samples: Any, n: int) -> np.ndarray[Any, Any]:
    """DataBytes as a zero-padded (frames, ≥ 8) uint8 array (fixed or variable length)."""
    array = np.asarray(samples)
    if array.dtype == np.uint8 and array.ndim == 2:
        if array.shape[1] >= 8:
            return array
        return np.pad(array, ((0, 0), (0, 8 - array.shape[1])))
    rows = (
        [bytes(r) for r in array.tolist()] if array.dtype == object else [bytes(r) for r in array]
    )
    width = max(8, max((len(r) for r in rows), default=0))
    out = np.zeros((n, width), dtype=np.uint8)
    for i, row in enumerate(rows[:n]):
        out[i, : len(row)] = np.frombuffer(row, dtype=np.uint8)
    return out


def _open(asammdf: Any, path: Path, where: str) -> Any:
    with quiet_libraries(stdout=True):  # also its failing MDF4.__del__ while gc runs
        try:
            return asammdf.MDF(str(path))
        except Exception as err:  # asammdf raises MdfException, ValueError, struct.error, ...
            # drop the half-built object now, while its failing __del__ is silenced
            traceback.clear_frames(err.__traceback__)
            gc.collect()
            raise CorruptLogError(
                f"{where}: asammdf cannot open the MDF file: {first_line(err)}"
            ) from err
