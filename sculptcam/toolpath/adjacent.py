"""Adjacent passes from the current one (§5.2) and the overall algorithm (§5.3).

Sides: the feed f of a pass and its normal n define b = n × f, the pass's
*left* (+1); *right* is −b (−1). Passes keep the feed sense of the pass they
come from (all passes of a plan are cut in the same sense as the initial one).

Candidates (`candidates`): at every station P_k of the current pass (its CC
points, subdivided to ≤ ``ctx.station``), the instantaneous plane is the
plane through P_k ⟂ f_k (it holds Z_L and Z_L × f); the section of the surface
in it is marched toward the side. The candidate P_k^{i+1} is at the arclength
``ΔW_k = w_side(P_k) + w_back(P_k^{i+1})`` — the strip widths of
`stripwidth.widths`, solved by fixed-point iteration (`FIXED_POINT` rounds;
it converges in 2–3). Postures (ours, documented): w_side uses the axes the
pass is cut with (`plan.pass_geometry`, made continuous); w_back the narrower
of the §4.1 rule's posture at the candidate along the transported feed and
the current pass's axis carried over (the next pass is made continuous too and
its axes stay near this one's; with the rule's posture alone the strips were
over-estimated by up to 10× under the arch on the chair seat).

Boundary handling (ours, documented): a section that reaches the rectangle's
boundary before ΔW_k clips the candidate to the boundary point (so boundary
strips are cut, with the CC point on the edge); a station whose own strip
already reaches the boundary (section end ≤ w_side) is *done* and drops out,
and so is one whose next strip another pass already cuts (`Coverage`). The
remaining stations form runs of consecutive indices; each run is corrected
(RH/LH, `correct.rh_lh`, from the station of the run's least ΔW_k) with a
*local* lower bound (ours, documented): at each station the least ΔW_k within
`LOW_REACH` cutter radii along the pass, not the paper's ΔW_m over the whole
pass (on the chair seat one narrow spot, the convex bump, would otherwise
throttle loops 300 mm long to its step-over; docs/toolpaths.md); points that
would move backward along the feed are dropped, run ends next to the
boundary are extended along the pass (normal-plane march, `_extend`) until
the boundary or until ground another pass covers, and the result is
relocated by the step-forward correction (`correct.step_forward`). Each run
becomes a pass and a front for the next one; a side is finished when every
station is done. The extension is not capped: a pass meeting an edge at a
shallow angle needs ΔW / sin φ more each level, and a cap (4R, say) makes the
ends recede level by level and leave a corner uncut (40 × 80 mm of the chair
seat at 4R).

Edge passes (`edge_passes`, both strategies): passes that meet an edge
obliquely leave the ground between their ends on that edge uncut (wedges at
shallow crossings, notches at steep ones); the uncovered stretches of the edges
become passes along the edges, cut after the others.
"""

from __future__ import annotations

import multiprocessing as mp
import queue
from dataclasses import dataclass
from itertools import chain

import numpy as np
from scipy.spatial import cKDTree

from sculptcam.errors import SculptcamError, UnsafeError
from sculptcam.toolpath.correct import rh_lh, step_forward
from sculptcam.toolpath.plan import (
    FEED_REACH,
    PlanContext,
    known_station_geometry,
    pass_geometry,
    station_geometry,
    station_index,
)
from sculptcam.toolpath.posture import AROUND, axes_at
from sculptcam.toolpath.stripwidth import widths
from sculptcam.toolpath.surfwalk import Sections, cross, trace_sections, unit

FIXED_POINT = 4
MAX_PASSES = 2000
MIN_RUN = 2
PROBES = 6  # points between a strip's edge and the candidate tested for coverage
LOW_REACH = 2.0  # the corrections' lower bound: least ΔW_k within this many R along the pass


def stations(ctx: PlanContext, uv: np.ndarray) -> np.ndarray:
    """The pass's CC points plus uv-linear subdivisions so that no gap exceeds ``ctx.station``."""
    return station_index(ctx, uv)[0]


