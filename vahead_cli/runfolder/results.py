"""results.json and estimates.csv of a finished analysis (DESIGN.md, schema vahead.results/1).

:func:`results_document` makes the typed document (:mod:`vahead_cli.runfolder.document`) of
a :class:`DriveResult`, :func:`write_run` writes both files, :func:`read_results` reads
results.json back. Every value that cannot be estimated is ``null`` in JSON and empty in CSV:
never a number made up to fill the gap.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Final, Required, TypedDict, Unpack

import pandas as pd

from vahead_cli import __version__
from vahead_cli.errors import ResultsError
from vahead_cli.estimation.types import DriveResult, TrackResult
from vahead_cli.runfolder.document import (
    COMMON_KEYS,
    METHOD_FIELDS,
    CoastingRecord,
    CriticalGrade,
    FullPowerRecord,
    ResultsDocument,
    TargetRecord,
    method_fields,
)
from vahead_cli.runfolder.files import (
    jsonable,
    make_run_dir,
    read_json,
    write_csv_atomic,
    write_json_atomic,
)
from vahead_cli.runfolder.parse import finite_or_none
from vahead_cli.runfolder.sensitivity import write_sensitivity
from vahead_cli.runfolder.truth import ANY_TARGET, TruthDocument
from vahead_cli.runfolder.validation import write_validation


def target_record(res: TrackResult) -> TargetRecord:
    """The per-target record of results.json: the common keys, then the method's summary."""
    tr = res.track
    summary = {str(k): jsonable(v) for k, v in res.summary.items()}
    keys = tuple(k for k in summary if k not in COMMON_KEYS)
    return TargetRecord(
        target_id=tr.target_id,
        vehicle_class=tr.vehicle_class,
        t_start_s=float(tr.t_s[0]) if tr.n else math.nan,
        t_end_s=float(tr.t_s[-1]) if tr.n else math.nan,
        estimated=bool(tr.estimated),
        mass_kg=finite_or_none(res.final("mass_kg")),
        max_force_n=finite_or_none(res.final("max_force_n")),
        max_power_w=finite_or_none(res.final("max_power_w")),
        critical_grade=CriticalGrade(
            estimated=finite_or_none(res.final("critical_grade_pct_estimated")),
            measured=finite_or_none(res.final("critical_grade_pct_measured")),
        ),
        time_to_first_mass_s=finite_or_none(res.time_to_first_s("mass_kg")),
        time_to_first_power_s=finite_or_none(res.time_to_first_s("max_power_w")),
        coasting_intervals=tuple(
            CoastingRecord(
                t_start_s=float(c.t_start_s),
                t_end_s=float(c.t_end_s),
                kappa_mean=finite_or_none(c.kappa_mean),
                accepted=bool(c.accepted),
                mass_kg=finite_or_none(c.mass_kg),
            )
            for c in res.coasting_intervals
        ),
        full_power_intervals=tuple(
            FullPowerRecord(
                t_start_s=float(f.t_start_s),
                t_end_s=float(f.t_end_s),
                max_force_n=finite_or_none(f.max_force_n),
            )
            for f in res.full_power_intervals
        ),
        **method_fields(summary, f"target {tr.target_id}: method summary"),
        extra={k: summary[k] for k in keys if k not in METHOD_FIELDS},
        method_keys=keys,
    )


def warnings_for(result: DriveResult) -> list[str]:
    """Plain-language warnings about what could not be estimated."""
    out = list(result.frame.meta.warnings)
    if not result.tracks:
        out.append("no target vehicle found in the drive: nothing to estimate")
    for res in result.tracks:
        tid = res.track.target_id
        if not res.track.estimated:
            out.append(
                f"target {tid} is a {res.track.vehicle_class}: not estimated (heavy vehicles only)"
            )
            continue
        if not res.coasting_intervals:
            out.append(f"no coasting interval found: mass unknown for target {tid}")
        elif not any(c.accepted for c in res.coasting_intervals):
            out.append(f"no coasting interval accepted: mass unknown for target {tid}")
        elif not res.full_power_intervals:
            out.append(f"no full-power interval found: power unknown for target {tid}")
    return out


def _truth_warnings(result: DriveResult, truth: TruthDocument | None) -> list[str]:
    """A truth file that names none of the drive's targets scores nothing: say so."""
    if truth is None:
        return []
    named = set(truth.targets)
    present = {r.track.target_id for r in result.tracks}
    if ANY_TARGET in named or named & present:
        return []
    return [
        f"the truth names targets {', '.join(sorted(named)) or 'none'}; the drive has "
        f"{', '.join(sorted(present)) or 'none'}: no target is scored against it"
    ]


