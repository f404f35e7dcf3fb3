"""The schema id of every JSON file of a run folder (DESIGN.md), each defined here once."""

from __future__ import annotations

from typing import Final

#: results.json of ``vahead analyze`` and ``vahead validate``.
RESULTS_SCHEMA: Final = "vahead.results/1"
#: The truth file (``--truth``, the simulator's ``X.truth.json``), also embedded in results.json.
TRUTH_SCHEMA: Final = "vahead.truth/1"
#: validation.json of ``vahead validate``.
VALIDATION_SCHEMA: Final = "vahead.validation/1"
#: sensitivity.json of ``vahead sensitivity``.
SENSITIVITY_SCHEMA: Final = "vahead.sensitivity/1"
