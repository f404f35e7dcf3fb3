"""Readers: MCAP, ROS 1 / ROS 2 bags and CSV into one DriveFrame through the signal map.

Entry points::

    from vahead_cli.readers import read_drive, load_signal_map, inspect_log

    frame = read_drive(["drive.mcap"], signal_map=None, recover=False, progress=False,
                       clock_hz=20.0, need_truth=False, dbc=())
    frame = read_drive(["truck.mf4", "drive.mcap"], dbc=["truck.dbc"])   # CAN + radar/map
    report = inspect_log("drive.mcap")       # InspectReport: .render(), .to_json()

Formats are recognised by their first bytes (:mod:`.detect`); every format goes through
the same signal map (:mod:`.signalmap`), field paths (:mod:`.fieldpath`) and alignment
(:func:`vahead_cli.frame.align.align_signals`). CAN logs (MDF 4, BLF, ASC, candump) are
decoded with DBC files by :mod:`.can`. See ``docs/readers.md`` and ``docs/can.md``.
"""

from vahead_cli.readers.detect import detect_format, detect_inputs
from vahead_cli.readers.inspect import CoverageRow, InspectReport, TopicRow, inspect_log
from vahead_cli.readers.read import read_drive, read_signals, using_dbc
from vahead_cli.readers.signalmap import (
    SignalMap,
    SignalSpec,
    builtin_signal_map,
    load_signal_map,
)

__all__ = [
    "CoverageRow",
    "InspectReport",
    "SignalMap",
    "SignalSpec",
    "TopicRow",
    "builtin_signal_map",
    "detect_format",
    "detect_inputs",
    "inspect_log",
    "load_signal_map",
    "read_drive",
    "read_signals",
    "using_dbc",
]
