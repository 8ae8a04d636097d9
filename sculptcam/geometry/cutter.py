"""Fillet-end cutter (R, r_f, L) with stacked holder cylinders.

Conventions (DESIGN.md §3): R is the outer radius, r_f the corner radius
(0 ≤ r_f ≤ R; r_f = R ball-end, r_f = 0 flat-end), L the gauge length from
the tool tip (centre of the bottom face, the CL point) to the holder. Holder
cylinders stack upward from height L along the tool axis.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class HolderSegment:
    """One holder cylinder: radius and axial length, mm."""

    radius: float
    length: float


@dataclass(frozen=True)
class Cutter:
    """A fillet-end cutter and its holder.

    Attributes
    ----------
    radius : float, mm
        Outer radius R (half the diameter).
    corner_radius : float, mm
        Corner (fillet) radius r_f, 0 ≤ r_f ≤ R.
    length : float, mm
        Gauge length L from the tip to the bottom of the holder.
    holder : tuple of HolderSegment
        Cylinders stacked upward from height L, bottom first.
    """

    radius: float
    corner_radius: float
    length: float
    holder: tuple[HolderSegment, ...] = ()

    def __post_init__(self):
        if not self.radius > 0:
            raise ValueError(f"radius must be > 0, got {self.radius}")
        if not 0 <= self.corner_radius <= self.radius:
            raise ValueError(
                f"corner_radius must be in [0, radius={self.radius}], got {self.corner_radius}"
            )
        if not self.length > self.corner_radius:
            raise ValueError(
                f"length must exceed corner_radius={self.corner_radius}, got {self.length}"
            )

    @property
    def torus_radius(self) -> float:
        """R' = R − r_f, the radius of the circle of tube centres, mm."""
        return self.radius - self.corner_radius

    @property
    def total_length(self) -> float:
        """Tip to the top of the last holder segment, mm."""
        return self.length + sum(h.length for h in self.holder)

    def with_spindle(self, reach: float) -> Cutter:
        """This tool with the spindle above it: the top continued upward by ``reach`` mm.

        The spindle is taken as wide as the holder's top segment (the cutter,
        without a holder). Nothing may be there, so a ``reach`` at least the
        size of the scene (every part and obstacle point within ``reach`` of
        every tool tip) makes the column effectively unbounded: retracting
        along the tool axis from any feasible posture is then free.
        """
        if not reach > 0:
            raise ValueError(f"spindle reach must be > 0, got {reach}")
        top = self.holder[-1].radius if self.holder else self.radius
        return Cutter(
            self.radius,
            self.corner_radius,
            self.length,
            (*self.holder, HolderSegment(top, float(reach))),
        )

    def as_dict(self) -> dict:
        """The job-file form (`cutter:`), mm."""
        return {
            "radius": self.radius,
            "corner_radius": self.corner_radius,
            "length": self.length,
            "holder": [{"radius": h.radius, "length": h.length} for h in self.holder],
        }


# ---------------------------------------------------------------------------
# Posture, CL point, curvature


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def axis_from_posture(frames, lam, theta) -> np.ndarray:
    """Tool axis of posture (λ, θ) in the part frame (DESIGN.md §3).

    ``V_local = (sin λ cos θ, sin λ sin θ, cos λ)`` in the rows X_L, Y_L, Z_L.

    Parameters
    ----------
    frames : (..., 3, 3) float, rows X_L, Y_L, Z_L
    lam, theta : array_like, radians; broadcast with the leading shape of
        ``frames`` (numpy rules: ``frames[:, None]`` with ``theta[None, :]``
        gives one axis per point and angle).

    Returns
    -------
    axes : (broadcast shape, 3) float, unit, part frame
    """
    lam = np.asarray(lam, dtype=float)
    theta = np.asarray(theta, dtype=float)
    s = np.sin(lam)
    local = np.stack(np.broadcast_arrays(s * np.cos(theta), s * np.sin(theta), np.cos(lam)), -1)
    return np.einsum("...i,...ij->...j", local, np.asarray(frames, dtype=float))


