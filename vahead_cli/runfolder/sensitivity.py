"""sensitivity.json (schema ``vahead.sensitivity/1``) and sensitivity.csv of
``vahead sensitivity``: written here and read back into the typed :class:`Sensitivity`."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd

from vahead_cli.errors import ResultsError
from vahead_cli.runfolder.files import read_json, write_csv_atomic, write_document
from vahead_cli.runfolder.parse import (
    as_object,
    parse_number,
    required_positive,
    section,
)
from vahead_cli.runfolder.schemas import SENSITIVITY_SCHEMA
from vahead_cli.runfolder.tables import check_time, numeric_columns, read_csv_table


@dataclass(frozen=True, kw_only=True)
class SensitivityRun:
    """One parameter variant of ``vahead sensitivity`` and its final estimates."""

    label: str
    cd: float
    front_area_m2: float
    cr: float
    mass_kg: float | None
    max_power_w: float | None
    critical_grade_pct: float | None


@dataclass(frozen=True, kw_only=True)
class Sensitivity:
    """sensitivity.json and sensitivity.csv (mass estimate [kg] per sample and run)."""

    nominal_cd: float
    nominal_front_area_m2: float
    nominal_cr: float
    runs: tuple[SensitivityRun, ...]
    #: Columns ``t_s`` and one per run label.
    mass_kg: pd.DataFrame
    spread: Mapping[str, Any] = field(default_factory=dict)


def write_sensitivity(out_dir: Path, document: Mapping[str, Any], mass_table: pd.DataFrame) -> None:
    """Write sensitivity.csv (``t_s`` and the mass [kg] of each run) and sensitivity.json
    (``ValueError`` for a document of another schema)."""
    write_csv_atomic(out_dir / "sensitivity.csv", mass_table)
    write_document(out_dir / "sensitivity.json", document, SENSITIVITY_SCHEMA)


def _run(raw: Any, at: str) -> SensitivityRun:
    if not isinstance(raw, Mapping) or raw.get("label") in (None, ""):
        raise ResultsError(f"{at} is {raw!r}, expected an object with a label")
    return SensitivityRun(
        label=str(raw["label"]),
        cd=required_positive(raw.get("cd"), f"{at}.cd"),
        front_area_m2=required_positive(raw.get("front_area_m2"), f"{at}.front_area_m2"),
        cr=required_positive(raw.get("cr"), f"{at}.cr"),
        mass_kg=parse_number(raw.get("mass_kg"), f"{at}.mass_kg"),
        max_power_w=parse_number(raw.get("max_power_w"), f"{at}.max_power_w"),
        critical_grade_pct=parse_number(raw.get("critical_grade_pct"), f"{at}.critical_grade_pct"),
    )


def read_sensitivity(json_path: Path, csv_path: Path) -> Sensitivity:
    """Read sensitivity.json and sensitivity.csv of ``vahead sensitivity``.

    Raises
    ------
    ResultsError
        Either file missing or broken, another schema, or a run without its csv column.
    """
    where = str(json_path)
    doc = as_object(read_json(json_path, error=ResultsError, what="sensitivity file"), where)
    if doc.get("schema") != SENSITIVITY_SCHEMA:
        raise ResultsError(
            f"{where}: schema is {doc.get('schema')!r}, expected {SENSITIVITY_SCHEMA!r}"
        )
    nominal = section(doc, "nominal", where)
    raw_runs = doc.get("runs")
    if not isinstance(raw_runs, list) or not raw_runs:
        raise ResultsError(f"{where}.runs is {raw_runs!r}, expected a non-empty list")
    runs = tuple(_run(raw, f"{where}.runs[{i}]") for i, raw in enumerate(raw_runs))
    if not csv_path.is_file():
        raise ResultsError(f"{csv_path}: not found, but {json_path.name} exists beside it")
    frame = read_csv_table(csv_path, ())
    if "t_s" not in frame.columns:
        raise ResultsError(f"{csv_path}: column 't_s' missing")
    absent = [r.label for r in runs if r.label not in frame.columns]
    if absent:
        raise ResultsError(
            f"{csv_path}: no column for run(s) {', '.join(absent)} of {json_path.name} "
            f"(present: {', '.join(map(str, frame.columns))})"
        )
    frame = numeric_columns(frame, csv_path, ())
    check_time(frame, csv_path)
    spread = doc.get("spread")
    return Sensitivity(
        nominal_cd=required_positive(nominal.get("cd"), f"{where}.nominal.cd"),
        nominal_front_area_m2=required_positive(
            nominal.get("front_area_m2"), f"{where}.nominal.front_area_m2"
        ),
        nominal_cr=required_positive(nominal.get("cr"), f"{where}.nominal.cr"),
        runs=runs,
        mass_kg=frame,
        spread=spread if isinstance(spread, Mapping) else {},
    )
