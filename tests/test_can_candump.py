"""candump as people record it: the ``-l`` log (python-can reads it) and the screen formats
``candump -t a|d|z|A``, logs without interface, CAN FD ``##`` (readers/can/candump.py), all
recognised by content, read to the same frames (readers/detect.py, readers/can/logs.py)."""

from __future__ import annotations

from collections.abc import Callable
from datetime import datetime
from pathlib import Path

import can
import numpy as np
import pytest

from vahead_cli.errors import CorruptLogError
from vahead_cli.readers.can import CanFileRead, load_databases, plan_signals, read_can_file
from vahead_cli.readers.detect import detect_format
from vahead_cli.readers.signalmap import builtin_signal_map
from vahead_cli.simulate import SimulatedDrive
from vahead_cli.simulate.can import CanFrames

#: The simulated drive of the ``drive`` and ``frames`` fixtures (conftest.py): [s], seed.
CAN_DRIVE = (12.0, 5)


def _log_l(path: Path, frames: CanFrames, start_ns: int) -> Path:
    """``candump -l`` through python-can's CanutilsLogWriter (its own format)."""
    writer = can.CanutilsLogWriter(str(path), channel="can0")
    for t_ns, can_id, payload in _rows(frames, start_ns):
        writer.on_message_received(
            can.Message(
                timestamp=t_ns / 1e9, arbitration_id=can_id, is_extended_id=True, data=payload
            )
        )
    writer.stop()
    return path


def _rows(frames: CanFrames, start_ns: int) -> list[tuple[int, int, bytes]]:
    return [
        (start_ns + int(t), int(i), bytes(d))
        for t, i, d in zip(frames.t_ns.tolist(), frames.can_id.tolist(), frames.data, strict=True)
    ]


def _seconds(ns: int) -> str:
    return f"{ns // 10**9}.{ns % 10**9 // 1000:06d}"


def _screen(
    time_of: Callable[[int, int], str | None], iface: str | None = "can0"
) -> Callable[[int, int, int, bytes], str]:
    """A line as candump prints it on screen (candump.c: ``%*s  %08X   [%d]  %02X ...``)."""

    def line(k: int, t_ns: int, can_id: int, payload: bytes) -> str:
        stamp = time_of(k, t_ns)
        parts = [f"({stamp})"] if stamp is not None else []
        if iface is not None:
            parts.append(iface)
        data = " ".join(f"{b:02X}" for b in payload)
        return " " + "  ".join([*parts, f"{can_id:08X}", f" [{len(payload)}]", data])

    return line


def _write(path: Path, frames: CanFrames, start_ns: int, line: Callable[..., str]) -> Path:
    rows = _rows(frames, start_ns)
    path.write_text("".join(line(k, *row) + "\n" for k, row in enumerate(rows)))
    return path


def _relative(first_ns: int) -> Callable[[int, int], str]:
    return lambda _k, t: f"{(t - first_ns) // 10**9:03d}.{(t - first_ns) % 10**9 // 1000:06d}"


def _gaps(rows: list[tuple[int, int, bytes]]) -> Callable[[int, int], str]:
    def gap(k: int, t: int) -> str:
        d = t - rows[k - 1][0] if k else 0
        return f"{d // 10**9:03d}.{d % 10**9 // 1000:06d}"

    return gap


def _local_date(_k: int, t: int) -> str:
    return (
        datetime.fromtimestamp(t // 10**9).strftime("%Y-%m-%d %H:%M:%S")
        + f".{t % 10**9 // 1000:06d}"
    )


def _read(path: Path, *, recover: bool = False) -> CanFileRead:
    plan = plan_signals(builtin_signal_map(), load_databases(), strict=False)
    return read_can_file(path, detect_format(path), plan, where=str(path), recover=recover)


def _assert_same(got: CanFileRead, want: CanFileRead, shift_ns: int = 0) -> None:
    assert set(got.samples) == set(want.samples)
    for name, ref in want.samples.items():
        mine = got.samples[name]
        assert mine.problem == ref.problem, name
        np.testing.assert_array_equal(mine.values, ref.values, err_msg=name)
        np.testing.assert_array_equal(mine.t_ns + shift_ns, ref.t_ns, err_msg=name)


def test_screen_formats_read_to_the_same_frames_as_the_log(
    tmp_path: Path, drive: SimulatedDrive, frames: CanFrames
) -> None:
    start = drive.start_time_ns // 1000 * 1000  # candump prints microseconds
    reference = _read(_log_l(tmp_path / "bus.log", frames, start))
    assert reference.inventory.profile == "candump -l" and not reference.relative
    assert reference.samples["ego_speed_mps"].problem is None
    rows = _rows(frames, start)
    first = rows[0][0]
    absolute = {
        "t-a.txt": _screen(lambda _k, t: _seconds(t)),
        "t-A.txt": _screen(_local_date),
        "t-a-no-iface.txt": _screen(lambda _k, t: _seconds(t), iface=None),
    }
    for name, line in absolute.items():
        path = _write(tmp_path / name, frames, start, line)
        assert detect_format(path) == "candump", name
        got = _read(path)
        assert not got.relative, name
        _assert_same(got, reference)
    for name, line in {
        "t-z.txt": _screen(_relative(first)),
        "t-d.txt": _screen(_gaps(rows)),
    }.items():
        got = _read(_write(tmp_path / name, frames, start, line))
        assert got.relative, name
        _assert_same(got, reference, shift_ns=first)
    untimed = _read(_write(tmp_path / "no-time.txt", frames, start, _screen(lambda _k, _t: None)))
    assert untimed.relative
    for name in ("ego_speed_mps", "ego_engine_speed_rpm", "ego_mass_kg"):  # one message each
        want = reference.samples[name].values
        np.testing.assert_array_equal(untimed.samples[name].values, want, err_msg=name)


def test_log_variants_without_interface_and_fd(
    tmp_path: Path, drive: SimulatedDrive, frames: CanFrames
) -> None:
    start = drive.start_time_ns // 1000 * 1000
    reference = _read(_log_l(tmp_path / "bus.log", frames, start))
    rows = _rows(frames, start)
    no_iface = tmp_path / "no-iface.log"
    no_iface.write_text("".join(f"({_seconds(t)}) {i:08X}#{d.hex().upper()}\n" for t, i, d in rows))
    fd = tmp_path / "fd.log"
    fd.write_text(
        "".join(f"({_seconds(t)}) can0 {i:08X}##0{d.hex().upper()}\n" for t, i, d in rows)
    )
    for path in (no_iface, fd):
        assert detect_format(path) == "candump"
        _assert_same(_read(path), reference)


def test_damaged_screen_line_names_the_line_or_recovers(
    tmp_path: Path, drive: SimulatedDrive, frames: CanFrames
) -> None:
    start = drive.start_time_ns // 1000 * 1000
    path = _write(tmp_path / "t-a.txt", frames, start, _screen(lambda _k, t: _seconds(t)))
    lines = path.read_text().splitlines(keepends=True)
    lines[100] = lines[100][:-10] + "\n"  # a line cut in half
    path.write_text("".join(lines))
    with pytest.raises(CorruptLogError, match=r"t-a\.txt: damaged after 100 frames: line 101"):
        _read(path)
    got = _read(path, recover=True)
    assert any("line 101" in w for w in got.inventory.warnings)
    lines[100] = "(" + "9" * 400 + ".0)  can0  0CF00400   [1]  FF\n"  # beyond any float
    path.write_text("".join(lines))
    with pytest.raises(CorruptLogError, match=r"line 101: time '9999.* is beyond any clock"):
        _read(path)
