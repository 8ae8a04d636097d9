"""The planners' fast paths against the code they replace, bit for bit (seeded inputs).

A last-bit difference anywhere in planning changes later decisions (a station
dropping out, a break), so these compare the raw float bits, not a tolerance.
"""

import numpy as np
import pytest

from sculptcam.geometry import analytic
from sculptcam.geometry.cutter import Cutter
from sculptcam.toolpath.stripwidth import widths, widths_numpy
from sculptcam.toolpath.surfwalk import Patch, unit


def same_bits(a, b) -> bool:
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return a.shape == b.shape and bool(np.all(a.view(np.int64) == b.view(np.int64)))


CUTTERS = [Cutter(6.0, 0.5, 35.0), Cutter(2.0, 2.0, 20.0), Cutter(5.0, 0.0, 30.0)]


@pytest.mark.parametrize("cutter", CUTTERS, ids=["fillet", "ball", "flat"])
@pytest.mark.parametrize("n", [1, 2, 7, 120])
def test_compiled_strip_widths_are_the_numpy_ones(cutter, n):
    rng = np.random.default_rng(17 + n)
    for rep in range(4):
        normals = unit(rng.normal(size=(n, 3)) + [0.0, 0.0, 2.0])
        feeds = unit(np.cross(normals, rng.normal(size=(n, 3))))
        lean = rng.uniform(0.0, 0.9, n)[:, None]
        axes = unit(normals + lean * unit(rng.normal(size=(n, 3))))
        if rep == 0:  # upright tools (traced at the λ → 0⁺ limit)
            axes[: (n + 1) // 2] = normals[: (n + 1) // 2]
        kappa = rng.normal(scale=0.08, size=n) if rep != 1 else np.zeros(n)
        h = [0.08, 0.002, 0.5, 3.0][rep]  # the last one: no crossing on some outlines
        for sides in ((+1, -1), (-1,), (+1,)):
            fast = widths(cutter, normals, feeds, axes, kappa, h, sides)
            slow = widths_numpy(cutter, normals, feeds, axes, kappa, h, sides)
            assert len(fast) == len(slow) == len(sides)
            for a, b in zip(fast, slow, strict=True):
                assert same_bits(a, b)


def test_compiled_strip_widths_keep_the_ball_end_closed_form():
    # an independent oracle as well: ball end on a plane, √(2Rh − h²)
    R, h = 3.0, 0.05
    n = np.tile([0.0, 0.0, 1.0], (4, 1))
    f = np.tile([1.0, 0.0, 0.0], (4, 1))
    wl, wr = widths(Cutter(R, R, 20.0), n, f, n, np.zeros(4), h)
    assert np.allclose(wl, np.sqrt(2 * R * h - h * h), rtol=1e-6)
    assert np.allclose(wr, np.sqrt(2 * R * h - h * h), rtol=1e-6)


@pytest.fixture(scope="module")
def patch():
    surf = analytic.torus_patch(40.0, 15.0, 90.0, 120.0)  # rational: the weights matter
    (u0, u1), (v0, v1) = surf.domain
    du, dv = u1 - u0, v1 - v0
    bounds = np.array([[u0 + 0.1 * du, u1 - 0.2 * du], [v0 + 0.05 * dv, v1]])
    return Patch(surf, bounds, -1.0)


def test_direct_spline_calls_are_the_surface_methods(patch):
    assert patch._calls is not None  # the fast path is the one under test
    surf = patch.surface
    rng = np.random.default_rng(5)
    for shape in [(2,), (1, 2), (9, 2), (400, 2), (3, 5, 2)]:
        # beyond the rectangle too: both clip first
        uv = rng.uniform(patch.lo - 0.1, patch.hi + 0.1, size=shape)
        flat = uv.reshape(-1, 2)
        flat[0] = patch.lo
        clipped = patch.clip(uv)
        assert same_bits(patch.points(uv), surf.evaluate(clipped[..., 0], clipped[..., 1]))
        d = surf.derivatives(clipped[..., 0], clipped[..., 1])
        g = patch.local(uv)
        for key in ("S", "Su", "Sv"):
            assert same_bits(g[key], getattr(d, key))
        assert same_bits(g["n"], unit(np.cross(d.Su, d.Sv)) * patch.sign)
        g2 = patch.local(uv, second=True)
        for key in ("S", "Su", "Sv", "n"):
            assert same_bits(g2[key], g[key])


def test_nan_parameters_still_raise_the_surface_error(patch):
    with pytest.raises(ValueError, match="outside the knot domain"):
        patch.points(np.array([[np.nan, 0.5]]))


def test_cross_unit_and_clip_are_numpys():
    from sculptcam.toolpath.surfwalk import cross

    rng = np.random.default_rng(11)
    for sa, sb in [((3,), (3,)), ((6, 3), (6, 3)), ((6, 3), (3,)), ((1, 3), (4, 1, 3))]:
        a = rng.normal(size=sa) * 10.0 ** rng.uniform(-5, 5, size=sa)
        b = rng.normal(size=sb)
        assert same_bits(cross(a, b), np.cross(a, b))
        n = np.linalg.norm(a, axis=-1, keepdims=True)
        assert same_bits(unit(a), np.divide(a, n, out=np.zeros_like(a), where=n > 1e-300))
    assert same_bits(unit(np.zeros((2, 3))), np.zeros((2, 3)))
    p = Patch(None, np.array([[0.0, 1.0], [-2.0, 3.0]]))
    uv = np.array([[-0.0, 0.5], [1.5, -0.0], [0.25, -7.0], [np.nan, 4.0]])
    got, want = p.clip(uv), np.clip(uv, p.lo, p.hi)
    assert np.array_equal(np.signbit(got), np.signbit(want))  # -0.0 → 0.0 as np.clip does
    assert same_bits(np.nan_to_num(got), np.nan_to_num(want))


@pytest.fixture(scope="module")
def random_field():
    """A posture field over a saddle's samples with a random A-map: random λ_min per
    (point, θ) bin, some empty bins, some holes above λ_min (seeded)."""
    import types

    from sculptcam.sampling import sample_surface
    from sculptcam.toolpath.posture import posture_field

    smp = sample_surface(analytic.saddle(0.02, 40.0), ((0, 1), (0, 1)), 15, 13)
    rng = np.random.default_rng(23)
    k, lam = 36, np.arange(0.0, 60.0 + 1e-9, 2.0)
    lam_min = rng.choice(lam[:12], size=(smp.m, k))
    lam_min[rng.random((smp.m, k)) < 0.15] = np.nan
    with np.errstate(invalid="ignore"):
        feas = (lam[None, None, :] >= lam_min[..., None]) & (
            rng.random((smp.m, k, lam.size)) > 0.05
        )
    amap = types.SimpleNamespace(
        theta_deg=np.arange(k) * 360.0 / k,
        lambda_deg=lam,
        feasible=feas,
        lambda_min_deg=lam_min,
    )
    return posture_field(smp, amap)


def _postures_near_the_grid(field, rng, n):
    """Axes at grid postures, just off them (±1e-10 rad) and between them, in carried
    frames of points near random samples; with the 4 samples around each."""
    from sculptcam.toolpath.posture import axes_from_local, carried_frames

    smp = field.samples
    near = rng.integers(0, smp.m, n)
    _, around = field.tree.query(smp.points[near] + rng.normal(scale=0.5, size=(n, 3)), k=4)
    normals = unit(smp.normals[around[:, 0]] + rng.normal(scale=0.01, size=(n, 3)))
    frames = carried_frames(field, around[:, 0], normals)
    step_l = field.lam_grid[1] - field.lam_grid[0]
    step_t = field.theta[1] - field.theta[0]
    off = [0.0, 0.0, 1e-10, -1e-10, 0.3, 0.5, -0.2]
    lam = field.lam_grid[rng.integers(0, field.lam_grid.size, n)] + rng.choice(off, n) * step_l
    th = field.theta[rng.integers(0, field.theta.size, n)] + rng.choice(off, n) * step_t
    return around, frames, axes_from_local(frames, np.clip(lam, 0.0, np.pi), th)


def test_compiled_feasibility_is_the_numpy_rule(random_field):
    from sculptcam.toolpath.posture import _feasible_at, _feasible_one, _feasible_one_numpy

    f = random_field
    rng = np.random.default_rng(29)
    around, frames, axes = _postures_near_the_grid(f, rng, 3000)
    for cols in (1, 2, 4):
        idx = around[:, :cols]
        want = np.ones(len(idx), dtype=bool)
        for j in range(cols):
            want &= _feasible_one_numpy(f, idx[:, j], axes, frames, strict_theta=cols > 1)
        got = _feasible_at(f, idx, axes, frames)
        assert 0.2 < want.mean() < 0.9  # both outcomes are exercised
        assert np.array_equal(got, want)
    for strict in (False, True):
        got = _feasible_one(f, around[:, 0], axes, strict_theta=strict)
        want = _feasible_one_numpy(f, around[:, 0], axes, strict_theta=strict)
        assert np.array_equal(got, want)


def test_feasible_cell_axes_are_axes_from_local(random_field):
    from sculptcam.toolpath.posture import axes_from_local, feasible_cell_axes

    f = random_field
    rng = np.random.default_rng(31)
    around, frames, _ = _postures_near_the_grid(f, rng, 40)
    for i in range(40):
        for frame, also in ((frames[i], ()), (None, around[i, 1:]), (frames[i], around[i, 1:2])):
            mask = f.usable[around[i, 0]]
            both = mask & np.all(f.usable[np.asarray(also, dtype=int)], axis=0)
            if len(also) and both.any():
                mask = both
            tb, lb = np.nonzero(mask)
            ref = f.samples.frames[around[i, 0]] if frame is None else frame
            want = axes_from_local(ref, f.lam_grid[lb], f.theta[tb])
            assert same_bits(feasible_cell_axes(f, int(around[i, 0]), frame, also), want)


def test_batched_smaps_are_the_single_ones(random_field):
    from sculptcam.toolpath.smap import smap_at, smaps_at

    f = random_field
    smp = f.samples
    rng = np.random.default_rng(37)
    i = rng.integers(0, smp.m, 70)
    # on samples (the exact-neighbour weights), near them, and a lone far point
    # (no neighbour within d0: the nearest few)
    points = smp.points[i] + np.where(np.arange(70)[:, None] < 10, 0.0, 0.4) * rng.normal(
        size=(70, 3)
    )
    points[-1] = smp.points.max(axis=0) + 50.0
    normals = unit(smp.normals[i] + rng.normal(scale=0.02, size=(70, 3)))
    for chunk in (1, 16, 64):
        got = smaps_at(f, points, normals, 2.5, chunk=chunk)
        assert len(got) == len(points)
        for p, n, sm in zip(points, normals, got, strict=True):
            ref = smap_at(f, p, n, 2.5)
            assert sm.d0 == ref.d0
            assert same_bits(sm.beta, ref.beta) and same_bits(sm.pcr, ref.pcr)
    assert smaps_at(f, np.zeros((0, 3)), np.zeros((0, 3)), 2.5) == []


def test_coverage_test_is_the_per_point_loop():
    from scipy.spatial import cKDTree

    from sculptcam.toolpath.adjacent import Coverage

    rng = np.random.default_rng(41)
    cov = Coverage()
    P = rng.uniform(0.0, 50.0, size=(400, 3))
    r = rng.uniform(0.5, 4.0, size=400)
    ids = rng.integers(0, 6, size=400)
    cov._all, cov._tree = (P, r, ids), cKDTree(P)
    q = rng.uniform(-5.0, 55.0, size=(300, 3))
    for exclude in (-1, 0, 3):
        want = np.zeros(len(q), dtype=bool)  # the loop `covered` was
        for i, idx in enumerate(cov._tree.query_ball_point(q, float(r.max()))):
            if idx:
                idx = np.asarray(idx)
                ok = (ids[idx] != exclude) & (np.linalg.norm(P[idx] - q[i], axis=1) <= r[idx])
                want[i] = bool(ok.any())
        got = cov.covered(q, exclude)
        assert 0.1 < want.mean() < 0.9
        assert np.array_equal(got, want)
    assert not Coverage().covered(q, 0).any()
    assert cov.covered(np.zeros((0, 3)), 0).shape == (0,)


def test_remembered_pass_geometry_is_a_fresh_one(saddle):
    from helpers import synthetic_amap

    from sculptcam.job import Tolerances
    from sculptcam.sampling import sample_surface
    from sculptcam.toolpath.plan import pass_geometry, station_index
    from sculptcam.toolpath.planner import make_context

    surf = saddle
    smp = sample_surface(surf, ((0, 1), (0, 1)), 17, 17)
    lam = np.random.default_rng(43).choice([2.0, 3.0, 8.0], size=(smp.m, 72))
    amap = synthetic_amap(lam)
    ctx, fresh = (
        make_context(surf, smp, amap, Cutter(3.0, 0.5, 25.0), Tolerances(0.05, 0.05))
        for _ in range(2)
    )
    (u0, u1), (v0, v1) = surf.domain
    uv = np.column_stack([np.linspace(u0, u1, 9), np.linspace(v0, 0.5 * (v0 + v1), 9)])
    st, _, limit = station_index(ctx, uv)
    first = pass_geometry(ctx, st, reach=2, max_step=limit)
    again = pass_geometry(ctx, st, reach=2, max_step=limit)
    other = pass_geometry(ctx, st, reach=1, max_step=limit)  # another key
    for key, value in pass_geometry(fresh, st, reach=2, max_step=limit).items():
        assert same_bits(first[key], value) and same_bits(again[key], value)
        with pytest.raises(ValueError):
            again[key][0] = 0.0  # remembered arrays are read-only
    assert not same_bits(other["feed"], first["feed"])
    assert len(ctx.memo) == 2


@pytest.mark.parametrize("fault", ["raises", "wrong-values", "none"])
def test_a_private_spline_call_that_differs_falls_back_to_the_public_methods(patch, fault):
    """Another scipy's `_dierckx.evaluate_ndbspline` (other arguments or values): no fast path."""
    from scipy.interpolate import _dierckx

    from sculptcam.toolpath.surfwalk import _SplineCalls

    real = _dierckx.evaluate_ndbspline

    def other(*args):
        if fault == "raises":
            raise TypeError("evaluate_ndbspline() takes other arguments")
        out = real(*args)
        return out * (1.0 + 1e-12) if fault == "wrong-values" else out

    surf = patch.surface
    calls = _SplineCalls(surf._spline, surf._box, other)
    assert calls.agrees(surf) is (fault == "none")
