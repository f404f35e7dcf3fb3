"""``vahead batch``: analyse many logs into one fleet table, locally or on a Dask cluster."""

from __future__ import annotations

from pathlib import Path

import click

from vahead_cli.cli.common import JobArgs, job_options, jobs_option


@click.command("batch")
@click.argument("logs", nargs=-1, required=True, type=click.Path(path_type=Path))
@jobs_option("Worker processes of the local pool (1 = in this process).")
@click.option(
    "--scheduler",
    metavar="ADDRESS",
    default=None,
    help="Run on the Dask cluster of this scheduler (tcp://host:port) instead of locally.",
)
@click.option("--resume", is_flag=True, help="Skip logs whose outputs are already complete.")
@job_options(
    default_out=None,
    vehicle_help="What is known of the vehicles ahead (vehicle file, as vahead analyze --vehicle).",
)
def command(
    logs: tuple[Path, ...], jobs: int | None, scheduler: str | None, resume: bool, job: JobArgs
) -> None:
    """Analyse every log in LOGS into one fleet table.

    LOGS are log files and folders; folders are searched recursively and formats are
    recognised by their first bytes (a CAN log goes with the MCAP/bag of the same name).
    Each log gets its own run folder under --out/runs/ (written as vahead analyze writes
    it, with the same options); a log that fails is listed in failures.csv and does not stop
    the batch. --out holds runs/, targets.parquet/.csv, failures.csv, manifest.json and
    fleet.html. See docs/fleet.md.
    """
    from dataclasses import replace

    from vahead_cli.apps.batch import BatchOptions, run_batch

    if jobs is not None and scheduler is not None:
        raise click.UsageError("give either --jobs (local processes) or --scheduler (Dask)")
    options = BatchOptions(job=replace(job.options, progress=False))
    result = run_batch(
        list(logs),
        job.out_dir,
        options=options,
        jobs=jobs,
        scheduler=scheduler,
        resume=resume,
        progress=job.options.progress,
    )
    for note in result.notes:
        click.echo(f"vahead batch: warning: {note}", err=True)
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
