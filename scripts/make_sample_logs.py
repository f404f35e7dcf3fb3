"""Regenerate ``sample_logs/`` and the bundled sample drive reproducibly.

    python scripts/make_sample_logs.py [--out sample_logs]

Every drive is simulated with seed 0. The script fails when a file exceeds 8 MB or all of
them together exceed 30 MB (the repository's budget for sample data) and prints each size.
"""

from __future__ import annotations

import argparse
import shutil
import sys
from pathlib import Path

from vahead_cli.simulate import load_scenario, simulate, write_drive

ROOT = Path(__file__).resolve().parents[1]
#: Size limits [bytes] (1 MB = 10⁶ bytes).
MAX_FILE_BYTES = 8_000_000
MAX_TOTAL_BYTES = 30_000_000

#: (scenario, output name, format)
SAMPLES = (
    ("thesis", "thesis_route.mcap", "mcap-ros2"),
    ("thesis", "thesis_route.csv.gz", "csv"),
    ("truck-a", "truck_a.mcap", "mcap-ros2"),
    ("truck-b", "truck_b.mcap", "mcap-ros2"),
    ("truck-c", "truck_c.mcap", "mcap-ros2"),
    ("short", "short_ros1.bag", "ros1"),
    ("short", "short_ros2_sqlite3", "ros2-sqlite3"),
    ("short", "short_ros2_mcap", "ros2-mcap"),
    ("short", "short_json.mcap", "mcap-json"),
)


def main(argv: list[str] | None = None) -> int:
    """Write every sample; return 1 if a size limit is exceeded."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=ROOT / "sample_logs")
    parser.add_argument("--package", type=Path, default=ROOT / "vahead_cli" / "sample")
    args = parser.parse_args(argv)
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    drives = {}
    for scenario, name, fmt in SAMPLES:
        if scenario not in drives:
            drives[scenario] = simulate(load_scenario(scenario), seed=0)
        written = write_drive(drives[scenario], out / name, fmt, gzip_truth_csv=True)
        print(f"{scenario:8} -> {written.path.name} ({fmt})")
    args.package.mkdir(parents=True, exist_ok=True)
    for name in ("thesis_route.mcap", "thesis_route.truth.json"):
        shutil.copyfile(out / name, args.package / name)
    return _check_sizes(out)


def _check_sizes(out: Path) -> int:
    files = sorted(p for p in out.rglob("*") if p.is_file() and p.name != "README.md")
    total = 0
    status = 0
    for path in files:
        size = path.stat().st_size
        total += size
        flag = "  TOO BIG" if size > MAX_FILE_BYTES else ""
        status |= bool(flag)
        print(f"{size / 1e6:8.2f} MB  {path.relative_to(out)}{flag}")
    print(f"{total / 1e6:8.2f} MB  in all (limit {MAX_TOTAL_BYTES / 1e6:.0f} MB)")
    if total > MAX_TOTAL_BYTES:
        status = 1
    return status


if __name__ == "__main__":
    sys.exit(main())
