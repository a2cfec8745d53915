"""``viscoarm`` command-line entry point.

Every user mistake ends as one line ``viscoarm: error: <what>: expected <x>, got <y>`` on stderr
and exit code 2 (safety faults: 3); never a traceback. Subcommands live in their own modules and
are registered below.
"""
from __future__ import annotations

import sys

import click

from .. import __version__
from ..errors import ViscoarmError


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="viscoarm")
def cli() -> None:
    """viscoarm: human-like viscoelastic control of a two-link robot arm (MDPI 2022)."""


def _register() -> None:
    # one line per subcommand module; keep alphabetical
    from . import commands  # noqa: F401  (simulate, run, ... defined there)


def main(argv: list[str] | None = None) -> int:
    """Run the CLI; returns (and exits with) the exit code."""
    _register()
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
        sys.exit(code)
    return code
