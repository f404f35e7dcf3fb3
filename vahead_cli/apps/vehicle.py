"""What a vehicle file means for the estimate (its format: :mod:`vahead_cli.runfolder.vehicle`).

``vahead analyze --vehicle`` gives the targets' parameters, ``vahead validate --vehicle`` the
own truck's, ``vahead sensitivity --vehicle`` the nominal set of its variants: one way to
apply a vehicle file to the settings (:func:`with_vehicle`).
"""

from __future__ import annotations

from dataclasses import replace

from vahead_cli.estimation.types import (
    AnalysisSettings,
    RobustSettings,
    known_posterior,
    known_priors,
)
from vahead_cli.runfolder.vehicle import OwnVehicle


def known_road_load(vehicle: OwnVehicle, robust: RobustSettings) -> RobustSettings:
    """The robust method's priors where the vehicle file knows the own truck
    (:func:`~vahead_cli.estimation.types.known_priors` of the keys the file set)."""
    return known_priors(robust, vehicle.params, vehicle.given)


def with_vehicle(settings: AnalysisSettings, vehicle: OwnVehicle) -> AnalysisSettings:
    """``settings`` estimating a vehicle whose parameters a vehicle file gives.

    The file's parameters become the nominal ones (both methods) and, through
    :func:`known_road_load`, the robust method's density and c_r prior, and the posterior's
    ρ and C_d·A (:func:`~vahead_cli.estimation.types.known_posterior`).
    """
    settings = replace(settings, vehicle=vehicle.params)
    posterior = known_posterior(settings.posterior, vehicle.params, vehicle.given)
    return replace(settings, robust=known_road_load(vehicle, settings.robust), posterior=posterior)
