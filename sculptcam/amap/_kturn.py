"""The rotation model's closed forms and bounds, compiled (numba), for the A-map kernels.

For λ > 0 the tool of posture (θ, λ) at a contact is the upright tool turned
by λ about the line through the tube centre along p = n × m (`collision`, "The
rotation model"). A point with coordinates (a, b, c) about the tube centre
(a along the tilt direction m, b along p, c along the normal) is inside a
tool cylinder at λ iff its turn back ``(a cos λ − c sin λ, a sin λ + c cos λ)``
lies in the cylinder's meridian-plane rectangle at b:

- `rect_cells`: the grid cells of the closed form (two arcs in each coordinate);
- `inside`, `half_widths`: the test at one cell, branch-free;
- `arc_box`, `arc_may_hit`, `arcs_may_hit`, `box_may_hit`, `turned_range`,
  `sine_below`, `reach_radius`, `disc_cells`: cheap supersets that let the
  kernels skip closed forms, cells and whole clusters that can find nothing;
- `local`, `turn`: part-frame points and directions in a contact's frame.

Every bound is padded against rounding (1e-9 mm and relative 1e-12), so a
shortcut only ever skips work that would find nothing; tests/test_amap_speed.py
checks each against dense samples or the numpy closed form.
"""

from __future__ import annotations

import math

from numba import njit

TWO_PI = 2.0 * math.pi


@njit(cache=True, error_model="numpy")
def wrap(x):
    return x - TWO_PI * math.ceil((x - math.pi) / TWO_PI)


@njit(cache=True, error_model="numpy")
def clip1(x):
    if x < -1.0:
        return -1.0
    if x > 1.0:
        return 1.0
    return x


@njit(cache=True, error_model="numpy")
def rect_cells(s, phi, b, grow, radius, c0, c1, Rp, lam_hi, step, n, out, start):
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
    a1 = math.pi if xa <= -s else math.acos(clip1(xa * inv))
    a2 = 0.0 if xb >= s else math.acos(clip1(xb * inv))
    b1 = math.pi if ya <= -s else math.acos(clip1(ya * inv))
    b2 = 0.0 if yb >= s else math.acos(clip1(yb * inv))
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
            d = wrap(cc2 - cc1)
            lo = max(-wx, d - wy)
            hi = min(wx, d + wy)
            if hi < lo:
                continue
            mid = cc1 + 0.5 * (lo + hi) - phi
            half = 0.5 * (hi - lo)
            mid = win_c + wrap(mid - win_c)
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
def local(P, F, q):
    dx = q[0] - P[0]
    dy = q[1] - P[1]
    dz = q[2] - P[2]
    x = F[0, 0] * dx + F[0, 1] * dy + F[0, 2] * dz
    y = F[1, 0] * dx + F[1, 1] * dy + F[1, 2] * dz
    h = F[2, 0] * dx + F[2, 1] * dy + F[2, 2] * dz
    return x, y, h


@njit(cache=True, inline="always", error_model="numpy")
def turn(F, d):
    """The direction d (3,) in the local frame F (rows X_L, Y_L, Z_L)."""
    return (
        F[0, 0] * d[0] + F[0, 1] * d[1] + F[0, 2] * d[2],
        F[1, 0] * d[0] + F[1, 1] * d[1] + F[1, 2] * d[2],
        F[2, 0] * d[0] + F[2, 1] * d[1] + F[2, 2] * d[2],
    )


@njit(cache=True, error_model="numpy")
def half_widths(rects, grow, b, first, hw):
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
def inside(a, c, grow, cl, sl, rects, hw, Rp):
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
def arc_box(a, c, cl0, sl0, cl1, sl1):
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
def turned_range(a, c, s, cl0, sl0, cl1, sl1):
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
def sine_below(A, B, C, cl0, sl0, cl1, sl1):
    """Is f(λ) = A sin λ + B cos λ below C − 1e-9 all over [λ0, λ1] (λ1 − λ0 < π)?

    A sinusoid over less than π takes its largest value at an end unless it
    rises at λ0 and falls at λ1 (f' = A cos λ − B sin λ), and then that value
    is at most ‖(A, B)‖; every test is padded by 1e-9 against rounding.
    """
    if A * sl0 + B * cl0 >= C - 1e-9 or A * sl1 + B * cl1 >= C - 1e-9:
        return False
    return A * cl0 - B * sl0 <= -1e-9 or A * cl1 - B * sl1 >= 1e-9 or math.hypot(A, B) < C - 1e-9


