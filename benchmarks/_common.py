"""What the benchmark scripts share: timing, sizes and the file name of each log format.

The scripts run as ``python benchmarks/<script>.py``, so this folder is on ``sys.path``.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path

#: The file (or bag folder) name a simulated drive is written to, per output format.
LOG_NAMES = {
    "csv": "drive.csv",
    "mcap-ros2": "drive.mcap",
    "mcap-json": "drive.json.mcap",
    "ros1": "drive.bag",
    "ros2-sqlite3": "drive_sqlite3",
    "ros2-mcap": "drive_mcap",
}


def best_of(repeat: int, run: Callable[[], object]) -> float:
    """Shortest wall time [s] of ``repeat`` runs."""
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        run()
        best = min(best, time.perf_counter() - t0)
    return best


def size_mb(path: Path) -> float:
    """Size [MB] of a file or folder."""
    files = path.rglob("*") if path.is_dir() else [path]
    return sum(p.stat().st_size for p in files if p.is_file()) / 1e6