@dataclass(frozen=True)
class Candidates:
    """Candidate step-overs from the stations of a pass toward one side.

    uv, points, normals, feeds : (N, 2) / (N, 3), the stations
    w_side : (N,) strip half-width of the current pass on that side, mm
    dW : (N,) maximum step-over ΔW_k (scallop h), mm
    reach : (N,) arclength to the boundary along the section (inf if not reached), mm
    sections : Sections, toward the side, one row per station
    """

    uv: np.ndarray
    points: np.ndarray
    normals: np.ndarray
    feeds: np.ndarray
    w_side: np.ndarray
    dW: np.ndarray
    reach: np.ndarray
    sections: Sections


def strip_at(ctx: PlanContext, uv, points, normals, feeds, side: int, axes=None) -> np.ndarray:
    """Strip half-width on ``side`` (+1 left, −1 right) at points of a pass moving along
    ``feeds`` with tool ``axes`` (default: the §4.1 rule's posture), mm."""
    if axes is None:
        axes = axes_at(ctx.field, points, feeds, normals=normals)
    b = unit(cross(normals, feeds))
    kb = ctx.patch.normal_curvature(uv, b)
    return widths(ctx.cutter, normals, feeds, axes, kb, ctx.strip_scallop, sides=(side,))[0]


def candidates(
    ctx: PlanContext, uv: np.ndarray, side: int, feeds=None, max_step=None
) -> Candidates:
    """Maximum step-over candidates from the stations ``uv`` (N, 2) toward ``side`` (±1).

    A station on the rectangle's boundary (a pass end) is moved inside by 1e-4 of
    its segment first: a section started on an edge would run along the edge.
    """
    uv = np.array(uv, dtype=float)
    if len(uv) >= 2:
        lo, hi = ctx.patch.lo, ctx.patch.hi
        edge = np.any((uv <= lo + 1e-12) | (uv >= hi - 1e-12), axis=1)
        for i in np.flatnonzero(edge):
            j = i + 1 if i + 1 < len(uv) else i - 1
            uv[i] = ctx.patch.clip(uv[i] + 1e-4 * (uv[j] - uv[i]))
    geo = pass_geometry(ctx, uv, reach=FEED_REACH, max_step=max_step)
    pts, nrm = geo["cc"], geo["normal"]
    f = geo["feed"] if feeds is None else feeds
    # the pass is cut with its continuous axes (plan.pass_geometry), not the bare rule's
    w_side = strip_at(ctx, uv, pts, nrm, f, side, geo["axis"])
    b = unit(cross(nrm, f))
    length = 2.2 * ctx.cutter.radius + 1.0
    sec = trace_sections(ctx.patch, uv, f, side * b, length, ctx.trace_step)
    reach = np.where(sec.hit, sec.end, np.inf)
    s = np.minimum(2.0 * w_side, sec.end)
    dW = s
    for _ in range(FIXED_POINT):
        uvq = sec.at(s)
        gq = ctx.patch.local(uvq)
        fq = unit(f - np.sum(f * gq["n"], axis=1, keepdims=True) * gq["n"])
        # the next pass's axes are made continuous too, and stay near this pass's
        # (neighbouring passes see similar A-maps): its strip is the narrower of the
        # rule's posture and this pass's axis carried over
        w_rule = strip_at(ctx, uvq, gq["S"], gq["n"], fq, -side)
        w_kept = strip_at(ctx, uvq, gq["S"], gq["n"], fq, -side, geo["axis"])
        dW = w_side + np.minimum(w_rule, w_kept)
        s = np.minimum(dW, sec.end)
    return Candidates(uv, pts, nrm, f, w_side, dW, reach, sec)


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """Maximal runs [a, b) of True in ``mask``."""
    out, start = [], None
    for i, v in enumerate(mask):
        if v and start is None:
            start = i
        elif not v and start is not None:
            out.append((start, i))
            start = None
    if start is not None:
        out.append((start, len(mask)))
    return out


