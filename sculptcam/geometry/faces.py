"""CAD faces: a NURBS surface with its trim loops in parameter space.

A face of a STEP or IGES model (`sculptcam.geometry.io_step`,
`sculptcam.geometry.io_iges`) is a `NurbsSurface` together with the closed
loops that bound the face in the surface's parameter space: one outer loop and
any number of inner loops (holes). Each loop is a chain of parameter-space
curves (`TrimCurve`, rational B-splines of the ``(u, v)`` plane), in the
order and direction the loop runs, each ending where the next begins.

A face is *untrimmed* when it has one loop and that loop runs along the
boundary of the surface's knot-domain rectangle: then the face is the whole
surface, which is what the sample grid, the A-map and the planner machine
today. `untrimmed` decides it on the loops' polylines (`TrimLoop.polyline`)
with a relative tolerance `RECT_TOL` of the domain's size.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.interpolate import BSpline

from sculptcam.errors import ArgumentError, InputError
from sculptcam.geometry.surface import NurbsSurface

#: relative tolerance (of the domain's larger side) of the parameter-rectangle test
RECT_TOL = 1e-7
#: relative size (of the domain's side) by which a loop box must fall inside the
#: surface's domain for the surface to be restricted to it
RESTRICT_TOL = 1e-9
#: polyline points per non-empty knot span and degree of a trim curve
POINTS_PER_SPAN = 64


@dataclass(frozen=True, eq=False)
class TrimCurve:
    """A rational B-spline curve in a surface's parameter plane.

    Attributes
    ----------
    degree : int, ≥ 1
    knots : (n + degree + 1,) float, clamped, non-decreasing
    poles : (n, 2) float, ``(u, v)``
    weights : (n,) float, > 0
    """

    degree: int
    knots: np.ndarray
    poles: np.ndarray
    weights: np.ndarray
    _spline: BSpline = field(init=False, repr=False)

    def __post_init__(self):
        k = np.asarray(self.knots, dtype=float)
        p = np.asarray(self.poles, dtype=float)
        w = np.asarray(self.weights, dtype=float)
        d = int(self.degree)
        if d < 1 or p.ndim != 2 or p.shape[1] != 2 or w.shape != (p.shape[0],):
            raise ArgumentError(
                f"a trim curve needs degree ≥ 1, (n, 2) poles and n weights, got degree {d}, "
                f"poles {p.shape}, weights {w.shape}"
            )
        if k.shape != (p.shape[0] + d + 1,) or np.any(np.diff(k) < 0) or not k[0] < k[-1]:
            raise ArgumentError(
                f"a trim curve of degree {d} with {p.shape[0]} poles needs "
                f"{p.shape[0] + d + 1} non-decreasing knots, got {k.shape[0]}"
            )
        if not (np.all(np.isfinite(k)) and np.all(np.isfinite(p)) and np.all(w > 0)):
            raise ArgumentError("a trim curve needs finite knots and poles and weights > 0")
        for name, value in (("knots", k), ("poles", p), ("weights", w)):
            value = value.copy()
            value.flags.writeable = False
            object.__setattr__(self, name, value)
        object.__setattr__(self, "degree", d)
        homogeneous = np.column_stack([p * w[:, None], w])
        object.__setattr__(self, "_spline", BSpline(k, homogeneous, d, extrapolate=False))

    @property
    def domain(self) -> tuple[float, float]:
        """Parameter range ``(t0, t1)``."""
        return float(self.knots[0]), float(self.knots[-1])

    def evaluate(self, t) -> np.ndarray:
        """Points ``(u, v)`` at parameters ``t`` inside the domain; (..., 2)."""
        t0, t1 = self.domain
        h = self._spline(np.clip(np.asarray(t, dtype=float), t0, t1))
        return h[..., :2] / h[..., 2:]

    def parameters(self, per_span: int = POINTS_PER_SPAN) -> np.ndarray:
        """Sample parameters: every distinct knot, and ``per_span · degree`` steps inside
        each non-empty span of a curve of degree > 1 (a polyline is exact for degree 1)."""
        knots = np.unique(self.knots)
        if self.degree == 1 and np.all(self.weights == self.weights[0]):
            return knots
        n = max(1, per_span * self.degree)
        steps = [
            np.linspace(a, b, n, endpoint=False) for a, b in zip(knots[:-1], knots[1:], strict=True)
        ]
        return np.concatenate([*steps, knots[-1:]])


@dataclass(frozen=True)
class TrimLoop:
    """A closed chain of trim curves; ``outer`` for the face's outer boundary."""

    curves: tuple[TrimCurve, ...]
    outer: bool

    def polyline(self, per_span: int = POINTS_PER_SPAN) -> np.ndarray:
        """The loop as a closed polyline ``(n, 2)`` (first point repeated last)."""
        pieces = []
        for c in self.curves:
            pts = c.evaluate(c.parameters(per_span))
            pieces.append(pts if not pieces else pts[1:])
        points = np.concatenate(pieces) if pieces else np.zeros((0, 2))
        if len(points) and not np.array_equal(points[0], points[-1]):
            points = np.vstack([points, points[:1]])
        return points

    def gap(self) -> float:
        """The largest distance in parameter space between one curve's end and the next
        curve's start, around the loop (0 for a closed loop)."""
        ends = [(c.evaluate(c.domain[0]), c.evaluate(c.domain[1])) for c in self.curves]
        if not ends:
            return 0.0
        return max(
            float(np.linalg.norm(ends[i][1] - ends[(i + 1) % len(ends)][0]))
            for i in range(len(ends))
        )


