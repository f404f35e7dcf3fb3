"""CSV drives: sparse layout, mapped columns, time column and scale, bad CSV files."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from _helpers import CORE_COLUMNS
from test_readers_logs import drive_samples, drive_table
from vahead_cli.errors import (
    FrameValidationError,
    InputFileError,
    MissingSignalError,
    SignalMapError,
)
from vahead_cli.readers import read_drive
from vahead_cli.readers.collect import FileInventory
from vahead_cli.readers.csv import CsvSignal, read_csv
from vahead_cli.readers.signalmap import load_signal_map


@pytest.fixture(scope="module")
def table() -> pd.DataFrame:
    return drive_table(drive_samples(6.0))


@pytest.fixture(scope="module")
def canonical(table: pd.DataFrame, tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("csv") / "drive.csv"
    table.to_csv(path, index=False)
    return path


def test_sparse_layout_each_column_samples_its_own_rows(
    table: pd.DataFrame, canonical: Path
) -> None:
    frame = read_drive([canonical])
    # the radar column is filled on 1 row in ~4: its samples are its own rows only
    radar = table[["t_s", "target_range_m"]].dropna()
    assert len(radar) < 0.3 * len(table)
    at = frame.data["target_range_m"]
    for t_s, value in radar.itertuples(index=False):
        tick = round(t_s * 20) / 20
        if tick in at.index and abs(tick - t_s) < 1e-9:
            assert at.loc[tick] == pytest.approx(value)
    # between radar samples the value is interpolated, not NaN
    assert at.notna().all()
    assert frame.meta.format == "csv" and frame.meta.start_time_ns is None


MAPPED = """
[signals.ego_speed_mps]
column = "speed_kmh"
scale = 0.2777777777777778
[signals.target_id]
column = "track"
[signals.target_range_m]
column = "dist"
[signals.target_range_rate_mps]
column = "vrel"
[signals.road_grade_pct]
column = "slope"
scale = 100.0
[csv]
time_column = "time_ms"
time_scale = 1e-3
"""


def test_mapped_columns_time_column_and_scale(
    table: pd.DataFrame, canonical: Path, tmp_path: Path
) -> None:
    custom = pd.DataFrame(
        {
            "time_ms": table["t_s"] * 1000.0,
            "speed_kmh": table["ego_speed_mps"] * 3.6,
            "track": table["target_id"],
            "dist": table["target_range_m"],
            "vrel": table["target_range_rate_mps"],
            "slope": table["road_grade_pct"] / 100.0,
            "unused": 1.0,
        }
    )
    path = tmp_path / "custom.csv"
    custom.to_csv(path, index=False, sep=";")
    smap = tmp_path / "m.toml"
    smap.write_text(MAPPED)
    frame = read_drive([path], signal_map=smap)
    ref = read_drive([canonical])
    for name in ("ego_speed_mps", "target_range_m", "road_grade_pct"):
        np.testing.assert_allclose(frame.column(name), ref.column(name), rtol=1e-9, atol=1e-9)
    assert (frame.data["target_id"] == ref.data["target_id"]).all()
    assert frame.meta.signal_sources["target_range_m"] == "column dist"
    assert list(frame.data.columns) == list(CORE_COLUMNS)


def test_missing_column_lists_the_columns(canonical: Path, tmp_path: Path) -> None:
    smap = tmp_path / "m.toml"
    smap.write_text('[signals.ego_speed_mps]\ncolumn = "speed"\n')
    with pytest.raises(SignalMapError) as err:
        read_drive([canonical], signal_map=smap)
    assert "column 'speed' (signal ego_speed_mps in" in str(err.value)
    assert "columns: ego_brake_active, " in str(err.value)
    smap.write_text('[signals.ego_speed_mps]\ntopic = "/v"\nfield = "x"\n')
    with pytest.raises(SignalMapError, match="names no CSV column"):
        read_drive([canonical], signal_map=smap)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("time,ego_speed_mps\n0,1\n", r"no time column 't_s' \(columns: time, ego_speed_mps\)"),
        (
            "t_s,ego_speed_mps\n0.0,1.0\n0.05,fast\n0.1,1.2\n",
            r"column 'ego_speed_mps', data row 2: 'fast' is not a number",
        ),
    ],
    ids=["no time column", "text in a number column names row and value"],
)
def test_a_broken_table_is_one_error_naming_what_is_wrong(
    text: str, message: str, tmp_path: Path
) -> None:
    path = tmp_path / "d.csv"
    path.write_text(text)
    with pytest.raises(InputFileError, match=message):
        read_drive([path])


def test_flags_as_true_false_and_bom(tmp_path: Path) -> None:
    rows = [
        "\ufefft_s,ego_speed_mps,target_id,target_range_m,target_range_rate_mps,road_grade_pct,ego_brake_active"
    ]
    for k in range(41):
        cell = "True" if 10 <= k < 20 else "false"
        rows.append(f"{k * 0.05:.2f},20.0,5,40.0,0.0,1.0,{cell}")
    path = tmp_path / "d.csv"
    path.write_text("\n".join(rows) + "\n", encoding="utf-8")
    frame = read_drive([path])
    brake = frame.data["ego_brake_active"]
    assert brake.loc[0.5] == 1.0 and brake.loc[0.95] == 1.0 and brake.loc[1.0] == 0.0
    assert (frame.data["target_id"] == "5").all()


def test_empty_header_only_and_garbage_csv(tmp_path: Path) -> None:
    empty = tmp_path / "empty.csv"
    empty.write_text("")
    with pytest.raises(InputFileError, match="empty file"):
        read_drive([empty])
    header = tmp_path / "header.csv"
    header.write_text("t_s,ego_speed_mps,target_id,target_range_m\n")
    with pytest.raises(MissingSignalError, match="no samples"):
        read_drive([header])
    garbage = tmp_path / "garbage.csv"
    garbage.write_text('t_s,a\n1,"unterminated\n2,3\n')
    with pytest.raises(InputFileError, match=r"garbage\.csv: not a readable CSV file"):
        read_drive([garbage])
    binary = tmp_path / "binary.csv"
    binary.write_bytes(b"\x00\x01\x02\xff" * 40)
    with pytest.raises(InputFileError, match="unknown format"):
        read_drive([binary])


def test_nan_and_backwards_time(table: pd.DataFrame, tmp_path: Path) -> None:
    broken = table.copy()
    row = int(broken.index[broken["target_range_m"].notna()][5])
    broken.loc[row, "t_s"] = np.nan
    path = tmp_path / "nan.csv"
    broken.to_csv(path, index=False)
    with pytest.raises(FrameValidationError) as err:
        read_drive([path])
    assert "(column " in str(err.value) and "NaN or infinite" in str(err.value)
    backwards = table.copy()
    a, b = backwards.index[backwards["ego_speed_mps"].notna()][20:22]  # two ego samples
    backwards.loc[a, "t_s"], backwards.loc[b, "t_s"] = table.loc[b, "t_s"], table.loc[a, "t_s"]
    path2 = tmp_path / "back.csv"
    backwards.to_csv(path2, index=False)
    with pytest.raises(
        FrameValidationError, match=r"\(column ego_speed_mps\): time stamps not increasing"
    ):
        read_drive([path2])


@pytest.mark.parametrize(
    ("compression", "suffix"), [("gzip", ".gz"), ("bz2", ".bz2"), ("xz", ".xz"), ("zstd", ".zst")]
)
def test_compressed_csv(
    compression: str, suffix: str, table: pd.DataFrame, canonical: Path, tmp_path: Path
) -> None:
    path = tmp_path / f"drive.csv{suffix}"
    table.to_csv(path, index=False, compression=compression)
    frame = read_drive([path])
    pd.testing.assert_frame_equal(frame.data, read_drive([canonical]).data)


def test_compressed_file_that_is_not_csv(tmp_path: Path) -> None:
    import gzip

    path = tmp_path / "log.gz"
    path.write_bytes(gzip.compress(bytes(range(256)) * 4))
    with pytest.raises(InputFileError, match="gzip-compressed, and not a CSV inside"):
        read_drive([path])
    broken = tmp_path / "cut.csv.gz"
    broken.write_bytes(gzip.compress(b"t_s,ego_speed_mps\n" * 1000)[:30])
    with pytest.raises(InputFileError, match=r"cut\.csv\.gz"):
        read_drive([broken])


def _same_reads(
    a: tuple[FileInventory, dict[str, CsvSignal]], b: tuple[FileInventory, dict[str, CsvSignal]]
) -> None:
    inv_a, sig_a = a
    inv_b, sig_b = b
    assert {n: vars(t) for n, t in inv_a.topics.items()} == {
        n: vars(t) for n, t in inv_b.topics.items()
    }
    assert (inv_a.rows, inv_a.start_ns, inv_a.end_ns) == (inv_b.rows, inv_b.start_ns, inv_b.end_ns)
    assert sig_a.keys() == sig_b.keys()
    for name, x in sig_a.items():
        y = sig_b[name]
        assert (x.problem, x.values.dtype, x.t_s.dtype) == (y.problem, y.values.dtype, y.t_s.dtype)
        np.testing.assert_array_equal(x.t_s, y.t_s)
        np.testing.assert_array_equal(x.values, y.values)


@pytest.mark.parametrize("chunk_rows", [1, 7, 50])
def test_a_read_in_chunks_equals_a_read_in_one(
    table: pd.DataFrame, tmp_path: Path, chunk_rows: int
) -> None:
    """Chunk edges fall anywhere: inside runs of empty cells of a sparse column, between a
    text cell and a flag written as true/false, in a column empty for whole chunks."""
    quirky = table.copy()
    quirky["target_id"] = quirky["target_id"].map(lambda v: f" {v} " if isinstance(v, str) else v)
    brake = quirky["ego_brake_active"].astype(object)
    brake[brake.notna() & (np.arange(len(brake)) % 5 == 0)] = "true"
    quirky["ego_brake_active"] = brake
    quirky.loc[: len(quirky) // 2, "target_range_rate_mps"] = np.nan
    quirky["unused"] = "x"
    path = tmp_path / "drive.csv"
    quirky.to_csv(path, index=False)
    assert len(quirky) > 10 * chunk_rows
    smap = load_signal_map(None)
    for scan_all in (False, True):
        whole = read_csv(str(path), smap, strict=False, scan_all=scan_all, chunk_rows=10**9)
        chunked = read_csv(str(path), smap, strict=False, scan_all=scan_all, chunk_rows=chunk_rows)
        _same_reads(whole, chunked)
    signals = chunked[1]
    # the own vehicle's columns share their rows, so they share one time array
    assert signals["ego_speed_mps"].t_s is signals["ego_engine_speed_rpm"].t_s
    assert signals["target_id"].values[0] == str(table["target_id"].dropna().iloc[0])


@pytest.mark.filterwarnings("error")
def test_infinite_values_name_file_column_and_count(table: pd.DataFrame, tmp_path: Path) -> None:
    bad = table.copy()
    rows = bad.index[bad["ego_speed_mps"].notna()][10:15]
    bad.loc[rows, "ego_speed_mps"] = [np.inf, -np.inf, np.inf, np.inf, np.inf]
    path = tmp_path / "inf.csv"
    bad.to_csv(path, index=False)
    samples = int(table["ego_speed_mps"].notna().sum())
    with pytest.raises(FrameValidationError) as caught:
        read_drive([path])
    assert str(caught.value) == (
        f"{path}: ego_speed_mps (column ego_speed_mps): 5 of {samples} samples are infinite "
        "(±inf); expected finite values [m/s] (an empty cell or NaN = no sample)"
    )


def test_a_mapped_column_named_twice_is_ambiguous(table: pd.DataFrame, tmp_path: Path) -> None:
    """pandas reads a repeated header as name and name.1; the reader would silently take the
    first. A repeated column that no signal uses is harmless."""
    twice = pd.concat([table, table[["ego_speed_mps"]] + 1.0], axis=1)
    path = tmp_path / "twice.csv"
    twice.to_csv(path, index=False)
    with pytest.raises(InputFileError) as caught:
        read_drive([path])
    assert str(caught.value).startswith(f"{path}: column 'ego_speed_mps' appears 2 times")
    extra = table.assign(notes="x")
    pd.concat([extra, extra[["notes"]]], axis=1).to_csv(tmp_path / "notes.csv", index=False)
    assert len(read_drive([tmp_path / "notes.csv"]).data) > 0


@pytest.mark.parametrize(
    ("unit", "factor", "integer"),
    [("seconds", 1.0, False), ("milliseconds", 1e3, True), ("microseconds", 1e6, True)],
)
def test_an_epoch_time_column_is_absolute_time_from_the_first_sample(
    unit: str, factor: float, integer: bool, tmp_path: Path
) -> None:
    table = drive_table(drive_samples(6.0))
    reference = tmp_path / "relative.csv"
    table.to_csv(reference, index=False)
    epoch_s = 1_700_000_000.0
    absolute = table.copy()
    stamps = (absolute["t_s"] + epoch_s) * factor
    absolute["t_s"] = stamps.round().astype("int64") if integer else stamps
    path = tmp_path / "epoch.csv"
    absolute.to_csv(path, index=False)
    want = read_drive([reference])
    frame = read_drive([path])
    # epoch seconds as float64 keep ~0.2 µs: the interpolated values differ by that much
    pd.testing.assert_frame_equal(frame.data, want.data, rtol=1e-6, atol=1e-6)
    assert frame.t_s[0] == pytest.approx(want.t_s[0], abs=1e-6)
    assert frame.meta.start_time_ns == pytest.approx(
        (epoch_s + table["t_s"].iloc[0]) * 1e9, abs=1e3
    )
    assert any(f"looks like epoch {unit}" in w for w in frame.meta.warnings)
    assert want.meta.start_time_ns is None


def test_a_csv_without_usable_columns_lists_them(tmp_path: Path) -> None:
    from vahead_cli.cli.main import main

    table = drive_table(drive_samples(3.0))
    renamed = table.rename(columns={"ego_speed_mps": "v", "target_range_m": "dist"})
    path = tmp_path / "own.csv"
    renamed.to_csv(path, index=False)
    with pytest.raises(MissingSignalError) as err:
        read_drive([path])
    text = str(err.value)
    assert "no column gives ego_speed_mps, target_range_m (columns:" in text
    listing = text.split("(columns: ", 1)[1].split(")", 1)[0].split(", ")
    assert {"t_s", "v", "dist", "target_id"} <= set(listing)
    assert "--map" in text and "vahead inspect" in text
    out = tmp_path / "out"
    with pytest.raises(SystemExit) as exit_info:
        main(["analyze", str(path), "--out", str(out)])
    assert exit_info.value.code == 2 and not out.exists()
    # a map naming the two columns extends the built-in map: the rest keep their names
    smap = tmp_path / "map.toml"
    smap.write_text(
        '[signals.ego_speed_mps]\ncolumn = "v"\n[signals.target_range_m]\ncolumn = "dist"\n'
    )
    frame = read_drive([path], signal_map=smap)
    table.to_csv(tmp_path / "ref.csv", index=False)
    pd.testing.assert_frame_equal(frame.data, read_drive([tmp_path / "ref.csv"]).data)
