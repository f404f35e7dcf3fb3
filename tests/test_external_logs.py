"""Third-party logs (../shared/external): every valid one opens with the message counts its own
metadata declares; every invalid one exits 2 with its reason. Skipped when the folder is absent.
"""

from __future__ import annotations

import sqlite3
from collections import Counter
from collections.abc import Sequence
from pathlib import Path

import pandas as pd
import pytest
from mcap.reader import make_reader

from vahead_cli.cli.main import main
from vahead_cli.readers import TopicRow, inspect_log, read_drive

#: ../shared next to the checkout (a worktree of it may sit one folder deeper).
EXTERNAL = next(
    (
        p / "shared" / "external"
        for p in Path(__file__).resolve().parents[2:4]
        if (p / "shared" / "external").is_dir()
    ),
    Path("absent"),
)

pytestmark = pytest.mark.skipif(not EXTERNAL.is_dir(), reason="../shared/external is absent")


def _metadata(folder: Path) -> dict[str, object]:
    from ruamel.yaml import YAML

    info = YAML(typ="safe").load((folder / "metadata.yaml").read_text())
    return dict(info["rosbag2_bagfile_information"])


def _bag_folders() -> list[Path]:
    if not EXTERNAL.is_dir():
        return []
    return sorted(p.parent for p in (EXTERNAL / "rosbag2").rglob("metadata.yaml"))


def _valid_folders() -> list[Path]:
    return [f for f in _bag_folders() if not _wrong_serialization(f)]


def _wrong_serialization(folder: Path) -> bool:
    topics = _metadata(folder)["topics_with_message_count"]
    assert isinstance(topics, list)
    return any(t["topic_metadata"]["serialization_format"] != "cdr" for t in topics)


def _files(pattern: str) -> list[Path]:
    if not EXTERNAL.is_dir():
        return []
    return sorted(p for p in EXTERNAL.rglob(pattern) if p.stat().st_size > 0)


def _ids(paths: list[Path]) -> list[str]:
    return [str(p.relative_to(EXTERNAL)) for p in paths]


def _counts(rows: Sequence[TopicRow]) -> dict[str, int | None]:
    return {t.name: t.count for t in rows}


@pytest.mark.parametrize("folder", _valid_folders(), ids=_ids(_valid_folders()))
def test_ros2_bag_folders_open_with_the_declared_counts(folder: Path) -> None:
    meta = _metadata(folder)
    declared: Counter[str] = Counter()
    topics = meta["topics_with_message_count"]
    assert isinstance(topics, list)
    for topic in topics:
        declared[topic["topic_metadata"]["name"]] += topic["message_count"]
    report = inspect_log(folder)
    assert _counts(report.topics) == dict(declared)
    assert report.messages == meta["message_count"]
    assert report.format == f"ros2-{meta['storage_identifier']}"


