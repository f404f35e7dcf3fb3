"""``vahead batch``: analyse many drive logs into one fleet table, locally or on Dask.

The flow is: discover the logs (folders searched recursively, formats by their first bytes),
skip those already complete in the manifest (``--resume``), run :func:`run_log` on each of the
others — in this process (``jobs=1``), in a pool of worker processes, or as tasks of a Dask
scheduler — and gather the small records it returns (the target rows and a status; frames
never leave the worker). Each log's run folder is written by the worker into a temporary
folder beside its final place and renamed, so a folder under ``DIR/runs/`` is complete or
absent. When every log is done, the fleet table, the failures table, the per-log table and
the fleet summary are computed and then written, each file atomically.

A log that fails is recorded with its one-line reason and does not stop the batch. A worker
process that dies (out of memory, a crash in a decoder) takes down only the logs it was
running: the pool is restarted and the suspects are re-run one at a time, so the log that
kills a worker is the only one recorded as an error.

Output folder ``DIR``::

    manifest.json      per log: input size and mtime, status, run folder, options
    runs/<name>/       one ``vahead analyze`` run folder per log that was read
    targets.parquet    the fleet table, one row per target of every log
    targets.csv        the same table as CSV
    failures.csv       log, error, error_type of every log that failed
    logs.csv           log, status, run, drive duration, targets, wall time
    fleet.html         the fleet summary, with figures/*.png
"""

from __future__ import annotations

import contextlib
import datetime as dt
import hashlib
import io
import json
import os
import re
import shutil
import tempfile
import time
import uuid
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Final, Literal

import pandas as pd

from vahead_cli import __version__
from vahead_cli.apps.executor import (
    ExecutorSettings,
    connect_scheduler,
    execute,
    one_line,
    require_extra,
)
from vahead_cli.apps.logs import group_drives, is_log_folder, walk_logs
from vahead_cli.apps.options import JobOptions, detector_of
from vahead_cli.errors import InputFileError, ResultsError, VaheadError
from vahead_cli.estimation.names import ALIASES, method_name
from vahead_cli.runfolder.document import ResultsDocument
from vahead_cli.runfolder.files import check_run_dir, write_bytes_atomic
from vahead_cli.runfolder.results import read_results

Status = Literal["ok", "failed", "error"]
Record = dict[str, Any]
TaskFunction = Callable[["LogTask"], Record]
#: ``progress(total, record)``: called once per log of the batch, skipped ones included.
ProgressFn = Callable[[int, Record], None]

MANIFEST_SCHEMA: Final = "vahead.batch-manifest/1"
#: The files a batch folder holds besides runs/ and figures/.
BATCH_FILES: Final = (
    "manifest.json",
    "targets.parquet",
    "targets.csv",
    "failures.csv",
    "logs.csv",
    "fleet.html",
)

#: Columns of the fleet table (targets.parquet / targets.csv), in order, with their dtype.
TARGET_COLUMNS: Final[dict[str, str]] = {
    "log": "string",
    "target_id": "string",
    "vehicle_class": "string",
    "t_start_s": "float64",
    "t_end_s": "float64",
    "duration_s": "float64",
    "mass_kg": "float64",
    "max_power_w": "float64",
    "c_air": "float64",
    "c_r": "float64",
    "critical_grade_pct_estimated": "float64",
    "critical_grade_pct_measured": "float64",
    "coasting_accepted": "int64",
    "coasting_rejected": "int64",
    "full_power_intervals": "int64",
    "trusted_from_s": "float64",
    "method": "string",
    "estimated": "bool",
    "run": "string",
}
#: Columns of failures.csv.
FAILURE_COLUMNS: Final[dict[str, str]] = {
    "log": "string",
    "error": "string",
    "error_type": "string",
}
#: Columns of logs.csv (one row per log of the batch).
LOG_COLUMNS: Final[dict[str, str]] = {
    "log": "string",
    "status": "string",
    "skipped": "bool",
    "run": "string",
    "drive_duration_s": "float64",
    "targets": "int64",
    "wall_s": "float64",
    "error": "string",
}

#: Characters kept in a run folder name; anything else becomes ``_``.
_UNSAFE_NAME_CHARS: Final = re.compile(r"[^A-Za-z0-9._-]+")
_TMP_PREFIX: Final = ".tmp-"
_OLD_PREFIX: Final = ".old-"


