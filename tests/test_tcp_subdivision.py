"""TCP blocks as the controller runs them: the axis subdivision and the world-position limits.

Under M428 LinuxCNC moves the tip straight and A, C linearly between two
blocks. The oracle is a brute-force dense sampling of exactly that motion,
compared with the CL path (tip lerp, axis slerp between the CL points) at the
nearest point of the CL polyline.
"""

import math
import sys
from pathlib import Path

import numpy as np
import pytest

from sculptcam.errors import UnsafeError
from sculptcam.machine.kinematics import (
    axis_from_angles,
    joints_from_angles,
    plan_pass,
    within_limits,
)
from sculptcam.postproc.cldata import ClPath
from sculptcam.postproc.options import PostOptions
from sculptcam.postproc.process import post_process
from sculptcam.postproc.tcp import (
    TCP_AXIS_TOL_DEG,
    axis_error_bound,
    check_tcp,
    slerp,
    subdivide_tcp,
)
from sculptcam.verify.check import block_limit_violations
from sculptcam.verify.reader import read_program

sys.path.insert(0, str(Path(__file__).parent))
from rs274.helpers import INFO, machine, tilted  # noqa: E402

M = machine()
W0 = np.zeros(3)
#: degrees: the corridor of free postures around the CL path's axis
CORRIDOR_DEG = 0.025
#: samples per block of the brute-force oracle
DENSE = 401


def _sweep(n, tilt_deg, azimuth_deg, step=2.0):
    """A pass along a bent polyline whose axis turns by large steps (tilt, azimuth per point)."""
    t = np.arange(n, dtype=float)
    tips = np.c_[step * t, 0.3 * step * t**1.5, 5.0 + 0.1 * t]
    axes = tilted(np.asarray(tilt_deg, dtype=float), np.asarray(azimuth_deg, dtype=float))
    return tips, axes


def _cases():
    """CL passes whose neighbouring axes are far apart: the chair seat's worst block
    (A turning 11°, C 14°) and seeded random ones."""
    yield _sweep(6, [30.0, 41.0, 52.0, 63.0, 70.0, 74.0], [10.0, 24.0, 38.0, 52.0, 60.0, 66.0])
    rng = np.random.default_rng(2111)
    for _ in range(6):
        n = int(rng.integers(3, 7))
        tilt = np.clip(np.cumsum(rng.uniform(-12.0, 12.0, n)) + 40.0, 8.0, 80.0)
        yield _sweep(n, tilt, np.cumsum(rng.uniform(-25.0, 25.0, n)))


def _cl_axis_at(points, tips, axes):
    """The CL path's axis at the polyline point nearest each of ``points``, and the distance."""
    a, b = tips[:-1], tips[1:]
    ab = b - a
    t = np.einsum("ksi,si->ks", points[:, None, :] - a[None], ab) / np.einsum("si,si->s", ab, ab)
    t = np.clip(t, 0.0, 1.0)
    foot = a[None] + t[..., None] * ab[None]
    dist = np.linalg.norm(points[:, None, :] - foot, axis=2)
    j = np.argmin(dist, axis=1)
    k = np.arange(len(points))
    return slerp(axes[j], axes[j + 1], t[k, j]), dist[k, j]


def _controller(tips0, tips1, joints0, joints1, s):
    """Tip and axis of TCP blocks at fractions s, all pairs (blocks × s), as LinuxCNC moves."""
    p = tips0[:, None] + s[None, :, None] * (tips1 - tips0)[:, None]
    a = joints0[:, None, 3] + s[None] * (joints1 - joints0)[:, None, 3]
    c = joints0[:, None, 4] + s[None] * (joints1 - joints0)[:, None, 4]
    return p.reshape(-1, 3), axis_from_angles(M, a, c).reshape(-1, 3)


def _angle_deg(u, v):
    return np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", u, v), -1.0, 1.0)))


def _worst_deviation(tips, joints, cl_tips, cl_axes):
    """(largest axis angle, degrees; largest tip distance, mm) of dense TCP motion from the CL."""
    s = np.linspace(0.0, 1.0, DENSE)
    p, u = _controller(tips[:-1], tips[1:], joints[:-1], joints[1:], s)
    w, dist = _cl_axis_at(p, cl_tips, cl_axes)
    return float(_angle_deg(u, w).max()), float(dist.max())


