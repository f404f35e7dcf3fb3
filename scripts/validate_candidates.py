"""The robust method's coasting candidates on the own-vehicle validation drives, against CAN truth.

For trucks A, B and C (Table 7.1) simulated at the given seeds and validated with the trucks'
own parameters, one line per candidate interval: accepted or not, what the truck really did
(free coast, braked, driven — from the logged brake switch and torque truth), and features
that a detector might use. Below, the features' spread per class. This is the measurement
behind docs/validation.md's "measured and not kept".

    python scripts/validate_candidates.py --seeds 0,1,2,3,4

Nothing here is used by the package: it only reads what ``validate_frame`` returns.
"""

from __future__ import annotations

import argparse
import json
import tempfile
from collections import defaultdict
from pathlib import Path

import numpy as np

from vahead_cli.apps.validation import validate_frame
from vahead_cli.arrays import FloatArray
from vahead_cli.readers import read_drive
from vahead_cli.runfolder.vehicle import load_vehicle_file
from vahead_cli.simulate import load_scenario, simulate, write_drive

TRUCKS = ("truck-a", "truck-b", "truck-c")
#: The simulator's gravity [m/s²]: the vehicle file states it, as in tests/test_validation.py.
SIM_G_MPS2 = 9.818


def residual_sd_mps2(speed_mps: FloatArray, accel_mps2: FloatArray, grade_pct: FloatArray) -> float:
    """Standard deviation [m/s²] of r = −a − g·grade after a least-squares c₀ + c₂v² fit.

    A free coast's r is the road load per mass, smooth in v²; brakes or throttle switched on
    and off should leave a ragged residual.
    """
    r = -accel_mps2 - SIM_G_MPS2 * grade_pct / 100.0
    ok = np.isfinite(r) & np.isfinite(speed_mps)
    design = np.column_stack([np.ones(ok.sum()), speed_mps[ok] ** 2])
    coef, *_ = np.linalg.lstsq(design, r[ok], rcond=None)
    return float(np.std(r[ok] - design @ coef))


def _vehicle_file(path: Path, ego: dict[str, float]) -> Path:
    keys = ("driveline_efficiency", "cd", "front_area_m2", "rho_kg_m3", "cr")
    path.write_text("".join(f"{k} = {ego[k]}\n" for k in keys) + f"g_mps2 = {SIM_G_MPS2}\n")
    return path


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", default="0,1,2,3,4", help="comma-separated simulator seeds")
    seeds = [int(s) for s in parser.parse_args().seeds.split(",")]
    by_class: dict[str, list[float]] = defaultdict(list)
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        for seed in seeds:
            for name in TRUCKS:
                drive = simulate(load_scenario(name), seed=seed)
                written = write_drive(drive, folder / f"{name}.csv")
                ego = json.loads(Path(written.truth_json).read_text())["ego"]
                vehicle = load_vehicle_file(_vehicle_file(folder / f"{name}.toml", ego))
                frame = read_drive([Path(written.path)], need_truth=True)
                run = validate_frame(frame, vehicle=vehicle, method="robust")
                result = run.result.tracks[0]
                track, t = result.track, result.track.t_s
                coasting = run.estimates["true_coasting"].to_numpy()
                braking = run.estimates["brake_active"].to_numpy()
                for c in result.coasting_intervals:
                    lo, hi = np.searchsorted(t, c.t_start_s), np.searchsorted(t, c.t_end_s) + 1
                    if coasting[lo:hi].mean() > 0.9:
                        label = "coast"
                    elif braking[lo:hi].mean() > 0.3:
                        label = "braked"
                    else:
                        label = "driven"
                    sd = residual_sd_mps2(
                        track.speed_mps[lo:hi], track.accel_mps2[lo:hi], track.grade_pct[lo:hi]
                    )
                    by_class[label].append(sd)
                    print(
                        f"seed {seed} {name} {c.t_start_s:6.0f}-{c.t_end_s:6.0f} s "
                        f"{'accepted' if c.accepted else 'rejected'} {label:6s} "
                        f"residual sd {1000 * sd:5.1f} mm/s²",
                        flush=True,
                    )
    for label, values in sorted(by_class.items()):
        print(
            f"{label:6s} n={len(values):3d} residual sd median {1000 * np.median(values):.1f}, "
            f"range {1000 * min(values):.1f}-{1000 * max(values):.1f} mm/s²"
        )


if __name__ == "__main__":
    main()
