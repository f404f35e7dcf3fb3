"""The JUnit XML of a ``vahead regress`` report (one testcase per log and metric).

The common JUnit schema shape (Jenkins/Ant junit.xsd) that CI test views read; see
docs/regress.md.
"""

from __future__ import annotations

import platform
import xml.etree.ElementTree as ET
from typing import TYPE_CHECKING

from vahead_cli import __version__
from vahead_cli.apps.options import detector_of
from vahead_cli.apps.text import metric_text

if TYPE_CHECKING:
    from vahead_cli.apps.regress import MetricRow, RegressReport


def _failure_message(row: MetricRow) -> str:
    better = "lower" if row.direction == "lower_is_better" else "higher"
    if row.verdict == "vanished":
        return f"{row.metric} is null now, was {metric_text(row.baseline)} ({better} is better)"
    return (
        f"{row.metric} regressed: baseline {metric_text(row.baseline)}, "
        f"now {metric_text(row.now)}, "
        f"Δ {metric_text(row.delta, signed=True)} beyond ±{row.tolerance or 0.0:.3f} "
        f"({better} is better)"
    )


def junit_element(report: RegressReport) -> ET.Element:
    """The JUnit XML of a report: one testsuite, one testcase per log and metric.

    ``classname`` is the log's baseline key, ``name`` the metric. A regression is a
    ``<failure>``; a log that could not be run, or is in the baseline but gone, is one testcase
    named ``log`` with an ``<error>``; a metric without baseline is ``<skipped>``; an
    improvement passes with a ``<system-out>`` note.
    """
    cases: list[ET.Element] = []
    counts = {"tests": 0, "failures": 0, "errors": 0, "skipped": 0}

    def case(classname: str, name: str, seconds: float) -> ET.Element:
        element = ET.Element("testcase", classname=classname, name=name, time=f"{seconds:.3f}")
        cases.append(element)
        counts["tests"] += 1
        return element

    def error(tc: ET.Element, message: str, kind: str, detail: str) -> None:
        ET.SubElement(tc, "error", message=message, type=kind).text = detail
        counts["errors"] += 1

    per_log: dict[str, list[MetricRow]] = {}
    for row in report.rows:
        per_log.setdefault(row.log, []).append(row)
    for run in report.runs:
        if run.error is not None:
            tc = case(run.key, "log", run.duration_s)
            error(tc, run.error, run.error_type or "error", run.error_detail or run.error)
            continue
        rows = per_log.get(run.key, [])
        seconds = run.duration_s / max(len(rows), 1)
        for row in rows:
            tc = case(run.key, row.metric, seconds)
            if row.failed:
                message = _failure_message(row)
                ET.SubElement(tc, "failure", message=message, type=row.verdict).text = message
                counts["failures"] += 1
            elif row.verdict == "new":
                ET.SubElement(tc, "skipped", message="no baseline entry for this metric")
                counts["skipped"] += 1
            elif row.verdict in ("improved", "appeared"):
                ET.SubElement(tc, "system-out").text = (
                    f"{row.metric} improved: baseline {metric_text(row.baseline)}, "
                    f"now {metric_text(row.now)}; consider --update-baseline"
                )
    for key in report.missing:
        why = "in the baseline but not found on disk"
        error(case(key, "log", 0.0), why, "missing", why)
    for key in report.untruthed:
        why = "in the baseline but no truth file beside it any more"
        error(case(key, "log", 0.0), why, "missing", why)
    for key in report.rejected_new:
        why = "new log without baseline entry (--allow-new accepts it)"
        error(case(key, "baseline", 0.0), why, "new", why)
    if report.compared_nothing:
        why = f"compared no metric: no log of {report.baseline_path} among the logs run"
        error(case("regress", "baseline", 0.0), why, "nothing-compared", why)
    totals = {k: str(v) for k, v in counts.items()}
    totals["time"] = f"{report.duration_s:.3f}"
    suite = ET.Element(
        "testsuite",
        {
            "name": "vahead regress",
            **totals,
            "timestamp": report.timestamp,
            "hostname": platform.node() or "localhost",
        },
    )
    props = ET.SubElement(suite, "properties")
    for name, value in (
        ("baseline", str(report.baseline_path)),
        ("method", report.method),
        ("detector", detector_of(report.method)),
        ("vahead_version", __version__),
    ):
        ET.SubElement(props, "property", name=name, value=value)
    suite.extend(cases)
    root = ET.Element("testsuites", {"name": "vahead regress", **totals})
    root.append(suite)
    ET.indent(root)
    return root


def junit_bytes(report: RegressReport) -> bytes:
    """The JUnit XML document (:func:`junit_element`) as UTF-8 with an XML declaration."""
    data: bytes = ET.tostring(junit_element(report), encoding="utf-8", xml_declaration=True)
    return data
