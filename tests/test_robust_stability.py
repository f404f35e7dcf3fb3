"""Stability of the robust method (issue 18): the estimate is a continuous function of the data.

The same simulated drive written by the real writers as CSV (rounded to 1 mm, 1 mm/s) and as
MCAP (full precision, header time) must give masses within 1 %; so must perturbations at the
sensors' rounding level (hypothesis). The drives are scripts/accuracy.py's varied set, cut to
25 min; scripts/stability.py measures the whole set at full length (docs/accuracy.md).
"""

from __future__ import annotations

import sys
from dataclasses import replace
from functools import cache
from pathlib import Path

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from vahead_cli.estimation.methods import get_estimator
from vahead_cli.estimation.pipeline import analyze_frame
from vahead_cli.estimation.types import AnalysisSettings
from vahead_cli.frame import DriveFrame
from vahead_cli.readers import read_drive
from vahead_cli.simulate import Scenario, simulate, write_drive

ROBUST = get_estimator("robust")
DURATION_S = 1500.0


def _scenario(name: str) -> Scenario:
    """The drive ``name`` of scripts/accuracy.py's varied set, ``DURATION_S`` long."""
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))
    import accuracy

    sc = next(sc for _, sc in accuracy.varied_set(10) if sc.name == name)
    return replace(sc, duration_s=DURATION_S)


def _masses(frame: DriveFrame, analysis: AnalysisSettings | None = None) -> dict[str, float]:
    """Final mass [kg] per target id that has one."""
    res = analyze_frame(frame, analysis, estimator=ROBUST)
    out = {str(r.track.target_id): r.final("mass_kg") for r in res.tracks}
    return {k: m for k, m in out.items() if np.isfinite(m)}


def _assert_within(got: dict[str, float], ref: dict[str, float], rel: float) -> None:
    assert got.keys() == ref.keys()
    for tid, mass in ref.items():
        assert got[tid] == pytest.approx(mass, rel=rel), tid


# An ACC-following target (in gear, 13 l friction map), an in-gear coasting truck, a
# retarder-held downhill speed control and a head-wind drive: one of each kind of candidate
# mixture the consensus weighs (light throttle, engine drag, held speed, wind).
@pytest.mark.parametrize("name", ["accf1", "gear0", "dsc1", "head5"])
def test_csv_and_mcap_of_one_drive_give_the_same_mass(name: str, tmp_path: Path) -> None:
    sim = simulate(_scenario(name), seed=1)
    csv = _masses(read_drive([write_drive(sim, tmp_path / "drive.csv").path]))
    mcap = _masses(read_drive([write_drive(sim, tmp_path / "drive.mcap").path]))
    assert csv, "no target with a mass: the drive does not test anything"
    _assert_within(mcap, csv, rel=0.01)


@cache
def _reference_frame() -> DriveFrame:
    """Drive acc08 of the varied set (a 50 t truck behind which the hard consensus moved the
    mass by 2.4 % when g changed by 0.1 %, scripts/stability.py), as read from MCAP."""
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        sim = simulate(replace(_scenario("acc08"), duration_s=2400.0), seed=1)
        return read_drive([write_drive(sim, Path(tmp) / "drive.mcap").path])


@cache
def _reference_masses() -> dict[str, float]:
    return _masses(_reference_frame())


@settings(max_examples=6, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), g_factor=st.floats(0.999, 1.001))
@example(seed=0, g_factor=1.001)
def test_rounding_level_perturbations_move_the_mass_by_less_than_1_pct(
    seed: int, g_factor: float
) -> None:
    """Speed ±0.5 mm/s, range ±0.5 mm, grade ±0.0005 %, g × (1 ± 0.001): mass within 1 %."""
    frame = _reference_frame()
    rng = np.random.default_rng(seed)
    data = frame.data.copy()
    for column, half_width in (
        ("ego_speed_mps", 5e-4),
        ("target_range_rate_mps", 5e-4),
        ("target_range_m", 5e-4),
        ("road_grade_pct", 5e-4),
    ):
        data[column] = data[column].to_numpy() + rng.uniform(-half_width, half_width, len(data))
    base = AnalysisSettings()
    analysis = replace(base, vehicle=replace(base.vehicle, g_mps2=base.vehicle.g_mps2 * g_factor))
    ref = _reference_masses()
    assert ref, "no target with a mass: the drive does not test anything"
    _assert_within(_masses(DriveFrame(data=data, meta=frame.meta), analysis), ref, rel=0.01)