def pass_discs(ctx: PlanContext, uv_pass: np.ndarray):
    """The discs a pass's strips cover (`Coverage`): centres (N, 3) at its stations and
    radii min(w_left, w_right) (N,), or None for a pass of fewer than two stations.
    Remembered in the context (a pure function of it and ``uv_pass``: a pass joins the
    plan's coverage and again the edge passes' one)."""
    uv_pass = np.asarray(uv_pass)
    key = ("pass_discs", uv_pass.dtype.str, uv_pass.shape, uv_pass.tobytes())
    if key in ctx.memo:
        return ctx.memo[key]
    st, _, limit = station_index(ctx, uv_pass)
    discs = None
    if len(st) >= 2:
        geo = pass_geometry(ctx, st, reach=FEED_REACH, max_step=limit)
        wl = strip_at(ctx, st, geo["cc"], geo["normal"], geo["feed"], +1, geo["axis"])
        wr = strip_at(ctx, st, geo["cc"], geo["normal"], geo["feed"], -1, geo["axis"])
        r = np.minimum(wl, wr)
        r.flags.writeable = False
        discs = (geo["cc"], r)
    ctx.memo[key] = discs
    return discs


class Coverage:
    """Discs (centre, radius) the accepted passes' strips cover, with their pass ids.

    A pass contributes its stations with radius min(w_left, w_right) there
    (conservative: the strip is at least that wide on both sides).
    """

    def __init__(self):
        self._pts: list[np.ndarray] = []
        self._r: list[np.ndarray] = []
        self._id: list[np.ndarray] = []
        self._tree = None
        self._all = None

    def add(self, ctx: PlanContext, uv_pass: np.ndarray, pass_id: int) -> None:
        discs = pass_discs(ctx, uv_pass)
        if discs is not None:
            self._append(discs[0], discs[1], np.full(len(discs[0]), pass_id))

    def _append(self, pts: np.ndarray, r: np.ndarray, ids: np.ndarray) -> None:
        """Add the discs (centres ``pts``, radii ``r``, pass ``ids``) of one pass."""
        self._pts.append(pts)
        self._r.append(r)
        self._id.append(ids)
        P = np.concatenate(self._pts)
        self._all = (P, np.concatenate(self._r), np.concatenate(self._id))
        self._tree = cKDTree(P)

    def copy(self) -> Coverage:
        """A coverage with the same discs (the arrays shared: they are never written)."""
        out = Coverage()
        out._take(self)
        return out

    def _take(self, other: Coverage) -> None:
        """Hold ``other``'s discs (its lists copied, the arrays and tree shared)."""
        self._pts, self._r, self._id = list(other._pts), list(other._r), list(other._id)
        self._tree, self._all = other._tree, other._all

    def covered(self, points: np.ndarray, exclude: int) -> np.ndarray:
        """Whether each point lies in a disc of a pass other than ``exclude``."""
        out = np.zeros(len(points), dtype=bool)
        if self._tree is None:
            return out
        P, r, ids = self._all
        lists = self._tree.query_ball_point(points, float(r.max()))
        sizes = np.fromiter(map(len, lists), dtype=int, count=len(lists))
        if not sizes.any():
            return out
        # every (point, disc) pair at once: the same distances row by row (the lists
        # joined in order without an array per point)
        idx = np.fromiter(chain.from_iterable(lists), dtype=int, count=int(sizes.sum()))
        owner = np.repeat(np.arange(len(points)), sizes)
        ok = (ids[idx] != exclude) & (
            np.linalg.norm(P[idx] - np.asarray(points)[owner], axis=1) <= r[idx]
        )
        out[owner[ok]] = True
        return out


