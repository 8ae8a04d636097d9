"""Holder and shank collisions: boxes in the way, near misses, thin plates between poses."""

import numpy as np
import pytest
import trimesh
from scipy.spatial import cKDTree

from sculptcam.geometry.cutter import Cutter, HolderSegment
from sculptcam.verify.collide import (
    SHANK,
    _hits,
    holder_collisions,
    mesh_surface_points,
    point_tree,
    segment_collisions,
)

# holder: radius 8 over z 20…50, radius 15 over z 50…90
CUTTER = Cutter(
    radius=3.0,
    corner_radius=3.0,
    length=20.0,
    holder=(HolderSegment(8.0, 30.0), HolderSegment(15.0, 40.0)),
)


def naive_depths(cutter, tip, axis, points, clearance=0.0):
    """Per point: (depth, segment) by the definition, one point at a time."""
    out = []
    z_base = cutter.length
    segs = []
    for h in cutter.holder:
        segs.append((h.radius + clearance, z_base - clearance, z_base + h.length + clearance))
        z_base += h.length
    for x in points:
        w = x - tip
        z = w @ axis
        rho = np.linalg.norm(w - z * axis)
        best = (-np.inf, None)
        for i, (r, a, b) in enumerate(segs):
            if not (rho <= r and a <= z <= b):
                continue
            faces = [r - rho]
            if i == 0 or rho > segs[i - 1][0]:
                faces.append(z - a)
            if i == len(segs) - 1 or rho > segs[i + 1][0]:
                faces.append(b - z)
            d = min(faces)
            if d > best[0]:
                best = (d, i)
        out.append(best)
    return out


def vertical_pass(x0, x1, n):
    xs = np.linspace(x0, x1, n)
    tips = np.stack([xs, np.zeros(n), np.zeros(n)], axis=1)
    return tips, np.tile([0.0, 0.0, 1.0], (n, 1))


def test_mesh_surface_points_cover_the_surface():
    rng = np.random.default_rng(11)
    mesh = trimesh.creation.icosphere(subdivisions=1, radius=10.0)
    mesh.apply_transform(trimesh.transformations.scale_matrix(1.7, direction=[1, 0, 0]))
    s = 0.8
    pts = mesh_surface_points(mesh, s)
    probe, _ = trimesh.sample.sample_surface(mesh, 4000, seed=rng.integers(1 << 31))
    d, _ = cKDTree(pts).query(probe)
    assert d.max() <= s / np.sqrt(3) + 1e-12
    assert d.max() > 0.2 * s  # the bound is not vacuous at this spacing
    # every sample lies on the surface: on a box, on one of its faces
    half = np.array([1.5, 2.0, 2.5])
    bp = mesh_surface_points(trimesh.creation.box(extents=2 * half), 0.3)
    assert np.all(np.abs(bp) <= half + 1e-12)
    assert np.all(np.any(np.isclose(np.abs(bp), half, atol=1e-12), axis=1))


def test_holder_through_a_box_is_found_at_the_right_pose():
    tips, axes = vertical_pass(0.0, 60.0, 121)  # x every 0.5 mm
    k = 60  # the pose at x = 30
    box = trimesh.creation.box(extents=(4.0, 4.0, 4.0))
    box.apply_translation([30.0, 0.0, 35.0])  # inside holder segment 0 at pose k
    pts = mesh_surface_points(box, 0.25)
    hits = holder_collisions(CUTTER, tips, axes, pts)
    poses = {h["pose"] for h in hits}
    assert k in poses and all(h["segment"] == 0 and h["depth"] > 0 for h in hits)
    # poses whose axis passes through the box see its top face right at the
    # axis: depth close to the full radius 8
    assert max(h["depth"] for h in hits) > 8.0 - 0.25
    # against the naive twin: the same poses, deepest points, depths and counts
    for i in range(0, tips.shape[0], 3):
        nd = naive_depths(CUTTER, tips[i], axes[i], pts)
        inside = [(d, j, seg) for j, (d, seg) in enumerate(nd) if d >= 0]
        rec = [h for h in hits if h["pose"] == i]
        if not inside:
            assert not rec
            continue
        assert len(rec) == 1 and rec[0]["count"] == len(inside)
        d_best = max(d for d, _, _ in inside)
        assert rec[0]["depth"] == pytest.approx(d_best, abs=1e-12)
        assert nd[rec[0]["point"]][0] == pytest.approx(d_best, abs=1e-12)
    # the box is within the radius 8 of the axis for |x - 30| < 10 (poses 41…79);
    # at poses 40 and 80 it touches exactly and rounding decides
    assert set(range(41, 80)) <= poses <= set(range(40, 81))


