"""``vahead analyze``: estimate the vehicles ahead in a drive log."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import click

from vahead_cli.cli.common import (
    dbc_option,
    fmt,
    map_option,
    print_target_summary,
    progress_enabled,
    run_options,
    sample_drive,
    vehicle_option,
)


@click.command("analyze")
@click.argument("logs", nargs=-1, type=click.Path(path_type=Path))
@map_option
@dbc_option
@click.option(
    "--truth",
    type=click.Path(path_type=Path, dir_okay=False),
    default=None,
    help="Truth file (vahead.truth/1) for the error tables. Default for the bundled sample: "
    "its own truth file.",
)
@click.option(
    "--method",
    type=click.Choice(["vahead", "thesis"]),
    default="vahead",
    show_default=True,
    help="Estimation method: vahead (physics-tested coasts, lumped C_air/c_r, power envelope, "
    "intervals; docs/accuracy.md) or thesis (Felixson 2014 exactly, docs/method.md).",
)
@click.option(
    "--detector",
    type=click.Choice(["thesis", "slettengren"]),
    default="thesis",
    show_default=True,
    help="Situation detector: the thesis's (chapters 4-5) or the Slettengren 2006 baseline "
    "(fixed limits, lumped C_air and driving force over mass).",
)
@vehicle_option(
    "What is known of the vehicles ahead (TOML vehicle file, docs/validation.md: cd, "
    "front_area_m2, rho_kg_m3, cr), e.g. your own fleet's trucks in a platoon. Default: "
    "Table 4.1 and the robust method's priors.",
)
@click.option(
    "--compare",
    is_flag=True,
    help="Also run the Slettengren baseline into OUT/slettengren and print both side by side.",
)
@run_options("vahead_out")
def command(
    logs: tuple[Path, ...],
    signal_map: Path | None,
    dbc: tuple[Path, ...],
    truth: Path | None,
    method: str,
    detector: str,
    vehicle_file: Path | None,
    compare: bool,
    recover: bool,
    out_dir: Path,
    svg: bool,
    no_report: bool,
) -> None:
    """Estimate mass, power and critical grade of every vehicle ahead in LOGS.

    LOGS are one drive (several files are merged on time, e.g. the truck's CAN log with
    the MCAP of radar and map). Without LOGS the bundled sample drive (the thesis route) is
    analysed. Writes results.json, estimates.csv, figures/ and
    report.html to --out.
    """
    from vahead_cli.apps.jobs import analyze_log, truth_beside
    from vahead_cli.runfolder.files import check_run_dir

    paths = list(logs) or [sample_drive()]
    check_run_dir(out_dir, ("slettengren",) if compare else ())
    if truth is None and not logs:
        truth = truth_beside(paths[0])
    job = analyze_log(
        paths,
        out_dir,
        signal_map=signal_map,
        truth=truth,
        method=method,
        detector=detector,
        vehicle_file=vehicle_file,
        recover=recover,
        progress=progress_enabled(),
        report=not no_report,
        svg=svg,
        dbc=dbc,
    )
    doc = job.document
    click.echo(f"analysed {', '.join(str(p) for p in paths)} ({doc['drive']['duration_s']:.0f} s)")
    if vehicle_file is not None:
        click.echo(f"vehicles ahead: parameters of {vehicle_file}")
    print_target_summary(doc["targets"])
    for w in doc["warnings"]:
        click.echo(f"warning: {w}")
    if job.error_text:
        click.echo(job.error_text)
    click.echo(f"results in {out_dir}/")
    if compare:
        base_dir = out_dir / "slettengren"
        base = analyze_log(
            paths,
            base_dir,
            signal_map=signal_map,
            truth=truth,
            method=method,
            detector="slettengren",
            vehicle_file=vehicle_file,
            recover=recover,
            report=not no_report,
            svg=svg,
            dbc=dbc,
        )
        click.echo(_side_by_side(doc["targets"], base.document["targets"], detector))
        click.echo(f"baseline results in {base_dir}/")


def _side_by_side(main: list[dict[str, Any]], baseline: list[dict[str, Any]], detector: str) -> str:
    """Final mass, power and critical grade per target: ``detector`` beside the baseline."""
    lines = [f"target: mass [t] / P_max [kW] / critical grade [%] — {detector} | slettengren"]
    for a, b in zip(main, baseline, strict=False):
        cells = []
        for t in (a, b):
            cg = (t.get("critical_grade_pct") or {}).get("estimated")
            cells.append(
                f"{fmt(t.get('mass_kg'), '.1f', scale=1e-3)} / "
                f"{fmt(t.get('max_power_w'), '.0f', scale=1e-3)} / {fmt(cg, '.2f')}"
            )
        lines.append(f"{a['target_id']}: {cells[0]} | {cells[1]}")
    return "\n".join(lines)
