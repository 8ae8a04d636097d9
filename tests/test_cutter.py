"""Cutter model: CL formula, rotation model, signed distance, curvatures, silhouette."""

import numpy as np
import pytest

from sculptcam.amap.gouge import lg_mask
from sculptcam.geometry.cutter import (
    Cutter,
    HolderSegment,
    axis_from_posture,
    cl_point,
    contains,
    cutter_profile_sd,
    signed_distance,
    silhouette,
    torus_curvatures,
)

CUTTERS = [
    Cutter(6.0, 0.5, 35.0, (HolderSegment(10.0, 30.0),)),  # fillet-end
    Cutter(5.0, 5.0, 30.0),  # ball-end
    Cutter(4.0, 0.0, 20.0),  # flat-end
    Cutter(3.0, 1.2, 15.0, (HolderSegment(5.0, 10.0), HolderSegment(8.0, 20.0))),
]


def random_frame(rng):
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    if np.linalg.det(q) < 0:
        q[:, 0] *= -1
    return q.T  # rows X_L, Y_L, Z_L, right-handed


def test_axis_from_posture_convention():
    F = np.eye(3)
    lam, theta = np.radians(30.0), np.radians(90.0)
    v = axis_from_posture(F, lam, theta)
    np.testing.assert_allclose(v, [0.0, 0.5, np.sqrt(3) / 2], atol=1e-15)
    frames = np.stack([random_frame(np.random.default_rng(s)) for s in range(4)])
    grid = axis_from_posture(frames[:, None, None], np.radians([0, 10, 20])[None, None, :],
                             np.radians([0, 45])[None, :, None])  # fmt: skip
    assert grid.shape == (4, 2, 3, 3)
    lam0 = np.broadcast_to(frames[:, None, 2], grid[:, :, 0].shape)
    np.testing.assert_allclose(grid[:, :, 0], lam0, atol=1e-15)  # λ = 0 → normal
    np.testing.assert_allclose(np.linalg.norm(grid, axis=-1), 1.0, atol=1e-15)


def _sd_gradient(cutter, p, tip, axis, h=1e-6):
    g = np.zeros(3)
    for i in range(3):
        e = np.zeros(3)
        e[i] = h
        g[i] = (
            signed_distance(cutter, p + e, tip, axis) - signed_distance(cutter, p - e, tip, axis)
        ) / (2 * h)
    return g


@pytest.mark.parametrize("cutter", CUTTERS[:3], ids=["fillet", "ball", "flat"])
def test_cl_point_touches_at_cc_with_matching_normal(cutter):
    rng = np.random.default_rng(1)
    for _ in range(40):
        F = random_frame(rng)
        P = rng.uniform(-50, 50, 3)
        lam = rng.uniform(0.05, np.pi / 2 - 0.05)
        theta = rng.uniform(0, 2 * np.pi)
        V = axis_from_posture(F, lam, theta)
        tip = cl_point(cutter, P, F[2], V)
        assert abs(signed_distance(cutter, P, tip, V)) < 1e-9
        if cutter.corner_radius > 0:  # a flat-end contact is the sharp rim: no unique normal
            g = _sd_gradient(cutter, P, tip, V)
            np.testing.assert_allclose(g / np.linalg.norm(g), -F[2], atol=1e-6)


def test_cl_point_at_zero_tilt_is_the_flat_bottom():
    cutter = CUTTERS[0]
    P, n = np.array([1.0, 2.0, 3.0]), np.array([0.0, 0.0, 1.0])
    np.testing.assert_allclose(cl_point(cutter, P, n, n), P)
    # Tilting by a hair jumps the tip by R − r_f (the contact moves to the torus).
    V = axis_from_posture(np.eye(3), 1e-9, 0.0)
    assert abs(np.linalg.norm(cl_point(cutter, P, n, V) - P) - cutter.torus_radius) < 1e-6


