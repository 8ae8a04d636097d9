"""The tool every safety check uses: the job's cutter and holder, with the spindle above.

The job names a cutter and a stack of holder cylinders. A real tool does not
end there: the spindle continues it upward. sculptcam takes the spindle as wide
as the holder's top segment and long enough to reach across the whole scene
(`Cutter.with_spindle`), so for the A-map's global collision (GC), the
collision check of `verify` and the post-processor's links the tool is a column
that nothing may enter from above. Retracting along the tool axis from a
feasible posture is then always free.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from sculptcam.geometry.cutter import Cutter


def spindle_reach(job, clearance_box=None) -> float:
    """mm: the diagonal of the box around the whole part and every obstacle.

    ``clearance_box``: that box (`postproc.cldata.job_boxes`' second) if the caller
    has it already.
    """
    if clearance_box is None:
        from sculptcam.postproc.cldata import job_boxes

        _, clearance_box = job_boxes(job)
    box = np.asarray(clearance_box, dtype=float)
    return float(np.linalg.norm(box[1] - box[0]))


def job_tool(job, clearance_box=None) -> Cutter:
    """The job's cutter and holder plus the spindle (`spindle_reach` long)."""
    return job.cutter.with_spindle(spindle_reach(job, clearance_box))


def gc_tool(job, clearance_box=None) -> Cutter:
    """`job_tool` with the holder and spindle grown by ``amap.holder_clearance``.

    The A-map's global collision uses it, so every feasible posture keeps the
    real holder and spindle at least that far from the part and the obstacles
    (the cutter itself, 0…L, is unchanged: it cuts). `verify` checks the real
    tool (`job_tool`).
    """
    tool = job_tool(job, clearance_box)
    grow = float(job.amap.holder_clearance)
    if grow <= 0.0:
        return tool
    return replace(tool, holder=tuple(replace(h, radius=h.radius + grow) for h in tool.holder))


def part_name(cutter: Cutter, segment: int, job_cutter: Cutter) -> str:
    """Words for holder segment ``segment`` of `job_tool`'s cutter: the spindle is the last."""
    if len(cutter.holder) > len(job_cutter.holder) and segment == len(cutter.holder) - 1:
        return "spindle"
    return f"holder segment {segment}"
