"""``vahead report DIR``: re-draw the figures, error tables and HTML of a finished run."""

from __future__ import annotations

from pathlib import Path

import click

from vahead_cli.report import render_run


@click.command(name="report")
@click.argument("run_dir", metavar="DIR", type=click.Path(path_type=Path))
@click.option("--svg", is_flag=True, help="Also write SVG figures and embed them in report.html.")
def command(run_dir: Path, svg: bool) -> None:
    """Re-draw figures/, report.html and errors.md/.csv of the run folder DIR.

    DIR holds results.json and estimates.csv (from `vahead analyze --out DIR`), optionally
    truth_samples.csv, validation.json and sensitivity.json/.csv. Prints the files written and,
    when the run has truth, the error tables.
    """
    result = render_run(run_dir, svg=svg)
    for path in result.paths:
        click.echo(f"wrote {path}")
    for warning in result.warnings:
        click.echo(f"warning: {warning}")
    if result.terminal_text is not None:
        click.echo("")
        click.echo(result.terminal_text, nl=False)
    else:
        click.echo("no truth for this run: no error tables")
