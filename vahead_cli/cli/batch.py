"""``vahead batch``: analyse many logs into one fleet table, locally or on a Dask cluster."""

from __future__ import annotations

from pathlib import Path

import click

from vahead_cli.cli.common import (
    NonEmptyPath,
    dbc_option,
    map_option,
    progress_enabled,
    vehicle_option,
)


@click.command("batch")
@click.argument("logs", nargs=-1, required=True, type=click.Path(path_type=Path))
@click.option(
    "--out",
    "out_dir",
    type=NonEmptyPath(file_okay=False),
    required=True,
    help="Batch folder (created if absent): runs/, targets.parquet/.csv, failures.csv, "
    "manifest.json, fleet.html.",
)
@map_option
@dbc_option
@click.option(
    "--jobs",
    "-j",
    type=click.IntRange(min=1),
    default=None,
    help="Worker processes of the local pool (1 = in this process).  [default: the cores]",
)
@click.option(
    "--scheduler",
    metavar="ADDRESS",
    default=None,
    help="Run on the Dask cluster of this scheduler (tcp://host:port) instead of locally.",
)
@vehicle_option(
    "What is known of the vehicles ahead (vehicle file, as vahead analyze --vehicle).",
)
@click.option("--resume", is_flag=True, help="Skip logs whose outputs are already complete.")
@click.option(
    "--method",
    type=click.Choice(["vahead", "thesis"]),
    default="vahead",
    show_default=True,
    help="Estimation method, as vahead analyze.",
)
@click.option(
    "--detector",
    type=click.Choice(["thesis", "slettengren"]),
    default="thesis",
    show_default=True,
    help="Situation detector, as vahead analyze.",
)
@click.option("--recover", is_flag=True, help="Read the intact part of truncated logs.")
@click.option("--no-report", is_flag=True, help="Per log, write results only: no figures/HTML.")
def command(
    logs: tuple[Path, ...],
    out_dir: Path,
    signal_map: Path | None,
    dbc: tuple[Path, ...],
    jobs: int | None,
    scheduler: str | None,
    vehicle_file: Path | None,
    resume: bool,
    method: str,
    detector: str,
    recover: bool,
    no_report: bool,
) -> None:
    """Analyse every log in LOGS into one fleet table.

    LOGS are log files and folders; folders are searched recursively and formats are
    recognised by their first bytes (a CAN log goes with the MCAP/bag of the same name).
    Each log gets its own run folder under --out/runs/; a log that fails is listed in
    failures.csv and does not stop the batch. See docs/fleet.md.
    """
    from vahead_cli.apps.batch import BatchOptions, run_batch

    if jobs is not None and scheduler is not None:
        raise click.UsageError("give either --jobs (local processes) or --scheduler (Dask)")
    result = run_batch(
        list(logs),
        out_dir,
        options=BatchOptions(
            signal_map=signal_map,
            method=method,
            detector=detector,
            dbc=dbc,
            report=not no_report,
            recover=recover,
            vehicle_file=vehicle_file,
        ),
        jobs=jobs,
        scheduler=scheduler,
        resume=resume,
        progress=progress_enabled(),
    )
    n = len(result.records)
    ok = n - result.failed
    rate = result.throughput_logs_per_s
    speed = f", {rate:.2f} logs/s" if rate is not None else ""
    click.echo(
        f"batch: {n} logs: {ok} ok, {result.failed} failed, {result.skipped} skipped; "
        f"{result.analysed} analysed in {result.elapsed_s:.1f} s{speed} on {result.runner}"
    )
    targets = result.targets
    estimated = targets[targets["estimated"]]
    click.echo(
        f"targets: {len(targets)} ({len(estimated)} heavy), "
        f"mass for {int(estimated['mass_kg'].notna().sum())}, "
        f"power for {int(estimated['max_power_w'].notna().sum())}"
    )
    out = result.out_dir
    click.echo(f"fleet table: {out / 'targets.parquet'} and targets.csv; summary: fleet.html")
    if result.failed:
        click.echo(f"failures: {result.failed} logs, reasons in {out / 'failures.csv'}")
