"""Predictions of a whole drive: every target, every whole second, every horizon; and its climbs.

Offline the road ahead is the own vehicle's map grade over its travelled distance; the target
at time t is at ``ego_distance_m + target_range_m`` on it, and its prediction reaches as far as
the own vehicle drove in the log (beyond: NaN). An online system feeds the same
:class:`~vahead_cli.prediction.model.RoadAhead` from its e-horizon (docs/prediction.md).

The central 90 % band combines two spreads in quadrature: the parameter uncertainty (five runs:
nominal, p ± z σ_p, C_air ± z σ_C with c_r traded off along the coasts' road load), and the
predictor's own past errors on this drive at the same horizon — the quantiles of the errors
already resolved at the issue time (causal, split-conformal style), which carry what the
parameters do not: driver and traffic.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, fields, replace
from typing import TypeVar

import numpy as np
import pandas as pd

from vahead_cli.arrays import FloatArray, IntArray
from vahead_cli.errors import VaheadError
from vahead_cli.estimation.types import DriveResult, TrackResult
from vahead_cli.frame.normalise import ego_distance_m
from vahead_cli.prediction.learn import (
    LearnedDriver,
    TrackLumped,
    chosen_response,
    learn_driver,
    track_lumped,
)
from vahead_cli.prediction.model import (
    DriverModel,
    LumpedVehicle,
    PredictionSettings,
    RoadAhead,
    integrate_speed,
    road_ahead,
    road_load_mps2,
    step_state,
    typical_power_w_kg,
)

#: Columns of predictions.csv (DESIGN.md), in order.
PREDICTION_COLUMNS: tuple[str, ...] = (
    "t_s",
    "target_id",
    "horizon_s",
    "predicted_speed_mps",
    "predicted_speed_low_mps",
    "predicted_speed_high_mps",
)
#: Columns of climbs.csv (DESIGN.md), in order.
CLIMB_COLUMNS: tuple[str, ...] = (
    "target_id",
    "climb_start_m",
    "climb_end_m",
    "issued_t_s",
    "predicted_min_speed_mps",
    "predicted_min_at_m",
    "actual_min_speed_mps",
    "actual_min_at_m",
)


@dataclass(frozen=True, kw_only=True)
class DrivePrediction:
    """The predictions of one drive: the rows of predictions.csv and climbs.csv."""

    predictions: pd.DataFrame
    climbs: pd.DataFrame


@dataclass(frozen=True, kw_only=True)
class _Issued:
    """Nominal predictions of one track and their parameter spread, shape (H, N)."""

    target_id: str
    t_s: FloatArray
    start_speed_mps: FloatArray
    speed_mps: FloatArray
    param_low_mps: FloatArray
    param_high_mps: FloatArray
    actual_mps: FloatArray


def target_positions_m(result: DriveResult) -> FloatArray:
    """Position of the target along the own vehicle's travelled distance per sample [m]."""
    frame = result.frame
    return ego_distance_m(frame) + frame.column("target_range_m")


def drive_road(result: DriveResult, settings: PredictionSettings) -> RoadAhead | None:
    """The road ahead from the own vehicle's grade over its distance (None without a grade)."""
    frame = result.frame
    if not frame.has("road_grade_pct"):
        return None
    try:
        return road_ahead(
            ego_distance_m(frame), frame.column("road_grade_pct"), settings.road_step_m
        )
    except VaheadError:
        return None


