"""The A-map kernel's λ = 0 test and far stage, compiled (numba).

`upright`: at λ = 0 the tool stands on its flat bottom with its tip at the
contact, the same pose for every θ; one exact test of the near members and
of the far clusters settles the λ = 0 cells.

`far_stage`: every part point and obstacle point against the flank, holder
and spindle cylinders (`_records.Kernel.rects`), exact closed forms
(`_kturn.rect_cells`), clusters depth-first with culling:

- pass 1 tests every level-0 cluster's grown cylinders per θ bin (the bins
  its direction allows, `_kcells.bins` at `_kturn.reach_radius`; a run of
  bins at once first, `_kturn.arcs_may_hit`; a closed form only for the
  cylinders the arc's box meets), drops the cells its disc cannot reach
  (`_kturn.disc_cells`), and tests its representative at the cells left: a
  sure hit settles a blocked cell before any cluster is opened;
- pass 2 opens the kept pairs at their still-open cells: each child ball
  (box, then `_kturn.inside`, then its disc), then its points, exact.

Every shortcut only skips work that would find nothing; the order of the
tests that settle cells is fixed, so the labels are too.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from sculptcam.amap._kcells import bins, block, collect, compact, envelope, shrink_envelope
from sculptcam.amap._kprofile import ball_may_hit, tool_hit, upright_far
from sculptcam.amap._kturn import (
    arc_box,
    arcs_may_hit,
    box_may_hit,
    disc_cells,
    half_widths,
    inside,
    local,
    reach_radius,
    rect_cells,
    turn,
)


@njit(cache=True, inline="always", error_model="numpy")
def far_turned(P, F, X, shrink_q, obstacle_q, r_near, cj, sj, r, rects, hw):
    """A far-cloud point X in θ bin (cj, sj) as the far stage tests it against the cylinders.

    ``shrink_q``, ``obstacle_q``: the point's shrink and obstacle flag. A part
    point within ``r_near`` of the contact counts as RG and meets the holder
    rows only (the near stage tested it against the cutting part). Returns
    whether its half-widths ``hw`` (`_kturn.half_widths`, written) meet any
    cylinder, its coordinates a along the tilt and c = h − r, its growth −shrink
    and whether it is RG.
    """
    qx, qy, qh = local(P, F, X)
    is_rg = (not obstacle_q) and math.sqrt(qx * qx + qy * qy + qh * qh) <= r_near
    qb = -qx * sj + qy * cj
    g = -shrink_q
    any_ = half_widths(rects, g, qb, 1 if is_rg else 0, hw)
    return any_, qx * cj + qy * sj, qh - r, g, is_rg


@njit(cache=True, inline="always", error_model="numpy")
def put_local(loc, row, P, F, X, grow):
    """X's local x, y, h (`_kturn.local`) and ``grow`` into ``loc[row]``; returns ‖(x, y, h)‖."""
    x, y, h = local(P, F, X)
    loc[row, 0] = x
    loc[row, 1] = y
    loc[row, 2] = h
    loc[row, 3] = grow
    return math.sqrt(x * x + y * y + h * h)


@njit(cache=True, inline="always", error_model="numpy")
def turned_row(loc, row, cj, sj, r):
    """A ``put_local`` row in θ bin (cj, sj): a along the tilt, b across it, c = h − r, grow."""
    x = loc[row, 0]
    y = loc[row, 1]
    return x * cj + y * sj, -x * sj + y * cj, loc[row, 2] - r, loc[row, 3]


