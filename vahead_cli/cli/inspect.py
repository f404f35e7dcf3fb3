"""``vahead inspect LOG [--map FILE] [--json]``: a log's topics, rates and map coverage."""

from __future__ import annotations

from pathlib import Path

import click

from vahead_cli.cli.common import dbc_option
from vahead_cli.readers import inspect_log


@click.command(name="inspect")
@click.argument("log", type=click.Path(path_type=Path))
@click.option(
    "--map",
    "signal_map",
    type=click.Path(path_type=Path),
    default=None,
    help="Signal map (TOML); default: the built-in map of the reference topics.",
)
@dbc_option
@click.option("--json", "as_json", is_flag=True, help="Print the report as JSON (for scripts).")
@click.option(
    "--recover",
    is_flag=True,
    help="Show the intact part of a truncated or corrupt MCAP or CAN log (BLF, MDF, ASC).",
)
@click.option(
    "--no-check",
    "no_check",
    is_flag=True,
    help="Skip the MCAP integrity check (CRCs of every chunk, the data section and summary).",
)
def command(
    log: Path,
    signal_map: Path | None,
    dbc: tuple[Path, ...],
    as_json: bool,
    recover: bool,
    no_check: bool,
) -> None:
    """Show LOG's format, time span, topics (count, rate, first/last time) and which
    canonical signals the signal map resolves, like `mcap info` and `ros2 bag info`.

    LOG is an MCAP file, a ROS 1 bag, a ROS 2 bag (folder, metadata.yaml or .db3), a CSV,
    or a CAN log (MDF 4, BLF, ASC, candump): then its CAN ids with PGN, source address,
    count, rate and the DBC message each decodes as. Per mapped signal: min / max / NaN
    share / rate after scale and offset, the map it came from, and warnings where a
    canonical signal's range is implausible. An MCAP file's CRCs are verified first.
    """
    report = inspect_log(
        log, signal_map, recover=recover, progress=not as_json, dbc=dbc, check=not no_check
    )
    click.echo(report.to_json() if as_json else report.render())
