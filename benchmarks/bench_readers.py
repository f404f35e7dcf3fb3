"""Read speed per format: ``read_drive`` beside the same library's bare iteration.

    python benchmarks/bench_readers.py [--duration-s 900] [--seed 0] [--repeat 3] [--memory]

Simulates a drive (scenario ``thesis`` cut to ``--duration-s``), writes it in every format
with the simulator's writers into a temporary folder, then per format prints:

* bare: the library alone iterating and decoding every message (mcap + mcap_ros2 decoder
  factory / ``json.loads``; rosbags ``AnyReader.messages`` + ``deserialize``; pandas
  ``read_csv``) — the floor any reader built on it can reach;
* read_drive: the whole reader path (detect, decode the mapped topics, field paths, merge,
  align onto the 20 Hz clock, validate);
* both as messages per second (CSV: rows per second) and the ratio.

With ``--memory`` it also prints the peak traced memory of ``read_drive`` (tracemalloc) next
to the file size. Best of ``--repeat`` runs. Numbers go into docs/readers.md ("Speed").
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import tempfile
import tracemalloc
from collections.abc import Callable
from pathlib import Path

import pandas as pd
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory as Ros2DecoderFactory
from rosbags.highlevel import AnyReader

from _common import LOG_NAMES, best_of, size_mb
from vahead_cli.readers import read_drive
from vahead_cli.simulate import FORMATS, builtin_scenario, simulate, write_drive


def bare_mcap_ros2(path: Path) -> int:
    """Iterate and decode every message with mcap + mcap_ros2."""
    with path.open("rb") as f:
        reader = make_reader(f, decoder_factories=[Ros2DecoderFactory()])
        return sum(1 for _ in reader.iter_decoded_messages(log_time_order=False))


def bare_mcap_json(path: Path) -> int:
    """Iterate every message with mcap and ``json.loads`` it."""
    with path.open("rb") as f:
        reader = make_reader(f)
        return sum(
            1 for _, _, m in reader.iter_messages(log_time_order=False) if json.loads(m.data)
        )


def bare_rosbags(path: Path) -> int:
    """Iterate and deserialize every message with rosbags' AnyReader."""
    count = 0
    with AnyReader([path]) as reader:
        for connection, _, raw in reader.messages():
            reader.deserialize(raw, connection.msgtype)
            count += 1
    return count


def bare_csv(path: Path) -> int:
    """Parse the whole CSV with pandas."""
    return len(pd.read_csv(path))


BARE: dict[str, Callable[[Path], int]] = {
    "csv": bare_csv,
    "mcap-ros2": bare_mcap_ros2,
    "mcap-json": bare_mcap_json,
    "ros1": bare_rosbags,
    "ros2-sqlite3": bare_rosbags,
    "ros2-mcap": bare_rosbags,
}


def main() -> None:
    """Run the benchmark and print a table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration-s", type=float, default=900.0)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--memory", action="store_true", help="also trace peak memory")
    args = parser.parse_args()
    scenario = dataclasses.replace(builtin_scenario("thesis"), duration_s=args.duration_s)
    drive = simulate(scenario, seed=args.seed)
    messages = sum(len(t) for t in drive.topics)
    print(f"drive: {drive.duration_s:.0f} s, {messages} messages on {len(drive.topics)} topics")
    header = f"{'format':13} {'MB':>6} {'bare [s]':>9} {'bare msg/s':>11} {'read [s]':>9}"
    header += f" {'read msg/s':>11} {'read/bare':>9}"
    if args.memory:
        header += f" {'peak MB':>8}"
    print(header)
    with tempfile.TemporaryDirectory() as tmp:
        for fmt in FORMATS:
            path = write_drive(drive, Path(tmp) / LOG_NAMES[fmt], fmt).path
            units = BARE[fmt](path)  # warm up, and count what the library sees
            bare_s = best_of(args.repeat, lambda p=path, f=fmt: BARE[f](p))
            read_s = best_of(args.repeat, lambda p=path: read_drive([p]))
            line = (
                f"{fmt:13} {size_mb(path):6.1f} {bare_s:9.3f} {units / bare_s:11.0f} "
                f"{read_s:9.3f} {units / read_s:11.0f} {read_s / bare_s:9.2f}"
            )
            if args.memory:
                tracemalloc.start()
                read_drive([path])
                _, peak = tracemalloc.get_traced_memory()
                tracemalloc.stop()
                line += f" {peak / 1e6:8.1f}"
            print(line)
    print("CSV units are rows (one per distinct sensor stamp), the others messages.")


if __name__ == "__main__":
    main()