def test_cl_point_lean_is_the_limit_of_a_small_tilt_toward_it():
    """Upright with ``lean``: the tip a tilt of 1e-9 toward lean would give, for
    several lean directions (not in the tangent plane: the normal part is dropped);
    1e-7 rad: closer, the formula's unit(n − (n·V)V) loses digits to round-off."""
    cutter = CUTTERS[0]
    rng = np.random.default_rng(4)
    F = np.linalg.qr(rng.normal(size=(3, 3)))[0].T  # rows X_L, Y_L, Z_L
    P, n = rng.normal(size=3), F[2]
    for theta in np.radians([0.0, 77.0, 200.0]):
        lean = np.cos(theta) * F[0] + np.sin(theta) * F[1] + 0.3 * n
        V = axis_from_posture(F, 1e-7, theta)  # the tilt moves the tip by ~R·λ
        np.testing.assert_allclose(cl_point(cutter, P, n, n, lean=lean),
                                   cl_point(cutter, P, n, V), atol=1e-6)  # fmt: skip
        # a tilted axis ignores lean
        V = axis_from_posture(F, 0.2, theta)
        np.testing.assert_allclose(cl_point(cutter, P, n, V, lean=-lean), cl_point(cutter, P, n, V))


@pytest.mark.parametrize("cutter", CUTTERS[:2], ids=["fillet", "ball"])
def test_cl_point_no_local_gouge_exactly_when_lg_test_passes(cutter):
    """Quadric surfaces through P: the cutter contains none of their points near P
    when the LG tensor test passes (with margin) and does contain some when it fails."""
    rng = np.random.default_rng(2)
    checked = {True: 0, False: 0}
    for _ in range(300):
        F = random_frame(rng)
        P = rng.uniform(-20, 20, 3)
        k1, k2 = np.sort(rng.uniform(-0.3, 0.35, 2))[::-1]
        lam = rng.uniform(0.1, 1.4)
        theta = rng.uniform(0, 2 * np.pi)
        ok = lg_mask(cutter, [k1], [k2], np.array([lam]), np.array([theta]))[0, 0, 0]
        # Margin: skip postures near the LG boundary, where third order decides.
        loose = lg_mask(cutter, [k1], [k2], np.array([lam]), np.array([theta]), 0.02)[0, 0, 0]
        tight = lg_mask(cutter, [k1], [k2], np.array([lam]), np.array([theta]), -0.02)[0, 0, 0]
        if loose != tight:
            continue
        V = axis_from_posture(F, lam, theta)
        tip = cl_point(cutter, P, F[2], V)
        ang = rng.uniform(0, 2 * np.pi, 400)
        rad = rng.uniform(0, 0.05, 400)
        x, y = rad * np.cos(ang), rad * np.sin(ang)
        z = 0.5 * (k1 * x * x + k2 * y * y)
        pts = P + x[:, None] * F[0] + y[:, None] * F[1] + z[:, None] * F[2]
        sd = signed_distance(cutter, pts, tip, V)
        if ok:
            assert sd.min() > -1e-9
        else:
            assert sd.min() < 0
        checked[bool(ok)] += 1
    assert checked[True] > 30 and checked[False] > 30


def test_tool_is_the_upright_tool_turned_about_the_tube_centre():
    """The rotation model the A-map uses: tip and axis of every posture."""
    rng = np.random.default_rng(3)
    for cutter in CUTTERS:
        R_, r = cutter.torus_radius, cutter.corner_radius
        for _ in range(20):
            F = random_frame(rng)
            P = rng.uniform(-10, 10, 3)
            lam, theta = rng.uniform(1e-3, np.pi / 2), rng.uniform(0, 2 * np.pi)
            n = F[2]
            m = np.cos(theta) * F[0] + np.sin(theta) * F[1]
            C = P + r * n
            tip_up = C - R_ * m - r * n  # = P − (R − r_f) m
            # Rotate about p = n × m through C by λ (takes n to V).
            p = np.cross(n, m)
            d = tip_up - C
            rot = (
                d * np.cos(lam)
                + np.cross(p, d) * np.sin(lam)
                + p * np.dot(p, d) * (1 - np.cos(lam))
            )
            V = axis_from_posture(F, lam, theta)
            np.testing.assert_allclose(C + rot, cl_point(cutter, P, n, V), atol=1e-12)
            turned = n * np.cos(lam) + np.cross(p, n) * np.sin(lam)
            np.testing.assert_allclose(turned, V, atol=1e-12)


def _profile_boundary(cutter, count=20000):
    """Dense points on the cutting part's meridian boundary (ρ ≥ 0)."""
    R, r, L = cutter.radius, cutter.corner_radius, cutter.length
    t = np.linspace(0, 1, count)
    bottom = np.column_stack([t * (R - r), 0 * t])
    a = np.linspace(-np.pi / 2, 0, count)
    arc = np.column_stack([R - r + r * np.cos(a), r + r * np.sin(a)])
    side = np.column_stack([np.full(count, R), r + t * (L - r)])
    top = np.column_stack([t * R, np.full(count, L)])
    return np.concatenate([bottom, arc, side, top])


