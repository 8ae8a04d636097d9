"""`sculptcam smap`: the smoothness map (PCR along every direction) at one point."""

from __future__ import annotations

import click

from sculptcam.cli.options import (
    Progress,
    claim_output,
    echo_json,
    job_argument,
    json_option,
    output_option,
    quiet_option,
    workers_option,
)


@click.command("smap")
@job_argument
@output_option
@click.option("--at", "at", default=None, metavar="U,V", help="The point, normalised (0–1).")
@click.option(
    "--plot",
    "plot",
    type=click.Path(dir_okay=False, path_type=str),
    default=None,
    help="Draw to this PNG: with --at the polar S-map (as the paper's Fig. 2 / 8c), "
    "without it the best cutting direction over the whole surface.",
)
@workers_option
@json_option
@quiet_option
def command(job_file, output, at, plot, workers, as_json, quiet):
    """The S-map at a surface point: PCR (1/mm) along every cutting direction β.

    U,V are normalised over the surface's knot domain (like surface.domain).
    The posture along each direction follows the A-map rule of the paper's
    §4.1 (θ nearest the direction, smallest allowed λ, interpolated between
    the nearest sample points); PCR(β) interpolates the PCRs to the sample
    points within d₀ = min(1/max|κ|, 2R) (§4.2). Uses (or computes) the
    job's samples and A-maps. --json prints β (1° steps), PCR(β) and the best
    and worst directions.

    Without --at, --plot PNG draws the S-map field of the whole surface: at a
    thinned grid of samples a stroke along the direction of least PCR,
    coloured by that PCR (--json prints the picture's numbers).

    Example: sculptcam smap samples/chair_seat/job.yaml --at 0.2,0.8 --json --plot smap.png
    (or --plot smap.png alone: the whole surface)
    """
    import numpy as np

    from sculptcam.errors import InputError
    from sculptcam.job import load_job
    from sculptcam.pipeline.amap import parse_at
    from sculptcam.pipeline.artifacts import output_dir
    from sculptcam.pipeline.paths import job_context
    from sculptcam.pipeline.sample import job_surface
    from sculptcam.toolpath.smap import smap_at

    job = load_job(job_file)
    if at is None and not plot:
        raise InputError(
            "give --at U,V (one point) or --plot PNG (the whole surface)", field="--at"
        )
    s, t = parse_at(at) if at is not None else (None, None)
    output = claim_output(output_dir(job, output), plot)
    progress = Progress(quiet)
    ctx = job_context(job, output, workers=workers, progress=progress.bar("amap", "points"))
    if at is None:
        from sculptcam.pipeline.pictures import draw_smap_field

        facts = draw_smap_field(job, plot, ctx.field.samples, None, ctx.field)
        progress.stage(f"smap: S-map field written: {plot}")
        if as_json:
            echo_json({"plot": {"file": str(plot), **facts}})
        return
    surface = job_surface(job)
    u, v = surface.from_normalized(s, t)
    g = ctx.patch.local(np.array([[float(u), float(v)]]))
    sm = smap_at(ctx.field, g["S"][0], g["n"][0], job.cutter.radius)
    beta = np.arange(360.0)
    pcr = sm.along(np.radians(beta))
    (bb, bp), (wb, wp) = sm.best(), sm.worst()
    result = {
        "beta_deg": [float(b) for b in beta],
        "pcr_per_mm": [round(float(p), 9) for p in pcr],
        "best_beta_deg": round(float(np.degrees(bb)), 6),
        "best_pcr_per_mm": round(float(bp), 9),
        "worst_beta_deg": round(float(np.degrees(wb)), 6),
        "worst_pcr_per_mm": round(float(wp), 9),
    }
    if plot:
        from sculptcam.toolpath.plots import plot_smap

        x, y, z = (float(c) for c in g["S"][0])
        plot_smap(
            plot,
            sm,
            title=f"{job.name}: S-map at u, v = {s:g}, {t:g} (normalised 0–1),\n"
            f"point X {x:.2f}, Y {y:.2f}, Z {z:.2f} mm",
        )
        progress.stage(f"smap: plot written: {plot}")
    if as_json:
        echo_json(result)
    else:
        click.echo(
            f"best β {result['best_beta_deg']:.1f}° PCR {result['best_pcr_per_mm']:.5f} 1/mm; "
            f"worst β {result['worst_beta_deg']:.1f}° PCR {result['worst_pcr_per_mm']:.5f} 1/mm"
        )


COMMAND = command
