"""The post-processor entry point: CL data + machine + settings → program text and APT."""

from __future__ import annotations

from dataclasses import dataclass

from sculptcam.machine.spec import Machine
from sculptcam.postproc.apt import apt_text
from sculptcam.postproc.cldata import ClPath
from sculptcam.postproc.dialects import ProgramInfo, linuxcnc
from sculptcam.postproc.motion import Motion
from sculptcam.postproc.options import PostOptions
from sculptcam.postproc.plan import plan_motion


@dataclass(frozen=True)
class PostResult:
    """What the post writes, and the plan it came from.

    Attributes
    ----------
    program : str, the G-code text
    apt : str, the APT CL file text
    summary : dict, JSON-ready: `plan.plan_motion`'s (passes, segments, links,
        cl_points, A/C ranges, times, part_origin, tcp) plus lines, blocks (G0/G1
        lines of the program) and machine
    motion : Motion, the plan
    """

    program: str
    apt: str
    summary: dict
    motion: Motion


def post_process(
    machine: Machine,
    cl: ClPath,
    options: PostOptions,
    part_bbox,
    info: ProgramInfo,
    *,
    clearance_bbox=None,
    clearance_points=None,
    progress=None,
) -> PostResult:
    """Post-process CL data for one machine.

    Parameters
    ----------
    machine : Machine, as read from its file (limits where ``limits_at`` says;
        the post plans with `Machine.for_tool` of ``options.tool_length``)
    cl : ClPath, tool tips and axes in the part frame
    options : PostOptions (`pipeline.post.post_options`)
    part_bbox : (2, 3) float, mm, part frame: min and max corner of the part
        (the setup for ``part_origin: auto``; `pipeline.setup.job_boxes`' first box)
    info : ProgramInfo, header words
    clearance_bbox : (2, 3) float, mm, part frame, keyword, or None: the box links
        must clear (whole part ∪ obstacles, `pipeline.setup.job_boxes`' second
        box); None uses ``part_bbox``
    clearance_points : `machine.setup.ClearancePoints`, keyword, or None: samples
        of the whole part and the obstacles (`pipeline.setup.job_clearance_points`);
        when given, link heights count only the points under the tool's footprint
    progress : callable(str), keyword, or None: one line per step (the motion
        planned, the program written, the APT written)

    Returns
    -------
    PostResult

    Raises
    ------
    InputError
        For a ``post.linearize_tol`` the output cannot honour (`options.check_tolerances`).
    UnsafeError
        When a pass or a link cannot stay inside the machine's limits (named).
    """
    gauge = machine
    machine = machine.for_tool(options.tool_length)  # every check below is for the tip
    motion = plan_motion(machine, cl, options, part_bbox, clearance_bbox, clearance_points)
    if progress is not None:
        progress(f"motion planned: {cl.passes} passes, {len(cl.tips)} CL points")
    program = linuxcnc(machine, motion, info, gauge)
    if progress is not None:
        n = program.count("\n")
        progress(f"program written: {n} lines")
    apt = apt_text(machine, motion, info)
    if progress is not None:
        progress(f"APT written: {apt.count('GOTO/')} poses")
    summary = dict(motion.summary)
    summary["lines"] = program.count("\n")
    # motion blocks as written (the G93 writer may split a planned block in several)
    summary["blocks"] = sum(1 for line in program.splitlines() if line.startswith(("G0 ", "G1 ")))
    summary["machine"] = machine.name
    return PostResult(program, apt, summary, motion)
