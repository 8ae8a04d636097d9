"""TCP blocks: subdivided until the controller follows the CL path, checked against the limits.

Under TCP kinematics (M428) the controller moves the tip straight in the part
frame and A, C linearly between two written points, all on one parameter. The
CL path between two CL points is the tip lerp with the axis slerp (the
reference `linearize` and `machine.kinematics.bridge_branches` use). The tip
stays on it by construction; the tool axis does not: linear A and C bow away
from the great circle. `subdivide_tcp` inserts CL-path points until the
controller's axis stays within TCP_AXIS_TOL_DEG of the CL axis everywhere
(`axis_error_bound`). The joints' XYZ follow an arc between two written points,
so `check_tcp` checks each block at enough poses (`tcp_samples`) that a limit
excess between them stays below TCP_EPS, and the world position (the tip in
the table frame, which the controller checks against the axis limits too) at
every written point: it is linear in a block.

At a corner between two TCP blocks LinuxCNC blends: ``G64 P`` bounds the
tip's blend, but A and C blend over the same stretch and turn the tool off
the commanded axis. `blend_deviation` computes that turn (and the tip's
departure) from the controller's own parabolic-blend rule, and `blend_stops`
chooses the corners that stop exactly (G61) instead.
"""

from __future__ import annotations

import math

import numpy as np

from sculptcam.errors import UnsafeError
from sculptcam.machine.kinematics import (
    LIMIT_EPS,
    axis_from_angles,
    joints_from_angles,
    limit_violation,
    within_limits,
)
from sculptcam.machine.spec import AXES, AXIS_TOL_DEG, Machine
from sculptcam.machine.timing import controller_limits, segments
from sculptcam.postproc.linearize import bisect

#: interior poses checked at least in each TCP block
TCP_CHECKS = 3
#: mm: most a joint may exceed its limit between the poses checked in a TCP block
TCP_EPS = 1e-6
#: poses checked at once (memory bound)
TCP_CHUNK = 200_000
#: degrees: most the controller's tool axis may stray from the CL path's axis inside a
#: TCP block: twice the axis tolerance of a written point (AXIS_TOL_DEG, which the C
#: hold in the singularity cone uses up), so bisection converges there too
TCP_AXIS_TOL_DEG = 2.0 * AXIS_TOL_DEG
#: degrees: most the controller's blend of A and C at a TCP corner may turn the tool axis
#: off the commanded one (`blend_stops`); with TCP_AXIS_TOL_DEG between the commanded
#: axis and the CL path's, the axis stays within 0.05° of the CL axis
TCP_BLEND_AXIS_DEG = 0.03
#: rows from a TCP run's start within which the block after a corner may be the last one
#: in the controller's motion queue (`blend_deviation`): the kinematics switch before the
#: run empties the queue, and the task refills it a block or two ahead (LinuxCNC 2.9 on
#: the chair seat: at most 3 blocks queued during a run's first 5 blocks, at least 9 after)
SHALLOW_QUEUE_ROWS = 6
#: instants of a blend at which `blend_deviation` evaluates the pose (and the instant
#: at which the two blocks are equally far from the corner)
BLEND_SAMPLES = 33


