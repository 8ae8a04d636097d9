"""`sculptcam verify`: re-simulate any program for a job's machine."""

from __future__ import annotations

from pathlib import Path

import click

from sculptcam.cli.options import (
    Progress,
    echo_json,
    job_argument,
    json_option,
    output_option,
    quiet_option,
)


@click.command("verify")
@job_argument
@click.option(
    "--program",
    "program",
    required=True,
    type=click.Path(dir_okay=False, path_type=str),
    help="The G-code program to check (ours, hand-edited or third-party).",
)
@click.option(
    "--parser",
    type=click.Choice(["own", "rs274"]),
    default="own",
    show_default=True,
    help="Read the G-code with sculptcam's reader or LinuxCNC's rs274 (if installed).",
)
@click.option(
    "--max-blades",
    type=click.IntRange(min=1000),
    default=None,
    help="Cap of the coarse blade grid (default 120000).",
)
@output_option
@json_option
@quiet_option
def command(job_file, program, parser, max_blades, output, as_json, quiet):
    """Check a program against the job: cut simulation, collisions, machine limits.

    Reads the G-code itself (G0/G1, G93/G94, G10 L2, M428/M429 TCP switch),
    moves the tool the way the controller does (joint-linear in joint mode),
    cuts the job's design surface (remaining height: scallop, gouge), checks
    the holder against the part and the whole tool against every obstacle over
    all moves, and the axis limits, steps and rotary rates. Writes
    PROGRAM.report.json, PROGRAM.report.md and PROGRAM.remaining.png into the
    output folder. Exit 3 when the program gouges beyond 0.005 mm, collides or
    leaves the axis limits (the report says where).

    Example: sculptcam verify samples/chair_seat/job.yaml --program out/program.ngc --json
    """
    from sculptcam.errors import UnsafeError
    from sculptcam.job import load_job
    from sculptcam.pipeline.artifacts import output_dir
    from sculptcam.pipeline.verify import verify_file, verify_settings
    from sculptcam.verify.plots import remaining_map
    from sculptcam.verify.report import build_report, write_report

    progress = Progress(quiet)
    job = load_job(job_file)
    overrides = {"max_blades": max_blades} if max_blades else {}
    settings = verify_settings(job, **overrides)
    result = verify_file(job, program, settings=settings, parser=parser, progress=progress.stage)
    out = output_dir(job, output)
    stem = Path(program).stem
    picture = f"{stem}.remaining.png"
    remaining_map(
        out / picture,
        result.blades.points,
        result.remaining,
        result.grid,
        h=settings.scallop,
        gouge_tol=settings.gouge_tol,
        title=f"{job.name}: {Path(program).name}",
    )
    report = build_report(
        result.report,
        job_name=job.name,
        strategy=None,
        program=str(Path(program).name),
        stage_times={"verify": sum(result.report["verify_times_s"].values())},
        pictures=[picture],
    )
    j, _ = write_report(out, report, json_name=f"{stem}.report.json", md_name=f"{stem}.report.md")
    r = report
    progress.stage(
        f"verify: scallop max {r['max_scallop_mm']:.4f} mm, gouge max {r['max_gouge_mm']:.4f} mm, "
        f"{r['collisions']} collisions, {r['axis_limit_violations']} limit violations → {j}"
    )
    if as_json:
        echo_json(report)
    if not result.safe:
        raise UnsafeError(f"{program}: unsafe: " + "; ".join(result.problems))


COMMAND = command
