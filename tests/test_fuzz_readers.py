"""Damaged logs through the CLI (scripts/fuzz_readers.py): every run of ``vahead inspect`` and
``vahead analyze --no-report`` on a mutant exits 0 with output or 2 with one line and nothing
written, within its time and memory bounds; and each damage the fuzzing found once, made on
purpose, stays fixed.

Seeded: the same mutants every run. Third-party seeds from ../shared/external join when it
exists (``$VAHEAD_EXTERNAL`` elsewhere).
"""

from __future__ import annotations

import importlib.util
import struct
import sys
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path
from types import ModuleType
from typing import Any

import pytest

SCRIPT = Path(__file__).parents[1] / "scripts" / "fuzz_readers.py"
#: Mutants per seed: 14 simulated seeds × 6 × 2 commands, to keep the suite under 10 min
#: (8 took 65 s of it); ``python scripts/fuzz_readers.py`` runs as many as asked.
MUTANTS_PER_SEED = 6


def _load_script() -> ModuleType:
    spec = importlib.util.spec_from_file_location("fuzz_readers", SCRIPT)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules["fuzz_readers"] = module
    spec.loader.exec_module(module)
    return module


fz = _load_script()


@pytest.fixture(scope="module")
def work() -> Iterator[Path]:
    with tempfile.TemporaryDirectory(prefix="vahead-fuzz-test-") as tmp:
        yield Path(tmp)


@pytest.fixture(scope="module")
def seeds(work: Path) -> dict[str, Any]:
    found = fz.simulator_seeds(work / "seeds")
    fz.warm_up(found, work / "warm")
    return {s.format: s for s in found}


@pytest.fixture(scope="module")
def session(work: Path, seeds: dict[str, Any]) -> Any:
    settings = fz.Settings(seed=21, mutants_per_seed=MUTANTS_PER_SEED, timeout_s=60.0)
    return fz.fuzz(settings, work / "fuzz", log=lambda _line: None)


def _describe(runs: list[Any]) -> str:
    return "\n".join(
        f"{r.outcome}: {r.seed} {r.mutation} {r.command} (exit {r.exit_code}, "
        f"{r.memory_b / 2**20:.0f} MB): {r.stderr.strip()[-300:]}"
        for r in runs
    )


def test_every_mutant_exits_0_or_2_with_one_line(session: Any) -> None:
    formats = {r.format for r in session.runs}
    assert {"mcap-ros2", "mcap-ros1", "mcap-json", "mcap-protobuf", "ros1"} <= formats
    assert {"ros2-sqlite3", "ros2-mcap", "csv", "csv-gz", "csv-zst"} <= formats
    assert {"mf4", "blf", "asc", "candump"} <= formats
    assert len(session.runs) >= len(formats) * MUTANTS_PER_SEED * 2
    bad = session.bad()
    assert not bad, _describe(bad)


def _set(offset_of: Callable[[bytes], int], value: bytes) -> Callable[[bytes], bytes]:
    def mutate(data: bytes) -> bytes:
        at = offset_of(data)
        return data[:at] + value + data[at + len(value) :]

    return mutate


def _mcap_record(opcode: int) -> Callable[[bytes], int]:
    """Offset of the length field of the first top-level MCAP record with ``opcode``."""

    def offset(data: bytes) -> int:
        at = 8
        while data[at] != opcode:
            at += 9 + struct.unpack_from("<Q", data, at + 1)[0]
        return at + 1

    return offset


def _last_ros1_record(data: bytes) -> int:
    return max(fz.length_offsets(data)[:-1])


def _first_blf_object(data: bytes) -> int:
    return data.index(b"LOBJ") + 8


def _mdf_data_block(data: bytes) -> int:
    return data.index(b"##DZ") + 200


def _zstd_payload(data: bytes) -> int:
    return _mcap_record(0x06)(data) + 200


def _sqlite_page_2(data: bytes) -> int:
    return 4096


def _asc_time(data: bytes) -> bytes:
    """The first frame line's time set to 1e11 s (1e20 ns: more than int64 holds)."""
    at = data.index(b" 1  ", data.index(b"Start of measurement"))
    line_start = data.rindex(b"\n", 0, at) + 1
    return data[:line_start] + b"   99999999999.000000" + data[at:]


