"""CAN log readers: one bus in every format, written by the real writers, decodes alike;
clock rules; damaged files; CAN entries of the signal map (readers/can, readers/read.py)."""

from __future__ import annotations

import os
import re
import struct
from pathlib import Path

import asammdf
import can
import numpy as np
import pytest

from vahead_cli.errors import (
    CorruptLogError,
    InputFileError,
    MissingSignalError,
    SignalMapError,
)
from vahead_cli.readers import inspect_log, read_drive
from vahead_cli.readers.can import CanFileRead, load_databases, plan_signals, read_can_file
from vahead_cli.readers.detect import detect_format
from vahead_cli.readers.read import read_signals
from vahead_cli.readers.signalmap import builtin_signal_map, load_signal_map
from vahead_cli.simulate import SimulatedDrive, write_drive
from vahead_cli.simulate.can import CanFrames

EGO = (
    "ego_speed_mps",
    "ego_engine_speed_rpm",
    "ego_engine_torque_pct",
    "ego_engine_torque_nm",
    "ego_engine_friction_torque_nm",
    "ego_brake_active",
    "ego_mass_kg",
)


#: The simulated drive of the ``drive`` and ``frames`` fixtures (conftest.py): [s], seed.
CAN_DRIVE = (20.0, 3)


def _messages(frames: CanFrames, start_s: float) -> list[can.Message]:
    return [
        can.Message(
            timestamp=start_s + t / 1e9,
            arbitration_id=int(i),
            is_extended_id=True,
            data=bytes(d),
            channel=0,
        )
        for t, i, d in zip(frames.t_ns.tolist(), frames.can_id.tolist(), frames.data, strict=True)
    ]


def _write_python_can(path: Path, messages: list[can.Message]) -> Path:
    writer = can.Logger(str(path))
    for m in messages:
        writer.on_message_received(m)
    writer.stop()
    return path


def _builtin(path: Path, *, recover: bool = False) -> CanFileRead:
    plan = plan_signals(builtin_signal_map(), load_databases(), strict=False)
    return read_can_file(path, detect_format(path), plan, where=str(path), recover=recover)


@pytest.mark.parametrize("suffix", [".blf", ".asc", ".log", ".mf4"])
def test_every_format_decodes_the_simulated_bus_alike(
    tmp_path: Path, drive: SimulatedDrive, frames: CanFrames, suffix: str
) -> None:
    start_s = drive.start_time_ns / 1e9
    if suffix == ".mf4":
        path = write_drive(drive, tmp_path / "bus.mf4").path  # asammdf, vahead's writer
    else:
        path = _write_python_can(tmp_path / f"bus{suffix}", _messages(frames, start_s))
    got = _builtin(path)
    assert not got.relative
    samples = got.samples
    ego = drive.ego_topic
    want_t = drive.start_time_ns + ego.t_ns
    for name in EGO:
        assert samples[name].problem is None, (name, samples[name].problem)
    np.testing.assert_array_equal(samples["ego_speed_mps"].t_ns, want_t)
    np.testing.assert_allclose(
        samples["ego_speed_mps"].values, ego.fields["speed_mps"], rtol=1e-12, atol=1e-12
    )
    np.testing.assert_array_equal(
        samples["ego_engine_speed_rpm"].values, ego.fields["engine_speed_rpm"]
    )
    np.testing.assert_array_equal(
        samples["ego_brake_active"].values, ego.fields["brake_active"].astype(float)
    )
    mass = samples["ego_mass_kg"]
    assert np.all(mass.values == drive.scenario.own.mass_kg) and len(mass.values) == 20
    ref = round(drive.scenario.own.plateau_torque_nm)
    torque = samples["ego_engine_torque_nm"].values
    np.testing.assert_allclose(torque, ego.fields["engine_torque_nm"], atol=0.5 * 125 / 100 + 1e-9)
    pct = samples["ego_engine_torque_pct"].values
    np.testing.assert_allclose(torque, pct * ref / 100, rtol=1e-12)
    report = inspect_log(path)
    rows = {r.name: r for r in report.topics}
    ec1 = next(r for r in rows.values() if r.name.endswith("0x1CFEE300 TP"))
    assert ec1.type.startswith("EC1") and ec1.count == 4  # BAM every 5 s in 20 s
    eec1 = next(r for r in rows.values() if "0x0CF00400" in r.name)
    assert eec1.count == len(ego) and abs((eec1.rate_hz or 0) - 50.0) < 1e-6