def predict_drive(
    result: DriveResult,
    settings: PredictionSettings | None = None,
    lumped_of: Callable[[TrackResult], TrackLumped] | None = None,
) -> DrivePrediction:
    """Predictions of every estimated target of an analysed drive (``vahead analyze``).

    ``lumped_of`` gives a track's per-sample lumped values; default: its estimates
    (:func:`~vahead_cli.prediction.learn.track_lumped`). Studies pass known values to see
    what the estimates cost (scripts/prediction_study.py).

    Raises
    ------
    VaheadError
        The result is not of targets (``vahead validate``'s own-vehicle result).
    """
    settings = settings or PredictionSettings()
    if result.subject != "targets":
        raise VaheadError(f"predictions need a result of targets, got {result.subject!r}")
    road = drive_road(result, settings)
    issued: list[_Issued] = []
    climbs: list[dict[str, object]] = []
    todo: list[_ClimbStart] = []
    if road is not None:
        positions = target_positions_m(result)
        for res in result.tracks:
            if not res.track.estimated:
                continue
            pos = positions[res.track.start : res.track.stop]
            lumped = (
                track_lumped(res, result.settings, settings)
                if lumped_of is None
                else lumped_of(res)
            )
            track_issue = _predict_track(res, lumped, pos, road, settings)
            if track_issue is not None:
                issued.append(track_issue[0])
                todo.extend(_track_climbs(res, track_issue[1], pos, road, settings, climbs))
        _climb_predictions(todo, climbs, road, settings)
    return DrivePrediction(
        predictions=_prediction_table(issued, settings), climbs=_climb_table(climbs)
    )


def _whole_seconds(t_s: FloatArray, first: int) -> IntArray:
    """Indices of the samples at the whole seconds from sample ``first`` on (nearest at/after)."""
    times = np.arange(np.ceil(t_s[first] - 1e-9), t_s[-1] + 1e-9, 1.0)
    idx = np.searchsorted(t_s, times - 1e-6)
    return np.asarray(idx[idx < t_s.size], dtype=np.int64)


def _history_driver(
    res: TrackResult, lumped: TrackLumped, settings: PredictionSettings
) -> tuple[IntArray, LearnedDriver]:
    """Driver speeds learned at every whole second of the track, and those samples."""
    tr = res.track
    idx = _whole_seconds(tr.t_s, 0)
    valid = tr.valid[idx]
    learned = learn_driver(
        np.where(valid, tr.speed_mps[idx], np.nan),
        tr.accel_mps2[idx],
        tr.grade_pct[idx],
        TrackLumped(
            c_air_per_m=lumped.c_air_per_m[idx],
            cr=lumped.cr[idx],
            power_per_mass_w_kg=lumped.power_per_mass_w_kg[idx],
            c_air_rel_sd=lumped.c_air_rel_sd,
        ),
        settings,
    )
    return idx, learned


@dataclass(frozen=True, kw_only=True)
class _Starts:
    """The issue samples of one track with their parameters and driver speeds."""

    idx: IntArray
    #: Issue time of each start [s].
    t_s: FloatArray
    vehicle: LumpedVehicle
    driver: DriverModel
    #: Relative standard deviation of each start's p [-] (the band's power variants).
    power_rel_sd: FloatArray


def _starts(
    res: TrackResult, lumped: TrackLumped, pos: FloatArray, settings: PredictionSettings
) -> _Starts | None:
    hist_idx, learned = _history_driver(res, lumped, settings)
    tr = res.track
    ok = (
        tr.valid[hist_idx]
        & np.isfinite(pos[hist_idx])
        & np.isfinite(lumped.power_per_mass_w_kg[hist_idx])
        & np.isfinite(learned.set_speed_mps)
    )
    if not ok.any():
        return None
    idx = hist_idx[ok]
    c_air, cr = lumped.c_air_per_m[idx], lumped.cr[idx]
    power = climbing_power(
        learned.climb_power_w_kg[ok],
        lumped.power_per_mass_w_kg[idx],
        typical_power_w_kg(c_air, cr, settings),
        settings,
    )
    return _Starts(
        idx=idx,
        t_s=tr.t_s[idx],
        vehicle=LumpedVehicle(c_air_per_m=c_air, cr=cr, power_per_mass_w_kg=power.power_w_kg),
        driver=DriverModel(
            set_speed_mps=learned.set_speed_mps[ok],
            hold_speed_mps=learned.hold_speed_mps[ok],
            controller_time_s=np.full(idx.size, settings.controller_time_s),
            feedforward_time_s=np.full(idx.size, settings.feedforward_time_s),
        ),
        power_rel_sd=power.rel_sd,
    )


@dataclass(frozen=True, kw_only=True)
class ClimbingPower:
    """The specific power climbs are predicted with, per start."""

    #: p [W/kg].
    power_w_kg: FloatArray
    #: Its relative standard deviation [-].
    rel_sd: FloatArray


