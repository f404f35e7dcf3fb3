"""report.html: one self-contained page (inline CSS, images as base64 data URIs, no scripts),
readable at 1280 px and on a phone, printable.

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
    HP_W,
    INTERVAL_HEADERS,
    INTERVAL_LEVELS,
    NA,
    SUMMARY_HEADERS,
    TARGET_HEADERS,
    ErrorTables,
    RunExtras,
    TargetCard,
    detector_rows,
    fmt,
    fmt_interval,
    fmt_span,
    interval_rows,
    summary_rows,
    summary_table_rows,
    target_rows,
    truth_value,
    warnings_naming,
)
from vahead_cli.runfolder.truth import truth_for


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
body { font-family: system-ui, -apple-system, "Segoe UI", Roboto, sans-serif; margin: 0 auto;
       max-width: 1240px; color: #222; line-height: 1.35; padding: 0.6em 1em 2em; }
h1 { font-size: 1.35em; margin: 0.2em 0 0.1em; }
h1, p, li, dd, figcaption { overflow-wrap: anywhere; }
h2 { font-size: 1.2em; border-bottom: 2px solid #ddd; padding-bottom: 0.15em; margin-top: 1.4em; }
table { border-collapse: collapse; margin: 0.6em 0 1em; font-size: 0.9em; }
th, td { border: 1px solid #ccc; padding: 0.25em 0.6em; text-align: right; }
td { white-space: nowrap; }
.scroll { overflow-x: auto; }
th { background: #f2f2f2; }
td:first-child, th:first-child { text-align: left; }
table.kv td { text-align: left; }
.warnings li { color: #8a4b00; }
.muted { color: #666; font-size: 0.9em; margin: 0.2em 0; }
.cards { display: grid; grid-template-columns: repeat(auto-fill, minmax(270px, 1fr));
         gap: 0.6em; margin: 0.6em 0; }
.card { border: 1px solid #ccc; border-left: 5px solid #1f77b4; border-radius: 4px;
        padding: 0.4em 0.7em; break-inside: avoid; background: #fcfcfc; }
.card h3 { margin: 0 0 0.2em; font-size: 1.05em; }
.card h3 .cls { font-weight: normal; color: #555; }
.card dl { display: grid; grid-template-columns: auto 1fr; gap: 0.05em 0.7em; margin: 0;
           font-size: 0.88em; }
.card dt { color: #555; }
.card dd { margin: 0; font-variant-numeric: tabular-nums; }
.card .big { font-size: 1.15em; font-weight: 600; }
.card .mass { color: #1f77b4; } .card .power { color: #9467bd; }
.card .grade { color: #c45f00; }
.card .iv { color: #555; font-size: 0.9em; display: block; }
.card .iv span, .card .truth span { white-space: nowrap; }
.card ul { margin: 0.2em 0 0; padding-left: 1.1em; font-size: 0.85em; color: #8a4b00; }
.card.none { border-left-color: #999; }
details { margin: 0.8em 0; } summary { cursor: pointer; font-weight: 600; }
figure { margin: 1.2em 0; break-inside: avoid; }
figure img { max-width: 100%; height: auto; border: 1px solid #ddd; }
figcaption { color: #444; font-size: 0.9em; margin-top: 0.3em; }
@media (max-width: 600px) { body { padding: 0.4em; } .cards { grid-template-columns: 1fr; } }
@media print {
  body { max-width: none; font-size: 10pt; padding: 0; }
  .cards { grid-template-columns: repeat(3, 1fr); }
  h2 { break-after: avoid; } figure, .card, table { break-inside: avoid; }
  .scroll { overflow: visible; }
}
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


def html_document(title: str, body: Sequence[str], *, viewport: bool) -> str:
    """A complete HTML5 page: ``title`` (also its heading), the inline :data:`STYLE` and the
    ``body`` parts after the heading.

    ``viewport``: with the meta tag that makes phones show the page at their width.
    """
    wide = '<meta name="viewport" content="width=device-width, initial-scale=1">'
    meta = wide if viewport else ""
    return (
        f'<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">{meta}'
        f"<title>{escape(title)}</title><style>{STYLE}</style></head>"
        f"<body><h1>{escape(title)}</h1>{''.join(body)}</body></html>\n"
    )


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


def _inputs(run: RunData, extras: RunExtras) -> str:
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
        ["truth", _truth_text(run, extras)],
    ]
    return html_table(("input", "value"), rows, "kv")


def _params(run: RunData) -> str:
    if not run.info.params:
        return '<p class="muted">none recorded</p>'
    params = [[str(k), _value(v)] for k, v in sorted(run.info.params.items())]
    return html_table(("name", "value (nominal values used)"), params, "kv")


def _truth_text(run: RunData, extras: RunExtras) -> str:
    parts = []
    if extras.truth_file:
        parts.append(extras.truth_file)
    if run.truth:
        ids = ", ".join(sorted(run.truth))
        parts.append(f"mass/power truth for {ids}")
    if run.validation is not None:
        parts.append("validation.json")
    if run.truth_samples is not None:
        parts.append("truth_samples.csv")
    return "; ".join(parts) or "none"


def _errors(tables: ErrorTables, extras: RunExtras) -> str:
    source = tables.truth_source
    if extras.truth_file and source == "results.json truth":
        source = extras.truth_file
    elif source == "results.json truth":
        source = "the truth file given to analyze --truth (copied into results.json)"
    out = [f'<p class="muted">Truth: {escape(source)}. Unknown values: {NA}.</p>']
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


def figure_html(fig: EmbeddedFigure) -> str:
    """A ``<figure>`` with the image as a data URI, its title and caption (all escaped)."""
    data = base64.b64encode(fig.data).decode("ascii")
    return (
        f'<figure id="fig-{escape(fig.name)}"><img alt="{escape(fig.title)}" '
        f'src="data:{escape(fig.mime)};base64,{data}">'
        f"<figcaption><b>{escape(fig.title)}.</b> {escape(fig.caption)}</figcaption></figure>"
    )


def _levels(card: TargetCard, quantity: str, digits: int, scale: float, extra: str = "") -> str:
    """The 90 % and 50 % intervals of one quantity as the card's second line."""
    parts = [
        f"{level} %: {fmt_interval(card.interval(quantity, level), digits, scale=scale)}"
        for level in INTERVAL_LEVELS[::-1]
    ]
    spans = " · ".join(f"<span>{escape(p)}</span>" for p in ([*parts, extra] if extra else parts))
    return f'<span class="iv">{spans}</span>'


