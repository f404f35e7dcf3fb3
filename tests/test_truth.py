"""The truth file vahead.truth/1: read, checked, and refused with one line when broken."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from vahead_cli.errors import TruthFileError
from vahead_cli.runfolder.truth import load_truth, truth_for

GOOD = {"schema": "vahead.truth/1", "targets": {"17": {"mass_kg": 21120, "cd": 0.7, "cr": 0.007}}}


def _write(path: Path, text: str | bytes) -> Path:
    if isinstance(text, bytes):
        path.write_bytes(text)
    else:
        path.write_text(text)
    return path


def test_a_good_truth_file_is_read_as_written(tmp_path: Path) -> None:
    path = _write(tmp_path / "t.json", json.dumps(GOOD))
    truth = load_truth(path)
    assert truth_for(truth, "17") == GOOD["targets"]["17"]
    assert truth_for(truth, "18") is None


@pytest.mark.parametrize(
    ("content", "message"),
    [
        (b"\x99\x00\xff binary", "not a text file"),
        (
            '{"schema": "vahead.truth/1", "targets": {"17": {"mass_kg": -21120}}}',
            "mass_kg = -21120",
        ),
        (
            '{"schema": "vahead.truth/1", "targets": {"17": {"mass_kg": 0}}}',
            "expected a number > 0",
        ),
        ('{"schema": "vahead.truth/1", "targets": {"*": {"cd": -0.7}}}', "cd = -0.7"),
        ('{"schema": "vahead.truth/1", "targets": {"17": {"mass_kg": NaN}}}', "NaN is not"),
        ('{"schema": "vahead.truth/1", "targets": {"17": {"max_power_w": Infinity}}}', "Infinity"),
        ('{"schema": "vahead.truth/1", "targets": {"17": {"mass_kg": true}}}', "must be a number"),
        (
            '{"schema": "vahead.truth/1", "targets": {"17": {"mass_kg": "21 t"}}}',
            "must be a number",
        ),
        ('{"schema": "vahead.truth/0", "targets": {}}', "expected schema 'vahead.truth/1'"),
        ("{oops", "not JSON"),
    ],
    ids=[
        "binary",
        "negative",
        "zero",
        "negative-cd",
        "nan",
        "inf",
        "bool",
        "text",
        "schema",
        "json",
    ],
)
def test_a_broken_truth_file_is_refused_naming_it(
    tmp_path: Path, content: str | bytes, message: str
) -> None:
    path = _write(tmp_path / "t.json", content)
    with pytest.raises(TruthFileError) as info:
        load_truth(path)
    assert str(info.value).startswith(str(path)) and message in str(info.value)
    assert "\n" not in str(info.value)


def test_a_missing_truth_file(tmp_path: Path) -> None:
    with pytest.raises(TruthFileError, match="truth file not found"):
        load_truth(tmp_path / "none.json")
