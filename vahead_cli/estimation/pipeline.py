"""The batch pass: a DriveFrame in, per-target estimates out (thesis chapters 4–5).

Per target segment (a :class:`~vahead_cli.frame.normalise.Track`), everything restarts: Kalman
filter, stored κ values, both RLS estimators. The pass is event driven and vectorised between
events: κ and F_nom depend on c_r, which depends on the last accepted mass (31 t switch), so the
signals and the Kalman filter are computed as arrays from the current sample to the end with
the current c_r, the next coasting interval is found by array work, and at its end the median
test and the mass update happen; then the pass continues from there with the filter state
carried over. Full-power samples before that event use the mass estimate of the time.

The pass runs either as numpy array work with the events in Python (the reference, always
available) or, when numba is installed (the ``fast`` extra), as the compiled loops of
:mod:`vahead_cli.estimation.fused` — passes, events and per-sample outputs in one kernel per track,
tested equal to the numpy path. ``VAHEAD_JIT=0`` in the environment (read once, at the first
estimate) keeps the numpy path; ``estimate_track``'s ``compiled`` argument chooses per call.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from functools import lru_cache
from types import ModuleType

import numpy as np
import numpy.typing as npt
import pandas as pd

from vahead_cli.errors import MissingExtraError
from vahead_cli.estimation.detect import (
    CoastingAcceptance,
    CoastingSettings,
    FullPowerSettings,
    coasting_kappa_gate,
    coasting_situation,
    full_power_candidates,
    full_power_enabled,
    intervals,
    running_maximum,
)
from vahead_cli.estimation.estimators import (
    EstimatorSettings,
    MassEstimator,
    MaxForceEstimator,
    RobustSettings,
    measured_critical_grade_pct,
)
from vahead_cli.estimation.filters import (
    CvState,
    KalmanSettings,
    _gain_table,
    initial_states,
    kalman_filter_pair,
)
from vahead_cli.frame.drive import DriveFrame
from vahead_cli.frame.normalise import NormaliseSettings, Track, own_track, target_tracks
from vahead_cli.physics import (
    HIGHWAY_SPEED_MPS,
    VehicleParams,
    critical_grade_pct,
    grade_to_rad,
    mass_from_kappa_kg,
    max_power_w,
)

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]

#: Per-sample columns of estimates.csv after t_s and target_id (DESIGN.md order).
SAMPLE_COLUMNS: tuple[str, ...] = (
    "target_speed_mps",
    "target_accel_mps2",
    "target_grade_pct",
    "kappa",
    "kappa_filtered",
    "kappa_rate",
    "f_nominal_n",
    "coasting",
    "full_power",
    "mass_kg",
    "max_force_n",
    "max_power_w",
    "critical_grade_pct_estimated",
    "critical_grade_pct_measured",
)


@dataclass(frozen=True, kw_only=True)
class AnalysisSettings:
    """Every parameter of one analysis; variants via :func:`dataclasses.replace`."""

    vehicle: VehicleParams = field(default_factory=VehicleParams)
    kalman: KalmanSettings = field(default_factory=KalmanSettings)
    coasting: CoastingSettings = field(default_factory=CoastingSettings)
    full_power: FullPowerSettings = field(default_factory=FullPowerSettings)
    estimator: EstimatorSettings = field(default_factory=EstimatorSettings)
    normalise: NormaliseSettings = field(default_factory=NormaliseSettings)
    robust: RobustSettings = field(default_factory=RobustSettings)

    def flat(self) -> dict[str, float | str]:
        """All parameters as one flat ``section.name -> value`` dict (results.json "params")."""
        out: dict[str, float | str] = {}
        sections = (
            "vehicle",
            "kalman",
            "coasting",
            "full_power",
            "estimator",
            "normalise",
            "robust",
        )
        for section in sections:
            obj = getattr(self, section)
            for name, value in vars(obj).items():
                out[f"{section}.{name}"] = (
                    list(value) if isinstance(value, tuple) else value  # type: ignore[assignment]
                )
        return out


@dataclass(frozen=True, kw_only=True)
class CoastingInterval:
    """One finished coasting candidate interval (figure 4.3)."""

    t_start_s: float
    t_end_s: float
    kappa_mean: float
    accepted: bool
    #: Accepted: the mass estimate after its update [kg]. Rejected: the mass its own κ mean
    #: implies (−½ρC_dA/κ̄), shown for diagnosis; the update was discarded.
    mass_kg: float


@dataclass(frozen=True, kw_only=True)
class FullPowerInterval:
    """One full-power interval and the max-force estimate after it."""

    t_start_s: float
    t_end_s: float
    max_force_n: float


@dataclass(frozen=True, kw_only=True)
class TrackResult:
    """Estimates of one target segment: per-sample arrays and the summary."""

    track: Track
    samples: dict[str, FloatArray]
    coasting_intervals: tuple[CoastingInterval, ...]
    full_power_intervals: tuple[FullPowerInterval, ...]
    #: Method-specific summary keys for results.json (the robust method's c_air, c_r, ...).
    summary: dict[str, object] = field(default_factory=dict)

    def final(self, name: str) -> float:
        """Last finite value of a per-sample column (NaN if none)."""
        x = self.samples[name]
        finite = np.flatnonzero(np.isfinite(x))
        return float(x[finite[-1]]) if finite.size else float("nan")

    def time_to_first_s(self, name: str) -> float:
        """Seconds from the segment start to the first finite value of a column (NaN if none)."""
        finite = np.flatnonzero(np.isfinite(self.samples[name]))
        if not finite.size:
            return float("nan")
        return float(self.track.t_s[finite[0]] - self.track.t_s[0])


@dataclass(frozen=True, kw_only=True)
class DriveResult:
    """The analysis of a whole drive."""

    frame: DriveFrame
    settings: AnalysisSettings
    tracks: tuple[TrackResult, ...]
    #: "targets" (vehicles ahead) or "own" (validation on the own vehicle).
    subject: str = "targets"

    def estimates_table(self) -> pd.DataFrame:
        """The per-sample table of estimates.csv, one row per clock sample of the drive."""
        n = len(self.frame.data)
        table: dict[str, object] = {"t_s": self.frame.t_s}
        ids = np.full(n, "", dtype=object)
        cols = {c: np.full(n, np.nan) for c in SAMPLE_COLUMNS}
        for res in self.tracks:
            sl = slice(res.track.start, res.track.stop)
            ids[sl] = res.track.target_id
            for c in SAMPLE_COLUMNS:
                cols[c][sl] = res.samples[c]
        table["target_id"] = ids
        table.update(cols)
        for c in ("coasting", "full_power"):
            table[c] = np.nan_to_num(cols[c]).astype(np.int8)
        table["ego_speed_mps"] = self.frame.column("ego_speed_mps")
        table["road_grade_pct"] = self.frame.column("road_grade_pct")
        table["target_range_m"] = self.frame.column("target_range_m")
        return pd.DataFrame(table)


ProgressFn = Callable[[int, int], None]
#: An estimator of one track: the thesis method (:func:`estimate_track`) or one of
#: :mod:`vahead_cli.estimation.methods`.
TrackEstimator = Callable[["Track", "AnalysisSettings"], "TrackResult"]


def analyze_frame(
    frame: DriveFrame,
    settings: AnalysisSettings | None = None,
    *,
    estimator: TrackEstimator | None = None,
    progress: ProgressFn | None = None,
) -> DriveResult:
    """Estimate every target segment of a drive (``vahead analyze``).

    ``estimator`` defaults to the thesis method, :func:`estimate_track`.
    """
    settings = settings or AnalysisSettings()
    estimate = estimator or estimate_track
    tracks = target_tracks(frame, settings.normalise)
    results = []
    for k, track in enumerate(tracks):
        results.append(estimate(track, settings))
        if progress is not None:
            progress(k + 1, len(tracks))
    return DriveResult(frame=frame, settings=settings, tracks=tuple(results))


def analyze_own(
    frame: DriveFrame,
    settings: AnalysisSettings | None = None,
    *,
    estimator: TrackEstimator | None = None,
) -> DriveResult:
    """Estimate the own vehicle from its own speed and grade (thesis 7.1, ``vahead validate``)."""
    settings = settings or AnalysisSettings()
    estimate = estimator or estimate_track
    track = own_track(frame, settings.normalise)
    return DriveResult(
        frame=frame, settings=settings, tracks=(estimate(track, settings),), subject="own"
    )


def _empty_samples(n: int) -> dict[str, FloatArray]:
    return {c: np.full(n, np.nan) for c in SAMPLE_COLUMNS}


@dataclass(frozen=True, kw_only=True)
class _TrackData:
    """What a track's passes share: functions of the data alone, computed once."""

    speed_sq: FloatArray  # v² [m²/s²]
    sin_a: FloatArray  # sin α
    cos_a: FloatArray  # cos α
    kappa_ok: BoolArray  # valid and v > 0: where κ exists
    coasting: BoolArray  # the road and motion gates of coasting
    full_enabled: BoolArray  # where the full-power detector runs


