"""Throughput of ``vahead batch``: logs/s with 1 and 2 workers, locally and on Dask.

Generates simulated short drives once (the ``short`` scenario cut to 60–120 s, half MCAP
ROS 2, half CSV, each with its truth file), then runs the same batch

* in this process (``--jobs 1``) and in a pool of 2 processes (``--jobs 2``),
* on a Dask ``LocalCluster`` of 1 and 2 worker processes (1 thread each),

and prints wall time, logs/s and the speed-up over one worker (best of ``--repeat`` runs:
other work on the machine only ever slows a run down), the CPU time per log [s] of this
process and its workers (for Dask it includes starting the cluster's processes), and the
speed-up that pure CPU work gets from 2 processes at the same time: the ceiling that other
work on the machine leaves.

The per-log overhead of the Dask path is measured twice: as the difference of the Dask and
in-process wall times per log with one worker, and with a task function that does nothing
(the scheduling cost alone; the rest of that batch, discovery and the fleet tables, is the
same on both paths).

Usage::

    python benchmarks/bench_batch.py [--logs 200] [--report] [--repeat 1] [--keep DIR]
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import resource
import shutil
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from vahead_cli.apps.batch import BatchOptions, LogTask, run_batch, run_log
from vahead_cli.apps.options import JobOptions


def generate(folder: Path, n_logs: int) -> Path:
    """Write ``n_logs`` simulated short drives into ``folder`` (kept if already there)."""
    from vahead_cli.simulate import load_scenario, simulate, write_drive

    fleet = folder / "fleet"
    marker = fleet / f".complete-{n_logs}"
    if marker.exists():
        return fleet
    shutil.rmtree(fleet, ignore_errors=True)
    base = load_scenario("short")
    started = time.perf_counter()
    for i in range(n_logs):
        duration_s = 60.0 + 60.0 * (i % 7) / 6  # 60 … 120 s
        scenario = dataclasses.replace(base, duration_s=duration_s)
        suffix = "mcap" if i % 2 == 0 else "csv"
        path = fleet / f"truck{i % 10:02d}" / f"drive{i:04d}.{suffix}"
        path.parent.mkdir(parents=True, exist_ok=True)
        write_drive(simulate(scenario, seed=i), path)
    marker.touch()
    print(f"generated {n_logs} logs in {time.perf_counter() - started:.1f} s into {fleet}")
    return fleet


def noop_task(task: LogTask) -> dict[str, Any]:
    """A task that does no work: what is left of its wall time is the runner's overhead."""
    return {
        "log": task.log,
        "run": None,
        "status": "failed",
        "error": "noop",
        "error_type": "Noop",
        "rows": [],
        "drive_duration_s": None,
        "wall_s": 0.0,
        "skipped": False,
    }


def warm_up() -> None:
    """Import the analysis stack on a worker (a one-off cost per worker process)."""
    import vahead_cli.apps.jobs
    import vahead_cli.report

    del vahead_cli


def timed(
    fleet: Path,
    out: Path,
    options: BatchOptions,
    *,
    jobs: int | None = None,
    scheduler: Any = None,
    task_fn: Callable[[LogTask], dict[str, Any]] = run_log,
) -> tuple[float, int]:
    """Wall time [s] of one batch into a fresh ``out`` and the number of logs it ran."""
    shutil.rmtree(out, ignore_errors=True)
    started = time.perf_counter()
    result = run_batch(
        [fleet], out, options=options, jobs=jobs, scheduler=scheduler, task_fn=task_fn
    )
    return time.perf_counter() - started, result.analysed


def burn(duration_s: float) -> float:
    """Spin for ``duration_s`` of CPU time [s]; returns it."""
    start = time.process_time()
    while time.process_time() - start < duration_s:
        pass
    return duration_s


def parallelism(tasks: int = 40, duration_s: float = 0.05) -> float:
    """Speed-up of 2 processes over 1 on pure CPU work: the ceiling other work leaves."""
    from concurrent.futures import ProcessPoolExecutor

    walls = []
    for workers in (1, 2):
        started = time.perf_counter()
        with ProcessPoolExecutor(workers) as pool:
            list(pool.map(burn, [duration_s] * tasks))
        walls.append(time.perf_counter() - started)
    return walls[0] / walls[1]