@njit(cache=True, inline="always", error_model="numpy")
def arc_may_hit(a, c, b, grow, first, rects, Rp, cl0, sl0, cl1, sl1):
    """May the point (a, b, c), turned by some λ in [λ0, λ1], lie in a tool cylinder grown by grow?

    A cheap superset of `rect_cells` (no trigonometry): the turned point
    (a', c') = (a cos λ − c sin λ, a sin λ + c cos λ) runs counter-clockwise
    on a circle (λ1 − λ0 < π); its box is the endpoints' box, extended to the
    radius on each axis the arc crosses, padded by 1e-9 mm. Rows ``first``…
    of ``rects`` are tested.
    """
    xlo, xhi, ylo, yhi = arc_box(a, c, cl0, sl0, cl1, sl1)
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
def arcs_may_hit(a0, a1, c, grow, first, rects, Rp, cl0, sl0, cl1, sl1):
    """May a point (a, b, c), a in [a0, a1], any b, pass `arc_may_hit` over [λ0, λ1] ⊂ [0, π/2]?

    With cos λ, sin λ ≥ 0 the turned point (a cos λ − c sin λ, a sin λ + c cos λ)
    lies, at each λ, between those of (a0, c) and (a1, c) (rounding is
    monotone), so in the union of their arc boxes (`arc_box`, padded 1e-9 mm
    more here: the single box may reach s·1e-12 beyond where its arc crosses an
    axis); b = 0 gives every cylinder its widest section. False: no such
    point's `arc_may_hit` is true.
    """
    xlo, xhi, ylo, yhi = arc_box(a0, c, cl0, sl0, cl1, sl1)
    x2, x3, y2, y3 = arc_box(a1, c, cl0, sl0, cl1, sl1)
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
def box_may_hit(a, c, grow, rects, hw, Rp, cl0, sl0, cl1, sl1):
    """`arc_box` against the cylinders of `inside` (half-widths ``hw``, < 0 = skipped)."""
    xlo, xhi, ylo, yhi = arc_box(a, c, cl0, sl0, cl1, sl1)
    xlo += Rp
    xhi += Rp
    for t in range(rects.shape[0]):
        h = hw[t] + 1e-9
        if hw[t] >= 0.0 and xlo <= h and xhi >= -h:
            if ylo <= rects[t, 2] + grow and yhi >= rects[t, 1] - grow:
                return True
    return False


@njit(cache=True, inline="always", error_model="numpy")
def reach_radius(x, y, c, grow, first, rects):
    """The widest tool cylinder (rows ``first``…) a ball at (x, y, c) grown by grow may enter.

    (x, y, c) from the tube centre (c = h − r_f), ``grow`` its radius plus its
    points' growth. A point in cylinder t is at least the cylinder's start
    rects[t, 1] ≥ 0 from the tube centre along the axis, so cylinders that
    start beyond the ball's reach get no cell from `rect_cells`; 0 when none
    is left. Pass 1 takes the cluster's θ bins (`bins`) at this radius.
    """
    reach = math.sqrt(x * x + y * y + c * c) + grow + 1e-6
    rho = 0.0
    for t in range(first, rects.shape[0]):
        if rects[t, 1] <= reach:
            rho = max(rho, rects[t, 0])
    return rho


@njit(cache=True, inline="always", error_model="numpy")
def disc_cells(cells, count, a, b, c, na, nb, nc, rw, half, grow, first, rects, Rp, cosl, sinl):
    """Keep the cells where a point of a disc may lie in a cylinder ``first``… grown by grow.

    The disc: centre (a, b, c) in a θ bin's coordinates (c = h − r), unit
    normal (na, nb, nc) there, radius ``rw``, half-thickness ``half``
    (`collision.disc_bounds`). Turned by λ, a point's distance from the axis
    is at least the centre's, ρ, less the disc's extent along the centre's
    direction u from the axis (rw·√(1 − (u·n')²) + half·|u·n'|, n' the turned
    normal), and its height differs from the centre's by at most the extent
    along the axis; a cell where this misses every cylinder (radius + grow,
    ends ∓ grow) is dropped (`inside` could be true for none of the disc's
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