def _shift_loops(loops, shift) -> tuple[TrimLoop, ...]:
    if not np.any(shift):
        return loops
    return tuple(
        TrimLoop(
            tuple(TrimCurve(c.degree, c.knots, c.poles + shift, c.weights) for c in loop.curves),
            loop.outer,
        )  # fmt: skip
        for loop in loops
    )


def fit_domain(surface, loops, periods, path, field):
    """Loops moved by whole periods into the surface's domain, and the surface restricted
    (exactly) to the loops' parameter box.

    Parameters
    ----------
    surface : NurbsSurface
    loops : tuple of TrimLoop in its parameter space (or one period away)
    periods : (float, float), the surface's periods in u and v (0: not periodic)
    path, field : what an InputError names

    Returns
    -------
    (NurbsSurface, tuple of TrimLoop)

    Raises
    ------
    InputError
        The loops leave the domain beyond 1e-7 of its size, or enclose no area.
    """
    pts = np.concatenate([loop.polyline() for loop in loops])
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    dom = np.array(surface.domain)  # ((u0, u1), (v0, v1))
    size = dom[:, 1] - dom[:, 0]
    tol = 1e-7 * size
    shift = np.zeros(2)
    for k in range(2):
        if periods[k] and (lo[k] < dom[k, 0] - tol[k] or hi[k] > dom[k, 1] + tol[k]):
            shift[k] = -math.floor((lo[k] - dom[k, 0] + tol[k]) / periods[k]) * periods[k]
    lo, hi = lo + shift, hi + shift
    if np.any(lo < dom[:, 0] - tol) or np.any(hi > dom[:, 1] + tol):
        raise InputError(
            f"its trim loops [{lo[0]:.6g}, {hi[0]:.6g}] × [{lo[1]:.6g}, {hi[1]:.6g}] leave "
            f"the surface's domain [{dom[0, 0]:.6g}, {dom[0, 1]:.6g}] × "
            f"[{dom[1, 0]:.6g}, {dom[1, 1]:.6g}] (a face across a periodic seam?)",
            path,
            field,
        )
    loops = _shift_loops(loops, shift)
    lo, hi = np.maximum(lo, dom[:, 0]), np.minimum(hi, dom[:, 1])
    snap = RESTRICT_TOL * size
    lo = np.where(lo - dom[:, 0] <= snap, dom[:, 0], lo)
    hi = np.where(dom[:, 1] - hi <= snap, dom[:, 1], hi)
    if np.any(hi - lo <= snap):
        raise InputError("its trim loops enclose no area of parameter space", path, field)
    surface = surface.restricted((lo[0], hi[0]), (lo[1], hi[1]))
    return surface, loops


