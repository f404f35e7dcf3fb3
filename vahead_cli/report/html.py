"""report.html: one self-contained page (inline CSS, images as base64 data URIs, no scripts).

Every text that comes from a file is escaped with :func:`html.escape`.
"""

from __future__ import annotations

import base64
import datetime as dt
import html
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Final

from vahead_cli.report.load import RunData
from vahead_cli.report.tables import (
    DETECTOR_HEADERS,
    INTERVAL_HEADERS,
    NA,
    SUMMARY_HEADERS,
    TARGET_HEADERS,
    ErrorTables,
    detector_rows,
    fmt,
    interval_rows,
    summary_rows,
    summary_table_rows,
    target_rows,
)


@dataclass(frozen=True, kw_only=True)
class EmbeddedFigure:
    """An encoded figure for the page."""

    name: str
    title: str
    caption: str
    #: ``image/png`` or ``image/svg+xml``.
    mime: str
    data: bytes


STYLE: Final = """
body { font-family: system-ui, -apple-system, "Segoe UI", Roboto, sans-serif; margin: 2em auto;
       max-width: 1100px; color: #222; line-height: 1.4; padding: 0 1em; }
h1 { font-size: 1.6em; margin-bottom: 0.2em; }
h2 { border-bottom: 2px solid #ddd; padding-bottom: 0.2em; margin-top: 1.8em; }
table { border-collapse: collapse; margin: 0.6em 0 1em; font-size: 0.9em; }
th, td { border: 1px solid #ccc; padding: 0.25em 0.6em; text-align: right; }
td { white-space: nowrap; }
.scroll { overflow-x: auto; }
th { background: #f2f2f2; }
td:first-child, th:first-child { text-align: left; }
table.kv td { text-align: left; }
.warnings li { color: #8a4b00; }
.muted { color: #666; font-size: 0.9em; }
figure { margin: 1.2em 0; }
figure img { max-width: 100%; border: 1px solid #ddd; }
figcaption { color: #444; font-size: 0.9em; margin-top: 0.3em; }
"""


def escape(value: Any) -> str:
    """``value`` as HTML text (quotes escaped too)."""
    return html.escape(str(value), quote=True)


def html_table(headers: Sequence[str], rows: Sequence[Sequence[Any]], css: str = "") -> str:
    """A scrollable HTML table of ``rows`` under ``headers``, every cell escaped."""
    cls = f' class="{escape(css)}"' if css else ""
    head = "".join(f"<th>{escape(h)}</th>" for h in headers)
    body = "".join("<tr>" + "".join(f"<td>{escape(c)}</td>" for c in row) + "</tr>" for row in rows)
    table = f"<table{cls}><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"
    return f'<div class="scroll">{table}</div>'


def _value(value: Any) -> str:
    if value is None:
        return NA
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        return f"{value:.6g}" if math.isfinite(value) else NA
    if isinstance(value, list | tuple):
        return ", ".join(_value(v) for v in value) or NA
    return str(value)


def _start_time(ns: Any) -> str:
    if isinstance(ns, bool) or not isinstance(ns, int | float):
        return NA
    try:
        when = dt.datetime.fromtimestamp(float(ns) / 1e9, tz=dt.timezone.utc)
    except (OverflowError, OSError, ValueError):
        return str(ns)
    return when.isoformat(timespec="milliseconds")


def _inputs(run: RunData) -> str:
    info, drive = run.info, run.info.drive
    duration = drive.get("duration_s")
    rows = [
        ["input", _value(info.input)],
        ["source file(s)", _value(drive.get("source"))],
        ["format", _value(drive.get("format"))],
        ["signal map", _value(drive.get("signal_map"))],
        ["log start (UTC)", _start_time(drive.get("start_time_ns"))],
        [
            "duration [s]",
            fmt(float(duration), 1) if isinstance(duration, int | float) else NA,
        ],
        ["method", _value(info.method)],
        ["situation detector", _value(info.detector)],
        ["vahead version", _value(info.vahead_version)],
        ["run folder", str(run.run_dir)],
        ["truth", _truth_text(run)],
    ]
    out = html_table(("input", "value"), rows, "kv")
    if info.params:
        params = [[str(k), _value(v)] for k, v in sorted(info.params.items())]
        out += "<h3>Parameters (nominal values used)</h3>" + html_table(
            ("name", "value"), params, "kv"
        )
    return out


