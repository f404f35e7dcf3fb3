"""inspect_log and `vahead inspect`: header, per-topic counts/rates/times, map coverage."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from test_readers_logs import (
    T0_NS,
    Sample,
    json_message,
    with_empty_field,
    write_csv,
    write_drive_as,
    write_mcap_json,
    write_mcap_ros2,
    write_unindexed_mcap,
)
from vahead_cli.cli.main import main
from vahead_cli.messages import EGO, REFERENCE_TOPICS
from vahead_cli.readers import InspectReport, inspect_log

DURATION_S = 10.0


def expected_topics(samples: list[Sample]) -> dict[str, tuple[int, float, float]]:
    out = {}
    for ref in REFERENCE_TOPICS:
        times = [(s.log_ns - T0_NS) / 1e9 for s in samples if s.topic == ref.topic]
        out[ref.topic] = (len(times), times[0], times[-1])
    return out


def check_topics(report: InspectReport, samples: list[Sample], *, rates: bool = True) -> None:
    expected = expected_topics(samples)
    rows = {t.name: t for t in report.topics}
    assert set(rows) == set(expected)
    for ref in REFERENCE_TOPICS:
        count, first, last = expected[ref.topic]
        row = rows[ref.topic]
        assert row.count == count
        assert row.first_s == pytest.approx(first, abs=1e-9)
        assert row.last_s == pytest.approx(last, abs=1e-9)
        if rates:
            assert row.rate_hz == pytest.approx((count - 1) / (last - first))
            assert row.rate_hz == pytest.approx(ref.rate_hz, rel=1e-6)
    assert report.messages == len(samples)


@pytest.mark.parametrize("fmt", ["mcap-ros2", "mcap-json", "ros1", "ros2-sqlite3", "ros2-mcap"])
def test_counts_rates_and_times_per_topic(fmt: str, samples: list[Sample], tmp_path: Path) -> None:
    path = write_drive_as(fmt, tmp_path, samples)
    report = inspect_log(path)
    check_topics(report, samples)
    assert report.start_ns == T0_NS
    assert report.end_ns == max(s.log_ns for s in samples)
    assert report.duration_s == pytest.approx((report.end_ns - T0_NS) / 1e9)
    assert report.missing_required == ()
    assert {c.signal for c in report.coverage if c.status == "ok"} >= {
        "ego_speed_mps",
        "target_id",
        "target_range_m",
        "target_range_rate_mps",
        "road_grade_pct",
        "target_class",
        "ego_mass_kg",
    }
    types = {t.name: t.type for t in report.topics}
    assert types[EGO.topic] in (EGO.msgtype, "vahead_msgs/EgoState")


def test_mcap_header_and_summary_fields(samples: list[Sample], tmp_path: Path) -> None:
    path = write_mcap_ros2(tmp_path / "d.mcap", samples, chunk_size=8192)
    report = inspect_log(path)
    assert report.format == "mcap-ros2" and report.profile == "ros2"
    assert "mcap-ros2-support" in report.library
    assert report.compression == "zstd" and report.chunks is not None and report.chunks > 1
    text = report.render()
    assert "2023-11-14T22:13:20.000000000Z (1700000000.000000000)" in text
    assert "/radar/target" in text and "20.00 Hz" in text and "all required signals resolve" in text


def test_unindexed_and_statistics_free_files_are_counted_by_scan(
    samples: list[Sample], tmp_path: Path
) -> None:
    report = inspect_log(write_unindexed_mcap(tmp_path / "u.mcap", samples))
    check_topics(report, samples)
    assert any("unindexed" in n for n in report.notes)
    no_stats = write_mcap_json(tmp_path / "n.mcap", samples, use_statistics=False)
    check_topics(inspect_log(no_stats), samples)


def test_csv_columns(samples: list[Sample], tmp_path: Path) -> None:
    report = inspect_log(write_csv(tmp_path / "d.csv", samples))
    assert report.format == "csv" and report.relative_time and report.start_ns == 0
    rows = {t.name: t for t in report.topics}
    assert rows["target_range_m"].count == sum(1 for s in samples if s.topic == "/radar/target")
    assert rows["ego_speed_mps"].rate_hz == pytest.approx(50.0)
    assert report.messages == len({s.log_ns for s in samples})  # rows
    assert "relative time" in report.render()
    assert report.to_dict()["start_iso"] is None


def test_coverage_reports_map_problems_instead_of_raising(
    samples: list[Sample], tmp_path: Path
) -> None:
    nan_mass = with_empty_field(samples, EGO.topic, "mass_kg")
    path = tmp_path / "d.mcap"
    from mcap.writer import Writer

    with path.open("wb") as f:
        w = Writer(f)
        w.start()
        schema = w.register_schema("x", "jsonschema", b"{}")
        channels = {r.topic: w.register_channel(r.topic, "json", schema) for r in REFERENCE_TOPICS}
        for s in nan_mass:
            data = json.dumps(json_message(s)).encode()
            if s.topic == "/camera/target":
                data = b"\xff not json"
            w.add_message(channels[s.topic], log_time=s.log_ns, publish_time=s.log_ns, data=data)
        w.finish()
    smap = tmp_path / "m.toml"
    smap.write_text(
        '[signals.ego_speed_mps]\ntopic = "/vehicle/ego"\nfield = "speed"\n'
        '[signals.ego_mass_kg]\ntopic = "/vehicle/ego"\nfield = "mass_kg"\n'
        '[signals.target_range_m]\ntopic = "/radar/target"\nfield = "range_m"\n'
        '[signals.target_class]\ntopic = "/camera/target"\nfield = "class_name"\n'
        '[signals.road_grade_pct]\ntopic = "/map/slope"\nfield = "data"\n'
    )
    report = inspect_log(path, smap)
    cover = {c.signal: c for c in report.coverage}
    assert cover["ego_speed_mps"].status == "missing"
    assert "no field 'speed'" in cover["ego_speed_mps"].detail
    assert "speed_mps" in cover["ego_speed_mps"].detail
    assert cover["ego_mass_kg"].status == "all-nan" and cover["ego_mass_kg"].samples == 500
    assert cover["target_range_m"].status == "ok" and cover["target_range_m"].values == 200
    assert cover["target_class"].status == "undecodable"
    assert cover["road_grade_pct"].status == "missing"
    assert "topic /map/slope not in the log" in cover["road_grade_pct"].detail
    # the user's map extends the built-in one: target_id and the range rate come from it
    assert set(report.missing_required) == {"ego_speed_mps", "road_grade_pct or target_grade_pct"}
    assert cover["target_id"].map == "builtin" and cover["target_id"].status == "ok"
    assert cover["target_range_m"].map == str(smap)
    camera = next(t for t in report.topics if t.name == "/camera/target")
    assert camera.undecodable == camera.count == 100
    assert "missing for a drive: ego_speed_mps" in report.render()


def test_json_report(samples: list[Sample], tmp_path: Path) -> None:
    report = inspect_log(write_mcap_ros2(tmp_path / "d.mcap", samples))
    data = json.loads(report.to_json())
    assert data["schema"] == "vahead.inspect/1"
    assert (
        data["messages"] == len(samples) and data["start_iso"] == "2023-11-14T22:13:20.000000000Z"
    )
    assert {t["name"] for t in data["topics"]} == {r.topic for r in REFERENCE_TOPICS}
    assert {c["signal"] for c in data["coverage"]} >= {"ego_speed_mps", "target_id"}


def test_cli_text_json_and_exit_2(
    samples: list[Sample], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = write_mcap_ros2(tmp_path / "d.mcap", samples, chunk_size=4096)
    main(["inspect", str(path)])
    out = capsys.readouterr().out
    assert "topics:" in out and "/vehicle/ego" in out and "signal map coverage:" in out
    main(["inspect", str(path), "--json"])
    assert json.loads(capsys.readouterr().out)["messages"] == len(samples)

    cut = tmp_path / "cut.mcap"
    cut.write_bytes(path.read_bytes()[:20000])
    with pytest.raises(SystemExit) as exit_info:
        main(["inspect", str(cut)])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "cut.mcap: truncated" in err and "Traceback" not in err
    main(["inspect", str(cut), "--recover", "--json"])
    recovered = json.loads(capsys.readouterr().out)
    assert 0 < recovered["messages"] < len(samples)
    assert any("recovered" in w for w in recovered["warnings"])

    bad_map = tmp_path / "m.toml"
    bad_map.write_text("[signals.speed]\n")
    with pytest.raises(SystemExit) as exit_info:
        main(["inspect", str(path), "--map", str(bad_map)])
    assert exit_info.value.code == 2
    assert "unknown signal [signals.speed]" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["inspect", str(tmp_path / "none.bag")])
    assert "no such file or folder" in capsys.readouterr().err


def test_signal_ranges_after_scale_and_offset(samples: list[Sample], tmp_path: Path) -> None:
    path = write_mcap_json(tmp_path / "d.mcap", samples)
    smap = tmp_path / "m.toml"
    smap.write_text(
        # km/h taken as m/s, an engine speed as the brake flag, kg taken as t, % x 100
        '[signals.ego_speed_mps]\ntopic = "/vehicle/ego"\nfield = "speed_mps"\nscale = 3.6\n'
        '[signals.ego_brake_active]\ntopic = "/vehicle/ego"\nfield = "engine_speed_rpm"\n'
        '[signals.ego_mass_kg]\ntopic = "/vehicle/ego"\nfield = "mass_kg"\nscale = 1e-3\n'
        '[signals.road_grade_pct]\ntopic = "/map/grade"\nfield = "grade_pct"\nscale = 100\n'
        "offset = 1\n"
    )
    report = inspect_log(path, smap)
    cover = {c.signal: c for c in report.coverage}
    ego = [s for s in samples if s.topic == EGO.topic]
    speed = [3.6 * s.fields["speed_mps"] for s in ego]
    row = cover["ego_speed_mps"]
    assert (row.minimum, row.maximum) == (pytest.approx(min(speed)), pytest.approx(max(speed)))
    assert row.nan_share == 0.0 and row.rate_hz == pytest.approx(EGO.rate_hz, rel=1e-6)
    assert row.map == str(smap) and cover["target_id"].map == "builtin"
    grade = [100 * s.fields["grade_pct"] + 1 for s in samples if s.topic == "/map/grade"]
    assert cover["road_grade_pct"].maximum == pytest.approx(max(grade))
    warned = {w.split(" ", 1)[0]: w for w in report.warnings}
    assert "outside 0..60 m/s (km/h?" in warned["ego_speed_mps"]
    assert "a 0/1 flag with other values" in warned["ego_brake_active"]
    assert "outside 1..100 t" in warned["ego_mass_kg"]
    assert "beyond ±20 %" in warned["road_grade_pct"]
    text = report.render()
    assert "warning: ego_mass_kg (/vehicle/ego: mass_kg): values 40..40, outside 1..100 t" in text
    # the built-in map on the same file: plausible everywhere
    plain = inspect_log(path)
    assert not [w for w in plain.warnings if "values" in w]
    assert {c.map for c in plain.coverage} == {"builtin"}
