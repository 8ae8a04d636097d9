"""Point-vector cut simulation: exact line/cutter intervals and analytic scallops."""

import numpy as np
import pytest
from helpers import random_unit
from scipy.optimize import brentq

from sculptcam.cutsim import _kernels
from sculptcam.cutsim.simulate import (
    blade_grid,
    densify,
    grid_spacing,
    line_cutter_interval,
    simulate,
    subdivide,
    substeps,
)
from sculptcam.geometry.cutter import Cutter

BALL = Cutter(radius=3.0, corner_radius=3.0, length=10.0)
FLAT = Cutter(radius=3.0, corner_radius=0.0, length=10.0)
FILLET = Cutter(radius=4.0, corner_radius=1.0, length=12.0)
FAT_FILLET = Cutter(radius=2.0, corner_radius=1.5, length=5.0)  # R' < r_f, L < 2R
SHORT_BALL = Cutter(radius=3.0, corner_radius=3.0, length=4.0)  # ball cut below its equator+1


# --------------------------------------------------------------------------
# naive twin


def inside_naive(cutter, tip, axis, x):
    """Point-in-cutter by definition: (disc ⊕ ball) below z = r_f, cylinder above.

    x : (m, 3); tip, axis : (3,). Distance to the disc is computed in 3-D by
    projecting onto the disc plane and clamping radially.
    """
    r, rp, big_r, length = cutter.corner_radius, cutter.torus_radius, cutter.radius, cutter.length
    w = x - tip
    z = w @ axis
    centre = tip + r * axis
    q = x - centre
    q_plane = q - np.outer(q @ axis, axis)
    rad = np.linalg.norm(q_plane, axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        scale = np.where(rad > rp, rp / rad, 1.0)
    nearest = centre + q_plane * scale[:, None]
    lower = (np.linalg.norm(x - nearest, axis=1) <= r) & (z <= r)
    radial = np.linalg.norm(w - np.outer(z, axis), axis=1)
    cyl = (z >= r) & (z <= length) & (radial <= big_r)
    return lower | cyl


def brute_interval(cutter, tip, axis, o, d, span, n=20001):
    """Dense sampling then bisection on the naive test: (t_in, t_out) or (nan, nan)."""
    t = np.linspace(-span, span, n)
    ins = inside_naive(cutter, tip, axis, o + t[:, None] * d)
    if not ins.any():
        return np.nan, np.nan
    k = np.flatnonzero(ins)
    dt = t[1] - t[0]

    def edge(t_in, t_out):
        for _ in range(50):  # 2⁻⁵⁰ of a sampling step: far below 1e-9
            m = 0.5 * (t_in + t_out)
            if inside_naive(cutter, tip, axis, (o + m * d)[None])[0]:
                t_in = m
            else:
                t_out = m
        return 0.5 * (t_in + t_out)

    return edge(t[k[0]], t[k[0]] - dt), edge(t[k[-1]], t[k[-1]] + dt)


def random_lines(rng, cutter, tip, axis, n):
    """Lines through random points around the cutter, biased toward the corner."""
    e1 = np.cross(axis, [1.0, 0.0, 0.0])
    if np.linalg.norm(e1) < 0.1:
        e1 = np.cross(axis, [0.0, 1.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(axis, e1)
    big_r = cutter.radius
    zr = rng.uniform(-0.5 * big_r, cutter.length + 0.5 * big_r, n)
    zr[: n // 2] = rng.uniform(-0.3, cutter.corner_radius + 0.3, n // 2)  # the corner
    rho = rng.uniform(0.0, 1.3 * big_r, n)
    phi = rng.uniform(0.0, 2 * np.pi, n)
    pts = (
        tip
        + zr[:, None] * axis
        + (rho * np.cos(phi))[:, None] * e1
        + (rho * np.sin(phi))[:, None] * e2
    )
    dirs = random_unit(rng, n)
    # a few along and across the axis
    dirs[:5] = axis
    dirs[5:10] = -axis
    dirs[10:15] = e1
    dirs[15:20] = np.cos(0.3) * e2 + np.sin(0.3) * e1
    origins = pts - rng.uniform(3.0, 8.0, (n, 1)) * dirs
    return origins, dirs


@pytest.mark.parametrize(
    "cutter",
    [BALL, FLAT, FILLET, FAT_FILLET, SHORT_BALL],
    ids=lambda c: f"R{c.radius}r{c.corner_radius}L{c.length}",
)
@pytest.mark.slow
def test_line_cutter_interval_matches_brute_force(cutter):
    rng = np.random.default_rng(12345)
    n_poses, n_lines = 3, 45
    span = 2.0 * (cutter.length + 2 * cutter.radius + 8.0)
    hits = misses = 0
    for _ in range(n_poses):
        tip = rng.uniform(-20.0, 20.0, 3)
        axis = random_unit(rng, 1)[0]
        o, d = random_lines(rng, cutter, tip, axis, n_lines)
        t_in, t_out = line_cutter_interval(cutter, tip, axis, o, d)
        # broadcast form (n, 3) tips/axes gives the same answer
        t_in2, t_out2 = line_cutter_interval(
            cutter, np.tile(tip, (n_lines, 1)), np.tile(axis, (n_lines, 1)), o, d
        )
        np.testing.assert_array_equal(t_in, t_in2)
        np.testing.assert_array_equal(t_out, t_out2)
        for i in range(n_lines):
            b_in, b_out = brute_interval(cutter, tip, axis, o[i], d[i], span)
            if np.isnan(b_in):
                # a miss for the sampler: either a miss, or a chord shorter than
                # the sampling step whose midpoint the naive test confirms
                if not np.isnan(t_in[i]):
                    assert t_out[i] - t_in[i] < 2 * (2 * span / 20000)
                    mid = o[i] + 0.5 * (t_in[i] + t_out[i]) * d[i]
                    assert inside_naive(cutter, tip, axis, mid[None])[0]
                misses += 1
                continue
            hits += 1
            assert not np.isnan(t_in[i]), (i, b_in, b_out)
            assert abs(t_in[i] - b_in) < 1e-9, (i, t_in[i], b_in)
            assert abs(t_out[i] - b_out) < 1e-9, (i, t_out[i], b_out)
    assert hits > 50 and misses > 10  # both kinds really exercised


def test_line_cutter_interval_axis_lines_exact():
    # a line along the axis at radial offset y enters at the bottom profile height
    tip = np.array([1.0, 2.0, 3.0])
    axis = np.array([0.0, 0.0, 1.0])
    for cutter in (BALL, FLAT, FILLET):
        y = np.array([0.0, 0.5, cutter.torus_radius + 0.5 * cutter.corner_radius, cutter.radius])
        o = tip + np.stack([y, 0 * y, -5.0 + 0 * y], axis=1)
        d = np.tile(axis, (y.size, 1))
        t_in, t_out = line_cutter_interval(cutter, tip, axis, o, d)
        r, rp = cutter.corner_radius, cutter.torus_radius
        e = np.maximum(y - rp, 0.0)
        expect = 5.0 + r - np.sqrt(np.maximum(r * r - e * e, 0.0))
        np.testing.assert_allclose(t_in, expect, atol=1e-12)
        np.testing.assert_allclose(t_out, 5.0 + cutter.length, atol=1e-12)
    # just outside R: a miss
    o = tip + np.array([[FILLET.radius + 1e-6, 0.0, -5.0]])
    t_in, t_out = line_cutter_interval(FILLET, tip, axis, o, axis[None])
    assert np.isnan(t_in[0]) and np.isnan(t_out[0])


# --------------------------------------------------------------------------
# helpers of the simulation


def plane_blades(xs, ys, below=0.5, above=0.3):
    x, y = np.meshgrid(xs, ys, indexing="ij")
    pts = np.stack([x.ravel(), y.ravel(), np.zeros(x.size)], axis=1)
    nrm = np.tile([0.0, 0.0, 1.0], (pts.shape[0], 1))
    return blade_grid(pts, nrm, below, above)


def test_blade_grid_validates_and_estimates_spacing():
    b = plane_blades(np.arange(5) * 0.1, np.arange(4) * 0.1)
    assert b.spacing == pytest.approx(0.1)
    with pytest.raises(ValueError, match="normals"):
        blade_grid(np.zeros((2, 3)), np.zeros((2, 3)), 0.1, 0.1)
    with pytest.raises(ValueError, match="above"):
        blade_grid(np.zeros((1, 3)), np.ones((1, 3)), 0.1, 0.0)
    with pytest.raises(ValueError, match=r"\(n, 3\)"):
        blade_grid(np.zeros((2, 2)), np.ones((2, 2)), 0.1, 0.1)


def test_grid_spacing_bounds_the_cusp_error():
    # ball R = 5, h = 0.1: cusp slope m = √(2hR - h²)/(R - h); s = h / (5 m)
    h, rad = 0.1, 5.0
    m = np.sqrt(2 * h * rad - h * h) / (rad - h)
    assert grid_spacing(Cutter(5.0, 5.0, 20.0), h) == pytest.approx(h / (5 * m))
    # a fillet end is governed by its corner radius, a flat end by R
    assert grid_spacing(Cutter(5.0, 1.0, 20.0), h) < grid_spacing(Cutter(5.0, 5.0, 20.0), h)
    assert grid_spacing(Cutter(5.0, 0.0, 20.0), h) == grid_spacing(Cutter(5.0, 5.0, 20.0), h)


def test_substeps_false_ridge_rule():
    tips = np.array([[0.0, 0.0, 0.0], [10.0, 0.0, 0.0], [10.0, 0.0, 0.0]])
    axes = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 1.0], [np.sin(0.01), 0.0, np.cos(0.01)]])
    c = Cutter(5.0, 5.0, 20.0)
    ds = np.sqrt(8 * 0.01 / (1 / 5.0 + 0.1))
    k = substeps(c, tips, axes, kappa_surface_max=0.1, eps=0.01)
    assert k[0] == int(np.ceil(10.0 / ds))
    assert k[1] == int(np.ceil(0.01 * np.hypot(20.0, 5.0) / ds))
    # flat end: Δs ≤ 2 ε
    assert substeps(Cutter(5.0, 0.0, 20.0), tips[:2], axes[:2], 0.0, 0.01)[0] == 500


def test_densify_keeps_poses_and_bounds_steps():
    tips = np.array([[0.0, 0.0, 0.0], [3.0, 4.0, 0.0], [3.0, 4.0, 1.0]])
    axes = np.array([[0.0, 0.0, 1.0], [np.sin(0.5), 0.0, np.cos(0.5)], [0.0, 0.0, 1.0]])
    t, a = densify(tips, axes, 0.3, 2.0)
    for p in tips:
        assert np.min(np.linalg.norm(t - p, axis=1)) < 1e-12
    assert np.linalg.norm(np.diff(t, axis=0), axis=1).max() <= 0.3 + 1e-12
    ang = np.degrees(np.arccos(np.clip(np.sum(a[1:] * a[:-1], axis=1), -1, 1)))
    assert ang.max() <= 2.0 + 1e-9
    np.testing.assert_allclose(np.linalg.norm(a, axis=1), 1.0, atol=1e-14)
    # slerp: the angle grows uniformly on a segment
    t2, a2 = subdivide(tips[:2], axes[:2], [4])
    ang2 = np.arccos(np.clip(a2 @ axes[0], -1, 1))
    np.testing.assert_allclose(ang2, [0, 0.125, 0.25, 0.375, 0.5], atol=1e-12)


# --------------------------------------------------------------------------
# simulate against the naive twin


def naive_simulate(cutter, blades, tips, axes):
    h = np.full(blades.points.shape[0], blades.above)
    for tip, axis in zip(tips, axes, strict=True):
        t_in, t_out = line_cutter_interval(cutter, tip, axis, blades.points, blades.normals)
        cut = (t_in <= blades.above) & (t_out >= -blades.below)
        h[cut] = np.minimum(h[cut], np.maximum(t_in[cut], -blades.below))
    return h


@pytest.mark.parametrize("kernel", ["compiled", "numpy"])
@pytest.mark.parametrize("cutter", [BALL, FILLET, FLAT], ids=["ball", "fillet", "flat"])
def test_simulate_equals_unculled_minimum(cutter, kernel):
    rng = np.random.default_rng(7)
    # a wavy surface z = 0.4 sin(x/3) cos(y/4) with exact normals
    x, y = np.meshgrid(np.linspace(-12, 12, 61), np.linspace(-12, 12, 61), indexing="ij")
    x, y = x.ravel(), y.ravel()
    z = 0.4 * np.sin(x / 3) * np.cos(y / 4)
    zx = 0.4 / 3 * np.cos(x / 3) * np.cos(y / 4)
    zy = -0.4 / 4 * np.sin(x / 3) * np.sin(y / 4)
    nrm = np.stack([-zx, -zy, np.ones_like(x)], axis=1)
    blades = blade_grid(np.stack([x, y, z], axis=1), nrm, below=1.0, above=0.6)
    # a tilted wandering path at heights around the surface, plus a pose whose
    # flank lies almost flat on the surface far from its tip
    n = 120
    s = np.linspace(0, 1, n)
    tips = np.stack([-10 + 20 * s, 6 * np.sin(6 * s), rng.uniform(-0.3, 0.5, n)], axis=1)
    ax = np.stack([0.4 * np.sin(9 * s), 0.3 * np.cos(5 * s), np.ones(n)], axis=1)
    tips = np.vstack([tips, [[-9.0, -9.0, cutter.radius + 0.1]]])
    ax = np.vstack([ax, [[1.0, 1.0, 0.02]]])
    axes = ax / np.linalg.norm(ax, axis=1)[:, None]
    calls = []
    # the compiled kernel reports progress per chunk of 4096 poses: one call here
    got = simulate(
        cutter,
        blades,
        tips,
        axes,
        batch_span=1.5,
        progress=lambda d, t: calls.append(d),
        kernel=kernel,
    )
    want = naive_simulate(cutter, blades, tips, axes)
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-9)  # the documented screen bound
    assert calls[-1] == tips.shape[0] and len(calls) >= (1 if kernel == "compiled" else 4)
    # all three outcomes occur: untouched, cut, gouged through to -below
    assert (want == blades.above).any() and (np.abs(want) < 0.5).any() and (want < 0).any()
    # the flank pose alone cuts blades farther than R from its tip
    flank = naive_simulate(cutter, blades, tips[-1:], axes[-1:])
    far = np.linalg.norm(blades.points - tips[-1], axis=1) > cutter.radius + 1.0
    assert (flank[far] < blades.above).any()


