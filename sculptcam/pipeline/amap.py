"""The amap stage for a job: A-maps at its samples (`amap.npz`), one-point views.

Choices (the job has no fields for them; they follow from fields it has):

- gouge tolerance ``tol = tolerances.inward / 2`` (0.001 mm by default): a
  posture the A-map accepts is a contact the written chords and joint moves
  may then pass below by ``inward``, so the tolerance follows ``inward``, not
  τ. A part point more than ``tol`` inside the tool is cut; it also sets the
  LG curvature slack (`gouge.curvature_tolerance`).
- rear-gouge refinement: near the contact (within `collision.near_radius`)
  the cutting part is also tested against the points of a grid ``REFINE``
  times finer in u and v (`refine_points`), so a heel corner (radius r_f)
  slipping between samples is caught.
- obstacle meshes are sampled at `scene.obstacle_spacing` (L·Δλ, clipped to
  0.25…R/4 mm) and tested with the tool grown by spacing/√3
  (`scene.sample_margin`): never optimistic.
"""

from __future__ import annotations

import numpy as np

from sculptcam.amap.amap import (
    BOUND_NAMES,
    AccessMap,
    compute_amap,
    load_amap,
    make_scene,
    point_detail,
    save_amap,
)
from sculptcam.amap.regions import REFINE, refine_points
from sculptcam.errors import InputError

TOL_FRACTION = 0.5


def gouge_tolerance(job) -> float:
    """The gouge tolerance of a job, mm (``tolerances.inward / 2``)."""
    return job.tolerances.inward * TOL_FRACTION


#: mm, X/Y/Z kept inside their travel by the A-map's ML (`limits.MachineReach.margin`)
TRAVEL_MARGIN = 5.0


def job_inputs(job, samples, surface=None) -> dict:
    """Everything `compute_amap` needs from a job besides its samples.

    ``cutter`` is the job's tool with the spindle above it, holder and spindle
    grown by ``amap.holder_clearance`` (`setup.gc_tool`);
    ``reach`` the machine's travel for the job's part setup (`limits.MachineReach`:
    ``post.part_origin``, or the automatic one the post-processor uses), with
    room for ``post.clearance`` above the tip and X, Y, Z TRAVEL_MARGIN inside
    their travel.
    """
    from sculptcam.amap.limits import MachineReach
    from sculptcam.geometry.scene import obstacle_points, obstacle_spacing, sample_margin
    from sculptcam.machine.spec import load_machine
    from sculptcam.pipeline.sample import job_surface
    from sculptcam.pipeline.setup import gc_tool, job_boxes, part_origin

    cutter = job.cutter
    spacing = obstacle_spacing(cutter.radius, cutter.length, job.amap.lambda_step)
    surface = job_surface(job) if surface is None else surface
    nu, nv = job.sampling.u, job.sampling.v
    machine = load_machine(job.machine).for_tool(job.tool_length)  # limits for the tip
    part_box, clearance_box = job_boxes(job)  # surface and obstacles read once
    origin = part_origin(job, machine, part_box)
    return {
        "cutter": gc_tool(job, clearance_box),
        "reach": MachineReach(
            machine, tuple(float(x) for x in origin), float(job.post.clearance), TRAVEL_MARGIN
        ),
        "tilt_range_deg": machine.tool_tilt_range_deg(),
        "obstacle_points": obstacle_points(job.obstacles, spacing),
        "margin": sample_margin(spacing) if job.obstacles else 0.0,
        "refine": refine_points(surface, job.surface.domain, nu, nv),
        "tol": gouge_tolerance(job),
        "obstacle_spacing": spacing,
    }


def amap_for(job, out_dir=None, *, force: bool = False, progress=None, workers=None, surface=None):
    """The job's A-maps: reuse ``amap.npz`` when current, else compute and write it.

    ``surface``: the job's surface when the caller has it loaded already.

    Returns
    -------
    (AccessMap, bool)
        The maps and whether they were reused from disk.
    """
    from sculptcam.pipeline.artifacts import ARTIFACTS, output_dir, reuse, stage_keys
    from sculptcam.pipeline.sample import samples_for

    key = stage_keys(job)["amap"]
    out = output_dir(job, out_dir)
    path = out / ARTIFACTS["amap"]
    found = None if force else reuse(path, key, load_amap, lambda a: _misfit(job, a))
    if found is not None:
        return found, True
    samples, _ = samples_for(job, out)
    inputs = job_inputs(job, samples, surface)
    amap = amap_of(
        samples,
        inputs,
        job.amap,
        workers=workers,
        progress=progress,
        meta={
            "key": key,
            "job": job.name,
            "refine": REFINE,
            "obstacle_spacing": inputs["obstacle_spacing"],
        },
    )
    amap = AccessMap(**{**amap.__dict__, "meta": {**amap.meta, **_summary(amap)}})
    save_amap(path, amap)
    return amap, False


