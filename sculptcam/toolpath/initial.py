"""The initial tool path (§5.1 of the paper).

From a start point on the boundary of the machining rectangle: at the current
CC point P_i the S-map gives the direction of minimum PCR — searched within
±90° of the previous direction (at the start: within ±`START_HALF_WIDTH` of
the inward direction, so the path enters the domain); the next CC point is on
the normal section along that direction (the plane through P_i containing the
normal and the direction's tangent) at the largest step whose chord stays
within τ of the section (`surfwalk.longest_chord`, capped at 2R, see
`plan`); repeat until the section reaches the boundary, where the path ends
exactly on it.

Start-point rule (ours, documented): candidates on each of the four edges at
``(i + ½) / START_PER_EDGE`` of its length; from each, the whole initial path
is generated and its postures evaluated (`plan.finish_pass`); the start is
the candidate whose path has the smallest average PCR (Σ|ΔV| / Σ|ΔP|) among
the paths at least half as long as the longest candidate (so a short corner
cut cannot win by being short) and ending on the boundary (a path that
circles for 4 bounding-box diagonals is abandoned); ties go to the longer
path, then to the candidate order (edges u0, u1, v0, v1).
"""

from __future__ import annotations

import numpy as np

from sculptcam.parallel import pmap
from sculptcam.toolpath.plan import PlanContext, finish_pass
from sculptcam.toolpath.posture import beta_of, tangent_from_beta
from sculptcam.toolpath.smap import smap_at
from sculptcam.toolpath.surfwalk import cross, longest_chord, trace_sections, unit

START_PER_EDGE = 5
START_HALF_WIDTH = np.radians(80.0)
MAX_POINTS = 2000


def boundary_starts(ctx: PlanContext, per_edge: int = START_PER_EDGE):
    """Candidate start points and their inward parameter directions.

    Returns
    -------
    uv : (4 · per_edge, 2) float; inward : (4 · per_edge, 2) float (unit in uv)
    """
    (u0, u1), (v0, v1) = ctx.patch.bounds
    f = (np.arange(per_edge) + 0.5) / per_edge
    us, vs = u0 + f * (u1 - u0), v0 + f * (v1 - v0)
    uv = np.concatenate(
        [
            np.column_stack([np.full(per_edge, u0), vs]),
            np.column_stack([np.full(per_edge, u1), vs]),
            np.column_stack([us, np.full(per_edge, v0)]),
            np.column_stack([us, np.full(per_edge, v1)]),
        ]
    )
    inward = np.repeat(np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]]), per_edge, 0)
    return uv, inward


def trace_initial(ctx: PlanContext, uv_start: np.ndarray, inward_uv: np.ndarray) -> np.ndarray:
    """The initial path from one boundary start point.

    Returns
    -------
    uv : (n, 2) float, CC points, knot domain; the last one on the boundary.
    """
    patch = ctx.patch
    R = ctx.cutter.radius
    uv = np.asarray(uv_start, dtype=float)
    g = patch.local(uv[None])
    inward_uv = np.ravel(inward_uv)
    inward3 = unit(g["Su"][0] * inward_uv[0] + g["Sv"][0] * inward_uv[1])
    center, half = float(beta_of(inward3)), START_HALF_WIDTH
    out = [uv]
    pts = ctx.field.samples.points
    cap = 4.0 * float(np.linalg.norm(pts.max(axis=0) - pts.min(axis=0)))
    travelled = 0.0
    for _ in range(MAX_POINTS):
        g = patch.local(uv[None])
        P, n = g["S"][0], g["n"][0]
        sm = smap_at(ctx.field, P, n, R)
        beta, _ = sm.best(center=center, half_width=half)
        t = tangent_from_beta(n, np.array(beta))
        plane_n = unit(cross(n, t))[None]
        sec = trace_sections(patch, uv[None], plane_n, t[None], ctx.max_step, ctx.trace_step)
        end = float(sec.end[0])
        if end < 1e-6:
            break
        row_s, row_p = sec.s[0], sec.points[0]
        keep = np.concatenate([[True], np.diff(row_s) > 1e-12])

        def endpoint(x, sec=sec):
            return patch.points(sec.at(np.array([x])))[0]

        row_n = patch.local(sec.uv[0][keep])["n"] if ctx.inward is not None else None
        step = longest_chord(
            row_p[keep], row_s[keep], endpoint, ctx.profile, end, normals=row_n, inward=ctx.inward
        )
        step = max(step, min(ctx.trace_step, end))
        uv_next = sec.at(np.array([step]))[0]
        out.append(uv_next)
        moved = patch.points(uv_next[None])[0] - P
        center, half = float(beta_of(moved)), np.pi / 2
        uv = uv_next
        travelled += float(np.linalg.norm(moved))
        if sec.hit[0] and step >= end - 1e-9:
            break
        if travelled > cap:  # circling inside the domain: give up on this start
            break
    return np.array(out)


def average_pcr(geom: dict) -> float:
    """Σ|ΔV| / Σ|ΔP| of one pass (Eq. 1 summed), 1/mm."""
    dP = np.linalg.norm(np.diff(geom["cc"], axis=0), axis=1)
    dV = np.linalg.norm(np.diff(geom["axis"], axis=0), axis=1)
    total = float(dP.sum())
    return float(dV.sum()) / total if total > 0 else 0.0


def initial_path(ctx: PlanContext, per_edge: int = START_PER_EDGE):
    """The initial path from the best start (see the module docstring).

    Returns
    -------
    uv : (n, 2) float, its CC points; info : dict (start index, candidates' lengths and PCRs)
    """
    starts, inward = boundary_starts(ctx, per_edge)

    def candidate(k):
        uv = trace_initial(ctx, starts[k], inward[k][None])
        geom = finish_pass(ctx, uv) if len(uv) >= 2 else None
        if geom is None:
            return uv, 0.0, np.inf
        length = float(np.linalg.norm(np.diff(geom["cc"], axis=0), axis=1).sum())
        return uv, length, average_pcr(geom)

    paths, lengths, pcrs = (
        list(x)
        for x in zip(
            *pmap(candidate, range(len(starts)), workers=ctx.workers, first_here=True), strict=True
        )
    )
    lengths_a, pcrs_a = np.array(lengths), np.array(pcrs)
    on_edge = np.array([len(p) >= 2 and not ctx.patch.inside(p[-1:], tol=-1e-9)[0] for p in paths])
    pcrs_a = np.where(on_edge, pcrs_a, np.inf)  # a start whose path never reaches an edge loses
    ok = lengths_a >= 0.5 * lengths_a.max()
    score = np.where(ok, pcrs_a, np.inf)
    best = int(np.lexsort((np.arange(len(score)), -lengths_a, np.round(score, 12)))[0])
    info = {
        "start_index": best,
        "start_uv": [float(x) for x in starts[best]],
        "candidates": len(starts),
        "candidate_length_mm": [round(x, 3) for x in lengths],
        "candidate_avg_pcr_per_mm": [round(x, 6) if np.isfinite(x) else None for x in pcrs],
    }
    return paths[best], info
