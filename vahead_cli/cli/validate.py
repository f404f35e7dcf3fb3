"""``vahead validate``: estimate the own vehicle and compare with its CAN truth (thesis 7.1)."""

from __future__ import annotations

from pathlib import Path

import click

from vahead_cli.cli.common import (
    dbc_option,
    map_option,
    progress_enabled,
    run_options,
    vehicle_option,
)


@click.command("validate")
@click.argument("logs", nargs=-1, required=True, type=click.Path(path_type=Path))
@map_option
@dbc_option
@vehicle_option(
    "Vehicle file (TOML): driveline_efficiency, full_load_curve [[rpm, N·m], ...] and "
    "nominal-parameter overrides (cd, front_area_m2, rho_kg_m3, cr, ...). Default: η = 0.9, "
    "Table 4.1 nominal values, full-load curve from the drive.",
)
@click.option(
    "--detector",
    type=click.Choice(["vahead", "thesis", "slettengren", "both", "all"]),
    default="vahead",
    show_default=True,
    help="Situation detector and estimator: the robust method (as analyze's default), the "
    "thesis method, the Slettengren 2006 baseline, both thesis and baseline side by side "
    "(section 6.2.1), or all three; each run after the first goes to OUT/<detector>.",
)
@run_options("vahead_validate")
def command(
    logs: tuple[Path, ...],
    signal_map: Path | None,
    dbc: tuple[Path, ...],
    vehicle_file: Path | None,
    detector: str,
    recover: bool,
    out_dir: Path,
    svg: bool,
    no_report: bool,
) -> None:
    """Estimate the own vehicle of LOGS as if it were the target and score it against CAN.

    Truth: mass = median CAN mass; net wheel power P = (M − M_friction)·ω·η (eq. 3.6);
    P_max = 99th percentile of P at 75–85 km/h; coasting = no brake and no net torque;
    full power = no brake and ≥ 95 % of the full-load torque. Writes validation.json,
    results.json, estimates.csv (with the truth columns), confusion.csv and the report to --out.
    """
    from vahead_cli.apps.jobs import render_report
    from vahead_cli.apps.validation import validate_log, validation_table

    out = validate_log(
        list(logs),
        out_dir,
        signal_map=signal_map,
        vehicle_file=vehicle_file,
        detector=detector,
        recover=recover,
        progress=progress_enabled(),
        dbc=dbc,
    )
    if not no_report:
        for folder in out.out_dirs:
            render_report(folder, svg=svg)
    click.echo(f"validated the own vehicle of {', '.join(str(p) for p in logs)}")
    click.echo(validation_table([run.document for run in out.runs]))
    for warning in dict.fromkeys(w for run in out.runs for w in run.document["warnings"]):
        click.echo(f"warning: {warning}")
    for folder in out.out_dirs:
        click.echo(f"results in {folder}/")
