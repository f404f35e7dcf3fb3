"""Fewer points for long lines, drawn the same: per pixel column the first, last, lowest and
highest point (the M4 rule), so spikes and steps stay visible.

A 10 h drive has 720 k samples per line; a figure is 1000 px wide. Matplotlib keeps every
point of a line in memory several times over (data, path, transformed path: ≈ 50 MB per
line at 10 h) and walks them all to draw. Drawn with the first, last, minimum and maximum of
each bucket of a fine time grid (two buckets per pixel), a line covers the same pixels; the
gaps (NaN runs) stay gaps, as one missing point is kept between every two runs.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from vahead_cli.arrays import FloatArray, IndexArray


def m4_indices(
    x: npt.ArrayLike, y: npt.ArrayLike, *, buckets: int, x_range: tuple[float, float]
) -> IndexArray:
    """Indices of the points to keep: per bucket and run of finite values, the first, the
    last, the (first) minimum and the (first) maximum; one point of every gap; the first and
    the last point of the line.

    Parameters
    ----------
    x
        Positions [any unit], not decreasing.
    y
        Values; NaN or inf are gaps.
    buckets
        Number of equal buckets that ``x_range`` is cut into.
    x_range
        (start, end) of the bucket grid [unit of x]; points outside fall in the end buckets.

    Returns
    -------
    IndexArray
        Increasing indices into ``x`` and ``y``.

    Raises
    ------
    ValueError
        ``x`` decreases somewhere, ``x`` and ``y`` differ in length, or ``buckets`` < 1.
    """
    xs = np.asarray(x, dtype=np.float64)
    ys = np.asarray(y, dtype=np.float64)
    if xs.shape != ys.shape or xs.ndim != 1:
        raise ValueError(f"x and y must be 1-D of one length, not {xs.shape} and {ys.shape}")
    if buckets < 1:
        raise ValueError(f"buckets must be at least 1, not {buckets}")
    n = xs.size
    if n == 0:
        return np.zeros(0, dtype=np.intp)
    if np.any(np.diff(xs) < 0):
        raise ValueError("x must not decrease")
    ends = np.array([0, n - 1], dtype=np.intp)
    finite = np.flatnonzero(np.isfinite(ys) & np.isfinite(xs))
    if finite.size == 0:
        return np.unique(ends)
    start, stop = x_range
    span = stop - start
    if span > 0 and np.isfinite(span):
        bucket = np.floor((xs[finite] - start) * (buckets / span))
        bucket = np.clip(bucket, 0, buckets - 1).astype(np.int64)
    else:
        bucket = np.zeros(finite.size, dtype=np.int64)
    # a new run of finite values wherever the finite indices jump
    new_run = np.diff(finite, prepend=-2) > 1
    run = np.cumsum(new_run)
    first = np.concatenate(([True], (bucket[1:] != bucket[:-1]) | (run[1:] != run[:-1])))
    starts = np.flatnonzero(first)
    lasts = np.concatenate((starts[1:], [finite.size])) - 1
    group = np.cumsum(first) - 1
    values = ys[finite]
    lowest = _first_where(values == np.minimum.reduceat(values, starts)[group], group)
    highest = _first_where(values == np.maximum.reduceat(values, starts)[group], group)
    run_ends = finite[np.concatenate((new_run[1:], [True]))]
    gaps = run_ends[run_ends + 1 < n] + 1
    kept = np.concatenate((ends, gaps, finite[np.concatenate((starts, lasts, lowest, highest))]))
    indices: IndexArray = np.unique(kept)
    return indices


def _first_where(hit: npt.NDArray[np.bool_], group: npt.NDArray[np.int64]) -> IndexArray:
    """Per group (sorted labels), the index of its first True."""
    where = np.flatnonzero(hit)
    labels = group[where]
    first = np.concatenate(([True], labels[1:] != labels[:-1]))
    chosen: IndexArray = where[first]
    return chosen


def decimate(
    x: npt.ArrayLike, y: npt.ArrayLike, *, buckets: int, x_range: tuple[float, float]
) -> tuple[FloatArray, FloatArray]:
    """The points of :func:`m4_indices`; a line of at most 4 points per bucket.

    Parameters
    ----------
    x, y, buckets, x_range
        As :func:`m4_indices`.

    Returns
    -------
    tuple of FloatArray
        The kept x and y, in order.
    """
    keep = m4_indices(x, y, buckets=buckets, x_range=x_range)
    return np.asarray(x, dtype=np.float64)[keep], np.asarray(y, dtype=np.float64)[keep]
