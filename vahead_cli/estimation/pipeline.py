"""A DriveFrame in, one estimate per track out: the drive-level pass of every method.

Per target segment (a :class:`~vahead_cli.frame.normalise.Track`) everything restarts; the
method (:data:`~vahead_cli.estimation.methods.METHODS`, default the thesis method) estimates
each track on its own.
"""

from __future__ import annotations

from vahead_cli.estimation.thesis import estimate_track
from vahead_cli.estimation.types import (
    AnalysisSettings,
    DriveResult,
    ProgressFn,
    TrackEstimator,
)
from vahead_cli.frame.drive import DriveFrame
from vahead_cli.frame.normalise import own_track, target_tracks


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
