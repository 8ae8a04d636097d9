"""A-map core: closed-form scenes, the fast map against its brute-force twin."""

import dataclasses

import numpy as np
import pytest
from scenes import CUTTER, TOL, plane_samples, random_scene, trough_samples, wall_points
from twins.amap_brute import brute_reasons

from sculptcam.amap.amap import (
    BOUND_NAMES,
    GC,
    LG,
    ML,
    RG,
    _reasons,
    bounds,
    compute_amap,
    load_amap,
    make_scene,
    save_amap,
)
from sculptcam.amap.collision import have_compiled
from sculptcam.amap.gouge import curvature_tolerance, lg_mask, lg_min_tilt_trough
from sculptcam.geometry.cutter import Cutter, HolderSegment
from sculptcam.job import AmapSettings


def reasons(samples, index, cutter, settings, tilt=(0.0, 100.0), obstacles=None, margin=0.0,
            compiled=None):  # fmt: skip
    scene = make_scene(
        cutter, settings, samples.points, obstacles, tol=TOL, margin=margin, compiled=compiled
    )
    sub = samples.subset(index)
    kt = curvature_tolerance(cutter, TOL)
    return scene, _reasons(scene, sub.points, sub.frames, sub.k_max, sub.k_min, tilt, kt)


def test_bounds_of_a_non_interval_feasible_set():
    lam = np.arange(6.0)
    r = np.array(
        [
            [LG, 0, 0, GC, 0, 0],  # run 1–2, then GC; a second run after it
            [0, 0, 0, 0, 0, 0],  # all feasible
            [LG, LG, RG, LG, ML, LG],  # empty: most frequent constraint
            [0, RG, 0, 0, 0, ML],  # λ = 0 alone (flat bottom), then RG
        ]
    )
    lmin, lmax, bmin, bmax = bounds(r, lam)
    np.testing.assert_array_equal(lmin[[0, 1, 3]], [1, 0, 0])
    np.testing.assert_array_equal(lmax[[0, 1, 3]], [2, 5, 0])
    assert np.isnan(lmin[2]) and np.isnan(lmax[2])
    names = [(BOUND_NAMES[a], BOUND_NAMES[b]) for a, b in zip(bmin, bmax, strict=True)]
    assert names == [("LG", "GC"), ("none", "max_tilt"), ("LG", "LG"), ("none", "RG")]


def test_plane_without_obstacles_is_the_machine_and_max_tilt_map():
    smp = plane_samples(80, 80, 41, 41)
    centre = [20 * 41 + 20, 5 * 41 + 30]
    settings = AmapSettings(36, 2.0, 70.0)
    scene, r = reasons(smp, centre, CUTTER, settings)
    assert np.degrees(scene.lam[-1]) == pytest.approx(70.0)
    assert (r == 0).all()
    lmin, lmax, bmin, bmax = bounds(r, scene.lam_deg)
    assert (lmin == 0).all() and (lmax == 70).all()
    assert {BOUND_NAMES[c] for c in bmin.ravel()} == {"none"}
    assert {BOUND_NAMES[c] for c in bmax.ravel()} == {"max_tilt"}
    # A machine that tilts only 30° from +Z bounds every bin at 30° (ML).
    _, r = reasons(smp, centre, CUTTER, settings, tilt=(0.0, 30.0))
    lmin, lmax, _, bmax = bounds(r, scene.lam_deg)
    assert (lmax == 30).all() and {BOUND_NAMES[c] for c in bmax.ravel()} == {"ML"}


def test_tilted_plane_ml_matches_the_axis_angle_to_z():
    smp = plane_samples(60, 60, 31, 31)
    tilt = np.radians(25.0)
    rot = np.array([[1, 0, 0], [0, np.cos(tilt), -np.sin(tilt)], [0, np.sin(tilt), np.cos(tilt)]])
    smp = dataclasses.replace(
        smp, points=smp.points @ rot.T, normals=smp.normals @ rot.T, frames=smp.frames @ rot.T
    )
    settings = AmapSettings(24, 3.0, 90.0)
    scene, r = reasons(smp, [15 * 31 + 15], CUTTER, settings, tilt=(0.0, 50.0))
    from sculptcam.geometry.cutter import axis_from_posture

    axes = axis_from_posture(smp.frames[15 * 31 + 15], scene.lam[None, :], scene.theta[:, None])
    angle = np.degrees(np.arccos(np.clip(axes[..., 2], -1, 1)))
    np.testing.assert_array_equal(r[0] == ML, angle > 50 + 1e-9)
    assert ((r[0] == 0) | (r[0] == ML)).all()


