"""Point inversion and plane sections: analytic oracles and a brute-force twin."""

from __future__ import annotations

import numpy as np
import pytest

from sculptcam.geometry import analytic
from sculptcam.geometry.frames import local_geometry
from sculptcam.geometry.inversion import closest_point, intersect_plane, point_on_plane_curve
from sculptcam.geometry.surface import NurbsSurface


def wavy_surface(rng):
    """Gentle bicubic with non-uniform knots on a non-[0, 1] domain."""
    nu, nv = 7, 6
    x, y = np.meshgrid(np.linspace(0, 60, nu), np.linspace(0, 40, nv), indexing="ij")
    z = rng.uniform(-3, 3, (nu, nv))
    ku = np.r_[[2.0] * 4, 2.7, 3.9, 4.1, [5.0] * 4]
    kv = np.r_[[-1.0] * 4, 0.2, 0.2, [1.0] * 4]
    return NurbsSurface(3, 3, ku, kv, np.stack([x, y, z], -1), rng.uniform(0.8, 1.25, (nu, nv)))


def bump():
    """Bicubic dome, highest in the middle (for a closed horizontal section)."""
    t = np.linspace(-1, 1, 6)
    x, y = np.meshgrid(20 * t, 20 * t, indexing="ij")
    z = 8 * np.exp(-(x**2 + y**2) / 200)
    k = np.r_[[0.0] * 4, 1.0, 2.0, [3.0] * 4]
    return NurbsSurface(3, 3, k, k, np.stack([x, y, z], -1), np.ones((6, 6)))


def brute_force_distance(surface, points, n=400):
    t = np.linspace(0, 1, n)
    U, V = surface.from_normalized(*np.meshgrid(t, t, indexing="ij"))
    S = surface.evaluate(U, V).reshape(-1, 3)
    return np.array([np.linalg.norm(S - p, axis=1).min() for p in points])


def test_closest_point_recovers_parameters_of_offset_points():
    rng = np.random.default_rng(10)
    s = wavy_surface(rng)
    (u0, u1), (v0, v1) = s.domain
    u = rng.uniform(u0 + 0.05, u1 - 0.05, 300)
    v = rng.uniform(v0 + 0.05, v1 - 0.05, 300)
    g = local_geometry(s, u, v)
    offset = rng.uniform(-0.5, 0.5, 300)  # well inside every radius of curvature
    assert np.all(np.abs(offset) * np.abs(np.r_[g.k_max, g.k_min]).max() < 0.5)
    P = g.points + offset[:, None] * g.normals
    uv, foot, dist = closest_point(s, P)
    assert np.allclose(uv, np.c_[u, v], atol=1e-9, rtol=0)
    assert np.allclose(foot, s.evaluate(uv[:, 0], uv[:, 1]), atol=0)
    assert np.allclose(dist, np.abs(offset), atol=1e-9)
    d = s.derivatives(uv[:, 0], uv[:, 1])
    r = P - foot
    for T in (d.Su, d.Sv):
        cos = np.einsum("ij,ij->i", r, T) / np.linalg.norm(T, axis=1)
        assert np.all(np.abs(cos) <= 1e-9 * np.maximum(1, dist))


def test_closest_point_is_never_worse_than_brute_force():
    rng = np.random.default_rng(11)
    s = wavy_surface(rng)
    P = rng.uniform([-10, -10, -15], [70, 50, 15], (60, 3))  # many beyond the edges
    uv, foot, dist = closest_point(s, P)
    ref = brute_force_distance(s, P)
    assert np.all(dist <= ref + 1e-9)
    assert np.all(ref - dist < 0.2)  # the dense grid is close, so both found the same basin
    (u0, u1), (v0, v1) = s.domain
    on_u = np.isclose(uv[:, 0], u0, atol=0) | np.isclose(uv[:, 0], u1, atol=0)
    on_v = np.isclose(uv[:, 1], v0, atol=0) | np.isclose(uv[:, 1], v1, atol=0)
    assert on_u.any() and on_v.any()  # boundary feet really occur
    d = s.derivatives(uv[:, 0], uv[:, 1])
    r = P - foot
    # free parameter directions: residual ⟂ tangent; on an edge: ⟂ the edge's tangent only
    cu = np.einsum("ij,ij->i", r, d.Su) / np.linalg.norm(d.Su, axis=1)
    cv = np.einsum("ij,ij->i", r, d.Sv) / np.linalg.norm(d.Sv, axis=1)
    assert np.all(np.abs(cu[~on_u]) < 1e-8) and np.all(np.abs(cv[~on_v]) < 1e-8)


