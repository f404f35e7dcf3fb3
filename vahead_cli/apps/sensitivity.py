"""Sensitivity of the estimates to the nominal C_d, A and c_r (thesis 7.2, figure 7.4).

The same drive — read once — is estimated again with the nominal parameters at the limits of
Table 7.2 (C_d 0.64/1.1, A 9/12 m², c_r 0.006/0.01), one at a time or on the full 3 × 3 × 3
grid of {min, nominal, max}, through ``dataclasses.replace`` of ``AnalysisSettings.vehicle``.

c_r and the 31 t switch: the nominal level keeps the thesis's switch (0.007 up to 31 t, 0.009
above, chosen from the last mass estimate, section 4.2). A c_r variant sets *both* values to
the limit: Table 7.2 gives one range for every heavy vehicle, and a variant that still switched
would move c_r in two steps and mix the parameter's effect with the switch's. In
sensitivity.json ``cr`` of a run is its light value (0.007 for the nominal level) and
``cr_heavy`` the value above 31 t.

The mass estimate scales with the assumed ρC_dA (m = −ρC_dA/(2κ)) and shifts with c_r (which
enters κ as g c_r/v²), while the critical grade (5.9) depends only on the lumped ratios the data
determine (κ and F_w,max/m): it should move far less. :func:`finding` states what the runs show.

With the robust method (``method="robust"``) a c_r variant is a *known* c_r: the centre of
its c_r prior with the σ of a measured tyre
(:func:`vahead_cli.estimation.types.known_priors`, as a
vehicle file's ``cr``); its nominal level is its own prior (0.0075 ± 0.0015). C_d and A enter
only the conversion of C_air into mass.
"""

from __future__ import annotations

import itertools
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Final

import numpy as np
import pandas as pd

from vahead_cli.apps.jobs import JobOutput, RunFolder, estimator_of, run_job
from vahead_cli.apps.options import DEFAULT_OPTIONS, JobOptions, detector_of
from vahead_cli.apps.text import text_table
from vahead_cli.arrays import FloatArray
from vahead_cli.errors import MissingSignalError, VaheadError
from vahead_cli.estimation.names import method_name
from vahead_cli.estimation.pipeline import analyze_frame, analyze_own
from vahead_cli.estimation.types import AnalysisSettings, DriveResult, TrackResult, known_priors
from vahead_cli.frame.drive import DriveFrame
from vahead_cli.physics import VehicleParams
from vahead_cli.runfolder.files import check_run_dir
from vahead_cli.runfolder.parse import finite_or_none
from vahead_cli.runfolder.schemas import SENSITIVITY_SCHEMA
from vahead_cli.runfolder.vehicle import OwnVehicle

#: Level names of each parameter, in run order.
LEVELS: Final = ("min", "nominal", "max")


@dataclass(frozen=True, kw_only=True)
class SensitivityLimits:
    """The parameter limits of the sensitivity runs.

    Attributes
    ----------
    cd
        Drag coefficient [-] (min, max): 0.64, 1.1 (thesis Table 7.2).
    front_area_m2
        Frontal area [m²] (min, max): 9, 12 (Table 7.2).
    cr
        Rolling resistance coefficient [-] (min, max): 0.006, 0.01 (Table 7.2).
    """

    cd: tuple[float, float] = (0.64, 1.1)
    front_area_m2: tuple[float, float] = (9.0, 12.0)
    cr: tuple[float, float] = (0.006, 0.01)


@dataclass(frozen=True, kw_only=True)
class Variant:
    """One parameter set of the sensitivity runs."""

    label: str
    vehicle: VehicleParams
    #: Level of each parameter: "min", "nominal" or "max".
    levels: dict[str, str] = field(default_factory=dict)


