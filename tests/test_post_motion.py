"""Motion planning checks: TCP blocks between CL points, limit messages."""

import dataclasses
import math
import sys
from pathlib import Path

import numpy as np
import pytest

from sculptcam.errors import InputError, UnsafeError
from sculptcam.machine.kinematics import (
    joints_from_angles,
    limit_violation,
)
from sculptcam.postproc.cldata import ClPath
from sculptcam.postproc.options import PostOptions
from sculptcam.postproc.process import post_process
from sculptcam.postproc.tcp import TCP_EPS, check_tcp, tcp_samples

sys.path.insert(0, str(Path(__file__).parent))
from rs274.helpers import INFO, machine, tilted  # noqa: E402

M = machine()


def _tcp_block(rho, c_deg=(30.0, 120.0)):
    """Tips (k, 3) and joints (k, 5) of TCP blocks at A −10° turning C, the tip ρ out."""
    c = np.radians(c_deg)
    tips = np.tile([rho, 0.0, 5.0], (len(c), 1))
    return tips, joints_from_angles(M, tips, np.full(len(c), math.radians(-10.0)), c)


def test_tcp_block_whose_joint_arc_leaves_a_limit_between_samples_is_refused():
    # A −10°, C 30° → 120° with the tip 102.6 mm out: joint Y peaks at 100.477 mid-block
    # (the ends are inside); three interior samples missed it
    tips, q = _tcp_block(102.6)
    with pytest.raises(UnsafeError, match=r"^pass 0, point 1: Y = 100\.477 mm beyond the Y limit"):
        check_tcp(M, tips, q, np.zeros(3), 0, np.arange(2.0))
    tips, q = _tcp_block(102.0)  # peaks at 99.886: fine
    check_tcp(M, tips, q, np.zeros(3), 0, np.arange(2.0))


def test_tcp_samples_bound_the_excess_between_them():
    # naive twin: a dense sampling of each block never exceeds the checked samples by > eps
    rng = np.random.default_rng(21)
    for _ in range(40):
        tips = rng.uniform(-80, 80, (2, 3))
        q = np.c_[
            np.zeros((2, 3)),
            np.radians(rng.uniform(-90, 40, 2)),
            np.radians(rng.uniform(-400, 400, 2)),
        ]
        n = int(tcp_samples(M, tips, q)[0])
        assert n >= np.degrees(np.abs(np.diff(q[:, 3:], axis=0))).max()
        dense, coarse = np.linspace(0, 1, 20001), np.linspace(0, 1, n)
        worst = []
        for s in (dense, coarse):
            p = tips[0] + s[:, None] * (tips[1] - tips[0])
            j = joints_from_angles(
                M, p, q[0, 3] + s * (q[1, 3] - q[0, 3]), q[0, 4] + s * (q[1, 4] - q[0, 4])
            )
            worst.append(np.r_[j[:, :3].max(axis=0), -j[:, :3].min(axis=0)])
        assert np.all(worst[0] <= worst[1] + TCP_EPS + 1e-12)


def test_limit_violation_words():
    q = np.array([0.0, 100.0004, 0.0, 0.0, 0.0])
    assert limit_violation(M, q) == "Y = 100.000 mm beyond the Y limit -100…100"
    q[1] = 100.4771
    assert limit_violation(M, q) == "Y = 100.477 mm beyond the Y limit -100…100"
    q[3] = math.radians(-100.25)
    q[1] = 0.0
    assert limit_violation(M, q) == "A = -100.250° beyond the A limit -100…50"
    assert limit_violation(M, np.full(5, np.nan)) == "X = NaN (not a number)"
    assert limit_violation(M, np.r_[-7.8e307, np.zeros(4)]).startswith("X = -7.8e+307 mm beyond")
    assert limit_violation(M, np.zeros(5)) == ""


def test_a_point_without_a_solution_is_named_as_such():
    tips = np.array([[0.0, 0.0, 0.0], [np.nan, 0.0, 0.0], [1.0, 0.0, 0.0]])
    axes = np.tile([0.0, 0.0, 1.0], (3, 1))
    cl = ClPath(tips, axes, np.array([0, 3]))
    with pytest.raises(UnsafeError, match=r"^pass 0, point 1: X = NaN \(not a number\) on both"):
        post_process(M, cl, PostOptions(part_origin=(0.0, 0.0, 0.0)), np.zeros((2, 3)), INFO)


