"""Small helpers several test modules share (drive builders live in synth.py and
test_readers_logs.py)."""

from __future__ import annotations

import pandas as pd

from vahead_cli.cli.main import main
from vahead_cli.frame.drive import DriveFrame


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
