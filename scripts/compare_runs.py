"""Check that a change of the code leaves every sample log's results as they were.

Runs ``vahead analyze`` on every log in ``sample_logs/`` (and the bundled drive) with the
thesis and the robust method, once with the code of a base commit (checked out into a
temporary git worktree) and once with the working tree, and compares ``results.json`` and
``estimates.csv``: every number within ``--rtol`` relative (default 1e-9), every text equal.
The run's version, input paths and the method's name (``vahead`` became ``robust``) are
not compared. In estimates.csv a difference below ``--column-floor`` (1e-12) of its column's
largest magnitude is rounding, not a change: the file holds 10 significant digits, so a
value near zero (a κ̇ of 1e-11 in a column of 1e-6) can differ relatively by 1e-8 when
the same formula is evaluated in another order. Prints one line per run and a closing
count; exits 1 on any difference.

    python scripts/compare_runs.py --base e6630a1
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import subprocess
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
#: Keys whose values name the run rather than its numbers.
IGNORED_KEYS = frozenset({"vahead_version", "input", "inputs", "source", "path", "paths", "file"})
#: Old method names and the names they have now.
METHOD_ALIASES = {"vahead": "robust"}
METHODS = ("thesis", "vahead")


def sample_logs(root: Path) -> list[Path]:
    """Every drive log of ``sample_logs/`` (bags are folders), sorted."""
    logs = []
    for entry in sorted((root / "sample_logs").iterdir()):
        if (entry.name.endswith((".mcap", ".bag", ".csv.gz")) and ".truth." not in entry.name) or (
            entry.is_dir() and (entry / "metadata.yaml").exists()
        ):
            logs.append(entry)
    return logs


def package_root(tree: Path) -> Path:
    """The folder that holds the ``vahead_cli`` package in ``tree`` (``src/`` before 2026-12)."""
    return tree / "src" if (tree / "src" / "vahead_cli").is_dir() else tree


def run_analyze(tree: Path, log: Path, method: str, out: Path) -> tuple[int, str]:
    """``vahead analyze LOG --method METHOD --no-report --out OUT`` with the code of ``tree``."""
    env = dict(os.environ, PYTHONPATH=str(package_root(tree)))
    cmd = [
        sys.executable,
        "-c",
        "from vahead_cli.cli.main import main; main()",
        "analyze",
        str(log),
        "--method",
        method,
        "--no-report",
        "--out",
        str(out),
    ]
    proc = subprocess.run(cmd, cwd=tree, env=env, capture_output=True, text=True, check=False)
    return proc.returncode, proc.stderr.strip()


def numbers_differ(a: float, b: float, rtol: float, atol: float = 0.0) -> bool:
    """True when ``a`` and ``b`` differ by more than ``rtol`` relative and ``atol`` absolute
    (NaN equals NaN)."""
    if math.isnan(a) or math.isnan(b):
        return not (math.isnan(a) and math.isnan(b))
    return abs(a - b) > max(rtol * max(abs(a), abs(b), 1e-300), atol)


def column_scales(rows: list[list[str]]) -> list[float]:
    """The largest finite magnitude of each column (0 for text or empty columns)."""
    scales = [0.0] * len(rows[0])
    for row in rows[1:]:
        for i, cell in enumerate(row[: len(scales)]):
            try:
                value = abs(float(cell))
            except ValueError:
                continue
            if math.isfinite(value):
                scales[i] = max(scales[i], value)
    return scales


def json_differences(
    a: Any, b: Any, rtol: float, where: str = "", added: frozenset[str] = frozenset()
) -> Iterator[str]:
    """Every place where two decoded JSON documents differ beyond ``rtol`` (a key in
    ``added`` may stand in the new document only: a new output, not a change)."""
    if isinstance(a, dict) and isinstance(b, dict):
        for key in sorted(set(a) | set(b)):
            if key in IGNORED_KEYS:
                continue
            if key not in a and key in added:
                continue
            if key not in a or key not in b:
                yield f"{where}/{key}: only in {'base' if key in a else 'new'}"
                continue
            yield from json_differences(a[key], b[key], rtol, f"{where}/{key}", added)
    elif isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            yield f"{where}: {len(a)} vs {len(b)} items"
        for i, (x, y) in enumerate(zip(a, b, strict=False)):
            yield from json_differences(x, y, rtol, f"{where}[{i}]", added)
    elif isinstance(a, bool) or isinstance(b, bool) or a is None or b is None:
        if a != b:
            yield f"{where}: {a!r} vs {b!r}"
    elif isinstance(a, (int, float)) and isinstance(b, (int, float)):
        if numbers_differ(float(a), float(b), rtol):
            yield f"{where}: {a!r} vs {b!r}"
    elif isinstance(a, str) and isinstance(b, str):
        if METHOD_ALIASES.get(a, a) != METHOD_ALIASES.get(b, b):
            yield f"{where}: {a!r} vs {b!r}"
    elif a != b:
        yield f"{where}: {a!r} vs {b!r}"


def csv_differences(a: Path, b: Path, rtol: float, floor: float) -> Iterator[str]:
    """Every cell where two CSV files differ beyond ``rtol`` relative and ``floor`` of its
    column's scale (empty cells must match)."""
    with a.open(newline="") as fa, b.open(newline="") as fb:
        rows_a, rows_b = list(csv.reader(fa)), list(csv.reader(fb))
    if rows_a[:1] != rows_b[:1]:
        yield f"header: {rows_a[:1]} vs {rows_b[:1]}"
        return
    if len(rows_a) != len(rows_b):
        yield f"{len(rows_a)} vs {len(rows_b)} rows"
    header = rows_a[0]
    scales = column_scales(rows_a)
    for i, (ra, rb) in enumerate(zip(rows_a[1:], rows_b[1:], strict=False), start=2):
        for name, x, y, scale in zip(header, ra, rb, scales, strict=False):
            if x == y:
                continue
            try:
                differs = numbers_differ(float(x), float(y), rtol, floor * scale)
            except ValueError:
                differs = True
            if differs:
                yield f"line {i} {name}: {x!r} vs {y!r}"
                break