@njit(cache=True, error_model="numpy")
def upright(kr, P, F, near1, nodes0, cells):
    """λ = 0: the tool upright on its flat bottom, tip at P, the same for every θ.

    ``near1``: the near cloud's fine clusters in reach (their members within
    ``r_near`` are the RG candidates: an RG hit decides the label, nothing
    else need be looked at), ``nodes0``: the far cloud's level-0 clusters in
    reach; ``cells`` (`_records.Cells`): every open cell with λ = 0 becomes
    RG or GC when a point is hit. A point or ball whose `upright_far` bound
    lies beyond its growth is skipped without the exact distance
    (`tool_hit`, `ball_may_hit` are false there: their cylinder tests fail
    there too).
    """
    cut = kr.cutter
    holders = kr.holders
    r_near = kr.r_near
    npoints, nshrink, nobstacle = kr.near[:3]
    noff1, nkids1 = kr.near.fine[4:6]
    points, shrink, obstacle = kr.far[:3]
    c0, rad0, _, sh0, off0, kids0 = kr.far.top[:6]
    c1, rad1, _, sh1, off1, kids1 = kr.far.fine[:6]
    settled = cells.settled
    k = settled.shape[0]
    free0 = False
    for j in range(k):
        if not settled[j, 0]:
            free0 = True
    if free0:
        hit_rg = False
        hit_gc = False
        # Points within r_near of P: members of the near clusters.
        for t in range(near1.shape[0]):
            if hit_rg:
                break
            i1 = near1[t]
            for w in range(noff1[i1], noff1[i1 + 1]):
                q = nkids1[w]
                x, y, h = local(P, F, npoints[q])
                if math.sqrt(x * x + y * y + h * h) > r_near:
                    continue
                rho = math.hypot(x, y)
                g = -nshrink[q]
                if upright_far(rho, h, cut, holders) >= max(g, 0.0) + 1e-9:
                    continue
                if tool_hit(rho, h, cut, holders, g):
                    if not nobstacle[q]:
                        hit_rg = True
                        break
                    hit_gc = True
        if not hit_rg:
            for t0 in range(nodes0.shape[0]):
                i0 = nodes0[t0]
                x, y, h = local(P, F, c0[i0])
                rho = math.hypot(x, y)
                g = -sh0[i0]
                if (
                    upright_far(rho, h, cut, holders)
                    >= rad0[i0] + (g * math.sqrt(2.0) if g > 0.0 else g) + 1e-9
                ):
                    continue
                if not ball_may_hit(rho, h, cut, holders, rad0[i0], g):
                    continue
                for u in range(off0[i0], off0[i0 + 1]):
                    i1 = kids0[u]
                    x, y, h = local(P, F, c1[i1])
                    if not ball_may_hit(math.hypot(x, y), h, cut, holders, rad1[i1], -sh1[i1]):
                        continue
                    for w in range(off1[i1], off1[i1 + 1]):
                        q = kids1[w]
                        x, y, h = local(P, F, points[q])
                        if tool_hit(math.hypot(x, y), h, cut, holders, -shrink[q]):
                            d = math.sqrt(x * x + y * y + h * h)
                            if (not obstacle[q]) and d <= r_near:
                                hit_rg = True
                            else:
                                hit_gc = True
        if hit_rg or hit_gc:
            for j in range(k):
                if not settled[j, 0]:
                    if hit_rg:
                        cells.rg[j, 0] = True
                    else:
                        cells.gc[j, 0] = True
                    settled[j, 0] = True