def test_compiled_simulation_equals_numpy_on_random_scenes():
    # seeded random blade clouds (random normals, a few duplicates) and wandering
    # poses: the compiled kernel and the numpy reference agree to the screen bound
    rng = np.random.default_rng(2024)
    for cutter in (BALL, FILLET, FLAT, FAT_FILLET):
        pts = rng.uniform(-8.0, 8.0, (1500, 3)) * [1.0, 1.0, 0.2]
        pts[-20:] = pts[:20]  # coincident blades with their own normals
        nrm = random_unit(rng, pts.shape[0]) * [0.5, 0.5, 1.0] + [0.0, 0.0, 1.0]
        blades = blade_grid(pts, nrm, below=rng.uniform(0.2, 1.5), above=rng.uniform(0.1, 0.8))
        n = 200
        tips = np.cumsum(rng.normal(scale=0.4, size=(n, 3)), axis=0) * [1.0, 1.0, 0.3]
        axes = random_unit(rng, n) * 0.6 + [0.0, 0.0, 1.0]
        axes /= np.linalg.norm(axes, axis=1)[:, None]
        got = simulate(cutter, blades, tips, axes)
        ref = simulate(cutter, blades, tips, axes, kernel="numpy")
        np.testing.assert_allclose(got, ref, rtol=0, atol=2e-9)
        assert (ref < blades.above).sum() > 100  # really cut
    with pytest.raises(ValueError, match="kernel"):
        simulate(BALL, blades, tips, axes, kernel="fast")


