"""results.json and estimates.csv of a finished analysis (DESIGN.md, schema vahead.results/1).

Every value that cannot be estimated is ``null`` in JSON and empty in CSV: never a number
made up to fill the gap.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np
import pandas as pd

from vahead_cli import __version__
from vahead_cli.errors import OutputError
from vahead_cli.estimation.types import DriveResult, TrackResult
from vahead_cli.runfolder.csvtext import FloatArray, write_csv

SCHEMA = "vahead.results/1"

#: The files a run folder holds (analyze, validate, sensitivity and the report write them).
RUN_FILES = (
    "results.json",
    "estimates.csv",
    "truth_samples.csv",
    "validation.json",
    "confusion.csv",
    "sensitivity.json",
    "sensitivity.csv",
    "report.html",
    "errors.md",
    "errors.csv",
)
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


def finite_or_none(x: object) -> float | None:
    """A finite float, or None for NaN/inf/None (JSON null)."""
    if x is None:
        return None
    try:
        f = float(x)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return None
    return f if math.isfinite(f) else None


def target_summary(res: TrackResult) -> dict[str, Any]:
    """The per-target entry of results.json."""
    tr = res.track
    coasts = [
        {
            "t_start_s": c.t_start_s,
            "t_end_s": c.t_end_s,
            "kappa_mean": finite_or_none(c.kappa_mean),
            "accepted": c.accepted,
            "mass_kg": finite_or_none(c.mass_kg),
        }
        for c in res.coasting_intervals
    ]
    fulls = [
        {
            "t_start_s": f.t_start_s,
            "t_end_s": f.t_end_s,
            "max_force_n": finite_or_none(f.max_force_n),
        }
        for f in res.full_power_intervals
    ]
    return {
        "target_id": tr.target_id,
        "vehicle_class": tr.vehicle_class,
        "t_start_s": float(tr.t_s[0]) if tr.n else None,
        "t_end_s": float(tr.t_s[-1]) if tr.n else None,
        "estimated": tr.estimated,
        "mass_kg": finite_or_none(res.final("mass_kg")),
        "max_force_n": finite_or_none(res.final("max_force_n")),
        "max_power_w": finite_or_none(res.final("max_power_w")),
        "critical_grade_pct": {
            "estimated": finite_or_none(res.final("critical_grade_pct_estimated")),
            "measured": finite_or_none(res.final("critical_grade_pct_measured")),
        },
        "time_to_first_mass_s": finite_or_none(res.time_to_first_s("mass_kg")),
        "time_to_first_power_s": finite_or_none(res.time_to_first_s("max_power_w")),
        "coasting_intervals": coasts,
        "full_power_intervals": fulls,
        **{k: _jsonable(v) for k, v in res.summary.items()},
    }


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


def _truth_warnings(result: DriveResult, truth: Mapping[str, Any] | None) -> list[str]:
    """A truth file that names none of the drive's targets scores nothing: say so."""
    if not truth:
        return []
    named = {str(k) for k in truth.get("targets", {})}
    present = {r.track.target_id for r in result.tracks}
    if "*" in named or named & present:
        return []
    return [
        f"the truth names targets {', '.join(sorted(named)) or 'none'}; the drive has "
        f"{', '.join(sorted(present)) or 'none'}: no target is scored against it"
    ]


def results_document(
    result: DriveResult,
    *,
    method: str,
    detector: str = "thesis",
    truth: Mapping[str, Any] | None = None,
    vehicle_file: Path | None = None,
) -> dict[str, Any]:
    """The results.json document.

    ``vehicle_file``: the vehicle file whose parameters ``params`` holds (recorded as
    ``vehicle_file``, null without one).
    """
    meta = result.frame.meta
    t = result.frame.t_s
    doc: dict[str, Any] = {
        "schema": SCHEMA,
        "input": list(meta.source),
        "vahead_version": __version__,
        "method": method,
        "detector": detector,
        "subject": result.subject,
        "params": result.settings.flat(),
        "vehicle_file": str(vehicle_file) if vehicle_file is not None else None,
        "drive": {
            "duration_s": float(t[-1] - t[0]) if t.size else 0.0,
            "source": list(meta.source),
            "format": meta.format,
            "signal_map": meta.signal_map,
            "start_time_ns": meta.start_time_ns,
            "undecodable_messages": meta.undecodable_messages,
        },
        "warnings": warnings_for(result) + _truth_warnings(result, truth),
        "targets": [target_summary(r) for r in result.tracks],
    }
    if truth is not None:
        doc["truth"] = dict(truth)
    return doc


def write_bytes_atomic(path: Path, data: bytes) -> None:
    """Write ``data`` through a temporary file and rename (:class:`OutputError` on failure)."""
    _write_atomic(path, data)


def write_json_atomic(path: Path, doc: Mapping[str, Any]) -> None:
    """Write JSON through a temporary file and rename, so no half-written file remains."""
    text = json.dumps(_jsonable(doc), indent=2, ensure_ascii=False, allow_nan=False)
    _write_atomic(path, text.encode("utf-8"))


def write_csv_atomic(path: Path, frame: pd.DataFrame) -> dict[str, FloatArray]:
    """Write a DataFrame as CSV atomically (floats as ``%.10g``, NaN as empty fields).

    The bytes of ``frame.to_csv(index=False, float_format="%.10g")``, formatted with numpy
    in blocks (:mod:`vahead_cli.runfolder.csvtext`): pandas' per-value formatting took 11 s for a
    10 h
    estimates.csv.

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


def _jsonable(x: Any) -> Any:
    if isinstance(x, Mapping):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.generic):
        x = x.item()
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    return x


@dataclass(frozen=True, kw_only=True)
class WrittenRun:
    """What :func:`write_run` wrote, for drawing the report without reading it back."""

    #: The results.json document.
    document: dict[str, Any]
    #: estimates.csv's table with every float as the file holds it (ten significant digits).
    estimates: pd.DataFrame


def write_run(
    out_dir: Path,
    result: DriveResult,
    *,
    method: str,
    detector: str = "thesis",
    truth: Mapping[str, Any] | None = None,
    vehicle_file: Path | None = None,
) -> WrittenRun:
    """Write results.json and estimates.csv into ``out_dir`` (``vehicle_file``: as
    :func:`results_document`).

    Returns
    -------
    WrittenRun
        The document and the table as written (floats as they read back from the file).
    """
    doc = results_document(
        result, method=method, detector=detector, truth=truth, vehicle_file=vehicle_file
    )
    table = result.estimates_table()
    make_run_dir(out_dir)
    written = write_csv_atomic(out_dir / "estimates.csv", table)
    write_json_atomic(out_dir / "results.json", doc)
    columns = {str(name): written.get(str(name), table[name]) for name in table.columns}
    del table
    return WrittenRun(document=doc, estimates=pd.DataFrame(columns, copy=False))


def write_results(
    out_dir: Path,
    result: DriveResult,
    *,
    method: str,
    detector: str = "thesis",
    truth: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """Write results.json and estimates.csv into ``out_dir``; returns the results document."""
    return write_run(out_dir, result, method=method, detector=detector, truth=truth).document
