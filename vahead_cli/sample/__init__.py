"""The bundled sample drive: the simulated thesis route (``vahead simulate --scenario thesis
--seed 0``) as MCAP with ROS 2 messages, with its truth file. ``vahead analyze`` without a log
uses it. Regenerate with ``python scripts/make_sample_logs.py``.
"""

from __future__ import annotations

from importlib.resources import files
from pathlib import Path
from typing import Final

_HERE: Final = Path(str(files(__name__)))

#: The sample drive (MCAP, ROS 2 CDR messages on the reference topics).
SAMPLE_DRIVE: Final[Path] = _HERE / "thesis_route.mcap"
#: Its truth file (``vahead.truth/1``).
SAMPLE_TRUTH: Final[Path] = _HERE / "thesis_route.truth.json"

__all__ = ["SAMPLE_DRIVE", "SAMPLE_TRUTH"]