#: (format, what was damaged, mutation, expected outcome, words in the output).
KNOWN: list[tuple[str, str, Callable[[bytes], bytes], str, str]] = [
    ("ros1", "record length 0xFFFFFFFF (MemoryError)",
     _set(_last_ros1_record, b"\xff\xff\xff\xff"), "exit 2", "declares"),
    ("ros1", "garbage appended (silent)", lambda d: d + b"\x01" * 100, "exit 0", "appended"),
    ("ros2-mcap", "record length 2^63 (MemoryError / OverflowError)",
     _set(_mcap_record(0x03), b"\xff" * 8), "exit 2", "declares"),
    ("ros2-mcap", "zstd chunk data flipped (ZstdError)",
     _set(_zstd_payload, b"\x00" * 64), "exit 2", "damaged bag"),
    ("mcap-ros2", "summary record length 0xFFFFFFFF (4 GB read)",
     _set(_mcap_record(0x03), b"\xff\xff\xff\xff"), "exit 2", "summary section: CRC"),
    ("ros2-sqlite3", "a zeroed page (apsw.CorruptError)",
     _set(_sqlite_page_2, bytes(4096)), "exit 2", "bag"),
    ("mf4", "zeroed deflate data (asammdf ERROR log and traceback)",
     _set(_mdf_data_block, bytes(256)), "exit 2", "CAN group"),
    ("blf", "object size 0xFFFFFFFF (MemoryError)",
     _set(_first_blf_object, b"\xff\xff\xff\xff"), "exit 0", "objects the BLF header"),
    ("asc", "time stamp 1e11 s (int64 OverflowError)", _asc_time, "exit 2", "time stamp"),
]  # fmt: skip


@pytest.mark.parametrize(
    ("fmt", "what", "mutate", "expected", "words"), KNOWN, ids=[f"{k[0]}: {k[1]}" for k in KNOWN]
)
def test_known_damage_stays_fixed(
    tmp_path: Path,
    seeds: dict[str, Any],
    fmt: str,
    what: str,
    mutate: Callable[[bytes], bytes],
    expected: str,
    words: str,
) -> None:
    seed = seeds[fmt]
    data = mutate(seed.target.read_bytes())
    path = fz.place_mutant(seed, data, tmp_path / "in")
    for command in ("inspect", "analyze"):
        cwd = tmp_path / command
        cwd.mkdir()
        out = cwd / "out"
        code, _, memory, stdout, stderr = fz.run_one(fz._command(command, path, out), cwd, 60.0)
        left = code != 0 and out.exists()
        outcome = fz.classify(code, memory, len(data), stdout, stderr, left, 10.0)
        if command == "inspect":
            assert outcome == expected, (what, code, stderr[-2000:])
            assert words in stdout + stderr, (what, stdout[-500:], stderr[-500:])
            if expected == "exit 2":
                assert str(path) in stderr
        else:
            assert outcome in ("exit 0", "exit 2"), (what, code, stderr[-2000:])


def test_flipped_bit_in_a_third_party_mf4_record_is_refused_not_a_crash(tmp_path: Path) -> None:
    """One flipped bit in a CSS Electronics record made asammdf's C code read a VLSD sample
    outside its data: SIGSEGV (found by this fuzzing; asammdf 8)."""
    source = fz.EXTERNAL / "css-electronics/data-processing/LOG/FCBF0606/00003482"
    source = source / "00000001-60B621D9.MF4"
    if not source.is_file():
        pytest.skip("../shared/external is absent")
    data = bytearray(source.read_bytes())
    data[19087] ^= 1
    path = tmp_path / source.name
    path.write_bytes(bytes(data))
    code, _, _, _, stderr = fz.run_one(["inspect", str(path)], tmp_path, 60.0)
    assert code == 2, (code, stderr[-2000:])
    assert stderr.strip() == f"vahead: error: {path}: cannot read CAN group 0: VLSD sample " + (
        "longer than the 21780 bytes of signal data"
    )
