"""xyzac-trt kinematics: identities, the sample configuration's numbers, solution choice."""

import dataclasses
import math
import sys
from pathlib import Path

import numpy as np
import pytest

from sculptcam.errors import UnsafeError
from sculptcam.machine.kinematics import (
    axis_from_angles,
    forward,
    inverse,
    joints_from_angles,
    plan_pass,
    solve_near,
    unwind,
)

sys.path.insert(0, str(Path(__file__).parent))
from rs274.helpers import (  # noqa: E402
    beyond_limits,
    c_wrap,
    machine,
    must_split,
    other_branch,
    pole_crossing,
    tilted,
)

M = machine()


def _with_directions(signs):
    axes = tuple(dataclasses.replace(a, direction=s) for a, s in zip(M.axes, signs, strict=True))
    return dataclasses.replace(M, axes=axes, rot_point=(3.0, -2.0, 1.5))


def _random_poses(rng, n):
    tips = rng.uniform(-60, 60, (n, 3))
    axes = rng.normal(size=(n, 3))
    return tips, axes / np.linalg.norm(axes, axis=1, keepdims=True)


@pytest.mark.parametrize("signs", [(1, 1, 1, 1, 1), (1, 1, 1, -1, -1), (-1, 1, -1, 1, -1)])
def test_fk_of_ik_is_identity_for_both_solutions(signs):
    m = _with_directions(signs)
    rng = np.random.default_rng(7)
    tips, axes = _random_poses(rng, 2000)
    origin = rng.uniform(-30, 30, 3)
    for joints in inverse(m, tips, axes, origin):
        t, a = forward(m, joints, origin)
        assert np.abs(t - tips).max() < 1e-9
        assert np.abs(a - axes).max() < 1e-9


def test_ik_of_fk_recovers_joints_on_their_branch():
    rng = np.random.default_rng(3)
    q = np.c_[
        rng.uniform(-50, 50, (500, 3)),
        np.radians(rng.uniform(-95, -1, 500)),
        np.radians(rng.uniform(-179, 179, 500)),
    ]
    tips, axes = forward(M, q, (1.0, 2.0, 3.0))
    jn, jp = inverse(M, tips, axes, (1.0, 2.0, 3.0))
    assert np.abs(jn - q).max() < 1e-9
    assert np.allclose(jp[:, 3], -q[:, 3], atol=1e-12)
    assert np.allclose(np.cos(jp[:, 4] - q[:, 4]), -1.0)


def test_sample_configuration_numbers():
    # identity X10 Y0 C90 is part X0 Y-10 under this build's directions
    tip, axis = forward(M, [10.0, 0.0, 0.0, 0.0, math.radians(90)])
    assert np.allclose(tip, [0.0, -10.0, 0.0], atol=1e-12)
    assert np.allclose(axis, [0.0, 0.0, 1.0])
    # by hand: J = r + d + Rx(A)(Rz(C)(p - r) - d), d = (0, 20, 10); p = 0, A = -90
    j = joints_from_angles(M, [0.0, 0.0, 0.0], math.radians(-90), 0.0)
    assert np.allclose(j[:3], [0.0, 10.0, 30.0], atol=1e-12)
    # +A tilts the table so its +Y edge rises
    z0 = joints_from_angles(M, [0.0, 50.0, 0.0], 0.0, 0.0)[2]
    z1 = joints_from_angles(M, [0.0, 50.0, 0.0], math.radians(10), 0.0)[2]
    assert z1 > z0 + 5.0
    # axis (sin A sin C, sin A cos C, cos A)
    a, c = math.radians(30), math.radians(60)
    assert np.allclose(
        axis_from_angles(M, a, c),
        [math.sin(a) * math.sin(c), math.sin(a) * math.cos(c), math.cos(a)],
    )
    # solutions: N with A = -acos(vz), C = atan2(-vx, -vy); P = (-A, C + 180)
    v = np.array([0.5, 0.5, math.sqrt(0.5)])
    jn, jp = inverse(M, [0.0, 0.0, 0.0], v)
    assert math.degrees(jn[3]) == pytest.approx(-45.0)
    assert math.degrees(jn[4]) == pytest.approx(-135.0)
    assert math.degrees(jp[3]) == pytest.approx(45.0)
    assert math.degrees(jp[4]) == pytest.approx(45.0)


