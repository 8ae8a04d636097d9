"""Linearisation for joint-space (identity-kinematics) output.

The controller interpolates the joints linearly between blocks, so the tool tip
bows away from the straight CL segment. Each CL segment is bisected (position
lerp, axis slerp, joints solved nearest to the lerped joints) until the tip,
sampled at several points of every block under linear joint interpolation,
stays within the tolerance of the straight CL segment.
"""

from __future__ import annotations

import math

import numpy as np

from sculptcam.errors import UnsafeError
from sculptcam.machine.kinematics import (
    azimuth,
    forward,
    joints_from_angles,
    solve_near,
    unwind,
)
from sculptcam.machine.spec import Machine

#: interior check points per block
CHECKS = 7
#: bisection rounds before giving up
MAX_ROUNDS = 30
#: most blocks one CL segment may be split into before giving up
MAX_PIECES = 4096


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


def linearize(
    machine: Machine,
    tips,
    axes,
    joints,
    tol: float,
    part_origin=(0.0, 0.0, 0.0),
    *,
    pass_index: int = 0,
    first_index: int = 0,
):
    """Subdivide a run of CL points until linear joint motion follows every segment within tol.

    A block is bisected where its sampled tip deviation exceeds tol: the new point
    is on the CL segment (tip lerp, axis slerp), its joints solved nearest to the
    lerped joints. Inside the singularity cone, where C is held and the sign of A
    may flip between neighbours (the joints jump by 2|A| for a tiny axis change),
    the new point is the joint-space midpoint (A lerped, C held) at the lerped
    tip instead, so the deviation of such a block shrinks with every round.

    Parameters and result as `bisect`'s, with ``tol`` in mm; the UnsafeError
    of a bisection that does not converge is a guard (finite joint moves
    converge).
    """
    tips = np.asarray(tips, dtype=float)
    seg_a, seg_b = tips[:-1], tips[1:]

    def deviation(_tips, _axes, q, owner):
        return block_deviation(machine, q[:-1], q[1:], seg_a[owner], seg_b[owner], part_origin)

    def failure(pieces, err):
        return f"linearisation within {tol:g} mm did not converge ({pieces} blocks, {err:.4f} mm)"

    run = (tips, axes, joints)
    return bisect(machine, run, part_origin, deviation, tol, failure, (pass_index, first_index))


def mid_joints(machine: Machine, p_mid, v_mid, q0, q1, part_origin) -> np.ndarray:
    """Joints of CL-path points between two written points, on their branch.

    Nearest in joint space to the lerped joints; where both ends and the new
    axis are outside the singularity cone on one A sign, that branch (C its
    azimuth unwound to the lerped C: nearest-in-joint-space could take the
    other branch where C turns fast); where both ends are in the cone at one
    held C, that C with A lerped (the joint-space midpoint).

    Parameters
    ----------
    p_mid, v_mid : (k, 3) float, the points' tips and unit axes, part frame
    q0, q1 : (k, 5) float, program joints of the written points either side
    part_origin : (3,) float, mm, W

    Returns
    -------
    (k, 5) float, program joints
    """
    s = machine.directions
    cone = math.radians(machine.singularity_cone)
    q_lerp = 0.5 * (q0 + q1)
    q_mid = solve_near(machine, p_mid, v_mid, q_lerp, part_origin)
    a0, a1 = q0[:, 3] * s[3], q1[:, 3] * s[3]
    tilt = np.arccos(np.clip(v_mid[:, 2], -1.0, 1.0))
    same = (np.abs(a0) >= cone) & (np.abs(a1) >= cone) & (tilt >= cone)
    same &= np.sign(a0) == np.sign(a1)
    if same.any():
        sign = np.sign(a0[same])
        phi = azimuth(v_mid[same]) + np.where(sign > 0, math.pi, 0.0)
        c = unwind(phi, q_lerp[same, 4] * s[4])
        q_mid[same] = joints_from_angles(
            machine, p_mid[same], sign * tilt[same] * s[3], c * s[4], part_origin
        )
    held = (np.abs(a0) < cone) & (np.abs(a1) < cone) & (q0[:, 4] == q1[:, 4])
    if held.any():
        q_mid[held] = joints_from_angles(
            machine, p_mid[held], q_lerp[held, 3], q_lerp[held, 4], part_origin
        )
    return q_mid


def bisect(machine: Machine, run, part_origin, block_error, tol: float, failure, where=(0, 0)):
    """Bisect the blocks of a run of CL points until ``block_error`` is within ``tol``.

    Each round, every block whose error exceeds ``tol`` gets its CL-path
    midpoint (tip lerp, axis slerp; joints by `mid_joints`).

    Parameters
    ----------
    run : (tips, axes, joints): tips and axes (m, 3) float, part frame, the CL
        points of one segment (m ≥ 2); joints (m, 5) float, program joints at
        those points (one branch)
    part_origin : (3,) float, mm, W
    block_error : callable (tips, axes, joints, owner) → (blocks,) float, where
        ``owner`` (blocks,) int is the CL segment each block lies on
    tol : float, in block_error's unit
    failure : callable (pieces, error) → str, the words of the non-convergence error
    where : (pass_index, first_index), for messages: the pass and the CL index of row 0

    Returns
    -------
    tips, axes : (k, 3) float, k ≥ m, the CL points plus inserted ones
    joints : (k, 5) float
    source : (k,) float, CL index + fraction along the CL segment of each point

    Raises
    ------
    UnsafeError
        Naming the pass and CL segment when bisection does not converge within
        MAX_ROUNDS rounds or MAX_PIECES blocks per CL segment.
    """
    tips, axes, joints = (np.asarray(a, dtype=float) for a in run)
    pass_index, first_index = where
    m = len(tips)
    src = np.arange(m, dtype=float)
    for rounds in range(MAX_ROUNDS + 1):
        owner = np.minimum(np.floor(src[:-1]).astype(int), m - 2)
        err = block_error(tips, axes, joints, owner)
        bad = np.flatnonzero(err > tol)
        if bad.size == 0:
            return tips, axes, joints, src
        pieces = np.bincount(owner, minlength=m - 1)
        worst = int(np.argmax(pieces[owner[bad]]))
        if pieces[owner[bad[worst]]] * 2 > MAX_PIECES or rounds == MAX_ROUNDS:
            break  # not converging: the error below
        p_mid = 0.5 * (tips[bad] + tips[bad + 1])
        v_mid = axes[bad] + axes[bad + 1]
        v_mid /= np.linalg.norm(v_mid, axis=1, keepdims=True)
        q_mid = mid_joints(machine, p_mid, v_mid, joints[bad], joints[bad + 1], part_origin)
        s_mid = 0.5 * (src[bad] + src[bad + 1])
        order = np.argsort(np.concatenate([src, s_mid]), kind="stable")
        tips = np.concatenate([tips, p_mid])[order]
        axes = np.concatenate([axes, v_mid])[order]
        joints = np.concatenate([joints, q_mid])[order]
        src = np.concatenate([src, s_mid])[order]
    i = int(owner[bad[worst]])
    raise UnsafeError(
        f"pass {pass_index}, CL segment {first_index + i}-{first_index + i + 1}: "
        f"{failure(pieces[i], err[bad[worst]])}"
    )
