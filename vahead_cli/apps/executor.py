"""Running one task per log: in this process, in a pool of worker processes, or on Dask.

``vahead batch`` and ``vahead regress`` both hand their per-log tasks to :func:`execute`. A
task function never raises for a bad log (it returns a record saying why); what the executor
catches is what the task could not: a worker process that died (out of memory, a crash in a
decoder) or a task lost on the cluster. Those become records through the caller's ``failed``
function, so every log gets exactly one record and one failure never stops the others.

The pool restarts when a worker dies and re-runs the logs that were in flight one at a time,
so only the log that kills a worker again is recorded as failed.
"""

from __future__ import annotations

import importlib
import multiprocessing
import os
import uuid
from collections import deque
from collections.abc import Callable, Generator, Sequence
from dataclasses import dataclass
from typing import Any, Final, Generic, TypeVar

from vahead_cli import __version__
from vahead_cli.errors import MissingExtraError, VaheadError

TaskT = TypeVar("TaskT")
RecordT = TypeVar("RecordT")
#: ``failed(task, reason, error_type)``: the record of a task the executor saw fail.
FailedFn = Callable[[TaskT, str, str], RecordT]
Finished = Generator[tuple[TaskT, RecordT], None, None]


@dataclass(frozen=True, kw_only=True)
class ExecutorSettings:
    """Sizing and timing of the executor (not of the estimation)."""

    #: Logs in flight per worker process of the local pool: 2 keeps every process busy
    #: while the parent gathers a result, and bounds what a crashed pool takes down.
    pool_window_per_worker: int = 2
    #: How long to wait for a Dask scheduler to answer [s]: a scheduler on the network
    #: answers in milliseconds; ten seconds covers a loaded one without hanging a script.
    connect_timeout_s: float = 10.0
    #: ``multiprocessing`` start method of the workers; None = the platform's default (fork
    #: on Linux: no re-import per worker). Task functions and tasks are spawn-safe.
    start_method: str | None = None


#: The executor's settings when none are given.
DEFAULT_EXECUTOR: Final = ExecutorSettings()


def one_line(text: object) -> str:
    """``text`` on one line (runs of white space, line breaks included, become one space)."""
    return " ".join(str(text).split())