def _track_data(track: Track, settings: AnalysisSettings) -> _TrackData:
    v, valid = track.speed_mps, track.valid
    alpha = grade_to_rad(track.grade_pct)
    with np.errstate(invalid="ignore"):
        kappa_ok = valid & (v > 0)
    return _TrackData(
        speed_sq=v * v,
        sin_a=np.sin(alpha),
        cos_a=np.cos(alpha),
        kappa_ok=kappa_ok,
        coasting=coasting_situation(
            speed_mps=v,
            accel_mps2=track.accel_mps2,
            grade_pct=track.grade_pct,
            valid=valid,
            settings=settings.coasting,
        ),
        full_enabled=full_power_enabled(
            speed_mps=v, grade_pct=track.grade_pct, valid=valid, settings=settings.full_power
        ),
    )


@dataclass(frozen=True, kw_only=True)
class _Pass:
    """Signals, filter output and detector masks from sample ``start`` to the track's end.

    Computed with one c_r (it changes only when an accepted mass crosses the 31 t switch) and
    the filter state and running maximum of F̂_nom carried into ``start``; the pass consumes
    it event by event and computes a new one only when c_r changes.
    """

    start: int
    cr: float
    kf_states: tuple[CvState, CvState]
    #: a + g sin α + g c_r cos α [m/s²], the specific road load of κ (4.1) and F (5.1).
    load: FloatArray
    kappa: FloatArray
    fnom: FloatArray
    #: Rows κ̂, κ̂̇, F̂_nom, F̂̇_nom.
    x: FloatArray
    running_max_n: FloatArray
    coasts: list[tuple[int, int]]
    fulls: list[tuple[int, int]]