def test_python_can_mf4_writer_file_reads_too(
    tmp_path: Path, drive: SimulatedDrive, frames: CanFrames
) -> None:
    path = tmp_path / "pc.mf4"
    writer = can.MF4Writer(str(path))
    now = writer.last_timestamp  # python-can stamps its header with the current time
    for m in _messages(frames, now):
        writer.on_message_received(m)
    writer.stop()
    got = _builtin(path)
    values = got.samples["ego_engine_speed_rpm"].values
    np.testing.assert_array_equal(values, drive.ego_topic.fields["engine_speed_rpm"])
    t = got.samples["ego_engine_speed_rpm"].t_ns
    assert abs(int(t[0]) - round(now * 1e9)) < 2_000  # header µs + float seconds


def test_asc_clock_rules(tmp_path: Path) -> None:
    body = (
        "base hex  timestamps {mode}\ninternal events logged\n"
        "Begin Triggerblock Thu Jan 01 08:00:00.000 2026\n"
        "   0.000000 Start of measurement\n"
        "   {a} 1  CF00400x        Rx   d 8 FF 7D 7D 00 20 FF FF FF\n"
        "   {b} 1  CF00400x        Rx   d 8 FF 7D 7D 00 21 FF FF FF\n"
        "   {c} 1  CF00400x        Rx   d 8 FF 7D 7D 00 22 FF FF FF\n"
        "End TriggerBlock\n"
    )
    absolute = tmp_path / "abs.asc"
    absolute.write_text(
        "date Thu Jan 01 08:00:00.000 2026\n"
        + body.format(mode="absolute", a="1.000000", b="1.020000", c="1.040000")
    )
    deltas = tmp_path / "rel.asc"
    deltas.write_text(
        "date Thu Jan 01 08:00:00.000 2026\n"
        + body.format(mode="relative", a="1.000000", b="0.020000", c="0.020000")
    )
    a = _builtin(absolute).samples["ego_engine_speed_rpm"]
    d = _builtin(deltas).samples["ego_engine_speed_rpm"]
    assert a.values.tolist() == d.values.tolist() == [1024.0, 1056.0, 1088.0]
    np.testing.assert_array_equal(a.t_ns, d.t_ns)
    assert np.diff(a.t_ns).tolist() == [20_000_000, 20_000_000]
    # python-can reads the trigger block the same way (local time)
    first = next(iter(can.ASCReader(str(absolute), relative_timestamp=False)))
    assert int(a.t_ns[0]) == round(first.timestamp * 1e6) * 1000
    undated = tmp_path / "undated.asc"
    undated.write_text(
        body.replace("Begin Triggerblock Thu Jan 01 08:00:00.000 2026\n", "").format(
            mode="absolute", a="1.0", b="1.02", c="1.04"
        )
    )
    got = _builtin(undated)
    assert got.relative and got.samples["ego_engine_speed_rpm"].t_ns[0] == 1_000_000_000


def test_clockless_logs_are_relative_and_cannot_be_merged(
    tmp_path: Path, drive: SimulatedDrive, frames: CanFrames
) -> None:
    candump = _write_python_can(tmp_path / "rel.log", _messages(frames, 12.5))
    got = _builtin(candump)
    assert got.relative and got.samples["ego_speed_mps"].t_ns[0] == 12_500_000_000
    blf = _write_python_can(tmp_path / "rel.blf", _messages(frames, 100.0))
    assert can.BLFReader(str(blf)).start_timestamp == 0  # python-can writes no start then
    assert _builtin(blf).relative
    report = inspect_log(blf)
    assert report.relative_time and "relative" in report.render()
    mcap = write_drive(drive, tmp_path / "radar.mcap").path
    with pytest.raises(
        InputFileError, match=re.escape("rel.blf: CAN log without a calendar clock")
    ):
        read_drive([blf, mcap])


