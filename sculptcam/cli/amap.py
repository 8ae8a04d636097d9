"""`sculptcam amap`: accessibility maps at every sample point, or at one point."""

from __future__ import annotations

import time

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


@click.command("amap")
@job_argument
@output_option
@click.option("--at", "at", default=None, metavar="U,V", help="One point, normalised (0–1).")
@click.option(
    "--plot",
    "plot",
    type=click.Path(dir_okay=False, path_type=str),
    default=None,
    help="Draw to this PNG: with --at the A-map in the (θ, λ) plane, without it the "
    "tilt map of the whole surface.",
)
@workers_option
@json_option
@force_option
@quiet_option
def command(job_file, output, at, plot, workers, as_json, force, quiet):
    """Cutter accessibility maps (A-maps) over (θ, λ) → DIR/amap.npz.

    For each sample point, θ bin and tilt λ: is the posture free of machine
    limits (ML), local gouging (LG), rear gouging (RG) and global collision
    (GC)? Writes the feasibility mask, λ_min / λ_max per bin and the bounding
    constraints; reuses DIR/amap.npz (and samples.npz) when current unless
    --force, and then refreshes its timestamp (for make). Progress on stderr:
    a bar on a terminal, a line every tenth of the points in a log. Points
    with an empty A-map are reported (the map is still written; later stages
    refuse to cut them).

    With --plot PNG (no --at): draws the whole surface's tilt map, the
    smallest free tilt λ_min at every sample with the inaccessible and narrow
    samples, what bounds λ_min, and the obstacles' shadow outlined.

    With --at U,V: computes and prints the A-map at one point (JSON with
    --json), and with --plot draws it.

    Example: sculptcam amap samples/chair_seat/job.yaml -o out/seat --plot amap.png
    """
    from sculptcam.amap.plots import plot_point
    from sculptcam.amap.regions import describe_region, inaccessible_report
    from sculptcam.job import load_job
    from sculptcam.pipeline.amap import amap_at, amap_for, parse_at
    from sculptcam.pipeline.artifacts import ARTIFACTS, output_dir, refresh
    from sculptcam.pipeline.sample import samples_for

    job = load_job(job_file)
    progress = Progress(quiet)
    out = claim_output(output_dir(job, output), plot)
    if at:
        u, v = parse_at(at)
        info, detail = amap_at(job, u, v, out)
        if plot:
            plot_point(info, detail, plot)
            progress.stage(f"amap: plot written: {plot}")
        if as_json:
            echo_json(info)
        elif not plot:
            free = sum(sum(row) for row in info["feasible"])
            click.echo(f"amap at u={u:g} v={v:g}: {free} feasible postures")
        return 0
    start = time.perf_counter()
    bar = progress.bar("amap", "points")
    amap, reused = amap_for(job, out, force=force, progress=bar, workers=workers)
    seconds = time.perf_counter() - start
    samples, _ = samples_for(job, out)
    report = inaccessible_report(amap, samples)
    path = out / ARTIFACTS["amap"]
    if reused:
        refresh(path)
    progress.stage(f"amap: {amap.m} points {'reused' if reused else 'written'}: {path}")
    picture = None
    if plot:
        from sculptcam.pipeline.pictures import draw_tilt_map

        picture = draw_tilt_map(job, plot, samples, amap)
        progress.stage(f"amap: tilt map written: {plot}")
    if report["count"]:
        progress.stage(f"amap: {report['count']} inaccessible points (empty A-map):")
        for region in report["regions"][:10]:
            progress.stage(f"  {describe_region(region)}")
    if as_json:
        echo_json(
            {
                "file": str(path),
                "reused": reused,
                "points": amap.m,
                "theta_bins": int(amap.theta_deg.size),
                "lambda_count": int(amap.lambda_deg.size),
                "seconds": round(seconds, 3),
                "inaccessible": report,
                "key": amap.meta.get("key", ""),
                **({"plot": {"file": str(plot), **picture}} if plot else {}),
            }
        )
    return 0


COMMAND = command
