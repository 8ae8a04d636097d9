"""`sculptcam run`: every stage in one process, verified before the program is written."""

from __future__ import annotations

import click

from sculptcam.cli.options import (
    Progress,
    claim_output,
    echo_json,
    failure_fields,
    force_option,
    job_argument,
    json_option,
    output_option,
    quiet_option,
    workers_option,
)


@click.command("run")
@job_argument
@output_option
@click.option(
    "--strategy",
    type=click.Choice(["job", "amap", "isoplanar", "both"]),
    default="job",
    show_default=True,
    help="Which plan: the job's own, one of them, or both (Table-1 comparison).",
)
@click.option(
    "--keep-unsafe",
    is_flag=True,
    help="Write a program that fails verification as program.UNSAFE.ngc.",
)
@force_option
@workers_option
@json_option
@quiet_option
def command(job_file, output, strategy, keep_unsafe, force, workers, as_json, quiet):
    """Sample, A-map, paths, CL, post and verify the job; write the verified program.

    Writes samples.npz, amap.npz, paths.json, cl.apt, program.ngc, report.json,
    report.md and the pictures (remaining.png, paths.png, amap.png, smap.png,
    angles.png) into the output folder; a strategy other than the job's own
    gets its name in its files (program.isoplanar.ngc, …). Artifacts whose
    inputs did not change are reused (--force recomputes). If verification
    finds a gouge beyond 0.005 mm, a collision or an axis-limit violation, the
    program is not written and the exit code is 3 (the report says where).
    Progress on stderr: a line per stage, the A-map's points (a bar on a
    terminal, a line every tenth in a log), the planner's and the
    verification's steps. --json prints one object per strategy verified, with
    exit_code, reason and error added when the run fails.

    Example: sculptcam run samples/chair_seat/job.yaml -o out/seat --strategy both
    """
    from sculptcam.errors import UnsafeError
    from sculptcam.job import load_job
    from sculptcam.pipeline.artifacts import output_dir
    from sculptcam.pipeline.run import run_job

    progress = Progress(quiet)
    job = load_job(job_file)
    output = claim_output(output_dir(job, output))
    if strategy == "job":
        chosen = [job.strategy]
    elif strategy == "both":
        chosen = [job.strategy] + [s for s in ("amap", "isoplanar") if s != job.strategy]
    else:
        chosen = [strategy]
    try:
        results = run_job(
            job,
            output,
            strategies=chosen,
            force=force,
            workers=workers,
            keep_unsafe=keep_unsafe,
            progress=progress.stage,
            detail=progress,
        )
    except UnsafeError as exc:
        if as_json:  # what was verified, and why the run fails
            echo_json({**_summary(getattr(exc, "results", [])), **failure_fields(exc)})
        raise
    if as_json:
        echo_json(_summary(results))


def _summary(results) -> dict:
    """{strategy: its files, verdict and headline figures} of the run's results."""
    keys = (
        "max_scallop_mm",
        "p99_scallop_mm",
        "max_gouge_mm",
        "collisions",
        "axis_limit_violations",
        "machining_time_min",
        "stage_times_s",
    )
    return {
        r.strategy: {
            "files": sorted(r.files),
            "safe": r.safe,
            **{k: r.report.get(k) for k in keys},
        }
        for r in results
    }


COMMAND = command
