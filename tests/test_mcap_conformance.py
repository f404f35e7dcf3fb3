"""The MCAP conformance suite (foxglove/mcap ``tests/conformance``, in ../shared/external):
416 valid files in every layout the specification allows, each ``X.mcap`` with ``X.json``
listing the records a reader must produce. ``inspect`` must report every topic with its
schema name, message encoding, message count and first/last time, and the reader that
``analyze`` uses must hand every message, with its log time and payload, to the signal map.
Skipped when ../shared is absent (a fresh clone).
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from mcap.decoder import DecoderFactory
from mcap.records import Schema

from vahead_cli.frame.schema import CANONICAL_NAMES, STRING_COLUMNS
from vahead_cli.readers import SignalMap, SignalSpec, inspect_log
from vahead_cli.readers.collect import FileCollector
from vahead_cli.readers.fieldpath import parse_field_path
from vahead_cli.readers.mcap import read_mcap

#: ../shared next to the checkout (a worktree of it may sit one folder deeper).
SUITE = next(
    (
        p / "shared" / "external" / "mcap-conformance"
        for p in Path(__file__).resolve().parents[2:4]
        if (p / "shared" / "external").is_dir()
    ),
    Path("absent"),
)
FILES = sorted(SUITE.rglob("*.mcap")) if SUITE.is_dir() else []

pytestmark = pytest.mark.skipif(not FILES, reason="../shared/external/mcap-conformance is absent")


@dataclass(kw_only=True)
class Expected:
    """What a reader must produce for one file, from its ``X.json``."""

    #: topic -> (schema name, message encoding).
    channels: dict[str, tuple[str, str]] = field(default_factory=dict)
    #: topic -> log times [ns] and payload byte sums of its messages, in file order.
    times: dict[str, list[int]] = field(default_factory=dict)
    sums: dict[str, list[int]] = field(default_factory=dict)
    attachments: int = 0
    metadata: int = 0

    @property
    def start_end(self) -> tuple[int | None, int | None]:
        every = [t for times in self.times.values() for t in times]
        return (min(every), max(every)) if every else (None, None)


def expected(path: Path) -> Expected:
    """The records of ``X.json`` (the data section and the summary repeat some: by id)."""
    records = json.loads(path.with_suffix(".json").read_text())["records"]
    schemas: dict[int, str] = {}
    channels: dict[int, tuple[str, int, str]] = {}
    out = Expected()
    messages: list[tuple[int, int, int]] = []
    for record in records:
        fields = dict(record["fields"])
        kind = record["type"]
        if kind == "Schema":
            schemas[int(fields["id"])] = fields["name"]
        elif kind == "Channel":
            channels[int(fields["id"])] = (
                fields["topic"],
                int(fields["schema_id"]),
                fields["message_encoding"],
            )
        elif kind == "Message":
            data = sum(int(b) for b in fields["data"])
            messages.append((int(fields["channel_id"]), int(fields["log_time"]), data))
        elif kind == "Attachment":
            out.attachments += 1
        elif kind == "Metadata":
            out.metadata += 1
    for topic, schema_id, encoding in channels.values():
        out.channels[topic] = (schemas.get(schema_id, ""), encoding)
        out.times[topic], out.sums[topic] = [], []
    for channel_id, log_ns, data in messages:
        topic = channels[channel_id][0]
        out.times[topic].append(log_ns)
        out.sums[topic].append(data)
    return out


def _ids(paths: list[Path]) -> list[str]:
    return [p.stem for p in paths]


@pytest.mark.parametrize("path", FILES, ids=_ids(FILES))
def test_inspect_agrees_with_the_suite(path: Path) -> None:
    want = expected(path)
    report = inspect_log(path)
    got = {t.name: (t.type, t.encoding, t.count, t.first_s, t.last_s) for t in report.topics}
    origin = want.start_end[0] or 0
    assert got == {
        topic: (
            schema,
            encoding,
            len(want.times[topic]),
            (min(want.times[topic]) - origin) / 1e9 if want.times[topic] else None,
            (max(want.times[topic]) - origin) / 1e9 if want.times[topic] else None,
        )
        for topic, (schema, encoding) in want.channels.items()
    }
    assert (report.start_ns, report.end_ns) == want.start_end
    assert report.messages == sum(len(t) for t in want.times.values())
    assert (report.attachments, report.metadata) == (want.attachments, want.metadata)
    assert report.integrity.startswith("ok") and report.warnings == ()


class _ByteSum(DecoderFactory):
    """Decodes the suite's message encodings (``a``, and ``text`` of schemaless channels)
    into ``{"sum": sum of the payload bytes}``."""

    def decoder_for(
        self, message_encoding: str, schema: Schema | None
    ) -> Callable[[bytes], Any] | None:
        if message_encoding not in ("a", "text"):
            return None
        return lambda data: {"sum": sum(data)}


@pytest.mark.parametrize("path", FILES, ids=_ids(FILES))
def test_the_reader_hands_every_message_to_the_map(path: Path) -> None:
    want = expected(path)
    names = [n for n in CANONICAL_NAMES if n not in STRING_COLUMNS]
    topics = dict(zip(sorted(want.channels), names, strict=False))
    smap = SignalMap(
        source="conformance",
        signals={
            name: SignalSpec(name=name, topic=topic, field=parse_field_path("sum"))
            for topic, name in topics.items()
        },
    )
    collector = FileCollector(smap, str(path), strict=True, check_topics=True)
    inventory = read_mcap(str(path), collector, decoders=[_ByteSum])
    assert inventory.undecodable == 0
    assert {t: (i.msgtype, i.encoding) for t, i in inventory.topics.items()} == want.channels
    for topic, name in topics.items():
        log_ns, stamps, values = collector.samples[name].arrays()
        order = np.argsort(log_ns, kind="stable")
        assert sorted(log_ns.tolist()) == sorted(want.times[topic])
        np.testing.assert_array_equal(stamps, log_ns)
        by_time = sorted(zip(want.times[topic], want.sums[topic], strict=True))
        assert list(zip(log_ns[order].tolist(), values[order].tolist(), strict=True)) == [
            (t, float(s)) for t, s in by_time
        ]
