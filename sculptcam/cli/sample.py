"""`sculptcam sample`: the sampling stage."""

from __future__ import annotations

import click

from sculptcam.cli.options import (
    Progress,
    claim_output,
    echo_json,
    force_option,
    job_argument,
    json_option,
    output_option,
    quiet_option,
)


@click.command("sample")
@job_argument
@output_option
@json_option
@force_option
@quiet_option
def command(job_file, output, as_json, force, quiet):
    """Sample the job's surface on its grid with local frames → DIR/samples.npz.

    Reuses DIR/samples.npz when it is current (same surface, domain, normal
    policy and grid) unless --force, and then refreshes its timestamp (for make).
    With --json, prints point count, curvature
    ranges and the share of concave / convex / saddle / flat points.

    Example: sculptcam sample samples/chair_seat/job.yaml -o out/seat --json
    """
    from sculptcam.job import load_job
    from sculptcam.pipeline.artifacts import ARTIFACTS, output_dir, refresh
    from sculptcam.pipeline.sample import samples_for
    from sculptcam.sampling import summary

    job = load_job(job_file)
    progress = Progress(quiet)
    out = claim_output(output_dir(job, output))
    samples, reused = samples_for(job, out, force=force)
    path = out / ARTIFACTS["samples"]
    if reused:
        refresh(path)
    progress.stage(f"sample: {samples.m} points {'reused' if reused else 'written'}: {path}")
    if as_json:
        echo_json({**summary(samples), "file": str(path), "reused": reused})


COMMAND = command