def slerp(a, b, t) -> np.ndarray:
    """Row-wise great-circle interpolation of unit vectors (the CL path's axis).

    Parameters
    ----------
    a, b : (k, 3) float, unit (a ≠ −b)
    t : (k,) float, fractions

    Returns
    -------
    (k, 3) float, unit
    """
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    t = np.asarray(t, dtype=float)[:, None]
    omega = np.arccos(np.clip(np.einsum("ij,ij->i", a, b), -1.0, 1.0))[:, None]
    sin = np.sin(omega)
    far = sin > 1e-9
    safe = np.where(far, sin, 1.0)
    v = np.where(
        far,
        (np.sin((1.0 - t) * omega) * a + np.sin(t * omega) * b) / safe,
        (1.0 - t) * a + t * b,
    )
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def axis_error_bound(machine: Machine, joints, axes) -> np.ndarray:
    """Upper bound of the angle between the controller's and the CL path's axis in each block.

    Parameters
    ----------
    machine : Machine
    joints : (k + 1, 5) float, program joints of the written points (mm, rad)
    axes : (k + 1, 3) float, unit, part frame: the CL axes at those points

    Returns
    -------
    (k,) float, rad

    Notes
    -----
    At s ∈ [0, 1] of a block the controller's axis is u(s) = axis(A(s), C(s)),
    A and C linear, the CL axis w(s) = slerp(v0, v1, s). With α = |ΔA|, γ = |ΔC|
    and θ = ∠(v0, v1), |u''| ≤ (α + γ)² (u_AA = −u, |u_AC| = |cos A|,
    |u_CC| = |sin A|) and |w''| = θ², so d = u − w has |d''| ≤ M = (α + γ)² + θ²:
    between samples h apart |d| exceeds the larger sampled |d| by at most
    M h² / 8. The samples (``n`` per block, ends included) are as many as keep
    that term below a quarter of TCP_AXIS_TOL_DEG's chord; the bound is the
    largest sampled chord plus it, as an angle.
    """
    q = np.asarray(joints, dtype=float)
    v = np.asarray(axes, dtype=float)
    k = len(q) - 1
    if k < 1:
        return np.zeros(0)
    turn = np.abs(np.diff(q[:, 3])) + np.abs(np.diff(q[:, 4]))
    theta = np.arccos(np.clip(np.einsum("ij,ij->i", v[:-1], v[1:]), -1.0, 1.0))
    curv = turn**2 + theta**2
    eta = 0.25 * 2.0 * math.sin(0.5 * math.radians(TCP_AXIS_TOL_DEG))
    n = np.ceil(np.sqrt(curv / (8.0 * eta))).astype(np.int64) + 1
    n = np.maximum(n, 2)
    block = np.repeat(np.arange(k), n)
    first = np.repeat(np.cumsum(n) - n, n)
    s = (np.arange(block.size) - first) / (n[block] - 1.0)
    a = q[block, 3] + s * (q[block + 1, 3] - q[block, 3])
    c = q[block, 4] + s * (q[block + 1, 4] - q[block, 4])
    u = axis_from_angles(machine, a, c)
    w = slerp(v[block], v[block + 1], s)
    chord = np.zeros(k)
    np.maximum.at(chord, block, np.linalg.norm(u - w, axis=1))
    h = 1.0 / (n - 1.0)
    total = chord + curv * h**2 / 8.0
    return 2.0 * np.arcsin(np.minimum(1.0, 0.5 * total))


def subdivide_tcp(
    machine: Machine,
    tips,
    axes,
    joints,
    part_origin=(0.0, 0.0, 0.0),
    tol_deg: float = TCP_AXIS_TOL_DEG,
    *,
    pass_index: int = 0,
    first_index: int = 0,
):
    """Bisect a run of TCP blocks until the controller's axis follows the CL path within tol.

    Every block whose `axis_error_bound` exceeds ``tol_deg`` gets its CL-path
    midpoint (tip lerp, axis slerp), with joints on the block's branch
    (`linearize.mid_joints`); rounds repeat until every block is within. The tip needs
    nothing: the controller moves it straight along the CL segment, and every
    written point lies on it.

    Parameters and result as `linearize.bisect`'s, with the tolerance
    ``tol_deg`` in degrees.
    """

    def failure(pieces, err):
        return (
            f"TCP subdivision to a tool axis within {tol_deg:g}° of the CL path did not "
            f"converge ({pieces} blocks, {math.degrees(err):.4f}° off)"
        )

    def error(_tips, v, q, _owner):
        return axis_error_bound(machine, q, v)

    run, tol = (tips, axes, joints), math.radians(tol_deg)
    return bisect(machine, run, part_origin, error, tol, failure, (pass_index, first_index))


