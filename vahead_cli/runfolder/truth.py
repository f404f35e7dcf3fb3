"""The truth file ``vahead.truth/1`` (DESIGN.md): known properties of the targets."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from vahead_cli.errors import TruthFileError

SCHEMA = "vahead.truth/1"

#: Properties that are physically positive: a truth of zero or less is a broken file, and an
#: error percentage against it would be a made-up number.
POSITIVE_KEYS = ("mass_kg", "max_power_w", "cd", "front_area_m2", "c_air", "cr")


def load_truth(path: Path) -> dict[str, Any]:
    """Read and check a truth file; raise :class:`TruthFileError` with one line if broken."""
    try:
        text = Path(path).read_text(encoding="utf-8")
    except FileNotFoundError as err:
        raise TruthFileError(f"{path}: truth file not found") from err
    except OSError as err:
        raise TruthFileError(f"{path}: cannot read truth file ({err.strerror})") from err
    except UnicodeDecodeError as err:
        raise TruthFileError(f"{path}: not a text file (byte {err.start} is not UTF-8)") from err
    try:
        data = json.loads(text, parse_constant=reject_json_constant)
    except json.JSONDecodeError as err:
        raise TruthFileError(f"{path}: not JSON ({err.msg} at line {err.lineno})") from err
    except ValueError as err:
        raise TruthFileError(f"{path}: {err}") from err
    if not isinstance(data, dict) or data.get("schema") != SCHEMA:
        found = data.get("schema") if isinstance(data, dict) else type(data).__name__
        raise TruthFileError(f"{path}: expected schema {SCHEMA!r}, found {found!r}")
    targets = data.get("targets")
    if not isinstance(targets, dict):
        raise TruthFileError(f"{path}: 'targets' must be an object of target id -> properties")
    for tid, props in targets.items():
        if not isinstance(props, dict):
            raise TruthFileError(f"{path}: target {tid!r} must be an object")
        for key, value in props.items():
            number = isinstance(value, int | float) and not isinstance(value, bool)
            if key.endswith(("_kg", "_w", "_m2", "_pct")) and not number:
                raise TruthFileError(f"{path}: target {tid!r} {key} must be a number")
            if key in POSITIVE_KEYS and not (number and value > 0):
                raise TruthFileError(
                    f"{path}: target {tid!r} {key} = {value!r} (expected a number > 0)"
                )
    return data


def reject_json_constant(name: str) -> float:
    """``json.loads`` hook (``parse_constant``) for vahead's JSON files: NaN and Infinity are
    not JSON, and vahead writes null where a value is not known, never a non-finite number."""
    raise ValueError(f"{name} is not JSON (a value not known is null)")


def truth_for(truth: dict[str, Any] | None, target_id: str) -> dict[str, Any] | None:
    """The truth entry of a target: by its id, else the ``"*"`` entry, else None."""
    if not truth:
        return None
    targets = truth.get("targets", {})
    entry = targets.get(str(target_id), targets.get("*"))
    return entry if isinstance(entry, dict) else None
