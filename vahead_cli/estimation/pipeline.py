"""A DriveFrame in, one estimate per track out: the drive-level pass of every method.

Per target segment (a :class:`~vahead_cli.frame.normalise.Track`) everything restarts; the
method (:data:`~vahead_cli.estimation.methods.METHODS`, default the thesis method) estimates
each track on its own. Where the log has the own truck's CAN signals, the own-vehicle
observer's grade correction, wind and ρ go into each track and its settings first
(:mod:`~vahead_cli.estimation.ambient`); a drive without them says so in every target's
warnings (of the methods that give warnings: the robust one).
"""

from __future__ import annotations

from dataclasses import replace

from vahead_cli.estimation.ambient import (
    DriveAmbient,
    applied_record,
    narrowed_posterior,
    observe_drive,
    rho_for_track,
    rho_range_kg_m3,
    track_with_ambient,
    unavailable_warning,
)
from vahead_cli.estimation.thesis import estimate_track
from vahead_cli.estimation.types import (
    AnalysisSettings,
    DriveResult,
    ProgressFn,
    TrackEstimator,
    TrackResult,
)
from vahead_cli.frame.drive import DriveFrame
from vahead_cli.frame.normalise import Track, own_track, target_tracks


def analyze_frame(
    frame: DriveFrame,
    settings: AnalysisSettings | None = None,
    *,
    estimator: TrackEstimator | None = None,
    progress: ProgressFn | None = None,
) -> DriveResult:
    """Estimate every target segment of a drive (``vahead analyze``).

    ``estimator`` defaults to the thesis method,
    :func:`~vahead_cli.estimation.thesis.estimate_track`.
    """
    settings = settings or AnalysisSettings()
    estimate = estimator or estimate_track
    tracks = target_tracks(frame, settings.normalise)
    ambient = observe_drive(frame, settings.own_sensor)
    results = []
    for k, track in enumerate(tracks):
        if ambient is None:
            result = estimate(track, settings)
            if settings.own_sensor.enabled:
                result = _with_warning(result, unavailable_warning())
        else:
            result = _estimate_with_ambient(track, frame, ambient, settings, estimate)
        results.append(result)
        if progress is not None:
            progress(k + 1, len(tracks))
    return DriveResult(frame=frame, settings=settings, tracks=tuple(results))


def _estimate_with_ambient(
    track: Track,
    frame: DriveFrame,
    ambient: DriveAmbient,
    settings: AnalysisSettings,
    estimate: TrackEstimator,
) -> TrackResult:
    """One track with the own sensor's grade, air speed and ρ (the result keeps the track as
    the normaliser built it, so the samples table shows the map grade)."""
    use = settings.own_sensor
    rho = rho_for_track(track, ambient) if use.use_rho else None
    track_settings = replace(
        settings, posterior=narrowed_posterior(settings.posterior, ambient, use, rho)
    )
    if rho is not None:
        value, sd = rho
        track_settings = replace(
            track_settings,
            vehicle=replace(settings.vehicle, rho_kg_m3=value),
            robust=replace(
                settings.robust, rho_kg_m3=value, rho_range_kg_m3=rho_range_kg_m3(value, sd, use)
            ),
        )
    result = estimate(track_with_ambient(track, frame, ambient, use), track_settings)
    record = applied_record(ambient, use, rho)
    if not any(record.values()):
        # Nothing measured went in: the result is the one without the own sensor.
        return replace(result, track=track)
    return replace(result, track=track, summary=result.summary | {"own_sensor": record})


def _with_warning(result: TrackResult, warning: dict[str, str]) -> TrackResult:
    """The result with ``warning`` appended to its summary's warnings, where the method gives
    warnings at all (the robust method; the others' results.json has none)."""
    existing = result.summary.get("warnings")
    if not isinstance(existing, list):
        return result
    return replace(result, summary=result.summary | {"warnings": [*existing, warning]})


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