def climbing_power(
    learned_w_kg: FloatArray,
    envelope_w_kg: FloatArray,
    typical_w_kg: FloatArray,
    settings: PredictionSettings,
) -> ClimbingPower:
    """The specific power a climb is predicted with: the learned climbing power, at least the
    full-load median over one gear step; where none is learned, the envelope's p, at least
    a typical heavy truck's (``typical_w_kg``,
    :func:`~vahead_cli.prediction.model.typical_power_w_kg`).

    At full load the gearbox keeps the engine within one ratio step r below its rated
    speed, where the torque is at most constant: while the truck loses speed, the engine
    speed sweeps each step from rated to rated/r at a nearly constant rate, so the power
    delivered runs from p down to p/r and its median is p (1 + 1/r) / 2 (0.89 p at
    r = 1.28). The learned climbing power is such a median (of the climb's samples); one
    below it was not full load: a driver who lost speed uphill behind a slower vehicle
    (ACC following), not its engine. Before the target has climbed at full load, the
    envelope is only the power it has needed so far
    (PredictionSettings.typical_critical_grade_pct); where the typical truck's power
    stands in, its spread is ``settings.typical_power_rel_sd``.
    """
    learned = np.isfinite(learned_w_kg)
    typical = ~learned & (typical_w_kg > envelope_w_kg)
    full_load_median = 0.5 * (1.0 + 1.0 / settings.gear_step_ratio)
    power: FloatArray = np.where(
        learned,
        np.fmax(learned_w_kg, envelope_w_kg * full_load_median),
        np.fmax(envelope_w_kg, typical_w_kg),
    )
    rel_sd = np.where(typical, settings.typical_power_rel_sd, settings.power_rel_sd)
    return ClimbingPower(power_w_kg=power, rel_sd=rel_sd)


def parameter_variants(
    vehicle: LumpedVehicle,
    c_air_rel_sd: float,
    power_rel_sd: FloatArray,
    settings: PredictionSettings,
) -> LumpedVehicle:
    """Five variants per start along a new last axis: nominal, p ∓ zσ, C_air ± zσ.

    ``power_rel_sd`` is p's relative standard deviation per start (broadcasting against the
    vehicle's arrays).

    A C_air variant moves c_r by −ΔC_air v²/g at the trade-off speed, keeping the road load
    the coasts measured (``settings.cr_tradeoff_speed_mps``).
    """
    z = settings.band_z
    dp = np.array([0.0, -1.0, 1.0, 0.0, 0.0]) * z * np.asarray(power_rel_sd)[..., None]
    dc = np.array([0.0, 0.0, 0.0, 1.0, -1.0]) * z * c_air_rel_sd
    c = vehicle.c_air_per_m[..., None]
    c_new = c * np.maximum(1.0 + dc, 0.05)
    v2_g = settings.cr_tradeoff_speed_mps**2 / settings.g_mps2
    return LumpedVehicle(
        c_air_per_m=c_new,
        cr=vehicle.cr[..., None] - (c_new - c) * v2_g,
        power_per_mass_w_kg=vehicle.power_per_mass_w_kg[..., None] * (1.0 + dp),
    )


def _predict_track(
    res: TrackResult,
    lumped: TrackLumped,
    pos: FloatArray,
    road: RoadAhead,
    settings: PredictionSettings,
) -> tuple[_Issued, _Starts] | None:
    starts = _starts(res, lumped, pos, settings)
    if starts is None:
        return None
    tr = res.track
    t_issue = starts.t_s
    actual = np.stack([value_at(tr.t_s, tr.speed_mps, t_issue + h) for h in settings.horizons_s])
    start = (tr.speed_mps[starts.idx], pos[starts.idx], tr.accel_mps2[starts.idx])
    starts = _with_chosen_response(starts, start, actual, road, settings)
    variants = parameter_variants(
        starts.vehicle, lumped.c_air_rel_sd, starts.power_rel_sd, settings
    )
    driver = _indexed(starts.driver, (slice(None), None))
    v0, s0, a0 = (np.broadcast_to(x[:, None], variants.c_air_per_m.shape) for x in start)
    force0 = measured_force_mps2(v0, s0, a0, variants, road, settings)
    steps = _horizon_steps(settings)
    speed, _ = integrate_speed(v0, s0, variants, driver, road, steps, settings, force0)
    nominal = speed[..., 0]
    # A variant that left the known road earlier than the nominal run adds no spread.
    dev = np.nan_to_num(speed[..., 1:] - nominal[..., None])
    low = np.sqrt(np.sum(np.clip(-dev, 0, None) ** 2, -1))
    high = np.sqrt(np.sum(np.clip(dev, 0, None) ** 2, -1))
    issued = _Issued(
        target_id=tr.target_id,
        t_s=np.round(t_issue),
        start_speed_mps=start[0],
        speed_mps=nominal,
        param_low_mps=low,
        param_high_mps=high,
        actual_mps=actual,
    )
    return issued, starts


