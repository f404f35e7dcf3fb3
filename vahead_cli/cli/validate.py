"""``vahead validate``: estimate the own vehicle and compare with its CAN truth (thesis 7.1)."""

from __future__ import annotations

from pathlib import Path

import click

from vahead_cli.cli.common import JobArgs, job_options


@click.command("validate")
@click.argument("logs", nargs=-1, required=True, type=click.Path(path_type=Path))
@job_options(
    default_out="vahead_validate",
    vehicle_help="Vehicle file (TOML): driveline_efficiency, full_load_curve [[rpm, N·m], ...] "
    "and nominal-parameter overrides (cd, front_area_m2, rho_kg_m3, cr, ...). Default: "
    "η = 0.9, Table 4.1 nominal values, full-load curve from the drive.",
    method_extra=("both", "all"),
    detector_is_method=True,
)
def command(logs: tuple[Path, ...], job: JobArgs) -> None:
    """Estimate the own vehicle of LOGS as if it were the target and score it against CAN.

    Truth: mass = median CAN mass; net wheel power P = (M − M_friction)·ω·η (eq. 3.6);
    P_max = 99th percentile of P at 75–85 km/h; coasting = no brake and no net torque;
    full power = no brake and ≥ 95 % of the full-load torque. Writes validation.json,
    results.json, estimates.csv (with the truth columns), confusion.csv and the report to --out.
    --method both runs thesis and baseline side by side (section 6.2.1), all the three
    methods; each run after the first goes to OUT/<method>.
    """
    from vahead_cli.apps.validation import estimate_warnings, validate_log, validation_table

    out = validate_log(list(logs), job.out_dir, job.options)
    click.echo(f"validated the own vehicle of {', '.join(str(p) for p in logs)}")
    click.echo(validation_table(out.documents))
    for warning in dict.fromkeys(w for doc in out.documents for w in doc["warnings"]):
        click.echo(f"warning: {warning}")
    for line in estimate_warnings(out.documents):
        click.echo(line)
    for folder in out.out_dirs:
        click.echo(f"results in {folder}/")
