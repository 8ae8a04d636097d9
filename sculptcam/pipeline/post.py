"""The post stage for a job: its post-processor options and the program's header facts."""

from __future__ import annotations

from sculptcam.postproc.dialects import ProgramInfo
from sculptcam.postproc.options import PostOptions


def post_options(job) -> PostOptions:
    """What the post-processor needs from the job's ``post`` and ``tolerances``."""
    return PostOptions(
        **job.post.program_settings(),
        linearize_tol=job.linearize_tol,
        profile_tol=job.tolerances.profile,
        job_file=str(job.path),
        tool_length=job.tool_length,
    )


def post_job(job, machine, cl, boxes=None, clearance_points=None, progress=None):
    """`postproc.process.post_process` of CL data for a job: its options, header
    facts, boxes (`setup.job_boxes`) and clearance points (`setup.job_clearance_points`),
    ``boxes`` and ``clearance_points`` the job's if the caller has them already;
    ``progress`` (callable(str) or None) gets a line per step."""
    from sculptcam.pipeline.setup import job_boxes, job_clearance_points
    from sculptcam.postproc.process import post_process

    boxes = boxes if boxes is not None else job_boxes(job)
    if clearance_points is None:
        clearance_points = job_clearance_points(job)
    return post_process(
        machine,
        cl,
        post_options(job),
        boxes[0],
        program_info(job),
        clearance_bbox=boxes[1],
        clearance_points=clearance_points,
        progress=progress,
    )


def program_info(job) -> ProgramInfo:
    """The facts the program's header states: job name, cutter, tolerances."""
    c = job.cutter
    t = job.tolerances
    return ProgramInfo(job.name, c.radius, c.corner_radius, c.length, t.profile, t.scallop)