def test_concave_cylinder_lg_across_the_tilt_and_rg_along_the_curve():
    rho = 40.0
    smp = trough_samples(rho, 60.0, 80.0, 61, 81)
    i = 30 * 81 + 40  # the bottom line, mid-length
    settings = AmapSettings(72, 1.0, 90.0)
    scene, r = reasons(smp, [i], CUTTER, settings)
    lam = scene.lam_deg
    lmin, _, bmin, _ = bounds(r, lam)
    along_axis, along_curve = 18, 0  # θ = 90° (Y_L = −X: the axis), θ = 0° (X_L: the curve)
    lg_only = lg_mask(CUTTER, smp.k_max[[i]], smp.k_min[[i]], scene.lam, scene.theta,
                      curvature_tolerance(CUTTER, TOL))[0]  # fmt: skip
    # Along the axis: local gouging, sin λ = R'/(ρ − r_f), found by the LG test itself.
    expect = np.degrees(lg_min_tilt_trough(CUTTER, rho))
    first_lg = lam[np.argmax(lg_only[along_axis] & (lam > 0))]
    assert expect - 1.0 <= first_lg <= expect + 1.0
    assert abs(lmin[0, along_axis] - expect) <= 1.0
    assert BOUND_NAMES[bmin[0, along_axis]] == "LG"
    # Along the curve: the LG test passes at every λ > 0; the heel (rear gouging) bounds it.
    assert lg_only[along_curve, 1:].all()
    heel = np.degrees(np.arcsin(CUTTER.torus_radius / rho))
    assert abs(lmin[0, along_curve] - heel) <= 1.5
    assert BOUND_NAMES[bmin[0, along_curve]] == "RG"
    assert (r[0, along_curve, 1 : int(lmin[0, along_curve])] == RG).all()


def wall_lambda_max(cutter, distance, margin, lam_deg):
    """Largest grid λ at which no tool cylinder corner reaches a wall ``distance`` ahead."""
    Rp, r = cutter.torus_radius, cutter.corner_radius
    spans = [(cutter.radius, r, cutter.length)]
    z = cutter.length
    for h in cutter.holder:
        spans.append((h.radius, z, z + h.length))
        z += h.length
    lam = np.radians(lam_deg)
    reach = np.zeros_like(lam)
    for rad, _, z1 in spans:
        # Front top corner of each cylinder, turned about the tube centre: a' = ρ − R', c' = z1 − r.
        reach = np.maximum(reach, (rad - Rp) * np.cos(lam) + (z1 - r) * np.sin(lam))
    ok = reach < distance - margin
    return lam_deg[ok].max()


def test_plane_beside_a_wall_gives_the_lambda_max_of_the_radii():
    smp = plane_samples(40, 40, 41, 41)
    margin = 0.3
    wall = wall_points(45.0, (-40, 80), (-5, 90), 0.5)
    settings = AmapSettings(72, 1.0, 90.0)
    scene, r = reasons(smp, [20 * 41 + 20, 30 * 41 + 20], CUTTER, settings, obstacles=wall,
                       margin=margin)  # fmt: skip
    lam = scene.lam_deg
    lmin, lmax, bmin, bmax = bounds(r, lam)
    for row, x in ((0, 20.0), (1, 30.0)):
        # θ = 0 tilts toward +X, the wall (C sits r_f above P: same x).
        assert lmax[row, 0] == wall_lambda_max(CUTTER, 45.0 - x, margin, lam)
        assert BOUND_NAMES[bmax[row, 0]] == "GC"
    # Tilting away from the wall (θ = 180°): the tip jumps R − r_f toward the wall as
    # soon as λ > 0. At x = 20 the holder stays clear (20 + 5.5 + 10 < 45 − margin) and
    # the run reaches the end of the grid; at x = 30 it does not, so only λ = 0 is free.
    assert lmax[0, 36] == 90.0 and BOUND_NAMES[bmax[0, 36]] == "max_tilt"
    assert 30 + CUTTER.torus_radius + 10.0 > 45.0 - margin
    assert lmax[1, 36] == 0.0 and BOUND_NAMES[bmax[1, 36]] == "GC"


