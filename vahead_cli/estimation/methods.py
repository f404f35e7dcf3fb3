"""Estimation methods beside the thesis pass of :mod:`vahead_cli.estimation.pipeline`.

``get_estimator(name)`` returns the track estimator of a method/detector name:
``"thesis"`` (the thesis method, detector of section 4.1), ``"slettengren"`` (the fixed-limit
baseline of Slettengren 2006, section 6.2.1) and ``"vahead"`` (the robust method). Modules are
imported on demand so a method that is not used costs nothing.
"""

from __future__ import annotations

import importlib
import importlib.util

from vahead_cli.errors import VaheadError
from vahead_cli.estimation.pipeline import TrackEstimator, estimate_track

#: name -> (module, attribute) of each track estimator besides the thesis one.
_METHODS: dict[str, tuple[str, str]] = {
    "slettengren": ("vahead_cli.estimation.slettengren", "estimate_track_slettengren"),
    "vahead": ("vahead_cli.estimation.robust", "estimate_track_robust"),
}


def available() -> list[str]:
    """Names of the methods installed in this version."""
    names = ["thesis"]
    for name, (module, _) in _METHODS.items():
        if importlib.util.find_spec(module) is not None:
            names.append(name)
    return names


def get_estimator(name: str) -> TrackEstimator:
    """The track estimator called ``name``; VaheadError listing the valid names otherwise."""
    if name == "thesis":
        return estimate_track
    entry = _METHODS.get(name)
    if entry is None or importlib.util.find_spec(entry[0]) is None:
        raise VaheadError(f"unknown method {name!r}; available: {', '.join(available())}")
    estimator: TrackEstimator = getattr(importlib.import_module(entry[0]), entry[1])
    return estimator
