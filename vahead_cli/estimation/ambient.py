"""The own truck's observations for the target's estimate (issue 22, docs/own_sensor.md).

The own-vehicle observer (:mod:`~vahead_cli.estimation.own_sensor`) splits the own truck's
road-load residual into

- the **grade correction** along the road: the residual's variations over ≥ 1000 m with the
  drive's mean removed (the map's errors, and the wind's changes, which the target a few
  seconds ahead in the same air shares),
- the **head wind**: 60 s means of the air force;

and ρ from the log's ambient temperature and pressure. Used together per sample they would
count a wind change twice (in the grade correction and in the wind), so the target gets:

- the corrected grade at its position (own distance + range): map grade + correction,
- the air speed v_target + w̄, with w̄ the **drive mean** of the observer's wind: the part of
  the residual the grade correction leaves out,
- ρ for the mass from C_air when the log has temperature and pressure.

The grade is corrected only with the own truck's vehicle data, the wind only with ρ from the
log as well (:class:`OwnSensorUse`, with the measurements behind both gates). The estimators
stay unaware of the observer: they get a track (:class:`~vahead_cli.frame.normalise.Track`)
with the corrected grade and ``air_speed_mps``, and settings with ρ.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING

import numpy as np

from vahead_cli.arrays import FloatArray
from vahead_cli.estimation.own_sensor import (
    OwnSensorResult,
    OwnSensorSettings,
    OwnVehicleModel,
    observe_own,
    own_signals_available,
    own_signals_from_frame,
)
from vahead_cli.frame.drive import DriveFrame
from vahead_cli.frame.normalise import Track

if TYPE_CHECKING:  # types.py imports OwnSensorUse from here
    from vahead_cli.estimation.types import PosteriorSettings


#: Warning code of a drive without the own CAN signals.
OWN_SENSOR_UNAVAILABLE = "own_sensor_unavailable"
#: Half-width of a two-sided 95 % normal interval, in standard deviations.
Z95 = 1.96


@dataclass(frozen=True, kw_only=True)
class OwnSensorUse:
    """Whether and how the target's estimate uses the own truck's observations."""

    #: Use them where the log has the own CAN signals (``--no-own-sensor`` turns it off).
    enabled: bool = True
    #: The own vehicle (default: Table 4.1 priors with their spreads).
    model: OwnVehicleModel = field(default_factory=OwnVehicleModel)
    #: The observer's settings.
    observer: OwnSensorSettings = field(default_factory=OwnSensorSettings)
    #: Corrected grade at the target's position (the map's errors along the road).
    use_grade: bool = True
    #: Correct the grade only with the own truck's vehicle data (``model.drag_area_known``,
    #: ``--own-vehicle``). With the Table 4.1 priors the own η and C_dA errors put errors ∝ F
    #: and ∝ v² into the correction along the road (a climb's force), which the drive-mean
    #: removal does not take out: measured, `vahead regress sample_logs` mass error 12.7 →
    #: 27.0 % (thesis_route), 0.1 → 9.6 % (truck_b), truck_c's mass lost; on the varied set
    #: the robust method's calm drives C_air MAE 25.8 → 27.6 % (docs/accuracy.md).
    grade_needs_own_vehicle: bool = True
    #: Air speed = target speed + the drive's mean head wind in the air term.
    use_wind: bool = True
    #: ρ from the log's temperature/pressure in the mass from C_air.
    use_rho: bool = True
    #: Largest 1σ [m/s] of the observer's head wind for it to be used: 2.5, the wind prior's
    #: own 1σ (``OwnSensorSettings.wind_prior_sd_mps``). With the Table 4.1 priors for the own
    #: truck the wind's 1σ is ≈ 3.3 m/s and its level off by −2.5 m/s (docs/own_sensor.md);
    #: used, it made C_air worse on a calm drive (free1: −11/+9/−10 % → +19/+27/+27 %).
    max_wind_sd_mps: float = 2.5
    #: Lower bound of ρ's relative 95 % half-width in the mass interval [-]: 0.01, a
    #: temperature sensor's ±1.5 K and the 0.5 kPa pressure resolution of J1939 AMB.
    rho_min_rel_halfwidth: float = 0.01


@dataclass(frozen=True, kw_only=True)
class OwnSensorNarrowing:
    """What the own sensor narrows in the posterior (for ``PosteriorSettings``)."""

    #: 1σ of the head wind left after the own sensor [m/s].
    wind_sd_mps: float
    #: 1σ of the map grade's bias left after the correction [%].
    grade_bias_sd_pct: float


@dataclass(frozen=True, kw_only=True)
class DriveAmbient:
    """The own truck's observations over one drive, ready for the targets."""

    observed: OwnSensorResult
    #: Own travelled distance per frame sample [m].
    distance_m: FloatArray
    #: Drive mean of the head wind [m/s] and its 1σ (NaN when never estimated).
    mean_wind_mps: float
    mean_wind_sd_mps: float
    #: ρ per frame sample [kg/m³] and its 1σ, or None when the own sensor gives none.
    rho_kg_m3: FloatArray | None
    rho_sd_kg_m3: FloatArray | None


