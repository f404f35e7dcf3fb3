"""The one job skeleton: read the logs, estimate, write the run folder(s), draw the report.

``vahead analyze``, ``vahead validate`` and ``vahead sensitivity`` are jobs of this skeleton
(:func:`run_job`); ``vahead batch`` and ``vahead regress`` call the same jobs per log, so a
run folder is the same whichever way it was made. Every job takes the same
:class:`JobOptions` (the options ``--map``, ``--dbc``, ``--vehicle``, ``--recover``,
``--no-report``, ``--svg`` and ``--method`` of every command). Nothing is written until the
log has been read and every estimate computed: bad input leaves no partial output. The run
folders are written in one place (:func:`write_folder`, through
:func:`vahead_cli.runfolder.results.write_run`).

The options and the method names are in :mod:`vahead_cli.apps.options`.
"""

from __future__ import annotations

import gzip
import shutil
import zlib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Protocol

import numpy.typing as npt
import pandas as pd

from vahead_cli.apps.options import DEFAULT_OPTIONS, JobOptions, detector_of
from vahead_cli.apps.vehicle import with_vehicle
from vahead_cli.errors import InputFileError, OutputError
from vahead_cli.estimation.methods import get_estimator
from vahead_cli.estimation.names import method_name
from vahead_cli.estimation.own_sensor import own_model_from_params
from vahead_cli.estimation.pipeline import analyze_frame
from vahead_cli.estimation.types import AnalysisSettings, DriveResult, TrackEstimator
from vahead_cli.frame.drive import DriveFrame
from vahead_cli.prediction import DrivePrediction, predict_drive
from vahead_cli.prediction.score import hindsight_scores
from vahead_cli.readers import read_drive
from vahead_cli.runfolder.document import ResultsDocument
from vahead_cli.runfolder.files import check_run_dir
from vahead_cli.runfolder.predictions import write_predictions
from vahead_cli.runfolder.results import WrittenRun, write_run, write_side_files
from vahead_cli.runfolder.tables import read_truth_samples
from vahead_cli.runfolder.truth import TruthDocument, load_truth
from vahead_cli.runfolder.vehicle import OwnVehicle, load_vehicle_file


def estimator_of(method: str) -> TrackEstimator:
    """The track estimator of a method (:data:`~vahead_cli.estimation.names.METHOD_NAMES`)."""
    return get_estimator(method)


@dataclass(frozen=True, kw_only=True)
class RunFolder:
    """One run folder a job computed, ready to be written by :func:`write_folder`."""

    result: DriveResult
    #: Method that ran (:data:`~vahead_cli.estimation.names.METHOD_NAMES`).
    method: str
    #: Sub-folder of the job's output folder; "" = the output folder itself.
    name: str = ""
    #: The truth document stored in results.json, and the truth file it came from (its
    #: per-sample truth is copied beside).
    truth: TruthDocument | None = None
    truth_file: Path | None = None
    #: The vehicle file whose parameters the run used (recorded in results.json).
    vehicle_file: Path | None = None
    #: Per-sample columns appended to estimates.csv, and warnings added to results.json.
    extra_columns: Mapping[str, npt.ArrayLike] = field(default_factory=dict)
    extra_warnings: tuple[str, ...] = ()
    #: The truck ahead predicted over the road ahead (predictions.csv, climbs.csv; analyze).
    prediction: DrivePrediction | None = None
    #: Its hindsight scores (prediction_scores.csv; analyze).
    prediction_scores: pd.DataFrame | None = None
    #: Further files of the folder: JSON documents and CSV tables by file name.
    documents: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    tables: Mapping[str, pd.DataFrame] = field(default_factory=dict)


@dataclass(frozen=True, kw_only=True)
class JobOutput:
    """What a job wrote into one run folder."""

    out_dir: Path
    #: results.json as JSON (``results`` is the typed document).
    document: dict[str, Any]
    results: ResultsDocument
    result: DriveResult
    #: The folder's other documents (validation.json, sensitivity.json) by file name.
    documents: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    #: Terminal text of the error tables (None without truth or without the report).
    error_text: str | None = None
    #: The prediction's hindsight scores (prediction_scores.csv; None when not predicted).
    prediction_scores: pd.DataFrame | None = None


class Job(Protocol):
    """One kind of job: what it checks before reading and what it computes from the drive."""

    @property
    def need_truth(self) -> bool:
        """Read the own vehicle's CAN truth columns too (``vahead validate``)."""

    def prepare(self, out_dir: Path) -> None:
        """Check everything that can be checked before the log is read (raise VaheadError)."""

    def compute(
        self, frame: DriveFrame, settings: AnalysisSettings, vehicle: OwnVehicle | None
    ) -> Sequence[RunFolder]:
        """The run folders of one drive.

        ``settings`` estimate the vehicle of the ``--vehicle`` file when one is given
        (:func:`~vahead_cli.apps.vehicle.with_vehicle`); ``vehicle`` is that file, or None.
        """


