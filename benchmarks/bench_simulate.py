"""Time to simulate and write one hour of drive, per output format.

    python benchmarks/bench_simulate.py [--duration-s 3600] [--seed 0]

Prints the simulation time, then for each format the time to write the log alone and with
its two truth files, and the sizes. Times are CPU seconds of this process (``process_time``),
which other jobs on a shared machine disturb less than wall-clock time; wall time is printed
for the whole run. Numbers go into docs/simulator.md ("Speed").
"""

from __future__ import annotations

import argparse
import dataclasses
import tempfile
import time
from pathlib import Path

from _common import LOG_NAMES, size_mb
from vahead_cli.simulate import FORMATS, builtin_scenario, simulate, truth_frame, write_drive
from vahead_cli.simulate.writers import _TRUTH_FORMATS, _WRITERS, _decimals, _write_table


def main() -> None:
    """Run the benchmark and print a table."""
    wall0 = time.perf_counter()
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration-s", type=float, default=3600.0)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    scenario = dataclasses.replace(builtin_scenario("thesis"), duration_s=args.duration_s)
    t0 = time.process_time()
    drive = simulate(scenario, seed=args.seed)
    sim_s = time.process_time() - t0
    messages = sum(len(t) for t in drive.topics)
    print(f"simulate {drive.duration_s:.0f} s of drive ({messages} messages): {sim_s:.2f} s")
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp)
        t0 = time.process_time()
        _write_table(
            truth_frame(drive),
            out / "truth.csv",
            time_decimals=_decimals(drive),
            formats=_TRUTH_FORMATS,
        )
        truth_s = time.process_time() - t0
        print(f"truth files alone: {truth_s:.2f} s ({size_mb(out / 'truth.csv'):.1f} MB csv)")
        print(f"{'format':14} {'log [s]':>8} {'+truth [s]':>10} {'sim+all [s]':>11} {'MB':>7}")
        for fmt in FORMATS:
            t0 = time.process_time()
            _WRITERS[fmt](drive, out / ("log_" + LOG_NAMES[fmt]))
            log_s = time.process_time() - t0
            t0 = time.process_time()
            written = write_drive(drive, out / LOG_NAMES[fmt], fmt)
            all_s = time.process_time() - t0
            print(
                f"{fmt:14} {log_s:8.2f} {all_s:10.2f} {sim_s + all_s:11.2f} "
                f"{size_mb(written.path):7.2f}"
            )
    print(f"wall time of the whole benchmark: {time.perf_counter() - wall0:.1f} s")


if __name__ == "__main__":
    main()
