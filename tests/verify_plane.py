"""The verify tests' plane job: a 6 × 4 mm plane cut by a ball end of radius R along X
every W, as hand-made CL data posted by the real post-processor (test_verify_stage,
test_verify_speed), so nothing depends on the planner."""

from __future__ import annotations

import numpy as np
from helpers import plane_yaml

from sculptcam.job import load_job
from sculptcam.machine.spec import load_machine
from sculptcam.pipeline.post import post_options, program_info
from sculptcam.pipeline.setup import job_boxes
from sculptcam.postproc.cldata import ClPath
from sculptcam.postproc.process import post_process

R = 3.0  # ball-end radius
W = 1.0  # step-over
SIZE_X, SIZE_Y = 6.0, 4.0


def write_job(folder, obstacles=()):
    """The plane job in ``folder`` (``plane.yaml``, ``job.yaml``, output ``out/``), the
    ``obstacles`` (file names in ``folder``) listed; returns the loaded job."""
    (folder / "plane.yaml").write_text(plane_yaml(SIZE_X, SIZE_Y))
    obs = f"obstacles: [{', '.join(obstacles)}]\n" if obstacles else ""
    (folder / "job.yaml").write_text(
        "name: plane\nsurface: {file: plane.yaml}\n"
        f"cutter: {{radius: {R}, corner_radius: {R}, length: 30, "
        "holder: [{radius: 8, length: 20}]}\n"
        "tolerances: {profile: 0.1, scallop: 0.05}\n"
        "post: {feed: 1500, clearance: 15}\n" + obs + "output: out\n"
    )
    return load_job(folder / "job.yaml")


def zigzag(dip=None):
    """Ball-end passes along X at y = 0, W, …; ``dip = (pass, depth)`` lowers the
    middle CL point (x = SIZE_X / 2) of one pass by ``depth`` into the plane."""
    passes = []
    for k, y in enumerate(np.arange(0.0, SIZE_Y + 1e-9, W)):
        xs = np.array([0.0, SIZE_X / 2, SIZE_X])
        if k % 2:
            xs = xs[::-1]
        tips = np.c_[xs, np.full(3, y), np.zeros(3)]
        if dip is not None and dip[0] == k:
            tips[1, 2] = -dip[1]
        passes.append((tips, np.tile([0.0, 0.0, 1.0], (3, 1))))
    return ClPath.from_passes(passes)


def program(job, cl):
    """The G-code of ``cl`` posted for ``job`` (its machine, setup and post options)."""
    machine = load_machine(job.machine)
    box, clear = job_boxes(job)
    return post_process(
        machine, cl, post_options(job), box, program_info(job), clearance_bbox=clear
    ).program
