"""The options every job shares.

Light on purpose (no numerics imported): the command-line modules build their options from it.

Methods (``--method``): ``robust`` (the default; ``vahead`` is its old name and still
accepted), ``thesis`` (Felixson 2014 exactly) and ``slettengren`` (the fixed-limit baseline of
Slettengren 2006, with its own situation detector); their names and aliases live in
:mod:`vahead_cli.estimation.names`.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Final

from vahead_cli.estimation.names import method_name

if TYPE_CHECKING:
    from vahead_cli.estimation.types import AnalysisSettings


def detector_of(method: str) -> str:
    """The situation detector a method runs: the Slettengren baseline's own, else the thesis's
    (recorded as ``detector`` in results.json)."""
    return "slettengren" if method_name(method) == "slettengren" else "thesis"


@dataclass(frozen=True, kw_only=True)
class JobOptions:
    """The options every job shares (the same command-line options everywhere)."""

    #: Signal map (TOML), or None for the built-in map (``--map``).
    signal_map: Path | None = None
    #: CAN databases for CAN logs, before vahead's J1939 DBC (``--dbc``).
    dbc: tuple[Path, ...] = ()
    #: Vehicle file (``--vehicle``): the targets' parameters (analyze, sensitivity) or the
    #: own truck's (validate).
    vehicle_file: Path | None = None
    #: Estimation method (``--method``, a method name or an alias).
    method: str = "robust"
    #: Read the intact part of a truncated log (``--recover``).
    recover: bool = False
    #: Show the readers' progress on stderr.
    progress: bool = False
    #: Draw figures, tables and report.html (not with ``--no-report``).
    report: bool = True
    #: Also write the figures as SVG (``--svg``).
    svg: bool = False
    #: Use the own truck as a sensor where the log has its CAN signals (issue 22); False
    #: with ``--no-own-sensor``.
    own_sensor: bool = True
    #: The own truck's vehicle file for the own sensor (``--own-vehicle``: its C_d, A, c_r,
    #: η); None = the observer's Table 4.1 priors.
    own_vehicle_file: Path | None = None
    #: Analysis settings; None = the defaults.
    settings: AnalysisSettings | None = None


#: The options of a job that is given none: the commands' defaults.
DEFAULT_OPTIONS: Final = JobOptions()


__all__ = [
    "DEFAULT_OPTIONS",
    "JobOptions",
    "detector_of",
]