def default_jobs() -> int:
    """Worker processes by default: the cores this process may run on."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


def require_extra(module: str, purpose: str) -> Any:
    """Import ``module`` of the ``[fleet]`` extra (:class:`MissingExtraError` when absent)."""
    try:
        return importlib.import_module(module)
    except ImportError as err:
        raise MissingExtraError("fleet", module, purpose) from err


@dataclass(frozen=True, kw_only=True)
class Execution(Generic[TaskT, RecordT]):
    """A started run: where it runs (in words) and its records in completion order."""

    #: "this process", "2 local processes", "Dask scheduler tcp://…".
    runner: str
    finished: Finished[TaskT, RecordT]


def execute(
    tasks: Sequence[TaskT],
    task_fn: Callable[[TaskT], RecordT],
    failed: FailedFn[TaskT, RecordT],
    *,
    jobs: int | None = None,
    client: Any = None,
    settings: ExecutorSettings = DEFAULT_EXECUTOR,
) -> Execution[TaskT, RecordT]:
    """Run ``task_fn`` on every task; ``(task, record)`` pairs come in completion order.

    Parameters
    ----------
    tasks
        Small picklable tasks (one per log).
    task_fn
        Importable top-level function (worker processes and Dask workers import it).
    failed
        Builds the record of a task whose worker died or whose call raised.
    jobs
        Worker processes of the local pool; 1 = in this process; None = :func:`default_jobs`.
    client
        A ``distributed.Client``: run on its cluster instead (``jobs`` is then ignored).
    settings
        Pool window, start method.
    """
    if client is not None:
        address = client.scheduler.address
        return Execution(
            runner=f"Dask scheduler {address}", finished=run_dask(tasks, task_fn, failed, client)
        )
    workers = min(jobs if jobs is not None else default_jobs(), len(tasks))
    if workers <= 1:
        return Execution(runner="this process", finished=run_inline(tasks, task_fn))
    return Execution(
        runner=f"{workers} local processes",
        finished=run_pool(tasks, task_fn, failed, jobs=workers, settings=settings),
    )


def run_inline(tasks: Sequence[TaskT], task_fn: Callable[[TaskT], RecordT]) -> Finished[Any, Any]:
    """Run the tasks one after another in this process (``--jobs 1``)."""
    for task in tasks:
        yield task, task_fn(task)


def run_pool(
    tasks: Sequence[TaskT],
    task_fn: Callable[[TaskT], RecordT],
    failed: FailedFn[TaskT, RecordT],
    *,
    jobs: int,
    settings: ExecutorSettings = DEFAULT_EXECUTOR,
) -> Finished[TaskT, RecordT]:
    """Run the tasks in a pool of ``jobs`` worker processes; records in completion order.

    At most ``jobs × pool_window_per_worker`` tasks are in flight. When a worker process dies
    the pool is broken and every task in flight fails with it: the pool is restarted and those
    tasks are re-run one at a time, so only the task that kills a worker again is recorded
    (through ``failed``).
    """
    from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
    from concurrent.futures.process import BrokenProcessPool

    context = multiprocessing.get_context(settings.start_method)
    pending = deque(tasks)
    suspects: deque[TaskT] = deque()
    window = max(1, jobs * settings.pool_window_per_worker)
    pool = ProcessPoolExecutor(max_workers=jobs, mp_context=context)
    inflight: dict[Future[RecordT], tuple[TaskT, bool]] = {}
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
                    yield task, fut.result()
                except BrokenProcessPool:
                    broken = True
                    if alone:
                        reason = (
                            "the worker process died while analysing this log (killed by the "
                            "system, e.g. out of memory, or crashed)"
                        )
                        yield task, failed(task, reason, "WorkerDied")
                    else:
                        suspects.append(task)
                except Exception as err:
                    yield task, failed(task, f"{type(err).__name__}: {err}", type(err).__name__)
            if broken:
                rest, _ = wait(list(inflight))
                for fut in rest:
                    task, _alone = inflight.pop(fut)
                    if fut.exception() is None:
                        yield task, fut.result()
                    else:
                        suspects.append(task)
                pool.shutdown(wait=True, cancel_futures=True)
                pool = ProcessPoolExecutor(max_workers=jobs, mp_context=context)
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


@dataclass(frozen=True, kw_only=True)
class Cluster:
    """A connected Dask cluster and what the connection found."""

    client: Any  # distributed.Client; Any keeps distributed out of the import-time types
    #: A version mismatch of the workers, in words, or None.
    warning: str | None = None


def connect_scheduler(address: str, *, settings: ExecutorSettings = DEFAULT_EXECUTOR) -> Cluster:
    """A ``distributed.Client`` of the scheduler at ``address`` whose workers can run vahead.

    Raises
    ------
    MissingExtraError
        dask/distributed are not installed (the ``[fleet]`` extra).
    VaheadError
        Nothing answers at ``address``, or its workers cannot import ``vahead_cli``.
    """
    distributed = require_extra("distributed", "vahead batch --scheduler")
    require_extra("dask", "vahead batch --scheduler")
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
            f"{settings.connect_timeout_s:g} s ({one_line(err) or type(err).__name__}); "
            "start one with 'dask scheduler' (see docs/fleet.md)"
        ) from err
    try:
        versions = client.run(_worker_version)
    except Exception as err:
        client.close()
        raise VaheadError(
            f"--scheduler {address}: its workers cannot run vahead ({type(err).__name__}: "
            f"{one_line(err)}); install vahead_cli[fleet] on every worker"
        ) from err
    other = sorted({v for v in versions.values() if v != __version__})
    warning = f"workers run vahead {', '.join(other)}, this is {__version__}" if other else None
    return Cluster(client=client, warning=warning)


def _worker_version() -> str:
    return __version__


def run_dask(
    tasks: Sequence[TaskT],
    task_fn: Callable[[TaskT], RecordT],
    failed: FailedFn[TaskT, RecordT],
    client: Any,
) -> Finished[TaskT, RecordT]:
    """Run the tasks on a Dask cluster, one Dask task each; records in completion order.

    A task whose worker died more often than the scheduler allows (``KilledWorker``) or that
    was lost gets its record through ``failed``.
    """
    distributed = require_extra("distributed", "vahead batch --scheduler")
    batch_id = uuid.uuid4().hex[:12]
    by_key: dict[str, TaskT] = {}
    futures = []
    for i, task in enumerate(tasks):
        key = f"vahead-{batch_id}-{i}"
        by_key[key] = task
        futures.append(client.submit(task_fn, task, key=key, pure=False))
    try:
        for fut in distributed.as_completed(futures, loop=client.loop):
            task = by_key[fut.key]
            try:
                record = fut.result()
            except Exception as err:
                reason = f"task failed on the cluster: {type(err).__name__}: {err}"
                record = failed(task, reason, type(err).__name__)
            fut.release()
            yield task, record
    finally:
        for fut in futures:
            if not fut.done():
                fut.cancel()
