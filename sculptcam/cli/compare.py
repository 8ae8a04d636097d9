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
    plan_paths,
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

#: rows of the posted programs (the post summary's motion figures, `motion_rows`)
MOTION_ROWS = (
    ("time_min", "machining time (min)", "{:.2f}"),
    ("cutting_min", "  cutting (min)", "{:.2f}"),
    ("links_min", "  links (min)", "{:.2f}"),
    ("reorientation_min", "  reorientation (min)", "{:.2f}"),
    ("link_travel_mm", "link travel (mm)", "{:.0f}"),
    ("a_travel_deg", "A travel (deg)", "{:.0f}"),
    ("c_travel_deg", "C travel (deg)", "{:.0f}"),
    ("a_rate_max_deg_s", "A rate max (deg/s)", "{:.1f}"),
    ("a_rate_p99_deg_s", "A rate p99 (deg/s)", "{:.1f}"),
    ("c_rate_max_deg_s", "C rate max (deg/s)", "{:.1f}"),
    ("c_rate_p99_deg_s", "C rate p99 (deg/s)", "{:.1f}"),
    ("rotary_limited_min", "rotary-limited (min)", "{:.2f}"),
)


#: the paper's Table 1 (A-map method / iso-planar), a reference column: 57 against 62
#: passes, 1 524 against 3 106 CC points, 3 528 against 6 416 mm, 0.0108 against
#: 0.0459 1/mm
PAPER_RATIOS = {
    "passes": 57 / 62,
    "cc_points": 1524 / 3106,
    "path_length_mm": 3528 / 6416,
    "avg_pcr_per_mm": 0.0108 / 0.0459,
}


