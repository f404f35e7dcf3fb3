"""From a DriveFrame to the tracks of the vehicles being estimated.

A *track* is one target segment: the samples between two changes of the radar track id, with
the target's speed, acceleration and road grade. Every new id is a new target and a full reset
of the estimators (DESIGN.md; thesis section 6.2). For ``vahead validate`` the own vehicle is
one track over the whole drive.

Choices the thesis leaves open, with their reasons, are in :class:`NormaliseSettings` and in
``docs/method.md``.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass

import numpy as np
import pandas as pd
from scipy.signal import savgol_filter

from vahead_cli.arrays import BoolArray, FloatArray
from vahead_cli.frame.drive import DriveFrame
from vahead_cli.frame.schema import HEAVY_CLASSES


@dataclass(frozen=True, kw_only=True)
class NormaliseSettings:
    """How target speed, acceleration, grade and segments are derived.

    Attributes
    ----------
    smoothing_window_s
        Length [s] of the centred Savitzky–Golay window that smooths the target speed and
        differentiates it to the acceleration: 4 s. Radar range rate has σ ≈ 0.1 m/s at 20 Hz
        (Delphi ESR class); a quadratic fit over 4 s (81 samples) gives an acceleration noise
        of σ ≈ 0.1·√(12/(81·(81²−1)))/0.05 ≈ 0.01 m/s², so F_nom = m_nom·(a + …) carries
        ≈ 300 N of noise — below the full-power detector's 5 % tolerance — and κ ≈ 2e-5 per
        sample. Coasting and full-power situations last 10 s and more, so ±2 s of smoothing
        at their edges costs little; offline the centred (zero-phase) window has no lag.
    smoothing_polyorder
        Polynomial order of that fit; 2 keeps the derivative unbiased on a curved speed trace.
    dropout_max_s
        Longest gap [s] of missing radar data (range NaN, or id missing) under the same
        track id that pauses the filters instead of starting a new target. Radar dropouts
        of a tracked vehicle last up to a few seconds; a longer loss means the track is gone.
    min_class_share
        Share of a segment's classified samples the most frequent camera class must reach to
        decide the segment's class; below it the class is "unknown". Camera misclassification
        comes in short bursts (< 1 s), so a real truck keeps well above one half.
    """

    smoothing_window_s: float = 4.0
    smoothing_polyorder: int = 2
    dropout_max_s: float = 5.0
    min_class_share: float = 0.5


@dataclass(frozen=True, kw_only=True)
class Track:
    """One vehicle being estimated over one segment (samples ``start`` to ``stop`` − 1).

    Arrays are over the segment's samples; ``valid`` marks samples where speed, acceleration
    and grade exist (elsewhere the filters pause).
    """

    target_id: str
    vehicle_class: str
    #: Whether this segment is estimated: heavy (truck/bus) or of unknown class.
    estimated: bool
    start: int
    stop: int
    t_s: FloatArray
    speed_mps: FloatArray
    accel_mps2: FloatArray
    grade_pct: FloatArray
    valid: BoolArray
    #: Speed through the air [m/s] for the air term (ground speed + head wind), where an
    #: observer of the wind gives it; None = the ground speed (no wind).
    air_speed_mps: FloatArray | None = None

    @property
    def n(self) -> int:
        """Number of samples."""
        return self.stop - self.start

    @property
    def sample_time_s(self) -> float:
        """The clock step [s] (median of the time differences)."""
        if self.t_s.size < 2:
            return float("nan")
        return float(np.median(np.diff(self.t_s)))


# --------------------------------------------------------------------------- derived signals


def ego_distance_m(frame: DriveFrame) -> FloatArray:
    """Own travelled distance [m]: ``ego_distance_m`` if logged, else ∫ speed dt (trapezoid).

    NaN speeds count as the last known speed (a short CAN gap should not stop the odometer).
    """
    if frame.has("ego_distance_m"):
        return frame.column("ego_distance_m")
    t = frame.t_s
    v = pd.Series(frame.column("ego_speed_mps")).ffill().bfill().to_numpy(dtype=np.float64)
    v = np.nan_to_num(np.clip(v, 0.0, None))
    d = np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * np.diff(t))])
    return d


def smooth_and_differentiate(
    t_s: FloatArray, x: FloatArray, settings: NormaliseSettings
) -> tuple[FloatArray, FloatArray]:
    """Savitzky–Golay smoothing and first derivative of ``x`` on a uniform clock.

    Each run of finite samples is filtered on its own (NaN gaps are not bridged); runs shorter
    than the window use the longest odd window that fits, and runs of fewer than
    ``polyorder + 2`` samples give NaN.

    Returns
    -------
    smooth, derivative
        Same shape as ``x``; the derivative is in units of x per second.
    """
    smooth = np.full_like(x, np.nan)
    deriv = np.full_like(x, np.nan)
    if x.size < 2:
        return smooth, deriv
    dt = float(np.median(np.diff(t_s)))
    window = max(round(settings.smoothing_window_s / dt) | 1, settings.smoothing_polyorder + 2)
    for lo, hi in _finite_runs(x):
        n = hi - lo
        w = min(window, n if n % 2 else n - 1)
        if w < settings.smoothing_polyorder + 2:
            continue
        seg = x[lo:hi]
        smooth[lo:hi] = savgol_filter(seg, w, settings.smoothing_polyorder, mode="interp")
        deriv[lo:hi] = savgol_filter(
            seg, w, settings.smoothing_polyorder, deriv=1, delta=dt, mode="interp"
        )
    return smooth, deriv


def _finite_runs(x: FloatArray) -> list[tuple[int, int]]:
    """[lo, hi) index pairs of the runs of finite values."""
    finite = np.isfinite(x).astype(np.int8)
    edges = np.diff(np.concatenate([[0], finite, [0]]))
    starts = np.flatnonzero(edges == 1)
    stops = np.flatnonzero(edges == -1)
    return list(zip(starts.tolist(), stops.tolist(), strict=True))


def target_grade_pct(frame: DriveFrame) -> FloatArray:
    """Road grade at the target [%].

    ``target_grade_pct`` when the log has it; otherwise the own vehicle's grade history looked
    up at the target's position ``ego_distance + range`` (the own vehicle passes that point
    later; DESIGN.md). NaN where the own vehicle never reaches that point within the log.
    """
    if frame.has("target_grade_pct"):
        return frame.column("target_grade_pct")
    d_ego = ego_distance_m(frame)
    grade = frame.column("road_grade_pct")
    known = np.isfinite(grade)
    d_known, g_known = d_ego[known], grade[known]
    # np.interp needs increasing abscissae: drop samples where the truck stood still.
    keep = np.concatenate([[True], np.diff(d_known) > 1e-6]) if d_known.size else known[:0]
    d_known, g_known = d_known[keep], g_known[keep]
    d_target = d_ego + frame.column("target_range_m")
    if d_known.size < 2:
        return np.full_like(d_target, np.nan)
    out = np.interp(d_target, d_known, g_known, left=np.nan, right=np.nan)
    return np.where(np.isfinite(d_target), out, np.nan)


# --------------------------------------------------------------------------- segments


def target_segments(frame: DriveFrame, settings: NormaliseSettings) -> list[tuple[str, int, int]]:
    """(track id, start, stop) of every target segment, in time order.

    A segment runs while the id stays the same. Samples without an id between two runs of the
    *same* id are a dropout and belong to the segment when the gap is at most
    ``dropout_max_s``; otherwise, and at every change of id, a new segment begins.
    """
    ids = _id_strings(frame)
    t = frame.t_s
    runs: list[tuple[str, int, int]] = []
    i, n = 0, len(ids)
    while i < n:
        if ids[i] is None:
            i += 1
            continue
        j = i
        while j < n and ids[j] == ids[i]:
            j += 1
        runs.append((str(ids[i]), i, j))
        i = j
    merged: list[tuple[str, int, int]] = []
    for tid, lo, hi in runs:
        if merged:
            ptid, plo, phi = merged[-1]
            if ptid == tid and t[lo] - t[phi - 1] <= settings.dropout_max_s:
                merged[-1] = (tid, plo, hi)
                continue
        merged.append((tid, lo, hi))
    return merged


def _id_strings(frame: DriveFrame) -> list[str | None]:
    if "target_id" not in frame.data:
        return [None] * len(frame.data)
    out: list[str | None] = []
    for v in frame.data["target_id"].tolist():
        if v is None or (isinstance(v, float) and np.isnan(v)):
            out.append(None)
            continue
        s = _format_id(v)
        out.append(s if s else None)
    return out


def _format_id(v: object) -> str:
    if isinstance(v, float) and v.is_integer():
        return str(int(v))
    return str(v).strip()


def segment_class(classes: list[object], settings: NormaliseSettings) -> str:
    """The class of a segment: its most frequent known camera class, by sample count.

    "unknown" and missing samples do not vote; a class needs ``min_class_share`` of the votes.
    Short misclassification bursts therefore neither cut nor disqualify a truck.
    """
    votes = Counter(
        str(c).strip().lower()
        for c in classes
        if isinstance(c, str) and c.strip() and c.strip().lower() != "unknown"
    )
    if not votes:
        return "unknown"
    cls, count = votes.most_common(1)[0]
    return cls if count >= settings.min_class_share * sum(votes.values()) else "unknown"


def is_estimated_class(vehicle_class: str) -> bool:
    """Heavy vehicles (truck, bus) are estimated, and so is a vehicle of unknown class."""
    return vehicle_class in HEAVY_CLASSES or vehicle_class == "unknown"


def target_tracks(frame: DriveFrame, settings: NormaliseSettings | None = None) -> list[Track]:
    """Every target segment of a drive as a :class:`Track` (thesis: target = vehicle ahead)."""
    settings = settings or NormaliseSettings()
    t = frame.t_s
    speed_raw = frame.column("ego_speed_mps") + frame.column("target_range_rate_mps")
    # Radar gives no range: treat the sample as missing (a dropout) whatever the range rate.
    speed_raw = np.where(np.isfinite(frame.column("target_range_m")), speed_raw, np.nan)
    grade = target_grade_pct(frame)
    classes = (
        frame.data["target_class"].tolist() if "target_class" in frame.data else [None] * len(t)
    )
    tracks: list[Track] = []
    for tid, lo, hi in target_segments(frame, settings):
        seg_t = t[lo:hi]
        speed, accel = smooth_and_differentiate(seg_t, speed_raw[lo:hi], settings)
        cls = segment_class(classes[lo:hi], settings)
        tracks.append(_make_track(tid, cls, lo, hi, seg_t, speed, accel, grade[lo:hi]))
    return tracks


def own_track(frame: DriveFrame, settings: NormaliseSettings | None = None) -> Track:
    """The own vehicle as one track over the whole drive (thesis 7.1, ``vahead validate``).

    Speed is the CAN speed smoothed like a target's; acceleration is ``ego_accel_mps2`` when
    logged, else the derivative of the speed; the grade is the map grade at the own position.
    """
    settings = settings or NormaliseSettings()
    t = frame.t_s
    speed, accel = smooth_and_differentiate(t, frame.column("ego_speed_mps"), settings)
    if frame.has("ego_accel_mps2"):
        accel = frame.column("ego_accel_mps2")
    grade = frame.column("road_grade_pct")
    if not np.any(np.isfinite(grade)):
        grade = frame.column("target_grade_pct")
    return _make_track("own", "truck", 0, len(t), t, speed, accel, grade)


def _make_track(
    tid: str,
    cls: str,
    lo: int,
    hi: int,
    t: FloatArray,
    speed: FloatArray,
    accel: FloatArray,
    grade: FloatArray,
) -> Track:
    valid = np.isfinite(speed) & np.isfinite(accel) & np.isfinite(grade) & (speed > 0.5)
    return Track(
        target_id=tid,
        vehicle_class=cls,
        estimated=is_estimated_class(cls),
        start=lo,
        stop=hi,
        t_s=t,
        speed_mps=speed,
        accel_mps2=accel,
        grade_pct=grade,
        valid=valid,
    )
