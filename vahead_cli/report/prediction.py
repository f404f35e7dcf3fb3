"""The prediction of the truck ahead in the report: the hindsight score tables and the climbs.

From a run folder's prediction_scores.csv (:func:`vahead_cli.prediction.score.hindsight_scores`),
predictions.csv and climbs.csv: the MAE tables by horizon (all and climb samples, beside the
baselines; against the measured and, with truth, the true target speed) as terminal lines for
``vahead analyze`` and as the report's section, which puts the tables first and then one
figure per climb of predicted vs actual speed (:func:`climb_figure`, the first
:data:`MAX_CLIMB_FIGURES` climbs).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Final

import numpy as np
import pandas as pd
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from vahead_cli.prediction.score import CLIMB_MINIMUM, CONSTANT_SPEED, KMH_PER_MPS, REFERENCES
from vahead_cli.report.figures import (
    BAND_ALPHA,
    PALETTE,
    FigureSpec,
    _axes_figure,
    _note,
    _zero_based,
    safe_name,
)
from vahead_cli.report.html import EmbeddedFigure, escape, figure_html, html_table
from vahead_cli.report.load import RunData
from vahead_cli.report.tables import NA, RunExtras, fmt, text_table

#: Climb figures drawn at most (the first in time order): the report's cost must not grow
#: with the drive's length (issue 20).
MAX_CLIMB_FIGURES: Final = 6
#: Time span of a climb figure around the issue time [s]: 10 s before it to 250 s after
#: (the 60 s lead, then ≥ 3 min on the climb; a 2 km climb at 40 km/h takes 180 s).
CLIMB_WINDOW_S: Final = (-10.0, 250.0)
#: Horizons [s] whose predictions are drawn as lines at the time they predict.
LINE_HORIZONS_S: Final = (30.0, 60.0)
#: Headings of the two reference speeds.
REFERENCE_TITLES: Final = {
    "measured": "against the measured target speed (hindsight, no truth needed)",
    "true": "against the true target speed (truth file)",
}


# --------------------------------------------------------------------------- tables


def mae_rows(scores: pd.DataFrame, reference: str) -> tuple[list[str], list[list[str]]]:
    """Headers and rows of one MAE table [km/h]: a row per predictor, a column per horizon
    with ``all / climb`` samples, and the first predictor's 90 % band coverage.

    Empty rows when ``scores`` holds nothing for ``reference``.
    """
    tab = scores[(scores["reference"] == reference) & (scores["samples"] != CLIMB_MINIMUM)]
    horizons = sorted(float(h) for h in tab["horizon_s"].dropna().unique())
    headers = ["predictor", *(f"{h:.0f} s" for h in horizons)]
    if tab.empty:
        return headers, []
    cell = tab.set_index(["predictor", "horizon_s", "samples"])

    def pair(name: str, h: float, column: str, scale: float, digits: int) -> str:
        values = [
            fmt(_value(cell, (name, h, subset), column), digits, scale=scale)
            for subset in ("all", "climb")
        ]
        return " / ".join(values)

    names = list(dict.fromkeys(tab["predictor"]))
    rows = [[n, *(pair(n, h, "mae_mps", KMH_PER_MPS, 1) for h in horizons)] for n in names]
    first = next(n for n in names if n != CONSTANT_SPEED) if len(names) > 1 else names[0]
    rows.append(
        [f"90 % band holds ({first})", *(pair(first, h, "band_coverage", 100, 0) for h in horizons)]
    )
    rows.append(
        ["samples", *(pair(first, h, "n", 1, 0) for h in horizons)],
    )
    return headers, rows


def _value(cell: pd.DataFrame, key: tuple[str, float, str], column: str) -> float | None:
    if key not in cell.index:
        return None
    return _finite(cell.loc[key, column])


def minimum_rows(scores: pd.DataFrame) -> list[list[str]]:
    """Per predictor: climbs scored, minimum-speed MAE [km/h], median place error [m]."""
    rows = scores[scores["samples"] == CLIMB_MINIMUM]
    return [
        [
            str(r.predictor),
            fmt(_finite(r.n), 0),
            fmt(_finite(r.mae_mps), 1, scale=KMH_PER_MPS),
            fmt(_finite(r.place_error_median_m), 0),
        ]
        for r in rows.itertuples(index=False)
    ]


MINIMUM_HEADERS: Final = (
    "predictor",
    "climbs scored",
    "min speed MAE [km/h]",
    "place error median [m]",
)


def _finite(value: object) -> float | None:
    number = float(value) if isinstance(value, int | float | np.number) else float("nan")
    return number if np.isfinite(number) else None


def score_lines(scores: pd.DataFrame | None) -> list[str]:
    """The terminal block of ``vahead analyze``: the MAE tables, then the climb minimum.

    Nothing when the run has no scores.
    """
    if scores is None or scores.empty:
        return []
    lines: list[str] = []
    for reference in REFERENCES:
        headers, rows = mae_rows(scores, reference)
        if rows:
            lines.append(
                f"prediction of the truck ahead, MAE [km/h] {REFERENCE_TITLES[reference]}, "
                "all / climb samples:"
            )
            lines += text_table(headers, rows).splitlines()
    minimum = minimum_rows(scores)
    if minimum:
        lines.append("minimum speed on climbs (issued 60 s before the climb):")
        lines += text_table(MINIMUM_HEADERS, minimum).splitlines()
    return lines


def prediction_section(scores: pd.DataFrame | None, figures: Sequence[EmbeddedFigure]) -> str:
    """The report's prediction section: the score tables first, then the climb figures.

    Empty when the run has neither scores nor climb figures.
    """
    if (scores is None or scores.empty) and not figures:
        return ""
    out = ['<section id="prediction"><h2>Prediction of the truck ahead</h2>']
    if scores is not None and not scores.empty:
        out.append(
            '<p class="muted">Hindsight: each prediction (predictions.csv) against what the '
            "target did next. MAE in km/h, all samples / samples on a climb; constant speed "
            f"holds the speed at the issue time. Unknown values: {NA}.</p>"
        )
        for reference in REFERENCES:
            headers, rows = mae_rows(scores, reference)
            if rows:
                out.append(f"<h3>MAE {escape(REFERENCE_TITLES[reference])}</h3>")
                out.append(html_table(headers, rows))
        minimum = minimum_rows(scores)
        if minimum:
            out.append("<h3>Minimum speed on climbs (issued 60 s before the climb)</h3>")
            out.append(html_table(MINIMUM_HEADERS, minimum))
    out += [figure_html(f) for f in figures]
    out.append("</section>")
    return "".join(out)


# --------------------------------------------------------------------------- figures


def climb_figure(
    run: RunData,
    climb: pd.Series,
    predictions: pd.DataFrame,
    *,
    ax: Axes | None = None,
) -> Figure:
    """Predicted vs actual speed of a target on one climb [km/h] over time since the issue.

    The measured target speed; the prediction issued 60 s before the climb at each horizon
    with its 90 % band; the 30 s and 60 s predictions of every second drawn at the time they
    predict; the predicted and actual minimum speeds on the climb.

    Parameters
    ----------
    run
        The run (estimates.csv holds the measured speed).
    climb
        One row of climbs.csv.
    predictions
        predictions.csv.
    ax
        Axes to draw into; a new Figure when ``None``.

    Returns
    -------
    Figure
    """
    fig, ax = _axes_figure(ax)
    target_id, issued_s = str(climb["target_id"]), float(climb["issued_t_s"])
    lo_s, hi_s = CLIMB_WINDOW_S
    t_s = run.t_s
    rows = slice(
        int(np.searchsorted(t_s, issued_s + lo_s, side="left")),
        int(np.searchsorted(t_s, issued_s + hi_s, side="right")),
    )
    same = run.target_ids[rows] == target_id
    speed = run.estimates["target_speed_mps"].to_numpy(dtype=np.float64)[rows]
    x = t_s[rows][same] - issued_s
    ax.plot(x, KMH_PER_MPS * speed[same], color=PALETTE["speed"], lw=1.4, label="measured speed")
    mine = predictions[predictions["target_id"] == target_id]
    for horizon, style in zip(LINE_HORIZONS_S, ("-.", "--"), strict=True):
        at = mine[mine["horizon_s"] == horizon]
        when = at["t_s"].to_numpy(dtype=np.float64) + horizon - issued_s
        inside = (when >= lo_s) & (when <= hi_s)
        ax.plot(
            when[inside],
            KMH_PER_MPS * at["predicted_speed_mps"].to_numpy(dtype=np.float64)[inside],
            style,
            color=PALETTE["prediction"],
            lw=1.0,
            label=f"predicted {horizon:.0f} s before",
        )
    issued = mine[np.abs(mine["t_s"] - issued_s) < 0.5].sort_values("horizon_s")
    horizon = issued["horizon_s"].to_numpy(dtype=np.float64)
    ax.plot(
        horizon,
        KMH_PER_MPS * issued["predicted_speed_mps"].to_numpy(dtype=np.float64),
        "o-",
        color=PALETTE["prediction"],
        label="predicted at the issue time",
    )
    for value, style, label in (
        (climb["predicted_min_speed_mps"], "--", "predicted minimum"),
        (climb["actual_min_speed_mps"], ":", "actual minimum"),
    ):
        if pd.notna(value):
            color = PALETTE["prediction"] if style == "--" else PALETTE["speed"]
            ax.axhline(KMH_PER_MPS * float(value), color=color, ls=style, lw=0.9, label=label)
    low_lim, high_lim = _zero_based(ax)
    if horizon.size:
        band = [
            np.clip(KMH_PER_MPS * issued[c].to_numpy(np.float64), low_lim, high_lim)
            for c in ("predicted_speed_low_mps", "predicted_speed_high_mps")
        ]
        ax.fill_between(
            horizon,
            *band,
            color=PALETTE["prediction"],
            alpha=BAND_ALPHA["90"],
            lw=0,
            label="90 % band",
        )
    if not same.any():
        _note(ax, f"target {target_id} not in estimates.csv here")
    ax.set_ylim(low_lim, high_lim)
    ax.set_xlim(lo_s, hi_s)
    ax.set_title(
        f"target {target_id}, climb {float(climb['climb_start_m']):.0f}–"
        f"{float(climb['climb_end_m']):.0f} m, issued at {issued_s:.0f} s",
        fontsize="medium",
    )
    ax.set_xlabel("time after the prediction was issued [s]")
    ax.set_ylabel("speed [km/h]")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="lower left", ncols=2, fontsize="small", frameon=False)
    return fig


def climb_figures(run: RunData, extras: RunExtras) -> list[FigureSpec]:
    """One figure per predicted climb, the first :data:`MAX_CLIMB_FIGURES` in time order."""
    if extras.predictions is None or extras.climbs is None:
        return []
    climbs = extras.climbs[extras.climbs["issued_t_s"].notna()].sort_values("issued_t_s")
    more = len(climbs) - MAX_CLIMB_FIGURES
    specs = []
    for k, (_, climb) in enumerate(climbs.head(MAX_CLIMB_FIGURES).iterrows()):
        specs.append(
            FigureSpec(
                name=f"climb_{k + 1}_{safe_name(str(climb['target_id']))}",
                title=(f"Climb {k + 1}: target {climb['target_id']}, predicted vs measured speed"),
                caption=(
                    "Grey: the target's measured speed. Pink dots: the prediction issued 60 s "
                    "before the climb, 10–120 s ahead, with its 90 % band; pink lines: the "
                    "predictions made 30 s and 60 s earlier for each moment. Horizontal lines: "
                    "predicted (dashed) and actual (dotted) minimum speed on the climb."
                    + (
                        f" The first {MAX_CLIMB_FIGURES} climbs; {more} more in climbs.csv."
                        if more > 0
                        else ""
                    )
                ),
                figure=climb_figure(run, climb, extras.predictions),
            )
        )
    return specs
