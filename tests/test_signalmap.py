"""The signal map (TOML) and field paths: parsing, checks, messages, resolution."""

from __future__ import annotations

import dataclasses
import string
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vahead_cli.errors import SignalMapError
from vahead_cli.frame.schema import CANONICAL_NAMES
from vahead_cli.messages import BUILTIN_FIELDS
from vahead_cli.readers import builtin_signal_map, load_signal_map
from vahead_cli.readers.fieldpath import field_names, parse_field_path, resolve


def write_map(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "map.toml"
    path.write_text(text)
    return path


def test_builtin_map_reads_reference_topics_and_canonical_columns() -> None:
    smap = builtin_signal_map()
    assert smap.builtin and smap.source == "builtin" and smap.time == "log"
    assert set(smap.signals) == set(CANONICAL_NAMES)
    for name, spec in smap.signals.items():
        assert spec.column == name
        if name in BUILTIN_FIELDS:
            topic, field = BUILTIN_FIELDS[name]
            assert spec.topic == topic
            assert spec.field is not None and spec.field.text == field
        else:
            assert spec.topic is None and spec.field is None
    assert load_signal_map(None) == smap


def test_full_map_with_every_key(tmp_path: Path) -> None:
    path = write_map(
        tmp_path,
        """
time = "header"
[signals.ego_speed_mps]
topic = "/vehicle/twist"
field = "twist.linear.x"
scale = 0.277778
offset = -0.5
time = "log"
align = "nearest"
tolerance_s = 0.4
[signals.target_id]
topic = "/radar/tracks"
field = "tracks[-1].id"
align = "hold"
[signals.target_range_m]
column = "radar_dist"
[csv]
time_column = "time_ms"
time_scale = 1e-3
""",
    )
    smap = load_signal_map(path)
    assert not smap.builtin and smap.source == str(path)
    # the map's time = "header" applies to its own signals; the built-in ones keep "log"
    assert smap.time_of(smap.signals["target_id"]) == "header"
    assert smap.time_of(smap.signals["ego_mass_kg"]) == "log"
    assert smap.origin("ego_mass_kg") == "builtin" and smap.origin("target_id") == str(path)
    speed = smap.signals["ego_speed_mps"]
    assert (speed.topic, speed.scale, speed.offset, speed.align) == (
        "/vehicle/twist",
        0.277778,
        -0.5,
        "nearest",
    )
    assert speed.tolerance_s == 0.4 and smap.time_of(speed) == "log"
    assert speed.field is not None and speed.field.steps == ("twist", "linear", "x")
    target = smap.signals["target_id"]
    assert target.field is not None and target.field.steps == ("tracks", -1, "id")
    assert smap.time_of(target) == "header"
    assert smap.signals["target_range_m"].column == "radar_dist"
    assert smap.csv.time_column == "time_ms" and smap.csv.time_scale == 1e-3
    assert [s.topic for s in smap.user_signals() if s.topic] == ["/vehicle/twist", "/radar/tracks"]
    assert {"/vehicle/twist", "/radar/tracks", "/vehicle/ego"} <= set(smap.topics())


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ('[signals.ego_speed]\ntopic = "/a"\nfield = "x"', "unknown signal [signals.ego_speed]"),
        ('[signals.ego_speed_mps]\ntopic = "/a"\nfield = "x"\nunit = "m/s"', "unknown key 'unit'"),
        ('frequency = 20\n[signals.ego_speed_mps]\ncolumn = "v"', "unknown key 'frequency'"),
        ('[signals.ego_speed_mps]\ncolumn = "v"\n[csv]\nsep = ";"', "unknown key 'sep' in [csv]"),
    ],
)
def test_unknown_names_and_keys_name_the_file_and_list_the_valid(
    tmp_path: Path, text: str, expected: str
) -> None:
    path = write_map(tmp_path, text)
    with pytest.raises(SignalMapError) as err:
        load_signal_map(path)
    message = str(err.value)
    assert str(path) in message and expected in message
    if "unknown signal" in expected:
        assert "ego_speed_mps" in message and "target_range_m" in message
    else:
        assert "valid keys:" in message


@pytest.mark.parametrize(
    ("body", "expected"),
    [
        ('topic = "/a"', "needs both topic and field; field is missing"),
        ('field = "x"', "needs both topic and field; topic is missing"),
        ("scale = 2.0", "names no source"),
        ('column = "v"\nalign = "spline"', "expected one of linear, hold, nearest"),
        ('column = "v"\ntime = "wall"', 'expected "log" or "header"'),
        ('column = "v"\ntolerance_s = 0', "expected > 0 s"),
        ('column = "v"\ntolerance_s = -1.5', "expected > 0 s"),
        ('column = "v"\nscale = "3.6"', "expected a finite number"),
        ('column = "v"\nscale = true', "expected a finite number"),
        ('column = "v"\noffset = nan', "expected a finite number"),
        ('column = "v"\nscale = 0', "scale = 0 makes every value the offset"),
        ('column = ""', "expected a non-empty string"),
        ('topic = "/a"\nfield = "x..y"', "does not start with a field name"),
        ('topic = "/a"\nfield = "x[a]"', "expected an index"),
    ],
)
def test_bad_values_are_rejected(tmp_path: Path, body: str, expected: str) -> None:
    path = write_map(tmp_path, f"[signals.ego_speed_mps]\n{body}\n")
    with pytest.raises(SignalMapError, match=r"signals\.ego_speed_mps") as err:
        load_signal_map(path)
    assert expected in str(err.value)


