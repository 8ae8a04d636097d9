"""verify.check: machine-like interpolation, the motion bound, limits, steps, time."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from sculptcam.machine.kinematics import axis_from_angles, forward
from sculptcam.machine.spec import load_machine
from sculptcam.verify import check
from sculptcam.verify.reader import read_program

ROOT = Path(__file__).parent.parent
GOLDEN = Path(__file__).parent / "golden"
# limits for the tip of the 65 mm tool the shipped Z travel is made for (-120…120)
MACHINE = load_machine(ROOT / "configs" / "machines" / "xyzac-trt.yaml").for_tool(65.0)


def moves_of(name):
    return read_program((GOLDEN / name).read_text(), MACHINE)


def naive_poses(moves, counts):
    """Twin of check.interpolate: a loop over moves, joint lerp or TCP tip lerp."""
    tips, axes = [], []
    known = np.all(np.isfinite(moves.joints), axis=1)
    for i in range(moves.kind.size):
        if not known[i]:
            continue
        if i == 0 or not known[i - 1]:
            tips.append(moves.tips[i])
            axes.append(moves.axes[i])
            continue
        for j in range(1, counts[i] + 1):
            f = j / counts[i]
            q = moves.joints[i - 1] + f * (moves.joints[i] - moves.joints[i - 1])
            if moves.tcp[i]:
                tips.append(moves.tips[i - 1] + f * (moves.tips[i] - moves.tips[i - 1]))
                axes.append(axis_from_angles(MACHINE, q[3], q[4]))
            else:
                t, a = forward(MACHINE, q, moves.part_origin)
                tips.append(t)
                axes.append(a)
    return np.array(tips), np.array(axes)


@pytest.mark.parametrize("name", ["c_wrap.ngc", "pole_crossing_tcp.ngc", "two_passes_tcp.ngc"])
def test_interpolate_matches_the_naive_twin(name):
    moves = moves_of(name)
    counts = np.random.default_rng(7).integers(1, 6, moves.kind.size)
    poses = check.interpolate(MACHINE, moves, counts)
    tips, axes = naive_poses(moves, counts)
    assert poses.count == len(tips)
    assert np.allclose(poses.tips, tips, atol=1e-9)
    assert np.allclose(poses.axes, axes, atol=1e-12)
    # block end poses are the program's own, exactly
    end = poses.frac == 1.0
    assert np.array_equal(poses.tips[end], moves.tips[poses.block[end]])
    # the joints of TCP poses put the tool where the tips say
    t, a = forward(MACHINE, poses.joints, moves.part_origin)
    assert np.allclose(t, poses.tips, atol=1e-9) and np.allclose(a, poses.axes, atol=1e-12)


@pytest.mark.parametrize("name", ["c_wrap.ngc", "pole_crossing.ngc", "pole_crossing_tcp.ngc"])
def test_move_reach_bounds_every_tool_point_between_sub_steps(name):
    """No point up to ``reach`` along the axis moves farther than the bound per sub-step."""
    moves = moves_of(name)
    reach = 40.0
    bound = check.move_reach(MACHINE, moves, reach)
    counts = np.full(moves.kind.size, 64)
    poses = check.interpolate(MACHINE, moves, counts)
    for height in (0.0, 0.5 * reach, reach):
        p = poses.tips + height * poses.axes
        step = np.linalg.norm(np.diff(p, axis=0), axis=1)
        inner = np.ones(poses.count - 1, dtype=bool)
        inner[poses.chains[1:-1] - 1] = False
        blk = poses.block[1:]
        allowed = bound[blk] / counts[blk]
        assert np.all(step[inner] <= allowed[inner] * (1 + 1e-9) + 1e-12)
    assert bound[1:].max() > 0


def test_the_start_is_every_axis_at_zero_and_the_move_into_block_0_is_not_interpolated():
    moves = moves_of("c_wrap.ngc")
    assert check.known_blocks(moves).all()
    # "G0 Z…" names Z only: X, Y, A and C are the start position's 0
    assert moves.words[0].tolist() == [0.0, 0.0, moves.words[0, 2], 0.0, 0.0]
    poses = check.interpolate(MACHINE, moves, np.ones(moves.kind.size, dtype=int))
    assert poses.count == moves.kind.size and poses.chains.tolist() == [0, poses.count]
    report = check.machine_check(MACHINE, moves, poses)
    assert report["unknown_moves"] == 0


def test_machining_time_agrees_with_the_post_estimate():
    """Independent of the post's block_time: G93 F, per-axis velocity limits, rapids."""
    import sys

    sys.path.insert(0, str(Path(__file__).parent))
    from rs274.helpers import c_wrap

    from sculptcam.postproc.dialects import ProgramInfo
    from sculptcam.postproc.options import PostOptions
    from sculptcam.postproc.process import post_process

    cl, box = c_wrap()
    res = post_process(
        MACHINE, cl, PostOptions(feed=1500.0), box, ProgramInfo("t", 3, 1, 30, 0.1, 0.1)
    )
    moves = read_program(res.program, MACHINE)
    poses = check.interpolate(MACHINE, moves, np.ones(moves.kind.size, dtype=int))
    report = check.machine_check(MACHINE, moves, poses)
    # the post's estimate starts once its safe start has named every axis ("G0 Z…",
    # "G0 A… C…", "G0 X… Y…"): the moves before, from the start position's 0, are not in it
    lines = res.program.splitlines()
    named, k = set(), 0
    while len(named) < 5:
        named |= {a for a in "XYZAC" if a in lines[moves.line[k] - 1]}
        k += 1
    xyz = np.linalg.norm(np.diff(moves.joints[:, :3], axis=0), axis=1)
    start = check.block_times(MACHINE, moves, np.r_[0.0, xyz])[:k].sum()
    assert start > 0
    # the post rounds to 1e-4 min; its cut time leaves out the plunges (G1, counted here)
    nominal = res.summary["nominal_time_min"]
    assert report["machining_time_min"] - start == pytest.approx(nominal, abs=1e-4)
    assert report["cutting_time_min"] >= res.summary["nominal_cut_time_min"] - 1e-4
    assert report["machining_time_min"] > report["cutting_time_min"] > 0
    assert report["a_range_deg"] == pytest.approx(res.summary["a_range"], abs=1e-4)


def test_steps_and_rotary_rate():
    moves = moves_of("c_wrap.ngc")
    counts = np.maximum(1, np.ceil(check.move_reach(MACHINE, moves, 0.0) / 0.05)).astype(int)
    poses = check.interpolate(MACHINE, moves, counts)
    r = check.machine_check(MACHINE, moves, poses)
    ok = check.known_moves(moves)
    i = np.flatnonzero(ok)
    dc = np.degrees(np.abs(np.diff(moves.joints[:, 4])))[i - 1]
    assert r["max_axis_step"]["C"]["value"] == pytest.approx(dc.max())
    # C turns by 360° per 2π·20 mm of cutting on the circle: 360 / (2π 20) °/mm
    feed = (moves.kind == 1) & ok
    assert r["max_c_deg_per_mm"]["value"] == pytest.approx(360.0 / (2 * math.pi * 20.0), rel=0.02)
    assert moves.kind[np.flatnonzero(moves.line == r["max_c_deg_per_mm"]["line"])[0]] == 1
    assert feed.any() and r["axis_limit_violations"] == 0
