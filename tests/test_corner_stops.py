"""Exact stops where LinuxCNC's blending would move the tool off the CL path.

``G64 P`` bounds the blend in X Y Z; under identity kinematics the rotaries
blend over the same stretch, and their error moves the tip by its distance from
the rotation point times the angle. The post writes G61 for the blocks that end
at a sharp turn of the joint-space direction (A and C weighted by that
distance), at each cutting run's end and for the approach feeds. Under TCP the
tip's blend is P's, but A and C blend too: the post computes the controller's
parabolic blend at every corner (`tcp.blend_deviation`) and stops where it
would turn the axis or move the tip too far (`tcp.blend_stops`); the closed
forms below are that blend's, for equal straight blocks.
"""

import math
import re
import sys
from pathlib import Path

import numpy as np
import pytest

from sculptcam.postproc.dialects import CORNER_STOP_DEG, corner_stops
from sculptcam.postproc.options import PostOptions, blend_tolerance
from sculptcam.postproc.process import post_process
from sculptcam.postproc.tcp import (
    SHALLOW_QUEUE_ROWS,
    TCP_BLEND_AXIS_DEG,
    blend_deviation,
    blend_stops,
)

sys.path.insert(0, str(Path(__file__).parent))
from rs274.helpers import CASES, INFO, TOOL_LENGTH, machine_file  # noqa: E402

M = machine_file().for_tool(TOOL_LENGTH)


def _run(a_deg, x=None):
    """Joints of a run along X at Y 0, Z 10, with A as given (degrees), C 0."""
    a = np.radians(np.asarray(a_deg, dtype=float))
    x = np.arange(len(a), dtype=float) if x is None else np.asarray(x, dtype=float)
    q = np.c_[x, np.zeros_like(x), np.full_like(x, 10.0), a, np.zeros_like(x)]
    tips = np.c_[x, np.zeros_like(x), np.full_like(x, 10.0)]
    return q, tips


def test_a_straight_run_stops_only_at_its_end():
    q, tips = _run(np.linspace(-10.0, -12.0, 9))
    assert corner_stops(M, q, tips, (0.0, 0.0, 0.0), False).tolist() == [False] * 8 + [True]


def test_a_reversing_rotary_stops_where_it_reverses():
    """A turns one way then back while X barely moves: the joint-space direction turns
    by nearly 180° at row 3 (A weighted by the tip's ~60 mm reach), the only stop but the
    end's."""
    a = [-60.0, -61.0, -62.0, -63.0, -62.0, -61.0]
    q, tips = _run(a, x=np.linspace(50.0, 50.05, 6))
    stops = corner_stops(M, q, tips, (0.0, 0.0, 0.0), False)
    assert stops.tolist() == [False, False, False, True, False, True]


def test_the_threshold_is_the_weighted_turn():
    """Two joint moves whose weighted directions are CORNER_STOP_DEG ± 1° apart."""
    for turn, expected in ((CORNER_STOP_DEG - 1.0, False), (CORNER_STOP_DEG + 1.0, True)):
        t = math.radians(turn)
        q = np.array(
            [[0.0, 0, 10, 0, 0], [1.0, 0, 10, 0, 0], [1 + math.cos(t), math.sin(t), 10, 0, 0]]
        )
        assert bool(corner_stops(M, q, q[:, :3], (0.0, 0.0, 0.0), False)[1]) is expected


def _tcp_run(rates_deg_per_mm, step=1.0):
    """A TCP run of blocks along X (``step`` mm each, one length or one per block) whose
    A changes by the given rate per mm in each block (C 0): tips and program joints
    (radians)."""
    rates = np.asarray(rates_deg_per_mm, dtype=float)
    steps = np.broadcast_to(np.asarray(step, dtype=float), rates.shape)
    x = np.r_[0.0, np.cumsum(steps)]
    a = np.r_[0.0, np.cumsum(rates * steps)]
    tips = np.c_[x, np.zeros_like(x), np.full_like(x, 10.0)]
    q = np.c_[tips, np.radians(a), np.zeros_like(x)]
    return tips, q


#: mm/min: a feed the velocity limits (20 mm/s) cap, above every blend velocity here
FAST = 6000.0


def test_tcp_blend_turns_the_axis_by_an_eighth_of_the_block_times_the_rate_change():
    """Two equal collinear blocks of length L, both ending in a blend (half acceleration
    a): the blend starts at v_b = √(a L), the blocks overlap until the first stops, and
    their distances from the corner are equal, v_b² / (8 a) = L / 8, halfway through:
    the axis is then L Δq / 8 off the commanded one, Δq the change of A per mm."""
    for step, dq in ((1.0, 0.3), (2.0, 0.1), (0.5, 0.8)):
        tips, q = _tcp_run([0.2, 0.2 + dq, 0.2 + dq], step)
        axis, tip = blend_deviation(M, tips, q, FAST, 0.002)
        assert axis[1, 0] == pytest.approx(step * dq / 8.0, rel=1e-9)
        assert tip[1, 0] == pytest.approx(0.0, abs=1e-12)  # the tip runs straight
        assert axis[0].tolist() == [0.0, 0.0] and axis[-1].tolist() == [0.0, 0.0]


def test_tcp_blend_into_a_stopping_block_is_larger():
    """The block after the corner ends in an exact stop: it accelerates at the whole
    limit 2a while the first decelerates at a. Queued last, its triangle velocity is
    over half its length, and v_b = √(a L); the distances from the corner are equal at
    t = v_b / (a (1 + √2)): L / (1 + √2)² each, so the axis is L Δq / (1 + √2)² off."""
    tips, q = _tcp_run([0.2, 0.5, 0.5])
    axis, _ = blend_deviation(M, tips, q, FAST, 0.002)
    exact = 1.0 * 0.3 / (1.0 + math.sqrt(2.0)) ** 2
    assert axis[1, 1] == pytest.approx(exact, rel=1e-9)


