"""Reusable click options and helpers shared by the commands (rasterio's rio style)."""

from __future__ import annotations

import json
import sys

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


def echo_json(data) -> None:
    """Print ``data`` as indented JSON on stdout (machine-readable, sorted keys)."""
    click.echo(json.dumps(data, indent=2, sort_keys=True))


class Progress:
    """One-line progress on stderr; silent when quiet or when stderr is not wanted."""

    def __init__(self, quiet: bool):
        self.quiet = quiet

    def stage(self, text: str) -> None:
        if not self.quiet:
            click.echo(text, err=True)

    def bar(self, label: str):
        """Return a callback ``(done, total)`` drawing a bar on stderr."""
        quiet = self.quiet

        def update(done: int, total: int) -> None:
            if quiet or total <= 0:
                return
            width = 30
            filled = int(width * done / total)
            sys.stderr.write(f"\r{label} [{'#' * filled}{'.' * (width - filled)}] {done}/{total}")
            if done >= total:
                sys.stderr.write("\n")
            sys.stderr.flush()

        return update
