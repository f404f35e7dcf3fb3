"""validation.json of ``vahead validate`` (schema ``vahead.validation/1``, DESIGN.md).

``vahead validate`` builds the document (:mod:`vahead_cli.apps.validation`); this module
writes it and reads it back into the typed :class:`Validation` the report and ``vahead
regress`` use.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd

from vahead_cli.errors import ResultsError
from vahead_cli.runfolder.files import read_json, write_csv_atomic, write_document
from vahead_cli.runfolder.parse import as_object, parse_number, section
from vahead_cli.runfolder.schemas import VALIDATION_SCHEMA


@dataclass(frozen=True, kw_only=True)
class DetectorScore:
    """A detector's score as validation.json states it; ``None`` = not given."""

    precision: float | None
    recall: float | None
    tp: float | None
    fp: float | None
    fn: float | None


@dataclass(frozen=True, kw_only=True)
class Validation:
    """validation.json of ``vahead validate`` (the own vehicle against CAN truth)."""

    mass_kg_estimated: float | None
    mass_kg_true: float | None
    max_power_w_estimated: float | None
    max_power_w_true: float | None
    critical_grade_pct_estimated: float | None
    critical_grade_pct_measured: float | None
    detectors: Mapping[str, DetectorScore] = field(default_factory=dict)


def write_validation(folder: Path, document: Mapping[str, Any], confusion: pd.DataFrame) -> None:
    """Write confusion.csv (cumulative tp/fp/fn per detector over time) and validation.json
    (``ValueError`` for a document of another schema)."""
    write_csv_atomic(folder / "confusion.csv", confusion)
    write_document(folder / "validation.json", document, VALIDATION_SCHEMA)


def read_validation(path: Path) -> Validation:
    """Read validation.json (schema ``vahead.validation/1``).

    Raises
    ------
    ResultsError
        Invalid JSON, another schema, or a value that is not a number or null.
    """
    doc = as_object(read_json(path, error=ResultsError, what="validation file"), str(path))
    where = str(path)
    schema = doc.get("schema", VALIDATION_SCHEMA)
    if schema != VALIDATION_SCHEMA:
        raise ResultsError(f"{path}: schema is {schema!r}, expected {VALIDATION_SCHEMA!r}")

    def number(part: str, key: str) -> float | None:
        return parse_number(section(doc, part, where).get(key), f"{where}.{part}.{key}")

    detectors = {}
    for name, raw in section(doc, "detectors", where).items():
        at = f"{where}.detectors.{name}"
        score = as_object(raw, at)
        detectors[str(name)] = DetectorScore(
            **{
                k: parse_number(score.get(k), f"{at}.{k}")
                for k in ("precision", "recall", "tp", "fp", "fn")
            }
        )
    return Validation(
        mass_kg_estimated=number("mass_kg", "estimated"),
        mass_kg_true=number("mass_kg", "true"),
        max_power_w_estimated=number("max_power_w", "estimated"),
        max_power_w_true=number("max_power_w", "true"),
        critical_grade_pct_estimated=number("critical_grade_pct", "estimated"),
        critical_grade_pct_measured=number("critical_grade_pct", "measured"),
        detectors=detectors,
    )