def _compute_pass(
    track: Track,
    data: _TrackData,
    settings: AnalysisSettings,
    kalman: KalmanSettings,
    start: int,
    cr: float,
    kf_states: tuple[CvState, CvState],
    f_running_max: float,
) -> _Pass:
    veh, est = settings.vehicle, settings.estimator
    dt = kalman.sample_time_s
    sl = slice(start, track.n)
    # The specific road load exactly as model.specific_road_load_mps2 forms it.
    load = track.accel_mps2[sl] + veh.g_mps2 * (data.sin_a[sl] + cr * data.cos_a[sl])
    v2 = data.speed_sq[sl]
    with np.errstate(divide="ignore", invalid="ignore"):
        kappa = np.where(data.kappa_ok[sl], load / v2, np.nan)
    fnom = np.where(
        track.valid[sl], est.nominal_mass_kg * load + veh.half_rho_cda_kg_m * v2, np.nan
    )
    x, _ = kalman_filter_pair(kalman, kappa, fnom, kf_states)
    coast_mask = data.coasting[sl] & coasting_kappa_gate(
        kappa_filtered_per_m=x[0], kappa_rate_per_m_s=x[1], settings=settings.coasting
    )
    enabled = data.full_enabled[sl]
    rmax = running_maximum(x[2], enabled, f_running_max)
    fp_mask = full_power_candidates(
        enabled=enabled,
        force_filtered_n=x[2],
        force_rate_n_s=x[3],
        running_max_n=rmax,
        settings=settings.full_power,
    )
    return _Pass(
        start=start,
        cr=cr,
        kf_states=kf_states,
        load=load,
        kappa=kappa,
        fnom=fnom,
        x=x,
        running_max_n=rmax,
        coasts=intervals(coast_mask, int(np.ceil(settings.coasting.min_duration_s / dt))),
        fulls=intervals(fp_mask, int(np.ceil(settings.full_power.min_duration_s / dt))),
    )


