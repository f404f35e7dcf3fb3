"""Every writer's log reads back with the library that wrote it: counts, stamps and values."""

from __future__ import annotations

import gzip
import json
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest

from vahead_cli.errors import OutputError
from vahead_cli.messages import REFERENCE_TOPICS
from vahead_cli.simulate import (
    SimulatedDrive,
    format_for_path,
    scenario_from_dict,
    simulate,
    truth_paths,
    write_drive,
)
from vahead_cli.simulate.sensors import TopicData

#: A 40 s drive with a cut-in and at least one radar dropout (seed 2).
SCENARIO: dict[str, Any] = {
    "base": "short",
    "duration_s": 40.0,
    "traffic": {"cut_ins": 1, "first_event_s": 10.0, "cut_in_duration_s": [8.0, 8.0]},
    "sensors": {"radar_dropouts_per_min": 6.0},
}


@pytest.fixture(scope="module")
def drive() -> SimulatedDrive:
    sim = simulate(scenario_from_dict(SCENARIO), seed=2)
    assert np.isnan(sim.radar_topic.fields["range_m"]).any()
    assert len(sim.tracks) == 3
    return sim


def _topic(drive: SimulatedDrive, name: str) -> TopicData:
    return next(t for t in drive.topics if t.topic == name)


def _check_messages(drive: SimulatedDrive, got: dict[str, list[tuple[int, int, Any]]]) -> None:
    """``got``: topic -> [(log time ns, header stamp ns, {field: value})] in file order."""
    assert set(got) == {ref.topic for ref in REFERENCE_TOPICS}
    for ref in REFERENCE_TOPICS:
        topic = _topic(drive, ref.topic)
        rows = got[ref.topic]
        assert len(rows) == len(topic)
        log_ns = np.array([r[0] for r in rows])
        stamp_ns = np.array([r[1] for r in rows])
        np.testing.assert_array_equal(log_ns, topic.t_ns + drive.start_time_ns)
        np.testing.assert_array_equal(stamp_ns, log_ns)
        for name, values in topic.fields.items():
            read = np.array([r[2][name] for r in rows], dtype=values.dtype)
            np.testing.assert_array_equal(read, values)  # floats exact, NaN where NaN


def _fields(msg: Any, names: list[str]) -> dict[str, Any]:
    return {n: (msg[n] if isinstance(msg, dict) else getattr(msg, n)) for n in names}


