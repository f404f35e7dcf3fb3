"""Where the time of ``vahead analyze`` goes, per stage, on 1 h and 10 h drives.

    python benchmarks/bench_pipeline.py [--hours 1 10] [--repeat 3] [--regenerate]

Inputs are simulated (scenario ``thesis``, seed 0) and cached in ``benchmarks/_work/``:
``drive_1h`` is one simulated hour; ``drive_10h`` joins two simulated 5 h pieces (seeds 0 and
1; the simulator stops at 6 h) into one log, the second piece's stamps shifted by 5 h and
its track ids renamed so it reads as new targets. Each drive is written as MCAP ROS 2 and as
CSV by the simulator's writers.

Per drive and format it prints, each stage in a fresh subprocess (so its peak resident
memory, ``ru_maxrss``, is its own, imports included):

* read+decode: ``read_drive`` (decode the mapped topics, field paths, merge, align);
* normalise: ``target_tracks`` (target speed, acceleration, grade, segments);
* estimate: the thesis method ``estimate_track`` over every track (filters, detectors,
  estimators): its kernel (``vahead_cli.estimation.thesis``) compiled by numba (the ``fast``
  extra; plain Python when numba is not installed), and the same kernel as plain Python
  (``VAHEAD_JIT=0``, in its own subprocess: the per-sample reference);
* report: ``write_run`` + ``render_run`` (results.json, estimates.csv, figures, HTML);
* analyze: the whole ``analyze_log`` job, end to end;

each as seconds (best of ``--repeat`` runs inside the subprocess), messages (read) or clock
samples (other stages) per second, and the peak memory. Then the two ratios, measured in the
same run:

(a) analyze end to end / bare decode: the mcap library iterating and decoding the mapped
    channels of the same MCAP file (``make_reader(...).iter_decoded_messages(topics=...)``
    with ``mcap_ros2``'s ``DecoderFactory``) — the floor of a reader built on the library;
(b) the kernel as plain Python (the per-sample reference, tested equal bit for bit by
    ``tests/test_thesis.py``) / the compiled kernel, on the same tracks: how many times faster
    compiling makes it.

Once per run, also the one-off cost of the compiled path: ``import numba`` and the first
``estimate_track`` of a fresh interpreter, with an empty numba cache (compiling the kernels)
and again with the cache that run left (loading them); each in its own subprocess with
``NUMBA_CACHE_DIR`` pointing to a temporary folder, so the project's own cache is untouched.

Numbers go into docs/performance.md.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import resource
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

HERE = Path(__file__).resolve().parent
WORK = HERE / "_work"
MAPPED_TOPICS = ("/vehicle/ego", "/radar/target", "/camera/target", "/map/grade")
#: Length of one simulated piece of the long drive [s] (the simulator's limit is 6 h).
PIECE_S = 5 * 3600.0
STAGES = (
    "jit",
    "read",
    "normalise",
    "estimate",
    "report",
    "analyze",
    "analyze:thesis",
    "analyze:noreport",
    "bare",
)


# ----------------------------------------------------------------------------- inputs


def drive_paths(hours: int) -> dict[str, Path]:
    """The cached MCAP and CSV files of a drive of ``hours`` hours."""
    return {
        "mcap": WORK / f"drive_{hours}h.mcap",
        "csv": WORK / f"drive_{hours}h.csv",
    }


def _joined(pieces: list[Any]) -> Any:
    """One SimulatedDrive whose topics are the pieces' topics one after the other.

    Only the topics are joined (what the log writers read); the traces stay those of the
    first piece, so no truth is written for a joined drive.
    """
    from vahead_cli.simulate.sensors import TopicData

    first = pieces[0]
    topics = []
    for k, topic in enumerate(first.topics):
        t_parts: list[Any] = []
        field_parts: dict[str, list[Any]] = {name: [] for name in topic.fields}
        for j, piece in enumerate(pieces):
            part = piece.topics[k]
            t_parts.append(part.t_ns + round(j * PIECE_S * 1e9))
            for name, values in part.fields.items():
                if name == "track_id" and j > 0:
                    values = np.array(
                        [f"{int(v) + 1000 * j}" if str(v).isdigit() else v for v in values],
                        dtype=object,
                    )
                field_parts[name].append(values)
        topics.append(
            TopicData(
                topic=topic.topic,
                t_ns=np.concatenate(t_parts),
                fields={name: np.concatenate(parts) for name, parts in field_parts.items()},
            )
        )
    ego, radar, camera, grade = topics
    return dataclasses.replace(
        first, ego_topic=ego, radar_topic=radar, camera_topic=camera, map_topic=grade
    )


def make_inputs(hours: int, *, regenerate: bool = False) -> dict[str, Path]:
    """Simulate and write the drive of ``hours`` hours unless it is cached."""
    from vahead_cli.simulate import builtin_scenario, simulate, write_drive
    from vahead_cli.simulate.writers import _WRITERS

    paths = drive_paths(hours)
    if not regenerate and all(p.exists() for p in paths.values()):
        return paths
    WORK.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    base = builtin_scenario("thesis")
    if hours * 3600.0 <= PIECE_S:
        drive = simulate(dataclasses.replace(base, duration_s=hours * 3600.0), seed=0)
        write_drive(drive, paths["mcap"], "mcap-ros2")
        write_drive(drive, paths["csv"], "csv")
    else:
        count = int(np.ceil(hours * 3600.0 / PIECE_S))
        pieces = []
        for j in range(count):
            length_s = min(PIECE_S, hours * 3600.0 - j * PIECE_S)
            pieces.append(simulate(dataclasses.replace(base, duration_s=length_s), seed=j))
        drive = _joined(pieces)
        # The writers of write_drive without its truth files (the joined drive has none).
        for fmt, key in (("mcap-ros2", "mcap"), ("csv", "csv")):
            staged = paths[key].with_name(paths[key].name + ".part")
            _WRITERS[fmt](drive, staged)
            os.replace(staged, paths[key])
    print(f"simulated and wrote the {hours} h drive in {time.perf_counter() - t0:.0f} s")
    return paths


# ----------------------------------------------------------------------------- stages


def _rss_mb() -> float:
    """Peak resident memory of this process so far [MB] (``ru_maxrss`` is in KiB on Linux)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


