"""The fast CDR path decodes exactly what the mcap_ros2 decoder decodes, or declines.

Messages are written with the real ``mcap_ros2`` writer into ``tmp_path`` and read back raw;
every mapped value of :meth:`CdrPlan.decode` is compared with the library decoder's value at
the same field path. Whole files read through ``read_drive`` give the same frame with the
fast path and with the library decoding every message.
"""

from __future__ import annotations

import dataclasses
import struct
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.writer import IndexType
from mcap_ros2.decoder import DecoderFactory
from mcap_ros2.writer import Writer

import vahead_cli.readers.mcap as mcap_reader
from vahead_cli.frame.drive import DriveFrame
from vahead_cli.readers import read_drive
from vahead_cli.readers.collect import FileCollector
from vahead_cli.readers.fastcdr import CdrPlan, compile_plan
from vahead_cli.readers.fieldpath import parse_field_path, resolve
from vahead_cli.readers.mcap import read_mcap
from vahead_cli.readers.signalmap import load_signal_map
from vahead_cli.simulate import builtin_scenario, simulate, write_drive

SEP = "=" * 80
SCHEMA = "vahead_test/msg/Everything"
DEFINITION = f"""std_msgs/Header header
bool flag
byte b
char c
int8 i8
uint8 u8
int16 i16
uint16 u16
int32 i32
uint32 u32
int64 i64
uint64 u64
float32 f32
float64 f64
string name
float64[3] vec
int16[2] pair
uint8[4] raw4
float64[] samples
uint8[] blob
int32[<=4] bounded
Point[2] corners
Point center
string<=16 note
float64 last
{SEP}
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id
{SEP}
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec
{SEP}
MSG: vahead_test/Point
float64 x
float32 y
"""
NUMBER_PATHS = [
    "flag", "b", "c", "i8", "u8", "i16", "u16", "i32", "u32", "i64", "u64", "f32", "f64",
    "vec[0]", "vec[-1]", "pair[1]", "corners[1].x", "corners[-2].y", "center.y", "last",
    "header.stamp.sec", "header.stamp.nanosec",
]  # fmt: skip
TEXT_PATHS = ["name", "note", "header.frame_id"]
WORDS = ["", "a", "17", "truck", "Grünwald", "トラック", "x" * 15]


def random_message(rng: np.random.Generator, k: int) -> dict[str, Any]:
    def word() -> str:
        return WORDS[int(rng.integers(len(WORDS)))]

    return {
        "header": {
            "stamp": {"sec": int(rng.integers(0, 2**31)), "nanosec": int(rng.integers(0, 10**9))},
            "frame_id": word(),
        },
        "flag": bool(rng.integers(2)),
        "b": int(rng.integers(256)),
        "c": int(rng.integers(-128, 128)),
        "i8": int(rng.integers(-128, 128)),
        "u8": int(rng.integers(256)),
        "i16": int(rng.integers(-(2**15), 2**15)),
        "u16": int(rng.integers(2**16)),
        "i32": int(rng.integers(-(2**31), 2**31)),
        "u32": int(rng.integers(2**32)),
        "i64": int(rng.integers(-(2**62), 2**62)),
        "u64": int(rng.integers(2**63)) * 2 + 1,
        "f32": float(np.float32(rng.normal(0, 1e3))),
        "f64": float(rng.normal(0, 1e6)),
        "name": word(),
        "vec": [float(v) for v in rng.normal(size=3)],
        "pair": [int(v) for v in rng.integers(-1000, 1000, size=2)],
        "raw4": bytes(rng.integers(0, 256, size=4).astype(np.uint8)),
        "samples": [float(v) for v in rng.normal(size=int(rng.integers(0, 6)))],
        "blob": bytes(rng.integers(0, 256, size=int(rng.integers(0, 8))).astype(np.uint8)),
        "bounded": [int(v) for v in rng.integers(-9, 9, size=int(rng.integers(0, 5)))],
        "corners": [{"x": float(rng.normal()), "y": float(rng.normal())} for _ in range(2)],
        "center": {"x": float(k), "y": float(rng.normal())},
        "note": word(),
        "last": float(k) + 0.5,
    }