def compare_run(
    base_dir: Path, new_dir: Path, rtol: float, floor: float, added: frozenset[str] = frozenset()
) -> list[str]:
    """The differences between two run folders' results.json and estimates.csv."""
    found: list[str] = []
    base_doc = json.loads((base_dir / "results.json").read_text())
    new_doc = json.loads((new_dir / "results.json").read_text())
    found += [f"results.json{d}" for d in json_differences(base_doc, new_doc, rtol, added=added)]
    found += [
        f"estimates.csv {d}"
        for d in csv_differences(base_dir / "estimates.csv", new_dir / "estimates.csv", rtol, floor)
    ]
    return found


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--base", required=True, help="the commit to compare against")
    parser.add_argument("--rtol", type=float, default=1e-9, help="relative tolerance")
    parser.add_argument(
        "--column-floor",
        type=float,
        default=1e-12,
        help="estimates.csv: differences below this share of a column's largest value are equal",
    )
    parser.add_argument(
        "--allow-added",
        action="append",
        default=[],
        metavar="KEY",
        help="a results.json key that may stand in the new run only (a new output), e.g. warnings",
    )
    parser.add_argument("--keep", type=Path, help="keep the run folders under this folder")
    args = parser.parse_args()
    work = Path(args.keep) if args.keep else Path(tempfile.mkdtemp(prefix="vahead-compare-"))
    base_tree = work / "base-tree"
    if not base_tree.exists():
        subprocess.run(
            ["git", "worktree", "add", "--detach", str(base_tree), args.base],
            cwd=ROOT,
            check=True,
            capture_output=True,
        )
    logs = sample_logs(ROOT)  # the bundled drive is sample_logs/thesis_route.mcap
    failed = compared = 0
    try:
        for log in logs:
            for method in METHODS:
                name = f"{log.name}-{method}"
                outs = {side: work / side / name for side in ("base", "new")}
                rc_base, err_base = run_analyze(base_tree, log, method, outs["base"])
                rc_new, err_new = run_analyze(ROOT, log, method, outs["new"])
                if rc_base != 0 or rc_new != 0:
                    diffs = [f"exit {rc_base} vs {rc_new}: {err_base[-200:]} | {err_new[-200:]}"]
                else:
                    diffs = compare_run(
                        outs["base"],
                        outs["new"],
                        args.rtol,
                        args.column_floor,
                        frozenset(args.allow_added),
                    )
                compared += 1
                failed += bool(diffs)
                print(f"{'DIFF' if diffs else 'same'}  {name}")
                for d in diffs[:10]:
                    print(f"      {d}")
    finally:
        if not args.keep:
            subprocess.run(
                ["git", "worktree", "remove", "--force", str(base_tree)], cwd=ROOT, check=False
            )
    print(
        f"{compared - failed} of {compared} runs equal within {args.rtol:g} relative "
        f"(estimates.csv: and {args.column_floor:g} of each column's scale)"
    )
    return 1 if failed else 0


if __name__ == "__main__":
    raise SystemExit(main())
