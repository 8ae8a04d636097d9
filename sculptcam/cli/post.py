"""`sculptcam post`: CL data → LinuxCNC program and APT CL file."""

from __future__ import annotations

from pathlib import Path

import click

from sculptcam.cli.options import (
    Progress,
    claim_output,
    echo_json,
    force_option,
    json_option,
    quiet_option,
)


@click.command("post")
@click.argument("paths_file", metavar="PATHS.json", type=click.Path(dir_okay=False, path_type=str))
@click.option(
    "--job",
    "job_file",
    required=True,
    type=click.Path(dir_okay=False, path_type=str),
    help="The job file (machine, cutter, post settings, surface for the setup).",
)
@click.option(
    "-o",
    "--output",
    "output",
    type=click.Path(dir_okay=False, path_type=str),
    default=None,
    help="Program file (default: the job's output folder/program.ngc).",
)
@click.option(
    "--apt",
    "apt_file",
    type=click.Path(dir_okay=False, path_type=str),
    default=None,
    help="APT CL file (default: cl.apt next to the program).",
)
@json_option
@force_option
@quiet_option
def command(paths_file, job_file, output, apt_file, as_json, force, quiet):
    """Post-process a paths file for the job's machine → program.ngc and cl.apt.

    Reads passes[].cl (tool tips) and passes[].axis (tool axes) from PATHS.json,
    the machine file and post settings from the job. Identity kinematics with
    joint coordinates and G93 inverse-time feed by default, TCP (M428) with
    post.tcp: true. Nothing is written when a pass cannot stay inside the
    machine's limits (exit 3, naming the pass and point). With --json, prints
    blocks, A/C ranges and the estimated machining time.

    Beside the program, PROGRAM.post.json records the inputs key (post stage,
    job name, the paths file's bytes), both files' sha256 and the summary: when
    they still match, the post is not run again (unless --force) and the two
    files get their timestamps refreshed, for make.

    Example: sculptcam post out/seat/paths.json --job samples/chair_seat/job.yaml -o seat.ngc --json
    """
    import numpy as np

    from sculptcam.errors import InputError
    from sculptcam.fileio import write_json
    from sculptcam.job import load_job
    from sculptcam.machine.spec import load_machine
    from sculptcam.pipeline.artifacts import post_file_key, refresh
    from sculptcam.pipeline.post import post_job
    from sculptcam.pipeline.setup import job_boxes
    from sculptcam.postproc.cldata import read_paths

    progress = Progress(quiet)
    job = load_job(job_file)
    program_path = Path(output) if output else job.output / "program.ngc"
    apt_path = Path(apt_file) if apt_file else program_path.parent / "cl.apt"
    if program_path.resolve() == apt_path.resolve():
        raise InputError(
            f"the APT file would overwrite the program ({program_path}); give another path",
            None,
            "--apt",
        )
    record_path = program_path.with_name(f"{program_path.stem}.post.json")
    claim_output(program_path.parent.resolve(), program_path, apt_path, record_path)
    key = post_file_key(job, _read_bytes(paths_file, job))
    record = None if force else _current_post(record_path, key, program_path, apt_path)
    if record is not None:
        refresh(program_path, apt_path, record_path)
        s = record["summary"]
        progress.stage(f"post: reused {program_path} ({s['blocks']} blocks, {record_path.name})")
    else:
        machine = load_machine(job.machine)
        cl = read_paths(paths_file, job.cutter)
        bbox, clearance_bbox = job_boxes(job)
        progress.stage(f"post: {cl.passes} passes, {len(cl.tips)} CL points → {machine.name}")
        result = post_job(job, machine, cl, (bbox, clearance_bbox), progress=progress.steps("post"))
        _write_both(((program_path, result.program), (apt_path, result.apt)))
        s = {
            **result.summary,
            "part_bbox": np.round(bbox, 4).tolist(),
            "clearance_bbox": np.round(clearance_bbox, 4).tolist(),
        }
        write_json(
            record_path,
            {
                "inputs_key": key,
                "program": str(program_path.resolve()),
                "program_sha256": _sha(result.program),
                "apt": str(apt_path.resolve()),
                "apt_sha256": _sha(result.apt),
                "summary": s,
            },
        )
        progress.stage(
            f"post: {s['blocks']} blocks, A {s['a_range'][0]:g}…{s['a_range'][1]:g}°, "
            f"C {s['c_range'][0]:g}…{s['c_range'][1]:g}°, ~{s['time_min']:.2f} min → {program_path}"
        )
    if as_json:
        echo_json(
            {
                **s,
                "program": str(program_path),
                "apt": str(apt_path),
                "reused": record is not None,
            }
        )


def _read_bytes(path, job) -> bytes:
    """The paths file's bytes; one that cannot be read is refused as `read_paths` says."""
    from sculptcam.errors import InputError
    from sculptcam.postproc.cldata import read_paths

    try:
        return Path(path).read_bytes()
    except OSError as exc:
        read_paths(path, job.cutter)  # its own message for a missing or unreadable file
        raise InputError(f"cannot read ({exc.strerror or exc})", path) from exc


def _sha(text: str) -> str:
    import hashlib

    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def _current_post(record_path: Path, key: str, program_path: Path, apt_path: Path):
    """The post record at ``record_path`` when it has ``key`` and both files it names
    are these and still hold the bytes it recorded; else None."""
    import json

    from sculptcam.pipeline.artifacts import file_sha256

    try:
        record = json.loads(record_path.read_text(encoding="utf-8"))
    except (OSError, ValueError, RecursionError):
        return None
    if not isinstance(record, dict) or record.get("inputs_key") != key:
        return None
    if not isinstance(record.get("summary"), dict):
        return None
    for path, name in ((program_path, "program"), (apt_path, "apt")):
        if record.get(name) != str(path.resolve()):
            return None
        if record.get(f"{name}_sha256") != file_sha256(path):
            return None
    return record


def _write_both(outputs) -> None:
    """Write (path, text) pairs, each atomically, as a set: both or neither (as far as we can).

    Both texts are already rendered. Every folder is created and checked for
    writing first; if a later write still fails, the files this call created are
    removed again. An OSError becomes an InputError naming the file.
    """
    import os

    from sculptcam.errors import InputError
    from sculptcam.fileio import write_text

    for path, _ in outputs:
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise InputError(f"cannot create its folder: {exc.strerror or exc}", path) from exc
        if not os.access(path.parent, os.W_OK | os.X_OK) or (
            path.exists() and (path.is_dir() or not os.access(path, os.W_OK))
        ):
            raise InputError("cannot write here (permission denied or not a file)", path)
    created = []
    for path, text in outputs:
        existed = path.exists()
        try:
            write_text(path, text)
        except OSError as exc:
            for done in created:
                done.unlink(missing_ok=True)
            raise InputError(f"cannot write: {exc.strerror or exc}", path) from exc
        if not existed:
            created.append(path)


COMMAND = command
