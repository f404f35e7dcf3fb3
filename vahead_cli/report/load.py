"""Read a finished run folder (DESIGN.md, "Files the CLI writes") into a typed :class:`RunData`.

Required: ``results.json`` (schema ``vahead.results/1``) and ``estimates.csv``. Optional:
``truth_samples.csv``, ``validation.json`` (``vahead validate``), ``sensitivity.json`` with
``sensitivity.csv`` (``vahead sensitivity``). A file that is present but broken is an error,
never skipped: a report must not silently drop what the run produced.
"""

from __future__ import annotations

import io
import json
from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import IO, Any, Final

import numpy as np
import numpy.typing as npt
import pandas as pd

from vahead_cli.errors import ResultsError
from vahead_cli.estimation.types import SAMPLE_COLUMNS
from vahead_cli.evaluate import (
    ANY_TARGET,
    RESULTS_SCHEMA,
    TargetResult,
    TargetTruth,
    parse_number,
    parse_targets,
    parse_truth,
)
from vahead_cli.runfolder.truth import reject_json_constant

VALIDATION_SCHEMA: Final = "vahead.validation/1"
SENSITIVITY_SCHEMA: Final = "vahead.sensitivity/1"

#: estimates.csv columns every run has (DESIGN.md): the time, the target and the pipeline's
#: per-sample columns, in that order.
ESTIMATE_COLUMNS: Final = ("t_s", "target_id", *SAMPLE_COLUMNS)
#: Columns the pipeline adds for the figures; used when present.
OPTIONAL_ESTIMATE_COLUMNS: Final = ("ego_speed_mps", "road_grade_pct", "target_range_m")
#: Own-vehicle truth columns of a ``vahead validate`` run.
VALIDATION_COLUMNS: Final = (
    "true_coasting",
    "true_full_power",
    "engine_torque_pct",
    "brake_active",
    "true_mass_kg",
    "true_max_power_w",
)
#: Columns that hold detected states: 0, 1 or empty.
FLAG_COLUMNS: Final = ("coasting", "full_power")
#: estimates.csv columns read as text.
ESTIMATE_TEXT_COLUMNS: Final = ("target_id",)


@dataclass(frozen=True, kw_only=True)
class RunInfo:
    """The run's inputs and settings from results.json."""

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


@dataclass(frozen=True, kw_only=True)
class RunData:
    """Everything in a run folder, checked and typed."""

    run_dir: Path
    info: RunInfo
    targets: tuple[TargetResult, ...]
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


def _read_json(path: Path) -> Any:
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as err:
        raise ResultsError(f"{path}: cannot be read ({err})") from err
    try:
        return json.loads(text, parse_constant=reject_json_constant)
    except json.JSONDecodeError as err:
        raise ResultsError(
            f"{path}: not valid JSON at line {err.lineno} column {err.colno} ({err.msg})"
        ) from err
    except ValueError as err:
        raise ResultsError(f"{path}: {err}") from err


#: Rows parsed at a time: the parser's buffers stay small (a 10 h estimates.csv in one go
#: took +430 MB, in chunks of this size +200 MB).
READ_CHUNK_ROWS: Final = 200_000


def _read_csv(
    path: Path, string_columns: tuple[str, ...], source: Path | IO[bytes] | None = None
) -> pd.DataFrame:
    """A CSV file with its text columns as strings, the others as float64 where they parse.

    Number columns are parsed as float64 straight away, in chunks; a column that does not
    parse as numbers is read again as text, for :func:`_numeric` to name the bad value.
    ``source`` replaces the file (``path`` then only names it in messages).
    """
    source = path if source is None else source
    if isinstance(source, Path):
        _check_complete(source)
    try:
        names = [str(c) for c in pd.read_csv(source, nrows=0).columns]
        if not isinstance(source, Path):
            source.seek(0)
        dtypes: dict[str, Any] = {
            c: ("string" if c.strip() in string_columns else np.float64) for c in names
        }
        try:
            chunks = list(pd.read_csv(source, dtype=dtypes, chunksize=READ_CHUNK_ROWS))
        except ValueError:
            if not isinstance(source, Path):
                source.seek(0)
            string_dtypes = {c: "string" for c in names if c.strip() in string_columns}
            chunks = [pd.read_csv(source, dtype=string_dtypes)]
    except pd.errors.EmptyDataError as err:
        raise ResultsError(f"{path}: empty file, expected a header row and samples") from err
    except (OSError, UnicodeDecodeError, pd.errors.ParserError, ValueError) as err:
        raise ResultsError(f"{path}: cannot be read as CSV ({_first_line(err)})") from err
    frame = chunks[0] if len(chunks) == 1 else pd.concat(chunks, ignore_index=True)
    del chunks  # the concatenated copy alone stays
    frame.columns = [str(c).strip() for c in frame.columns]
    return frame