@pytest.mark.parametrize("cutter", CUTTERS[:3], ids=["fillet", "ball", "flat"])
def test_profile_signed_distance_against_dense_boundary(cutter):
    rng = np.random.default_rng(4)
    rho = rng.uniform(0, 1.5 * cutter.radius, 3000)
    z = rng.uniform(-2, cutter.length + 2, 3000)
    sd = cutter_profile_sd(cutter, rho, z)
    bnd = _profile_boundary(cutter)
    from scipy.spatial import cKDTree

    dist, _ = cKDTree(bnd).query(np.column_stack([rho, z]))
    # The boundary is sampled every ≤ L/20000 mm: distances agree to that.
    np.testing.assert_allclose(np.abs(sd), dist, atol=cutter.length / 20000 + 1e-9)
    R, r = cutter.radius, cutter.corner_radius
    width = R - r + np.sqrt(np.maximum(r * r - np.clip(r - z, 0, r) ** 2, 0))
    inside = (z >= 0) & (z <= cutter.length) & (rho <= width)
    assert np.array_equal(sd < 0, inside & (np.abs(sd) > 0))


def test_signed_distance_3d_holder_and_contains():
    cutter = CUTTERS[3]
    tip, axis = np.zeros(3), np.array([0.0, 0.0, 1.0])
    # Holder segments: radius 5 from 15 to 25, radius 8 from 25 to 45.
    pts = np.array([[4.9, 0, 20], [5.1, 0, 20], [7.9, 0, 30], [0, 0, 44.0], [0, 0, 46.0]])
    sd = signed_distance(cutter, pts, tip, axis)
    np.testing.assert_allclose(sd, [-0.1, 0.1, -0.1, -1.0, 1.0], atol=1e-12)
    assert contains(cutter, pts, tip, axis, tol=0.05).tolist() == [True, False, True, True, False]
    assert not contains(cutter, pts[:1], tip, axis, holder=False)[0]
    # Broadcasting over points × poses.
    axes = np.array([[0, 0, 1.0], [1.0, 0, 0]])
    out = signed_distance(cutter, pts[:, None], tip, axes[None])
    assert out.shape == (5, 2)


def test_torus_curvatures_match_the_torus_surface():
    """Fit the normal section of the actual torus at the contact along m and p."""
    cutter = Cutter(6.0, 0.5, 35.0)
    F = np.eye(3)
    for lam in np.radians([5.0, 30.0, 60.0, 89.0]):
        k_m, k_p = torus_curvatures(cutter, lam)
        V = axis_from_posture(F, lam, 0.0)
        tip = cl_point(cutter, np.zeros(3), F[2], V)
        for direction, expect in ((F[0], k_m), (F[1], k_p)):
            # Height of the cutter's lower surface above the tangent plane at offset s.
            s = 1e-3
            lo, hi = 0.0, 1.0
            target = s * direction
            for _ in range(80):
                mid = 0.5 * (lo + hi)
                if signed_distance(cutter, target + mid * F[2], tip, V) < 0:
                    hi = mid
                else:
                    lo = mid
            assert abs(2 * lo / s**2 - expect) < 2e-3 * max(1.0, expect)


