"""CSV text of a table, byte for byte what ``DataFrame.to_csv(index=False, float_format="%.10g")``
writes, made with numpy instead of one Python ``%`` per value.

estimates.csv of a 10 h drive holds 720 k rows of 19 columns; pandas formats each float with
``"%.10g" % value`` in Python (≈ 1 µs a value, 11 s for the file). Here a float column becomes
its decimal digits with array arithmetic: ten significant digits ``M`` and the decimal exponent
``X`` (value ≈ M·10^(X−9)), found by scaling with a power of ten and rounding. Where that
rounding could differ from the exact decimal one (the scaled value within 1e-3 of a half,
far above the ≈ 1e-5 error of the scaling), or the value is outside 1e-250…1e250, the digits
come from Python's own ``"%.9e"`` instead. The text then follows printf's ``%g`` rules:
fixed notation for −4 ≤ X < 10, else scientific, trailing zeros and a bare point dropped;
NaN is an empty field, infinities ``inf``/``-inf``.

Every field has fixed byte slots (sign, ``0.000`` prefix, ten digits each followed by a
point slot, ``inf``, exponent, separator) and a mask of the slots that are used; a block
of rows is written as the masked bytes of its row-major slot matrix, so no Python code runs
per value. Text columns are formatted once per distinct value with the :mod:`csv` module
(pandas' writer; same quoting). Columns of any other kind (dates, categories, objects that
are not text, extension integers) leave the whole table to pandas.

:func:`as_written` gives the floats a reader gets back from that text (the decimal rounded
to the nearest double, as pandas' parser reads ten digits), so a report drawn from memory
shows what one drawn from the file shows.
"""

from __future__ import annotations

import csv
import io
from dataclasses import dataclass
from typing import BinaryIO, Final

import numpy as np
import numpy.typing as npt
import pandas as pd

from vahead_cli.arrays import BoolArray, ByteArray, FloatArray, IntArray

#: Significant digits of estimates.csv (DESIGN.md: ``float_format="%.10g"``).
SIGNIFICANT_DIGITS: Final = 10
#: Scaled values closer than this to a half take Python's exact digits: the scaling by a
#: power of ten errs by < 1e-5 on values below 1e10 (a few double ulps), so rounding is sure
#: beyond it; ≈ 0.2 % of values take the slow path.
HALF_MARGIN: Final = 1e-3
#: Magnitudes [1] whose scaling power of ten stays a normal double (else Python's digits).
FAST_RANGE: Final = (1e-250, 1e250)
#: Bytes of one block of rows in flight (the slot matrix and its mask each): small enough to
#: stay in the CPU caches (8 MB blocks took 1.4x the time of 1 MB ones on the 10 h table).
BLOCK_BYTES: Final = 1 << 20

_POW10: Final = 10.0 ** np.arange(0, 309)
#: Powers of ten that are exact doubles (10^22 is the last).
_EXACT_POW: Final = 22
_ORD = {c: ord(c) for c in "0.-+einf,\n"}


