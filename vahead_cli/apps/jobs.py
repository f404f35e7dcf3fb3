"""Whole jobs on files: read a log, estimate, write the run folder, draw the report.

The CLI commands, ``vahead regress`` and ``vahead batch`` all call these, so a run folder is
the same whichever way it was made. Nothing is written until the log has been read and
estimated: bad input leaves no partial output.
"""

from __future__ import annotations

import gzip
import shutil
import zlib
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pandas as pd

from vahead_cli.apps.validation import load_vehicle_file, with_vehicle
from vahead_cli.errors import InputFileError, OutputError, VaheadError
from vahead_cli.estimation.methods import get_estimator
from vahead_cli.estimation.pipeline import analyze_frame
from vahead_cli.estimation.types import AnalysisSettings, DriveResult
from vahead_cli.readers import read_drive
from vahead_cli.runfolder.results import check_run_dir, write_run
from vahead_cli.runfolder.truth import load_truth


@dataclass(frozen=True, kw_only=True)
class JobOutput:
    """What a job wrote."""

    out_dir: Path
    document: dict[str, Any]
    result: DriveResult
    #: Terminal text of the error tables (None without truth or without the report).
    error_text: str | None = None


def truth_beside(log: Path) -> Path | None:
    """``<log without suffix>.truth.json`` when it exists (the simulator writes it there)."""
    base = log.name
    for suffix in (".csv.gz", ".mcap", ".bag", ".csv", ".db3", ".mf4", ".MF4", ".blf"):
        if base.endswith(suffix):
            base = base[: -len(suffix)]
            break
    candidate = log.parent / f"{base}.truth.json"
    return candidate if candidate.exists() else None


#: The situation detectors of ``--detector``: the thesis's and the Slettengren baseline.
SITUATION_DETECTORS = ("thesis", "slettengren")


def estimator_name(method: str, detector: str) -> str:
    """The track estimator for a ``--method`` and ``--detector`` pair.

    The Slettengren baseline is a detector with its own lumped estimates, so
    ``--detector slettengren`` selects it whatever the method; otherwise the method decides.

    Raises
    ------
    VaheadError
        ``detector`` is neither ``"thesis"`` nor ``"slettengren"``.
    """
    if detector not in SITUATION_DETECTORS:
        raise VaheadError(
            f"unknown detector {detector!r}; available: {', '.join(SITUATION_DETECTORS)}"
        )
    return "slettengren" if detector == "slettengren" else method


def analyze_log(
    paths: Sequence[Path],
    out_dir: Path,
    *,
    signal_map: Path | None = None,
    truth: Path | None = None,
    method: str = "vahead",
    detector: str = "thesis",
    settings: AnalysisSettings | None = None,
    vehicle_file: Path | None = None,
    recover: bool = False,
    progress: bool = False,
    report: bool = True,
    svg: bool = False,
    dbc: Sequence[Path] = (),
) -> JobOutput:
    """``vahead analyze``: estimate every target of one drive into ``out_dir``.

    ``vehicle_file``: the targets' known parameters (a vehicle file, docs/validation.md):
    nominal parameters, density and c_r prior instead of Table 4.1 and the robust priors.
    ``dbc``: CAN databases for CAN logs among ``paths`` (before vahead's J1939 DBC).
    """
    for p in paths:
        if not Path(p).exists():
            raise InputFileError(f"{p}: no such file or folder")
    check_run_dir(out_dir)
    if vehicle_file is not None:
        settings = settings or AnalysisSettings()
        vehicle = load_vehicle_file(vehicle_file, settings.vehicle)
        settings = with_vehicle(settings, vehicle)
    truth_doc = load_truth(truth) if truth is not None else None
    frame = read_drive(
        list(paths), signal_map=signal_map, recover=recover, progress=progress, dbc=dbc
    )
    result = analyze_frame(
        frame, settings, estimator=get_estimator(estimator_name(method, detector))
    )
    written = write_run(
        out_dir,
        result,
        method=method,
        detector=detector,
        truth=truth_doc,
        vehicle_file=vehicle_file,
    )
    if truth is not None:
        copy_truth_samples(truth, out_dir)
    error_text = None
    if report:
        error_text = render_report(out_dir, svg=svg, estimates=written.estimates)
    return JobOutput(
        out_dir=out_dir, document=written.document, result=result, error_text=error_text
    )


def copy_truth_samples(truth: Path, out_dir: Path) -> None:
    """Copy the per-sample truth beside a truth file (``X.truth.csv[.gz]``) into the run folder.

    The report's detector scores read ``truth_samples.csv``; the sample logs ship it gzipped.
    """
    stem = truth.name.removesuffix(".truth.json")
    plain = truth.with_name(f"{stem}.truth.csv")
    packed = truth.with_name(f"{stem}.truth.csv.gz")
    target = out_dir / "truth_samples.csv"
    try:
        if plain.exists():
            shutil.copyfile(plain, target)
        elif packed.exists():
            with gzip.open(packed, "rb") as src, target.open("wb") as dst:
                shutil.copyfileobj(src, dst)
    except (OSError, EOFError, zlib.error) as err:
        source = plain if plain.exists() else packed
        raise OutputError(f"{source}: cannot copy to {target} ({err})") from err


def render_report(
    out_dir: Path, *, svg: bool = False, estimates: pd.DataFrame | None = None
) -> str | None:
    """Draw figures, tables and report.html of a run folder; returns the error-table text.

    ``estimates``: the table just written into its estimates.csv
    (:attr:`vahead_cli.runfolder.results.WrittenRun.estimates`), so the file is not read back.
    """
    from vahead_cli.report import render_run

    rendered = render_run(out_dir, svg=svg, estimates=estimates)
    text = getattr(rendered, "terminal_text", None)
    return text if isinstance(text, str) and text else None