@pytest.mark.parametrize(
    "cutter",
    [BALL, FLAT, FILLET, FAT_FILLET, SHORT_BALL],
    ids=lambda c: f"R{c.radius}r{c.corner_radius}L{c.length}",
)
def test_compiled_line_interval_equals_numpy(cutter):
    rng = np.random.default_rng(99)
    for _ in range(4):
        tip = rng.uniform(-20.0, 20.0, 3)
        axis = random_unit(rng, 1)[0]
        o, d = random_lines(rng, cutter, tip, axis, 200)
        want = line_cutter_interval(cutter, tip, axis, o, d)
        got = _kernels.line_intervals(
            np.tile(tip, (200, 1)),
            np.tile(axis, (200, 1)),
            o,
            d,
            cutter.record(),
        )
        for g, w in zip(got, want, strict=True):
            np.testing.assert_array_equal(np.isnan(g), np.isnan(w))
            np.testing.assert_allclose(g[~np.isnan(w)], w[~np.isnan(w)], rtol=0, atol=1e-11)
        assert np.isnan(want[0]).sum() > 10 and (~np.isnan(want[0])).sum() > 100


@pytest.mark.parametrize("cutter", [BALL, FLAT, FILLET, FAT_FILLET], ids=str)
def test_compiled_cut_height_follows_the_interval(cutter):
    # the simulation's per-blade cut (entry first, exit only when needed) against
    # the full interval: max(t_in, -below) where [t_in, t_out] meets [-below, above]
    rng = np.random.default_rng(41)
    kinds = {"miss": 0, "entry": 0, "bottom": 0}
    for _ in range(6):
        tip = rng.uniform(-5.0, 5.0, 3)
        axis = random_unit(rng, 1)[0]
        o, d = random_lines(rng, cutter, tip, axis, 150)
        o = o + rng.uniform(2.0, 9.0, (150, 1)) * d  # blade origins near and inside the solid
        below, above = rng.uniform(0.05, 1.0, 2) * cutter.radius
        t_in, t_out = line_cutter_interval(cutter, tip, axis, o, d)
        for i in range(o.shape[0]):
            got = _kernels._cut_to(tip, axis, o[i], d[i], cutter.record(), below, above)
            if np.isnan(t_in[i]) or t_in[i] > above or t_out[i] < -below:
                assert np.isnan(got)
                kinds["miss"] += 1
            else:
                assert got == pytest.approx(max(t_in[i], -below), abs=1e-11)
                kinds["bottom" if t_in[i] < -below else "entry"] += 1
    assert min(kinds.values()) > 20


