"""Small helpers several test modules share (drive builders live in synth.py and
test_readers_logs.py)."""

from __future__ import annotations

from vahead_cli.cli.main import main


def exit_status(args: list[str]) -> int:
    """Run ``vahead ARGS`` in process; its exit status (returned or raised, 0 for none)."""
    try:
        code = main(args)
    except SystemExit as done:
        code = done.code
    return code if isinstance(code, int) else 0
