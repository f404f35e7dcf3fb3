"""What the report of a run costs, on a 1 h and a 10 h simulated drive.

    python benchmarks/bench_report.py [--hours 1 10] [--repeat 3] [--regenerate]

The drives are those of ``benchmarks/bench_pipeline.py`` (scenario ``thesis``, seed 0; the
10 h drive joins two 5 h pieces), simulated and written once into ``benchmarks/_work/``;
each is analysed once (``analyze_log``, cached as ``benchmarks/_work/drive_<h>h.run/``).
Then ``render_run`` of that run folder (read results.json and estimates.csv, draw every
figure, encode the PNGs, write report.html) is timed, best of ``--repeat``, and the ratio
10 h / 1 h printed. The report draws from decimated series (:mod:`vahead_cli.report.decimate`),
so its cost should hardly grow with the drive: issue 20 asks for 10 h ≤ 1.5 × 1 h.

``render_run`` is given the estimates table in memory, as ``vahead analyze`` does (it draws
from the table it just wrote); reading estimates.csv back grows with the drive by nature
(720 k rows at 10 h), so ``load_run`` is timed apart.
"""

from __future__ import annotations

import argparse
import shutil
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from _common import best_of  # noqa: E402
from bench_pipeline import WORK, make_inputs  # noqa: E402


def run_folder(hours: int, *, regenerate: bool) -> Path:
    """The analysed run folder of the drive of ``hours`` hours (analysed once, then cached)."""
    from vahead_cli.apps.jobs import analyze_log

    log = make_inputs(hours, regenerate=regenerate)["mcap"]
    folder = WORK / f"drive_{hours}h.run"
    if regenerate or not (folder / "results.json").is_file():
        shutil.rmtree(folder, ignore_errors=True)
        t0 = time.perf_counter()
        analyze_log([log], folder)
        print(f"analysed the {hours} h drive in {time.perf_counter() - t0:.0f} s")
    return folder


def bench(folder: Path, repeat: int) -> dict[str, float]:
    """Seconds of load_run and of render_run from memory (best of ``repeat``) of a folder."""
    from vahead_cli.report import load_run, render_run

    table = load_run(folder).estimates
    return {
        "samples": float(len(table)),
        "load_s": best_of(repeat, lambda: load_run(folder)),
        "render_s": best_of(repeat, lambda: render_run(folder, estimates=table)),
    }


def main() -> None:
    """Print the report's time per drive length and the 10 h / 1 h ratio."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--hours", type=int, nargs="+", default=[1, 10])
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--regenerate", action="store_true")
    args = parser.parse_args()
    rows = {}
    for hours in args.hours:
        rows[hours] = bench(run_folder(hours, regenerate=args.regenerate), args.repeat)
    print(f"{'drive':>6}  {'samples':>9}  {'load_run [s]':>12}  {'render_run [s]':>14}")
    for hours, row in rows.items():
        times = f"{row['load_s']:>12.2f}  {row['render_s']:>14.2f}"
        print(f"{hours:>4} h  {row['samples']:>9.0f}  {times}")
    if len(rows) > 1:
        short, long = min(rows), max(rows)
        ratio = rows[long]["render_s"] / rows[short]["render_s"]
        print(f"render_run {long} h / {short} h = {ratio:.2f} (issue 20: at most 1.5)")


if __name__ == "__main__":
    main()
