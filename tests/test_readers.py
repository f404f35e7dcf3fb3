"""read_drive across formats: the same drive gives the same DriveFrame, maps, paths, errors."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from mcap.writer import Writer as McapWriter

from _helpers import assert_same_frame
from test_readers_logs import (
    FORMATS,
    LATENCY_NS,
    SEPARATOR,
    T0_NS,
    Sample,
    with_empty_field,
    write_csv,
    write_drive_as,
    write_mcap_json,
    write_mcap_ros2,
)
from vahead_cli.errors import (
    InputFileError,
    MissingSignalError,
    SignalMapError,
)
from vahead_cli.frame.drive import DriveFrame
from vahead_cli.messages import CAMERA, EGO, MAP, RADAR
from vahead_cli.readers import detect_format, detect_inputs, read_drive, read_signals
from vahead_cli.readers.progress import Progress, ProgressSettings
from vahead_cli.readers.signalmap import load_signal_map

DURATION_S = 12.0


@pytest.mark.parametrize("fmt", FORMATS)
def test_every_format_gives_the_same_frame(
    fmt: str, samples: list[Sample], reference: DriveFrame, tmp_path: Path
) -> None:
    path = write_drive_as(fmt, tmp_path, samples)
    frame = read_drive([path])
    assert_same_frame(frame, reference)
    assert frame.meta.format == fmt
    assert frame.meta.source == (str(path),)
    assert frame.meta.signal_map == "builtin"
    assert frame.meta.undecodable_messages == 0 and frame.meta.warnings == ()
    assert frame.meta.start_time_ns == (None if fmt == "csv" else T0_NS)
    expected_source = "column ego_speed_mps" if fmt == "csv" else "/vehicle/ego: speed_mps"
    assert frame.meta.signal_sources["ego_speed_mps"] == expected_source


def test_reference_frame_content(samples: list[Sample], reference: DriveFrame) -> None:
    data = reference.data
    # clock: latest first sample of the required signals (map at 0.047 s) to the earliest
    # last (map at 11.947 s), on multiples of 50 ms
    assert reference.t_s[0] == pytest.approx(0.05) and reference.t_s[-1] == pytest.approx(11.9)
    ego = [s for s in samples if s.topic == EGO.topic]
    # a tick on an ego sample takes it exactly
    at = {round((s.log_ns - T0_NS) / 1e9, 6): s.fields["speed_mps"] for s in ego}
    for t in (1.0, 5.5, 11.9):
        assert data["ego_speed_mps"].loc[t] == pytest.approx(at[t], abs=1e-12)
    assert data["target_id"].loc[5.95] == "17" and data["target_id"].loc[6.05] == "23"
    assert data["target_class"].loc[3.0] == "truck" and data["target_class"].loc[9.0] == "bus"
    assert set(data["ego_brake_active"].unique()) == {0.0, 1.0}
    assert data["target_id"].dtype == object


def test_need_truth_requires_the_validate_columns(samples: list[Sample], tmp_path: Path) -> None:
    reduced = [
        Sample(topic=s.topic, log_ns=s.log_ns, header_ns=s.header_ns, fields=s.fields)
        for s in samples
        if s.topic != EGO.topic
    ]
    ego = [s for s in samples if s.topic == EGO.topic]
    # the own vehicle's speed only: the built-in map, which a user map extends, finds no mass
    speed_only = [replace(s, fields={"speed_mps": s.fields["speed_mps"]}) for s in ego]
    path = write_mcap_json(tmp_path / "a.mcap", reduced)
    speed_map = tmp_path / "speed.toml"
    speed_map.write_text(
        '[signals.ego_speed_mps]\ntopic = "/vehicle/ego"\nfield = "speed_mps"\n'
        + "".join(
            f'[signals.{n}]\ntopic = "{t}"\nfield = "{f}"\n'
            for n, t, f in (
                ("target_id", RADAR.topic, "track_id"),
                ("target_range_m", RADAR.topic, "range_m"),
                ("target_range_rate_mps", RADAR.topic, "range_rate_mps"),
                ("road_grade_pct", MAP.topic, "grade_pct"),
            )
        )
    )
    both = [path, write_mcap_json(tmp_path / "b.mcap", speed_only)]
    frame = read_drive(both, signal_map=speed_map)
    assert not frame.has("ego_mass_kg")
    with pytest.raises(MissingSignalError, match="ego_mass_kg"):
        read_drive(both, signal_map=speed_map, need_truth=True)
    full = [path, write_mcap_json(tmp_path / "c.mcap", ego)]
    assert read_drive(full, signal_map=speed_map, need_truth=True).has("ego_mass_kg")


# --- several files = one drive ---------------------------------------------------------------


def test_split_by_time_equals_one_file(
    samples: list[Sample], reference: DriveFrame, tmp_path: Path
) -> None:
    cut = T0_NS + 5_000_000_000
    first = write_mcap_ros2(tmp_path / "part0.mcap", [s for s in samples if s.log_ns < cut])
    second = write_drive_as("ros1", tmp_path, [s for s in samples if s.log_ns >= cut], "part1")
    # given in reverse order: merging is on log time, not argument order
    assert_same_frame(read_drive([second, first]), reference)


def test_split_by_topic_with_clashing_schema_ids(
    samples: list[Sample], reference: DriveFrame, tmp_path: Path
) -> None:
    """Each file numbers its schemas from 1: a decoder cache shared across files would decode
    the radar with the ego schema. A fresh decoder set per file reads both right."""
    files = []
    for i, topic in enumerate((EGO.topic, RADAR.topic, CAMERA.topic, MAP.topic)):
        part = [s for s in samples if s.topic == topic]
        files.append(write_mcap_ros2(tmp_path / f"{i}.mcap", part))
    assert_same_frame(read_drive(files), reference)


def test_folder_of_parts_without_metadata(
    samples: list[Sample], reference: DriveFrame, tmp_path: Path
) -> None:
    folder = tmp_path / "parts"
    folder.mkdir()
    cut = T0_NS + 7_000_000_000
    write_mcap_ros2(folder / "a_0.mcap", [s for s in samples if s.log_ns < cut])
    write_mcap_ros2(folder / "a_1.mcap", [s for s in samples if s.log_ns >= cut])
    assert [d.path.name for d in detect_inputs(folder)] == ["a_0.mcap", "a_1.mcap"]
    assert_same_frame(read_drive([folder]), reference)


def test_several_csv_files_join_on_their_own_time(
    samples: list[Sample], reference: DriveFrame, tmp_path: Path
) -> None:
    cut = T0_NS + 6_000_000_000
    late = write_csv(tmp_path / "late.csv", [s for s in samples if s.log_ns >= cut])
    early = write_csv(tmp_path / "early.csv", [s for s in samples if s.log_ns < cut])
    assert_same_frame(read_drive([late, early]), reference)


def test_csv_and_absolute_logs_do_not_mix(samples: list[Sample], tmp_path: Path) -> None:
    csv = write_csv(tmp_path / "a.csv", samples)
    mcap = write_mcap_json(tmp_path / "b.mcap", samples)
    with pytest.raises(InputFileError, match="relative and cannot be merged"):
        read_drive([csv, mcap])


def test_no_input(tmp_path: Path) -> None:
    with pytest.raises(InputFileError, match="no input file"):
        read_drive([])


# --- signal map: time source, scale/offset, paths ----------------------------------------------

ALL_REQUIRED = (
    ("ego_speed_mps", EGO.topic, "speed_mps"),
    ("target_id", RADAR.topic, "track_id"),
    ("target_range_m", RADAR.topic, "range_m"),
    ("target_range_rate_mps", RADAR.topic, "range_rate_mps"),
    ("road_grade_pct", MAP.topic, "grade_pct"),
)


def map_text(
    entries: tuple[tuple[str, str, str], ...] = ALL_REQUIRED, head: str = "", **extra: str
) -> str:
    body = head
    for name, topic, field in entries:
        body += f'[signals.{name}]\ntopic = "{topic}"\nfield = "{field}"\n{extra.get(name, "")}\n'
    return body


def test_header_time_versus_log_time(samples: list[Sample], tmp_path: Path) -> None:
    path = write_mcap_ros2(tmp_path / "d.mcap", samples)
    header_map = tmp_path / "header.toml"
    header_map.write_text(map_text(head='time = "header"\n', road_grade_pct='time = "log"'))
    log_merged = read_signals([path], load_signal_map(None))
    head_merged = read_signals([path], load_signal_map(header_map))
    assert log_merged.origin_ns == T0_NS
    assert head_merged.origin_ns == T0_NS - LATENCY_NS  # the earliest header stamp
    for name in ("ego_speed_mps", "target_range_m"):
        log_abs = log_merged.signals[name].t_s * 1e9 + T0_NS
        head_abs = head_merged.signals[name].t_s * 1e9 + (T0_NS - LATENCY_NS)
        np.testing.assert_allclose(head_abs, log_abs - LATENCY_NS, atol=1e3)
        np.testing.assert_array_equal(
            head_merged.signals[name].values, log_merged.signals[name].values
        )
    # the per-signal override: the grade stays on log time
    grade_abs = head_merged.signals["road_grade_pct"].t_s * 1e9 + (T0_NS - LATENCY_NS)
    np.testing.assert_allclose(
        grade_abs, log_merged.signals["road_grade_pct"].t_s * 1e9 + T0_NS, atol=1e3
    )
    frame = read_drive([path], signal_map=header_map)
    assert frame.meta.start_time_ns == T0_NS - LATENCY_NS and frame.meta.signal_map == str(
        header_map
    )


def test_scale_and_offset(samples: list[Sample], reference: DriveFrame, tmp_path: Path) -> None:
    path = write_mcap_ros2(tmp_path / "d.mcap", samples)
    smap = tmp_path / "scaled.toml"
    smap.write_text(
        map_text(ego_speed_mps="scale = 0.5\noffset = 1.0", road_grade_pct="scale = -2.0")
    )
    frame = read_drive([path], signal_map=smap)
    np.testing.assert_allclose(
        frame.column("ego_speed_mps"), 0.5 * reference.column("ego_speed_mps") + 1.0, rtol=1e-12
    )
    np.testing.assert_allclose(
        frame.column("road_grade_pct"), -2.0 * reference.column("road_grade_pct"), rtol=1e-12
    )
    # a user map extends the built-in map: the signals it does not name keep their entries
    np.testing.assert_allclose(
        frame.column("ego_mass_kg"), reference.column("ego_mass_kg"), rtol=1e-12
    )
    assert frame.meta.signal_sources["ego_mass_kg"] == f"{EGO.topic}: mass_kg"


TRACK_SCHEMA = (
    "float64 speed\nfloat64 grade\nTrack[] tracks\n"
    f"{SEPARATOR}\nMSG: vahead_test/Track\nstring id\nfloat64 range_m\nfloat64 range_rate_mps\n"
)


def fusion_messages(n: int = 200) -> list[tuple[int, dict[str, Any]]]:
    """A fusion topic at 20 Hz (on the clock's ticks) with 0–3 tracks per message."""
    rng = np.random.default_rng(11)
    out = []
    for k in range(n):
        count = 0 if 80 <= k < 90 else int(rng.integers(1, 4))
        tracks = [
            {"id": f"{k // 50}-{j}", "range_m": 30.0 + j + 0.01 * k, "range_rate_mps": -0.1 * j}
            for j in range(count)
        ]
        out.append(
            (T0_NS + k * 50_000_000, {"speed": 20.0 + 0.01 * k, "grade": 1.5, "tracks": tracks})
        )
    return out


def write_fusion(path: Path, encoding: str) -> Path:
    messages = fusion_messages()
    if encoding == "ros2":
        from mcap_ros2.writer import Writer

        with path.open("wb") as f:
            writer = Writer(f)
            schema = writer.register_msgdef("vahead_test/msg/Fusion", TRACK_SCHEMA)
            for t, m in messages:
                writer.write_message("/fusion", schema, m, log_time=t, publish_time=t)
            writer.finish()
        return path
    with path.open("wb") as f:
        raw = McapWriter(f)
        raw.start()
        schema_id = raw.register_schema("Fusion", "jsonschema", b"{}")
        channel = raw.register_channel("/fusion", "json", schema_id)
        for t, m in messages:
            raw.add_message(channel, log_time=t, publish_time=t, data=json.dumps(m).encode())
        raw.finish()
    return path


FUSION_MAP = """
[signals.ego_speed_mps]
topic = "/fusion"
field = "speed"
[signals.road_grade_pct]
topic = "/fusion"
field = "/grade"
[signals.target_id]
topic = "/fusion"
field = "tracks[-1].id"
[signals.target_range_m]
topic = "/fusion"
field = "/tracks/-1/range_m"
[signals.target_range_rate_mps]
topic = "/fusion"
field = "/tracks[0]/range_rate_mps"
"""


@pytest.mark.parametrize("encoding", ["ros2", "json"])
def test_array_paths_negative_indexes_and_slash_alias(encoding: str, tmp_path: Path) -> None:
    path = write_fusion(tmp_path / "fusion.mcap", encoding)
    smap = tmp_path / "fusion.toml"
    smap.write_text(FUSION_MAP)
    frame = read_drive([path], signal_map=smap)
    messages = dict(fusion_messages())
    data = frame.data
    for t_s in data.index:
        m = messages[T0_NS + round(t_s * 20) * 50_000_000]
        tracks = m["tracks"]
        assert data.loc[t_s, "ego_speed_mps"] == pytest.approx(m["speed"])
        if tracks:
            assert data.loc[t_s, "target_id"] == tracks[-1]["id"]
            assert data.loc[t_s, "target_range_m"] == pytest.approx(tracks[-1]["range_m"])
            assert data.loc[t_s, "target_range_rate_mps"] == pytest.approx(
                tracks[0]["range_rate_mps"]
            )
    # 10 messages without tracks (0.5 s > 0.25 s tolerance): ids absent in the middle
    gap = (data.index > 4.0 + 0.25 + 1e-6) & (data.index < 4.5 - 1e-6)
    assert data.loc[gap, "target_id"].isna().all() and data.loc[gap, "target_range_m"].isna().all()


# --- map mistakes ------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def ros2_log(samples: list[Sample], tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_mcap_ros2(tmp_path_factory.mktemp("ros2") / "d.mcap", samples)


def test_map_naming_an_absent_topic_lists_the_topics(ros2_log: Path, tmp_path: Path) -> None:
    smap = tmp_path / "m.toml"
    smap.write_text(map_text((("ego_speed_mps", "/vehicle/twist", "speed_mps"), *ALL_REQUIRED[1:])))
    with pytest.raises(SignalMapError) as err:
        read_drive([ros2_log], signal_map=smap)
    text = str(err.value)
    assert "topic /vehicle/twist" in text and "ego_speed_mps" in text and str(smap) in text
    assert "/camera/target, /map/grade, /radar/target, /vehicle/ego" in text


def test_map_naming_an_absent_field_lists_the_fields(ros2_log: Path, tmp_path: Path) -> None:
    smap = tmp_path / "m.toml"
    smap.write_text(
        map_text((("ego_speed_mps", EGO.topic, "header.stamp.secs"), *ALL_REQUIRED[1:]))
    )
    with pytest.raises(SignalMapError) as err:
        read_drive([ros2_log], signal_map=smap)
    text = str(err.value)
    assert "no field 'secs' in header.stamp of vahead_msgs/msg/EgoState" in text
    assert "fields there: sec, nanosec" in text
    smap.write_text(map_text((("ego_speed_mps", EGO.topic, "speed"), *ALL_REQUIRED[1:])))
    with pytest.raises(SignalMapError, match="fields there: header, speed_mps, engine_torque_nm"):
        read_drive([ros2_log], signal_map=smap)


def test_map_paths_that_end_at_a_message_or_text(ros2_log: Path, tmp_path: Path) -> None:
    smap = tmp_path / "m.toml"
    smap.write_text(map_text((("ego_speed_mps", EGO.topic, "header.stamp"), *ALL_REQUIRED[1:])))
    with pytest.raises(
        SignalMapError, match="is a message, not a value; choose one of its fields: sec, nanosec"
    ):
        read_drive([ros2_log], signal_map=smap)
    smap.write_text(map_text((("ego_speed_mps", RADAR.topic, "track_id"), *ALL_REQUIRED[1:])))
    with pytest.raises(SignalMapError, match=r"holds text .*ego_speed_mps needs a number"):
        read_drive([ros2_log], signal_map=smap)


def test_header_time_without_a_header(tmp_path: Path) -> None:
    path = write_fusion(tmp_path / "f.mcap", "ros2")
    smap = tmp_path / "m.toml"
    smap.write_text('time = "header"\n' + FUSION_MAP)
    with pytest.raises(
        SignalMapError, match=r'time = "header" but /fusion .* has no header\.stamp'
    ):
        read_drive([path], signal_map=smap)


def test_csv_only_entries_on_a_message_log(ros2_log: Path, tmp_path: Path) -> None:
    smap = tmp_path / "m.toml"
    smap.write_text(map_text() + '[signals.ego_mass_kg]\ncolumn = "mass"\n')
    with pytest.raises(SignalMapError, match="names only a CSV column"):
        read_drive([ros2_log], signal_map=smap)


def test_mapped_signal_without_samples(samples: list[Sample], tmp_path: Path) -> None:
    nulls = with_empty_field(samples, EGO.topic, "mass_kg")
    path = write_mcap_json(tmp_path / "n.mcap", nulls)
    smap = tmp_path / "m.toml"
    smap.write_text(map_text((*ALL_REQUIRED, ("ego_mass_kg", EGO.topic, "mass_kg"))))
    with pytest.raises(
        MissingSignalError,
        match=r"ego_mass_kg \(/vehicle/ego: mass_kg\) yields no samples: "
        r"all 600 values are empty/NaN",
    ):
        read_drive([path], signal_map=smap)
    # the built-in map leaves it out instead of making up a column
    assert not read_drive([path]).has("ego_mass_kg")


def test_builtin_map_on_a_log_without_reference_topics(tmp_path: Path) -> None:
    path = write_fusion(tmp_path / "f.mcap", "json")
    with pytest.raises(
        MissingSignalError, match=r"none of the reference topics .* give a signal map with --map"
    ):
        read_drive([path])


def test_undecodable_messages_are_skipped_and_counted(
    samples: list[Sample], tmp_path: Path
) -> None:
    path = tmp_path / "bad.mcap"
    with path.open("wb") as f:
        raw = McapWriter(f)
        raw.start()
        schema = raw.register_schema("x", "jsonschema", b"{}")
        channels = {
            t: raw.register_channel(t, "json", schema)
            for t in (EGO.topic, RADAR.topic, CAMERA.topic, MAP.topic)
        }
        for i, s in enumerate(samples):
            from test_readers_logs import json_message

            data = json.dumps(json_message(s)).encode()
            if s.topic == EGO.topic and i % 50 == 0:
                data = b"{not json"
            raw.add_message(channels[s.topic], log_time=s.log_ns, publish_time=s.log_ns, data=data)
        raw.finish()
    broken = sum(1 for i, s in enumerate(samples) if s.topic == EGO.topic and i % 50 == 0)
    frame = read_drive([path])
    assert broken > 0 and frame.meta.undecodable_messages == broken
    assert any(f"{broken} message(s) could not be decoded" in w for w in frame.meta.warnings)
    assert any("JSONDecodeError" in w for w in frame.meta.warnings)


# --- format detection and bad files -----------------------------------------------------------


def test_bad_files_exit_with_clear_errors(tmp_path: Path) -> None:
    with pytest.raises(InputFileError, match="no such file or folder"):
        read_drive([tmp_path / "missing.mcap"])
    empty = tmp_path / "empty.mcap"
    empty.write_bytes(b"")
    with pytest.raises(InputFileError, match=r"empty\.mcap: empty file \(0 bytes\)"):
        read_drive([empty])
    garbage = tmp_path / "drive.mcap"
    garbage.write_bytes(bytes(np.random.default_rng(5).integers(0, 256, 256, dtype=np.uint8)))
    with pytest.raises(InputFileError, match=r"drive\.mcap: unknown format \(first bytes b'"):
        read_drive([garbage])
    gz = tmp_path / "drive.csv"
    gz.write_bytes(b"\x1f\x8b\x08\x00rest")
    with pytest.raises(InputFileError, match=r"drive\.csv: damaged gzip file"):
        read_drive([gz])
    folder = tmp_path / "nothing"
    folder.mkdir()
    (folder / "readme.txt").write_text("hi")
    with pytest.raises(InputFileError, match=r"no metadata\.yaml and no log files.*readme\.txt"):
        read_drive([folder])


def test_detection_uses_magic_not_suffix(samples: list[Sample], tmp_path: Path) -> None:
    mcap = write_mcap_ros2(tmp_path / "log.bag", samples[:50])
    assert detect_format(mcap) == "mcap"
    bag = write_drive_as("ros1", tmp_path, samples[:50])
    renamed = bag.rename(tmp_path / "ros1.dat")
    assert detect_format(renamed) == "ros1"
    bag2 = write_drive_as("ros2-sqlite3", tmp_path, samples[:50])
    assert detect_inputs(bag2)[0].format == "ros2"
    assert detect_inputs(bag2 / "metadata.yaml")[0].path == bag2
    db3 = next(bag2.glob("*.db3"))
    assert detect_format(db3) == "ros2"
    text = tmp_path / "log.txt"
    text.write_text("t_s;ego_speed_mps\n0;1\n")
    assert detect_format(text) == "csv"


def test_progress_bar_only_on_a_terminal() -> None:
    import io

    class Tty(io.StringIO):
        def isatty(self) -> bool:
            return True

    silent = io.StringIO()
    with Progress("x", total=10, stream=silent) as bar:
        bar.update(10)
    assert silent.getvalue() == "" and not bar.visible and bar.count == 10
    tty = Tty()
    with Progress(
        "drive.mcap", total=1000, stream=tty, settings=ProgressSettings(delay_s=0.0)
    ) as bar:
        assert bar.visible
        bar.update(1000)
    assert "drive.mcap" in tty.getvalue()
    off = Tty()
    with Progress("x", total=10, stream=off, enabled=False) as bar:
        bar.update(3)
    assert off.getvalue() == "" and bar.count == 3


def test_folder_of_parts_skips_truth_files(
    samples: list[Sample], reference: DriveFrame, tmp_path: Path
) -> None:
    folder = tmp_path / "run"
    folder.mkdir()
    write_mcap_ros2(folder / "drive.mcap", samples)
    (folder / "drive.truth.csv").write_text("t_s,mass_kg\n0,1\n")
    assert [d.path.name for d in detect_inputs(folder)] == ["drive.mcap"]
    assert_same_frame(read_drive([folder]), reference)


def test_header_stamps_written_as_whole_floats(samples: list[Sample], tmp_path: Path) -> None:
    path = tmp_path / "f.mcap"
    from test_readers_logs import json_message

    with path.open("wb") as f:
        raw = McapWriter(f)
        raw.start()
        schema = raw.register_schema("x", "jsonschema", b"{}")
        topics = {topic for _, topic, _ in ALL_REQUIRED}
        channels = {t: raw.register_channel(t, "json", schema) for t in sorted(topics)}
        for s in samples:
            if s.topic not in channels:
                continue
            message = json_message(s)
            stamp = message["header"]["stamp"]
            stamp["sec"] = float(stamp["sec"])  # e.g. 1700000000.0, as some JSON writers print
            data = json.dumps(message).encode()
            raw.add_message(channels[s.topic], log_time=s.log_ns, publish_time=s.log_ns, data=data)
        raw.finish()
    smap = tmp_path / "h.toml"
    smap.write_text(map_text(head='time = "header"\n'))
    merged = read_signals([path], load_signal_map(smap))
    assert merged.origin_ns == T0_NS - LATENCY_NS
