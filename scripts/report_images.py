"""Regenerate the images of docs/report.md from fresh runs (never edit them by hand).

    python scripts/report_images.py [--work DIR] [--skip-sensitivity]

Runs, with the working tree's code:

* ``vahead analyze --out WORK/analyze`` (the bundled drive, its truth beside it);
* ``vahead validate sample_logs/truck_b.mcap --out WORK/validate``;
* ``vahead sensitivity sample_logs/truck_b.mcap --own --out WORK/sensitivity`` (27 runs:
  the slow one; ``--skip-sensitivity`` keeps the image in docs/img as it is);

then copies their figures into docs/img/ and, when headless Chromium is installed, takes
screenshots of the first 1280 × 800 screen of both report pages
(``report_first_screen.png``, ``report_validate_first_screen.png``).
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
IMG = ROOT / "docs" / "img"
#: docs/img name -> (run, figure stem) copied from WORK/<run>/figures/<stem>.png.
COPIES = {
    "road_grade.png": ("analyze", "road_grade"),
    "kappa.png": ("analyze", "kappa"),
    "mass_power.png": ("analyze", "mass_power"),
    "critical_grade.png": ("analyze", "critical_grade"),
    "validation_truck_b.png": ("validate", "validation"),
    "sensitivity_truck_b.png": ("sensitivity", "sensitivity"),
}
#: The target zoom shown in the docs: the bundled drive's target 46 (seven coasts).
ZOOM = ("target_zoom.png", "analyze", "target_46")


def vahead(*args: str) -> None:
    """Run the CLI of this tree (``PYTHONPATH`` = the repository root)."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    code = "import sys; from vahead_cli.cli.main import main; main(sys.argv[1:])"
    print("vahead", " ".join(args), flush=True)
    subprocess.run([sys.executable, "-c", code, *args], check=True, env=env, cwd=ROOT)


def chromium_command(
    binary: str, profile: Path, window_px: tuple[int, int], *args: str
) -> list[str]:
    """Headless Chromium with a window of ``window_px`` (width, height) [px] and its own
    ``profile`` folder, without first-run, network, update or sync side trips; then ``args``.

    tests/test_report_html.py loads the report pages with the same command line.
    """
    width, height = window_px
    return [
        binary,
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--no-first-run",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        "--hide-scrollbars",
        f"--user-data-dir={profile}",
        f"--window-size={width},{height}",
        *args,
    ]


def screenshot(page: Path, out: Path, profile: Path) -> bool:
    """The first 1280 × 800 screen of ``page`` as PNG; False without Chromium."""
    binary = shutil.which("chromium")
    if binary is None:
        print("chromium not installed: no screenshot of", page)
        return False
    cmd = chromium_command(
        binary, profile, (1280, 800), f"--screenshot={out}", page.resolve().as_uri()
    )
    subprocess.run(cmd, check=True, capture_output=True, timeout=180)
    return True


def main() -> None:
    """Run, copy and screenshot (see the module docstring)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--work", type=Path, default=None, help="keep the runs in this folder")
    parser.add_argument("--skip-sensitivity", action="store_true")
    args = parser.parse_args()
    work = args.work or Path(tempfile.mkdtemp(prefix="vahead_report_images_"))
    vahead("analyze", "--out", str(work / "analyze"))
    vahead("validate", "sample_logs/truck_b.mcap", "--out", str(work / "validate"))
    if not args.skip_sensitivity:
        vahead(
            "sensitivity", "sample_logs/truck_b.mcap", "--own", "--out", str(work / "sensitivity")
        )
    IMG.mkdir(parents=True, exist_ok=True)
    for name, (run, stem) in [*COPIES.items(), (ZOOM[0], ZOOM[1:])]:
        source = work / run / "figures" / f"{stem}.png"
        if run == "sensitivity" and args.skip_sensitivity:
            continue
        shutil.copyfile(source, IMG / name)
        print("wrote", IMG / name)
    for run, name in (
        ("analyze", "report_first_screen.png"),
        ("validate", "report_validate_first_screen.png"),
    ):
        if screenshot(work / run / "report.html", IMG / name, work / "chromium-profile"):
            print("wrote", IMG / name)


if __name__ == "__main__":
    main()
