"""Machining strip widths of a tilted fillet-end cutter (§5.2, Fig. 3 and 6b).

Section frame at a CC point P with unit normal n and unit feed f (⟂ n): we
look along the feed (view = f); y is along n, x = y × view = n × f (= b, the
left of the feed when the normal points up). This is the frame of
`sculptcam.geometry.cutter.silhouette(cutter, axis, view=f, up=n)`.

The swept cutter's cross-section in that plane is its silhouette seen along f:
exact here, as the support-function outline of the convex cutter solid —
the lower part is the tube-centre disc (radius R' = R − r_f, ⟂ V, at height
r_f) ⊕ a ball of radius r_f, above it the cylinder of radius R up to the gauge
length L (docs/conventions.md, "Point-vector cut simulation"). `widths` traces that
outline from the contact in both directions and stops where it meets the
surface section offset by h (the scallop tolerance): w_left on the +x side,
w_right on the −x side (kept apart: with side tilt they differ).

The surface section across the feed is modelled by its osculating circle
(normal curvature κ_b along x, exact at P; κ > 0 bends toward the tool); its
offset by h is exact for that circle. The widths are *arclengths along the
section* from P to the foot of the crossing point, so that on adjacent paths
``ΔW = w_right(P_i) + w_left(P_{i+1})`` is measured the way the step-over is
laid out (arclength along the instantaneous plane). Ball-end on a plane: the
crossing is at x = √(2Rh − h²) (closed form).

`widths_from_polygon` does the same for any silhouette polygon (the
`geometry.cutter.silhouette` contract) and is the slow, simple twin the tests
compare the fast outline against.
"""

from __future__ import annotations

import numpy as np

from sculptcam.geometry.cutter import support_points
from sculptcam.toolpath._kernels import crossings
from sculptcam.toolpath.surfwalk import cross, unit

COARSE = 96  # outline samples over the half-turn from the contact, before the bisection
BISECT = 24
UPRIGHT_TILT = 1e-6  # rad: an upright tool is traced at this lean toward the feed


def height_above(x, y, kappa):
    """Signed distance of section points (x, y) above the osculating circle of curvature
    ``kappa`` through the origin tangent to the x axis (= y for kappa = 0), mm."""
    q = kappa * kappa * x * x + (1.0 - kappa * y) ** 2
    return (2.0 * y - kappa * (x * x + y * y)) / (1.0 + np.sqrt(q))


def arclength_to_foot(x, y, kappa):
    """Signed arclength along that circle from the origin to the foot of (x, y), mm."""
    small = np.abs(kappa) < 1e-12
    k = np.where(small, 1.0, kappa)
    s = np.arctan2(k * x, 1.0 - k * y) / k
    return np.where(small, x, s)


def contact_to_tip(cutter, normals, axes):
    """Vector from the CC point to the tool tip (docs/conventions.md CL formula), (N, 3), mm."""
    r = cutter.corner_radius
    Rp = cutter.radius - cutter.corner_radius
    side = unit(normals - np.sum(normals * axes, axis=-1, keepdims=True) * axes)
    return r * (normals - axes) + Rp * side


def widths(cutter, normals, feeds, axes, kappa_b, scallop, sides=(+1, -1)):
    """Strip half-widths (w_left, w_right) at CC points, arclength along the section, mm.

    Parameters
    ----------
    cutter : Cutter (radius R, corner_radius r_f, length L)
    normals : (N, 3) float, unit surface normals toward the tool
    feeds : (N, 3) float, unit feed directions (tangent; re-orthogonalised here)
    axes : (N, 3) float, unit tool axes, part frame
    kappa_b : (N,) float, normal curvature across the feed (along n × f), 1/mm
    scallop : float, h, mm
    sides : which to compute: +1 left (+x), −1 right (−x); the result has one
        array per entry (NaN-free), in that order

    Returns
    -------
    (w_left, w_right) : (N,) float each, mm (or one array per ``sides`` entry)
    """
    return _widths(cutter, normals, feeds, axes, kappa_b, scallop, sides, _crossings)


def _widths(cutter, normals, feeds, axes, kappa_b, scallop, sides, tracer):
    normals = np.atleast_2d(normals)
    n_pts = normals.shape[0]
    feeds = unit(np.atleast_2d(feeds) - np.sum(feeds * normals, axis=-1, keepdims=True) * normals)
    axes = np.atleast_2d(axes)
    # upright (n ∥ V): the λ → 0⁺ limit toward the feed, the placement passes use
    # (`cutter.cl_point`'s lean). The tracer needs it: at λ = 0 exactly the support
    # point jumps from the bottom's centre to its rim, and the crossing found on
    # that jump is not where the flat bottom meets the offset surface.
    upright = np.linalg.norm(axes - np.sum(axes * normals, -1, keepdims=True) * normals, axis=-1)
    upright = (upright < UPRIGHT_TILT)[:, None]
    axes = np.where(upright, unit(normals + UPRIGHT_TILT * feeds), axes)
    kappa_b = np.broadcast_to(np.asarray(kappa_b, dtype=float), (n_pts,))
    xh = unit(cross(normals, feeds))
    yh = normals
    tip = contact_to_tip(cutter, normals, axes)  # relative to the contact (origin)
    out = []
    for side in sides:
        xq, yq = tracer(cutter, xh, yh, tip, axes, kappa_b, scallop, side)
        out.append(np.abs(arclength_to_foot(xq, yq, kappa_b)))
    return tuple(out)