def test_coarse_to_fine_order_is_a_permutation():
    from sculptcam.cutsim.simulate import _coarse_to_fine

    for n in (1, 5, 16, 17, 4096, 1000):
        for levels in (0, 1, 4):
            o = _coarse_to_fine(n, levels)
            np.testing.assert_array_equal(np.sort(o), np.arange(n))
            assert o[0] == 0 and (n <= 1 << levels or o[1] == 1 << levels)


def test_point_tree_balls_hold_their_points():
    rng = np.random.default_rng(8)
    for n in (1, 7, 9, 1000, 4099):
        pts = rng.normal(size=(n, 3)) * [10.0, 3.0, 0.1]
        pts[n // 2 :] = pts[: n - n // 2]  # duplicates
        work, perm, lo, hi, centre, radius, first = _kernels.build_tree(pts, _kernels.LEAF)
        np.testing.assert_array_equal(np.sort(perm), np.arange(n))
        np.testing.assert_array_equal(work, pts[perm])
        assert np.all(hi[first:] - lo[first:] <= _kernels.LEAF)
        for k in range(lo.size):
            if hi[k] > lo[k]:
                d = np.linalg.norm(work[lo[k] : hi[k]] - centre[k], axis=1)
                assert d.max() <= radius[k]
                if k < first:  # children partition the parent's range
                    assert lo[2 * k + 1] == lo[k] and hi[2 * k + 2] == hi[k]
                    assert hi[2 * k + 1] == lo[2 * k + 2]
            else:
                assert radius[k] < 0


def test_untouched_blades_report_the_stock():
    blades = plane_blades(np.linspace(0, 1, 5), np.linspace(0, 1, 5), above=0.25)
    tips = np.array([[50.0, 50.0, 0.0], [60.0, 50.0, 0.0]])
    axes = np.tile([0.0, 0.0, 1.0], (2, 1))
    np.testing.assert_array_equal(simulate(BALL, blades, tips, axes), 0.25)


# --------------------------------------------------------------------------
# analytic scallops and gouges


def zigzag(cutter, w, n_pass, x0, x1, dx, z=0.0):
    """Zig-zag raster along x at y = k w, poses every dx (x = i dx exactly)."""
    i = np.arange(int(round(x0 / dx)), int(round(x1 / dx)) + 1)
    tips = []
    for k in range(n_pass):
        xs = i * dx if k % 2 == 0 else (i * dx)[::-1]
        tips.append(np.stack([xs, np.full(xs.size, k * w), np.full(xs.size, z)], axis=1))
    tips = np.vstack(tips)
    return tips, np.tile([0.0, 0.0, 1.0], (tips.shape[0], 1))


def test_ball_zigzag_scallop_on_plane():
    cutter = Cutter(radius=5.0, corner_radius=5.0, length=20.0)
    w, dx = 1.0, 0.05
    tips, axes = zigzag(cutter, w, 5, 0.0, 20.0, dx)
    # blades in the interior, on the pose lattice in x, every w/20 in y
    blades = plane_blades(np.arange(100, 301) * dx, np.arange(0, 81) * (w / 20))
    h = simulate(cutter, blades, tips, axes)
    expect = 5.0 - np.sqrt(25.0 - (w / 2) ** 2)
    assert abs(h.max() - expect) < 1e-6
    y = blades.points[:, 1]
    cusp = np.isclose(np.mod(y, w), w / 2)
    assert np.all(np.abs(h[cusp] - expect) < 1e-6)
    centre = np.isclose(np.mod(y + 1e-9, w), 1e-9)
    assert np.all(np.abs(h[centre]) < 1e-12)
    # between passes the profile is the circle R - √(R² - (y - kw)²)
    off = np.abs(y - w * np.round(y / w))
    np.testing.assert_allclose(h, 5.0 - np.sqrt(25.0 - off**2), atol=1e-9)


def test_scallop_with_chosen_spacing_and_substeps():
    # the library's own rules: blade spacing from h, sub-steps from eps = h/10
    cutter = Cutter(radius=5.0, corner_radius=5.0, length=20.0)
    w = 1.0
    h_exact = 5.0 - np.sqrt(25.0 - (w / 2) ** 2)
    s = grid_spacing(cutter, h_exact)
    ends = [(0.0, 20.0) if k % 2 == 0 else (20.0, 0.0) for k in range(4)]
    tips = np.array([[x, k * w, 0.0] for k in range(4) for x in ends[k]])
    axes = np.tile([0.0, 0.0, 1.0], (tips.shape[0], 1))
    k = substeps(cutter, tips, axes, 0.0, h_exact / 10)
    dt, da = subdivide(tips, axes, k)
    rng = np.random.default_rng(3)
    off = rng.uniform(0, s, 2)
    blades = plane_blades(
        6.0 + off[0] + np.arange(int(8 / s)) * s, off[1] + np.arange(int(3 / s)) * s
    )
    hgt = simulate(cutter, blades, dt, da)
    interior = (blades.points[:, 1] > 0.2) & (blades.points[:, 1] < 2.8)
    assert h_exact - h_exact / 10 <= hgt[interior].max() <= h_exact + h_exact / 10


def test_substeps_with_the_tolerance_bound_the_ridge_on_cusp_flanks():
    # ball R = 0.5 on a plane, passes w = 0.6 apart: the cusp line y = w/2 has
    # height exactly h = 0.1 for the continuous sweep; between discrete poses the
    # ball's section there (radius R - h = 0.4) leaves ridges. Sub-steps for
    # eps = h/10 with the tolerance keep them below eps; without it they reach
    # 0.4 - √(0.16 - 0.01) = 0.0127 > eps.
    cutter = Cutter(radius=0.5, corner_radius=0.5, length=5.0)
    h, w = 0.1, 0.6
    eps = h / 10
    ends = np.array([[0.0, 0.0, 0.0], [4.0, 0.0, 0.0], [4.0, w, 0.0], [0.0, w, 0.0]])
    axes0 = np.tile([0.0, 0.0, 1.0], (4, 1))
    worst = {}
    for tol in (None, h):
        k = substeps(cutter, ends, axes0, 0.0, eps, scallop_h=tol)
        tips, axes = subdivide(ends, axes0, k)
        ds = 4.0 / k[0]
        # blades at the midpoints between poses (the ridge crests) and on the poses
        xs = np.arange(2 * k[0] + 1) * (ds / 2)
        blades = plane_blades(xs[(xs > 1.0) & (xs < 3.0)], np.array([w / 2]), above=0.5)
        worst[tol] = simulate(cutter, blades, tips, axes).max() - h
        # the exact ridge of the section circle at the step used
        ridge = (0.5 - h) - np.sqrt((0.5 - h) ** 2 - (ds / 2) ** 2)
        assert worst[tol] == pytest.approx(ridge, abs=1e-9)
    assert 0.95 * eps < worst[h] <= eps
    assert worst[None] > 1.2 * eps


def test_fillet_flat_on_plane_leaves_zero_under_the_bottom():
    cutter = FILLET  # R = 4, r = 1, R' = 3
    dx = 0.05
    tips, axes = zigzag(cutter, 0.0, 1, 0.0, 10.0, dx)
    blades = plane_blades(np.arange(60, 141) * dx, np.linspace(-3.9, 3.9, 79))
    h = simulate(cutter, blades, tips, axes)
    y = np.abs(blades.points[:, 1])
    flat = y < cutter.torus_radius
    assert np.all(np.abs(h[flat]) < 1e-12)
    e = y[~flat] - cutter.torus_radius
    # the corner profile r - √(r² - e²), up to the stock allowance
    want = np.minimum(1.0 - np.sqrt(1.0 - e**2), blades.above)
    np.testing.assert_allclose(h[~flat], want, atol=1e-9)


def offset_ellipse_height(a, b, r, y):
    """Height of the lower boundary of (ellipse a × b) ⊕ disc r at abscissa y, above its bottom."""

    def point(phi):
        nx, nz = b * np.sin(phi), -a * np.cos(phi)
        nn = np.hypot(nx, nz)
        return a * np.sin(phi) + r * nx / nn, -b * np.cos(phi) + r * nz / nn

    phi = brentq(lambda p: point(p)[0] - y, 0.0, np.pi / 2 - 1e-12, xtol=1e-15)
    return point(phi)[1] - (-b - r)


def test_tilted_fillet_scallop_on_plane():
    cutter = FILLET  # R' = 3, r = 1
    lam = np.radians(10.0)
    w, dx = 2.0, 0.002
    rp, r = cutter.torus_radius, cutter.corner_radius
    axis = np.array([np.sin(lam), 0.0, np.cos(lam)])
    z_tip = r * (1 - np.cos(lam)) + rp * np.sin(lam)  # lowest point on z = 0
    xs = np.arange(0, 5001) * dx
    tips = np.vstack(
        [np.stack([xs, np.full(xs.size, k * w), np.full(xs.size, z_tip)], axis=1) for k in (0, 1)]
    )
    axes = np.tile(axis, (tips.shape[0], 1))
    # contacts run r sin λ + R' cos λ ≈ 3.13 mm ahead of the tips: x in 3.1…13.1
    bx = np.linspace(5.0, 9.0, 41)
    blades = plane_blades(bx, np.array([0.0, w / 2, w]), above=0.2)
    h = simulate(cutter, blades, tips, axes).reshape(41, 3)
    # the swept section across the feed is the ellipse (R', R' sin λ) offset by r
    exact = offset_ellipse_height(rp, rp * np.sin(lam), r, w / 2)
    # false ridge between poses: (Δs²/8)·κ with κ the curvature of the tool's
    # section along the feed, ≤ (1/r)/cos φ, φ the cusp slope (< 0.2 here)
    ridge = dx**2 / (8 * r * np.cos(0.2))
    assert np.all(h[:, 1] >= exact - 1e-9) and np.all(h[:, 1] <= exact + ridge + 1e-9)
    # the contact lines are cut down to the surface (up to the false ridge)
    assert np.all(np.abs(h[:, [0, 2]]) <= ridge + 1e-12)
    # the second-order rule with R_eff = R'/sin λ + r is within a few %
    r_eff = rp / np.sin(lam) + r
    approx = r_eff - np.sqrt(r_eff**2 - (w / 2) ** 2)
    assert abs(approx - exact) / exact < 0.03


@pytest.mark.parametrize("cutter", [BALL, FLAT], ids=["ball", "flat"])
def test_deliberate_gouge_has_its_depth(cutter):
    dx = 0.05
    tips, axes = zigzag(cutter, 0.0, 1, 0.0, 10.0, dx, z=-0.05)
    blades = plane_blades(np.arange(40, 161) * dx, np.linspace(-2.0, 2.0, 21))
    h = simulate(cutter, blades, tips, axes)
    assert abs(h.min() + 0.05) < 1e-6
    if cutter is FLAT:  # the flat bottom gouges evenly everywhere under it
        under = np.abs(blades.points[:, 1]) < cutter.radius - 1e-9
        assert np.all(np.abs(h[under] + 0.05) < 1e-12)
    # the same pass on the surface gouges nothing
    tips[:, 2] = 0.0
    assert simulate(cutter, blades, tips, axes).min() > -1e-12


@pytest.mark.slow
def test_the_simulation_split_over_both_cores_is_the_whole_grids():
    """Large jobs are cut in two halves of the poses, on forked workers where there
    are two: every blade's height is the whole program's (to the screen's 1e-9 mm),
    and the same to the bit for 1, 2 and 3 workers."""
    from sculptcam.cutsim import simulate as sim

    rng = np.random.default_rng(7)
    blades = plane_blades(np.linspace(-20, 20, 201), np.linspace(-10, 10, 121))
    assert blades.points.shape[0] >= sim.SPLIT_BLADES
    n = sim.SPLIT_POSES
    t = np.linspace(0.0, 1.0, n)
    tips = np.column_stack([-20 + 40 * t, 8 * np.sin(12 * t), -0.05 + 0.02 * np.cos(30 * t)])
    axes = random_unit(rng, n) * 0.2 + [0.0, 0.0, 1.0]
    axes /= np.linalg.norm(axes, axis=1)[:, None]
    whole = sim._simulate_compiled(FILLET, blades, tips, axes)[0]
    split = simulate(FILLET, blades, tips, axes, workers=2)
    np.testing.assert_allclose(split, whole, rtol=0, atol=1e-9)
    assert (whole < 0).sum() > 1000 and (whole >= blades.above).sum() > 1000  # cut and uncut
    for workers in (1, 3):
        np.testing.assert_array_equal(simulate(FILLET, blades, tips, axes, workers=workers), split)
