"""`sculptcam compare`: the paper's Table 1 — A-map method against iso-planar."""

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
    workers_option,
)

ROWS = (
    ("passes", "passes", "{:.0f}"),
    ("cc_points", "CC points", "{:.0f}"),
    ("path_length_mm", "path length (mm)", "{:.1f}"),
    ("link_length_mm", "link length (mm)", "{:.1f}"),
    ("avg_pcr_per_mm", "average PCR (1/mm)", "{:.4f}"),
    ("max_pcr_per_mm", "max PCR (1/mm)", "{:.4f}"),
    ("max_axis_step_deg", "max axis step (deg)", "{:.2f}"),
)


@click.command("compare")
@job_argument
@output_option
@workers_option
@json_option
@force_option
@quiet_option
def command(job_file, output, workers, as_json, force, quiet):
    """Plan both strategies on the same A-map and print the Table-1 analogue.

    Rows: passes, CC points, path length, link length, average and maximum PCR,
    largest tool-axis step; columns: amap, isoplanar and their ratio
    (amap / isoplanar). Below the table (text only): each plan's normal-turn
    floor (`metrics.normal_turn_floor`, the mean min(|κ_max|, |κ_min|) over its
    cutting moves: no path over that ground turns the surface normal more
    slowly) and the A-map plan's floor over the iso-planar average PCR, the
    best PCR ratio any plan over that ground could reach where the lean is
    small; and the surface's length floor (`metrics.strip_length_floor`: the
    area over the widest strip the postures allow at each point). The plans
    are the paths stage's files (DIR/paths.json for the job's strategy,
    DIR/paths.<other>.json for the other), reused when current unless --force.
    --json prints {"amap": M, "isoplanar": M, "ratio": R}.

    Example: sculptcam compare samples/chair_seat/job.yaml --json
    """
    from sculptcam.job import load_job
    from sculptcam.pipeline.artifacts import output_dir
    from sculptcam.pipeline.paths import job_context, paths_for
    from sculptcam.pipeline.sample import job_surface
    from sculptcam.toolpath.metrics import KEYS, normal_turn_floor, ratios, strip_length_floor

    job = load_job(job_file)
    output = claim_output(output_dir(job, output))
    surface = job_surface(job)
    progress = Progress(quiet)
    context = None
    result = {}
    floors = {}
    for strategy in ("amap", "isoplanar"):
        from sculptcam.pipeline.artifacts import is_current, output_dir
        from sculptcam.pipeline.paths import artifact

        name, key = artifact(job, strategy)
        if context is None and (force or not is_current(output_dir(job, output) / name, key)):
            context = job_context(job, output, workers=workers)
        tp, reused, path = paths_for(
            job,
            output,
            strategy=strategy,
            force=force,
            progress=progress.stage,
            context=context,
            workers=workers,
        )
        progress.stage(f"compare: {strategy} {'reused' if reused else 'written'}: {path}")
        result[strategy] = {k: tp.metrics()[k] for k in KEYS}
        if not as_json:
            floors[strategy] = normal_turn_floor(surface, tp.uv, tp.cc, tp.offsets)
    result["ratio"] = ratios(result["amap"], result["isoplanar"])
    if as_json:
        echo_json(result)
        return
    click.echo(f"{'':22s}{'amap':>12s}{'isoplanar':>12s}{'ratio':>9s}")
    for key, label, fmt in ROWS:
        r = result["ratio"][key]
        click.echo(
            f"{label:22s}{fmt.format(result['amap'][key]):>12s}"
            f"{fmt.format(result['isoplanar'][key]):>12s}"
            f"{('-' if r is None else f'{r:.3f}'):>9s}"
        )
    r = floors["amap"] / floors["isoplanar"] if floors["isoplanar"] > 0 else None
    click.echo(
        f"{'PCR floor (1/mm)':22s}{floors['amap']:>12.4f}{floors['isoplanar']:>12.4f}"
        f"{('-' if r is None else f'{r:.3f}'):>9s}"
    )
    iso = result["isoplanar"]["avg_pcr_per_mm"]
    if iso > 0:
        click.echo(
            "PCR floor: no path over a plan's ground turns the surface normal more slowly; "
            f"amap floor / isoplanar average PCR = {floors['amap'] / iso:.3f}"
        )
    if context is None:
        context = job_context(job, output, workers=workers)
    floor = strip_length_floor(context, job.tolerances.scallop)
    length = result["isoplanar"]["path_length_mm"]
    click.echo(
        f"length floor: no plan with these postures leaves at most h in less than {floor:.1f} mm"
        + (f" ({floor / length:.3f} of the isoplanar path)" if length > 0 else "")
    )


COMMAND = command
