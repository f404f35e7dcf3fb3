"""The canonical DriveFrame, its schema, alignment onto one clock and target tracks."""

from vahead_cli.frame.drive import DriveFrame, FrameMeta, Signal
from vahead_cli.frame.schema import CANONICAL_NAMES, COLUMN_BY_NAME, COLUMNS

__all__ = ["CANONICAL_NAMES", "COLUMNS", "COLUMN_BY_NAME", "DriveFrame", "FrameMeta", "Signal"]
