"""results.json (schema ``vahead.results/1``) as a typed document.

:class:`ResultsDocument` holds the run, :class:`TargetRecord` one target segment with its
:class:`CoastingRecord` and :class:`FullPowerRecord` intervals. ``to_json`` gives the JSON
object vahead writes (key order included: the same document gives the same bytes) and
``from_json`` checks and reads one back. A value not known is ``None`` (null in the file);
only a target's segment bounds use NaN for null, so that no sample lies in the segment of a
target without samples.

Per target, the method adds its own keys after the common ones (DESIGN.md: the robust method's
``method``, ``c_air``, ``c_r``, ``force_per_mass_max_mps2``, ``mass_kg_interval``,
``max_power_w_interval``, ``trusted_from_s``; later ``intervals`` and ``warnings``). Those are
typed fields; any other key of the method is kept in :attr:`TargetRecord.extra`.
:attr:`TargetRecord.method_keys` records which of them the method wrote and in which order
(a key the method wrote as null is written as null again, one it did not write is left out).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from typing import Any, Final, Self

from vahead_cli.errors import ResultsError
from vahead_cli.estimation.types import WarningRecord
from vahead_cli.runfolder.files import jsonable
from vahead_cli.runfolder.parse import (
    as_list,
    as_object,
    finite_or_none,
    parse_bool,
    parse_number,
    parse_positive,
    required_number,
    section,
    text_or_none,
    time_or_nan,
)
from vahead_cli.runfolder.schemas import RESULTS_SCHEMA
from vahead_cli.runfolder.truth import TruthDocument

#: Probabilities [%] of the central intervals of ``intervals`` (DESIGN.md).
INTERVAL_LEVELS: Final = ("50", "90")


@dataclass(frozen=True, kw_only=True)
class Interval:
    """A central interval [low, high] of a quantity, in the quantity's unit."""

    low: float
    high: float

    def to_json(self) -> list[float | None]:
        """``[low, high]``."""
        return [finite_or_none(self.low), finite_or_none(self.high)]

    @classmethod
    def from_json(cls, value: Any, where: str) -> Interval | None:
        """``[low, high]`` or null; a bound that is null makes the interval unknown (None)."""
        if value is None:
            return None
        if not isinstance(value, list | tuple) or len(value) != 2:
            raise ResultsError(f"{where} is {value!r}, expected [low, high] or null")
        low, high = parse_number(value[0], f"{where}[0]"), parse_number(value[1], f"{where}[1]")
        return None if low is None or high is None else cls(low=low, high=high)


def warning_from_json(value: Any, where: str) -> WarningRecord:
    """Check one ``{"code", "message"}`` object of a target's ``warnings``."""
    obj = as_object(value, where)
    code, message = obj.get("code"), obj.get("message")
    if not isinstance(code, str) or not isinstance(message, str):
        raise ResultsError(f"{where} is {value!r}, expected {{code, message}} as texts")
    return WarningRecord(code=code, message=message)


class FlatRecord:
    """A record whose JSON object is its fields in order: numbers (``float``: required,
    ``float | None``: or null) and flags (``bool``: absent is false)."""

    def to_json(self) -> dict[str, Any]:
        """The record's object (non-finite numbers as null)."""
        return {
            f.name: finite_or_none(v) if isinstance(v := getattr(self, f.name), float) else v
            for f in fields(self)  # type: ignore[arg-type]
        }

    @classmethod
    def from_json(cls, value: Any, where: str) -> Self:
        """Check the record's object; null is an empty one (then every number is required)."""
        obj = {} if value is None else as_object(value, where)
        values: dict[str, Any] = {}
        for f in fields(cls):  # type: ignore[arg-type]
            at, raw = f"{where}.{f.name}", obj.get(f.name)
            if f.type == "bool":
                values[f.name] = parse_bool(raw, at, default=False)
            elif f.type == "float":
                values[f.name] = required_number(raw, at)
            else:
                values[f.name] = parse_number(raw, at)
        return cls(**values)


@dataclass(frozen=True, kw_only=True)
class CriticalGrade(FlatRecord):
    """Critical uphill grade [%]: estimated (5.9) and measured (the running maximum)."""

    estimated: float | None = None
    measured: float | None = None


@dataclass(frozen=True, kw_only=True)
class CoastingRecord(FlatRecord):
    """One detected F_w = 0 candidate interval of a target."""

    t_start_s: float
    t_end_s: float
    #: Mean κ over the interval [1/m].
    kappa_mean: float | None
    #: True when its mean κ was close enough to the median of the stored values.
    accepted: bool
    #: Accepted: the mass estimate after its update [kg]; rejected: the mass its own κ implies.
    mass_kg: float | None


