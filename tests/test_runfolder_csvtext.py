"""The numpy CSV writer against pandas' ``to_csv(index=False, float_format="%.10g")``."""

from __future__ import annotations

import io
import math

import numpy as np
import pandas as pd
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from vahead_cli.runfolder import csvtext


def _written(frame: pd.DataFrame) -> tuple[str, dict[str, np.ndarray]]:
    buffer = io.BytesIO()
    floats = csvtext.write_csv(buffer, frame)
    return buffer.getvalue().decode("utf-8"), floats


def _pandas(frame: pd.DataFrame) -> str:
    return frame.to_csv(index=False, float_format="%.10g")


EDGES = [
    0.0,
    -0.0,
    math.inf,
    -math.inf,
    math.nan,
    5e-324,  # smallest subnormal
    2.2250738585072014e-308,
    1.7976931348623157e308,
    1e-4,
    9.99999999995e-5,  # rounds up to the fixed-notation boundary
    0.000099999999994,
    1e10,
    9999999999.5,  # ties to even at the last digit: 1e10
    9999999998.5,
    9999999999.4,
    1234567890.5,
    0.5,
    1.5,
    2.5,
    1e22,
    1e23,
    123456789012345.0,
    -1e-5,
    1e-300,
    1e300,
    1e100,
    1e-100,
    36000.05,
    0.1 + 0.2,
]


def _random_values(seed: int, n: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.concatenate(
        [
            rng.normal(size=n) * 10.0 ** rng.integers(-30, 30, n),
            rng.integers(-(10**6), 10**6, n) / 10.0 ** rng.integers(0, 8, n),
            np.round(rng.normal(size=n) * 100.0, 3),
            rng.integers(0, 2**63, n, dtype=np.int64).view(np.float64),  # any bit pattern
            np.array(EDGES),
        ]
    )


def test_floats_are_written_as_printf_writes_them() -> None:
    values = _random_values(seed=3, n=20_000)
    with np.errstate(over="ignore", invalid="ignore"):  # float32 of huge values: inf
        single = values[::-1].astype(np.float32)
    frame = pd.DataFrame({"a": values, "b": single})
    text, _ = _written(frame)
    assert text == _pandas(frame)


@settings(max_examples=300, deadline=None)
@given(st.lists(st.floats(allow_nan=True, allow_infinity=True), min_size=1, max_size=40))
@example([1e-4, 9.99999999995e-5, 0.5, 1.5, 9999999999.5, -0.0, 5e-324])
def test_any_float_is_written_as_printf_writes_it(values: list[float]) -> None:
    frame = pd.DataFrame({"x": values, "n": range(len(values))})
    text, floats = _written(frame)
    assert text == _pandas(frame)
    expected = [float("%.10g" % v) for v in values]  # noqa: UP031 (printf, as pandas)
    np.testing.assert_array_equal(floats["x"], expected)
    assert list(np.signbit(floats["x"])) == [math.copysign(1.0, v) < 0 for v in expected]


def test_decimals_are_the_digits_of_printf_e() -> None:
    values = _random_values(seed=5, n=5_000)
    finite = values[np.isfinite(values) & (values != 0)]
    d = csvtext.decimals(finite)
    for v, digits, exponent in zip(finite, d.digits, d.exponent, strict=True):
        text = "%.9e" % abs(v)  # noqa: UP031 (printf)
        assert (int(digits), int(exponent)) == (int(text[0] + text[2:11]), int(text[12:]))


def test_floats_as_written_read_back_as_pandas_reads_the_file() -> None:
    values = _random_values(seed=7, n=20_000)
    frame = pd.DataFrame({"x": values, "y": 1.0})
    text, floats = _written(frame)
    back = pd.read_csv(io.StringIO(text))["x"].to_numpy()
    np.testing.assert_array_equal(floats["x"], back)
    np.testing.assert_array_equal(csvtext.as_written(values), back)
    assert np.array_equal(np.signbit(floats["x"]), np.signbit(back))


def test_text_integer_and_flag_columns() -> None:
    texts = ["17", "", None, "a,b", 'say "hi"', "line\nbreak", "cr\rhere", " pad ", "Å", np.nan]
    n = len(texts)
    frame = pd.DataFrame(
        {
            "id": pd.Series(texts, dtype=object),
            "str": pd.Series([t if isinstance(t, str) else None for t in texts], dtype="str"),
            "i8": np.arange(n, dtype=np.int8) - 3,
            "i64": np.arange(n, dtype=np.int64) * 10**15,
            "u16": np.arange(n, dtype=np.uint16),
            "flag": np.arange(n) % 2 == 0,
            "weird, name": np.linspace(0.0, 1.0, n),
        }
    )
    text, floats = _written(frame)
    assert text == _pandas(frame)
    assert list(floats) == ["weird, name"]


@pytest.mark.parametrize(
    "frame",
    [
        pd.DataFrame({"only": [1.5, np.nan]}),  # one column: an empty row is written as ""
        pd.DataFrame({"c": pd.Categorical(["a", "b"]), "x": [1.0, 2.0]}),
        pd.DataFrame({"when": pd.to_datetime(["2024-01-01", "2024-01-02"]), "x": [1.0, 2.0]}),
        pd.DataFrame({"mixed": [1, "a"], "x": [1.0, 2.0]}),
        pd.DataFrame({"n": pd.array([1, None], dtype="Int64"), "x": [0.25, 1e-7]}),
        pd.DataFrame({0: [1.0], 1: [2.0]}),
        pd.DataFrame([[1.0, 2.0]], columns=["x", "x"]),
        pd.DataFrame({"x": [], "y": []}),
    ],
)
def test_other_tables_are_left_to_pandas_or_written_alike(frame: pd.DataFrame) -> None:
    text, floats = _written(frame)
    assert text == _pandas(frame)
    if frame.columns.is_unique:
        for j, name in enumerate(frame.columns):
            column = frame.iloc[:, j]
            if column.dtype.kind == "f":
                written = csvtext.as_written(column.to_numpy())
                np.testing.assert_array_equal(floats[str(name)], written)


def test_long_tables_are_written_in_blocks_alike(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(csvtext, "BLOCK_BYTES", 1000)  # a few rows per block
    rng = np.random.default_rng(11)
    n = 2_000
    frame = pd.DataFrame(
        {
            "t_s": np.arange(n) * 0.05,
            "id": np.where(rng.random(n) < 0.5, "7", ""),
            "v": np.where(rng.random(n) < 0.3, np.nan, rng.normal(size=n)),
        }
    )
    text, _ = _written(frame)
    assert text == _pandas(frame)