def observe_drive(frame: DriveFrame, use: OwnSensorUse) -> DriveAmbient | None:
    """Run the observer on a drive; None when it is off or the own CAN signals are missing."""
    if not use.enabled or not own_signals_available(frame):
        return None
    signals = own_signals_from_frame(frame)
    observed = observe_own(signals, use.model, use.observer)
    air = observed.air
    ok = np.isfinite(air.wind_mps) & np.isfinite(air.wind_sd_mps)
    mean_wind = float(np.mean(air.wind_mps[ok])) if ok.any() else float("nan")
    mean_sd = float(np.median(air.wind_sd_mps[ok])) if ok.any() else float("nan")
    rho, rho_sd = _rho_per_sample(frame.t_s, observed)
    return DriveAmbient(
        observed=observed,
        distance_m=signals.distance_m,
        mean_wind_mps=mean_wind,
        mean_wind_sd_mps=mean_sd,
        rho_kg_m3=rho,
        rho_sd_kg_m3=rho_sd,
    )


def _rho_per_sample(
    t_s: FloatArray, observed: OwnSensorResult
) -> tuple[FloatArray | None, FloatArray | None]:
    """ρ and its 1σ per frame sample from the log's temperature and pressure, else None.

    ρ from the own air term is not used: it takes the wind at its prior 0, so a 5 m/s head
    wind at 80 km/h reads as ρ +50 % (measured on the varied set's head5: mass +175 %)."""
    air = observed.air
    ok = np.isfinite(air.rho_kg_m3) & np.isfinite(air.rho_sd_kg_m3)
    if air.rho_source != "ambient" or not ok.any():
        return None, None
    return (
        np.interp(t_s, air.t_s[ok], air.rho_kg_m3[ok]),
        np.interp(t_s, air.t_s[ok], air.rho_sd_kg_m3[ok]),
    )


def track_with_ambient(
    track: Track, frame: DriveFrame, ambient: DriveAmbient, use: OwnSensorUse
) -> Track:
    """The track with the corrected grade at the target's position and its air speed."""
    changes: dict[str, object] = {}
    lo, hi = track.start, track.stop
    if grade_used(use):
        at_m = ambient.distance_m[lo:hi] + frame.column("target_range_m")[lo:hi]
        correction, _ = ambient.observed.grade.blended_at(at_m)
        # Outside the observed road (the own truck never got there) the map grade stands.
        changes["grade_pct"] = track.grade_pct + np.nan_to_num(correction, nan=0.0)
    if wind_used(ambient, use):
        changes["air_speed_mps"] = track.speed_mps + ambient.mean_wind_mps
    if not changes:
        return track
    grade = changes.get("grade_pct", track.grade_pct)
    valid = track.valid & np.isfinite(np.asarray(grade, dtype=np.float64))
    return replace(track, valid=valid, **changes)  # type: ignore[arg-type]


def grade_used(use: OwnSensorUse) -> bool:
    """Whether the target's grade is corrected: asked for, and the own truck's vehicle data
    given where ``use.grade_needs_own_vehicle``."""
    return use.use_grade and (use.model.drag_area_known or not use.grade_needs_own_vehicle)


def wind_used(ambient: DriveAmbient, use: OwnSensorUse) -> bool:
    """Whether the drive's mean head wind goes into the air term: known, with ρ from the log's
    temperature and pressure, and its 1σ below ``use.max_wind_sd_mps``.

    ρ and the wind are one air term (docs/own_sensor.md): with the prior ρ (1.125, Table 4.1)
    against a true 1.23 the air speed comes out 4.5 % high, +1.2 m/s (sample_logs
    thesis_route: +2.4 against a true 1.0 m/s; its masses +24 … −8 % became +35 … +66 %)."""
    sd = ambient.mean_wind_sd_mps
    known = bool(np.isfinite(ambient.mean_wind_mps)) and ambient.rho_kg_m3 is not None
    return use.use_wind and known and sd < use.max_wind_sd_mps