def _crossings(cutter, xh, yh, tip, axes, kappa_b, scallop, side):
    """Where the outline on ``side`` crosses the offset section: (xq, yq) (N,), compiled
    (`_kernels.crossings`)."""
    psi = -np.pi / 2 + side * np.linspace(0.0, np.pi, COARSE + 1)
    return crossings(
        np.ascontiguousarray(xh, dtype=float),
        np.ascontiguousarray(yh, dtype=float),
        np.ascontiguousarray(tip, dtype=float),
        np.ascontiguousarray(axes, dtype=float),
        np.ascontiguousarray(kappa_b, dtype=float),
        psi,
        np.cos(psi),
        np.sin(psi),
        float(scallop),
        float(cutter.corner_radius),
        float(cutter.radius),
        float(cutter.length),
        BISECT,
    )


def widths_numpy(cutter, normals, feeds, axes, kappa_b, scallop, sides=(+1, -1)):
    """`widths` with the numpy tracer (the twin the tests compare the compiled one to)."""
    return _widths(cutter, normals, feeds, axes, kappa_b, scallop, sides, _crossings_numpy)


def _crossings_numpy(cutter, xh, yh, tip, axes, kappa_b, scallop, side):
    """The numpy tracer `_kernels.crossings` replaces (the tests' twin): (xq, yq) (N,)."""
    n_pts = xh.shape[0]
    psi = -np.pi / 2 + side * np.linspace(0.0, np.pi, COARSE + 1)

    def pts(psi_arr):
        w = (
            np.cos(psi_arr)[..., None] * xh[:, None, :]
            + np.sin(psi_arr)[..., None] * yh[:, None, :]
        )
        p = support_points(cutter, tip, axes, w)
        return np.sum(p * xh[:, None, :], axis=-1), np.sum(p * yh[:, None, :], axis=-1)

    grid = np.broadcast_to(psi, (n_pts, psi.size))
    x, y = pts(grid)
    D = height_above(x, y, kappa_b[:, None]) - scallop
    above = D > 0
    first = np.where(above.any(axis=1), np.argmax(above, axis=1), psi.size - 1)
    first = np.maximum(first, 1)
    rows = np.arange(n_pts)
    lo, hi = grid[rows, first - 1].copy(), grid[rows, first].copy()
    found = above[rows, first]
    for _ in range(BISECT):
        mid = 0.5 * (lo + hi)
        xm, ym = pts(mid[:, None])
        dm = height_above(xm[:, 0], ym[:, 0], kappa_b) - scallop
        lo = np.where(dm > 0, lo, mid)
        hi = np.where(dm > 0, mid, hi)
    xl, yl = pts(lo[:, None])
    xu, yu = pts(hi[:, None])
    xl, yl, xu, yu = xl[:, 0], yl[:, 0], xu[:, 0], yu[:, 0]
    dl = height_above(xl, yl, kappa_b) - scallop
    du = height_above(xu, yu, kappa_b) - scallop
    span = du - dl
    frac = np.where(span > 1e-300, np.clip(-dl / np.where(span > 1e-300, span, 1), 0, 1), 0.0)
    xq = np.where(found, xl + frac * (xu - xl), xu)
    yq = np.where(found, yl + frac * (yu - yl), yu)
    return xq, yq


def widths_from_polygon(polygon, contact, kappa_b, scallop):
    """Strip half-widths from a silhouette polygon (the `cutter.silhouette` contract).

    Parameters
    ----------
    polygon : (n, 2) float, closed convex CCW outline relative to the tip, section frame
    contact : (2,) float, the CC point relative to the tip in the same frame
    kappa_b : float, normal curvature across the feed, 1/mm
    scallop : float, h, mm

    Returns
    -------
    (w_left, w_right) : arclengths along the section, mm (linear on polygon edges)
    """
    p = np.asarray(polygon, dtype=float) - np.asarray(contact, dtype=float)
    n = len(p)
    start = int(np.argmin(np.hypot(p[:, 0], p[:, 1])))
    res = []
    for step in (+1, -1):  # CCW from the bottom goes to +x
        prev = p[start]
        dprev = height_above(prev[0], prev[1], kappa_b) - scallop
        w = None
        for k in range(1, n):
            cur = p[(start + step * k) % n]
            dcur = height_above(cur[0], cur[1], kappa_b) - scallop
            if dcur > 0 >= dprev:
                t = -dprev / (dcur - dprev)
                q = prev + t * (cur - prev)
                w = abs(float(arclength_to_foot(q[0], q[1], kappa_b)))
                break
            prev, dprev = cur, dcur
        res.append(np.nan if w is None else w)
    return res[0], res[1]