#: ``VAHEAD_JIT=0`` in the environment keeps the numpy path even where numba is installed.
JIT_ENV = "VAHEAD_JIT"


@lru_cache(maxsize=1)
def _jit_default() -> bool:
    """Whether the compiled kernels are wanted by default (``VAHEAD_JIT``, read once)."""
    return os.environ.get(JIT_ENV, "1").strip() != "0"


@lru_cache(maxsize=1)
def _fused_module() -> ModuleType | None:
    """:mod:`vahead_cli.estimation.fused` when numba imports, else None (imported on first use)."""
    try:
        from vahead_cli.estimation import fused
    except ImportError:
        return None
    return fused


def jit_available() -> bool:
    """True when the compiled kernels can run (numba is installed)."""
    return _fused_module() is not None


def _kernels(compiled: bool | None) -> ModuleType | None:
    """The kernels module the pass uses, or None for the numpy path."""
    if compiled is False or (compiled is None and not _jit_default()):
        return None
    fused = _fused_module()
    if fused is None and compiled:
        raise MissingExtraError("fast", "numba", "the compiled batch pass (compiled=True)")
    return fused


def estimate_track(
    track: Track, settings: AnalysisSettings, *, compiled: bool | None = None
) -> TrackResult:
    """The thesis method on one track (figures 4.3 and 5.1).

    ``compiled`` chooses the kernels: True the compiled loops of :mod:`vahead_cli.estimation.fused`
    (numba), False the numpy array passes, None (default) the compiled ones when numba is
    installed and ``VAHEAD_JIT`` is not ``0``. Both give the same results up to rounding.
    """
    n = track.n
    if not track.estimated or n < 2:
        out = _empty_samples(n)
        out["target_speed_mps"] = track.speed_mps.copy()
        out["target_accel_mps2"] = track.accel_mps2.copy()
        out["target_grade_pct"] = track.grade_pct.copy()
        out["coasting"] = np.zeros(n)
        out["full_power"] = np.zeros(n)
        return TrackResult(track=track, samples=out, coasting_intervals=(), full_power_intervals=())

    fused = _kernels(compiled)
    if fused is not None:
        return _estimate_track_fused(fused, track, settings)
    veh, est = settings.vehicle, settings.estimator
    kalman = _kalman_for(track, settings.kalman)
    v, a, g, valid = track.speed_mps, track.accel_mps2, track.grade_pct, track.valid
    t = track.t_s
    data = _track_data(track, settings)
    # Every sample of these is written below (passes cover the track, mass by parts).
    out = {c: np.empty(n) for c in ("kappa", "kappa_filtered", "kappa_rate", "f_nominal_n")}
    out["mass_kg"] = np.empty(n)
    coasting = np.zeros(n)
    full_power = np.zeros(n)

    mass_est = MassEstimator(veh, est)
    force_est = MaxForceEstimator(est)
    acceptance = CoastingAcceptance(rel_tol=settings.coasting.accept_rel_tol)
    mass = float("nan")
    coasts: list[CoastingInterval] = []
    fulls: list[FullPowerInterval] = []
    force_track = np.full(n, np.nan)
    cr = veh.cr_for_mass(None)
    cur = _compute_pass(track, data, settings, kalman, 0, cr, initial_states(kalman), -np.inf)
    next_coast = 0  # index into cur.coasts of the next coasting interval
    next_full = 0  # index into cur.fulls of the next full-power interval
    i = 0  # first sample not yet handled
    while i < n:
        o = cur.start
        event = next_coast < len(cur.coasts)
        lo, hi = cur.coasts[next_coast] if event else (-1, -1)
        stop = o + hi if event else n  # the next event: the end of a coasting interval
        out["mass_kg"][i:stop] = mass
        # Full-power intervals before the event, with the mass estimate of the time (they
        # never overlap a coast: their grade gates exclude each other).
        while next_full < len(cur.fulls) and o + cur.fulls[next_full][0] < stop:
            f_lo, f_hi = cur.fulls[next_full]
            next_full += 1
            if not np.isfinite(mass):
                continue
            # The max-force observation (5.8), as estimate.full_power_force_n forms it.
            y_f = (
                mass * cur.load[f_lo:f_hi]
                + veh.half_rho_cda_kg_m * data.speed_sq[o + f_lo : o + f_hi]
            )
            force_track[o + f_lo : o + f_hi] = force_est.update_samples(y_f)
            full_power[o + f_lo : o + f_hi] = 1.0
            fulls.append(
                FullPowerInterval(
                    t_start_s=float(t[o + f_lo]),
                    t_end_s=float(t[o + f_hi - 1]),
                    max_force_n=force_est.max_force_n,
                )
            )
        if not event:
            break
        next_coast += 1
        kappa = cur.kappa[lo:hi]
        kappa_mean = float(np.mean(kappa))
        accepted = acceptance.step(kappa_mean)
        if accepted:
            # The detector's verdict: coasting (F_w = 0) where the median test accepted.
            coasting[o + lo : o + hi] = 1.0
            mass = mass_est.update_interval(kappa)
            interval_mass = mass
            # The estimate exists from the interval's last sample on.
            out["mass_kg"][o + hi - 1] = mass
        else:
            interval_mass = mass_from_kappa_kg(kappa_mean, veh)
        coasts.append(
            CoastingInterval(
                t_start_s=float(t[o + lo]),
                t_end_s=float(t[o + hi - 1]),
                kappa_mean=kappa_mean,
                accepted=accepted,
                mass_kg=interval_mass,
            )
        )
        i = o + hi
        cr = veh.cr_for_mass(mass if np.isfinite(mass) else None)
        if cr != cur.cr:
            # c_r changes κ and F_nom from here on: carry the filter state to the interval's
            # end and compute the rest of the track again.
            _copy_pass_outputs(out, cur, i)
            _, states = kalman_filter_pair(kalman, cur.kappa[:hi], cur.fnom[:hi], cur.kf_states)
            f_running_max = float(cur.running_max_n[hi - 1])
            cur = _compute_pass(track, data, settings, kalman, i, cr, states, f_running_max)
            next_coast = next_full = 0
    _copy_pass_outputs(out, cur, n)

    force = _hold(force_track)
    mass_now = out["mass_kg"]
    with np.errstate(invalid="ignore"):
        cr_now = np.where(mass_now > veh.heavy_mass_kg, veh.cr_heavy, veh.cr_light)
    samples = {
        "target_speed_mps": v.copy(),
        "target_accel_mps2": a.copy(),
        "target_grade_pct": g.copy(),
        "kappa": out["kappa"],
        "kappa_filtered": out["kappa_filtered"],
        "kappa_rate": out["kappa_rate"],
        "f_nominal_n": out["f_nominal_n"],
        "coasting": coasting,
        "full_power": full_power,
        "mass_kg": mass_now,
        "max_force_n": force,
        "max_power_w": max_power_w(force),
        "critical_grade_pct_estimated": critical_grade_pct(force, mass_now, cr_now, veh),
        "critical_grade_pct_measured": measured_critical_grade_pct(
            g, a, v, valid, est.measured_min_speed_mps
        ),
    }
    return TrackResult(
        track=track,
        samples=samples,
        coasting_intervals=tuple(coasts),
        full_power_intervals=tuple(fulls),
    )


