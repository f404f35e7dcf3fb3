"""``vahead sensitivity``: re-estimate a drive with C_d, A and c_r at their limits (thesis 7.2)."""

from __future__ import annotations

from pathlib import Path

import click

from vahead_cli.cli.common import JobArgs, job_options


@click.command("sensitivity")
@click.argument("logs", nargs=-1, required=True, type=click.Path(path_type=Path))
@click.option("--own", is_flag=True, help="Estimate the own vehicle instead of the targets.")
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
@job_options(
    default_out="vahead_sensitivity",
    vehicle_help="The nominal parameters the variants start from (TOML vehicle file, "
    "docs/validation.md). Default: Table 4.1.",
    method_default="thesis",
    detector_is_method=True,
)
def command(
    logs: tuple[Path, ...], own: bool, target_id: str | None, grid: bool, job: JobArgs
) -> None:
    """Re-estimate LOGS with C_d, A and c_r at the limits of thesis Table 7.2.

    Writes sensitivity.json, sensitivity.csv (mass estimate per sample and run) and the
    nominal run's results.json/estimates.csv and report to --out, prints every run and says
    how far mass and critical grade move. With --method robust a c_r variant is a known c_r,
    as a vehicle file's; the default is the thesis method (figure 7.4).
    """
    from vahead_cli.apps.sensitivity import SensitivityStudy, sensitivity_log, sensitivity_table

    study = SensitivityStudy(own=own, grid=grid, target_id=target_id)
    run = sensitivity_log(list(logs), job.out_dir, job.options, study=study)
    doc = run.documents["sensitivity.json"]
    who = "own vehicle" if own else f"target {doc['target_id']}"
    click.echo(f"sensitivity of the {who} in {', '.join(str(p) for p in logs)}")
    click.echo(sensitivity_table(doc))
    click.echo(doc["finding"])
    click.echo(f"results in {job.out_dir}/")
