"""Validation on the own vehicle against its own CAN truth (thesis 7.1, ``vahead validate``).

The estimator runs on the own truck as if it were the target (own speed, acceleration from the
speed, map grade at the own position: :func:`vahead_cli.estimation.pipeline.analyze_own`); its
estimates
are then compared with what the own CAN bus knows:

- **true mass** = median of ``ego_mass_kg`` over the drive;
- **net wheel power** per sample by eq. (3.6): P = (M_engine − M_friction)·ω_engine·η, with η from
  the vehicle file (default ``VehicleParams.driveline_efficiency`` = 0.9);
- **true P_max** = the 99th percentile of that power over the unbraked samples at 75–85 km/h —
  the thesis states P_max at 80 km/h; the percentile rejects single-sample spikes — provided
  the truck ran at full load in that band at all (else unknown, never a part-load number);
- **full-load curve** (net flywheel torque per engine speed): from the vehicle file when given,
  else estimated from the drive (:func:`full_load_from_drive`);
- **true situations** per sample: *coasting* = no brake and |M_engine − M_friction| within a
  small margin (no net torque either way: engine drag in gear is an internal force too);
  *full power* = no brake and net torque ≥ 95 % of the full-load torque at that engine speed.

Detectors are scored sample-wise with :func:`vahead_cli.evaluate.detector_confusion` — the
same function the report uses on estimates.csv — over the samples of each detector's operating
domain: above 50 km/h for coasting, above 70 km/h for full power (the detectors' own speed
gates, thesis sections 1.4 and 5.1). Outside it ``true_coasting``/``true_full_power`` are
empty in estimates.csv, so report and validation.json count the same samples.

Every threshold is in :class:`TruthSettings`; ``docs/validation.md`` gives the reasons and the
numbers on the simulated trucks A, B and C.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Final

import numpy as np
import numpy.typing as npt
import pandas as pd

from vahead_cli.apps.jobs import JobOutput, RunFolder, estimator_of, run_job
from vahead_cli.apps.options import DEFAULT_OPTIONS, JobOptions, detector_of
from vahead_cli.apps.text import text_table
from vahead_cli.apps.vehicle import with_vehicle
from vahead_cli.arrays import FloatArray
from vahead_cli.estimation.names import METHOD_NAMES, method_name
from vahead_cli.estimation.pipeline import analyze_own
from vahead_cli.estimation.types import AnalysisSettings, DriveResult
from vahead_cli.evaluate import Confusion, detector_confusion, error_pct
from vahead_cli.frame.drive import DriveFrame
from vahead_cli.physics import own_net_wheel_power_w
from vahead_cli.runfolder.files import check_run_dir, jsonable
from vahead_cli.runfolder.parse import finite_or_none
from vahead_cli.runfolder.results import warnings_for
from vahead_cli.runfolder.schemas import VALIDATION_SCHEMA
from vahead_cli.runfolder.tables import VALIDATION_COLUMNS
from vahead_cli.runfolder.vehicle import FullLoadCurve, OwnVehicle

#: What ``--method both`` (section 6.2.1's comparison) and ``--method all`` run, the first
#: into ``--out``, each other one into ``--out/<method>``.
METHOD_SETS: Final = {"both": ("thesis", "slettengren"), "all": METHOD_NAMES}
#: estimates.csv columns a validate run adds (the report's VALIDATION_COLUMNS + the power).
TRUTH_COLUMNS: Final = (*VALIDATION_COLUMNS, "net_wheel_power_w")


@dataclass(frozen=True, kw_only=True)
class TruthSettings:
    """How the own vehicle's truth is derived from its CAN signals.

    Attributes
    ----------
    power_min_speed_mps, power_max_speed_mps
        Speed band of the true P_max [m/s]: 75–85 km/h. The thesis states P_max at 80 km/h
        (section 5.2); ±5 km/h keeps the gear (top or one below) and so the engine speed of
        the 80 km/h point while leaving enough climbing samples.
    power_quantile
        True P_max = this quantile of the band's net power: 0.99. The maximum itself would be
        a single torque or engine-speed sample's rounding spike; the 99th percentile needs
        ≥ 1 % of the band's samples at full load (≈ 10 s per 1000 s), which every climb gives.
    min_full_load_s
        The band must hold at least this long [s] at full load (true full-power state) for
        P_max to be known: 1 s. Otherwise the percentile is a part-load value and P_max is
        reported as unknown (null).
    coast_margin_pct
        Coasting needs |net torque| ≤ this share of the peak full-load torque [%]: 2. Engine
        torque and friction torque both come in 1 % steps of the reference torque (J1939 SPN
        513/514), so their difference is exact to ±1 %; the second percent is slack for the
        torque's lag after the clutch opens. 2 % of a 2700 N·m engine is ≈ 300 N at the
        wheels in top gear, < 10 % of a 40 t truck's coasting resistance.
    full_load_fraction
        Full power needs net torque ≥ this fraction of the full-load torque at that engine
        speed: 0.95. The torque lags the pedal (turbo, 0.1–0.3 s) and is quantised to 1 %, so
        a truck at full load reads 97–100 %; part load on a climb sits well below 90 %.
    rpm_bin_rpm
        Width of the engine-speed bins [rpm] of the drive's full-load envelope: 50. Over 50 rpm
        a diesel full-load curve changes by < 3 %, while a 20-minute drive still puts hundreds
        of samples into each bin it uses.
    min_bin_samples
        A bin needs at least this many samples to enter the envelope: 10 (0.5 s at 20 Hz), so a
        passing shift transient does not make a bin.
    spike_samples
        Window of the running median [samples] applied to the net torque before the envelope:
        3. It removes single-sample spikes (interpolation across a CAN gap) without lowering a
        full-load plateau, which lasts seconds.
    coasting_min_speed_mps
        Detector scoring domain for coasting [m/s]: above 50 km/h, the project's operating
        domain and the coasting detectors' speed gate (thesis section 1.4).
    full_power_min_speed_mps
        Scoring domain for full power [m/s]: above 70 km/h, the full-power detectors' speed
        gate (thesis section 5.1).
    """

    power_min_speed_mps: float = 75.0 / 3.6
    power_max_speed_mps: float = 85.0 / 3.6
    power_quantile: float = 0.99
    min_full_load_s: float = 1.0
    coast_margin_pct: float = 2.0
    full_load_fraction: float = 0.95
    rpm_bin_rpm: float = 50.0
    min_bin_samples: int = 10
    spike_samples: int = 3
    coasting_min_speed_mps: float = 50.0 / 3.6
    full_power_min_speed_mps: float = 70.0 / 3.6


# --------------------------------------------------------------------------- full-load curve


def upper_concave_hull(x: FloatArray, y: FloatArray) -> npt.NDArray[np.int64]:
    """Indices of the points on the upper concave hull of (x, y), in increasing x.

    Andrew's monotone chain, upper half: every point lies on or below the returned polyline.
    """
    order = np.lexsort((y, x))
    hull: list[int] = []
    for i in order.tolist():
        while len(hull) >= 2:
            o, a = hull[-2], hull[-1]
            cross = (x[a] - x[o]) * (y[i] - y[o]) - (y[a] - y[o]) * (x[i] - x[o])
            if cross >= 0:  # a lies on or below the chord o→i: not on the upper hull
                hull.pop()
            else:
                break
        hull.append(i)
    return np.asarray(hull, dtype=np.int64)


def full_load_from_drive(
    engine_speed_rpm: FloatArray,
    net_torque_nm: FloatArray,
    brake_active: FloatArray,
    settings: TruthSettings,
) -> FullLoadCurve | None:
    """The full-load curve as the upper envelope of the drive's net engine power.

    Per engine-speed bin, the sample of the largest net power (torque × ω, after a short
    running median) is a candidate knot; the curve is the upper **concave hull** of those knots
    in the power plane, converted back to torque. A diesel's full-load power rises with engine
    speed, stays flat in the constant-power range and falls at the governor — a concave shape —
    so a bin in which the engine never reached full load lies under the hull and is lifted to
    it instead of lowering the curve (which would mark part load there as full power).

    Returns
    -------
    FullLoadCurve or None
        None when fewer than two bins with positive power exist (the engine was never loaded).
    """
    smooth = (
        pd.Series(net_torque_nm)
        .rolling(settings.spike_samples, center=True, min_periods=settings.spike_samples)
        .median()
        .to_numpy(dtype=np.float64)
    )
    omega = 2.0 * np.pi * engine_speed_rpm / 60.0
    power = smooth * omega
    with np.errstate(invalid="ignore"):
        ok = np.isfinite(power) & (power > 0) & (brake_active < 0.5) & (engine_speed_rpm > 0)
    if not np.any(ok):
        return None
    rpm, pw = engine_speed_rpm[ok], power[ok]
    bins = np.floor(rpm / settings.rpm_bin_rpm).astype(np.int64)
    knots_rpm: list[float] = []
    knots_w: list[float] = []
    for b in np.unique(bins).tolist():
        sel = np.flatnonzero(bins == b)
        if sel.size < settings.min_bin_samples:
            continue
        best = sel[int(np.argmax(pw[sel]))]
        knots_rpm.append(float(rpm[best]))
        knots_w.append(float(pw[best]))
    if len(knots_rpm) < 2:
        return None
    kx, ky = np.asarray(knots_rpm), np.asarray(knots_w)
    hull = upper_concave_hull(kx, ky)
    hx, hy = kx[hull], ky[hull]
    if hx[-1] - hx[0] <= 0:
        return None
    # Dense knots (10 rpm) so linear interpolation of torque follows P/ω closely.
    grid = np.unique(np.concatenate([np.arange(hx[0], hx[-1], 10.0), [hx[-1]]]))
    torque = np.interp(grid, hx, hy) / (2.0 * np.pi * grid / 60.0)
    return FullLoadCurve(rpm=tuple(grid.tolist()), torque_nm=tuple(torque.tolist()), source="drive")


# --------------------------------------------------------------------------- truth


@dataclass(frozen=True, kw_only=True)
class OwnTruth:
    """The own vehicle's truth from CAN: drive values and per-sample states.

    Per-sample state arrays hold 1 (true), 0 (false) or NaN (unknown, or outside the
    detector's scoring domain).
    """

    mass_kg: float
    max_power_w: float
    #: Per sample: CAN mass [kg], net torque [N·m], net wheel power (3.6) [W].
    mass_kg_samples: FloatArray
    net_torque_nm: FloatArray
    net_wheel_power_w: FloatArray
    #: Net torque as % of the full-load torque at that engine speed (NaN where unknown).
    engine_torque_pct: FloatArray
    brake_active: FloatArray
    true_coasting: FloatArray
    true_full_power: FloatArray
    full_load: FullLoadCurve | None
    driveline_efficiency: float
    warnings: tuple[str, ...] = ()


def derive_truth(
    frame: DriveFrame, vehicle: OwnVehicle | None = None, settings: TruthSettings | None = None
) -> OwnTruth:
    """The own vehicle's truth from its CAN columns (module docstring for the definitions).

    Parameters
    ----------
    frame
        A drive with ``ego_mass_kg``, ``ego_engine_torque_nm``, ``ego_engine_speed_rpm``,
        ``ego_brake_active`` (``ego_engine_friction_torque_nm`` counts as 0 when absent).
    vehicle
        η, and the full-load curve if known (default: η = 0.9, curve from the drive).
    settings
        Thresholds (default :class:`TruthSettings`).
    """
    vehicle = vehicle or OwnVehicle()
    cfg = settings or TruthSettings()
    eta = vehicle.params.driveline_efficiency
    speed = frame.column("ego_speed_mps")
    torque = frame.column("ego_engine_torque_nm")
    friction = (
        frame.column("ego_engine_friction_torque_nm")
        if frame.has("ego_engine_friction_torque_nm")
        else np.zeros(len(speed))
    )
    rpm = frame.column("ego_engine_speed_rpm")
    brake = frame.column("ego_brake_active")
    mass = frame.column("ego_mass_kg")
    net = torque - friction
    power = own_net_wheel_power_w(torque, friction, rpm, eta)
    curve = vehicle.full_load or full_load_from_drive(rpm, net, brake, cfg)
    warnings: list[str] = []
    n = len(speed)
    if curve is None:
        warnings.append(
            "the own engine never delivered positive torque: full-load curve, true coasting "
            "and full-power states and P_max unknown"
        )
        full_nm = np.full(n, np.nan)
        peak = float("nan")
    else:
        full_nm = curve.torque_at_nm(rpm)
        peak = curve.peak_torque_nm
    with np.errstate(invalid="ignore", divide="ignore"):
        pct = np.where(full_nm > 0, 100.0 * net / full_nm, np.nan)
        known = np.isfinite(net) & np.isfinite(brake)
        unbraked = brake < 0.5
        coast = unbraked & (np.abs(net) <= cfg.coast_margin_pct / 100.0 * peak)
        full_known = known & np.isfinite(full_nm)
        full = unbraked & (net >= cfg.full_load_fraction * full_nm)
        in_band = (
            (speed >= cfg.power_min_speed_mps)
            & (speed <= cfg.power_max_speed_mps)
            & unbraked
            & np.isfinite(power)
        )
    coast_state = np.where(known & np.isfinite(peak), coast.astype(np.float64), np.nan)
    full_state = np.where(full_known, full.astype(np.float64), np.nan)
    dt = float(np.median(np.diff(frame.t_s))) if n > 1 else float("nan")
    full_in_band_s = float(np.sum(in_band & (full_state == 1.0))) * dt
    max_power = float("nan")
    if np.any(in_band) and full_in_band_s >= cfg.min_full_load_s:
        max_power = float(np.quantile(power[in_band], cfg.power_quantile))
    elif curve is not None:
        warnings.append(
            f"the own truck ran {full_in_band_s:.1f} s at full load between "
            f"{cfg.power_min_speed_mps * 3.6:.0f} and {cfg.power_max_speed_mps * 3.6:.0f} km/h "
            f"(at least {cfg.min_full_load_s:g} s needed): true P_max unknown"
        )
    with np.errstate(invalid="ignore"):
        coast_state = np.where(speed > cfg.coasting_min_speed_mps, coast_state, np.nan)
        full_state = np.where(speed > cfg.full_power_min_speed_mps, full_state, np.nan)
    finite_mass = mass[np.isfinite(mass)]
    return OwnTruth(
        mass_kg=float(np.median(finite_mass)) if finite_mass.size else float("nan"),
        max_power_w=max_power,
        mass_kg_samples=mass,
        net_torque_nm=net,
        net_wheel_power_w=power,
        engine_torque_pct=pct,
        brake_active=brake,
        true_coasting=coast_state,
        true_full_power=full_state,
        full_load=curve,
        driveline_efficiency=eta,
        warnings=tuple(warnings),
    )


# --------------------------------------------------------------------------- scoring


def cumulative_confusion(
    t_s: FloatArray, detected: Mapping[str, FloatArray], true: Mapping[str, FloatArray]
) -> pd.DataFrame:
    """Cumulative tp/fp/fn of each detector over time (confusion.csv).

    Counts follow :func:`vahead_cli.evaluate.detector_confusion`: a sample counts when both the
    detected and the true state are known; the last row equals its totals.

    Returns
    -------
    DataFrame
        ``t_s`` and ``<name>_tp``, ``<name>_fp``, ``<name>_fn`` per detector name.
    """
    table: dict[str, npt.NDArray[Any]] = {"t_s": t_s}
    for name, det_raw in detected.items():
        det = np.asarray(det_raw, dtype=np.float64)
        tru = np.asarray(true[name], dtype=np.float64)
        use = np.isfinite(det) & np.isfinite(tru)
        d, t = use & (det > 0.5), use & (tru > 0.5)
        table[f"{name}_tp"] = np.cumsum(d & t)
        table[f"{name}_fp"] = np.cumsum(d & ~t & use)
        table[f"{name}_fn"] = np.cumsum(~d & t & use)
    return pd.DataFrame(table)


def _score(conf: Confusion) -> dict[str, float | int | None]:
    return {
        "precision": conf.precision,
        "recall": conf.recall,
        "tp": conf.tp,
        "fp": conf.fp,
        "fn": conf.fn,
        "tn": conf.tn,
    }


# --------------------------------------------------------------------------- one run


@dataclass(frozen=True, kw_only=True)
class ValidationRun:
    """One method's validation of one drive, ready to be written."""

    method: str
    result: DriveResult
    truth: OwnTruth
    #: validation.json
    document: dict[str, Any]
    #: confusion.csv
    confusion: pd.DataFrame

    def truth_columns(self) -> dict[str, npt.NDArray[np.float64]]:
        """The columns :data:`TRUTH_COLUMNS` estimates.csv gains, per sample."""
        truth = self.truth
        return {
            "true_coasting": truth.true_coasting,
            "true_full_power": truth.true_full_power,
            "engine_torque_pct": truth.engine_torque_pct,
            "brake_active": truth.brake_active,
            "true_mass_kg": truth.mass_kg_samples,
            "true_max_power_w": np.full(truth.true_coasting.size, truth.max_power_w),
            "net_wheel_power_w": truth.net_wheel_power_w,
        }

    @property
    def estimates(self) -> pd.DataFrame:
        """estimates.csv's table: the estimates and the truth columns."""
        table = self.result.estimates_table()
        for name, values in self.truth_columns().items():
            table[name] = values
        return table

    def folder(self, name: str, vehicle_file: Path | None) -> RunFolder:
        """The run folder ``name`` (under ``--out``; "" = ``--out``) of this run."""
        return RunFolder(
            result=self.result,
            method=self.method,
            name=name,
            vehicle_file=vehicle_file,
            extra_columns=self.truth_columns(),
            extra_warnings=self.truth.warnings,
            documents={"validation.json": self.document},
            tables={"confusion.csv": self.confusion},
        )


def validate_frame(
    frame: DriveFrame,
    *,
    vehicle: OwnVehicle | None = None,
    method: str = "robust",
    settings: AnalysisSettings | None = None,
    truth_settings: TruthSettings | None = None,
    truth: OwnTruth | None = None,
) -> ValidationRun:
    """Estimate the own vehicle with one method and score it against the CAN truth.

    Parameters
    ----------
    frame
        The drive (read with ``need_truth=True``).
    vehicle
        Vehicle file contents: nominal parameters and η (default: Table 4.1 values, η 0.9).
    method
        ``"robust"`` (alias ``"vahead"``), ``"thesis"`` or ``"slettengren"``.
    settings
        Analysis settings; their ``vehicle`` is replaced by ``vehicle.params``.
    truth_settings
        Thresholds of the truth derivation.
    truth
        A truth already derived from this frame (saves the work when several methods run).
    """
    method = method_name(method)
    settings = settings or AnalysisSettings()
    vehicle = vehicle or OwnVehicle(params=settings.vehicle)
    settings = with_vehicle(settings, vehicle)
    truth = truth or derive_truth(frame, vehicle, truth_settings)
    result = analyze_own(frame, settings, estimator=estimator_of(method))
    table = result.estimates_table()
    detected = {
        "coasting": table["coasting"].to_numpy(dtype=np.float64),
        "full_power": table["full_power"].to_numpy(dtype=np.float64),
    }
    true_states = {"coasting": truth.true_coasting, "full_power": truth.true_full_power}
    scores = {
        name: _score(detector_confusion(detected[name], true_states[name])) for name in detected
    }
    own = result.tracks[0]
    grade_est = finite_or_none(own.final("critical_grade_pct_estimated"))
    grade_meas = finite_or_none(own.final("critical_grade_pct_measured"))
    estimate = {k: jsonable(v) for k, v in own.summary.items() if k in ESTIMATE_KEYS}
    document: dict[str, Any] = {
        "schema": VALIDATION_SCHEMA,
        "input": list(frame.meta.source),
        "method": method,
        "detector": detector_of(method),
        "vehicle_file": vehicle.source,
        "mass_kg": _compare(own.final("mass_kg"), truth.mass_kg, _interval90(estimate, "mass_kg")),
        "max_power_w": _compare(
            own.final("max_power_w"), truth.max_power_w, _interval90(estimate, "max_power_w")
        ),
        "critical_grade_pct": {
            "estimated": grade_est,
            "measured": grade_meas,
            "error_pp": None if grade_est is None or grade_meas is None else grade_est - grade_meas,
        },
        "detectors": scores,
        "estimate": estimate,
        "coast_states": accepted_coast_states(
            detected["coasting"],
            table["target_speed_mps"].to_numpy(dtype=np.float64),
            truth,
            truth_settings or TruthSettings(),
        ),
        "truth": _truth_summary(truth, truth_settings or TruthSettings()),
        "params": settings.flat(),
        "warnings": [*warnings_for(result), *truth.warnings],
    }
    return ValidationRun(
        method=method,
        result=result,
        truth=truth,
        document=document,
        confusion=cumulative_confusion(frame.t_s, detected, true_states),
    )


#: The keys of the own target's method summary validation.json repeats under ``estimate``:
#: the same names and values as results.json's target record of ``analyze`` (how sure the
#: estimate is: the fit, its intervals, ``trusted_from_s`` and the warnings).
ESTIMATE_KEYS: Final = (
    "c_air",
    "c_r",
    "inertia_factor",
    "c_air_interval",
    "mass_kg_interval",
    "max_power_w_interval",
    "intervals",
    "trusted_from_s",
    "accepted_coasts",
    "warnings",
)


def _interval90(estimate: Mapping[str, Any], key: str) -> list[float] | None:
    """The estimate's central 90 % interval of ``key``: ``intervals[key]["90"]`` where the
    method gives it, else ``<key>_interval`` (results.json's keys); None without one."""
    given = (estimate.get("intervals") or {}).get(key) or {}
    interval = given.get("90") or estimate.get(f"{key}_interval")
    return None if interval is None else [float(x) for x in interval]


def _compare(estimated: float, true: float, interval: list[float] | None = None) -> dict[str, Any]:
    est, tru = finite_or_none(estimated), finite_or_none(true)
    out: dict[str, Any] = {"estimated": est, "true": tru, "error_pct": error_pct(est, tru)}
    if interval is not None:
        out["interval_90"] = interval
        out["truth_in_interval"] = None if tru is None else interval[0] <= tru <= interval[1]
    return out


def accepted_coast_states(
    coasting: FloatArray, speed_mps: FloatArray, truth: OwnTruth, cfg: TruthSettings
) -> dict[str, Any]:
    """What the own CAN says of the samples the method used as coasts.

    Shares of the detected coasting samples with the brake on, with a net engine torque
    above ``coast_margin_pct`` of the peak (throttle), below minus it (the engine dragged in
    gear: no fuel, its friction torque on the wheels) or within it (freewheel: clutch open,
    the engine idling on its own), and their speed range (5th–95th percentile) [km/h].
    """
    used = coasting > 0.5
    n = int(used.sum())
    curve = truth.full_load
    if n == 0 or curve is None:
        return {"samples": n}
    margin = cfg.coast_margin_pct / 100.0 * curve.peak_torque_nm
    net, brake = truth.net_torque_nm[used], truth.brake_active[used] > 0.5
    lo, hi = np.nanpercentile(speed_mps[used], [5.0, 95.0])
    return {
        "samples": n,
        "brake_share": float(np.mean(brake)),
        "throttle_share": float(np.mean(~brake & (net > margin))),
        "in_gear_share": float(np.mean(~brake & (net < -margin))),
        "freewheel_share": float(np.mean(~brake & (np.abs(net) <= margin))),
        "speed_span_kmh": [float(lo) * 3.6, float(hi) * 3.6],
    }


def _truth_summary(truth: OwnTruth, cfg: TruthSettings) -> dict[str, Any]:
    curve = truth.full_load
    return {
        "driveline_efficiency": truth.driveline_efficiency,
        "max_power_speed_band_kmh": [cfg.power_min_speed_mps * 3.6, cfg.power_max_speed_mps * 3.6],
        "max_power_quantile": cfg.power_quantile,
        "coast_margin_pct": cfg.coast_margin_pct,
        "full_load_fraction": cfg.full_load_fraction,
        "coasting_min_speed_kmh": cfg.coasting_min_speed_mps * 3.6,
        "full_power_min_speed_kmh": cfg.full_power_min_speed_mps * 3.6,
        "full_load_curve": None
        if curve is None
        else {
            "source": curve.source,
            "peak_torque_nm": curve.peak_torque_nm,
            "rpm": list(curve.rpm),
            "torque_nm": list(curve.torque_nm),
        },
    }


# --------------------------------------------------------------------------- the job


@dataclass(frozen=True, kw_only=True)
class ValidationOutput:
    """What :func:`validate_log` wrote: one run folder per method, the first in ``--out``."""

    outputs: tuple[JobOutput, ...]

    @property
    def documents(self) -> tuple[Mapping[str, Any], ...]:
        """The validation.json document of each run folder."""
        return tuple(out.documents["validation.json"] for out in self.outputs)

    @property
    def methods(self) -> tuple[str, ...]:
        """The method of each run folder."""
        return tuple(str(doc["method"]) for doc in self.documents)

    @property
    def out_dirs(self) -> tuple[Path, ...]:
        """The run folders, ``--out`` first."""
        return tuple(out.out_dir for out in self.outputs)


@dataclass(frozen=True, kw_only=True)
class ValidateJob:
    """``vahead validate``: the own vehicle estimated and scored by each method of a set."""

    methods: tuple[str, ...]
    truth_settings: TruthSettings | None = None
    vehicle_file: Path | None = None
    need_truth: bool = True

    def prepare(self, out_dir: Path) -> None:
        check_run_dir(out_dir, self.methods[1:])

    def compute(
        self, frame: DriveFrame, settings: AnalysisSettings, vehicle: OwnVehicle | None
    ) -> Sequence[RunFolder]:
        truth = derive_truth(frame, vehicle, self.truth_settings)
        runs = [
            validate_frame(
                frame,
                vehicle=vehicle,
                method=name,
                settings=settings,
                truth_settings=self.truth_settings,
                truth=truth,
            )
            for name in self.methods
        ]
        if len(runs) > 1:
            runs[0].document["compare"] = {
                run.method: {
                    key: run.document[key]
                    for key in ("mass_kg", "max_power_w", "critical_grade_pct", "detectors")
                }
                for run in runs[1:]
            }
        return [
            run.folder(run.method if i else "", self.vehicle_file) for i, run in enumerate(runs)
        ]


def validate_methods(method: str) -> tuple[str, ...]:
    """The methods ``--method`` names: one (an alias resolved), or a set of :data:`METHOD_SETS`."""
    return METHOD_SETS.get(method) or (method_name(method),)


def validate_log(
    paths: Sequence[Path],
    out_dir: Path,
    options: JobOptions = DEFAULT_OPTIONS,
    *,
    truth_settings: TruthSettings | None = None,
) -> ValidationOutput:
    """``vahead validate``: read once, estimate the own vehicle, score, write the run folder(s).

    ``options.method`` is a method (``"robust"``, ``"thesis"``, ``"slettengren"``) or a set:
    ``"both"`` (thesis and baseline, section 6.2.1) or ``"all"``; with several the first run
    goes to ``out_dir`` (its validation.json gains ``"compare"`` with the others' numbers) and
    each other one to ``out_dir/<method>``. Each folder holds validation.json, results.json,
    estimates.csv (with the truth columns), confusion.csv and, unless ``options.report`` is
    off, the report. Nothing is written before every run is computed.
    """
    methods = validate_methods(options.method)
    job = ValidateJob(
        methods=methods, truth_settings=truth_settings, vehicle_file=options.vehicle_file
    )
    outputs = run_job(paths, out_dir, replace(options, method=methods[0]), job)
    return ValidationOutput(outputs=outputs)


# --------------------------------------------------------------------------- text


def _num(value: Any, spec: str, scale: float = 1.0) -> str:
    return "—" if value is None else f"{float(value) * scale:{spec}}"


def _interval_row(documents: Sequence[Mapping[str, Any]], key: str, scale: float) -> list[str]:
    """The table row of a quantity's 90 % interval and whether it holds the truth."""
    row = ["  90 % interval"]
    for doc in documents:
        item = doc.get(key) or {}
        interval = item.get("interval_90")
        holds = item.get("truth_in_interval")
        row += [
            "—" if interval is None else f"{interval[0] * scale:.3g}–{interval[1] * scale:.3g}",
            "",
            "—" if holds is None else ("holds the truth" if holds else "misses the truth"),
        ]
    return row


def estimate_warnings(documents: Sequence[Mapping[str, Any]]) -> list[str]:
    """The lines of the estimate's warnings (code and sentence) of each run, for the terminal."""
    return [
        f"{doc.get('method', '?')} warning [{w['code']}]: {w['message']}"
        for doc in documents
        for w in (doc.get("estimate") or {}).get("warnings") or []
    ]


def validation_table(documents: Sequence[Mapping[str, Any]]) -> str:
    """The validation table for the terminal, one column pair per detector side by side."""
    heads = ["quantity"]
    for doc in documents:
        name = str(doc.get("method", "?"))
        heads += [f"{name} est.", "truth", "error"]
    rows: list[list[str]] = []
    for label, key, spec, scale, unit in (
        ("mass [t]", "mass_kg", ".2f", 1e-3, "%"),
        ("P_max [kW]", "max_power_w", ".0f", 1e-3, "%"),
    ):
        row = [label]
        for doc in documents:
            item = doc.get(key) or {}
            err = item.get("error_pct")
            row += [
                _num(item.get("estimated"), spec, scale),
                _num(item.get("true"), spec, scale),
                "—" if err is None else f"{err:+.1f} {unit}",
            ]
        rows.append(row)
        rows.append(_interval_row(documents, key, scale))
    row = ["critical grade [%]"]
    for doc in documents:
        cg = doc.get("critical_grade_pct") or {}
        err = cg.get("error_pp")
        row += [
            _num(cg.get("estimated"), ".2f"),
            _num(cg.get("measured"), ".2f") + " (meas.)",
            "—" if err is None else f"{err:+.2f} pp",
        ]
    rows.append(row)
    for name, label in (
        ("coasting", "coasting detector"),
        ("full_power", "full-power detector"),
    ):
        row = [label]
        for doc in documents:
            score = (doc.get("detectors") or {}).get(name) or {}
            row += [
                f"P {_num(score.get('precision'), '.2f')}",
                f"R {_num(score.get('recall'), '.2f')}",
                f"tp {score.get('tp', '—')} fp {score.get('fp', '—')} fn {score.get('fn', '—')}",
            ]
        rows.append(row)
    return text_table(heads, rows)