def rho_for_track(track: Track, ambient: DriveAmbient) -> tuple[float, float] | None:
    """ρ [kg/m³] and its 1σ over the track's samples, or None without a measured ρ."""
    if ambient.rho_kg_m3 is None or ambient.rho_sd_kg_m3 is None or track.n < 1:
        return None
    rho = ambient.rho_kg_m3[track.start : track.stop]
    sd = ambient.rho_sd_kg_m3[track.start : track.stop]
    ok = np.isfinite(rho) & np.isfinite(sd)
    if not ok.any():
        return None
    return float(np.mean(rho[ok])), float(np.median(sd[ok]))


def rho_range_kg_m3(
    rho_kg_m3: float, rho_sd_kg_m3: float, use: OwnSensorUse
) -> tuple[float, float]:
    """The 95 % range of a measured ρ [kg/m³] for the mass interval."""
    half = max(Z95 * rho_sd_kg_m3, use.rho_min_rel_halfwidth * rho_kg_m3)
    return rho_kg_m3 - half, rho_kg_m3 + half


def narrowing(ambient: DriveAmbient, use: OwnSensorUse) -> OwnSensorNarrowing:
    """The posterior's narrowed wind and grade-bias uncertainties from the observer (ρ comes
    per track from :func:`rho_for_track`): the grade's, what the map and the correction
    leave together (:meth:`GradeCorrection.blended_at`)."""
    grade_sd = ambient.observed.grade.blended_sd_pct()
    finite_sd = grade_sd[np.isfinite(grade_sd)]
    return OwnSensorNarrowing(
        wind_sd_mps=ambient.mean_wind_sd_mps,
        grade_bias_sd_pct=float(np.median(finite_sd)) if finite_sd.size else float("nan"),
    )


def narrowed_posterior(
    posterior: PosteriorSettings,
    ambient: DriveAmbient,
    use: OwnSensorUse,
    rho: tuple[float, float] | None,
) -> PosteriorSettings:
    """The posterior's priors after what the own sensor measured for this track.

    ρ: the track's measured ρ with its 1σ (at least ``use.rho_min_rel_halfwidth`` / 1.96
    relative, as the mass range of :func:`rho_range_kg_m3`); the wind: the sd of the drive's
    mean head wind where it goes into the air term, never wider than the prior; the map grade
    bias: the observer's grade-correction sd where the grade is corrected, likewise. What the
    own sensor did not measure keeps its prior.
    """
    if rho is not None:
        value, sd = rho
        posterior = replace(
            posterior,
            rho_kg_m3=value,
            rho_sd_kg_m3=max(sd, use.rho_min_rel_halfwidth * value / Z95),
        )
    measured = narrowing(ambient, use)
    if wind_used(ambient, use) and np.isfinite(measured.wind_sd_mps):
        posterior = replace(posterior, wind_sd_mps=min(measured.wind_sd_mps, posterior.wind_sd_mps))
    if grade_used(use) and np.isfinite(measured.grade_bias_sd_pct):
        posterior = replace(
            posterior,
            grade_bias_sd_pct=min(measured.grade_bias_sd_pct, posterior.grade_bias_sd_pct),
        )
    return posterior


def applied_record(
    ambient: DriveAmbient, use: OwnSensorUse, rho: tuple[float, float] | None
) -> dict[str, object]:
    """What the own sensor gave a target (results.json ``own_sensor``): whether the grade was
    corrected, the head wind in its air term [m/s] with its 1σ, and ρ [kg/m³] with its 1σ
    (null where not used)."""
    wind = wind_used(ambient, use)
    return {
        "grade_corrected": grade_used(use),
        "head_wind_mps": ambient.mean_wind_mps if wind else None,
        "head_wind_sd_mps": ambient.mean_wind_sd_mps if wind else None,
        "rho_kg_m3": rho[0] if rho is not None else None,
        "rho_sd_kg_m3": rho[1] if rho is not None else None,
    }


def unavailable_warning() -> dict[str, str]:
    """The target warning of a drive without the own CAN signals (results.json)."""
    return {
        "code": OWN_SENSOR_UNAVAILABLE,
        "message": "The log has no own-truck CAN signals (mass, engine torque and speed, "
        "brake), so the map grade, wind and air density were not corrected by the own "
        "sensor.",
    }


__all__ = [
    "OWN_SENSOR_UNAVAILABLE",
    "DriveAmbient",
    "OwnSensorNarrowing",
    "OwnSensorUse",
    "applied_record",
    "grade_used",
    "narrowed_posterior",
    "narrowing",
    "observe_drive",
    "rho_for_track",
    "rho_range_kg_m3",
    "track_with_ambient",
    "unavailable_warning",
    "wind_used",
]