#: The per-sample columns :func:`vahead_cli.estimation.fused.thesis_track` writes, in its order:
#: every
#: column of estimates.csv after the three the track itself gives (speed, accel, grade).
_KERNEL_COLUMNS = SAMPLE_COLUMNS[3:]


def _estimate_track_fused(
    fused: ModuleType, track: Track, settings: AnalysisSettings
) -> TrackResult:
    """:func:`estimate_track` through the compiled kernel :func:`~.fused.thesis_track`.

    Every threshold goes in as a plain float from the settings; the kernel returns the
    per-sample columns and one row per interval, which become the result's dataclasses here.
    """
    veh, est = settings.vehicle, settings.estimator
    cs, fs = settings.coasting, settings.full_power
    t = np.ascontiguousarray(track.t_s, dtype=np.float64)
    counted, dt = fused.uniform_step_s(t)
    if not counted:
        dt = track.sample_time_s
    kalman = _kalman_with_step(dt, settings.kalman)
    dt = kalman.sample_time_s
    n = track.n
    cols = {c: np.empty(n) for c in _KERNEL_COLUMNS}
    # Contiguous float64 and bool, the types the kernel is compiled for (no copy if so).
    signals = (
        np.ascontiguousarray(track.speed_mps, dtype=np.float64),
        np.ascontiguousarray(track.accel_mps2, dtype=np.float64),
        np.ascontiguousarray(track.grade_pct, dtype=np.float64),
        np.ascontiguousarray(track.valid, dtype=np.bool_),
    )
    coasts, fulls = fused.thesis_track(
        *signals,
        _gain_table(kalman.block(0))[0],
        _gain_table(kalman.block(1))[0],
        np.array(kalman.x0, dtype=np.float64),
        dt,
        veh.g_mps2,
        veh.half_rho_cda_kg_m,
        veh.cr_light,
        veh.cr_heavy,
        veh.heavy_mass_kg,
        HIGHWAY_SPEED_MPS,
        veh.half_rho_cda_kg_m * HIGHWAY_SPEED_MPS**2,
        est.nominal_mass_kg,
        est.mass_initial_kg,
        est.mass_p0,
        est.force_initial_n,
        est.force_p0,
        est.measured_min_speed_mps,
        cs.max_grade_pct,
        cs.min_accel_mps2,
        cs.min_speed_mps,
        cs.kappa_min_per_m,
        cs.kappa_max_per_m,
        cs.max_abs_kappa_rate_per_m_s,
        max(int(np.ceil(cs.min_duration_s / dt)), 1),
        cs.accept_rel_tol,
        fs.min_grade_pct,
        fs.min_speed_mps,
        fs.running_max_rel_tol,
        fs.max_abs_force_rate_n_s,
        max(int(np.ceil(fs.min_duration_s / dt)), 1),
        *cols.values(),
    )
    samples = {
        "target_speed_mps": track.speed_mps.copy(),
        "target_accel_mps2": track.accel_mps2.copy(),
        "target_grade_pct": track.grade_pct.copy(),
        **cols,
    }
    return TrackResult(
        track=track,
        samples={c: samples[c] for c in SAMPLE_COLUMNS},
        coasting_intervals=tuple(
            CoastingInterval(
                t_start_s=float(t[int(lo)]),
                t_end_s=float(t[int(hi) - 1]),
                kappa_mean=kappa_mean,
                accepted=accepted == 1.0,
                mass_kg=mass_kg,
            )
            for lo, hi, kappa_mean, accepted, mass_kg in coasts.tolist()
        ),
        full_power_intervals=tuple(
            FullPowerInterval(
                t_start_s=float(t[int(lo)]), t_end_s=float(t[int(hi) - 1]), max_force_n=force_n
            )
            for lo, hi, force_n in fulls.tolist()
        ),
    )


