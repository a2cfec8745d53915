"""``viscoarm`` command-line entry point.

Every user mistake ends as one line ``viscoarm: error: <what>: expected <x>, got <y>`` on stderr
and exit code 2 (safety faults: 3); never a traceback. Subcommands live in their own modules and
are registered below.
"""
from __future__ import annotations

import importlib
import sys

import click

from .. import __version__
from ..errors import ViscoarmError

#: Every subcommand and the module of :mod:`viscoarm.cli` that defines it (``@cli.command``);
#: a module is imported when its command is used (or listed by ``--help``), so that one
#: command does not pay for the imports of all the others. Keep alphabetical.
COMMANDS = {"analyze": "analyze", "bench": "bench", "device-sim": "device",
            "identify": "identify", "montecarlo": "montecarlo",
            "reproduce": "reproduce", "run": "run", "simulate": "simulate", "train": "train",
            "viscoelasticity": "viscoelasticity"}


class LazyGroup(click.Group):
    """A click group whose subcommands are loaded on first use (click's documented pattern:
    ``list_commands`` and ``get_command`` overridden)."""

    def list_commands(self, ctx) -> list[str]:
        return sorted(set(COMMANDS) | set(self.commands))

    def get_command(self, ctx, cmd_name):
        if cmd_name not in self.commands and cmd_name in COMMANDS:
            importlib.import_module(f"{__package__}.{COMMANDS[cmd_name]}")
        return super().get_command(ctx, cmd_name)


@click.group(cls=LazyGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="viscoarm")
def cli() -> None:
    """viscoarm: human-like viscoelastic control of a two-link robot arm (MDPI 2022)."""


def _register() -> None:
    """Register every subcommand now (:mod:`.commands`), for tools that walk ``cli.commands``;
    :func:`main` does not need it (:class:`LazyGroup` loads the command it runs)."""
    from . import commands  # noqa: F401  (simulate, run, ... defined there)


def main(argv: list[str] | None = None) -> int:
    """Run the CLI; returns (and exits with) the exit code."""
    try:
        rv = cli.main(args=argv, prog_name="viscoarm", standalone_mode=False)
        code = rv if isinstance(rv, int) else 0
    except click.exceptions.Abort:
        click.echo("viscoarm: error: aborted", err=True)
        code = 130
    except click.exceptions.NoArgsIsHelpError as exc:   # `viscoarm` alone: help, one error line
        click.echo(exc.ctx.get_help() if exc.ctx is not None else "")
        click.echo("viscoarm: error: expected a command, got none (commands listed above)",
                   err=True)
        code = 2
    except click.ClickException as exc:   # usage errors: bad option, missing argument, ...
        click.echo(f"viscoarm: error: {exc.format_message()}", err=True)
        code = exc.exit_code if exc.exit_code else 2
    except ViscoarmError as exc:
        click.echo(f"viscoarm: error: {exc}", err=True)
        code = exc.exit_code
    except KeyboardInterrupt:
        click.echo("viscoarm: error: interrupted", err=True)
        code = 130
    if argv is None:
        # when the process ends, the interpreter's last collections need not walk the ~10^6
        # objects numba, scipy and the study left (measured 0.15-0.2 s of every command's
        # exit): frozen by an atexit handler, so that only a real exit freezes them (not a
        # caller that catches SystemExit); the other handlers and the reference-count
        # teardown still run
        import atexit
        import gc
        atexit.register(gc.freeze)
        sys.exit(code)
    return code