def signed_area(polyline: np.ndarray) -> float:
    """Shoelace area of a closed polyline (positive counter-clockwise in (u, v))."""
    u, v = polyline[:, 0], polyline[:, 1]
    return 0.5 * float(np.sum(u[:-1] * v[1:] - u[1:] * v[:-1]))


def untrimmed(surface: NurbsSurface, loops: tuple[TrimLoop, ...]) -> bool:
    """Whether ``loops`` bound the whole knot-domain rectangle of ``surface``.

    True when there is exactly one loop, every point of its polyline lies on the
    rectangle's boundary and the loop's area is the rectangle's, each within
    `RECT_TOL` of the domain's larger side (an edge collapsed at a pole counts).
    """
    if len(loops) != 1:
        return False
    (u0, u1), (v0, v1) = surface.domain
    tol = RECT_TOL * max(u1 - u0, v1 - v0)
    pts = loops[0].polyline()
    if len(pts) < 4:
        return False
    u, v = pts[:, 0], pts[:, 1]
    inside = (u >= u0 - tol) & (u <= u1 + tol) & (v >= v0 - tol) & (v <= v1 + tol)
    on_edge = (
        (np.abs(u - u0) <= tol)
        | (np.abs(u - u1) <= tol)
        | (np.abs(v - v0) <= tol)
        | (np.abs(v - v1) <= tol)
    )
    if not np.all(inside & on_edge):
        return False
    area = (u1 - u0) * (v1 - v0)
    return abs(abs(signed_area(pts)) - area) <= tol * (u1 - u0 + v1 - v0)


@dataclass(frozen=True)
class CadFace:
    """One face of a CAD model, read and converted.

    Attributes
    ----------
    index : int, the face's number in the file (`sculptcam faces` lists them)
    kind : str, the surface type as the file has it (``bspline``, ``plane``,
        ``cylinder``, ``cone``, ``sphere``, ``torus``, ``revolution``,
        ``extrusion``, ``offset``, ``bezier``, ``other``)
    surface : NurbsSurface restricted to the face's parameter box (exact)
    loops : tuple of TrimLoop in ``surface``'s parameter space, outer first
    conversion_error : float, mm: largest distance found between ``surface`` and
        the file's own surface (0 when the B-spline is taken as it is)
    normal_error : float, rad: largest angle between the two surfaces' normals at
        those points
    reversed : bool, the face's outward side is −Su × Sv
    name : str or None, the face's name in the file, where it has one
    colour : (r, g, b) floats in [0, 1] or None
    """

    index: int
    kind: str
    surface: NurbsSurface
    loops: tuple[TrimLoop, ...]
    conversion_error: float = 0.0
    normal_error: float = 0.0
    reversed: bool = False
    name: str | None = None
    colour: tuple[float, float, float] | None = None

    @property
    def trimmed(self) -> bool:
        """Whether the loops cut the surface down (see `untrimmed`)."""
        return not untrimmed(self.surface, self.loops)


def inside_loops(loops: tuple[TrimLoop, ...], u, v) -> np.ndarray:
    """Whether parameter points lie inside the face: inside an odd number of loops
    (the outer loop and the holes in it), by each loop's polyline."""
    from matplotlib.path import Path as PolyPath

    pts = np.column_stack([np.ravel(u), np.ravel(v)])
    inside = np.zeros(len(pts), dtype=bool)
    for loop in loops:
        inside ^= PolyPath(loop.polyline()).contains_points(pts)
    return inside.reshape(np.shape(u))