@dataclass(frozen=True, kw_only=True)
class FullPowerRecord(FlatRecord):
    """One detected F_w = F_w,max interval of a target."""

    t_start_s: float
    t_end_s: float
    #: Max-force estimate [N] at the interval's end.
    max_force_n: float | None


#: The keys every target has, in the order results.json holds them.
COMMON_KEYS: Final = (
    "target_id",
    "vehicle_class",
    "t_start_s",
    "t_end_s",
    "estimated",
    "mass_kg",
    "max_force_n",
    "max_power_w",
    "critical_grade_pct",
    "time_to_first_mass_s",
    "time_to_first_power_s",
    "coasting_intervals",
    "full_power_intervals",
)
#: The method keys with a typed field of :class:`TargetRecord`.
METHOD_FIELDS: Final = (
    "method",
    "c_air",
    "c_r",
    "force_per_mass_max_mps2",
    "mass_kg_interval",
    "max_power_w_interval",
    "intervals",
    "trusted_from_s",
    "warnings",
)


@dataclass(frozen=True, kw_only=True)
class TargetRecord:
    """The summary of one target segment; ``None`` = not estimable (null)."""

    target_id: str
    vehicle_class: str | None
    #: Segment bounds [s]; NaN for a target without samples (null in results.json).
    t_start_s: float
    t_end_s: float
    #: False for vehicles the method does not estimate (cars: heavy vehicles only).
    estimated: bool = True
    mass_kg: float | None = None
    max_force_n: float | None = None
    max_power_w: float | None = None
    critical_grade: CriticalGrade = field(default_factory=CriticalGrade)
    time_to_first_mass_s: float | None = None
    time_to_first_power_s: float | None = None
    coasting_intervals: tuple[CoastingRecord, ...] = ()
    full_power_intervals: tuple[FullPowerRecord, ...] = ()
    #: The method that estimated this target, when it says (``"vahead"``, ``"slettengren"``).
    method: str | None = None
    #: Lumped air drag ρC_dA/(2m) [1/m] and rolling resistance [-] (robust and baseline).
    c_air: float | None = None
    c_r: float | None = None
    #: F_w,max / m [m/s²].
    force_per_mass_max_mps2: float | None = None
    #: Central 90 % intervals [kg] and [W].
    mass_kg_interval: Interval | None = None
    max_power_w_interval: Interval | None = None
    #: Quantity (``mass_kg``, ``max_power_w``, ``c_air``, ``critical_grade_pct``) -> level
    #: (``"50"``, ``"90"``) -> central interval.
    intervals: Mapping[str, Mapping[str, Interval]] | None = None
    #: First time [s from the segment start] the 90 % mass interval is within ±25 %.
    trusted_from_s: float | None = None
    warnings: tuple[WarningRecord, ...] | None = None
    #: The method's other keys (JSON values), e.g. the robust method's ``inertia_factor``.
    extra: Mapping[str, Any] = field(default_factory=dict)
    #: The method's keys in the order written, null ones included (module docstring).
    method_keys: tuple[str, ...] = ()

    @property
    def critical_grade_pct_estimated(self) -> float | None:
        """Estimated critical uphill grade [%]."""
        return self.critical_grade.estimated

    @property
    def critical_grade_pct_measured(self) -> float | None:
        """Measured critical uphill grade [%]."""
        return self.critical_grade.measured

    def to_json(self) -> dict[str, Any]:
        """The target's object of results.json."""
        doc: dict[str, Any] = {
            "target_id": self.target_id,
            "vehicle_class": self.vehicle_class,
            "t_start_s": finite_or_none(self.t_start_s),
            "t_end_s": finite_or_none(self.t_end_s),
            "estimated": self.estimated,
            "mass_kg": finite_or_none(self.mass_kg),
            "max_force_n": finite_or_none(self.max_force_n),
            "max_power_w": finite_or_none(self.max_power_w),
            "critical_grade_pct": self.critical_grade.to_json(),
            "time_to_first_mass_s": finite_or_none(self.time_to_first_mass_s),
            "time_to_first_power_s": finite_or_none(self.time_to_first_power_s),
            "coasting_intervals": [c.to_json() for c in self.coasting_intervals],
            "full_power_intervals": [f.to_json() for f in self.full_power_intervals],
        }
        given = [k for k in METHOD_FIELDS if getattr(self, k) is not None]
        for key in dict.fromkeys([*self.method_keys, *given, *self.extra]):
            doc[key] = self._method_value(key)
        return doc

    def _method_value(self, key: str) -> Any:
        if key not in METHOD_FIELDS:
            return jsonable(self.extra.get(key))
        value = getattr(self, key)
        if isinstance(value, Interval | WarningRecord):
            return value.to_json()
        if key == "warnings" and value is not None:
            return [w.to_json() for w in value]
        if key == "intervals" and value is not None:
            return {q: {p: iv.to_json() for p, iv in levels.items()} for q, levels in value.items()}
        return finite_or_none(value) if isinstance(value, float) else value

    @classmethod
    def from_json(cls, value: Any, where: str) -> TargetRecord:
        """Check one target object of results.json.

        Raises
        ------
        ResultsError
            Not an object, no ``target_id``, or a value of the wrong type (a mass that is
            not a positive number or null, a flag that is not true/false, ...).
        """
        obj = as_object(value, where)
        if obj.get("target_id") in (None, ""):
            raise ResultsError(f"{where}.target_id is missing, expected the track id")
        coasts = as_list(obj.get("coasting_intervals"), f"{where}.coasting_intervals")
        fulls = as_list(obj.get("full_power_intervals"), f"{where}.full_power_intervals")
        method_keys = tuple(k for k in obj if k not in COMMON_KEYS)
        return cls(
            target_id=str(obj["target_id"]),
            vehicle_class=text_or_none(obj.get("vehicle_class")),
            t_start_s=time_or_nan(obj.get("t_start_s"), f"{where}.t_start_s"),
            t_end_s=time_or_nan(obj.get("t_end_s"), f"{where}.t_end_s"),
            estimated=parse_bool(obj.get("estimated"), f"{where}.estimated", default=True),
            mass_kg=parse_positive(obj.get("mass_kg"), f"{where}.mass_kg"),
            max_force_n=parse_number(obj.get("max_force_n"), f"{where}.max_force_n"),
            max_power_w=parse_number(obj.get("max_power_w"), f"{where}.max_power_w"),
            critical_grade=CriticalGrade.from_json(
                obj.get("critical_grade_pct"), f"{where}.critical_grade_pct"
            ),
            time_to_first_mass_s=parse_number(
                obj.get("time_to_first_mass_s"), f"{where}.time_to_first_mass_s"
            ),
            time_to_first_power_s=parse_number(
                obj.get("time_to_first_power_s"), f"{where}.time_to_first_power_s"
            ),
            coasting_intervals=tuple(
                CoastingRecord.from_json(c, f"{where}.coasting_intervals[{j}]")
                for j, c in enumerate(coasts)
            ),
            full_power_intervals=tuple(
                FullPowerRecord.from_json(f, f"{where}.full_power_intervals[{j}]")
                for j, f in enumerate(fulls)
            ),
            **method_fields(obj, where),
            extra={k: obj[k] for k in method_keys if k not in METHOD_FIELDS},
            method_keys=method_keys,
        )