#: The per-start parameter records, all of whose fields are arrays.
_PerStart = TypeVar("_PerStart", LumpedVehicle, DriverModel)


def _indexed(values: _PerStart, where: tuple[slice | IntArray | None, ...]) -> _PerStart:
    """Every array of a per-start record indexed by ``where`` (a subset, a new axis)."""
    return replace(values, **{f.name: getattr(values, f.name)[where] for f in fields(values)})


def _horizon_steps(settings: PredictionSettings) -> IntArray:
    """The integration steps of the horizons of predictions.csv."""
    steps: IntArray = np.round(np.asarray(settings.horizons_s) / settings.step_s).astype(np.int64)
    return steps


def _with_chosen_response(
    starts: _Starts,
    start: tuple[FloatArray, FloatArray, FloatArray],
    actual_mps: FloatArray,
    road: RoadAhead,
    settings: PredictionSettings,
) -> _Starts:
    """The starts with the driver response their target's past predictions chose.

    Every (τ, feedforward lag) pair of the settings' grids predicts from one start every
    ``settings.response_sample_s`` (``start``: speed, position, acceleration of every start;
    nominal parameters); at each issue time the pair whose predictions resolved by then
    erred least against the measured speed ``actual_mps`` (horizons × starts) is taken
    (:func:`chosen_response`).
    """
    grid = np.array(
        [
            (tau, lag)
            for tau in settings.controller_time_grid_s
            for lag in settings.feedforward_time_grid_s
        ]
    )
    default = int(
        np.flatnonzero(
            (grid[:, 0] == settings.controller_time_s) & (grid[:, 1] == settings.feedforward_time_s)
        )[0]
    )
    veh, drv = starts.vehicle, starts.driver
    # Candidates run from the first start of every response_sample_s of issue time.
    t_bin = np.floor(starts.t_s / settings.response_sample_s)
    sub = np.flatnonzero(np.concatenate([[True], np.diff(t_bin) > 0]))
    shape = (sub.size, grid.shape[0])
    v0, s0, a0 = (np.broadcast_to(x[sub, None], shape) for x in start)
    vehicle = _indexed(veh, (sub, None))
    candidates = replace(
        _indexed(drv, (sub, None)),
        controller_time_s=grid[None, :, 0],
        feedforward_time_s=grid[None, :, 1],
    )
    force0 = measured_force_mps2(v0, s0, a0, vehicle, road, settings)
    speed, _ = integrate_speed(
        v0, s0, vehicle, candidates, road, _horizon_steps(settings), settings, force0
    )
    issue_t = starts.t_s
    resolve_t = (issue_t[sub][None, :] + np.asarray(settings.horizons_s)[:, None]).ravel()
    error = np.abs(speed - actual_mps[:, sub, None]).reshape(resolve_t.size, grid.shape[0])
    pick = chosen_response(issue_t, resolve_t, error, default, settings.response_min_count)
    return replace(
        starts,
        driver=replace(drv, controller_time_s=grid[pick, 0], feedforward_time_s=grid[pick, 1]),
    )