def motion_rows(summary: dict) -> dict:
    """`MOTION_ROWS`' values from a post summary (`postproc.plan.plan_motion`)."""
    cycle, travel = summary["cycle_min"], summary["rotary_travel_deg"]
    rate = summary.get("rotary_rate_deg_s", {})
    out = {
        "time_min": summary["time_min"],
        "cutting_min": cycle["cutting"],
        "links_min": cycle["links"],
        "reorientation_min": cycle["reorientation"],
        "link_travel_mm": summary.get("link_travel_mm", 0.0),
        "a_travel_deg": travel["A"],
        "c_travel_deg": travel["C"],
        "rotary_limited_min": summary.get("rotary_limited_min", 0.0),
    }
    for axis in ("A", "C"):
        r = rate.get(axis, {"max": 0.0, "p99": 0.0})
        out[f"{axis.lower()}_rate_max_deg_s"] = r["max"]
        out[f"{axis.lower()}_rate_p99_deg_s"] = r["p99"]
    return out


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
    largest tool-axis step; then each plan posted for the job's machine (as
    `sculptcam post` would, nothing written): its machining time by the
    controller's time model, split into cutting, links and reorientation, the
    A and C travel, the largest and the 99th-percentile A and C rates the feed
    asks for while cutting, and the cutting time whose pace A or C sets
    (`docs/machines.md`, "Machining time"); columns: amap, isoplanar and their
    ratio (amap / isoplanar), and the paper's ratio (its Table 1) where it
    gives one. Below the table (text only): each plan's normal-turn
    floor (`metrics.normal_turn_floor`, the mean min(|κ_max|, |κ_min|) over its
    cutting moves: no path over that ground turns the surface normal more
    slowly) and the A-map plan's floor over the iso-planar average PCR, the
    best PCR ratio any plan over that ground could reach where the lean is
    small; and the surface's length floor (`metrics.strip_length_floor`: the
    area over the widest strip the postures allow at each point). The plans
    are the paths stage's files (DIR/paths.json for the job's strategy,
    DIR/paths.<other>.json for the other), reused when current unless --force.
    --json prints {"amap": M, "isoplanar": M, "ratio": R}, the motion rows
    with the metrics (a plan the post refuses has "post_refused": its reason).

    Example: sculptcam compare samples/chair_seat/job.yaml --json
    """
    from sculptcam.errors import UnsafeError
    from sculptcam.job import load_job
    from sculptcam.machine.spec import load_machine
    from sculptcam.pipeline.artifacts import output_dir
    from sculptcam.pipeline.paths import job_context
    from sculptcam.pipeline.post import post_job
    from sculptcam.pipeline.sample import job_surface
    from sculptcam.pipeline.setup import job_boxes, job_clearance_points
    from sculptcam.postproc.cldata import ClPath
    from sculptcam.toolpath.metrics import KEYS, normal_turn_floor, ratios, strip_length_floor

    job = load_job(job_file)
    output = claim_output(output_dir(job, output))
    surface = job_surface(job)
    progress = Progress(quiet)
    context = None
    result = {}
    floors = {}
    machine = load_machine(job.machine)
    boxes = job_boxes(job)
    scene = job_clearance_points(job)
    for strategy in ("amap", "isoplanar"):
        from sculptcam.pipeline.artifacts import is_current, output_dir
        from sculptcam.pipeline.paths import artifact

        name, key = artifact(job, strategy)
        if context is None and (force or not is_current(output_dir(job, output) / name, key)):
            context = job_context(
                job, output, progress=progress.bar("amap", "points"), workers=workers
            )
        tp, reused, path = plan_paths(job, output, strategy, force, workers, progress,
                                      context=context)  # fmt: skip
        progress.stage(f"compare: {strategy} {'reused' if reused else 'written'}: {path}")
        result[strategy] = {k: tp.metrics()[k] for k in KEYS}
        cl = ClPath.from_passes(
            [(tp.cl[tp.pass_slice(k)], tp.axes[tp.pass_slice(k)]) for k in range(tp.passes)]
        )
        progress.stage(f"compare: posting {strategy}: {cl.passes} passes → {machine.name}")
        try:
            posted = post_job(job, machine, cl, boxes, scene, progress.steps(f"post {strategy}"))
        except UnsafeError as exc:
            result[strategy]["post_refused"] = str(exc)
        else:
            result[strategy].update(motion_rows(posted.summary))
        progress.stage(f"compare: {strategy} posted")
        if not as_json:
            floors[strategy] = normal_turn_floor(surface, tp.uv, tp.cc, tp.offsets)
    result["ratio"] = ratios(result["amap"], result["isoplanar"])
    for key, _, _ in MOTION_ROWS:
        a, b = result["amap"].get(key), result["isoplanar"].get(key)
        result["ratio"][key] = a / b if a is not None and b else None
    if as_json:
        echo_json(result)
        return
    click.echo(f"{'':22s}{'amap':>12s}{'isoplanar':>12s}{'ratio':>9s}{'paper':>9s}")
    for key, label, fmt in ROWS + MOTION_ROWS:
        r = result["ratio"][key]
        cells = [
            "-" if result[s].get(key) is None else fmt.format(result[s][key])
            for s in ("amap", "isoplanar")
        ]
        paper = PAPER_RATIOS.get(key)
        click.echo(
            f"{label:22s}{cells[0]:>12s}{cells[1]:>12s}{('-' if r is None else f'{r:.3f}'):>9s}"
            + ("" if paper is None else f"{paper:>9.3f}")
        )
    for strategy in ("amap", "isoplanar"):
        if "post_refused" in result[strategy]:
            click.echo(f"{strategy}: the post refused the plan: {result[strategy]['post_refused']}")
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
        context = job_context(job, output, progress=progress.bar("amap", "points"), workers=workers)
    floor = strip_length_floor(context, job.tolerances.scallop)
    length = result["isoplanar"]["path_length_mm"]
    click.echo(
        f"length floor: no plan with these postures leaves at most h in less than {floor:.1f} mm"
        + (f" ({floor / length:.3f} of the isoplanar path)" if length > 0 else "")
    )


COMMAND = command
