"""Read a finished run folder (DESIGN.md, "Files the CLI writes") into a typed :class:`RunData`.

Required: ``results.json`` (schema ``vahead.results/1``) and ``estimates.csv``. Optional:
``truth_samples.csv``, ``validation.json`` (``vahead validate``), ``sensitivity.json`` with
``sensitivity.csv`` (``vahead sensitivity``). Each file is read and checked by
:mod:`vahead_cli.runfolder`; a file that is present but broken is an error, never skipped: a
report must not silently drop what the run produced.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import pandas as pd

from vahead_cli.errors import ResultsError
from vahead_cli.runfolder.document import ResultsDocument, TargetRecord
from vahead_cli.runfolder.results import read_results
from vahead_cli.runfolder.sensitivity import Sensitivity, read_sensitivity
from vahead_cli.runfolder.tables import (
    VALIDATION_COLUMNS,
    estimates_as_read,
    read_estimates,
    read_truth_samples,
)
from vahead_cli.runfolder.truth import ANY_TARGET, TargetTruth
from vahead_cli.runfolder.validation import Validation, read_validation


@dataclass(frozen=True, kw_only=True)
class RunInfo:
    """The run's inputs and settings as the report shows them (from results.json)."""

    #: The input log(s), comma-separated.
    input: str | None
    vahead_version: str | None
    method: str | None
    detector: str | None
    #: ``"own"`` when the run estimated the own vehicle (validate), else ``"target"``.
    subject: str = "target"
    #: Nominal parameter values used, name -> value.
    params: Mapping[str, Any] = field(default_factory=dict)
    #: ``duration_s``, ``source``, ``format``, ``signal_map``, ``start_time_ns``.
    drive: Mapping[str, Any] = field(default_factory=dict)
    warnings: tuple[str, ...] = ()
    #: The truth file given with ``--truth`` (None without, or in older runs).
    truth_file: str | None = None

    @classmethod
    def of(cls, doc: ResultsDocument) -> RunInfo:
        """The report's view of a results document."""
        return cls(
            input=", ".join(doc.input) or None,
            vahead_version=doc.vahead_version,
            method=doc.method,
            detector=doc.detector,
            subject=doc.subject or "target",
            params=doc.params,
            drive=doc.drive,
            warnings=doc.warnings,
            truth_file=doc.truth_file,
        )


@dataclass(frozen=True, kw_only=True)
class RunData:
    """Everything in a run folder, checked and typed."""

    run_dir: Path
    info: RunInfo
    targets: tuple[TargetRecord, ...]
    #: Target id (or ``"*"``) -> truth: results.json ``truth``, else validation.json's.
    truth: Mapping[str, TargetTruth]
    estimates: pd.DataFrame
    truth_samples: pd.DataFrame | None = None
    validation: Validation | None = None
    sensitivity: Sensitivity | None = None

    @cached_property
    def target_ids(self) -> npt.NDArray[np.object_]:
        """estimates.csv's ``target_id`` as an array of str (``""`` = no target).

        Converted once: comparing a string column per target segment is slow on long drives.
        """
        ids: npt.NDArray[np.object_] = self.estimates["target_id"].to_numpy(dtype=object)
        return ids

    @cached_property
    def t_s(self) -> npt.NDArray[np.float64]:
        """estimates.csv's sample times [s]."""
        return self.estimates["t_s"].to_numpy(dtype=np.float64)

    @property
    def is_own_vehicle(self) -> bool:
        """True when the run estimated the own vehicle (``vahead validate``)."""
        return self.info.subject == "own" or self.validation is not None

    @property
    def has_own_truth(self) -> bool:
        """True when estimates.csv holds the own vehicle's truth columns (validate run)."""
        return any(c in self.estimates for c in VALIDATION_COLUMNS)


def _truth_from_validation(validation: Validation) -> dict[str, TargetTruth]:
    if validation.mass_kg_true is None and validation.max_power_w_true is None:
        return {}
    return {
        ANY_TARGET: TargetTruth(
            mass_kg=validation.mass_kg_true, max_power_w=validation.max_power_w_true
        )
    }


def load_run(run_dir: Path, *, estimates: pd.DataFrame | None = None) -> RunData:
    """Read a run folder.

    Parameters
    ----------
    run_dir
        A folder written by ``vahead analyze``/``validate``/``sensitivity --out``.
    estimates
        The table just written into its estimates.csv, with floats as the file holds them
        (:attr:`vahead_cli.runfolder.results.WrittenRun.estimates`): used instead of reading
        the file back, with the same result
        (:func:`~vahead_cli.runfolder.tables.estimates_as_read`).

    Returns
    -------
    RunData
        The checked contents.

    Raises
    ------
    ResultsError
        The folder or a required file is missing, or any file present breaks its schema.
    """
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise ResultsError(f"{run_dir}: not a folder; expected a run folder with results.json")
    doc = read_results(run_dir / "results.json")
    path = run_dir / "estimates.csv"
    frame = read_estimates(path) if estimates is None else estimates_as_read(estimates, path)
    path = run_dir / "truth_samples.csv"
    truth_samples = read_truth_samples(path) if path.is_file() else None
    path = run_dir / "validation.json"
    validation = read_validation(path) if path.is_file() else None
    path = run_dir / "sensitivity.json"
    sensitivity = read_sensitivity(path, run_dir / "sensitivity.csv") if path.is_file() else None
    truth: Mapping[str, TargetTruth] = {} if doc.truth is None else doc.truth.targets
    if not truth and validation is not None:
        truth = _truth_from_validation(validation)
    return RunData(
        run_dir=run_dir,
        info=RunInfo.of(doc),
        targets=doc.targets,
        truth=truth,
        estimates=frame,
        truth_samples=truth_samples,
        validation=validation,
        sensitivity=sensitivity,
    )
