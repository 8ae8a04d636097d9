"""Exact NURBS of analytic surfaces, for tests and samples.

Every surface here is exact (rational quadratic arcs, polynomial patches), so
its points, normals and curvatures have closed forms that the tests use as
oracles. Each docstring states the geometry, the knot domain and the side the
normal takes with policy ``'auto'`` (mean normal has +Z), which for all of
them is the side of ``Su × Sv`` (`normal_sign` gives +1).
"""

from __future__ import annotations

import math

import numpy as np

from sculptcam.errors import ArgumentError
from sculptcam.geometry.surface import NurbsSurface


def circular_arc(angle: float, start: float = 0.0):
    """Rational quadratic unit-circle arc from ``start`` to ``start + angle`` (radians, CCW).

    Split into ``ceil(angle / 90°)`` equal segments joined by double knots.

    Returns
    -------
    knots : (2m + 4,) float, domain [0, m] (one unit per segment)
    points : (2m + 1, 2) float, unit circle control points (x, y)
    weights : (2m + 1,) float
    """
    if not 0 < angle <= 2 * math.pi + 1e-12:
        raise ArgumentError(f"arc angle must be in (0, 2π], got {angle}")
    m = max(1, math.ceil(angle / (math.pi / 2) - 1e-12))
    half = angle / m / 2
    points, weights = [], []
    for i in range(m):
        a0 = start + i * 2 * half
        if i == 0:
            points.append((math.cos(a0), math.sin(a0)))
            weights.append(1.0)
        am = a0 + half
        r = 1 / math.cos(half)
        points.append((r * math.cos(am), r * math.sin(am)))
        weights.append(math.cos(half))
        a1 = a0 + 2 * half
        points.append((math.cos(a1), math.sin(a1)))
        weights.append(1.0)
    knots = [0.0] * 3 + [float(i) for i in range(1, m) for _ in range(2)] + [float(m)] * 3
    return np.array(knots), np.array(points), np.array(weights)


def plane(size_x: float, size_y: float) -> NurbsSurface:
    """Flat rectangle in z = 0, centred at the origin.

    ``S(u, v) = (u − size_x/2, v − size_y/2, 0)`` with the knot domain
    ``u ∈ [0, size_x]``, ``v ∈ [0, size_y]`` (degree 1 × 1, parameters in mm).
    Normal +Z (auto keeps Su × Sv); κ_max = κ_min = 0 (umbilic everywhere).
    """
    x, y = size_x / 2, size_y / 2
    cp = np.array([[[-x, -y, 0.0], [-x, y, 0.0]], [[x, -y, 0.0], [x, y, 0.0]]])
    return NurbsSurface(
        1, 1, np.array([0, 0, size_x, size_x], float), np.array([0, 0, size_y, size_y], float),
        cp, np.ones((2, 2)),
    )  # fmt: skip


def cylinder(radius: float, length: float, angle_deg: float) -> NurbsSurface:
    """Concave cylindrical trough with its axis along X.

    Axis: the line ``y = 0, z = radius``; the trough is the lower part of the
    cylinder, ``angle_deg`` wide, symmetric about its lowest line (through
    the origin): points ``(x, ρ sin φ, ρ − ρ cos φ)``, ``x ∈ [−L/2, L/2]``,
    ``φ ∈ [−angle/2, angle/2]``. u runs along X (degree 1, knot domain
    ``[0, length]`` in mm, ``x = u − L/2``); v runs around the arc with
    increasing φ (rational quadratic, domain ``[0, m]``, m = number of ≤ 90°
    segments). Normal (auto = Su × Sv): toward the axis (inside, +Z at the
    bottom), so κ_max = +1/ρ (around the arc), κ_min = 0 (along X).
    """
    a = math.radians(angle_deg)
    kv, rot, wv = circular_arc(a, -a / 2)  # arc from −a/2 to +a/2
    # (y, z) = (ρ sin φ, ρ − ρ cos φ) is affine in the arc point (cos φ, sin φ), and
    # affine maps of control points are exact for rational curves.
    y = radius * rot[:, 1]
    z = radius * (1 - rot[:, 0])
    cp = np.zeros((2, len(wv), 3))
    for i, x in enumerate((-length / 2, length / 2)):
        cp[i, :, 0] = x
        cp[i, :, 1] = y
        cp[i, :, 2] = z
    return NurbsSurface(1, 2, np.array([0, 0, length, length], float), kv, cp, np.tile(wv, (2, 1)))


