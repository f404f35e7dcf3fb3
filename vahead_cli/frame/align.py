"""Alignment of Signals onto one clock: the raster every DriveFrame lives on.

Every reader yields :class:`~vahead_cli.frame.drive.Signal` objects, each on its own sensor
time stamps. :func:`align_signals` resamples them all onto one common clock, like asammdf's
``MDF.resample(raster)``, and returns the :class:`~vahead_cli.frame.drive.DriveFrame`.

The clock
    Ticks every ``1/clock_hz`` seconds, on whole multiples of the step from the log start
    (``t_s = 0``; with the default 20 Hz: 0.00, 0.05, 0.10, ... s). It spans the time that
    the *own vehicle's* required signals cover — ``ego_speed_mps`` and the map grade
    (``road_grade_pct``, else ``target_grade_pct``): from the latest first sample to the
    earliest last sample of them. The radar signals do not cut the drive: a radar without a
    target (none ahead, or beyond its range) is NaN there, which normalisation reads as "no
    target" — ``vahead validate`` needs the whole own drive. Other signals are NaN outside their
    own span. Required signals that do not overlap at all are an error. Without the own
    signals the span is that of the other required signals, else of all signals.

The rules (per signal, ``Signal.align``)
    ``linear``
        Linear interpolation between the sample before and the sample after the tick; NaN
        when either neighbour is farther than ``tolerance_s`` from the tick (a tick that hits
        a sample takes that sample). Default for continuous quantities.
    ``hold``
        The last sample at or before the tick (zero-order hold); NaN when it is older than
        ``tolerance_s``. Default for ids, classes and flags.
    ``nearest``
        The sample closest to the tick (the earlier one on a tie); NaN when it is farther than
        ``tolerance_s``.

    No rule carries a value across a gap longer than ``tolerance_s`` or to a tick before the
    signal's first sample. NaN values in a signal are "no sample" and are dropped before
    resampling. Text signals (``target_id``, ``target_class``) stay text (object dtype); an
    empty string is a sample meaning "none" and comes out as NaN, like a gap.

Default tolerances (:func:`default_tolerance_s`)
    ``gap_intervals`` (5) median sample intervals, at least ``min_tolerance_s`` (0.25 s): so
    0.25 s for 20–50 Hz signals, 0.5 s for 10 Hz, 5 s for 1 Hz; the own mass, which changes
    only at standstill, at least ``mass_tolerance_s`` (60 s).

Checks
    A signal with NaN or infinite time stamps, time stamps that go backwards, or infinite
    values raises :class:`~vahead_cli.errors.FrameValidationError` naming the signal and its
    source. Exact repeats (same time and same value, e.g. the overlap of two split files)
    count once; two different values at the same time are an error.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Final

import numpy as np
import numpy.typing as npt
import pandas as pd

from vahead_cli.arrays import FloatArray
from vahead_cli.errors import FrameValidationError, MissingSignalError
from vahead_cli.frame.drive import DriveFrame, FrameMeta, Signal, check_finite
from vahead_cli.frame.schema import (
    COLUMN_BY_NAME,
    COLUMNS,
    GRADE_COLUMNS,
    REQUIRED,
    STRING_COLUMNS,
)

ALIGN_RULES: Final[tuple[str, ...]] = ("linear", "hold", "nearest")
#: Time comparisons allow this slack [s]: float time stamps written as text (CSV) or summed
#: from steps differ from the exact tick by ~1e-15 s; 1 ns is the resolution of log time.
_EPS_S: Final = 1e-9


@dataclass(frozen=True, kw_only=True)
class ToleranceRules:
    """How the default ``tolerance_s`` of a signal follows from its sample rate."""

    #: Gap [median sample intervals] beyond which a value is "no sample": five missed
    #: samples in a row is a sensor dropout, not jitter.
    gap_intervals: float = 5.0
    #: Floor [s]: five steps of the default 20 Hz clock, so that 20–50 Hz signals (radar
    #: 50 ms per thesis ch. 2, CAN speed 20 ms) bridge the same 0.25 s.
    min_tolerance_s: float = 0.25
    #: Floor [s] for the own mass: it changes only at standstill (loading), and CAN sends
    #: the combination weight seldom (J1939 PGN 65136 is on request or every few seconds).
    mass_tolerance_s: float = 60.0


DEFAULT_TOLERANCES: Final = ToleranceRules()


def default_tolerance_s(
    name: str, t_s: FloatArray, rules: ToleranceRules = DEFAULT_TOLERANCES
) -> float:
    """Default tolerance [s] of a signal from its median sample interval.

    Parameters
    ----------
    name
        Canonical signal name (``ego_mass_kg`` gets the longer floor).
    t_s
        Sample times [s] of the samples that hold a value.
    rules
        The factors and floors.

    Returns
    -------
    float
        ``max(gap_intervals * median interval, floor)`` [s]; the floor alone with fewer than
        two distinct sample times.
    """
    floor_s = rules.mass_tolerance_s if name == "ego_mass_kg" else rules.min_tolerance_s
    times = np.asarray(t_s, dtype=np.float64)
    times = times[np.isfinite(times)]
    steps = np.diff(times)
    steps = steps[steps > 0]
    if steps.size == 0:
        return floor_s
    return max(rules.gap_intervals * float(np.median(steps)), floor_s)


def align_signals(
    signals: Sequence[Signal], *, clock_hz: float = 20.0, meta: FrameMeta
) -> DriveFrame:
    """Resample signals onto one clock and build the DriveFrame (rules: module docstring).

    Parameters
    ----------
    signals
        One Signal per canonical name, each with ``t_s`` [s from the log start].
    clock_hz
        Rate of the common clock [Hz].
    meta
        Metadata of the frame; ``signal_sources`` is filled from the signals when empty.

    Returns
    -------
    DriveFrame
        Index ``t_s`` [s], one column per signal in schema order (not yet validated: call
        :meth:`DriveFrame.validate`).

    Raises
    ------
    FrameValidationError
        A signal has NaN or backwards time stamps, infinite values, conflicting values at one
        time, an unknown name or rule, or a name twice; or the clock rate is not positive.
    MissingSignalError
        The required signals do not overlap in time.
    """
    where = ", ".join(meta.source) or "drive"
    if not (math.isfinite(clock_hz) and clock_hz > 0):
        raise FrameValidationError(f"{where}: clock_hz = {clock_hz}; expected a rate > 0 Hz")
    # Two passes, so that only one signal's cleaned copy exists at a time (a 10 h drive has
    # millions of samples per signal): check every signal and take its span, then clean and
    # resample them one by one.
    by_name: dict[str, Signal] = {}
    spans: dict[str, tuple[float, float]] = {}
    for signal in signals:
        if signal.name in by_name:
            raise FrameValidationError(
                f"{where}: signal {signal.name} given twice "
                f"({by_name[signal.name].source}; {signal.source})"
            )
        by_name[signal.name] = signal
        checked = _prepare(signal, where)
        if checked.t_s.size:
            spans[signal.name] = (float(checked.t_s[0]), float(checked.t_s[-1]))
        del checked

    order = [c.name for c in COLUMNS if c.name in by_name]
    grid = _clock(spans, clock_hz, where)
    index = pd.Index(grid, name="t_s", dtype="float64")
    columns: dict[str, pd.Series] = {}
    for name in order:
        p = _prepare(by_name[name], where)
        values = _resample(p, grid)
        del p
        dtype = object if name in STRING_COLUMNS else "float64"
        columns[name] = pd.Series(values, index=index, dtype=dtype, name=name)
    data = pd.DataFrame(columns, index=index)
    if not meta.signal_sources:
        meta = replace(meta, signal_sources={s.name: s.source for s in signals})
    return DriveFrame(data=data, meta=meta)


@dataclass(frozen=True, kw_only=True)
class _Prepared:
    signal: Signal
    t_s: FloatArray
    values: npt.NDArray[np.float64] | npt.NDArray[np.object_]
    is_text: bool


def _prepare(signal: Signal, where: str) -> _Prepared:
    label = f"{where}: {signal.name} ({signal.source})"
    if signal.name not in COLUMN_BY_NAME:
        raise FrameValidationError(f"{label}: not a canonical signal name")
    if signal.align not in ALIGN_RULES:
        raise FrameValidationError(
            f"{label}: align = {signal.align!r}; expected one of {', '.join(ALIGN_RULES)}"
        )
    if not (math.isfinite(signal.tolerance_s) and signal.tolerance_s > 0):
        raise FrameValidationError(f"{label}: tolerance_s = {signal.tolerance_s}; expected > 0")
    t = np.asarray(signal.t_s, dtype=np.float64)
    is_text = signal.name in STRING_COLUMNS
    if t.ndim != 1 or len(t) != len(signal.values):
        raise FrameValidationError(f"{label}: {len(t)} time stamps for {len(signal.values)} values")
    if not np.all(np.isfinite(t)):
        i = int(np.argmax(~np.isfinite(t)))
        raise FrameValidationError(f"{label}: time stamp {i} is {t[i]} (NaN or infinite)")
    values: npt.NDArray[np.float64] | npt.NDArray[np.object_]
    if is_text:
        if signal.align == "linear":
            raise FrameValidationError(f"{label}: text cannot be interpolated linearly")
        values = np.asarray(signal.values, dtype=object)
        keep = ~np.asarray(pd.isna(values), dtype=bool)
    else:
        try:
            values = np.asarray(signal.values, dtype=np.float64)
        except (TypeError, ValueError) as err:
            raise FrameValidationError(f"{label}: values are not numbers") from err
        # before resampling: interpolating across ±inf would only make more inf and NaN
        check_finite(values, label, COLUMN_BY_NAME[signal.name].unit)
        keep = ~np.isnan(values)
    steps = np.diff(t)
    if np.any(steps < 0):
        i = int(np.argmax(steps < 0))
        raise FrameValidationError(
            f"{label}: time stamps not increasing at sample {i + 1}: "
            f"{t[i]:.9f} s -> {t[i + 1]:.9f} s"
        )
    if not keep.all():
        t, values = t[keep], values[keep]
    same = np.diff(t) == 0
    if np.any(same):
        conflict = same & (values[1:] != values[:-1])
        if np.any(conflict):
            i = int(np.argmax(conflict))
            raise FrameValidationError(
                f"{label}: two different values at t = {t[i]:.9f} s "
                f"({values[i]!r} and {values[i + 1]!r})"
            )
        unique = np.concatenate(([True], ~same))
        t, values = t[unique], values[unique]
    return _Prepared(signal=signal, t_s=t, values=values, is_text=is_text)


def _clock(spans: dict[str, tuple[float, float]], clock_hz: float, where: str) -> FloatArray:
    """The common clock over the own vehicle's signals (``spans``: first/last sample [s])."""
    if not spans:
        return np.zeros(0)
    # The drive is the own vehicle's: the clock spans its speed and the map grade. The radar
    # may have no target for a while (out of range, none ahead); its signals are then NaN,
    # which is "no target", rather than cutting the drive.
    own: list[str] = [n for n in ("ego_speed_mps", "road_grade_pct") if n in spans]
    if "road_grade_pct" not in spans and "target_grade_pct" in spans:
        own.append("target_grade_pct")
    required = [n for n in (*REQUIRED, *GRADE_COLUMNS) if n in spans]
    chosen = own or required or list(spans)
    start_s = max(spans[n][0] for n in chosen)
    end_s = min(spans[n][1] for n in chosen)
    if end_s < start_s:
        detail = ", ".join(f"{n} {spans[n][0]:.3f}..{spans[n][1]:.3f} s" for n in chosen)
        raise MissingSignalError(f"{where}: the required signals do not overlap in time ({detail})")
    k0 = math.ceil(start_s * clock_hz - 1e-6)
    k1 = math.floor(end_s * clock_hz + 1e-6)
    if k1 < k0:
        return np.zeros(0)
    return np.arange(k0, k1 + 1, dtype=np.float64) / clock_hz


