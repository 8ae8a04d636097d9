"""Exact stops where LinuxCNC's blending would move the tip off the CL path.

``G64 P`` bounds the blend in X Y Z; under identity kinematics the rotaries
blend over the same stretch, and their error moves the tip by its distance from
the rotation point times the angle. The post writes G61 for the blocks that end
at a sharp turn of the joint-space direction (A and C weighted by that
distance), at each cutting run's end and for the approach feeds.
"""

import math
import re
import sys
from pathlib import Path

import numpy as np

from sculptcam.postproc.dialects import CORNER_STOP_DEG, corner_stops
from sculptcam.postproc.options import PostOptions
from sculptcam.postproc.process import post_process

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


def test_under_tcp_a_rotary_reversal_stops_weighted_by_the_cutter_radius():
    """Under TCP the lever of A and C is the cutter's radius: A reversing while the tip
    moves 0.01 mm a block stops for a 6 mm cutter (0.1 mm of rim a block against 0.01)
    and not for a zero radius (only the tip's direction counts, straight here)."""
    q, tips = _run([-60.0, -61.0, -62.0, -61.0, -60.0], x=np.linspace(50.0, 50.04, 5))
    origin = (0.0, 0.0, 0.0)
    assert corner_stops(M, q, tips, origin, True, 6.0).tolist() == [False, False, True, False, True]
    assert corner_stops(M, q, tips, origin, True, 0.0).tolist() == [False] * 4 + [True]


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