def run_job(
    paths: Sequence[Path], out_dir: Path, options: JobOptions, job: Job
) -> tuple[JobOutput, ...]:
    """Read ``paths`` once, let ``job`` estimate, write its run folders, draw the reports.

    Returns
    -------
    tuple of JobOutput
        One per run folder, the one in ``out_dir`` first.

    Raises
    ------
    VaheadError
        Bad input (a missing file, a bad option value, map, vehicle file or log): nothing
        is written.
    """
    for p in paths:
        if not Path(p).exists():
            raise InputFileError(f"{p}: no such file or folder")
    method_name(options.method)
    job.prepare(out_dir)
    settings = options.settings or AnalysisSettings()
    if not options.own_sensor:
        settings = replace(settings, own_sensor=replace(settings.own_sensor, enabled=False))
    if options.own_vehicle_file is not None:
        own = load_vehicle_file(options.own_vehicle_file)
        model = own_model_from_params(own.params, own.given)
        settings = replace(settings, own_sensor=replace(settings.own_sensor, model=model))
    vehicle = None
    if options.vehicle_file is not None:
        vehicle = load_vehicle_file(options.vehicle_file, settings.vehicle)
        settings = with_vehicle(settings, vehicle)
    frame = read_drive(
        list(paths),
        signal_map=options.signal_map,
        recover=options.recover,
        progress=options.progress,
        need_truth=job.need_truth,
        dbc=options.dbc,
    )
    folders = job.compute(frame, settings, vehicle)
    outputs = []
    for folder in folders:
        target = out_dir / folder.name if folder.name else out_dir
        written = write_folder(target, folder)
        error_text = None
        if options.report:
            error_text = render_report(target, svg=options.svg, estimates=written.estimates)
        outputs.append(
            JobOutput(
                out_dir=target,
                document=written.document.to_json(),
                results=written.document,
                result=folder.result,
                documents=folder.documents,
                error_text=error_text,
                prediction_scores=folder.prediction_scores,
            )
        )
    return tuple(outputs)


def write_folder(out_dir: Path, folder: RunFolder) -> WrittenRun:
    """Write one run folder: results.json and estimates.csv, then the job's own files."""
    written = write_run(
        out_dir,
        folder.result,
        method=folder.method,
        detector=detector_of(folder.method),
        truth=folder.truth,
        truth_file=folder.truth_file,
        vehicle_file=folder.vehicle_file,
        extra_columns=folder.extra_columns,
        extra_warnings=folder.extra_warnings,
    )
    write_side_files(out_dir, folder.documents, folder.tables)
    if folder.prediction is not None:
        write_predictions(out_dir, folder.prediction, folder.prediction_scores)
    if folder.truth_file is not None:
        copy_truth_samples(folder.truth_file, out_dir)
    return written


@dataclass(frozen=True, kw_only=True)
class AnalyzeJob:
    """``vahead analyze``: estimate every target of one drive."""

    method: str = "robust"
    #: The truth document (vahead.truth/1) for the error tables and the file it came from.
    truth: TruthDocument | None = None
    truth_file: Path | None = None
    vehicle_file: Path | None = None
    need_truth: bool = False

    def prepare(self, out_dir: Path) -> None:
        check_run_dir(out_dir)

    def compute(
        self, frame: DriveFrame, settings: AnalysisSettings, vehicle: OwnVehicle | None
    ) -> Sequence[RunFolder]:
        result = analyze_frame(frame, settings, estimator=estimator_of(self.method))
        prediction = predict_drive(result)
        return [
            RunFolder(
                result=result,
                prediction=prediction,
                prediction_scores=self.score(frame, settings, result, prediction),
                method=method_name(self.method),
                truth=self.truth,
                truth_file=self.truth_file,
                vehicle_file=self.vehicle_file,
            )
        ]

    def score(
        self,
        frame: DriveFrame,
        settings: AnalysisSettings,
        result: DriveResult,
        prediction: DrivePrediction,
    ) -> pd.DataFrame:
        """The prediction's hindsight scores: beside the thesis-fed baseline (the thesis
        method run on the same frame, unless it is the run's method), against the measured
        target speed, and against the true one when the truth file has per-sample truth."""
        name = method_name(self.method)
        thesis = None
        if name != "thesis":
            baseline = analyze_frame(frame, settings, estimator=estimator_of("thesis"))
            thesis = (baseline, predict_drive(baseline))
        samples = None if self.truth_file is None else truth_samples_beside(self.truth_file)
        return hindsight_scores(
            result,
            prediction,
            name=name,
            thesis=thesis,
            truth_samples=None if samples is None else read_truth_samples(samples),
        )


def analyze_log(
    paths: Sequence[Path],
    out_dir: Path,
    options: JobOptions = DEFAULT_OPTIONS,
    *,
    truth: Path | None = None,
) -> JobOutput:
    """``vahead analyze``: estimate every target of one drive into ``out_dir``.

    ``options.vehicle_file``: the targets' known parameters (a vehicle file,
    docs/validation.md): nominal parameters, density and c_r prior instead of Table 4.1 and
    the robust priors. ``truth``: a truth file for the error tables.
    """
    job = AnalyzeJob(
        method=options.method,
        truth=load_truth(truth) if truth is not None else None,
        truth_file=truth,
        vehicle_file=options.vehicle_file,
    )
    return run_job(paths, out_dir, options, job)[0]


def copy_truth_samples(truth: Path, out_dir: Path) -> None:
    """Copy the per-sample truth beside a truth file (``X.truth.csv[.gz]``) into the run folder.

    The report's detector scores read ``truth_samples.csv``; the sample logs ship it gzipped.
    """
    source = truth_samples_beside(truth)
    target = out_dir / "truth_samples.csv"
    try:
        if source is not None and source.suffix != ".gz":
            shutil.copyfile(source, target)
        elif source is not None:
            with gzip.open(source, "rb") as src, target.open("wb") as dst:
                shutil.copyfileobj(src, dst)
    except (OSError, EOFError, zlib.error) as err:
        raise OutputError(f"{source}: cannot copy to {target} ({err})") from err


def truth_samples_beside(truth: Path) -> Path | None:
    """The per-sample truth beside a truth file: ``X.truth.csv``, else ``X.truth.csv.gz``."""
    stem = truth.name.removesuffix(".truth.json")
    for name in (f"{stem}.truth.csv", f"{stem}.truth.csv.gz"):
        if truth.with_name(name).exists():
            return truth.with_name(name)
    return None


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
