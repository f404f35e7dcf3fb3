"""Seeded random processes of the simulator: first-order (Ornstein–Uhlenbeck) noise.

One discretisation serves wind gusts over time, map errors over distance and the speed of an
ACC target's leader: x[i+1] = φ·x[i] + e[i], e ~ N(0, σ²(1 − φ²)), x[0] ~ N(0, σ²), so the
process is stationary with standard deviation σ and correlation φ per step (φ = exp(−Δ/τ)).
"""

from __future__ import annotations

import math

import numpy as np


def ornstein_uhlenbeck(
    rng: np.random.Generator, n: int, *, sd: float, phi: float, skip_initial: bool
) -> list[float]:
    """``n`` samples of a stationary first-order process with standard deviation ``sd``.

    Parameters
    ----------
    rng
        The generator; draws the ``n`` shocks first, then the initial state.
    n
        Number of samples.
    sd
        Stationary standard deviation (unit of the process).
    phi
        Correlation between neighbouring samples [-], ``exp(−step/correlation length)``.
    skip_initial
        ``True``: the samples are the states after each shock; ``False``: the initial state
        comes first and the last shock is not used.
    """
    shocks = rng.normal(0.0, sd * math.sqrt(1.0 - phi * phi), n).tolist()
    value = float(rng.normal(0.0, sd))
    out = [0.0] * n
    for i in range(n):
        if skip_initial:
            value = phi * value + shocks[i]
            out[i] = value
        else:
            out[i] = value
            value = phi * value + shocks[i]
    return out