def _extend(
    ctx: PlanContext,
    uv_end: np.ndarray,
    uv_inner: np.ndarray,
    coverage: Coverage | None = None,
    exclude: int = -1,
) -> np.ndarray:
    """Points from ``uv_end`` onward (away from ``uv_inner``) to the boundary, excluding
    ``uv_end``; empty if it is already on the boundary.

    The normal-plane march continues until the boundary (at most the samples'
    bounding-box diagonal): a pass that meets an edge at a shallow angle needs
    an extension of ΔW / sin(angle), which grows from pass to pass. It stops
    earlier where it enters ground another pass already covers (``coverage``,
    ignoring pass ``exclude``), and where it would turn back against the pass's
    end direction; the points up to there are kept.
    """
    if not ctx.patch.inside(uv_end[None], tol=-1e-12)[0]:
        return np.empty((0, 2))
    g = ctx.patch.local(np.vstack([uv_end, uv_inner]))
    n0 = g["n"][0]
    d = g["S"][0] - g["S"][1]
    d = unit(d - (d @ n0) * n0)
    plane_n = unit(cross(n0, d))
    pts = ctx.field.samples.points
    span = float(np.linalg.norm(pts.max(axis=0) - pts.min(axis=0)))
    sec = trace_sections(ctx.patch, uv_end[None], plane_n[None], d[None], span, ctx.trace_step)
    s = sec.s[0]
    k_end = int(np.searchsorted(s, sec.end[0] - 1e-12))
    every = max(1, int(round(1.0 / ctx.trace_step)))
    idx = list(range(every, k_end, every)) + [k_end]
    if k_end < 1:
        return np.empty((0, 2))
    uv = sec.uv[0][idx]
    if coverage is not None and len(uv):
        cov = coverage.covered(ctx.patch.points(uv), exclude)
        if cov.any():
            uv = uv[: int(np.argmax(cov)) + 1]
    return uv


def next_passes(
    ctx: PlanContext,
    uv_pass: np.ndarray,
    side: int,
    coverage: Coverage | None = None,
    pass_id: int = -1,
) -> list[np.ndarray]:
    """The adjacent pass(es) of ``uv_pass`` on ``side`` (an empty list when it is done).

    coverage : Coverage or None, the strips of the passes accepted so far; a station
        whose next strip is already cut by another pass (just beyond its own strip
        and at the candidate) is done, so fronts from different passes do not
        overlap. ``pass_id`` is the current pass's id in it.
    """
    st, _, limit = station_index(ctx, uv_pass)
    if len(st) < 2:
        return []
    cand = candidates(ctx, st, side, max_step=limit)
    at_edge = cand.reach <= cand.w_side * (1 + 1e-9) + 1e-9
    done = at_edge.copy()
    if coverage is not None:
        # the next strip is cut already when every probe between just beyond this
        # strip and the candidate is (two probes missed pockets where fronts meet)
        lo_p = np.minimum(1.05 * cand.w_side, cand.sections.end)
        hi_p = np.maximum(np.minimum(cand.dW, cand.reach), lo_p)
        covered = np.ones(len(st), dtype=bool)
        for f in np.linspace(0.0, 1.0, PROBES):
            q = ctx.patch.points(cand.sections.at(lo_p + f * (hi_p - lo_p)))
            covered &= coverage.covered(q, pass_id)
        done |= covered
    passes = []
    for a, b in _runs(~done):
        if b - a < MIN_RUN:
            continue
        dW = cand.dW[a:b]
        reach = cand.reach[a:b]
        hi = np.minimum(dW, reach)
        clipped = dW > reach
        pool = np.flatnonzero(~clipped) if np.any(~clipped) else np.arange(b - a)
        m = int(pool[np.argmin(hi[pool])])
        # the corrections' lower bound: the least step-over within LOW_REACH cutter
        # radii along the pass, where the paper takes ΔW_m over the whole run (see the
        # module docstring); stations clipped at the boundary do not lower their
        # neighbours' bound, as m is not taken among them
        near = local_minimum(
            cand.points[a:b], np.where(clipped, np.inf, hi), LOW_REACH * ctx.cutter.radius
        )
        lo = np.minimum(near, hi)
        sub = Sections(
            cand.sections.s[a:b],
            cand.sections.uv[a:b],
            cand.sections.points[a:b],
            cand.sections.end[a:b],
            cand.sections.hit[a:b],
        )

        def normals_at(uv):
            return ctx.patch.local(np.atleast_2d(uv))["n"]

        s = rh_lh(ctx, sub, lo, hi, m, normals_at)
        uv_new = sub.at(s)
        # drop points that would move backward along the feed
        P = ctx.patch.points(uv_new)
        keep = [0]
        for k in range(1, len(P)):
            if (P[k] - P[keep[-1]]) @ cand.feeds[a + k] > 1e-3:
                keep.append(k)
        uv_new = uv_new[keep]
        if len(uv_new) < 2:
            continue
        # extend to the boundary only where the run ends next to the boundary
        head_edge = a == 0 or at_edge[a - 1]
        tail_edge = b == len(st) or at_edge[b]
        empty = np.empty((0, 2))
        head = _extend(ctx, uv_new[0], uv_new[1], coverage, pass_id)[::-1] if head_edge else empty
        tail = _extend(ctx, uv_new[-1], uv_new[-2], coverage, pass_id) if tail_edge else empty
        poly = np.concatenate([head, uv_new, tail])
        passes.append(step_forward(ctx, poly))
    return passes