def _resample(p: _Prepared, grid: FloatArray) -> npt.NDArray[np.float64] | npt.NDArray[np.object_]:
    t, v, n = p.t_s, p.values, p.t_s.size
    tol = p.signal.tolerance_s + _EPS_S
    if n == 0 or grid.size == 0:
        return np.full(grid.size, np.nan, dtype=object if p.is_text else np.float64)
    right = np.searchsorted(t, grid, side="left")  # first sample at or after the tick
    ri = np.minimum(right, n - 1)
    li = np.maximum(right - 1, 0)
    has_right = right < n
    has_left = right > 0
    d_left = np.where(has_left, grid - t[li], np.inf)
    d_right = np.where(has_right, t[ri] - grid, np.inf)
    rule = p.signal.align
    if rule == "hold":
        # a sample within _EPS_S after the tick counts as at the tick
        at_tick = d_right <= _EPS_S
        pick = np.where(at_tick, ri, li)
        ok = at_tick | (d_left <= tol)
    elif rule == "nearest":
        pick = np.where(d_right < d_left, ri, li)
        ok = np.minimum(d_left, d_right) <= tol
    else:
        return _linear(v.astype(np.float64), t, grid, li, ri, d_left, d_right, tol)
    if p.is_text:
        out = np.full(grid.size, np.nan, dtype=object)
        chosen = v[pick[ok]]
        chosen[chosen == ""] = np.nan
        out[ok] = chosen
        return out
    fv = v.astype(np.float64)
    return np.where(ok, fv[pick], np.nan)


def _linear(
    v: FloatArray,
    t: FloatArray,
    grid: FloatArray,
    li: npt.NDArray[np.intp],
    ri: npt.NDArray[np.intp],
    d_left: FloatArray,
    d_right: FloatArray,
    tol: float,
) -> FloatArray:
    exact_right = d_right <= _EPS_S
    exact_left = d_left <= _EPS_S
    ok = (d_left <= tol) & (d_right <= tol)
    span = t[ri] - t[li]
    with np.errstate(invalid="ignore", divide="ignore"):
        w = np.where(span > 0, (grid - t[li]) / np.where(span > 0, span, 1.0), 0.0)
    interp = v[li] + w * (v[ri] - v[li])
    out = np.where(ok, interp, np.nan)
    out = np.where(exact_left, v[li], out)
    return np.where(exact_right, v[ri], out)