def _check_complete(path: Path) -> None:
    """A CSV file of a run folder whose last line has fewer fields than its header and no line
    end was cut while written or copied: its last row is partial (as the log reader's rule)."""
    try:
        with path.open("rb") as fh:
            header = fh.readline()
            size = fh.seek(0, 2)
            fh.seek(max(size - _TAIL_BYTES, 0))
            tail = fh.read()
    except OSError as err:
        raise ResultsError(f"{path}: cannot be read ({err.strerror or err})") from err
    last = tail[tail.rfind(b"\n") + 1 :]
    if not last.strip() or b"\x00" in header + last:
        return  # complete, or not text at all (pandas names that)
    fields, found = header.count(b",") + 1, last.count(b",") + 1
    if found < fields:
        raise ResultsError(
            f"{path}: truncated: the last line has {found} of {fields} fields and no line end"
        )


#: Bytes read of a run-folder CSV's end to see its last line [B].
_TAIL_BYTES = 1 << 16


def _first_line(err: Exception) -> str:
    return str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__


def _numeric(frame: pd.DataFrame, path: Path, skip: tuple[str, ...]) -> pd.DataFrame:
    """Every column but ``skip`` as float64 (float64 columns as they are, not copied)."""
    columns: dict[int, Any] = {}
    for i, name in enumerate(frame.columns):
        column = frame.iloc[:, i]
        if name in skip or column.dtype == np.float64:
            columns[i] = column
            continue
        try:
            columns[i] = pd.to_numeric(column, errors="raise").astype(np.float64)
        except (ValueError, TypeError) as err:
            raise ResultsError(
                f"{path}: column {name!r} holds non-numeric values ({_first_line(err)})"
            ) from err
    out = pd.DataFrame(columns, copy=False)
    out.columns = frame.columns
    return out


def _check_time(frame: pd.DataFrame, path: Path) -> None:
    t_s = frame["t_s"].to_numpy(dtype=np.float64)
    if t_s.size == 0:
        raise ResultsError(f"{path}: no samples, expected one row per sample")
    if not np.all(np.isfinite(t_s)):
        raise ResultsError(f"{path}: column 't_s' has empty or non-finite values")
    steps = np.diff(t_s)
    if np.any(steps <= 0):
        i = int(np.argmax(steps <= 0))
        raise ResultsError(
            f"{path}: t_s not strictly increasing at row {i + 2}: {t_s[i]:.6g} -> {t_s[i + 1]:.6g}"
        )


def _string_or_none(value: Any) -> str | None:
    """A text value; a list (several input files) is joined with commas."""
    if value is None:
        return None
    if isinstance(value, list | tuple):
        return ", ".join(str(v) for v in value) or None
    return str(value)


def read_estimates(path: Path) -> pd.DataFrame:
    """Read and check estimates.csv.

    Parameters
    ----------
    path
        The file.

    Returns
    -------
    DataFrame
        Float columns, ``target_id`` as string (``""`` where no target).

    Raises
    ------
    ResultsError
        Missing file or column, non-numeric values, t_s not increasing, or a detector flag
        other than 0/1.
    """
    if not path.is_file():
        raise ResultsError(f"{path}: not found; a run folder holds results.json and estimates.csv")
    return _checked_estimates(_read_csv(path, ESTIMATE_TEXT_COLUMNS), path)


