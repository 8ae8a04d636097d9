"""Low links first: the least lift that keeps an air gap to the surface, checked like any low link.

Oracles: the compiled touch test against its numpy twin; a wall whose gap to
the moving tool is known in closed form (as in test_post_dense_link.py), with
the air gap on top; two passes on a plate linked at the least lift, the joint
move checked by a dense brute force with the tool grown by the air gap; a ridge
between the passes that the least lift would cross; the pass start's A branch
chosen by the time to reach it.
"""

import math
import sys
from pathlib import Path

import numpy as np
import pytest

from sculptcam.machine.kinematics import forward, joints_from_angles, plan_pass, rapid_seconds
from sculptcam.machine.setup import ClearancePoints, clearance_points
from sculptcam.postproc import links, lowlink
from sculptcam.postproc.cldata import ClPath
from sculptcam.postproc.motion import Cut, Move
from sculptcam.postproc.options import PostOptions
from sculptcam.postproc.process import post_process
from sculptcam.postproc.sweeps import formula_z

sys.path.insert(0, str(Path(__file__).parent))
from helpers import UnitSquareSurface  # noqa: E402
from rs274.helpers import INFO, machine, tilted  # noqa: E402
from test_post_dense_link import Cutter, Wall  # noqa: E402

M = machine()
OPT = PostOptions(profile_tol=0.1, linearize_tol=0.01)


def test_the_compiled_touch_test_is_its_numpy_twin():
    rng = np.random.default_rng(5)
    origin = np.array([-3.0, 4.0, 2.0])
    profile = ((0.0, 3.0), (20.0, 6.0), (35.0, 8.0))
    for _ in range(20):
        q = np.c_[rng.uniform(-20, 20, (30, 3)), rng.uniform(-1.5, 0.5, 30), rng.uniform(-7, 7, 30)]
        pts = rng.uniform(-40, 40, (400, 3))
        pad = rng.uniform(0.0, 3.0, 400)
        move = lowlink._Move(M, origin, profile, q[0], q[-1])
        fast = lowlink._touch(move, q, pts, pad)
        twin = lowlink._touch_numpy(move, q, pts, pad)
        assert fast.any() and not fast.all()
        np.testing.assert_array_equal(fast, twin)
    # the machine positions are the kinematics' own
    j = joints_from_angles(M, pts[None], q[:, 3:4], q[:, 4:5], origin)[..., :3] * M.directions[:3]
    np.testing.assert_allclose(lowlink.machine_points(M, origin, pts, q), j, atol=1e-9)


def _wall_link(gap, air):
    """The tool beside a wall ``gap`` from its side, moving 2 mm along it, lifted 1 mm."""
    scene = clearance_points(Cutter, Wall(3.0 + gap), [], 1.0, 11, None)
    origin = np.zeros(3)
    a = joints_from_angles(M, np.array([[0.0, 0.0, 5.0]]), 0.0, 0.0, origin)[0]
    b = joints_from_angles(M, np.array([[2.0, 0.0, 5.0]]), 0.0, 0.0, origin)[0]
    return lowlink.low_link_clear(M, scene, origin, a, b, 1.0, air=air)


@pytest.mark.parametrize(
    "gap, air, clear",
    [
        (2.0, 1.0, True),  # 1 mm left beyond the air: resolved by the dense look
        (1.2, 1.0, False),  # 0.2 mm beyond the air: below the dense resolution
        (1.2, 0.0, True),  # the same wall without the air gap
        (0.9, 1.0, False),  # the wall inside the air gap
    ],
)
def test_the_air_gap_is_kept_to_the_surface(gap, air, clear):
    assert _wall_link(gap, air) is clear


@pytest.mark.slow
def test_obstacles_keep_no_air_gap():
    import trimesh

    box = trimesh.creation.box(extents=(20.0, 4.0, 40.0))
    box.apply_translation([0.0, 3.0 + 0.5 + 2.0, 20.0])  # its face 0.5 mm from the tool
    scene = clearance_points(Cutter, Wall(100.0), [box], 1.0, 11, None)
    origin = np.zeros(3)
    a = joints_from_angles(M, np.array([[0.0, 0.0, 5.0]]), 0.0, 0.0, origin)[0]
    b = joints_from_angles(M, np.array([[2.0, 0.0, 5.0]]), 0.0, 0.0, origin)[0]
    assert lowlink.low_link_clear(M, scene, origin, a, b, 1.0, air=1.0)
    # without the surface grid every sample is taken for the surface: refused
    bare = ClearancePoints(scene.points, scene.radius, scene.spacing, None, scene.profile)
    assert not lowlink.low_link_clear(M, bare, origin, a, b, 1.0, air=1.0)


class Plate(UnitSquareSurface):
    """z = 5 over x, y ∈ [−30, 30] with a ridge of height ``ridge`` along y = 0."""

    def __init__(self, ridge):
        self.ridge = ridge

    def point(self, u, v):
        x, y = -30.0 + 60.0 * u, -30.0 + 60.0 * v
        z = 5.0 + self.ridge * np.clip(1.0 - np.abs(y) / 1.5, 0.0, None)
        return np.stack([x, y, z], axis=-1)


class PlateCutter:
    radius, length, holder = 3.0, 30.0, ()


