"""Log discovery shared by batch and regress (``vahead_cli.apps.logs``): names, truth, walks."""

from __future__ import annotations

from pathlib import Path

import pytest

from vahead_cli.apps import batch, regress
from vahead_cli.apps.logs import LOG_NAME_SUFFIXES, log_stem, truth_beside, walk_logs
from vahead_cli.errors import InputFileError
from vahead_cli.readers.detect import LOG_SUFFIXES, detect_format

ASC_TEXT = "date Mon Jan 1 00:00:00.000 2024\nbase hex  timestamps absolute\n"
CANDUMP_TEXT = "(1436509052.249713) can0 18FEF100#FFFFFFFFFFFFFFFF\n"


def _log_kinds(root: Path) -> dict[str, Path]:
    """One log of every kind, each with its truth file beside it."""
    kinds = {
        "mcap": root / "a.mcap",
        "bag": root / "b.bag",
        "csv": root / "c.csv",
        "csv.gz": root / "d.csv.gz",
        "csv.zst": root / "e.csv.zst",
        "mf4": root / "f.MF4",
        "blf": root / "g.blf",
        "asc": root / "h.asc",
        "log": root / "i.log",
        "ros2": root / "j_bag",
    }
    for kind, path in kinds.items():
        if kind == "ros2":
            path.mkdir()
            (path / "metadata.yaml").write_text("rosbag2_bagfile_information: {}\n")
        else:
            path.write_text({"asc": ASC_TEXT, "log": CANDUMP_TEXT}.get(kind, "x\n"))
        (root / f"{path.name.split('.')[0]}.truth.json").write_text("{}")
    return kinds


def test_one_suffix_list_built_on_the_readers() -> None:
    assert set(LOG_SUFFIXES) <= set(LOG_NAME_SUFFIXES)
    assert {".csv.gz", ".csv.zst", ".log", ".tsv"} <= set(LOG_NAME_SUFFIXES)
    lengths = [len(s) for s in LOG_NAME_SUFFIXES]
    assert lengths == sorted(lengths, reverse=True)  # ``.csv.gz`` is tried before ``.csv``
    assert log_stem("drive42.csv.zst") == "drive42" and log_stem("drive42.MF4") == "drive42"
    assert log_stem("rosbag2_x") == "rosbag2_x"


def test_truth_beside_every_log_kind(tmp_path: Path) -> None:
    kinds = _log_kinds(tmp_path)
    for kind, path in kinds.items():
        truth = truth_beside(path)
        assert truth is not None and truth.name == f"{path.name.split('.')[0]}.truth.json", kind
    assert truth_beside(tmp_path / "other.csv") is None


def test_batch_and_regress_find_the_same_logs(tmp_path: Path) -> None:
    kinds = _log_kinds(tmp_path)
    (tmp_path / "notes.log").write_text("just some text\n")  # a text log, not a CAN log
    (tmp_path / "key.asc").write_text("-----BEGIN PGP SIGNATURE-----\n")
    assert detect_format(kinds["asc"]) == "asc" and detect_format(kinds["log"]) == "candump"
    walked = sorted(p.name for p in walk_logs(tmp_path))
    assert walked == sorted(p.name for p in kinds.values())
    found = regress.discover_logs([tmp_path])
    assert sorted(p.name for p in found.logs) == walked and found.orphan_truths == ()
    in_batch = batch.discover_logs([tmp_path])
    assert sorted(Path(x.log).name for x in in_batch) == walked


def test_regress_reports_a_truth_file_without_its_log(tmp_path: Path) -> None:
    (tmp_path / "a.csv").write_text("x\n")
    (tmp_path / "a.truth.json").write_text("{}")
    (tmp_path / "gone.truth.json").write_text("{}")
    found = regress.discover_logs([tmp_path])
    assert [p.name for p in found.logs] == ["a.csv"]
    assert [p.name for p in found.orphan_truths] == ["gone.truth.json"]
    with pytest.raises(InputFileError, match="no such folder"):
        regress.discover_logs([tmp_path / "absent"])