def estimates_as_read(table: pd.DataFrame, path: Path) -> pd.DataFrame:
    """What :func:`read_estimates` gives for the file ``table`` was written into.

    For drawing the report of a run just written without reading estimates.csv back.

    Parameters
    ----------
    table
        The table as written: float columns with the values the file holds
        (:attr:`vahead_cli.runfolder.results.WrittenRun.estimates`), any other columns as they were.
    path
        The estimates.csv it was written to (named in messages).

    Returns
    -------
    DataFrame
        The same frame, values, types and checks as reading the file.

    Raises
    ------
    ResultsError
        As :func:`read_estimates`.
    """
    columns: dict[int, Any] = {}
    for i, name in enumerate(table.columns):
        column = table.iloc[:, i]
        if column.dtype == np.float64:
            columns[i] = column.reset_index(drop=True)
        else:
            columns[i] = _as_read(column, str(name), path)
    frame = pd.DataFrame(columns, copy=False)
    frame.columns = [str(c).strip() for c in table.columns]
    return _checked_estimates(frame, path)


def _as_read(column: pd.Series, name: str, path: Path) -> pd.Series:
    """A column of few distinct values as the CSV reader gives it: its distinct values are
    written and read back (text, integers, flags; "NA" read as missing and all)."""
    codes, uniques = pd.factorize(column.to_numpy(dtype=object), use_na_sentinel=False)
    tiny = pd.DataFrame({name: pd.Series(uniques, dtype=object), "row": 0})
    buffer = io.BytesIO(tiny.to_csv(index=False).encode("utf-8"))
    read = _read_csv(path, ESTIMATE_TEXT_COLUMNS, source=buffer).iloc[:, 0]
    return pd.Series(read.to_numpy()[codes], dtype=read.dtype)


def _checked_estimates(frame: pd.DataFrame, path: Path) -> pd.DataFrame:
    missing = [c for c in ESTIMATE_COLUMNS if c not in frame.columns]
    if missing:
        raise ResultsError(
            f"{path}: column(s) missing: {', '.join(missing)} "
            f"(present: {', '.join(map(str, frame.columns)) or 'none'})"
        )
    frame = _numeric(frame, path, ESTIMATE_TEXT_COLUMNS)
    frame["target_id"] = frame["target_id"].astype("string").fillna("").str.strip()
    _check_time(frame, path)
    for name in FLAG_COLUMNS:
        values = frame[name].to_numpy(dtype=np.float64)
        bad = np.isfinite(values) & (values != 0.0) & (values != 1.0)
        if np.any(bad):
            i = int(np.argmax(bad))
            raise ResultsError(
                f"{path}: column {name!r} is {values[i]:g} at row {i + 2}, expected 0, 1 or empty"
            )
    return frame


#: Text columns of the simulator's per-sample truth: the radar track id and the drivers' modes
#: ("cruise", "coast_freewheel", ...); every other column is numeric.
TRUTH_TEXT_COLUMNS: tuple[str, ...] = ("target_id", "target_mode", "ego_mode")


def read_truth_samples(path: Path) -> pd.DataFrame:
    """Read and check truth_samples.csv (the simulator's truth at its own rate).

    Raises
    ------
    ResultsError
        Unreadable, no ``t_s`` column, non-numeric values or t_s not increasing.
    """
    frame = _read_csv(path, TRUTH_TEXT_COLUMNS)
    if "t_s" not in frame.columns:
        raise ResultsError(
            f"{path}: column 't_s' missing (present: {', '.join(map(str, frame.columns))})"
        )
    frame = _numeric(frame, path, TRUTH_TEXT_COLUMNS)
    if "target_id" in frame:
        frame["target_id"] = frame["target_id"].astype("string").fillna("").str.strip()
    _check_time(frame, path)
    return frame


def _section(doc: Mapping[str, Any], key: str, where: str) -> Mapping[str, Any]:
    value = doc.get(key)
    if value is None:
        return {}
    if not isinstance(value, Mapping):
        raise ResultsError(f"{where}.{key} is {type(value).__name__}, expected an object")
    return value


