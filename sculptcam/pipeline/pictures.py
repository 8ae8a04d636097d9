"""The pictures of a job's whole surface, drawn from its artifacts.

Each function takes the job, the file to write and the stage data it shows, and
hands plain arrays to the drawing functions of the stage packages (their
``plots`` modules), which write the PNG atomically and return the numbers it
shows:

* `draw_tilt_map` — the A-map over the surface (`amap.plots.tilt_map`): the
  smallest free tilt at every sample, the inaccessible and narrow samples, what
  bounds the tilt, the obstacles' shadow; ``amap.png`` of ``sculptcam run`` and
  ``sculptcam amap --plot`` without ``--at``;
* `draw_smap_field` — the S-map's best cutting direction at a thinned grid of
  samples (`toolpath.plots.smap_field`); ``smap.png`` of ``run`` and
  ``sculptcam smap --plot`` without ``--at``;
* `draw_paths` — the passes over the surface with the tool axis every k points
  (`verify.plots.paths_picture`); ``paths.png`` of ``run`` and
  ``sculptcam paths --plot``.

The obstacles' shadow is the set of samples with an obstacle above them (+Z of
the part frame, `amap.plots.obstacle_shadow`): where the arch of the chair seat
stands over the seat.
"""

from __future__ import annotations

import numpy as np

#: strokes along u and along v of the S-map field, at most
SMAP_STROKES = 25


def obstacle_triangles(job) -> np.ndarray:
    """(t, 3, 3) float, mm: every triangle of the job's obstacle meshes, part frame."""
    from sculptcam.geometry.scene import load_obstacle

    meshes = [np.asarray(load_obstacle(p).triangles, dtype=float) for p in job.obstacles]
    return np.concatenate(meshes) if meshes else np.zeros((0, 3, 3))


def shadow(job, samples):
    """(m,) bool: the samples with an obstacle above them, or None without obstacles."""
    from sculptcam.amap.plots import obstacle_shadow

    if not job.obstacles:
        return None
    return obstacle_shadow(samples.points, obstacle_triangles(job))


def draw_tilt_map(job, path, samples, amap) -> dict:
    """The job's tilt map (`amap.plots.tilt_map`) to ``path``; the numbers it shows."""
    from sculptcam.amap.plots import tilt_map

    return tilt_map(
        path,
        samples.points,
        samples.shape,
        amap.lambda_min_deg,
        amap.bound_min,
        amap.feasible,
        amap.bound_names,
        shadow=shadow(job, samples),
        title=f"{job.name}: A-map over the surface ({samples.shape[0]} × {samples.shape[1]} "
        f"samples, {amap.theta_deg.size} θ bins, {amap.lambda_deg.size} tilts)",
    )


def draw_smap_field(job, path, samples, amap, field=None) -> dict:
    """The S-map field (`toolpath.plots.smap_field`) to ``path``; the numbers it shows.

    ``field``: the planning context's posture field, if the caller has it (else it
    is built from ``samples`` and ``amap``).
    """
    from sculptcam.toolpath.plots import smap_field
    from sculptcam.toolpath.posture import posture_field

    field = field if field is not None else posture_field(samples, amap)
    return smap_field(
        path,
        field,
        job.cutter.radius,
        strokes=SMAP_STROKES,
        shadow=shadow(job, samples),
        title=f"{job.name}: S-map over the surface",
    )


def draw_paths(job, path, tp, samples) -> dict:
    """The passes of ``tp`` (ToolPaths) over the job's surface to ``path``
    (`verify.plots.paths_picture`); the numbers it shows.

    The tool axis is drawn every k CC points (about 400 in all), as long as the
    cutter (at most 6 % of the passes' extent in X–Y).
    """
    from sculptcam.verify import plots

    nu, nv = samples.shape
    span = float(np.ptp(tp.cc[:, :2], axis=0).max()) if len(tp.cc) else 1.0
    return plots.paths_picture(
        path,
        tp.cc,
        tp.axes,
        tp.offsets,
        surface=np.asarray(samples.points).reshape(nu, nv, 3),
        initial_pass=int(tp.initial_pass),
        needle=min(job.cutter.length, 0.06 * span),
        title=f"{job.name} ({tp.strategy})",
    )
