"""What several stages need from a job: the tool with its spindle, the part's boxes,
the part origin and the points links must clear.

The tool every safety check uses is the job's cutter and holder with the spindle
above. The job names a cutter and a stack of holder cylinders. A real tool does not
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
from sculptcam.machine.setup import (
    CLEARANCE_MESH_SPACING,
    CLEARANCE_SURFACE_GRID,
    ClearancePoints,
    auto_part_origin,
    clearance_points,
    surface_bbox,
)


def spindle_reach(job, clearance_box=None) -> float:
    """mm: the diagonal of the box around the whole part and every obstacle.

    ``clearance_box``: that box (`job_boxes`' second) if the caller
    has it already.
    """
    if clearance_box is None:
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


def job_boxes(job) -> tuple[np.ndarray, np.ndarray]:
    """The two boxes the post needs from a job: the setup box and the clearance box.

    - setup box: the part's bounding box for ``post.part_origin: auto``. The part is
      the whole surface (all of its knot domain, 101 × 101 points), not only the
      ``surface.domain`` sub-rectangle that is machined.
    - clearance box: what the tool must clear in links (retract, reorient,
      traverse): the whole surface ∪ the bounds of every obstacle mesh.

    Parameters
    ----------
    job : Job (``surface.file``, ``surface.index``, ``obstacles``)

    Returns
    -------
    setup_bbox, clearance_bbox : (2, 3) float, mm, part frame: min and max corners

    Raises
    ------
    InputError
        Naming the surface or obstacle file when it cannot be read.
    """
    from sculptcam.geometry.scene import load_obstacle
    from sculptcam.geometry.surface import load_surface

    setup = surface_bbox(load_surface(job.surface.file, job.surface.index))
    clearance = setup.copy()
    for path in job.obstacles:
        bounds = np.asarray(load_obstacle(path).bounds, dtype=float)
        clearance = np.stack(
            [np.minimum(clearance[0], bounds[0]), np.maximum(clearance[1], bounds[1])]
        )
    return setup, clearance


def job_clearance_points(
    job,
    mesh_spacing: float = CLEARANCE_MESH_SPACING,
    n: int = CLEARANCE_SURFACE_GRID,
    fine: bool = True,
) -> ClearancePoints:
    """What links must clear, as points: the whole surface and every obstacle mesh.

    The surface is sampled on an n × n grid over its whole knot domain; a point of
    a grid cell is within the cell's longer diagonal of a corner (up to the sag
    between samples, as for `job_boxes`). Obstacle meshes are subdivided to edges
    ≤ ``mesh_spacing`` (`scene.sample_mesh`): every mesh point is within
    ``mesh_spacing`` / √3 of a sample. ``spacing`` is the larger of the two;
    ``radius`` is the largest of the cutter's and the holder segments' radii.
    With ``fine``, ``.fine`` is the same at half the spacings (grid 2n − 1, mesh
    edges ``mesh_spacing``/2), for the low links' close-range test.

    Raises
    ------
    InputError
        Naming the surface or obstacle file when it cannot be read.
    """
    from sculptcam.geometry.scene import load_obstacle
    from sculptcam.geometry.surface import load_surface

    # each file read once for both samplings
    surface = load_surface(job.surface.file, job.surface.index)
    meshes = [load_obstacle(path) for path in job.obstacles]
    dense = None
    if fine:
        dense = clearance_points(job.cutter, surface, meshes, mesh_spacing / 2.0, 2 * n - 1, None)
    return clearance_points(job.cutter, surface, meshes, mesh_spacing, n, dense)


def part_origin(job, machine, part_box=None) -> np.ndarray:
    """W of the job's setup: ``post.part_origin``, or the automatic one
    (`machine.setup.auto_part_origin` of the part's box, ``part_box`` if the caller
    has it already).

    Returns
    -------
    (3,) float, mm: the part origin in the table frame at A = C = 0
    """
    if job.post.part_origin is not None:
        return np.asarray(job.post.part_origin, dtype=float)
    if part_box is None:
        part_box = job_boxes(job)[0]
    return auto_part_origin(part_box, machine.rot_point)
