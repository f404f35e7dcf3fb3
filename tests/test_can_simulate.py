"""The simulator writes the own truck's J1939 bus (MF4, BLF); validate on it plus the drive's
MCAP equals validate on the MCAP alone; CAN bad input exits 2 with one line (simulate/can.py,
the CLI's --dbc)."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import can
import cantools
import numpy as np
import pytest

from _helpers import exit_status
from vahead_cli.errors import MissingSignalError
from vahead_cli.readers import read_drive
from vahead_cli.simulate import load_scenario, simulate
from vahead_cli.simulate.can import dbc_path, own_can_frames, reference_torque_nm

#: The short drive, with a whole-N·m plateau torque so percent torques are exact on CAN.
SCENARIO = 'base = "short"\n[own]\nmax_torque_nm = 2900.0\n'


def _close(a: Any, b: Any, where: str = "") -> None:
    """Equal JSON documents, numbers to float tolerance."""
    if isinstance(a, dict):
        assert isinstance(b, dict) and set(a) == set(b), where
        for key in a:
            _close(a[key], b[key], f"{where}.{key}")
    elif isinstance(a, list):
        assert isinstance(b, list) and len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            _close(x, y, f"{where}[{i}]")
    elif isinstance(a, float) and isinstance(b, float):
        assert math.isclose(a, b, rel_tol=1e-9, abs_tol=1e-9), (where, a, b)
    else:
        assert a == b, (where, a, b)


@pytest.fixture(scope="module")
def written(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("can_drive")
    scenario = folder / "s.toml"
    scenario.write_text(SCENARIO)
    for name in ("drive.mcap", "drive.mf4", "bus.blf"):  # the format follows the suffix
        args = ["simulate", "--scenario", str(scenario), "--seed", "2"]
        assert exit_status([*args, "--out", str(folder / name)]) == 0
    return folder


def test_simulated_frames_decode_with_cantools_to_the_ego_samples() -> None:
    drive = simulate(load_scenario("short"), seed=5)
    frames = own_can_frames(drive)
    db = cantools.database.load_file(str(dbc_path()))
    eec1 = db.get_message_by_name("EEC1")
    rows = np.flatnonzero(frames.can_id == ((eec1.frame_id & 0x1FFFFF00) | 0x00))
    decoded = [eec1.decode(bytes(frames.data[i]), decode_choices=False) for i in rows]
    ego = drive.ego_topic.fields
    rpm = np.asarray([d["EngineSpeed"] for d in decoded])
    np.testing.assert_array_equal(rpm, ego["engine_speed_rpm"])
    ref = reference_torque_nm(drive)
    pct = np.asarray([d["ActualEnginePercentTorque"] for d in decoded], dtype=float)
    plateau = drive.scenario.own.plateau_torque_nm
    assert ref == round(plateau)
    np.testing.assert_allclose(
        pct * ref / 100, ego["engine_torque_nm"], atol=abs(ref - plateau) * 1.25 + 1e-9
    )
    ccvs1 = db.get_message_by_name("CCVS1")
    first = ccvs1.decode(bytes(frames.data[np.flatnonzero(frames.can_id == 0x18FEF117)[0]]))
    assert first["WheelBasedVehicleSpeed"] == pytest.approx(ego["speed_mps"][0] * 3.6, abs=1e-9)
    assert str(first["TwoSpeedAxleSwitch"]) == "Not available"  # unmodelled fields: all ones


def test_validate_on_can_plus_mcap_equals_mcap_alone(written: Path) -> None:
    runs = {
        "mcap": [written / "drive.mcap"],
        "mf4": [written / "drive.mf4", written / "drive.mcap"],
        "blf": [written / "bus.blf", written / "drive.mcap"],
    }
    documents = {}
    for name, logs in runs.items():
        out = written / f"val_{name}"
        assert exit_status(["validate", *map(str, logs), "--out", str(out), "--no-report"]) == 0
        documents[name] = json.loads((out / "validation.json").read_text())
    alone = documents["mcap"]
    assert alone["mass_kg"]["true"] == 24000.0 and alone["max_power_w"]["true"] is not None
    for name in ("mf4", "blf"):
        doc = documents[name]
        assert doc.pop("input") != alone["input"]
        _close({k: v for k, v in alone.items() if k != "input"}, doc, name)


def test_analyze_and_inspect_read_the_can_log_with_the_mcap(
    written: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = written / "analyze"
    logs = [str(written / "drive.mf4"), str(written / "drive.mcap")]
    assert exit_status(["analyze", *logs, "--out", str(out), "--no-report"]) == 0
    results = json.loads((out / "results.json").read_text())
    assert results["drive"]["format"] == "mdf+mcap-ros2"
    capsys.readouterr()
    assert exit_status(["inspect", logs[0], "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["format"] == "mdf"
    coverage = {c["signal"]: c["status"] for c in report["coverage"]}
    assert {coverage[n] for n in ("ego_speed_mps", "ego_engine_torque_nm", "ego_mass_kg")} == {"ok"}
    assert report["missing_required"][0] == "target_id"  # the radar is in the MCAP


def _one_line_error(capsys: pytest.CaptureFixture[str], code: int) -> str:
    assert code == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "Traceback" not in err
    return err


def test_bad_can_input_exits_2_with_one_line(
    written: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    mcap = str(written / "drive.mcap")
    mf4 = written / "drive.mf4"
    corrupt = tmp_path / "corrupt.mf4"
    corrupt.write_bytes(mf4.read_bytes()[:200])
    err = _one_line_error(
        capsys, exit_status(["validate", str(corrupt), mcap, "--out", str(tmp_path / "o")])
    )
    assert "corrupt.mf4: asammdf cannot open the MDF file" in err
    assert not (tmp_path / "o").exists()

    err = _one_line_error(
        capsys,
        exit_status(["analyze", str(mf4), mcap, "--dbc", "gone.dbc", "--out", str(tmp_path / "o")]),
    )
    assert "gone.dbc: DBC file not found" in err

    smap = tmp_path / "m.toml"
    smap.write_text('[signals.ego_speed_mps]\nmessage = "VehSpd"\nsignal = "Speed"\n')
    assert exit_status(["inspect", str(mf4), "--map", str(smap)]) == 0  # inspect reports, not fails
    assert "'VehSpd' is in none of the CAN databases" in capsys.readouterr().out
    code = exit_status(
        ["analyze", str(mf4), mcap, "--map", str(smap), "--out", str(tmp_path / "o")]
    )
    err = _one_line_error(capsys, code)
    assert "message = 'VehSpd' is in none of the CAN databases" in err
    assert "vahead's j1939_vahead.dbc: AMB, CCVS1, CVW, EBC1" in err

    no_ec1 = tmp_path / "no_ec1.blf"
    drive = simulate(load_scenario(str(written / "s.toml")), seed=2)  # the drive of the MCAP
    frames = own_can_frames(drive)
    writer = can.BLFWriter(str(no_ec1))
    for t, i, d in zip(frames.t_ns.tolist(), frames.can_id.tolist(), frames.data, strict=True):
        if i >> 16 & 0xFF not in (0xEC, 0xEB):  # drop the TP frames that carry EC1
            writer.on_message_received(
                can.Message(
                    timestamp=drive.start_time_ns / 1e9 + t / 1e9, arbitration_id=i, data=bytes(d)
                )
            )
    writer.stop()
    # with the MCAP the /vehicle/ego torque fills in; the CAN log alone cannot give N·m
    with pytest.raises(MissingSignalError) as caught:
        read_drive([no_ec1], need_truth=True)
    text = str(caught.value)
    assert "own-vehicle truth ego_engine_torque_nm" in text and "\n" not in text
    assert "EC1.EngineReferenceTorque (PGN 65251" in text and "is not in the CAN log" in text
    frame = read_drive([no_ec1, mcap], need_truth=True)
    assert frame.meta.signal_sources["ego_engine_torque_nm"] == "/vehicle/ego: engine_torque_nm"
    assert frame.meta.signal_sources["ego_engine_speed_rpm"] == "EEC1.EngineSpeed"

    cars = tmp_path / "car.asc"
    cars.write_text(
        "date Thu Jan 01 08:00:00.000 2026\nbase hex  timestamps absolute\n"
        "internal events logged\n"
        + "".join(
            f"   {k / 50:.6f} 1  3E9             Rx   d 8 00 11 22 33 44 55 66 77\n"
            for k in range(5)
        )
    )
    err = _one_line_error(capsys, exit_status(["analyze", str(cars), "--out", str(tmp_path / "o")]))
    assert "car.asc: none of the reference topics" in err and "give its DBC with --dbc" in err
    assert "0x3E9" in err
