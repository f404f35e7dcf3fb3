"""Fixtures the reader tests share: the synthetic drive and the frame read from its CSV
(a test module that uses them sets ``DURATION_S``, the drive's length [s]), and a simulated
drive with its own truck's CAN frames (the module sets ``CAN_DRIVE``: length [s] and seed).
"""

from __future__ import annotations

import dataclasses

import pytest

from test_readers_logs import Sample, drive_samples, write_csv
from vahead_cli.frame.drive import DriveFrame
from vahead_cli.readers import read_drive
from vahead_cli.simulate import SimulatedDrive, load_scenario, simulate
from vahead_cli.simulate.can import CanFrames, own_can_frames


@pytest.fixture(scope="module")
def samples(request: pytest.FixtureRequest) -> list[Sample]:
    """The drive of :func:`test_readers_logs.drive_samples`, the module's ``DURATION_S`` long."""
    duration_s: float = request.module.DURATION_S
    return drive_samples(duration_s)


@pytest.fixture(scope="module")
def reference(samples: list[Sample], tmp_path_factory: pytest.TempPathFactory) -> DriveFrame:
    """The drive read from CSV: the frame every other format must reproduce."""
    return read_drive([write_csv(tmp_path_factory.mktemp("ref") / "drive.csv", samples)])


@pytest.fixture(scope="module")
def drive(request: pytest.FixtureRequest) -> SimulatedDrive:
    """The ``short`` scenario simulated for the module's ``CAN_DRIVE`` = (length [s], seed)."""
    duration_s, seed = request.module.CAN_DRIVE
    return simulate(dataclasses.replace(load_scenario("short"), duration_s=duration_s), seed=seed)


@pytest.fixture(scope="module")
def frames(drive: SimulatedDrive) -> CanFrames:
    """The own truck's CAN frames of :func:`drive`."""
    return own_can_frames(drive)
