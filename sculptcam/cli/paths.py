"""`sculptcam paths`: the tool-path stage (A-map/S-map method or iso-planar baseline)."""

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
    plan_paths,
    quiet_option,
    workers_option,
)


@click.command("paths")
@job_argument
@output_option
@click.option(
    "--strategy",
    type=click.Choice(["amap", "isoplanar"]),
    default=None,
    help="Override the job's strategy (writes DIR/paths.<strategy>.json when it differs).",
)
@click.option(
    "--plot",
    "plot",
    type=click.Path(dir_okay=False, path_type=str),
    default=None,
    help="Draw the passes over the surface (top and 3-D views, initial path in black, "
    "the tool axis every k points) to this PNG, as `run` draws paths.png.",
)
@workers_option
@json_option
@force_option
@quiet_option
def command(job_file, output, strategy, plot, workers, as_json, force, quiet):
    """Five-axis finishing tool paths → DIR/paths.json.

    amap (the paper's §5): an initial path along the minimum-PCR directions
    from the best boundary start, then adjacent passes at the largest step-over
    whose scallop stays below h, corrected for smoothness (RH/LH, Eq. 2) and
    relocated so every step is the longest the profile tolerance τ allows.
    isoplanar: parallel vertical planes along the direction of least average
    PCR, spaced per pass for h. Reuses the file when current unless --force
    (and refreshes its timestamp, for make); the planner's steps and, when it
    has to be computed, the A-map's progress go to stderr; --json prints the
    metrics (passes, CC points, lengths, PCR, axis steps).
    A sampling grid too coarse for the surface's curvature is named on stderr
    with the spacing it needs (docs/toolpaths.md, "Sampling"); the exit code
    does not change.

    Example: sculptcam paths samples/chair_seat/job.yaml -o out/seat --plot paths.png --json
    """
    from sculptcam.job import load_job
    from sculptcam.pipeline.artifacts import output_dir
    from sculptcam.pipeline.sample import samples_for

    job = load_job(job_file)
    progress = Progress(quiet)
    output = claim_output(output_dir(job, output), plot)
    samples = samples_for(job, output)[0]
    warn_sampling(job, samples)
    tp, reused, path = plan_paths(job, output, strategy, force, workers, progress,
                                  amap_progress=progress.bar("amap", "points"))  # fmt: skip
    m = tp.metrics()
    progress.stage(
        f"paths: {m['passes']} passes, {m['cc_points']} CC points "
        f"{'reused' if reused else 'written'}: {path}"
    )
    if plot:
        from sculptcam.pipeline.pictures import draw_paths

        draw_paths(job, plot, tp, samples)
        progress.stage(f"paths: plot written: {plot}")
    if as_json:
        echo_json({"file": str(path), "reused": reused, "strategy": tp.strategy, "metrics": m})


def warn_sampling(job, samples) -> None:
    """One ``sculptcam: JOB: sampling: …`` line on stderr when the job's sampling grid is
    coarser than the surface's curvature or the A-map's holder clearance allows
    (`toolpath.spacing.sampling_check`, for the verification's gouge limit less
    ``tolerances.inward``, and ``amap.holder_clearance`` when the job has obstacles);
    the exit code does not change."""
    import math

    from sculptcam.toolpath.spacing import chord_budget, sampling_check
    from sculptcam.verify.judge import GOUGE_TOL

    clearance = job.amap.holder_clearance if job.obstacles else math.inf
    check = sampling_check(samples, chord_budget(GOUGE_TOL, job.tolerances.inward), clearance)
    if check.coarse:
        click.echo(f"sculptcam: {job.path}: {check.message()}", err=True)


COMMAND = command
