"""Small helpers several test modules share (drive builders live in synth.py and
test_readers_logs.py)."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any, Final

import pandas as pd

from vahead_cli.cli.main import main
from vahead_cli.frame.drive import DriveFrame
from vahead_cli.simulate import SimulatedDrive, scenario_from_dict, simulate, write_drive

#: The columns of a drive with nothing optional (own speed, road grade, one radar target's id,
#: range and range rate), in the canonical order.
CORE_COLUMNS: Final[tuple[str, ...]] = (
    "ego_speed_mps",
    "road_grade_pct",
    "target_id",
    "target_range_m",
    "target_range_rate_mps",
)
#: 20 min of the thesis road without cut-ins or slower traffic: the own truck follows the
#: thesis's truck and otherwise drives on its own.
QUIET_THESIS_DRIVE: Final[Mapping[str, Any]] = {
    "base": "thesis",
    "duration_s": 1200.0,
    "traffic": {"cut_ins": 0, "slow_vehicles": 0},
}


def exit_status(args: list[str]) -> int:
    """Run ``vahead ARGS`` in process; its exit status (returned or raised, 0 for none)."""
    try:
        code = main(args)
    except SystemExit as done:
        code = done.code
    return code if isinstance(code, int) else 0


def assert_same_frame(a: DriveFrame, b: DriveFrame) -> None:
    """The two frames' tables are equal to 1e-12 relative, 1e-9 absolute."""
    pd.testing.assert_frame_equal(a.data, b.data, check_exact=False, rtol=1e-12, atol=1e-9)


def quiet_thesis_drive(changes: Mapping[str, Any], seed: int) -> SimulatedDrive:
    """:data:`QUIET_THESIS_DRIVE` with the top-level keys of ``changes`` replaced, simulated."""
    scenario = scenario_from_dict({**QUIET_THESIS_DRIVE, **changes}, where="test")
    return simulate(scenario, seed=seed)


def write_quiet_drive(
    tmp_path: Path, changes: Mapping[str, Any], seed: int
) -> tuple[SimulatedDrive, Path]:
    """:func:`quiet_thesis_drive` written as ``tmp_path/drive.csv`` (with its truth files)."""
    drive = quiet_thesis_drive(changes, seed)
    return drive, write_drive(drive, tmp_path / "drive.csv").path