@dataclass(frozen=True, kw_only=True)
class BatchSettings:
    """Timing and sizing of the batch machinery (not of the estimation)."""

    #: Least time between two manifest writes [s]: the manifest of thousands of logs is
    #: rewritten whole, so writing it after every log would cost O(n²); one write a second
    #: loses at most a second of work to an interrupt (and that work is redone on resume).
    manifest_interval_s: float = 1.0
    #: Longest run-folder name [characters] before the hash suffix: well under the 255-byte
    #: limit of common file systems, with room for the temporary-folder prefix.
    max_name_chars: int = 96
    #: The pool and the Dask connection.
    executor: ExecutorSettings = field(default_factory=ExecutorSettings)


#: The per-log options of a batch that is given none: ``vahead analyze``'s defaults.
_ANALYZE_DEFAULTS: Final = JobOptions()


@dataclass(frozen=True, kw_only=True)
class BatchOptions:
    """How every log of a batch is analysed."""

    #: The options of ``vahead analyze`` (method, map, DBC, vehicle file, report, ...).
    job: JobOptions = _ANALYZE_DEFAULTS
    #: Use ``<log>.truth.json`` beside a log when it exists (simulated drives).
    truth_beside: bool = True


@dataclass(frozen=True, kw_only=True)
class LogFile:
    """One log found by :func:`discover_logs`.

    Parameters
    ----------
    path
        Absolute path of the file, or of the ROS 2 bag folder.
    parts
        Every file of the drive, ``path`` first (a CAN log of the same drive follows it).
    log
        Its path relative to the common folder of the batch inputs (POSIX separators): the
        key of the fleet table.
    name
        Stable run-folder name derived from ``log``.
    size_bytes
        Size [bytes] of all its files (a bag folder: the sum over its files).
    mtime_ns
        Latest modification time of its files [ns since the epoch].
    """

    path: Path
    parts: tuple[Path, ...]
    log: str
    name: str
    size_bytes: int
    mtime_ns: int


@dataclass(frozen=True, kw_only=True)
class LogTask:
    """What a worker needs to analyse one log: small, picklable, absolute paths only."""

    #: The files of the drive, the message log first.
    log_paths: tuple[Path, ...]
    log: str
    run: str
    runs_dir: Path
    options: BatchOptions = BatchOptions()

    @property
    def log_path(self) -> Path:
        """The drive's main file (named in messages)."""
        return self.log_paths[0]


@dataclass(frozen=True, kw_only=True)
class BatchResult:
    """What :func:`run_batch` did and wrote."""

    out_dir: Path
    #: One record per log of the batch, sorted by log (see :func:`run_log`).
    records: tuple[Record, ...]
    targets: pd.DataFrame
    failures: pd.DataFrame
    logs: pd.DataFrame
    #: Logs analysed now (not skipped), and how long that took [s].
    analysed: int
    elapsed_s: float
    #: Where the logs ran, in words ("2 local processes", "Dask scheduler tcp://…").
    runner: str
    paths: tuple[Path, ...] = field(default_factory=tuple)
    #: What the batch noticed besides the logs (a Dask worker of another vahead version).
    notes: tuple[str, ...] = ()

    @property
    def skipped(self) -> int:
        """Logs skipped by ``--resume``."""
        return sum(1 for r in self.records if r.get("skipped"))

    @property
    def failed(self) -> int:
        """Logs that failed (bad input, or an error in a worker)."""
        return sum(1 for r in self.records if r["status"] != "ok")

    @property
    def throughput_logs_per_s(self) -> float | None:
        """Logs analysed per second of wall time [1/s], None when nothing ran."""
        if self.analysed == 0 or self.elapsed_s <= 0:
            return None
        return self.analysed / self.elapsed_s


# --------------------------------------------------------------------------- discovery


