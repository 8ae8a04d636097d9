"""The verify stage for a job: the part it is judged against and the settings.

`job_part` collects what `verify.judge.verify_program` needs from a job (the
design surface and its machined rectangle, the cutter, the tool with its spindle,
the obstacle meshes, the setup's part origin); `verify_program` and `verify_file`
judge a program for a job and add to the verification's report what its setup
sheet tells the machinist (`report_facts`).
"""

from __future__ import annotations

import dataclasses
import hashlib
from pathlib import Path

from sculptcam.errors import InputError
from sculptcam.verify.judge import Part, Verification, VerifySettings
from sculptcam.verify.judge import verify_program as judge


def verify_settings(job, **overrides) -> VerifySettings:
    """The job's verification settings, for h = ``tolerances.scallop`` and the
    job's tool length (``Job.tool_length``)."""
    return VerifySettings.for_scallop(
        job.tolerances.scallop, **{"tool_length": job.tool_length, **overrides}
    )


def job_part(job, machine, *, surface=None, tool=None, boxes=None) -> Part:
    """The `Part` a job's programs are judged against.

    ``surface``, ``tool`` and ``boxes`` (`setup.job_boxes`): the job's, if the
    caller has them already.
    """
    from sculptcam.geometry.frames import normal_sign
    from sculptcam.geometry.scene import load_obstacle
    from sculptcam.pipeline.sample import job_surface
    from sculptcam.pipeline.setup import job_boxes, job_tool, part_origin

    surface = surface if surface is not None else job_surface(job)
    boxes = boxes if boxes is not None else job_boxes(job)
    tool = tool if tool is not None else job_tool(job, boxes[1])
    return Part(
        surface=surface,
        sign=normal_sign(surface, job.surface.normal),
        domain=job.surface.domain,
        cutter=job.cutter,
        tool=tool,
        obstacles=tuple((Path(p).name, load_obstacle(p)) for p in job.obstacles),
        origin=tuple(float(x) for x in part_origin(job, machine, boxes[0])),
    )


def verify_program(
    job,
    text: str,
    *,
    settings: VerifySettings | None = None,
    parser: str = "own",
    path=None,
    machine=None,
    progress=None,
    surface=None,
    tool=None,
    on_heights=None,
    workers=None,
) -> Verification:
    """Judge a program for a job (`verify.judge.verify_program`).

    ``settings`` default to `verify_settings`; ``machine`` to the job's;
    ``surface`` and ``tool``: the job's, if the caller has them already;
    ``workers``: processes it may use (None: every core).
    """
    from sculptcam.machine.spec import load_machine

    machine = machine or load_machine(job.machine)
    settings = settings or verify_settings(job)
    part = job_part(job, machine, surface=surface, tool=tool)
    v = judge(
        text,
        part,
        machine,
        settings,
        parser=parser,
        path=path,
        progress=progress,
        on_heights=on_heights,
        workers=workers,
    )
    v.report.update(report_facts(v, text, part, machine, settings))
    return v


def report_facts(v: Verification, text: str, part: Part, machine, settings) -> dict:
    """The report's setup sheet and where to look (`verify.report.setup_facts`,
    `verify.report.program_spots`): ``setup``, ``worst_spots``, ``rotary_moves``.

    The part origin is the one the program was read with (its ``(PART_ORIGIN …)``
    line, else the job's setup), the tool length the one the Z limits were
    checked with, the stock the simulation's allowance.
    """
    from sculptcam.verify.reader import part_origin_of
    from sculptcam.verify.report import program_spots, setup_facts

    try:
        part_origin_of(text)
        stated = True
    except InputError:
        stated = False
    setup = setup_facts(
        text,
        part_origin=v.moves.part_origin,
        origin_from_program=stated,
        cutter=part.cutter,
        tool_length=settings.tool_length,
        stock=settings.stock,
        machine_name=machine.name,
        tcp_codes=(machine.tcp_on, machine.tcp_off),
        obstacles=tuple(name for name, _ in part.obstacles),
    )
    return {"setup": setup, **program_spots(v.report, text, v.moves, v.poses)}


def read_program(program) -> str:
    """The text of a program file (InputError naming it when it cannot be read)."""
    path = Path(program)
    try:
        return path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"cannot read the program ({exc})", path) from exc


def verify_file(job, program, **kwargs) -> Verification:
    """`verify_program` on a program file (InputError when it cannot be read)."""
    path = Path(program)
    return verify_program(job, read_program(path), path=path, **kwargs)


def verify_file_key(job, text: str, settings: VerifySettings, parser: str, name: str) -> str:
    """Inputs key of `sculptcam verify`'s report on a program: the post stage's key
    (every job input the part, the tool and the machine come from), the job's name,
    the program's name and text, the settings and the G-code reader."""
    from sculptcam.job import digest
    from sculptcam.pipeline.artifacts import stage_keys

    return digest(
        "verify-file/1",
        stage_keys(job)["post"],
        job.name,
        name,
        hashlib.sha256(text.encode("utf-8")).hexdigest(),
        dataclasses.asdict(settings),
        parser,
    )
