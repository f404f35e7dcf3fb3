"""ROS 1 and ROS 2 bags via rosbags: inputs, compression, missing index, QoS mismatch,
definitions that do not parse, bags without embedded definitions."""

from __future__ import annotations

import sqlite3
from pathlib import Path

import numpy as np
import pytest

from _helpers import assert_same_frame
from test_readers_logs import (
    Sample,
    typestore,
    write_drive_as,
    write_ros1_bag,
    write_ros2_bag,
)
from vahead_cli.errors import CorruptLogError, InputFileError
from vahead_cli.frame.drive import DriveFrame
from vahead_cli.messages import RADAR
from vahead_cli.readers import inspect_log, read_drive

DURATION_S = 8.0


@pytest.mark.parametrize("compression", ["bz2", "lz4"])
def test_compressed_ros1_bags(
    compression: str, samples: list[Sample], reference: DriveFrame, tmp_path: Path
) -> None:
    path = write_ros1_bag(tmp_path / f"{compression}.bag", samples, compression)
    assert_same_frame(read_drive([path]), reference)
    assert inspect_log(path).compression == compression


def test_ros1_bag_without_index(samples: list[Sample], tmp_path: Path) -> None:
    path = write_ros1_bag(tmp_path / "d.bag", samples)
    data = bytearray(path.read_bytes())
    at = data.index(b"index_pos=") + len(b"index_pos=")
    data[at : at + 8] = bytes(8)  # as a recorder leaves it when it dies before closing
    broken = tmp_path / "unindexed.bag"
    broken.write_bytes(bytes(data))
    with pytest.raises(CorruptLogError) as err:
        read_drive([broken])
    assert "unindexed.bag: ROS 1 bag without index" in str(err.value)
    assert "rosbag reindex" in str(err.value)


def test_zero_byte_bag(tmp_path: Path) -> None:
    path = tmp_path / "empty.bag"
    path.write_bytes(b"")
    with pytest.raises(InputFileError, match=r"empty\.bag: empty file"):
        read_drive([path])


@pytest.mark.parametrize("storage", ["sqlite3", "mcap"])
def test_ros2_bag_as_folder_metadata_or_storage_file(
    storage: str, samples: list[Sample], reference: DriveFrame, tmp_path: Path
) -> None:
    folder = write_drive_as(f"ros2-{storage}", tmp_path, samples)
    assert_same_frame(read_drive([folder / "metadata.yaml"]), reference)
    storage_file = next(folder.glob("*.db3" if storage == "sqlite3" else "*.mcap"))
    frame = read_drive([storage_file])
    assert_same_frame(frame, reference)
    expected = "ros2-sqlite3" if storage == "sqlite3" else "mcap-ros2"
    assert frame.meta.format == expected


QOS = (
    '"- history: 3\\n  depth: 0\\n  reliability: 1\\n  durability: 2\\n  deadline:\\n'
    "    sec: 0\\n    nsec: 0\\n  lifespan:\\n    sec: 0\\n    nsec: 0\\n  liveliness: 1\\n"
    "  liveliness_lease_duration:\\n    sec: 0\\n    nsec: 0\\n"
    '  avoid_ros_namespace_conventions: false"'
)


@pytest.mark.parametrize("storage", ["sqlite3", "mcap"])
def test_metadata_qos_that_differs_from_the_storage(
    storage: str, samples: list[Sample], reference: DriveFrame, tmp_path: Path
) -> None:
    from rosbags.highlevel import AnyReader

    folder = write_ros2_bag(tmp_path / "bag", samples, storage)
    meta = folder / "metadata.yaml"
    text = meta.read_text()
    radar = text.index(f"name: {RADAR.topic}")
    start = text.index("offered_qos_profiles: []", radar)
    meta.write_text(text[:start] + f"offered_qos_profiles: {QOS}" + text[start + 24 :])
    with AnyReader([folder]) as reader:  # the pitfall itself
        radar_conns = [c for c in reader.connections if c.topic == RADAR.topic]
        assert radar_conns[0].msgcount > 0
        assert sum(1 for _ in reader.messages(connections=radar_conns)) == 0
    frame = read_drive([folder])
    assert_same_frame(frame, reference)
    report = inspect_log(folder)
    radar_row = next(t for t in report.topics if t.name == RADAR.topic)
    assert radar_row.count == sum(1 for s in samples if s.topic == RADAR.topic)
    assert any("read the storage files directly" in n for n in report.notes)


