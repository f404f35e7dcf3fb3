"""The console summary of a run: one line per heavy target, in the order of report.html.

Pure functions of the typed results.json document (no file, no terminal): the CLI prints
:func:`summary_lines` after ``analyze`` (nothing with ``--quiet``) and :func:`summary_json`
with ``--json``.
"""

from __future__ import annotations

from typing import Any, Final

from vahead_cli.report.tables import (
    HP_W,
    NA,
    TargetCard,
    fmt,
    fmt_interval,
    fmt_span,
    target_cards,
    text_table,
    warnings_naming,
)
from vahead_cli.runfolder.document import ResultsDocument

#: Column heads of the console table (units in brackets; intervals are central 90 %).
CONSOLE_HEADERS: Final = (
    "target",
    "class",
    "time",
    "mass [t]",
    "mass 90 % [t]",
    "power [kW]",
    "power [hp]",
    "crit. grade [%]",
    "grade 90 % [%]",
    "trusted from [s]",
    "warnings",
)


def _row(card: TargetCard) -> list[str]:
    codes = [w.code or "warning" for w in card.warnings]
    return [
        card.target_id,
        card.vehicle_class or NA,
        fmt_span(card.t_start_s, card.t_end_s),
        fmt(card.mass_kg, 1, scale=1e-3),
        fmt_interval(card.interval("mass_kg", "90"), 1, scale=1e-3),
        fmt(card.max_power_w, 0, scale=1e-3),
        fmt(card.max_power_w, 0, scale=1.0 / HP_W),
        fmt(card.critical_grade_pct, 2),
        fmt_interval(card.interval("critical_grade_pct", "90"), 2),
        fmt(card.trusted_from_s, 0),
        ", ".join(codes) or NA,
    ]


def summary_lines(doc: ResultsDocument) -> list[str]:
    """The console summary of a results.json document, as lines without line ends.

    A table with one row per heavy (estimated) target in time order — id, class, time span,
    mass with its 90 % interval, power, critical grade with its 90 % interval, trusted-from
    time, warning codes — then one line naming the targets not estimated, the heavy targets'
    warnings, and the run's warnings (but those about a target not estimated). Unknown values
    are ``—``.

    Parameters
    ----------
    doc
        The typed results.json (``vahead.results/1``), as the job wrote it or
        :func:`vahead_cli.runfolder.results.read_results` read it.

    Returns
    -------
    list of str
        The lines to print.

    Raises
    ------
    ResultsError
        A target's interval is broken (not ``[low, high]``, or low above high).
    """
    cards = target_cards(doc)
    heavy = [c for c in cards if c.heavy]
    others = [c for c in cards if not c.heavy]
    lines: list[str] = []
    if heavy:
        lines += text_table(CONSOLE_HEADERS, [_row(c) for c in heavy]).splitlines()
    else:
        lines.append("no heavy target estimated in this drive")
    if others:
        named = ", ".join(f"{c.target_id} ({c.vehicle_class or 'unknown'})" for c in others)
        lines.append(f"not estimated (not heavy): {named}")
    for card in heavy:
        lines += [f"target {card.target_id}: {w.message}" for w in card.warnings]
    warnings = doc.warnings
    listed = {w for c in others for w in warnings_naming(c.target_id, warnings)}
    lines += [f"warning: {w}" for w in warnings if w not in listed]
    return lines


def summary_json(doc: ResultsDocument) -> list[dict[str, Any]]:
    """The same summary for scripts: one JSON-ready object per target, SI units, null = unknown.

    Parameters
    ----------
    doc
        As :func:`summary_lines`.

    Returns
    -------
    list of dict
        Per target in time order: ``target_id, vehicle_class, heavy, t_start_s, t_end_s,
        mass_kg, max_power_w, critical_grade_pct, critical_grade_pct_measured, intervals``
        (quantity -> level -> [low, high]), ``trusted_from_s, warnings`` ([{code, message}]).
    """
    return [
        {
            "target_id": c.target_id,
            "vehicle_class": c.vehicle_class,
            "heavy": c.heavy,
            "t_start_s": c.t_start_s,
            "t_end_s": c.t_end_s,
            "mass_kg": c.mass_kg,
            "max_power_w": c.max_power_w,
            "critical_grade_pct": c.critical_grade_pct,
            "critical_grade_pct_measured": c.critical_grade_pct_measured,
            "intervals": {
                q: {level: list(pair) for level, pair in levels.items()}
                for q, levels in c.intervals.items()
            },
            "trusted_from_s": c.trusted_from_s,
            "warnings": [{"code": w.code, "message": w.message} for w in c.warnings],
        }
        for c in target_cards(doc)
    ]
