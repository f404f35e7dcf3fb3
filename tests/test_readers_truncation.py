"""Damaged, truncated and special input files: one-line errors, never a shorter drive."""

from __future__ import annotations

import bz2
import gzip
import lzma
import os
import re
import threading
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import zstandard

from vahead_cli.errors import CorruptLogError, InputFileError, VaheadError
from vahead_cli.readers import read_drive
from vahead_cli.simulate import load_scenario, simulate, write_drive

COMPRESS: dict[str, Callable[[bytes], bytes]] = {
    "gzip": gzip.compress,
    "bz2": bz2.compress,
    "xz": lzma.compress,
    "zstd": zstandard.compress,
}
SUFFIX = {"gzip": ".gz", "bz2": ".bz2", "xz": ".xz", "zstd": ".zst"}
#: Fields of the simulator's CSV header.
FIELDS = 12


@pytest.fixture(scope="module")
def drive_csv(tmp_path_factory: pytest.TempPathFactory) -> bytes:
    """The text of a simulated drive's CSV (≈ 0.5 MB, 12 columns)."""
    path = tmp_path_factory.mktemp("sim") / "drive.csv"
    write_drive(simulate(load_scenario("short"), seed=1), path)
    return path.read_bytes()


@pytest.fixture(scope="module")
def whole(drive_csv: bytes, tmp_path_factory: pytest.TempPathFactory) -> pd.DataFrame:
    """The drive's frame, read from the complete plain CSV."""
    path = tmp_path_factory.mktemp("whole") / "drive.csv"
    path.write_bytes(drive_csv)
    return read_drive([path]).data


def test_gzip_magic_then_garbage_is_a_damaged_gzip_file(tmp_path: Path) -> None:
    path = tmp_path / "drive.csv.gz"
    header = gzip.compress(b"t_s,ego_speed_mps\n")[:10]
    path.write_bytes(header + np.random.default_rng(3).bytes(3000))
    # zlib's own words follow ("invalid stored block lengths", ...)
    expected = f"{path}: damaged gzip file: Error -3 while decompressing data: "
    with pytest.raises(CorruptLogError, match=re.escape(expected)) as caught:
        read_drive([path])
    assert "\n" not in str(caught.value)


def test_gzip_damaged_past_its_start_is_a_damaged_gzip_file(
    drive_csv: bytes, tmp_path: Path
) -> None:
    packed = bytearray(gzip.compress(drive_csv))
    middle = len(packed) // 2
    packed[middle : middle + 64] = bytes(64)
    path = tmp_path / "drive.csv.gz"
    path.write_bytes(bytes(packed))
    with pytest.raises(CorruptLogError, match=r"drive\.csv\.gz: damaged gzip file: ") as caught:
        read_drive([path])
    assert "\n" not in str(caught.value)


@pytest.mark.parametrize("kept", [0.05, 0.5])
@pytest.mark.parametrize("compression", list(COMPRESS))
def test_truncated_compressed_csv_is_a_corrupt_log(
    compression: str, kept: float, drive_csv: bytes, tmp_path: Path
) -> None:
    packed = COMPRESS[compression](drive_csv)
    path = tmp_path / f"drive.csv{SUFFIX[compression]}"
    path.write_bytes(packed[: int(len(packed) * kept)])
    with pytest.raises(CorruptLogError) as caught:
        read_drive([path])
    assert str(caught.value) == (
        f"{path}: damaged {compression} file: truncated {compression} stream (the compressed "
        "data ends early)"
    )


def test_zstd_file_of_several_frames_is_read_whole(
    drive_csv: bytes, whole: pd.DataFrame, tmp_path: Path
) -> None:
    cut = drive_csv.index(b"\n", len(drive_csv) // 2) + 1
    path = tmp_path / "drive.csv.zst"
    path.write_bytes(zstandard.compress(drive_csv[:cut]) + zstandard.compress(drive_csv[cut:]))
    pd.testing.assert_frame_equal(read_drive([path]).data, whole)


def _cut_mid_line(drive_csv: bytes) -> tuple[bytes, int, int]:
    """The CSV cut after the minus sign of a negative value in the second half; the number
    of that line and of its fields left."""
    lines = drive_csv.splitlines(keepends=True)
    n = next(i for i in range(len(lines) // 2, len(lines)) if b",-" in lines[i])
    kept = lines[n][: lines[n].index(b",-") + 2]
    return b"".join(lines[:n]) + kept, n + 1, kept.count(b",") + 1


@pytest.mark.parametrize("compression", [None, "gzip", "zstd"])
def test_csv_cut_mid_line_is_truncated(
    compression: str | None, drive_csv: bytes, tmp_path: Path
) -> None:
    text, line, fields = _cut_mid_line(drive_csv)
    path = tmp_path / ("drive.csv" + (SUFFIX[compression] if compression else ""))
    path.write_bytes(COMPRESS[compression](text) if compression else text)
    # the cut value "-" is not a number: the truncation is found before it is parsed
    with pytest.raises(CorruptLogError) as caught:
        read_drive([path])
    assert 1 < fields < FIELDS
    assert str(caught.value) == (
        f"{path}: truncated: the last line (line {line}) has {fields} of {FIELDS} fields and "
        "no line end"
    )


@pytest.mark.parametrize("compression", [None, "xz"])
def test_complete_last_line_without_line_end_is_accepted(
    compression: str | None, drive_csv: bytes, whole: pd.DataFrame, tmp_path: Path
) -> None:
    text = drive_csv.rstrip(b"\r\n")
    path = tmp_path / ("drive.csv" + (SUFFIX[compression] if compression else ""))
    path.write_bytes(COMPRESS[compression](text) if compression else text)
    pd.testing.assert_frame_equal(read_drive([path]).data, whole)


def test_fifo_is_refused_not_waited_on(tmp_path: Path) -> None:
    fifo = tmp_path / "drive.mcap"
    os.mkfifo(fifo)
    raised: list[BaseException] = []

    def read() -> None:
        try:
            read_drive([fifo])
        except VaheadError as err:
            raised.append(err)

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    reader.join(timeout=30)
    if reader.is_alive():  # it opened the FIFO and waits for a writer: give it one, then fail
        os.close(os.open(fifo, os.O_WRONLY | os.O_NONBLOCK))
        reader.join(timeout=30)
        pytest.fail(f"read_drive waited on the FIFO {fifo}")
    assert len(raised) == 1 and isinstance(raised[0], InputFileError)
    assert str(raised[0]) == (
        f"{fifo}: not a regular file (a FIFO, socket or device); give a log file or folder"
    )
