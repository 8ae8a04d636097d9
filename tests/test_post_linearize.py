"""Linearisation: the joint-interpolated tip stays within tolerance of the CL segment."""

import dataclasses
import sys
from pathlib import Path

import numpy as np
import pytest

from sculptcam.errors import UnsafeError
from sculptcam.machine.kinematics import forward, plan_pass
from sculptcam.postproc.linearize import block_deviation, linearize, point_segment_distance

sys.path.insert(0, str(Path(__file__).parent))
from rs274.helpers import machine, tilted  # noqa: E402

M = machine()


def random_pass(seed, n=12):
    rng = np.random.default_rng(seed)
    tips = np.cumsum(rng.uniform(-4, 4, (n, 3)), axis=0) + [0, 0, 10]
    theta = np.clip(25 + np.cumsum(rng.uniform(-8, 8, n)), 2, 45)
    az = np.cumsum(rng.uniform(-20, 20, n))
    return tips, tilted(theta, az)


def dense_deviation(q, tips, src, samples=101):
    s = np.linspace(0, 1, samples)[None, :, None]
    qq = q[:-1, None, :] + s * (q[1:] - q[:-1])[:, None, :]
    t, _ = forward(M, qq)
    owner = np.floor(src[:-1]).astype(int)
    owner = np.minimum(owner, len(tips) - 2)
    return point_segment_distance(t, tips[owner][:, None], tips[owner + 1][:, None]).max()


def test_block_deviation_matches_a_naive_loop():
    tips, axes = random_pass(1)
    (seg,) = plan_pass(M, tips, axes)
    q = seg.joints
    fast = block_deviation(M, q[:-1], q[1:], tips[:-1], tips[1:])
    for i in range(len(q) - 1):
        worst = 0.0
        for k in range(1, 8):
            t, _ = forward(M, q[i] + (k / 8) * (q[i + 1] - q[i]))
            ab = tips[i + 1] - tips[i]
            u = min(max(np.dot(t - tips[i], ab) / np.dot(ab, ab), 0.0), 1.0)
            worst = max(worst, float(np.linalg.norm(t - tips[i] - u * ab)))
        assert fast[i] == pytest.approx(worst, abs=1e-12)


@pytest.mark.parametrize("seed", [1, 2, 3])
@pytest.mark.parametrize("tol", [0.01, 0.002])
def test_linearised_blocks_stay_within_tolerance(seed, tol):
    tips, axes = random_pass(seed)
    (seg,) = plan_pass(M, tips, axes)
    before = dense_deviation(seg.joints, tips, np.arange(len(tips), dtype=float))
    assert before > 10 * tol  # the raw CL blocks bow well beyond the tolerance
    p, v, q, src = linearize(M, tips, axes, seg.joints, tol)
    assert len(p) > len(tips)
    # the check points are within tol; a dense sampling within a few percent of it
    owner = np.floor(src[:-1]).astype(int)
    assert block_deviation(M, q[:-1], q[1:], tips[owner], tips[owner + 1]).max() <= tol
    assert dense_deviation(q, tips, src) <= 1.05 * tol
    # inserted points: on the CL segment, axis on the slerp arc, joints reproduce them
    assert np.all(np.diff(src) > 0) and np.isin(np.arange(len(tips)), src).all()
    i = np.floor(src).astype(int).clip(max=len(tips) - 2)
    f = src - i
    assert np.allclose(p, tips[i] + f[:, None] * (tips[i + 1] - tips[i]), atol=1e-9)
    normal = np.cross(axes[i], axes[i + 1])
    assert np.abs(np.einsum("ij,ij->i", normal, v)).max() < 1e-9
    t, a = forward(M, q)
    assert np.abs(t - p).max() < 1e-9 and np.abs(a - v).max() < 1e-9


def test_tighter_tolerance_needs_more_blocks():
    tips, axes = random_pass(4)
    (seg,) = plan_pass(M, tips, axes)
    counts = [len(linearize(M, tips, axes, seg.joints, tol)[0]) for tol in (0.05, 0.01, 0.002)]
    assert counts[0] < counts[1] < counts[2]


def test_pure_reorientation_is_subdivided():
    # the tip stays put while the axis turns 30°: linear joints would swing it away
    tips = np.array([[30.0, 0.0, 5.0], [30.0, 0.0, 5.0]])
    axes = tilted([10.0, 40.0], 0.0)
    (seg,) = plan_pass(M, tips, axes)
    p, _, q, src = linearize(M, tips, axes, seg.joints, 0.01)
    assert len(p) > 8
    assert dense_deviation(q, tips, src) <= 0.0105


def _cone_pass(cone_deg, tilt_deg, n=11):
    """A cut whose axis stays tilt_deg off vertical while its azimuth turns 180°."""
    m = dataclasses.replace(M, singularity_cone=cone_deg)
    tips = np.c_[np.linspace(-10, 10, n), np.zeros(n), np.full(n, 5.0)]
    return m, tips, tilted(np.full(n, tilt_deg), np.linspace(0, 180, n))


@pytest.mark.parametrize("cone, tilt", [(4.0, 3.0), (0.005, 0.003)])
def test_a_sign_flip_inside_the_cone_terminates_within_tolerance(cone, tilt):
    # C is held and A flips sign where the azimuth passes C ± 90°: the joints jump,
    # and bisecting on the CL segment alone never shrinks that block's deviation
    m, tips, axes = _cone_pass(cone, tilt)
    (seg,) = plan_pass(m, tips, axes)
    a = np.degrees(seg.joints[:, 3])
    assert (a < 0).any() and (a > 0).any() and np.ptp(seg.joints[:, 4]) == 0.0
    p, _, q, src = linearize(m, tips, axes, seg.joints, 0.01)
    owner = np.minimum(np.floor(src[:-1]).astype(int), len(tips) - 2)
    assert block_deviation(m, q[:-1], q[1:], tips[owner], tips[owner + 1]).max() <= 0.01
    assert len(p) < 20 * len(tips)


def test_non_convergence_is_a_clear_error(monkeypatch):
    import sculptcam.postproc.linearize as lin

    monkeypatch.setattr(lin, "MAX_PIECES", 2)
    tips, axes = random_pass(1)
    (seg,) = plan_pass(M, tips, axes)
    with pytest.raises(UnsafeError, match=r"^pass 3, CL segment \d+-\d+: linearisation within"):
        lin.linearize(M, tips, axes, seg.joints, 0.002, pass_index=3)