class RunLabels(TypedDict, total=False):
    """What results.json records of how a run was made, besides its result."""

    #: ``--method`` (required) and ``--detector`` (default ``"thesis"``).
    method: Required[str]
    detector: str
    #: The truth file given (embedded as ``truth``).
    truth: TruthDocument | None
    #: The vehicle file whose parameters ``params`` holds (null without one).
    vehicle_file: Path | None
    #: The path of the truth file as given (recorded as ``truth_file``; absent without one).
    truth_file: Path | None


def results_document(result: DriveResult, **labels: Unpack[RunLabels]) -> ResultsDocument:
    """The results.json document of an analysis (``labels``: :class:`RunLabels`)."""
    truth, vehicle_file = labels.get("truth"), labels.get("vehicle_file")
    meta = result.frame.meta
    t = result.frame.t_s
    return ResultsDocument(
        input=tuple(meta.source),
        vahead_version=__version__,
        method=labels["method"],
        detector=labels.get("detector", "thesis"),
        subject=result.subject,
        params=result.settings.flat(),
        vehicle_file=str(vehicle_file) if vehicle_file is not None else None,
        truth_file=str(labels["truth_file"]) if labels.get("truth_file") is not None else None,
        drive={
            "duration_s": float(t[-1] - t[0]) if t.size else 0.0,
            "source": list(meta.source),
            "format": meta.format,
            "signal_map": meta.signal_map,
            "start_time_ns": meta.start_time_ns,
            "undecodable_messages": meta.undecodable_messages,
        },
        warnings=(*warnings_for(result), *_truth_warnings(result, truth)),
        targets=tuple(target_record(r) for r in result.tracks),
        truth=truth,
    )


def write_results_json(path: Path, document: ResultsDocument) -> None:
    """Write a results.json (atomically)."""
    write_json_atomic(path, document.to_json())


def read_results(path: Path) -> ResultsDocument:
    """Read and check results.json (schema ``vahead.results/1``).

    Raises
    ------
    ResultsError
        Missing, invalid JSON, another schema or a value of the wrong type.
    """
    if not path.is_file():
        raise ResultsError(f"{path}: not found; a run folder holds results.json and estimates.csv")
    raw = read_json(path, error=ResultsError, what="results file")
    return ResultsDocument.from_json(raw, where=str(path))


@dataclass(frozen=True, kw_only=True)
class WrittenRun:
    """What :func:`write_run` wrote, for drawing the report without reading it back."""

    #: The results.json document.
    document: ResultsDocument
    #: estimates.csv's table with every float as the file holds it (ten significant digits).
    estimates: pd.DataFrame


def write_estimates(path: Path, table: pd.DataFrame) -> pd.DataFrame:
    """Write estimates.csv; returns the table with every float as the file holds it."""
    written = write_csv_atomic(path, table)
    columns = {str(name): written.get(str(name), table[name]) for name in table.columns}
    return pd.DataFrame(columns, copy=False)


def write_run(
    out_dir: Path,
    result: DriveResult,
    *,
    extra_columns: Mapping[str, Any] | None = None,
    extra_warnings: Sequence[str] = (),
    **labels: Unpack[RunLabels],
) -> WrittenRun:
    """Write results.json and estimates.csv into ``out_dir`` (``labels``: :class:`RunLabels`).

    ``extra_columns``: per-sample columns appended to estimates.csv (``vahead validate``'s
    truth columns); ``extra_warnings``: appended to the document's warnings.

    Returns
    -------
    WrittenRun
        The document and the table as written (floats as they read back from the file).
    """
    doc = results_document(result, **labels)
    if extra_warnings:
        doc = replace(doc, warnings=(*doc.warnings, *extra_warnings))
    table = result.estimates_table()
    for name, values in (extra_columns or {}).items():
        table[name] = values
    make_run_dir(out_dir)
    estimates = write_estimates(out_dir / "estimates.csv", table)
    write_results_json(out_dir / "results.json", doc)
    return WrittenRun(document=doc, estimates=estimates)


#: A job's own documents and the table each is written with, by their modules' writers.
SIDE_FILES: Final = {
    "validation.json": (write_validation, "confusion.csv"),
    "sensitivity.json": (write_sensitivity, "sensitivity.csv"),
}


def write_side_files(
    out_dir: Path, documents: Mapping[str, Mapping[str, Any]], tables: Mapping[str, pd.DataFrame]
) -> None:
    """Write a job's own files beside results.json: validation.json with confusion.csv
    (``vahead validate``), sensitivity.json with sensitivity.csv (``vahead sensitivity``).

    Raises
    ------
    ValueError
        A document name that is not in :data:`SIDE_FILES`, or its table missing (a bug).
    """
    for name, document in documents.items():
        if name not in SIDE_FILES or SIDE_FILES[name][1] not in tables:
            raise ValueError(f"{name}: not a run file written with its table")
        writer, table = SIDE_FILES[name]
        writer(out_dir, document, tables[table])
