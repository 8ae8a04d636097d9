"""Time estimates: max(programmed time, each axis's travel / its max velocity)."""

import math
import sys
from pathlib import Path

import numpy as np
import pytest

from sculptcam.postproc.motion import block_time
from sculptcam.postproc.options import PostOptions
from sculptcam.postproc.process import post_process
from sculptcam.verify.reader import read_program

sys.path.insert(0, str(Path(__file__).parent))
from rs274.helpers import CASES, INFO, commanded_axes, machine  # noqa: E402

M = machine()


def test_block_time_rule():
    q0 = np.zeros(5)
    # 10 mm of X at feed 2000 mm/min, but X moves at most 1200 mm/min (20 mm/s)
    assert block_time(M, q0, [10, 0, 0, 0, 0], 10.0, 2000.0) == pytest.approx(10 / 1200)
    # 1 mm of tip travel while C turns 90° at 1800°/min: the rotary axis decides
    q1 = [0, 0, 0, 0, math.radians(90)]
    assert block_time(M, q0, q1, 1.0, 2000.0) == pytest.approx(90 / 1800)
    # a slow feed decides
    assert block_time(M, q0, [1, 0, 0, 0, 0], 1.0, 100.0) == pytest.approx(0.01)
    # rapids: travel / rapid velocity only
    assert block_time(M, q0, q1, 0.0, None, rapid=True) == pytest.approx(0.05)


def test_summary_time_is_the_programs_own_time():
    cl, box = CASES["two_passes"]()
    result = post_process(M, cl, PostOptions(), box, INFO)
    moves = read_program(result.program, M)
    feed = moves.kind == 1
    programmed = float(np.sum(1.0 / moves.feed[feed]))  # G93: F = 1/minutes
    known = commanded_axes(result.program).all(axis=1)
    rapid = 0.0
    for i in np.flatnonzero((moves.kind == 0) & known):
        if i > 0 and known[i - 1]:
            rapid += float(block_time(M, moves.joints[i - 1], moves.joints[i], 0, None, True))
    # rounded F words (5 digits) and the unknown start position: within 0.5 %
    assert result.summary["nominal_time_min"] == pytest.approx(programmed + rapid, rel=5e-3)
    assert result.summary["nominal_cut_time_min"] < programmed