def compare_with_brute(fast, brute):
    """Fast never feasible where the twin rejects; other differences next to a boundary only."""
    fast_ok, brute_ok = fast == 0, brute == 0
    assert not (fast_ok & ~brute_ok).any(), "fast map allows a posture the reference rejects"
    edge = np.zeros_like(brute_ok)
    edge[..., 1:] |= brute_ok[..., 1:] != brute_ok[..., :-1]
    edge[..., :-1] |= brute_ok[..., 1:] != brute_ok[..., :-1]
    assert not ((fast_ok != brute_ok) & ~edge).any()
    return int((fast_ok != brute_ok).sum())


KERNELS = [False, True] if have_compiled() else [False]


@pytest.mark.parametrize("compiled", KERNELS, ids=lambda c: "compiled" if c else "numpy")
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_fast_map_agrees_with_brute_force_on_random_scenes(seed, compiled):
    smp, cutter, obst, margin = random_scene(seed)
    settings = AmapSettings(24, 3.0, 90.0)
    rng = np.random.default_rng(100 + seed)
    index = rng.choice(smp.m, 3, replace=False)
    scene, fast = reasons(smp, index, cutter, settings, obstacles=obst, margin=margin,
                          compiled=compiled)  # fmt: skip
    brute = brute_reasons(
        smp.subset(index), cutter, scene.theta_deg, scene.lam_deg, (0.0, 100.0),
        smp.points, obst, tol=TOL, margin=margin,
    )  # fmt: skip
    assert compare_with_brute(fast, brute) == 0
    # The scene is not trivial: several constraints are active.
    assert len({int(c) for c in np.unique(brute)} - {0}) >= 2


