"""The executor batch and regress share (``vahead_cli.apps.executor``)."""

from __future__ import annotations

import os

from vahead_cli.apps.executor import default_jobs, execute, one_line


def _square(x: int) -> int:
    """A task: dies (as on an out-of-memory kill) for 13, else squares."""
    if x == 13:
        os._exit(13)
    return x * x


def _failed(task: int, reason: str, error_type: str) -> int:
    return -task if error_type == "WorkerDied" and "worker process died" in reason else 0


def test_every_task_gets_one_record_inline_and_in_a_pool() -> None:
    inline = execute([1, 2, 3], _square, _failed, jobs=1)
    assert inline.runner == "this process"
    assert sorted(inline.finished) == [(1, 1), (2, 4), (3, 9)]
    pool = execute([1, 2, 13, 3, 4], _square, _failed, jobs=2)
    assert pool.runner == "2 local processes"
    # The task that kills its worker is recorded through ``failed``; the others still run.
    assert sorted(pool.finished) == [(1, 1), (2, 4), (3, 9), (4, 16), (13, -13)]


def test_one_line_and_default_jobs() -> None:
    assert one_line("a\n  b\tc ") == "a b c"
    assert 1 <= default_jobs() <= (os.cpu_count() or 1)