def variants(
    nominal: VehicleParams, limits: SensitivityLimits | None = None, *, grid: bool = True
) -> tuple[Variant, ...]:
    """The parameter sets: the nominal one first, then one-at-a-time or the full grid.

    Labels name the parameters away from nominal: ``"nominal"``, ``"cd_min"``,
    ``"A_max+cr_min"``, ...; with ``grid`` all 27 combinations, else the nominal set and the six
    single-parameter limits.
    """
    lim = limits or SensitivityLimits()
    cds = (lim.cd[0], nominal.cd, lim.cd[1])
    areas = (lim.front_area_m2[0], nominal.front_area_m2, lim.front_area_m2[1])
    # None = the nominal level: keep the 31 t switch (module docstring).
    crs: tuple[float | None, ...] = (lim.cr[0], None, lim.cr[1])
    combos = list(itertools.product(range(3), repeat=3))
    combos.sort(key=lambda c: (sum(i != 1 for i in c), c))
    out: list[Variant] = []
    for combo in combos:
        off = sum(i != 1 for i in combo)
        if not grid and off > 1:
            continue
        levels = dict(zip(("cd", "A", "cr"), (LEVELS[i] for i in combo), strict=True))
        vehicle = replace(nominal, cd=cds[combo[0]], front_area_m2=areas[combo[1]])
        cr = crs[combo[2]]
        if cr is not None:
            vehicle = replace(vehicle, cr_light=cr, cr_heavy=cr)
        label = "+".join(f"{k}_{lvl}" for k, lvl in levels.items() if lvl != "nominal")
        out.append(Variant(label=label or "nominal", vehicle=vehicle, levels=levels))
    return tuple(out)


@dataclass(frozen=True, kw_only=True)
class SensitivityRun:
    """One variant's estimates of the chosen vehicle."""

    variant: Variant
    result: DriveResult
    track: TrackResult
    #: The settings of this run.
    settings: AnalysisSettings

    @property
    def mass_kg(self) -> float:
        """Final mass estimate [kg] (NaN if none)."""
        return self.track.final("mass_kg")

    @property
    def max_power_w(self) -> float:
        """Final P_max estimate [W] (NaN if none)."""
        return self.track.final("max_power_w")

    @property
    def critical_grade_pct(self) -> float:
        """Final estimated critical grade [%] (NaN if none)."""
        return self.track.final("critical_grade_pct_estimated")


@dataclass(frozen=True, kw_only=True)
class SensitivityResult:
    """All runs on one drive and the files they make."""

    subject: str
    target_id: str
    runs: tuple[SensitivityRun, ...]
    #: sensitivity.json
    document: dict[str, Any]
    #: sensitivity.csv: t_s and the mass estimate [kg] of each run
    mass_table: pd.DataFrame

    @property
    def nominal(self) -> SensitivityRun:
        """The run with the nominal parameters."""
        return self.runs[0]


def _pick_track(result: DriveResult, target_id: str | None) -> TrackResult:
    tracks = [r for r in result.tracks if r.track.estimated]
    if target_id is not None:
        mine = [r for r in result.tracks if r.track.target_id == str(target_id)]
        if not mine:
            ids = ", ".join(dict.fromkeys(r.track.target_id for r in result.tracks)) or "none"
            raise MissingSignalError(f"target {target_id!r} not in the drive (targets: {ids})")
        return max(mine, key=lambda r: r.track.n)
    if not tracks:
        raise MissingSignalError(
            "no heavy target vehicle in the drive to re-estimate; use --own for the own vehicle"
        )
    with_mass = [r for r in tracks if np.isfinite(r.final("mass_kg"))]
    return max(with_mass or tracks, key=lambda r: r.track.n)


def _spread(values: Sequence[float], nominal: float, *, absolute: bool) -> dict[str, Any]:
    known = [v for v in values if np.isfinite(v)]
    if not known:
        return {"min": None, "max": None, "nominal": finite_or_none(nominal)}
    lo, hi = min(known), max(known)
    out: dict[str, Any] = {"min": lo, "max": hi, "nominal": finite_or_none(nominal)}
    rel = (hi - lo) / abs(nominal) if np.isfinite(nominal) and nominal != 0 else None
    if absolute:
        out["abs_spread_pp"] = hi - lo
    out["rel_spread"] = rel
    return out


def finding(spread: dict[str, dict[str, Any]], runs: int) -> str:
    """The result in words: how far mass and critical grade move across the runs."""
    mass, grade = spread["mass_kg"], spread["critical_grade_pct"]
    if mass.get("min") is None or grade.get("min") is None:
        return (
            f"Across the {runs} runs the mass or the critical grade was never estimated: "
            "no comparison possible."
        )
    m_rel, g_rel = mass.get("rel_spread"), grade.get("rel_spread")
    text = (
        f"Across the {runs} runs the mass estimate spans {mass['min'] / 1000:.1f}–"
        f"{mass['max'] / 1000:.1f} t"
        + (f" ({100 * m_rel:.0f} % of the nominal estimate)" if m_rel is not None else "")
        + f", the estimated critical grade {grade['min']:.2f}–{grade['max']:.2f} % "
        f"({grade['abs_spread_pp']:.2f} pp"
        + (f", {100 * g_rel:.0f} % of nominal)" if g_rel is not None else ")")
    )
    if m_rel is None or g_rel is None:
        return text + "."
    if g_rel <= 0.5 * m_rel:
        verdict = "moves far less than the mass"
    elif g_rel < m_rel:
        verdict = "moves less than the mass"
    else:
        verdict = "does NOT move less than the mass on this drive"
    return (
        f"{text}: the critical grade, which depends only on the lumped ratios the data "
        f"determine, {verdict}."
    )