def world_violation(machine: Machine, tips, part_origin):
    """The first TCP pose whose world position is outside the X Y Z limits.

    Under TCP kinematics LinuxCNC checks the world position too: the tip in
    the table frame (the program position plus the work offset W; the gauge
    line is the tool length above it, which the machine's limits for the tip
    already count). It is linear along a TCP block, so the written points
    suffice.

    Parameters
    ----------
    machine : Machine, with the limits of the tool's tip
    tips : (k, 3) float, mm, part frame
    part_origin : (3,) float, mm, W

    Returns
    -------
    (index, words) of the first pose outside, or None
    """
    world = np.asarray(tips, dtype=float) + np.asarray(part_origin, dtype=float)
    lo, hi = machine.lower[:3], machine.upper[:3]
    out = (world < lo - LIMIT_EPS) | (world > hi + LIMIT_EPS)
    rows = np.flatnonzero(out.reshape(-1, 3).any(axis=1))
    if rows.size == 0:
        return None
    i = int(rows[0])
    w = world.reshape(-1, 3)[i]
    k = int(np.argmax(out.reshape(-1, 3)[i]))
    name = AXES[k]
    ax = machine.axes[k]
    return i, (
        f"world {name} = {w[k]:.3f} mm (TCP: tip in the table frame) beyond "
        f"the {name} limit {ax.min:g}…{ax.max:g}"
    )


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
    """Check a TCP run against the limits as the controller does: world position and joints.

    The world position (`world_violation`) at every written point; the joints
    at poses between the points sampled densely enough (`tcp_samples`) that a
    limit excess between samples is below TCP_EPS; blocks are taken in chunks
    of at most TCP_CHUNK poses.

    Parameters
    ----------
    machine : Machine, with the limits of the tool's tip
    tips : (k + 1, 3) float, mm, part frame
    joints : (k + 1, 5) float, program joints (mm, rad)
    origin : (3,) float, mm, W: the part origin in the table frame at A = C = 0
    pass_index : int, the pass, for messages
    src : (k + 1,) float, the pass's CL point number of each row, for messages

    Raises
    ------
    UnsafeError
        Naming the pass and the CL point (a point outside in the world) or the
        CL point a block ends at, and the axis beyond its limit at the block's
        worst pose.
    """
    tips = np.asarray(tips, dtype=float)
    joints = np.asarray(joints, dtype=float)
    outside = world_violation(machine, tips, origin)
    if outside is not None:
        i, words = outside
        raise UnsafeError(f"pass {pass_index}, {_point(src[i])}: {words} (TCP block)")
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
                f"pass {pass_index}, {_point(src[i + 1])}: "
                f"{limit_violation(machine, worst)} between CL points (TCP block)"
            )
        b0 = b1


def _point(src: float) -> str:
    """A written point in messages: its CL point number, or where between two it lies."""
    src = float(src)
    return f"point {src:g}" if src == int(src) else f"between CL points near {src:.2f}"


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


def _segment_limits(machine: Machine, tips, joints, feed: float):
    """Length, velocity and acceleration of each TCP block as LinuxCNC plans it.

    The planner's coordinates under TCP are the tip (mm) and A, C (degrees); a
    block's length L is its tip length (its A/C length if the tip stands), its
    velocity the feed held to ``L / max_k(d_k / v_k)`` and its acceleration
    ``L / max_k(d_k / a_k)`` over the axes k that move by d_k
    (``getStraightVelocity``, ``getStraightAcceleration``; as `machine.timing`).

    Returns
    -------
    length : (k - 1,) float; still : (k - 1,) bool, the tip stands;
    vel : (k - 1,) float, units/s; acc : (k - 1,) float, units/s² (inf: no limit)
    """
    p = np.asarray(tips, dtype=float)
    q = np.c_[p, np.degrees(np.asarray(joints, dtype=float)[:, 3:])]
    length, cart, _, vel, acc, *_ = segments(
        q[:-1], q[1:], False, False, float(feed), controller_limits(machine)
    )
    return length, ~cart, vel, acc


