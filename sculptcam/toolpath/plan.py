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
from sculptcam.toolpath.posture import CONTINUITY_STEP, PostureField, axes_at, continuous_axes
from sculptcam.toolpath.surfwalk import Patch, unit

FEED_REACH = 2  # stations either side for the feed at a station (smooths the planes)


@dataclass(frozen=True)
class PlanContext:
    """Inputs every planner reads.

    patch : Patch (machining rectangle, knot domain; normal sign)
    field : PostureField (samples + A-map)
    cutter : Cutter (geometry.cutter)
    tau : float, profile tolerance τ (chord deviation above the surface), mm
    scallop : float, scallop tolerance h, mm
    tau_in : float, the chord's tolerance below the surface (into the material:
        the convex stretches), mm; None means τ (the paper's symmetric rule)
    """

    patch: Patch
    field: PostureField
    cutter: Cutter
    tau: float
    scallop: float
    tau_in: float | None = None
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


def pass_geometry(ctx: PlanContext, uv: np.ndarray, reach: int = 1, max_step=None) -> dict:
    """CC points, normals, feeds and axes of a pass given by its parameters (n, 2).

    Axes: the §4.1 rule at each point (`posture.axes_at`), made continuous
    along the pass (`posture.continuous_axes`: no step of the rule larger than
    5° where a feasible posture nearer the previous axis exists).
    """
    g = ctx.patch.local(uv)
    pts, nrm = g["S"], g["n"]
    feeds = feeds_of(pts, nrm, reach)
    axes, nearest = axes_at(ctx.field, pts, feeds, normals=nrm, return_nearest=True)
    if max_step is None:
        max_step = CONTINUITY_STEP
    axes = continuous_axes(ctx.field, nearest, axes, max_step, normals=nrm)
    return {"uv": uv, "cc": pts, "normal": nrm, "feed": feeds, "axis": axes}


def station_index(ctx: PlanContext, uv: np.ndarray):
    """A pass's stations: its CC points plus uv-linear subdivisions so that no gap
    exceeds ``ctx.station``; the row of each CC point among them; and the continuity
    limit per station (`CONTINUITY_STEP` at every station. Dividing it among the
    stations of a CC step, so that neighbouring CC points stay within 5°, was
    measured on the chair seat: the A-map's 1° × 5° cells rarely hold a posture
    that close, the fallback steps add up to 16–20° anyway, and the A-map plan
    grew from 105 to 186 passes with more ground uncut).

    Returns
    -------
    stations (N, 2), rows (n,) int, max_step (N,) radians
    """
    uv = np.asarray(uv, dtype=float)
    pts = ctx.patch.points(uv)
    seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    pieces = np.maximum(1, np.ceil(seg / ctx.station).astype(int))
    parts = [uv[:1]]
    for i, k in enumerate(pieces):
        t = (np.arange(1, k + 1) / k)[:, None]
        parts.append(uv[i] * (1 - t) + uv[i + 1] * t)
    rows = np.concatenate([[0], np.cumsum(pieces)]).astype(int)
    limit = np.full(int(rows[-1]) + 1, CONTINUITY_STEP)
    return np.concatenate(parts), rows, limit


def station_geometry(ctx: PlanContext, uv: np.ndarray):
    """`pass_geometry` over a pass's stations (feeds from `FEED_REACH` stations either
    side, continuity limits of `station_index`): the postures the pass is cut with.

    Returns (stations geometry dict, rows of the CC points)."""
    st, rows, limit = station_index(ctx, uv)
    return pass_geometry(ctx, st, reach=FEED_REACH, max_step=limit), rows


def finish_pass(ctx: PlanContext, uv: np.ndarray) -> dict:
    """The written pass: CC points, normals, feeds, axes and CL (tool tip) points.

    Postures come from `pass_geometry` over the pass's *stations* (its CC points
    with subdivisions ≤ ``ctx.station``, feeds from two stations either side),
    read at the CC points: exactly the axes the strip widths were computed with
    when the next pass was placed (`adjacent.candidates`, `adjacent.Coverage`),
    so the scallop the plan promised is the one it cuts. (Over the CC points
    alone, up to 2R apart, the continuity rule's 5° steps and the feeds differ.)
    Upright points (λ = 0) are placed at the λ → 0⁺ limit toward the feed
    (`cutter.cl_point`'s ``lean``), so the tip never jumps by R − r_f.
    """
    geo, at = station_geometry(ctx, uv)
    out = {key: value[at] for key, value in geo.items()}
    out["uv"] = np.asarray(uv, dtype=float)
    out["cc"] = ctx.patch.points(out["uv"])
    out["cl"] = cl_point(ctx.cutter, out["cc"], out["normal"], out["axis"], lean=out["feed"])
    return out
