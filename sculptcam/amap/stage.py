"""The amap stage: a job → A-maps at its samples (`amap.npz`), reports, one-point views.

Choices (the job has no fields for them; they follow from fields it has):

- gouge tolerance ``tol = tolerances.inward / 2`` (0.001 mm by default; it was
  τ/100, the same number for τ = 0.1, but a posture the A-map accepts is a
  contact the written chords and joint moves may then pass below by
  ``inward``, so the tolerance follows that, not τ): a
  part point more than this inside the tool is cut; it also sets the LG
  curvature slack (`gouge.curvature_tolerance`).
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
from sculptcam.errors import InputError, UnsafeError

REFINE = 2
TOL_FRACTION = 0.5


def gouge_tolerance(job) -> float:
    """The gouge tolerance of a job, mm (``tolerances.inward / 2``)."""
    return job.tolerances.inward * TOL_FRACTION


def refine_points(surface, domain, nu: int, nv: int, factor: int = REFINE) -> np.ndarray:
    """Surface points of a grid ``factor`` times finer than nu × nv, without the sample nodes.

    Returns
    -------
    points : (q, 3) float, mm
    """
    from sculptcam.sampling import grid_uv

    if factor <= 1:
        return np.zeros((0, 3))
    fu, fv = factor * (nu - 1) + 1, factor * (nv - 1) + 1
    uv = grid_uv(surface, domain, fu, fv)
    i, j = np.meshgrid(np.arange(fu), np.arange(fv), indexing="ij")
    extra = ((i % factor) != 0) | ((j % factor) != 0)
    uv = uv[extra.ravel()]
    return surface.evaluate(uv[:, 0], uv[:, 1])


#: mm, X/Y/Z kept inside their travel by the A-map's ML (`limits.MachineReach.margin`)
TRAVEL_MARGIN = 5.0


def job_inputs(job, samples, surface=None) -> dict:
    """Everything `compute_amap` needs from a job besides its samples.

    ``cutter`` is the job's tool with the spindle above it, holder and spindle
    grown by ``amap.holder_clearance`` (`tool.gc_tool`);
    ``reach`` the machine's travel for the job's part setup (`limits.MachineReach`:
    ``post.part_origin``, or the automatic one the post-processor uses), with
    room for ``post.clearance`` above the tip and X, Y, Z TRAVEL_MARGIN inside
    their travel.
    """
    from sculptcam.amap.limits import MachineReach
    from sculptcam.geometry.scene import obstacle_points, obstacle_spacing, sample_margin
    from sculptcam.machine import load_machine
    from sculptcam.postproc.cldata import auto_part_origin, job_boxes
    from sculptcam.sampling import job_surface
    from sculptcam.tool import gc_tool

    cutter = job.cutter
    spacing = obstacle_spacing(cutter.radius, cutter.length, job.amap.lambda_step)
    surface = job_surface(job) if surface is None else surface
    nu, nv = job.sampling.u, job.sampling.v
    machine = load_machine(job.machine)
    part_box, clearance_box = job_boxes(job)  # surface and obstacles read once
    if job.post.part_origin is None:
        origin = auto_part_origin(part_box, machine.rot_point)
    else:
        origin = job.post.part_origin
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


def amap_for(
    job, out_dir=None, *, force: bool = False, progress=None, workers: int = 2, surface=None
):
    """The job's A-maps: reuse ``amap.npz`` when current, else compute and write it.

    ``surface``: the job's surface when the caller has it loaded already.

    Returns
    -------
    (AccessMap, bool)
        The maps and whether they were reused from disk.
    """
    from sculptcam.pipeline import ARTIFACTS, is_current, output_dir, samples_for, stage_keys

    key = stage_keys(job)["amap"]
    out = output_dir(job, out_dir)
    path = out / ARTIFACTS["amap"]
    if not force and is_current(path, key):
        return load_amap(path), True
    samples, _ = samples_for(job, out)
    inputs = job_inputs(job, samples, surface)
    amap = compute_amap(
        samples,
        inputs["cutter"],
        job.amap,
        inputs["tilt_range_deg"],
        obstacle_points=inputs["obstacle_points"],
        refine=inputs["refine"],
        tol=inputs["tol"],
        margin=inputs["margin"],
        reach=inputs["reach"],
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


def _summary(amap: AccessMap) -> dict:
    empty = amap.empty
    return {"points": amap.m, "inaccessible": int(empty.sum())}


def _grid_params(samples) -> np.ndarray:
    """(m, 2) normalised (u, v) of the samples (0–1 over the surface domain)."""
    nu, nv = samples.shape
    dom = samples.meta.get("domain")
    if dom is not None and nu * nv == samples.m:
        (s0, s1), (t0, t1) = dom
        i, j = np.meshgrid(np.arange(nu), np.arange(nv), indexing="ij")
        s = s0 + (s1 - s0) * i.ravel() / max(nu - 1, 1)
        t = t0 + (t1 - t0) * j.ravel() / max(nv - 1, 1)
        return np.column_stack([s, t])
    uv = samples.uv
    span = np.maximum(uv.max(axis=0) - uv.min(axis=0), 1e-300)
    return (uv - uv.min(axis=0)) / span


def point_bound(amap: AccessMap) -> np.ndarray:
    """(m,) int: the constraint that bounds each point most often (over its θ bins' λ_min)."""
    codes = np.stack([(amap.bound_min == c).sum(axis=1) for c in range(len(BOUND_NAMES))], 1)
    return np.argmax(codes, axis=1)


def inaccessible_report(amap: AccessMap, samples) -> dict:
    """Points with an empty A-map: count, parameter regions, bounding constraints.

    Returns
    -------
    dict
        ``count``; ``regions``: list of ``{"u": [lo, hi], "v": [lo, hi],
        "points", "bound"}`` (normalised parameters, one per connected group
        of grid points, largest first); ``bounds``: {name: points}.
    """
    from scipy import ndimage

    empty = amap.empty
    count = int(empty.sum())
    report = {"count": count, "points": amap.m, "regions": [], "bounds": {}}
    if count == 0:
        return report
    uv = _grid_params(samples)
    bound = point_bound(amap)
    names = amap.bound_names
    for c in np.unique(bound[empty]):
        report["bounds"][names[c]] = int(((bound == c) & empty).sum())
    nu, nv = samples.shape
    if nu * nv == amap.m:
        labels, nlab = ndimage.label(empty.reshape(nu, nv), structure=np.ones((3, 3)))
        labels = labels.ravel()
    else:
        labels = np.where(empty, np.cumsum(empty), 0)
        nlab = int(labels.max())
    regions = []
    for lab in range(1, nlab + 1):
        sel = labels == lab
        b = np.bincount(bound[sel], minlength=len(names))
        regions.append(
            {
                "u": [round(float(uv[sel, 0].min()), 6), round(float(uv[sel, 0].max()), 6)],
                "v": [round(float(uv[sel, 1].min()), 6), round(float(uv[sel, 1].max()), 6)],
                "points": int(sel.sum()),
                "bound": names[int(np.argmax(b))],
            }
        )
    regions.sort(key=lambda r: (-r["points"], r["u"][0], r["v"][0]))
    report["regions"] = regions
    return report


def describe_region(region: dict) -> str:
    """``u 0.10–0.20, v 0.30–0.35 (12 points, LG)``."""
    (u0, u1), (v0, v1) = region["u"], region["v"]
    return (
        f"u {u0:.3f}–{u1:.3f}, v {v0:.3f}–{v1:.3f} "
        f"({region['points']} points, bounded by {region['bound']})"
    )


def require_accessible(amap: AccessMap, samples) -> None:
    """Raise UnsafeError naming the region(s) if any sample point has an empty A-map.

    Later stages call this before cutting: a point no posture reaches cannot be
    machined with this cutter; the job can restrict ``surface.domain`` away
    from it (the samples then no longer include it).
    """
    report = inaccessible_report(amap, samples)
    if report["count"] == 0:
        return
    regions = report["regions"]
    shown = "; ".join(describe_region(r) for r in regions[:3])
    more = f"; and {len(regions) - 3} more regions" if len(regions) > 3 else ""
    raise UnsafeError(
        f"{report['count']} of {report['points']} sample points are inaccessible "
        f"(empty A-map) at {shown}{more}; restrict surface.domain away from them "
        "or choose another cutter"
    )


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
    from sculptcam.pipeline import output_dir, samples_for
    from sculptcam.sampling import job_surface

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


COLOURS = {
    "feasible": "#ffffff",
    "ML": "#7f7f7f",
    "LG": "#d62728",
    "RG": "#ff7f0e",
    "GC": "#1f77b4",
}


def plot_point(info: dict, detail: dict, path) -> None:
    """Draw one A-map in the (θ, λ) plane like the paper's Fig. 1b / 8b (PNG).

    Each constraint's rejected postures are shaded in its own colour
    (overlaps show the priority ML, LG, RG, GC); the feasible set is white,
    with its λ_min / λ_max drawn as lines.
    """
    import io

    import matplotlib

    matplotlib.use("Agg")
    from matplotlib import pyplot as plt
    from matplotlib.colors import ListedColormap
    from matplotlib.patches import Patch

    from sculptcam.fileio import write_bytes

    theta = np.asarray(detail["theta_deg"])
    lam = np.asarray(detail["lambda_deg"])
    reason = np.asarray(detail["reason"])
    dt = 360.0 / theta.size
    dl = lam[1] - lam[0] if lam.size > 1 else 1.0
    t_edges = np.concatenate([theta - dt / 2, [theta[-1] + dt / 2]])
    l_edges = np.concatenate([lam - dl / 2, [lam[-1] + dl / 2]])
    cmap = ListedColormap([COLOURS[k] for k in ("feasible", "ML", "LG", "RG", "GC")])
    fig, ax = plt.subplots(figsize=(9, 4.5), dpi=120, layout="constrained")
    ax.pcolormesh(t_edges, l_edges, reason.T, cmap=cmap, vmin=-0.5, vmax=4.5, shading="flat")
    lmin = np.array([np.nan if x is None else x for x in info["lambda_min_deg"]], float)
    lmax = np.array([np.nan if x is None else x for x in info["lambda_max_deg"]], float)
    ax.plot(theta, lmin, "k-", lw=1.2, label="λ_min")
    ax.plot(theta, lmax, "k--", lw=1.2, label="λ_max")
    handles = [Patch(facecolor=COLOURS[k], edgecolor="k", label=k) for k in COLOURS]
    handles += ax.get_legend_handles_labels()[0]
    ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)
    ax.set_xlim(t_edges[0], t_edges[-1])
    ax.set_ylim(l_edges[0], l_edges[-1])
    ax.set_xlabel("θ (degrees, from X_L about Z_L)")
    ax.set_ylabel("λ (degrees, tilt from the normal)")
    ax.set_title(f"A-map at u = {info['u']:.3f}, v = {info['v']:.3f}")
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png")
    plt.close(fig)
    write_bytes(path, buffer.getvalue())
