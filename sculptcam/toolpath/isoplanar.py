"""The iso-planar baseline (the paper's ref. [25], as §6 describes it).

Passes are the sections of the surface by parallel planes perpendicular to
the part X–Y plane, each containing the cutting direction β*. β* minimises the
average S-map PCR over the sample points (``PCR_avg(β) = mean_j PCR_j(β)``,
on a 1° grid of β over [0°, 360°); the sample grid is thinned to at most
`DIRECTION_SAMPLES` points, evenly in u and v). All passes are cut in the +β*
sense (the same one-way rule as the A-map plan, so the posture rule sees the
same feed senses).

Spacing, adapted per pass: from the stations of pass k, the maximum
step-over candidates toward the next side (`adjacent.candidates`: strip widths
of the tilted cutter, scallop h) give plane offsets
``Δc_j = m · (P_j^{k+1} − P_j^k)`` (m the planes' unit normal); the next plane
is at ``c_k + min_j Δc_j`` over the stations whose own strip does not already
reach the boundary (a section that meets the boundary before ΔW_j counts with
its offset extrapolated linearly to ΔW_j) — the largest spacing that keeps
every scallop of the pass below h, the boundary strips included. The first
plane is at ``c_min + w₀`` (w₀ the smallest strip
half-width, projected on m, over the samples within 2R of the ``c_min`` side),
the last one is placed where its strip reaches the far side (at most
``c_max``; planes continue until that one even when every station's strip
already reaches the boundary, since a corner between stations can stay
uncut). The stretches of the edges between pass ends that no strip reaches
are cut by edge passes (`adjacent.edge_passes`, run in the +β* sense). CC
points along each pass: the same step-forward rule as the A-map plan (τ, cap
2R); postures: the same §4.1 rule.
"""

from __future__ import annotations

import numpy as np

from sculptcam.errors import UnsafeError
from sculptcam.toolpath.adjacent import candidates, edge_passes
from sculptcam.toolpath.correct import step_forward
from sculptcam.toolpath.plan import PlanContext, station_index
from sculptcam.toolpath.posture import sample_axes, tangent_from_beta
from sculptcam.toolpath.smap import smaps_at
from sculptcam.toolpath.stripwidth import widths
from sculptcam.toolpath.surfwalk import cross, trace_sections, unit

DIRECTION_SAMPLES = 1600
BOUNDARY_SAMPLES = 400  # per edge, to find where a plane crosses the boundary
MAX_PASSES = 2000


def thinned(shape, limit: int = DIRECTION_SAMPLES) -> np.ndarray:
    """Indices of an evenly thinned u-major grid with at most ``limit`` points."""
    nu, nv = shape
    stride = max(1, int(np.ceil(np.sqrt(nu * nv / limit))))
    iu = np.arange(0, nu, stride)
    iv = np.arange(0, nv, stride)
    return (iu[:, None] * nv + iv[None, :]).ravel()


def best_direction(ctx: PlanContext, limit: int = DIRECTION_SAMPLES):
    """β* (radians) minimising the average PCR over the (thinned) sample points
    (the smallest β among ties).

    Returns
    -------
    beta : float; curve : (360,) average PCR per degree, 1/mm
    """
    smp = ctx.field.samples
    idx = thinned(smp.shape, limit) if smp.shape[0] * smp.shape[1] == smp.m else np.arange(smp.m)
    grid = np.radians(np.arange(360.0))
    total = np.zeros(grid.size)
    # the S-maps in batches (`smaps_at`: the same maps as one by one), summed in order
    for sm in smaps_at(ctx.field, smp.points[idx], smp.normals[idx], ctx.cutter.radius):
        total += sm.along(grid)
    curve = total / max(1, idx.size)
    # ties (within round-off, 1e-12 /mm: a plane's PCR is 0 in every direction) go
    # to the smallest β
    best = int(np.flatnonzero(curve <= curve.min() + 1e-12)[0])
    return float(grid[best]), curve


def _boundary_loop(ctx: PlanContext, n: int = BOUNDARY_SAMPLES) -> np.ndarray:
    (u0, u1), (v0, v1) = ctx.patch.bounds
    t = np.linspace(0.0, 1.0, n, endpoint=False)
    edges = [
        np.column_stack([u0 + t * (u1 - u0), np.full(n, v0)]),
        np.column_stack([np.full(n, u1), v0 + t * (v1 - v0)]),
        np.column_stack([u1 - t * (u1 - u0), np.full(n, v1)]),
        np.column_stack([np.full(n, u0), v1 - t * (v1 - v0)]),
    ]
    loop = np.concatenate(edges)
    return np.vstack([loop, loop[:1]])


def plane_crossings(ctx: PlanContext, loop, loop_pts, m: np.ndarray, c: float) -> np.ndarray:
    """Points (uv) where the plane m·x = c crosses the boundary loop (bisection on edges)."""
    g = loop_pts @ m - c
    i = np.flatnonzero(np.sign(g[:-1]) * np.sign(g[1:]) < 0)
    i = np.concatenate([i, np.flatnonzero(g[:-1] == 0)])
    if i.size == 0:
        return np.empty((0, 2))
    a, b = loop[i], loop[i + 1]
    ga = g[i]
    for _ in range(50):
        mid = 0.5 * (a + b)
        gm = ctx.patch.points(mid) @ m - c
        same = np.sign(gm) == np.sign(ga)
        a = np.where(same[:, None], mid, a)
        ga = np.where(same, gm, ga)
        b = np.where(same[:, None], b, mid)
    return 0.5 * (a + b)