@njit(cache=True, error_model="numpy")
def far_stage(kr, P, F, cosl, sinl, uniform, nodes0, cells, work):
    """The far stage of `point_kernel`: flank, holder and spindle cylinders against every point.

    ``nodes0``: the far cloud's level-0 clusters in reach of the tube centre;
    pass 1 takes each one's closed-form candidate cells per θ bin and tests
    its representative there, pass 2 opens the clusters (children, then
    points) at the cells still open. A part point near the contact is tested
    against the holder rows only (the near stage met it with the whole
    cutting part) and counts as RG. Arguments as `_knear.near_stage`'s.
    """
    r = kr.cutter.corner_radius
    Rp = kr.cutter.radius - r
    rects = kr.rects
    r_near = kr.r_near
    ct, st, lam = kr.grid
    points, shrink, obstacle = kr.far[:3]
    c0, rad0, rep0, sh0, off0, kids0, dnrm0, drad0, dhalf0 = kr.far.top
    c1, rad1, _, sh1, off1, kids1, dnrm1, drad1, dhalf1 = kr.far.fine
    settled = cells.settled
    stats = kr.stats
    env_lo, env_hi, buf, segs, cells0, cells1 = work
    k, n = settled.shape
    step = lam[1] - lam[0] if n > 1 else 1.0
    lam_hi = lam[n - 1]
    # Far stage: flank and holder cylinders, clusters depth-first. A level-0
    # cluster's grown cylinders give candidate cells in closed form; below it,
    # children and points are tested only at the cells still open. The local
    # coordinates of a cluster's children and points are computed once, the
    # first time one of its θ bins has open candidate cells.
    hw = np.empty(rects.shape[0])
    max_kids = 0
    max_pts = 0
    for t0 in range(nodes0.shape[0]):
        i0 = nodes0[t0]
        max_kids = max(max_kids, off0[i0 + 1] - off0[i0])
        cnt = 0
        for u in range(off0[i0], off0[i0 + 1]):
            i1 = kids0[u]
            cnt += off1[i1 + 1] - off1[i1]
        max_pts = max(max_pts, cnt)
    kid_loc = np.empty((max_kids, 4))  # x, y, h, grow
    kid_near = np.empty(max_kids, np.bool_)
    kid_first = np.empty(max_kids + 1, np.int64)
    kid_done = np.empty(max_kids, np.bool_)
    pt_loc = np.empty((max_pts, 4))  # x, y, h, −shrink
    pt_rg = np.empty(max_pts, np.bool_)
    pt_q = np.empty(max_pts, np.int64)
    # Pass 1: every level-0 cluster's candidate ranges per θ bin, and its
    # representative point tested there (a sure hit settles cells early, so
    # pass 2 opens fewer clusters for cells that are blocked anyway).
    T = rects.shape[0]
    envelope(settled, env_lo, env_hi)
    pair_c = np.empty(nodes0.shape[0] * k, np.int64)  # index into nodes0
    pair_j = np.empty(nodes0.shape[0] * k, np.int64)
    pair_r = np.empty(nodes0.shape[0] * k + 1, np.int64)  # ranges pair_r[p]:pair_r[p + 1]
    ranges = np.empty((4096, 2), np.int64)  # grown as needed
    npair = 0
    nrange = 0
    quarter = lam_hi <= 0.5 * math.pi  # cos λ, sin λ ≥ 0 (`arcs_may_hit`)
    nx = ny = nh = 0.0
    for t0 in range(nodes0.shape[0]):
        i0 = nodes0[t0]
        x, y, h = local(P, F, c0[i0])
        grow0 = rad0[i0] - sh0[i0]
        if h + grow0 < kr.h_floor:
            continue
        near0 = sh0[i0] >= 0.0 and math.sqrt(x * x + y * y + h * h) + rad0[i0] <= r_near
        first0 = 1 if near0 else 0
        c = h - r
        # Only the cylinders the cluster can reach widen its bins: close to
        # the contact, the flank alone (the holder starts 34 mm up).
        rho = reach_radius(x, y, c, grow0, first0, rects)
        if rho == 0.0:
            continue
        nseg = bins(x, y, rho + max(grow0, 0.0), k, uniform, segs)
        has_n = False  # the disc's normal in the local frame: when first needed
        gmax0 = max(-sh0[i0], 0.0) + 1e-6  # the points' growth (one kind per cluster)
        for us in range(nseg):
            # A run of bins at once: their a = x cos θ + y sin θ lie in [alo, ahi],
            # c is the same, their envelopes lie in [E0, E1]; when no point with
            # such a can meet a cylinder there (`arcs_may_hit`), no bin of the
            # run would pass `arc_may_hit` below.
            alo = math.inf
            ahi = -math.inf
            E0 = n
            E1 = 0
            live = 0
            for j in range(segs[us, 0], segs[us, 1] + 1):
                b = -x * st[j] + y * ct[j]
                if abs(b) - max(grow0, 0.0) > rho or env_lo[j] > env_hi[j]:
                    continue
                a = x * ct[j] + y * st[j]
                alo = min(alo, a)
                ahi = max(ahi, a)
                E0 = min(E0, env_lo[j])
                E1 = max(E1, env_hi[j])
                live += 1
            if live == 0:
                continue
            if (
                quarter
                and live > 1
                and not arcs_may_hit(
                    alo, ahi, c, grow0, first0, rects, Rp, cosl[E0], sinl[E0], cosl[E1], sinl[E1]
                )
            ):
                continue
            for j in range(segs[us, 0], segs[us, 1] + 1):
                b = -x * st[j] + y * ct[j]
                if abs(b) - max(grow0, 0.0) > rho:
                    continue
                e0 = env_lo[j]
                e1 = env_hi[j]
                if e0 > e1:
                    continue
                a = x * ct[j] + y * st[j]
                # The arc's box against each cylinder (`arc_may_hit`'s test): the
                # closed form only for those it meets, as a cylinder it misses has
                # no cell in the envelope (the same cells as with every one's).
                # Written out: as a call this costs more than it saves.
                xlo, xhi, ylo, yhi = arc_box(a, c, cosl[e0], sinl[e0], cosl[e1], sinl[e1])
                xlo += Rp
                xhi += Rp
                m = 0
                sphi = False
                s = 0.0
                phi = 0.0
                for t in range(first0, T):
                    rad = rects[t, 0] + grow0
                    hw2 = rad * rad - b * b
                    if hw2 < 0.0 or rad <= 0.0:
                        continue
                    hwt = math.sqrt(hw2) + 1e-9
                    if (
                        xlo <= hwt
                        and xhi >= -hwt
                        and ylo <= rects[t, 2] + grow0
                        and yhi >= rects[t, 1] - grow0
                    ):
                        if not sphi:
                            sphi = True
                            s = math.hypot(a, c)
                            phi = math.atan2(c, a)
                        m = rect_cells(
                            s, phi, b, grow0, rects[t, 0], rects[t, 1], rects[t, 2], Rp, lam_hi,
                            step, n, buf, m,
                        )  # fmt: skip
                if m == 0:
                    continue
                # The unsettled cells of the ranges, sorted, without repeats.
                n0 = collect(buf, 0, m, settled, j, env_lo[j], env_hi[j], cells0)
                if n0 == 0:
                    continue
                # The cluster's disc (`disc_cells`): a pair with no cell left
                # is not kept for pass 2.
                if not has_n:
                    has_n = True
                    nx, ny, nh = turn(F, dnrm0[i0])
                n0 = disc_cells(
                    cells0, n0, a, b, c, nx * ct[j] + ny * st[j], -nx * st[j] + ny * ct[j], nh,
                    drad0[i0], dhalf0[i0], gmax0, first0, rects, Rp, cosl, sinl,
                )  # fmt: skip
                if n0 == 0:
                    continue
                stats[0] += 1
                stats[1] += n0
                # The representative, exact. A part point near the contact met the
                # whole cutting part in the near stage already: here only the holder.
                q = rep0[i0]
                any_, qa, qc, g, is_rg = far_turned(
                    P, F, points[q], shrink[q], obstacle[q], r_near, ct[j], st[j], r, rects, hw
                )
                if any_:
                    hit = False
                    for v in range(n0):
                        i = cells0[v]
                        if inside(qa, qc, g, cosl[i], sinl[i], rects, hw, Rp):
                            block(cells, j, i, 2 * q, is_rg)
                            hit = True
                    if hit:
                        shrink_envelope(settled, j, env_lo, env_hi)
                # Kept for pass 2: the runs of the cells the disc left (pass 2's
                # open cells are those still unsettled then).
                if nrange + n0 > ranges.shape[0]:
                    grown = np.empty((2 * ranges.shape[0] + n0, 2), np.int64)
                    grown[:nrange] = ranges[:nrange]
                    ranges = grown
                pair_c[npair] = t0
                pair_j[npair] = j
                pair_r[npair] = nrange
                for v in range(n0):
                    i = cells0[v]
                    if v > 0 and i == ranges[nrange - 1, 1] + 1:
                        ranges[nrange - 1, 1] = i
                    else:
                        ranges[nrange, 0] = i
                        ranges[nrange, 1] = i
                        nrange += 1
                npair += 1
    pair_r[npair] = nrange
    # Pass 2: open the clusters where cells are still open.
    last = -1
    for p in range(npair):
        t0 = pair_c[p]
        i0 = nodes0[t0]
        j = pair_j[p]
        r0 = pair_r[p]
        # The unsettled cells of the ranges, sorted, without repeats.
        n0 = collect(ranges, r0, pair_r[p + 1] - r0, settled, j, env_lo[j], env_hi[j], cells0)
        if n0 == 0:
            continue
        sj = st[j]
        cj = ct[j]
        if last != t0:
            last = t0
            nk = 0
            npt = 0
            for u in range(off0[i0], off0[i0 + 1]):
                i1 = kids0[u]
                d = put_local(kid_loc, nk, P, F, c1[i1], rad1[i1] - sh1[i1])
                kid_near[nk] = sh1[i1] >= 0.0 and d + rad1[i1] <= r_near
                kid_first[nk] = npt
                kid_done[nk] = False  # its points' coordinates: when first needed
                npt += off1[i1 + 1] - off1[i1]
                nk += 1
            kid_first[nk] = npt
        for u in range(off0[i0 + 1] - off0[i0]):
            if n0 == 0:
                break
            stats[2] += 1
            stats[3] += n0
            # The child ball at the open cells (inline: numba calls
            # with many arrays cost more than this work).
            first = 1 if kid_near[u] else 0
            a, b, c, grow = turned_row(kid_loc, u, cj, sj, r)
            if not half_widths(rects, grow, b, first, hw):
                continue
            e0 = cells0[0]
            e1 = cells0[n0 - 1]
            if not box_may_hit(a, c, grow, rects, hw, Rp, cosl[e0], sinl[e0], cosl[e1], sinl[e1]):
                continue  # the ball's arc over the open cells misses every cylinder
            n1 = 0
            for v in range(n0):
                i = cells0[v]
                if inside(a, c, grow, cosl[i], sinl[i], rects, hw, Rp):
                    cells1[n1] = i
                    n1 += 1
            if n1 == 0:
                continue
            # and then the child's own disc (its points' coordinates are needed
            # only where that leaves a cell)
            i1 = kids0[off0[i0] + u]
            knx, kny, knh = turn(F, dnrm1[i1])
            n1 = disc_cells(
                cells1, n1, a, b, c, knx * cj + kny * sj, -knx * sj + kny * cj, knh, drad1[i1],
                dhalf1[i1], max(-sh1[i1], 0.0) + 1e-6, first, rects, Rp, cosl, sinl,
            )  # fmt: skip
            if n1 == 0:
                continue
            if not kid_done[u]:
                kid_done[u] = True
                npt = kid_first[u]
                for w in range(off1[i1], off1[i1 + 1]):
                    q = kids1[w]
                    d = put_local(pt_loc, npt, P, F, points[q], -shrink[q])
                    pt_q[npt] = q
                    pt_rg[npt] = (not obstacle[q]) and d <= r_near
                    npt += 1
            for w in range(kid_first[u], kid_first[u + 1]):
                if n1 == 0:
                    break
                stats[4] += 1
                stats[5] += n1
                # The point, exact.
                is_rg = pt_rg[w]
                first = 1 if is_rg else 0
                a, b, c, g = turned_row(pt_loc, w, cj, sj, r)
                if not half_widths(rects, g, b, first, hw):
                    continue
                m1 = 0
                for v in range(n1):
                    i = cells1[v]
                    if inside(a, c, g, cosl[i], sinl[i], rects, hw, Rp):
                        block(cells, j, i, 2 * pt_q[w], is_rg)
                    else:
                        cells1[m1] = i
                        m1 += 1
                n1 = m1
            n0 = compact(cells0, n0, settled, j)