def _big(value: str, unit: str, css: str) -> str:
    text = value if value == NA else f"{value} {unit}"
    return f'<span class="big {css}">{escape(text)}</span>'


def _truth_line(run: RunData, card: TargetCard, extras: RunExtras) -> str:
    truth = truth_for(run.truth, card.target_id)
    grade = truth_value(extras.true_critical_grade_pct, card.target_id)
    parts = []
    if truth is not None and truth.mass_kg is not None:
        parts.append(f"{fmt(truth.mass_kg, 1, scale=1e-3)} t")
    if truth is not None and truth.max_power_w is not None:
        parts.append(f"{fmt(truth.max_power_w, 0, scale=1e-3)} kW")
    if grade is not None:
        parts.append(f"{fmt(grade, 2)} %")
    spans = " · ".join(f"<span>{escape(p)}</span>" for p in parts)
    return f'<dt>truth</dt><dd class="truth">{spans}</dd>' if parts else ""


def _card(run: RunData, card: TargetCard, extras: RunExtras, warnings: Sequence[str]) -> str:
    """One target's card: id, class, span, mass, power, critical grade, trusted-from, warnings."""
    tid = escape(card.target_id)
    kind = escape(card.vehicle_class or "unknown class")
    span = escape(fmt_span(card.t_start_s, card.t_end_s))
    mass = fmt(card.mass_kg, 1, scale=1e-3)
    power = fmt(card.max_power_w, 0, scale=1e-3)
    hp = fmt(card.max_power_w, 0, scale=1.0 / HP_W)
    grade = fmt(card.critical_grade_pct, 2)
    trusted = fmt(card.trusted_from_s, 0)
    measured = f"measured {fmt(card.critical_grade_pct_measured, 2)}"
    rows = [
        f"<dt>mass</dt><dd>{_big(mass, 't', 'mass')} {_levels(card, 'mass_kg', 1, 1e-3)}</dd>",
        f"<dt>max power</dt><dd>{_big(power, 'kW', 'power')}"
        f"{escape('' if hp == NA else f' ({hp} hp)')} {_levels(card, 'max_power_w', 0, 1e-3)}</dd>",
        f"<dt>crit. grade</dt><dd>{_big(grade, '%', 'grade')} "
        f"{_levels(card, 'critical_grade_pct', 2, 1.0, measured)}</dd>",
        f"<dt>trusted from</dt><dd>{escape(trusted if trusted == NA else trusted + ' s')}</dd>",
        _truth_line(run, card, extras),
    ]
    notes = [f"{w.code}: {w.message}" if w.code else w.message for w in card.warnings]
    notes += [w for w in warnings_naming(card.target_id, warnings) if w not in notes]
    items = "".join(f"<li>{escape(n)}</li>" for n in notes)
    css = "card" if card.mass_kg is not None else "card none"
    return (
        f'<article class="{css}" id="card-{tid}"><h3>Target {tid} '
        f'<span class="cls">· {kind} · {span}</span></h3><dl>{"".join(rows)}</dl>'
        f"{f'<ul>{items}</ul>' if items else ''}</article>"
    )


