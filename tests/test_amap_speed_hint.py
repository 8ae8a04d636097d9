"""The neighbour's-blockers hint (`collision.point_blocked_hinted`) against the kernel without it.

The hint only changes which tests run first; the twin is the same kernel
from scratch. The output must be equal: every cell's feasibility, λ_min,
λ_max and both bounding constraints, on random scenes (neighbouring grid
points, an obstacle ball above or on the surface, with and without the
refined near grid) and on chair-seat points under the arch and in front.
With the hint, a cell inside a blocked run may be labelled GC where the
plain kernel says RG (only the labels that reach the output are
recomputed: `_knear.relabel`). The carried hint (`collision.carry_hint`)
is checked against a KD-tree nearest-point twin.
"""

import dataclasses

import numpy as np
import pytest

from sculptcam.amap.amap import RG, _reasons, bounds, make_scene
from sculptcam.amap.collision import (
    _far_rg_free,
    can_hint,
    carry_hint,
    near_radius,
    point_blocked,
    point_blocked_hinted,
)
from sculptcam.amap.gouge import curvature_tolerance
from sculptcam.geometry.cutter import Cutter, HolderSegment
from sculptcam.job import AmapSettings

TOL = 1e-3


def _scene_and_row(seed, obstacle_height, refine=False):
    """A random bicubic patch, an obstacle ball, and a row of 13 neighbouring grid points."""
    import trimesh

    from sculptcam.geometry.scene import sample_margin, sample_mesh
    from sculptcam.geometry.surface import NurbsSurface
    from sculptcam.sampling import sample_surface

    rng = np.random.default_rng(seed)
    n = 6
    x, y = np.meshgrid(np.linspace(0, 50, n), np.linspace(0, 50, n), indexing="ij")
    ctrl = np.stack([x, y, rng.uniform(-5, 5, (n, n))], -1)
    knots = np.concatenate([[0] * 4, np.linspace(0, 1, n - 2)[1:-1], [1] * 4])
    surf = NurbsSurface(3, 3, knots, knots, ctrl, np.ones((n, n)))
    smp = sample_surface(surf, ((0, 1), (0, 1)), 26, 26)
    ball = trimesh.creation.icosphere(subdivisions=2, radius=rng.uniform(4, 8))
    row = int(rng.integers(6, 20))
    centre = smp.points[row * 26 + 13].copy()
    centre[2] += obstacle_height
    ball.apply_translation(centre)
    cutter = Cutter(rng.uniform(3, 6), 0.0, 25.0, (HolderSegment(rng.uniform(5, 9), 15.0),))
    cutter = dataclasses.replace(cutter, corner_radius=float(rng.choice([0.5, 1.0, cutter.radius])))
    fine = None
    if refine:
        from sculptcam.amap.regions import refine_points

        fine = refine_points(surf, ((0, 1), (0, 1)), 26, 26)
    scene = make_scene(cutter, AmapSettings(24, 3.0, 90.0), smp.points, sample_mesh(ball, 1.0),
                       tol=TOL, margin=sample_margin(1.0), compiled=True, refine_points=fine,
                       grid_shape=(26, 26))  # fmt: skip
    return smp, cutter, scene, np.arange(row * 26 + 3, row * 26 + 16)


def _both(scene, sub, cutter, tilt=(0.0, 100.0), reach=None, index=None):
    kt = curvature_tolerance(cutter, scene.tol)
    args = (scene, sub.points, sub.frames, sub.k_max, sub.k_min, tilt, kt, reach)
    return _reasons(*args, hinted=False), _reasons(*args, hinted=True, index=index)


def _assert_same_output(plain, hinted, lam_deg):
    """The same cells feasible, and the same λ bounds and bounding constraints (amap.npz)."""
    np.testing.assert_array_equal(hinted == 0, plain == 0)
    for a, b in zip(bounds(plain, lam_deg), bounds(hinted, lam_deg), strict=True):
        np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
@pytest.mark.parametrize("height", [25.0, 2.0], ids=["ball-above", "ball-on-surface"])
@pytest.mark.parametrize("refine", [False, True], ids=["samples", "refined"])
def test_hinted_reasons_equal_the_unhinted_kernel_cell_by_cell(seed, height, refine):
    smp, cutter, scene, index = _scene_and_row(seed, height, refine)
    assert can_hint(scene)
    plain, hinted = _both(scene, smp.subset(index), cutter, index=index)
    _assert_same_output(plain, hinted, scene.lam_deg)
    # Not trivial: points are blocked by the part or the ball.
    assert (plain >= RG).any()


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("refine", [False, True], ids=["samples", "refined"])
def test_the_compiled_chunk_loop_is_the_point_by_point_loop(seed, refine):
    """`collision.chunk_blocked` gives the reasons of the Python loop, label for label."""
    smp, cutter, scene, index = _scene_and_row(seed, 2.0, refine)
    kt = curvature_tolerance(cutter, scene.tol)
    # two rows' stretches: the carry within each, a jump of more than two nodes between
    index = np.concatenate([index, index + 2 * 26])
    sub = smp.subset(index)
    for idx in (index, None):
        args = (scene, sub.points, sub.frames, sub.k_max, sub.k_min, (0.0, 100.0), kt, None)
        loop = _reasons(*args, hinted=True, index=idx, chunked=False)
        chunk = _reasons(*args, hinted=True, index=idx, chunked=True)
        np.testing.assert_array_equal(chunk, loop)
        assert (loop == RG).any() and (loop == RG + 1).any()