def cl_point(cutter: Cutter, cc, normals, axes, lean=None) -> np.ndarray:
    """Tool tip (CL point) for contact points, surface normals and tool axes.

    ``O = P + r_f (n − V) + (R − r_f) · unit(n − (n·V) V)``; where n ∥ V,
    ``O = P + r_f (n − V)`` (DESIGN.md §3), or, given ``lean``, the λ → 0⁺
    limit toward it: ``O = P − (R − r_f) · unit(lean ⟂ n)``, the flat bottom in
    the tangent plane with its rim on P (the tip then moves continuously as the
    tool starts to tilt toward ``lean``; `toolpath.posture`).

    Parameters
    ----------
    cc : (..., 3) float, mm, contact points
    normals : (..., 3) float, unit, toward the tool
    axes : (..., 3) float, unit, tip → spindle
    lean : (..., 3) float, optional, the direction the tool would tilt toward
        where n ∥ V (a pass uses its feed)

    Returns
    -------
    tips : (..., 3) float, mm
    """
    cc, n, v = np.broadcast_arrays(
        np.asarray(cc, float), np.asarray(normals, float), np.asarray(axes, float)
    )
    perp = n - np.sum(n * v, axis=-1, keepdims=True) * v
    norm = np.linalg.norm(perp, axis=-1, keepdims=True)
    upright = norm <= 1e-12
    # n ∥ V: the contact is the centre of the flat bottom (or the ball's pole) ...
    radial = np.divide(perp, norm, out=np.zeros_like(perp), where=~upright)
    if lean is not None and upright.any():
        # ... or the rim toward −lean: the limit of unit(n − (n·V)V) as V tilts to lean
        t = np.broadcast_to(np.asarray(lean, float), n.shape)
        t = t - np.sum(t * n, axis=-1, keepdims=True) * n
        tn = np.linalg.norm(t, axis=-1, keepdims=True)
        rim = -np.divide(t, tn, out=np.zeros_like(t), where=tn > 1e-12)
        radial = np.where(upright, rim, radial)
    return cc + cutter.corner_radius * (n - v) + cutter.torus_radius * radial


def torus_curvatures(cutter: Cutter, tilt) -> tuple[np.ndarray, np.ndarray]:
    """Principal curvatures of the cutter at the contact, seen from the part.

    Parameters
    ----------
    tilt : array_like, radians, λ = ∠(V, n), 0 < λ ≤ π/2

    Returns
    -------
    k_meridian : float or array, 1/mm, ``1 / r_f`` along the tilt meridian
        (``inf`` for a flat-end cutter: its contact is the sharp rim)
    k_across : array, 1/mm, ``sin λ / ((R − r_f) + r_f sin λ)`` across it

    Notes
    -----
    These are the torus values (the limit λ → 0⁺). At λ = 0 exactly a
    fillet-end cutter sits on its flat bottom, curvature 0 in every direction;
    `contact_curvatures` handles that case.
    """
    s = np.sin(np.asarray(tilt, dtype=float))
    r = cutter.corner_radius
    k_m = np.full(s.shape, np.inf if r == 0 else 1.0 / r)
    with np.errstate(divide="ignore", invalid="ignore"):
        k_p = s / (cutter.torus_radius + r * s)
    return k_m, np.where(np.isfinite(k_p), k_p, np.inf if r == 0 else 1.0 / r)


def contact_curvatures(cutter: Cutter, tilt) -> tuple[np.ndarray, np.ndarray]:
    """Like `torus_curvatures`, but (0, 0) at λ = 0 for a cutter with R − r_f > 0."""
    tilt = np.asarray(tilt, dtype=float)
    k_m, k_p = torus_curvatures(cutter, tilt)
    if cutter.torus_radius > 0:
        flat = tilt == 0
        k_m = np.where(flat, 0.0, k_m)
        k_p = np.where(flat, 0.0, k_p)
    return k_m, k_p


