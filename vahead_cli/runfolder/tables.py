"""The CSV files of a run folder read back and checked: estimates.csv and truth_samples.csv
(sensitivity.csv through :mod:`vahead_cli.runfolder.sensitivity`).

They are written by :func:`vahead_cli.runfolder.files.write_csv_atomic`; a file that is
present but broken (a cut last line, a missing column, text in a number column, time going
back) is an error naming the file, never skipped.
"""

from __future__ import annotations

import io
from pathlib import Path
from typing import IO, Any, Final

import numpy as np
import pandas as pd

from vahead_cli.errors import ResultsError, first_line
from vahead_cli.estimation.types import SAMPLE_COLUMNS

#: estimates.csv columns every run has (DESIGN.md): the time, the target and the pipeline's
#: per-sample columns, in that order.
ESTIMATE_COLUMNS: Final = ("t_s", "target_id", *SAMPLE_COLUMNS)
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


#: Rows parsed at a time: the parser's buffers stay small (a 10 h estimates.csv in one go
#: took +430 MB, in chunks of this size +200 MB).
READ_CHUNK_ROWS: Final = 200_000


def read_csv_table(
    path: Path, string_columns: tuple[str, ...], source: Path | IO[bytes] | None = None
) -> pd.DataFrame:
    """A CSV file with its text columns as strings, the others as float64 where they parse.

    Number columns are parsed as float64 straight away, in chunks; a column that does not
    parse as numbers is read again as text, for :func:`numeric_columns` to name the bad value.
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
        raise ResultsError(f"{path}: cannot be read as CSV ({first_line(err)})") from err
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


def numeric_columns(frame: pd.DataFrame, path: Path, skip: tuple[str, ...]) -> pd.DataFrame:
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
                f"{path}: column {name!r} holds non-numeric values ({first_line(err)})"
            ) from err
    out = pd.DataFrame(columns, copy=False)
    out.columns = frame.columns
    return out


def check_time(frame: pd.DataFrame, path: Path) -> None:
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
    return _checked_estimates(read_csv_table(path, ESTIMATE_TEXT_COLUMNS), path)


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
    read = read_csv_table(path, ESTIMATE_TEXT_COLUMNS, source=buffer).iloc[:, 0]
    return pd.Series(read.to_numpy()[codes], dtype=read.dtype)


def _checked_estimates(frame: pd.DataFrame, path: Path) -> pd.DataFrame:
    missing = [c for c in ESTIMATE_COLUMNS if c not in frame.columns]
    if missing:
        raise ResultsError(
            f"{path}: column(s) missing: {', '.join(missing)} "
            f"(present: {', '.join(map(str, frame.columns)) or 'none'})"
        )
    frame = numeric_columns(frame, path, ESTIMATE_TEXT_COLUMNS)
    frame["target_id"] = frame["target_id"].astype("string").fillna("").str.strip()
    check_time(frame, path)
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
    frame = read_csv_table(path, TRUTH_TEXT_COLUMNS)
    if "t_s" not in frame.columns:
        raise ResultsError(
            f"{path}: column 't_s' missing (present: {', '.join(map(str, frame.columns))})"
        )
    frame = numeric_columns(frame, path, TRUTH_TEXT_COLUMNS)
    if "target_id" in frame:
        frame["target_id"] = frame["target_id"].astype("string").fillna("").str.strip()
    check_time(frame, path)
    return frame