def _two_passes():
    """Two passes along X on the plate, 4 mm apart across y = 0, cut back and forth."""
    x = np.linspace(-10.0, 10.0, 6)
    p0 = np.c_[x, np.full(6, -2.0), np.full(6, 5.0)]
    p1 = np.c_[x[::-1], np.full(6, 2.0), np.full(6, 5.0)]
    axes = tilted(np.full(6, 10.0), 0.0)
    return ClPath.from_passes([(p0, axes), (p1, axes)])


def _between(res):
    """The link's moves between the two cutting runs (program joints)."""
    steps = res.motion.steps
    cuts = [i for i, step in enumerate(steps) if isinstance(step, Cut)]
    return [step for step in steps[cuts[0] + 1 : cuts[1]] if isinstance(step, Move)]


def _brute_air_clear(scene, origin, qa, qb, air, step=0.02):
    """The joint-linear move qa → qb against every sample, the tool's profile grown by air."""
    sign = np.asarray(M.directions, dtype=float)
    span = np.linalg.norm(qb[:3] - qa[:3]) + (abs(qb[3] - qa[3]) + abs(qb[4] - qa[4])) * 300.0
    tops = [z for z, _ in scene.profile[1:]] + [math.inf]
    for s in np.linspace(0.0, 1.0, max(2, int(math.ceil(span / step))) + 1):
        q = qa + s * (qb - qa)
        j = joints_from_angles(M, scene.points, q[3], q[4], origin) * sign
        d = np.hypot(j[:, 0] - q[0] * sign[0], j[:, 1] - q[1] * sign[1])
        dz = j[:, 2] - formula_z(M, q)
        for (z0, r), z1 in zip(scene.profile, tops, strict=True):
            if np.any((dz + air >= z0) & (dz - air < z1) & (d < r + air)):
                return False
    return True


@pytest.mark.parametrize("ridge", [0.0, 4.0])
def test_neighbouring_passes_are_linked_low_at_the_least_lift_that_keeps_the_air(ridge):
    scene = clearance_points(PlateCutter, Plate(ridge), [], 1.0, 121, None)
    box = np.array([[-30.0, -30.0, 5.0], [30.0, 30.0, 5.0 + ridge]])
    res = post_process(M, _two_passes(), OPT, box, INFO, clearance_points=scene)
    moves = _between(res)
    # retract, one joint move, approach: no rapid at a link height
    assert [m.kind for m in moves] == ["rapid", "rapid", "feed"]
    up, across = moves[0].joints, moves[1].joints
    end = res.motion.steps[[isinstance(s, Cut) for s in res.motion.steps].index(True)].joints[-1]
    lift = float(formula_z(M, up) - formula_z(M, end))
    lifts = sorted({links.SHORT_LIFT, 5.0, 10.0, 20.0})  # of the clearance 20
    assert any(lift == pytest.approx(h) for h in lifts)
    if not ridge:
        assert lift == pytest.approx(lifts[0])
    origin = res.motion.part_origin
    dense = clearance_points(PlateCutter, Plate(ridge), [], 1.0, 601, None)
    # the samples within 12 mm of the tips' path (the tool: radius 3, tilted 10°)
    (t0, _), (t1, _) = forward(M, up, origin), forward(M, across, origin)
    f = np.clip((dense.points - t0)[:, :2] @ (t1 - t0)[:2] / np.sum((t1 - t0)[:2] ** 2), 0, 1)
    near = np.hypot(*(dense.points[:, :2] - (t0 + f[:, None] * (t1 - t0))[:, :2]).T) < 12.0
    dense = ClearancePoints(dense.points[near], dense.radius, dense.spacing, None, dense.profile)
    assert _brute_air_clear(dense, origin, up, across, links.LOW_AIR)
    if ridge:
        # the ridge stands above the least lift: a larger one was needed, and the least
        # one would cross it
        assert lift > lifts[0]
        low = np.array(up), np.array(across)
        for q in low:
            q[2] -= (lift - lifts[0]) * M.directions[2]
        assert not _brute_air_clear(dense, origin, *low, links.LOW_AIR)


def test_a_pass_starts_on_the_a_branch_the_machine_reaches_sooner():
    tips = np.c_[np.linspace(-5.0, 5.0, 5), np.zeros(5), np.full(5, 5.0)]
    axes = tilted(np.full(5, 12.0), 30.0)
    (own,) = plan_pass(M, tips, axes)
    assert own.joints[0, 3] * M.directions[3] < 0.0  # the preferred sign, negative
    # from a pose near the other branch's start, that branch is reached sooner
    other = own.joints[0].copy()
    other[3] = -other[3]
    other[4] += math.pi
    near = joints_from_angles(M, tips[:1], other[3], other[4])[0]
    (seg,) = plan_pass(M, tips, axes, q_from=near)
    assert seg.joints[0, 3] * M.directions[3] > 0.0
    assert rapid_seconds(M, near, seg.joints[0]) < rapid_seconds(M, near, own.joints[0])
    # every pose keeps the CL axis
    _, got = forward(M, seg.joints)
    np.testing.assert_allclose(got, axes, atol=1e-9)
    # and from the preferred branch's own start nothing changes
    (same,) = plan_pass(M, tips, axes, q_from=own.joints[0])
    np.testing.assert_array_equal(same.joints, own.joints)