# ---------------------------------------------------------------------------
# Solid: profile in the (ρ, z) half-plane of the tool axis


def holder_spans(cutter: Cutter) -> list[tuple[float, float, float]]:
    """Holder cylinders as ``(radius, z0, z1)``, heights from the tip along the axis, mm."""
    spans, z = [], cutter.length
    for seg in cutter.holder:
        spans.append((seg.radius, z, z + seg.length))
        z += seg.length
    return spans


def _segment_distance(rho, z, p0, p1):
    """Distance from (ρ, z) points to the segment p0–p1 in the half-plane."""
    d0, d1 = p1[0] - p0[0], p1[1] - p0[1]
    length2 = d0 * d0 + d1 * d1
    if length2 == 0:
        return np.hypot(rho - p0[0], z - p0[1])
    t = np.clip(((rho - p0[0]) * d0 + (z - p0[1]) * d1) / length2, 0.0, 1.0)
    return np.hypot(rho - p0[0] - t * d0, z - p0[1] - t * d1)


def cutter_profile_sd(cutter: Cutter, rho, z):
    """Signed distance to the cutting part (tip to L), from axial coordinates.

    Parameters
    ----------
    rho : array, mm, distance from the tool axis (≥ 0)
    z : array, mm, height along the axis above the tip

    Returns
    -------
    sd : array, mm, negative inside, exact inside and outside

    Notes
    -----
    The cutting part is convex, so its distance is the distance to the
    boundary of its meridian section: bottom segment (ρ ≤ R − r_f, z = 0), the
    corner arc about (R − r_f, r_f), the flank ρ = R and the top z = L.
    """
    R, r, L = cutter.radius, cutter.corner_radius, cutter.length
    Rp = R - r
    d = np.minimum(
        _segment_distance(rho, z, (0.0, 0.0), (Rp, 0.0)),
        np.minimum(
            _segment_distance(rho, z, (R, r), (R, L)),
            _segment_distance(rho, z, (0.0, L), (R, L)),
        ),
    )
    dr, dz = rho - Rp, z - r
    on_arc = (dr >= 0) & (dz <= 0)
    arc = np.where(on_arc, np.abs(np.hypot(dr, dz) - r), np.inf)
    d = np.minimum(d, arc)
    low = np.clip(r - z, 0.0, r)
    width = Rp + np.sqrt(np.maximum(r * r - low * low, 0.0))
    inside = (z >= 0) & (z <= L) & (rho <= width)
    return np.where(inside, -d, d)


def _cylinder_sd(rho, z, radius, z0, z1):
    """Signed distance to a solid cylinder (radius, heights z0..z1), from axial coordinates."""
    qx = rho - radius
    qz = np.abs(z - 0.5 * (z0 + z1)) - 0.5 * (z1 - z0)
    outside = np.hypot(np.maximum(qx, 0.0), np.maximum(qz, 0.0))
    return outside + np.minimum(np.maximum(qx, qz), 0.0)


def tool_profile_sd(cutter: Cutter, rho, z, *, holder: bool = True):
    """Signed distance to cutter ∪ holder (min over the parts) from axial coordinates.

    Exact outside; inside, negative with the depth of the deepest part (so
    ``sd < −t`` ⟺ the point is deeper than t inside some part).
    """
    sd = cutter_profile_sd(cutter, rho, z)
    if holder:
        for radius, z0, z1 in holder_spans(cutter):
            sd = np.minimum(sd, _cylinder_sd(rho, z, radius, z0, z1))
    return sd


def axial_coordinates(points, tips, axes) -> tuple[np.ndarray, np.ndarray]:
    """(ρ, z) of points about tool axes: distance from the axis and height above the tip."""
    rel = np.asarray(points, float) - np.asarray(tips, float)
    axes = np.asarray(axes, float)
    z = np.sum(rel * axes, axis=-1)
    radial = rel - z[..., None] * axes
    return np.linalg.norm(radial, axis=-1), z


