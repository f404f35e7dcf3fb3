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
import sys
import tempfile
import time
import uuid
from collections import deque
from collections.abc import Callable, Generator, Iterator, Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Final, Literal, TextIO

import pandas as pd

from vahead_cli import __version__
from vahead_cli.errors import (
    InputFileError,
    MissingExtraError,
    ResultsError,
    VaheadError,
)
from vahead_cli.readers.detect import CAN_FORMATS, LOG_SUFFIXES, detect_format
from vahead_cli.runfolder.document import ResultsDocument
from vahead_cli.runfolder.files import check_run_dir, write_bytes_atomic
from vahead_cli.runfolder.results import read_results

Status = Literal["ok", "failed", "error"]
Record = dict[str, Any]
TaskFunction = Callable[["LogTask"], Record]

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

#: Part of the name of files beside a log that are never logs themselves: the simulator's
#: truth (``drive.truth.json``, ``drive.truth.csv[.gz]``).
_COMPANION_MARK: Final = ".truth."
#: Suffixes that mark a file as meant to be a log: such a file is taken even when its first
#: bytes are not a known format, so a corrupt or empty log is reported instead of ignored.
#: Only suffixes that mean nothing else (not ``.asc`` or ``.log``, which also name PGP
#: signatures and text logs: ASC and candump files are recognised by their content).
_LOG_LIKE_SUFFIXES: Final = (
    ".mcap",
    ".bag",
    ".db3",
    ".mf4",
    ".blf",
    ".csv",
    ".tsv",
    ".csv.gz",
    ".csv.bz2",
    ".csv.xz",
    ".csv.zst",
)
#: Suffixes taken off a file name to find the drive it belongs to (``drive42.mf4`` → drive42).
_STEM_SUFFIXES: Final = tuple(
    sorted({*_LOG_LIKE_SUFFIXES, *(s.lower() for s in LOG_SUFFIXES), ".asc", ".log"}, key=len)
)[::-1]
#: Characters kept in a run folder name; anything else becomes ``_``.
_UNSAFE_NAME_CHARS: Final = re.compile(r"[^A-Za-z0-9._-]+")
#: Formats whose messages carry calendar time, so a CAN log of the same drive merges on it.
_CLOCKED_FORMATS: Final = ("mcap", "ros1", "ros2")
_TMP_PREFIX: Final = ".tmp-"
_OLD_PREFIX: Final = ".old-"


@dataclass(frozen=True, kw_only=True)
class BatchSettings:
    """Timing and sizing of the batch machinery (not of the estimation)."""

    #: Least time between two manifest writes [s]: the manifest of thousands of logs is
    #: rewritten whole, so writing it after every log would cost O(n²); one write a second
    #: loses at most a second of work to an interrupt (and that work is redone on resume).
    manifest_interval_s: float = 1.0
    #: Least time between two progress redraws [s]: five a second reads as live.
    progress_interval_s: float = 0.2
    #: Logs in flight per worker process of the local pool: 2 keeps every process busy
    #: while the parent gathers a result, and bounds what a crashed pool takes down.
    pool_window_per_worker: int = 2
    #: How long to wait for a Dask scheduler to answer [s]: a scheduler on the network
    #: answers in milliseconds; ten seconds covers a loaded one without hanging a script.
    connect_timeout_s: float = 10.0
    #: Longest run-folder name [characters] before the hash suffix: well under the 255-byte
    #: limit of common file systems, with room for the temporary-folder prefix.
    max_name_chars: int = 96


