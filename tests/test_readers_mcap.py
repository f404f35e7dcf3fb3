"""MCAP specifics: unindexed files, truncation and recovery, chunk CRCs, decoder choice."""

from __future__ import annotations

import re
from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from mcap.reader import make_reader
from mcap.writer import IndexType

from test_readers_logs import (
    Sample,
    uncompressed,
    write_mcap_json,
    write_mcap_ros2,
    write_unindexed_mcap,
)
from vahead_cli.errors import CorruptLogError, InputFileError, MissingSignalError
from vahead_cli.frame.drive import DriveFrame
from vahead_cli.messages import EGO, RADAR
from vahead_cli.readers import read_drive

DURATION_S = 12.0


def chunk_count(path: Path) -> int:
    with path.open("rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    return len(summary.chunk_indexes)


def test_unindexed_mcap_is_read_by_streaming(
    samples: list[Sample], reference: DriveFrame, tmp_path: Path
) -> None:
    path = write_unindexed_mcap(tmp_path / "u.mcap", samples)
    with path.open("rb") as f:
        assert make_reader(f).get_summary() is None
    frame = read_drive([path])
    pd.testing.assert_frame_equal(frame.data, reference.data, rtol=1e-12, atol=1e-9)
    assert frame.meta.warnings == ()


def test_truncated_mcap_says_what_is_recoverable(samples: list[Sample], tmp_path: Path) -> None:
    path = write_mcap_ros2(tmp_path / "full.mcap", samples, chunk_size=4096)
    chunks = chunk_count(path)
    data = path.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) // 2])
    with pytest.raises(CorruptLogError) as err:
        read_drive([cut])
    text = str(err.value)
    assert (
        str(cut) in text and "truncated, unfinished or damaged MCAP" in text and "--recover" in text
    )
    found = re.search(r"(\d+) messages in (\d+) intact chunks are recoverable", text)
    assert found is not None
    messages, intact = int(found.group(1)), int(found.group(2))
    assert 0 < intact < chunks and 0 < messages < len(samples)

    frame = read_drive([cut], recover=True)
    assert frame.t_s[-1] < DURATION_S / 2 + 1.0 and len(frame.data) > 50
    assert any(
        f"recovered {messages} messages in {intact} intact chunks" in w for w in frame.meta.warnings
    )
    # what was recovered equals the same span of the complete file
    full = read_drive([path])
    common = frame.data.index.intersection(full.data.index)[:-10]
    pd.testing.assert_frame_equal(frame.data.loc[common], full.data.loc[common])


def test_unfinished_mcap_without_footer(samples: list[Sample], tmp_path: Path) -> None:
    from mcap_ros2.writer import Writer

    from test_readers_logs import ros2_schema_text
    from vahead_cli.messages import REFERENCE_TOPICS

    path = tmp_path / "unfinished.mcap"
    f = path.open("wb")
    writer = Writer(f, chunk_size=2048)
    schemas = {
        r.topic: writer.register_msgdef(r.msgtype, ros2_schema_text(r)) for r in REFERENCE_TOPICS
    }
    for s in samples:
        sec, nsec = divmod(s.header_ns, 1_000_000_000)
        writer.write_message(
            s.topic,
            schemas[s.topic],
            {"header": {"stamp": {"sec": sec, "nanosec": nsec}, "frame_id": ""}, **s.fields},
            log_time=s.log_ns,
        )
    f.flush()  # the recorder died: no finish(), no summary, no footer
    with pytest.raises(CorruptLogError, match="intact chunks are recoverable"):
        read_drive([path])
    assert len(read_drive([path], recover=True).data) > 100
    f.close()


def test_summary_truncated_after_complete_data(samples: list[Sample], tmp_path: Path) -> None:
    path = write_mcap_json(tmp_path / "d.mcap", samples)
    data = path.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[:-40])  # footer and part of the summary gone, data section whole
    frame = read_drive([cut])
    full = read_drive([path])
    pd.testing.assert_frame_equal(frame.data, full.data)
    assert any("data section is complete" in w for w in frame.meta.warnings)


def corrupt_payload(path: Path, out: Path, marker: bytes, skip: int) -> Path:
    """Flip one digit inside a message payload (chunk stays parseable, its CRC does not)."""
    data = bytearray(path.read_bytes())
    at = data.find(marker, skip) + len(marker)
    data[at] = ord("1") if data[at] != ord("1") else ord("2")
    out.write_bytes(bytes(data))
    return out


def test_corrupt_chunk_crc(samples: list[Sample], tmp_path: Path) -> None:
    # a chunk of ~1.4 s: longer than twice the 0.25 s tolerance, so no tick bridges the loss
    path = write_mcap_json(tmp_path / "d.mcap", samples, chunk_size=32768, **uncompressed())
    bad = corrupt_payload(
        path, tmp_path / "bad.mcap", b'"speed_mps": 2', len(path.read_bytes()) // 3
    )
    with pytest.raises(
        CorruptLogError, match=r"bad\.mcap: corrupt MCAP chunk at byte \d+ \(crc validation failed"
    ):
        read_drive([bad])
    frame = read_drive([bad], recover=True)
    assert any("skipped 1 corrupt chunk(s)" in w for w in frame.meta.warnings)
    full = read_drive([path])
    assert len(frame.data) == len(full.data)
    speed = frame.column("ego_speed_mps")
    assert np.isnan(speed).sum() > 0  # the lost chunk's span is a gap, not made-up data
    same = ~np.isnan(speed)
    np.testing.assert_array_equal(speed[same], full.column("ego_speed_mps")[same])


