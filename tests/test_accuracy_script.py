"""scripts/accuracy.py's own-sensor comparison: the mass error with the true ρ C_dA and the
paired change of an MAE with its bootstrap interval (issue 22's table in docs/accuracy.md)."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest


def _accuracy_script() -> Any:
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))
    import accuracy

    return accuracy


def test_mass_error_with_the_true_cda_is_the_inverse_c_air_error() -> None:
    """m = ρ C_dA / (2 C_air): C_air 20 % low is the mass 25 % high, 25 % high is 20 % low."""
    acc = _accuracy_script()
    assert acc.mass_err_given_true_cda(-20.0) == pytest.approx(25.0)
    assert acc.mass_err_given_true_cda(25.0) == pytest.approx(-20.0)
    assert acc.mass_err_given_true_cda(0.0) == 0.0


def test_paired_change_and_its_interval() -> None:
    """Halved errors: −50 % exactly, and so every resample; errors shuffled between segments
    with the same MAE: 0 % on the whole set, an interval around it; NaN pairs left out."""
    acc = _accuracy_script()
    errors = list(np.random.default_rng(3).normal(0.0, 20.0, 40))
    halved = acc.paired_change(errors, [0.5 * e for e in errors])
    assert halved.change == pytest.approx(-50.0)
    assert halved.low == pytest.approx(-50.0) == halved.high
    assert halved.with_own == pytest.approx(0.5 * halved.without)
    shuffled = acc.paired_change([*errors, float("nan")], [*errors[::-1], 1.0])
    assert shuffled.change == pytest.approx(0.0, abs=1e-9)
    assert shuffled.without == pytest.approx(np.mean(np.abs(errors)))
    assert shuffled.low < 0.0 < shuffled.high


def _row(method: str, target: int, windy: bool, mode: str, err: float) -> dict[str, Any]:
    return {
        "method": method,
        "seed": 1,
        "drive": "d",
        "target": target,
        "windy": windy,
        "coast_mode": mode,
        "has_downhill": True,
        "mass_kg_err": err,
        "c_air_err": err,
    }


def test_own_sensor_table_pairs_segments_and_splits_by_coast_mode() -> None:
    """Each row pairs a segment with itself without the own sensor; split by coast mode the
    in-gear segments' doubled errors stand apart from the freewheel ones' unchanged ones."""
    acc = _accuracy_script()
    rows = []
    for target, (windy, mode) in enumerate([(False, "freewheel"), (False, "in_gear")] * 3):
        before = 10.0 + target
        after = before * (2.0 if mode == "in_gear" else 1.0)
        rows += [
            _row("robust no-own", target, windy, mode, before),
            _row("robust", target, windy, mode, after),
        ]
    whole = acc.own_sensor_table(rows).splitlines()
    assert len(whole) == 3 and whole[2].startswith("| robust | calm | 6 |")
    split = {
        line.split(" | ")[1]: line
        for line in acc.own_sensor_table(rows, by_coast=True).splitlines()[2:]
    }
    assert set(split) == {"calm, freewheel", "calm, in_gear"}
    assert "| +0 % [+0, +0] |" in split["calm, freewheel"]
    assert "| +100 % [+100, +100] |" in split["calm, in_gear"]


def test_mass_error_over_the_prior() -> None:
    """A perfect C_air leaves the prior's own error: E|exp(0.15 z) (1 + 0.045 z') − 1| ≈ 12 %;
    C_air 20 % low or high adds to it, and the expectation is the same whatever truck the
    set holds."""
    acc = _accuracy_script()
    exact = acc.mass_mae_over_prior(0.0)
    assert 10.0 < exact < 14.0
    assert acc.mass_mae_over_prior(-20.0) > exact + 10.0
    assert acc.mass_mae_over_prior(20.0) > exact + 5.0
    assert np.isnan(acc.mass_mae_over_prior(float("nan")))