@dataclass(frozen=True, kw_only=True)
class BatchOptions:
    """How every log of a batch is analysed (the options of ``vahead analyze``)."""

    #: Signal map (TOML), or None for the built-in map.
    signal_map: Path | None = None
    #: Estimation method (``vahead_cli.estimation.methods``); the default of ``vahead analyze``.
    method: str = "vahead"
    #: Situation detector (``thesis`` or ``slettengren``), as ``vahead analyze --detector``.
    detector: str = "thesis"
    #: CAN databases for CAN logs, before vahead's J1939 DBC.
    dbc: tuple[Path, ...] = ()
    #: Draw each log's figures and report.html (the costly part of a short log).
    report: bool = True
    #: Use ``<log>.truth.json`` beside a log when it exists (simulated drives).
    truth_beside: bool = True
    #: Read the intact part of truncated MCAP logs instead of failing them.
    recover: bool = False
    #: Vehicle file of the targets' known parameters (``vahead analyze --vehicle``), or None.
    vehicle_file: Path | None = None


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
    log_paths: tuple[str, ...]
    log: str
    run: str
    runs_dir: str
    signal_map: str | None
    method: str
    report: bool
    truth_beside: bool
    recover: bool = False
    detector: str = "thesis"
    dbc: tuple[str, ...] = ()
    vehicle_file: str | None = None

    @property
    def log_path(self) -> str:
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
        if p.is_dir() and not _is_bag_folder(p):
            roots.append(p)
            found += list(_walk(p, excluded))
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


def group_drives(paths: Sequence[Path]) -> list[list[Path]]:
    """The drives among ``paths``: one per file, except CAN logs that go with a message log.

    A CAN log (MDF 4, BLF, ASC, candump) in the same folder and with the same stem as a
    message log with a calendar clock (MCAP, ROS 1/2 bag) is the own truck's bus of that drive
    (``drive42.mcap`` + ``drive42.mf4``) and is read with it, as ``vahead analyze`` merges the
    files it is given. A CSV has only relative time and stays alone; a CAN log without such a
    partner is a drive of its own.

    Returns
    -------
    list of list of Path
        Per drive its files, the message log first, in the order of ``paths``.
    """
    formats = {p: _format_or_none(p) for p in paths}
    groups: dict[tuple[Path, str], list[Path]] = {}
    for p in paths:
        if p.is_file():
            groups.setdefault((p.parent, _stem(p.name)), []).append(p)
    attached: dict[Path, list[Path]] = {}
    for members in groups.values():
        can = [p for p in members if formats[p] in CAN_FORMATS]
        clocked = [p for p in members if formats[p] in _CLOCKED_FORMATS]
        if can and clocked:
            for p in clocked:
                attached[p] = can
    with_partner = {c for cans in attached.values() for c in cans}
    return [[p, *attached.get(p, [])] for p in paths if p not in with_partner]


def _format_or_none(path: Path) -> str | None:
    if path.is_dir():
        return "ros2"
    try:
        return detect_format(path)
    except InputFileError:
        return None


def _stem(name: str) -> str:
    lower = name.lower()
    for suffix in _STEM_SUFFIXES:
        if lower.endswith(suffix):
            return name[: -len(suffix)]
    return name


def run_name(log: str, *, settings: BatchSettings = BatchSettings()) -> str:
    """The run-folder name of a log: its relative path made file-name safe, plus a hash.

    ``truck7/2024-05-01.mcap`` becomes ``truck7__2024-05-01.mcap-<8 hex>``. The hash of the
    relative path keeps names distinct where the readable part collides (``a/b`` and ``a__b``)
    and the same from run to run, so ``--resume`` finds the folder again.
    """
    readable = _UNSAFE_NAME_CHARS.sub("_", log.replace("/", "__")).strip("._") or "log"
    digest = hashlib.sha1(log.encode("utf-8")).hexdigest()[:8]
    return f"{readable[: settings.max_name_chars]}-{digest}"


def _is_bag_folder(p: Path) -> bool:
    return (p / "metadata.yaml").is_file()


def _is_run_folder(p: Path) -> bool:
    return (p / "results.json").is_file() and (p / "estimates.csv").is_file()


def _walk(root: Path, excluded: Sequence[Path]) -> Iterator[Path]:
    for dirpath, dirnames, filenames in os.walk(root):
        here = Path(dirpath)
        keep = []
        for d in sorted(dirnames):
            sub = here / d
            if d.startswith(".") or sub.resolve() in excluded or _is_run_folder(sub):
                continue
            if _is_bag_folder(sub):
                yield sub
                continue
            keep.append(d)
        dirnames[:] = keep
        for name in sorted(filenames):
            if name.startswith(".") or _COMPANION_MARK in name.lower():
                continue
            path = here / name
            if _is_log_file(path):
                yield path


