"""Compiled (numba) twin of the per-point kernel in `collision` — same math, in loops.

Why: on the chair seat the numpy kernel spends ~0.2 s per point, almost all
of it in the closed forms of `collision.rect_intervals` over tens of
thousands of (cluster, θ) pairs, whose arrays are too small for numpy to run
at full speed and too many to prune level by level. In loops, each pair is
tested depth-first, a cluster's representative marks its cells at once, and a
cluster is opened only while its grown intervals still reach unsettled
cells, which prunes far more. The numpy kernel stays as the reference the
tests compare this one to (and as the fallback when numba is missing).

Where the time goes (chair seat with the stage's tool, one core, chunks of
64 points, carried hints, cycle counts): about 2.1 ms per point (was 8–9 ms,
then 4.1, 3.1, 2.6, 2.4) — in `point_kernel` the far stage's pass 1
(level-0 closed forms, discs and representatives) 45 %, the near stage
29 %, pass 2 (child balls, discs and points) 12 %, the hints' tests 10 %,
relabelling 4.5 %; around it in `chunk_reasons` carrying the hint 0.11 ms.
What keeps that small, none of it changing a cell or a label (every
shortcut only skips work that would find nothing, the tests order is
unchanged):

- every level-0 representative is tested before any cluster is opened (a
  sure hit settles a blocked cell early, so fewer clusters are opened for it);
- a cluster's θ bins come from its direction (`_bins`: those where the
  tilt plane passes within reach of the widest cylinder the cluster can
  meet, `_reach_radius`, not all k); in pass 1 each run of them
  is tested at once first (`_arcs_may_hit`: the union of the arc boxes of
  the run's extreme a), and a closed form is run only for the cylinders
  the bin's arc box meets;
- before a closed form, the box around the cluster's arc over the bin's
  unsettled envelope (`_arc_may_hit`, no trigonometry) must meet a grown
  cylinder; the envelope shrinks as cells at its ends settle; a child ball's
  arc over the open cells likewise (`_box_may_hit`);
- a near cluster's members' box (local x, y, h) bounds every member's
  axial and lateral coordinates in a θ bin: pairs and candidate cells no
  member can reach (below the cutter's bottom plane, beside its width) are
  dropped before the members are swept (`_near_stage`, ``boxed``);
- a near member is swept over its cluster's sorted candidate cells by
  halving, dropping a run of cells where the range of its turned
  coordinates (`_turned_range`, exact for a sinusoid) misses the cylinder;
  in the corner band a point outside the tube skips the exact distance
  (`_corner_miss`: 19 500 → 160 exact distances per point), and a whole
  run where the member stays in that band is dropped (`_corner_band_run`);
  every member's first test runs for all of a cluster's members at once,
  without branches, before the sweep;
- the candidate cells of a pair's ranges are gathered without branches
  (`_collect`: every cell is stored, the count moves past the unsettled
  ones; the settled pattern defeats the branch predictor);
- a cluster's points lie in a thin disc (the part's clusters are patches
  of the surface): after a level-0 pair's closed form in pass 1, its cells
  where the disc cannot reach a grown cylinder are dropped (`_disc_cells`;
  a pair left with none is not kept, pass 2 opens the others at the cells
  kept); a child's cells likewise after its ball, before its points;
- a child's points get their local coordinates only when the child's ball
  meets an open cell;
- the hot loops are written inline: a numba call that takes a dozen arrays
  costs ~100–200 ns, more than the test it makes.

Perfect knowledge of the blocked cells (the final map given as settled)
takes the kernel from ~5.1 to ~3.4 ms; the cluster work that proves the
free cells free (pass 2: ~27 000 child balls over ~130 000 cells per point)
stays the same, the near stage and pass 1 shrink. `seed_cells` gets part of
that from the previous grid point's blockers (``hint``). Taken as they are,
they settle ~83 % of the blocked cells; carried along with the contact
(`carry_hint`: the blocker's place relative to the contact, in the
contact's own frame, then the nearest node of the part's grid) ~90 %, and
~97 % when a cell also tries the carried blockers of the 4 cells around it
(the blocked set moves by about a cell between neighbours). The
far-stage ones are tested first, before the near stage, so that the cells
they settle skip it; their GC label is then tentative where a near point
would block them too, and `_relabel` runs the near stage alone on the
tentative cells whose label reaches the output (the cells bounding a bin's
feasible run, every cell of an empty bin). Same cells, same λ bounds and
bounding constraints (`tests/test_amap_speed_hint.py`). Session 5, chair
seat, CPU time per point over 768 points in runs of 128 (shared machine):
5.6–6.3 ms before, 5.2–5.45 ms after (−8…−13 %).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

TWO_PI = 2.0 * math.pi


@njit(cache=True, error_model="numpy")
def _wrap(x):
    return x - TWO_PI * math.ceil((x - math.pi) / TWO_PI)


@njit(cache=True, error_model="numpy")
def _clip1(x):
    if x < -1.0:
        return -1.0
    if x > 1.0:
        return 1.0
    return x


@njit(cache=True, error_model="numpy")
def _rect_cells(s, phi, b, grow, radius, c0, c1, Rp, lam_hi, step, n, out, start):
    """Cell ranges where a point turned by λ lies in a tool cylinder; see rect_intervals.

    Writes up to 4 (i0, i1) rows into ``out[start:]``; returns the new end.
    """
    rad = radius + grow
    hw2 = rad * rad - b * b
    if hw2 < 0.0 or rad <= 0.0:
        return start
    hw = math.sqrt(hw2)
    xa = -Rp - hw
    xb = -Rp + hw
    ya = c0 - grow
    yb = c1 + grow
    if xa > s or xb < -s or ya > s or yb < -s or ya > yb or s <= 0.0:
        return start
    # The circle of radius s passes beyond the rectangle's farthest corner
    # (by more than 1e-9 mm): no arc meets it (the closed form, in exact
    # arithmetic, would give no cell either).
    fx = max(-xa, xb)
    fy = max(-ya, yb)
    if s > math.sqrt(fx * fx + fy * fy) + 1e-9:
        return start
    inv = 1.0 / s
    # acos(±1) written out where the ratio is clipped (the same values).
    a1 = math.pi if xa <= -s else math.acos(_clip1(xa * inv))
    a2 = 0.0 if xb >= s else math.acos(_clip1(xb * inv))
    b1 = math.pi if ya <= -s else math.acos(_clip1(ya * inv))
    b2 = 0.0 if yb >= s else math.acos(_clip1(yb * inv))
    cx = 0.5 * (a1 + a2)
    wx = 0.5 * (a1 - a2)
    cy = 0.5 * (b1 + b2)
    wy = 0.5 * (b1 - b2)
    win_c = 0.5 * lam_hi
    end = start
    for sx in (1.0, -1.0):
        for sy in (1.0, -1.0):
            cc1 = sx * cx
            cc2 = 0.5 * math.pi + sy * cy
            d = _wrap(cc2 - cc1)
            lo = max(-wx, d - wy)
            hi = min(wx, d + wy)
            if hi < lo:
                continue
            mid = cc1 + 0.5 * (lo + hi) - phi
            half = 0.5 * (hi - lo)
            mid = win_c + _wrap(mid - win_c)
            lo_l = max(mid - half, 0.0)
            hi_l = min(mid + half, lam_hi)
            if hi_l < lo_l:
                continue
            i0 = int(math.ceil(lo_l / step - 1e-12))
            i1 = int(math.floor(hi_l / step + 1e-12))
            if i0 < 1:
                i0 = 1
            if i1 > n - 1:
                i1 = n - 1
            if i0 <= i1:
                out[end, 0] = i0
                out[end, 1] = i1
                end += 1
    return end


@njit(cache=True, error_model="numpy")
def _seg_dist(rho, z, p0r, p0z, p1r, p1z):
    d0 = p1r - p0r
    d1 = p1z - p0z
    l2 = d0 * d0 + d1 * d1
    if l2 == 0.0:
        return math.hypot(rho - p0r, z - p0z)
    t = ((rho - p0r) * d0 + (z - p0z) * d1) / l2
    if t < 0.0:
        t = 0.0
    elif t > 1.0:
        t = 1.0
    return math.hypot(rho - p0r - t * d0, z - p0z - t * d1)


@njit(cache=True, error_model="numpy")
def _cutter_sd(rho, z, R, r, L):
    """Scalar twin of geometry.cutter.cutter_profile_sd."""
    Rp = R - r
    d = _seg_dist(rho, z, 0.0, 0.0, Rp, 0.0)
    d = min(d, _seg_dist(rho, z, R, r, R, L))
    d = min(d, _seg_dist(rho, z, 0.0, L, R, L))
    dr = rho - Rp
    dz = z - r
    if dr >= 0.0 and dz <= 0.0:
        d = min(d, abs(math.hypot(dr, dz) - r))
    low = r - z
    if low < 0.0:
        low = 0.0
    elif low > r:
        low = r
    width = Rp + math.sqrt(max(r * r - low * low, 0.0))
    if z >= 0.0 and z <= L and rho <= width:
        return -d
    return d


@njit(cache=True, error_model="numpy")
def _tool_sd(rho, z, R, r, L, holders):
    """Scalar twin of geometry.cutter.tool_profile_sd (holders rows: radius, z0, z1)."""
    sd = _cutter_sd(rho, z, R, r, L)
    for h in range(holders.shape[0]):
        qx = rho - holders[h, 0]
        qz = abs(z - 0.5 * (holders[h, 1] + holders[h, 2])) - 0.5 * (holders[h, 2] - holders[h, 1])
        o = math.hypot(max(qx, 0.0), max(qz, 0.0)) + min(max(qx, qz), 0.0)
        if o < sd:
            sd = o
    return sd


@njit(cache=True, error_model="numpy")
def _tool_hit(rho, z, R, r, L, holders, grow):
    """Scalar twin of collision.tool_hit."""
    if _tool_sd(rho, z, R, r, L, holders) < grow:
        return True
    if rho <= R + grow and z >= r - grow and z <= L + grow and R + grow > 0.0:
        return True
    for h in range(holders.shape[0]):
        rad = holders[h, 0]
        if rho <= rad + grow and z >= holders[h, 1] - grow and z <= holders[h, 2] + grow:
            if rad + grow > 0.0:
                return True
    return False


@njit(cache=True, inline="always", error_model="numpy")
def _upright_far(rho, h, R, holders):
    """A lower bound on `_tool_sd` (ρ, h): the least over the tool's parts of their box bounds.

    The cutter lies in ρ ≤ R, z ≥ 0 (bound max(ρ − R, −h)); a holder segment
    in ρ ≤ its radius, z ≥ its start (max(ρ − radius, start − h)). Each
    part's signed distance is at least its bound, inside and out, and
    `_tool_sd` is their least.
    """
    low = max(rho - R, -h)
    for t in range(holders.shape[0]):
        low = min(low, max(rho - holders[t, 0], holders[t, 1] - h))
    return low


@njit(cache=True, error_model="numpy")
def _ball_may_hit(rho, z, R, r, L, holders, radius, grow):
    """Scalar twin of collision.ball_may_hit."""
    slack = grow * math.sqrt(2.0) if grow > 0.0 else grow
    return _tool_sd(rho, z, R, r, L, holders) < radius + slack


@njit(cache=True, error_model="numpy")
def _local(P, F, q):
    dx = q[0] - P[0]
    dy = q[1] - P[1]
    dz = q[2] - P[2]
    x = F[0, 0] * dx + F[0, 1] * dy + F[0, 2] * dz
    y = F[1, 0] * dx + F[1, 1] * dy + F[1, 2] * dz
    h = F[2, 0] * dx + F[2, 1] * dy + F[2, 2] * dz
    return x, y, h


@njit(cache=True, inline="always", error_model="numpy")
def _turn(F, d):
    """The direction d (3,) in the local frame F (rows X_L, Y_L, Z_L)."""
    return (
        F[0, 0] * d[0] + F[0, 1] * d[1] + F[0, 2] * d[2],
        F[1, 0] * d[0] + F[1, 1] * d[1] + F[1, 2] * d[2],
        F[2, 0] * d[0] + F[2, 1] * d[1] + F[2, 2] * d[2],
    )


@njit(cache=True, error_model="numpy")
def _half_widths(rects, grow, b, first, hw):
    """Half-widths ``hw[t]`` of the tool cylinders grown by ``grow`` at lateral offset b.

    ``hw[t] < 0`` marks a cylinder the offset misses (and the rows before
    ``first``); returns whether any is met. (A plain call, which LLVM
    inlines: as fast as the loop written out at each of its four callers.)
    """
    any_ = False
    for t in range(rects.shape[0]):
        rad = rects[t, 0] + grow
        hw2 = rad * rad - b * b
        if t < first or hw2 < 0.0 or rad <= 0.0:
            hw[t] = -1.0
        else:
            hw[t] = math.sqrt(hw2)
            any_ = True
    return any_


@njit(cache=True, error_model="numpy")
def _inside(a, c, grow, cl, sl, rects, hw, Rp):
    """Is the point (a, c) turned by λ (cos cl, sin sl) inside a grown rectangle?

    Branch-free (``hw[t] < 0`` marks an empty section): the outcome is hard
    to predict, and mispredicted branches cost more than the arithmetic.
    """
    ap = a * cl - c * sl
    cp = a * sl + c * cl
    x = abs(ap + Rp)
    hit = False
    for t in range(rects.shape[0]):
        hit |= (cp >= rects[t, 1] - grow) & (cp <= rects[t, 2] + grow) & (x <= hw[t])
    return hit


@njit(cache=True, inline="always", error_model="numpy")
def _sort_rows(rows, lo, hi):
    """Sort rows ``rows[lo:hi]`` (int64 (start, end) pairs) by start in place: a few rows."""
    for u in range(lo + 1, hi):
        v = u
        while v > lo and rows[v - 1, 0] > rows[v, 0]:
            t0 = rows[v - 1, 0]
            t1 = rows[v - 1, 1]
            rows[v - 1, 0] = rows[v, 0]
            rows[v - 1, 1] = rows[v, 1]
            rows[v, 0] = t0
            rows[v, 1] = t1
            v -= 1


@njit(cache=True, inline="always", error_model="numpy")
def _bins(x, y, W, k, uniform, segs):
    """θ bins where |b| = |−x sin θ + y cos θ| may be ≤ W, as sorted runs ``segs[:count]``.

    b = ρ sin(ψ − θ) with (x, y) = ρ (cos ψ, sin ψ): the bins within
    asin(W/ρ) of ψ and of ψ + π, one bin more on each side (θ_j = 2πj/k when
    ``uniform``; otherwise every bin). The caller still tests b itself.
    """
    rho = math.sqrt(x * x + y * y)
    if not uniform or rho <= W * (1.0 + 1e-9) + 1e-9:
        segs[0, 0] = 0
        segs[0, 1] = k - 1
        return 1
    alpha = math.asin(W / rho)
    psi = math.atan2(y, x)
    dth = TWO_PI / k
    n = 0
    for half in range(2):
        centre = psi + half * math.pi
        j0 = int(math.floor((centre - alpha) / dth)) - 1
        j1 = int(math.ceil((centre + alpha) / dth)) + 1
        if j1 - j0 + 1 >= k:
            segs[0, 0] = 0
            segs[0, 1] = k - 1
            return 1
        shift = (j0 // k) * k
        j0 -= shift
        j1 -= shift
        if j1 < k:
            segs[n, 0] = j0
            segs[n, 1] = j1
            n += 1
        else:
            segs[n, 0] = j0
            segs[n, 1] = k - 1
            segs[n + 1, 0] = 0
            segs[n + 1, 1] = j1 - k
            n += 2
    # Sort the (≤ 4) runs by start and merge overlapping ones.
    _sort_rows(segs, 0, n)
    m = 0
    for u in range(n):
        if m > 0 and segs[u, 0] <= segs[m - 1, 1] + 1:
            segs[m - 1, 1] = max(segs[m - 1, 1], segs[u, 1])
        else:
            segs[m, 0] = segs[u, 0]
            segs[m, 1] = segs[u, 1]
            m += 1
    return m


@njit(cache=True, inline="always", error_model="numpy")
def _seg_total(segs, n):
    """Bins in the runs ``segs[:n]``."""
    tot = 0
    for u in range(n):
        tot += segs[u, 1] - segs[u, 0] + 1
    return tot


@njit(cache=True, inline="always", error_model="numpy")
def _seg_at(segs, n, jj):
    """The jj-th bin of the runs ``segs[:n]`` (ascending)."""
    for u in range(n):
        w = segs[u, 1] - segs[u, 0] + 1
        if jj < w:
            return segs[u, 0] + jj
        jj -= w
    return -1


@njit(cache=True, inline="always", error_model="numpy")
def _arc_box(a, c, cl0, sl0, cl1, sl1):
    """Box (x0, x1, y0, y1) around the point (a, c) turned by λ over [λ0, λ1], λ1 − λ0 < π.

    The turned point (a cos λ − c sin λ, a sin λ + c cos λ) runs
    counter-clockwise on a circle: the endpoints' box, extended to the radius
    on each axis the arc crosses, padded by 1e-9 mm.
    """
    x0 = a * cl0 - c * sl0
    y0 = a * sl0 + c * cl0
    x1 = a * cl1 - c * sl1
    y1 = a * sl1 + c * cl1
    xlo = min(x0, x1)
    xhi = max(x0, x1)
    ylo = min(y0, y1)
    yhi = max(y0, y1)
    if y0 < 0.0 <= y1 or y0 > 0.0 >= y1 or x0 > 0.0 >= x1 or x0 < 0.0 <= x1:
        s = math.sqrt(a * a + c * c) * (1.0 + 1e-12)
        if y0 < 0.0 <= y1:
            xhi = s
        if y0 > 0.0 >= y1:
            xlo = -s
        if x0 > 0.0 >= x1:
            yhi = s
        if x0 < 0.0 <= x1:
            ylo = -s
    return xlo - 1e-9, xhi + 1e-9, ylo - 1e-9, yhi + 1e-9


@njit(cache=True, inline="always", error_model="numpy")
def _turned_range(a, c, s, cl0, sl0, cl1, sl1):
    """Ranges (cp_lo, cp_hi, ap_lo, ap_hi) of the point (a, c) turned by λ over [λ0, λ1].

    ``s = ‖(a, c)‖``; λ1 − λ0 < π. The turned point's axial cp = a sin λ +
    c cos λ and across ap = a cos λ − c sin λ are sinusoids with cp' = ap and
    ap' = −cp: each takes its extremes at the ends, or ±s where its slope
    changes sign in between (tighter than the endpoints' box grown by the
    sagitta). Not padded: rounding moves them by ~1e-16·s, the caller pads.
    """
    ap1 = a * cl0 - c * sl0
    cp1 = a * sl0 + c * cl0
    ap2 = a * cl1 - c * sl1
    cp2 = a * sl1 + c * cl1
    # Written without branches (& for and): the near stage's first test runs
    # it for all of a cluster's members in a loop that vectorises.
    cp_hi = s if (ap1 > 0.0) & (ap2 < 0.0) else max(cp1, cp2)
    cp_lo = -s if (ap1 < 0.0) & (ap2 > 0.0) else min(cp1, cp2)
    ap_hi = s if (cp1 < 0.0) & (cp2 > 0.0) else max(ap1, ap2)
    ap_lo = -s if (cp1 > 0.0) & (cp2 < 0.0) else min(ap1, ap2)
    return cp_lo, cp_hi, ap_lo, ap_hi


@njit(cache=True, inline="always", error_model="numpy")
def _sine_below(A, B, C, cl0, sl0, cl1, sl1):
    """Is f(λ) = A sin λ + B cos λ below C − 1e-9 all over [λ0, λ1] (λ1 − λ0 < π)?

    A sinusoid over less than π takes its largest value at an end unless it
    rises at λ0 and falls at λ1 (f' = A cos λ − B sin λ), and then that value
    is at most ‖(A, B)‖; every test is padded by 1e-9 against rounding.
    """
    if A * sl0 + B * cl0 >= C - 1e-9 or A * sl1 + B * cl1 >= C - 1e-9:
        return False
    return A * cl0 - B * sl0 <= -1e-9 or A * cl1 - B * sl1 >= 1e-9 or math.hypot(A, B) < C - 1e-9


@njit(cache=True, inline="always", error_model="numpy")
def _corner_band_run(ap_lo, ap_hi, cp_hi, far, rr2, Rp):
    """Is a near member, turned over a run of cells, in `_corner_miss`'s band at every one?

    ``[ap_lo, ap_hi]``, ``cp_hi``: its turned coordinates' ranges over the
    run, padded for rounding; ``far``: its distance qs from the tube centre
    is beyond √``rr2`` (+1e-9 in the squares); ``rr2 = (r_f − shrink + 1e-9)²``.
    Below the centre plane (cp < 0) the band needs ρ > R' and a distance
    from the tube's centre circle beyond √rr2, where ρ = ‖(ap + R', b)‖:

    - ahead of the tube centre (ap > 0): ρ − R' ≥ ap ≥ 0, so the distance
      is at least ‖(ap, cp)‖ = qs, the same at every λ;
    - behind the axis (X = ap + R' < −R'): ρ ≥ |X| > R', so the distance is
      at least ‖(|X| − R', cp)‖ at the run's least |X| and |cp|.

    Either way `_cutter_sd` < −shrink is false at every cell of the run.
    Without branches, for the near stage's vectorised first test.
    """
    xh = ap_hi + Rp
    dx = -xh - Rp
    return (cp_hi < 0.0) & (
        (far & (ap_lo > 0.0)) | ((xh < -Rp) & (dx * dx + cp_hi * cp_hi > rr2 + 1e-9))
    )


@njit(cache=True, inline="always", error_model="numpy")
def _reach_radius(x, y, c, grow, first, rects):
    """The widest tool cylinder (rows ``first``…) a ball at (x, y, c) grown by grow may enter.

    (x, y, c) from the tube centre (c = h − r_f), ``grow`` its radius plus its
    points' growth. A point in cylinder t is at least the cylinder's start
    rects[t, 1] ≥ 0 from the tube centre along the axis, so cylinders that
    start beyond the ball's reach get no cell from `_rect_cells`; 0 when none
    is left. Pass 1 takes the cluster's θ bins (`_bins`) at this radius.
    """
    reach = math.sqrt(x * x + y * y + c * c) + grow + 1e-6
    rho = 0.0
    for t in range(first, rects.shape[0]):
        if rects[t, 1] <= reach:
            rho = max(rho, rects[t, 0])
    return rho


@njit(cache=True, inline="always", error_model="numpy")
def _box_may_hit(a, c, grow, rects, hw, Rp, cl0, sl0, cl1, sl1):
    """`_arc_box` against the cylinders of `_inside` (half-widths ``hw``, < 0 = skipped)."""
    xlo, xhi, ylo, yhi = _arc_box(a, c, cl0, sl0, cl1, sl1)
    xlo += Rp
    xhi += Rp
    for t in range(rects.shape[0]):
        h = hw[t] + 1e-9
        if hw[t] >= 0.0 and xlo <= h and xhi >= -h:
            if ylo <= rects[t, 2] + grow and yhi >= rects[t, 1] - grow:
                return True
    return False


@njit(cache=True, inline="always", error_model="numpy")
def _corner_miss(dr, qb, cp, Rp, rr2):
    """Is a point surely not cut, for being in the corner band outside the tube?

    ``(dr, qb)`` its coordinates across the axis, ``cp`` its height above the
    tube centre (upright frame), ``rr2 = (r_f − shrink + 1e-9)²``. Below the
    tube centre and beyond the flat bottom (ρ > R − r_f) the cutting part is
    the tube; a point farther than r_f − shrink from the tube's centre circle
    is not ``shrink`` inside the tool, and for an obstacle (shrink = −margin)
    not within the margin of it either (the bottom and the flank are farther
    still). So `_cutter_sd` < −shrink is false there; the 1e-9 mm keeps the
    answer clear of rounding. Skips the exact distance for most near-stage
    candidates.
    """
    if cp >= 0.0:
        return False
    rho2 = dr * dr + qb * qb
    if rho2 <= Rp * Rp:
        return False
    dx = math.sqrt(rho2) - Rp
    return dx * dx + cp * cp > rr2


@njit(cache=True, inline="always", error_model="numpy")
def _arc_may_hit(a, c, b, grow, first, rects, Rp, cl0, sl0, cl1, sl1):
    """May the point (a, b, c), turned by some λ in [λ0, λ1], lie in a tool cylinder grown by grow?

    A cheap superset of `_rect_cells` (no trigonometry): the turned point
    (a', c') = (a cos λ − c sin λ, a sin λ + c cos λ) runs counter-clockwise
    on a circle (λ1 − λ0 < π); its box is the endpoints' box, extended to the
    radius on each axis the arc crosses, padded by 1e-9 mm. Rows ``first``…
    of ``rects`` are tested.
    """
    xlo, xhi, ylo, yhi = _arc_box(a, c, cl0, sl0, cl1, sl1)
    xlo += Rp
    xhi += Rp
    for t in range(first, rects.shape[0]):
        rad = rects[t, 0] + grow
        hw2 = rad * rad - b * b
        if hw2 < 0.0 or rad <= 0.0:
            continue
        hw = math.sqrt(hw2) + 1e-9
        if xlo <= hw and xhi >= -hw and ylo <= rects[t, 2] + grow and yhi >= rects[t, 1] - grow:
            return True
    return False


@njit(cache=True, inline="always", error_model="numpy")
def _arcs_may_hit(a0, a1, c, grow, first, rects, Rp, cl0, sl0, cl1, sl1):
    """May a point (a, b, c), a in [a0, a1], any b, pass `_arc_may_hit` over [λ0, λ1] ⊂ [0, π/2]?

    With cos λ, sin λ ≥ 0 the turned point (a cos λ − c sin λ, a sin λ + c cos λ)
    lies, at each λ, between those of (a0, c) and (a1, c) (rounding is
    monotone), so in the union of their arc boxes (`_arc_box`, padded 1e-9 mm
    more here: the single box may reach s·1e-12 beyond where its arc crosses an
    axis); b = 0 gives every cylinder its widest section. False: no such
    point's `_arc_may_hit` is true.
    """
    xlo, xhi, ylo, yhi = _arc_box(a0, c, cl0, sl0, cl1, sl1)
    x2, x3, y2, y3 = _arc_box(a1, c, cl0, sl0, cl1, sl1)
    xlo = min(xlo, x2) + Rp - 1e-9
    xhi = max(xhi, x3) + Rp + 1e-9
    ylo = min(ylo, y2) - 1e-9
    yhi = max(yhi, y3) + 1e-9
    for t in range(first, rects.shape[0]):
        rad = rects[t, 0] + grow
        if rad <= 0.0:
            continue
        hw = rad + 1e-9
        if xlo <= hw and xhi >= -hw and ylo <= rects[t, 2] + grow and yhi >= rects[t, 1] - grow:
            return True
    return False


@njit(cache=True, inline="always", error_model="numpy")
def _disc_cells(cells, count, a, b, c, na, nb, nc, rw, half, grow, first, rects, Rp, cosl, sinl):
    """Keep the cells where a point of a disc may lie in a cylinder ``first``… grown by grow.

    The disc: centre (a, b, c) in a θ bin's coordinates (c = h − r), unit
    normal (na, nb, nc) there, radius ``rw``, half-thickness ``half``
    (`collision.disc_bounds`). Turned by λ, a point's distance from the axis
    is at least the centre's, ρ, less the disc's extent along the centre's
    direction u from the axis (rw·√(1 − (u·n')²) + half·|u·n'|, n' the turned
    normal), and its height differs from the centre's by at most the extent
    along the axis; a cell where this misses every cylinder (radius + grow,
    ends ∓ grow) is dropped (`_inside` could be true for none of the disc's
    points there). Compacts ``cells[:count]`` in place; returns the new count.
    """
    both = rw + half
    m = 0
    for v in range(count):
        i = cells[v]
        cl = cosl[i]
        sl = sinl[i]
        x = a * cl - c * sl + Rp
        cp = a * sl + c * cl
        rho = math.sqrt(x * x + b * b)
        keep = False
        for t in range(first, rects.shape[0]):
            gap = rho - rects[t, 0] - grow  # how far the centre is outside the cylinder
            if gap > both:
                continue
            if cp + both < rects[t, 1] - grow or cp - both > rects[t, 2] + grow:
                continue
            if gap > half and rho > 0.0:
                un = (x * (na * cl - nc * sl) + b * nb) / rho
                if gap > rw * math.sqrt(max(0.0, 1.0 - un * un)) + half * abs(un):
                    continue
            ncp = na * sl + nc * cl
            ext = rw * math.sqrt(max(0.0, 1.0 - ncp * ncp)) + half * abs(ncp)
            if cp + ext < rects[t, 1] - grow or cp - ext > rects[t, 2] + grow:
                continue
            keep = True
            break
        if keep:
            cells[m] = i
            m += 1
    return m


@njit(cache=True, error_model="numpy")
def _envelope(settled, lo, hi):
    """Per θ bin the first and last unsettled cell with index ≥ 1 (lo > hi: none)."""
    k, n = settled.shape
    for j in range(k):
        lo[j] = n
        hi[j] = 0
        for i in range(1, n):
            if not settled[j, i]:
                lo[j] = i
                break
        for i in range(n - 1, 0, -1):
            if not settled[j, i]:
                hi[j] = i
                break


@njit(cache=True, inline="always", error_model="numpy")
def _shrink_envelope(settled, j, lo, hi):
    """Move bin j's envelope (`_envelope`) past cells settled since."""
    while lo[j] <= hi[j] and settled[j, lo[j]]:
        lo[j] += 1
    while hi[j] >= lo[j] and settled[j, hi[j]]:
        hi[j] -= 1


@njit(cache=True, inline="always", error_model="numpy")
def _collect(rng, r0, m, settled, j, e0, e1, cells):
    """The unsettled cells of ranges ``rng[r0:r0 + m]`` in bin j, sorted, without repeats.

    Only cells in the bin's envelope e0..e1 (`_envelope`: the others are
    settled) are looked at. The ranges are sorted by start in place (there
    are a few), then each is swept from past the last cell written, so no
    cell is written twice; the sweep is branch-free (every cell is stored,
    the count advances past the unsettled ones), as the settled pattern is
    hard to predict. Writes ``cells[:count]``; returns count.
    """
    _sort_rows(rng, r0, r0 + m)
    count = 0
    nxt = e0  # the first cell not yet swept
    for u in range(r0, r0 + m):
        i1 = min(rng[u, 1], e1)
        for i in range(max(rng[u, 0], nxt), i1 + 1):
            cells[count] = i
            count += 1 - np.int64(settled[j, i])
        nxt = max(nxt, i1 + 1)
    return count


@njit(cache=True, error_model="numpy")
def _compact(cells, ncell, settled, j):
    """Drop settled cells from the list; returns the new length."""
    m = 0
    for u in range(ncell):
        if not settled[j, cells[u]]:
            cells[m] = cells[u]
            m += 1
    return m


@njit(cache=True, error_model="numpy")
def seed_cells(
    P, F, ct, st, lam, R, r, L, rects, r_near,
    npoints, nshrink, nobstacle, points, shrink, obstacle,
    hint, near, settled, rg, gc, who, tent, late, which,
):  # fmt: skip
    """Test, at each open cell with λ > 0, what blocked it and 4 cells by it at a neighbour.

    ``hint`` (k, n) int64 is a neighbour's ``who`` (`point_kernel`; < 0: no
    point); only near-stage points (``near``) or only far-stage points are
    taken. Each is tested at its cell exactly as `point_kernel` tests it
    there (the same arithmetic, the same near / far test and RG / GC kind at
    this contact), so a hit is a cell that `point_kernel` blocks too; it
    settles the cell and sets ``rg`` or ``gc`` and ``who``, and ``tent`` where
    a far-stage point blocked it (a near point may block it too). Returns the
    number of cells settled. Which label a cell blocked by both kinds gets
    depends on the order of the tests: `point_kernel` relabels the ``tent``
    cells whose label reaches the output (`_relabel`). ``which``: 0 every
    cell, 1 the cells not ``late``, 2 only the ``late`` ones (``late`` (k, n)
    bool, or (0, 0) for none); far-stage hits are ``tent`` unless ``which``
    is 2.
    """
    k = ct.shape[0]
    n = lam.shape[0]
    Rp = R - r
    T = rects.shape[0]
    hw = np.empty(T)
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
                kind = _hint_kind(
                    code, j, i, P, F, ct, st, cosl, sinl, R, r, L, Rp, rects, hw, r_near,
                    npoints, nshrink, nobstacle, points, shrink, obstacle,
                )  # fmt: skip
                if kind == 0:
                    continue
                settled[j, i] = True
                who[j, i] = code
                count += 1
                if kind == 1:
                    rg[j, i] = True
                else:
                    gc[j, i] = True
                if not near and which != 2:
                    tent[j, i] = True
                break
    return count


@njit(cache=True, inline="always", error_model="numpy")
def _hint_kind(
    code, j, i, P, F, ct, st, cosl, sinl, R, r, L, Rp, rects, hw, r_near,
    npoints, nshrink, nobstacle, points, shrink, obstacle,
):  # fmt: skip
    """Whether hint point ``code`` blocks cell (j, i) as `point_kernel` tests it.

    Returns 0 (no), 1 (RG) or 2 (GC).
    """
    q = code >> 1
    cl = cosl[i]
    sl = sinl[i]
    if code & 1:
        # Near stage: the exact cutting part (see point_kernel).
        qx, qy, qh = _local(P, F, npoints[q])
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
        if _corner_miss(ap + Rp, qb, cp, Rp, rr2):
            return 0
        if _cutter_sd(math.hypot(ap + Rp, qb), cp + r, R, r, L) < -sh:
            return 2 if nobstacle[q] else 1
        return 0
    # Far stage: flank and holder cylinders (see point_kernel).
    qx, qy, qh = _local(P, F, points[q])
    is_rg = (not obstacle[q]) and math.sqrt(qx * qx + qy * qy + qh * qh) <= r_near
    qb = -qx * st[j] + qy * ct[j]
    g = -shrink[q]
    first = 1 if is_rg else 0
    any_ = _half_widths(rects, g, qb, first, hw)
    if not any_:
        return 0
    qa = qx * ct[j] + qy * st[j]
    qc = qh - r
    if _inside(qa, qc, g, cl, sl, rects, hw, Rp):
        return 1 if is_rg else 2
    return 0


@njit(cache=True, error_model="numpy")
def _near_stage(
    P, F, ct, st, lam, cosl, sinl, R, r, L, r_near, uniform,
    near1, npoints, nshrink, nobstacle, nc1, nrad1, nsh1, noff1, nkids1,
    settled, rg, gc, who, stats, env_lo, env_hi, buf, segs, cells0, boxed,
):  # fmt: skip
    """The near stage of `point_kernel`: the exact cutting part against the points near P.

    Fine clusters of the near cloud: closed-form candidate cells of the
    cluster ball, then each member at those cells (box first, then the exact
    distance). Settles the cells it blocks (RG for part points, GC for
    obstacle points) and records their blocker in ``who``; ``env_lo``,
    ``env_hi``, ``buf``, ``segs``, ``cells0`` are work arrays.
    ``boxed``: drop the cells no member of a cluster can reach by the
    members' box (needs every λ within [0, π/2]; `point_kernel` passes
    ``λ_max ≤ π/2``); the same cells and labels either way.
    """
    k = ct.shape[0]
    n = lam.shape[0]
    Rp = R - r
    step = lam[1] - lam[0] if n > 1 else 1.0
    lam_hi = lam[n - 1]
    # The cutting part's bounding cylinder, for `_arc_may_hit`.
    brect = np.array([[R, -r, L - r]])
    # Per θ bin, the first and last unsettled cell > 0 (a pair's arc is tested
    # over that range only: a pair with no unsettled candidate does nothing).
    _envelope(settled, env_lo, env_hi)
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
        x, y, h = _local(P, F, nc1[i1])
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
            qx, qy, qh = _local(P, F, npoints[q])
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
        nseg = _bins(x, y, R + g, k, uniform, segs)
        # Within the cutter's reach of the contact (every bin): the ball meets
        # the cutting part's bounding cylinder nearly everywhere, so its closed
        # form is skipped and the whole envelope goes to the members' filters
        # (a superset of its cells: the same cells in the end, less work).
        nbin = _seg_total(segs, nseg)
        every = nbin == k
        for jj in range(nbin):
            j = _seg_at(segs, nseg, jj)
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
                if _sine_below(ahi, chi_c, bot, cosl[e0], sinl[e0], cosl[e1], sinl[e1]):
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
                        and _sine_below(ahi, chi_c, bot, cosl[i], sinl[i], cosl[e1], sinl[e1])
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
                        and _sine_below(chi_c, -alo, Rp - wid, cosl[e0], sinl[e0], cosl[i], sinl[i])
                    ):
                        e0 = i + 1
                        if e0 > e1:
                            continue
            if not _arc_may_hit(a, c, b, g, 0, brect, Rp, cosl[e0], sinl[e0], cosl[e1], sinl[e1]):
                continue
            if every:
                buf[0, 0] = e0
                buf[0, 1] = e1
                m = 1
            else:
                s = math.hypot(a, c)
                phi = math.atan2(c, a)
                m = _rect_cells(s, phi, b, g, R, -r, L - r, Rp, lam_hi, step, n, buf, 0)
            stats[6] += 1
            # The unsettled cells of the ranges, sorted, without repeats.
            n0 = _collect(buf, 0, m, settled, j, e0, e1, cells0)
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
                cp_lo, cp_hi, ap_lo, ap_hi = _turned_range(qa, qc, qs, cl0, sl0, cl1, sl1)
                gq = 1e-9 + 1e-12 * qs
                clo = -r + sh - 1e-9
                chi = L - r - sh + 1e-9
                far_c = qs * qs > rr2[w] + 1e-9
                band = _corner_band_run(ap_lo - gq, ap_hi + gq, cp_hi + gq, far_c, rr2[w], Rp)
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
                    cp_lo, cp_hi, ap_lo, ap_hi = _turned_range(
                        qa, qc, qs, cosl[ilo], sinl[ilo], cosl[ihi], sinl[ihi]
                    )
                    gq = 1e-9 + 1e-12 * qs
                    if ap_lo + Rp - gq > hwq or ap_hi + Rp + gq < -hwq:
                        continue
                    if cp_lo - gq > chi or cp_hi + gq < clo:
                        continue
                    # In the corner band outside the tube all over the run.
                    if _corner_band_run(ap_lo - gq, ap_hi + gq, cp_hi + gq, far_c, rr2[w], Rp):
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
                        if _corner_miss(ap + Rp, qb, cp, Rp, rr2[w]):
                            continue
                        stats[7] += 1
                        if _cutter_sd(math.hypot(ap + Rp, qb), cp + r, R, r, L) < -sh:
                            settled[j, i] = True
                            who[j, i] = 2 * mem_q[w] + 1
                            near_hit = True
                            if obst:
                                gc[j, i] = True
                            else:
                                rg[j, i] = True
            if near_hit:
                _shrink_envelope(settled, j, env_lo, env_hi)


@njit(cache=True, error_model="numpy")
def carry_hint(
    hint, memo, Pp, Fp, P, F, du, dv,
    npoints, ngrid, ngrid_at, ngu, ngv, nfu, nfv,
    points, grid, grid_at, gu, gv,
):  # fmt: skip
    """A neighbour's blockers carried along with the contact (the next `point_kernel`'s hint).

    ``hint`` (k, n) is the ``who`` of the contact (Pp, Fp); this contact (P,
    F) is (du, dv) nodes further on in the sample grid. A cell (θ, λ) is a
    posture in the contact's own frame, so the point that blocks it here is
    likely the one sitting where the neighbour's blocker sat in the
    neighbour's frame: P + Fᵀ·(Fp·(X − Pp)). For a part point on a grid
    (``grid``, ``grid_at``: node of each point and point at each node,
    (gu, gv) nodes; the near cloud's grid is (nfu, nfv) times finer) that is
    the node nearest that place, found by descent over the 8 neighbouring
    nodes from the node moved by (du, dv). Obstacle points and points off
    any grid stay. A hint only orders the tests: no cell or output label
    depends on it. ``memo`` (> every code,) int64, all −1: each distinct code
    is carried once (all −1 again on return).
    """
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
            if near:
                pts, gr, gat, GU, GV, fu, fv = npoints, ngrid, ngrid_at, ngu, ngv, nfu, nfv
            else:
                pts, gr, gat, GU, GV, fu, fv = points, grid, grid_at, gu, gv, 1, 1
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


@njit(cache=True, error_model="numpy")
def within(centres, C, radius):
    """Sorted indices of the ``centres`` within ``radius`` of C (the boundary included)."""
    r2 = radius * radius
    out = np.empty(centres.shape[0], np.int64)
    m = 0
    for i in range(centres.shape[0]):
        dx = centres[i, 0] - C[0]
        dy = centres[i, 1] - C[1]
        dz = centres[i, 2] - C[2]
        if dx * dx + dy * dy + dz * dz <= r2:
            out[m] = i
            m += 1
    return out[:m]


@njit(cache=True, error_model="numpy")
def within2(c0, off0, kids0, c1, C, r0, r1):
    """Sorted level-1 clusters within ``r1`` of C: children of the level-0 ones within ``r0``."""
    top = within(c0, C, r0)
    r2 = r1 * r1
    cnt = 0
    for t in range(top.shape[0]):
        cnt += off0[top[t] + 1] - off0[top[t]]
    out = np.empty(cnt, np.int64)
    m = 0
    for t in range(top.shape[0]):
        i0 = top[t]
        for u in range(off0[i0], off0[i0 + 1]):
            i1 = kids0[u]
            dx = c1[i1, 0] - C[0]
            dy = c1[i1, 1] - C[1]
            dz = c1[i1, 2] - C[2]
            if dx * dx + dy * dy + dz * dz <= r2:
                out[m] = i1
                m += 1
    return np.sort(out[:m])


@njit(cache=True, error_model="numpy")
def _relabel(
    P, F, ct, st, lam, cosl, sinl, R, r, L, r_near, uniform,
    near1, npoints, nshrink, nobstacle, nc1, nrad1, nsh1, noff1, nkids1,
    settled, rg, gc, who, tent, stats, env_lo, env_hi, buf, segs, cells0,
):  # fmt: skip
    """The near stage's verdict at the tentatively labelled cells whose label is output.

    A cell a neighbour's far-stage blocker settled before the near stage
    (``tent``) is labelled GC; without the hint the near stage would have
    met it first and labelled it RG if a near point blocks it too. The label
    reaches the A-map only at the cell below a bin's λ_min and the cell
    above its feasible run (`amap.bounds`), and at every cell of a bin with
    nothing feasible (the most frequent label); those cells get the near
    stage now, alone, and become RG where it blocks them.
    """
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
    _near_stage(
        P, F, ct, st, lam, cosl, sinl, R, r, L, r_near, uniform,
        near1, npoints, nshrink, nobstacle, nc1, nrad1, nsh1, noff1, nkids1,
        shut, rg2, gc2, who2, stats, env_lo, env_hi, buf, segs, cells0,
        lam[n - 1] <= 0.5 * math.pi,
    )  # fmt: skip
    for j in range(k):
        for i in range(n):
            if open_[j, i] and shut[j, i]:
                rg[j, i] = rg2[j, i]
                gc[j, i] = gc2[j, i]
                who[j, i] = who2[j, i]


@njit(cache=True, error_model="numpy")
def point_kernel(
    P, F, ct, st, lam, R, r, L, rects, holders, r_near, h_floor,
    near1, npoints, nshrink, nobstacle, nc1, nrad1, nsh1, noff1, nkids1,
    points, shrink, obstacle,
    nodes0, c0, rad0, rep0, sh0, off0, kids0,
    c1, rad1, rep1, sh1, off1, kids1, dnrm0, drad0, dhalf0, dnrm1, drad1, dhalf1,
    settled, rg, gc, who, hint, has_hint, far_rg_free, stats, late,
):  # fmt: skip
    """RG/GC cells at one contact; updates ``settled``, ``rg``, ``gc`` (k, n) in place.

    ``who`` (k, n) int64: at each cell this call blocks with λ > 0, the
    blocking point — 2q + 1 for point q of the near cloud (``npoints``), 2q
    for point q of the far cloud (``points``) — for `seed_cells` at the next
    contact; other cells are left as they are.

    With ``has_hint``, ``hint`` (k, n) is a neighbouring contact's ``who``:
    its points are tested first (`seed_cells`), near-stage points before the
    near stage, far-stage points after it, so that cells blocked here too
    are settled before the search and fewer clusters are opened. The cells
    and labels are the same as without it when no obstacle point is within
    ``r_near`` of P (then every near-stage hit is RG, and the near stage,
    first in the order, labels every cell it blocks) and ``far_rg_free``
    (the caller's bound: a part point within ``r_near`` of P cannot enter
    the holder cylinders, so every far-stage hit is GC); otherwise the hint
    is ignored.

    ``late`` (k, n) bool, or (0, 0): the cells around the neighbour's run
    ends, whose far-stage hints wait for the near stage (see below).

    ``stats`` (8,) int64 accumulates work counters: level-0 pairs with candidate
    cells, their cells, child-ball tests, their cells, point tests, their
    cells, near-stage pairs, near-stage exact cells.
    """
    k = ct.shape[0]
    n = lam.shape[0]
    Rp = R - r
    step = lam[1] - lam[0] if n > 1 else 1.0
    lam_hi = lam[n - 1]
    buf = np.empty((8 * (rects.shape[0] + 1), 2), np.int64)
    # θ_j = 2πj/k (the A-map's grid)? Then a cluster's bins come from its
    # direction (`_bins`) instead of testing every bin.
    uniform = k > 0
    for j in range(k):
        tj = TWO_PI * j / k
        if abs(ct[j] - math.cos(tj)) > 1e-12 or abs(st[j] - math.sin(tj)) > 1e-12:
            uniform = False
    segs = np.empty((4, 2), np.int64)
    # λ = 0: upright on the flat bottom, tip at P, the same for every θ.
    free0 = False
    for j in range(k):
        if not settled[j, 0]:
            free0 = True
    if free0:
        hit_rg = False
        hit_gc = False
        # A point or ball whose `_upright_far` bound lies beyond its growth is
        # skipped without the exact distance (`_tool_hit`, `_ball_may_hit` false:
        # their cylinder tests fail there too).
        # Points within r_near of P: members of the near clusters. An RG hit
        # decides the label: nothing else need be looked at.
        for t in range(near1.shape[0]):
            if hit_rg:
                break
            i1 = near1[t]
            for w in range(noff1[i1], noff1[i1 + 1]):
                q = nkids1[w]
                x, y, h = _local(P, F, npoints[q])
                if math.sqrt(x * x + y * y + h * h) > r_near:
                    continue
                rho = math.hypot(x, y)
                g = -nshrink[q]
                if _upright_far(rho, h, R, holders) >= max(g, 0.0) + 1e-9:
                    continue
                if _tool_hit(rho, h, R, r, L, holders, g):
                    if not nobstacle[q]:
                        hit_rg = True
                        break
                    hit_gc = True
        if not hit_rg:
            for t0 in range(nodes0.shape[0]):
                i0 = nodes0[t0]
                x, y, h = _local(P, F, c0[i0])
                rho = math.hypot(x, y)
                g = -sh0[i0]
                if (
                    _upright_far(rho, h, R, holders)
                    >= rad0[i0] + (g * math.sqrt(2.0) if g > 0.0 else g) + 1e-9
                ):
                    continue
                if not _ball_may_hit(rho, h, R, r, L, holders, rad0[i0], g):
                    continue
                for u in range(off0[i0], off0[i0 + 1]):
                    i1 = kids0[u]
                    x, y, h = _local(P, F, c1[i1])
                    if not _ball_may_hit(math.hypot(x, y), h, R, r, L, holders, rad1[i1], -sh1[i1]):
                        continue
                    for w in range(off1[i1], off1[i1 + 1]):
                        q = kids1[w]
                        x, y, h = _local(P, F, points[q])
                        if _tool_hit(math.hypot(x, y), h, R, r, L, holders, -shrink[q]):
                            d = math.sqrt(x * x + y * y + h * h)
                            if (not obstacle[q]) and d <= r_near:
                                hit_rg = True
                            else:
                                hit_gc = True
        for j in range(k):
            if not settled[j, 0]:
                if hit_rg:
                    rg[j, 0] = True
                    settled[j, 0] = True
                elif hit_gc:
                    gc[j, 0] = True
                    settled[j, 0] = True
    # Near stage: the exact cutting part against points near the contact,
    # by fine clusters: closed-form candidate cells of the cluster ball, then
    # each member at those cells (box first, then the exact distance).
    cosl = np.cos(lam)
    sinl = np.sin(lam)
    use_hint = has_hint and far_rg_free
    if use_hint:
        for t in range(near1.shape[0]):
            i1 = near1[t]
            for w in range(noff1[i1], noff1[i1 + 1]):
                q = nkids1[w]
                if nobstacle[q]:
                    x, y, h = _local(P, F, npoints[q])
                    if math.sqrt(x * x + y * y + h * h) <= r_near + 1e-9:
                        use_hint = False
    # With a hint, the neighbour's far-stage blockers are tested first, then
    # its near-stage ones: a cell the far ones settle skips the near stage.
    # Its GC label is tentative (`tent`): a near point may block it too, and
    # the near stage, first in the order without the hint, would have made
    # it RG. The cells whose label reached the output at the neighbour
    # (``late``: around its bins' run ends) wait for the near stage, as
    # without the hint, so their labels are exact; the others whose label
    # reaches the output here get the near stage's test at the end
    # (`_relabel`).
    tent = np.zeros((k, n), np.bool_)
    if use_hint:
        seed_cells(
            P, F, ct, st, lam, R, r, L, rects, r_near, npoints, nshrink, nobstacle,
            points, shrink, obstacle, hint, 0, settled, rg, gc, who, tent, late, 1,
        )  # fmt: skip
        seed_cells(
            P, F, ct, st, lam, R, r, L, rects, r_near, npoints, nshrink, nobstacle,
            points, shrink, obstacle, hint, 1, settled, rg, gc, who, tent, late, 0,
        )  # fmt: skip
    env_lo = np.empty(k, np.int64)
    env_hi = np.empty(k, np.int64)
    cells0 = np.empty(n, np.int64)
    cells1 = np.empty(n, np.int64)
    _near_stage(
        P, F, ct, st, lam, cosl, sinl, R, r, L, r_near, uniform,
        near1, npoints, nshrink, nobstacle, nc1, nrad1, nsh1, noff1, nkids1,
        settled, rg, gc, who, stats, env_lo, env_hi, buf, segs, cells0,
        lam[n - 1] <= 0.5 * math.pi,
    )  # fmt: skip
    if use_hint:
        seed_cells(
            P, F, ct, st, lam, R, r, L, rects, r_near, npoints, nshrink, nobstacle,
            points, shrink, obstacle, hint, 0, settled, rg, gc, who, tent, late, 2,
        )  # fmt: skip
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
    _envelope(settled, env_lo, env_hi)
    pair_c = np.empty(nodes0.shape[0] * k, np.int64)  # index into nodes0
    pair_j = np.empty(nodes0.shape[0] * k, np.int64)
    pair_r = np.empty(nodes0.shape[0] * k + 1, np.int64)  # ranges pair_r[p]:pair_r[p + 1]
    ranges = np.empty((4096, 2), np.int64)  # grown as needed
    npair = 0
    nrange = 0
    quarter = lam_hi <= 0.5 * math.pi  # cos λ, sin λ ≥ 0 (`_arcs_may_hit`)
    nx = ny = nh = 0.0
    for t0 in range(nodes0.shape[0]):
        i0 = nodes0[t0]
        x, y, h = _local(P, F, c0[i0])
        grow0 = rad0[i0] - sh0[i0]
        if h + grow0 < h_floor:
            continue
        near0 = sh0[i0] >= 0.0 and math.sqrt(x * x + y * y + h * h) + rad0[i0] <= r_near
        first0 = 1 if near0 else 0
        c = h - r
        # Only the cylinders the cluster can reach widen its bins: close to
        # the contact, the flank alone (the holder starts 34 mm up).
        rho = _reach_radius(x, y, c, grow0, first0, rects)
        if rho == 0.0:
            continue
        nseg = _bins(x, y, rho + max(grow0, 0.0), k, uniform, segs)
        has_n = False  # the disc's normal in the local frame: when first needed
        gmax0 = max(-sh0[i0], 0.0) + 1e-6  # the points' growth (one kind per cluster)
        for us in range(nseg):
            # A run of bins at once: their a = x cos θ + y sin θ lie in [alo, ahi],
            # c is the same, their envelopes lie in [E0, E1]; when no point with
            # such a can meet a cylinder there (`_arcs_may_hit`), no bin of the
            # run would pass `_arc_may_hit` below.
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
                and not _arcs_may_hit(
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
                # The arc's box against each cylinder (`_arc_may_hit`'s test): the
                # closed form only for those it meets, as a cylinder it misses has
                # no cell in the envelope (the same cells as with every one's).
                # Written out: as a call this costs more than it saves.
                xlo, xhi, ylo, yhi = _arc_box(a, c, cosl[e0], sinl[e0], cosl[e1], sinl[e1])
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
                        m = _rect_cells(
                            s, phi, b, grow0, rects[t, 0], rects[t, 1], rects[t, 2], Rp, lam_hi,
                            step, n, buf, m,
                        )  # fmt: skip
                if m == 0:
                    continue
                # The unsettled cells of the ranges, sorted, without repeats.
                n0 = _collect(buf, 0, m, settled, j, env_lo[j], env_hi[j], cells0)
                if n0 == 0:
                    continue
                # The cluster's disc (`_disc_cells`): a pair with no cell left
                # is not kept for pass 2.
                if not has_n:
                    has_n = True
                    nx, ny, nh = _turn(F, dnrm0[i0])
                n0 = _disc_cells(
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
                qx, qy, qh = _local(P, F, points[q])
                is_rg = (not obstacle[q]) and math.sqrt(qx * qx + qy * qy + qh * qh) <= r_near
                qb = -qx * st[j] + qy * ct[j]
                g = -shrink[q]
                first = 1 if is_rg else 0
                any_ = _half_widths(rects, g, qb, first, hw)
                if any_:
                    qa = qx * ct[j] + qy * st[j]
                    qc = qh - r
                    hit = False
                    for v in range(n0):
                        i = cells0[v]
                        if _inside(qa, qc, g, cosl[i], sinl[i], rects, hw, Rp):
                            settled[j, i] = True
                            who[j, i] = 2 * q
                            hit = True
                            if is_rg:
                                rg[j, i] = True
                            else:
                                gc[j, i] = True
                    if hit:
                        _shrink_envelope(settled, j, env_lo, env_hi)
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
        n0 = _collect(ranges, r0, pair_r[p + 1] - r0, settled, j, env_lo[j], env_hi[j], cells0)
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
                kx, ky, kh = _local(P, F, c1[i1])
                kid_loc[nk, 0] = kx
                kid_loc[nk, 1] = ky
                kid_loc[nk, 2] = kh
                kid_loc[nk, 3] = rad1[i1] - sh1[i1]
                kid_near[nk] = (
                    sh1[i1] >= 0.0 and math.sqrt(kx * kx + ky * ky + kh * kh) + rad1[i1] <= r_near
                )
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
            kx = kid_loc[u, 0]
            ky = kid_loc[u, 1]
            grow = kid_loc[u, 3]
            b = -kx * sj + ky * cj
            first = 1 if kid_near[u] else 0
            any_ = _half_widths(rects, grow, b, first, hw)
            if not any_:
                continue
            a = kx * cj + ky * sj
            c = kid_loc[u, 2] - r
            e0 = cells0[0]
            e1 = cells0[n0 - 1]
            if not _box_may_hit(a, c, grow, rects, hw, Rp, cosl[e0], sinl[e0], cosl[e1], sinl[e1]):
                continue  # the ball's arc over the open cells misses every cylinder
            n1 = 0
            for v in range(n0):
                i = cells0[v]
                if _inside(a, c, grow, cosl[i], sinl[i], rects, hw, Rp):
                    cells1[n1] = i
                    n1 += 1
            if n1 == 0:
                continue
            # and then the child's own disc (its points' coordinates are needed
            # only where that leaves a cell)
            i1 = kids0[off0[i0] + u]
            knx, kny, knh = _turn(F, dnrm1[i1])
            n1 = _disc_cells(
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
                    px, py, ph = _local(P, F, points[q])
                    pt_loc[npt, 0] = px
                    pt_loc[npt, 1] = py
                    pt_loc[npt, 2] = ph
                    pt_loc[npt, 3] = -shrink[q]
                    pt_q[npt] = q
                    pt_rg[npt] = (not obstacle[q]) and math.sqrt(
                        px * px + py * py + ph * ph
                    ) <= r_near
                    npt += 1
            for w in range(kid_first[u], kid_first[u + 1]):
                if n1 == 0:
                    break
                stats[4] += 1
                stats[5] += n1
                # The point, exact.
                px = pt_loc[w, 0]
                py = pt_loc[w, 1]
                g = pt_loc[w, 3]
                is_rg = pt_rg[w]
                b = -px * sj + py * cj
                first = 1 if is_rg else 0
                any_ = _half_widths(rects, g, b, first, hw)
                if not any_:
                    continue
                a = px * cj + py * sj
                c = pt_loc[w, 2] - r
                m1 = 0
                for v in range(n1):
                    i = cells1[v]
                    if _inside(a, c, g, cosl[i], sinl[i], rects, hw, Rp):
                        settled[j, i] = True
                        who[j, i] = 2 * pt_q[w]
                        if is_rg:
                            rg[j, i] = True
                        else:
                            gc[j, i] = True
                    else:
                        cells1[m1] = i
                        m1 += 1
                n1 = m1
            n0 = _compact(cells0, n0, settled, j)
    if use_hint:
        _relabel(
            P, F, ct, st, lam, cosl, sinl, R, r, L, r_near, uniform,
            near1, npoints, nshrink, nobstacle, nc1, nrad1, nsh1, noff1, nkids1,
            settled, rg, gc, who, tent, stats, env_lo, env_hi, buf, segs, cells0,
        )  # fmt: skip


@njit(cache=True, error_model="numpy")
def chunk_reasons(
    points, frames, index, carry, reason, rg_code, gc_code,
    ct, st, lam, R, r, L, rects, holders, r_near, h_low, radius0, rn0, rn1, far_free,
    n0c, n0off, n0kids, npoints, nshrink, nobstacle, n1c, nrad1, nsh1, noff1, nkids1,
    fpoints, fshrink, fobstacle, c0, rad0, rep0, sh0, off0, kids0,
    c1, rad1, rep1, sh1, off1, kids1, dn0, dr0, dh0, dn1, dr1, dh1,
    stats, memo, ngrid, ngrid_at, ngu, ngv, nfu, nfv, grid, grid_at, gu, gv,
):  # fmt: skip
    """`amap._reasons`' loop over a chunk's points, hinted, in one call (the same calls).

    For each point with an open cell, in order: the previous point's
    blockers carried along (`carry_hint`, when ``carry`` and the two are
    within two grid nodes; ``index`` the points' sample indices, ``gv`` the
    grid's v count), the late cells (`late_cells`), the clusters in reach
    (`within`, `within2`, as `collision._kernel_inputs` takes them) and
    `point_kernel`; RG and GC written into ``reason`` (c, k, n) int8 where
    it is 0. (One numba call per point with ~50 arrays cost ~45 µs.)
    """
    m, k, n = reason.shape
    who = np.full((k, n), -1, np.int64)
    empty_hint = np.empty((0, 0), np.int64)
    empty_late = np.zeros((0, 0), np.bool_)
    have = False
    last = -1
    for i in range(m):
        settled = np.empty((k, n), np.bool_)
        open_ = False
        for j in range(k):
            for t in range(n):
                settled[j, t] = reason[i, j, t] != 0
                open_ |= not settled[j, t]
        if not open_:
            continue
        P = points[i]
        F = frames[i]
        if have:
            hint = who
            if carry:
                du = index[i] // gv - index[last] // gv
                dv = index[i] % gv - index[last] % gv
                if max(abs(du), abs(dv)) <= 2:
                    hint = carry_hint(
                        who, memo, points[last], frames[last], P, F, du, dv,
                        npoints, ngrid, ngrid_at, ngu, ngv, nfu, nfv,
                        fpoints, grid, grid_at, gu, gv,
                    )  # fmt: skip
            late = late_cells(reason[last])
        else:
            hint = empty_hint
            late = empty_late
        C = np.empty(3)
        for d in range(3):
            C[d] = P[d] + r * F[2, d]
        nodes0 = within(c0, C, radius0)
        near1 = within2(n0c, n0off, n0kids, n1c, P, rn0, rn1)
        rg = np.zeros((k, n), np.bool_)
        gc = np.zeros((k, n), np.bool_)
        who = np.full((k, n), -1, np.int64)
        ff = far_free and have
        point_kernel(
            P, F, ct, st, lam, R, r, L, rects, holders, r_near, h_low,
            near1, npoints, nshrink, nobstacle, n1c, nrad1, nsh1, noff1, nkids1,
            fpoints, fshrink, fobstacle,
            nodes0, c0, rad0, rep0, sh0, off0, kids0,
            c1, rad1, rep1, sh1, off1, kids1, dn0, dr0, dh0, dn1, dr1, dh1,
            settled, rg, gc, who, hint, have, ff, stats, late,
        )  # fmt: skip
        for j in range(k):
            for t in range(n):
                if rg[j, t]:
                    reason[i, j, t] = rg_code
                elif gc[j, t]:
                    reason[i, j, t] = gc_code
        have = True
        last = i