def test_mcap_ros2_reads_back_with_mcap_ros2_decoder(drive: SimulatedDrive, tmp_path: Path) -> None:
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    written = write_drive(drive, tmp_path / "d.mcap")
    assert written.format == "mcap-ros2"
    got: dict[str, list[tuple[int, int, Any]]] = {}
    with written.path.open("rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()], validate_crcs=True)
        header = reader.get_header()
        assert header.profile == "ros2"
        summary = reader.get_summary()
        assert summary is not None
        assert {c.message_encoding for c in summary.channels.values()} == {"cdr"}
        chunks = summary.chunk_indexes
        assert chunks and {c.compression for c in chunks} == {"zstd"}
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            assert schema is not None
            topic = _topic(drive, channel.topic)
            names = list(topic.fields)
            stamp = decoded.header.stamp
            got.setdefault(channel.topic, []).append(
                (message.log_time, stamp.sec * 10**9 + stamp.nanosec, _fields(decoded, names))
            )
    _check_messages(drive, got)


def test_mcap_json_reads_back_with_mcap_reader(drive: SimulatedDrive, tmp_path: Path) -> None:
    from mcap.reader import make_reader

    written = write_drive(drive, tmp_path / "d.mcap", "mcap-json")
    got: dict[str, list[tuple[int, int, Any]]] = {}
    with written.path.open("rb") as f:
        reader = make_reader(f, validate_crcs=True)
        for schema, channel, message in reader.iter_messages():
            assert channel.message_encoding == "json"
            assert schema is not None and schema.encoding == "jsonschema"
            assert json.loads(schema.data)["title"] == schema.name
            msg = json.loads(message.data)  # strict JSON: NaN is written as null
            topic = _topic(drive, channel.topic)
            values = {n: (np.nan if msg[n] is None else msg[n]) for n in topic.fields}
            stamp = msg["header"]["stamp"]
            got.setdefault(channel.topic, []).append(
                (message.log_time, stamp["sec"] * 10**9 + stamp["nanosec"], values)
            )
    _check_messages(drive, got)


def _read_rosbags(path: Path, drive: SimulatedDrive) -> dict[str, list[tuple[int, int, Any]]]:
    from rosbags.highlevel import AnyReader

    got: dict[str, list[tuple[int, int, Any]]] = {}
    with AnyReader([path]) as reader:
        assert {c.topic for c in reader.connections} == {r.topic for r in REFERENCE_TOPICS}
        assert reader.message_count == sum(len(t) for t in drive.topics)
        for conn, timestamp, raw in reader.messages():
            msg: Any = reader.deserialize(raw, conn.msgtype)
            names = list(_topic(drive, conn.topic).fields)
            stamp = msg.header.stamp
            got.setdefault(conn.topic, []).append(
                (timestamp, stamp.sec * 10**9 + stamp.nanosec, _fields(msg, names))
            )
    return got


def test_ros1_bag_reads_back_with_rosbags(drive: SimulatedDrive, tmp_path: Path) -> None:
    from rosbags.rosbag1 import Reader

    written = write_drive(drive, tmp_path / "d.bag")
    assert written.format == "ros1"
    _check_messages(drive, _read_rosbags(written.path, drive))
    with Reader(written.path) as reader:
        types = {c.topic: c.msgtype for c in reader.connections}
        assert types["/vehicle/ego"] == "vahead_msgs/msg/EgoState"
        definition = next(c for c in reader.connections if c.topic == "/radar/target").msgdef.data
        assert "MSG: std_msgs/Header" in definition and "uint32 seq" in definition


@pytest.mark.parametrize(
    ("fmt", "storage_suffix"), [("ros2-sqlite3", ".db3"), ("ros2-mcap", ".mcap")]
)
def test_ros2_bags_read_back_with_rosbags(
    drive: SimulatedDrive, tmp_path: Path, fmt: str, storage_suffix: str
) -> None:
    written = write_drive(drive, tmp_path / "bag", fmt)
    assert written.path.is_dir() and (written.path / "metadata.yaml").exists()
    assert [p.suffix for p in written.path.iterdir() if p.name != "metadata.yaml"] == [
        storage_suffix
    ]
    _check_messages(drive, _read_rosbags(written.path, drive))
    assert written.truth_json == tmp_path / "bag.truth.json"


def test_csv_reads_back_with_pandas(drive: SimulatedDrive, tmp_path: Path) -> None:
    written = write_drive(drive, tmp_path / "d.csv")
    table = pd.read_csv(written.path, dtype={"target_id": str, "target_class": str})
    expected = drive.to_frame()
    assert list(table.columns) == list(expected.columns)
    assert len(table) == len(expected)
    for name in expected.columns:
        if not pd.api.types.is_numeric_dtype(expected[name]):
            pd.testing.assert_series_equal(table[name], expected[name], check_dtype=False)
        else:
            np.testing.assert_allclose(table[name], expected[name], rtol=1e-5, atol=1e-9)
    # the sparse layout: a row per distinct stamp, the other sensors' cells empty
    with written.path.open() as f:
        f.readline()
        first = f.readline().rstrip("\n").split(",")
        second = f.readline().rstrip("\n").split(",")
    assert first[0] == "0.00" and all(cell != "" for cell in first[1:3])
    assert second[0] == "0.02" and second[3:7] == ["", "", "", ""]


def test_csv_gz_and_truth_files(drive: SimulatedDrive, tmp_path: Path) -> None:
    written = write_drive(drive, tmp_path / "sub" / "d.csv.gz", gzip_truth_csv=True)
    assert written.format == "csv"
    assert written.truth_json == tmp_path / "sub" / "d.truth.json"
    assert written.truth_csv == tmp_path / "sub" / "d.truth.csv.gz"
    with gzip.open(written.path, "rt") as f:
        assert f.readline().startswith("t_s,ego_speed_mps,road_grade_pct,target_id")
    truth = json.loads(written.truth_json.read_text())
    assert truth["schema"] == "vahead.truth/1"
    assert set(truth["targets"]) == {t.track_id for t in drive.truck_tracks}
    per_step = pd.read_csv(written.truth_csv, dtype={"target_id": str})
    assert len(per_step) == len(drive.t_s)
    np.testing.assert_allclose(per_step["target_speed_mps"], drive.target.speed_mps, atol=5e-5)
    np.testing.assert_array_equal(per_step["ego_coasting"], drive.own.coasting.astype(int))
    np.testing.assert_array_equal(
        per_step["target_full_power"], drive.target.full_power.astype(int)
    )


def test_same_seed_gives_identical_file_bytes(drive: SimulatedDrive, tmp_path: Path) -> None:
    again = simulate(scenario_from_dict(SCENARIO), seed=2)
    for name in ("a.csv", "a.mcap", "a.bag"):
        first = write_drive(drive, tmp_path / "1" / name)
        second = write_drive(again, tmp_path / "2" / name)
        for p, q in zip(first.files, second.files, strict=True):
            assert p.read_bytes() == q.read_bytes(), p.name
    other = write_drive(simulate(scenario_from_dict(SCENARIO), seed=5), tmp_path / "3" / "a.csv")
    assert other.path.read_bytes() != (tmp_path / "1" / "a.csv").read_bytes()


def test_existing_file_is_replaced_and_bag_folder_rewritten(
    drive: SimulatedDrive, tmp_path: Path
) -> None:
    target = tmp_path / "d.mcap"
    target.write_bytes(b"old")
    write_drive(drive, target)
    assert target.read_bytes()[:5] == b"\x89MCAP"
    bag = write_drive(drive, tmp_path / "bag").path
    write_drive(drive, bag)
    assert (bag / "metadata.yaml").exists()
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".vahead-")] == []


