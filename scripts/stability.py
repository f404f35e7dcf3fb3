"""Stability study: the same simulated drive as CSV and as MCAP, analysed with the robust method.

Issue 18 asks that the estimate be a continuous function of the data: rounding to the CSV's
precision (1 mm, 1 mm/s), header instead of log time, or a 0.1 % change of a nominal value
must move the mass by < 1 %. Each drive of scripts/accuracy.py's varied set is simulated once,
written with the real writers as CSV and as MCAP (ROS 2), read back and analysed; the table
gives the final mass of every truck segment in both and their difference, the number of
coasting candidates each found (the detection gates) and how many of them have the same
sample span in both. ``--g`` adds the run with g × (1 + REL) on the MCAP.

    python scripts/stability.py [--drives NAME,...] [--classes CLASS,...] [--g 0.001]
"""

from __future__ import annotations

import argparse
import math
import tempfile
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
from accuracy import CLASSES, selected, varied_set

from vahead_cli.estimation.methods import get_estimator
from vahead_cli.estimation.pipeline import analyze_frame
from vahead_cli.estimation.types import AnalysisSettings, DriveResult
from vahead_cli.readers import read_drive
from vahead_cli.simulate import simulate, write_drive

ROBUST = get_estimator("robust")


def _analyse(path: Path, settings: AnalysisSettings) -> DriveResult:
    return analyze_frame(read_drive([path]), settings, estimator=ROBUST)


def _segments(res: DriveResult) -> dict[str, tuple[float, list[tuple[float, float]]]]:
    """Per target id: final mass [kg] and the coasting candidates' (start, end) times [s]."""
    out = {}
    for r in res.tracks:
        spans = [(c.t_start_s, c.t_end_s) for c in r.coasting_intervals]
        out[str(r.track.target_id)] = (r.final("mass_kg"), spans)
    return out


def _same_spans(a: list[tuple[float, float]], b: list[tuple[float, float]]) -> int:
    """How many candidates of ``a`` have a candidate in ``b`` with start and end within 0.1 s."""
    return sum(any(abs(s - s2) < 0.1 and abs(e - e2) < 0.1 for s2, e2 in b) for s, e in a)


def _diff_pct(x: float, ref: float) -> float:
    return 100.0 * (x / ref - 1.0) if math.isfinite(x) and math.isfinite(ref) else math.nan


def drive_rows(
    tmp: Path, drive_class: str, sc: Any, seed: int, g_rel: float | None
) -> list[dict[str, Any]]:
    """One row per target of the drive ``sc``: masses from CSV and MCAP and their difference."""
    sim = simulate(sc, seed=seed)
    settings = AnalysisSettings()
    csv = _segments(_analyse(write_drive(sim, tmp / f"{sc.name}.csv").path, settings))
    mcap_path = write_drive(sim, tmp / f"{sc.name}.mcap").path
    mcap = _segments(_analyse(mcap_path, settings))
    g_run: dict[str, tuple[float, list[tuple[float, float]]]] = {}
    if g_rel is not None:
        veh = settings.vehicle
        g_settings = replace(settings, vehicle=replace(veh, g_mps2=veh.g_mps2 * (1 + g_rel)))
        g_run = _segments(_analyse(mcap_path, g_settings))
    rows = []
    for tid in sorted(set(csv) & set(mcap), key=lambda s: (len(s), s)):
        (m_csv, c_csv), (m_mcap, c_mcap) = csv[tid], mcap[tid]
        rows.append(
            {
                "drive": sc.name,
                "class": drive_class,
                "target": tid,
                "mass_csv_t": m_csv / 1000,
                "mass_mcap_t": m_mcap / 1000,
                "diff_pct": _diff_pct(m_mcap, m_csv),
                "cands_csv": len(c_csv),
                "cands_mcap": len(c_mcap),
                "cands_same": _same_spans(c_csv, c_mcap),
                "g_diff_pct": _diff_pct(g_run[tid][0], m_mcap) if tid in g_run else math.nan,
            }
        )
    return rows


def _fmt(x: float, spec: str) -> str:
    return "—" if not math.isfinite(x) else format(x, spec)


def stability_table(rows: list[dict[str, Any]], g_rel: float | None) -> str:
    """The per-segment table and a summary line (max and median |difference|)."""
    g_label = f"g × {1 + g_rel:g}" if g_rel is not None else "g"
    head = ["drive", "class", "target", "mass CSV t", "mass MCAP t", "MCAP − CSV %",
            "candidates CSV / MCAP / same"]  # fmt: skip
    if g_rel is not None:
        head.append(f"{g_label} − MCAP %")
    lines = ["| " + " | ".join(head) + " |", "|" + " --- |" * len(head)]
    for r in rows:
        cells = [r["drive"], r["class"], r["target"], _fmt(r["mass_csv_t"], ".2f"),
                 _fmt(r["mass_mcap_t"], ".2f"), _fmt(r["diff_pct"], "+.2f"),
                 f"{r['cands_csv']} / {r['cands_mcap']} / {r['cands_same']}"]  # fmt: skip
        if g_rel is not None:
            cells.append(_fmt(r["g_diff_pct"], "+.2f"))
        lines.append("| " + " | ".join(cells) + " |")
    lines.append("")
    for key, label in (("diff_pct", "CSV vs MCAP"), ("g_diff_pct", g_label)):
        d = np.abs([r[key] for r in rows if math.isfinite(r[key])])
        if d.size:
            lines.append(
                f"{label}: {d.size} segments with a mass in both, |difference| max "
                f"{d.max():.2f} %, median {np.median(d):.3f} %, above 1 %: {int((d > 1).sum())}"
            )
    both = [r for r in rows if math.isfinite(r["mass_csv_t"]) != math.isfinite(r["mass_mcap_t"])]
    lines.append(f"segments with a mass in only one of the two: {len(both)}")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--old", type=int, default=10, help="number of old (classic) drives")
    ap.add_argument("--drives", default=None, metavar="NAME,...", help="only these drives")
    ap.add_argument("--classes", default=None, metavar="CLASS,...", help=", ".join(CLASSES))
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--g", type=float, default=None, metavar="REL", help="also g × (1 + REL)")
    args = ap.parse_args()
    t0 = time.perf_counter()
    rows: list[dict[str, Any]] = []
    with tempfile.TemporaryDirectory() as tmp:
        for drive_class, sc in selected(varied_set(args.old), args.drives, args.classes):
            rows += drive_rows(Path(tmp), drive_class, sc, args.seed, args.g)
            print(f"  {sc.name} done ({time.perf_counter() - t0:.0f} s)", flush=True)
    print(stability_table(rows, args.g))


if __name__ == "__main__":
    main()