def _is_log_file(path: Path) -> bool:
    if path.name.lower().endswith(_LOG_LIKE_SUFFIXES):
        return True
    try:
        fmt = detect_format(path)
    except InputFileError:
        return False
    return fmt != "csv"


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
    from vahead_cli.apps.jobs import analyze_log, truth_beside

    started = time.perf_counter()
    runs_dir = Path(task.runs_dir)
    final = runs_dir / task.run
    tmp: Path | None = None
    try:
        runs_dir.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=f"{_TMP_PREFIX}{task.run}-", dir=runs_dir))
        truth = truth_beside(Path(task.log_path)) if task.truth_beside else None
        job = analyze_log(
            [Path(p) for p in task.log_paths],
            tmp,
            signal_map=Path(task.signal_map) if task.signal_map else None,
            truth=truth,
            method=task.method,
            detector=task.detector,
            vehicle_file=Path(task.vehicle_file) if task.vehicle_file else None,
            recover=task.recover,
            report=task.report,
            dbc=[Path(p) for p in task.dbc],
        )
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
            error=_one_line(message),
            error_type=type(err).__name__,
            wall_s=time.perf_counter() - started,
        )
    except Exception as err:
        return _record(
            task,
            status="error",
            error=_one_line(f"{task.log_path}: {type(err).__name__}: {err}"),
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


def _one_line(text: str) -> str:
    return " ".join(text.split())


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


# --------------------------------------------------------------------------- runners


def _error_record(task: LogTask, reason: str, error_type: str) -> Record:
    return _record(task, status="error", error=_one_line(reason), error_type=error_type)


def run_inline(
    tasks: Sequence[LogTask], task_fn: TaskFunction = run_log
) -> Generator[Record, None, None]:
    """Run the tasks one after another in this process (``--jobs 1``)."""
    for task in tasks:
        yield task_fn(task)


def run_pool(
    tasks: Sequence[LogTask],
    jobs: int,
    task_fn: TaskFunction = run_log,
    *,
    settings: BatchSettings = BatchSettings(),
) -> Generator[Record, None, None]:
    """Run the tasks in a pool of ``jobs`` worker processes; records in completion order.

    At most ``jobs × pool_window_per_worker`` logs are in flight. When a worker process dies
    the pool is broken and every log in flight fails with it: the pool is restarted and those
    logs are re-run one at a time, so only the log that kills a worker again is recorded, as
    status ``"error"``.
    """
    from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
    from concurrent.futures.process import BrokenProcessPool

    pending = deque(tasks)
    suspects: deque[LogTask] = deque()
    window = max(1, jobs * settings.pool_window_per_worker)
    pool = ProcessPoolExecutor(max_workers=jobs)
    inflight: dict[Future[Record], tuple[LogTask, bool]] = {}
    try:
        while pending or suspects or inflight:
            if suspects:
                if not inflight:
                    task = suspects.popleft()
                    inflight[pool.submit(task_fn, task)] = (task, True)
            else:
                while pending and len(inflight) < window:
                    task = pending.popleft()
                    inflight[pool.submit(task_fn, task)] = (task, False)
            done, _ = wait(list(inflight), return_when=FIRST_COMPLETED)
            broken = False
            for fut in done:
                task, alone = inflight.pop(fut)
                try:
                    yield fut.result()
                except BrokenProcessPool:
                    broken = True
                    if alone:
                        yield _error_record(
                            task,
                            f"{task.log_path}: the worker process died while analysing this "
                            "log (killed by the system, e.g. out of memory, or crashed)",
                            "WorkerDied",
                        )
                    else:
                        suspects.append(task)
                except Exception as err:
                    yield _error_record(
                        task, f"{task.log_path}: {type(err).__name__}: {err}", type(err).__name__
                    )
            if broken:
                rest, _ = wait(list(inflight))
                for fut in rest:
                    task, _alone = inflight.pop(fut)
                    if fut.exception() is None:
                        yield fut.result()
                    else:
                        suspects.append(task)
                pool.shutdown(wait=True, cancel_futures=True)
                pool = ProcessPoolExecutor(max_workers=jobs)
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


def connect_scheduler(
    address: str, *, settings: BatchSettings = BatchSettings()
) -> Any:  # distributed.Client; Any keeps distributed out of the import-time types
    """A ``distributed.Client`` of the scheduler at ``address`` whose workers can run vahead.

    Raises
    ------
    MissingExtraError
        dask/distributed are not installed (the ``[fleet]`` extra).
    VaheadError
        Nothing answers at ``address``, or its workers cannot import ``vahead_cli``.
    """
    distributed = _require("distributed", "vahead batch --scheduler")
    _require("dask", "vahead batch --scheduler")
    from distributed.comm.addressing import parse_address, parse_host_port

    try:
        # Checked first: a Client given a malformed address fails, then blocks for 20 s in
        # its __del__ and prints a traceback while the process exits.
        scheme, location = parse_address(address)
        if scheme in ("tcp", "tls"):
            parse_host_port(location)
    except ValueError as err:
        raise VaheadError(
            f"--scheduler {address}: not a scheduler address ({err}); expected tcp://host:port"
        ) from err
    try:
        client = distributed.Client(
            address, timeout=f"{settings.connect_timeout_s}s", set_as_default=False
        )
    except (OSError, TimeoutError, ValueError) as err:
        raise VaheadError(
            f"--scheduler {address}: no Dask scheduler answers there within "
            f"{settings.connect_timeout_s:g} s ({_one_line(str(err)) or type(err).__name__}); "
            "start one with 'dask scheduler' (see docs/fleet.md)"
        ) from err
    try:
        versions = client.run(_worker_version)
    except Exception as err:
        client.close()
        raise VaheadError(
            f"--scheduler {address}: its workers cannot run vahead ({type(err).__name__}: "
            f"{_one_line(str(err))}); install vahead_cli[fleet] on every worker"
        ) from err
    other = sorted({v for v in versions.values() if v != __version__})
    if other:
        print(
            f"vahead batch: warning: workers run vahead {', '.join(other)}, this is {__version__}",
            file=sys.stderr,
        )
    return client


def _worker_version() -> str:
    return __version__


def run_dask(
    tasks: Sequence[LogTask], client: Any, task_fn: TaskFunction = run_log
) -> Generator[Record, None, None]:
    """Run the tasks on a Dask cluster, one task per log; records in completion order.

    Every task is a call of ``task_fn`` on a :class:`LogTask`; its result is the small record
    (never a frame). A task whose worker died more often than the scheduler allows
    (``KilledWorker``) or that was lost gives a status ``"error"`` record.
    """
    distributed = _require("distributed", "vahead batch --scheduler")
    batch_id = uuid.uuid4().hex[:12]
    by_key: dict[str, LogTask] = {}
    futures = []
    for task in tasks:
        key = f"vahead-batch-{batch_id}-{task.run}"
        by_key[key] = task
        futures.append(client.submit(task_fn, task, key=key, pure=False))
    try:
        for fut in distributed.as_completed(futures, loop=client.loop):
            task = by_key[fut.key]
            try:
                record = fut.result()
            except Exception as err:
                record = _error_record(
                    task,
                    f"{task.log_path}: task failed on the cluster: {type(err).__name__}: {err}",
                    type(err).__name__,
                )
            fut.release()
            yield record
    finally:
        for fut in futures:
            if not fut.done():
                fut.cancel()


def _require(module: str, purpose: str) -> Any:
    import importlib

    try:
        return importlib.import_module(module)
    except ImportError as err:
        raise MissingExtraError("fleet", module, purpose) from err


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
            f"{path}: unreadable batch manifest ({_one_line(str(err))}); delete it or run "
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
    return {
        "method": options.method,
        "detector": options.detector,
        "signal_map_sha256": _sha256(options.signal_map) if options.signal_map else None,
        "dbc_sha256": [_sha256(p) for p in options.dbc],
        "vehicle_sha256": _sha256(options.vehicle_file) if options.vehicle_file else None,
        "report": options.report,
        "truth_beside": options.truth_beside,
        "recover": options.recover,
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
    _require("pyarrow", "the fleet table targets.parquet")
    buffer = io.BytesIO()
    frame.to_parquet(buffer, engine="pyarrow", index=False)
    return buffer.getvalue()


# --------------------------------------------------------------------------- progress


class BatchProgress:
    """One status line on stderr: done/total, ok/failed/skipped, logs/s, time left.

    Silent unless ``enabled`` and the stream is a terminal; redrawn at most every
    ``interval_s``.
    """

    def __init__(
        self,
        total: int,
        *,
        enabled: bool,
        stream: TextIO | None = None,
        interval_s: float = BatchSettings().progress_interval_s,
    ) -> None:
        self.stream = stream if stream is not None else sys.stderr
        self.enabled = enabled and _is_terminal(self.stream)
        self.total = total
        self.interval_s = interval_s
        self.counts = {"ok": 0, "failed": 0, "skipped": 0}
        self._start = time.perf_counter()
        self._last = 0.0
        self._width = 0

    def update(self, record: Record) -> None:
        """Count one finished or skipped log."""
        if record.get("skipped"):
            self.counts["skipped"] += 1
        elif record["status"] == "ok":
            self.counts["ok"] += 1
        else:
            self.counts["failed"] += 1
        now = time.perf_counter()
        if self.enabled and (now - self._last >= self.interval_s or self.done == self.total):
            self._last = now
            self._draw(self.line(now - self._start))

    @property
    def done(self) -> int:
        """Logs finished or skipped."""
        return sum(self.counts.values())

    def line(self, elapsed_s: float) -> str:
        """The status text after ``elapsed_s`` [s]."""
        c = self.counts
        ran = c["ok"] + c["failed"]
        text = (
            f"vahead batch: {self.done}/{self.total} logs ({c['ok']} ok, {c['failed']} failed, "
            f"{c['skipped']} skipped)"
        )
        if ran and elapsed_s > 0:
            rate = ran / elapsed_s
            left = (self.total - self.done) / rate
            text += f", {rate:.2f} logs/s, {_duration(left)} left"
        return text

    def _draw(self, text: str) -> None:
        pad = max(0, self._width - len(text))
        self.stream.write("\r" + text + " " * pad)
        self.stream.flush()
        self._width = len(text)

    def close(self) -> None:
        """Clear the status line."""
        if self.enabled and self._width:
            self.stream.write("\r" + " " * self._width + "\r")
            self.stream.flush()
            self._width = 0


def _duration(seconds: float) -> str:
    s = round(seconds)
    return f"{s // 3600:d}:{s // 60 % 60:02d}:{s % 60:02d}"


def _is_terminal(stream: TextIO) -> bool:
    isatty = getattr(stream, "isatty", None)
    try:
        return bool(isatty()) if isatty is not None else False
    except ValueError:
        return False


# --------------------------------------------------------------------------- the batch


def default_jobs() -> int:
    """Worker processes by default: the cores this process may run on."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


def run_batch(
    paths: Sequence[str | Path],
    out_dir: str | Path,
    *,
    options: BatchOptions = BatchOptions(),
    jobs: int | None = None,
    scheduler: str | Any | None = None,
    resume: bool = False,
    progress: bool = False,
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
        Show the status line on stderr when it is a terminal.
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
    from vahead_cli.apps.jobs import estimator_name
    from vahead_cli.estimation.methods import get_estimator
    from vahead_cli.readers import load_signal_map
    from vahead_cli.runfolder.vehicle import load_vehicle_file

    out = Path(os.path.abspath(out_dir))
    if out.exists() and not out.is_dir():
        raise InputFileError(f"--out {out_dir}: exists and is not a folder")
    check_run_dir(out, files=BATCH_FILES, folders=("runs", "figures"))
    if jobs is not None and jobs < 1:
        raise VaheadError(f"--jobs {jobs}: expected a number of processes >= 1")
    _require("pyarrow", "the fleet table targets.parquet")
    get_estimator(estimator_name(options.method, options.detector))  # both names checked
    smap = options.signal_map
    if smap is not None:
        smap = Path(os.path.abspath(smap))
        load_signal_map(smap)
        options = replace(options, signal_map=smap)
    if options.dbc:
        from vahead_cli.readers.can import load_databases

        dbc = tuple(Path(os.path.abspath(p)) for p in options.dbc)
        load_databases(list(dbc))
        options = replace(options, dbc=dbc)
    if options.vehicle_file is not None:
        vehicle_file = Path(os.path.abspath(options.vehicle_file))
        load_vehicle_file(vehicle_file)  # a bad file fails the batch once, not every log
        options = replace(options, vehicle_file=vehicle_file)
    options_key = _options_key(options)
    logs = discover_logs(paths, exclude=[out], settings=settings)
    if resume:
        load_manifest(out / "manifest.json")  # a corrupt manifest fails before any write

    client: Any = None
    own_client = False
    if scheduler is not None:
        if isinstance(scheduler, str):
            client, own_client = connect_scheduler(scheduler, settings=settings), True
        else:
            client = scheduler
    try:
        return _run(
            logs,
            out,
            options=options,
            options_key=options_key,
            jobs=jobs if jobs is not None else default_jobs(),
            client=client,
            resume=resume,
            progress=progress,
            task_fn=task_fn,
            settings=settings,
        )
    finally:
        if own_client:
            client.close()


def _run(
    logs: Sequence[LogFile],
    out: Path,
    *,
    options: BatchOptions,
    options_key: Mapping[str, Any],
    jobs: int,
    client: Any,
    resume: bool,
    progress: bool,
    task_fn: TaskFunction,
    settings: BatchSettings,
) -> BatchResult:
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
            if resume:
                raise
            manifest = {}
        by_log = {log.log: log for log in logs}
        records: list[Record] = []
        todo: list[LogTask] = []
        for log in logs:
            entry = manifest.get(str(log.path)) if resume else None
            previous = _resumed_record(log, entry, out, options_key)
            if previous is not None:
                records.append(previous)
            else:
                todo.append(_task(log, runs_dir, options))
        bar = BatchProgress(len(logs), enabled=progress, interval_s=settings.progress_interval_s)
        for record in records:
            bar.update(record)
        if client is not None:
            stream = run_dask(todo, client, task_fn)
            runner = f"Dask scheduler {client.scheduler.address}"
        elif jobs == 1 or len(todo) <= 1:
            stream = run_inline(todo, task_fn)
            runner = "this process"
        else:
            workers = min(jobs, len(todo))
            stream = run_pool(todo, workers, task_fn, settings=settings)
            runner = f"{workers} local processes"
        started = time.perf_counter()
        last_write = started
        dirty = False
        try:
            for record in stream:
                records.append(record)
                log = by_log[record["log"]]
                manifest[str(log.path)] = _manifest_entry(log, record, options_key)
                dirty = True
                bar.update(record)
                now = time.perf_counter()
                if now - last_write >= settings.manifest_interval_s:
                    write_manifest(manifest_path, manifest)
                    last_write, dirty = now, False
        finally:
            stream.close()
            bar.close()
            if dirty:
                write_manifest(manifest_path, manifest)
        elapsed = time.perf_counter() - started
        write_manifest(manifest_path, manifest)
        return _finish(out, records, analysed=len(todo), elapsed_s=elapsed, runner=runner)


def _task(log: LogFile, runs_dir: Path, options: BatchOptions) -> LogTask:
    return LogTask(
        log_paths=tuple(str(p) for p in log.parts),
        log=log.log,
        run=log.name,
        runs_dir=str(runs_dir),
        signal_map=str(options.signal_map) if options.signal_map else None,
        method=options.method,
        report=options.report,
        truth_beside=options.truth_beside,
        recover=options.recover,
        detector=options.detector,
        dbc=tuple(str(p) for p in options.dbc),
        vehicle_file=str(options.vehicle_file) if options.vehicle_file else None,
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