def test_mdf_clock_is_the_header_start_and_local_time_is_flagged(
    tmp_path: Path, drive: SimulatedDrive
) -> None:
    path = write_drive(drive, tmp_path / "bus.mf4").path
    mdf = asammdf.MDF(str(path))
    assert mdf.header.abs_time == drive.start_time_ns
    mdf.header.time_flags = 1  # "local time": wall clock without zone
    local = tmp_path / "local.mf4"
    mdf.save(str(local), overwrite=True)
    mdf.close()
    got = _builtin(local)
    assert got.samples["ego_speed_mps"].t_ns[0] == drive.start_time_ns
    assert any("local wall-clock time" in w for w in got.inventory.warnings)
    unfinished = tmp_path / "unfinished.mf4"
    unfinished.write_bytes(b"UnFinMF " + path.read_bytes()[8:])
    assert detect_format(unfinished) == "mdf"
    assert any("unfinished MDF" in w for w in _builtin(unfinished).inventory.warnings)


def test_damaged_files_fail_with_one_line_or_recover(
    tmp_path: Path, drive: SimulatedDrive, frames: CanFrames, capfd: pytest.CaptureFixture[str]
) -> None:
    blf = _write_python_can(tmp_path / "ok.blf", _messages(frames, drive.start_time_ns / 1e9))
    cut = tmp_path / "cut.blf"
    cut.write_bytes(blf.read_bytes()[: blf.stat().st_size // 2])
    with pytest.raises(CorruptLogError, match=re.escape("cut.blf: truncated BLF")):
        _builtin(cut)
    part = _builtin(cut, recover=True)
    n = len(part.samples["ego_speed_mps"].values)
    assert 0 < n < len(drive.ego_topic)
    assert any("truncated BLF" in w for w in part.inventory.warnings)

    mf4 = write_drive(drive, tmp_path / "ok.mf4").path
    for name, data in (
        ("garbage.mf4", b"MDF     4.10    " + bytes(os.urandom(3000))),
        ("head.mf4", mf4.read_bytes()[:100]),
    ):
        bad = tmp_path / name
        bad.write_bytes(data)
        with pytest.raises(CorruptLogError, match=re.escape(f"{name}: asammdf cannot open")):
            _builtin(bad)
    import gc

    gc.collect()
    assert "Traceback" not in capfd.readouterr().err  # asammdf's failing __del__ stays quiet

    bad_asc = tmp_path / "bad.asc"
    bad_asc.write_text(
        "date Thu Jan 01 08:00:00.000 2026\nbase hex  timestamps absolute\n"
        "internal events logged\n"
        "   1.000000 1  CF00400x        Rx   d 8 FF 7D 7D 00 20 FF FF FF\n"
        "   1.020000 1  CF0zz00x        Rx   d 8 FF 7D 7D 00 20 FF FF FF\n"
    )
    with pytest.raises(CorruptLogError, match=re.escape("bad.asc: damaged after 1 frames")):
        _builtin(bad_asc)


def test_mdf_declaring_more_records_than_it_holds(tmp_path: Path, drive: SimulatedDrive) -> None:
    """A channel group whose cycle count exceeds its data (a recording cut after the header
    was finalised): refused, or the records present with --recover."""
    data = bytearray(write_drive(drive, tmp_path / "ok.mf4").path.read_bytes())
    cg = data.find(b"##CG")
    links = struct.unpack_from("<Q", data, cg + 16)[0]
    cycles_at = cg + 24 + 8 * links + 8  # after the links: record id, then cycle count
    cycles = struct.unpack_from("<Q", data, cycles_at)[0]
    struct.pack_into("<Q", data, cycles_at, cycles + 500)
    short = tmp_path / "short.mf4"
    short.write_bytes(bytes(data))
    with pytest.raises(CorruptLogError, match=f"truncated MDF: 500 of {cycles + 500} CAN frames"):
        _builtin(short)
    got = _builtin(short, recover=True)
    assert len(got.samples["ego_engine_speed_rpm"].values) == len(drive.ego_topic)
    assert any("truncated MDF" in w for w in got.inventory.warnings)


def test_mdf_without_bus_logging_is_refused_by_name(tmp_path: Path) -> None:
    mdf = asammdf.MDF(version="4.10")
    mdf.append(asammdf.Signal(np.arange(10.0), np.arange(10.0) * 0.1, name="EngineSpeed"))
    path = tmp_path / "measured.mf4"
    mdf.save(str(path), overwrite=True)
    mdf.close()
    with pytest.raises(
        InputFileError, match=re.escape("measured.mf4: MDF 4.10 without CAN bus-logging")
    ):
        _builtin(path)


def _map(tmp_path: Path, body: str) -> Path:
    path = tmp_path / "can.toml"
    path.write_text(body)
    return path


def test_signal_map_can_entries_are_checked(tmp_path: Path, drive: SimulatedDrive) -> None:
    cases = [
        ('[signals.ego_speed_mps]\nmessage = "CCVS1"\n', "names a CAN message but no signal"),
        ('[signals.ego_speed_mps]\nsignal = "X"\n', 'needs message = "..." or pgn'),
        ('[signals.ego_speed_mps]\npgn = 300000\nsignal = "X"\n', "expected an integer 0..262143"),
        (
            '[signals.ego_speed_mps]\nmessage = "CCVS1"\nsignal = "S"\nsource_address = 254\n',
            "expected an integer 0..253",
        ),
    ]
    for body, message in cases:
        with pytest.raises(SignalMapError, match=message):
            load_signal_map(_map(tmp_path, body))
    mf4 = write_drive(drive, tmp_path / "bus.mf4").path
    mcap = write_drive(drive, tmp_path / "radar.mcap").path
    resolving = [
        (
            'message = "Nope"\nsignal = "X"',
            "message = 'Nope' is in none of the CAN databases; they hold: "
            "vahead's j1939_vahead.dbc: AMB, CCVS1, CVW, EBC1, EC1",
        ),
        (
            'message = "CCVS1"\nsignal = "Speed"',
            "CCVS1 in vahead's j1939_vahead.dbc has no such signal; "
            "its signals: TwoSpeedAxleSwitch",
        ),
        (
            'message = "CCVS1"\nsignal = "WheelBasedVehicleSpeed"\npgn = 61444',
            "CCVS1 in vahead's j1939_vahead.dbc has PGN 65265, but pgn = 61444",
        ),
    ]
    for entry, message in resolving:
        path = _map(tmp_path, f"[signals.ego_speed_mps]\n{entry}\n")
        with pytest.raises(SignalMapError, match=re.escape(message)):
            read_signals([mf4, mcap], load_signal_map(path))
    absent = _map(
        tmp_path,
        '[signals.ego_speed_mps]\nmessage = "ERC1"\nsignal = "ActualRetarderPercentTorque"\n',
    )
    with pytest.raises(
        MissingSignalError,
        match=r"ERC1\.ActualRetarderPercentTorque \(PGN 61440, .*is not in the CAN log; "
        r"it holds 0x0CF00400",
    ):
        read_drive([mf4, mcap], signal_map=absent)
    only_topic = _map(
        tmp_path, '[signals.ego_speed_mps]\ntopic = "/vehicle/ego"\nfield = "speed_mps"\n'
    )
    with pytest.raises(SignalMapError, match=r"names a topic .* but the only inputs are CAN logs"):
        read_signals([mf4], load_signal_map(only_topic))
    only_can = _map(
        tmp_path, '[signals.ego_speed_mps]\nmessage = "CCVS1"\nsignal = "WheelBasedVehicleSpeed"\n'
    )
    with pytest.raises(SignalMapError, match=r"names a CAN message .* but no input is a CAN log"):
        read_signals([mcap], load_signal_map(only_can))


def test_user_map_mixes_can_and_topics_and_picks_source_addresses(
    tmp_path: Path, drive: SimulatedDrive
) -> None:
    mf4 = write_drive(drive, tmp_path / "bus.mf4").path
    mcap = write_drive(drive, tmp_path / "radar.mcap").path
    lines = [
        '[signals.ego_speed_mps]\nmessage = "CCVS1"\nsignal = "WheelBasedVehicleSpeed"\n'
        "scale = 0.2777777777777778",
        '[signals.ego_engine_speed_rpm]\npgn = 61444\nsignal = "EngineSpeed"\n'
        "source_address = 0x00",
        '[signals.target_id]\ntopic = "/radar/target"\nfield = "track_id"',
        '[signals.target_range_m]\ntopic = "/radar/target"\nfield = "range_m"',
        '[signals.target_range_rate_mps]\ntopic = "/radar/target"\nfield = "range_rate_mps"',
        '[signals.road_grade_pct]\ntopic = "/map/grade"\nfield = "grade_pct"',
    ]
    frame = read_drive([mf4, mcap], signal_map=_map(tmp_path, "\n".join(lines) + "\n"))
    assert frame.meta.signal_sources["ego_speed_mps"] == "CCVS1.WheelBasedVehicleSpeed"
    assert frame.meta.format == "mdf+mcap-ros2"
    np.testing.assert_allclose(
        frame.column("ego_speed_mps")[:50],
        np.interp(frame.t_s[:50], drive.ego_topic.t_ns / 1e9, drive.ego_topic.fields["speed_mps"]),
        rtol=1e-9,
    )
    elsewhere = _map(tmp_path, "\n".join([lines[1].replace("0x00", "0x21"), *lines[2:]]) + "\n")
    with pytest.raises(MissingSignalError, match="SA 0x21"):
        read_drive([mf4, mcap], signal_map=elsewhere)


def test_busiest_source_address_wins_and_is_noted(tmp_path: Path, frames: CanFrames) -> None:
    ids = frames.can_id.copy()
    ccvs = np.flatnonzero(ids == 0x18FEF117)
    ids[ccvs[::4]] = 0x18FEF121  # a quarter of CCVS1 from the body controller instead
    messages = _messages(CanFrames(t_ns=frames.t_ns, can_id=ids, data=frames.data), 1.767e9)
    got = _builtin(_write_python_can(tmp_path / "two.blf", messages))
    speed = got.samples["ego_speed_mps"]
    assert len(speed.values) == len(ccvs) - len(ccvs[::4])
    assert any("using 0x17" in n and "0x21" in n for n in got.inventory.notes)


def test_can_fd_and_11_bit_frames(tmp_path: Path) -> None:
    dbc = tmp_path / "fd.dbc"
    dbc.write_text(
        'VERSION ""\n\nNS_ :\n\nBS_:\n\nBU_:\n\n'
        "BO_ 1792 Radar: 64 Vector__XXX\n"
        ' SG_ Range : 400|16@1+ (0.01,0) [0|655.35] "m" Vector__XXX\n'
        ' SG_ Track : 0|8@1+ (1,0) [0|255] "" Vector__XXX\n'
    )
    path = tmp_path / "fd.blf"
    payload = bytearray(64)
    payload[0] = 17
    payload[50:52] = (4321).to_bytes(2, "little")
    messages = [
        can.Message(
            timestamp=1.767e9 + 0.05 * k,
            arbitration_id=0x700,
            is_extended_id=False,
            is_fd=True,
            data=bytes(payload),
            channel=0,
        )
        for k in range(10)
    ]
    _write_python_can(path, messages)
    smap = load_signal_map(
        _map(
            tmp_path,
            '[signals.target_range_m]\nmessage = "Radar"\nsignal = "Range"\n'
            '[signals.target_id]\nmessage = "Radar"\nsignal = "Track"\n',
        )
    )
    merged = read_signals([path], smap, dbc=[dbc])
    assert merged.signals["target_range_m"].values.tolist() == [43.21] * 10
    assert merged.signals["target_id"].values.tolist() == ["17"] * 10


def test_asc_line_cut_short_is_warned(
    tmp_path: Path, drive: SimulatedDrive, frames: CanFrames
) -> None:
    """python-can reads an ASC line cut inside its data bytes as a frame with fewer bytes
    than its DLC, without a word; the reader says so."""
    path = _write_python_can(tmp_path / "bus.asc", _messages(frames, drive.start_time_ns / 1e9))
    lines = path.read_text().splitlines(keepends=True)
    at = next(i for i, line in enumerate(lines) if " d 8 " in line) + 10
    lines[at] = lines[at][: lines[at].index(" d 8 ") + 9] + "\n"
    path.write_text("".join(lines))
    got = _builtin(path)
    assert any("1 frames list fewer data bytes than their DLC" in w for w in got.inventory.warnings)
    clean = _builtin(_write_python_can(tmp_path / "ok.asc", _messages(frames, 1.7e9)))
    assert not any("DLC" in w for w in clean.inventory.warnings)