def _copy_pass_outputs(out: dict[str, FloatArray], cur: _Pass, stop: int) -> None:
    """Per-sample κ, κ̂, κ̂̇ and F̂_nom of a pass from its start up to ``stop``."""
    k = stop - cur.start
    part = slice(cur.start, stop)
    out["kappa"][part] = cur.kappa[:k]
    out["kappa_filtered"][part] = cur.x[0, :k]
    out["kappa_rate"][part] = cur.x[1, :k]
    out["f_nominal_n"][part] = cur.x[2, :k]


def _kalman_for(track: Track, kalman: KalmanSettings) -> KalmanSettings:
    """The Kalman settings with T = the track's clock step."""
    return _kalman_with_step(track.sample_time_s, kalman)


def _kalman_with_step(dt: float, kalman: KalmanSettings) -> KalmanSettings:
    """The Kalman settings with T = ``dt`` [s] when that is a valid step other than theirs."""
    if np.isfinite(dt) and dt > 0 and abs(dt - kalman.sample_time_s) > 1e-9:
        return replace(kalman, sample_time_s=dt)
    return kalman


def _hold(x: FloatArray) -> FloatArray:
    """Carry the last finite value forward (NaN before the first)."""
    idx = np.where(np.isfinite(x), np.arange(x.size), -1)
    idx = np.maximum.accumulate(idx) if x.size else idx
    return np.where(idx >= 0, x[np.maximum(idx, 0)], np.nan)
