"""``vahead batch``: analyse many logs into one fleet table, locally or on a Dask cluster."""

from __future__ import annotations

import sys
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any, Final, TextIO

import click

from vahead_cli.cli.common import JobArgs, job_options, jobs_option

#: Least time between two progress redraws [s]: five a second reads as live.
REDRAW_S: Final = 0.2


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
    bar = BatchProgress(enabled=job.options.progress)
    try:
        result = run_batch(
            list(logs),
            job.out_dir,
            options=options,
            jobs=jobs,
            scheduler=scheduler,
            resume=resume,
            progress=bar.update,
        )
    finally:
        bar.close()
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


class BatchProgress:
    """One status line on stderr: done/total, ok/failed/skipped, logs/s, time left.

    Silent unless ``enabled`` and the stream is a terminal; redrawn at most every
    ``interval_s``.
    """

    def __init__(
        self, *, enabled: bool, stream: TextIO | None = None, interval_s: float = REDRAW_S
    ) -> None:
        # Imported here: the readers package costs 1.5 s, which `vahead batch --help` skips.
        from vahead_cli.readers.progress import is_terminal

        self.stream = stream if stream is not None else sys.stderr
        self.enabled = enabled and is_terminal(self.stream)
        self.total = 0
        self.interval_s = interval_s
        self.counts = {"ok": 0, "failed": 0, "skipped": 0}
        self._start = time.perf_counter()
        self._last = 0.0
        self._width = 0

    def update(self, total: int, record: Mapping[str, Any]) -> None:
        """Count one finished or skipped log of ``total``."""
        self.total = total
        if record.get("skipped"):
            self.counts["skipped"] += 1
        elif record["status"] == "ok":
            self.counts["ok"] += 1
        else:
            self.counts["failed"] += 1
        now = time.perf_counter()
        if self.enabled and (now - self._last >= self.interval_s or self.done == self.total):
            self._last = now
            self._draw(self.line(now - self._start))

    @property
    def done(self) -> int:
        """Logs finished or skipped."""
        return sum(self.counts.values())

    def line(self, elapsed_s: float) -> str:
        """The status text after ``elapsed_s`` [s]."""
        c = self.counts
        ran = c["ok"] + c["failed"]
        text = (
            f"vahead batch: {self.done}/{self.total} logs ({c['ok']} ok, {c['failed']} failed, "
            f"{c['skipped']} skipped)"
        )
        if ran and elapsed_s > 0:
            rate = ran / elapsed_s
            left = (self.total - self.done) / rate
            text += f", {rate:.2f} logs/s, {_duration(left)} left"
        return text

    def _draw(self, text: str) -> None:
        pad = max(0, self._width - len(text))
        self.stream.write("\r" + text + " " * pad)
        self.stream.flush()
        self._width = len(text)

    def close(self) -> None:
        """Clear the status line."""
        if self.enabled and self._width:
            self.stream.write("\r" + " " * self._width + "\r")
            self.stream.flush()
            self._width = 0


def _duration(seconds: float) -> str:
    s = round(seconds)
    return f"{s // 3600:d}:{s // 60 % 60:02d}:{s % 60:02d}"
