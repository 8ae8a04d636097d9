"""TCP blocks' limit check: the poses the controller passes through between two points.

Under TCP kinematics (M428) the controller moves the tip straight in the part
frame and A, C linearly, so the joints' XYZ follow an arc between two written
points. `check_tcp` checks each block at enough poses (`tcp_samples`) that a
limit excess between them stays below TCP_EPS.
"""

from __future__ import annotations

import numpy as np

from sculptcam.errors import UnsafeError
from sculptcam.machine.kinematics import (
    LIMIT_EPS,
    joints_from_angles,
    limit_violation,
    within_limits,
)
from sculptcam.machine.spec import Machine

#: interior poses checked at least in each TCP block
TCP_CHECKS = 3
#: mm: most a joint may exceed its limit between the poses checked in a TCP block
TCP_EPS = 1e-6
#: poses checked at once (memory bound)
TCP_CHUNK = 200_000


def tcp_samples(machine: Machine, tips, joints, eps: float = TCP_EPS) -> np.ndarray:
    """How many poses to check inside each TCP block so no joint excess between them hides.

    Parameters
    ----------
    machine : Machine
    tips : (k + 1, 3) float, mm, part frame
    joints : (k + 1, 5) float, program joints (mm, rad)
    eps : float, mm

    Returns
    -------
    (k,) int, samples per block including both ends

    Notes
    -----
    Under TCP kinematics the control moves the tip straight (part frame) and A, C
    linearly, so joint XYZ follow ``J(s) = r + d + Rx(A(s))(Rz(C(s))(p(s) − r) − d)``,
    s ∈ [0, 1]. With α = |ΔA|, γ = |ΔC| (rad), ṗ = |Δp| and R ≥ |Rz(C)(p − r) − d|,
    each coordinate has |J''| ≤ M = (α + γ)² R + 2 (α + γ) ṗ, so between samples
    h apart it exceeds the larger sample by at most M h² / 8. n samples (h = 1/(n − 1))
    with M h² / 8 ≤ eps bound the unseen excess by eps; at least TCP_CHECKS inside,
    and at least one per degree of A or C.
    """
    tips = np.asarray(tips, dtype=float)
    q = np.asarray(joints, dtype=float)
    r, d = (
        np.asarray(machine.rot_point, dtype=float),
        np.array([0.0, machine.y_offset, machine.z_offset]),
    )
    turn = np.abs(np.diff(q[:, 3])) + np.abs(np.diff(q[:, 4]))
    travel = np.linalg.norm(np.diff(tips, axis=0), axis=1)
    reach = np.linalg.norm(tips - r, axis=1)
    radius = np.maximum(reach[:-1], reach[1:]) + np.linalg.norm(d)
    bound = turn**2 * radius + 2.0 * turn * travel
    n = np.ceil(np.sqrt(bound / (8.0 * eps))).astype(int) + 1
    per_degree = np.ceil(np.degrees(np.maximum(np.abs(np.diff(q[:, 3])), np.abs(np.diff(q[:, 4])))))
    return np.maximum.reduce([n, per_degree.astype(int) + 1, np.full(len(n), TCP_CHECKS + 2)])


def check_tcp(machine: Machine, tips, joints, origin, pass_index: int, src) -> None:
    """Check the poses between the points of a TCP run against the limits.

    Sampled densely enough (`tcp_samples`) that a limit excess between samples
    is below TCP_EPS; blocks are taken in chunks of at most TCP_CHUNK poses.

    Parameters
    ----------
    machine : Machine
    tips : (k + 1, 3) float, mm, part frame
    joints : (k + 1, 5) float, program joints (mm, rad)
    origin : (3,) float, mm, W: the part origin in the table frame at A = C = 0
    pass_index : int, the pass, for messages
    src : (k + 1,) float, the pass's CL point number of each row, for messages

    Raises
    ------
    UnsafeError
        Naming the pass and the CL point a block ends at, and the axis beyond
        its limit at the block's worst pose.
    """
    tips = np.asarray(tips, dtype=float)
    joints = np.asarray(joints, dtype=float)
    counts = tcp_samples(machine, tips, joints)
    ends = np.cumsum(counts)
    b0 = 0
    while b0 < len(counts):
        # the blocks b0 … b1 − 1: at least one, at most TCP_CHUNK poses otherwise
        base = ends[b0] - counts[b0]
        b1 = max(b0 + 1, int(np.searchsorted(ends, base + TCP_CHUNK, side="right")))
        block, q = _block_poses(machine, tips, joints, origin, counts, (b0, b1))
        ok = within_limits(machine, q)
        if not ok.all():
            bad = np.flatnonzero(~ok)
            i = int(block[bad[0]])
            worst = _worst_pose(machine, q[bad[block[bad] == i]])
            raise UnsafeError(
                f"pass {pass_index}, point {int(src[i + 1])}: "
                f"{limit_violation(machine, worst)} between CL points (TCP block)"
            )
        b0 = b1


def _block_poses(machine, tips, joints, origin, counts, blocks):
    """The poses checked in the TCP blocks ``blocks`` = (b0, b1), [b0, b1).

    Returns
    -------
    block : (poses,) int, the block of each pose
    q : (poses, 5) float, program joints
    """
    b0, b1 = blocks
    n = counts[b0:b1]
    block = np.repeat(np.arange(b0, b1), n)
    first = np.repeat(np.cumsum(n) - n, n)
    s = (np.arange(block.size) - first) / (counts[block] - 1.0)
    p = tips[block] + s[:, None] * (tips[block + 1] - tips[block])
    a = joints[block, 3] + s * (joints[block + 1, 3] - joints[block, 3])
    c = joints[block, 4] + s * (joints[block + 1, 4] - joints[block, 4])
    return block, joints_from_angles(machine, p, a, c, origin)


def _worst_pose(machine, q) -> np.ndarray:
    """(5,) float: of the poses ``q`` (m, 5) of one block, the worst for the first axis broken."""
    for k in range(5):
        lo, hi = machine.lower[k] - LIMIT_EPS, machine.upper[k] + LIMIT_EPS
        if np.any((q[:, k] < lo) | (q[:, k] > hi)):
            break
    over = np.maximum(q[:, k] - machine.upper[k], machine.lower[k] - q[:, k])
    return q[int(np.argmax(over))]
