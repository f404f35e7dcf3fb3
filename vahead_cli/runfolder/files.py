"""The one atomic writer of vahead's files, the strict JSON reader, and the checks that a run
folder or an output file can be written before any work is done.

Every file vahead writes goes through :func:`write_bytes_atomic` (``write_json_atomic`` and
``write_csv_atomic`` format into it): a temporary file beside the target, renamed over it,
with the user's usual permissions. A reader never sees half a file, and a failed write leaves
the old file in place.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np
import pandas as pd

from vahead_cli.arrays import FloatArray
from vahead_cli.errors import OutputError
from vahead_cli.runfolder.csvtext import write_csv
from vahead_cli.runfolder.parse import ErrorClass

#: The run files: the data files of a run folder that only :mod:`vahead_cli.runfolder` writes
#: and reads (the truth and vehicle files are run files too; ``truth_samples.csv`` is a copy
#: of the simulator's per-sample truth, the report's files are the report's own output).
DATA_FILES = (
    "results.json",
    "estimates.csv",
    "validation.json",
    "confusion.csv",
    "sensitivity.json",
    "sensitivity.csv",
    "predictions.csv",
    "climbs.csv",
)
#: The files a run folder holds (analyze, validate, sensitivity and the report write them).
RUN_FILES = (*DATA_FILES, "truth_samples.csv", "report.html", "errors.md", "errors.csv")
#: The folders a run folder holds.
RUN_FOLDERS = ("figures",)


def check_run_dir(
    out_dir: Path,
    subfolders: Sequence[str] = (),
    *,
    files: Sequence[str] = RUN_FILES,
    folders: Sequence[str] = RUN_FOLDERS,
) -> None:
    """Check, before any work and without writing, that a run can be written into ``out_dir``.

    ``out_dir`` (and each of ``subfolders`` inside it) must be a folder or not exist yet, with
    its nearest existing parent a writable folder, and nothing of another kind may stand where
    the command writes its ``files`` and ``folders`` (a run's: :data:`RUN_FILES`,
    :data:`RUN_FOLDERS`) — otherwise it would fail after writing half of its outputs.

    Raises
    ------
    OutputError
        Naming the path in the way and what it is.
    """
    for folder in (out_dir, *(out_dir / name for name in subfolders)):
        if not folder.exists():
            _check_creatable(folder, f"--out {out_dir}")
            continue
        if not folder.is_dir():
            raise OutputError(f"--out {folder}: exists and is not a folder")
        if not os.access(folder, os.W_OK | os.X_OK):
            raise OutputError(f"--out {folder}: the folder is not writable")
        for name in files:
            if (folder / name).exists() and not (folder / name).is_file():
                raise OutputError(f"{folder / name}: is in the way (vahead writes a file there)")
        for name in folders:
            if (folder / name).exists() and not (folder / name).is_dir():
                raise OutputError(f"{folder / name}: is in the way (vahead writes a folder there)")


def check_output_file(path: Path, label: str) -> None:
    """Check, before the work that produces it, that the file ``path`` can be written.

    ``label`` names the option in messages (``"--junit"``).

    Raises
    ------
    OutputError
        ``path`` is a folder, or its nearest existing parent is a file or not writable.
    """
    if path.is_dir():
        raise OutputError(f"{label} {path}: is a folder, expected a file path")
    if path.exists():
        if not os.access(path.parent, os.W_OK | os.X_OK):
            raise OutputError(f"{label} {path}: its folder is not writable")
        return
    _check_creatable(path, f"{label} {path}")


def _check_creatable(path: Path, label: str) -> None:
    """``path`` does not exist; its nearest existing parent must be a writable folder."""
    parent = next((p for p in path.parents if p.exists()), Path("."))
    if not parent.is_dir():
        raise OutputError(f"{label}: {parent} is a file, not a folder")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise OutputError(f"{label}: cannot create files or folders in {parent}")


def make_run_dir(path: Path) -> None:
    """Create the folder ``path`` and its parents (no error if it exists).

    Raises
    ------
    OutputError
        The folder cannot be created (a file in the way, no permission, read-only disk).
    """
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise OutputError(f"{path}: cannot create the folder ({err.strerror or err})") from err


def write_bytes_atomic(path: Path, data: bytes) -> None:
    """Write ``data`` through a temporary file and rename (:class:`OutputError` on failure)."""
    _write_atomic(path, data)


def json_text(doc: Mapping[str, Any]) -> str:
    """A document as vahead writes JSON: indented, UTF-8 text, non-finite floats as null."""
    return json.dumps(jsonable(doc), indent=2, ensure_ascii=False, allow_nan=False)


def write_json_atomic(path: Path, doc: Mapping[str, Any]) -> None:
    """Write JSON (:func:`json_text`) through a temporary file and rename, so no half-written
    file remains."""
    _write_atomic(path, json_text(doc).encode("utf-8"))


def write_document(path: Path, doc: Mapping[str, Any], schema: str) -> None:
    """Write a JSON document of the given schema (:func:`write_json_atomic`).

    Raises
    ------
    ValueError
        ``doc["schema"]`` is another schema (a programming error, not bad input).
    """
    if doc.get("schema") != schema:
        raise ValueError(f"{path.name}: expected a {schema} document, got {doc.get('schema')!r}")
    write_json_atomic(path, doc)


def write_csv_atomic(path: Path, frame: pd.DataFrame) -> dict[str, FloatArray]:
    """Write a DataFrame as CSV atomically (floats as ``%.10g``, NaN as empty fields).

    The bytes of ``frame.to_csv(index=False, float_format="%.10g")``, formatted with numpy
    in blocks (:mod:`vahead_cli.runfolder.csvtext`): pandas' per-value formatting took 11 s for
    a 10 h estimates.csv.

    Returns
    -------
    dict
        Float column name -> its values as the file holds them (ten significant digits).
    """
    written: dict[str, FloatArray] = {}

    def write(handle: BinaryIO) -> None:
        written.update(write_csv(handle, frame))

    _write_atomic(path, write)
    return written


def _write_atomic(path: Path, content: bytes | Callable[[BinaryIO], object]) -> None:
    make_run_dir(path.parent)
    try:
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    except OSError as err:
        raise OutputError(f"{path}: cannot write ({err.strerror or err})") from err
    try:
        with os.fdopen(fd, "wb") as fh:
            if isinstance(content, bytes):
                fh.write(content)
            else:
                content(fh)
        # mkstemp creates 0600; give the file the user's usual permissions (shared run folders).
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, path)
    except OSError as err:
        Path(tmp).unlink(missing_ok=True)
        raise OutputError(f"{path}: cannot write ({err.strerror or err})") from err
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def jsonable(x: Any) -> Any:
    """``x`` with numpy scalars as Python ones, tuples as lists and non-finite floats as None."""
    if isinstance(x, Mapping):
        return {str(k): jsonable(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [jsonable(v) for v in x]
    if isinstance(x, np.generic):
        x = x.item()
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    return x


def reject_json_constant(name: str) -> float:
    """``json.loads`` hook (``parse_constant``) for vahead's JSON files: NaN and Infinity are
    not JSON, and vahead writes null where a value is not known, never a non-finite number."""
    raise ValueError(f"{name} is not JSON (a value not known is null)")


def read_text_file(path: Path, *, error: ErrorClass, what: str) -> str:
    """The UTF-8 text of an input file.

    Parameters
    ----------
    path
        The file.
    error
        The error class to raise (the file's: a truth file's, a run folder's).
    what
        What the file is, for messages (``"truth file"``).

    Raises
    ------
    VaheadError
        (``error``) Missing, unreadable or not UTF-8 text.
    """
    try:
        return Path(path).read_text(encoding="utf-8")
    except FileNotFoundError as err:
        raise error(f"{path}: {what} not found") from err
    except OSError as err:
        raise error(f"{path}: cannot read the {what} ({err.strerror or err})") from err
    except UnicodeDecodeError as err:
        raise error(f"{path}: not a text file (byte {err.start} is not UTF-8)") from err


def read_json(path: Path, *, error: ErrorClass, what: str) -> Any:
    """Read a JSON file strictly (NaN and Infinity refused; arguments as
    :func:`read_text_file`).

    Raises
    ------
    VaheadError
        (``error``) As :func:`read_text_file`, or not JSON, or holding NaN/Infinity.
    """
    text = read_text_file(path, error=error, what=what)
    try:
        return json.loads(text, parse_constant=reject_json_constant)
    except json.JSONDecodeError as err:
        raise error(
            f"{path}: not valid JSON at line {err.lineno} column {err.colno} ({err.msg})"
        ) from err
    except ValueError as err:
        raise error(f"{path}: {err}") from err