def test_format_from_suffix() -> None:
    assert format_for_path("x.csv") == "csv"
    assert format_for_path("x.CSV.gz") == "csv"
    assert format_for_path("x.mcap") == "mcap-ros2"
    assert format_for_path("x.bag") == "ros1"
    assert format_for_path("out/bag") == "ros2-sqlite3"
    assert format_for_path("x.mcap", "mcap-json") == "mcap-json"
    assert truth_paths("a/b.csv.gz") == (Path("a/b.truth.json"), Path("a/b.truth.csv"))
    assert truth_paths("a/bag") == (Path("a/bag.truth.json"), Path("a/bag.truth.csv"))
    with pytest.raises(OutputError, match=r"x\.xyz: cannot tell the format from the suffix"):
        format_for_path("x.xyz")
    with pytest.raises(OutputError, match="unknown format 'hdf5'"):
        format_for_path("x.mcap", "hdf5")
    # a --format that contradicts the name's ending: a ROS 1 bag called .csv is refused
    with pytest.raises(OutputError, match=r"x\.csv: --format ros1 does not write a \.csv"):
        format_for_path("x.csv", "ros1")
    with pytest.raises(OutputError, match=r"--format csv does not write a \.mcap"):
        format_for_path("x.mcap", "csv")
    assert format_for_path("bag", "ros2-mcap") == "ros2-mcap"  # a folder: any bag format


def test_refuses_foreign_folder_and_writes_nothing(drive: SimulatedDrive, tmp_path: Path) -> None:
    folder = tmp_path / "mine"
    folder.mkdir()
    (folder / "notes.txt").write_text("keep me")
    with pytest.raises(OutputError, match="is not a ROS 2 bag; not overwriting"):
        write_drive(drive, folder, "ros2-sqlite3")
    assert [p.name for p in folder.iterdir()] == ["notes.txt"]
    with pytest.raises(OutputError, match="is a folder"):
        write_drive(drive, folder, "csv")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["mine"]


def test_failed_write_leaves_nothing(
    drive: SimulatedDrive, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from vahead_cli.simulate import writers

    def broken(sim: SimulatedDrive, path: Path) -> None:
        path.write_bytes(b"half")
        raise OSError(28, "No space left on device")

    monkeypatch.setitem(writers._WRITERS, "mcap-ros2", broken)
    with pytest.raises(OutputError, match=r"d\.mcap: cannot write the mcap-ros2 log"):
        write_drive(drive, tmp_path / "d.mcap")
    assert list(tmp_path.iterdir()) == []
