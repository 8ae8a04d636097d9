"""Where the A-maps leave no posture: inaccessible regions, their bounding constraint,
and the finer grid of surface points the rear-gouge test also uses."""

from __future__ import annotations

import numpy as np

from sculptcam.amap.amap import BOUND_NAMES, AccessMap
from sculptcam.errors import UnsafeError

REFINE = 2


def refine_points(surface, domain, nu: int, nv: int, factor: int = REFINE) -> np.ndarray:
    """Surface points of a grid ``factor`` times finer than nu × nv, without the sample nodes.

    Returns
    -------
    points : (q, 3) float, mm
    """
    from sculptcam.geometry.surface import grid_uv

    if factor <= 1:
        return np.zeros((0, 3))
    fu, fv = factor * (nu - 1) + 1, factor * (nv - 1) + 1
    uv = grid_uv(surface, domain, fu, fv)
    i, j = np.meshgrid(np.arange(fu), np.arange(fv), indexing="ij")
    extra = ((i % factor) != 0) | ((j % factor) != 0)
    uv = uv[extra.ravel()]
    return surface.evaluate(uv[:, 0], uv[:, 1])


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
