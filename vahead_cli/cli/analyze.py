"""``vahead analyze``: estimate the vehicles ahead in a drive log."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path
from typing import Any

import click

from vahead_cli.cli.common import JobArgs, file_option, fmt, job_options, sample_drive


@click.command("analyze")
@click.argument("logs", nargs=-1, type=click.Path(path_type=Path))
@file_option(
    "--truth",
    "truth",
    "Truth file (vahead.truth/1) for the error tables. Default for the bundled sample: "
    "its own truth file.",
)
@click.option(
    "--compare",
    is_flag=True,
    help="Also run the Slettengren baseline into OUT/slettengren and print both side by side.",
)
@click.option("--quiet", is_flag=True, help="Print nothing on success (errors: one line, exit 2).")
@click.option("--json", "as_json", is_flag=True, help="Print only the per-target summary, as JSON.")
@job_options(
    default_out="vahead_out",
    vehicle_help="What is known of the vehicles ahead (TOML vehicle file, docs/validation.md: "
    "cd, front_area_m2, rho_kg_m3, cr), e.g. your own fleet's trucks in a platoon. Default: "
    "Table 4.1 and the robust method's priors.",
)
def command(
    logs: tuple[Path, ...],
    truth: Path | None,
    compare: bool,
    quiet: bool,
    as_json: bool,
    job: JobArgs,
) -> None:
    """Estimate mass, power and critical grade of every vehicle ahead in LOGS.

    LOGS are one drive (several files are merged on time, e.g. the truck's CAN log with
    the MCAP of radar and map). Without LOGS the bundled sample drive (the thesis route) is
    analysed. Writes results.json, estimates.csv, figures/ and
    report.html to --out.
    """
    from vahead_cli.apps.jobs import analyze_log
    from vahead_cli.apps.logs import truth_beside
    from vahead_cli.report.console import summary_json, summary_lines
    from vahead_cli.report.prediction import score_lines
    from vahead_cli.runfolder.files import check_run_dir

    paths = list(logs) or [sample_drive()]
    out_dir, options = job.out_dir, job.options
    check_run_dir(out_dir, ("slettengren",) if compare else ())
    if truth is None and not logs:
        truth = truth_beside(paths[0])
    run = analyze_log(paths, out_dir, options, truth=truth)
    doc = run.document
    if as_json:
        click.echo(json.dumps(summary_json(run.results), allow_nan=False))
        return
    if quiet:
        return
    click.echo(f"analysed {', '.join(str(p) for p in paths)} ({doc['drive']['duration_s']:.0f} s)")
    if options.vehicle_file is not None:
        click.echo(f"vehicles ahead: parameters of {options.vehicle_file}")
    for line in summary_lines(run.results) + score_lines(run.prediction_scores):
        click.echo(line)
    if run.error_text:
        click.echo(run.error_text)
    click.echo(f"results in {out_dir}/")
    if compare:
        base_dir = out_dir / "slettengren"
        baseline = replace(options, method="slettengren", progress=False)
        base = analyze_log(paths, base_dir, baseline, truth=truth)
        click.echo(_side_by_side(doc["targets"], base.document["targets"], doc["method"]))
        click.echo(f"baseline results in {base_dir}/")


def _side_by_side(main: list[dict[str, Any]], baseline: list[dict[str, Any]], method: str) -> str:
    """Final mass, power and critical grade per target: ``method`` beside the baseline."""
    lines = [f"target: mass [t] / P_max [kW] / critical grade [%] — {method} | slettengren"]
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
