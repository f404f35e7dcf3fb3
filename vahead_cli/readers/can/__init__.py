"""CAN logs as drive input: ASAM MDF 4, Vector BLF/ASC and candump, decoded with DBC files.

Entry points (used by :func:`vahead_cli.readers.read_drive`; see ``docs/can.md``)::

    from vahead_cli.readers.can import load_databases, plan_signals, read_can_file

    db = load_databases(["truck.dbc"])                 # + vahead's J1939 DBC, last
    plan = plan_signals(signal_map, db, strict=True)   # which DBC signals the map needs
    result = read_can_file(path, "mdf", plan, where="drive.mf4", recover=False)
    result.samples["ego_speed_mps"].arrays()           # (t_ns, t_ns, values)

Modules: :mod:`.mdf` (asammdf), :mod:`.logs` (python-can BLF/ASC/candump), :mod:`.frames`
(frame chunks and the clock rule), :mod:`.j1939` (PGN, not-available codes, TP
reassembly), :mod:`.dbc` (database stack, frame matching, vectorised decoding),
:mod:`.plan` (signal map → DBC signals), :mod:`.collect` (frames → samples),
:mod:`.builtin_map` (the standard J1939 parameters). asammdf, python-can and cantools are
the ``[can]`` extra and are imported only when a CAN log or DBC is read.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Final

from vahead_cli.readers.can.builtin_map import BUILTIN_GROUPS, BUILTIN_RULES
from vahead_cli.readers.can.collect import CanCollector, CanSignalSamples
from vahead_cli.readers.can.dbc import CanDatabase, load_databases, shipped_dbc_path
from vahead_cli.readers.can.frames import FrameChunk, SourceInfo
from vahead_cli.readers.can.plan import CanPlan, plan_signals
from vahead_cli.readers.collect import FileInventory
from vahead_cli.readers.progress import Progress
from vahead_cli.readers.quiet import quiet_libraries

#: The CAN log formats (``detect_format`` names).
CAN_FORMATS: Final = ("mdf", "blf", "asc", "candump")


@dataclass(frozen=True, kw_only=True)
class CanFileRead:
    """What one CAN log gave."""

    inventory: FileInventory
    samples: dict[str, CanSignalSamples]
    #: The file has no calendar clock (times count from its start).
    relative: bool


def read_can_file(
    path: Path,
    fmt: str,
    plan: CanPlan,
    *,
    where: str,
    recover: bool = False,
    progress: bool = False,
) -> CanFileRead:
    """Read one CAN log through the plan.

    Parameters
    ----------
    path
        The file.
    fmt
        One of :data:`CAN_FORMATS`.
    plan
        Targets and databases (:func:`plan_signals`).
    where
        The path as given, for messages.
    recover
        Read the intact part of a truncated or damaged file instead of failing.
    progress
        Show a progress bar (frames) on a terminal.

    Raises
    ------
    CorruptLogError
        Damaged or truncated file (without ``recover``).
    InputFileError
        An MDF file without CAN bus-logging groups.
    MissingExtraError
        asammdf / python-can not installed.
    """
    info = SourceInfo(format=fmt)
    collector = CanCollector(plan, where)
    frames = _frames(path, fmt, where, info, recover=recover)
    with quiet_libraries(), Progress(where, total=None, enabled=progress, unit="frame") as bar:
        for chunk in frames:
            collector.add(chunk)
            bar.update(len(chunk))
    collector.finish()
    if collector.frames == 0:
        info.notes.append("no CAN data frames")
    inventory = collector.inventory(where, fmt, info)
    return CanFileRead(inventory=inventory, samples=collector.samples(), relative=info.relative)


def _frames(
    path: Path, fmt: str, where: str, info: SourceInfo, *, recover: bool
) -> Iterator[FrameChunk]:
    if fmt == "mdf":
        from vahead_cli.readers.can.mdf import read_mdf_frames

        return read_mdf_frames(path, where, info, recover=recover)
    from vahead_cli.readers.can import logs

    readers = {
        "blf": logs.read_blf_frames,
        "asc": logs.read_asc_frames,
        "candump": logs.read_candump_frames,
    }
    return readers[fmt](path, where, info, recover=recover)


__all__ = [
    "BUILTIN_GROUPS",
    "BUILTIN_RULES",
    "CAN_FORMATS",
    "CanDatabase",
    "CanFileRead",
    "CanPlan",
    "CanSignalSamples",
    "load_databases",
    "plan_signals",
    "read_can_file",
    "shipped_dbc_path",
]