def discover_logs(
    paths: Sequence[str | Path],
    *,
    exclude: Sequence[str | Path] = (),
    settings: BatchSettings = BatchSettings(),
) -> list[LogFile]:
    """Every log under ``paths``, sorted by their relative path.

    A file named on the command line is always taken. In a folder (searched recursively,
    hidden entries skipped) a file is a log when its first bytes are MCAP, a ROS 1 bag or
    SQLite (ROS 2), MDF or BLF, or its text is a Vector ASC or candump log, or when it has a
    log suffix (``.mcap .bag .db3 .mf4 .blf .csv .tsv``, and ``.csv.gz .csv.bz2 .csv.xz
    .csv.zst``) — so an empty or corrupt log is analysed and reported, while notes and other
    text files are not taken for CSV. A CAN log goes with the message log of the same drive
    (:func:`group_drives`). A folder holding
    ``metadata.yaml`` is one ROS 2 bag; a folder holding ``results.json`` and
    ``estimates.csv`` is a vahead run folder and is skipped, as are ``*.truth.*`` files
    beside simulated logs and everything under ``exclude``.

    Parameters
    ----------
    paths
        Log files, ROS 2 bag folders and folders to search.
    exclude
        Folders to leave out (the batch's own output folder).
    settings
        Name length limit.

    Returns
    -------
    list of LogFile
        One per distinct log.

    Raises
    ------
    InputFileError
        A path does not exist, or no log is found.
    """
    if not paths:
        raise InputFileError("no log or folder given")
    excluded = [Path(p).resolve() for p in exclude]
    found: list[Path] = []
    roots: list[Path] = []
    for given in paths:
        p = Path(os.path.abspath(given))
        if not p.exists():
            raise InputFileError(f"{given}: no such file or folder")
        if p.is_dir() and not is_log_folder(p):
            roots.append(p)
            found += list(walk_logs(p, exclude=excluded))
        else:
            roots.append(p.parent)
            found.append(p)
    base = Path(os.path.commonpath([str(r) for r in roots]))
    seen: set[Path] = set()
    unique: list[Path] = []
    for path in found:
        key = path.resolve()
        if key not in seen:
            seen.add(key)
            unique.append(path)
    logs: list[LogFile] = []
    for parts in group_drives(unique):
        rel = parts[0].relative_to(base).as_posix()
        stats = [_size_mtime(x) for x in parts]
        logs.append(
            LogFile(
                path=parts[0],
                parts=tuple(parts),
                log=rel,
                name=run_name(rel, settings=settings),
                size_bytes=sum(size for size, _ in stats),
                mtime_ns=max(mtime for _, mtime in stats),
            )
        )
    if not logs:
        listing = ", ".join(str(p) for p in paths)
        raise InputFileError(
            f"{listing}: no logs found (MCAP, ROS 1/2 bags, CSV or CAN logs, searched recursively)"
        )
    logs.sort(key=lambda x: x.log)
    return logs


def run_name(log: str, *, settings: BatchSettings = BatchSettings()) -> str:
    """The run-folder name of a log: its relative path made file-name safe, plus a hash.

    ``truck7/2024-05-01.mcap`` becomes ``truck7__2024-05-01.mcap-<8 hex>``. The hash of the
    relative path keeps names distinct where the readable part collides (``a/b`` and ``a__b``)
    and the same from run to run, so ``--resume`` finds the folder again.
    """
    readable = _UNSAFE_NAME_CHARS.sub("_", log.replace("/", "__")).strip("._") or "log"
    digest = hashlib.sha1(log.encode("utf-8")).hexdigest()[:8]
    return f"{readable[: settings.max_name_chars]}-{digest}"


def _size_mtime(path: Path) -> tuple[int, int]:
    if path.is_dir():
        stats = [x.stat() for x in path.iterdir() if x.is_file()]
        return sum(s.st_size for s in stats), max((s.st_mtime_ns for s in stats), default=0)
    st = path.stat()
    return st.st_size, st.st_mtime_ns


# --------------------------------------------------------------------------- the task


