"""The truth file vahead.truth/1: read, checked, and refused with one line when broken."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from vahead_cli.errors import ResultsError, TruthFileError
from vahead_cli.runfolder.truth import TargetTruth, TruthDocument, load_truth, truth_for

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
    assert truth_for(truth.targets, "17") == TargetTruth(mass_kg=21120, cd=0.7, cr=0.007)
    assert truth_for(truth.targets, "18") is None
    assert truth.to_json() == GOOD


def test_the_star_entry_applies_to_every_other_target() -> None:
    truth = {"5": TargetTruth(mass_kg=10.0), "*": TargetTruth(mass_kg=99.0)}
    assert truth_for(truth, "5") == TargetTruth(mass_kg=10.0)
    assert truth_for(truth, "6") == TargetTruth(mass_kg=99.0)
    assert truth_for({"5": TargetTruth(mass_kg=1.0)}, "6") is None


def test_other_keys_are_kept_as_the_file_has_them(tmp_path: Path) -> None:
    doc = {"schema": "vahead.truth/1", "seed": 3,
           "targets": {"17": {"name": "lead", "mass_kg": 21120, "coast_mode": "freewheel",
                              "critical_grade_pct": None, "c_air": 1.8e-4}}}  # fmt: skip
    truth = load_truth(_write(tmp_path / "t.json", json.dumps(doc)))
    assert truth.targets == {"17": TargetTruth(mass_kg=21120.0, c_air=1.8e-4)}
    assert json.dumps(truth.to_json()) == json.dumps(doc)


def test_a_document_of_typed_targets_reads_back_the_same() -> None:
    truth = TruthDocument.of({"*": TargetTruth(mass_kg=4e4, max_power_w=3e5)})
    assert truth.to_json() == {
        "schema": "vahead.truth/1",
        "targets": {"*": {"mass_kg": 4e4, "max_power_w": 3e5}},
    }
    assert TruthDocument.from_json(truth.to_json(), where="x") == truth


def test_a_truth_inside_results_json_is_refused_as_a_results_error() -> None:
    with pytest.raises(ResultsError, match=r"r\.json: truth: target '1' mass_kg must be"):
        TruthDocument.from_json(
            {"schema": "vahead.truth/1", "targets": {"1": {"mass_kg": "x"}}}, where="r.json: truth"
        )
    with pytest.raises(ResultsError, match=r"expected schema 'vahead\.truth/1', found 'other'"):
        TruthDocument.from_json({"schema": "other", "targets": {}}, where="r.json: truth")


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
        ("{oops", "not valid JSON at line 1"),
        ('{"schema": "vahead.truth/1", "targets": [17]}', "'targets' must be an object"),
        ('{"schema": "vahead.truth/1", "targets": {"17": 21120}}', "target '17' is int"),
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
        "targets-list",
        "entry-number",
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