def test_tcp_blend_into_a_short_block_near_the_run_start_takes_the_short_queue():
    """A 1 mm block into a 0.25 mm one: v_b = √(a L) / 2 when the short block is final
    (its own length bounds the blend time), √(a L / 2) when it may be queued last (its
    triangle over half its length): L Δq / 32 against L Δq / 16. Near the run's start
    (a short queue after the kinematics switch) the larger counts, later the smaller."""
    late = [0.2] * SHALLOW_QUEUE_ROWS + [0.5, 0.5, 0.5]
    steps = [1.0] * SHALLOW_QUEUE_ROWS + [0.25, 0.25, 0.25]
    tips, q = _tcp_run(late, steps)
    axis, _ = blend_deviation(M, tips, q, FAST, 0.002)
    assert axis[SHALLOW_QUEUE_ROWS, 0] == pytest.approx(0.3 / 32.0, rel=1e-9)
    tips, q = _tcp_run([0.2, 0.2, 0.5, 0.5, 0.5], [1.0, 1.0, 0.25, 0.25, 0.25])
    axis, _ = blend_deviation(M, tips, q, FAST, 0.002)
    assert axis[2, 0] == pytest.approx(0.3 / 16.0, rel=1e-9)


def test_tcp_blend_keeps_the_tip_within_the_tolerance_at_a_sharp_corner():
    """A 90° tip corner with the axis fixed: the blend velocity is P's,
    2 √(a P / cos θ) with θ = 45°, and halfway the tip is P cos 45° from the path."""
    tips = np.array([[0.0, 0, 10], [1.0, 0, 10], [1.0, 1.0, 10]])
    q = np.c_[tips, np.zeros((3, 2))]
    for p in (0.002, 0.01):
        axis, tip = blend_deviation(M, tips, q, FAST, p)
        assert tip[1, 0] == pytest.approx(p * math.cos(math.radians(45.0)), rel=1e-9)
        assert axis[1, 0] == pytest.approx(0.0, abs=1e-9)


def test_tcp_blend_slows_with_the_feed():
    """At a feed below the triangle velocity the blend starts at the feed v: the
    distances meet at v² / (8 a), and the axis error shrinks with v²."""
    tips, q = _tcp_run([0.2, 0.5, 0.5])
    a = 0.5 * 300.0  # half the machine file's acceleration
    for v in (2.0, 5.0):
        axis, _ = blend_deviation(M, tips, q, 60.0 * v, 0.002)
        assert axis[1, 0] == pytest.approx(v * v / (8.0 * a) * 0.3, rel=1e-9)


def test_tcp_stops_where_the_blend_would_turn_the_axis_too_far():
    """Corner 1 turns the axis L Δq / 8 = 0.025° (below the tolerance) when the block
    after it blends, and 0.034° when that block stops; corner 2's Δq = 0.4 °/mm
    (0.05°) stops, and then so does corner 1. With corner 2 at Δq = 0.1 neither does;
    corner 3 (0.05 °/mm) never; the run's end always."""
    assert 0.025 < TCP_BLEND_AXIS_DEG < 0.2 / (1.0 + math.sqrt(2.0)) ** 2
    tips, q = _tcp_run([0.0, 0.2, 0.6, 0.65])
    assert blend_stops(M, tips, q, FAST, 0.002, 0.004).tolist() == [False, True, True, False, True]
    tips, q = _tcp_run([0.0, 0.2, 0.3, 0.35])
    assert blend_stops(M, tips, q, FAST, 0.002, 0.004).tolist() == [False] * 4 + [True]


def test_tcp_stops_where_the_blend_would_move_the_tip_too_far():
    """The 90° corner's tip deviation is P cos 45°: it stops for a tip tolerance below."""
    tips = np.array([[0.0, 0, 10], [1.0, 0, 10], [1.0, 1.0, 10], [1.0, 2.0, 10]])
    q = np.c_[tips, np.zeros((4, 2))]
    dev = 0.002 * math.cos(math.radians(45.0))
    assert blend_stops(M, tips, q, FAST, 0.002, dev * 1.01)[1] == False  # noqa: E712
    assert blend_stops(M, tips, q, FAST, 0.002, dev * 0.99)[1] == True  # noqa: E712


def test_tcp_corner_stops_follow_the_options():
    """`corner_stops` under TCP is `blend_stops` with the options' feed, ``G64 P`` and
    the linearisation tolerance plus P for the tip."""
    tips, q = _tcp_run([0.0, 0.2, 0.6, 0.65, 0.1, 0.1])
    o = PostOptions(tool_length=TOOL_LENGTH, tcp=True, feed=FAST)
    p = blend_tolerance(M, o)
    expect = blend_stops(M, tips, q, FAST, p, o.linearize_tol + p)
    got = corner_stops(M, q, tips, (0.0, 0.0, 0.0), True, o)
    assert got.tolist() == expect.tolist() and got.sum() >= 2


def test_approaches_and_run_ends_are_written_under_g61():
    cl, box = CASES["two_passes"]()
    text = post_process(machine_file(), cl, PostOptions(tool_length=TOOL_LENGTH), box, INFO).program
    lines = text.splitlines()
    g64 = re.search(r"G64 P[0-9.]+", text).group(0)
    approaches = [i for i, s in enumerate(lines) if re.match(r"G1 Z[-0-9.]+ F", s)]
    assert approaches
    for i in approaches:  # G61, the approach alone, then blending again
        assert lines[i - 1] == "G61" and lines[i + 1] == g64
    # every G61 is undone by the next motion-free line
    for i, s in enumerate(lines):
        if s == "G61":
            assert lines[i + 2] == g64
