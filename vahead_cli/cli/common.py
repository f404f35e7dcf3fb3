"""Options and printing shared by the command modules (click wiring only)."""

from __future__ import annotations

import functools
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar

import click

from vahead_cli.apps.options import JobOptions
from vahead_cli.errors import InputFileError
from vahead_cli.estimation.names import ALIASES, METHOD_NAMES

F = TypeVar("F", bound=Callable[..., Any])

HP_W = 745.699872  # one mechanical horsepower [W]


class NonEmptyPath(click.Path):
    """A ``click.Path`` (as :class:`pathlib.Path`) that refuses an empty string, which would
    silently mean the current folder."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(path_type=Path, **kwargs)

    def convert(self, value: Any, param: click.Parameter | None, ctx: click.Context | None) -> Any:
        if isinstance(value, str) and not value.strip():
            self.fail("empty path (use . for the current folder)", param, ctx)
        return super().convert(value, param, ctx)


def file_option(
    flag: str, dest: str, help_text: str, *, multiple: bool = False
) -> Callable[[F], F]:
    """An option naming an existing-or-not file (``pathlib.Path``; checked by its reader)."""
    return click.option(
        flag,
        dest,
        type=click.Path(path_type=Path, dir_okay=False),
        multiple=multiple,
        default=() if multiple else None,
        help=help_text,
    )


#: ``--map FILE``: the signal map (TOML).
map_option = file_option(
    "--map",
    "signal_map",
    "Signal map (TOML) saying which topic/field or column is which signal. "
    "Default: the built-in map of the reference topics / canonical columns.",
)
#: ``--dbc FILE`` (repeatable): CAN databases for CAN logs.
dbc_option = file_option(
    "--dbc",
    "dbc",
    "CAN database (DBC) for CAN logs (MDF 4, BLF, ASC, candump); repeatable, consulted in "
    "the order given, then vahead's J1939 DBC.",
    multiple=True,
)


def sample_drive() -> Path:
    """The bundled sample drive (thesis route), used when ``analyze`` gets no LOG."""
    try:
        from vahead_cli.sample import SAMPLE_DRIVE
    except ImportError as err:
        raise InputFileError("no LOG given and the bundled sample drive is not installed") from err
    path = Path(SAMPLE_DRIVE)
    if not path.exists():
        raise InputFileError(f"{path}: bundled sample drive missing from the installation")
    return path


def fmt(value: float | None, spec: str, unit: str = "", scale: float = 1.0) -> str:
    """A number with unit, or "—" when not estimable."""
    if value is None:
        return "—"
    return f"{value * scale:{spec}}{(' ' + unit) if unit else ''}"


def progress_enabled() -> bool:
    """Progress output only on an interactive terminal."""
    return sys.stderr.isatty()


def print_target_summary(targets: list[dict[str, Any]], *, subject: str = "target") -> None:
    """One block per target: mass, power, critical grade and the interval counts."""
    if not targets:
        click.echo("no target vehicle found")
        return
    for tgt in targets:
        coasts = tgt.get("coasting_intervals", [])
        acc = sum(1 for c in coasts if c.get("accepted"))
        rej = len(coasts) - acc
        cg = tgt.get("critical_grade_pct") or {}
        p = tgt.get("max_power_w")
        head = (
            f"{subject} {tgt['target_id']} ({tgt['vehicle_class']}), "
            f"{fmt(tgt.get('t_start_s'), '.1f')}–{fmt(tgt.get('t_end_s'), '.1f')} s"
        )
        if not tgt.get("estimated", True):
            click.echo(f"{head}: not estimated (not a heavy vehicle)")
            continue
        click.echo(
            f"{head}: mass {fmt(tgt.get('mass_kg'), '.1f', 't', 1e-3)}"
            f"{_interval(tgt.get('mass_kg_interval'), '.1f', 't', 1e-3)}, "
            f"power {fmt(p, '.0f', 'kW', 1e-3)} ({fmt(p, '.0f', 'hp', 1 / HP_W)})"
            f"{_interval(tgt.get('max_power_w_interval'), '.0f', 'kW', 1e-3)}, "
            f"critical grade {fmt(cg.get('estimated'), '.2f', '%')} "
            f"(measured {fmt(cg.get('measured'), '.2f', '%')}), "
            f"coasting intervals {acc} accepted / {rej} rejected, "
            f"full-power intervals {len(tgt.get('full_power_intervals', []))}"
        )


def _interval(bounds: list[float | None] | None, spec: str, unit: str, scale: float) -> str:
    """`` [lo–hi unit]`` of a robust-method interval; empty where the run has none."""
    if not bounds or any(b is None for b in bounds):
        return ""
    lo, hi = bounds
    return f" [{fmt(lo, spec, '', scale)}–{fmt(hi, spec, unit, scale)}]"


class MethodChoice(click.Choice):  # type: ignore[type-arg]
    """``--method``: the methods (and, for validate, sets of them); old names are accepted and
    mapped (``vahead`` → ``robust``) but not listed."""

    def __init__(self, extra: Sequence[str] = ()) -> None:
        super().__init__([*METHOD_NAMES, *extra])

    def convert(self, value: Any, param: click.Parameter | None, ctx: click.Context | None) -> Any:
        return super().convert(ALIASES.get(value, value), param, ctx)


def method_option(
    *, default: str = "robust", extra: Sequence[str] = (), detector_is_method: bool = False
) -> Callable[[F], F]:
    """``--method`` and the deprecated ``--detector`` (hidden), folded into ``method``.

    ``--detector slettengren`` was the Slettengren baseline and is now ``--method
    slettengren``. With ``detector_is_method`` (validate, sensitivity, where ``--detector``
    chose the method) every ``--detector`` value is a method; otherwise ``--detector thesis``
    (the default situation detector) changes nothing.
    """

    def fold(ctx: click.Context, param: click.Parameter, value: str | None) -> str | None:
        if value is None:
            return None
        use = value if detector_is_method else ("slettengren" if value == "slettengren" else None)
        click.echo(
            f"{ctx.command_path}: warning: --detector is deprecated; "
            + (f"use --method {use}" if use else "it has no effect here, drop it"),
            err=True,
        )
        return use

    def decorate(func: F) -> F:
        func = click.option(
            "--detector",
            "detector_method",
            type=MethodChoice(extra)
            if detector_is_method
            else click.Choice(["thesis", "slettengren"]),
            default=None,
            hidden=True,
            callback=fold,
            help="Deprecated: use --method.",
        )(func)
        return click.option(
            "--method",
            type=MethodChoice(extra),
            default=default,
            show_default=True,
            help="Estimation method: robust (physics-tested coasts, lumped C_air/c_r, power "
            "envelope, intervals; docs/accuracy.md; 'vahead' is its old name), thesis "
            "(Felixson 2014 exactly, docs/method.md) or slettengren (the Slettengren 2006 "
            "baseline: fixed limits, lumped C_air and driving force over mass)"
            + (", " + " / ".join(extra) if extra else "")
            + ".",
        )(func)

    return decorate


def chosen_method(method: str, detector_method: str | None) -> str:
    """``--method``, or what the deprecated ``--detector`` chose instead."""
    return detector_method if detector_method is not None else method


def jobs_option(help_text: str) -> Callable[[F], F]:
    """``--jobs/-j N``: worker processes (default: the cores)."""
    return click.option(
        "--jobs",
        "-j",
        type=click.IntRange(min=1),
        default=None,
        help=f"{help_text}  [default: the cores]",
    )


@dataclass(frozen=True, kw_only=True)
class JobArgs:
    """The shared options of a job command, bundled: ``--out`` and the job options."""

    out_dir: Path
    options: JobOptions


def job_options(
    *,
    default_out: str | None,
    vehicle_help: str,
    method_default: str = "robust",
    method_extra: Sequence[str] = (),
    detector_is_method: bool = False,
) -> Callable[[Callable[..., None]], Callable[..., None]]:
    """The options every job command shares, passed to the command as ``job`` (:class:`JobArgs`).

    ``--map``, ``--dbc``, ``--vehicle``, ``--method`` (and the deprecated ``--detector``),
    ``--recover``, ``--out`` (default ``default_out``; required when None), ``--svg``,
    ``--no-report``, ``--own-vehicle`` and ``--no-own-sensor``.
    """

    def decorate(func: Callable[..., None]) -> Callable[..., None]:
        @functools.wraps(func)
        def command(*args: Any, **params: Any) -> None:
            options = JobOptions(
                signal_map=params.pop("signal_map"),
                dbc=tuple(params.pop("dbc")),
                vehicle_file=params.pop("vehicle_file"),
                method=chosen_method(params.pop("method"), params.pop("detector_method")),
                recover=params.pop("recover"),
                progress=progress_enabled(),
                report=not params.pop("no_report"),
                svg=params.pop("svg"),
                own_sensor=not params.pop("no_own_sensor"),
                own_vehicle_file=params.pop("own_vehicle_file"),
            )
            job = JobArgs(out_dir=params.pop("out_dir"), options=options)
            func(*args, job=job, **params)

        wrapped: Callable[..., None] = command
        for option in reversed(
            (
                map_option,
                dbc_option,
                # ``--vehicle FILE``: a vehicle file (TOML, docs/validation.md).
                file_option("--vehicle", "vehicle_file", vehicle_help),
                method_option(
                    default=method_default,
                    extra=method_extra,
                    detector_is_method=detector_is_method,
                ),
                click.option(
                    "--recover", is_flag=True, help="Read the intact part of a truncated log."
                ),
                click.option(
                    "--out",
                    "out_dir",
                    type=NonEmptyPath(file_okay=False),
                    default=None if default_out is None else Path(default_out),
                    required=default_out is None,
                    show_default=default_out is not None,
                    help="Output folder (created if absent).",
                ),
                click.option("--svg", is_flag=True, help="Also write the figures as SVG."),
                click.option(
                    "--no-report", is_flag=True, help="Write results only: no figures or HTML."
                ),
                file_option(
                    "--own-vehicle",
                    "own_vehicle_file",
                    "The own truck's vehicle file (TOML, docs/validation.md: cd, front_area_m2, "
                    "cr_light, driveline_efficiency) for the own sensor (docs/own_sensor.md); "
                    "without it the own truck's wind estimate is not used.",
                ),
                click.option(
                    "--no-own-sensor",
                    is_flag=True,
                    help="Do not correct the targets' grade, wind and air density with the own "
                    "truck's CAN signals (docs/own_sensor.md); to compare.",
                ),
            )
        ):
            wrapped = option(wrapped)
        return wrapped

    return decorate
