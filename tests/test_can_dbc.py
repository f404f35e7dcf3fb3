"""DBC stack, frame matching and vectorised decoding (readers/can/dbc.py) against cantools."""

from __future__ import annotations

import re
import warnings
from pathlib import Path

import cantools
import numpy as np
import pytest
from cantools.database.can import Message, Signal
from cantools.database.conversion import BaseConversion
from hypothesis import given, settings
from hypothesis import strategies as st

from vahead_cli.errors import InputFileError
from vahead_cli.readers.can.dbc import (
    decode_signal,
    load_databases,
    load_dbc,
    pad_payloads,
    shipped_dbc_path,
)


@st.composite
def signals(draw: st.DrawFn) -> tuple[Message, Signal]:
    """A random signal (byte order, sign, float, width, place, scale) in an 8- or 64-byte frame."""
    size = draw(st.sampled_from([8, 64]))
    is_float = draw(st.booleans()) and draw(st.booleans())
    length = draw(st.sampled_from([32, 64])) if is_float else draw(st.integers(1, 64))
    order = draw(st.sampled_from(["little_endian", "big_endian"]))
    position = draw(st.integers(0, 8 * size - length))  # LE: LSB; BE: MSB from byte 0's MSB
    start = position if order == "little_endian" else 8 * (position // 8) + 7 - position % 8
    scale = draw(st.sampled_from([1.0, 0.125, 0.00390625, 0.4, 10.0, 0.05, 1e-3]))
    offset = draw(st.sampled_from([0.0, -125.0, -40.0, 3.5, -273.0]))
    signal = Signal(
        name="S",
        start=start,
        length=length,
        byte_order=order,
        is_signed=draw(st.booleans()) and not is_float,
        conversion=BaseConversion.factory(scale=scale, offset=offset, is_float=is_float),
    )
    message = Message(frame_id=0x123, name="M", length=size, signals=[signal], is_fd=size > 8)
    return message, signal


@settings(derandomize=True, max_examples=250, deadline=None)
@given(signals(), st.integers(0, 2**31 - 1))
def test_decode_equals_cantools(case: tuple[Message, Signal], seed: int) -> None:
    message, signal = case
    rng = np.random.default_rng(seed)
    data = rng.integers(0, 256, size=(16, message.length), dtype=np.uint8)
    lengths = np.full(16, message.length, dtype=np.int64)
    got = decode_signal(message, signal, data, lengths)
    want = np.asarray(
        [float(message.decode(bytes(row), decode_choices=False)["S"]) for row in data]
    )
    np.testing.assert_array_equal(got, want)


def test_a_scaled_float_signal_decodes_a_signalling_nan_quietly() -> None:
    # A little-endian IEEE double at bit 0, scale 2: the payload 0x7FF0000000000001 is a
    # signalling NaN, which numpy's multiply flags as an invalid operation.
    signal = Signal(
        name="S",
        start=0,
        length=64,
        byte_order="little_endian",
        conversion=BaseConversion.factory(scale=2.0, offset=1.0, is_float=True),
    )
    message = Message(frame_id=0x123, name="M", length=8, signals=[signal])
    data = np.array([list((0x7FF0000000000001).to_bytes(8, "little"))], dtype=np.uint8)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        got = decode_signal(message, signal, data, np.array([8]))
    assert np.isnan(got).all()


def test_short_frames_and_multiplexed_signals_are_nan(tmp_path: Path) -> None:
    dbc = tmp_path / "mux.dbc"
    dbc.write_text(
        'VERSION ""\n\nNS_ :\n\nBS_:\n\nBU_:\n\n'
        "BO_ 256 Mux: 8 Vector__XXX\n"
        ' SG_ Sel M : 0|8@1+ (1,0) [0|255] "" Vector__XXX\n'
        ' SG_ A m1 : 8|16@1+ (0.5,0) [0|100] "" Vector__XXX\n'
        ' SG_ B m2 : 8|16@1+ (1,-10) [0|100] "" Vector__XXX\n'
        ' SG_ Tail : 56|8@1+ (1,0) [0|255] "" Vector__XXX\n'
    )
    db = cantools.database.load_file(str(dbc))
    message = db.get_message_by_name("Mux")
    frames = [bytes([1, 10, 0, 0, 0, 0, 0, 7]), bytes([2, 10, 0, 0, 0, 0, 0, 8]), bytes([1, 4, 0])]
    data, lengths = pad_payloads(frames)
    a = decode_signal(message, message.get_signal_by_name("A"), data, lengths)
    b = decode_signal(message, message.get_signal_by_name("B"), data, lengths)
    tail = decode_signal(message, message.get_signal_by_name("Tail"), data, lengths)
    assert a[0] == message.decode(frames[0])["A"] and np.isnan(a[1]) and a[2] == 2.0
    assert np.isnan(b[0]) and b[1] == message.decode(frames[1])["B"]
    assert tail[:2].tolist() == [7.0, 8.0] and np.isnan(tail[2])  # frame 3 is 3 bytes long


def test_j1939_not_available_codes_only_in_29_bit_standard_groups() -> None:
    db = load_dbc(shipped_dbc_path()).database
    eec1 = db.get_message_by_name("EEC1")
    speed = eec1.get_signal_by_name("EngineSpeed")
    data, lengths = pad_payloads([bytes([0xFF, 0x7D, 0x7D, 0xFF, 0xFF, 0, 0, 0])])
    assert eec1.decode(bytes(data[0]))["EngineSpeed"] == 8191.875  # what cantools says
    j1939 = decode_signal(eec1, speed, data, lengths, can_id=0x0CF00400, extended=True)
    assert np.isnan(j1939[0])  # 0xFFFF = "not available"
    plain = decode_signal(eec1, speed, data, lengths, can_id=0x0CF00400, extended=False)
    assert plain[0] == 8191.875
    proprietary = decode_signal(eec1, speed, data, lengths, can_id=0x18FF1200, extended=True)
    assert proprietary[0] == 8191.875


DBC_HEAD = 'VERSION ""\n\nNS_ :\n\nBS_:\n\nBU_:\n\n'


def _dbc(tmp_path: Path, name: str, body: str) -> Path:
    path = tmp_path / name
    path.write_text(DBC_HEAD + body)
    return path


def test_lookup_exact_then_pgn_per_database_in_stack_order(tmp_path: Path) -> None:
    truck = _dbc(
        tmp_path,
        "truck.dbc",
        "BO_ 2364540158 EEC1: 8 Vector__XXX\n"  # 0x0CF004FE (SA 0xFE)
        ' SG_ Rpm : 24|16@1+ (0.125,0) [0|8031.875] "rpm" Vector__XXX\n'
        "BO_ 2565865487 ERC1_Engine: 8 Vector__XXX\n"  # 0x18F0000F: two ERC1 senders
        ' SG_ T : 8|8@1+ (1,-125) [-125|125] "%" Vector__XXX\n'
        "BO_ 2565865488 ERC1_Driveline: 8 Vector__XXX\n"  # 0x18F00010
        ' SG_ T : 8|8@1+ (1,-125) [-125|125] "%" Vector__XXX\n'
        "BO_ 1024 Std: 8 Vector__XXX\n"
        ' SG_ X : 0|8@1+ (1,0) [0|255] "" Vector__XXX\n',
    )
    db = load_databases([truck])
    eec1 = db.lookup(0x0CF00400, True)  # another source address: PGN match
    assert eec1 is not None and eec1.name == "EEC1" and eec1.dbc.name == "truck.dbc"
    assert db.lookup(0x18F0000F, True).name == "ERC1_Engine"  # type: ignore[union-attr]
    assert db.lookup(0x18F00010, True).name == "ERC1_Driveline"  # type: ignore[union-attr]
    # a third retarder: the PGN is ambiguous in truck.dbc, so vahead's ERC1 decodes it
    third = db.lookup(0x18F00029, True)
    assert third is not None and third.name == "ERC1" and third.dbc.shipped
    ccvs = db.lookup(0x18FEF117, True)  # only in the shipped DBC
    assert ccvs is not None and ccvs.name == "CCVS1" and ccvs.dbc.shipped
    assert db.lookup(0x400, False).name == "Std"  # type: ignore[union-attr]
    # 11-bit frames never match by PGN: 0x004 would be PGN 0 (TSC1) read as J1939
    assert db.lookup(0x004, False) is None
    assert db.lookup(0x400, True) is None  # IDE counts


def test_bad_dbc_files_are_named(tmp_path: Path) -> None:
    with pytest.raises(InputFileError, match=re.escape("nope.dbc: DBC file not found")):
        load_databases([tmp_path / "nope.dbc"])
    garbage = tmp_path / "garbage.dbc"
    garbage.write_text("BO_ this is not\n SG_ a database ::: (\n")
    with pytest.raises(
        InputFileError, match=re.escape("garbage.dbc: cannot read the CAN database")
    ):
        load_databases([garbage])
    empty = _dbc(tmp_path, "empty.dbc", "")
    with pytest.raises(
        InputFileError, match=re.escape("empty.dbc: the CAN database defines no messages")
    ):
        load_databases([empty])


def test_shipped_dbc_is_strict_valid_and_names_its_spns() -> None:
    db = cantools.database.load_file(str(shipped_dbc_path()), strict=True)
    spns = {s.spn for m in db.messages for s in m.signals}
    assert {84, 190, 513, 514, 544, 597, 1121, 520, 1760} <= spns
    assert all(m.is_extended_frame and m.protocol == "j1939" for m in db.messages)
