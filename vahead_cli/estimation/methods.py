"""The estimation methods by name (rosbags' ``STORAGE_PLUGINS`` style): name → estimator.

``"thesis"`` is the thesis method (:mod:`~vahead_cli.estimation.thesis`, detector of section
4.1), ``"robust"`` the robust method (:mod:`~vahead_cli.estimation.robust`; ``"vahead"``, its
former name, is accepted as an alias) and ``"slettengren"`` the fixed-limit baseline of
Slettengren 2006 (:mod:`~vahead_cli.estimation.slettengren`, thesis section 6.2.1).
"""

from __future__ import annotations

from typing import Final

from vahead_cli.estimation.names import ALIASES, METHOD_NAMES, method_name
from vahead_cli.estimation.robust import estimate_track_robust
from vahead_cli.estimation.slettengren import estimate_track_slettengren
from vahead_cli.estimation.thesis import estimate_track
from vahead_cli.estimation.types import TrackEstimator

#: Every method by its name (the names and order of
#: :data:`~vahead_cli.estimation.names.METHOD_NAMES`, which tests/test_methods.py holds to).
METHODS: Final[dict[str, TrackEstimator]] = {
    "robust": estimate_track_robust,
    "thesis": estimate_track,
    "slettengren": estimate_track_slettengren,
}


def get_estimator(name: str) -> TrackEstimator:
    """The track estimator called ``name`` (or an alias of it)."""
    return METHODS[method_name(name)]


__all__ = ["ALIASES", "METHODS", "METHOD_NAMES", "get_estimator", "method_name"]
