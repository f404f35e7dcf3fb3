"""``vahead sensitivity``: re-estimate a drive with C_d, A and c_r at their limits (thesis 7.2)."""

from __future__ import annotations

from pathlib import Path

import click

from vahead_cli.cli.common import map_option, progress_enabled, run_options


@click.command("sensitivity")
@click.argument("logs", nargs=-1, required=True, type=click.Path(path_type=Path))
@click.option("--own", is_flag=True, help="Estimate the own vehicle instead of the targets.")
@map_option
@click.option(
    "--detector",
    type=click.Choice(["thesis", "slettengren", "vahead"]),
    default="thesis",
    show_default=True,
    help="Situation detector and estimator: the thesis's (figure 7.4), the Slettengren "
    "baseline, or the robust method (a c_r variant is then a known c_r, as a vehicle file's).",
)
@click.option(
    "--target",
    "target_id",
    default=None,
    help="Target id to report (default: the longest heavy target with a mass estimate).",
)
@click.option(
    "--grid/--one-at-a-time",
    default=True,
    show_default=True,
    help="All 27 combinations of {min, nominal, max} of C_d, A and c_r, or one at a time (7).",
)
@run_options("vahead_sensitivity")
def command(
    logs: tuple[Path, ...],
    own: bool,
    signal_map: Path | None,
    detector: str,
    target_id: str | None,
    grid: bool,
    recover: bool,
    out_dir: Path,
    svg: bool,
    no_report: bool,
) -> None:
    """Re-estimate LOGS with C_d, A and c_r at the limits of thesis Table 7.2.

    Writes sensitivity.json, sensitivity.csv (mass estimate per sample and run) and the
    nominal run's results.json/estimates.csv and report to --out, prints every run and says
    how far mass and critical grade move.
    """
    from vahead_cli.apps.jobs import render_report
    from vahead_cli.apps.sensitivity import sensitivity_log, sensitivity_table

    result = sensitivity_log(
        list(logs),
        out_dir,
        own=own,
        signal_map=signal_map,
        grid=grid,
        detector=detector,
        target_id=target_id,
        recover=recover,
        progress=progress_enabled(),
    )
    if not no_report:
        render_report(out_dir, svg=svg)
    who = "own vehicle" if own else f"target {result.target_id}"
    click.echo(f"sensitivity of the {who} in {', '.join(str(p) for p in logs)}")
    click.echo(sensitivity_table(result.document))
    click.echo(result.document["finding"])
    click.echo(f"results in {out_dir}/")
