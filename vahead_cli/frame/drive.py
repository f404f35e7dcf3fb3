"""The canonical DriveFrame: one DataFrame on one clock, SI units, plus metadata."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt
import pandas as pd

from vahead_cli.arrays import FloatArray
from vahead_cli.errors import FrameValidationError, MissingSignalError
from vahead_cli.frame.schema import (
    COLUMN_BY_NAME,
    GRADE_COLUMNS,
    REQUIRED,
    STRING_COLUMNS,
    VALIDATE_COLUMNS,
)


@dataclass(frozen=True, kw_only=True)
class Signal:
    """One canonical signal as a reader yields it, before alignment.

    Parameters
    ----------
    name
        Canonical column name (``ego_speed_mps``, ...).
    t_s
        Sample times [s] from the log start (float64, one per value).
    values
        Sample values in the column's SI unit; float64, or object (str) for ids/classes.
    align
        Rule onto the common clock: ``"linear"``, ``"hold"`` or ``"nearest"``.
    tolerance_s
        Largest gap [s] across which a value is carried; beyond it the aligned value is NaN.
    source
        Where it came from, for messages (``"/radar/target: range_m"``, ``"column radar_dist"``).
    """

    name: str
    t_s: FloatArray
    values: npt.NDArray[np.float64] | npt.NDArray[np.object_]
    align: str
    tolerance_s: float
    source: str


@dataclass(frozen=True, kw_only=True)
class FrameMeta:
    """Where a DriveFrame came from."""

    #: Input file(s), as given.
    source: tuple[str, ...] = ()
    #: Absolute time of t_s = 0 [ns since the Unix epoch], when the log has one.
    start_time_ns: int | None = None
    #: The signal map used: a file path or ``"builtin"``.
    signal_map: str = "builtin"
    #: Input format name (``"mcap"``, ``"ros1"``, ``"csv"``, ...).
    format: str = ""
    #: Messages that could not be decoded and were skipped.
    undecodable_messages: int = 0
    #: Plain warnings found while reading (shown in the report).
    warnings: tuple[str, ...] = ()
    #: Canonical signal -> where it came from.
    signal_sources: Mapping[str, str] = field(default_factory=dict)


@dataclass(frozen=True, kw_only=True)
class DriveFrame:
    """A drive on one clock: index ``t_s`` [s] and the canonical columns (see ``schema``)."""

    data: pd.DataFrame
    meta: FrameMeta = field(default_factory=FrameMeta)

    @property
    def t_s(self) -> FloatArray:
        """Sample times [s]."""
        return np.asarray(self.data.index, dtype=np.float64)

    def column(self, name: str) -> FloatArray:
        """A float column as an array [its unit]; all-NaN if absent."""
        if name in self.data:
            return np.asarray(self.data[name], dtype=np.float64)
        return np.full(len(self.data), np.nan)

    def has(self, name: str) -> bool:
        """True when the column exists and holds at least one value."""
        return name in self.data and bool(self.data[name].notna().any())

    def validate(self, *, require_truth: bool = False) -> DriveFrame:
        """Check the schema and return self; raise :class:`FrameValidationError` if broken.

        Checks: the time index is float seconds, strictly increasing and without duplicates;
        the required columns exist and hold values (one of the two grade columns suffices);
        no value is infinite (NaN is "no sample", ±inf no number at all: :func:`check_finite`);
        values lie in plausible physical ranges, which catches unit mistakes such as km/h in
        an m/s column or a grade given as a fraction.
        """
        where = ", ".join(self.meta.source) or "drive frame"
        data = self.data
        if len(data) == 0:
            raise MissingSignalError(f"{where}: no samples")
        t = np.asarray(data.index, dtype=np.float64)
        if not np.all(np.isfinite(t)):
            raise FrameValidationError(f"{where}: time stamps contain NaN or infinity")
        steps = np.diff(t)
        if np.any(steps == 0):
            i = int(np.argmax(steps == 0))
            raise FrameValidationError(f"{where}: duplicated time stamp t = {t[i]:.6f} s")
        if np.any(steps < 0):
            i = int(np.argmax(steps < 0))
            raise FrameValidationError(
                f"{where}: time stamps not increasing at t = {t[i]:.6f} s -> {t[i + 1]:.6f} s"
            )
        needed = list(REQUIRED) + (list(VALIDATE_COLUMNS) if require_truth else [])
        missing = [c for c in needed if not self.has(c)]
        if not any(self.has(c) for c in GRADE_COLUMNS):
            missing.append(" or ".join(GRADE_COLUMNS))
        if missing:
            present = ", ".join(c for c in data.columns if self.has(c)) or "none"
            raise MissingSignalError(
                f"{where}: required signal(s) missing: {', '.join(missing)} (present: {present})"
            )
        for name in data.columns:
            col = COLUMN_BY_NAME.get(str(name))
            if col is None or name in STRING_COLUMNS:
                continue
            values = np.asarray(data[name], dtype=np.float64)
            check_finite(values, f"{where}: {name}", col.unit)
            finite = values[np.isfinite(values)]
            if col.plausible is None or finite.size == 0:
                continue
            lo, hi = col.plausible
            # 0.1 % / 99.9 % quantiles: a few wild samples are sensor noise, not a unit error.
            q_lo, q_hi = np.quantile(finite, [0.001, 0.999])
            if q_lo < lo or q_hi > hi:
                hint = _unit_hint(str(name), float(q_lo), float(q_hi))
                raise FrameValidationError(
                    f"{where}: {name} spans {q_lo:.4g}..{q_hi:.4g} {col.unit}, outside the "
                    f"plausible {lo:g}..{hi:g} {col.unit}{hint}"
                )
        return self


def check_finite(values: FloatArray, label: str, unit: str) -> None:
    """Raise :class:`FrameValidationError` when a signal's values hold ±inf.

    NaN is "no sample" and passes; an infinite value is no measurement (a division by zero
    or an overflow upstream) and would turn every number derived from it into inf or NaN.

    Parameters
    ----------
    values
        The values [``unit``].
    label
        Names the file and the signal (``"drive.csv: ego_speed_mps"``), for the message.
    unit
        The signal's unit, for the message.
    """
    infinite = np.isinf(values)
    if np.any(infinite):
        raise FrameValidationError(
            f"{label}: {int(infinite.sum())} of {values.size} samples are infinite (±inf); "
            f"expected finite values [{unit}] (an empty cell or NaN = no sample)"
        )


def _unit_hint(name: str, lo: float, hi: float) -> str:
    if name.endswith("_mps") and hi < 45.0 * 3.6 + 1:
        return " — looks like km/h; set scale = 0.277778 in the signal map"
    if name.endswith("_pct") and max(abs(lo), abs(hi)) > 20:
        return " — check the unit (percent expected, positive uphill)"
    return ""


def grade_looks_like_fraction(grade_pct: FloatArray) -> bool:
    """True when a grade column [%] looks like a fraction (all within ±0.15 yet varying).

    A real highway in percent spans whole percents; a fraction spans hundredths. Used to warn,
    not to fail: a genuinely flat road is possible.
    """
    finite = grade_pct[np.isfinite(grade_pct)]
    if finite.size < 100:
        return False
    return bool(np.max(np.abs(finite)) < 0.15 and np.std(finite) > 0.005)