def run_log(task: LogTask) -> Record:
    """Analyse one log into its run folder; the task function of every runner.

    The run folder is written into a temporary folder beside the final one and renamed, so
    it is complete or absent. Nothing is raised: bad input gives status ``"failed"`` with the
    one-line reason, any other exception status ``"error"``.

    Parameters
    ----------
    task
        The log and the options.

    Returns
    -------
    dict
        ``log``, ``run``, ``status``, ``error``, ``error_type``, ``rows`` (the fleet-table
        rows of its targets), ``drive_duration_s`` [s] and ``wall_s`` [s]: plain values only.
    """
    from vahead_cli.apps.jobs import analyze_log
    from vahead_cli.apps.logs import truth_beside

    started = time.perf_counter()
    runs_dir = task.runs_dir
    final = runs_dir / task.run
    tmp: Path | None = None
    try:
        runs_dir.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=f"{_TMP_PREFIX}{task.run}-", dir=runs_dir))
        truth = truth_beside(task.log_path) if task.options.truth_beside else None
        job = analyze_log(list(task.log_paths), tmp, task.options.job, truth=truth)
        _replace_folder(tmp, final)
        tmp = None
        return _record(
            task,
            status="ok",
            rows=target_rows(job.results, log=task.log, run=f"runs/{task.run}"),
            drive_duration_s=job.results.duration_s,
            wall_s=time.perf_counter() - started,
        )
    except VaheadError as err:
        message = str(err) if tmp is None else str(err).replace(str(tmp), str(final))
        return _record(
            task,
            status="failed",
            error=one_line(message),
            error_type=type(err).__name__,
            wall_s=time.perf_counter() - started,
        )
    except Exception as err:
        return _record(
            task,
            status="error",
            error=one_line(f"{task.log_path}: {type(err).__name__}: {err}"),
            error_type=type(err).__name__,
            wall_s=time.perf_counter() - started,
        )
    finally:
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)


def _record(
    task: LogTask,
    *,
    status: Status,
    rows: list[dict[str, Any]] | None = None,
    error: str | None = None,
    error_type: str | None = None,
    drive_duration_s: float | None = None,
    wall_s: float | None = None,
) -> Record:
    return {
        "log": task.log,
        "run": f"runs/{task.run}" if status == "ok" else None,
        "status": status,
        "error": error,
        "error_type": error_type,
        "rows": rows or [],
        "drive_duration_s": drive_duration_s,
        "wall_s": wall_s,
        "skipped": False,
    }


def _replace_folder(tmp: Path, final: Path) -> None:
    """Put ``tmp`` in the place of ``final`` by renames (the old folder is removed after)."""
    old: Path | None = None
    if final.exists():
        old = final.with_name(f"{_OLD_PREFIX}{final.name}-{uuid.uuid4().hex[:8]}")
        os.replace(final, old)
    os.replace(tmp, final)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


def _num(x: object) -> float | None:
    if isinstance(x, bool) or not isinstance(x, int | float):
        return None
    f = float(x)
    return f if f == f and abs(f) != float("inf") else None


def target_rows(doc: ResultsDocument, *, log: str, run: str | None) -> list[dict[str, Any]]:
    """The fleet-table rows (:data:`TARGET_COLUMNS`) of one results.json document.

    The robust method's keys (``c_air`` [1/m], ``c_r``, ``trusted_from_s`` [s], per-target
    ``method``) are taken when present and are None otherwise; the method falls back to the
    document's.

    Parameters
    ----------
    doc
        A ``vahead.results/1`` document.
    log
        The log's relative path (the table's key).
    run
        The run folder relative to the batch folder.

    Returns
    -------
    list of dict
        One row per target, in the document's order.
    """
    rows = []
    for tgt in doc.targets:
        accepted = sum(1 for c in tgt.coasting_intervals if c.accepted)
        t0, t1 = _num(tgt.t_start_s), _num(tgt.t_end_s)
        rows.append(
            {
                "log": log,
                "target_id": tgt.target_id,
                "vehicle_class": tgt.vehicle_class,
                "t_start_s": t0,
                "t_end_s": t1,
                "duration_s": t1 - t0 if t0 is not None and t1 is not None else None,
                "mass_kg": tgt.mass_kg,
                "max_power_w": tgt.max_power_w,
                "c_air": tgt.c_air,
                "c_r": tgt.c_r,
                "critical_grade_pct_estimated": tgt.critical_grade.estimated,
                "critical_grade_pct_measured": tgt.critical_grade.measured,
                "coasting_accepted": accepted,
                "coasting_rejected": len(tgt.coasting_intervals) - accepted,
                "full_power_intervals": len(tgt.full_power_intervals),
                "trusted_from_s": tgt.trusted_from_s,
                "method": tgt.method or doc.method,
                "estimated": tgt.estimated,
                "run": run,
            }
        )
    return rows


