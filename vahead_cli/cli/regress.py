"""``vahead regress``: compare the estimators' accuracy on stored logs with a baseline."""

from __future__ import annotations

from pathlib import Path

import click

from vahead_cli.cli.common import progress_enabled


@click.command("regress")
@click.argument("dirs", nargs=-1, type=click.Path(path_type=Path))
@click.option(
    "--baseline",
    type=click.Path(path_type=Path, dir_okay=False),
    default=None,
    help="Baseline file (JSON). Default: <first DIR>/baseline.json.",
)
@click.option(
    "--jobs",
    "-j",
    type=click.IntRange(min=1),
    default=None,
    help="Logs analysed in parallel (worker processes). Default: the number of cores.",
)
@click.option(
    "--junit",
    type=click.Path(path_type=Path, dir_okay=False),
    default=None,
    help="Also write a JUnit XML file (one testcase per log and metric).",
)
@click.option(
    "--update-baseline",
    is_flag=True,
    help="Rewrite the baseline with this run's values, keeping the tolerances.",
)
@click.option(
    "--method", default="vahead", show_default=True, help="Estimation method (as analyze)."
)
@click.option(
    "--detector",
    type=click.Choice(["thesis", "slettengren"]),
    default="thesis",
    show_default=True,
    help="Situation detector: thesis or slettengren (the fixed-limit baseline).",
)
@click.option("--verbose", "-v", is_flag=True, help="Show every metric, not only what moved.")
@click.pass_context
def command(
    ctx: click.Context,
    dirs: tuple[Path, ...],
    baseline: Path | None,
    jobs: int | None,
    junit: Path | None,
    update_baseline: bool,
    method: str,
    detector: str,
    verbose: bool,
) -> None:
    """Run every log with a truth file under DIRS and compare its errors with the baseline.

    DIRS are searched recursively for logs (.mcap, .bag, .csv, ROS 2 bag folders) with a
    <log>.truth.json beside them; default: ./sample_logs. Each is analysed (and validated
    where it carries own-vehicle truth); mass, power and critical-grade errors, time to first
    estimate and detector precision/recall are compared with the baseline. Exit status 0 =
    no regression, 1 = a metric worse than its tolerance or a log that failed, 2 = bad input
    (no logs found, bad baseline).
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
        method=method,
        detector=detector,
        progress=show if progress_enabled() else None,
    )
    click.echo(report.render_text(verbose=verbose))
    if junit is not None:
        click.echo(f"JUnit report in {junit}")
    ctx.exit(report.exit_code)