def test_a_wide_singularity_cone_cannot_write_an_axis_far_off_the_cl_axis():
    # the reviewer's case: cone 2° (a machine built past the file validator), tilt 1.5°
    # with the azimuth turning: held C gave axes 2.121° off, written silently
    m = dataclasses.replace(M, singularity_cone=2.0)
    x, az = np.linspace(-10, 10, 11), np.linspace(0, 80, 11)
    cl = ClPath.from_passes(
        [(np.c_[x, np.zeros(11), np.full(11, 5.0)], tilted(np.full(11, 1.5), az))]
    )
    box = np.array([[-10, -5, 0], [10, 5, 5.0]])
    options = PostOptions(part_origin=(0, 0, 0), linearize_tol=0.05)
    with pytest.raises(
        UnsafeError, match=r"^pass 0, point \d+: the tool axis is 2\.\d+° off the CL axis"
    ):
        post_process(m, cl, options, box, INFO)
    post_process(M, cl, options, box, INFO)  # the shipped cone: fine


def test_every_g93_block_is_checked_against_the_rate_clamp():
    # a tip feed below the interpreter's minimum rate (0.1 mm/min) cannot be
    # programmed in G93: the post refuses instead of writing blocks that run faster
    cl = ClPath.from_passes(
        [(np.c_[np.linspace(0, 1, 3), np.zeros(3), np.zeros(3)], tilted(np.full(3, 10.0), 0.0))]
    )
    box = np.array([[0.0, -1.0, -1.0], [1.0, 1.0, 0.0]])
    with pytest.raises(
        UnsafeError, match=r"^program line \d+: the G93 block G1 .* minimum rate 0\.1"
    ):
        post_process(M, cl, PostOptions(feed=0.05, part_origin=(0.0, 0.0, 0.0)), box, INFO)
    post_process(M, cl, PostOptions(feed=0.5, part_origin=(0.0, 0.0, 0.0)), box, INFO)


def _pole(**kw):
    from rs274.helpers import pole_crossing

    cl, box = pole_crossing()
    return post_process(M, cl, PostOptions(**kw), box, INFO)


def test_blending_tolerance_shares_the_profile_budget_with_linearisation():
    for lin, profile, want in [(0.01, 0.1, 0.01), (0.08, 0.1, 0.02), (0.03, 0.05, 0.02)]:
        text = _pole(linearize_tol=lin, profile_tol=profile).program
        line = next(x for x in text.splitlines() if x.startswith("G21") and "G64" in x)
        p = float(line.split("G64 P")[1])
        assert p == pytest.approx(want) and lin + p <= profile + 1e-12
        assert f"linearisation {lin:g} mm, blending G64 P{want:g} mm" in text


@pytest.mark.parametrize(
    "lin, profile, message",
    [
        (4e-5, 0.1, r"^post\.linearize_tol: must be > half the output resolution \(5e-05 mm"),
        (0.1, 0.1, r"^post\.linearize_tol: must leave at least one output step"),
        (0.09995, 0.1, r"^post\.linearize_tol: must leave at least one output step"),
    ],
)
def test_a_linearisation_tolerance_the_output_cannot_honour_is_refused(lin, profile, message):
    with pytest.raises(InputError, match=message):
        _pole(linearize_tol=lin, profile_tol=profile)


def test_a_link_move_beyond_a_limit_names_the_commanded_axis():
    # X not commanded (NaN) and its range excluding 0: only Z (commanded) is beyond
    from sculptcam.postproc.plan import _Builder

    axes = tuple(dataclasses.replace(a, min=10.0) if a.name == "X" else a for a in M.axes)
    m = dataclasses.replace(M, axes=axes)
    b = _Builder(m, PostOptions(), np.zeros(3), np.zeros((8, 3)))
    with pytest.raises(UnsafeError, match=r"^link move: Z = 130\.000 mm beyond the Z limit"):
        b.move("rapid", [np.nan, np.nan, 130.0, 0.0, 0.0])
    b.move("rapid", [np.nan, np.nan, 100.0, 0.0, 0.0])  # inside: fine


def test_tcp_check_in_chunks_finds_the_same_block(monkeypatch):
    # the reviewer's block after a few harmless ones, checked a few poses at a time
    from sculptcam.postproc import tcp

    tips, q = _tcp_block(102.6, (-60.0, -30.0, 0.0, 30.0, 120.0))
    for chunk in (10, 200_000):
        monkeypatch.setattr(tcp, "TCP_CHUNK", chunk)
        with pytest.raises(UnsafeError, match=r"^pass 0, point 4: Y = 100\.477 mm beyond"):
            check_tcp(M, tips, q, np.zeros(3), 0, np.arange(5.0))