def plane_pass(ctx: PlanContext, loop, loop_pts, m, d, c: float) -> list[np.ndarray]:
    """The pass(es) (uv polylines, in the +d sense) of the plane m·x = c."""
    cross = plane_crossings(ctx, loop, loop_pts, m, c)
    if len(cross) < 2:
        return []
    order = np.argsort(ctx.patch.points(cross) @ d, kind="stable")
    cross = cross[order]
    used = np.zeros(len(cross), dtype=bool)
    out = []
    span = float(np.ptp(loop_pts, axis=0).sum()) * 2 + 10.0
    for k in range(len(cross)):
        if used[k]:
            continue
        used[k] = True
        sec = trace_sections(
            ctx.patch, cross[k][None], m[None], d[None], span, 2.0 * ctx.trace_step
        )
        if sec.end[0] < 1e-6 or not sec.hit[0]:
            continue
        end_uv = sec.uv[0, -1]
        gap = np.linalg.norm(ctx.patch.points(cross) - ctx.patch.points(end_uv[None]), axis=1)
        used[int(np.argmin(gap))] = True
        s = sec.s[0]
        keep = np.concatenate([[True], np.diff(s) > 1e-12])
        out.append(step_forward(ctx, sec.uv[0][keep]))
    return out


def _edge_width(ctx: PlanContext, beta: float, m, near_mask, right: bool) -> float:
    """Smallest strip half-width toward an outer side, projected on m, over the samples
    near that side (the first/last plane's offset from the extreme)."""
    smp = ctx.field.samples
    near = np.flatnonzero(near_mask)
    f0 = tangent_from_beta(smp.normals[near], np.full(near.size, beta))
    ax0 = sample_axes(ctx.field, near, f0)
    b0 = unit(cross(smp.normals[near], f0))
    cos2 = np.sum(b0 * smp.frames[near, 0], axis=1) ** 2
    kb0 = smp.k_max[near] * cos2 + smp.k_min[near] * (1 - cos2)
    wl, wr = widths(ctx.cutter, smp.normals[near], f0, ax0, kb0, ctx.strip_scallop)
    return max(float(np.min((wr if right else wl) * np.abs(b0 @ m))), 1e-3)


def isoplanar_paths(ctx: PlanContext, beta: float | None = None, progress=None):
    """The iso-planar plan: a list of uv passes (in cutting order) and an info dict."""
    if beta is None:
        beta, _ = best_direction(ctx)
    d = np.array([np.cos(beta), np.sin(beta), 0.0])
    m = np.array([-np.sin(beta), np.cos(beta), 0.0])  # = Z × d: the left of the feed
    smp = ctx.field.samples
    loop = _boundary_loop(ctx)
    loop_pts = ctx.patch.points(loop)
    c_all = smp.points @ m
    c_min, c_max = (
        float(min(c_all.min(), (loop_pts @ m).min())),
        float(max(c_all.max(), (loop_pts @ m).max())),
    )
    w0 = _edge_width(ctx, beta, m, c_all <= c_min + 2 * ctx.cutter.radius, right=True)
    w1 = _edge_width(ctx, beta, m, c_all >= c_max - 2 * ctx.cutter.radius, right=False)
    c = min(c_min + w0, 0.5 * (c_min + c_max))
    passes = []
    for _ in range(MAX_PASSES):
        level = plane_pass(ctx, loop, loop_pts, m, d, c)
        passes.extend(level)
        if progress is not None:
            progress(len(passes))
        if not level:
            break
        gaps = []
        done_all = True
        for uv in level:
            st, _, limit = station_index(ctx, uv)
            cand = candidates(ctx, st, +1, max_step=limit)
            done = cand.reach <= cand.w_side * (1 + 1e-9) + 1e-9
            done_all &= bool(np.all(done))
            use = ~done
            if np.any(use):
                s = np.minimum(cand.dW, cand.reach)
                q = ctx.patch.points(cand.sections.at(s))
                # a section that meets the boundary before ΔW: extrapolate its offset
                scale = np.where(s > 1e-9, cand.dW / np.maximum(s, 1e-9), 1.0)
                gaps.append(np.min(((q - cand.points) @ m * scale)[use]))
        # every station's strip reaching the boundary is not enough: stations are up to
        # R/2 apart and a corner between them stays uncut, so the last plane is the one
        # one edge strip inside the far extreme
        if done_all and c >= c_max - w1 - 1e-9:
            break
        dc = min(gaps) if gaps else c_max - c
        if dc <= 1e-6:
            raise UnsafeError(
                f"iso-planar spacing collapsed at plane offset {c:.4f} mm (no step-over fits h)"
            )
        c_next = min(c + dc, c_max - w1)
        if c_next <= c + 1e-6:
            break
        c = c_next
    edges = edge_passes(ctx, passes, sense=d)
    passes = passes + edges
    info = {"beta_deg": round(float(np.degrees(beta)) % 360.0, 6), "edge_passes": len(edges)}
    return passes, info
