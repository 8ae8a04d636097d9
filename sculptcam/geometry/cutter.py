"""Fillet-end cutter (R, r_f, L) with stacked holder cylinders, and its profile in numpy.

Conventions (`docs/conventions.md`, "The cutter"): R is the outer radius, r_f
the corner radius (0 ≤ r_f ≤ R; r_f = R ball-end, r_f = 0 flat-end), L the
length from the tool tip (centre of the bottom face, the CL point) to
the holder. Holder cylinders stack upward from height L along the tool axis.

The profile functions here (signed distances, outside distance, widths and
heights, the line interval, support points) are the numpy twins of the
compiled ones in `geometry._profile`, which every numba kernel calls; the
compiled ones take the cutter as a `CutterRecord` (`Cutter.record`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from sculptcam.errors import ArgumentError


class CutterRecord(NamedTuple):
    """A cutter as the compiled kernels take it (`geometry._profile`): four numbers.

    Scalars only, so a kernel reads it anywhere for free (a record holding an
    array costs a reference count each time the array is taken out); the
    holder rows a kernel tests travel beside it as a (h, 3) array
    (`holder_rows`).

    Attributes
    ----------
    radius : float, mm, R
    corner_radius : float, mm, r_f
    torus_radius : float, mm, R' = R − r_f
    length : float, mm, L
    """

    radius: float
    corner_radius: float
    torus_radius: float
    length: float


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
        Length L from the tip to the bottom of the holder.
    holder : tuple of HolderSegment
        Cylinders stacked upward from height L, bottom first.
    """

    radius: float
    corner_radius: float
    length: float
    holder: tuple[HolderSegment, ...] = ()

    def __post_init__(self):
        if not self.radius > 0:
            raise ArgumentError(f"radius must be > 0, got {self.radius}")
        if not 0 <= self.corner_radius <= self.radius:
            raise ArgumentError(
                f"corner_radius must be in [0, radius={self.radius}], got {self.corner_radius}"
            )
        if not self.length > self.corner_radius:
            raise ArgumentError(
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
            raise ArgumentError(f"spindle reach must be > 0, got {reach}")
        top = self.holder[-1].radius if self.holder else self.radius
        return Cutter(
            self.radius,
            self.corner_radius,
            self.length,
            (*self.holder, HolderSegment(top, float(reach))),
        )

    def record(self) -> CutterRecord:
        """This cutter for the compiled kernels (`geometry._profile`)."""
        return CutterRecord(
            float(self.radius),
            float(self.corner_radius),
            float(self.torus_radius),
            float(self.length),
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
    """Tool axis of posture (λ, θ) in the part frame (`docs/conventions.md`, "Posture").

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
    ``O = P + r_f (n − V)`` (`docs/conventions.md`, "CL point"), or, given
    ``lean``, the λ → 0⁺ limit toward it: ``O = P − (R − r_f) · unit(lean ⟂ n)``,
    the flat bottom in the tangent plane with its rim on P (the tip then moves
    continuously as the tool starts to tilt toward ``lean``; `toolpath.posture`).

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


def holder_rows(spans) -> np.ndarray:
    """Holder cylinders (radius, z0, z1) as the compiled kernels take them: (h, 3) float, mm.

    ``spans``: `holder_spans` or any list of such rows (`amap.collision.merged_spans`).
    """
    return np.ascontiguousarray(np.asarray(spans, dtype=float).reshape(-1, 3))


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
    return np.where(inside_cutter(cutter, rho, z), -d, d)


def width_at(cutter: Cutter, z):
    """Half-width of the cutting part's section at heights z, mm (`_profile.width_at`).

    R' + √(r_f² − (r_f − z)²) in the corner band 0 ≤ z ≤ r_f, R above it, R'
    at and below the tip (`inside_cutter` tests 0 ≤ z ≤ L).
    """
    r = cutter.corner_radius
    low = np.clip(r - np.asarray(z, dtype=float), 0.0, r)
    return (cutter.radius - r) + np.sqrt(np.maximum(r * r - low * low, 0.0))


def height_at(cutter: Cutter, rho):
    """Lowest height of the cutting part at distances ρ from the axis, mm; inf beyond R.

    0 on the flat bottom (ρ ≤ R'), r_f − √(r_f² − (ρ − R')²) on the corner
    (`_profile.height_at`).
    """
    rho = np.asarray(rho, dtype=float)
    Rp, r = cutter.torus_radius, cutter.corner_radius
    dr = rho - Rp
    corner = r - np.sqrt(np.maximum(r * r - dr * dr, 0.0))
    return np.where(rho <= Rp, 0.0, np.where(rho > cutter.radius, np.inf, corner))


def inside_cutter(cutter: Cutter, rho, z):
    """True where (ρ, z) lies in the cutting part: 0 ≤ z ≤ L and ρ ≤ `width_at` z."""
    z = np.asarray(z, dtype=float)
    return (z >= 0) & (z <= cutter.length) & (rho <= width_at(cutter, z))


def outside_distance(cutter: Cutter, rho, z):
    """Distance (≥ 0, 0 inside) from points at (ρ, z) to the cutting part, mm.

    Above the tube centres (z ≥ r_f) the distance to the cylinder ρ ≤ R up
    to L; below them to the disc of tube centres grown by r_f
    (`_profile.outside_distance`).
    """
    big_r = cutter.radius
    r = cutter.corner_radius
    rp = cutter.torus_radius
    upper = np.hypot(np.maximum(rho - big_r, 0.0), np.maximum(z - cutter.length, 0.0))
    lower = np.maximum(np.hypot(np.maximum(rho - rp, 0.0), z - r) - r, 0.0)
    return np.where(z >= r, upper, lower)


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
# Lines through the cutting part

# Newton on the convex distance function: stop when the step is below this
# (mm); the cap on iterations is never reached in practice (monotone
# convergence, linear at worst — tangency — so 200 steps are far more than
# double precision can use).
_NEWTON_STEP_TOL = 1e-13
_NEWTON_MAX_ITER = 200


def _line_frame(tip, axis, origins, dirs):
    """Line coordinates in the tool frame, re-based at the closest approach.

    Returns ``(t0, z0, dz, a, b, c)`` with, for ``x(s) = o + (t0 + s) d``:
    axial height ``z(s) = z0 + s dz`` and squared radial distance
    ``ρ(s)² = a s² + 2 b s + c`` (``a = |d⊥|²``, ``b = u0·d⊥``, ``c = |u0|²``).
    Re-basing at the point nearest to the tip keeps ``ρ²`` free of
    cancellation for origins far from the cutter.
    """
    w = origins - tip
    t0 = -np.einsum("ij,ij->i", w, dirs)
    w = w + t0[:, None] * dirs
    z0 = np.einsum("ij,ij->i", w, axis)
    dz = np.einsum("ij,ij->i", dirs, axis)
    u0 = w - z0[:, None] * axis
    ud = dirs - dz[:, None] * axis
    a = np.einsum("ij,ij->i", ud, ud)
    b = np.einsum("ij,ij->i", u0, ud)
    c = np.einsum("ij,ij->i", u0, u0)
    return t0, z0, dz, a, b, c


def _cylinder_interval(z0, dz, a, b, c, radius, z_lo, z_hi):
    """Interval of ``s`` with ``ρ(s) ≤ radius`` and ``z_lo ≤ z(s) ≤ z_hi``.

    Closed form (a quadratic and a slab); ``(nan, nan)`` where empty.
    """
    n = z0.shape[0]
    lo = np.full(n, -np.inf)
    hi = np.full(n, np.inf)
    # radial: a s² + 2 b s + (c - radius²) ≤ 0, stable root pair
    cc = c - radius * radius
    disc = b * b - a * cc
    par = a <= 1e-300  # line parallel to the axis: ρ constant
    ok = ~par & (disc >= 0.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        sq = np.sqrt(np.where(ok, disc, 0.0))
        q = -(b + np.copysign(sq, b))
        r1 = q / a
        r2 = cc / q
    r2 = np.where(q == 0.0, r1, r2)
    lo = np.where(ok, np.minimum(r1, r2), lo)
    hi = np.where(ok, np.maximum(r1, r2), hi)
    miss = (~par & (disc < 0.0)) | (par & (cc > 0.0))
    # axial slab
    flat = dz == 0.0
    with np.errstate(divide="ignore", invalid="ignore"):
        s1 = (z_lo - z0) / dz
        s2 = (z_hi - z0) / dz
    lo = np.where(flat, lo, np.maximum(lo, np.minimum(s1, s2)))
    hi = np.where(flat, hi, np.minimum(hi, np.maximum(s1, s2)))
    miss |= flat & ((z0 < z_lo) | (z0 > z_hi))
    miss |= lo > hi
    lo[miss] = np.nan
    hi[miss] = np.nan
    return lo, hi


def _ball_interval(z0, dz, a, b, c, r):
    """Ball-end lower part: ball of radius r centred at height r, cut at z = r."""
    # |x - centre|² = ρ² + (z - r)²: a quadratic with leading coefficient 1
    zc = z0 - r
    bb = b + zc * dz
    cc = c + zc * zc - r * r
    disc = bb * bb - cc
    ok = disc >= 0.0
    sq = np.sqrt(np.where(ok, disc, 0.0))
    q = -(bb + np.copysign(sq, bb))
    with np.errstate(divide="ignore", invalid="ignore"):
        r2 = np.where(q == 0.0, 0.0, cc / q)
    lo = np.minimum(q, r2)
    hi = np.maximum(q, r2)
    # half-space z ≤ r
    up = dz > 0.0
    down = dz < 0.0
    with np.errstate(divide="ignore", invalid="ignore"):
        s = (r - z0) / dz
    hi = np.where(up, np.minimum(hi, s), hi)
    lo = np.where(down, np.maximum(lo, s), lo)
    miss = ~ok | (lo > hi) | ((dz == 0.0) & (z0 > r))
    lo[miss] = np.nan
    hi[miss] = np.nan
    return lo, hi


def _puck_f(s, z0c, dz, a, b, c, rp, r):
    """Distance from x(s) to the tube-centre disc minus r, and its s-derivative."""
    zc = z0c + s * dz
    rho2 = np.maximum(a * s * s + 2.0 * b * s + c, 0.0)
    rho = np.sqrt(rho2)
    e = np.maximum(rho - rp, 0.0)
    dist = np.hypot(zc, e)
    with np.errstate(divide="ignore", invalid="ignore"):
        drho = np.where(e > 0.0, (a * s + b) / rho, 0.0)
        df = (zc * dz + e * drho) / dist
    return dist - r, df


def _puck_entry(s, s_end, z0c, dz, a, b, c, rp, r):
    """First s ≥ s_start where the line enters the puck (disc ⊕ ball), or nan.

    ``f(s) = dist(x(s), disc) - r`` is convex in ``s`` (distance to a convex
    set along a line) and C¹ outside the puck. Newton from a point outside
    moves monotonically toward the entry and never overshoots (a convex
    function lies above its tangents), so no bracketing is needed: if the
    iterate reaches a point where ``f > 0`` and ``f' ≥ 0`` the minimum of
    ``f`` is positive (a miss), and past ``s_end`` the entry lies outside the
    bounding slab (a miss for the lower part).
    """
    s = s.copy()
    out = np.full(s.shape, np.nan)
    idx = np.arange(s.shape[0])
    for _ in range(_NEWTON_MAX_ITER):
        if idx.size == 0:
            break
        f, df = _puck_f(s, z0c, dz, a, b, c, rp, r)
        inside = f <= 0.0
        miss = ~inside & (df >= 0.0)
        with np.errstate(divide="ignore", invalid="ignore"):
            step = np.where(inside | miss, 0.0, -f / df)
        s_new = s + step
        miss |= s_new > s_end
        done = inside | (np.abs(step) <= _NEWTON_STEP_TOL * (1.0 + np.abs(s)))
        done &= ~miss
        out[idx[done]] = np.where(inside[done], s[done], s_new[done])
        keep = ~(done | miss)
        idx = idx[keep]
        s = s_new[keep]
        s_end = s_end[keep]
        z0c, dz, a, b, c = z0c[keep], dz[keep], a[keep], b[keep], c[keep]
    return out


def _torus_interval(z0, dz, a, b, c, rp, r, radius):
    """Fillet-end lower part (0 ≤ z ≤ r): Newton from both ends of its slab."""
    lo, hi = _cylinder_interval(z0, dz, a, b, c, radius, 0.0, r)
    hit = ~np.isnan(lo)
    out_lo = np.full(z0.shape, np.nan)
    out_hi = np.full(z0.shape, np.nan)
    if not hit.any():
        return out_lo, out_hi
    # chords whose both ends lie within ρ ≤ R' stay there (ρ² is convex along
    # the line): inside the flat-bottom cylinder, no iteration needed
    lo0, hi0 = np.where(hit, lo, 0.0), np.where(hit, hi, 0.0)
    rho2_lo = a * lo0 * lo0 + 2.0 * b * lo0 + c
    rho2_hi = a * hi0 * hi0 + 2.0 * b * hi0 + c
    inner = hit & (rho2_lo <= rp * rp) & (rho2_hi <= rp * rp)
    out_lo[inner] = lo[inner]
    out_hi[inner] = hi[inner]
    i = np.flatnonzero(hit & ~inner)
    z0c = z0[i] - r
    # entry: forward from lo; exit: backward from hi (reverse the line: s → -s)
    ent = _puck_entry(lo[i], hi[i], z0c, dz[i], a[i], b[i], c[i], rp, r)
    ext = -_puck_entry(-hi[i], -lo[i], z0c, -dz[i], a[i], -b[i], c[i], rp, r)
    both = ~np.isnan(ent) & ~np.isnan(ext)
    out_lo[i[both]] = ent[both]
    out_hi[i[both]] = ext[both]
    return out_lo, out_hi


def line_interval(cutter: Cutter, tip, axis, origins, dirs):
    """Exact entry and exit parameters of lines through the cutter solid.

    Parameters
    ----------
    cutter : Cutter
        The cutting part ``0 ≤ z ≤ L`` is used; the holder is not.
    tip : (3,) or (n, 3) float, mm, part frame
        CL point(s) (tool tip).
    axis : (3,) or (n, 3) float, unit, part frame
        Tool axis, tip → spindle.
    origins : (n, 3) float, mm
        Line origins ``o``.
    dirs : (n, 3) float, unit
        Line directions ``d``; the lines are ``x(t) = o + t d``.

    Returns
    -------
    t_in, t_out : (n,) float, mm
        ``x(t)`` is in the solid exactly for ``t_in ≤ t ≤ t_out``; NaN where
        the line misses.

    Notes
    -----
    The solid is the union of two convex pieces (the cylinder ``ρ ≤ R``,
    ``r_f ≤ z ≤ L``, and the lower part ``z ≤ r_f``) whose union is convex, so
    the line meets it in the hull of the two piece intervals. Cylinder pieces
    and the ball-end lower part are closed forms (stable quadratic roots). The
    torus part uses Newton on the convex 1-D function ``dist(x(t), disc) -
    r_f`` started from both ends of the line's chord through the slab
    ``ρ ≤ R, 0 ≤ z ≤ r_f``: the iteration is monotone (never overshoots, no
    bracketing or root selection as with the quartic's four roots, no
    ill-conditioned companion matrices near tangency), converges
    quadratically on transversal hits and stays convergent (linearly) at
    tangency, and a miss is detected by the sign of the derivative.
    """
    origins = np.atleast_2d(np.asarray(origins, dtype=float))
    dirs = np.atleast_2d(np.asarray(dirs, dtype=float))
    n = origins.shape[0]
    tip = np.broadcast_to(np.asarray(tip, dtype=float), (n, 3))
    axis = np.broadcast_to(np.asarray(axis, dtype=float), (n, 3))
    big_r = float(cutter.radius)
    r = float(cutter.corner_radius)
    rp = float(cutter.torus_radius)
    length = float(cutter.length)

    t0, z0, dz, a, b, c = _line_frame(tip, axis, origins, dirs)
    lo, hi = _cylinder_interval(z0, dz, a, b, c, big_r, r, length)
    if r > 0.0:
        if rp == 0.0:
            lo2, hi2 = _ball_interval(z0, dz, a, b, c, r)
        else:
            lo2, hi2 = _torus_interval(z0, dz, a, b, c, rp, r, big_r)
        lo = np.fmin(lo, lo2)
        hi = np.fmax(hi, hi2)
    return lo + t0, hi + t0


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
        raise ArgumentError("up must not be parallel to view")
    y_axis = _unit(y_axis)
    x_axis = np.cross(y_axis, view)
    ang = 2.0 * np.pi * np.arange(n) / n
    e = np.cos(ang)[:, None] * x_axis + np.sin(ang)[:, None] * y_axis
    # the support point in each direction, relative to the tip (`support_points`)
    pts = support_points(cutter, np.zeros((1, 3)), V[None], e[None])[0]
    return np.column_stack([pts @ x_axis, pts @ y_axis])


def support_points(cutter: Cutter, tips, axes, wdir) -> np.ndarray:
    """Support points of the cutting part in directions ``wdir``, mm (`_profile.support`).

    The lower part's ``tip + r_f V + R' u + r_f w`` or the cylinder's rim
    ``tip + t V + R u`` (t = r_f facing down, L up; u the unit part of w ⟂ V),
    whichever reaches farther along w (the cylinder only by more than 1e-12 mm).

    Parameters
    ----------
    tips : (N, 3) float, mm, CL points
    axes : (N, 3) float, unit tool axes
    wdir : (N, ..., 3) float, unit directions, ``...`` directions per tool

    Returns
    -------
    (N, ..., 3) float, mm
    """
    tips = np.asarray(tips, dtype=float)
    axes = np.asarray(axes, dtype=float)
    wdir = np.asarray(wdir, dtype=float)
    r = cutter.corner_radius
    R = cutter.radius
    Rp = R - r
    shape = (tips.shape[0],) + (1,) * (wdir.ndim - 2) + (3,)
    V = axes.reshape(shape)
    O = tips.reshape(shape)
    wv = np.sum(wdir * V, axis=-1, keepdims=True)
    wperp = wdir - wv * V
    nperp = np.linalg.norm(wperp, axis=-1, keepdims=True)
    uperp = np.divide(wperp, nperp, out=np.zeros_like(wperp), where=nperp > 1e-12)
    low_c = O + r * V
    low_pt = low_c + Rp * uperp + r * wdir
    low_h = np.sum(low_c * wdir, axis=-1) + Rp * nperp[..., 0] + r
    t = np.where(wv[..., 0] < 0, r, cutter.length)[..., None]
    cyl_c = O + t * V
    cyl_pt = cyl_c + R * uperp
    cyl_h = np.sum(cyl_c * wdir, axis=-1) + R * nperp[..., 0]
    return np.where((cyl_h > low_h + 1e-12)[..., None], cyl_pt, low_pt)