def test_reversed_directions_negate_the_program_angles():
    m = _with_directions((1, 1, 1, -1, -1))
    m = dataclasses.replace(m, rot_point=M.rot_point)
    v = np.array([0.3, -0.4, math.sqrt(0.75)])
    assert np.allclose(
        inverse(m, [1.0, 2.0, 3.0], v)[0], inverse(M, [1.0, 2.0, 3.0], v)[0] * [1, 1, 1, -1, -1]
    )


def test_unwind_is_nearest_turn():
    c = unwind(np.radians([1.0, 359.0, -179.0]), np.radians([359.0, 0.0, 900.0]))
    assert np.allclose(np.degrees(c), [361.0, -1.0, 901.0])


def test_solve_near_matches_brute_force():
    rng = np.random.default_rng(11)
    tips, axes = _random_poses(rng, 300)
    axes[:, 2] = np.abs(axes[:, 2]) + 0.2
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    ref = np.c_[
        np.zeros((300, 3)),
        np.radians(rng.uniform(-80, 40, 300)),
        np.radians(rng.uniform(-700, 700, 300)),
    ]
    got = solve_near(M, tips, axes, ref)
    jn, jp = inverse(M, tips, axes)
    for i in range(300):
        best = None
        for j in (jn[i], jp[i]):
            for k in range(-4, 5):
                cand = j.copy()
                cand[4] += 2 * math.pi * k
                cost = abs(cand[3] - ref[i, 3]) + abs(cand[4] - ref[i, 4])
                if best is None or cost < best[0]:
                    best = (cost, cand)
        assert np.allclose(got[i], best[1], atol=1e-9)


def test_pole_crossing_flips_a_and_holds_c():
    cl, _ = pole_crossing()
    (seg,) = plan_pass(M, cl.tips, cl.axes)
    a, c = np.degrees(seg.joints[:, 3]), np.degrees(seg.joints[:, 4])
    assert np.allclose(a, np.linspace(-20, 20, 9))
    assert np.allclose(c, 90.0)


def test_c_wrap_is_cumulative():
    cl, _ = c_wrap()
    (seg,) = plan_pass(M, cl.tips, cl.axes)
    c = np.degrees(seg.joints[:, 4])
    assert np.abs(np.diff(c)).max() == pytest.approx(15.0)
    assert c[-1] - c[0] == pytest.approx(-450.0)
    assert np.allclose(np.degrees(seg.joints[:, 3]), -30.0)


def test_start_c_is_unwound_to_the_current_c():
    cl, _ = pole_crossing()
    (seg,) = plan_pass(M, cl.tips, cl.axes, c_start=math.radians(1000.0))
    assert np.allclose(np.degrees(seg.joints[:, 4]), 1170.0)


def test_other_branch_when_the_preferred_one_breaks_a_limit():
    cl, _ = other_branch()
    jn, _ = inverse(M, cl.tips, cl.axes)
    assert (jn[:, 1] > 100).all()  # N: Y beyond its limit at every point
    (seg,) = plan_pass(M, cl.tips, cl.axes)
    assert np.allclose(np.degrees(seg.joints[:, 3]), 45.0)


def test_must_split_changes_branch_at_a_shared_point():
    cl, _ = must_split()
    first, second = plan_pass(M, cl.tips, cl.axes)
    assert (first.start, first.stop, second.start, second.stop) == (0, 12, 12, 14)
    assert np.degrees(first.joints[-1, 3]) == pytest.approx(50.0)
    assert np.degrees(second.joints[0, 3]) == pytest.approx(-50.0)
    assert np.allclose(np.degrees(second.joints[:, 3]), [-50, -60, -70])


def test_beyond_the_limits_names_pass_and_point():
    cl, _ = beyond_limits()
    sl = cl.pass_slice(1)
    with pytest.raises(UnsafeError) as info:
        plan_pass(M, cl.tips[sl], cl.axes[sl], pass_index=1)
    assert str(info.value) == (
        "pass 1, point 1: A = -105.000° beyond the A limit -100…50 on both branches"
    )


def test_inside_the_cone_c_is_held():
    # a pass through the vertical with a tiny sideways wobble inside the cone
    theta = np.radians([-5.0, -1e-3, 1e-3, 5.0])
    axes = np.c_[np.sin(theta), [0, 1e-6, -1e-6, 0], np.cos(theta)]
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    tips = np.c_[np.linspace(-3, 3, 4), np.zeros(4), np.zeros(4)]
    (seg,) = plan_pass(M, tips, axes)
    assert np.allclose(np.degrees(seg.joints[:, 4]), 90.0)
    t, a = forward(M, seg.joints)
    err = np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", a, axes), -1, 1)))
    assert err.max() < 1.5 * M.singularity_cone


