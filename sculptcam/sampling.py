"""Sampling stage: a uniform grid over the job's parameter sub-rectangle with local frames."""

from __future__ import annotations

import numpy as np

from sculptcam.geometry.frames import local_geometry, normal_sign
from sculptcam.geometry.surface import NurbsSurface, grid_uv
from sculptcam.samples import Samples

# |κ| below this (1/mm) counts as flat in the curvature-kind summary: a radius
# of curvature above 10 m is flat for any cutter in this tool's range.
FLAT_CURVATURE = 1e-4


def sample_surface(
    surface: NurbsSurface, domain, nu: int, nv: int, normal: str = "auto", meta: dict | None = None
) -> Samples:
    """Sample ``surface`` on a grid over ``domain`` (normalised) with local frames."""
    sign = normal_sign(surface, normal)
    uv = grid_uv(surface, domain, nu, nv)
    geo = local_geometry(surface, uv[:, 0], uv[:, 1], sign)
    info = {
        "units": "mm",
        "normal_sign": float(sign),
        "domain": [list(d) for d in domain],
        "degenerate_points": int(np.count_nonzero(geo.degenerate)),
    }
    info.update(meta or {})
    return Samples(
        uv=uv,
        points=geo.points,
        normals=geo.normals,
        k_max=geo.k_max,
        k_min=geo.k_min,
        frames=geo.frames,
        shape=(nu, nv),
        meta=info,
    )


def curvature_kinds(k_max: np.ndarray, k_min: np.ndarray, flat: float = FLAT_CURVATURE) -> dict:
    """Share of concave / convex / saddle / flat points (fractions summing to 1).

    concave: both κ ≥ −flat and one > flat (bends toward the tool); convex: both
    ≤ flat and one < −flat; saddle: κ_max > flat and κ_min < −flat; flat: both
    within ±flat.
    """
    pos = k_max > flat
    neg = k_min < -flat
    saddle = pos & neg
    concave = pos & ~neg
    convex = neg & ~pos
    flat_pts = ~pos & ~neg
    m = max(1, k_max.size)
    return {
        name: float(np.count_nonzero(mask)) / m
        for name, mask in (
            ("concave", concave),
            ("convex", convex),
            ("saddle", saddle),
            ("flat", flat_pts),
        )
    }


def summary(samples: Samples) -> dict:
    """The `sample --json` summary."""
    return {
        "points": samples.m,
        "grid": list(samples.shape),
        "k_max_range_per_mm": [float(samples.k_max.min()), float(samples.k_max.max())],
        "k_min_range_per_mm": [float(samples.k_min.min()), float(samples.k_min.max())],
        "curvature_kinds": curvature_kinds(samples.k_max, samples.k_min),
        "bbox_mm": [samples.points.min(axis=0).tolist(), samples.points.max(axis=0).tolist()],
        "degenerate_points": int(samples.meta.get("degenerate_points", 0)),
        "key": samples.meta.get("key", ""),
    }
