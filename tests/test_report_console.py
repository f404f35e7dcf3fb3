"""The console summary: one line per heavy target, in the order of report.html (issue 20)."""

from __future__ import annotations

import json
from typing import Any

import pytest

from test_report import NA, default_truth, make_results
from test_report_figures import _with_intervals
from vahead_cli.errors import ResultsError
from vahead_cli.report.console import CONSOLE_HEADERS, summary_json, summary_lines
from vahead_cli.runfolder.document import ResultsDocument


def _doc(*, trust: bool) -> dict[str, Any]:
    doc = make_results(truth=default_truth())
    if trust:
        _with_intervals(doc)
    return doc


def _cells(line: str) -> list[str]:
    return line.split()


def _typed(doc: dict[str, Any]) -> ResultsDocument:
    """The document as the job hands it to the console (checked like a read results.json)."""
    return ResultsDocument.from_json(doc)


def test_one_row_per_heavy_target_then_the_rest() -> None:
    doc = _doc(trust=True)
    doc["targets"].insert(1, {**doc["targets"][0], "target_id": "19", "vehicle_class": "car"})
    doc["targets"][1]["estimated"] = False
    lines = summary_lines(_typed(doc))
    assert lines[0].split("  ")[0] == CONSOLE_HEADERS[0]
    assert set(lines[1]) <= {"-", " "}
    assert [line.split()[0] for line in lines[2:4]] == ["17", "23"]
    assert lines[4] == "not estimated (not heavy): 19 (car)"
    assert "target 17: power rests on the prior" in lines
    assert lines[-1] == "warning: radar dropped out for 3.2 s at t = 100 s"


def test_row_holds_mass_interval_power_grade_and_trusted_from() -> None:
    row = summary_lines(_typed(_doc(trust=True)))[2]
    assert row.split() == [
        "17",
        "truck",
        "5–340",
        "s",
        "20.0",
        "5.0–90.0",
        "310",
        f"{310000 / 735.49875:.0f}",
        "3.10",
        "-5.00–40.00",
        "65",
        "prior_dominated",
    ]


def test_unknown_values_are_dashes() -> None:
    row23 = summary_lines(_typed(_doc(trust=False)))[3].split()
    assert row23[:6] == ["23", "truck", "360–595", "s", "44.0", NA]
    assert row23[6:] == [NA] * 6  # power, hp, grade, its interval, trusted from, warnings


def test_no_heavy_target() -> None:
    doc = _doc(trust=False)
    doc["targets"] = []
    doc["warnings"] = []
    assert summary_lines(_typed(doc)) == ["no heavy target estimated in this drive"]


def test_json_summary_is_strict_json_with_nulls() -> None:
    out = summary_json(_typed(_doc(trust=True)))
    text = json.dumps(out, allow_nan=False)
    first = json.loads(text)[0]
    assert first["intervals"]["mass_kg"]["90"] == [5000.0, 90000.0]
    assert first["trusted_from_s"] == 65.0
    assert first["warnings"] == [{"code": "prior_dominated", "message": "power rests on the prior"}]
    plain = summary_json(_typed(_doc(trust=False)))[1]
    assert plain["max_power_w"] is None and plain["trusted_from_s"] is None
    assert plain["intervals"] == {}


def test_the_robust_methods_interval_keys_are_the_90_percent_interval() -> None:
    doc = _doc(trust=False)
    doc["targets"][0]["mass_kg_interval"] = [15000.0, 26000.0]
    (first, _) = summary_json(_typed(doc))
    assert first["intervals"] == {"mass_kg": {"90": [15000.0, 26000.0]}}


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("intervals", {"mass_kg": {"90": [2.0, 1.0]}}, "low above high"),
        ("intervals", {"mass_kg": {"90": "wide"}}, "expected \\[low, high\\]"),
        ("trusted_from_s", "soon", "expected a number"),
        ("warnings", [{"code": "x"}], "expected \\{code, message\\}"),
    ],
)
def test_a_malformed_trust_field_is_one_clear_error(field: str, value: Any, message: str) -> None:
    doc = _doc(trust=False)
    doc["targets"][0][field] = value
    with pytest.raises(ResultsError, match=f"targets\\[0\\].*{message}"):
        summary_lines(_typed(doc))
