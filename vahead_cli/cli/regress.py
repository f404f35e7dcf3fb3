"""``vahead regress``: compare the estimators' accuracy on stored logs with a baseline."""

from __future__ import annotations

from pathlib import Path

import click

from vahead_cli.cli.common import (
    chosen_method,
    file_option,
    jobs_option,
    method_option,
    progress_enabled,
)


@click.command("regress")
@click.argument("dirs", nargs=-1, type=click.Path(path_type=Path))
@file_option("--baseline", "baseline", "Baseline file (JSON). Default: <first DIR>/baseline.json.")
@jobs_option("Logs analysed in parallel (worker processes).")
@file_option("--junit", "junit", "Also write a JUnit XML file (one testcase per log and metric).")
@click.option(
    "--update-baseline",
    is_flag=True,
    help="Rewrite the baseline with this run's values, keeping the tolerances.",
)
@click.option(
    "--allow-new",
    is_flag=True,
    help="Accept logs without baseline entry (and no baseline file at all): a first run. "
    "Without it a new log fails, and so does a run that compared no metric.",
)
@method_option()
@click.option("--verbose", "-v", is_flag=True, help="Show every metric, not only what moved.")
@click.pass_context
def command(
    ctx: click.Context,
    dirs: tuple[Path, ...],
    baseline: Path | None,
    jobs: int | None,
    junit: Path | None,
    update_baseline: bool,
    allow_new: bool,
    method: str,
    detector_method: str | None,
    verbose: bool,
) -> None:
    """Run every log with a truth file under DIRS and compare its errors with the baseline.

    DIRS are searched recursively for logs (as vahead batch finds them: .mcap, .bag, ROS 2
    bag folders, .csv[.gz|.zst|...], CAN logs) with a <log>.truth.json beside them; default:
    ./sample_logs. Each is analysed (and, where it carries own-vehicle truth, validated) with
    --method; mass, power and critical-grade errors, time to first estimate and detector
    precision/recall are compared with the baseline. Exit status 0 = no regression, 1 = a
    metric worse than its tolerance, a log that failed, a new log (without --allow-new) or
    nothing compared, 2 = bad input (no logs found, bad baseline).
    """
    from vahead_cli.apps.regress import LogRun, regress

    failed = 0

    def show(done: int, total: int, run: LogRun) -> None:
        nonlocal failed
        failed += run.error is not None
        end = "\n" if done == total else ""
        click.echo(f"\rregress: {done}/{total} logs, {failed} failed{end}", err=True, nl=False)

    report = regress(
        list(dirs) or [Path("sample_logs")],
        baseline=baseline,
        jobs=jobs,
        junit=junit,
        update_baseline=update_baseline,
        allow_new=allow_new,
        method=chosen_method(method, detector_method),
        progress=show if progress_enabled() else None,
    )
    click.echo(report.render_text(verbose=verbose))
    if junit is not None:
        click.echo(f"JUnit report in {junit}")
    ctx.exit(report.exit_code)