def measured_force_mps2(
    speed_mps: FloatArray,
    position_m: FloatArray,
    accel_mps2: FloatArray,
    vehicle: LumpedVehicle,
    road: RoadAhead,
    settings: PredictionSettings,
) -> FloatArray:
    """The specific wheel force at the start [m/s²]: road load + (1 + δ) a, at least 0."""
    cell = np.maximum(road.cell(position_m), 0)
    sin_a, cos_a = road.sin_a[cell], road.cos_a[cell]
    load = road_load_mps2(speed_mps, sin_a, cos_a, vehicle.c_air_per_m, vehicle.cr, settings.g_mps2)
    force: FloatArray = np.maximum(
        load + (1 + settings.inertia_factor) * np.nan_to_num(accel_mps2), 0.0
    )
    return force


def value_at(t_s: FloatArray, x: FloatArray, at_s: FloatArray) -> FloatArray:
    """A track's samples ``x`` at times ``at_s``: the first sample at or after each time
    (NaN outside the track's time span)."""
    if t_s.size == 0:
        return np.full(np.shape(at_s), np.nan)
    k = np.clip(np.searchsorted(t_s, at_s - 1e-6), 0, t_s.size - 1)
    inside = (at_s >= t_s[0] - 1e-6) & (at_s <= t_s[-1] + 1e-6)
    return np.where(inside, x[k], np.nan)


def resolved_quantiles(
    issue_t_s: FloatArray,
    resolve_t_s: FloatArray,
    residual: FloatArray,
    quantiles: tuple[float, float],
    settings: PredictionSettings,
) -> tuple[FloatArray, FloatArray]:
    """Quantiles of the residuals resolved at or before each issue time (NaN until enough).

    Recomputed every ``settings.residual_refresh_s`` of issue time, from the residuals whose
    outcome was known at that refresh time. The q-quantile of n residuals is the
    ⌈q n⌉-th smallest (at least the smallest), to ``settings.residual_bin`` (a histogram
    over ± ``settings.residual_range``, cumulated over the refresh times: one array pass
    instead of one sort per refresh).
    """
    refresh = np.floor(issue_t_s / settings.residual_refresh_s) * settings.residual_refresh_s
    times, at = np.unique(refresh, return_inverse=True)
    ok = np.isfinite(residual) & np.isfinite(resolve_t_s)
    width, half = settings.residual_bin, settings.residual_range
    n_bins = int(np.ceil(2 * half / width))
    bins = np.clip(((residual[ok] + half) / width).astype(np.int64), 0, n_bins - 1)
    group = np.searchsorted(times, resolve_t_s[ok], side="left")
    counts = np.bincount(group * n_bins + bins, minlength=(times.size + 1) * n_bins)
    cum = np.cumsum(np.cumsum(counts.reshape(times.size + 1, n_bins)[:-1], axis=0), axis=1)
    n = cum[:, -1]
    out = []
    for q in quantiles:
        target = np.maximum(np.ceil(q * n), 1)
        k = np.argmax(cum >= target[:, None], axis=1)
        value = -half + (k + 0.5) * width
        out.append(np.where(n >= settings.residual_min_count, value, np.nan)[at])
    return out[0], out[1]


def _prediction_table(issued: list[_Issued], settings: PredictionSettings) -> pd.DataFrame:
    if not issued:
        return pd.DataFrame(
            {c: pd.Series(dtype=object if c == "target_id" else float) for c in PREDICTION_COLUMNS}
        )
    parts = []
    for h_idx, horizon in enumerate(settings.horizons_s):
        t = np.concatenate([x.t_s for x in issued])
        v = np.concatenate([x.speed_mps[h_idx] for x in issued])
        residual = np.concatenate([x.actual_mps[h_idx] for x in issued]) - v
        scale = settings.residual_change_mps + np.abs(
            v - np.concatenate([x.start_speed_mps for x in issued])
        )
        lo_q, hi_q = resolved_quantiles(t, t + horizon, residual / scale, (0.05, 0.95), settings)
        # Before the drive has shown enough errors, the prior spread of the scaled error.
        prior = settings.band_z * settings.residual_prior_sd
        lo_q = np.where(np.isfinite(lo_q), lo_q, -prior) * scale
        hi_q = np.where(np.isfinite(hi_q), hi_q, prior) * scale
        p_lo = np.concatenate([x.param_low_mps[h_idx] for x in issued])
        p_hi = np.concatenate([x.param_high_mps[h_idx] for x in issued])
        r_lo = np.nan_to_num(np.clip(-lo_q, 0, None))
        r_hi = np.nan_to_num(np.clip(hi_q, 0, None))
        parts.append(
            pd.DataFrame(
                {
                    "t_s": t,
                    "target_id": np.concatenate(
                        [np.full(x.t_s.size, x.target_id, dtype=object) for x in issued]
                    ),
                    "horizon_s": np.full(t.size, horizon),
                    "predicted_speed_mps": v,
                    "predicted_speed_low_mps": v - np.hypot(p_lo, r_lo),
                    "predicted_speed_high_mps": v + np.hypot(p_hi, r_hi),
                }
            )
        )
    table = pd.concat(parts, ignore_index=True)
    return table.sort_values(["target_id", "t_s", "horizon_s"], kind="stable", ignore_index=True)