def local_minimum(points: np.ndarray, values: np.ndarray, reach: float) -> np.ndarray:
    """min of ``values`` over the stations within ``reach`` mm of arclength along the
    polyline ``points`` (n, 3) of each station (itself included)."""
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))])
    lo = np.searchsorted(s, s - reach, side="left")
    hi = np.searchsorted(s, s + reach, side="right")
    return np.array([values[i:j].min() for i, j in zip(lo, hi, strict=True)])


def _edge_walk(
    ctx: PlanContext, uv_end, feed, sense: float, coverage: Coverage, exclude: int, own: float
):
    """The stretch of the rectangle edge through ``uv_end`` (not a corner) that another
    pass's strip does not cover, walking the way whose surface tangent has
    ``sense · (tangent · feed) ≥ 0`` from ``uv_end`` to the first covered point (or the
    corner).

    The stretch begins where the pass's own cut around its end stops reaching
    (``own`` mm from it, `end_reach`); None when no point before the first
    covered one is bare.

    Returns
    -------
    None, or (edge, a, b): edge (fixed coordinate index, its value) and the free
    coordinate's interval [a, b] (a ≤ b).
    """
    lo, hi = ctx.patch.lo, ctx.patch.hi
    scale = 1e-9 * np.maximum(1.0, np.abs(ctx.patch.bounds).max(axis=1))
    on = [(j, float(lo[j])) for j in (0, 1) if uv_end[j] <= lo[j] + scale[j]]
    on += [(j, float(hi[j])) for j in (0, 1) if uv_end[j] >= hi[j] - scale[j]]
    if len(on) != 1:  # inside, or a corner
        return None
    fixed, value = on[0]
    free = 1 - fixed
    g = ctx.patch.local(uv_end[None])
    tangent = g["Sv"][0] if free == 1 else g["Su"][0]
    direction = 1.0 if sense * float(tangent @ feed) >= 0 else -1.0
    stop = hi[free] if direction > 0 else lo[free]
    length = float(np.linalg.norm(tangent)) * abs(stop - uv_end[free])
    if length < ctx.trace_step:
        return None
    g0 = ctx.patch.points(uv_end[None])[0]

    def walk(span_uv: float, step: float):
        """Samples t (k,) of the free coordinate from uv_end over span_uv, ~step mm apart;
        index of the first one another pass covers (or k); which before it are bare."""
        k = max(2, int(np.ceil(float(np.linalg.norm(tangent)) * abs(span_uv) / step)))
        t = uv_end[free] + span_uv * np.arange(1, k + 1) / k
        uv = np.empty((k, 2))
        uv[:, fixed] = value
        uv[:, free] = t
        pts = ctx.patch.points(uv)
        others = coverage.covered(pts, exclude)
        stop_at = int(np.argmax(others)) if others.any() else k
        # bare: beyond the pass's own cut around its end, before another pass's strip
        bare = np.linalg.norm(pts[:stop_at] - g0, axis=1) > own * (1 + 1e-9) + 1e-9
        return t, stop_at, bare

    t, stop_at, bare = walk(stop - uv_end[free], 0.5 * ctx.trace_step)
    if not bare.any() and 0 < stop_at < len(t):
        # a gap shorter than the samples hides between them: look again, finely, up to
        # the first covered sample
        t, stop_at, bare = walk(t[stop_at] - uv_end[free], 0.01)
    if not bare.any():
        return None
    first = int(np.argmax(bare))
    # the stretch overlaps the covered ground at both ends by one sample
    t = t[max(first - 1, 0) : min(stop_at + 1, len(t))]
    start = uv_end[free] if first == 0 else t[0]
    a, b = sorted((float(start), float(t[-1])))
    if b - a <= 0:
        return None
    return (fixed, value), a, b