def test_holder_grazing_a_box_at_one_pose_has_its_depth():
    tips, axes = vertical_pass(0.0, 60.0, 13)  # x every 5 mm
    box = trimesh.creation.box(extents=(1.0, 1.0, 1.0))
    box.apply_translation([30.0, 7.6, 35.0])  # face y = 7.1, 0.9 inside the radius 8
    pts = mesh_surface_points(box, 0.25)  # the face centre is a sample
    hits = holder_collisions(CUTTER, tips, axes, pts)
    assert [h["pose"] for h in hits] == [6]
    assert hits[0]["depth"] == pytest.approx(0.9, abs=1e-12)
    assert np.allclose(pts[hits[0]["point"]][:2], [30.0, 7.1])  # on the nearest line


def test_holder_clear_by_a_tenth_is_not_reported():
    tips, axes = vertical_pass(0.0, 60.0, 121)
    box = trimesh.creation.box(extents=(20.0, 4.0, 20.0))
    box.apply_translation([30.0, 8.1 + 2.0, 35.0])  # face at y = 8.1, z 25…45
    pts = mesh_surface_points(box, 0.25)
    assert holder_collisions(CUTTER, tips, axes, pts) == []
    # a clearance of 0.2 mm is violated by 0.1 mm on the face
    hits = holder_collisions(CUTTER, tips, axes, pts, clearance=0.2)
    assert hits and all(h["segment"] == 0 for h in hits)
    assert max(h["depth"] for h in hits) == pytest.approx(0.1, abs=1e-9)
    # the moves between those poses are clear as well
    assert segment_collisions(CUTTER, tips, axes, pts, tol=0.04) == []


def test_tilted_holder_and_its_upper_segment():
    # axis tilted 30° toward +x; a point on the axis at height 70 lies in segment 1
    lam = np.radians(30.0)
    axis = np.array([np.sin(lam), 0.0, np.cos(lam)])
    tip = np.array([1.0, 2.0, 3.0])
    e = np.array([0.0, 1.0, 0.0])
    pts = np.array([tip + 70.0 * axis + 14.0 * e, tip + 70.0 * axis + 15.5 * e, tip + 19.0 * axis])
    hits = holder_collisions(CUTTER, tip[None], axis[None], pts)
    assert len(hits) == 1 and hits[0]["segment"] == 1 and hits[0]["point"] == 0
    assert hits[0]["depth"] == pytest.approx(1.0, abs=1e-12)
    # the body below the holder is only checked when asked for
    shank = holder_collisions(CUTTER, tip[None], axis[None], pts, shank_from=10.0)
    assert {h["segment"] for h in shank} == {1, SHANK}
    body = [h for h in shank if h["segment"] == SHANK][0]
    assert body["point"] == 2 and body["depth"] == pytest.approx(3.0, abs=1e-12)


def test_segment_through_a_thin_plate_between_clear_poses():
    plate = trimesh.creation.box(extents=(0.5, 30.0, 10.0))
    plate.apply_translation([50.0, 0.0, 35.0])  # x 49.75…50.25, z 30…40
    pts = mesh_surface_points(plate, 0.5)
    tips, axes = vertical_pass(40.0, 60.0, 2)  # holder spans x ±8 around each tip
    assert holder_collisions(CUTTER, tips, axes, pts) == []
    hits = segment_collisions(CUTTER, tips, axes, pts, tol=0.1)
    assert len(hits) == 1
    h = hits[0]
    assert h["move"] == 0 and h["segment"] == 0 and h["depth"] > 7.0
    assert abs(h["s"] - 0.5) < 0.02  # deepest with the axis through the plate
    # a rapid that turns the axis: tips clear, axis sweeps through the plate
    tips2 = np.array([[50.0, 0.0, -10.0], [50.0, 0.0, -10.0]])
    a0 = np.array([np.sin(0.6), 0.0, np.cos(0.6)])
    a1 = np.array([-np.sin(0.6), 0.0, np.cos(0.6)])
    axes2 = np.stack([a0, a1])
    assert holder_collisions(CUTTER, tips2, axes2, pts) == []
    hits2 = segment_collisions(CUTTER, tips2, axes2, pts, tol=0.2)
    assert hits2 and hits2[0]["move"] == 0 and abs(hits2[0]["s"] - 0.5) < 0.05