#: Short stages repeat until they have run this long in total [s], so that one slice of a
#: shared machine's load does not decide their figure.
MIN_TOTAL_S = 2.0


def _best_of(repeat: int, run: Callable[[], object]) -> float:
    """Shortest wall time [s] of at least ``repeat`` runs (more while under MIN_TOTAL_S)."""
    best = float("inf")
    total = 0.0
    count = 0
    while count < repeat or (total < MIN_TOTAL_S and count < 200):
        t0 = time.perf_counter()
        run()
        took = time.perf_counter() - t0
        best = min(best, took)
        total += took
        count += 1
    return best


def _pickle_path(log: Path, what: str) -> Path:
    return WORK / f"{log.name}.{what}.pickle"


def _dump(obj: object, path: Path) -> None:
    import pickle

    with path.open("wb") as f:
        pickle.dump(obj, f, protocol=pickle.HIGHEST_PROTOCOL)


def _load(path: Path) -> Any:
    import pickle

    with path.open("rb") as f:
        return pickle.load(f)


def mapped_message_count(log: Path) -> int:
    """Messages on the mapped topics (MCAP statistics) or data rows (CSV)."""
    if log.suffix == ".csv":
        with log.open("rb") as f:
            return sum(1 for _ in f) - 1
    from mcap.reader import make_reader

    with log.open("rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None and summary.statistics is not None
    ids = [c.id for c in summary.channels.values() if c.topic in MAPPED_TOPICS]
    return sum(summary.statistics.channel_message_counts.get(i, 0) for i in ids)


def _first_call(settings: Any) -> dict[str, float]:
    """The one-off cost of the compiled path in this fresh interpreter: import numba, then
    the first estimate_track (compile, or load from NUMBA_CACHE_DIR). The gain tables are
    computed first, so only the kernel's own cost is timed."""
    from vahead_cli.estimation.filters import gain_table
    from vahead_cli.frame.normalise import Track

    n = 1000
    track = Track(
        target_id="1",
        vehicle_class="truck",
        estimated=True,
        start=0,
        stop=n,
        t_s=np.arange(n) * 0.05,
        speed_mps=np.full(n, 22.0),
        accel_mps2=np.zeros(n),
        grade_pct=np.zeros(n),
        valid=np.ones(n, dtype=np.bool_),
    )
    gain_table(settings.kalman.block(0))
    gain_table(settings.kalman.block(1))
    t0 = time.perf_counter()
    import numba  # noqa: F401

    import_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    from vahead_cli.estimation.thesis import estimate_track

    estimate_track(track, settings)
    return {"import_s": import_s, "s": time.perf_counter() - t0, "before_mb": 0.0}


def run_stage(stage: str, log: Path, repeat: int) -> dict[str, float]:
    """Run one stage in this (fresh) process; returns seconds, RSS before and peak [MB]."""
    from vahead_cli.estimation.types import AnalysisSettings

    settings = AnalysisSettings()
    out: dict[str, float] = {}
    if stage == "bare":
        from mcap.reader import make_reader
        from mcap_ros2.decoder import DecoderFactory

        def bare() -> int:
            with log.open("rb") as f:
                reader = make_reader(f, decoder_factories=[DecoderFactory()])
                return sum(1 for _ in reader.iter_decoded_messages(topics=list(MAPPED_TOPICS)))

        out["before_mb"] = _rss_mb()
        out["s"] = _best_of(repeat, bare)
    elif stage == "read":
        from vahead_cli.readers import read_drive

        out["before_mb"] = _rss_mb()
        out["s"] = _best_of(repeat, lambda: read_drive([log]))
        out["peak_mb"] = _rss_mb()
        frame = read_drive([log])
        out["samples"] = float(len(frame.data))
        _dump(frame, _pickle_path(log, "frame"))
    elif stage == "normalise":
        from vahead_cli.frame.normalise import target_tracks

        frame = _load(_pickle_path(log, "frame"))
        out["before_mb"] = _rss_mb()
        out["s"] = _best_of(repeat, lambda: target_tracks(frame, settings.normalise))
        out["peak_mb"] = _rss_mb()
        _dump(target_tracks(frame, settings.normalise), _pickle_path(log, "tracks"))
    elif stage == "estimate":
        # The thesis kernel, compiled unless VAHEAD_JIT=0 (then plain Python: the reference).
        from vahead_cli.estimation.thesis import estimate_track
        from vahead_cli.estimation.types import DriveResult

        tracks = _load(_pickle_path(log, "tracks"))
        # Warm the gain tables (and load or compile the kernel), as a long run has.
        [estimate_track(t, settings) for t in tracks]
        out["before_mb"] = _rss_mb()
        out["s"] = _best_of(repeat, lambda: [estimate_track(t, settings) for t in tracks])
        out["peak_mb"] = _rss_mb()
        frame = _load(_pickle_path(log, "frame"))
        results = tuple(estimate_track(t, settings) for t in tracks)
        _dump(
            DriveResult(frame=frame, settings=settings, tracks=results),
            _pickle_path(log, "result"),
        )
    elif stage == "jit":
        out.update(_first_call(settings))
    elif stage == "report":
        import shutil

        from vahead_cli.report import render_run
        from vahead_cli.runfolder.results import write_run

        result = _load(_pickle_path(log, "result"))
        target = WORK / f"{log.name}.report"

        def report() -> None:
            shutil.rmtree(target, ignore_errors=True)
            write_run(target, result, method="thesis")
            render_run(target)

        out["before_mb"] = _rss_mb()
        out["s"] = _best_of(repeat, report)
    elif stage.startswith("analyze"):
        import shutil

        from vahead_cli.apps.jobs import analyze_log
        from vahead_cli.apps.options import JobOptions

        variant = stage.split(":", 1)[1] if ":" in stage else ""
        target = WORK / f"{log.name}.analyze"

        def analyze() -> None:
            shutil.rmtree(target, ignore_errors=True)
            if variant == "":
                analyze_log([log], target)  # the CLI's defaults: --method robust, report
            elif variant == "noreport":
                analyze_log([log], target, JobOptions(report=False))
            else:
                analyze_log([log], target, JobOptions(method=variant))

        out["before_mb"] = _rss_mb()
        out["s"] = _best_of(repeat, analyze)
    else:
        raise SystemExit(f"unknown stage {stage!r}")
    out.setdefault("peak_mb", _rss_mb())
    return out


def stage_in_subprocess(
    stage: str, log: Path, repeat: int, env: dict[str, str] | None = None
) -> dict[str, float]:
    """Run a stage in a fresh interpreter (its own peak RSS) and parse its JSON line."""
    cmd = [sys.executable, str(Path(__file__).resolve()), "--stage", stage, "--log", str(log)]
    cmd += ["--repeat", str(repeat)]
    done = subprocess.run(
        cmd, check=True, capture_output=True, text=True, env={**os.environ, **(env or {})}
    )
    return dict(json.loads(done.stdout.strip().splitlines()[-1]))


def bench_jit() -> dict[str, float]:
    """The compiled path's one-off cost: a fresh interpreter's first call, without and with
    the numba cache (a temporary NUMBA_CACHE_DIR, empty for the first run); prints it."""
    import importlib.util
    import tempfile

    if importlib.util.find_spec("numba") is None:
        print("compiled path: numba is not installed (pip install 'vahead_cli[fast]')")
        return {}
    with tempfile.TemporaryDirectory() as cache:
        env = {"NUMBA_CACHE_DIR": cache}
        cold = stage_in_subprocess("jit", WORK, 1, env)
        warm = stage_in_subprocess("jit", WORK, 1, env)
    print(
        f"compiled path, once per process: import numba {warm['import_s']:.2f} s; first "
        f"estimate_track {cold['s']:.2f} s compiling (empty cache), {warm['s']:.2f} s "
        "loading the cache"
    )
    return {"import_s": warm["import_s"], "compile_s": cold["s"], "cache_load_s": warm["s"]}


# ----------------------------------------------------------------------------- report


def machine() -> str:
    """One line: cores, CPU model, Python and numpy versions."""
    model = "?"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    try:
        from importlib.metadata import version

        numba = f", numba {version('numba')}"
    except ImportError:
        numba = ", no numba"
    return (
        f"nproc {os.cpu_count()}, {model}, Python {platform.python_version()}, "
        f"numpy {np.__version__}{numba}"
    )


def bench_log(log: Path, repeat: int) -> dict[str, dict[str, float]]:
    """Every stage of one log, each in its own subprocess; prints a table."""
    is_mcap = log.suffix == ".mcap"
    units = mapped_message_count(log)
    figures: dict[str, dict[str, float]] = {}
    names = ["read", "normalise", "estimate", "report", "analyze", "analyze:thesis"]
    names += ["analyze:noreport"]
    if is_mcap:
        names.append("bare")
    for name in names:
        figures[name] = stage_in_subprocess(name, log, repeat)
    # The same kernel as plain Python (once: it is slow), after the compiled one.
    figures["reference"] = stage_in_subprocess("estimate", log, 1, {"VAHEAD_JIT": "0"})
    names.insert(names.index("estimate") + 1, "reference")
    samples = figures["read"]["samples"]
    size_mb = log.stat().st_size / 1e6
    print(
        f"\n{log.name}: {size_mb:.0f} MB, {units} {'messages' if is_mcap else 'rows'} read, "
        f"{samples:.0f} clock samples (20 Hz)"
    )
    print(f"{'stage':42} {'s':>8} {'per s':>12} {'peak MB':>8} {'+MB':>7}")
    labels = {
        "read": ("read+decode (read_drive)", units, "msg" if is_mcap else "rows"),
        "normalise": ("normalise (target_tracks)", samples, "smp"),
        "estimate": ("filters+detectors+estimators, compiled", samples, "smp"),
        "reference": ("  the same kernel as plain Python", samples, "smp"),
        "report": ("report (results + render_run)", samples, "smp"),
        "analyze": ("analyze end to end (--method vahead)", units, "msg" if is_mcap else "rows"),
        "analyze:thesis": (
            "analyze end to end (--method thesis)",
            units,
            "msg" if is_mcap else "rows",
        ),
        "analyze:noreport": ("analyze, no report (vahead)", units, "msg" if is_mcap else "rows"),
        "bare": ("bare mcap iter_decoded_messages", units, "msg"),
    }
    for name in names:
        label, count, unit = labels[name]
        f = figures[name]
        print(
            f"{label:42} {f['s']:8.3f} {count / f['s']:9.0f} {unit:3} {f['peak_mb']:7.0f} "
            f"{f['peak_mb'] - f['before_mb']:+7.0f}"
        )
    reference_s, compiled_s = figures["reference"]["s"], figures["estimate"]["s"]
    print(
        f"ratio (b) plain Python / compiled kernel: {reference_s / compiled_s:.0f}x faster "
        f"({compiled_s / samples * 1e9:.0f} ns per sample, plain Python "
        f"{reference_s / samples * 1e9:.0f} ns)"
    )
    if is_mcap:
        for key in ("analyze", "analyze:thesis", "analyze:noreport"):
            ratio_a = figures[key]["s"] / figures["bare"]["s"]
            print(f"ratio (a) {key} / bare decode of the mapped channels: {ratio_a:.2f}")
    return figures


def main() -> None:
    """Parse the arguments; run one stage (internal) or the whole suite."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--hours", type=int, nargs="+", default=[1, 10])
    parser.add_argument("--format", choices=("mcap", "csv"), nargs="+", default=["mcap", "csv"])
    parser.add_argument("--repeat", type=int, default=3, help="best of this many runs")
    parser.add_argument("--regenerate", action="store_true", help="simulate the inputs again")
    parser.add_argument("--json", type=Path, help="also write every figure to this file")
    parser.add_argument("--stage", choices=STAGES, help=argparse.SUPPRESS)
    parser.add_argument("--log", type=Path, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.stage is not None:
        print(json.dumps(run_stage(args.stage, args.log, args.repeat)))
        return
    print(f"machine: {machine()}")
    everything: dict[str, Any] = {"machine": machine(), "jit": bench_jit()}
    for hours in args.hours:
        paths = make_inputs(hours, regenerate=args.regenerate)
        for fmt in args.format:
            everything[paths[fmt].name] = bench_log(paths[fmt], args.repeat)
    for leftover in WORK.glob("*.pickle"):
        leftover.unlink()
    if args.json is not None:
        args.json.write_text(json.dumps(everything, indent=2) + "\n")


if __name__ == "__main__":
    main()
