"""Decimated lines keep per bucket the first, last, lowest and highest point, and the gaps."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from vahead_cli.report.decimate import decimate, m4_indices


def _runs(finite: np.ndarray) -> int:
    """Number of runs of True."""
    return int(np.sum(np.diff(np.concatenate(([0], finite.astype(np.int8)))) == 1))


@st.composite
def lines(draw: st.DrawFn) -> tuple[np.ndarray, np.ndarray, int]:
    n = draw(st.integers(min_value=1, max_value=400))
    steps = draw(arrays(np.float64, n, elements=st.sampled_from([0.0, 0.05, 0.1, 1.0, 7.5])))
    x = 100.0 + np.cumsum(steps)
    values = st.floats(min_value=-1e6, max_value=1e6, allow_nan=False) | st.just(np.nan)
    y = draw(arrays(np.float64, n, elements=values))
    buckets = draw(st.integers(min_value=1, max_value=60))
    return x, y, buckets


@settings(max_examples=300, deadline=None)
@given(lines())
def test_every_bucket_keeps_its_extremes_ends_and_gaps(
    line: tuple[np.ndarray, np.ndarray, int],
) -> None:
    x, y, buckets = line
    lo, hi = float(x[0]), float(x[-1])
    keep = m4_indices(x, y, buckets=buckets, x_range=(lo, hi))
    assert np.all(np.diff(keep) > 0)  # a subsequence, in order
    assert keep[0] == 0 and keep[-1] == x.size - 1
    kept = np.zeros(x.size, dtype=bool)
    kept[keep] = True
    finite = np.isfinite(y)
    # the gaps stay gaps: as many runs of finite values drawn as there are
    assert _runs(finite[keep]) == _runs(finite)
    # per bucket and run: first, last, min and max are kept (value and position)
    span = hi - lo
    bucket = (
        np.clip(np.floor((x - lo) * (buckets / span)), 0, buckets - 1)
        if span > 0
        else np.zeros(x.size)
    )
    run = np.cumsum(np.diff(np.concatenate(([0], finite.astype(np.int8)))) == 1)
    for b in np.unique(bucket):
        for r in np.unique(run[finite]):
            members = np.flatnonzero((bucket == b) & (run == r) & finite)
            if members.size == 0:
                continue
            assert kept[members[0]] and kept[members[-1]]
            values = y[members]
            assert kept[members[np.argmin(values)]]
            assert kept[members[np.argmax(values)]]
    if finite.any():
        first, last = np.flatnonzero(finite)[[0, -1]]
        assert kept[first] and kept[last]
    assert keep.size <= 4 * buckets * max(_runs(finite), 1) + _runs(finite) + 2


def test_long_lines_shrink_to_a_few_points_per_bucket() -> None:
    rng = np.random.default_rng(2)
    x = np.arange(720_000) * 0.05
    y = np.cumsum(rng.normal(size=x.size))
    y[100_000:100_050] = np.nan
    y[500_000] = 1e6  # a one-sample spike
    dx, dy = decimate(x, y, buckets=2000, x_range=(x[0], x[-1]))
    assert dx.size <= 4 * 2000 * 2 + 3
    assert np.nanmax(dy) == 1e6 and np.nanmin(dy) == np.nanmin(y)
    assert np.isnan(dy).sum() == 1
    assert set(dx[np.isfinite(dy)]) <= set(x)


def test_bad_input_is_refused() -> None:
    with pytest.raises(ValueError, match="decrease"):
        m4_indices([0.0, 2.0, 1.0], [1.0, 2.0, 3.0], buckets=2, x_range=(0.0, 2.0))
    with pytest.raises(ValueError, match="one length"):
        m4_indices([0.0, 1.0], [1.0], buckets=2, x_range=(0.0, 1.0))
    with pytest.raises(ValueError, match="at least 1"):
        m4_indices([0.0], [1.0], buckets=0, x_range=(0.0, 1.0))
    assert m4_indices([], [], buckets=3, x_range=(0.0, 1.0)).size == 0
    assert list(m4_indices([0.0, 1.0, 2.0], [np.nan] * 3, buckets=3, x_range=(0.0, 2.0))) == [0, 2]
