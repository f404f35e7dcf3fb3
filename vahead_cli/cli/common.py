"""Options and printing shared by the command modules (click wiring only)."""

from __future__ import annotations

import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

import click

from vahead_cli.errors import InputFileError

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


def map_option(func: F) -> F:
    """``--map FILE``: the signal map (TOML)."""
    return click.option(
        "--map",
        "signal_map",
        type=click.Path(path_type=Path, dir_okay=False),
        default=None,
        help="Signal map (TOML) saying which topic/field or column is which signal. "
        "Default: the built-in map of the reference topics / canonical columns.",
    )(func)


def dbc_option(func: F) -> F:
    """``--dbc FILE`` (repeatable): CAN databases for CAN logs."""
    return click.option(
        "--dbc",
        "dbc",
        type=click.Path(path_type=Path, dir_okay=False),
        multiple=True,
        help="CAN database (DBC) for CAN logs (MDF 4, BLF, ASC, candump); repeatable, "
        "consulted in the order given, then vahead's J1939 DBC.",
    )(func)


def vehicle_option(help_text: str) -> Callable[[F], F]:
    """``--vehicle FILE``: a vehicle file (TOML, docs/validation.md); ``help_text`` says whose."""
    return click.option(
        "--vehicle",
        "vehicle_file",
        type=click.Path(path_type=Path, dir_okay=False),
        default=None,
        help=help_text,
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


def run_options(default_out: str) -> Callable[[F], F]:
    """``--recover``, ``--out DIR`` (default ``default_out``), ``--svg`` and ``--no-report``.

    The options every command that reads one drive and writes a run folder shares.
    """

    def decorate(func: F) -> F:
        for option in reversed(
            (
                click.option(
                    "--recover", is_flag=True, help="Read the intact part of a truncated log."
                ),
                click.option(
                    "--out",
                    "out_dir",
                    type=NonEmptyPath(file_okay=False),
                    default=Path(default_out),
                    show_default=True,
                    help="Output folder (created if absent).",
                ),
                click.option("--svg", is_flag=True, help="Also write the figures as SVG."),
                click.option(
                    "--no-report", is_flag=True, help="Write results only: no figures or HTML."
                ),
            )
        ):
            func = option(func)
        return func

    return decorate
