"""Normals, principal curvatures and local frames against analytic oracles."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sculptcam.geometry import analytic
from sculptcam.geometry.frames import align_frames, local_geometry, normal_sign, shape_operator
from sculptcam.geometry.surface import NurbsSurface


def random_params(s, rng, n=500, margin=0.0):
    (u0, u1), (v0, v1) = s.domain
    du, dv = margin * (u1 - u0), margin * (v1 - v0)
    return rng.uniform(u0 + du, u1 - du, n), rng.uniform(v0 + dv, v1 - dv, n)


def assert_frames_ok(g):
    F = g.frames
    eye = np.einsum("...ij,...kj->...ik", F, F)
    assert np.allclose(eye, np.eye(3), atol=1e-12)
    assert np.allclose(np.linalg.det(F), 1.0, atol=1e-12)
    assert np.allclose(F[..., 2, :], g.normals, atol=0)
    assert np.all(g.k_max >= g.k_min)
    for a in (g.points, g.normals, g.k_max, g.k_min, g.frames):
        assert np.all(np.isfinite(a))


def test_cylinder_trough_is_concave_toward_the_tool():
    rho = 12.5
    s = analytic.cylinder(rho, 40.0, 150.0)
    sign = normal_sign(s, "auto")
    assert sign == 1.0
    g = local_geometry(s, *random_params(s, np.random.default_rng(1)), sign)
    assert np.allclose(g.k_max, 1 / rho, atol=1e-9, rtol=0)
    assert np.allclose(g.k_min, 0.0, atol=1e-9)
    # normal points at the axis (y = 0, z = ρ), X_L runs around the arc (⟂ X)
    to_axis = np.stack([0 * g.points[:, 0], -g.points[:, 1], rho - g.points[:, 2]], -1) / rho
    assert np.allclose(g.normals, to_axis, atol=1e-12)
    assert np.allclose(g.frames[:, 0, 0], 0.0, atol=1e-9)
    assert np.all(g.frames[:, 0, 1] > 0)  # sign rule: x ≈ 0, so +y
    assert np.allclose(np.abs(g.frames[:, 1, 0]), 1.0, atol=1e-9)  # Y_L along the axis
    assert_frames_ok(g)
    flipped = local_geometry(s, 20.0, 1.0, -1.0)
    assert np.isclose(flipped.k_min, -1 / rho) and np.isclose(flipped.k_max, 0.0, atol=1e-12)
    assert np.allclose(flipped.normals, [0, 0, -1], atol=1e-12)


def test_sphere_cap_outside_is_convex_and_umbilic():
    rho = 20.0
    s = analytic.sphere_cap(rho, 80.0)
    sign = normal_sign(s, "auto")
    assert sign == 1.0
    g = local_geometry(s, *random_params(s, np.random.default_rng(2), margin=1e-3), sign)
    assert not g.degenerate.any()
    assert np.allclose(g.k_max, -1 / rho, atol=1e-9, rtol=0)
    assert np.allclose(g.k_min, -1 / rho, atol=1e-9, rtol=0)
    assert np.allclose(g.normals, g.points / rho, atol=1e-12)
    # umbilic: X_L is the projection of part +X
    px = np.array([1.0, 0, 0]) - g.normals[:, :1] * g.normals
    assert np.allclose(g.frames[:, 0], px / np.linalg.norm(px, axis=1, keepdims=True), atol=1e-9)
    assert_frames_ok(g)


def test_sphere_pole_is_degenerate_with_a_finite_fallback(pole):
    rho = 20.0
    s, u, v = pole  # sphere_cap(ρ, 60°) at u = 0, v = 0, 0.5, …, 4
    g = local_geometry(s, u, v)
    assert g.degenerate.all()
    assert np.allclose(g.points, [0, 0, rho], atol=1e-12)
    assert np.allclose(g.normals, [0, 0, 1], atol=1e-12)
    assert np.allclose(g.k_max, -1 / rho, rtol=1e-8)
    assert np.allclose(g.k_min, -1 / rho, rtol=1e-8)
    assert np.allclose(g.frames[:, 0], [1, 0, 0], atol=1e-9)  # umbilic rule, same at every v
    assert_frames_ok(g)
    near = local_geometry(s, 1e-3, v)
    assert not near.degenerate.any()


def test_spheroid_pole_curvature_from_the_fallback():
    # an oblate spheroid x²/a² + y²/a² + z²/c² = 1 (exact: affine image of the sphere cap);
    # at its pole both curvatures are −c/a² with the outward normal
    a, c = 30.0, 12.0
    unit = analytic.sphere_cap(1.0, 60.0)
    s = NurbsSurface(2, 2, unit.knots_u, unit.knots_v, unit.control_points * [a, a, c],
                     unit.weights)  # fmt: skip
    v = np.linspace(0.0, 4.0, 9)
    g = local_geometry(s, np.zeros_like(v), v, normal_sign(s, "auto"))
    assert g.degenerate.all()
    assert np.allclose(g.k_max, -c / a**2, rtol=1e-8, atol=0)
    assert np.allclose(g.k_min, -c / a**2, rtol=1e-8, atol=0)
    assert np.allclose(g.normals, [0, 0, 1], atol=1e-12)
    assert_frames_ok(g)


def torus_oracle(points, R, r):
    rad = np.hypot(points[:, 0], points[:, 1])
    psi = np.arctan2(points[:, 2], rad - R)
    k_tube = -1 / r * np.ones_like(psi)
    k_ring = -np.cos(psi) / (R + r * np.cos(psi))
    return np.maximum(k_tube, k_ring), np.minimum(k_tube, k_ring), psi


def test_torus_curvatures_and_signs():
    R, r = 30.0, 8.0
    s = analytic.torus_patch(R, r, 120.0, 300.0)
    sign = normal_sign(s, "auto")
    assert sign == 1.0
    g = local_geometry(s, *random_params(s, np.random.default_rng(3), n=800), sign)
    kmax, kmin, psi = torus_oracle(g.points, R, r)
    assert np.allclose(g.k_max, kmax, atol=1e-9, rtol=0)
    assert np.allclose(g.k_min, kmin, atol=1e-9, rtol=0)
    inner = np.cos(psi) < -0.2
    assert inner.any() and np.all(g.k_max[inner] > 0)  # inner side is a saddle
    outer = np.cos(psi) > 0.2
    assert outer.any() and np.all(g.k_max[outer] < 0)  # outer side is convex
    # outward tube normal
    rad = np.hypot(g.points[:, 0], g.points[:, 1])
    c = np.stack([R * g.points[:, 0] / rad, R * g.points[:, 1] / rad, 0 * rad], -1)
    assert np.allclose(g.normals, (g.points - c) / r, atol=1e-12)
    assert_frames_ok(g)


def test_torus_frames_do_not_flip_between_neighbours(torus_patch):
    # rotate the patch to φ ∈ [5°, 95°]: X_L = ±e_φ never ⟂ +X there, so no switch
    s = torus_patch
    c, si = np.cos(np.radians(50)), np.sin(np.radians(50))
    rot = np.array([[c, -si, 0], [si, c, 0], [0, 0, 1]])
    s = NurbsSurface(2, 2, s.knots_u, s.knots_v, s.control_points @ rot.T, s.weights)
    t = np.linspace(0, 1, 60)
    u, v = s.from_normalized(*np.meshgrid(t, t, indexing="ij"))
    g = local_geometry(s, u, v, 1.0)
    X = g.frames[..., 0, :]
    assert np.einsum("ijk,ijk->ij", X[1:], X[:-1]).min() > 0.99
    assert np.einsum("ijk,ijk->ij", X[:, 1:], X[:, :-1]).min() > 0.99
    assert np.all(X[..., 0] > 0)  # the documented sign rule


def test_sign_rule_switch_and_align_frames(torus_patch):
    # centred patch, φ ∈ [−45°, 45°]: X_L = e_φ is ⟂ +X at φ = 0, where the rule switches
    s = torus_patch
    u = np.linspace(0.0, 1.0, 41)  # φ increases with u; u = 0.5 is φ = 0
    g = local_geometry(s, u, np.full_like(u, 0.5), 1.0)
    X = g.frames[:, 0]
    dots = np.einsum("ij,ij->i", X[1:], X[:-1])
    assert np.sum(dots < 0) == 1  # exactly one switch, at the crossing of φ = 0
    assert np.all(X[:, 0] >= -1e-9)
    aligned = g.frames.copy()
    for i in range(1, len(u)):
        aligned[i] = align_frames(aligned[i], aligned[i - 1, 0])
    Xa = aligned[:, 0]
    assert np.einsum("ij,ij->i", Xa[1:], Xa[:-1]).min() > 0.99
    assert np.allclose(np.linalg.det(aligned), 1.0) and np.allclose(aligned[:, 2], g.normals)


def test_saddle_against_monge_patch_oracle():
    a = 0.015
    s = analytic.saddle(a, 40.0)
    assert normal_sign(s, "auto") == 1.0
    u, v = random_params(s, np.random.default_rng(4), n=300)
    g = local_geometry(s, u, v)
    # z = f(x, y) = a (x² − y²); independent closed form from first/second forms
    fx, fy, fxx, fyy = 2 * a * u, -2 * a * v, 2 * a, -2 * a
    W = np.sqrt(1 + fx**2 + fy**2)
    I = np.stack([np.stack([1 + fx**2, fx * fy], -1), np.stack([fx * fy, 1 + fy**2], -1)], -2)
    II = np.zeros_like(I)
    II[:, 0, 0], II[:, 1, 1] = fxx / W, fyy / W
    k, vecs = np.linalg.eig(np.linalg.solve(I, II))
    k = np.real(k)
    assert np.allclose(g.k_max, k.max(axis=1), atol=1e-12, rtol=1e-9)
    assert np.allclose(g.k_min, k.min(axis=1), atol=1e-12, rtol=1e-9)
    assert np.all(g.k_max > 0) and np.all(g.k_min < 0)
    # principal direction of k_max: (dx, dy) eigenvector lifted to 3D
    j = np.argmax(k, axis=1)
    dxy = np.real(vecs[np.arange(len(j)), :, j])
    d3 = np.stack([dxy[:, 0], dxy[:, 1], fx * dxy[:, 0] + fy * dxy[:, 1]], -1)
    d3 /= np.linalg.norm(d3, axis=1, keepdims=True)
    assert np.allclose(np.abs(np.einsum("ij,ij->i", d3, g.frames[:, 0])), 1.0, atol=1e-9)
    centre = local_geometry(s, 0.0, 0.0)
    assert np.isclose(centre.k_max, 2 * a) and np.isclose(centre.k_min, -2 * a)
    assert np.allclose(centre.frames, np.eye(3), atol=1e-12)
    assert_frames_ok(g)


def test_plane_frames_are_continuous_umbilic():
    s = analytic.plane(30.0, 20.0)
    t = np.linspace(0, 1, 25)
    g = local_geometry(s, *s.from_normalized(*np.meshgrid(t, t, indexing="ij")))
    assert np.all(g.k_max == 0) and np.all(g.k_min == 0)
    assert np.allclose(g.frames, np.eye(3), atol=0)
    # a tilted plane: X_L is part +X projected, the same at every point
    rot = np.array([[1, 0, 0], [0, np.cos(0.4), -np.sin(0.4)], [0, np.sin(0.4), np.cos(0.4)]])
    rot = rot @ np.array([[np.cos(0.7), -np.sin(0.7), 0], [np.sin(0.7), np.cos(0.7), 0], [0, 0, 1]])
    tilted = NurbsSurface(1, 1, s.knots_u, s.knots_v, s.control_points @ rot.T, s.weights)
    gt = local_geometry(tilted, *s.from_normalized(*np.meshgrid(t, t, indexing="ij")))
    n = rot[:, 2]
    px = np.array([1.0, 0, 0]) - n[0] * n
    assert np.allclose(gt.frames[..., 0, :], px / np.linalg.norm(px), atol=1e-12)
    assert np.ptp(gt.frames.reshape(-1, 9), axis=0).max() < 1e-12
    # a plane containing +X's normal: falls back to +Y
    wall = NurbsSurface(1, 1, s.knots_u, s.knots_v, s.control_points[..., [2, 0, 1]], s.weights)
    gw = local_geometry(wall, 1.0, 1.0)
    assert np.allclose(np.abs(gw.normals), [1, 0, 0]) and np.allclose(gw.frames[0], [0, 1, 0])
    assert normal_sign(wall, "auto") == 1.0  # a vertical wall keeps Su × Sv
    c, si = np.cos(1.1), np.sin(1.1)
    spun = wall.control_points @ np.array([[c, -si, 0], [si, c, 0], [0, 0, 1]]).T
    spun_wall = NurbsSurface(1, 1, s.knots_u, s.knots_v, spun + 1e-3, s.weights)
    assert normal_sign(spun_wall, "auto") == 1.0


def test_normal_sign_policies():
    s = analytic.saddle(0.01, 20.0)
    reversed_u = NurbsSurface(2, 2, s.knots_u, s.knots_v, s.control_points[::-1], s.weights)
    assert normal_sign(reversed_u, "auto") == -1.0
    assert normal_sign(reversed_u, "keep") == 1.0 and normal_sign(s, "flip") == -1.0
    g = local_geometry(reversed_u, 0.0, 0.0, normal_sign(reversed_u, "auto"))
    assert np.allclose(g.normals, [0, 0, 1])
    with pytest.raises(ValueError, match="normal policy"):
        normal_sign(s, "up")
    with pytest.raises(ValueError, match="sign"):
        local_geometry(s, 0.0, 0.0, 2.0)


def test_shape_operator_matches_naive_normal_curvature():
    rng = np.random.default_rng(6)
    ku = np.r_[[-3.0] * 4, np.sort(rng.uniform(-3, 5.5, 3)), [5.5] * 4]
    kv = np.r_[[10.0] * 3, 11.0, 11.0, [12.5] * 3]  # interior multiplicity 2
    s = NurbsSurface(3, 2, ku, kv, rng.uniform(-50, 50, (7, 5, 3)), rng.uniform(0.3, 3, (7, 5)))
    u, v = random_params(s, rng, n=200)
    d = s.derivatives(u, v)
    n = np.cross(d.Su, d.Sv)
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    E1, E2, K = shape_operator(d, n)
    assert np.allclose(K, np.swapaxes(K, -1, -2), atol=0)
    assert np.allclose(np.einsum("ij,ij->i", E1, E2), 0, atol=1e-14)
    # naive twin: κ(w) = II(w,w)/I(w,w) for random parameter directions (a, b)
    ab = rng.normal(size=(200, 2))
    w = ab[:, :1] * d.Su + ab[:, 1:] * d.Sv
    ii = (
        ab[:, 0] ** 2 * np.einsum("ij,ij->i", d.Suu, n)
        + 2 * ab[:, 0] * ab[:, 1] * np.einsum("ij,ij->i", d.Suv, n)
        + ab[:, 1] ** 2 * np.einsum("ij,ij->i", d.Svv, n)
    )
    kappa = ii / np.einsum("ij,ij->i", w, w)
    x = np.stack([np.einsum("ij,ij->i", w, E1), np.einsum("ij,ij->i", w, E2)], -1)
    x /= np.linalg.norm(x, axis=1, keepdims=True)
    assert np.allclose(np.einsum("ni,nij,nj->n", x, K, x), kappa, rtol=1e-9, atol=1e-12)
    g = local_geometry(s, u, v)
    assert np.all(kappa <= g.k_max + 1e-12) and np.all(kappa >= g.k_min - 1e-12)
    assert_frames_ok(g)


def _random_rational(seed):
    rng = np.random.default_rng(seed)
    ku = np.r_[[0.0] * 4, np.sort(rng.uniform(0, 7, 2)), [7.0] * 4]
    kv = np.r_[[-2.0] * 3, -1.0, [1.0] * 3]
    x, y = np.meshgrid(np.linspace(0, 50, 6), np.linspace(0, 40, 4), indexing="ij")
    cp = np.stack([x, y, rng.uniform(-8, 8, (6, 4))], -1) + rng.uniform(-3, 3, (6, 4, 3))
    return NurbsSurface(3, 2, ku, kv, cp, rng.uniform(0.5, 2.0, (6, 4))), rng


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_property_frames_and_reparametrisation_invariance(seed):
    s, rng = _random_rational(seed)
    u, v = random_params(s, rng, n=50)
    g = local_geometry(s, u, v)
    assert_frames_ok(g)
    # reversing u (flip Su × Sv) with sign −1 describes the same oriented surface
    (u0, u1), _ = s.domain
    rev = NurbsSurface(3, 2, (u0 + u1) - s.knots_u[::-1], s.knots_v, s.control_points[::-1],
                       s.weights[::-1])  # fmt: skip
    gr = local_geometry(rev, (u0 + u1) - u, v, -1.0)
    ok = ~g.degenerate & (g.k_max - g.k_min > 1e-6)
    scale = 1e-9 * max(1.0, np.abs(np.r_[g.k_max, g.k_min]).max())
    assert np.allclose(gr.points, g.points, atol=1e-9)
    assert np.allclose(gr.normals, g.normals, atol=1e-9)
    assert np.allclose(gr.k_max, g.k_max, atol=scale) and np.allclose(gr.k_min, g.k_min, atol=scale)
    assert np.allclose(gr.frames[ok], g.frames[ok], atol=1e-6)
    # a rigid motion of the part moves points/normals and keeps curvatures
    c, si = np.cos(0.9), np.sin(0.9)
    R = np.array([[c, 0, si], [0, 1, 0], [-si, 0, c]])
    moved = NurbsSurface(3, 2, s.knots_u, s.knots_v, s.control_points @ R.T + [1, 2, 3], s.weights)
    gm = local_geometry(moved, u, v)
    assert np.allclose(gm.normals, g.normals @ R.T, atol=1e-9)
    assert np.allclose(gm.k_max, g.k_max, atol=scale) and np.allclose(gm.k_min, g.k_min, atol=scale)