def test_closest_point_on_plane_clamps_exactly_and_accepts_start(plane):
    s = plane  # z = 0 over [−10, 10] × [−5, 5], (u, v) = (x + 10, y + 5)
    P = np.array([[3.0, 2.0, 5.0], [15.0, 2.0, -1.0], [-30.0, -8.0, 0.5]])
    uv, foot, dist = closest_point(s, P)
    assert np.allclose(foot, [[3, 2, 0], [10, 2, 0], [-10, -5, 0]], atol=1e-12)
    assert np.allclose(uv, [[13, 7], [20, 7], [0, 0]], atol=1e-12)
    assert np.allclose(dist, np.linalg.norm(P - foot, axis=1))
    uv2, _, _ = closest_point(s, P[0], start_uv=[1.0, 1.0])
    assert uv2.shape == (1, 2) and np.allclose(uv2[0], [13, 7], atol=1e-12)


def test_closest_point_on_sphere_cap(sphere_cap):
    rng = np.random.default_rng(12)
    s = sphere_cap  # radius 20 about the origin, within 60° of +Z
    d = rng.normal(size=(100, 3))
    d[:, 2] = np.abs(d[:, 2]) + 2.5  # directions within the cap
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    assert np.all(d[:, 2] > np.cos(np.radians(60)))
    radius = rng.uniform(15, 30, 100)
    P = d * radius[:, None]
    _, foot, dist = closest_point(s, P)
    assert np.allclose(foot, 20.0 * d, atol=1e-9)
    assert np.allclose(dist, np.abs(radius - 20.0), atol=1e-9)


def test_cylinder_cut_perpendicular_to_axis_is_a_circle_arc_ending_on_the_boundary():
    rho = 10.0
    s = analytic.cylinder(rho, 50.0, 120.0)
    (u0, u1), (v0, v1) = s.domain
    for x, start_v, direction, end_v in ((-5.0, 1.0, [0, 1, 0], v1), (7.3, 0.3, [0, -1, 0], v0)):
        uv = intersect_plane(s, [x + 25.0, start_v], [x, 0, 0], [2, 0, 0], direction, 0.5)
        P = s.evaluate(uv[:, 0], uv[:, 1])
        assert np.allclose(np.hypot(P[:, 1], P[:, 2] - rho), rho, atol=1e-9, rtol=0)
        assert np.allclose(P[:, 0], x, atol=1e-9)
        assert uv[-1, 1] == end_v  # exactly on the boundary
        chords = np.linalg.norm(np.diff(P, axis=0), axis=1)
        assert np.allclose(chords[:-1], 0.5, atol=1e-9) and 0 < chords[-1] <= 0.5 + 1e-12
        assert np.all(np.sign(np.diff(P[:, 1])) == np.sign(direction[1]))
        # arc angle from start to the edge: chord sum ≈ ρ·Δφ
        phi = np.arctan2(P[:, 1], rho - P[:, 2])
        assert np.isclose(abs(phi[-1]), np.radians(60), atol=1e-12)


def test_intersect_plane_max_length_and_point_on_curve():
    rho = 10.0
    s = analytic.cylinder(rho, 50.0, 120.0)
    start = np.array([20.0, 1.0])  # x = −5, φ = 0 (lowest line)
    uv = intersect_plane(s, start, [-5, 0, 0], [1, 0, 0], [0, 1, 0], 0.5, max_length=3.2)
    P = s.evaluate(uv[:, 0], uv[:, 1])
    assert len(uv) == 8 and np.isclose(np.linalg.norm(np.diff(P, axis=0), axis=1).sum(), 3.2)
    q = point_on_plane_curve(s, start, [-5, 0, 0], [1, 0, 0], [0, 1, 0], 3.0)
    Q = s.evaluate(*q)
    assert np.isclose(np.linalg.norm(Q - s.evaluate(*start)), 3.0, atol=1e-12)
    assert np.isclose(Q[0], -5) and Q[1] > 0
    # chord 3 on a circle of radius 10: angle 2 asin(0.15)
    assert np.isclose(np.arctan2(Q[1], rho - Q[2]), 2 * np.arcsin(0.15), atol=1e-12)
    # the edge is ρ·π/3 ≈ 10.47 of arc (chord 10) away: a chord of 11 is never reached
    assert point_on_plane_curve(s, start, [-5, 0, 0], [1, 0, 0], [0, 1, 0], 11.0) is None
    for substeps in (1, 4):  # chord 9.99 on radius 10: the section turns 60° within it
        q = point_on_plane_curve(s, start, [-5, 0, 0], [1, 0, 0], [0, 1, 0], 9.99,
                                 substeps=substeps)  # fmt: skip
        assert q is not None and np.isclose(np.linalg.norm(s.evaluate(*q) - P[0]), 9.99)
        assert np.isclose(np.arctan2(s.evaluate(*q)[1], rho - s.evaluate(*q)[2]),
                          2 * np.arcsin(9.99 / 20), atol=1e-12)  # fmt: skip
    with pytest.raises(ValueError, match="substeps"):
        point_on_plane_curve(s, start, [-5, 0, 0], [1, 0, 0], [0, 1, 0], 1.0, substeps=0)


