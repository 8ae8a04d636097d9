"""The neighbour's blockers as a hint, compiled (numba): test them first, carry them along.

Neighbouring grid points share most of their blocked cells, and mostly the
same blockers. `point_kernel` records at each cell it blocks the point that
blocked it (``who``); at the next contact `carry_hint` moves each of those
points along with the contact (its place in the neighbour's frame, then the
nearest node of the part's grid), and `seed_cells` tests them first at their
cells and the 4 cells around (the blocked set moves by about a cell between
neighbours): on the chair seat they settle about 97 % of the blocked cells
before the search. A hint hit is a cell the search would block too, so the
cells are the same; the labels that reach the output are too (`late_cells`
and `_knear.relabel`; tests/test_amap_speed_hint.py).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from sculptcam.amap._kcells import block
from sculptcam.amap._kfar import far_turned
from sculptcam.amap._kprofile import corner_miss
from sculptcam.amap._kturn import inside, local
from sculptcam.geometry._profile import cutter_sd


@njit(cache=True, error_model="numpy")
def seed_cells(kr, P, F, hint, near, cells, tent, late, which):
    """Test, at each open cell with λ > 0, what blocked it and 4 cells by it at a neighbour.

    ``kr``: the scene's `_records.Kernel`; P (3,), F (3, 3): the contact and
    its frame; ``cells``: its `_records.Cells`, updated.

    ``hint`` (k, n) int64 is a neighbour's ``who`` (`point_kernel`; < 0: no
    point); only near-stage points (``near``) or only far-stage points are
    taken. Each is tested at its cell exactly as `point_kernel` tests it
    there (the same arithmetic, the same near / far test and RG / GC kind at
    this contact), so a hit is a cell that `point_kernel` blocks too; it
    settles the cell and sets ``rg`` or ``gc`` and ``who``, and ``tent`` (k, n) where
    a far-stage point blocked it (a near point may block it too). Returns the
    number of cells settled. Which label a cell blocked by both kinds gets
    depends on the order of the tests: `point_kernel` relabels the ``tent``
    cells whose label reaches the output (`relabel`). ``which``: 0 every
    cell, 1 the cells not ``late``, 2 only the ``late`` ones (``late`` (k, n)
    bool, or (0, 0) for none); far-stage hits are ``tent`` unless ``which``
    is 2.
    """
    cut = kr.cutter
    rects = kr.rects
    ct, st, lam = kr.grid
    npoints, nshrink, nobstacle = kr.near[:3]
    points, shrink, obstacle = kr.far[:3]
    settled = cells.settled
    k, n = settled.shape
    hw = np.empty(rects.shape[0])
    # As point_kernel takes them (np.cos of the array: the same bits).
    cosl = np.cos(lam)
    sinl = np.sin(lam)
    count = 0
    has_late = late.shape[0] == k
    for j in range(k):
        for i in range(1, n):
            if settled[j, i]:
                continue
            if which != 0 and has_late:
                if late[j, i] != (which == 2):
                    continue
            elif which == 2:
                continue
            # The cell's own hint first, then those of the cells around it
            # (λ ± 1 step, θ ± 1 bin): where the blocked set moved by a cell
            # between the neighbours, its edge is blocked here by the point
            # that blocked the edge there.
            own = hint[j, i]
            for t in range(5):
                if t == 0:
                    code = own
                elif t == 1:
                    code = hint[j, i - 1] if i > 1 else -1
                elif t == 2:
                    code = hint[j, i + 1] if i + 1 < n else -1
                elif t == 3:
                    code = hint[j - 1 if j > 0 else k - 1, i]
                else:
                    code = hint[j + 1 if j + 1 < k else 0, i]
                if code < 0 or (code & 1) != near or (t > 0 and code == own):
                    continue
                kind = hint_kind(
                    code, j, i, P, F, cosl, sinl, ct, st, cut, kr.r_near, rects, hw,
                    npoints, nshrink, nobstacle, points, shrink, obstacle,
                )  # fmt: skip
                if kind == 0:
                    continue
                block(cells, j, i, code, kind == 1)
                count += 1
                if not near and which != 2:
                    tent[j, i] = True
                break
    return count


@njit(cache=True, inline="always", error_model="numpy")
def hint_kind(
    code, j, i, P, F, cosl, sinl, ct, st, cut, r_near, rects, hw,
    npoints, nshrink, nobstacle, points, shrink, obstacle,
):  # fmt: skip
    """Whether hint point ``code`` blocks cell (j, i) as `point_kernel` tests it.

    ``cosl``, ``sinl`` (n,): cos λ, sin λ; ``ct``, ``st`` (k,): cos θ, sin θ;
    ``cut``, ``r_near``, ``rects``: the scene's (`_records.Kernel`), ``hw``
    (T,) scratch; the near cloud's and the far cloud's points, shrinks and
    obstacle flags. Returns 0 (no), 1 (RG) or 2 (GC). Inlined in
    `seed_cells`' loop, which takes these arrays out of the record once:
    taking them out at every call would cost a reference count each.
    """
    R = cut.radius
    r = cut.corner_radius
    L = cut.length
    Rp = R - r
    q = code >> 1
    cl = cosl[i]
    sl = sinl[i]
    if code & 1:
        # Near stage: the exact cutting part (see point_kernel).
        qx, qy, qh = local(P, F, npoints[q])
        sh = nshrink[q]
        if qh <= sh or math.sqrt(qx * qx + qy * qy + qh * qh) > r_near:
            return 0
        qb = -qx * st[j] + qy * ct[j]
        if abs(qb) >= R - sh:
            return 0
        qa = qx * ct[j] + qy * st[j]
        qc = qh - r
        hwq = math.sqrt((R - sh) * (R - sh) - qb * qb) + 1e-9
        clo = -r + sh - 1e-9
        chi = L - r - sh + 1e-9
        cp = qa * sl + qc * cl
        if cp < clo or cp > chi:
            return 0
        ap = qa * cl - qc * sl
        if abs(ap + Rp) > hwq:
            return 0
        rr = r - sh + 1e-9
        rr2 = rr * rr if rr > 0.0 else math.inf
        if corner_miss(ap + Rp, qb, cp, Rp, rr2):
            return 0
        if cutter_sd(math.hypot(ap + Rp, qb), cp + r, cut) < -sh:
            return 2 if nobstacle[q] else 1
        return 0
    # Far stage: flank and holder cylinders (see point_kernel).
    any_, qa, qc, g, is_rg = far_turned(
        P, F, points[q], shrink[q], obstacle[q], r_near, ct[j], st[j], r, rects, hw
    )
    if any_ and inside(qa, qc, g, cl, sl, rects, hw, Rp):
        return 1 if is_rg else 2
    return 0


@njit(cache=True, error_model="numpy")
def carry_hint(kr, hint, Pp, Fp, P, F, du, dv):
    """A neighbour's blockers carried along with the contact (the next `point_kernel`'s hint).

    ``hint`` (k, n) is the ``who`` of the contact (Pp, Fp); this contact (P,
    F) is (du, dv) nodes further on in the sample grid. A cell (θ, λ) is a
    posture in the contact's own frame, so the point that blocks it here is
    likely the one sitting where the neighbour's blocker sat in the
    neighbour's frame: P + Fᵀ·(Fp·(X − Pp)). For a part point on a grid
    (the clouds' ``grid``, ``grid_at``: node of each point and point at each
    node, (gu, gv) nodes; the near cloud's grid is (nfu, nfv) times finer)
    that is the node nearest that place, found by descent over the 8
    neighbouring nodes from the node moved by (du, dv). Obstacle points and
    points off any grid stay. A hint only orders the tests: no cell or output
    label depends on it. ``kr.memo`` (> every code,) int64, all −1: each
    distinct code is carried once (all −1 again on return).
    """
    memo = kr.memo
    k, n = hint.shape
    out = np.empty((k, n), np.int64)
    touched = np.empty(k * n, np.int64)
    nt = 0
    for j in range(k):
        for i in range(n):
            code = hint[j, i]
            if code < 0:
                out[j, i] = code
                continue
            if memo[code] >= 0:
                out[j, i] = memo[code]
                continue
            q = code >> 1
            near = code & 1
            cloud = kr.near if near else kr.far
            pts, gr, gat, GU, GV = cloud.points, cloud.grid, cloud.grid_at, cloud.gu, cloud.gv
            fu, fv = (kr.nfu, kr.nfv) if near else (1, 1)
            res = code
            g = gr[q]
            if g >= 0:
                ex = pts[q, 0] - Pp[0]
                ey = pts[q, 1] - Pp[1]
                ez = pts[q, 2] - Pp[2]
                lx = Fp[0, 0] * ex + Fp[0, 1] * ey + Fp[0, 2] * ez
                ly = Fp[1, 0] * ex + Fp[1, 1] * ey + Fp[1, 2] * ez
                lz = Fp[2, 0] * ex + Fp[2, 1] * ey + Fp[2, 2] * ez
                tx = P[0] + lx * F[0, 0] + ly * F[1, 0] + lz * F[2, 0]
                ty = P[1] + lx * F[0, 1] + ly * F[1, 1] + lz * F[2, 1]
                tz = P[2] + lx * F[0, 2] + ly * F[1, 2] + lz * F[2, 2]
                iu = min(max(g // GV + fu * du, 0), GU - 1)
                iv = min(max(g % GV + fv * dv, 0), GV - 1)
                best = gat[iu * GV + iv]
                if best < 0:
                    best = q
                    iu = g // GV
                    iv = g % GV
                # Two Newton steps on the grid (the node offset that the local
                # u and v steps give for the way to the place), then descent.
                for _ in range(2):
                    uu = iu + 1 if iu + 1 < GU else iu - 1
                    vv = iv + 1 if iv + 1 < GV else iv - 1
                    cu = gat[uu * GV + iv]
                    cv = gat[iu * GV + vv]
                    if cu < 0 or cv < 0 or uu == iu or vv == iv:
                        break
                    su = 1.0 if uu > iu else -1.0
                    sv = 1.0 if vv > iv else -1.0
                    ax = (pts[cu, 0] - pts[best, 0]) * su
                    ay = (pts[cu, 1] - pts[best, 1]) * su
                    az = (pts[cu, 2] - pts[best, 2]) * su
                    bx = (pts[cv, 0] - pts[best, 0]) * sv
                    by = (pts[cv, 1] - pts[best, 1]) * sv
                    bz = (pts[cv, 2] - pts[best, 2]) * sv
                    dx = tx - pts[best, 0]
                    dy = ty - pts[best, 1]
                    dz = tz - pts[best, 2]
                    aa = ax * ax + ay * ay + az * az
                    ab = ax * bx + ay * by + az * bz
                    bb = bx * bx + by * by + bz * bz
                    det = aa * bb - ab * ab
                    if not det > 1e-12 * aa * bb:
                        break
                    ad = ax * dx + ay * dy + az * dz
                    bdd = bx * dx + by * dy + bz * dz
                    su_ = (bb * ad - ab * bdd) / det
                    sv_ = (aa * bdd - ab * ad) / det
                    if not (abs(su_) < GU and abs(sv_) < GV):
                        break
                    ju = min(max(iu + int(round(su_)), 0), GU - 1)
                    jv = min(max(iv + int(round(sv_)), 0), GV - 1)
                    if ju == iu and jv == iv:
                        break
                    c = gat[ju * GV + jv]
                    if c < 0:
                        break
                    iu = ju
                    iv = jv
                    best = c
                bd = (pts[best, 0] - tx) ** 2 + (pts[best, 1] - ty) ** 2 + (pts[best, 2] - tz) ** 2
                for _ in range(32):
                    bu = iu
                    bv = iv
                    for a in range(-1, 2):
                        for b in range(-1, 2):
                            u2 = iu + a
                            v2 = iv + b
                            if u2 < 0 or u2 >= GU or v2 < 0 or v2 >= GV:
                                continue
                            c = gat[u2 * GV + v2]
                            if c < 0:
                                continue
                            d = (
                                (pts[c, 0] - tx) ** 2
                                + (pts[c, 1] - ty) ** 2
                                + (pts[c, 2] - tz) ** 2
                            )
                            if d < bd:
                                bd = d
                                best = c
                                bu = u2
                                bv = v2
                    if bu == iu and bv == iv:
                        break
                    iu = bu
                    iv = bv
                res = 2 * best + near
            out[j, i] = res
            memo[code] = res
            touched[nt] = code
            nt += 1
    for t in range(nt):
        memo[touched[t]] = -1
    return out


@njit(cache=True, error_model="numpy")
def late_cells(reason):
    """Compiled `amap._late_cells` (the same cells)."""
    k, n = reason.shape
    late = np.zeros((k, n), np.bool_)
    for j in range(k):
        imin = -1
        for i in range(n):
            if reason[j, i] == 0:
                imin = i
                break
        if imin < 0:
            for i in range(n):
                late[j, i] = True
            continue
        for i in range(max(imin - 2, 0), imin + 1):
            late[j, i] = True
        iend = -1
        for i in range(imin + 1, n):
            if reason[j, i] != 0:
                iend = i
                break
        if iend >= 0:
            for i in range(iend - 1, min(iend + 2, n)):
                late[j, i] = True
    return late