def end_reach(ctx: PlanContext, uv: np.ndarray) -> np.ndarray:
    """How far the cut reaches along the feed beyond a pass's first and last CC point, mm (2,).

    The cutter at an end, seen across the feed (view along n × f), cuts within h
    of the surface over the strip half-widths of `stripwidth.widths` with the
    roles of feed and cross-feed exchanged; the smaller of the two (ahead,
    behind) is taken. Exact for a ball end (√(2Rh − h²)) and an untilted flat or
    fillet end; for a tilted cutter it is the short reach of its corner ahead.
    """
    # the written pass's end postures: `finish_pass` only inserts rows between them
    geo, _ = station_geometry(ctx, uv, around=AROUND)
    idx = [0, -1]
    n, f, V = geo["normal"][idx], geo["feed"][idx], geo["axis"][idx]
    b = unit(cross(n, f))
    kf = ctx.patch.normal_curvature(geo["uv"][idx], f)
    wl, wr = widths(ctx.cutter, n, b, V, kf, ctx.strip_scallop)
    return np.minimum(wl, wr)


def edge_passes(ctx: PlanContext, passes: list[np.ndarray], sense=None) -> list[np.ndarray]:
    """Passes along the rectangle's edges that cut the boundary strips the other passes
    leave between their ends (see the module docstring).

    A pass that meets an edge at an angle φ leaves, between its end and the next
    pass's end on that edge, ground that neither strip reaches: a wedge up to
    ΔW wide and ΔW / tan φ long at a shallow crossing, a notch at a steep one.
    From every pass end on an edge, the edge is walked both ways up to the
    first point another pass's strip covers (`Coverage`, its conservative discs); those stretches,
    merged per edge where they overlap or lie within R of each other, become
    passes along the edge (CC points on the edge, relocated by `step_forward`),
    cut after the others. Every point of such a stretch lies between the edge
    and a pass whose ends enclose it, at most that pass's spacing away.

    sense : (3,) or None, the direction the edge passes should run along (the
        plan's main feed); default: the direction of increasing parameter.
    """
    coverage = Coverage()
    for i, uv in enumerate(passes):
        coverage.add(ctx, uv, i)
    stretches: dict[tuple[int, float], list[tuple[float, float]]] = {}
    for i, uv in enumerate(passes):
        if len(uv) < 2:
            continue
        P = ctx.patch.points(uv[[0, 1, -2, -1]])
        own = end_reach(ctx, uv)
        for j, (end, feed) in enumerate(((uv[0], P[1] - P[0]), (uv[-1], P[3] - P[2]))):
            # both ways along the edge: the feed's sense finds the wedges, the other
            # way a corner beyond the outermost pass (where no bare point exists,
            # the neighbour's strip meets this end's reach and nothing is added)
            for s in (-1.0, +1.0):
                found = _edge_walk(ctx, end, feed, s, coverage, i, float(own[j]))
                if found is not None:
                    stretches.setdefault(found[0], []).append(found[1:])
    out = []
    for (fixed, value), pieces in sorted(stretches.items()):
        free = 1 - fixed
        pieces.sort()
        merged = [list(pieces[0])]
        for a, b in pieces[1:]:
            probe = np.zeros((1, 2))
            probe[0, fixed], probe[0, free] = value, merged[-1][1]
            g = ctx.patch.local(probe)
            speed = float(np.linalg.norm(g["Sv"][0] if free == 1 else g["Su"][0]))
            if (a - merged[-1][1]) * speed <= ctx.cutter.radius:
                merged[-1][1] = max(merged[-1][1], b)
            else:
                merged.append([a, b])
        for a, b in merged:
            uv = np.zeros((2, 2))
            uv[:, fixed] = value
            uv[:, free] = (a, b)
            if sense is not None:
                P = ctx.patch.points(uv)
                if float((P[1] - P[0]) @ sense) < 0:
                    uv = uv[::-1]
            n = max(2, int(np.ceil(abs(b - a) * 4)))  # straight in uv: a few nodes suffice
            uv = uv[0] + (uv[1] - uv[0]) * np.linspace(0, 1, n)[:, None]
            out.append(step_forward(ctx, uv))
    return out