def test_short_c_travel_splits_to_unwind_c():
    axes = tuple(
        dataclasses.replace(a, min=-200.0, max=200.0) if a.name == "C" else a for a in M.axes
    )
    m = dataclasses.replace(M, axes=axes)
    cl, _ = c_wrap()
    segments = plan_pass(m, cl.tips, cl.axes)
    assert len(segments) >= 2
    for seg in segments:
        c = np.degrees(seg.joints[:, 4])
        assert c.min() >= -200 - 1e-9 and c.max() <= 200 + 1e-9
    for a, b in zip(segments, segments[1:], strict=False):
        assert a.stop == b.start  # no CL segment lost
        # the same axis reached again: the other branch (180°) or one turn away (360°)
        turn = abs(np.degrees(b.joints[0, 4] - a.joints[-1, 4]))
        assert turn == pytest.approx(180.0) or turn == pytest.approx(360.0)
    assert segments[0].start == 0 and segments[-1].stop == len(cl.tips) - 1


def test_short_c_travel_unwinds_one_turn_when_the_branch_cannot_change():
    # A limited to -100…0: only branch N exists, so C must come back a whole turn
    axes = tuple(
        dataclasses.replace(a, min=-200.0, max=200.0)
        if a.name == "C"
        else dataclasses.replace(a, max=0.0)
        if a.name == "A"
        else a
        for a in M.axes
    )
    m = dataclasses.replace(M, axes=axes)
    cl, _ = c_wrap()
    segments = plan_pass(m, cl.tips, cl.axes)
    assert len(segments) == 2
    a, b = segments
    assert a.stop == b.start
    assert np.degrees(b.joints[0, 4] - a.joints[-1, 4]) == pytest.approx(360.0)
    assert np.allclose(np.degrees(np.r_[a.joints[:, 3], b.joints[:, 3]]), -30.0)


def test_unreachable_for_different_reasons_names_both():
    # tilt 60° (P cannot) far out in Y (N breaks Y)
    tips = np.array([[0.0, 95.0, 60.0], [1.0, 95.0, 60.0]])
    axes = np.tile([0.0, -math.sin(math.radians(60)), math.cos(math.radians(60))], (2, 1))
    with pytest.raises(UnsafeError) as info:
        plan_pass(M, tips, axes, pass_index=4)
    msg = str(info.value)
    assert msg.startswith("pass 4, point 0: Y = ")
    assert "beyond the Y limit -100…100 on branch N, A = 60.000° beyond the A limit" in msg


def test_pole_convention_c_zero_on_n_and_pi_on_p():
    # a vertical axis: A is +0 (never −0) on both, C is 0 on N and π on P (not atan2(−0, −0) = −π)
    for v in ([0.0, 0.0, 1.0], [-0.0, -0.0, 1.0], [0.0, -0.0, 1.0]):
        jn, jp = inverse(M, [1.0, 2.0, 3.0], v)
        assert jn[4] == 0.0 and jp[4] == pytest.approx(math.pi, abs=1e-15)
        assert math.copysign(1.0, jn[3]) == 1.0 and jn[3] == 0.0 and jp[3] == 0.0


def test_vertical_point_reached_only_at_the_held_c_is_not_refused():
    # tilted points at C = 90° (N) around a vertical one at (0, 105): at C = 0 or 180°
    # its joint Y would be ±105 (beyond ±100), at the held C = 90° it is X = -105
    tips = np.array([[-1.0, 105.0, 5.0], [0.0, 105.0, 5.0], [1.0, 105.0, 5.0]])
    axes = np.r_[tilted(10.0, 180.0)[None], [[0.0, 0.0, 1.0]], tilted(10.0, 180.0)[None]]
    (seg,) = plan_pass(M, tips, axes)
    assert np.allclose(np.degrees(seg.joints[:, 4]), 90.0)
    assert np.allclose(seg.joints[1, :3], [-105.0, 0.0, 5.0])
    # and a vertical point no held C can reach is still refused, naming it
    tips[1, 1] = 205.0
    with pytest.raises(UnsafeError, match=r"^pass 0, point 1: X = -205\.000 mm beyond"):
        plan_pass(M, tips, axes)