def test_compute_amap_is_independent_of_workers_and_round_trips(tmp_path):
    smp = trough_samples(30.0, 40.0, 90.0, 12, 10)
    settings = AmapSettings(12, 5.0, 90.0)
    one = compute_amap(smp, CUTTER, settings, (0.0, 100.0), workers=1, chunk=16)
    two = compute_amap(smp, CUTTER, settings, (0.0, 100.0), workers=2, chunk=16)
    np.testing.assert_array_equal(one.feasible, two.feasible)
    np.testing.assert_array_equal(one.bound_max, two.bound_max)
    path = save_amap(tmp_path / "amap.npz", one)
    back = load_amap(path)
    np.testing.assert_array_equal(back.feasible, one.feasible)
    np.testing.assert_array_equal(back.lambda_min_deg, one.lambda_min_deg)
    assert back.bound_names == BOUND_NAMES
    with np.load(path) as data:
        assert data["feasible"].dtype == np.uint8
        assert data["feasible"].shape == (smp.m, 12, (one.lambda_deg.size + 7) // 8)
        assert data["bound_min"].dtype == np.int8


def test_the_amap_file_is_the_same_for_one_two_and_three_workers(tmp_path):
    smp = trough_samples(30.0, 40.0, 90.0, 12, 10)
    settings = AmapSettings(12, 5.0, 90.0)
    files = []
    for workers in (1, 2, 3):
        amap = compute_amap(smp, CUTTER, settings, (0.0, 100.0), workers=workers, chunk=16)
        files.append(save_amap(tmp_path / f"amap{workers}.npz", amap).read_bytes())
    assert files[0] == files[1] == files[2]


@pytest.mark.parametrize("compiled", KERNELS, ids=lambda c: "compiled" if c else "numpy")
def test_refinement_points_find_thin_rear_gouges_and_match_the_twin(compiled):
    """A coarse trough grid misses heel interference that a 3× finer grid finds."""
    coarse = trough_samples(20.0, 30.0, 100.0, 11, 9)
    fine = trough_samples(20.0, 30.0, 100.0, 31, 25)
    settings = AmapSettings(24, 1.0, 30.0)
    cutter = Cutter(5.0, 0.5, 30.0)
    index = [5 * 9 + 4, 4 * 9 + 3]
    kt = curvature_tolerance(cutter, TOL)
    sub = coarse.subset(index)
    out = {}
    for name, refine in (("plain", None), ("refined", fine.points)):
        scene = make_scene(cutter, settings, coarse.points, None, tol=TOL, margin=0.0,
                           refine_points=refine, compiled=compiled)  # fmt: skip
        out[name] = _reasons(scene, sub.points, sub.frames, sub.k_max, sub.k_min, (0, 100), kt)
        brute = brute_reasons(sub, cutter, scene.theta_deg, scene.lam_deg, (0.0, 100.0),
                              coarse.points, tol=TOL, refine_points=refine)  # fmt: skip
        assert compare_with_brute(out[name], brute) == 0
    more = (out["refined"] == RG) & (out["plain"] == 0)
    assert more.any()
    assert not ((out["refined"] == 0) & (out["plain"] != 0)).any()


def test_merged_spans_join_a_holder_and_spindle_of_one_radius():
    from sculptcam.amap.collision import box_inside, merged_spans, tool_rects

    tool = Cutter(6.0, 0.5, 35.0, (HolderSegment(10.0, 30.0), HolderSegment(12.0, 5.0)))
    tool = tool.with_spindle(200.0)  # radius 12, on top of the 12 mm segment
    assert merged_spans(tool) == [(10.0, 35.0, 65.0), (12.0, 65.0, 270.0)]
    assert [(rc.radius, rc.c0, rc.c1) for rc in tool_rects(tool)] == [
        (6.0, 0.0, 34.5), (10.0, 34.5, 64.5), (12.0, 64.5, 269.5)
    ]  # fmt: skip
    # A point on the seam, well inside the radius, is inside the solid tool even
    # when the cylinders are shrunk by a gouge tolerance.
    assert box_inside(tool, np.array([11.0]), np.array([70.0]), -1e-3).all()
    seam = 35.0 + 30.0 + 5.0
    assert box_inside(tool, np.array([11.0]), np.array([seam]), -1e-3).all()
    assert not box_inside(tool, np.array([11.0]), np.array([seam + 300.0]), -1e-3).any()


@pytest.mark.parametrize("compiled", KERNELS, ids=lambda c: "compiled" if c else "numpy")
@pytest.mark.parametrize("seed", [3, 4])
def test_tool_with_spindle_agrees_with_brute_force(seed, compiled):
    """A holder and a spindle of one radius (one cylinder in the kernel) against the twin."""
    smp, cutter, obst, margin = random_scene(seed)
    cutter = cutter.with_spindle(80.0)
    settings = AmapSettings(24, 3.0, 90.0)
    rng = np.random.default_rng(200 + seed)
    index = rng.choice(smp.m, 3, replace=False)
    scene, fast = reasons(smp, index, cutter, settings, obstacles=obst, margin=margin,
                          compiled=compiled)  # fmt: skip
    brute = brute_reasons(
        smp.subset(index), cutter, scene.theta_deg, scene.lam_deg, (0.0, 100.0),
        smp.points, obst, tol=TOL, margin=margin,
    )  # fmt: skip
    assert compare_with_brute(fast, brute) == 0
    assert (brute == GC).any()


def test_cloud_is_stored_cluster_by_cluster_and_order_does_not_matter():
    from sculptcam.amap.collision import build_cloud

    smp, cutter, obst, margin = random_scene(5)
    cloud = build_cloud(smp.points, obst, tol=TOL, margin=margin)
    # The points are a permutation of the input, each kind kept.
    assert cloud.points.shape[0] == smp.m + len(obst)
    assert cloud.obstacle.sum() == len(obst)
    got = np.sort(cloud.points[~cloud.obstacle].view("f8,f8,f8"), axis=0)
    want = np.sort(np.ascontiguousarray(smp.points).view("f8,f8,f8"), axis=0)
    np.testing.assert_array_equal(got, want)
    coarse, fine = cloud.levels
    # Members of a fine cluster and the children of a coarse one are consecutive.
    np.testing.assert_array_equal(fine.children, np.arange(cloud.points.shape[0]))
    np.testing.assert_array_equal(coarse.children, np.arange(fine.centres.shape[0]))
    for lv, below in ((fine, cloud.points), (coarse, fine.centres)):
        for c in range(lv.centres.shape[0]):
            kids = below[lv.children[lv.offsets[c] : lv.offsets[c + 1]]]
            assert np.linalg.norm(kids - lv.centres[c], axis=1).max() <= lv.radii[c] + 1e-9
    # The maps do not depend on the order the points come in.
    settings = AmapSettings(24, 3.0, 90.0)
    index = np.random.default_rng(5).choice(smp.m, 3, replace=False)
    perm = np.random.default_rng(6).permutation(smp.m)
    shuffled = dataclasses.replace(smp, points=smp.points[perm])
    _, a = reasons(smp, index, cutter, settings, obstacles=obst, margin=margin)
    sub = smp.subset(index)
    scene = make_scene(cutter, settings, shuffled.points, obst[::-1], tol=TOL, margin=margin)
    b = _reasons(scene, sub.points, sub.frames, sub.k_max, sub.k_min, (0.0, 100.0),
                 curvature_tolerance(cutter, TOL))  # fmt: skip
    np.testing.assert_array_equal(a, b)
