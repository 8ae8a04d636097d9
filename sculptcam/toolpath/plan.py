"""What every planner shares: the surface patch, the posture field, the cutter and
the tolerances (`PlanContext`), and turning a pass's parameters into CC points
with normals, feeds, tool axes and CL points (`finish_pass`).

Internal spacings (conventions, documented in `toolpath.stage` too):

- ``trace_step`` (0.25 mm): arclength step of plane-section marching and of
  the dense sampling the chord-deviation checks use.
- ``max_step`` (2R): the longest CC step. On flat regions τ allows any step;
  the cap is d₀'s upper bound, the distance over which the S-map judged the
  direction, so a longer step would leave the region the choice was made for.
- ``station`` (R/2): the current pass is sampled at its CC points, with extra
  stations so no two are further apart than this, before the next pass's
  candidate points are found (the paper uses CC points only; on flat regions
  those can be 2R apart, too sparse to control the scallop between them).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sculptcam.geometry.cutter import Cutter, cl_point
from sculptcam.toolpath.posture import PostureField, axes_at, continuous_axes
from sculptcam.toolpath.surfwalk import Patch, unit


@dataclass(frozen=True)
class PlanContext:
    """Inputs every planner reads.

    patch : Patch (machining rectangle, knot domain; normal sign)
    field : PostureField (samples + A-map)
    cutter : Cutter (geometry.cutter)
    tau : float, profile tolerance τ (chord deviation), mm
    scallop : float, scallop tolerance h, mm
    """

    patch: Patch
    field: PostureField
    cutter: Cutter
    tau: float
    scallop: float
    trace_step: float = 0.25

    @property
    def max_step(self) -> float:
        return 2.0 * self.cutter.radius

    @property
    def station(self) -> float:
        return 0.5 * self.cutter.radius


def feeds_of(points: np.ndarray, normals: np.ndarray, reach: int = 1) -> np.ndarray:
    """Unit feed directions along a pass: differences ``reach`` points either side
    (fewer near the ends), projected onto the tangent planes. (n, 3)."""
    n = len(points)
    if n < 2:
        return np.zeros_like(points)
    i = np.arange(n)
    d = points[np.minimum(i + reach, n - 1)] - points[np.maximum(i - reach, 0)]
    d = d - np.sum(d * normals, axis=1, keepdims=True) * normals
    return unit(d)


def pass_geometry(ctx: PlanContext, uv: np.ndarray, reach: int = 1) -> dict:
    """CC points, normals, feeds and axes of a pass given by its parameters (n, 2).

    Axes: the §4.1 rule at each point (`posture.axes_at`), made continuous
    along the pass (`posture.continuous_axes`: no step of the rule larger than
    5° where a feasible posture nearer the previous axis exists).
    """
    g = ctx.patch.local(uv)
    pts, nrm = g["S"], g["n"]
    feeds = feeds_of(pts, nrm, reach)
    axes, nearest = axes_at(ctx.field, pts, feeds, return_nearest=True)
    axes = continuous_axes(ctx.field, nearest, axes)
    return {"uv": uv, "cc": pts, "normal": nrm, "feed": feeds, "axis": axes}


def finish_pass(ctx: PlanContext, uv: np.ndarray) -> dict:
    """`pass_geometry` plus the CL (tool tip) points."""
    out = pass_geometry(ctx, uv)
    out["cl"] = cl_point(ctx.cutter, out["cc"], out["normal"], out["axis"])
    return out