def signed_distance(cutter: Cutter, points, tips, axes, *, holder: bool = True) -> np.ndarray:
    """Signed distance of points to the tool solid (cutter, and holder unless ``holder=False``).

    Parameters
    ----------
    points : (..., 3) float, mm, part frame
    tips : (..., 3) float, mm, CL points (broadcast with ``points``)
    axes : (..., 3) float, unit tool axes (broadcast with ``points``)

    Returns
    -------
    sd : (...) float, mm, negative inside (see `tool_profile_sd`)
    """
    rho, z = axial_coordinates(points, tips, axes)
    return tool_profile_sd(cutter, rho, z, holder=holder)


def contains(cutter: Cutter, points, tips, axes, *, holder: bool = True, tol: float = 0.0):
    """True where a point is inside the tool by more than ``tol`` mm (``sd < −tol``)."""
    return signed_distance(cutter, points, tips, axes, holder=holder) < -tol


# ---------------------------------------------------------------------------
# Silhouette


def silhouette(cutter: Cutter, axis, view, up, n: int = 256) -> np.ndarray:
    """Outline of the cutting part (tip to L) seen along ``view``, relative to the tip.

    The cutting part is convex: the Minkowski sum of the tube-centre disc
    (radius R − r_f, ⟂ V, at height r_f) and a ball of radius r_f, below
    height r_f, and the cylinder of radius R from r_f to L. Its projection is
    the set whose support in a direction e ⟂ view is
    ``max(R|e⊥| + L e_V or r_f e_V,  r_f e_V + (R − r_f)|e⊥| + r_f  if e_V ≤ 0)``
    (e_V = e·V, e⊥ = the part of e ⟂ V): an ellipse offset by r_f below, the
    projected cylinder above. Vertex k is the exact support point for the
    direction at angle 2πk/n in the (x, y) plane, so every vertex lies on the
    true outline and the outline lies between this inscribed polygon and the
    lines through each vertex perpendicular to its direction (the chord error
    is at most ρ (1 − cos(π/n)) for an outline radius of curvature ρ, e.g.
    0.0045 mm for n = 256 when the bottom ellipse is seen nearly edge-on).

    Parameters
    ----------
    axis : (3,) float, unit tool axis
    view : (3,) float, unit viewing direction
    up : (3,) float, not parallel to ``view``
    n : int, number of vertices

    Returns
    -------
    outline : (n, 2) float, mm, (x, y) with y along the unit component of
        ``up`` ⟂ view and x = y × view; counter-clockwise, convex, closed
        (the last vertex connects to the first). Sharp corners (flat-end)
        repeat a vertex.
    """
    V = _unit(np.asarray(axis, float))
    view = _unit(np.asarray(view, float))
    up = np.asarray(up, float)
    y_axis = up - np.dot(up, view) * view
    if np.linalg.norm(y_axis) < 1e-12:
        raise ValueError("up must not be parallel to view")
    y_axis = _unit(y_axis)
    x_axis = np.cross(y_axis, view)
    ang = 2.0 * np.pi * np.arange(n) / n
    e = np.cos(ang)[:, None] * x_axis + np.sin(ang)[:, None] * y_axis
    R, r, L = cutter.radius, cutter.corner_radius, cutter.length
    ev = e @ V
    eperp = e - ev[:, None] * V
    nperp = np.linalg.norm(eperp, axis=1)
    radial = np.divide(
        eperp, nperp[:, None], out=np.zeros_like(eperp), where=nperp[:, None] > 1e-12
    )
    # Cylinder support point: rim at the top (e_V > 0) or at the bottom of the flank.
    zc = np.where(ev > 0, L, r)
    p_cyl = zc[:, None] * V + R * radial
    h_cyl = R * nperp + zc * ev
    # Lower part: disc support + r_f e.
    p_low = r * V + (R - r) * radial + r * e
    h_low = r * ev + (R - r) * nperp + r
    use_low = (ev <= 0) & (h_low >= h_cyl)
    pts = np.where(use_low[:, None], p_low, p_cyl)
    return np.column_stack([pts @ x_axis, pts @ y_axis])