def _crossings(loops: tuple[TrimLoop, ...], v: np.ndarray) -> list[np.ndarray]:
    """For each row ``v[j]``, the sorted u of every loop polyline edge crossing it."""
    segments = []
    for loop in loops:
        pts = loop.polyline()
        segments.append(np.column_stack([pts[:-1], pts[1:]]))
    seg = np.concatenate(segments)  # (m, 4): u_a, v_a, u_b, v_b
    ua, va, ub, vb = seg.T
    rows = []
    for vj in v:
        hit = (va <= vj) != (vb <= vj)  # half-open: a vertex on the row counts once
        t = (vj - va[hit]) / (vb[hit] - va[hit])
        rows.append(np.sort(ua[hit] + t * (ub[hit] - ua[hit])))
    return rows


def measure(face: CadFace, rows: int = 256, order: int = 4) -> tuple[float, np.ndarray]:
    """Area (mm²) and bounding box of a trimmed face from its own surface and loops.

    Scanlines: the area ∫∫ |Su × Sv| du dv over the region inside the loops is a
    composite Gauss-Legendre rule in v, ``order`` points in each panel, the panels
    ``rows / order`` equal ones split further at every loop curve's ends, where a loop
    turns round in v, and at every v knot (so that the integrand is smooth within a
    panel); along each row, the u-intervals
    inside the loops come from the loops' polylines (even-odd), each integrated by
    Gauss-Legendre on 16 equal panels split at the u knots. The box covers those
    points and the loop curves mapped onto the surface.

    Returns
    -------
    area : float, mm²
    bbox : (2, 3) float, mm: min and max corners
    """
    surface = face.surface
    (u0, u1), (v0, v1) = surface.domain
    x, w = np.polynomial.legendre.leggauss(order)
    panels = max(1, rows // order)
    corners = [np.array([c.evaluate(t)[1] for loop in face.loops for c in loop.curves
                         for t in c.domain])]  # fmt: skip
    for loop in face.loops:  # where a loop turns round in v: the rows' ends move fastest
        lv = loop.polyline()[:, 1]
        dv = np.sign(np.diff(lv))
        corners.append(lv[1:-1][dv[1:] * dv[:-1] < 0])
    corners = np.concatenate(corners)
    edges = np.unique(np.concatenate([np.linspace(v0, v1, panels + 1),
                                      np.clip(corners, v0, v1), surface.knots_v]))  # fmt: skip
    edges = edges[np.r_[True, np.diff(edges) > 1e-12 * (v1 - v0)]]
    half = 0.5 * np.diff(edges)
    vs = ((edges[:-1] + edges[1:]) / 2)[:, None] + half[:, None] * x[None, :]
    wv = half[:, None] * w[None, :]
    vs, wv = vs.ravel(), wv.ravel()
    us, vv, ww = [], [], []
    sub = np.linspace(0.0, 1.0, 17)
    knots_u = np.unique(surface.knots_u)
    for vj, wj, cross in zip(vs, wv, _crossings(face.loops, vs), strict=True):
        for a, b in zip(cross[0::2], cross[1::2], strict=False):
            e = np.union1d(a + (b - a) * sub, knots_u[(knots_u > a) & (knots_u < b)])
            h = 0.5 * np.diff(e)
            uq = ((e[:-1] + e[1:]) / 2)[:, None] + h[:, None] * x[None, :]
            us.append(uq.ravel())
            ww.append((h[:, None] * w[None, :]).ravel() * wj)
            vv.append(np.full(uq.size, vj))
    points = [np.zeros((0, 3))]
    area = 0.0
    if us:
        u = np.clip(np.concatenate(us), u0, u1)
        S, Su, Sv = surface.first_derivatives(u, np.concatenate(vv))
        area = float(np.linalg.norm(np.cross(Su, Sv), axis=-1) @ np.concatenate(ww))
        points.append(S)
    lo, hi = np.array([u0, v0]), np.array([u1, v1])
    for loop in face.loops:
        for c in loop.curves:
            t = np.union1d(np.linspace(*c.domain, 257), c.knots)
            uv = np.clip(c.evaluate(t), lo, hi)
            points.append(surface.evaluate(uv[:, 0], uv[:, 1]))
    pts = np.concatenate(points)
    return area, np.stack([pts.min(axis=0), pts.max(axis=0)])