def test_subdivision_keeps_the_controller_axis_in_a_narrow_corridor():
    for tips, axes in _cases():
        (seg,) = plan_pass(M, tips, axes, W0)
        before, _ = _worst_deviation(tips, seg.joints, tips, axes)
        assert before > 4 * CORRIDOR_DEG  # the CL points alone leave the corridor
        p, v, q, src = subdivide_tcp(M, tips, axes, seg.joints, W0)
        assert len(p) > len(tips)
        # the CL points kept, in order; inserted points exactly on the CL path
        assert np.array_equal(p[src == np.round(src)], tips)
        i = np.floor(np.minimum(src, len(tips) - 1.5)).astype(int)
        f = src - i
        assert np.allclose(p, tips[i] + f[:, None] * (tips[i + 1] - tips[i]), atol=1e-12)
        assert np.allclose(v, slerp(axes[i], axes[i + 1], f), atol=1e-9)
        after, tip_off = _worst_deviation(p, q, tips, axes)
        assert after <= TCP_AXIS_TOL_DEG < CORRIDOR_DEG
        assert tip_off < 1e-9
        # no more blocks than needed: merging any two neighbouring blocks breaks the bound
        pair = axis_error_bound(M, q[::2], v[::2])
        assert pair.max() > math.radians(TCP_AXIS_TOL_DEG)


def test_written_tcp_program_keeps_the_axis_in_the_corridor():
    # the whole post, read back as written (rounded words), as the controller moves it
    tips, axes = next(_cases())
    cl = ClPath.from_passes([(tips, axes)])
    box = np.array([tips.min(axis=0) - 1.0, tips.max(axis=0) + 1.0])
    result = post_process(M, cl, PostOptions(tcp=True, part_origin=(0.0, 0.0, 0.0)), box, INFO)
    moves = read_program(result.program, M)
    cut = np.flatnonzero((moves.kind[1:] == 1) & moves.tcp[1:] & moves.tcp[:-1]) + 1
    s = np.linspace(0.0, 1.0, DENSE)
    p, u = _controller(
        moves.tips[cut - 1], moves.tips[cut], moves.joints[cut - 1], moves.joints[cut], s
    )
    w, dist = _cl_axis_at(p, tips, axes)
    on_path = dist < 1e-3  # the approach feed runs along the axis onto the first point
    assert on_path.sum() > 0.9 * len(p)
    assert _angle_deg(u[on_path], w[on_path]).max() < CORRIDOR_DEG
    assert len(cut) > len(tips)
    assert block_limit_violations(M, moves) == []


def test_axis_error_bound_covers_the_dense_deviation():
    # brute-force twin: the bound is never below the dense sampling's largest angle
    rng = np.random.default_rng(77)
    for _ in range(200):
        a = np.radians(rng.uniform(-90.0, 40.0, 2))
        c = np.radians(rng.uniform(-200.0, 200.0, 2)) * rng.uniform(0.0, 1.0)
        c[1] = c[0] + (c[1] - c[0]) * rng.uniform(0.0, 0.3)
        q = np.c_[np.zeros((2, 3)), a, c]
        v = axis_from_angles(M, a, c)
        if np.einsum("i,i", v[0], v[1]) < -0.99:
            continue  # slerp is not defined for opposite axes
        s = np.linspace(0.0, 1.0, 20001)
        u = axis_from_angles(M, a[0] + s * (a[1] - a[0]), c[0] + s * (c[1] - c[0]))
        dense = _angle_deg(u, slerp(np.tile(v[0], (s.size, 1)), np.tile(v[1], (s.size, 1)), s))
        bound = math.degrees(float(axis_error_bound(M, q, v)[0]))
        assert dense.max() <= bound + 1e-9


def test_subdivision_is_idempotent():
    for tips, axes in _cases():
        (seg,) = plan_pass(M, tips, axes, W0)
        p, v, q, src = subdivide_tcp(M, tips, axes, seg.joints, W0)
        p2, v2, q2, src2 = subdivide_tcp(M, p, v, q, W0)
        assert np.array_equal(p2, p) and np.array_equal(v2, v) and np.array_equal(q2, q)
        assert np.array_equal(src2, np.arange(len(p), dtype=float))
    # a pass fine enough already (the axis turns 0.2° a point) is left as it is
    tips, axes = _sweep(8, np.linspace(30.0, 31.4, 8), np.linspace(10.0, 11.0, 8))
    (seg,) = plan_pass(M, tips, axes, W0)
    p, v, q, src = subdivide_tcp(M, tips, axes, seg.joints, W0)
    assert np.array_equal(p, tips) and np.array_equal(q, seg.joints)


