"""The `sculptcam` command line: a thin shell over the library.

Only this package imports click. Each command lives in its own module and is
registered on the group here. Errors: a `SculptcamError` prints one line on
stderr and exits with its code (2 bad input, 3 unsafe to machine); a usage
error prints one line and exits 2. SIGTERM is handled like Ctrl-C (`Terminated`):
the command unwinds, its workers are stopped and its output folder let go. A
traceback is a bug.
"""

from __future__ import annotations

import errno
import logging
import signal
import sys

import click
from click.utils import PacifyFlushWrapper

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


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised in the main thread like Ctrl-C: every ``finally`` runs (workers
    stopped, staging folders removed, the output folder's lock let go)."""


def _on_sigterm(signum, frame):
    signal.signal(signal.SIGTERM, signal.SIG_DFL)  # a second SIGTERM ends it at once
    raise Terminated()


class _StderrLog(logging.Handler):
    """Warnings of the library (logger ``sculptcam``: a stale artifact recomputed) as
    ``sculptcam: message`` lines on the current stderr."""

    def emit(self, record):
        click.echo(f"sculptcam: {' '.join(record.getMessage().split())}", err=True)


def _attach_log() -> None:
    logger = logging.getLogger("sculptcam")
    if not any(isinstance(h, _StderrLog) for h in logger.handlers):
        logger.addHandler(_StderrLog(logging.WARNING))
        logger.propagate = False


def main(argv: list[str] | None = None) -> int:
    """Console entry point; returns (and exits with) the process exit code.

    Exit codes: 0 done; 1 a library error (`ArgumentError`) or Ctrl-D; 2 bad input
    (`InputError`, a usage error, a file that cannot be read or written); 3 unsafe
    to machine (`UnsafeError`); 130 Ctrl-C; 143 SIGTERM. Every failure is one line
    on stderr.
    """
    _register()
    _attach_log()
    args = sys.argv[1:] if argv is None else list(argv)
    try:
        previous = signal.signal(signal.SIGTERM, _on_sigterm)
    except ValueError:  # not the main thread: no handler to install
        previous = None
    try:
        return _run(args)
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


def _run(args: list[str]) -> int:
    """Run the command line ``args``; every failure is one line on stderr, and with
    ``--json`` also one JSON object on stdout (`_fail`) unless the command printed
    its own."""
    from sculptcam.cli.options import _JSON

    _JSON["printed"] = False
    wants_json = "--json" in (args[: args.index("--")] if "--" in args else args)

    def fail(code: int, line: str, exc=None) -> int:
        click.echo(line, err=True)
        if wants_json and not _JSON["printed"]:
            _fail_json(code, line, exc)
        return code

    try:
        with cli.make_context("sculptcam", args) as ctx:
            rv = cli.invoke(ctx)
    except click.exceptions.Exit as exc:
        return exc.exit_code
    except click.exceptions.Abort:
        return fail(1, "sculptcam: aborted")
    except click.UsageError as exc:
        where = exc.ctx.command_path if exc.ctx is not None else "sculptcam"
        return fail(2, f"{where}: {' '.join(exc.format_message().split())} (see --help)")
    except click.ClickException as exc:
        return fail(exc.exit_code, f"sculptcam: {exc.format_message()}")
    except SculptcamError as exc:
        return fail(exc.exit_code, f"sculptcam: {' '.join(str(exc).split())}", exc)
    except Terminated:
        return fail(143, "sculptcam: terminated (SIGTERM)")
    except KeyboardInterrupt:
        return fail(130, "sculptcam: interrupted")
    except OSError as exc:
        if exc.errno == errno.EPIPE:  # the reader of stdout went away: nothing to say
            sys.stdout = PacifyFlushWrapper(sys.stdout)
            sys.stderr = PacifyFlushWrapper(sys.stderr)
            return 1
        where = f"{exc.filename}: " if exc.filename else ""
        return fail(2, f"sculptcam: {where}{exc.strerror or exc}")
    return rv if isinstance(rv, int) else 0


def _fail_json(code: int, line: str, exc=None) -> None:
    """The failure object of a ``--json`` command: exit code, reason, the stderr line
    (without its ``sculptcam:`` prefix) and, for bad input, file and field."""
    from sculptcam.cli.options import echo_json, failure_fields

    message = line.removeprefix("sculptcam: ")
    fields = failure_fields(exc if exc is not None else message, code)
    fields["error"] = " ".join(message.split())
    try:
        echo_json(fields)
    except OSError:  # stdout is gone as well: the stderr line stands alone
        pass


if __name__ == "__main__":
    sys.exit(main())