def test_oblique_section_of_torus_stays_on_both():
    s = analytic.torus_patch(30.0, 8.0, 90.0, 200.0)
    (u0, u1), (v0, v1) = s.domain
    start = np.array([0.5 * (u0 + u1), 0.5 * (v0 + v1)])  # top of the tube, φ = 0
    p0 = s.evaluate(*start)
    m = np.array([0.3, 1.0, 0.2])
    uv = intersect_plane(s, start, p0, m, [1, 0, 0], 0.7)
    P = s.evaluate(uv[:, 0], uv[:, 1])
    assert np.allclose((P - p0) @ (m / np.linalg.norm(m)), 0, atol=1e-10)
    assert np.allclose(np.hypot(np.hypot(P[:, 0], P[:, 1]) - 30, P[:, 2]), 8, atol=1e-10)
    end = uv[-1]
    assert (
        np.isclose(end[0], u0, atol=0)
        or np.isclose(end[0], u1, atol=0)
        or (np.isclose(end[1], v0, atol=0) or np.isclose(end[1], v1, atol=0))
    )


def test_closed_section_loop_returns_to_start():
    s = bump()
    z = s.evaluate(1.5, 1.5)[2] - 2.0
    lo, hi = 1.5, 3.0  # bisection along v = 1.5 for a start on the plane
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if s.evaluate(mid, 1.5)[2] > z else (lo, mid)
    uv = intersect_plane(s, [lo, 1.5], [0, 0, z], [0, 0, 1], [0, 1, 0], 0.4)
    P = s.evaluate(uv[:, 0], uv[:, 1])
    assert np.allclose(P[:, 2], z, atol=1e-10)
    assert np.array_equal(uv[0], uv[-1]) and len(uv) > 20
    # the march went all the way round: it visits all four quadrants
    c = P - P.mean(axis=0)
    assert {(a > 0, b > 0) for a, b in c[:, :2]} == {(1, 1), (1, 0), (0, 1), (0, 0)}


def test_tangent_plane_and_bad_arguments_raise():
    s = analytic.plane(10.0, 10.0)
    with pytest.raises(ValueError, match="tangent"):
        intersect_plane(s, [5.0, 5.0], [0, 0, 0], [0, 0, 1], [1, 0, 0], 0.5)
    with pytest.raises(ValueError, match="step"):
        intersect_plane(s, [5.0, 5.0], [0, 0, 0], [1, 0, 0], [0, 1, 0], 0.0)
    with pytest.raises(ValueError, match="distance"):
        point_on_plane_curve(s, [5.0, 5.0], [0, 0, 0], [1, 0, 0], [0, 1, 0], -1.0)
    # starting on an edge and heading out: just the start point
    uv = intersect_plane(s, [5.0, 10.0], [0, 0, 0], [1, 0, 0], [0, 1, 0], 0.5)
    assert uv.shape == (1, 2)


def test_section_through_a_corner_ends_exactly_on_it():
    s = analytic.plane(10.0, 10.0)
    uv = intersect_plane(s, [5.0, 5.0], [0, 0, 0], [1, -1, 0], [1, 1, 0], 0.3)
    assert np.array_equal(uv[-1], [10.0, 10.0])
    P = s.evaluate(uv[:, 0], uv[:, 1])
    assert np.allclose(np.linalg.norm(np.diff(P, axis=0), axis=1)[:-1], 0.3, atol=1e-12)
    back = intersect_plane(s, [5.0, 5.0], [0, 0, 0], [1, -1, 0], [-1, -1, 0], 0.3)
    assert np.array_equal(back[-1], [0.0, 0.0])


def _bisect(f, lo, hi):
    """The root of f on [lo, hi] (f(lo) > 0 > f(hi)), to rounding."""
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if f(mid) > 0 else (lo, mid)
    return lo