def test_plan_pass_follows_the_nearest_solution_point_by_point():
    # the sequential choice along a pass equals solve_near from the previous joints
    # (both use the one branch helper): through the pole, past ±180° of C, in the cone
    rng = np.random.default_rng(5)
    n = 60
    tilt = np.r_[np.linspace(30, 0, 20), np.full(5, 0.002), np.linspace(0, 40, 35)]
    az = np.cumsum(rng.uniform(-25, 25, n))
    tips = np.c_[np.linspace(-20, 20, n), rng.uniform(-2, 2, n), np.full(n, 5.0)]
    axes = tilted(tilt, az)
    (seg,) = plan_pass(M, tips, axes)
    for i in range(1, n):
        want = solve_near(M, tips[i : i + 1], axes[i : i + 1], seg.joints[i - 1 : i])[0]
        assert np.array_equal(seg.joints[i], want), i


def test_arc_min_tilt_matches_a_dense_slerp():
    from sculptcam.machine.kinematics import arc_min_tilt

    rng = np.random.default_rng(7)
    a = rng.normal(size=(200, 3))
    b = a + rng.normal(scale=0.4, size=(200, 3))
    a[:, 2], b[:, 2] = np.abs(a[:, 2]), np.abs(b[:, 2])
    a /= np.linalg.norm(a, axis=1, keepdims=True)
    b /= np.linalg.norm(b, axis=1, keepdims=True)
    got = arc_min_tilt(a, b)
    omega = np.arccos(np.clip(np.einsum("ij,ij->i", a, b), -1, 1))[:, None]
    t = np.linspace(0.0, 1.0, 20001)[None, :]
    w0, w1 = np.sin((1 - t) * omega) / np.sin(omega), np.sin(t * omega) / np.sin(omega)
    z = w0 * a[:, 2:3] + w1 * b[:, 2:3]
    dense = np.arccos(np.clip(z.max(axis=1), -1, 1))
    assert np.allclose(got, dense, atol=1e-6)
    # an arc through the pole, and one that is a single point
    x = tilted([10.0, 10.0], [0.0, 180.0])
    assert arc_min_tilt(x[0], x[1]) == pytest.approx(0.0, abs=1e-12)
    assert arc_min_tilt(x[0], x[0]) == pytest.approx(math.radians(10.0))


def near_pole_pass(miss_deg=0.5, n=4):
    """A straight cut whose axes lie on a great circle passing miss_deg from the pole.

    With 4 points the azimuth turns 152° between the middle two.
    """
    x = np.linspace(-20.0, 20.0, n)
    tips = np.c_[x, np.full(n, 5.0), np.full(n, 5.0)]
    t = np.radians(np.linspace(-6.0, 6.0, n))
    axes = np.c_[np.sin(t), np.full(n, math.sin(math.radians(miss_deg))), np.cos(t)]
    return tips, axes / np.linalg.norm(axes, axis=1, keepdims=True)


def test_near_the_pole_outside_the_cone_the_branch_is_kept():
    # nearest-in-joint-space would flip A's sign half way (C + 180° is nearer than the
    # azimuth's turn), and joint motion between the two branches passes through the
    # vertical axis, 1° away from every CL axis: the branch is kept, C turns instead
    tips, axes = near_pole_pass()
    (seg,) = plan_pass(M, tips, axes)
    a, c = np.degrees(seg.joints[:, 3]), np.degrees(seg.joints[:, 4])
    assert np.all(a < 0)
    assert np.all(np.diff(c) * np.sign(c[-1] - c[0]) > 0) and abs(c[-1] - c[0]) > 90.0
    _, got = forward(M, seg.joints)
    assert np.abs(got - axes).max() < 1e-12


def test_near_the_pole_linearisation_converges_on_one_branch():
    from sculptcam.postproc.linearize import block_deviation, linearize

    tips, axes = near_pole_pass()
    (seg,) = plan_pass(M, tips, axes)
    p, v, q, src = linearize(M, tips, axes, seg.joints, 0.01)
    owner = np.minimum(np.floor(src[:-1]).astype(int), len(tips) - 2)
    assert block_deviation(M, q[:-1], q[1:], tips[owner], tips[owner + 1]).max() <= 0.01
    assert np.all(q[:, 3] < 0)  # no point on the other branch
    t, got = forward(M, q)
    assert np.abs(t - p).max() < 1e-9 and np.abs(got - v).max() < 1e-9
    # joint interpolation between the blocks stays near the CL axis arc (no pole detour)
    s = np.linspace(0, 1, 33)[None, :, None]
    _, mid = forward(M, q[:-1, None, :] + s * (q[1:] - q[:-1])[:, None, :])
    tilt = np.degrees(np.arccos(np.clip(mid[..., 2], -1, 1)))
    assert tilt.min() > 0.4
