"""`sculptcam verify`: re-simulate any program for a job's machine."""

from __future__ import annotations

from pathlib import Path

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
@workers_option
@json_option
@quiet_option
def command(job_file, program, parser, max_blades, output, workers, as_json, quiet):
    """Check a program against the job: cut simulation, collisions, machine limits.

    Reads the G-code as LinuxCNC does (a strict subset: G0/G1, units,
    incremental moves, parameters, expressions, work and tool offsets, the TCP
    switch; anything else is refused with its line, exit 2), checks every move
    against the axis limits, moves the tool the way the controller does
    (joint-linear in joint mode), cuts the job's design surface (remaining
    height: scallop, gouge), checks the holder against the part and the whole
    tool against every obstacle over all moves, and the steps and rotary rates.
    Writes PROGRAM.report.json, PROGRAM.report.md and PROGRAM.remaining.png
    into the output folder. Exit 3 unless every check holds: a program that
    leaves the axis limits (then nothing is simulated), gouges beyond 0.005 mm,
    leaves more than h, collides or ends without M2/M30 (the report says where).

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
    out = claim_output(output_dir(job, output))
    overrides = {"max_blades": max_blades} if max_blades else {}
    settings = verify_settings(job, **overrides)
    result = verify_file(
        job, program, settings=settings, parser=parser, progress=progress.stage, workers=workers
    )
    stem = Path(program).stem
    picture = f"{stem}.remaining.png"
    simulated = result.report.get("simulated", True)
    if simulated:
        remaining_map(
            out / picture,
            result.blades.points,
            result.remaining,
            result.grid,
            h=settings.scallop,
            gouge_tol=settings.gouge_tol,
            title=f"{job.name}: {Path(program).name}",
        )
    else:  # nothing was cut: no picture, and none left from an earlier run
        (out / picture).unlink(missing_ok=True)
    report = build_report(
        result.report,
        job_name=job.name,
        strategy=None,
        program=str(Path(program).name),
        stage_times={"verify": sum(result.report["verify_times_s"].values())},
        pictures=[picture] if simulated else [],
    )
    j, _ = write_report(out, report, json_name=f"{stem}.report.json", md_name=f"{stem}.report.md")
    r = report
    if simulated:
        progress.stage(
            f"verify: scallop max {r['max_scallop_mm']:.4f} mm, gouge max "
            f"{r['max_gouge_mm']:.4f} mm, {r['collisions']} collisions, "
            f"{r['axis_limit_violations']} limit violations → {j}"
        )
    else:
        progress.stage(f"verify: {r['skipped']} → {j}")
    if as_json:
        echo_json(report)
    if not result.safe:
        raise UnsafeError(f"{program}: unsafe: " + "; ".join(result.problems))


COMMAND = command