def method_fields(obj: Mapping[str, Any], where: str) -> dict[str, Any]:
    """The typed method keys (:data:`METHOD_FIELDS`) of a target object or a method summary."""
    at = f"{where}."
    warnings = obj.get("warnings")
    return {
        "method": text_or_none(obj.get("method")),
        "c_air": parse_number(obj.get("c_air"), f"{at}c_air"),
        "c_r": parse_number(obj.get("c_r"), f"{at}c_r"),
        "force_per_mass_max_mps2": parse_number(
            obj.get("force_per_mass_max_mps2"), f"{at}force_per_mass_max_mps2"
        ),
        "mass_kg_interval": Interval.from_json(
            obj.get("mass_kg_interval"), f"{at}mass_kg_interval"
        ),
        "max_power_w_interval": Interval.from_json(
            obj.get("max_power_w_interval"), f"{at}max_power_w_interval"
        ),
        "intervals": _intervals(obj.get("intervals"), f"{at}intervals"),
        "trusted_from_s": parse_number(obj.get("trusted_from_s"), f"{at}trusted_from_s"),
        "warnings": None
        if warnings is None
        else tuple(
            warning_from_json(w, f"{at}warnings[{i}]")
            for i, w in enumerate(as_list(warnings, f"{at}warnings"))
        ),
    }