def _hint_settles(scene, P0, F0, P1, F1, settled1):
    """Cells the kernel with the neighbour's hint settles, the blockers, and the plain result."""
    _, _, who0 = point_blocked_hinted(scene, P0, F0, np.zeros_like(settled1), None)
    rg, gc, who1 = point_blocked_hinted(scene, P1, F1, settled1, who0)
    rg_p, gc_p = point_blocked(scene, P1, F1, settled1)
    return who0, who1, (rg, gc), (rg_p, gc_p)


@pytest.mark.parametrize("seed", [1, 3])  # seed 0: a ball end too long for `_far_rg_free`
def test_the_hint_is_used_and_its_hits_are_the_kernels_own(seed):
    """Neighbours share blockers: many hinted points hit again, with the same labels."""
    smp, cutter, scene, index = _scene_and_row(seed, 25.0)
    r_near = near_radius(cutter, max(scene.tol, scene.margin))
    assert _far_rg_free(scene, r_near)
    used = 0
    for i0, i1 in zip(index[:-1], index[1:], strict=True):
        settled = np.zeros((scene.theta.size, scene.lam.size), bool)
        P0, F0, P1, F1 = smp.points[i0], smp.frames[i0], smp.points[i1], smp.frames[i1]
        who0, who1, (rg, gc), (rg_p, gc_p) = _hint_settles(scene, P0, F0, P1, F1, settled)
        np.testing.assert_array_equal(rg | gc, rg_p | gc_p)
        _assert_same_output(
            np.where(rg_p, RG, np.where(gc_p, RG + 1, 0)),
            np.where(rg, RG, np.where(gc, RG + 1, 0)),
            scene.lam_deg,
        )
        # A cell blocked here by the neighbour's point: the hint found it.
        same = (who1 >= 0) & (who1 == who0)
        used += int(same.sum())
        assert ((rg | gc) >= same).all()
    assert used > 0


def test_a_holder_low_enough_to_reach_near_points_turns_the_hint_off():
    """`_far_rg_free` false (a holder row starts within r_near + r_f): same cells and labels."""
    smp, cutter, scene, index = _scene_and_row(1, 25.0)
    low = Cutter(cutter.radius, cutter.corner_radius, 2.0 * cutter.corner_radius + 0.5,
                 (HolderSegment(cutter.radius + 1.0, 15.0),))  # fmt: skip
    scene = dataclasses.replace(scene, cutter=low)
    r_near = near_radius(low, max(scene.tol, scene.margin))
    assert not _far_rg_free(scene, r_near)
    plain, hinted = _both(scene, smp.subset(index), low)
    np.testing.assert_array_equal(hinted, plain)


@pytest.fixture(scope="module")
def seat(chair_seat_41_inputs):
    """The chair seat on a 41 × 41 grid, 24 θ bins, 3° steps, as in test_amap_cli."""
    job, samples, inputs = chair_seat_41_inputs
    inputs = {"cutter": job.cutter, "reach": None, **inputs}
    cutter = inputs["cutter"]
    scene = make_scene(cutter, job.amap, samples.points, inputs["obstacle_points"],
                       tol=inputs["tol"], margin=inputs["margin"],
                       refine_points=inputs["refine"], compiled=True,
                       grid_shape=samples.shape)  # fmt: skip
    assert scene.near.grid_shape == (81, 81)  # the refined grid is known
    return samples, inputs, scene


@pytest.mark.parametrize("row", [20 * 41 + 24, 20 * 41 + 2], ids=["under-arch", "front"])
def test_chair_seat_rows_hinted_equal_unhinted(seat, row):
    samples, inputs, scene = seat
    sub = samples.subset(np.arange(row, row + 12))
    index = np.arange(row, row + 12)
    plain, hinted = _both(
        scene, sub, inputs["cutter"], inputs["tilt_range_deg"], inputs["reach"], index
    )
    _assert_same_output(plain, hinted, scene.lam_deg)
    assert (plain >= RG).any()


def _carry_twin(scene, hint, Pp, Fp, P, F):
    """Brute force: each part blocker becomes the nearest part point to its carried place."""
    out = hint.copy()
    for code in np.unique(hint[hint >= 0]):
        cloud = scene.near if code & 1 else scene.cloud
        q = code >> 1
        if cloud.grid is None or cloud.grid[q] < 0:
            continue
        target = P + (Fp @ (cloud.points[q] - Pp)) @ F
        part = np.flatnonzero(~cloud.obstacle)
        best = part[np.argmin(np.linalg.norm(cloud.points[part] - target, axis=1))]
        out[hint == code] = 2 * best + (code & 1)
    return out