def sphere_cap(radius: float, angle_deg: float) -> NurbsSurface:
    """Spherical cap around +Z, the outside of a sphere centred at the origin.

    The cap is the set of points within polar angle ``angle_deg`` (0 < α ≤ 180)
    of the pole ``(0, 0, ρ)``: a surface of revolution of a meridian arc
    (u, rational quadratic, domain ``[0, m]``, u = 0 at the pole) swept by a
    full circle (v, four 90° segments, knot domain ``[0, 4]``, double
    interior knots, v increasing counter-clockwise about +Z).

    The u = 0 edge collapses to the pole: ``Sv = 0`` there (a degenerate
    edge, flagged by `frames.local_geometry`). Normal (auto = Su × Sv):
    outward, away from the centre; κ_max = κ_min = −1/ρ (umbilic).
    """
    a = math.radians(angle_deg)
    ku, mer, wu = circular_arc(a)
    # meridian: polar angle θ from +Z; (r, z) = (ρ sin θ, ρ cos θ); unit arc (cos t, sin t)
    r = radius * mer[:, 1]
    z = radius * mer[:, 0]
    kv, circ, wv = circular_arc(2 * math.pi)
    cp = np.empty((len(wu), len(wv), 3))
    cp[..., 0] = r[:, None] * circ[None, :, 0]
    cp[..., 1] = r[:, None] * circ[None, :, 1]
    cp[..., 2] = z[:, None]
    return NurbsSurface(2, 2, ku, kv, cp, np.outer(wu, wv))


def torus_patch(major: float, minor: float, u_span_deg: float, v_span_deg: float) -> NurbsSurface:
    """Patch of a torus with axis Z, centred at the origin.

    Points ``((R + r cos ψ) cos φ, (R + r cos ψ) sin φ, r sin ψ)`` with
    R = ``major``, r = ``minor``; φ (around the axis, u) spans
    ``[−u_span/2, u_span/2]``, ψ (around the tube, v, ψ = 0 at the outer
    equator) spans ``[90° − v_span/2, 90° + v_span/2]`` — centred on the top
    of the tube, so a wide span reaches into the inner (saddle) side.
    Both directions rational quadratic, domains ``[0, m]``. Normal (auto =
    Su × Sv): outward from the tube (+Z on top). Curvatures: across the tube
    −1/r; along φ −cos ψ / (R + r cos ψ); κ_max/κ_min are their max/min.
    """
    su, sv = math.radians(u_span_deg), math.radians(v_span_deg)
    ku, phi, wu = circular_arc(su, -su / 2)
    kv, psi, wv = circular_arc(sv, math.pi / 2 - sv / 2)
    # torus = rational tensor product: ρ(ψ) = R + r cos ψ is affine in the arc point
    rho = major + minor * psi[:, 0]
    cp = np.empty((len(wu), len(wv), 3))
    cp[..., 0] = phi[:, None, 0] * rho[None, :]
    cp[..., 1] = phi[:, None, 1] * rho[None, :]
    cp[..., 2] = minor * psi[None, :, 1]
    return NurbsSurface(2, 2, ku, kv, cp, np.outer(wu, wv))


def saddle(a: float, size: float) -> NurbsSurface:
    """Hyperbolic paraboloid ``z = a (x² − y²)`` over the square ``|x|, |y| ≤ size/2``.

    An exact biquadratic Bézier patch with ``S(u, v) = (u, v, a(u² − v²))``:
    the knot domain is the square itself, ``[−size/2, size/2]²`` (mm).
    Normal (auto = Su × Sv): the +Z side. At the origin κ = ±2a; everywhere
    (a ≠ 0) κ_max > 0 > κ_min.
    """
    h = size / 2
    x = np.array([-h, 0.0, h])  # Bézier control abscissae of the linear map u ↦ u
    sq = np.array([h * h, -h * h, h * h])  # Bézier coefficients of u²: x0², x0·x1, x1²
    cp = np.empty((3, 3, 3))
    cp[..., 0] = x[:, None]
    cp[..., 1] = x[None, :]
    cp[..., 2] = a * (sq[:, None] - sq[None, :])
    k = np.array([-h, -h, -h, h, h, h])
    return NurbsSurface(2, 2, k, k.copy(), cp, np.ones((3, 3)))
