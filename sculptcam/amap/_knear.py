"""The A-map kernel's near stage, compiled (numba): the exact cutting part near the contact.

Points within `collision.near_radius` of the contact (samples, the RG
refinement points and obstacle points: the near cloud) are tested against
the exact cutting part — torus corner, flat bottom, flank — where rear
gouges and thin obstacles hide. By fine clusters: the cluster ball's
closed-form candidate cells (`_kturn.rect_cells` of the bounding cylinder),
then each member at those cells, by halving over runs of cells where the
range of its turned coordinates (`_kturn.turned_range`) misses the cylinder,
the corner band outside the tube (`_kprofile.corner_band_run`,
`_kprofile.corner_miss`), then the exact signed distance
(`geometry._profile.cutter_sd`). The members' box drops pairs and cells no
member can reach before the members are swept (``boxed``), and every
member's first test runs for all of a cluster's members at once, without
branches, so that it vectorises. The hot loops are written inline: a numba
call that takes a dozen arrays costs more than the test it makes.

`relabel` runs the near stage alone on the cells a hint labelled
tentatively (`_khint.seed_cells`) whose label reaches the output.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from sculptcam.amap._kcells import (
    bins,
    block,
    collect,
    envelope,
    seg_at,
    seg_total,
    shrink_envelope,
)
from sculptcam.amap._kprofile import corner_band_run, corner_miss
from sculptcam.amap._kturn import arc_may_hit, local, rect_cells, sine_below, turned_range
from sculptcam.amap._records import Cells
from sculptcam.geometry._profile import cutter_sd


@njit(cache=True, error_model="numpy")
def near_stage(kr, P, F, cosl, sinl, uniform, near1, cells, work, boxed):
    """The near stage of `point_kernel`: the exact cutting part against the points near P.

    Fine clusters of the near cloud (``near1``: those in reach, indices into
    ``kr.near.fine``): closed-form candidate cells of the cluster ball, then
    each member at those cells (box first, then the exact distance). Settles
    the cells it blocks in ``cells`` (RG for part points, GC for obstacle
    points) and records their blocker in ``cells.who``; ``work`` holds its
    scratch arrays. ``cosl``, ``sinl`` (n,): cos λ, sin λ; ``uniform``: the
    θ grid is θ_j = 2πj/k (a cluster's bins then come from its direction).
    ``boxed``: drop the cells no member of a cluster can reach by the
    members' box (needs every λ within [0, π/2]; `point_kernel` passes
    ``λ_max ≤ π/2``); the same cells and labels either way.
    """
    cut = kr.cutter
    R = cut.radius
    r = cut.corner_radius
    L = cut.length
    r_near = kr.r_near
    ct, st, lam = kr.grid
    npoints, nshrink, nobstacle = kr.near[:3]
    nc1, nrad1, _, nsh1, noff1, nkids1 = kr.near.fine[:6]
    settled = cells.settled
    stats = kr.stats
    env_lo, env_hi, buf, segs, cells0 = work[:5]
    k, n = settled.shape
    Rp = R - r
    step = lam[1] - lam[0] if n > 1 else 1.0
    lam_hi = lam[n - 1]
    # The cutting part's bounding cylinder, for `arc_may_hit`.
    brect = np.array([[R, -r, L - r]])
    # Per θ bin, the first and last unsettled cell > 0 (a pair's arc is tested
    # over that range only: a pair with no unsettled candidate does nothing).
    envelope(settled, env_lo, env_hi)
    stack = np.empty((64, 2), np.int64)
    max_near = 1
    for t in range(near1.shape[0]):
        i1 = near1[t]
        max_near = max(max_near, noff1[i1 + 1] - noff1[i1])
    mem = np.empty((3, max_near))  # local x, y, h of a cluster's members (near, above the plane)
    keep = np.empty(max_near, np.bool_)  # members whose first run the sweep must open
    turned = np.empty((5, max_near))  # in a θ bin: each member's a, b, c, half-width, ‖(a, c)‖
    mem_sh = np.empty(max_near)
    mem_q = np.empty(max_near, np.int64)
    rr2 = np.empty(max_near)  # (r_f − shrink + 1e-9)²: the corner-band reject
    for t in range(near1.shape[0]):
        i1 = near1[t]
        x, y, h = local(P, F, nc1[i1])
        if h + nrad1[i1] <= nsh1[i1]:
            continue  # every member lies on or below the tangent plane
        # Members near the contact and above the tangent plane (the convex
        # cutting part never reaches below it), in local coordinates; the
        # cluster ball shrinks to the ones kept (ε = their largest distance
        # from the centre), and a cluster with none is skipped.
        nm = 0
        eps = 0.0
        bx0 = math.inf
        bx1 = -math.inf
        by0 = math.inf
        by1 = -math.inf
        bh1 = -math.inf
        bh0 = math.inf
        bsh = math.inf
        for w in range(noff1[i1], noff1[i1 + 1]):
            q = nkids1[w]
            qx, qy, qh = local(P, F, npoints[q])
            sh = nshrink[q]
            if qh <= sh or math.sqrt(qx * qx + qy * qy + qh * qh) > r_near:
                continue
            mem[0, nm] = qx
            mem[1, nm] = qy
            mem[2, nm] = qh
            mem_sh[nm] = sh
            mem_q[nm] = q
            rr = r - sh + 1e-9
            rr2[nm] = rr * rr if rr > 0.0 else math.inf
            nm += 1
            bx0 = min(bx0, qx)
            bx1 = max(bx1, qx)
            by0 = min(by0, qy)
            by1 = max(by1, qy)
            bh0 = min(bh0, qh)
            bh1 = max(bh1, qh)
            bsh = min(bsh, sh)
            eps = max(eps, math.sqrt((qx - x) ** 2 + (qy - y) ** 2 + (qh - h) ** 2))
        if nm == 0:
            continue
        eps = min(eps + 1e-9, nrad1[i1])
        g = eps - nsh1[i1]
        # The members' box (local x, y, h; the least shrink) bounds, per θ bin,
        # their coordinates a along the tilt, c = h − r (a member's qa ≤ ahi,
        # qc ≤ chi_c, in floating point too: rounding is monotone). With
        # sin λ, cos λ ≥ 0 a member's axial cp = qa sin λ + qc cos λ is at most
        # ahi sin λ + chi_c cos λ, and its ap = qa cos λ − qc sin λ lies within
        # [alo cos λ − chi_c sin λ, ahi cos λ − clo_c sin λ]; a cell where no
        # member can reach the cutting part's bottom (cp ≥ −r + sh) or its
        # width (|ap + Rp| ≤ R − sh) is dropped before the members are swept.
        clo_c = bh0 - r - 1e-9
        chi_c = bh1 - r + 1e-9
        bot = -r + bsh - 2e-9
        wid = R - bsh + 2e-9
        nseg = bins(x, y, R + g, k, uniform, segs)
        # Within the cutter's reach of the contact (every bin): the ball meets
        # the cutting part's bounding cylinder nearly everywhere, so its closed
        # form is skipped and the whole envelope goes to the members' filters
        # (a superset of its cells: the same cells in the end, less work).
        nbin = seg_total(segs, nseg)
        every = nbin == k
        for jj in range(nbin):
            j = seg_at(segs, nseg, jj)
            b = -x * st[j] + y * ct[j]
            if abs(b) >= R + g:
                continue
            a = x * ct[j] + y * st[j]
            c = h - r
            e0 = env_lo[j]
            e1 = env_hi[j]
            if e0 > e1:
                continue
            if boxed:
                cj = ct[j]
                sj = st[j]
                alo = min(bx0 * cj, bx1 * cj) + min(by0 * sj, by1 * sj) - 1e-9
                ahi = max(bx0 * cj, bx1 * cj) + max(by0 * sj, by1 * sj) + 1e-9
                # No member reaches the bottom plane anywhere in the envelope:
                # f(λ) = ahi sin λ + chi_c cos λ < bot all over it.
                if sine_below(ahi, chi_c, bot, cosl[e0], sinl[e0], cosl[e1], sinl[e1]):
                    continue
                if ahi < 0.0:
                    # Behind the contact the members reach the bottom plane at
                    # the lowest tilts only: the first cells from e0 up to one
                    # where f < bot, then the rest shown below bot like the
                    # whole envelope above (ends, or the peak).
                    i = e0
                    while i <= e1 and i < e0 + 8:
                        if ahi * sinl[i] + chi_c * cosl[i] < bot - 1e-9:
                            break
                        i += 1
                    if (
                        i <= e1
                        and i < e0 + 8
                        and sine_below(ahi, chi_c, bot, cosl[i], sinl[i], cosl[e1], sinl[e1])
                    ):
                        e1 = i - 1
                        if e1 < e0:
                            continue
                elif alo > 0.0:
                    # Ahead of it they come within the cutter's width at the
                    # highest tilts only: likewise from e1 down, with
                    # g = alo cos λ − chi_c sin λ + Rp > wid, i.e.
                    # chi_c sin λ − alo cos λ < Rp − wid.
                    i = e1
                    while i >= e0 and i > e1 - 8:
                        if alo * cosl[i] - chi_c * sinl[i] + Rp > wid + 1e-9:
                            break
                        i -= 1
                    if (
                        i >= e0
                        and i > e1 - 8
                        and sine_below(chi_c, -alo, Rp - wid, cosl[e0], sinl[e0], cosl[i], sinl[i])
                    ):
                        e0 = i + 1
                        if e0 > e1:
                            continue
            if not arc_may_hit(a, c, b, g, 0, brect, Rp, cosl[e0], sinl[e0], cosl[e1], sinl[e1]):
                continue
            if every:
                buf[0, 0] = e0
                buf[0, 1] = e1
                m = 1
            else:
                s = math.hypot(a, c)
                phi = math.atan2(c, a)
                m = rect_cells(s, phi, b, g, R, -r, L - r, Rp, lam_hi, step, n, buf, 0)
            stats[6] += 1
            # The unsettled cells of the ranges, sorted, without repeats.
            n0 = collect(buf, 0, m, settled, j, e0, e1, cells0)
            if boxed and n0 > 0:
                m2 = 0
                for v in range(n0):
                    i = cells0[v]
                    cl = cosl[i]
                    sl = sinl[i]
                    if (
                        ahi * sl + chi_c * cl >= bot
                        and alo * cl - chi_c * sl + Rp <= wid
                        and ahi * cl - clo_c * sl + Rp >= -wid
                    ):
                        cells0[m2] = i
                        m2 += 1
                n0 = m2
            if n0 == 0:
                continue
            # Every member's first test (the whole cell list's range) at once,
            # without branches (so that it vectorises): the sweep below opens
            # only the members it keeps, takes their coordinates from
            # ``turned``, and makes that test again as its halving's root.
            cj = ct[j]
            sj = st[j]
            cl0 = cosl[cells0[0]]
            sl0 = sinl[cells0[0]]
            cl1 = cosl[cells0[n0 - 1]]
            sl1 = sinl[cells0[n0 - 1]]
            for w in range(nm):
                qx = mem[0, w]
                qy = mem[1, w]
                sh = mem_sh[w]
                qb = -qx * sj + qy * cj
                qa = qx * cj + qy * sj
                qc = mem[2, w] - r
                hwq = math.sqrt(max((R - sh) * (R - sh) - qb * qb, 0.0)) + 1e-9
                qs = math.sqrt(qa * qa + qc * qc)
                turned[0, w] = qa
                turned[1, w] = qb
                turned[2, w] = qc
                turned[3, w] = hwq
                turned[4, w] = qs
                cp_lo, cp_hi, ap_lo, ap_hi = turned_range(qa, qc, qs, cl0, sl0, cl1, sl1)
                gq = 1e-9 + 1e-12 * qs
                clo = -r + sh - 1e-9
                chi = L - r - sh + 1e-9
                far_c = qs * qs > rr2[w] + 1e-9
                band = corner_band_run(ap_lo - gq, ap_hi + gq, cp_hi + gq, far_c, rr2[w], Rp)
                miss = (
                    (abs(qb) >= R - sh)
                    | (ap_lo + Rp - gq > hwq)
                    | (ap_hi + Rp + gq < -hwq)
                    | (cp_lo - gq > chi)
                    | (cp_hi + gq < clo)
                    | band
                )
                keep[w] = not miss
            near_hit = False
            for w in range(nm):
                if not keep[w]:
                    continue
                sh = mem_sh[w]
                qa = turned[0, w]
                qb = turned[1, w]
                qc = turned[2, w]
                hwq = turned[3, w]
                qs = turned[4, w]
                # The member can only be inside the cutting part (sd < −sh) at
                # cells where it is inside the bounding cylinder shrunk by sh;
                # those lie among the cluster's candidate cells (its ball grown
                # by ε contains the member's). Find them by halving the sorted
                # list where the range of the member's turned coordinates over
                # the cells' λ misses the cylinder, then the exact distance there.
                # Inline (a call with this many arrays costs more than the work).
                clo = -r + sh - 1e-9
                chi = L - r - sh + 1e-9
                far_c = qs * qs > rr2[w] + 1e-9  # beyond the tube from its centre
                obst = nobstacle[mem_q[w]]
                stack[0, 0] = 0
                stack[0, 1] = n0
                top = 1
                while top > 0:
                    top -= 1
                    u0 = stack[top, 0]
                    u1 = stack[top, 1]
                    ilo = cells0[u0]
                    ihi = cells0[u1 - 1]
                    # The turned member's coordinates over cells ilo..ihi (padded
                    # for rounding); halved down to 8 cells.
                    cp_lo, cp_hi, ap_lo, ap_hi = turned_range(
                        qa, qc, qs, cosl[ilo], sinl[ilo], cosl[ihi], sinl[ihi]
                    )
                    gq = 1e-9 + 1e-12 * qs
                    if ap_lo + Rp - gq > hwq or ap_hi + Rp + gq < -hwq:
                        continue
                    if cp_lo - gq > chi or cp_hi + gq < clo:
                        continue
                    # In the corner band outside the tube all over the run.
                    if corner_band_run(ap_lo - gq, ap_hi + gq, cp_hi + gq, far_c, rr2[w], Rp):
                        continue
                    if u1 - u0 > 8:
                        mid = (u0 + u1) // 2
                        stack[top, 0] = mid
                        stack[top, 1] = u1
                        stack[top + 1, 0] = u0
                        stack[top + 1, 1] = mid
                        top += 2
                        continue
                    for u in range(u0, u1):
                        i = cells0[u]
                        if settled[j, i]:
                            continue
                        cp = qa * sinl[i] + qc * cosl[i]
                        if cp < clo or cp > chi:
                            continue
                        ap = qa * cosl[i] - qc * sinl[i]
                        if abs(ap + Rp) > hwq:
                            continue
                        if corner_miss(ap + Rp, qb, cp, Rp, rr2[w]):
                            continue
                        stats[7] += 1
                        if cutter_sd(math.hypot(ap + Rp, qb), cp + r, cut) < -sh:
                            block(cells, j, i, 2 * mem_q[w] + 1, not obst)
                            near_hit = True
            if near_hit:
                shrink_envelope(settled, j, env_lo, env_hi)


@njit(cache=True, error_model="numpy")
def relabel(kr, P, F, cosl, sinl, uniform, near1, cells, tent, work):
    """The near stage's verdict at the tentatively labelled cells whose label is output.

    A cell a neighbour's far-stage blocker settled before the near stage
    (``tent``) is labelled GC; without the hint the near stage would have
    met it first and labelled it RG if a near point blocks it too. The label
    reaches the A-map only at the cell below a bin's λ_min and the cell
    above its feasible run (`amap.bounds`), and at every cell of a bin with
    nothing feasible (the most frequent label); those cells get the near
    stage now, alone, and become RG where it blocks them. Arguments as
    `near_stage`'s; ``tent`` (k, n) bool.
    """
    settled, rg, gc, who = cells
    lam = kr.grid.lam
    k, n = settled.shape
    shut = np.ones((k, n), np.bool_)  # the near stage's ``settled``: only these cells open
    count = 0
    for j in range(k):
        imin = -1
        for i in range(n):
            if not settled[j, i]:
                imin = i
                break
        if imin < 0:
            for i in range(1, n):
                if tent[j, i]:
                    shut[j, i] = False
                    count += 1
            continue
        if imin > 0 and tent[j, imin - 1]:
            shut[j, imin - 1] = False
            count += 1
        for i in range(imin + 1, n):
            if settled[j, i]:
                if tent[j, i]:
                    shut[j, i] = False
                    count += 1
                break
    if count == 0:
        return
    open_ = ~shut
    rg2 = np.zeros((k, n), np.bool_)
    gc2 = np.zeros((k, n), np.bool_)
    who2 = np.full((k, n), -1, np.int64)
    near_stage(
        kr, P, F, cosl, sinl, uniform, near1, Cells(shut, rg2, gc2, who2), work,
        lam[n - 1] <= 0.5 * math.pi,
    )  # fmt: skip
    for j in range(k):
        for i in range(n):
            if open_[j, i] and shut[j, i]:
                rg[j, i] = rg2[j, i]
                gc[j, i] = gc2[j, i]
                who[j, i] = who2[j, i]