def propagate(
    ctx: PlanContext,
    uv_initial: np.ndarray,
    side: int,
    coverage: Coverage | None = None,
    initial_id: int = 0,
    progress=None,
    each=None,
):
    """All passes on one side of the initial pass, in the order generated.

    coverage : Coverage or None, shared by both sides (updated with every new pass;
        the initial pass must already be in it under ``initial_id``).
    each : callable(uv) or None, called with every new pass once it is in the coverage.

    Returns
    -------
    list of (level, uv (n, 2)) with level 1 for the initial pass's neighbours.
    """
    out = []
    front = [(1, uv_initial, initial_id)]
    while front:
        level, uv, pid = front.pop(0)
        for new in next_passes(ctx, uv, side, coverage, pid):
            new_id = (initial_id + 1 + len(out)) * 2 + (side > 0)
            if coverage is not None:
                coverage.add(ctx, new, new_id)
            out.append((level, new))
            front.append((level + 1, new, new_id))
            if each is not None:
                each(new)
            if progress is not None:
                progress(len(out))
            if len(out) > MAX_PASSES:
                raise UnsafeError(
                    f"more than {MAX_PASSES} passes on one side: the step-over collapsed "
                    "(check the scallop tolerance and the cutter)"
                )
    return out


class _Recording(Coverage):
    """A coverage that logs every disc set added and every `covered` answer, in
    order (`both_sides`: replayed on the coverage the sequential plan would have
    had)."""

    def __init__(self, start: Coverage):
        super().__init__()
        self._take(start)
        self.log: list[tuple] = []

    def _append(self, pts, r, ids) -> None:
        super()._append(pts, r, ids)
        self.log.append(("add", pts, r, ids))

    def covered(self, points: np.ndarray, exclude: int) -> np.ndarray:
        out = super().covered(points, exclude)
        self.log.append(("covered", np.array(points, dtype=float), exclude, out.copy()))
        return out


def replay(coverage: Coverage, log: list[tuple]) -> bool:
    """Apply ``log`` (`_Recording`) to ``coverage``: its disc sets added in order, each
    logged query asked again in between; whether every answer is the logged one.
    ``coverage`` then holds the logged discs too (when the answers agree)."""
    for entry in log:
        if entry[0] == "add":
            coverage._append(*entry[1:])
        elif not np.array_equal(coverage.covered(entry[1], entry[2]), entry[3]):
            return False
    return True


#: seconds the worker waits for the next pass to write (`both_sides`'s ``meanwhile``)
_POLL = 0.005
#: niceness the worker adds for ``meanwhile`` (work this process would otherwise do
#: later: on a loaded machine it should not slow the right side down)
_NICE = 5