def _intervals(value: Any, where: str) -> dict[str, dict[str, Interval]] | None:
    if value is None:
        return None
    out: dict[str, dict[str, Interval]] = {}
    for quantity, levels in as_object(value, where).items():
        at = f"{where}.{quantity}"
        known = {}
        for level, raw in as_object(levels, at).items():
            if level not in INTERVAL_LEVELS:
                raise ResultsError(f"{at} has level {level!r}, expected {INTERVAL_LEVELS}")
            interval = Interval.from_json(raw, f"{at}.{level}")
            if interval is not None:
                known[level] = interval
        out[str(quantity)] = known
    return out


@dataclass(frozen=True, kw_only=True)
class ResultsDocument:
    """results.json of one run (``vahead analyze`` or ``vahead validate``)."""

    #: The input log(s).
    input: tuple[str, ...]
    vahead_version: str | None
    #: ``--method`` and ``--detector`` of the run.
    method: str | None
    detector: str | None
    #: ``"targets"`` (vehicles ahead) or ``"own"`` (validate); None in files before it.
    subject: str | None
    #: Nominal parameter values used, ``section.name`` -> value.
    params: Mapping[str, Any] = field(default_factory=dict)
    #: The vehicle file whose parameters ``params`` holds.
    vehicle_file: str | None = None
    #: ``duration_s``, ``source``, ``format``, ``signal_map``, ``start_time_ns``, ...
    drive: Mapping[str, Any] = field(default_factory=dict)
    #: Plain-language warnings about the run.
    warnings: tuple[str, ...] = ()
    targets: tuple[TargetRecord, ...] = ()
    #: The truth file given with ``--truth`` (not written when None).
    truth: TruthDocument | None = None
    #: The path of that truth file as given (not written when None).
    truth_file: str | None = None

    @property
    def duration_s(self) -> float | None:
        """The drive's duration [s] (None when not stated)."""
        return finite_or_none(self.drive.get("duration_s"))

    def to_json(self) -> dict[str, Any]:
        """The JSON document (``truth`` only when given)."""
        doc: dict[str, Any] = {
            "schema": RESULTS_SCHEMA,
            "input": list(self.input),
            "vahead_version": self.vahead_version,
            "method": self.method,
            "detector": self.detector,
            "subject": self.subject,
            "params": jsonable(self.params),
            "vehicle_file": self.vehicle_file,
            "drive": jsonable(self.drive),
            "warnings": list(self.warnings),
            "targets": [t.to_json() for t in self.targets],
        }
        if self.truth is not None:
            doc["truth"] = self.truth.to_json()
        if self.truth_file is not None:
            doc["truth_file"] = self.truth_file
        return doc

    @classmethod
    def from_json(cls, raw: Any, *, where: str = "results.json") -> ResultsDocument:
        """Check a decoded results.json.

        Parameters
        ----------
        raw
            The decoded JSON.
        where
            The file, for messages.

        Raises
        ------
        ResultsError
            Not an object, another schema, no ``targets``, or any value of the wrong type.
        """
        if not isinstance(raw, Mapping):
            raise ResultsError(f"{where}: top level is {type(raw).__name__}, expected an object")
        if raw.get("schema") != RESULTS_SCHEMA:
            raise ResultsError(
                f"{where}: schema is {raw.get('schema')!r}, expected {RESULTS_SCHEMA!r}"
            )
        if "targets" not in raw:
            raise ResultsError(f"{where}: key 'targets' missing, expected a list (may be empty)")
        warnings = raw.get("warnings") or []
        if not isinstance(warnings, list) or not all(isinstance(w, str) for w in warnings):
            raise ResultsError(f"{where}: 'warnings' is {warnings!r}, expected a list of sentences")
        source = raw.get("input")
        inputs = source if isinstance(source, list | tuple) else [] if source is None else [source]
        truth = raw.get("truth")
        drive = section(raw, "drive", where)
        parse_number(drive.get("duration_s"), f"{where}: drive.duration_s")
        return cls(
            input=tuple(str(s) for s in inputs),
            vahead_version=text_or_none(raw.get("vahead_version")),
            method=text_or_none(raw.get("method")),
            detector=text_or_none(raw.get("detector")),
            subject=text_or_none(raw.get("subject")),
            params=dict(section(raw, "params", where)),
            vehicle_file=text_or_none(raw.get("vehicle_file")),
            drive=dict(drive),
            warnings=tuple(warnings),
            targets=tuple(
                TargetRecord.from_json(t, f"{where}: targets[{i}]")
                for i, t in enumerate(as_list(raw["targets"], f"{where}: targets"))
            ),
            truth=None
            if truth is None
            else TruthDocument.from_json(truth, where=f"{where}: truth", error=ResultsError),
            truth_file=text_or_none(raw.get("truth_file")),
        )
