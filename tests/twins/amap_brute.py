"""Brute-force twin of the A-map: every posture, every point, no culling.

For each sample point and each (θ, λ) cell of the grid (or a denser one), the
tool is placed by the CL formula (`cutter.cl_point`, not the rotation model
the fast code uses) and every part and obstacle point is tested against the
whole cutter + holder: a part point is hit when it is more than ``tol``
inside; an obstacle point when it is within ``margin`` of the tool or inside
a tool cylinder grown by ``margin`` (`collision.tool_hit`). ML and LG are the
same closed forms as the fast map (they are not point tests); RG/GC labels
follow the same rule (a part point within `collision.near_radius` of the
contact is rear gouging). Slow on purpose: it is the reference the tests hold
the fast map to.
"""

from __future__ import annotations

import numpy as np

from sculptcam.amap.amap import GC, LG, ML, RG
from sculptcam.amap.collision import near_radius, tool_hit
from sculptcam.amap.gouge import curvature_tolerance, lg_mask
from sculptcam.amap.limits import ml_mask
from sculptcam.geometry.cutter import (
    Cutter,
    axial_coordinates,
    axis_from_posture,
    cl_point,
    signed_distance,
)


def brute_reasons(
    samples,
    cutter: Cutter,
    theta_deg,
    lambda_deg,
    tilt_range_deg,
    part_points,
    obstacle_points=None,
    *,
    tol: float = 1e-3,
    margin: float = 0.0,
    refine_points=None,
) -> np.ndarray:
    """Per-cell reasons (0 feasible, else ML/LG/RG/GC codes), shape (m, k, n).

    ``refine_points`` are tested against the cutting part (no holder) when
    within `collision.near_radius` of the contact, as rear gouging.
    """
    theta = np.radians(np.asarray(theta_deg, float))
    lam = np.radians(np.asarray(lambda_deg, float))
    part = np.asarray(part_points, float).reshape(-1, 3)
    obst = np.zeros((0, 3)) if obstacle_points is None else np.asarray(obstacle_points, float)
    pts = np.concatenate([part, obst])
    limit = np.concatenate([np.full(len(part), -tol), np.full(len(obst), margin)])
    is_part = np.arange(len(pts)) < len(part)
    r_near = near_radius(cutter, max(tol, margin))
    ml = ml_mask(samples.frames, lam, theta, tilt_range_deg)
    lg = lg_mask(cutter, samples.k_max, samples.k_min, lam, theta, curvature_tolerance(cutter, tol))
    reason = np.where(ml, np.where(lg, 0, LG), ML).astype(np.int8)
    extra = np.zeros((0, 3)) if refine_points is None else np.asarray(refine_points, float)
    for i in range(samples.m):
        P, n_, F = samples.points[i], samples.normals[i], samples.frames[i]
        rear = is_part & (np.linalg.norm(pts - P, axis=1) <= r_near)
        fine = extra[np.linalg.norm(extra - P, axis=1) <= r_near]
        for j in range(theta.size):
            axes = axis_from_posture(F, lam, theta[j])  # (n, 3)
            tips = cl_point(cutter, P, n_, axes)
            rho, z = axial_coordinates(pts[None], tips[:, None], axes[:, None])
            hit = tool_hit(cutter, rho, z, limit)
            hit_rg = (hit & rear).any(axis=1)
            if len(fine):
                sd = signed_distance(cutter, fine[None], tips[:, None], axes[:, None], holder=False)
                hit_rg |= (sd < -tol).any(axis=1)
            hit_gc = (hit & ~rear).any(axis=1)
            free = reason[i, j] == 0
            reason[i, j][free & hit_rg] = RG
            reason[i, j][free & ~hit_rg & hit_gc] = GC
    return reason