@pytest.mark.parametrize("cutter", CUTTERS[:3], ids=["fillet", "ball", "flat"])
def test_silhouette_is_the_projection_of_the_solid(cutter):
    rng = np.random.default_rng(5)
    from scipy.spatial import ConvexHull

    for _ in range(6):
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        view = rng.normal(size=3)
        view /= np.linalg.norm(view)
        up = rng.normal(size=3)
        n = 256
        out = silhouette(cutter, axis, view, up, n)
        assert out.shape == (n, 2)
        # Frame: y along up ⟂ view, x = y × view.
        y_axis = up - np.dot(up, view) * view
        y_axis /= np.linalg.norm(y_axis)
        x_axis = np.cross(y_axis, view)
        # Dense points of the solid's boundary, projected.
        bnd = _profile_boundary(cutter, 150)
        phi = np.linspace(0, 2 * np.pi, 300, endpoint=False)
        e1 = np.cross(axis, [1.0, 0, 0] if abs(axis[0]) < 0.9 else [0, 1.0, 0])
        e1 /= np.linalg.norm(e1)
        e2 = np.cross(axis, e1)
        rho, z = bnd[:, 0][:, None], bnd[:, 1][:, None]
        pts = (
            rho[..., None] * (np.cos(phi)[None, :, None] * e1 + np.sin(phi)[None, :, None] * e2)
            + z[..., None] * axis
        ).reshape(-1, 3)
        proj = np.column_stack([pts @ x_axis, pts @ y_axis])
        # Vertex k is the support point in direction 2πk/n: no solid point projects
        # beyond its support line (the outline lies between the polygon and them).
        ang = 2 * np.pi * np.arange(n) / n
        e = np.column_stack([np.cos(ang), np.sin(ang)])
        support = np.sum(out * e, axis=1)
        hull = ConvexHull(proj)
        assert (proj[hull.vertices] @ e.T - support).max() < 1e-9
        # Every vertex lies on the hull of the projected solid.
        eq = hull.equations  # a·x + b·y + c ≤ 0 inside
        dist = (out @ eq[:, :2].T + eq[:, 2]).max(axis=1)
        assert np.abs(dist).max() < 0.02  # the boundary is sampled every ≤ 0.25 mm
        # Counter-clockwise.
        area = 0.5 * np.sum(out[:, 0] * np.roll(out[:, 1], -1) - np.roll(out[:, 0], -1) * out[:, 1])
        assert area > 0


def test_with_spindle_continues_the_top_segment():
    from sculptcam.geometry.cutter import Cutter, HolderSegment

    c = Cutter(6.0, 0.5, 35.0, (HolderSegment(10.0, 30.0), HolderSegment(8.0, 5.0)))
    s = c.with_spindle(200.0)
    assert s.holder[:2] == c.holder and s.holder[2] == HolderSegment(8.0, 200.0)
    assert s.total_length == pytest.approx(270.0)
    bare = Cutter(3.0, 3.0, 20.0).with_spindle(50.0)
    assert bare.holder == (HolderSegment(3.0, 50.0),)
    with pytest.raises(ValueError):
        c.with_spindle(0.0)


# ---------------------------------------------------------------------------
# The compiled profile (`geometry._profile`) against its numpy twins


def _compiled_profile(rho, z, cut, holders):
    """Every scalar profile function of `_profile` at each (ρ, z): (6, n) float."""
    from numba import njit

    from sculptcam.geometry import _profile as P

    @njit
    def run(rho, z, cut, holders):
        out = np.empty((6, rho.size))
        for i in range(rho.size):
            out[0, i] = P.cutter_sd(rho[i], z[i], cut)
            out[1, i] = P.tool_sd(rho[i], z[i], cut, holders)
            out[2, i] = P.outside_distance(rho[i], z[i], cut)
            out[3, i] = P.width_at(z[i], cut)
            out[4, i] = P.height_at(rho[i], cut)
            out[5, i] = P.inside_cutter(rho[i], z[i], cut)
        return out

    return run(rho, z, cut, holders)


@pytest.mark.parametrize("cutter", CUTTERS, ids=["fillet", "ball", "flat", "two-holders"])
def test_compiled_profile_is_the_numpy_profile_to_the_bit(cutter):
    from sculptcam.geometry.cutter import (
        height_at,
        holder_rows,
        holder_spans,
        inside_cutter,
        outside_distance,
        tool_profile_sd,
        width_at,
    )

    rng = np.random.default_rng(31)
    top = cutter.total_length + 5.0
    rho = rng.uniform(0, 1.5 * max([cutter.radius] + [h.radius for h in cutter.holder]), 20000)
    z = rng.uniform(-3.0, top, 20000)
    # and exactly on the section's corners and seams
    R, r, L = cutter.radius, cutter.corner_radius, cutter.length
    rho[:6] = [0.0, R - r, R, R, R - r, R]
    z[:6] = [0.0, 0.0, r, L, r, 0.0]
    got = _compiled_profile(rho, z, cutter.record(), holder_rows(holder_spans(cutter)))
    want = [
        cutter_profile_sd(cutter, rho, z),
        tool_profile_sd(cutter, rho, z),
        outside_distance(cutter, rho, z),
        width_at(cutter, z),
        height_at(cutter, rho),
        inside_cutter(cutter, rho, z),
    ]
    for row, ref in zip(got, want, strict=True):
        np.testing.assert_array_equal(row, ref)


