"""MCAP integrity (readers/mcapcheck.py): every CRC checked by default in `inspect`, damage
reported with its byte offset (exit 2, one line), `--recover` and `--no-check`; and files
whose summary does not repeat channels and schemas (the mcap Writer's repeat_channels=False)
read like any other."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pandas as pd
import pytest
from mcap.reader import make_reader

from test_readers_logs import (
    Sample,
    uncompressed,
    write_mcap_json,
    write_mcap_ros1,
)
from vahead_cli.cli.main import main
from vahead_cli.errors import CorruptLogError
from vahead_cli.readers import inspect_log, read_drive
from vahead_cli.readers.mcapcheck import check_integrity

DURATION_S = 8.0


def _crc_file(tmp_path: Path, samples: list[Sample]) -> Path:
    """Uncompressed chunks (bytes can be changed precisely), every CRC written."""
    return write_mcap_json(
        tmp_path / "d.mcap", samples, chunk_size=8192, enable_data_crcs=True, **uncompressed()
    )


def _summary_offsets(path: Path) -> tuple[list[int], int]:
    """Chunk start offsets and the summary start, from the mcap library."""
    with path.open("rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None
        chunks = [c.chunk_start_offset for c in summary.chunk_indexes]
    data = path.read_bytes()
    footer = len(data) - 8 - 29
    return chunks, int.from_bytes(data[footer + 9 : footer + 17], "little")


def _flip(path: Path, out: Path, at: int) -> Path:
    data = bytearray(path.read_bytes())
    data[at] ^= 0x01
    out.write_bytes(bytes(data))
    return out


def _inspect_exit(path: Path, capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, str]:
    with pytest.raises(SystemExit) as exit_info:
        main(["inspect", str(path), *args])
    code = exit_info.value.code
    return int(code) if isinstance(code, int) else 0, capsys.readouterr().err


def test_an_intact_file_passes_every_crc(samples: list[Sample], tmp_path: Path) -> None:
    path = _crc_file(tmp_path, samples)
    chunks, _ = _summary_offsets(path)
    with path.open("rb") as f:
        found = check_integrity(f)
    assert found.damage == [] and found.chunks == len(chunks)
    # each chunk, the data section and the summary
    assert found.crcs_checked == len(chunks) + 2
    report = inspect_log(path)
    assert report.integrity == f"ok ({len(chunks) + 2} CRCs match)"
    assert report.size_bytes == path.stat().st_size
    assert report.compression_ratio == pytest.approx(1.0)
    assert (report.attachments, report.metadata) == (0, 0)


def test_a_damaged_chunk_is_named_by_its_offset(
    samples: list[Sample], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = _crc_file(tmp_path, samples)
    chunks, _ = _summary_offsets(path)
    third = chunks[2]
    bad = _flip(path, tmp_path / "bad.mcap", third + 200)
    code, err = _inspect_exit(bad, capsys)
    assert code == 2 and err.count("\n") == 1 and "Traceback" not in err
    assert f"bad.mcap: damaged MCAP at byte {third}: chunk 3: CRC" in err and "--recover" in err
    report = inspect_log(bad, recover=True)
    assert any(f"damaged at byte {third}: chunk 3" in w for w in report.warnings)
    assert report.integrity == "2 damaged (--recover)"  # the chunk and the data section


def test_a_damaged_summary_is_damage_not_undecodable(
    samples: list[Sample], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = _crc_file(tmp_path, samples)
    _, summary_start = _summary_offsets(path)
    bad = _flip(path, tmp_path / "bad.mcap", summary_start + 30)
    code, err = _inspect_exit(bad, capsys)
    assert code == 2 and err.count("\n") == 1
    assert f"damaged MCAP at byte {summary_start}: summary section: CRC" in err
    with pytest.raises(CorruptLogError):
        inspect_log(bad)
    # without the check the summary is not verified: the old behaviour, by request
    inspect_log(bad, check=False)


def test_a_changed_header_fails_the_data_section_crc(
    samples: list[Sample], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = _crc_file(tmp_path, samples)
    data = path.read_bytes()
    at = data.index(b"vahead-test") if b"vahead-test" in data else 8 + 9 + 4 + 1
    bad = _flip(path, tmp_path / "bad.mcap", at)
    code, err = _inspect_exit(bad, capsys)
    assert code == 2 and "data section CRC" in err and "DataEnd says" in err
    assert inspect_log(bad, check=False).messages == len(samples)


def test_no_check_skips_the_integrity_pass(
    samples: list[Sample], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = _crc_file(tmp_path, samples)
    assert main(["inspect", str(path), "--no-check"]) in (0, None)
    assert "integrity:   not checked" in capsys.readouterr().out


@pytest.mark.parametrize("write", [write_mcap_json, write_mcap_ros1], ids=["json", "ros1"])
@pytest.mark.parametrize("repeat", [(False, False), (True, False), (False, True)])
def test_channels_only_in_the_chunks_read_like_any_file(
    write: Callable[..., Path], repeat: tuple[bool, bool], samples: list[Sample], tmp_path: Path
) -> None:
    channels, schemas = repeat
    full = read_drive([write(tmp_path / "full.mcap", samples, chunk_size=4096)])
    path = write(
        tmp_path / "d.mcap",
        samples,
        chunk_size=4096,
        repeat_channels=channels,
        repeat_schemas=schemas,
    )
    frame = read_drive([path])
    pd.testing.assert_frame_equal(frame.data, full.data)
    assert frame.meta.undecodable_messages == 0 and frame.meta.warnings == full.meta.warnings
    report = inspect_log(path)
    assert report.integrity.startswith("ok") and report.messages == len(samples)
    assert all(t.type for t in report.topics)