def test_text_signals_cannot_scale_or_interpolate(tmp_path: Path) -> None:
    scaled = write_map(tmp_path, '[signals.target_id]\ncolumn = "id"\nscale = 2.0\n')
    with pytest.raises(SignalMapError, match="is text; scale and offset do not apply"):
        load_signal_map(scaled)
    linear = write_map(tmp_path, '[signals.target_class]\ncolumn = "c"\nalign = "linear"\n')
    with pytest.raises(SignalMapError, match="cannot interpolate text"):
        load_signal_map(linear)


def test_csv_time_scale_must_be_positive(tmp_path: Path) -> None:
    path = write_map(tmp_path, '[signals.ego_speed_mps]\ncolumn = "v"\n[csv]\ntime_scale = 0\n')
    with pytest.raises(SignalMapError, match=r"time_scale = 0\.0"):
        load_signal_map(path)


def test_missing_unreadable_and_non_toml_files(tmp_path: Path) -> None:
    with pytest.raises(SignalMapError, match="signal map not found"):
        load_signal_map(tmp_path / "nope.toml")
    broken = write_map(tmp_path, "[signals.ego_speed_mps\ncolumn = 'v'\n")
    with pytest.raises(SignalMapError, match="not valid TOML") as err:
        load_signal_map(broken)
    assert err.value.__cause__ is not None
    empty = write_map(tmp_path, 'time = "log"\n')
    with pytest.raises(SignalMapError, match=r"no \[signals.<name>\] tables"):
        load_signal_map(empty)


# --- field paths ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("text", "steps"),
    [
        ("speed_mps", ("speed_mps",)),
        ("twist.linear.x", ("twist", "linear", "x")),
        ("tracks[0].id", ("tracks", 0, "id")),
        ("tracks[-1].id", ("tracks", -1, "id")),
        ("m[2][-3]", ("m", 2, -3)),
        ("/twist/linear/x", ("twist", "linear", "x")),
        ("/tracks[-1]/id", ("tracks", -1, "id")),
        ("/tracks/-1/id", ("tracks", -1, "id")),
        ("/tracks/0/id", ("tracks", 0, "id")),
    ],
)
def test_field_path_forms(text: str, steps: tuple[str | int, ...]) -> None:
    assert parse_field_path(text).steps == steps


@pytest.mark.parametrize("text", ["", "  ", ".x", "x.", "1abc", "x[", "x[1", "x]1", "/", "a//b"])
def test_invalid_field_paths(text: str) -> None:
    with pytest.raises(SignalMapError):
        parse_field_path(text)


names = st.text(alphabet=string.ascii_lowercase + "_", min_size=1, max_size=8)
steps_strategy = st.lists(
    st.tuples(names, st.lists(st.integers(-50, 50), max_size=2)), min_size=1, max_size=4
)


@settings(derandomize=True)
@given(steps_strategy)
def test_dotted_and_slash_forms_mean_the_same(parts: list[tuple[str, list[int]]]) -> None:
    dotted = ".".join(name + "".join(f"[{i}]" for i in idx) for name, idx in parts)
    slash = "/" + "/".join("/".join([name, *map(str, idx)]) for name, idx in parts)
    expected = tuple(x for name, idx in parts for x in (name, *idx))
    assert parse_field_path(dotted).steps == expected
    assert parse_field_path(slash).steps == expected


@dataclasses.dataclass
class Track:
    id: str
    range_m: float


@dataclasses.dataclass
class Tracks:
    tracks: list[Track]


class Slotted:
    __slots__ = ("x", "y")

    def __init__(self) -> None:
        self.x = 1.5
        self.y = np.array([1.0, 2.0, 3.0])


def test_resolve_on_dicts_dataclasses_slots_and_arrays() -> None:
    msg = Tracks(tracks=[Track(id="a", range_m=10.0), Track(id="b", range_m=20.0)])
    assert resolve(msg, parse_field_path("tracks[-1].id")).value == "b"
    assert resolve(msg, parse_field_path("/tracks/0/range_m")).value == 10.0
    assert resolve({"a": {"b": [5, 6, 7]}}, parse_field_path("a.b[-2]")).value == 6
    assert resolve(Slotted(), parse_field_path("y[-1]")).value == 3.0
    assert field_names(Slotted()) == ("x", "y")
    assert field_names(msg) == ("tracks",)


def test_resolve_reports_missing_fields_and_short_arrays() -> None:
    msg = Tracks(tracks=[Track(id="a", range_m=10.0)])
    miss = resolve(msg, parse_field_path("tracks[0].speed"))
    assert miss.status == "no-field" and miss.depth == 2 and miss.fields == ("id", "range_m")
    short = resolve(msg, parse_field_path("tracks[-2].id"))
    assert short.status == "no-index" and short.depth == 1
    empty = resolve(Tracks(tracks=[]), parse_field_path("tracks[0].id"))
    assert empty.status == "no-index"
    not_array = resolve(msg, parse_field_path("tracks[0][1]"))
    assert not_array.status == "no-field"
    method = resolve(Slotted(), parse_field_path("__init__"))
    assert method.status == "no-field"