def _failed(task: LogTask, reason: str, error_type: str) -> Record:
    """The record of a log whose worker died or whose task was lost (:func:`execute`)."""
    return _record(
        task, status="error", error=one_line(f"{task.log_path}: {reason}"), error_type=error_type
    )


# --------------------------------------------------------------------------- manifest


def load_manifest(path: Path) -> dict[str, dict[str, Any]]:
    """The per-log entries of a manifest (keyed by absolute log path); {} when absent.

    Raises
    ------
    ResultsError
        The file exists but is not a ``vahead.batch-manifest/1`` document.
    """
    if not path.exists():
        return {}
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise ResultsError(
            f"{path}: unreadable batch manifest ({one_line(err)}); delete it or run "
            "without --resume"
        ) from err
    logs = doc.get("logs") if isinstance(doc, dict) else None
    if (
        not isinstance(doc, dict)
        or doc.get("schema") != MANIFEST_SCHEMA
        or not isinstance(logs, dict)
    ):
        found = doc.get("schema") if isinstance(doc, dict) else type(doc).__name__
        raise ResultsError(
            f"{path}: expected a batch manifest with schema {MANIFEST_SCHEMA}, found {found!r}; "
            "delete it or run without --resume"
        )
    return {str(k): dict(v) for k, v in logs.items() if isinstance(v, dict)}


def write_manifest(path: Path, entries: Mapping[str, Mapping[str, Any]]) -> None:
    """Write the manifest atomically (temporary file, then rename)."""
    doc = {
        "schema": MANIFEST_SCHEMA,
        "vahead_version": __version__,
        "logs": {k: dict(entries[k]) for k in sorted(entries)},
    }
    write_bytes_atomic(path, json.dumps(doc, indent=1, allow_nan=False).encode("utf-8"))


def _options_key(options: BatchOptions) -> dict[str, Any]:
    """What a run folder depends on besides its input: compared on ``--resume``."""
    job = options.job
    method = method_name(job.method)
    return {
        "method": method,
        "detector": detector_of(method),
        "signal_map_sha256": _sha256(job.signal_map) if job.signal_map else None,
        "dbc_sha256": [_sha256(p) for p in job.dbc],
        "vehicle_sha256": _sha256(job.vehicle_file) if job.vehicle_file else None,
        "report": job.report,
        "truth_beside": options.truth_beside,
        "recover": job.recover,
        # only when off: the manifests of batches from before the own sensor stay resumable
        **({} if job.own_sensor else {"own_sensor": False}),
        **({"own_vehicle_sha256": _sha256(job.own_vehicle_file)} if job.own_vehicle_file else {}),
    }


def _sha256(path: Path) -> str:
    try:
        return hashlib.sha256(path.read_bytes()).hexdigest()
    except OSError as err:
        raise InputFileError(f"{path}: cannot read ({err.strerror or err})") from err


def _manifest_entry(log: LogFile, record: Record, options_key: Mapping[str, Any]) -> dict[str, Any]:
    return {
        "log": log.log,
        "parts": [str(p) for p in log.parts],
        "run": record["run"],
        "size_bytes": log.size_bytes,
        "mtime_ns": log.mtime_ns,
        "status": record["status"],
        "error": record["error"],
        "error_type": record["error_type"],
        "drive_duration_s": record["drive_duration_s"],
        "wall_s": record["wall_s"],
        "vahead_version": __version__,
        "finished_utc": dt.datetime.now(dt.timezone.utc).isoformat(timespec="seconds"),
        **options_key,
    }