@pytest.mark.parametrize("du, dv", [(0, 1), (1, 0), (1, -1), (0, 0)])
def test_carried_hint_on_a_plane_is_the_nearest_grid_point(du, dv):
    """On a flat grid the descent finds the nearest node of the carried place (the twin's)."""
    from sculptcam.geometry.surface import NurbsSurface
    from sculptcam.sampling import sample_surface

    n = 4
    x, y = np.meshgrid(np.linspace(0, 40, n), np.linspace(0, 30, n), indexing="ij")
    ctrl = np.stack([x, y, np.zeros((n, n))], -1)
    knots = np.concatenate([[0] * 4, [1] * 4])
    plate = NurbsSurface(3, 3, knots, knots, ctrl, np.ones((n, n)))
    smp = sample_surface(plate, ((0, 1), (0, 1)), 21, 31)
    from sculptcam.amap.regions import refine_points

    fine = refine_points(plate, ((0, 1), (0, 1)), 21, 31)
    cutter = Cutter(4.0, 1.0, 20.0, (HolderSegment(6.0, 10.0),))
    scene = make_scene(cutter, AmapSettings(12, 5.0, 60.0), smp.points, None, tol=TOL,
                       margin=0.0, refine_points=fine, grid_shape=(21, 31))  # fmt: skip
    rng = np.random.default_rng(11)
    i1 = 10 * 31 + 15
    i0 = i1 - (du * 31 + dv)
    k, m = scene.theta.size, scene.lam.size
    codes = np.concatenate([
        2 * rng.integers(0, scene.near.points.shape[0], 40) + 1,
        2 * rng.integers(0, scene.cloud.points.shape[0], 40),
    ])  # fmt: skip
    # Blockers near the contact (as real ones are): within 8 mm of the neighbour.
    near = [c for c in codes
            if np.linalg.norm((scene.near if c & 1 else scene.cloud).points[c >> 1]
                              - smp.points[i0]) < 8.0]  # fmt: skip
    assert len(near) >= 4
    hint = np.full((k, m), -1, np.int64)
    hint.flat[: len(near)] = near
    # A frame turned about the normal (the principal direction swings): the
    # carried place turns with it.
    turn = np.radians(7.0)
    Fp = smp.frames[i0].copy()
    F = smp.frames[i1].copy()
    c, s_ = np.cos(turn), np.sin(turn)
    F[0], F[1] = c * F[0] + s_ * F[1], -s_ * F[0] + c * F[1]
    got = carry_hint(scene, hint, smp.points[i0], Fp, smp.points[i1], F, du, dv)
    want = _carry_twin(scene, hint, smp.points[i0], Fp, smp.points[i1], F)
    np.testing.assert_array_equal(got, want)
    # The identity: the same contact and frame give the same points back.
    same = carry_hint(scene, hint, smp.points[i1], F, smp.points[i1], F, 0, 0)
    np.testing.assert_array_equal(same, hint)


def test_compiled_late_cells_equal_the_numpy_ones():
    """`_khint.late_cells` against `amap._late_cells` on seeded random reasons."""
    from sculptcam.amap._khint import late_cells
    from sculptcam.amap.amap import _late_cells

    rng = np.random.default_rng(5)
    for _ in range(200):
        k, n = int(rng.integers(1, 8)), int(rng.integers(1, 12))
        reason = np.where(rng.random((k, n)) < rng.random(), 0, rng.integers(1, 5, (k, n)))
        reason = reason.astype(np.int8)
        np.testing.assert_array_equal(late_cells(reason), _late_cells(reason))


def test_clusters_in_reach_equal_the_kd_queries():
    """`_kcells.within` / `within2` against cKDTree ball queries (sorted, seeded random clouds)."""
    from sculptcam.amap._kcells import within, within2
    from sculptcam.amap.collision import build_cloud

    rng = np.random.default_rng(9)
    pts = rng.uniform(-40, 40, (4000, 3))
    cloud = build_cloud(pts, None, tol=TOL, margin=0.0)
    l0, l1 = cloud.levels
    for _ in range(20):
        C = rng.uniform(-50, 50, 3)
        r = float(rng.uniform(1, 30))
        want = np.sort(np.asarray(l0.tree.query_ball_point(C, r), np.int64))
        np.testing.assert_array_equal(within(l0.centres, C, r), want)
        want1 = np.sort(np.asarray(l1.tree.query_ball_point(C, r), np.int64))
        got1 = within2(l0.centres, l0.offsets, l0.children, l1.centres, C, r + l0.max_radius, r)
        np.testing.assert_array_equal(got1, want1)