def find_climbs(
    road: RoadAhead, critical_grade_pct: float, settings: PredictionSettings
) -> list[tuple[float, float]]:
    """(start, end) [m] of every stretch ≥ ``climb_min_length_m`` steeper than the critical grade.

    The grade is first averaged over ``climb_smoothing_m``.
    """
    if not np.isfinite(critical_grade_pct):
        return []
    width = max(round(settings.climb_smoothing_m / road.step_m), 1)
    smooth = np.convolve(road.grade_pct, np.ones(width) / width, mode="same")
    steep = np.concatenate([[0], (smooth > critical_grade_pct).astype(np.int8), [0]])
    edges = np.diff(steep)
    out: list[tuple[float, float]] = []
    for lo, hi in zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1), strict=True):
        if (hi - lo) * road.step_m >= settings.climb_min_length_m:
            out.append(
                (float(road.start_m + lo * road.step_m), float(road.start_m + hi * road.step_m))
            )
    return out


@dataclass(frozen=True, kw_only=True)
class _ClimbStart:
    """One climb prediction to integrate: its start state, parameters and climb."""

    row: int
    speed_mps: float
    accel_mps2: float
    position_m: float
    vehicle: tuple[float, float, float]
    #: Set speed, hold speed [m/s], controller time and feedforward lag [s].
    driver: tuple[float, float, float, float]
    climb_m: tuple[float, float]


def _track_climbs(
    res: TrackResult,
    starts: _Starts,
    pos: FloatArray,
    road: RoadAhead,
    settings: PredictionSettings,
    rows: list[dict[str, object]],
) -> list[_ClimbStart]:
    """Append the climbs.csv rows of one track to ``rows``; returns the predictions to run."""
    tr = res.track
    todo: list[_ClimbStart] = []
    ok = np.isfinite(pos) & tr.valid
    if ok.sum() < 2:
        return todo
    t_ok, pos_ok = tr.t_s[ok], np.maximum.accumulate(pos[ok])
    issue_t = tr.t_s[starts.idx]
    for start_m, end_m in find_climbs(road, res.final("critical_grade_pct_estimated"), settings):
        if not (pos_ok[0] <= start_m <= pos_ok[-1]):
            continue
        t_issue = float(np.interp(start_m, pos_ok, t_ok)) - settings.climb_lead_s
        k = int(np.searchsorted(issue_t, t_issue - 0.5))
        issued = k < issue_t.size and abs(issue_t[k] - t_issue) <= 0.5
        rows.append(
            {
                "target_id": tr.target_id,
                "climb_start_m": start_m,
                "climb_end_m": end_m,
                "issued_t_s": float(np.round(issue_t[k])) if issued else np.nan,
                "predicted_min_speed_mps": np.nan,
                "predicted_min_at_m": np.nan,
                **_climb_actual(tr.speed_mps[ok], pos[ok], start_m, end_m),
            }
        )
        if issued:
            i = starts.idx[k]
            veh, drv = starts.vehicle, starts.driver
            todo.append(
                _ClimbStart(
                    row=len(rows) - 1,
                    speed_mps=float(tr.speed_mps[i]),
                    accel_mps2=float(tr.accel_mps2[i]),
                    position_m=float(pos[i]),
                    vehicle=(
                        float(veh.c_air_per_m[k]),
                        float(veh.cr[k]),
                        float(veh.power_per_mass_w_kg[k]),
                    ),
                    driver=(
                        float(drv.set_speed_mps[k]),
                        float(drv.hold_speed_mps[k]),
                        float(drv.controller_time_s[k]),
                        float(drv.feedforward_time_s[k]),
                    ),
                    climb_m=(start_m, end_m),
                )
            )
    return todo