def blend_deviation(machine: Machine, tips, joints, feed: float, tolerance: float):
    """How far LinuxCNC's parabolic blend at each corner of a TCP run turns the axis and tip.

    Under M428 every block that turns A or C ends in a parabolic blend
    (``tp.c``: no blend arc or tangent junction when a rotary axis moves). The
    current block decelerates to rest at half its acceleration a₀; once it is on
    that final deceleration and slower than the blend velocity v_b
    (``tpComputeBlendVelocity``: both blocks' triangle velocities √(a L), their
    feeds and 2 √(a₀ P / cos θ) with θ half the supplement of the tip's turn),
    the next block starts and accelerates at its own tangential acceleration
    a₁ (half its limit when it too ends in a blend, the whole when it ends in
    an exact stop: LinuxCNC 2.9 drives it at its requested speed, the blend's
    ramped target only applies to synchronised motion). For t ∈ [0, v_b / a₀]
    the current block is d₁ = (v_b − a₀ t)² / (2 a₀) short of the corner and the
    next one d₂ = a₁ t² / 2 past it (held to its own speed and length), so

        tip = c − d₁ u₁ + d₂ u₂,    (A, C) = (A, C)_c − d₁ q₁ + d₂ q₂

    with u the blocks' tip directions and q their A/C change per unit length.
    The deviation is measured against the commanded path at the point nearest
    the tip: the angle between the axis there (A, C interpolated along the
    block) and the blended axis, and the tip's distance from the path. A block
    queued last is blended as not yet final (its triangle velocity over half
    its length, ``tpCalculateTriangleVel``), which raises v_b: both are taken
    for the run's first `SHALLOW_QUEUE_ROWS` rows, where the queue is short,
    and for a next block that ends in an exact stop (on the controller such a
    block blends in as though queued last; the whole length is taken
    elsewhere). Against LinuxCNC's own blends at the corners of three
    chair-seat TCP programs the measured axis deviation is at most 1.11 times
    this one (the 99th percentile of the ratio 1.03; docs/machines.md, "TCP
    corners").

    Parameters
    ----------
    machine : Machine
    tips : (k, 3) float, mm, the run's tips (part frame)
    joints : (k, 5) float, program joints (mm, rad)
    feed : float, mm/min, the run's G94 feed
    tolerance : float, mm, the ``G64 P`` tolerance (0: none)

    Returns
    -------
    axis : (k, 2) float, degrees: at row i the largest axis deviation of the blend
        at the corner ending row i's block, ``[:, 0]`` when the next block ends
        in a blend, ``[:, 1]`` when it ends in an exact stop; 0 at the first and
        last rows; inf where a block turns on the spot (no tip motion: no stop
        is left out there)
    tip : (k, 2) float, mm, the tip's largest distance from the commanded path,
        likewise
    """
    p = np.asarray(tips, dtype=float)
    q = np.asarray(joints, dtype=float)
    k = len(p)
    axis_dev = np.zeros((k, 2))
    tip_dev = np.zeros((k, 2))
    if k < 3:
        return axis_dev, tip_dev
    length, still, vel, acc = _segment_limits(machine, p, q, feed)
    ac = q[:, 3:]
    seg = np.diff(p, axis=0)
    safe = np.where(still, 1.0, length)
    u = np.where(still[:, None], 0.0, seg / safe[:, None])
    rate = np.where(still[:, None], 0.0, np.diff(ac, axis=0) / safe[:, None])
    i0, i1 = np.arange(k - 2), np.arange(1, k - 1)  # the blocks before and after each corner
    corner = np.arange(1, k - 1)
    l0, l1, v0, v1 = length[i0], length[i1], vel[i0], vel[i1]
    a0 = 0.5 * acc[i0]
    cos_dir = np.einsum("ij,ij->i", u[i0], u[i1])
    theta = 0.5 * np.arccos(np.clip(-cos_dir, -1.0, 1.0))
    capped = (tolerance > 0.0) & (np.cos(theta) > math.cos(0.5 * math.pi - 1e-3))
    v_tol = 2.0 * np.sqrt(a0 * tolerance / np.where(capped, np.cos(theta), 1.0))
    s = np.linspace(0.0, 1.0, BLEND_SAMPLES)
    bad = still[i0] | still[i1] | ~np.isfinite(a0) | ~np.isfinite(acc[i1]) | (v0 <= 0) | (v1 <= 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        for col, scale in enumerate((0.5, 1.0)):
            a1 = scale * acc[i1]
            shallow = (corner < SHALLOW_QUEUE_ROWS) | (col == 1)
            for reach_len in (l1, np.where(shallow, 0.5 * l1, l1)):  # final, or queued last
                r0 = np.minimum(np.sqrt(a0 * l0), v0)
                r1 = np.minimum(np.sqrt(a1 * reach_len), v1)
                t_blend = np.minimum(np.minimum(l0 / r0, l1 / r1), np.maximum(r0 / a0, r1 / a1))
                vb = np.minimum(r0, t_blend * a0)
                vb = np.where(capped, np.minimum(vb, v_tol), vb)
                # the instants sampled, and the one at which the two blocks are equally far
                # from the corner (where the deviation of a straight corner peaks)
                meet = np.minimum(vb / (a0 + np.sqrt(a0 * a1)), vb / a0)
                t = np.c_[(vb / a0)[:, None] * s[None, :], meet]
                d1 = (vb[:, None] - a0[:, None] * t) ** 2 / (2.0 * a0[:, None])
                t_top = (v1 / a1)[:, None]
                d2 = np.where(t <= t_top, 0.5 * a1[:, None] * t**2, v1[:, None] * (t - 0.5 * t_top))
                d1 = np.minimum(d1, l0[:, None])
                d2 = np.minimum(d2, l1[:, None])
                c = p[corner][:, None, :]
                pose = c - d1[..., None] * u[i0][:, None, :] + d2[..., None] * u[i1][:, None, :]
                ang = (
                    ac[corner][:, None, :]
                    - d1[..., None] * rate[i0][:, None, :]
                    + d2[..., None] * rate[i1][:, None, :]
                )
                # the nearest point of the commanded path: on the block before or after
                x0 = np.clip(np.einsum("jsk,jk->js", pose - p[i0][:, None, :], u[i0]), 0, None)
                x0 = np.minimum(x0, l0[:, None])
                f0 = p[i0][:, None, :] + x0[..., None] * u[i0][:, None, :]
                x1 = np.clip(np.einsum("jsk,jk->js", pose - c, u[i1]), 0, None)
                x1 = np.minimum(x1, l1[:, None])
                f1 = c + x1[..., None] * u[i1][:, None, :]
                e0 = np.linalg.norm(pose - f0, axis=2)
                e1 = np.linalg.norm(pose - f1, axis=2)
                first = e0 <= e1
                ref = np.where(
                    first[..., None],
                    ac[i0][:, None, :] + x0[..., None] * rate[i0][:, None, :],
                    ac[corner][:, None, :] + x1[..., None] * rate[i1][:, None, :],
                )
                w = axis_from_angles(machine, ang[..., 0], ang[..., 1])
                r = axis_from_angles(machine, ref[..., 0], ref[..., 1])
                sin = np.linalg.norm(np.cross(w, r), axis=2)
                dev = np.degrees(np.arctan2(sin, np.einsum("jsk,jsk->js", w, r))).max(axis=1)
                off = np.minimum(e0, e1).max(axis=1)
                dev = np.where(bad, np.inf, np.nan_to_num(dev, nan=np.inf))
                off = np.where(bad, np.inf, np.nan_to_num(off, nan=np.inf))
                axis_dev[corner, col] = np.maximum(axis_dev[corner, col], dev)
                tip_dev[corner, col] = np.maximum(tip_dev[corner, col], off)
    return axis_dev, tip_dev


def blend_stops(
    machine: Machine,
    tips,
    joints,
    feed: float,
    tolerance: float,
    tip_tol: float,
    axis_tol_deg: float = TCP_BLEND_AXIS_DEG,
) -> np.ndarray:
    """(k,) bool: the rows of a TCP run whose block ends in an exact stop (G61).

    The last row stops (the turn into the retract); every other corner stops
    where LinuxCNC's blend there (`blend_deviation`) would turn the tool axis
    more than ``axis_tol_deg`` off the commanded one or take the tip more than
    ``tip_tol`` off the commanded path. A block that ends in an exact stop
    accelerates at its whole limit, so the blend before it is asymmetric and
    larger: the corners are decided from the run's end backwards, each knowing
    whether the block after it stops.

    Parameters
    ----------
    machine : Machine
    tips : (k, 3) float, mm, part frame
    joints : (k, 5) float, program joints (mm, rad)
    feed : float, mm/min, the run's G94 feed
    tolerance : float, mm, the program's ``G64 P``
    tip_tol : float, mm, most the blend may take the tip off the commanded path
    axis_tol_deg : float, degrees
    """
    k = len(np.asarray(tips))
    stop = np.zeros(k, dtype=bool)
    if k == 0:
        return stop
    stop[-1] = True
    axis_dev, tip_dev = blend_deviation(machine, tips, joints, feed, tolerance)
    too_far = (axis_dev > axis_tol_deg) | (tip_dev > tip_tol)
    for i in range(k - 2, 0, -1):
        stop[i] = bool(too_far[i, 1 if stop[i + 1] else 0])
    return stop
