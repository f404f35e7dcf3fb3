"""The typed results.json: every plausible document reads back as written, and a document
that breaks the schema is refused with one line naming the value."""

from __future__ import annotations

import dataclasses
import json
import math
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vahead_cli.errors import ResultsError
from vahead_cli.estimation.types import WarningRecord
from vahead_cli.runfolder.document import (
    INTERVAL_LEVELS,
    METHOD_FIELDS,
    CoastingRecord,
    CriticalGrade,
    FullPowerRecord,
    Interval,
    ResultsDocument,
    TargetRecord,
)
from vahead_cli.runfolder.files import json_text
from vahead_cli.runfolder.truth import TargetTruth, TruthDocument

finite = st.floats(allow_nan=False, allow_infinity=False, width=64)
known = st.none() | finite
positive = st.none() | st.floats(min_value=1.0, max_value=1e6)
text = st.text(min_size=1, max_size=8)
intervals = st.builds(Interval, low=finite, high=finite)
json_values = st.none() | st.booleans() | st.integers(-1000, 1000) | finite | text
json_values = json_values | st.lists(json_values, max_size=3)

#: The method keys with a typed field and a strategy for each.
TYPED: dict[str, st.SearchStrategy[Any]] = {
    "method": st.none() | st.sampled_from(["vahead", "slettengren"]),
    "c_air": known,
    "c_r": known,
    "force_per_mass_max_mps2": known,
    "mass_kg_interval": st.none() | intervals,
    "max_power_w_interval": st.none() | intervals,
    "intervals": st.none()
    | st.dictionaries(
        st.sampled_from(["mass_kg", "max_power_w", "c_air", "critical_grade_pct"]),
        st.dictionaries(st.sampled_from(INTERVAL_LEVELS), intervals, max_size=2),
        max_size=4,
    ),
    "trusted_from_s": known,
    "warnings": st.none()
    | st.lists(st.builds(WarningRecord, code=text, message=text), max_size=2).map(tuple),
}
assert set(TYPED) == set(METHOD_FIELDS)


@st.composite
def targets(draw: st.DrawFn) -> TargetRecord:
    """A target with the method keys a method may write, in some order, null ones included."""
    typed = draw(st.lists(st.sampled_from(METHOD_FIELDS), unique=True))
    extra = draw(
        st.dictionaries(
            st.sampled_from(["inertia_factor", "accepted_coasts", "c_air_interval"]), json_values
        )
    )
    keys = draw(st.permutations([*typed, *extra]))
    return TargetRecord(
        target_id=draw(text),
        vehicle_class=draw(st.none() | st.sampled_from(["truck", "bus", "car"])),
        t_start_s=draw(finite),
        t_end_s=draw(finite),
        estimated=draw(st.booleans()),
        mass_kg=draw(positive),
        max_force_n=draw(known),
        max_power_w=draw(known),
        critical_grade=CriticalGrade(estimated=draw(known), measured=draw(known)),
        time_to_first_mass_s=draw(known),
        time_to_first_power_s=draw(known),
        coasting_intervals=tuple(draw(st.lists(st.builds(
            CoastingRecord, t_start_s=finite, t_end_s=finite, kappa_mean=known,
            accepted=st.booleans(), mass_kg=known), max_size=3))),
        full_power_intervals=tuple(draw(st.lists(st.builds(
            FullPowerRecord, t_start_s=finite, t_end_s=finite, max_force_n=known), max_size=2))),
        **{key: draw(TYPED[key]) for key in typed},
        extra=extra,
        method_keys=tuple(keys),
    )  # fmt: skip


truths = st.none() | st.dictionaries(
    st.sampled_from(["*", "17", "23"]),
    st.builds(TargetTruth, mass_kg=positive, max_power_w=positive, cd=positive),
    max_size=2,
).map(TruthDocument.of)
documents = st.builds(
    ResultsDocument,
    input=st.lists(text, max_size=2).map(tuple),
    vahead_version=st.none() | text,
    method=st.none() | st.sampled_from(["thesis", "vahead"]),
    detector=st.none() | st.sampled_from(["thesis", "slettengren"]),
    subject=st.none() | st.sampled_from(["targets", "own"]),
    params=st.dictionaries(text, json_values, max_size=3),
    vehicle_file=st.none() | text,
    drive=st.fixed_dictionaries({"duration_s": finite, "format": st.none() | text}),
    warnings=st.lists(text, max_size=2).map(tuple),
    targets=st.lists(targets(), max_size=3).map(tuple),
    truth=truths,
)


@settings(max_examples=150, deadline=None)
@given(documents)
def test_every_document_reads_back_as_written(doc: ResultsDocument) -> None:
    text = json_text(doc.to_json())
    back = ResultsDocument.from_json(json.loads(text), where="r.json")
    assert back == doc
    assert json_text(back.to_json()) == text


@settings(max_examples=50, deadline=None)
@given(targets())
def test_the_method_keys_follow_the_common_ones_in_their_order(target: TargetRecord) -> None:
    assert list(target.to_json())[13:] == list(target.method_keys)


def _target(**changes: Any) -> dict[str, Any]:
    record = TargetRecord(
        target_id="7",
        vehicle_class="truck",
        t_start_s=10.0,
        t_end_s=110.0,
        mass_kg=30000.0,
        critical_grade=CriticalGrade(estimated=2.0, measured=2.5),
        coasting_intervals=(
            CoastingRecord(t_start_s=20, t_end_s=40, kappa_mean=-1e-4, accepted=True, mass_kg=3e4),
        ),
        full_power_intervals=(FullPowerRecord(t_start_s=70, t_end_s=80, max_force_n=15000),),
    )
    return {**record.to_json(), **changes}