@dataclass(frozen=True, kw_only=True)
class SensitivityStudy:
    """What a sensitivity job varies and whom it reports.

    Attributes
    ----------
    own
        Estimate the own vehicle (thesis 7.2 used truck B) instead of the vehicles ahead.
    limits
        Parameter limits (default Table 7.2).
    grid
        All 27 combinations (True) or one parameter at a time (7 runs).
    target_id
        Which target to report (default: the longest estimated segment with a mass estimate
        in the nominal run); not with ``own``.
    """

    own: bool = False
    limits: SensitivityLimits = field(default_factory=SensitivityLimits)
    grid: bool = True
    target_id: str | None = None

    def check(self) -> None:
        """Raise VaheadError when ``own`` and ``target_id`` are both given."""
        if self.own and self.target_id is not None:
            raise VaheadError(
                f"--target {self.target_id} names a vehicle ahead, --own the own vehicle: give one"
            )


def run_sensitivity(
    frame: DriveFrame,
    study: SensitivityStudy = SensitivityStudy(),
    *,
    method: str = "thesis",
    settings: AnalysisSettings | None = None,
) -> SensitivityResult:
    """Re-estimate one drive with every parameter variant of ``study``.

    Parameters
    ----------
    frame
        The drive.
    study
        Subject, limits, grid or one at a time, target.
    method
        Track estimator: ``"thesis"``, ``"slettengren"`` or ``"robust"`` (alias ``"vahead"``).
    settings
        Base settings; their ``vehicle`` is the nominal parameter set.

    Raises
    ------
    VaheadError
        ``own`` and ``target_id`` both given, or an unknown method.
    MissingSignalError
        No such target, or no heavy target to re-estimate.
    """
    study.check()
    method = method_name(method)
    base = settings or AnalysisSettings()
    estimator = estimator_of(method)
    runs: list[SensitivityRun] = []
    chosen: str | None = None
    for variant in variants(base.vehicle, study.limits, grid=study.grid):
        cfg = replace(base, vehicle=variant.vehicle)
        if method == "robust" and variant.levels["cr"] != "nominal":
            cfg = replace(cfg, robust=known_priors(base.robust, variant.vehicle, {"cr_light"}))
        if study.own:
            result = analyze_own(frame, cfg, estimator=estimator)
            track = result.tracks[0]
        else:
            result = analyze_frame(frame, cfg, estimator=estimator)
            track = _pick_track(result, chosen if chosen is not None else study.target_id)
        if chosen is None:
            chosen = track.track.target_id
        runs.append(SensitivityRun(variant=variant, result=result, track=track, settings=cfg))
    assert chosen is not None
    t = frame.t_s
    table: dict[str, FloatArray] = {"t_s": t}
    for run in runs:
        col = np.full(t.size, np.nan)
        col[run.track.track.start : run.track.track.stop] = run.track.samples["mass_kg"]
        table[run.variant.label] = col
    document = _document(frame, study, runs, method=method, target_id=chosen)
    return SensitivityResult(
        subject=document["subject"],
        target_id=chosen,
        runs=tuple(runs),
        document=document,
        mass_table=pd.DataFrame(table),
    )