def write_messages(path: Path, messages: list[dict[str, Any]], **writer_args: Any) -> Path:
    with path.open("wb") as f:
        writer = Writer(f, **writer_args)
        schema = writer.register_msgdef(SCHEMA, DEFINITION)
        for k, message in enumerate(messages):
            ns = 1_000_000_000 + 50_000_000 * k
            writer.write_message("/test", schema, message, log_time=ns, publish_time=ns)
        writer.finish()
    return path


def raw_and_decoded(path: Path) -> tuple[list[bytes], list[Any]]:
    """The CDR payloads of the file and the library's decoding of each."""
    with path.open("rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        pairs = [(m.data, d) for _, _, m, d in reader.iter_decoded_messages(log_time_order=False)]
    return [p for p, _ in pairs], [d for _, d in pairs]


def packed(payloads: list[bytes], rng: np.random.Generator) -> tuple[bytes, Any, Any]:
    """The payloads in one buffer with random gaps between them: (data, starts, lengths)."""
    parts, starts, lengths, at = [], [], [], 0
    for p in payloads:
        gap = bytes(int(rng.integers(0, 7)))
        parts += [gap, p]
        at += len(gap)
        starts.append(at)
        lengths.append(len(p))
        at += len(p)
    return b"".join(parts), np.array(starts, dtype=np.int64), np.array(lengths, dtype=np.int64)


def everything_plan(header: bool = True) -> CdrPlan:
    fields = [(parse_field_path(p), False) for p in NUMBER_PATHS]
    fields += [(parse_field_path(p), True) for p in TEXT_PATHS]
    plan = compile_plan(SCHEMA, DEFINITION, fields, header=header)
    assert plan is not None
    return plan


def library_value(message: Any, path: str) -> Any:
    found = resolve(message, parse_field_path(path))
    assert found.status == "ok", path
    return found.value


def test_every_type_decodes_as_the_library_does(tmp_path: Path) -> None:
    rng = np.random.default_rng(5)
    path = write_messages(tmp_path / "all.mcap", [random_message(rng, k) for k in range(300)])
    payloads, decoded = raw_and_decoded(path)
    data, starts, lengths = packed(payloads, rng)
    columns = everything_plan().decode(data, starts, lengths)
    assert columns is not None
    for p in NUMBER_PATHS:
        expected = np.array([float(library_value(m, p)) for m in decoded])
        np.testing.assert_array_equal(columns.values[p], expected, err_msg=p)
    for p in TEXT_PATHS:
        assert columns.values[p].tolist() == [library_value(m, p) for m in decoded], p
    stamps = [m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for m in decoded]
    assert columns.header_ns is not None
    assert columns.header_ns.tolist() == stamps


def test_big_endian_messages_decode_too() -> None:
    """A hand-built CDR_BE message of a small type, against the library."""
    definition = "uint16 a\nfloat64 b\nstring s\nint32 c\n"
    payload = b"\x00\x00\x00\x00" + struct.pack(">H", 513) + bytes(6) + struct.pack(">d", -2.5)
    payload += struct.pack(">I", 4) + b"abc\x00" + struct.pack(">i", -7)
    decoder = DecoderFactory().decoder_for("cdr", _schema("t/msg/Small", definition))
    assert decoder is not None
    message = decoder(payload)
    fields = [(parse_field_path(p), p == "s") for p in ("a", "b", "s", "c")]
    plan = compile_plan("t/msg/Small", definition, fields, header=False)
    assert plan is not None
    columns = plan.decode(payload, np.array([0]), np.array([len(payload)]))
    assert columns is not None
    assert [columns.values[k][0] for k in ("a", "b", "s", "c")] == [
        message.a,
        message.b,
        message.s,
        message.c,
    ]


def _schema(name: str, text: str) -> Any:
    from mcap.records import Schema

    return Schema(id=1, name=name, encoding="ros2msg", data=text.encode())


def test_a_batch_the_library_would_not_decode_is_declined(tmp_path: Path) -> None:
    rng = np.random.default_rng(6)
    path = write_messages(tmp_path / "all.mcap", [random_message(rng, k) for k in range(20)])
    payloads, _ = raw_and_decoded(path)
    plan = everything_plan()
    data, starts, lengths = packed(payloads, rng)
    assert plan.decode(data, starts, lengths) is not None
    # One message cut short: the whole batch goes to the library, message by message.
    assert plan.decode(data, starts, np.where(np.arange(20) == 7, 40, lengths)) is None
    # Another encapsulation kind (parameter list CDR).
    bad = bytearray(data)
    bad[int(starts[3]) + 1] = 3
    assert plan.decode(bytes(bad), starts, lengths) is None
    # Invalid UTF-8 in a string that is not even mapped (the library fails on it).
    frame_only = compile_plan(SCHEMA, DEFINITION, [(parse_field_path("f64"), False)], header=False)
    assert frame_only is not None
    message = random_message(rng, 0)
    message["header"]["frame_id"] = "ab"
    one, _ = raw_and_decoded(write_messages(tmp_path / "one.mcap", [message]))
    broken = one[0].replace(b"ab\x00", b"\xff\xfe\x00")
    assert frame_only.decode(broken, np.array([0]), np.array([len(broken)])) is None
    assert frame_only.decode(one[0], np.array([0]), np.array([len(one[0])])) is not None


@pytest.mark.parametrize(
    ("definition", "path", "text"),
    [
        ("Point[] points\n" + f"{SEP}\nMSG: t/Point\nfloat64 x\n", "points[0].x", False),
        ("string[] names\nfloat64 x\n", "x", False),
        ("float64[3] v\n", "v", False),  # the whole array is not a value
        ("uint8[4] raw\n", "raw[0]", False),  # the library gives bytes, a path cannot index
        ("string s\n", "s", False),  # text in a number signal
        ("float64 x\n", "x", True),  # a number in a text signal
        ("float64 x\n", "y", False),  # no such field: the library path explains it
        ("float64[3] v\n", "v[3]", False),  # outside the array
        ("Inner a\n" + f"{SEP}\nMSG: t/Inner\nfloat64 x\n", "a", False),  # a message
    ],
)
def test_layouts_and_paths_left_to_the_library(definition: str, path: str, text: bool) -> None:
    assert (
        compile_plan("t/msg/M", definition, [(parse_field_path(path), text)], header=False) is None
    )


def test_header_time_needs_a_header() -> None:
    assert compile_plan("t/msg/M", "float64 x\n", [], header=True) is None


def read_both(path: Path, **kwargs: Any) -> tuple[DriveFrame, DriveFrame]:
    fast = read_drive([path], **kwargs)
    original = mcap_reader._ChunkReader._plan
    try:
        mcap_reader._ChunkReader._plan = lambda self, channel, schema: None  # type: ignore[method-assign]
        slow = read_drive([path], **kwargs)
    finally:
        mcap_reader._ChunkReader._plan = original  # type: ignore[method-assign]
    return fast, slow


def assert_same_frames(a: DriveFrame, b: DriveFrame) -> None:
    assert list(a.data.columns) == list(b.data.columns)
    np.testing.assert_array_equal(a.t_s, b.t_s)
    for c in a.data.columns:
        x, y = a.data[c].to_numpy(), b.data[c].to_numpy()
        if x.dtype == object:
            assert [v if v == v else None for v in x] == [v if v == v else None for v in y], c
        else:
            np.testing.assert_array_equal(x, y, err_msg=c)
    assert dataclasses.replace(a.meta, source=b.meta.source) == b.meta


@pytest.fixture(scope="module")
def drive() -> Any:
    return simulate(dataclasses.replace(builtin_scenario("short"), duration_s=120.0), seed=3)


def test_simulated_mcap_reads_the_same_fast_and_slow(drive: Any, tmp_path: Path) -> None:
    path = write_drive(drive, tmp_path / "drive.mcap").path
    fast, slow = read_both(path)
    assert_same_frames(fast, slow)


def test_chunks_without_message_indexes_read_record_by_record(drive: Any, tmp_path: Path) -> None:
    path = write_drive(drive, tmp_path / "drive.mcap").path
    payloads, _ = raw_and_decoded(path)
    with path.open("rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None
        records = [(c.topic, s, m) for s, c, m in reader.iter_messages(log_time_order=False)]
        channels = {c.topic: c for c in summary.channels.values()}
        schemas = summary.schemas
    unindexed = tmp_path / "unindexed.mcap"
    from mcap.writer import Writer as McapWriter

    with unindexed.open("wb") as f:
        writer = McapWriter(f, index_types=IndexType.CHUNK)
        writer.start(profile="ros2", library="test")
        ids = {}
        for topic, channel in channels.items():
            schema = schemas[channel.schema_id]
            sid = writer.register_schema(schema.name, schema.encoding, schema.data)
            ids[topic] = writer.register_channel(topic, channel.message_encoding, sid)
        for topic, _, m in records:
            writer.add_message(ids[topic], m.log_time, m.data, m.publish_time)
        writer.finish()
    assert len(payloads) == len(records)
    with unindexed.open("rb") as f:
        rewritten = make_reader(f).get_summary()
    assert rewritten is not None and rewritten.chunk_indexes
    assert not any(c.message_index_offsets for c in rewritten.chunk_indexes)
    assert_same_frames(read_drive([unindexed]), read_drive([path]))


def test_an_undecodable_message_is_counted_the_same_way(tmp_path: Path) -> None:
    rng = np.random.default_rng(8)
    messages = [random_message(rng, k) for k in range(50)]
    path = write_messages(tmp_path / "all.mcap", messages)
    payloads, _ = raw_and_decoded(path)
    damaged = tmp_path / "damaged.mcap"
    from mcap.writer import Writer as McapWriter

    with damaged.open("wb") as f:
        writer = McapWriter(f)
        writer.start(profile="ros2", library="test")
        sid = writer.register_schema(SCHEMA, "ros2msg", DEFINITION.encode())
        cid = writer.register_channel("/test", "cdr", sid)
        for k, p in enumerate(payloads):
            data = p[:30] if k == 21 else p
            writer.add_message(cid, 1_000_000_000 + 50_000_000 * k, data, 0)
        writer.finish()
    toml = tmp_path / "map.toml"
    toml.write_text(
        '[signals.ego_speed_mps]\ntopic = "/test"\nfield = "corners[-1].x"\n'
        '[signals.target_id]\ntopic = "/test"\nfield = "name"\n'
        '[signals.road_grade_pct]\ntopic = "/test"\nfield = "vec[1]"\ntime = "header"\n'
    )
    smap = load_signal_map(toml)
    results = []
    for fast in (True, False):
        collector = FileCollector(smap, str(damaged), strict=True)
        original = mcap_reader._ChunkReader._plan
        if not fast:
            mcap_reader._ChunkReader._plan = lambda self, channel, schema: None  # type: ignore[method-assign]
        try:
            inventory = read_mcap(str(damaged), collector)
        finally:
            mcap_reader._ChunkReader._plan = original  # type: ignore[method-assign]
        results.append((inventory, {k: collector.samples[k].arrays() for k in smap.user}))
    (inv_fast, fast_arrays), (inv_slow, slow_arrays) = results
    assert inv_fast.undecodable == inv_slow.undecodable == 1
    for name, (log, stamps, values) in slow_arrays.items():
        f_log, f_stamps, f_values = fast_arrays[name]
        assert len(values) == 49
        np.testing.assert_array_equal(f_log, log)
        np.testing.assert_array_equal(f_stamps, stamps)
        assert list(f_values) == list(values)


def test_an_index_that_misses_messages_is_not_trusted(
    drive: Any, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Message indexes listing fewer messages than the statistics: read record by record."""
    path = write_drive(drive, tmp_path / "drive.mcap").path
    expected = read_drive([path])
    original = mcap_reader._ChunkReader._message_index

    def half(self: Any, offset: int, channel_id: int) -> Any:
        entries = original(self, offset, channel_id)
        return None if entries is None else entries[: len(entries) // 2]

    monkeypatch.setattr(mcap_reader._ChunkReader, "_message_index", half)
    assert_same_frames(read_drive([path]), expected)
