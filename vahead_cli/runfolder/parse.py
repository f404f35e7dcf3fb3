"""Checked values of vahead's JSON documents: numbers, objects, lists and flags.

Each parser names the value (``where``) in its one-line error; the error class is the one of
the file being read (:class:`~vahead_cli.errors.ResultsError` unless given).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from vahead_cli.errors import ResultsError, VaheadError

ErrorClass = type[VaheadError]


def parse_number(value: Any, where: str, error: ErrorClass = ResultsError) -> float | None:
    """A JSON number or null as a float, or ``None``; non-finite values are ``None``.

    Parameters
    ----------
    value
        The decoded JSON value.
    where
        Names the value in the error message (``"results.json: targets[0].mass_kg"``).
    error
        The error class to raise.

    Raises
    ------
    VaheadError
        (``error``) The value is neither a number nor null (booleans and strings are refused).
    """
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise error(f"{where} is {value!r}, expected a number or null")
    number = float(value)
    return number if math.isfinite(number) else None


def parse_positive(value: Any, where: str, error: ErrorClass = ResultsError) -> float | None:
    """As :func:`parse_number`, for a physically positive quantity (a mass, a truth's C_d).

    Raises
    ------
    VaheadError
        (``error``) Not a number or null, or zero or negative: a broken file, against which
        an error percentage would be a made-up number.
    """
    number = parse_number(value, where, error)
    if number is not None and number <= 0:
        raise error(f"{where} is {value!r}, expected a positive number or null")
    return number


def required_number(value: Any, where: str, error: ErrorClass = ResultsError) -> float:
    """A finite JSON number (null refused)."""
    number = parse_number(value, where, error)
    if number is None:
        raise error(f"{where} is {value!r}, expected a finite number")
    return number


def required_positive(value: Any, where: str, error: ErrorClass = ResultsError) -> float:
    """A finite JSON number > 0 (null refused)."""
    number = parse_number(value, where, error)
    if number is None or number <= 0:
        raise error(f"{where} is {value!r}, expected a positive number")
    return number


def time_or_nan(value: Any, where: str) -> float:
    """A segment bound [s]; null (a target without samples) becomes NaN: no sample lies in it."""
    number = parse_number(value, where)
    return math.nan if number is None else number


def parse_bool(value: Any, where: str, default: bool) -> bool:
    """A JSON flag; absent (None) gives ``default``."""
    if value is None:
        return default
    if not isinstance(value, bool):
        raise ResultsError(f"{where} is {value!r}, expected true or false")
    return value


def text_or_none(value: Any) -> str | None:
    """A text value as str (a number id as its text); null stays ``None``."""
    return None if value is None else str(value)


def as_object(value: Any, where: str, error: ErrorClass = ResultsError) -> Mapping[str, Any]:
    """A JSON object."""
    if not isinstance(value, Mapping):
        raise error(f"{where} is {type(value).__name__}, expected an object")
    return value


def section(
    doc: Mapping[str, Any], key: str, where: str, error: ErrorClass = ResultsError
) -> Mapping[str, Any]:
    """``doc[key]`` as an object; absent or null gives an empty one."""
    value = doc.get(key)
    return {} if value is None else as_object(value, f"{where}.{key}", error)


def as_list(value: Any, where: str) -> list[Any]:
    """A JSON list; null gives an empty one."""
    if value is None:
        return []
    if not isinstance(value, list):
        raise ResultsError(f"{where} is {type(value).__name__}, expected a list")
    return value


def finite_or_none(x: object) -> float | None:
    """A finite float, or None for NaN/inf/None (JSON null)."""
    if x is None:
        return None
    try:
        f = float(x)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return None
    return f if math.isfinite(f) else None
