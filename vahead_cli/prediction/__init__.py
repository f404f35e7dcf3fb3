"""Prediction of the truck ahead over the road ahead, from its estimated lumped values.

The layer beside the estimators: it reads their results (per-sample estimates of a
:class:`~vahead_cli.estimation.pipeline.DriveResult`) and the frame's road, and integrates the
target's speed forward (docs/prediction.md). Numerics only: no files, no plots.
"""

from vahead_cli.prediction.model import PredictionSettings, RoadAhead, integrate_speed
from vahead_cli.prediction.predict import DrivePrediction, predict_drive

__all__ = ["DrivePrediction", "PredictionSettings", "RoadAhead", "integrate_speed", "predict_drive"]
