"""The truth file ``vahead.truth/1`` (DESIGN.md): known properties of the targets.

The file is open: beside the properties vahead scores against (:class:`TargetTruth`) it may
hold any other keys (the simulator writes the scenario, the own truck and more). Those are
kept as they are, so the truth results.json embeds is the file's, key for key.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any, Final

from vahead_cli.errors import ResultsError, TruthFileError
from vahead_cli.runfolder.files import read_json
from vahead_cli.runfolder.parse import ErrorClass, as_object
from vahead_cli.runfolder.schemas import TRUTH_SCHEMA

#: Truth key that applies to every target (DESIGN.md, truth file).
ANY_TARGET: Final = "*"
#: Key endings of a physical quantity: such a value must be a number (or null, not known).
UNIT_SUFFIXES: Final = ("_kg", "_w", "_m2", "_pct")


@dataclass(frozen=True, kw_only=True)
class TargetTruth:
    """True properties of one target (a ``vahead.truth/1`` entry); ``None`` = not given.

    All are physically positive: a truth of zero or less is a broken file, and an error
    percentage against it would be a made-up number.
    """

    mass_kg: float | None = None
    max_power_w: float | None = None
    cd: float | None = None
    front_area_m2: float | None = None
    cr: float | None = None
    #: Lumped air drag ρC_dA/(2m) [1/m].
    c_air: float | None = None
    #: Largest net wheel force over all gears [N] (the simulator writes it per target).
    max_force_n: float | None = None
    #: Critical uphill grade [%]: the grade on which the target's maximum force just holds
    #: 80 km/h (the simulator writes it per target). Not required positive: an overloaded
    #: truck's may be 0 or less.
    critical_grade_pct: float | None = None


#: Properties that are physically positive (the fields of :class:`TargetTruth` but the grade).
POSITIVE_KEYS: Final = tuple(f.name for f in fields(TargetTruth) if f.name != "critical_grade_pct")
#: The fields of :class:`TargetTruth`.
TRUTH_KEYS: Final = tuple(f.name for f in fields(TargetTruth))


@dataclass(frozen=True, kw_only=True)
class TruthDocument:
    """A ``vahead.truth/1`` document: the typed truth per target and the document itself."""

    #: Target id (or ``"*"``) -> truth.
    targets: Mapping[str, TargetTruth]
    #: The JSON document as read (every key kept), written back as it is.
    document: Mapping[str, Any]

    @classmethod
    def of(cls, targets: Mapping[str, TargetTruth]) -> TruthDocument:
        """A document holding just ``targets`` (their given properties)."""
        entries = {
            tid: {k: v for k, v in vars(truth).items() if v is not None}
            for tid, truth in targets.items()
        }
        return cls(targets=dict(targets), document={"schema": TRUTH_SCHEMA, "targets": entries})

    @property
    def source(self) -> str | None:
        """Where the truth came from, when the document says (its ``source`` key)."""
        value = self.document.get("source")
        return None if value is None else str(value)

    def to_json(self) -> dict[str, Any]:
        """The JSON document."""
        return dict(self.document)

    @classmethod
    def from_json(cls, raw: Any, *, where: str, error: ErrorClass = ResultsError) -> TruthDocument:
        """Check a decoded truth document.

        Parameters
        ----------
        raw
            The decoded JSON.
        where
            Names the document in messages (a path, ``"results.json: truth"``).
        error
            The error class (:class:`TruthFileError` for a truth file).

        Raises
        ------
        VaheadError
            (``error``) Another schema, ``targets`` not an object of objects, a quantity
            (``*_kg``, ``*_w``, ``*_m2``, ``*_pct``) not a number, or a property of
            :class:`TargetTruth` not > 0.
        """
        if not isinstance(raw, Mapping) or raw.get("schema") != TRUTH_SCHEMA:
            found = raw.get("schema") if isinstance(raw, Mapping) else type(raw).__name__
            raise error(f"{where}: expected schema {TRUTH_SCHEMA!r}, found {found!r}")
        entries = raw.get("targets")
        if not isinstance(entries, Mapping):
            raise error(f"{where}: 'targets' must be an object of target id -> properties")
        targets = {
            str(tid): _target_truth(props, f"{where}: target {tid!r}", error)
            for tid, props in entries.items()
        }
        return cls(targets=targets, document=raw)


def _target_truth(props: Any, where: str, error: ErrorClass) -> TargetTruth:
    obj = as_object(props, where, error)
    for key, value in obj.items():
        number = isinstance(value, int | float) and not isinstance(value, bool)
        if key.endswith(UNIT_SUFFIXES) and not (number or value is None):
            raise error(f"{where} {key} must be a number")
        if key in POSITIVE_KEYS and value is not None and not (number and value > 0):
            raise error(f"{where} {key} = {value!r} (expected a number > 0)")
    return TargetTruth(**{k: obj[k] for k in TRUTH_KEYS if k in obj})


def load_truth(path: Path) -> TruthDocument:
    """Read and check a truth file; raise :class:`TruthFileError` with one line if broken."""
    raw = read_json(path, error=TruthFileError, what="truth file")
    return TruthDocument.from_json(raw, where=str(path), error=TruthFileError)


def truth_for(truth: Mapping[str, TargetTruth], target_id: str) -> TargetTruth | None:
    """The truth of a target: its own entry, else the ``"*"`` entry, else ``None``."""
    return truth.get(str(target_id), truth.get(ANY_TARGET))
