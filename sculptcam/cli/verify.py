"""`sculptcam verify`: re-simulate any program for a job's machine."""

from __future__ import annotations

from pathlib import Path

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
@force_option
@quiet_option
def command(job_file, program, parser, max_blades, output, workers, as_json, force, quiet):
    """Check a program against the job: cut simulation, collisions, machine limits.

    Reads the G-code as LinuxCNC does (a strict subset: G0/G1, units,
    incremental moves, parameters, expressions, work and tool offsets, the TCP
    switch; anything else is refused with its line, exit 2), checks every move
    against the axis limits, moves the tool the way the controller does
    (joint-linear in joint mode), cuts the job's design surface (remaining
    height: scallop, gouge), checks the holder against the part and the whole
    tool against every obstacle over all moves, and the steps and rotary rates.
    Writes PROGRAM.report.json, PROGRAM.report.md, PROGRAM.report.html and PROGRAM.remaining.png
    into the output folder. Exit 3 unless every check holds: a program that
    leaves the axis limits (then nothing is simulated), gouges beyond 0.005 mm,
    leaves more than h, collides or ends without M2/M30 (the report says where);
    its report is then PROGRAM.UNSAFE.report.json, .md and .html, and a
    PROGRAM.report.json of an earlier verdict is removed, so make never takes
    an unsafe program for verified. A report of the same inputs (job, program
    text, settings, reader) is reused unless --force: its timestamp is
    refreshed and the exit code is its verdict's. --json prints the report,
    with exit_code, reason and error when unsafe.

    Example: sculptcam verify samples/chair_seat/job.yaml --program out/program.ngc --json
    """
    from sculptcam.errors import UnsafeError
    from sculptcam.job import load_job
    from sculptcam.pipeline.artifacts import output_dir
    from sculptcam.pipeline.verify import read_program, verify_file_key, verify_settings

    progress = Progress(quiet)
    job = load_job(job_file)
    out = claim_output(output_dir(job, output))
    overrides = {"max_blades": max_blades} if max_blades else {}
    settings = verify_settings(job, **overrides)
    text = read_program(program)
    stem = Path(program).stem
    names = report_names(stem)
    key = verify_file_key(job, text, settings, parser, Path(program).name)
    report = None if force else _current_report(out, names, key)
    if report is None:
        report = _verify(job, program, text, settings, parser, workers, out, key, progress)
    else:
        _refresh_report(out, names, report)
        progress.stage(f"verify: reused {out / names['safe' if report['safe'] else 'unsafe']}")
    error = None
    if not report["safe"]:
        error = UnsafeError(f"{program}: unsafe: " + "; ".join(report.get("problems", [])))
    if as_json:
        echo_json(report if error is None else {**report, **failure_fields(error)})
    if error is not None:
        raise error


def report_names(stem: str) -> dict:
    """The report files of program ``stem``: under ``safe`` its verdict when it passes,
    under ``unsafe`` when it does not ((json, md, html) each)."""
    return {
        "safe": f"{stem}.report.json",
        "safe_md": f"{stem}.report.md",
        "safe_html": f"{stem}.report.html",
        "unsafe": f"{stem}.UNSAFE.report.json",
        "unsafe_md": f"{stem}.UNSAFE.report.md",
        "unsafe_html": f"{stem}.UNSAFE.report.html",
    }


def _verify(job, program, text, settings, parser, workers, out, key, progress):
    """Verify the program and write its report under its verdict's name (removing the
    other verdict's); returns the report."""
    from sculptcam.pipeline.run import report_digest
    from sculptcam.pipeline.verify import verify_program
    from sculptcam.verify.plots import remaining_map
    from sculptcam.verify.report import build_report, write_report

    stem = Path(program).stem
    result = verify_program(
        job,
        text,
        path=Path(program),
        settings=settings,
        parser=parser,
        progress=progress.steps("verify"),
        workers=workers,
    )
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
            fine_points=result.fine_points,
            fine_remaining=result.fine_remaining,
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
        inputs_key=key,
        pictures=[picture] if simulated else [],
    )
    report["digest"] = report_digest(report)
    names = report_names(stem)
    verdict, other = ("safe", "unsafe") if result.safe else ("unsafe", "safe")
    for kind in ("", "_md", "_html"):  # the earlier verdict's files go
        name = names[f"{other}{kind}"]
        (out / name).unlink(missing_ok=True)
    j, _ = write_report(out, report, json_name=names[verdict], md_name=names[f"{verdict}_md"])
    r = report
    if simulated:
        progress.stage(
            f"verify: scallop max {r['max_scallop_mm']:.4f} mm, gouge max "
            f"{r['max_gouge_mm']:.4f} mm, {r['collisions']} collisions, "
            f"{r['axis_limit_violations']} limit violations → {j}"
        )
    else:
        progress.stage(f"verify: {r['skipped']} → {j}")
    return report


def _current_report(out: Path, names: dict, key: str):
    """The report in ``out`` of the inputs ``key`` (either verdict), intact (its digest
    holds) with every picture it lists present; else None."""
    from sculptcam.pipeline.run import _read_json, _sealed

    for verdict in ("safe", "unsafe"):
        report = _read_json(out / names[verdict])
        if not (_sealed(report) and report.get("inputs_key") == key):
            continue
        if bool(report.get("safe")) != (verdict == "safe"):
            continue
        if not all((out / names[f"{verdict}_{k}"]).is_file() for k in ("md", "html")):
            continue
        if all((out / f).is_file() for f in report.get("pictures", [])):
            return report
    return None


def _refresh_report(out: Path, names: dict, report: dict) -> None:
    from sculptcam.pipeline.artifacts import refresh

    verdict = "safe" if report["safe"] else "unsafe"
    pictures = [out / f for f in report.get("pictures", [])]
    refresh(*pictures, out / names[f"{verdict}_md"], out / names[f"{verdict}_html"],
            out / names[verdict])  # fmt: skip


COMMAND = command
