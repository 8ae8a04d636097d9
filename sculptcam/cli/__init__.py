"""The `sculptcam` command line: a thin shell over the library.

Only this package imports click. Each command lives in its own module and is
registered on the group here. Errors: a `SculptcamError` prints one line on
stderr and exits with its code (2 bad input, 3 unsafe to machine); a usage
error prints one line and exits 2. A traceback is a bug.
"""

from __future__ import annotations

import sys

import click

from sculptcam import __version__
from sculptcam.errors import SculptcamError


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="sculptcam")
def cli():
    """Five-axis finishing of sculptured NURBS surfaces.

    A job file (YAML) names the part surface, cutter, tolerances, obstacles and
    machine. Stages run one at a time (sample, amap, paths, post, verify) or all
    at once (run); each writes its artifact into the output folder.

    Example: sculptcam sample samples/chair_seat/job.yaml --json
    """


def _register() -> None:
    """Add every command module's `COMMAND` (one module per command, no shared edits)."""
    import importlib
    import pkgutil

    import sculptcam.cli as package

    for info in sorted(pkgutil.iter_modules(package.__path__), key=lambda m: m.name):
        module = importlib.import_module(f"sculptcam.cli.{info.name}")
        command = getattr(module, "COMMAND", None)
        if command is not None and command.name not in cli.commands:
            cli.add_command(command)


def main(argv: list[str] | None = None) -> int:
    """Console entry point; returns (and exits with) the process exit code."""
    _register()
    try:
        rv = cli.main(args=argv, prog_name="sculptcam", standalone_mode=False)
    except click.exceptions.Exit as exc:
        return exc.exit_code
    except click.exceptions.Abort:
        click.echo("sculptcam: aborted", err=True)
        return 1
    except click.UsageError as exc:
        where = exc.ctx.command_path if exc.ctx is not None else "sculptcam"
        click.echo(f"{where}: {exc.format_message()} (see --help)", err=True)
        return 2
    except click.ClickException as exc:
        click.echo(f"sculptcam: {exc.format_message()}", err=True)
        return exc.exit_code
    except SculptcamError as exc:
        click.echo(f"sculptcam: {exc}", err=True)
        return exc.exit_code
    return rv if isinstance(rv, int) else 0


if __name__ == "__main__":
    sys.exit(main())