def test_segment_sampling_never_misses_a_touch():
    # a point grazed 1 nm deep by the holder wall at one instant of a long move, far
    # less than the sampling tolerance: it is still reported
    rng = np.random.default_rng(5)
    tried = 0
    checked = 0
    while checked < 20 and tried < 500:
        tried += 1
        p0 = rng.uniform(-5, 5, 3)
        p1 = p0 + rng.uniform(-20, 20, 3)
        a0 = rng.normal(size=3) * 0.2 + [0, 0, 1]
        a1 = rng.normal(size=3) * 0.2 + [0, 0, 1]
        tips = np.stack([p0, p1])
        axes = np.stack([a0 / np.linalg.norm(a0), a1 / np.linalg.norm(a1)])
        # a point just inside the side wall of segment 0 at fraction s of the move
        s = rng.uniform(0.2, 0.8)
        tm = p0 + s * (p1 - p0)
        ang = np.arccos(np.clip(axes[0] @ axes[1], -1, 1))  # slerp, as the machine moves
        am = (np.sin((1 - s) * ang) * axes[0] + np.sin(s * ang) * axes[1]) / np.sin(ang)
        # on the wall where it moves tangentially (normal velocity zero): a graze
        omega = np.cross(axes[0], axes[1]) / np.sin(ang) * ang
        vel = (p1 - p0) + np.cross(omega, 35.0 * am)
        side = np.cross(am, vel)
        side /= np.linalg.norm(side)
        q = tm + 35.0 * am + (8.0 - 1e-6) * side
        if holder_collisions(CUTTER, tips, axes, q[None]):
            continue  # touched at an end pose: not the case under test
        hits = segment_collisions(CUTTER, tips, axes, q[None], tol=0.02)
        assert hits and hits[0]["move"] == 0 and hits[0]["depth"] > -0.02
        checked += 1
    assert checked == 20


def test_no_holder_no_hits_and_validation():
    bare = Cutter(3.0, 1.0, 20.0)
    tips, axes = vertical_pass(0.0, 1.0, 2)
    assert holder_collisions(bare, tips, axes, np.array([[0.0, 0.0, 25.0]])) == []
    with pytest.raises(ValueError, match="tol"):
        segment_collisions(CUTTER, tips, axes, np.zeros((1, 3)), tol=0.0)
    with pytest.raises(ValueError, match="spacing"):
        mesh_surface_points(trimesh.creation.box(), 0.0)


def random_scene(rng, n_poses):
    """Surface samples of random boxes and spheres plus clutter, and wandering poses."""
    parts = []
    for _ in range(3):
        box = trimesh.creation.box(extents=rng.uniform(5.0, 40.0, 3))
        box.apply_translation(rng.uniform(-20.0, 20.0, 3) + [0.0, 0.0, 40.0])
        parts.append(mesh_surface_points(box, rng.uniform(0.4, 1.2)))
    ball = trimesh.creation.icosphere(subdivisions=2, radius=rng.uniform(5.0, 15.0))
    ball.apply_translation(rng.uniform(-10.0, 10.0, 3) + [0.0, 0.0, 50.0])
    parts.append(mesh_surface_points(ball, 0.8))
    parts.append(rng.uniform([-40, -40, 0], [40, 40, 100], (3000, 3)))
    pts = np.vstack(parts)
    tips = np.cumsum(rng.normal(scale=1.5, size=(n_poses, 3)), axis=0) + [0.0, 0.0, 10.0]
    axes = rng.normal(size=(n_poses, 3)) * 0.4 + [0.0, 0.0, 1.0]
    axes /= np.linalg.norm(axes, axis=1)[:, None]
    return pts, tips, axes


def assert_same_records(got, want, pts, keys):
    """Equal records; the deepest point may differ only between coincident samples
    (shared mesh edges repeat a point up to rounding, which then decides the tie)."""
    assert [tuple(h[k] for k in keys) for h in got] == [tuple(h[k] for k in keys) for h in want]
    np.testing.assert_allclose(
        [h["depth"] for h in got], [h["depth"] for h in want], rtol=0, atol=1e-12
    )
    for g, w in zip(got, want, strict=True):
        assert np.linalg.norm(pts[g["point"]] - pts[w["point"]]) < 1e-9


