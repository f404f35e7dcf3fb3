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