def test_corrupt_chunk_crc_in_an_unindexed_file(samples: list[Sample], tmp_path: Path) -> None:
    path = write_mcap_json(
        tmp_path / "u.mcap",
        samples,
        chunk_size=8192,
        **uncompressed(),
        index_types=IndexType.NONE,
        repeat_channels=False,
        repeat_schemas=False,
        use_statistics=False,
        use_summary_offsets=False,
    )
    bad = corrupt_payload(path, tmp_path / "bad.mcap", b'"range_m": 4', len(path.read_bytes()) // 2)
    with pytest.raises(CorruptLogError, match="corrupt MCAP chunk"):
        read_drive([bad])
    assert any(
        "skipped 1 corrupt chunk" in w for w in read_drive([bad], recover=True).meta.warnings
    )


def test_damaged_compressed_chunk(samples: list[Sample], tmp_path: Path) -> None:
    path = write_mcap_ros2(tmp_path / "z.mcap", samples, chunk_size=8192)
    data = bytearray(path.read_bytes())
    middle = len(data) // 3
    data[middle : middle + 16] = bytes(16)
    bad = tmp_path / "z_bad.mcap"
    bad.write_bytes(bytes(data))
    with pytest.raises(CorruptLogError, match="MCAP chunk"):
        read_drive([bad])


def test_not_an_mcap_after_the_magic(tmp_path: Path) -> None:
    path = tmp_path / "short.mcap"
    path.write_bytes(b"\x89MCAP0\r\n\x01")
    with pytest.raises(CorruptLogError, match="0 messages in 0 intact chunks are recoverable"):
        read_drive([path])
    other = tmp_path / "v9.mcap"
    other.write_bytes(b"\x89MCAP9\r\n" + bytes(100))
    with pytest.raises(InputFileError, match="unsupported version"):
        read_drive([other])


def test_json_text_for_a_number_and_a_dropped_field_are_skipped_with_a_warning(
    samples: list[Sample], tmp_path: Path
) -> None:
    ego = [i for i, s in enumerate(samples) if s.topic == EGO.topic]
    radar = [i for i, s in enumerate(samples) if s.topic == RADAR.topic]
    text_at, dropped_at = set(ego[10:110]), set(radar[len(radar) // 2 :])
    changed = []
    for i, s in enumerate(samples):
        fields = dict(s.fields)
        if i in text_at:
            fields["speed_mps"] = "fast"
        if i in dropped_at:
            del fields["range_m"]
        changed.append(replace(s, fields=fields))
    path = write_mcap_json(tmp_path / "d.mcap", changed)
    frame = read_drive([path])
    assert list(frame.meta.warnings) == [
        f"{path}: {EGO.topic}: 100 of {len(ego)} messages have a non-numeric 'speed_mps' — skipped",
        f"{path}: {RADAR.topic}: {len(dropped_at)} of {len(radar)} messages have no field "
        "'range_m' — skipped",
    ]
    # the rest is read: the range while the messages carry it, none after
    t_drop = (samples[min(dropped_at)].log_ns - samples[0].log_ns) / 1e9
    range_m = frame.data["target_range_m"]
    assert range_m[range_m.index < t_drop - 1].notna().all()
    assert range_m[range_m.index > t_drop + 1].isna().all()


def test_json_speed_that_is_never_a_number_says_why_it_is_missing(
    samples: list[Sample], tmp_path: Path
) -> None:
    def speeds(first: object) -> list[Sample]:
        ego = [s for s in samples if s.topic == EGO.topic]
        return [
            replace(s, fields={**s.fields, "speed_mps": first if s is ego[0] else "fast"})
            if s.topic == EGO.topic
            else s
            for s in samples
        ]

    start = f"required signal ego_speed_mps ({EGO.topic}: speed_mps) yields no samples: "
    text = write_mcap_json(tmp_path / "text.mcap", speeds("fast"))
    with pytest.raises(MissingSignalError) as caught:
        read_drive([text])
    assert str(caught.value).startswith(f"{text}: {start}{EGO.topic}: field 'speed_mps' of ")
    assert str(caught.value).endswith("holds text ('fast'), but ego_speed_mps needs a number")
    empty_first = write_mcap_json(tmp_path / "null.mcap", speeds(None))
    n = sum(1 for s in samples if s.topic == EGO.topic)
    with pytest.raises(MissingSignalError) as caught:
        read_drive([empty_first])
    assert str(caught.value) == (
        f"{empty_first}: {start}all {n} values are empty/NaN ({n - 1} messages have a "
        "non-numeric 'speed_mps')"
    )