@pytest.mark.parametrize("folder", [f for f in _bag_folders() if _wrong_serialization(f)])
def test_wrong_serialization_format_exits_2(
    folder: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as exit_info:
        main(["inspect", str(folder)])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "wrong_format" in err and "is not supported" in err


def _mcap_statistics(path: Path) -> dict[str, int] | None:
    with path.open("rb") as f:
        summary = make_reader(f).get_summary()
    if summary is None or summary.statistics is None:
        return None
    counts: Counter[str] = Counter()
    for channel in summary.channels.values():
        counts[channel.topic] += summary.statistics.channel_message_counts.get(channel.id, 0)
    return dict(counts)


def _bag_mcaps() -> list[Path]:
    """The MCAP files of ROS 2 bags (the conformance suite has its own test, which reads
    the expected records rather than the library's summary)."""
    return [p for p in _files("*.mcap") if "mcap-conformance" not in p.parts]


@pytest.mark.parametrize("path", _bag_mcaps(), ids=_ids(_bag_mcaps()))
def test_mcap_files_open_with_their_statistics(path: Path) -> None:
    declared = _mcap_statistics(path)
    report = inspect_log(path)
    assert report.format.startswith("mcap")
    if declared is not None:
        assert _counts(report.topics) == declared


def _sqlite_counts(path: Path) -> dict[str, int]:
    db = sqlite3.connect(f"file:{path}?mode=ro", uri=True)
    try:
        names = {i: n for i, n in db.execute("SELECT id, name FROM topics")}
        counts = dict.fromkeys(names.values(), 0)
        for topic_id, count in db.execute(
            "SELECT topic_id, count(*) FROM messages GROUP BY topic_id"
        ):
            counts[names[topic_id]] += count
    finally:
        db.close()
    return counts


@pytest.mark.parametrize("path", _files("*.db3"), ids=_ids(_files("*.db3")))
def test_sqlite3_storage_files_open_with_their_row_counts(path: Path) -> None:
    report = inspect_log(path)
    assert _counts(report.topics) == _sqlite_counts(path)


def _parts_folders() -> list[Path]:
    if not EXTERNAL.is_dir():
        return []
    return sorted(
        p
        for p in (EXTERNAL / "rosbag2").rglob("*")
        if p.is_dir()
        and not (p / "metadata.yaml").exists()
        and any(x.suffix in (".mcap", ".db3") for x in p.iterdir())
    )


@pytest.mark.parametrize("folder", _parts_folders(), ids=_ids(_parts_folders()))
def test_folders_of_split_parts_without_metadata(folder: Path) -> None:
    total: Counter[str] = Counter()
    for part in sorted(folder.iterdir()):
        if part.suffix == ".mcap":
            stats = _mcap_statistics(part)
            assert stats is not None
            total.update(stats)
        elif part.suffix == ".db3":
            total.update(_sqlite_counts(part))
    report = inspect_log(folder)
    assert {k: v for k, v in _counts(report.topics).items() if v} == {
        k: v for k, v in total.items() if v
    }


def _ros1_bags() -> list[Path]:
    return _files("*.bag")


@pytest.mark.parametrize("path", _ros1_bags(), ids=_ids(_ros1_bags()))
def test_ros1_bags_open_with_their_index_counts(path: Path) -> None:
    from rosbags.rosbag1 import Reader

    with Reader(path) as reader:
        declared = {name: info.msgcount for name, info in reader.topics.items()}
    report = inspect_log(path)
    assert _counts(report.topics) == declared
    if path.name.startswith("example") and "unsorted" not in path.name:
        assert report.messages == 8647  # rosbag.js fixtures: the same 8 647 messages


def test_zero_byte_bag_exits_2(capsys: pytest.CaptureFixture[str]) -> None:
    path = EXTERNAL / "rosbagjs" / "empty-file.bag"
    if not path.exists():
        pytest.skip("empty-file.bag absent")
    with pytest.raises(SystemExit) as exit_info:
        main(["inspect", str(path)])
    assert exit_info.value.code == 2
    assert "empty-file.bag: empty file (0 bytes)" in capsys.readouterr().err


TURTLE_MAP = """
[signals.ego_speed_mps]
topic = "/turtle1/pose"
field = "linear_velocity"
scale = 0.25
offset = 5.0
[signals.target_range_m]
topic = "/turtle2/pose"
field = "/x"
[signals.target_range_rate_mps]
topic = "/turtle2/pose"
field = "linear_velocity"
[signals.target_id]
topic = "/turtle2/color_sensor"
field = "r"
[signals.road_grade_pct]
topic = "/turtle1/pose"
field = "theta"
[signals.ego_engine_speed_rpm]
topic = "/tf"
field = "transforms[-1].transform.translation.x"
"""


def test_uncompressed_bz2_and_lz4_bags_give_one_frame(tmp_path: Path) -> None:
    names = ("example.bag", "example-bz2.bag", "example-lz4.bag")
    paths = [EXTERNAL / "rosbagjs" / n for n in names]
    if not all(p.exists() for p in paths):
        pytest.skip("rosbag.js example bags absent")
    smap = tmp_path / "turtle.toml"
    smap.write_text(TURTLE_MAP)
    frames = [read_drive([p], signal_map=smap) for p in paths]
    assert len(frames[0].data) > 400 and frames[0].meta.format == "ros1"
    assert frames[0].data["target_id"].notna().all()
    for other in frames[1:]:
        pd.testing.assert_frame_equal(frames[0].data, other.data)


def test_same_bag_in_sqlite3_and_mcap_storage_gives_one_frame(tmp_path: Path) -> None:
    root = EXTERNAL / "rosbag2" / "rosbag2_py" / "test" / "resources"
    folders = [root / "sqlite3" / "wbag", root / "mcap" / "wbag"]
    if not all(f.exists() for f in folders):
        pytest.skip("wbag absent")
    smap = tmp_path / "m.toml"
    smap.write_text(
        "\n".join(
            f'[signals.{n}]\ntopic = "{t}"\nfield = "data"'
            for n, t in (("target_id", "AAA"), ("target_class", "BBB"))
        )
    )
    merged = [inspect_log(f, smap) for f in folders]
    for report in merged:
        cover = {c.signal: c for c in report.coverage}
        assert cover["target_id"].status == "ok" and cover["target_id"].values == 804
        assert cover["target_class"].values == 742