def _left_worker(ctx, uv0, coverage, initial_id, meanwhile, inbox, stop):
    """The left side planned on the coverage of the initial pass alone (`both_sides`);
    then ``meanwhile`` applied to the initial pass, the left side's passes and the
    passes the parent sends (with their station geometry, `plan.known_station_geometry`,
    not computed twice), until it says stop. Returns None (the side failed), or the
    side, the coverage log, the new memory and how many passes it took from the inbox."""
    import os

    known = set(ctx.memo)
    taken = 0
    rec = _Recording(coverage)
    try:
        left = propagate(ctx, uv0, +1, rec, initial_id)
    except SculptcamError:
        # planned without the right side's passes, the side may fail where the
        # sequential plan does not: that plan decides (and raises it, if it is real)
        return None
    if meanwhile is not None:
        try:
            os.nice(_NICE)
        except OSError:
            pass
        try:
            for uv in [uv0] + [uv for _, uv in left]:
                if stop.is_set():
                    break
                meanwhile(uv)
            while not stop.is_set():
                try:
                    uv, entry = inbox.get(timeout=_POLL)
                except queue.Empty:
                    continue
                taken += 1
                if entry is not None:
                    ctx.memo.setdefault(*entry)
                    known.add(entry[0])  # the parent has it
                meanwhile(uv)
        except SculptcamError:  # whatever it left undone is done later, in the parent
            pass
    memo = {k: v for k, v in ctx.memo.items() if k not in known}
    return left, rec.log, memo, taken


def both_sides(
    ctx: PlanContext, uv0: np.ndarray, coverage: Coverage, initial_id: int = 0, meanwhile=None
):
    """``(right, left)``: `propagate` on the right (−1), then on the left (+1), sharing
    ``coverage`` (which holds the initial pass) — the sequential plan, to the bit.

    With two cores, the left side is planned meanwhile in a forked worker on a
    copy of the coverage without the right side's passes, logging every coverage
    query (`_Recording`). The right side done, the log is replayed on the real
    coverage (`replay`: the left side's discs added in their order, each query
    asked again): the left side sees the coverage only through those answers, so
    when all of them agree its passes are the sequential plan's; otherwise (or
    if the worker failed) the left side is planned again here. The worker's
    pass geometries join the context's memory (`plan.pass_geometry`).

    meanwhile : callable(uv) or None, work on single passes that only leaves
        results in the context's memory (`plan.remember_pieces`: the passes written).
        The left side done (it is the shorter one on the chair seat), the worker
        applies it to the initial pass, its own passes and each right-side pass as
        this process plans it, until the right side is done; what it finished joins
        the context's memory with the geometries. Serially it is not called.
    """
    from sculptcam.parallel import Background, can_fork

    if not can_fork(ctx.workers):
        right = propagate(ctx, uv0, -1, coverage, initial_id)
        return right, propagate(ctx, uv0, +1, coverage, initial_id)
    fork = mp.get_context("fork")
    inbox, stop = (fork.Queue(), fork.Event()) if meanwhile is not None else (None, None)

    sent = [0]

    def each(uv):  # a right-side pass, with its station geometry, to the worker
        inbox.put((uv, known_station_geometry(ctx, uv)))
        sent[0] += 1

    try:
        left_side = Background(
            _left_worker,
            ctx,
            uv0,
            coverage.copy(),
            initial_id,
            meanwhile,
            inbox,
            stop,
            what="paths: the left side",
        )
        try:
            right = propagate(
                ctx, uv0, -1, coverage, initial_id, each=None if inbox is None else each
            )
        finally:
            if stop is not None:
                stop.set()
        spec = left_side.result()
        if inbox is not None:
            # the passes the worker did not take: read here, so that the queue's
            # feeder thread is not left blocked on a full pipe
            try:
                for _ in range(sent[0] - (0 if spec is None else spec[3])):
                    inbox.get(timeout=10.0)
            except queue.Empty:
                pass
    finally:
        if inbox is not None:
            inbox.cancel_join_thread()
            inbox.close()
    if spec is not None:
        left, log, memo, _ = spec
        for k, v in memo.items():
            ctx.memo.setdefault(k, v)
        trial = coverage.copy()
        if replay(trial, log):
            coverage._take(trial)
            return right, left
    return right, propagate(ctx, uv0, +1, coverage, initial_id)