def amap_of(samples, inputs: dict, settings, *, workers=None, progress=None, meta=None):
    """`compute_amap` at ``samples`` with a job's inputs (`job_inputs`) and ``settings``."""
    return compute_amap(
        samples,
        inputs["cutter"],
        settings,
        inputs["tilt_range_deg"],
        obstacle_points=inputs["obstacle_points"],
        refine=inputs["refine"],
        tol=inputs["tol"],
        margin=inputs["margin"],
        reach=inputs["reach"],
        workers=workers,
        progress=progress,
        meta=meta,
    )


def _misfit(job, amap: AccessMap) -> str | None:
    """Why an A-map read from disk does not fit the job's grids, or None."""
    from sculptcam.amap.limits import lambda_grid, theta_grid

    m = job.sampling.u * job.sampling.v
    theta = theta_grid(job.amap.theta_bins)
    lam = lambda_grid(job.amap.lambda_step, job.amap.max_tilt)
    if amap.m != m or not np.array_equal(amap.theta_deg, theta):
        return f"it has {amap.m} points × {amap.theta_deg.size} θ bins, the job {m} × {theta.size}"
    if not np.array_equal(amap.lambda_deg, lam):
        return f"its λ grid has {amap.lambda_deg.size} values, the job's {lam.size}"
    return None


def _summary(amap: AccessMap) -> dict:
    empty = amap.empty
    return {"points": amap.m, "inaccessible": int(empty.sum())}


def parse_at(text: str) -> tuple[float, float]:
    """``"U,V"`` in normalised parameters → (u, v); InputError when malformed."""
    try:
        u, v = (float(x) for x in text.split(","))
    except ValueError as exc:
        raise InputError(f"expected U,V (two numbers in 0–1), got {text!r}", field="--at") from exc
    if not (0.0 <= u <= 1.0 and 0.0 <= v <= 1.0):
        raise InputError(f"U and V must be in 0–1 (normalised), got {text!r}", field="--at")
    return u, v


def amap_at(job, u: float, v: float, out_dir=None) -> tuple[dict, dict]:
    """The A-map at one point in normalised surface parameters.

    Returns
    -------
    (info, detail)
        ``info`` is JSON-ready: u, v, point, normal, frame (rows X_L, Y_L,
        Z_L), theta_deg, lambda_deg, feasible (k lists of n booleans),
        lambda_min_deg, lambda_max_deg (null where empty), bound_min,
        bound_max (names); ``detail`` holds each constraint's (k, n) mask for
        plotting (`point_detail`).
    """
    from sculptcam.amap.amap import bounds
    from sculptcam.geometry.frames import local_geometry, normal_sign
    from sculptcam.pipeline.artifacts import output_dir
    from sculptcam.pipeline.sample import job_surface, samples_for

    surface = job_surface(job)
    samples, _ = samples_for(job, output_dir(job, out_dir))
    inputs = job_inputs(job, samples, surface)
    su, sv = surface.from_normalized(np.array([u]), np.array([v]))
    geo = local_geometry(surface, su, sv, normal_sign(surface, job.surface.normal))
    scene = make_scene(
        inputs["cutter"],
        job.amap,
        samples.points,
        inputs["obstacle_points"],
        tol=inputs["tol"],
        margin=inputs["margin"],
        refine_points=inputs["refine"],
    )
    detail = point_detail(
        scene,
        geo.points[0],
        geo.frames[0],
        geo.k_max[0],
        geo.k_min[0],
        inputs["tilt_range_deg"],
        reach=inputs["reach"],
    )
    theta_deg, lambda_deg = scene.theta_deg, scene.lam_deg
    lmin, lmax, bmin, bmax = bounds(detail["reason"][None], lambda_deg)

    def num(x):
        return None if not np.isfinite(x) else round(float(x), 9)

    info = {
        "u": u,
        "v": v,
        "point": [round(float(x), 9) for x in geo.points[0]],
        "normal": [round(float(x), 12) for x in geo.normals[0]],
        "frame": [[round(float(x), 12) for x in row] for row in geo.frames[0]],
        "k_max": float(geo.k_max[0]),
        "k_min": float(geo.k_min[0]),
        "theta_deg": [float(x) for x in theta_deg],
        "lambda_deg": [float(x) for x in lambda_deg],
        "feasible": (detail["reason"] == 0).tolist(),
        "lambda_min_deg": [num(x) for x in lmin[0]],
        "lambda_max_deg": [num(x) for x in lmax[0]],
        "bound_min": [BOUND_NAMES[c] for c in bmin[0]],
        "bound_max": [BOUND_NAMES[c] for c in bmax[0]],
    }
    return info, {**detail, "theta_deg": theta_deg, "lambda_deg": lambda_deg}