def _resumed_record(
    log: LogFile,
    entry: Mapping[str, Any] | None,
    out_dir: Path,
    options_key: Mapping[str, Any],
) -> Record | None:
    """The record of a log whose outputs are complete, or None when it must run again.

    Complete means: same input size and mtime, same options, and either status ``ok`` with
    its run folder in place (results.json, and report.html when reports are drawn), or status
    ``failed`` (bad input) under the same vahead version. Status ``error`` is always re-run.
    """
    if entry is None:
        return None
    if entry.get("size_bytes") != log.size_bytes or entry.get("mtime_ns") != log.mtime_ns:
        return None
    if entry.get("parts") != [str(p) for p in log.parts]:
        return None
    # A manifest of an older version names the robust method by its old name.
    method = str(entry.get("method"))
    entry = {**entry, "method": ALIASES.get(method, method)}
    compared = ("method", "detector", "signal_map_sha256", "dbc_sha256", "vehicle_sha256")
    for key in (*compared, "truth_beside", "recover"):
        if entry.get(key) != options_key[key]:
            return None
    if options_key["report"] and not entry.get("report"):
        return None
    base = {
        "log": log.log,
        "drive_duration_s": _num(entry.get("drive_duration_s")),
        "wall_s": _num(entry.get("wall_s")),
        "skipped": True,
    }
    if entry.get("status") == "failed" and entry.get("vahead_version") == __version__:
        return {
            **base,
            "run": None,
            "status": "failed",
            "error": str(entry.get("error")),
            "error_type": entry.get("error_type"),
            "rows": [],
        }
    run = f"runs/{log.name}"
    if entry.get("status") != "ok" or entry.get("run") != run:
        return None
    folder = out_dir / run
    if options_key["report"] and not (folder / "report.html").is_file():
        return None
    try:
        doc = read_results(folder / "results.json")
    except ResultsError:
        return None
    return {
        **base,
        "run": run,
        "status": "ok",
        "error": None,
        "error_type": None,
        "rows": target_rows(doc, log=log.log, run=run),
        "drive_duration_s": doc.duration_s,
    }


# --------------------------------------------------------------------------- tables


def _table(rows: Sequence[Mapping[str, Any]], columns: Mapping[str, str]) -> pd.DataFrame:
    data = {name: [r.get(name) for r in rows] for name in columns}
    frame = pd.DataFrame(data, columns=list(columns))
    return frame.astype(dict(columns)) if len(frame) else _empty(columns)


def _empty(columns: Mapping[str, str]) -> pd.DataFrame:
    return pd.DataFrame({name: pd.Series([], dtype=dtype) for name, dtype in columns.items()})


def fleet_table(records: Sequence[Record]) -> pd.DataFrame:
    """The fleet table: every target row of every log, sorted by log (:data:`TARGET_COLUMNS`)."""
    ordered = sorted(records, key=lambda r: str(r["log"]))
    return _table([row for r in ordered for row in r["rows"]], TARGET_COLUMNS)


def failures_table(records: Sequence[Record]) -> pd.DataFrame:
    """Log, one-line error and error type of every log that failed, sorted by log."""
    bad = sorted((r for r in records if r["status"] != "ok"), key=lambda r: str(r["log"]))
    return _table(bad, FAILURE_COLUMNS)


def logs_table(records: Sequence[Record]) -> pd.DataFrame:
    """One row per log: status, run folder, drive duration [s], targets, wall time [s]."""
    ordered = sorted(records, key=lambda r: str(r["log"]))
    rows = [{**r, "targets": len(r["rows"]), "skipped": bool(r.get("skipped"))} for r in ordered]
    return _table(rows, LOG_COLUMNS)


def table_csv(frame: pd.DataFrame) -> bytes:
    """A table as CSV bytes (empty field for a missing value, floats to 10 digits)."""
    return frame.to_csv(index=False, float_format="%.10g", lineterminator="\n").encode("utf-8")


def table_parquet(frame: pd.DataFrame) -> bytes:
    """A table as Parquet bytes (pyarrow).

    Raises
    ------
    MissingExtraError
        pyarrow is not installed (the ``[fleet]`` extra).
    """
    require_extra("pyarrow", "the fleet table targets.parquet")
    buffer = io.BytesIO()
    frame.to_parquet(buffer, engine="pyarrow", index=False)
    return buffer.getvalue()


# --------------------------------------------------------------------------- the batch