def read_validation(path: Path) -> Validation:
    """Read validation.json (schema ``vahead.validation/1``).

    Raises
    ------
    ResultsError
        Invalid JSON, another schema, or a value that is not a number or null.
    """
    doc = _read_json(path)
    where = str(path)
    if not isinstance(doc, Mapping):
        raise ResultsError(f"{path}: top level is {type(doc).__name__}, expected an object")
    schema = doc.get("schema", VALIDATION_SCHEMA)
    if schema != VALIDATION_SCHEMA:
        raise ResultsError(f"{path}: schema is {schema!r}, expected {VALIDATION_SCHEMA!r}")
    mass = _section(doc, "mass_kg", where)
    power = _section(doc, "max_power_w", where)
    grade = _section(doc, "critical_grade_pct", where)
    detectors = {}
    for name, raw in _section(doc, "detectors", where).items():
        at = f"{where}.detectors.{name}"
        if not isinstance(raw, Mapping):
            raise ResultsError(f"{at} is {type(raw).__name__}, expected an object")
        detectors[str(name)] = DetectorScore(
            **{k: parse_number(raw.get(k), f"{at}.{k}") for k in ("precision", "recall")},
            **{k: parse_number(raw.get(k), f"{at}.{k}") for k in ("tp", "fp", "fn")},
        )
    return Validation(
        mass_kg_estimated=parse_number(mass.get("estimated"), f"{where}.mass_kg.estimated"),
        mass_kg_true=parse_number(mass.get("true"), f"{where}.mass_kg.true"),
        max_power_w_estimated=parse_number(
            power.get("estimated"), f"{where}.max_power_w.estimated"
        ),
        max_power_w_true=parse_number(power.get("true"), f"{where}.max_power_w.true"),
        critical_grade_pct_estimated=parse_number(
            grade.get("estimated"), f"{where}.critical_grade_pct.estimated"
        ),
        critical_grade_pct_measured=parse_number(
            grade.get("measured"), f"{where}.critical_grade_pct.measured"
        ),
        detectors=detectors,
    )


def _positive(value: Any, where: str) -> float:
    number = parse_number(value, where)
    if number is None or number <= 0:
        raise ResultsError(f"{where} is {value!r}, expected a positive number")
    return number


def read_sensitivity(json_path: Path, csv_path: Path) -> Sensitivity:
    """Read sensitivity.json and sensitivity.csv of ``vahead sensitivity``.

    Raises
    ------
    ResultsError
        Either file missing or broken, another schema, or a run without its csv column.
    """
    doc = _read_json(json_path)
    where = str(json_path)
    if not isinstance(doc, Mapping):
        raise ResultsError(f"{where}: top level is {type(doc).__name__}, expected an object")
    if doc.get("schema") != SENSITIVITY_SCHEMA:
        raise ResultsError(
            f"{where}: schema is {doc.get('schema')!r}, expected {SENSITIVITY_SCHEMA!r}"
        )
    nominal = _section(doc, "nominal", where)
    runs = []
    raw_runs = doc.get("runs")
    if not isinstance(raw_runs, list) or not raw_runs:
        raise ResultsError(f"{where}.runs is {raw_runs!r}, expected a non-empty list")
    for i, raw in enumerate(raw_runs):
        at = f"{where}.runs[{i}]"
        if not isinstance(raw, Mapping) or raw.get("label") in (None, ""):
            raise ResultsError(f"{at} is {raw!r}, expected an object with a label")
        runs.append(
            SensitivityRun(
                label=str(raw["label"]),
                cd=_positive(raw.get("cd"), f"{at}.cd"),
                front_area_m2=_positive(raw.get("front_area_m2"), f"{at}.front_area_m2"),
                cr=_positive(raw.get("cr"), f"{at}.cr"),
                mass_kg=parse_number(raw.get("mass_kg"), f"{at}.mass_kg"),
                max_power_w=parse_number(raw.get("max_power_w"), f"{at}.max_power_w"),
                critical_grade_pct=parse_number(
                    raw.get("critical_grade_pct"), f"{at}.critical_grade_pct"
                ),
            )
        )
    if not csv_path.is_file():
        raise ResultsError(f"{csv_path}: not found, but {json_path.name} exists beside it")
    frame = _read_csv(csv_path, ())
    if "t_s" not in frame.columns:
        raise ResultsError(f"{csv_path}: column 't_s' missing")
    absent = [r.label for r in runs if r.label not in frame.columns]
    if absent:
        raise ResultsError(
            f"{csv_path}: no column for run(s) {', '.join(absent)} of {json_path.name} "
            f"(present: {', '.join(map(str, frame.columns))})"
        )
    frame = _numeric(frame, csv_path, ())
    _check_time(frame, csv_path)
    spread = doc.get("spread")
    return Sensitivity(
        nominal_cd=_positive(nominal.get("cd"), f"{where}.nominal.cd"),
        nominal_front_area_m2=_positive(
            nominal.get("front_area_m2"), f"{where}.nominal.front_area_m2"
        ),
        nominal_cr=_positive(nominal.get("cr"), f"{where}.nominal.cr"),
        runs=tuple(runs),
        mass_kg=frame,
        spread=spread if isinstance(spread, Mapping) else {},
    )