def _document(
    frame: DriveFrame,
    study: SensitivityStudy,
    runs: Sequence[SensitivityRun],
    *,
    method: str,
    target_id: str,
) -> dict[str, Any]:
    """sensitivity.json (schema ``vahead.sensitivity/1``) of the runs, the nominal one first."""
    nominal = runs[0]
    spread = {
        "mass_kg": _spread([r.mass_kg for r in runs], nominal.mass_kg, absolute=False),
        "max_power_w": _spread([r.max_power_w for r in runs], nominal.max_power_w, absolute=False),
        "critical_grade_pct": _spread(
            [r.critical_grade_pct for r in runs], nominal.critical_grade_pct, absolute=True
        ),
    }
    veh = nominal.settings.vehicle
    robust = method == "robust"
    return {
        "schema": SENSITIVITY_SCHEMA,
        "input": list(frame.meta.source),
        "subject": "own" if study.own else "targets",
        "target_id": target_id,
        "method": method,
        "detector": detector_of(method),
        "grid": study.grid,
        "nominal": {
            "cd": veh.cd,
            "front_area_m2": veh.front_area_m2,
            **_cr_fields(nominal.settings, robust=robust),
            "heavy_mass_kg": veh.heavy_mass_kg,
        },
        "runs": [
            {
                "label": r.variant.label,
                "levels": r.variant.levels,
                "cd": r.variant.vehicle.cd,
                "front_area_m2": r.variant.vehicle.front_area_m2,
                **_cr_fields(r.settings, robust=robust),
                "mass_kg": finite_or_none(r.mass_kg),
                "max_power_w": finite_or_none(r.max_power_w),
                "critical_grade_pct": finite_or_none(r.critical_grade_pct),
            }
            for r in runs
        ],
        "spread": spread,
        "finding": finding(spread, len(runs)),
    }


def _cr_fields(settings: AnalysisSettings, *, robust: bool) -> dict[str, float]:
    """``cr`` and ``cr_heavy`` a run used; the robust method's prior centre and its σ."""
    if robust:
        cr = settings.robust.cr_prior
        return {"cr": cr, "cr_heavy": cr, "cr_prior_sd": settings.robust.cr_prior_sd}
    return {"cr": settings.vehicle.cr_light, "cr_heavy": settings.vehicle.cr_heavy}


@dataclass(frozen=True, kw_only=True)
class SensitivityJob:
    """``vahead sensitivity``: the study's runs, written as the nominal run's folder."""

    study: SensitivityStudy
    method: str
    vehicle_file: Path | None = None
    need_truth: bool = False

    def prepare(self, out_dir: Path) -> None:
        self.study.check()
        check_run_dir(out_dir)

    def compute(
        self, frame: DriveFrame, settings: AnalysisSettings, vehicle: OwnVehicle | None
    ) -> Sequence[RunFolder]:
        try:
            result = run_sensitivity(frame, self.study, method=self.method, settings=settings)
        except MissingSignalError as err:
            raise MissingSignalError(f"{', '.join(frame.meta.source)}: {err}") from err
        return [
            RunFolder(
                result=result.nominal.result,
                method=method_name(self.method),
                vehicle_file=self.vehicle_file,
                documents={"sensitivity.json": result.document},
                tables={"sensitivity.csv": result.mass_table},
            )
        ]


def sensitivity_log(
    paths: Sequence[Path],
    out_dir: Path,
    options: JobOptions = DEFAULT_OPTIONS,
    *,
    study: SensitivityStudy = SensitivityStudy(),
) -> JobOutput:
    """``vahead sensitivity``: read the log once, run every variant, write the run folder.

    Writes ``sensitivity.json`` and ``sensitivity.csv`` plus the nominal run's
    ``results.json`` and ``estimates.csv`` (so the folder is a run folder the report can
    draw, and draws it unless ``options.report`` is off); nothing is written before every
    run is computed. ``options.vehicle_file`` gives the nominal parameters.
    """
    job = SensitivityJob(study=study, method=options.method, vehicle_file=options.vehicle_file)
    return run_job(paths, out_dir, options, job)[0]


def sensitivity_table(document: Mapping[str, Any]) -> str:
    """The runs as a terminal table: parameters and final estimates."""
    heads = ["run", "C_d", "A [m²]", "C_dA [m²]", "c_r", "mass [t]", "P_max [kW]", "crit. [%]"]
    rows = []
    for r in document["runs"]:
        cr = f"{r['cr']:.4g}" + (f"/{r['cr_heavy']:.4g}" if r["cr_heavy"] != r["cr"] else "")
        if "cr_prior_sd" in r:
            cr += f"±{r['cr_prior_sd']:.2g}"
        rows.append(
            [
                r["label"],
                f"{r['cd']:.3g}",
                f"{r['front_area_m2']:.3g}",
                f"{r['cd'] * r['front_area_m2']:.2f}",
                cr,
                "—" if r["mass_kg"] is None else f"{r['mass_kg'] / 1000:.2f}",
                "—" if r["max_power_w"] is None else f"{r['max_power_w'] / 1000:.0f}",
                "—" if r["critical_grade_pct"] is None else f"{r['critical_grade_pct']:.2f}",
            ]
        )
    return text_table(heads, rows)