def load() -> str:
    """The 1-minute load average (other work on the machine skews the figures)."""
    return f"{os.getloadavg()[0]:.1f}"


def cpu_s() -> float:
    """CPU time [s] of this process and of its finished child processes (user + system)."""
    own = resource.getrusage(resource.RUSAGE_SELF)
    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime


def run_config(
    kind: str, workers: int, fleet: Path, out: Path, options: BatchOptions, task_fn: Any
) -> tuple[float, int]:
    """One timed batch: ``kind`` "local" (``jobs=workers``) or "dask" (a fresh cluster)."""
    if kind == "local":
        return timed(fleet, out, options, jobs=workers, task_fn=task_fn)
    import distributed

    with (
        distributed.LocalCluster(
            n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=":0"
        ) as cluster,
        distributed.Client(cluster) as client,
    ):
        client.run(warm_up)  # a one-off import per worker process, not per log
        return timed(fleet, out, options, scheduler=client, task_fn=task_fn)


def main() -> None:
    """Run the benchmark and print the figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--logs", type=int, default=200, help="number of simulated logs")
    parser.add_argument("--report", action="store_true", help="draw each log's report too")
    parser.add_argument("--repeat", type=int, default=1, help="runs per setup; the best counts")
    parser.add_argument("--keep", type=Path, default=None, help="folder to keep the logs in")
    args = parser.parse_args()

    work = args.keep or Path(tempfile.mkdtemp(prefix="vahead-bench-batch-"))
    work.mkdir(parents=True, exist_ok=True)
    fleet = generate(work, args.logs)
    warm_up()  # this process too: the in-process runs must not pay the imports either
    # Fleet logs have no truth beside them: the simulator's truth files are not used.
    options = BatchOptions(job=JobOptions(report=args.report), truth_beside=False)
    print(f"per-log report: {'yes' if args.report else 'no (--no-report)'}; best of {args.repeat}")

    setups = [("local", 1), ("local", 2), ("dask", 1), ("dask", 2)]
    best: dict[tuple[str, int], float] = {}
    cpu: dict[tuple[str, int], float] = {}
    noop: dict[str, float] = {}
    n = 0
    ceiling = [parallelism()]
    for _ in range(args.repeat):
        for kind, workers in setups:
            cpu_before = cpu_s()
            wall, n = run_config(kind, workers, fleet, work / "out", options, run_log)
            used = cpu_s() - cpu_before
            print(f"  {kind} x{workers}: {wall:.1f} s, CPU {used:.1f} s, {n} logs (load {load()})")
            best[kind, workers] = min(wall, best.get((kind, workers), wall))
            cpu[kind, workers] = min(used, cpu.get((kind, workers), used))
        for kind in ("local", "dask"):
            wall, n0 = run_config(kind, 1, fleet, work / "out-noop", options, noop_task)
            noop[kind] = min(wall / n0, noop.get(kind, wall / n0))
        ceiling.append(parallelism())

    print(
        f"{'runner':<8}{'workers':>8}{'logs':>6}{'wall [s]':>10}{'logs/s':>9}{'speed-up':>10}"
        f"{'CPU/log [s]':>13}"
    )
    for kind, workers in setups:
        wall = best[kind, workers]
        speed_up = best[kind, 1] / wall
        print(
            f"{kind:<8}{workers:>8}{n:>6}{wall:>10.1f}{n / wall:>9.2f}{speed_up:>10.2f}"
            f"{cpu[kind, workers] / n:>13.3f}"
        )
    print(
        "speed-up of pure CPU work with 2 processes (the ceiling left by other work on the "
        f"machine): {min(ceiling):.2f}–{max(ceiling):.2f}"
    )
    overhead_ms = (best["dask", 1] - best["local", 1]) / n * 1e3
    print(f"Dask overhead per log, 1 worker vs in-process: {overhead_ms:.1f} ms")
    print(
        f"no-op task, whole batch per log (1 worker): Dask {noop['dask'] * 1e3:.1f} ms, "
        f"in-process {noop['local'] * 1e3:.1f} ms"
    )
    if args.keep is None:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
