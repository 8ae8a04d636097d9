"""The link sweeps' cell culling against plain twins that test every sample at every pose.

The culled sweeps must give the same floats, to the bit, and the same low-link
verdicts, on seeded random scenes, on the sample machine and on one with a
shifted C centre and reversed axis directions.
"""

import dataclasses
import math
import sys
from pathlib import Path

import numpy as np
import pytest

from sculptcam.geometry.cells import Cells
from sculptcam.machine.kinematics import joints_from_angles
from sculptcam.machine.setup import ClearancePoints
from sculptcam.postproc import lowlink, sweeps
from sculptcam.postproc.sweeps import _profile_height, _segment_distance, formula_z

sys.path.insert(0, str(Path(__file__).parent))
from rs274.helpers import machine  # noqa: E402

M = machine()


def _reversed():
    """xyzac-trt with the C centre off machine zero and every axis direction reversed."""
    axes = tuple(dataclasses.replace(a, direction=-a.direction) for a in M.axes)
    return dataclasses.replace(M, rot_point=(7.0, -4.0, 3.0), axes=axes)


MACHINES = [M, _reversed()]


# ---------------------------------------------------------------------------
# the plain twins (every sample at every pose), chunked by ``chunk`` point-poses


def _plain_rotation_sweep(machine, scene, origin, xy, q_from, q_to, known_xy=True, chunk=None):
    """`sweeps.rotation_sweep` without its culling: every sample at every pose of the turn.

    The poses and the samples' motion are the sweep's own (`sweeps._turn`,
    `sweeps.turn_motion`: not what is tested); each sample's need at each pose
    is taken over the whole (sample, pose) array, masked where the tool is too
    far, in chunks of ``chunk`` point-poses as the sweep takes them (a chunk of
    one pose is another BLAS routine).
    """
    chunk = sweeps.LINK_CHUNK if chunk is None else chunk
    profile = scene.profile or ((0.0, float(scene.radius)),)
    pts = scene.points
    sigma, rho = float(scene.spacing), float(scene.radius)
    step, rot, shift = sweeps._turn(machine, q_from, q_to)
    rel, mu = sweeps.turn_motion(machine, pts, origin, step)
    tool = np.asarray(xy, dtype=float) * np.asarray(machine.directions, dtype=float)[:2]
    best = -np.inf
    per = max(1, chunk // max(1, len(pts)))
    for i0 in range(0, len(rot), per):
        rt, sh = rot[i0 : i0 + per], shift[i0 : i0 + per]
        z = rel @ rt[:, 2, :].T + sh[:, 2]  # (points, poses)
        pad = np.broadcast_to((sigma + mu)[:, None], z.shape)
        if not known_xy:
            best = max(best, float((z + pad).max()))
            continue
        x = rel @ rt[:, 0, :].T + (sh[:, 0] - tool[0])
        y = rel @ rt[:, 1, :].T + (sh[:, 1] - tool[1])
        d2 = x * x + y * y
        need = z + pad - _profile_height(profile, np.sqrt(d2), pad)
        best = max(best, float(np.where(d2 < (rho + pad) ** 2, need, -np.inf).max()))
    return best


def _plain_traverse_sweep(machine, scene, origin, q, xy0, xy1):
    profile = scene.profile or ((0.0, float(scene.radius)),)
    scene = scene.fine if scene.fine is not None else scene
    pts = scene.points
    sigma, rho = float(scene.spacing), float(scene.radius)
    sign = np.asarray(machine.directions, dtype=float)
    j = joints_from_angles(machine, pts, q[3], q[4], origin)
    p0 = np.asarray(xy0, dtype=float) * sign[:2]
    p1 = np.asarray(xy1, dtype=float) * sign[:2]
    dist = _segment_distance(j[:, :2] * sign[:2], p0, p1)
    near = dist < rho + sigma
    if not near.any():
        return -np.inf
    z = formula_z(machine, j)[near]
    return float((z + sigma - _profile_height(profile, dist[near], sigma)).max())


def _plain_low_link_clear(machine, scene, origin, q_from, q_to, clearance):
    profile = scene.profile or ((0.0, float(scene.radius)),)
    scene = scene.fine if scene.fine is not None else scene
    sign = np.asarray(machine.directions, dtype=float)
    lift = np.r_[0.0, 0.0, clearance * sign[2], 0.0, 0.0]  # both ends raised by the clearance
    a, b = np.asarray(q_from, dtype=float) + lift, np.asarray(q_to, dtype=float) + lift
    sigma, rho = float(scene.spacing), float(scene.radius)
    r = np.asarray(machine.rot_point, dtype=float)
    d = np.array([0.0, machine.y_offset, machine.z_offset])
    travel = float(np.linalg.norm(b[:3] - a[:3]))
    turn = abs(b[3] - a[3]) + abs(b[4] - a[4])
    pts = scene.points
    reach = np.linalg.norm(pts + np.asarray(origin, dtype=float) - r, axis=1)
    reach += float(np.linalg.norm(d))
    j0 = joints_from_angles(machine, pts, a[3], a[4], origin)[:, :3] * sign[:3]
    t0 = a[:3] * sign[:3]
    motion = travel + turn * reach
    near = np.hypot(j0[:, 0] - t0[0], j0[:, 1] - t0[1]) < rho + sigma + motion
    near &= j0[:, 2] - t0[2] >= -(sigma + motion)
    if not near.any():
        return True
    pts, reach = pts[near], reach[near]
    n = max(1, int(math.ceil((travel + turn * float(reach.max())) / lowlink.LOW_LINK_STEP)))
    mu = (travel + turn * reach) / n
    s = np.linspace(0.0, 1.0, n + 1)
    per = max(1, sweeps.LINK_CHUNK // max(1, len(pts)))
    tops = [z for z, _ in profile[1:]] + [math.inf]
    for i0 in range(0, n + 1, per):
        q = a + s[i0 : i0 + per, None] * (b - a)
        j = joints_from_angles(machine, pts[None], q[:, 3:4], q[:, 4:5], origin)
        j = j[..., :3] * sign[:3]
        tool = q[:, :3] * sign[:3]
        dx, dy = j[..., 0] - tool[:, :1], j[..., 1] - tool[:, 1:2]
        dz = j[..., 2] - tool[:, 2:3]
        pad = sigma + mu
        rad = np.zeros(dz.shape)
        for (z0, radius), z1 in zip(profile, tops, strict=True):
            over = (dz + pad >= z0) & (dz - pad < z1)
            rad = np.where(over, np.maximum(rad, radius), rad)
        if np.any((dx * dx + dy * dy < (rad + pad) ** 2) & (dz >= -pad)):
            return False
    return True


# ---------------------------------------------------------------------------
# scenes


def _scene(rng, n_floor=40, n_posts=10, spacing=1.0, profile=True, fine=False):
    """A wavy floor (a surface-like sheet) and a few posts standing on it, part frame."""
    g = np.linspace(-60.0, 60.0, n_floor)
    gx, gy = np.meshgrid(g, g)
    gx = gx + rng.uniform(-0.3, 0.3, gx.shape)
    floor = np.c_[gx.ravel(), gy.ravel(), (4.0 * np.sin(gx / 13.0) * np.cos(gy / 9.0)).ravel()]
    posts = [
        np.c_[np.full(25, x), np.full(25, y), np.linspace(0.0, h, 25)]
        for x, y, h in zip(
            rng.uniform(-55, 55, n_posts),
            rng.uniform(-55, 55, n_posts),
            rng.uniform(10, 70, n_posts),
            strict=True,
        )
    ]
    pts = np.concatenate([floor, *posts])
    prof = ((0.0, 3.0), (20.0, 6.0), (35.0, 8.0)) if profile else None
    dense = None
    if fine:
        dense = ClearancePoints(pts + rng.normal(0, 0.2, pts.shape), 8.0, 0.5 * spacing)
    return ClearancePoints(pts, 8.0, spacing, dense, prof)


def _pose(rng, z=60.0):
    return np.r_[rng.uniform(-40, 40, 2), z, math.radians(rng.uniform(-80, 40)), rng.uniform(-4, 4)]


# ---------------------------------------------------------------------------
# tests


def test_cells_hold_every_point_once_within_their_radius():
    rng = np.random.default_rng(5)
    pts = np.r_[rng.normal(0, 30, (3000, 3)), [[1e3, 0, 0]]]
    cells = Cells.of(pts, 6.0)
    assert np.array_equal(np.sort(cells.order), np.arange(len(pts)))
    assert np.array_equal(np.sort(cells.members(np.arange(cells.count))), np.arange(len(pts)))
    for k in rng.choice(cells.count, 50, replace=False):
        mine = cells.order[cells.starts[k] : cells.starts[k + 1]]
        assert np.all(cells.cell[mine] == k)
        assert np.all(np.linalg.norm(pts[mine] - cells.centre[k], axis=1) <= cells.radius[k])
        # one grid cube: the points of a cell are at most a cube diagonal apart
        assert np.ptp(pts[mine], axis=0).max() <= 6.0
    ks = rng.choice(cells.count, 20, replace=False)
    brute = np.flatnonzero(np.isin(cells.cell, ks))
    assert np.array_equal(np.sort(cells.members(ks)), brute)
    values = rng.normal(size=len(pts))
    want = [values[cells.cell == k].max() for k in range(cells.count)]
    assert np.array_equal(cells.cell_max(values), want)
    # a subset keeps its cells' centres and radii, numbered by place in the subset
    idx = np.sort(rng.choice(len(pts), 500, replace=False))
    sub = cells.subset(idx)
    assert np.array_equal(np.sort(sub.order), np.arange(len(idx)))
    for k in range(sub.count):
        mine = sub.order[sub.starts[k] : sub.starts[k + 1]]
        (orig,) = set(cells.cell[idx[mine]].tolist())
        assert np.array_equal(sub.centre[k], cells.centre[orig])
    assert Cells.of(np.zeros((0, 3))).count == 0


@pytest.mark.parametrize("group", [2, 8])
@pytest.mark.parametrize("mach", MACHINES, ids=["xyzac-trt", "reversed"])
def test_rotation_sweep_equals_the_plain_sweep_to_the_bit(mach, group, monkeypatch):
    rng = np.random.default_rng(17 + group)
    monkeypatch.setattr(sweeps, "SWEEP_GROUP", group)
    found = 0
    for trial in range(24):
        scene = _scene(rng, profile=trial % 3 != 0, spacing=[0.0, 1.0, 2.5][trial % 3])
        # small chunks: chunk edges, and chunks of one pose (another BLAS routine)
        chunk = len(scene.points) * int(rng.choice([1, 2, 3, 7, 40]))
        monkeypatch.setattr(sweeps, "LINK_CHUNK", chunk)
        origin = rng.uniform(-10, 10, 3)
        q0 = _pose(rng)
        turn = np.radians(rng.choice([0.3, 4.0, 20.0, 90.0, 400.0]) * rng.uniform(0.5, 1.0, 2))
        q1 = q0 + np.r_[0.0, 0.0, 0.0, turn * rng.choice([-1, 1], 2)]
        for xy in (q0[:2], rng.uniform(-60, 60, 2)):
            fast = sweeps.rotation_sweep(mach, scene, origin, xy, q0, q1)
            plain = _plain_rotation_sweep(mach, scene, origin, xy, q0, q1, chunk=chunk)
            assert fast == plain, (trial, fast, plain)
            found += math.isfinite(plain)
        home = np.zeros(5)
        fast = sweeps.rotation_sweep(mach, scene, origin, q0[:2], home, home, known_xy=False)
        assert fast == _plain_rotation_sweep(
            mach, scene, origin, q0[:2], home, home, known_xy=False, chunk=chunk
        )
    assert found >= 20  # most sweeps meet the scene: the culling had work to do


def test_rotation_sweep_single_samples_and_empty_scenes():
    rng = np.random.default_rng(4)
    origin = np.zeros(3)
    q0 = np.r_[0.0, 0.0, 60.0, -0.3, 0.2]
    q1 = q0 + np.r_[0, 0, 0, 0.2, 1.0]
    for pts in (rng.uniform(-5, 5, (1, 3)), rng.uniform(-5, 5, (2, 3))):
        scene = ClearancePoints(pts, 8.0, 0.5)
        for xy in (q0[:2], q0[:2] + 200.0):
            fast = sweeps.rotation_sweep(M, scene, origin, xy, q0, q1)
            assert fast == _plain_rotation_sweep(M, scene, origin, xy, q0, q1)
    # one lone sample near the tool, the others far: a matrix product of one row
    far = np.c_[rng.uniform(200, 260, (300, 2)), rng.uniform(0, 50, 300)]
    met = 0
    for _ in range(40):
        tip = np.r_[rng.uniform(-3, 3, 2), rng.uniform(0, 40)]
        scene = ClearancePoints(np.r_[far, [tip]], 8.0, 0.5, None, ((0.0, 3.0), (20.0, 8.0)))
        q1 = q0 + np.r_[0, 0, 0, rng.uniform(-0.3, 0.3), rng.uniform(-1, 1)]
        fast = sweeps.rotation_sweep(M, scene, origin, q0[:2], q0, q1)
        met += math.isfinite(fast)
        assert fast == _plain_rotation_sweep(M, scene, origin, q0[:2], q0, q1)
        fast = sweeps.traverse_sweep(M, scene, origin, q1, q0[:2], q0[:2] + 1.0)
        assert fast == _plain_traverse_sweep(M, scene, origin, q1, q0[:2], q0[:2] + 1.0)
    assert met >= 20
    empty = ClearancePoints(np.zeros((0, 3)), 8.0, 0.5)
    assert sweeps.rotation_sweep(M, empty, origin, q0[:2], q0, q1) == -np.inf
    assert sweeps.traverse_sweep(M, empty, origin, q0, q0[:2], q1[:2]) == -np.inf
    assert lowlink.low_link_clear(M, empty, origin, q0, q1, 5.0)


@pytest.mark.parametrize("mach", MACHINES, ids=["xyzac-trt", "reversed"])
def test_traverse_sweep_equals_the_plain_sweep_to_the_bit(mach):
    rng = np.random.default_rng(29)
    found = 0
    for trial in range(40):
        scene = _scene(rng, profile=trial % 2 == 0, fine=trial % 4 < 2)
        origin = rng.uniform(-10, 10, 3)
        q = _pose(rng)
        xy0 = rng.uniform(-60, 60, 2)
        xy1 = xy0 if trial % 5 == 0 else rng.uniform(-80, 80, 2)
        fast = sweeps.traverse_sweep(mach, scene, origin, q, xy0, xy1)
        plain = _plain_traverse_sweep(mach, scene, origin, q, xy0, xy1)
        assert fast == plain, (trial, fast, plain)
        found += math.isfinite(plain)
    assert found >= 25


@pytest.mark.parametrize("mach", MACHINES, ids=["xyzac-trt", "reversed"])
def test_low_link_verdict_equals_the_plain_check(mach):
    rng = np.random.default_rng(41)
    verdicts = []
    for trial in range(30):
        scene = _scene(rng, n_floor=30, n_posts=14, fine=trial % 2 == 0)
        origin = rng.uniform(-10, 10, 3)
        # a cutting posture on the floor, the next one a few mm and degrees away
        tip = np.r_[rng.uniform(-40, 40, 2), 4.0]
        a, c = math.radians(rng.uniform(-60, 0)), rng.uniform(-3, 3)
        qa = joints_from_angles(mach, tip, a, c, origin)
        step = [2.0, 5.0, 30.0][trial % 3]
        qb = qa + np.r_[rng.uniform(-step, step, 3), np.radians(rng.uniform(-step, step, 2))]
        lift = float(rng.choice([2.0, 5.0, 20.0]))
        fast = lowlink.low_link_clear(mach, scene, origin, qa, qb, lift)
        assert fast == _plain_low_link_clear(mach, scene, origin, qa, qb, lift), trial
        verdicts.append(fast)
    assert 5 <= sum(verdicts) <= 25  # both verdicts occur


def test_low_link_verdict_equals_the_plain_check_at_chunk_edges(monkeypatch):
    # blocks of poses much smaller than the link: the early return is taken mid-way
    rng = np.random.default_rng(43)
    monkeypatch.setattr(lowlink, "LOW_LINK_BLOCK", 3)
    monkeypatch.setattr(lowlink, "LOW_LINK_GROUP", 2)
    verdicts = []
    for trial in range(16):
        scene = _scene(rng, n_floor=24, n_posts=14)
        origin = np.zeros(3)
        tip = np.r_[rng.uniform(-40, 40, 2), 4.0]
        qa = joints_from_angles(M, tip, math.radians(rng.uniform(-60, 0)), 0.5, origin)
        qb = qa + np.r_[rng.uniform(-4, 4, 3), np.radians(rng.uniform(-8, 8, 2))]
        fast = lowlink.low_link_clear(M, scene, origin, qa, qb, 5.0)
        assert fast == _plain_low_link_clear(M, scene, origin, qa, qb, 5.0), trial
        verdicts.append(fast)
    assert 0 < sum(verdicts) < len(verdicts)


def _plain_needs(machine, scene, origin, xy, q0, q1):
    """(points, poses): what each sample needs at each pose of a turn (−inf: not near)."""
    profile = scene.profile or ((0.0, float(scene.radius)),)
    sigma, rho = float(scene.spacing), float(scene.radius)
    da, dc = q1[3] - q0[3], q1[4] - q0[4]
    n = max(1, int(math.ceil(max(abs(da), abs(dc)) / sweeps.LINK_STEP - 1e-9)))
    s = np.linspace(0.0, 1.0, n + 1)
    a, c = (q0[3] + s * da) * machine.directions[3], (q0[4] + s * dc) * machine.directions[4]
    ca, sa, cc, sc = np.cos(a), np.sin(a), np.cos(c), np.sin(c)
    rot = np.zeros((n + 1, 3, 3))
    rot[:, 0, 0], rot[:, 0, 1] = cc, -sc
    rot[:, 1, 0], rot[:, 1, 1], rot[:, 1, 2] = ca * sc, ca * cc, -sa
    rot[:, 2, 0], rot[:, 2, 1], rot[:, 2, 2] = sa * sc, sa * cc, ca
    r = np.asarray(machine.rot_point)
    d = np.array([0.0, machine.y_offset, machine.z_offset])
    shift = r + d - np.stack([0 * a, ca * d[1] - sa * d[2], sa * d[1] + ca * d[2]], -1)
    rel = scene.points + origin - r
    mu = (abs(da) + abs(dc)) / n * (np.linalg.norm(rel, axis=1) + np.linalg.norm(d))
    tool = np.asarray(xy, dtype=float) * machine.directions[:2]
    x = np.einsum("pk,ik->pi", rel, rot[:, 0, :]) + (shift[:, 0] - tool[0])
    y = np.einsum("pk,ik->pi", rel, rot[:, 1, :]) + (shift[:, 1] - tool[1])
    z = np.einsum("pk,ik->pi", rel, rot[:, 2, :]) + shift[:, 2]
    pad = (sigma + mu)[:, None]
    dist = np.sqrt(x * x + y * y)
    need = z + pad - _profile_height(profile, dist, pad)
    return np.where(dist < rho + pad, need, -np.inf), mu


@pytest.mark.parametrize("mach", MACHINES, ids=["xyzac-trt", "reversed"])
def test_rotation_cell_bounds_hold_every_sample_at_every_pose(mach):
    rng = np.random.default_rng(53)
    culled = []
    for trial in range(10):
        scene = _scene(rng, profile=trial % 2 == 0, spacing=1.5)
        origin = rng.uniform(-10, 10, 3)
        q0 = _pose(rng)
        q1 = q0 + np.r_[0, 0, 0, np.radians(rng.uniform(-40, 40, 2))]
        xy = q0[:2] if trial % 3 else rng.uniform(-60, 60, 2)
        step, rot, shift = sweeps._turn(mach, q0, q1)
        bound = sweeps._rotation_bounds(mach, scene, origin, xy, step, rot, shift)
        need, mu = _plain_needs(mach, scene, origin, xy, q0, q1)
        assert need.shape == bound[scene.cells.cell].shape
        cell_bound = bound[scene.cells.cell]  # (points, poses)
        near = np.isfinite(need)
        assert near.any()
        assert np.all(need[near] <= cell_bound[near])
        # not blind: most cells are out of reach at most poses, and the bound is
        # within the cell's size of what its samples need
        culled.append(np.mean(np.isinf(bound)))
        tight = np.full(bound.shape, -np.inf)
        np.maximum.at(tight, scene.cells.cell, need)
        both = np.isfinite(tight)
        size = np.broadcast_to(2 * scene.cells.radius[:, None], bound.shape)
        slack = bound[both] - tight[both] - size[both]
        assert np.all(slack <= 2 * (scene.spacing + mu.max()) + 35.0 + 1e-6)
    assert np.mean(culled) > 0.7


@pytest.mark.parametrize("mach", MACHINES, ids=["xyzac-trt", "reversed"])
def test_traverse_cell_bounds_hold_every_sample(mach):
    rng = np.random.default_rng(59)
    culled = []
    for trial in range(20):
        scene = _scene(rng, profile=trial % 2 == 0, fine=True)
        fine = scene.fine
        profile = scene.profile or ((0.0, float(scene.radius)),)
        origin = rng.uniform(-10, 10, 3)
        q = _pose(rng)
        sign = mach.directions
        p0, p1 = rng.uniform(-60, 60, 2) * sign[:2], rng.uniform(-60, 60, 2) * sign[:2]
        bound = sweeps._traverse_bounds(mach, fine, profile, origin, q, p0, p1)
        j = joints_from_angles(mach, fine.points, q[3], q[4], origin)
        dist = _segment_distance(j[:, :2] * sign[:2], p0, p1)
        sigma, rho = fine.spacing, fine.radius
        need = formula_z(mach, j) + sigma - _profile_height(profile, dist, sigma)
        near = dist < rho + sigma
        assert np.all(need[near] <= bound[fine.cells.cell[near]])
        culled.append(np.mean(np.isinf(bound)))
    assert np.mean(culled) > 0.5


def _plain_touches(machine, scene, origin, a, b):
    """Every (pose, sample) pair that touches the low link's tool, and the poses' joints."""
    profile = scene.profile or ((0.0, float(scene.radius)),)
    fine = scene.fine if scene.fine is not None else scene
    sign = machine.directions
    sigma, rho = fine.spacing, fine.radius
    r = np.asarray(machine.rot_point)
    d = np.array([0.0, machine.y_offset, machine.z_offset])
    travel = float(np.linalg.norm(b[:3] - a[:3]))
    turn = abs(b[3] - a[3]) + abs(b[4] - a[4])
    reach = np.linalg.norm(fine.points + origin - r, axis=1) + np.linalg.norm(d)
    j0 = joints_from_angles(machine, fine.points, a[3], a[4], origin)[:, :3] * sign[:3]
    t0 = a[:3] * sign[:3]
    motion = travel + turn * reach
    near = np.hypot(j0[:, 0] - t0[0], j0[:, 1] - t0[1]) < rho + sigma + motion
    near &= j0[:, 2] - t0[2] >= -(sigma + motion)
    idx = np.flatnonzero(near)
    n = max(1, int(math.ceil((travel + turn * float(reach[idx].max())) / lowlink.LOW_LINK_STEP)))
    q = a + np.linspace(0.0, 1.0, n + 1)[:, None] * (b - a)
    mu = (travel + turn * reach[idx]) / n
    tops = [z for z, _ in profile[1:]] + [math.inf]
    touches = set()
    motions = dict(zip(idx.tolist(), mu.tolist(), strict=True))
    for i, qi in enumerate(q):
        j = joints_from_angles(machine, fine.points[idx], qi[3], qi[4], origin)[:, :3] * sign[:3]
        tool = qi[:3] * sign[:3]
        dx, dy, dz = (j - tool).T
        pad = sigma + mu
        rad = np.zeros(len(idx))
        for (z0, radius), z1 in zip(profile, tops, strict=True):
            rad = np.where((dz + pad >= z0) & (dz - pad < z1), np.maximum(rad, radius), rad)
        hit = (dx * dx + dy * dy < (rad + pad) ** 2) & (dz >= -pad)
        touches.update((i, int(k)) for k in idx[hit])
    return touches, q, motions, idx


@pytest.mark.parametrize("mach", MACHINES, ids=["xyzac-trt", "reversed"])
def test_low_link_batches_cover_every_touching_sample(mach, monkeypatch):
    rng = np.random.default_rng(61)
    monkeypatch.setattr(lowlink, "LOW_LINK_BLOCK", 16)
    monkeypatch.setattr(lowlink, "LOW_LINK_GROUP", 4)
    touched = tested = every = 0
    for trial in range(12):
        scene = _scene(rng, n_floor=24, n_posts=16, fine=trial % 2 == 0)
        fine = scene.fine if scene.fine is not None else scene
        profile = scene.profile
        origin = rng.uniform(-10, 10, 3)
        tip = np.r_[rng.uniform(-40, 40, 2), 4.0]
        a = joints_from_angles(mach, tip, math.radians(rng.uniform(-60, 0)), 0.4, origin)
        a = a + np.r_[0, 0, 5.0 * mach.directions[2], 0, 0]
        b = a + np.r_[rng.uniform(-6, 6, 3), np.radians(rng.uniform(-6, 6, 2))]
        touches, q_all, motions, near = _plain_touches(mach, scene, origin, a, b)
        move = lowlink._Move(mach, origin, profile, a, b)
        assert np.array_equal(lowlink._near(move, fine)[0], near)
        covered = set()
        for at, q, rows, mu, _ in lowlink._batches(move, fine):
            assert np.array_equal(q, q_all[at])  # the same poses, to the bit
            assert mu.tolist() == [motions[k] for k in rows.tolist()]
            covered.update((int(i), int(k)) for i in at for k in rows)
        assert touches <= covered
        touched += len(touches)
        tested += len(covered)
        every += len(q_all) * len(fine.points)
    assert touched > 0 and tested < 0.2 * every  # it culls, and there was something to find
