"""The ``vahead`` command group.

Commands are loaded lazily from one module each (``vahead_cli.cli.<name>``, attribute
``command``) so ``vahead --help`` stays fast and a command's heavy imports (matplotlib, dask)
cost nothing to the others. Every :class:`~vahead_cli.errors.VaheadError` becomes one line on
stderr and exit status 2; ``--debug`` shows the traceback instead.
"""

from __future__ import annotations

import importlib
import importlib.util
import sys
from typing import Any

import click

from vahead_cli import __version__
from vahead_cli.apps.executor import one_line
from vahead_cli.errors import VaheadError

#: command name -> (module, one-line help)
COMMANDS: dict[str, tuple[str, str]] = {
    "analyze": ("vahead_cli.cli.analyze", "Estimate the vehicles ahead in a drive log."),
    "validate": ("vahead_cli.cli.validate", "Estimate the own vehicle and compare with CAN truth."),
    "simulate": ("vahead_cli.cli.simulate", "Simulate a drive with known truth and write a log."),
    "inspect": ("vahead_cli.cli.inspect", "Show a log's topics, rates and signal-map coverage."),
    "report": ("vahead_cli.cli.report", "Re-draw the figures, tables and HTML of a finished run."),
    "sensitivity": ("vahead_cli.cli.sensitivity", "Re-estimate with C_d, A, c_r at their limits."),
    "regress": ("vahead_cli.cli.regress", "Compare accuracy on stored logs with a baseline."),
    "batch": ("vahead_cli.cli.batch", "Analyze many logs into one fleet table."),
}


class LazyGroup(click.Group):
    """A group whose subcommands are imported on first use."""

    def list_commands(self, ctx: click.Context) -> list[str]:
        return sorted(name for name, (module, _) in COMMANDS.items() if _available(module))

    def get_command(self, ctx: click.Context, cmd_name: str) -> click.Command | None:
        entry = COMMANDS.get(cmd_name)
        if entry is None or not _available(entry[0]):
            return None
        command = importlib.import_module(entry[0]).command
        assert isinstance(command, click.Command)
        return command

    def format_commands(self, ctx: click.Context, formatter: click.HelpFormatter) -> None:
        rows = [(name, COMMANDS[name][1]) for name in self.list_commands(ctx)]
        if rows:
            with formatter.section("Commands"):
                formatter.write_dl(rows)


def _available(module: str) -> bool:
    return importlib.util.find_spec(module) is not None


@click.group(cls=LazyGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="vahead")
@click.option("--debug", is_flag=True, help="Show the full traceback on errors.")
@click.pass_context
def cli(ctx: click.Context, debug: bool) -> None:
    """vahead — how heavy and how strong is the truck ahead?

    Offline estimation of the mass, maximum engine power, lumped air drag and critical
    uphill grade of the vehicle ahead, from radar, camera, own speed and map grade
    (Felixson 2014).
    """
    ctx.ensure_object(dict)
    ctx.obj["debug"] = debug


def main(argv: list[str] | None = None) -> Any:
    """Console entry point: run the group, map VaheadError to one line and exit 2."""
    args = sys.argv[1:] if argv is None else argv
    debug = _debug_requested(args)
    try:
        return cli.main(args=args, prog_name="vahead", standalone_mode=False)
    except click.exceptions.Abort:
        click.echo("vahead: aborted", err=True)
        sys.exit(130)
    except click.exceptions.Exit as err:
        sys.exit(err.exit_code)
    except click.UsageError as err:
        # One line, as every other error: the command, the problem and where help is.
        command = err.ctx.command_path if err.ctx is not None else "vahead"
        message = one_line(err.format_message())
        click.echo(f"{command}: error: {message} (see '{command} --help')", err=True)
        sys.exit(2)
    except click.ClickException as err:
        click.echo(f"vahead: error: {one_line(err.format_message())}", err=True)
        sys.exit(2)
    except VaheadError as err:
        if debug:
            raise
        click.echo(f"vahead: error: {one_line(str(err))}", err=True)
        sys.exit(2)
    except KeyboardInterrupt:
        click.echo("vahead: interrupted", err=True)
        sys.exit(130)
    except BrokenPipeError:
        sys.exit(0)


def _debug_requested(args: list[str]) -> bool:
    """``--debug`` given to ``vahead`` itself, before the command (not a log or value named so)."""
    for arg in args:
        if arg == "--debug":
            return True
        if not arg.startswith("-"):
            return False
    return False


if __name__ == "__main__":
    # The console script exits with main()'s value; so does ``python -m vahead_cli.cli.main``
    # (regress returns its exit status 1 instead of raising).
    sys.exit(main())