@pytest.mark.parametrize("cutter", CUTTERS[:3], ids=["fillet", "ball", "flat"])
def test_height_and_width_trace_the_profile_boundary(cutter):
    from sculptcam.geometry.cutter import height_at, outside_distance, width_at

    R, r, L = cutter.radius, cutter.corner_radius, cutter.length
    rho = np.linspace(0.0, R, 401)
    h = height_at(cutter, rho)
    # on the boundary: the signed distance vanishes, the outside distance too
    np.testing.assert_allclose(cutter_profile_sd(cutter, rho, h), 0.0, atol=1e-9)
    np.testing.assert_allclose(outside_distance(cutter, rho, h), 0.0, atol=1e-12)
    assert np.isinf(height_at(cutter, R + 1e-9))
    z = np.linspace(0.0, L, 401)
    w = width_at(cutter, z)
    np.testing.assert_allclose(cutter_profile_sd(cutter, w, z), 0.0, atol=1e-9)
    # the width at the height at a radius is that radius (where the corner is strictly rising)
    band = (rho > R - r + 1e-3) & (rho < R - 1e-3)
    np.testing.assert_allclose(width_at(cutter, h[band]), rho[band], atol=1e-9)


@pytest.mark.parametrize("cutter", CUTTERS[:3], ids=["fillet", "ball", "flat"])
def test_compiled_line_interval_and_support_match_the_numpy_twins(cutter):
    from numba import njit

    from sculptcam.geometry import _profile as P
    from sculptcam.geometry.cutter import line_interval, support_points

    @njit
    def lines(tips, axes, o, d, cut):
        out = np.empty((2, o.shape[0]))
        for i in range(o.shape[0]):
            out[0, i], out[1, i] = P.line_interval(tips[i], axes[i], o[i], d[i], cut)
        return out

    @njit
    def supports(tips, axes, w, cut):
        out = np.empty_like(w)
        for i in range(w.shape[0]):
            out[i, 0], out[i, 1], out[i, 2] = P.support(w[i, 0], w[i, 1], w[i, 2], tips[i],
                                                        axes[i], cut)  # fmt: skip
        return out

    rng = np.random.default_rng(32)
    n = 4000
    tips = rng.uniform(-3, 3, (n, 3))
    axes = rng.normal(size=(n, 3))
    axes /= np.linalg.norm(axes, axis=1)[:, None]
    o = rng.uniform(-10, 10, (n, 3)) + tips
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1)[:, None]
    got = lines(tips, axes, o, d, cutter.record())
    want = line_interval(cutter, tips, axes, o, d)
    np.testing.assert_array_equal(np.isnan(got[0]), np.isnan(want[0]))
    assert (~np.isnan(want[0])).sum() > n // 10
    np.testing.assert_allclose(got, np.asarray(want), rtol=0, atol=1e-9, equal_nan=True)
    w = d
    w[:5] = axes[:5]  # straight along the axis: the support is the bottom's centre or the top
    got = supports(tips, axes, w, cutter.record())
    np.testing.assert_array_equal(got, support_points(cutter, tips, axes, w[:, None, :])[:, 0])
    # the support point lies on the cutter and no solid point reaches farther along w
    rel_h = np.einsum("ij,ij->i", got - tips, axes)
    rel_r = np.linalg.norm(got - tips - rel_h[:, None] * axes, axis=1)
    np.testing.assert_allclose(cutter_profile_sd(cutter, rel_r, rel_h), 0.0, atol=1e-9)
    bnd = _profile_boundary(cutter, 200)
    for i in range(20):
        e1 = np.cross(axes[i], [1.0, 0, 0] if abs(axes[i, 0]) < 0.9 else [0, 1.0, 0])
        e1 /= np.linalg.norm(e1)
        e2 = np.cross(axes[i], e1)
        phi = np.linspace(0, 2 * np.pi, 180, endpoint=False)
        ring = np.cos(phi)[:, None] * e1 + np.sin(phi)[:, None] * e2
        pts = bnd[:, :1, None] * ring[None] + bnd[:, 1:, None] * axes[i]
        assert (pts.reshape(-1, 3) @ w[i]).max() <= (got[i] - tips[i]) @ w[i] + 1e-9
