"""Compiled (numba) cut simulation and holder check, over a k-d tree of the points.

Why: on a chair-seat program (~356 000 poses, ~122 000 blades) the numpy
simulation spends its time in ~20 000 small vectorised calls (screens and
Newton iterations over a few hundred pairs each), and the numpy holder check
lists every point inside the holder through Python lists (a holder buried in
an obstacle holds ~8 000 samples at each of ~30 000 poses: minutes). Here
each pose walks a point tree (`build_tree`, `KdTree`) and tests only the
nodes that can matter:

* cut simulation (`cut`): a node is skipped when the cutting part's outside
  distance from its centre exceeds its radius plus the blade length (the
  distance is 1-Lipschitz, so no blade segment of the node can meet the
  solid); the blades of the other leaves get the remaining-segment screen
  and the exact line/cutter interval (`_cut_to`), one pose at a time against
  the heights left by all earlier poses.
* holder check (`holder_hits`): a node whose bounding ball lies outside
  every grown holder piece is skipped; one that lies inside exactly one
  piece (and outside the others) adds all its points to that piece's count
  at once, and is opened only while its depth bound can still beat the
  deepest point found so far. Counts, deepest depths and deepest points are
  those of the per-point definition (``collide._hits_numpy``); ties go to
  the lowest point index.

The cutter's profile (outside distance, line interval, axial coordinates)
is `geometry._profile`'s, shared with the other kernels. The kernels take
records: `KdTree` (the tree), `Blades` (the blades' state), `Stack` (the
holder pieces) and the cutter's `CutterRecord`. The numpy implementations
(`simulate.simulate` with ``kernel="numpy"``, ``collide._hits_numpy``) are
the references the tests compare these to.

Why a tree of its own rather than scipy's cKDTree: benchmarks/bench_tree.py
cuts the chair-seat verification's blades (122 430; the 282 573 of its
356 440 poses that can reach one) both ways, the poses in the same order. On
the two-core VM (load 4): the tree 3.5 s wall, 2.9 s CPU; a cKDTree
candidate search (``query_ball_point`` over each batch of poses' reach,
then the same per-blade screen and exact cut for every candidate) 4.6 s
wall, 4.4 s CPU (0.5 s of queries, 3.9 s testing 279 million candidate
pairs; the best of batches moving 0.25, 0.5 and 1 R), with the same heights
to the bit and the same 2 302 006 exact tests. The tree stays: it culls its
nodes by the cutting part's own outside distance, not the reach's capsule
around the whole axis, and the holder check needs its whole-node counts (a
holder buried in an obstacle holds thousands of points, which a candidate
list would test one by one).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from sculptcam.geometry import _profile as P
from sculptcam.geometry.cutter import CutterRecord

#: points per leaf of the point tree
LEAF = 8
#: margin (mm) of the whole-node inside/outside decisions of the holder check,
#: far above the rounding of the per-point test, far below any sampling step
_NODE_EPS = 1e-9
_STACK = 256


class KdTree(NamedTuple):
    """A balanced k-d tree of points in implicit layout (`build_tree`).

    points : (n, 3) float, mm, the points in tree order
    perm : (n,) int64, tree order → index of the point as given
    lo, hi : (nodes,) int64, each node's range of tree-order points
    centre : (nodes, 3) float, mm, radius : (nodes,) float, mm: a ball holding
        the node's points (radius −1: an empty node)
    first_leaf : int, index of the first leaf (node k has children 2k + 1, 2k + 2)
    """

    points: np.ndarray
    perm: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    centre: np.ndarray
    radius: np.ndarray
    first_leaf: int


def kd_tree(points) -> KdTree:
    """The `KdTree` of points (n, 3) float, mm, with `LEAF` points per leaf."""
    points = np.ascontiguousarray(points, dtype=float).reshape(-1, 3)
    ordered, perm, lo, hi, centre, radius, first = build_tree(points, LEAF)
    return KdTree(ordered, perm, lo, hi, centre, radius, int(first))


class Blades(NamedTuple):
    """The blades' state in `cut`, in the tree's order.

    normals : (n, 3) float, unit
    height : (n,) float, mm, lowest cut so far along each blade (updated)
    nbar, sigma : (leaves, 3), (leaves,) float, per leaf (`leaf_normals`)
    leaf_top : (leaves,) float, mm, per leaf an upper bound of
        ``height − height_tol`` (updated)
    below, above : float, mm, the blade's ends along its normal
    height_tol : float, mm, a pose that would lower a blade by less may be skipped
    """

    normals: np.ndarray
    height: np.ndarray
    nbar: np.ndarray
    sigma: np.ndarray
    leaf_top: np.ndarray
    below: float
    above: float
    height_tol: float


# --------------------------------------------------------------------------
# point tree


@njit(cache=True)
def _nth(work, perm, axis, lo, hi, k):
    """Reorder rows lo:hi of ``work`` (and ``perm``) so row k holds the k-th coordinate
    along ``axis``, smaller ones before it and larger ones after (Hoare selection)."""
    left = lo
    right = hi - 1
    while right > left:
        piv = work[(left + right) // 2, axis]
        i = left
        j = right
        while i <= j:
            while work[i, axis] < piv:
                i += 1
            while work[j, axis] > piv:
                j -= 1
            if i <= j:
                for d in range(3):
                    t = work[i, d]
                    work[i, d] = work[j, d]
                    work[j, d] = t
                t2 = perm[i]
                perm[i] = perm[j]
                perm[j] = t2
                i += 1
                j -= 1
        if k <= j:
            right = j
        elif k >= i:
            left = i
        else:
            break


@njit(cache=True)
def build_tree(points, leaf):
    """Balanced kd-tree in implicit layout (node k has children 2k + 1, 2k + 2).

    Top-down, each node's range is split at its median along the longest side
    of a box known to contain it (the parent's box cut at the parent's split
    value: no pass over the points); bottom-up, each node gets its exact
    bounding box and a ball around the box centre: at a leaf the largest
    point distance, above it the smaller of the box half-diagonal and the
    children's balls grown by their centre offsets. Radii are padded by a
    relative 1e-12 so rounding never leaves a point outside.

    Returns the points in tree order, ``perm`` (tree order → point index),
    node ranges ``lo, hi`` into them, node ball ``centre`` and ``radius``
    (-1 for an empty node), and the index of the first leaf.
    """
    n = points.shape[0]
    depth = 0
    while (n + (1 << depth) - 1) >> depth > leaf:
        depth += 1
    n_nodes = (1 << (depth + 1)) - 1
    first_leaf = (1 << depth) - 1
    work = points.copy()
    perm = np.arange(n)
    lo = np.zeros(n_nodes, np.int64)
    hi = np.zeros(n_nodes, np.int64)
    box_lo = np.empty((n_nodes, 3))
    box_hi = np.empty((n_nodes, 3))
    centre = np.zeros((n_nodes, 3))
    radius = np.full(n_nodes, -1.0)
    hi[0] = n
    for d in range(3):
        box_lo[0, d] = np.inf
        box_hi[0, d] = -np.inf
    for i in range(n):
        for d in range(3):
            box_lo[0, d] = min(box_lo[0, d], work[i, d])
            box_hi[0, d] = max(box_hi[0, d], work[i, d])
    for k in range(first_leaf):
        a = lo[k]
        b = hi[k]
        m = (a + b) // 2
        axis = 0
        for d in range(1, 3):
            if box_hi[k, d] - box_lo[k, d] > box_hi[k, axis] - box_lo[k, axis]:
                axis = d
        split = box_lo[k, axis]
        if b - a > 1:
            _nth(work, perm, axis, a, b, m)
            split = work[m, axis]
        for c in (2 * k + 1, 2 * k + 2):
            for d in range(3):
                box_lo[c, d] = box_lo[k, d]
                box_hi[c, d] = box_hi[k, d]
        box_hi[2 * k + 1, axis] = split
        box_lo[2 * k + 2, axis] = split
        lo[2 * k + 1] = a
        hi[2 * k + 1] = m
        lo[2 * k + 2] = m
        hi[2 * k + 2] = b
    for k in range(n_nodes - 1, -1, -1):
        a = lo[k]
        b = hi[k]
        if b <= a:
            continue
        if k >= first_leaf:
            for d in range(3):
                box_lo[k, d] = np.inf
                box_hi[k, d] = -np.inf
            for i in range(a, b):
                for d in range(3):
                    box_lo[k, d] = min(box_lo[k, d], work[i, d])
                    box_hi[k, d] = max(box_hi[k, d], work[i, d])
        else:
            for d in range(3):
                box_lo[k, d] = np.inf
                box_hi[k, d] = -np.inf
            for c in (2 * k + 1, 2 * k + 2):
                if hi[c] > lo[c]:
                    for d in range(3):
                        box_lo[k, d] = min(box_lo[k, d], box_lo[c, d])
                        box_hi[k, d] = max(box_hi[k, d], box_hi[c, d])
        diag = 0.0
        for d in range(3):
            centre[k, d] = 0.5 * (box_lo[k, d] + box_hi[k, d])
            e = 0.5 * (box_hi[k, d] - box_lo[k, d])
            diag += e * e
        rad = math.sqrt(diag)
        if k >= first_leaf:
            r2 = 0.0
            for i in range(a, b):
                s = 0.0
                for d in range(3):
                    e = work[i, d] - centre[k, d]
                    s += e * e
                r2 = max(r2, s)
            rad = math.sqrt(r2)
        else:
            grown = 0.0
            for c in (2 * k + 1, 2 * k + 2):
                if radius[c] >= 0.0:
                    s = 0.0
                    for d in range(3):
                        e = centre[c, d] - centre[k, d]
                        s += e * e
                    grown = max(grown, math.sqrt(s) + radius[c])
            rad = min(rad, grown)
        radius[k] = rad * (1.0 + 1e-12) + 1e-12
    return work, perm, lo, hi, centre, radius, first_leaf


# --------------------------------------------------------------------------
# a blade through the cutting part (`geometry._profile` has the line interval)


@njit(cache=True, error_model="numpy")
def _cut_to(tip, axis, o, d, cut, below, above):
    """Height a blade ``o + t d``, ``t ∈ [-below, above]``, is cut to by one pose; NaN: not cut.

    `_profile.line_interval`'s entry, ``max(t_in, -below)`` where the solid
    overlaps the blade. The exit is only needed when the entry lies below the
    blade (``t_in < -below``: does the solid still reach ``-below``?), so the
    torus exit is solved only then.
    """
    big_r = cut.radius
    r = cut.corner_radius
    rp = cut.torus_radius
    t0, z0, dz, a, b, c = P.line_frame(tip, axis, o, d)
    lo, hi = P.cylinder_interval(z0, dz, a, b, c, big_r, r, cut.length)
    if r > 0.0 and rp > 0.0:
        # torus: the entry by Newton from the slab chord's start; the exit only if needed
        slo, shi = P.cylinder_interval(z0, dz, a, b, c, big_r, 0.0, r)
        ent = np.nan
        inner = False
        if not math.isnan(slo):
            rho2_lo = a * slo * slo + 2.0 * b * slo + c
            rho2_hi = a * shi * shi + 2.0 * b * shi + c
            inner = rho2_lo <= rp * rp and rho2_hi <= rp * rp
            if inner:
                ent = slo
            else:
                ent = P.puck_entry(slo, shi, z0 - r, dz, a, b, c, rp, r)
        t_in = lo if math.isnan(ent) else (ent if math.isnan(lo) else min(lo, ent))
        if math.isnan(t_in):
            return np.nan
        t_in += t0
        if t_in > above:
            return np.nan
        if t_in >= -below:
            return t_in
        ext = np.nan
        if not math.isnan(ent):
            if inner:
                ext = shi
            else:
                ext = -P.puck_entry(-shi, -slo, z0 - r, -dz, a, -b, c, rp, r)
        t_out = hi if math.isnan(ext) else (ext if math.isnan(hi) else max(hi, ext))
        if math.isnan(t_out) or t_out + t0 < -below:
            return np.nan
        return -below
    if r > 0.0:
        lo, hi = P.interval_hull(lo, hi, *P.ball_interval(z0, dz, a, b, c, r))
    t_in = lo + t0
    t_out = hi + t0
    if t_in <= above and t_out >= -below:
        return max(t_in, -below)
    return np.nan


@njit(cache=True, inline="always", error_model="numpy")
def _beyond(x0, x1, x2, n0, n1, n2, off, slack, tip, axis, cut):
    """Whether (x0, x1, x2) + off (n0, n1, n2) lies more than ``slack`` (+1e-10 mm) outside
    the cutting part of the pose (tip, axis)."""
    rho, z = P.axial(x0 + off * n0, x1 + off * n1, x2 + off * n2, tip, axis)
    return P.outside_distance(rho, z, cut) > slack + 1e-10


@njit(cache=True, error_model="numpy")
def cut_blades(
    tip, axis, ids, runs, nrun, pts, nrm, height, height_tol, below, above, cut, lowered
):
    """One pose against the blades ``ids[runs[r, 0]:runs[r, 1]]`` of each run r < ``nrun``.

    A blade's remaining segment [-below, h - height_tol] can only meet the
    cutting part if the part's outside distance from its midpoint is at most
    its half-length (+1e-10 mm); a pose that fails could lower h by at most
    height_tol. The blades that pass are cut (`_cut_to`) and ``height``
    lowered; ``lowered[r]``: a height of run r was. Returns the exact tests.
    One call per pose with all its runs: the arrays are handed over once,
    not once per run.
    """
    n_exact = 0
    for r in range(nrun):
        changed = False
        for u in range(runs[r, 0], runs[r, 1]):
            j = ids[u]
            top = height[j] - height_tol
            if top <= -below:
                continue
            half = 0.5 * (top + below)
            off = 0.5 * (top - below)
            if _beyond(
                pts[j, 0], pts[j, 1], pts[j, 2], nrm[j, 0], nrm[j, 1], nrm[j, 2], off, half, tip,
                axis, cut,
            ):  # fmt: skip
                continue
            n_exact += 1
            v = _cut_to(tip, axis, pts[j], nrm[j], cut, below, above)
            if v < height[j]:  # False for NaN: not cut
                height[j] = v
                changed = True
        lowered[r] = changed
    return n_exact


@njit(cache=True, error_model="numpy")
def line_intervals(tips, axes, origins, dirs, cut):
    """`_profile.line_interval` over rows (for the tests): (t_in, t_out), (n,) each."""
    n = origins.shape[0]
    t_in = np.empty(n)
    t_out = np.empty(n)
    for i in range(n):
        t_in[i], t_out[i] = P.line_interval(tips[i], axes[i], origins[i], dirs[i], cut)
    return t_in, t_out


# --------------------------------------------------------------------------
# cut simulation


@njit(cache=True)
def leaf_normals(nrm, lo, hi, first_leaf):
    """Per leaf: the unit mean normal n̄ (0 if they cancel) and σ = max |n_j - n̄|."""
    n_leaf = lo.size - first_leaf
    nbar = np.zeros((n_leaf, 3))
    sigma = np.zeros(n_leaf)
    for li in range(n_leaf):
        k = first_leaf + li
        if hi[k] <= lo[k]:
            continue
        m = np.zeros(3)
        for j in range(lo[k], hi[k]):
            for d in range(3):
                m[d] += nrm[j, d]
        norm = math.sqrt(m[0] * m[0] + m[1] * m[1] + m[2] * m[2])
        if norm > 1e-6 * (hi[k] - lo[k]):
            for d in range(3):
                nbar[li, d] = m[d] / norm
        s2 = 0.0
        for j in range(lo[k], hi[k]):
            e = 0.0
            for d in range(3):
                x = nrm[j, d] - nbar[li, d]
                e += x * x
            s2 = max(s2, e)
        sigma[li] = math.sqrt(s2) * (1.0 + 1e-12) + 1e-12
    return nbar, sigma


@njit(cache=True, error_model="numpy")
def cut(tips, axes, tree, blades, cut):
    """Lower ``blades.height`` (tree order) by every pose in turn; returns the exact tests made.

    Parameters
    ----------
    tips, axes : (p, 3) float, mm and unit: the poses, in the order they cut
    tree : KdTree of the blade points
    blades : Blades (tree order), ``height`` and ``leaf_top`` updated here
    cut : CutterRecord

    Notes
    -----
    A node is skipped when the outside distance from its centre exceeds its
    radius plus ``max(below, above)`` (the distance is 1-Lipschitz, so no
    blade segment of the node can meet the solid). ``leaf_top`` (per leaf):
    an upper bound of ``height - height_tol`` over the leaf's blades. A
    leaf's remaining blade segments ``p_j + t n_j``, ``t ∈ [-below, top]``,
    lie in the ball around ``c + n̄ (top - below) / 2`` of radius
    ``ρ + (top + below) / 2 + σ max(below, |top|)`` (ρ the leaf's ball, n̄
    and σ from `leaf_normals`); a leaf whose ball the solid misses is skipped
    whole, as every blade in it would fail the per-blade screen.
    """
    pts = tree.points
    lo = tree.lo
    hi = tree.hi
    centre = tree.centre
    radius = tree.radius
    first_leaf = tree.first_leaf
    nrm = blades.normals
    height = blades.height
    nbar = blades.nbar
    sigma = blades.sigma
    leaf_top = blades.leaf_top
    below = blades.below
    above = blades.above
    height_tol = blades.height_tol
    reach = max(below, above)
    stack = np.empty(_STACK, np.int64)
    ident = np.arange(pts.shape[0])  # a leaf's blades are lo[k]:hi[k] in tree order
    nleaf = radius.shape[0] - first_leaf
    runs = np.empty((nleaf, 2), np.int64)  # a pose's leaves to cut, their blades
    leaf_of = np.empty(nleaf, np.int64)
    lowered = np.empty(nleaf, np.bool_)
    n_exact = 0
    for p in range(tips.shape[0]):
        tip = tips[p]
        axis = axes[p]
        stack[0] = 0
        top_s = 1
        nrun = 0
        while top_s > 0:
            top_s -= 1
            k = stack[top_s]
            if radius[k] < 0.0:
                continue
            if k < first_leaf:
                rho, z = P.axial(centre[k, 0], centre[k, 1], centre[k, 2], tip, axis)
                if P.outside_distance(rho, z, cut) > radius[k] + reach:
                    continue
                stack[top_s] = 2 * k + 1
                stack[top_s + 1] = 2 * k + 2
                top_s += 2
                continue
            li = k - first_leaf
            lt = leaf_top[li]
            if lt <= -below:
                continue
            ball = radius[k] + 0.5 * (lt + below) + sigma[li] * max(below, abs(lt))
            if _beyond(
                centre[k, 0], centre[k, 1], centre[k, 2], nbar[li, 0], nbar[li, 1], nbar[li, 2],
                0.5 * (lt - below), ball, tip, axis, cut,
            ):  # fmt: skip
                continue
            # The leaf's blades are cut after the walk: no other leaf's test
            # depends on them.
            runs[nrun, 0] = lo[k]
            runs[nrun, 1] = hi[k]
            leaf_of[nrun] = li
            nrun += 1
        n_exact += cut_blades(
            tip, axis, ident, runs, nrun, pts, nrm, height, height_tol, below, above, cut, lowered
        )
        for t in range(nrun):
            if lowered[t]:
                lt = -np.inf
                for j in range(runs[t, 0], runs[t, 1]):
                    lt = max(lt, height[j] - height_tol)
                leaf_top[leaf_of[t]] = lt
    return n_exact


# --------------------------------------------------------------------------
# holder check


class Stack(NamedTuple):
    """The pieces `holder_hits` tests, grown by the clearance (mm, heights from the tip).

    hrad, hz0, hz1 : (k,) float, holder segments (radius, bottom, top), grown
    shank : bool, also the tool body (piece -1)
    s_rad, s_lo, s_len : float, the body's radius (R + c), its bottom and top (L)
    cut : CutterRecord, the cutter (its corner for the body's rounded bottom)
    clearance : float, c
    flat : bool, the body's flat bottom face is exposed (a flat end checked from the tip)
    """

    hrad: np.ndarray
    hz0: np.ndarray
    hz1: np.ndarray
    shank: bool
    s_rad: float
    s_lo: float
    s_len: float
    cut: CutterRecord
    clearance: float
    flat: bool


@njit(cache=True, error_model="numpy")
def _point_depth(rho, z, hrad, hz0, hz1, shank, s_rad, s_lo, s_len, cut, c, flat):
    """Depth and piece of one point, as collide._holder_depth and _shank_depth.

    The `Stack`'s fields, which `holder_hits` takes out of it once (a record
    passed per point costs more than the test), and ``cut`` its CutterRecord.
    """
    best = -np.inf
    seg = -2
    k = hrad.size
    for i in range(k):
        if rho <= hrad[i] and z >= hz0[i] and z <= hz1[i]:
            d = hrad[i] - rho
            bottom = z - hz0[i]
            top = hz1[i] - z
            if i == 0 or rho > hrad[i - 1]:
                d = min(d, bottom)
            if i == k - 1 or rho > hrad[i + 1]:
                d = min(d, top)
            if d > best:
                best = d
                seg = i
    if shank:
        r = cut.corner_radius
        if z >= s_lo and z <= s_len:
            if z >= r or r <= 0.0:
                ds = s_rad - rho
            else:
                ds = r + c - P.tube_distance(rho, z, cut)
            if flat:
                ds = min(ds, z + c)
            if ds > best:
                best = ds
                seg = -1
    return best, seg


@njit(cache=True, error_model="numpy")
def holder_hits(tips, axes, tree, st):
    """Per (pose, piece) with points inside: pose, piece, deepest point, depth, count.

    Parameters
    ----------
    tips, axes : (p, 3) float, mm and unit: the poses
    tree : KdTree of the points
    st : Stack, the pieces: holder segments 0…k-1 and, with ``st.shank``, the
        tool body (piece -1)

    Returns
    -------
    pose, piece, point, depth, count : (rows,) arrays, sorted by pose, then
        piece (-1 first), as ``collide._hits_numpy``; ``point`` indexes the
        points as given to `kd_tree`
    """
    pts = tree.points
    perm = tree.perm
    lo = tree.lo
    hi = tree.hi
    centre = tree.centre
    radius = tree.radius
    first_leaf = tree.first_leaf
    hrad = st.hrad
    hz0 = st.hz0
    hz1 = st.hz1
    shank = st.shank
    s_rad = st.s_rad
    s_lo = st.s_lo
    s_len = st.s_len
    cut = st.cut
    clearance = st.clearance
    flat = st.flat
    r = cut.corner_radius
    k = hrad.size
    n_piece = k + (1 if shank else 0)
    # piece q: holder segment q for q < k, the body for q == k
    p_rad = np.empty(n_piece)
    p_lo = np.empty(n_piece)
    p_hi = np.empty(n_piece)
    in_lo = np.empty(n_piece)  # lower end of the slab where a ball inside is wholly inside
    for q in range(k):
        p_rad[q] = hrad[q]
        p_lo[q] = hz0[q]
        p_hi[q] = hz1[q]
        in_lo[q] = hz0[q]
    if shank:
        p_rad[k] = s_rad
        p_lo[k] = s_lo
        p_hi[k] = s_len
        in_lo[k] = max(s_lo, r)  # the rounded bottom is never decided whole
    n_pose = tips.shape[0]
    out_pose = np.empty(n_pose * n_piece, np.int64)
    out_seg = np.empty(n_pose * n_piece, np.int64)
    out_pt = np.empty(n_pose * n_piece, np.int64)
    out_depth = np.empty(n_pose * n_piece)
    out_count = np.empty(n_pose * n_piece, np.int64)
    n_out = 0
    best = np.empty(n_piece)
    best_j = np.empty(n_piece, np.int64)
    count = np.zeros(n_piece, np.int64)
    stack = np.empty(_STACK, np.int64)
    eps = _NODE_EPS
    for p in range(n_pose):
        tip = tips[p]
        axis = axes[p]
        for q in range(n_piece):
            best[q] = -np.inf
            best_j[q] = -1
            count[q] = 0
        stack[0] = 0
        top_s = 1
        while top_s > 0:
            top_s -= 1
            nd = stack[top_s]
            h = radius[nd]
            if h < 0.0:
                continue
            rho, z = P.axial(centre[nd, 0], centre[nd, 1], centre[nd, 2], tip, axis)
            n_touch = 0
            inside = -1
            for q in range(n_piece):
                if rho - h > p_rad[q] + eps or z + h < p_lo[q] - eps or z - h > p_hi[q] + eps:
                    continue
                n_touch += 1
                if rho + h < p_rad[q] - eps and z - h > in_lo[q] + eps and z + h < p_hi[q] - eps:
                    inside = q
            if n_touch == 0:
                continue
            if n_touch == 1 and inside >= 0:
                q = inside
                # depth bound over the ball: the side wall, and the faces always exposed
                ub = p_rad[q] - rho + h
                if q < k:
                    if q == 0:
                        ub = min(ub, z + h - p_lo[q])
                    if q == k - 1:
                        ub = min(ub, p_hi[q] - z + h)
                if ub < best[q]:
                    count[q] += hi[nd] - lo[nd]
                    continue
            if nd < first_leaf:
                # open the child nearer the axis first: deeper points raise the bound early
                c1 = 2 * nd + 1
                c2 = 2 * nd + 2
                r1, _ = P.axial(centre[c1, 0], centre[c1, 1], centre[c1, 2], tip, axis)
                r2, _ = P.axial(centre[c2, 0], centre[c2, 1], centre[c2, 2], tip, axis)
                if r1 < r2:
                    stack[top_s] = c2
                    stack[top_s + 1] = c1
                else:
                    stack[top_s] = c1
                    stack[top_s + 1] = c2
                top_s += 2
                continue
            for i in range(lo[nd], hi[nd]):
                rr, zz = P.axial(pts[i, 0], pts[i, 1], pts[i, 2], tip, axis)
                d, seg = _point_depth(
                    rr, zz, hrad, hz0, hz1, shank, s_rad, s_lo, s_len, cut, clearance, flat
                )
                if not d >= 0.0:
                    continue
                q = k if seg == -1 else seg
                count[q] += 1
                j = perm[i]
                if d > best[q] or (d == best[q] and j < best_j[q]):
                    best[q] = d
                    best_j[q] = j
        # rows: body first (piece -1), then the holder segments
        for t in range(n_piece):
            q = k if (shank and t == 0) else (t - 1 if shank else t)
            if count[q] == 0:
                continue
            out_pose[n_out] = p
            out_seg[n_out] = -1 if q == k else q
            out_pt[n_out] = best_j[q]
            out_depth[n_out] = best[q]
            out_count[n_out] = count[q]
            n_out += 1
    return (
        out_pose[:n_out],
        out_seg[:n_out],
        out_pt[:n_out],
        out_depth[:n_out],
        out_count[:n_out],
    )
