"""``vahead simulate``: write a simulated drive with known truth as a log."""

from __future__ import annotations

from pathlib import Path

import click

from vahead_cli.cli.common import NonEmptyPath
from vahead_cli.simulate import FORMATS, format_for_path, load_scenario, simulate, write_drive
from vahead_cli.simulate.writers import CAN_FORMATS


def _size(path: Path) -> int:
    if path.is_dir():
        return sum(p.stat().st_size for p in path.rglob("*") if p.is_file())
    return path.stat().st_size


@click.command(
    "simulate",
    help=(
        "Simulate a drive with known truth and write it as a log.\n\n"
        "The format follows PATH's suffix (.csv, .csv.gz, .mcap = MCAP ROS 2, .bag = ROS 1, "
        "no suffix = ROS 2 bag folder with sqlite3 storage; .mf4 / .blf = the own truck's J1939 "
        "CAN bus only) unless --format names it. The "
        "truth is written beside it: PATH without suffix + .truth.json and .truth.csv."
    ),
)
@click.option(
    "--scenario",
    "scenario_name",
    default="thesis",
    show_default=True,
    metavar="NAME|FILE",
    help="Built-in scenario (thesis, truck-a, truck-b, truck-c, short) or a scenario TOML file.",
)
@click.option(
    "--seed",
    default=0,
    show_default=True,
    type=click.IntRange(min=0),
    help="Seed of all random draws (a non-negative integer).",
)
@click.option(
    "--format",
    "fmt",
    type=click.Choice((*FORMATS, *CAN_FORMATS)),
    default=None,
    help="Output format (default: from the suffix of PATH).",
)
@click.option(
    "--gzip-truth",
    is_flag=True,
    help="Write the per-step truth as .truth.csv.gz (50 rows per second of drive).",
)
@click.option(
    "--out",
    "out",
    required=True,
    type=NonEmptyPath(),
    help="Output file, or folder for ROS 2 bags; parent folders are created.",
)
def command(scenario_name: str, seed: int, fmt: str | None, gzip_truth: bool, out: Path) -> None:
    """Simulate and write; print what was written."""
    fmt = format_for_path(out, fmt)  # a bad suffix fails before the simulation runs
    scenario = load_scenario(scenario_name)
    drive = simulate(scenario, seed=seed)
    written = write_drive(drive, out, fmt, gzip_truth_csv=gzip_truth)
    click.echo(
        f"simulated {scenario.name!r} (seed {seed}): {drive.duration_s:.0f} s, "
        f"{len(drive.truck_tracks)} target segments, {len(drive.tracks)} radar tracks"
    )
    for path in written.files:
        click.echo(f"  wrote {path} ({_size(path) / 1e6:.2f} MB)")
    for track in drive.tracks:
        click.echo(
            f"  track {track.track_id:>4} {track.kind:5} "
            f"{track.t_start_s:8.1f} .. {track.t_end_s:8.1f} s"
        )