def read_results(path: Path) -> tuple[RunInfo, tuple[TargetResult, ...], dict[str, TargetTruth]]:
    """Read and check results.json (schema ``vahead.results/1``).

    Returns
    -------
    tuple
        The run info, the targets and the truth (empty when the run had none).

    Raises
    ------
    ResultsError
        Missing, invalid JSON, another schema or a value of the wrong type.
    """
    if not path.is_file():
        raise ResultsError(f"{path}: not found; a run folder holds results.json and estimates.csv")
    doc = _read_json(path)
    where = str(path)
    if not isinstance(doc, Mapping):
        raise ResultsError(f"{path}: top level is {type(doc).__name__}, expected an object")
    if doc.get("schema") != RESULTS_SCHEMA:
        raise ResultsError(f"{path}: schema is {doc.get('schema')!r}, expected {RESULTS_SCHEMA!r}")
    if "targets" not in doc:
        raise ResultsError(f"{path}: key 'targets' missing, expected a list (may be empty)")
    warnings = doc.get("warnings") or []
    if not isinstance(warnings, list) or not all(isinstance(w, str) for w in warnings):
        raise ResultsError(f"{path}: 'warnings' is {warnings!r}, expected a list of sentences")
    params = _section(doc, "params", where)
    drive = _section(doc, "drive", where)
    info = RunInfo(
        input=_string_or_none(doc.get("input")),
        vahead_version=_string_or_none(doc.get("vahead_version")),
        method=_string_or_none(doc.get("method")),
        detector=_string_or_none(doc.get("detector")),
        subject=_string_or_none(doc.get("subject")) or "target",
        params=dict(params),
        drive=dict(drive),
        warnings=tuple(warnings),
    )
    targets = parse_targets(doc["targets"], where=where)
    truth = parse_truth(doc.get("truth"), where=f"{where}: truth")
    return info, targets, truth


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
        (:attr:`vahead_cli.runfolder.results.WrittenRun.estimates`): used instead of reading the
        file
        back, with the same result (:func:`estimates_as_read`).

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
    info, targets, truth = read_results(run_dir / "results.json")
    estimates_path = run_dir / "estimates.csv"
    if estimates is None:
        frame = read_estimates(estimates_path)
    else:
        frame = estimates_as_read(estimates, estimates_path)
    truth_path = run_dir / "truth_samples.csv"
    truth_samples = read_truth_samples(truth_path) if truth_path.is_file() else None
    validation_path = run_dir / "validation.json"
    validation = read_validation(validation_path) if validation_path.is_file() else None
    sens_json, sens_csv = run_dir / "sensitivity.json", run_dir / "sensitivity.csv"
    sensitivity = read_sensitivity(sens_json, sens_csv) if sens_json.is_file() else None
    if not truth and validation is not None:
        truth = _truth_from_validation(validation)
    return RunData(
        run_dir=run_dir,
        info=info,
        targets=targets,
        truth=truth,
        estimates=frame,
        truth_samples=truth_samples,
        validation=validation,
        sensitivity=sensitivity,
    )