CUTTERS = [
    CUTTER,
    Cutter(3.0, 0.0, 15.0, holder=(HolderSegment(5.0, 10.0),)),  # flat end, one segment
    Cutter(
        4.0,
        1.0,
        25.0,
        holder=(HolderSegment(6.0, 8.0), HolderSegment(4.0, 5.0), HolderSegment(12.0, 30.0)),
    ),  # a neck narrower than the segment below it: step faces both ways
]


@pytest.mark.parametrize("shank_from", [None, 0.0, 8.0])
@pytest.mark.parametrize("cutter", CUTTERS, ids=["two", "flat", "neck"])
@pytest.mark.slow
def test_compiled_holder_check_equals_numpy(cutter, shank_from):
    # the tree walk decides whole nodes at once; the per-point reference tests
    # every point: same records (pose, segment, count, deepest point and depth)
    rng = np.random.default_rng(31)
    pts, tips, axes = random_scene(rng, 150)
    for clearance in (0.0, 0.3):
        kw = {"clearance": clearance, "shank_from": shank_from}
        got = holder_collisions(cutter, tips, axes, pts, **kw)
        want = holder_collisions(cutter, tips, axes, pts, kernel="numpy", **kw)
        assert_same_records(got, want, pts, ("pose", "segment", "count"))
        assert len(want) > 20 and max(h["count"] for h in want) > 100  # many hits, deep ones
        # a prebuilt tree gives the same records
        tree = point_tree(pts)
        assert holder_collisions(cutter, tips, axes, pts, tree=tree, **kw) == got


@pytest.mark.slow
def test_buried_holder_counts_every_point():
    # a holder deep inside a dense box at every pose: counts are the plain
    # per-pose test of every point (naive_depths), however many points are inside
    box = trimesh.creation.box(extents=(80.0, 80.0, 30.0))
    box.apply_translation([0.0, 0.0, 45.0])  # z 30…60: holder segment 0 buried
    pts = mesh_surface_points(box, 0.5)
    pts = np.vstack(
        [pts, np.random.default_rng(4).uniform([-40, -40, 30], [40, 40, 60], (8000, 3))]
    )
    tips, axes = vertical_pass(-20.0, 20.0, 5)
    axes[::2] = [np.sin(0.2), 0.0, np.cos(0.2)]
    hits = holder_collisions(CUTTER, tips, axes, pts)
    for i in range(tips.shape[0]):
        nd = naive_depths(CUTTER, tips[i], axes[i], pts)
        for seg in (0, 1):
            inside = [d for d, s in nd if d >= 0 and s == seg]
            rec = [h for h in hits if h["pose"] == i and h["segment"] == seg]
            assert len(rec) == (1 if inside else 0)
            if inside:
                assert rec[0]["count"] == len(inside) and len(inside) > 500
                assert rec[0]["depth"] == pytest.approx(max(inside), abs=1e-12)


@pytest.mark.slow
def test_compiled_segment_check_equals_numpy():
    rng = np.random.default_rng(17)
    pts, tips, axes = random_scene(rng, 25)
    for cutter in CUTTERS[:2]:
        got = segment_collisions(cutter, tips, axes, pts, tol=0.3, shank_from=0.0)
        want = segment_collisions(cutter, tips, axes, pts, tol=0.3, shank_from=0.0, kernel="numpy")
        assert_same_records(got, want, pts, ("move", "segment", "count", "s"))
        assert len(want) > 10
    with pytest.raises(ValueError, match="kernel"):
        holder_collisions(CUTTER, tips, axes, pts, kernel="fast")


def test_compiled_holder_check_in_chunks_of_poses():
    rng = np.random.default_rng(3)
    pts, tips, axes = random_scene(rng, 60)
    whole = _hits(CUTTER, tips, axes, pts, None, 0.1, 0.0, "compiled")
    parts = _hits(CUTTER, tips, axes, pts, None, 0.1, 0.0, "compiled", chunk=7)
    assert whole[0].size > 20
    for a, b in zip(whole, parts, strict=True):
        np.testing.assert_array_equal(a, b)