def test_section_cut_by_a_gap_narrower_than_the_step_ends_on_the_boundary():
    # The bump's contour z = const is a closed loop; restricting u to just short of
    # its rightmost point opens it with a gap (0.133 mm) narrower than the step (0.4):
    # the march round the loop must end on the far side of the gap, on the boundary,
    # not jump back across the gap (outside the domain) to the start.
    s = bump()
    z = s.evaluate(1.5, 1.5)[2] - 2.0
    u_max = _bisect(lambda u: s.evaluate(u, 1.5)[2] - z, 1.5, 3.0)
    u1 = u_max - 2e-5
    r = s.restricted((0.0, u1), (0.0, 3.0))
    v_exit = _bisect(lambda v: s.evaluate(u1, v)[2] - z, 1.5, 3.0)  # the gap's v > 1.5 end
    gap = np.linalg.norm(s.evaluate(u1, v_exit) - s.evaluate(u1, 3.0 - v_exit))
    assert 0.13 < gap < 0.14
    for step in (0.4, 0.25, 0.15):  # all wider than the gap
        uv = intersect_plane(r, [u1 - 1e-5, v_exit], [0, 0, z], [0, 0, 1], [-1, 0, 0], step)
        P = r.evaluate(uv[:, 0], uv[:, 1])
        assert np.allclose(P[:, 2], z, atol=1e-10)
        assert uv[-1, 0] == u1, step  # ends exactly on the boundary ...
        assert np.isclose(uv[-1, 1], 3.0 - v_exit, atol=1e-9), step  # ... across the gap
        assert not np.array_equal(uv[-1], uv[0])
        chords = np.linalg.norm(np.diff(P, axis=0), axis=1)
        assert np.all(chords <= step + 1e-9) and np.allclose(chords[:-1], step, atol=1e-9)
        # the march went round the loop: all four quadrants, then stopped at the gap
        c = P - P.mean(axis=0)
        assert {(a > 0, b > 0) for a, b in c[:, :2]} == {(1, 1), (1, 0), (0, 1), (0, 0)}
    # the other way round: from the v < 1.5 end of the gap, heading −x, ends at the v > 1.5 end
    uv = intersect_plane(r, [u1, 3.0 - v_exit], [0, 0, z], [0, 0, 1], [-1, 0, 0], 0.4)
    assert uv[-1, 0] == u1 and np.isclose(uv[-1, 1], v_exit, atol=1e-9)


def test_hairpin_section_passing_its_start_closer_than_the_step_is_not_a_loop():
    # The end of a ridge: the section is a hairpin whose two legs are 0.29 mm apart.
    # Coming back along the other leg, the march passes its start closer than the
    # step (0.4), heading at it, yet the step lands on its own leg, not on the start:
    # the section is open and ends on the u = 0 edge (x = −30), not "closed".
    x, y = np.meshgrid(np.linspace(-30, 10, 9), np.linspace(-1.5, 1.5, 7), indexing="ij")
    z = 5 * (1 - (y / 1.5) ** 2) * np.where(x < -5, 1.0, np.exp(-(((x + 5) / 8) ** 2)))
    ku = np.r_[[0.0] * 4, 1.0, 2.0, 3.0, 4.0, 5.0, [6.0] * 4]
    kv = np.r_[[0.0] * 4, 1.0, 2.0, 3.0, [4.0] * 4]
    s = NurbsSurface(3, 3, ku, kv, np.stack([x, y, z], -1), np.ones((9, 7)))
    level = s.evaluate(1.0, 2.0)[2] - 0.05  # 0.05 below the crest
    v_start = _bisect(lambda v: s.evaluate(1.5, v)[2] - level, 2.0, 4.0)
    uv = intersect_plane(s, [1.5, v_start], [0, 0, level], [0, 0, 1], [1, 0, 0], 0.4)
    P = s.evaluate(uv[:, 0], uv[:, 1])
    assert np.allclose(P[:, 2], level, atol=1e-10)
    start = P[0]
    assert 0.28 < 2 * start[1] < 0.3  # the legs' separation
    assert uv[-1, 0] == 0.0 and np.isclose(P[-1, 1], -start[1], atol=1e-9)  # other leg, edge
    chords = np.linalg.norm(np.diff(P, axis=0), axis=1)
    assert np.all(chords <= 0.4 + 1e-9)
    assert P[:, 0].max() > -7.2  # it went round the ridge's end
