"""The estimation methods by name (rosbags' ``STORAGE_PLUGINS`` style): name → estimator.

``"thesis"`` is the thesis method (:mod:`~vahead_cli.estimation.thesis`, detector of section
4.1), ``"robust"`` the robust method (:mod:`~vahead_cli.estimation.robust`; ``"vahead"``, its
former name, is accepted as an alias) and ``"slettengren"`` the fixed-limit baseline of
Slettengren 2006 (:mod:`~vahead_cli.estimation.slettengren`, thesis section 6.2.1).
"""

from __future__ import annotations

from typing import Final

from vahead_cli.errors import VaheadError
from vahead_cli.estimation.robust import estimate_track_robust
from vahead_cli.estimation.slettengren import estimate_track_slettengren
from vahead_cli.estimation.thesis import estimate_track
from vahead_cli.estimation.types import TrackEstimator

#: Every method by its name.
METHODS: Final[dict[str, TrackEstimator]] = {
    "thesis": estimate_track,
    "robust": estimate_track_robust,
    "slettengren": estimate_track_slettengren,
}
#: Former names and the method each means now.
ALIASES: Final[dict[str, str]] = {"vahead": "robust"}


def method_name(name: str) -> str:
    """The registry name of ``name`` (an alias resolved); VaheadError listing the valid names
    otherwise."""
    resolved = ALIASES.get(name, name)
    if resolved not in METHODS:
        valid = ", ".join([*METHODS, *ALIASES])
        raise VaheadError(f"unknown method {name!r}; available: {valid}")
    return resolved


def get_estimator(name: str) -> TrackEstimator:
    """The track estimator called ``name`` (or an alias of it)."""
    return METHODS[method_name(name)]