def run_batch(
    paths: Sequence[str | Path],
    out_dir: str | Path,
    *,
    options: BatchOptions = BatchOptions(),
    jobs: int | None = None,
    scheduler: str | Any | None = None,
    resume: bool = False,
    progress: ProgressFn | None = None,
    task_fn: TaskFunction = run_log,
    settings: BatchSettings = BatchSettings(),
) -> BatchResult:
    """Analyse every log under ``paths`` into ``out_dir`` and write the fleet tables.

    Parameters
    ----------
    paths
        Log files and folders (searched recursively; see :func:`discover_logs`).
    out_dir
        The batch folder (created if absent); layout in the module docstring.
    options
        How each log is analysed.
    jobs
        Worker processes of the local pool; 1 runs in this process; None = the cores.
    scheduler
        A Dask scheduler address (``tcp://host:port``) or a ``distributed.Client``: run the
        logs as tasks of that cluster instead of the local pool.
    resume
        Skip logs whose outputs are complete in the manifest (see :func:`_resumed_record`).
    progress
        Called as ``progress(total, record)`` for every log (skipped ones first).
    task_fn
        The task function (default :func:`run_log`); must be importable by the workers.
    settings
        Timing and sizing of the machinery.

    Returns
    -------
    BatchResult
        Records and tables of every log of the batch.

    Raises
    ------
    InputFileError
        A path does not exist, no log is found, or ``out_dir`` is not a folder.
    SignalMapError, VaheadError
        The signal map or the method is invalid; the scheduler does not answer.
    MissingExtraError
        dask, distributed or pyarrow is missing (the ``[fleet]`` extra).
    ResultsError
        The manifest is corrupt (with ``resume``), another batch writes to ``out_dir``, or
        the outputs cannot be written.
    """
    out = Path(os.path.abspath(out_dir))
    if out.exists() and not out.is_dir():
        raise InputFileError(f"--out {out_dir}: exists and is not a folder")
    check_run_dir(out, files=BATCH_FILES, folders=("runs", "figures"))
    if jobs is not None and jobs < 1:
        raise VaheadError(f"--jobs {jobs}: expected a number of processes >= 1")
    require_extra("pyarrow", "the fleet table targets.parquet")
    options = _checked_options(options)
    options_key = _options_key(options)
    logs = discover_logs(paths, exclude=[out], settings=settings)
    if resume:
        load_manifest(out / "manifest.json")  # a corrupt manifest fails before any write
    client: Any = scheduler
    notes: tuple[str, ...] = ()
    if isinstance(scheduler, str):
        cluster = connect_scheduler(scheduler, settings=settings.executor)
        client, notes = cluster.client, tuple(filter(None, [cluster.warning]))
    plan = _Plan(
        options=options,
        options_key=options_key,
        jobs=jobs,
        client=client,
        resume=resume,
        progress=progress,
        task_fn=task_fn,
        settings=settings,
    )
    try:
        return replace(_run(logs, out, plan), notes=notes)
    finally:
        if isinstance(scheduler, str) and client is not None:
            client.close()


def _checked_options(options: BatchOptions) -> BatchOptions:
    """``options`` with absolute paths, every file checked once (not once per log).

    Raises
    ------
    VaheadError
        An unknown method, or a signal map, DBC or vehicle file that cannot be used.
    """
    from vahead_cli.readers import load_signal_map
    from vahead_cli.runfolder.vehicle import load_vehicle_file

    job = replace(options.job, method=method_name(options.job.method))
    if job.signal_map is not None:
        signal_map = Path(os.path.abspath(job.signal_map))
        load_signal_map(signal_map)
        job = replace(job, signal_map=signal_map)
    if job.dbc:
        from vahead_cli.readers.can import load_databases

        job = replace(job, dbc=tuple(Path(os.path.abspath(p)) for p in job.dbc))
        load_databases(list(job.dbc))
    if job.vehicle_file is not None:
        vehicle_file = Path(os.path.abspath(job.vehicle_file))
        load_vehicle_file(vehicle_file)
        job = replace(job, vehicle_file=vehicle_file)
    return replace(options, job=replace(job, progress=False))


@dataclass(frozen=True, kw_only=True)
class _Plan:
    """What :func:`run_batch` decided before the logs run."""

    options: BatchOptions
    options_key: Mapping[str, Any]
    jobs: int | None
    client: Any
    resume: bool
    progress: ProgressFn | None
    task_fn: TaskFunction
    settings: BatchSettings