def _cards(run: RunData, extras: RunExtras, warnings: Sequence[str]) -> tuple[str, list[str]]:
    """The cards section and the warnings no card shows."""
    cards = list(extras.cards.values())
    heavy = [c for c in cards if c.heavy]
    others = [c for c in cards if not c.heavy]
    shown = {w for c in cards for w in warnings_naming(c.target_id, warnings)}
    out = ['<section id="targets">']
    if heavy:
        out.append('<div class="cards">')
        out += [_card(run, c, extras, warnings) for c in heavy]
        out.append("</div>")
    else:
        out.append('<p class="muted">no heavy target estimated in this drive</p>')
    if others:
        named = ", ".join(
            f"{c.target_id} ({c.vehicle_class or 'unknown'}, {fmt_span(c.t_start_s, c.t_end_s)})"
            for c in others
        )
        out.append(f'<p class="muted">Not estimated (not heavy): {escape(named)}.</p>')
    out.append("</section>")
    return "".join(out), [w for w in warnings if w not in shown]


def render_html(
    run: RunData,
    *,
    figures: Sequence[EmbeddedFigure],
    tables: ErrorTables | None,
    warnings: Sequence[str],
    extras: RunExtras,
    prediction: str = "",
) -> str:
    """The report page as one string, in the order a reader asks.

    First one card per heavy target (id, class, time span, mass, power and critical grade
    with their 50/90 % intervals, trusted-from time, warnings), then the error tables (with
    truth), then the figures, then inputs, parameters and every target's row folded in
    ``<details>``.

    Parameters
    ----------
    run
        The run.
    figures
        Encoded figures in page order.
    tables
        Error tables, or ``None`` when the run has no truth.
    warnings
        Plain sentences; those naming a target go on its card, the rest under the cards.
    extras
        Cards and truth quantities (:func:`vahead_cli.report.read_extras`).
    prediction
        The prediction section (:func:`vahead_cli.report.prediction.prediction_section`),
        placed before the figures.

    Returns
    -------
    str
        A complete HTML5 document.
    """
    title = f"vahead report — {run.info.input or run.run_dir.name}"
    body = [
        f'<p class="muted">{len(run.targets)} target segment(s); method '
        f"{escape(run.info.method or NA)}; vahead {escape(run.info.vahead_version or NA)}. "
        "Intervals are central 50 % / 90 %; — = unknown.</p>"
    ]
    cards, rest = _cards(run, extras, warnings)
    body.append(cards)
    if rest:
        items = "".join(f"<li>{escape(w)}</li>" for w in rest)
        body.append(f'<ul class="warnings">{items}</ul>')
    if tables is not None:
        body.append("<h2>Errors against truth</h2>" + _errors(tables, extras))
    body.append(_sensitivity(run))
    body.append(prediction)
    body.append("<h2>Figures</h2>")
    body += [figure_html(f) for f in figures]
    body.append("<h2>Inputs and parameters</h2>")
    body.append(f"<details><summary>Inputs</summary>{_inputs(run, extras)}</details>")
    body.append(f"<details><summary>Parameters</summary>{_params(run)}</details>")
    if run.targets:
        body.append(
            "<details><summary>Every target segment</summary>"
            + html_table(SUMMARY_HEADERS, summary_table_rows(run))
            + "</details>"
        )
    return html_document(title, body, viewport=True)
