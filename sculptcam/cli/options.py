"""Reusable click options and helpers shared by the commands (rasterio's rio style)."""

from __future__ import annotations

import json
import time

import click

job_argument = click.argument(
    "job_file", metavar="JOB", type=click.Path(dir_okay=False, path_type=str)
)
output_option = click.option(
    "-o",
    "--output",
    "output",
    type=click.Path(file_okay=False, path_type=str),
    default=None,
    help="Output folder (default: the job's `output`).",
)
json_option = click.option("--json", "as_json", is_flag=True, help="Print a JSON summary.")
quiet_option = click.option("-q", "--quiet", is_flag=True, help="No progress on stderr.")
force_option = click.option("--force", is_flag=True, help="Recompute even when current.")
workers_option = click.option(
    "--workers",
    type=click.IntRange(1, 4096),
    default=None,
    help="Processes to compute with (default: every core; the results do not depend on it).",
)


def claim_output(folder, *files):
    """Check ``folder`` and ``files`` can be written and lock the folder for this command
    (`pipeline.artifacts.claim_output`; released when the command ends). Returns the
    folder."""
    from sculptcam.pipeline.artifacts import claim_output as claim

    lock = claim(folder, files)
    click.get_current_context().call_on_close(lock.release)
    return lock.folder


#: whether this command has printed its JSON object (`echo_json`); the shell
#: (`sculptcam.cli.main`) prints the failure object itself only when it has not
_JSON = {"printed": False}


def echo_json(data) -> None:
    """Print ``data`` as indented JSON on stdout (machine-readable, sorted keys).

    A command prints one object; when it fails after printing (``verify`` on an
    unsafe program), it merges the failure into that object (`failure_fields`) so
    stdout still holds one.
    """
    click.echo(json.dumps(data, indent=2, sort_keys=True))
    _JSON["printed"] = True


#: the exit reason of each exit code in a ``--json`` failure object
EXIT_REASONS = {
    0: "ok",
    1: "error",
    2: "bad input",
    3: "unsafe",
    130: "interrupted",
    143: "terminated",
}


def failure_fields(exc, code: int | None = None) -> dict:
    """The fields a ``--json`` object carries when the command fails with ``exc``:
    ``exit_code``, ``reason`` (`EXIT_REASONS`), ``error`` (the one line on stderr) and,
    for bad input, the ``file`` and ``field`` it names."""
    code = getattr(exc, "exit_code", 1) if code is None else code
    fields = {
        "exit_code": code,
        "reason": EXIT_REASONS.get(code, "error"),
        "error": " ".join(str(exc).split()),
    }
    for name in ("file", "field"):
        value = getattr(exc, name, None)
        if isinstance(value, str):
            fields[name] = value
    return fields


def plan_paths(job, output, strategy, force, workers, progress, **extra):
    """`pipeline.paths.paths_for` with a command's progress (the planner's steps) and
    the reused file's timestamp refreshed (for make); ``extra`` goes to paths_for.

    Returns (paths, reused, path)."""
    from sculptcam.pipeline.artifacts import refresh
    from sculptcam.pipeline.paths import paths_for

    steps = progress.steps(f"paths {strategy or job.strategy}")
    tp, reused, path = paths_for(
        job, output, strategy=strategy, force=force, progress=steps, workers=workers, **extra
    )
    if reused:
        refresh(path)
    return tp, reused, path


class Progress:
    """Progress of the long stages on stderr; nothing at all when ``quiet``.

    ``stage`` writes one line (a stage's result, or a step of it); ``bar`` returns a
    ``(done, total)`` callback for a stage that counts its work (points, poses).
    On a terminal the count is a `click.progressbar` (percentage, count, rate,
    ETA) redrawn in place; in a log (stderr not a terminal) it is one line when
    the stage starts and one each time it passes another tenth of its work, so a
    stage writes at most eleven lines however long it runs. Results never depend
    on it: it only writes to stderr.

    Parameters
    ----------
    quiet : bool, write nothing
    stream : text stream, default stderr
    tty : bool or None, draw bars (default: whether ``stream`` is a terminal)
    """

    def __init__(self, quiet: bool, *, stream=None, tty: bool | None = None):
        self.quiet = quiet
        self.stream = stream if stream is not None else click.get_text_stream("stderr")
        self.tty = _isatty(self.stream) if tty is None else tty
        self._open = None  # the terminal bar being drawn, if any
        ctx = click.get_current_context(silent=True)
        if ctx is not None:  # a command that fails mid-bar still ends its line
            ctx.call_on_close(self.close)

    def stage(self, text: str) -> None:
        """One line on stderr (ends a bar being drawn first)."""
        if self.quiet:
            return
        self.close()
        click.echo(text, file=self.stream)

    def steps(self, label: str):
        """A ``callable(str)`` for a stage that reports its steps in words: each step
        one line, ``LABEL: step (seconds since this call)``."""
        start = time.monotonic()

        def say(text: str) -> None:
            self.stage(f"{label}: {text} ({time.monotonic() - start:.1f} s)")

        return say

    def bar(self, label: str, unit: str = "points"):
        """A ``callable(done, total)`` showing ``done`` of ``total`` ``unit``."""
        return _Meter(self, label, unit)

    def close(self) -> None:
        """End the terminal bar being drawn (its line), if any."""
        bar, self._open = self._open, None
        if bar is not None:
            bar.render_finish()


class _Meter:
    """One counted stage of a `Progress` (its ``bar``)."""

    def __init__(self, owner: Progress, label: str, unit: str):
        self.owner, self.label, self.unit = owner, label, unit
        self.start = time.monotonic()
        self.bar = None  # the click bar (terminal)
        self.tenths = -1  # the last tenth written (log)

    def rate(self, done: int) -> float:
        seconds = time.monotonic() - self.start
        return done / seconds if seconds > 0 else 0.0

    def __call__(self, done: int, total: int) -> None:
        owner = self.owner
        if owner.quiet or total <= 0:
            return
        done = max(0, min(int(done), int(total)))
        if owner.tty:
            self._draw(done, int(total))
        else:
            self._log(done, int(total))

    def _draw(self, done: int, total: int) -> None:
        owner = self.owner
        if self.bar is None or owner._open is not self.bar:
            owner.close()
            self.bar = click.progressbar(
                length=total,
                label=self.label,
                file=owner.stream,
                show_percent=True,
                show_pos=True,
                show_eta=True,
                item_show_func=lambda text: text,
            )
            owner._open = self.bar
            self.bar.render_progress()
        text = f"{self.rate(done):.1f} {self.unit}/s"
        self.bar.update(done - self.bar.pos, text)
        if done >= total:
            owner.close()

    def _log(self, done: int, total: int) -> None:
        tenths = 10 * done // total
        if tenths <= self.tenths:
            return
        self.tenths = tenths
        rate = self.rate(done)
        line = f"{self.label}: {100 * done // total:3d}% ({done}/{total} {self.unit}"
        if done:
            line += f", {rate:.1f} {self.unit}/s"
            if done < total:
                line += f", ETA {_clock((total - done) / rate if rate > 0 else 0.0)}"
        click.echo(line + ")", file=self.owner.stream)


def _clock(seconds: float) -> str:
    """``h:mm:ss`` of a duration."""
    s = int(round(seconds))
    return f"{s // 3600}:{s // 60 % 60:02d}:{s % 60:02d}"


def _isatty(stream) -> bool:
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):  # no such method, or a closed stream
        return False