def test_a_definition_that_does_not_parse(
    samples: list[Sample], reference: DriveFrame, tmp_path: Path
) -> None:
    """A service-event channel (.srv definition) makes AnyReader refuse the whole bag; the
    other channels must still be read."""
    from rosbags.rosbag2 import Writer

    from vahead_cli.messages import REFERENCE_TOPICS

    store = typestore(ros1=False)
    path = tmp_path / "svc"
    refs = {r.topic: r for r in REFERENCE_TOPICS}
    from test_readers_logs import rosbags_message

    with Writer(path, version=9) as writer:
        conns = {t: writer.add_connection(t, r.msgtype, typestore=store) for t, r in refs.items()}
        svc = writer.add_connection(
            "/add/_service_event",
            "example_interfaces/srv/AddTwoInts_Event",
            msgdef="int64 a\nint64 b\n---\nint64 sum\n",
            rihs01="RIHS01_" + "0" * 64,
        )
        for i, s in enumerate(samples):
            ref = refs[s.topic]
            data = store.serialize_cdr(rosbags_message(store, s, ref, ros1=False), ref.msgtype)
            writer.write(conns[s.topic], s.log_ns, data)
            if i % 100 == 0:
                writer.write(svc, s.log_ns, b"\x00\x01\x00\x00" + bytes(24))
    assert_same_frame(read_drive([path]), reference)
    report = inspect_log(path)
    row = next(t for t in report.topics if t.name == "/add/_service_event")
    assert row.count == len(range(0, len(samples), 100))
    assert any("definition does not parse" in n for n in report.notes)


def test_bag_without_embedded_definitions_uses_the_default_typestore(tmp_path: Path) -> None:
    """Old sqlite3 bags store no definitions: standard types decode from the typestore."""
    from rosbags.rosbag2 import Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE)
    float64 = store.types["std_msgs/msg/Float64"]
    string = store.types["std_msgs/msg/String"]
    path = tmp_path / "old"
    t = np.arange(0.0, 5.0, 0.05)
    topics = {
        "/speed": ("std_msgs/msg/Float64", lambda x: float64(data=20.0 + x)),
        "/range": ("std_msgs/msg/Float64", lambda x: float64(data=40.0 - x)),
        "/rate": ("std_msgs/msg/Float64", lambda x: float64(data=-1.0)),
        "/grade": ("std_msgs/msg/Float64", lambda x: float64(data=0.5 * x)),
        "/id": ("std_msgs/msg/String", lambda x: string(data="9")),
    }
    with Writer(path, version=9) as writer:
        conns = {k: writer.add_connection(k, v[0], typestore=store) for k, v in topics.items()}
        for x in t:
            for k, (typ, make) in topics.items():
                writer.write(conns[k], 10**18 + round(x * 1e9), store.serialize_cdr(make(x), typ))
    db = sqlite3.connect(next(path.glob("*.db3")))
    db.execute("DELETE FROM message_definitions")
    db.commit()
    db.close()
    smap = tmp_path / "m.toml"
    smap.write_text(
        "".join(
            f'[signals.{n}]\ntopic = "{tp}"\nfield = "data"\n'
            for n, tp in (
                ("ego_speed_mps", "/speed"),
                ("target_range_m", "/range"),
                ("target_range_rate_mps", "/rate"),
                ("road_grade_pct", "/grade"),
                ("target_id", "/id"),
            )
        )
    )
    frame = read_drive([path], signal_map=smap)
    np.testing.assert_allclose(frame.column("ego_speed_mps"), 20.0 + frame.t_s, atol=1e-9)
    np.testing.assert_allclose(frame.column("road_grade_pct"), 0.5 * frame.t_s, atol=1e-9)
    assert (frame.data["target_id"] == "9").all()
