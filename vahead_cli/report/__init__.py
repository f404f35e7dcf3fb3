"""Figures, error tables and a self-contained HTML report of a finished run folder.

:func:`render_run` reads a run folder (results.json, estimates.csv and the optional truth,
validation and sensitivity files), draws the thesis's figures, computes the error tables when
truth exists, and writes ``figures/``, ``report.html``, ``errors.md`` and ``errors.csv``.
Everything is computed before the first file is written; each file is replaced atomically.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Final

import pandas as pd

from vahead_cli.errors import ResultsError
from vahead_cli.report.figures import FigureSpec, build_figures, figure_bytes
from vahead_cli.report.html import EmbeddedFigure, render_html
from vahead_cli.report.load import RunData, load_run
from vahead_cli.report.prediction import climb_figures, prediction_section
from vahead_cli.report.tables import (
    RunExtras,
    error_tables,
    errors_csv,
    errors_markdown,
    errors_text,
    run_extras,
    run_warnings,
)
from vahead_cli.runfolder.files import write_bytes_atomic
from vahead_cli.runfolder.predictions import (
    CLIMBS_FILE,
    PREDICTIONS_FILE,
    SCORES_FILE,
    read_predictions,
    read_scores,
)
from vahead_cli.runfolder.results import read_results

#: Every figure file stem the report may write besides ``target_<id>`` (stale ones are
#: removed on re-render).
FIGURE_NAMES: Final = (
    "road_grade",
    "kappa",
    "mass_power",
    "critical_grade",
    "validation",
    "sensitivity",
    "predictions",
)


@dataclass(frozen=True, kw_only=True)
class RenderResult:
    """What :func:`render_run` wrote."""

    #: Every file written, report.html first.
    paths: tuple[Path, ...]
    #: The error tables as terminal text, or ``None`` when the run has no truth.
    terminal_text: str | None
    #: The warnings shown in the report.
    warnings: tuple[str, ...]


def render_run(
    run_dir: Path, *, svg: bool = False, estimates: pd.DataFrame | None = None
) -> RenderResult:
    """Draw and write the report of a run folder.

    Parameters
    ----------
    run_dir
        The run folder (``vahead analyze --out DIR``).
    svg
        Also write every figure as SVG, and embed SVG instead of PNG in report.html.
    estimates
        The table just written into the folder's estimates.csv, floats as the file holds
        them (:attr:`vahead_cli.runfolder.results.WrittenRun.estimates`); the report is then the
        same
        as from the file, without reading it back.

    Returns
    -------
    RenderResult
        Paths written and the terminal text of the error tables.

    Raises
    ------
    ResultsError
        The folder lacks results.json/estimates.csv, a file breaks its schema, or the
        outputs cannot be written.
    """
    run = load_run(Path(run_dir), estimates=estimates)
    extras = read_extras(run.run_dir)
    outputs: dict[Path, bytes] = {}
    embedded = _encode(build_figures(run, extras), run.run_dir / "figures", svg, outputs)
    climbs = _encode(climb_figures(run, extras), run.run_dir / "figures", svg, outputs)
    scores_path = run.run_dir / SCORES_FILE
    scores = read_scores(run.run_dir) if scores_path.is_file() else None
    tables = error_tables(run)
    warnings = run_warnings(run, tables)
    page = render_html(
        run,
        figures=embedded,
        tables=tables,
        warnings=warnings,
        extras=extras,
        prediction=prediction_section(scores, climbs),
    )
    written = {run.run_dir / "report.html": page.encode("utf-8")}
    text = None
    if tables is not None:
        text = errors_text(tables)
        title = run.info.input or run.run_dir.name
        written[run.run_dir / "errors.md"] = errors_markdown(tables, title=title).encode("utf-8")
        written[run.run_dir / "errors.csv"] = errors_csv(tables).encode("utf-8")
    written.update(outputs)
    _store(run, written)
    return RenderResult(paths=tuple(written), terminal_text=text, warnings=tuple(warnings))


def _encode(
    specs: list[FigureSpec], figures_dir: Path, svg: bool, outputs: dict[Path, bytes]
) -> list[EmbeddedFigure]:
    """Encode figures for the page; their files (PNG, and SVG with ``svg``) go to ``outputs``."""
    embedded = []
    for spec in specs:
        png = figure_bytes(spec.figure, "png")
        outputs[figures_dir / f"{spec.name}.png"] = png
        data, mime = png, "image/png"
        if svg:
            data, mime = figure_bytes(spec.figure, "svg"), "image/svg+xml"
            outputs[figures_dir / f"{spec.name}.svg"] = data
        embedded.append(
            EmbeddedFigure(
                name=spec.name, title=spec.title, caption=spec.caption, mime=mime, data=data
            )
        )
    return embedded


def read_extras(run_dir: Path) -> RunExtras:
    """The cards, truth quantities and prediction tables of a run folder (:class:`RunExtras`).

    results.json was checked by :func:`load_run`; predictions.csv and climbs.csv are read
    (through :mod:`vahead_cli.runfolder.predictions`) when both exist.

    Raises
    ------
    ResultsError
        A file cannot be read, or a prediction table lacks a column of docs/DESIGN.md.
    """
    doc = read_results(run_dir / "results.json")
    if not all((run_dir / name).is_file() for name in (PREDICTIONS_FILE, CLIMBS_FILE)):
        return run_extras(doc)
    prediction = read_predictions(run_dir)
    return run_extras(doc, predictions=prediction.predictions, climbs=prediction.climbs)


def _store(run: RunData, files: dict[Path, bytes]) -> None:
    stale = [run.run_dir / name for name in ("errors.md", "errors.csv")]
    stale += [
        run.run_dir / "figures" / f"{n}.{ext}" for n in FIGURE_NAMES for ext in ("png", "svg")
    ]
    for pattern in ("target_*.png", "target_*.svg", "climb_*.png", "climb_*.svg"):
        stale += list((run.run_dir / "figures").glob(pattern))
    try:
        (run.run_dir / "figures").mkdir(exist_ok=True)
        for path, data in files.items():
            write_bytes_atomic(path, data)
        for path in stale:
            if path not in files:
                path.unlink(missing_ok=True)
    except OSError as err:
        raise ResultsError(f"{run.run_dir}: cannot write the report ({err})") from err


__all__ = [
    "FIGURE_NAMES",
    "RenderResult",
    "RunData",
    "RunExtras",
    "load_run",
    "read_extras",
    "render_run",
]