def test_a_target_without_samples_has_nan_bounds_written_as_null() -> None:
    raw = _target(t_start_s=None, t_end_s=None, target_id=12)
    (t,) = ResultsDocument.from_json({"schema": "vahead.results/1", "targets": [raw]}).targets
    assert t.target_id == "12" and math.isnan(t.t_start_s) and math.isnan(t.t_end_s)
    assert t.to_json()["t_start_s"] is None and t.to_json()["t_end_s"] is None


def test_a_robust_target_reads_its_typed_keys() -> None:
    raw = _target(method="vahead", mass_kg_interval=[25000, 35000], trusted_from_s=40,
                  inertia_factor=1.05, max_power_w_interval=[1e5, None])  # fmt: skip
    t = TargetRecord.from_json(raw, "r.json: targets[0]")
    assert t.method == "vahead" and t.mass_kg_interval == Interval(low=25000.0, high=35000.0)
    assert t.max_power_w_interval is None and t.trusted_from_s == 40.0
    assert t.extra == {"inertia_factor": 1.05}
    assert t.critical_grade_pct_estimated == 2.0 and t.critical_grade_pct_measured == 2.5
    assert list(t.to_json())[13:] == ["method", "mass_kg_interval", "trusted_from_s",
                                      "inertia_factor", "max_power_w_interval"]  # fmt: skip


def test_new_optional_keys_are_written_only_when_given() -> None:
    plain = TargetRecord.from_json(_target(), "t")
    assert "intervals" not in plain.to_json() and "warnings" not in plain.to_json()
    given_ = dataclasses.replace(
        plain,
        intervals={"mass_kg": {"90": Interval(low=2e4, high=4e4)}},
        warnings=(WarningRecord(code="prior_dominated", message="the prior decides"),),
    )
    doc = given_.to_json()
    assert doc["intervals"] == {"mass_kg": {"90": [2e4, 4e4]}}
    assert doc["warnings"] == [{"code": "prior_dominated", "message": "the prior decides"}]


@pytest.mark.parametrize(
    ("changes", "fragment"),
    [
        ({"mass_kg": "heavy"}, "targets[0].mass_kg is 'heavy', expected a number or null"),
        ({"mass_kg": True}, "targets[0].mass_kg is True"),
        ({"mass_kg": -5}, "targets[0].mass_kg is -5, expected a positive number or null"),
        ({"mass_kg": 0}, "targets[0].mass_kg is 0, expected a positive"),
        ({"target_id": None}, "targets[0].target_id is missing"),
        ({"target_id": ""}, "targets[0].target_id is missing"),
        ({"critical_grade_pct": 3.0}, "critical_grade_pct is float, expected an object"),
        ({"coasting_intervals": {"a": 1}}, "coasting_intervals is dict"),
        ({"coasting_intervals": [{"t_end_s": 1}]}, "coasting_intervals[0].t_start_s is None"),
        ({"coasting_intervals": [{"t_start_s": 0, "t_end_s": 1, "accepted": 1}]}, "accepted is 1"),
        ({"full_power_intervals": [3]}, "full_power_intervals[0] is int"),
        ({"estimated": "yes"}, "estimated is 'yes'"),
        ({"mass_kg_interval": [1.0]}, "mass_kg_interval is [1.0]"),
        ({"intervals": {"mass_kg": {"95": [1, 2]}}}, "intervals.mass_kg has level '95'"),
        ({"warnings": ["odd"]}, "warnings[0] is str, expected an object"),
        ({"warnings": [{"code": "x"}]}, "warnings[0] is {'code': 'x'}, expected {code, message}"),
    ],
)
def test_a_target_of_the_wrong_shape_is_refused(changes: dict[str, Any], fragment: str) -> None:
    with pytest.raises(ResultsError) as info:
        ResultsDocument.from_json(
            {"schema": "vahead.results/1", "targets": [_target(**changes)]}, where="r.json"
        )
    assert str(info.value).startswith("r.json: targets[0]") and fragment in str(info.value)
    assert "\n" not in str(info.value)


@pytest.mark.parametrize(
    ("raw", "fragment"),
    [
        ([], "top level is list, expected an object"),
        ({"schema": "vahead.results/0", "targets": []}, "schema is 'vahead.results/0'"),
        ({"schema": "vahead.results/1"}, "key 'targets' missing"),
        ({"schema": "vahead.results/1", "targets": {}}, "targets is dict, expected a list"),
        ({"schema": "vahead.results/1", "targets": [], "warnings": [1]}, "'warnings' is [1]"),
        ({"schema": "vahead.results/1", "targets": [], "params": 3}, "params is int"),
        (
            {"schema": "vahead.results/1", "targets": [], "drive": {"duration_s": "1 h"}},
            "drive.duration_s is '1 h'",
        ),
        (
            {"schema": "vahead.results/1", "targets": [], "truth": {"targets": {}}},
            "truth: expected schema 'vahead.truth/1', found None",
        ),
    ],
)
def test_a_document_of_the_wrong_shape_is_refused(raw: Any, fragment: str) -> None:
    with pytest.raises(ResultsError) as info:
        ResultsDocument.from_json(raw, where="r.json")
    assert fragment in str(info.value)


def test_an_old_document_reads_with_what_it_has() -> None:
    doc = ResultsDocument.from_json(
        {"schema": "vahead.results/1", "input": "a.mcap", "targets": [_target()], "truth": None}
    )
    assert doc.input == ("a.mcap",) and doc.method is None and doc.subject is None
    assert doc.truth is None and doc.duration_s is None and doc.targets[0].estimated
