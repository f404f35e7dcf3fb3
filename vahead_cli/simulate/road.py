"""Road profiles: grade [%] and elevation [m] vs. distance along the road [m].

A profile is built from constant-grade segments smoothed into vertical curves. Beyond its
end it continues mirrored (read backwards with the same sign), so any drive length fits and
grade and elevation stay continuous. Named profiles:

``thesis``
    ~75 km of hilly highway resembling the thesis's test route Södertälje–Nyköping
    (figure 6.2: grades within ±6 %, a new hill every kilometre or so). Synthetic: the real
    elevation data are not public.
``short``
    ~6 km with one climb, one descent and a second smaller hill, for tests and samples.
``flat``
    A level road.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Final

import numpy as np

from vahead_cli.arrays import FloatArray

#: Grid spacing of every profile [m].
SPACING_M: Final = 1.0
#: Length of the box filters that round grade changes into vertical curves [m]; two passes
#: give a 6 % grade change a crest radius of ~8 km, as on Swedish motorways (≥ 6–10 km).
SMOOTHING_M: Final = 250.0


@dataclass(frozen=True, kw_only=True)
class RouteSpec:
    """Which road to drive: a named profile, a generated one, or explicit segments.

    Parameters
    ----------
    name
        A named profile (``thesis``, ``short``, ``flat``); ``None`` = generate or use
        ``segments``.
    length_m
        Length of a generated profile [m] (it repeats mirrored beyond).
    hilliness_pct
        Standard deviation of the generated segment grades [%].
    seed
        Seed of the generated profile (independent of the drive's noise seed).
    max_grade_pct
        Largest absolute grade of a generated profile [%].
    segments
        Explicit ``(length_m, grade_pct)`` pieces, smoothed like the others.
    """

    name: str | None = "thesis"
    length_m: float = 40000.0
    hilliness_pct: float = 2.0
    seed: int = 1
    max_grade_pct: float = 6.0
    segments: tuple[tuple[float, float], ...] | None = None

    def problems(self) -> list[str]:
        """Invalid values, as ``"key = value (expected ...)"`` lines."""
        out: list[str] = []
        if self.name is not None and self.name not in NAMED_ROUTES:
            out.append(f"name = {self.name!r} (expected one of {sorted(NAMED_ROUTES)})")
        if not (math.isfinite(self.length_m) and 1000.0 <= self.length_m <= 1e6):
            out.append(f"length_m = {self.length_m!r} (expected 1000 to 1e6)")
        if not (math.isfinite(self.hilliness_pct) and 0.0 <= self.hilliness_pct <= 10.0):
            out.append(f"hilliness_pct = {self.hilliness_pct!r} (expected 0 to 10)")
        if not (math.isfinite(self.max_grade_pct) and 0.0 <= self.max_grade_pct <= 15.0):
            out.append(f"max_grade_pct = {self.max_grade_pct!r} (expected 0 to 15)")
        if self.segments is not None:
            if not self.segments:
                out.append("segments = [] (expected at least one [length_m, grade_pct])")
            for i, (length, grade) in enumerate(self.segments):
                if not (math.isfinite(length) and length > 0):
                    out.append(f"segments[{i}] length_m = {length!r} (expected > 0)")
                if not (math.isfinite(grade) and abs(grade) <= 15.0):
                    out.append(f"segments[{i}] grade_pct = {grade!r} (expected within ±15)")
        return out


@dataclass(frozen=True, kw_only=True)
class RoadProfile:
    """Grade and elevation on a regular distance grid.

    Parameters
    ----------
    name
        What it is, for messages and the truth file.
    grade_pct
        Grade at ``x = i·SPACING_M`` [%], positive uphill.
    elevation_m
        Elevation at the same points [m], ``elevation_m[0] = 0``.
    """

    name: str
    grade_pct: FloatArray
    elevation_m: FloatArray

    @property
    def length_m(self) -> float:
        """Length covered by the grid [m]."""
        return (len(self.grade_pct) - 1) * SPACING_M

    def grade_at(self, x_m: FloatArray) -> FloatArray:
        """Point grade [%] at positions ``x_m`` [m] (linear interpolation)."""
        return np.interp(x_m, self._x(), self.grade_pct)

    def elevation_at(self, x_m: FloatArray) -> FloatArray:
        """Elevation [m] at positions ``x_m`` [m] (linear interpolation)."""
        return np.interp(x_m, self._x(), self.elevation_m)

    def mean_sine(self, x_front_m: FloatArray, length_m: float) -> FloatArray:
        """Sine of the mean slope under a vehicle of ``length_m`` [m] with its front at x [-].

        With the mass spread along the vehicle, the grade force is m g (h(x) − h(x − L))/L.
        """
        x = np.asarray(x_front_m, dtype=np.float64)
        return (self.elevation_at(x) - self.elevation_at(x - length_m)) / length_m

    def _x(self) -> FloatArray:
        return np.arange(len(self.grade_pct), dtype=np.float64) * SPACING_M

    def extended(self, length_m: float) -> RoadProfile:
        """The same road continued mirrored until it covers ``length_m`` [m]."""
        grade = self.grade_pct
        if self.length_m >= length_m:
            return self
        pieces = [grade]
        total = len(grade)
        forward = False
        while (total - 1) * SPACING_M < length_m:
            piece = grade[1:] if forward else grade[::-1][1:]
            pieces.append(piece)
            total += len(piece)
            forward = not forward
        return profile_from_grade(self.name, np.concatenate(pieces))


def profile_from_grade(name: str, grade_pct: FloatArray) -> RoadProfile:
    """Build a profile from grades [%] on the grid, integrating the elevation [m]."""
    grade = np.asarray(grade_pct, dtype=np.float64)
    mid = 0.5 * (grade[1:] + grade[:-1]) / 100.0
    rise = SPACING_M * np.sin(np.arctan(mid))
    elevation = np.concatenate([[0.0], np.cumsum(rise)])
    return RoadProfile(name=name, grade_pct=grade, elevation_m=elevation)


def profile_from_segments(name: str, segments: Sequence[tuple[float, float]]) -> RoadProfile:
    """Smooth constant-grade ``(length_m, grade_pct)`` segments into a profile."""
    lengths = np.array([s[0] for s in segments], dtype=np.float64)
    grades = np.array([s[1] for s in segments], dtype=np.float64)
    n = round(float(lengths.sum()) / SPACING_M) + 1
    x = np.arange(n, dtype=np.float64) * SPACING_M
    edges = np.cumsum(lengths)
    index = np.minimum(np.searchsorted(edges, x, side="right"), len(grades) - 1)
    return profile_from_grade(name, _smooth(grades[index]))


def _smooth(grade_pct: FloatArray) -> FloatArray:
    width = round(SMOOTHING_M / SPACING_M) | 1
    kernel = np.full(width, 1.0 / width)
    out = grade_pct
    for _ in range(2):
        padded = np.pad(out, width // 2, mode="edge")
        out = np.convolve(padded, kernel, mode="valid")
    return np.asarray(out, dtype=np.float64)


def generated_profile(
    name: str,
    *,
    length_m: float,
    hilliness_pct: float,
    seed: int,
    max_grade_pct: float,
    mean_segment_m: float = 900.0,
) -> RoadProfile:
    """A random hilly road: segments of 0.3–1.7 × ``mean_segment_m`` [m] with normal grades.

    A quarter of the segments are near-flat; the elevation is pulled back towards zero
    (−1 % per 50 m of elevation) so the road neither climbs nor falls without end.
    """
    rng = np.random.default_rng([seed, 0x524F4144])
    segments: list[tuple[float, float]] = []
    distance_m, elevation_m = 0.0, 0.0
    while distance_m < length_m:
        seg_m = float(rng.uniform(0.3, 1.7)) * mean_segment_m
        if rng.uniform() < 0.25:
            grade = float(rng.normal(0.0, 0.3))
        else:
            grade = float(rng.normal(0.0, hilliness_pct)) - 0.02 * elevation_m
        grade = max(-max_grade_pct, min(max_grade_pct, grade))
        segments.append((seg_m, grade))
        distance_m += seg_m
        elevation_m += seg_m * grade / 100.0
    return profile_from_segments(name, segments)


def _thesis() -> RoadProfile:
    return generated_profile(
        "thesis", length_m=75000.0, hilliness_pct=2.8, seed=2011, max_grade_pct=6.0
    )


def _short() -> RoadProfile:
    segments = (
        (500.0, 0.0),
        (1200.0, 3.5),
        (300.0, 0.5),
        (1200.0, -3.0),
        (500.0, 0.0),
        (900.0, 2.5),
        (700.0, -2.0),
        (700.0, 0.0),
    )
    return profile_from_segments("short", segments)


def _flat() -> RoadProfile:
    return profile_from_grade("flat", np.zeros(10001))


NAMED_ROUTES: Final[dict[str, Callable[[], RoadProfile]]] = {
    "thesis": _thesis,
    "short": _short,
    "flat": _flat,
}


def build_route(spec: RouteSpec) -> RoadProfile:
    """The profile a :class:`RouteSpec` describes."""
    if spec.segments is not None:
        return profile_from_segments("segments", spec.segments)
    if spec.name is not None:
        return NAMED_ROUTES[spec.name]()
    return generated_profile(
        f"generated(length_m={spec.length_m:g}, hilliness_pct={spec.hilliness_pct:g}, "
        f"seed={spec.seed})",
        length_m=spec.length_m,
        hilliness_pct=spec.hilliness_pct,
        seed=spec.seed,
        max_grade_pct=spec.max_grade_pct,
    )
