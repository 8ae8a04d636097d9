"""Linearisation for joint-space (identity-kinematics) output.

The controller interpolates the joints linearly between blocks, so the tool tip
bows away from the straight CL segment. Each CL segment is bisected (position
lerp, axis slerp, joints solved nearest to the lerped joints) until the tip,
sampled at several points of every block under linear joint interpolation,
stays within the tolerance of the straight CL segment.
"""

from __future__ import annotations

import numpy as np

from sculptcam.errors import UnsafeError
from sculptcam.machine import Machine
from sculptcam.postproc.kinematics import forward, solve_near

#: interior check points per block
CHECKS = 7
#: bisection rounds before giving up (2**30 pieces per CL segment)
MAX_ROUNDS = 30


def point_segment_distance(points, a, b) -> np.ndarray:
    """Distance of points to segments.

    Parameters
    ----------
    points : (..., 3) float
    a, b : (..., 3) float, segment ends (broadcast against points)

    Returns
    -------
    (...,) float
    """
    ab = b - a
    ll = np.einsum("...i,...i->...", ab, ab)
    t = np.einsum("...i,...i->...", points - a, ab) / np.where(ll > 0, ll, 1.0)
    t = np.clip(np.where(ll > 0, t, 0.0), 0.0, 1.0)
    return np.linalg.norm(points - (a + t[..., None] * ab), axis=-1)


def block_deviation(machine: Machine, q0, q1, a, b, part_origin=(0.0, 0.0, 0.0)) -> np.ndarray:
    """Largest sampled distance of the joint-interpolated tip from the segments a→b.

    Parameters
    ----------
    q0, q1 : (k, 5) float, program joints at the ends of k blocks
    a, b : (k, 3) float, mm, part frame: the straight CL segments

    Returns
    -------
    (k,) float, mm
    """
    s = (np.arange(1, CHECKS + 1) / (CHECKS + 1.0))[None, :, None]
    q = q0[:, None, :] + s * (q1 - q0)[:, None, :]
    tip, _ = forward(machine, q, part_origin)
    return point_segment_distance(tip, a[:, None, :], b[:, None, :]).max(axis=1)


def linearize(machine: Machine, tips, axes, joints, tol: float, part_origin=(0.0, 0.0, 0.0)):
    """Subdivide a run of CL points until linear joint motion follows every segment within tol.

    Parameters
    ----------
    tips, axes : (m, 3) float, part frame, the CL points of one segment (m ≥ 2)
    joints : (m, 5) float, program joints at those points (one branch)
    tol : float, mm

    Returns
    -------
    tips, axes : (k, 3) float, k ≥ m, the CL points plus inserted ones
    joints : (k, 5) float
    source : (k,) float, CL index + fraction along the CL segment of each point

    Raises
    ------
    UnsafeError
        When bisection does not converge (cannot happen for finite joint moves;
        kept as a guard).
    """
    tips = np.asarray(tips, dtype=float)
    axes = np.asarray(axes, dtype=float)
    joints = np.asarray(joints, dtype=float)
    m = len(tips)
    src = np.arange(m, dtype=float)
    seg_a, seg_b = tips[:-1], tips[1:]
    for _ in range(MAX_ROUNDS):
        owner = np.minimum(np.floor(src[:-1]).astype(int), m - 2)
        dev = block_deviation(
            machine, joints[:-1], joints[1:], seg_a[owner], seg_b[owner], part_origin
        )
        bad = np.flatnonzero(dev > tol)
        if bad.size == 0:
            return tips, axes, joints, src
        p_mid = 0.5 * (tips[bad] + tips[bad + 1])
        v_mid = axes[bad] + axes[bad + 1]
        v_mid /= np.linalg.norm(v_mid, axis=1, keepdims=True)
        q_mid = solve_near(
            machine, p_mid, v_mid, 0.5 * (joints[bad] + joints[bad + 1]), part_origin
        )
        s_mid = 0.5 * (src[bad] + src[bad + 1])
        order = np.argsort(np.concatenate([src, s_mid]), kind="stable")
        tips = np.concatenate([tips, p_mid])[order]
        axes = np.concatenate([axes, v_mid])[order]
        joints = np.concatenate([joints, q_mid])[order]
        src = np.concatenate([src, s_mid])[order]
    i = int(np.floor(src[int(bad[0])]))
    raise UnsafeError(f"CL segment {i}: linearisation within {tol:g} mm did not converge")