def _truth_text(run: RunData) -> str:
    parts = []
    if run.truth:
        ids = ", ".join(sorted(run.truth))
        parts.append(f"mass/power truth for {ids}")
    if run.validation is not None:
        parts.append("validation.json")
    if run.truth_samples is not None:
        parts.append("truth_samples.csv")
    return "; ".join(parts) or "none"


def _errors(tables: ErrorTables) -> str:
    out = [f'<p class="muted">Truth: {escape(tables.truth_source)}. Unknown values: {NA}.</p>']
    out.append("<h3>Summary</h3>" + html_table(("metric", "value"), summary_rows(tables), "kv"))
    out.append("<h3>Per target</h3>" + html_table(TARGET_HEADERS, target_rows(tables)))
    if tables.intervals:
        out.append(
            "<h3>Per coasting interval</h3>" + html_table(INTERVAL_HEADERS, interval_rows(tables))
        )
    if tables.detectors:
        out.append(
            "<h3>Situation detectors (sample-wise)</h3>"
            + html_table(DETECTOR_HEADERS, detector_rows(tables))
        )
    out.append(
        '<p class="muted">Error = 100·(estimated − true)/true. Critical-grade error = estimated − '
        "measured [percentage points]. Time to first estimate counts from the segment start. "
        "Detectors are scored per sample over the samples that have a target and a known true "
        "state: precision = tp/(tp+fp), recall = tp/(tp+fn).</p>"
    )
    return "".join(out)


def _sensitivity(run: RunData) -> str:
    sens = run.sensitivity
    if sens is None:
        return ""
    rows = [
        [
            r.label,
            fmt(r.cd, 3),
            fmt(r.front_area_m2, 2),
            fmt(r.cd * r.front_area_m2, 2),
            fmt(r.cr, 4),
            fmt(r.mass_kg, 2, scale=1e-3),
            fmt(r.max_power_w, 0, scale=1e-3),
            fmt(r.critical_grade_pct, 2),
        ]
        for r in sens.runs
    ]
    headers = (
        "run",
        "C_d",
        "A [m²]",
        "C_dA [m²]",
        "c_r",
        "mass [t]",
        "max power [kW]",
        "crit. grade [%]",
    )
    return "<h2>Sensitivity runs</h2>" + html_table(headers, rows)


def _figure(fig: EmbeddedFigure) -> str:
    data = base64.b64encode(fig.data).decode("ascii")
    return (
        f'<figure id="fig-{escape(fig.name)}"><img alt="{escape(fig.title)}" '
        f'src="data:{escape(fig.mime)};base64,{data}">'
        f"<figcaption><b>{escape(fig.title)}.</b> {escape(fig.caption)}</figcaption></figure>"
    )


def render_html(
    run: RunData,
    *,
    figures: Sequence[EmbeddedFigure],
    tables: ErrorTables | None,
    warnings: Sequence[str],
) -> str:
    """The report page as one string.

    Parameters
    ----------
    run
        The run.
    figures
        Encoded figures in page order.
    tables
        Error tables, or ``None`` when the run has no truth.
    warnings
        Plain sentences shown near the top.

    Returns
    -------
    str
        A complete HTML5 document.
    """
    title = f"vahead report — {run.info.input or run.run_dir.name}"
    body = [f"<h1>{escape(title)}</h1>"]
    body.append(
        f'<p class="muted">{len(run.targets)} target segment(s); method '
        f"{escape(run.info.method or NA)}; vahead {escape(run.info.vahead_version or NA)}.</p>"
    )
    body.append("<h2>Warnings</h2>")
    if warnings:
        items = "".join(f"<li>{escape(w)}</li>" for w in warnings)
        body.append(f'<ul class="warnings">{items}</ul>')
    else:
        body.append('<p class="muted">none</p>')
    body.append("<h2>Inputs and parameters</h2>" + _inputs(run))
    body.append("<h2>Targets</h2>")
    if run.targets:
        body.append(html_table(SUMMARY_HEADERS, summary_table_rows(run)))
    else:
        body.append('<p class="muted">no target in this drive</p>')
    body.append("<h2>Errors against truth</h2>")
    if tables is not None:
        body.append(_errors(tables))
    else:
        body.append('<p class="muted">no truth for this run: no error tables</p>')
    body.append(_sensitivity(run))
    body.append("<h2>Figures</h2>")
    body += [_figure(f) for f in figures]
    return (
        '<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
        f"<title>{escape(title)}</title><style>{STYLE}</style></head>"
        f"<body>{''.join(body)}</body></html>\n"
    )