def _run(logs: Sequence[LogFile], out: Path, plan: _Plan) -> BatchResult:
    runs_dir = out / "runs"
    try:
        runs_dir.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise ResultsError(f"--out {out}: cannot create the batch folder ({err})") from err
    with _batch_lock(out):
        _remove_stale(runs_dir)
        manifest_path = out / "manifest.json"
        try:
            manifest = load_manifest(manifest_path)
        except ResultsError:
            if plan.resume:
                raise
            manifest = {}
        by_log = {log.log: log for log in logs}
        records: list[Record] = []
        todo: list[LogTask] = []
        for log in logs:
            entry = manifest.get(str(log.path)) if plan.resume else None
            previous = _resumed_record(log, entry, out, plan.options_key)
            if previous is not None:
                records.append(previous)
            else:
                todo.append(_task(log, runs_dir, plan.options))
        settings = plan.settings

        def report(record: Record) -> None:
            if plan.progress is not None:
                plan.progress(len(logs), record)

        for record in records:
            report(record)
        run = execute(
            todo,
            plan.task_fn,
            _failed,
            jobs=plan.jobs,
            client=plan.client,
            settings=settings.executor,
        )
        started = time.perf_counter()
        last_write = started
        dirty = False
        try:
            for _task_done, record in run.finished:
                records.append(record)
                log = by_log[record["log"]]
                manifest[str(log.path)] = _manifest_entry(log, record, plan.options_key)
                dirty = True
                report(record)
                now = time.perf_counter()
                if now - last_write >= settings.manifest_interval_s:
                    write_manifest(manifest_path, manifest)
                    last_write, dirty = now, False
        finally:
            run.finished.close()
            if dirty:
                write_manifest(manifest_path, manifest)
        elapsed = time.perf_counter() - started
        write_manifest(manifest_path, manifest)
        return _finish(out, records, analysed=len(todo), elapsed_s=elapsed, runner=run.runner)


def _task(log: LogFile, runs_dir: Path, options: BatchOptions) -> LogTask:
    return LogTask(
        log_paths=log.parts, log=log.log, run=log.name, runs_dir=runs_dir, options=options
    )


def _finish(
    out: Path, records: list[Record], *, analysed: int, elapsed_s: float, runner: str
) -> BatchResult:
    """Compute every table and the summary, then write them (each atomically)."""
    from vahead_cli.report.fleet import render_fleet

    records.sort(key=lambda r: str(r["log"]))
    targets = fleet_table(records)
    failures = failures_table(records)
    logs = logs_table(records)
    summary = render_fleet(targets, logs, failures, title=out.name)
    files: dict[Path, bytes] = {
        out / "targets.parquet": table_parquet(targets),
        out / "targets.csv": table_csv(targets),
        out / "failures.csv": table_csv(failures),
        out / "logs.csv": table_csv(logs),
    }
    for name, data in summary.figures.items():
        files[out / "figures" / f"{name}.png"] = data
    files[out / "fleet.html"] = summary.html.encode("utf-8")
    try:
        (out / "figures").mkdir(exist_ok=True)
    except OSError as err:
        raise ResultsError(f"--out {out}: cannot write the fleet tables ({err})") from err
    for path, data in files.items():
        write_bytes_atomic(path, data)  # OutputError naming the file
    return BatchResult(
        out_dir=out,
        records=tuple(records),
        targets=targets,
        failures=failures,
        logs=logs,
        analysed=analysed,
        elapsed_s=elapsed_s,
        runner=runner,
        paths=tuple(files),
    )


def _remove_stale(runs_dir: Path) -> None:
    """Remove temporary folders left by an interrupted batch (we hold the lock)."""
    for entry in runs_dir.iterdir():
        if entry.is_dir() and entry.name.startswith((_TMP_PREFIX, _OLD_PREFIX)):
            shutil.rmtree(entry, ignore_errors=True)


@contextlib.contextmanager
def _batch_lock(out: Path) -> Iterator[None]:
    """Hold an exclusive lock on ``out/.lock`` so two batches never write one folder."""
    try:
        import fcntl
    except ImportError:  # not POSIX: no lock
        yield
        return
    with open(out / ".lock", "a+") as handle:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError as err:
            raise ResultsError(
                f"--out {out}: another vahead batch is writing to this folder"
            ) from err
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)