def _digits5() -> tuple[ByteArray, IntArray]:
    """Each of 0…99999 as its five digits (zero-padded) with a point after each digit,
    ``"1.2.3.4.5."``, and its count of trailing zeros."""
    numbers = np.arange(100_000, dtype=np.int64)
    table = np.full((100_000, 10), ord("."), dtype=np.uint8)
    for j in range(5):
        table[:, 2 * j] = (numbers // 10 ** (4 - j)) % 10 + ord("0")
    zeros = np.zeros(100_000, dtype=np.int64)
    rest = numbers.copy()
    for _ in range(5):
        more = (rest % 10 == 0) & (zeros < 5)
        zeros += more
        rest = np.where(more, rest // 10, rest)
    zeros[0] = 5
    return table, zeros


_DIGITS5, _TRAILING5 = _digits5()


@dataclass(frozen=True, kw_only=True)
class Decimals:
    """Float values as printf ``%.10g`` rounds them: sign, digits and decimal exponent."""

    #: Sign bit (``-0.0`` is negative, as printf writes it).
    negative: BoolArray
    #: The ten significant digits as an integer in [1e9, 1e10); 0 for zero, NaN and inf.
    digits: IntArray
    #: Decimal exponent X: the value is ≈ digits·10^(X−9).
    exponent: IntArray
    nan: BoolArray
    inf: BoolArray


def decimals(values: npt.ArrayLike) -> Decimals:
    """The ``%.10g`` digits and exponent of every value.

    Parameters
    ----------
    values
        Floats (cast to float64, as printf formats a float32 too).

    Returns
    -------
    Decimals
        Exactly the digits ``"%.9e" % value`` shows, for every value.
    """
    v = np.asarray(values, dtype=np.float64).ravel()
    magnitude = np.abs(v)
    nan, inf = np.isnan(v), np.isinf(v)
    with np.errstate(invalid="ignore"):
        fast = (magnitude >= FAST_RANGE[0]) & (magnitude <= FAST_RANGE[1])
    # whole arrays, the others as 1.0 and overwritten after: no gathers, all SIMD passes
    a = np.where(fast, magnitude, 1.0)
    e = np.floor(np.log10(a)).astype(np.int64)
    k = 9 - e
    power = np.take(_POW10, np.abs(k))
    with np.errstate(over="ignore", under="ignore"):  # of the branch np.where drops
        scaled = np.where(k >= 0, a * power, a / power)
    rounded = np.rint(scaled)
    sure = fast & (np.abs(scaled - np.floor(scaled) - 0.5) > HALF_MARGIN)
    sure &= (rounded >= 1e9) & (rounded <= 1e10)
    carry = rounded == 1e10
    rounded[carry] = 1e9
    e += carry
    digits = np.where(sure, rounded, 0.0).astype(np.int64)
    exponent = np.where(sure, e, 0)
    slow = ~(sure | nan | inf | (magnitude == 0))
    for i in np.flatnonzero(slow).tolist():
        text = f"{magnitude[i]:.9e}"  # printf %.9e
        digits[i] = int(text[0] + text[2:11])
        exponent[i] = int(text[12:])
    return Decimals(negative=np.signbit(v), digits=digits, exponent=exponent, nan=nan, inf=inf)


def as_written(values: npt.ArrayLike) -> FloatArray:
    """The floats read back from the ``%.10g`` text of ``values`` (nearest doubles).

    Parameters
    ----------
    values
        Floats.

    Returns
    -------
    FloatArray
        Each value rounded to ten significant digits, as parsing its text gives it; NaN and
        ±inf unchanged.
    """
    return _values(decimals(values))


def _values(d: Decimals) -> FloatArray:
    """The doubles nearest to the decimals (what parsing their text gives)."""
    scale = 9 - d.exponent
    exact = np.abs(scale) <= _EXACT_POW
    m = d.digits.astype(np.float64)
    # digits < 2^53 and the power exact: one correctly rounded division or product.
    power = np.take(_POW10, np.minimum(np.abs(scale), _EXACT_POW))
    out = np.where(scale >= 0, m / power, m * power)
    for i in np.flatnonzero(~exact & (d.digits != 0)).tolist():
        out[i] = float(f"{d.digits[i]}e{-scale[i]}")
    out[d.inf] = np.inf
    out[d.nan] = np.nan
    result: FloatArray = np.where(d.negative & ~d.nan, -out, out)
    return result


# ----------------------------------------------------------------------------- fields

#: Float field slots: sign, "0.000", D0 . D1 . … D9 . (a point slot after each digit),
#: "inf", "e±hto"; then the separator.
_SIGN, _PREFIX, _BODY, _INF, _EXP = 0, 1, 6, 26, 29
FLOAT_WIDTH: Final = 35
#: Exponents [1] the exponent table covers (doubles reach 10^±324).
_EXP_LIMIT: Final = 400
#: Kinds of float text: fixed notation with X = −4…9, then these.
_SCI, _SCI3, _NAN, _INF_KIND = 14, 15, 16, 17


def _float_template() -> ByteArray:
    row = np.zeros(FLOAT_WIDTH - 1, dtype=np.uint8)
    row[_SIGN] = _ORD["-"]
    row[_PREFIX : _PREFIX + 5] = np.frombuffer(b"0.000", dtype=np.uint8)
    row[_INF : _INF + 3] = np.frombuffer(b"inf", dtype=np.uint8)
    row[_EXP] = _ORD["e"]
    return row


def _exponent_table() -> ByteArray:
    """``±hto`` of every exponent −400…400 (``h`` is unused below 100)."""
    x = np.arange(-_EXP_LIMIT, _EXP_LIMIT + 1)
    power = np.abs(x)
    table = np.empty((x.size, 4), dtype=np.uint8)
    table[:, 0] = np.where(x < 0, _ORD["-"], _ORD["+"])
    table[:, 1] = power // 100 + _ORD["0"]
    table[:, 2] = (power // 10) % 10 + _ORD["0"]
    table[:, 3] = power % 10 + _ORD["0"]
    return table


def _mask_table() -> BoolArray:
    """The slots used, per (kind, significant digits 0…10, negative): printf's %g layout."""
    table = np.zeros((18, 11, 2, FLOAT_WIDTH - 1), dtype=bool)
    for kind in range(18):
        for significant in range(11):
            for negative in (0, 1):
                row = table[kind, significant, negative]
                row[_SIGN] = bool(negative) and kind != _NAN
                if kind == _NAN:
                    continue
                if kind == _INF_KIND:
                    row[_INF : _INF + 3] = True
                    continue
                digits, point = significant, 0
                if kind < _SCI:
                    x = kind - 4
                    if x < 0:
                        row[_PREFIX : _PREFIX + 1 - x] = True
                    else:
                        digits = max(significant, x + 1)
                        point = x + 1 if significant > x + 1 else 0
                else:
                    point = 1 if significant > 1 else 0
                    row[_EXP : _EXP + 5] = True
                    row[_EXP + 2] = kind == _SCI3
                row[_BODY : _BODY + 2 * digits : 2] = True
                if point:
                    row[_BODY + 2 * point - 1] = True
    return table.reshape(-1, FLOAT_WIDTH - 1)


_FLOAT_TEMPLATE: Final = _float_template()
_EXPONENTS: Final = _exponent_table()
_MASKS: Final = _mask_table()


def _float_field(d: Decimals) -> tuple[ByteArray, BoolArray]:
    """One float column's slots (all but the separator) and the mask of those used."""
    x = d.exponent
    hi, lo = np.divmod(d.digits, 100_000)
    content = np.empty((x.size, FLOAT_WIDTH - 1), dtype=np.uint8)
    content[:] = _FLOAT_TEMPLATE
    # np.take, not fancy indexing: ten times faster for rows of a table.
    content[:, _BODY : _BODY + 10] = np.take(_DIGITS5, hi, axis=0)
    content[:, _BODY + 10 : _BODY + 20] = np.take(_DIGITS5, lo, axis=0)
    exponent_row = np.minimum(np.maximum(x, -_EXP_LIMIT), _EXP_LIMIT) + _EXP_LIMIT
    content[:, _EXP + 1 : _EXP + 5] = np.take(_EXPONENTS, exponent_row, axis=0)
    significant = 10 - np.where(lo == 0, 5 + np.take(_TRAILING5, hi), np.take(_TRAILING5, lo))
    significant[d.digits == 0] = 1
    kind = np.where((x >= -4) & (x < SIGNIFICANT_DIGITS), x + 4, _SCI)
    kind[np.abs(x) >= 100] = _SCI3
    kind[d.inf] = _INF_KIND
    kind[d.nan] = _NAN
    used: BoolArray = np.take(_MASKS, (kind * 11 + significant) * 2 + d.negative, axis=0)
    return content, used


def _csv_field(text: str) -> str:
    """``text`` as the csv module writes it in a row of several fields (quoting rules)."""
    buffer = io.StringIO()
    csv.writer(buffer, lineterminator="\n").writerow([text, ""])
    return buffer.getvalue()[:-2]


@dataclass(frozen=True, kw_only=True)
class _Lookup:
    """Fields from a table of distinct texts: row codes into it."""

    codes: npt.NDArray[np.intp]
    table: ByteArray
    lengths: npt.NDArray[np.int64]

    @classmethod
    def of(cls, codes: npt.NDArray[np.intp], texts: list[str]) -> _Lookup:
        encoded = [_csv_field(t).encode("utf-8") for t in texts]
        width = max((len(b) for b in encoded), default=0)
        table = np.zeros((len(encoded), max(width, 1)), dtype=np.uint8)
        for i, b in enumerate(encoded):
            table[i, : len(b)] = np.frombuffer(b, dtype=np.uint8)
        lengths = np.array([len(b) for b in encoded], dtype=np.int64)
        return cls(codes=codes, table=table[:, :width], lengths=lengths)

    @property
    def width(self) -> int:
        return int(self.table.shape[1])

    def write(self, rows: slice, content: ByteArray, used: BoolArray) -> None:
        codes = self.codes[rows]
        content[:] = np.take(self.table, codes, axis=0)
        used[:] = np.arange(self.width) < np.take(self.lengths, codes)[:, None]


def _text_lookup(column: pd.Series) -> _Lookup | None:
    """Text (str or missing) and integer/bool columns as a lookup; None = other values."""
    kind = column.dtype.kind
    if kind in "iub" and isinstance(column.dtype, np.dtype):
        codes, uniques = pd.factorize(column.to_numpy(), sort=False)
        return _Lookup.of(codes, [str(u) for u in uniques.tolist()])
    inferred = pd.api.types.infer_dtype(column, skipna=True)
    if inferred not in ("string", "empty") or kind not in "OUT":
        return None
    codes, uniques = pd.factorize(column.to_numpy(dtype=object), sort=False)
    if np.any(codes < 0):  # missing values: na_rep ""
        codes = np.where(codes < 0, len(uniques), codes)
    texts = [str(u) for u in uniques.tolist()] + [""]
    return _Lookup.of(codes.astype(np.intp), texts)


# ----------------------------------------------------------------------------- tables


@dataclass(frozen=True, kw_only=True)
class _Layout:
    """Where each column's slots sit in a row and how it is filled."""

    starts: list[int]
    floats: dict[int, FloatArray]
    lookups: dict[int, _Lookup]
    width: int


def _layout(frame: pd.DataFrame) -> _Layout | None:
    floats: dict[int, FloatArray] = {}
    lookups: dict[int, _Lookup] = {}
    starts, offset = [], 0
    for j in range(frame.shape[1]):
        column = frame.iloc[:, j]
        starts.append(offset)
        if column.dtype.kind == "f" and isinstance(column.dtype, np.dtype):
            floats[j] = column.to_numpy(dtype=np.float64)
            offset += FLOAT_WIDTH
            continue
        lookup = _text_lookup(column)
        if lookup is None:
            return None
        lookups[j] = lookup
        offset += lookup.width + 1
    return _Layout(starts=starts, floats=floats, lookups=lookups, width=offset)


def fast_path(frame: pd.DataFrame) -> bool:
    """True when :func:`write_csv` may format ``frame`` itself: string labels and more than
    one column (pandas writes a row of one empty field as ``""``), each label once."""
    labels = frame.columns
    return frame.shape[1] > 1 and labels.is_unique and all(isinstance(c, str) for c in labels)


def write_csv(handle: BinaryIO, frame: pd.DataFrame) -> dict[str, FloatArray]:
    """Write ``frame`` as UTF-8 CSV text, block by block, and return its floats as written.

    Parameters
    ----------
    handle
        A binary file open for writing.
    frame
        Any DataFrame; written without its index, floats as ``%.10g``, NaN as empty: the
        bytes of ``frame.to_csv(index=False, float_format="%.10g")``.

    Returns
    -------
    dict
        Float column name -> its values as the text reads back (:func:`as_written`).
    """
    layout = _layout(frame) if fast_path(frame) else None
    if layout is None:
        text = frame.to_csv(index=False, float_format=f"%.{SIGNIFICANT_DIGITS}g")
        handle.write(text.encode("utf-8"))
        return {
            str(frame.columns[j]): as_written(frame.iloc[:, j].to_numpy(dtype=np.float64))
            for j, dtype in enumerate(frame.dtypes)
            if isinstance(dtype, np.dtype) and dtype.kind == "f"
        }
    header = io.StringIO()
    csv.writer(header, lineterminator="\n").writerow(list(frame.columns))
    handle.write(header.getvalue().encode("utf-8"))
    written = {j: np.empty(len(frame)) for j in layout.floats}
    n = len(frame)
    rows = max(1, BLOCK_BYTES // max(layout.width, 1))
    for a in range(0, n, rows):
        handle.write(_block(layout, slice(a, min(n, a + rows)), written))
    return {str(frame.columns[j]): values for j, values in written.items()}


def _block(layout: _Layout, rows: slice, written: dict[int, FloatArray]) -> bytes:
    count = rows.stop - rows.start
    content = np.empty((count, layout.width), dtype=np.uint8)
    used = np.empty((count, layout.width), dtype=bool)
    ends = [*layout.starts[1:], layout.width]
    for j, (start, end) in enumerate(zip(layout.starts, ends, strict=True)):
        body = slice(start, end - 1)
        if j in layout.floats:
            d = decimals(layout.floats[j][rows])
            content[:, body], used[:, body] = _float_field(d)
            written[j][rows] = _values(d)
        else:
            layout.lookups[j].write(rows, content[:, body], used[:, body])
        content[:, end - 1] = _ORD["\n"] if end == layout.width else _ORD[","]
        used[:, end - 1] = True
    # np.compress of the flat arrays: 3x faster than boolean indexing of the matrix.
    text: bytes = np.compress(used.ravel(), content.ravel()).tobytes()
    return text