def _world_case():
    """A TCP pass at A −40°, C 0 whose middle tip lies at table Y 110 (beyond Y 100) while
    the joints stay inside: the world position leaves the limits, the joints do not."""
    tips = np.array([[0.0, 80.0, 0.0], [0.0, 110.0, 0.0], [0.0, 80.0, 2.0]])
    axes = axis_from_angles(M, np.full(3, math.radians(-40.0)), np.zeros(3))
    q = joints_from_angles(M, tips, np.full(3, math.radians(-40.0)), np.zeros(3))
    assert within_limits(M, q).all() and tips[1, 1] > M.axis("Y").max
    return tips, axes, q


def test_tcp_block_leaving_the_world_limits_is_refused_by_the_post():
    tips, axes, q = _world_case()
    with pytest.raises(
        UnsafeError,
        match=r"^pass 3, point 1: world Y = 110\.000 mm \(TCP: tip in the table frame\) "
        r"beyond the Y limit -100…100 \(TCP block\)$",
    ):
        check_tcp(M, tips, q, W0, 3, np.arange(3.0))
    cl = ClPath.from_passes([(tips, axes)])
    box = np.array([[-1.0, 79.0, 0.0], [1.0, 111.0, 2.0]])
    with pytest.raises(UnsafeError, match=r"^pass 0, point 1: world Y = 110\.000 mm"):
        post_process(M, cl, PostOptions(tcp=True, part_origin=(0.0, 0.0, 0.0)), box, INFO)
    # the same pass in joint coordinates is inside: only the TCP world check refuses it
    post_process(M, cl, PostOptions(tcp=False, part_origin=(0.0, 0.0, 0.0)), box, INFO)


def test_tcp_block_leaving_the_world_limits_is_reported_by_verify():
    tips, _, q = _world_case()
    words = [f"X{p[0]:.4f} Y{p[1]:.4f} Z{p[2]:.4f}" for p in tips]
    text = "\n".join(
        [
            "%",
            "(PART_ORIGIN X0 Y0 Z0)",
            "G21 G17 G40 G49 G80 G90 G94",
            "G10 L2 P1 X0 Y0 Z0 A0 C0",
            "G54",
            M.tcp_on,
            f"G0 {words[0]} A-40 C0",
            f"G1 {words[1]} F1000",
            f"G1 {words[2]}",
            M.tcp_off,
            "M2",
            "%",
        ]
    )
    moves = read_program(text, M)
    found = block_limit_violations(M, moves)
    assert [v["line"] for v in found] == [8]
    assert found[0]["what"].startswith("world Y = 110.000 mm (TCP: tip in the table frame)")
    assert within_limits(M, moves.joints).all()  # the joints alone would pass


def test_approach_switches_to_tcp_only_where_the_world_position_is_inside():
    # a cut near the world Y limit with the axis leaning toward +Y: 20 mm up the axis the
    # approach starts at table Y > 100, so the approach runs in joint coordinates and M428
    # comes at the cut's first point
    n = 4
    tips = np.c_[np.linspace(-3.0, 3.0, n), np.full(n, 90.0), np.full(n, 5.0)]
    axes = tilted(np.full(n, 40.0), 90.0)
    assert tips[0, 1] + 20.0 * axes[0, 1] > M.axis("Y").max
    cl = ClPath.from_passes([(tips, axes)])
    box = np.array([[-4.0, 89.0, 4.0], [4.0, 91.0, 6.0]])
    options = PostOptions(tcp=True, part_origin=(0.0, 0.0, 0.0), clearance=20.0)
    moves = read_program(post_process(M, cl, options, box, INFO).program, M)
    assert block_limit_violations(M, moves) == []
    first_tcp = int(np.argmax(moves.tcp))
    # the block before: the approach feed, in joint coordinates, onto the cut's first point
    assert moves.kind[first_tcp - 1] == 1 and not moves.tcp[first_tcp - 1]
    assert np.linalg.norm(moves.tips[first_tcp - 1] - tips[0]) < 1e-3
