"""The fillet-end cutter's profile, compiled (numba): the one definition every kernel calls.

The cutter (R, r_f, L) and its holder are described in `docs/conventions.md`
("The cutter"): in the (ρ, z) half-plane of the tool axis (ρ the distance
from the axis, z the height above the tip) the cutting part is the flat
bottom ρ ≤ R' = R − r_f at z = 0, the corner arc of radius r_f about
(R', r_f), the flank ρ = R up to z = L; the holder rows are solid cylinders
stacked from L upward. The functions take the cutter as a `CutterRecord`
(`geometry.cutter.Cutter.record`, four numbers), the holder rows as a (h, 3)
array, scalars and (3,) arrays, so the A-map's
kernels (`amap`), the cut simulation and holder check (`cutsim._kernels`) and
the strip-width tracer (`toolpath._kernels`) all run the same code:

- `cutter_sd`, `tool_sd`: signed distance to the cutting part, and to the
  cutting part and holder rows (negative inside);
- `width_at`, `height_at`, `inside_cutter`: the cutting part's half-width at
  a height, its lowest height at a radius, and the inside test;
- `tube_distance`, `outside_distance`: distance from the circle of tube
  centres' disc, and from the cutting part (0 inside);
- `axial`: a point's (ρ, z) about a posed tool;
- `line_frame`, `cylinder_interval`, `ball_interval`, `puck_entry`,
  `torus_interval`, `line_interval`: where a line enters and leaves the
  cutting part (exact: closed forms and a monotone Newton iteration);
- `support`: the cutting part's support point in a direction (its outline
  seen along any view).

`geometry.cutter` holds the numpy twins (`cutter_profile_sd`,
`tool_profile_sd`, `outside_distance`, `line_interval`, `support_points`,
…); tests/test_cutter.py compares each pair.

Every expression keeps the operation order of the code it serves (IEEE, no
fast-math, so no fused multiply-adds): the A-maps, the cut heights and the
strip widths depend on these bits. Divisions are guarded where a zero
divisor can occur, so the numpy error model (no zero checks) changes no
result. numba's on-disk cache keys each compiled function on its own file
only: after editing this module, delete the cached kernels of its callers
(``find sculptcam -name '*.nb[ic]' -delete``) before timing or testing them.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

# ---------------------------------------------------------------------------
# the meridian section: distances, widths, heights


@njit(cache=True, error_model="numpy")
def seg_dist(rho, z, p0r, p0z, p1r, p1z):
    """Distance (mm) from (ρ, z) to the segment (p0r, p0z)–(p1r, p1z) of the half-plane."""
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
def width_at(z, cut):
    """Half-width (mm) of the cutting part's section at height z (clipped to 0 ≤ z − … ≤ r_f).

    R' + √(r_f² − (r_f − z)²) in the corner band, R above it, R' at and below
    the tip (the caller tests 0 ≤ z ≤ L).
    """
    r = cut.corner_radius
    low = r - z
    if low < 0.0:
        low = 0.0
    elif low > r:
        low = r
    return cut.torus_radius + math.sqrt(max(r * r - low * low, 0.0))


@njit(cache=True, error_model="numpy")
def height_at(rho, cut):
    """Lowest height (mm) of the cutting part at distance ρ from the axis; inf beyond R.

    0 on the flat bottom (ρ ≤ R'), r_f − √(r_f² − (ρ − R')²) on the corner.
    """
    Rp = cut.torus_radius
    r = cut.corner_radius
    if rho <= Rp:
        return 0.0
    if rho > cut.radius:
        return math.inf
    dr = rho - Rp
    return r - math.sqrt(max(r * r - dr * dr, 0.0))


@njit(cache=True, error_model="numpy")
def inside_cutter(rho, z, cut):
    """Is (ρ, z) in the cutting part (0 ≤ z ≤ L, ρ ≤ `width_at` z)?"""
    return z >= 0.0 and z <= cut.length and rho <= width_at(z, cut)


@njit(cache=True, error_model="numpy")
def cutter_sd(rho, z, cut):
    """Signed distance (mm) from (ρ, z) to the cutting part (tip to L), negative inside.

    The cutting part is convex, so the distance is that to its section's
    boundary: the bottom segment, the corner arc, the flank and the top
    (`geometry.cutter.cutter_profile_sd` is the numpy twin).
    """
    R = cut.radius
    r = cut.corner_radius
    L = cut.length
    Rp = cut.torus_radius
    d = seg_dist(rho, z, 0.0, 0.0, Rp, 0.0)
    d = min(d, seg_dist(rho, z, R, r, R, L))
    d = min(d, seg_dist(rho, z, 0.0, L, R, L))
    dr = rho - Rp
    dz = z - r
    if dr >= 0.0 and dz <= 0.0:
        d = min(d, abs(math.hypot(dr, dz) - r))
    if inside_cutter(rho, z, cut):
        return -d
    return d


@njit(cache=True, error_model="numpy")
def tool_sd(rho, z, cut, holders):
    """Signed distance (mm) to the cutting part and the holder rows, the least of the parts.

    ``holders`` (h, 3) rows (radius, z0, z1): solid cylinders
    (`geometry.cutter.holder_rows`). Exact outside; inside, minus the depth
    in the deepest part (`geometry.cutter.tool_profile_sd`).
    """
    sd = cutter_sd(rho, z, cut)
    for h in range(holders.shape[0]):
        qx = rho - holders[h, 0]
        qz = abs(z - 0.5 * (holders[h, 1] + holders[h, 2])) - 0.5 * (holders[h, 2] - holders[h, 1])
        o = math.hypot(max(qx, 0.0), max(qz, 0.0)) + min(max(qx, qz), 0.0)
        if o < sd:
            sd = o
    return sd


@njit(cache=True, error_model="numpy")
def tube_distance(rho, z, cut):
    """Distance (mm) from (ρ, z) to the disc of tube centres (radius R', at height r_f)."""
    return math.hypot(max(rho - cut.torus_radius, 0.0), z - cut.corner_radius)


@njit(cache=True, error_model="numpy")
def outside_distance(rho, z, cut):
    """Distance (mm, ≥ 0, 0 inside) from (ρ, z) to the cutting part.

    Above the tube centres (z ≥ r_f) the distance to the cylinder ρ ≤ R,
    z ≤ L; below, to the disc of tube centres grown by r_f (a lower bound of
    the distance to the cutting part there, exact below the tip's plane and
    around the corner). 1-Lipschitz in (ρ, z), which the simulation's
    culling relies on.
    """
    r = cut.corner_radius
    if z >= r:
        return math.hypot(max(rho - cut.radius, 0.0), max(z - cut.length, 0.0))
    return max(tube_distance(rho, z, cut) - r, 0.0)


@njit(cache=True, error_model="numpy")
def axial(x0, x1, x2, tip, axis):
    """(ρ, z) of the point (x0, x1, x2) about a tool at ``tip`` with unit ``axis`` (3,).

    ρ from the radial vector itself (not √(|w|² − z²)): no cancellation near
    the axis.
    """
    w0 = x0 - tip[0]
    w1 = x1 - tip[1]
    w2 = x2 - tip[2]
    z = w0 * axis[0] + w1 * axis[1] + w2 * axis[2]
    w0 -= z * axis[0]
    w1 -= z * axis[1]
    w2 -= z * axis[2]
    return math.sqrt(w0 * w0 + w1 * w1 + w2 * w2), z


# ---------------------------------------------------------------------------
# a line through the cutting part


@njit(cache=True, error_model="numpy")
def line_frame(tip, axis, o, d):
    """The line ``o + t d`` in the tool frame, re-based at its closest approach to the tip.

    Returns ``(t0, z0, dz, a, b, c)``: for ``x(s) = o + (t0 + s) d`` the
    height is ``z0 + s dz`` and the squared distance from the axis
    ``a s² + 2 b s + c``. Re-basing keeps ρ² free of cancellation for
    origins far from the cutter.
    """
    w0 = o[0] - tip[0]
    w1 = o[1] - tip[1]
    w2 = o[2] - tip[2]
    t0 = -(w0 * d[0] + w1 * d[1] + w2 * d[2])
    w0 += t0 * d[0]
    w1 += t0 * d[1]
    w2 += t0 * d[2]
    z0 = w0 * axis[0] + w1 * axis[1] + w2 * axis[2]
    dz = d[0] * axis[0] + d[1] * axis[1] + d[2] * axis[2]
    u0 = w0 - z0 * axis[0]
    u1 = w1 - z0 * axis[1]
    u2 = w2 - z0 * axis[2]
    v0 = d[0] - dz * axis[0]
    v1 = d[1] - dz * axis[1]
    v2 = d[2] - dz * axis[2]
    a = v0 * v0 + v1 * v1 + v2 * v2
    b = u0 * v0 + u1 * v1 + u2 * v2
    c = u0 * u0 + u1 * u1 + u2 * u2
    return t0, z0, dz, a, b, c


@njit(cache=True, error_model="numpy")
def cylinder_interval(z0, dz, a, b, c, radius, z_lo, z_hi):
    """Interval of s (`line_frame`) with ρ ≤ radius and z_lo ≤ z ≤ z_hi; (NaN, NaN) if empty.

    A quadratic (stable root pair) and a slab.
    """
    lo = -np.inf
    hi = np.inf
    cc = c - radius * radius
    if a <= 1e-300:
        if cc > 0.0:
            return np.nan, np.nan
    else:
        disc = b * b - a * cc
        if disc < 0.0:
            return np.nan, np.nan
        sq = math.sqrt(disc)
        q = -(b + math.copysign(sq, b))
        r1 = q / a
        r2 = r1 if q == 0.0 else cc / q
        lo = min(r1, r2)
        hi = max(r1, r2)
    if dz == 0.0:
        if z0 < z_lo or z0 > z_hi:
            return np.nan, np.nan
    else:
        s1 = (z_lo - z0) / dz
        s2 = (z_hi - z0) / dz
        lo = max(lo, min(s1, s2))
        hi = min(hi, max(s1, s2))
    if lo > hi:
        return np.nan, np.nan
    return lo, hi


@njit(cache=True, error_model="numpy")
def ball_interval(z0, dz, a, b, c, r):
    """Ball-end lower part: s where the line is in the ball of radius r about height r, z ≤ r."""
    zc = z0 - r
    bb = b + zc * dz
    cc = c + zc * zc - r * r
    disc = bb * bb - cc
    if disc < 0.0:
        return np.nan, np.nan
    sq = math.sqrt(disc)
    q = -(bb + math.copysign(sq, bb))
    r2 = 0.0 if q == 0.0 else cc / q
    lo = min(q, r2)
    hi = max(q, r2)
    if dz > 0.0:
        hi = min(hi, (r - z0) / dz)
    elif dz < 0.0:
        lo = max(lo, (r - z0) / dz)
    elif z0 > r:
        return np.nan, np.nan
    if lo > hi:
        return np.nan, np.nan
    return lo, hi


@njit(cache=True, error_model="numpy")
def puck_entry(s, s_end, z0c, dz, a, b, c, rp, r):
    """First s ≥ ``s`` where the line enters the puck (tube-centre disc ⊕ ball r), NaN: none.

    ``f(s) = dist(x(s), disc) − r`` is convex along the line and C¹ outside
    the puck: Newton from outside moves monotonically to the entry without
    overshooting; ``f > 0`` with ``f' ≥ 0`` is a miss, and so is a step past
    ``s_end`` (the slab's end). ``z0c`` is the height less r_f.
    """
    for _ in range(200):
        zc = z0c + s * dz
        rho = math.sqrt(max(a * s * s + 2.0 * b * s + c, 0.0))
        e = max(rho - rp, 0.0)
        dist = math.hypot(zc, e)
        f = dist - r
        if f <= 0.0:
            return s
        drho = (a * s + b) / rho if e > 0.0 else 0.0
        df = (zc * dz + e * drho) / dist
        if df >= 0.0:
            return np.nan
        step = -f / df
        s_new = s + step
        if s_new > s_end:
            return np.nan
        if abs(step) <= 1e-13 * (1.0 + abs(s)):
            return s_new
        s = s_new
    return np.nan


@njit(cache=True, error_model="numpy")
def torus_interval(z0, dz, a, b, c, rp, r, radius):
    """Fillet-end lower part (0 ≤ z ≤ r_f): `puck_entry` from both ends of its slab chord."""
    lo, hi = cylinder_interval(z0, dz, a, b, c, radius, 0.0, r)
    if math.isnan(lo):
        return np.nan, np.nan
    rho2_lo = a * lo * lo + 2.0 * b * lo + c
    rho2_hi = a * hi * hi + 2.0 * b * hi + c
    if rho2_lo <= rp * rp and rho2_hi <= rp * rp:
        return lo, hi
    z0c = z0 - r
    ent = puck_entry(lo, hi, z0c, dz, a, b, c, rp, r)
    ext = -puck_entry(-hi, -lo, z0c, -dz, a, -b, c, rp, r)
    if math.isnan(ent) or math.isnan(ext):
        return np.nan, np.nan
    return ent, ext


@njit(cache=True, error_model="numpy")
def line_interval(tip, axis, o, d, cut):
    """Entry and exit t (mm) of the line ``o + t d`` through the cutting part; NaN: a miss.

    The cutting part is convex (the cylinder ρ ≤ R over r_f ≤ z ≤ L and the
    lower part below r_f), so the line meets it in the hull of the two
    pieces' intervals (`geometry.cutter.line_interval` is the numpy twin).
    """
    big_r = cut.radius
    r = cut.corner_radius
    rp = cut.torus_radius
    t0, z0, dz, a, b, c = line_frame(tip, axis, o, d)
    lo, hi = cylinder_interval(z0, dz, a, b, c, big_r, r, cut.length)
    if r > 0.0:
        if rp == 0.0:
            lo2, hi2 = ball_interval(z0, dz, a, b, c, r)
        else:
            lo2, hi2 = torus_interval(z0, dz, a, b, c, rp, r, big_r)
        lo, hi = interval_hull(lo, hi, lo2, hi2)
    return lo + t0, hi + t0


@njit(cache=True, error_model="numpy")
def interval_hull(lo, hi, lo2, hi2):
    """The hull of the intervals [lo, hi] and [lo2, hi2] (NaN ends: an empty interval)."""
    if math.isnan(lo):
        lo = lo2
    elif not math.isnan(lo2):
        lo = min(lo, lo2)
    if math.isnan(hi):
        hi = hi2
    elif not math.isnan(hi2):
        hi = max(hi, hi2)
    return lo, hi


# ---------------------------------------------------------------------------
# the outline


@njit(cache=True, inline="always", error_model="numpy")
def sum3(a0, a1, a2):
    """a0 + a1 + a2 as numpy's add.reduce over a short last axis adds them: left to right."""
    return (a0 + a1) + a2


@njit(cache=True, error_model="numpy")
def support(w0, w1, w2, tip, axis, cut):
    """The cutting part's support point (mm, part frame) in the unit direction (w0, w1, w2).

    The cutting part is the tube-centre disc (radius R' ⟂ V at height r_f) ⊕
    a ball of radius r_f, below r_f, and the cylinder of radius R up to L:
    its support point in w is the lower part's ``tip + r_f V + R' u + r_f w``
    or the cylinder's rim ``tip + t V + R u`` (t = r_f facing down, L up; u
    the unit part of w ⟂ V), whichever reaches farther along w (the cylinder
    only when by more than 1e-12 mm). Sums over three components run left to
    right, as numpy's (`geometry.cutter.support_points` is the numpy twin).
    """
    r = cut.corner_radius
    R = cut.radius
    Rp = cut.torus_radius
    v0, v1, v2 = axis[0], axis[1], axis[2]
    wv = sum3(w0 * v0, w1 * v1, w2 * v2)
    p0 = w0 - wv * v0
    p1 = w1 - wv * v1
    p2 = w2 - wv * v2
    nperp = math.sqrt(sum3(p0 * p0, p1 * p1, p2 * p2))
    if nperp > 1e-12:
        u0, u1, u2 = p0 / nperp, p1 / nperp, p2 / nperp
    else:
        u0, u1, u2 = 0.0, 0.0, 0.0
    lc0 = tip[0] + r * v0
    lc1 = tip[1] + r * v1
    lc2 = tip[2] + r * v2
    low_h = sum3(lc0 * w0, lc1 * w1, lc2 * w2) + Rp * nperp + r
    t = r if wv < 0 else cut.length
    cc0 = tip[0] + t * v0
    cc1 = tip[1] + t * v1
    cc2 = tip[2] + t * v2
    cyl_h = sum3(cc0 * w0, cc1 * w1, cc2 * w2) + R * nperp
    if cyl_h > low_h + 1e-12:
        return cc0 + R * u0, cc1 + R * u1, cc2 + R * u2
    return lc0 + Rp * u0 + r * w0, lc1 + Rp * u1 + r * w1, lc2 + Rp * u2 + r * w2
