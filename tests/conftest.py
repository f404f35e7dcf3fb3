"""Fixtures the reader tests share: the synthetic drive and the frame read from its CSV.

A test module that uses them sets ``DURATION_S``, the drive's length [s].
"""

from __future__ import annotations

import pytest

from test_readers_logs import Sample, drive_samples, write_csv
from vahead_cli.frame.drive import DriveFrame
from vahead_cli.readers import read_drive


@pytest.fixture(scope="module")
def samples(request: pytest.FixtureRequest) -> list[Sample]:
    """The drive of :func:`test_readers_logs.drive_samples`, the module's ``DURATION_S`` long."""
    duration_s: float = request.module.DURATION_S
    return drive_samples(duration_s)


@pytest.fixture(scope="module")
def reference(samples: list[Sample], tmp_path_factory: pytest.TempPathFactory) -> DriveFrame:
    """The drive read from CSV: the frame every other format must reproduce."""
    return read_drive([write_csv(tmp_path_factory.mktemp("ref") / "drive.csv", samples)])