def _climb_predictions(
    todo: list[_ClimbStart],
    rows: list[dict[str, object]],
    road: RoadAhead,
    settings: PredictionSettings,
) -> None:
    """Integrate every climb prediction of the drive at once; fill their rows' minimum."""
    if not todo:
        return
    vehicle = np.array([c.vehicle for c in todo])
    driver = np.array([c.driver for c in todo])
    lumped = LumpedVehicle(
        c_air_per_m=vehicle[:, 0], cr=vehicle[:, 1], power_per_mass_w_kg=vehicle[:, 2]
    )
    v0 = np.array([c.speed_mps for c in todo])
    s0 = np.array([c.position_m for c in todo])
    a0 = np.array([c.accel_mps2 for c in todo])
    speed, where = _integrate_past(
        (v0, s0, measured_force_mps2(v0, s0, a0, lumped, road, settings)),
        lumped,
        DriverModel(
            set_speed_mps=driver[:, 0],
            hold_speed_mps=driver[:, 1],
            controller_time_s=driver[:, 2],
            feedforward_time_s=driver[:, 3],
        ),
        np.array([c.climb_m[1] for c in todo]),
        road,
        settings,
    )
    for j, climb in enumerate(todo):
        v, s = speed[:, j], where[:, j]
        lo, hi = climb.climb_m
        with np.errstate(invalid="ignore"):
            on = (s >= lo) & (s <= hi) & np.isfinite(v)
        if not on.any() or not np.nanmax(s) >= hi:
            continue
        k = int(np.argmin(np.where(on, v, np.inf)))
        rows[climb.row]["predicted_min_speed_mps"] = float(v[k])
        rows[climb.row]["predicted_min_at_m"] = float(s[k])


def _integrate_past(
    start: tuple[FloatArray, FloatArray, FloatArray],
    vehicle: LumpedVehicle,
    driver: DriverModel,
    end_m: FloatArray,
    road: RoadAhead,
    settings: PredictionSettings,
) -> tuple[FloatArray, FloatArray]:
    """Every step's speed and position from ``start`` (speed, position, force) until each
    start is past ``end_m`` or off the road (at most ``settings.climb_max_horizon_s``);
    shape (steps + 1, N)."""
    n_max = int(np.ceil(settings.climb_max_horizon_s / settings.step_s))
    v, s, ff = start
    speeds, places = [v], [s]
    for _ in range(n_max):
        with np.errstate(invalid="ignore"):
            if not np.any(np.isfinite(s) & (s <= end_m)):
                break
        v, s, ff = step_state(v, s, ff, vehicle, driver, road, settings)
        speeds.append(v)
        places.append(s)
    return np.stack(speeds), np.stack(places)


def _climb_actual(
    speed_mps: FloatArray, pos: FloatArray, start_m: float, end_m: float
) -> dict[str, float]:
    on = (pos >= start_m) & (pos <= end_m) & np.isfinite(speed_mps)
    if not on.any() or pos.max() < end_m:
        return {"actual_min_speed_mps": np.nan, "actual_min_at_m": np.nan}
    j = int(np.argmin(np.where(on, speed_mps, np.inf)))
    return {"actual_min_speed_mps": float(speed_mps[j]), "actual_min_at_m": float(pos[j])}


def _climb_table(rows: list[dict[str, object]]) -> pd.DataFrame:
    if not rows:
        return pd.DataFrame(
            {c: pd.Series(dtype=object if c == "target_id" else float) for c in CLIMB_COLUMNS}
        )
    return pd.DataFrame(rows, columns=list(CLIMB_COLUMNS))
