"""ML's travel half: a posture counts only if some A branch keeps X, Y, Z, A, C in their limits."""

import sys
from pathlib import Path

import numpy as np

from sculptcam.amap.limits import MachineReach, travel_mask
from sculptcam.geometry.cutter import Cutter, axis_from_posture, cl_point
from sculptcam.machine.kinematics import forward, inverse, within_limits

sys.path.insert(0, str(Path(__file__).parent))
from helpers import random_frames as _random_frames  # noqa: E402
from rs274.helpers import machine  # noqa: E402

M = machine()
CUTTER = Cutter(6.0, 0.5, 35.0)
FLAT = np.eye(3)[None]  # X_L, Y_L, Z_L = part X, Y, Z


def test_a_vertical_tool_is_reachable_exactly_where_the_table_point_is_inside_y():
    # λ = 0: A = 0, so the joints are the table position itself (C = 0 or 180°):
    # |y| beyond the Y travel (±100) cannot be machined on either branch
    reach = MachineReach(M, (0.0, 0.0, 0.0))
    ys = np.array([0.0, 60.0, 99.0, 101.0, 150.0, -130.0])
    points = np.c_[np.zeros(6), ys, np.zeros(6)]
    ok = travel_mask(reach, CUTTER, points, np.repeat(FLAT, 6, 0), np.zeros(1), np.zeros(1))
    assert ok[:, 0, 0].tolist() == [True, True, True, False, False, False]


def test_reachable_postures_have_a_solution_that_reproduces_them():
    rng = np.random.default_rng(11)
    m = 40
    points = np.c_[rng.uniform(-120, 120, m), rng.uniform(-120, 120, m), rng.uniform(-20, 60, m)]
    lam, theta = np.radians(np.arange(0, 91, 15.0)), np.radians(np.arange(0, 360, 45.0))
    reach = MachineReach(M, (0.0, 0.0, 10.0))
    frames = np.repeat(FLAT, m, 0)
    ok = travel_mask(reach, CUTTER, points, frames, lam, theta)
    assert ok.any() and not ok.all()
    axes = axis_from_posture(frames[:, None, None], lam[None, None, :], theta[None, :, None])
    tips = cl_point(CUTTER, points[:, None, None, :], frames[:, None, None, 2, :], axes)
    jn, jp = inverse(M, tips, axes, reach.part_origin)
    for joints in (jn, jp):
        t, a = forward(M, joints, reach.part_origin)
        assert np.abs(t - tips).max() < 1e-9 and np.abs(a - axes).max() < 1e-9
    inside = within_limits(M, jn) | within_limits(M, jp)
    assert np.array_equal(ok, inside)
    # and the tilt beyond A's reach on both branches (> 100°) never counts
    assert not travel_mask(reach, CUTTER, points[:3], frames[:3], np.radians([120.0]), theta).any()


def test_compiled_travel_mask_equals_the_numpy_reference():
    import dataclasses

    rng = np.random.default_rng(5)
    m = 60
    points = np.c_[rng.uniform(-130, 130, m), rng.uniform(-130, 130, m), rng.uniform(-30, 60, m)]
    frames = _random_frames(rng, m)
    lam, theta = np.radians(np.arange(0, 91, 7.0)), np.radians(np.arange(0, 360, 20.0))
    short_c = dataclasses.replace(
        M,
        axes=tuple(
            dataclasses.replace(a, min=-30.0, max=200.0) if a.name == "C" else a for a in M.axes
        ),
    )
    for machine_ in (M, short_c):
        reach = MachineReach(machine_, (3.0, -4.0, 12.0))
        ref = travel_mask(reach, CUTTER, points, frames, lam, theta, compiled=False)
        fast = travel_mask(reach, CUTTER, points, frames, lam, theta, compiled=True)
        assert ref.any() and not ref.all()
        assert np.array_equal(ref, fast)
        where = rng.random(ref.shape) < 0.5
        got = travel_mask(reach, CUTTER, points, frames, lam, theta, where, compiled=True)
        assert np.array_equal(got, ref & where)
    # the short C travel (−30…200°) rejects azimuths the full one allows
    a = travel_mask(MachineReach(M, (0, 0, 0)), CUTTER, points, frames, lam, theta)
    b = travel_mask(MachineReach(short_c, (0, 0, 0)), CUTTER, points, frames, lam, theta)
    assert (a & ~b).any() and not (b & ~a).any()


def test_z_room_keeps_the_tip_below_the_top_of_the_travel():
    # upright at table height z: the joints are the table position, Z = z (limit 120)
    points = np.array([[0.0, 0.0, 105.0], [0.0, 0.0, 115.0]])
    frames = np.repeat(FLAT, 2, 0)
    for compiled in (False, True):
        plain = travel_mask(
            MachineReach(M, (0.0, 0.0, 0.0)), CUTTER, points, frames, np.zeros(1), np.zeros(1),
            compiled=compiled,
        )  # fmt: skip
        room = travel_mask(
            MachineReach(M, (0.0, 0.0, 0.0), 10.0), CUTTER, points, frames, np.zeros(1),
            np.zeros(1), compiled=compiled,
        )  # fmt: skip
        assert plain[:, 0, 0].tolist() == [True, True]
        assert room[:, 0, 0].tolist() == [True, False]
