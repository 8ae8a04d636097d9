"""Table-rotary-tilting A/C kinematics (LinuxCNC ``xyzac-trt``), vectorised.

Frames and formulas are those of docs/conventions.md. ``joints`` are program values
``(X, Y, Z, A, C)`` in mm and radians: XYZ the tool-tip joint coordinates
under identity kinematics (G43 active), A and C with the machine file's
direction signs applied (program = direction × formula value). ``tip`` and
``axis`` are in the part frame; ``part_origin`` W is where the part frame's
origin sits in the table frame at A = C = 0 (``p_table = p_part + W``).

Solutions of the inverse: branch N has the formulas' A ≤ 0
(``A = −acos(vz)``, ``C = atan2(−vx, −vy)``, 0 at the pole), branch P has A ≥ 0
and C + 180°. One helper (`_branch_angles`) writes them, one (`_nearest_angles`)
the nearest-in-joint-space choice that `solve_near` and `plan_pass` share.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sculptcam.errors import UnsafeError
from sculptcam.geometry.frames import slerp_rows
from sculptcam.machine.spec import AXES, Machine

TWO_PI = 2.0 * math.pi
#: limit slack for round-off, in mm and rad
LIMIT_EPS = 1e-9


def _geometry(machine: Machine):
    r = np.asarray(machine.rot_point, dtype=float)
    d = np.array([0.0, machine.y_offset, machine.z_offset])
    return r, d


def _rx(v, a):
    """Rotate (..., 3) vectors by Rx(a), a (...,)."""
    c, s = np.cos(a), np.sin(a)
    return np.stack([v[..., 0], c * v[..., 1] - s * v[..., 2], s * v[..., 1] + c * v[..., 2]], -1)


def _rz(v, a):
    """Rotate (..., 3) vectors by Rz(a), a (...,)."""
    c, s = np.cos(a), np.sin(a)
    return np.stack([c * v[..., 0] - s * v[..., 1], s * v[..., 0] + c * v[..., 1], v[..., 2]], -1)


def axis_from_angles(machine: Machine, a, c) -> np.ndarray:
    """Tool axis (tip → spindle) in the part frame for program angles.

    Parameters
    ----------
    a, c : (...,) float, rad, program A and C

    Returns
    -------
    axis : (..., 3) float, unit, part frame
    """
    s = machine.directions
    a = np.asarray(a, dtype=float) * s[3]
    c = np.asarray(c, dtype=float) * s[4]
    sa = np.sin(a)
    return np.stack([sa * np.sin(c), sa * np.cos(c), np.cos(a)], -1)


def forward(machine: Machine, joints, part_origin=(0.0, 0.0, 0.0)):
    """Joints → tool tip and tool axis in the part frame.

    Parameters
    ----------
    joints : (..., 5) float, program X Y Z (mm) A C (rad)
    part_origin : (3,) float, mm, W in the table frame

    Returns
    -------
    tip : (..., 3) float, mm, part frame
    axis : (..., 3) float, unit, part frame
    """
    q = np.asarray(joints, dtype=float) * machine.directions
    r, d = _geometry(machine)
    a, c = q[..., 3], q[..., 4]
    table = r + _rz(_rx(q[..., :3] - r - d, -a) + d, -c)
    tip = table - np.asarray(part_origin, dtype=float)
    sa = np.sin(a)
    axis = np.stack([sa * np.sin(c), sa * np.cos(c), np.cos(a)], -1)
    return tip, axis


def joints_from_angles(machine: Machine, tip, a, c, part_origin=(0.0, 0.0, 0.0)) -> np.ndarray:
    """Joint XYZ that put the tip at ``tip`` (part frame) for given program angles.

    Parameters
    ----------
    tip : (..., 3) float, mm, part frame
    a, c : (...,) float, rad, program A and C

    Returns
    -------
    joints : (..., 5) float, program values
    """
    s = machine.directions
    ak = np.asarray(a, dtype=float) * s[3]
    ck = np.asarray(c, dtype=float) * s[4]
    r, d = _geometry(machine)
    table = np.asarray(tip, dtype=float) + np.asarray(part_origin, dtype=float)
    shape = np.broadcast_shapes(table.shape[:-1], ak.shape, ck.shape)
    table = np.broadcast_to(table, (*shape, 3))
    ak, ck = np.broadcast_to(ak, shape), np.broadcast_to(ck, shape)
    xyz = r + d + _rx(_rz(table - r, ck) - d, ak)
    out = np.concatenate([xyz, ak[..., None], ck[..., None]], -1)
    return out * s


def inverse(machine: Machine, tip, axis, part_origin=(0.0, 0.0, 0.0)):
    """Both inverse solutions for tool tips and axes in the part frame.

    Parameters
    ----------
    tip : (..., 3) float, mm, part frame
    axis : (..., 3) float, unit, part frame (tip → spindle)

    Returns
    -------
    joints_n, joints_p : (..., 5) float, program values; N has the formulas'
        A ≤ 0, P has A ≥ 0; C in (−π, π] before the direction sign. At the pole
        (vertical axis, vx = vy = 0) A is +0 and C is 0 for N and π for P
        (`azimuth`).
    """
    axis = np.asarray(axis, dtype=float)
    tilt = np.arccos(np.clip(axis[..., 2], -1.0, 1.0))
    (an, cn), (ap, cp) = _branch_angles(tilt, azimuth(axis))
    s = machine.directions
    jn = joints_from_angles(machine, tip, an * s[3], cn * s[4], part_origin)
    jp = joints_from_angles(machine, tip, ap * s[3], cp * s[4], part_origin)
    return jn, jp


def azimuth(axis) -> np.ndarray:
    """Branch N's C (formula value, rad, in (−π, π]) for tool axes: ``atan2(−vx, −vy)``.

    At the pole (vx = vy = 0) it is 0, not atan2(−0, −0) = −π: ``+ 0.0`` turns
    the negated zeros into +0.
    """
    axis = np.asarray(axis, dtype=float)
    return np.arctan2(0.0 - axis[..., 0], 0.0 - axis[..., 1])


def unwind(c, c_ref):
    """C + 2πk nearest to ``c_ref`` (cumulative C, never a modulo jump). rad, broadcast."""
    c = np.asarray(c, dtype=float)
    return c + TWO_PI * np.round((np.asarray(c_ref, dtype=float) - c) / TWO_PI)


def _branch_angles(tilt, phi, c_ref=0.0):
    """Both inverse solutions' formula angles, C unwound to ``c_ref`` (rad, broadcast).

    docs/conventions.md: N = (−tilt, φ), P = (+tilt, φ + π), with φ = `azimuth`; C is
    the 2πk turn nearest ``c_ref`` (0: C in [−π, π]).

    Returns
    -------
    (a_n, c_n), (a_p, c_p)
    """
    # unwind()'s formula, inline: this also runs once per point on floats (`_follow`)
    c_n = phi + TWO_PI * np.round((c_ref - phi) / TWO_PI)
    phi_p = phi + math.pi
    c_p = phi_p + TWO_PI * np.round((c_ref - phi_p) / TWO_PI)
    return (0.0 - tilt, c_n), (tilt, c_p)


def _nearest_angles(tilt, phi, vx, vy, a_ref, c_ref, cone: float):
    """Formula (A, C) nearest in joint space to (a_ref, c_ref), floats or arrays.

    Of the two branches the smaller |ΔA| + |ΔC| wins (a tie: N). Inside the
    singularity cone (tilt < cone, rad) C is held at ``c_ref`` and A = ±tilt with
    the sign that tilts the axis toward (vx, vy) at that C (a tie: the sign of
    ``a_ref``).
    """
    (an, cn), (ap, cp) = _branch_angles(tilt, phi, c_ref)
    use_p = np.abs(ap - a_ref) + np.abs(cp - c_ref) < np.abs(an - a_ref) + np.abs(cn - c_ref)
    a, c = np.where(use_p, ap, an), np.where(use_p, cp, cn)
    held = tilt < cone
    if np.any(held):
        proj = vx * np.sin(c_ref) + vy * np.cos(c_ref)
        sign = np.where(proj > 0, 1.0, np.where(proj < 0, -1.0, np.where(a_ref < 0, -1.0, 1.0)))
        a, c = np.where(held, sign * tilt, a), np.where(held, c_ref, c)
    return a, c


def arc_min_tilt(a, b) -> np.ndarray:
    """Smallest tilt from +Z along the great-circle arcs a → b (the axis slerp), rad.

    Parameters
    ----------
    a, b : (..., 3) float, unit axes (the arc is the shorter one; a = b: a point)

    Returns
    -------
    (...,) float, rad: the angle between +Z and the arc's nearest point, which is
    the foot of +Z on the arc's great circle when that lies between a and b,
    else the nearer end.
    """
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    ends = np.minimum(
        np.arccos(np.clip(a[..., 2], -1.0, 1.0)), np.arccos(np.clip(b[..., 2], -1.0, 1.0))
    )
    n = np.cross(a, b)
    nn = np.linalg.norm(n, axis=-1)
    ok = nn > 1e-15
    n = n / np.where(ok, nn, 1.0)[..., None]
    # foot of +Z on the great circle: z − (z·n) n, normalised
    foot = np.zeros(np.broadcast_shapes(a.shape, b.shape))
    foot[..., 2] = 1.0
    foot = foot - n[..., 2:3] * n
    fl = np.linalg.norm(foot, axis=-1)
    inside = ok & (fl > 1e-15)
    foot = foot / np.where(inside, fl, 1.0)[..., None]
    # between a and b: a × foot and foot × b both turn the way a × b does
    inside &= (np.einsum("...i,...i->...", np.cross(a, foot), n) >= 0.0) & (
        np.einsum("...i,...i->...", np.cross(foot, b), n) >= 0.0
    )
    mid = np.arccos(np.clip(foot[..., 2], -1.0, 1.0))
    return np.where(inside, np.minimum(mid, ends), ends)


def within_limits(machine: Machine, joints) -> np.ndarray:
    """(...,) bool: every axis inside its limits (program values, with 1e-9 slack)."""
    q = np.asarray(joints, dtype=float)
    return np.all((q >= machine.lower - LIMIT_EPS) & (q <= machine.upper + LIMIT_EPS), axis=-1)


def limit_violation(machine: Machine, joint: np.ndarray) -> str:
    """Words for the first axis of one joint vector outside its limits ('' when inside).

    Values with 3 decimals (mm or degrees), so a violation by a few µm is not shown
    as the limit itself (absurd magnitudes, ≥ 1e9, in 6 significant digits); a
    non-finite joint is named as such.
    """
    lo, hi = machine.lower, machine.upper
    for k, name in enumerate(AXES):
        v = float(joint[k])
        if not math.isfinite(v):
            return f"{name} = NaN (not a number)"
        if v < lo[k] - LIMIT_EPS or v > hi[k] + LIMIT_EPS:
            ax = machine.axes[k]
            shown = math.degrees(v) if k >= 3 else v
            unit = "°" if k >= 3 else " mm"
            text = f"{shown:.3f}" if abs(shown) < 1e9 else f"{shown:.6g}"
            limits = machine.z_words() if k == 2 else f"{ax.min:g}…{ax.max:g}"
            return f"{name} = {text}{unit} beyond the {name} limit {limits}"
    return ""


def solve_near(machine: Machine, tip, axis, reference, part_origin=(0.0, 0.0, 0.0)):
    """The inverse solution nearest in joint space to ``reference``, vectorised.

    C is unwound to the reference C; of the two branches the one with the
    smaller |ΔA| + |ΔC| wins. Inside the singularity cone (tilt below
    ``machine.singularity_cone``) C is held at the reference and the sign of A
    is the one that best reproduces the axis.

    Parameters
    ----------
    tip, axis : (n, 3) float, part frame
    reference : (n, 5) float, program joints

    Returns
    -------
    joints : (n, 5) float, program values
    """
    axis = np.asarray(axis, dtype=float)
    ref = np.asarray(reference, dtype=float)
    s = machine.directions
    ak_ref, ck_ref = ref[..., 3] * s[3], ref[..., 4] * s[4]
    tilt = np.arccos(np.clip(axis[..., 2], -1.0, 1.0))
    cone = math.radians(machine.singularity_cone)
    ak, ck = _nearest_angles(tilt, azimuth(axis), axis[..., 0], axis[..., 1], ak_ref, ck_ref, cone)
    return joints_from_angles(machine, tip, ak * s[3], ck * s[4], part_origin)


def rapid_seconds(machine: Machine, q0, q1) -> float:
    """s: the slowest axis's travel from ``q0`` to ``q1`` (program joints) at its rapid velocity.

    The time of one joint move without acceleration: the measure by which a pass
    start's branch is chosen (`plan_pass`).
    """
    travel = np.abs(np.asarray(q1, dtype=float) - np.asarray(q0, dtype=float))
    return float(60.0 * np.max(travel / machine.rapid_velocity))


# ---------------------------------------------------------------------------
# Solution choice along a pass


@dataclass(frozen=True)
class Segment:
    """A run of CL points machined on one branch without a link.

    start, stop : int, CL point indices of the pass, inclusive (stop > start)
    joints : (stop - start + 1, 5) float, program values at those points
    """

    start: int
    stop: int
    joints: np.ndarray


def _follow(tilt, phi, axis, start, branch_p, c_ref, cone, pole):
    """Joint angles (formula values) from ``start`` to the end, branch-continuous.

    ``branch_p`` picks the solution at ``start``; its C is unwound to ``c_ref``.
    The choice is sequential. From a point outside the singularity cone to the
    next one, where the CL axis arc between them (``pole[i - 1]``, `arc_min_tilt`)
    stays outside the cone too, the branch is kept (the sign of A: joint motion
    between two axes on different branches would take the tool through the
    vertical, away from the CL's axes), C the azimuth unwound to the last C;
    elsewhere (through or in the cone) the nearest in joint space
    (`_nearest_angles`), which prefers the A-sign flip through the pole.
    """
    n = len(tilt)
    a_out = [0.0] * (n - start)
    c_out = [0.0] * (n - start)
    # start point: a vertical start takes the azimuth of the first tilted point
    first = start
    while first < n and tilt[first] < cone:
        first += 1
    base = phi[first] if first < n else c_ref
    (a_n, c_n), (a_p, c_p) = _branch_angles(tilt[start], base, c_ref)
    a, c = (float(a_p), float(c_p)) if branch_p else (float(a_n), float(c_n))
    a_out[0], c_out[0] = a, c
    for i in range(start + 1, n):
        if tilt[i] >= cone and tilt[i - 1] >= cone and pole[i - 1] >= cone:
            if a < 0.0:
                a, c = -tilt[i], phi[i] + TWO_PI * round((c - phi[i]) / TWO_PI)
            else:
                phi_p = phi[i] + math.pi
                a, c = tilt[i], phi_p + TWO_PI * round((c - phi_p) / TWO_PI)
        else:
            a, c = _nearest_angles(tilt[i], phi[i], axis[i][0], axis[i][1], a, c, cone)
            a, c = float(a), float(c)
        a_out[i - start], c_out[i - start] = a, c
    return np.array(a_out), np.array(c_out)


def _branch_reach(machine: Machine, tips, tilt, phi, part_origin, c_start):
    """Which CL points are inside the limits on branch N (A = −tilt) and P
    (A = +tilt, C + π): (ok_n, ok_p, joints_n, joints_p)."""
    s = machine.directions
    n = len(tips)
    cone = math.radians(machine.singularity_cone)
    # Points outside the limits on both branches: nothing can machine them. Inside
    # the cone C is free and `_follow` holds it: at the C of the last tilted point
    # before (or, leading the pass, the first one after; c_start when none is
    # tilted), on either branch (C or C + π) and with either sign of A.
    in_cone = tilt < cone
    held = phi.copy()
    if in_cone.any():
        tilted_idx = np.flatnonzero(~in_cone)
        if tilted_idx.size == 0:
            held[:] = c_start * s[4]
        else:
            prev = np.maximum.accumulate(np.where(~in_cone, np.arange(n), -1))
            held = phi[np.where(prev < 0, tilted_idx[0], prev)]
    jn = joints_from_angles(machine, tips, -tilt * s[3], held * s[4], part_origin)
    jp = joints_from_angles(machine, tips, tilt * s[3], (held + math.pi) * s[4], part_origin)
    ok_n, ok_p = within_limits(machine, jn), within_limits(machine, jp)
    if in_cone.any():
        flip_n = joints_from_angles(machine, tips, tilt * s[3], held * s[4], part_origin)
        flip_p = joints_from_angles(
            machine, tips, -tilt * s[3], (held + math.pi) * s[4], part_origin
        )
        ok_n |= in_cone & within_limits(machine, flip_n)
        ok_p |= in_cone & within_limits(machine, flip_p)
    return ok_n, ok_p, jn, jp


def branch_reach(machine: Machine, tips, axes, part_origin=(0.0, 0.0, 0.0), c_start=0.0):
    """(ok_n, ok_p): whether each CL point (tips, axes (n, 3), part frame) is inside
    the machine's limits on branch N and on branch P."""
    tips = np.asarray(tips, dtype=float)
    axes = np.asarray(axes, dtype=float)
    tilt = np.arccos(np.clip(axes[:, 2], -1.0, 1.0))
    ok_n, ok_p, _, _ = _branch_reach(machine, tips, tilt, azimuth(axes), part_origin, c_start)
    return ok_n, ok_p


def bridge_branches(machine: Machine, tips, axes, part_origin=(0.0, 0.0, 0.0), depth=12):
    """Insert CL points (tip lerp, axis slerp: on the CL segment itself) where two
    neighbouring points share no branch inside the limits, so that `plan_pass` can
    split the pass at a point both branches reach.

    Between a point reachable only on branch N and one reachable only on P there
    is no way to cut the segment on one branch; its points are bisected (up to
    ``depth`` times) for one reachable on both. Segments where none is found are
    left as they are (`plan_pass` then names them).

    Returns
    -------
    tips, axes : (m, 3), m ≥ n; source : (m,) float, the fractional index of each
        row in the input (integers for the input's own rows)
    """
    tips = np.asarray(tips, dtype=float)
    axes = np.asarray(axes, dtype=float)
    ok_n, ok_p = branch_reach(machine, tips, axes, part_origin)
    shared = (ok_n[:-1] & ok_n[1:]) | (ok_p[:-1] & ok_p[1:])
    if shared.all():  # the usual case: nothing to bridge
        return tips, axes, np.arange(len(tips), dtype=float)
    out_t, out_a, out_s = [tips[0]], [axes[0]], [0.0]
    for i in range(len(tips) - 1):
        if not shared[i]:
            lo, hi = 0.0, 1.0
            lo_set = (ok_n[i], ok_p[i])
            for _ in range(depth):
                t = 0.5 * (lo + hi)
                tip = tips[i] * (1 - t) + tips[i + 1] * t
                ax = slerp_rows(axes[i], axes[i + 1], np.array([t]))[0]
                mn, mp = branch_reach(machine, tip[None], ax[None], part_origin)
                m_set = (bool(mn[0]), bool(mp[0]))
                if (m_set[0] and m_set[1]) or not any(m_set):
                    if m_set[0] and m_set[1]:
                        out_t.append(tip)
                        out_a.append(ax)
                        out_s.append(i + t)
                    break
                # keep the half whose ends still share no branch
                if (m_set[0] and lo_set[0]) or (m_set[1] and lo_set[1]):
                    lo, lo_set = t, m_set
                else:
                    hi = t
        out_t.append(tips[i + 1])
        out_a.append(axes[i + 1])
        out_s.append(float(i + 1))
    return np.array(out_t), np.array(out_a), np.array(out_s)


def plan_pass(
    machine: Machine,
    tips,
    axes,
    part_origin=(0.0, 0.0, 0.0),
    c_start: float = 0.0,
    pass_index: int = 0,
    q_from=None,
) -> list[Segment]:
    """Choose the inverse solution along one pass, splitting it where one branch cannot go on.

    At the start of each segment both branches are followed (nearest in joint
    space, cumulative C unwound to the current C; on a machine whose C travel is
    short, also starting one or two turns away): a branch that keeps the
    whole rest of the pass inside the limits wins, the preferred A sign first;
    otherwise the one that goes farthest, and the pass is split there (the next
    segment starts again at the last point the old one reached, so no CL segment
    is lost). With ``q_from``, where both A signs keep the rest of the pass
    inside the limits, the one whose start the machine reaches sooner from
    ``q_from`` (or from the end of the segment before) wins instead
    (`rapid_seconds`; a tie: the preferred sign). Linking the segments
    (retract, reorient, re-approach) is the caller's.

    Parameters
    ----------
    tips, axes : (n, 3) float, part frame; n ≥ 2
    c_start : float, rad, program C before the pass (C is unwound to it)
    pass_index : int, for messages
    q_from : (5,) float or None, program joints where the machine is before the
        pass (the end of the one before): choose between the two A signs by the
        time to reach the start

    Returns
    -------
    segments : list of Segment, covering points 0 … n−1 in order

    Raises
    ------
    UnsafeError
        Naming the pass and point when a point is outside the limits on both
        branches or a CL segment cannot be cut on either branch.
    """
    tips = np.asarray(tips, dtype=float)
    axes = np.asarray(axes, dtype=float)
    n = len(tips)
    s = machine.directions
    tilt = np.arccos(np.clip(axes[:, 2], -1.0, 1.0))
    phi = azimuth(axes)
    cone = math.radians(machine.singularity_cone)

    ok_n, ok_p, jn, jp = _branch_reach(machine, tips, tilt, phi, part_origin, c_start)
    bad = np.flatnonzero(~ok_n & ~ok_p)
    if bad.size:
        i = int(bad[0])
        wn, wp = limit_violation(machine, jn[i]), limit_violation(machine, jp[i])
        if wn.split(" = ")[0] == wp.split(" = ")[0]:
            why = f"{wn} on both branches"
        else:
            why = f"{wn} on branch N, {wp} on branch P"
        raise UnsafeError(f"pass {pass_index}, point {i}: {why}")

    tilt_l, phi_l, axes_l = tilt.tolist(), phi.tolist(), axes.tolist()
    pole_l = arc_min_tilt(axes[:-1], axes[1:]).tolist()
    prefer_p = (machine.preferred_a_sign == "positive") == (s[3] > 0)
    order = (True, False) if prefer_p else (False, True)
    segments: list[Segment] = []
    start, c_ref = 0, c_start * s[4]
    q_here = None if q_from is None else np.asarray(q_from, dtype=float)
    c_axis = machine.axis("C")
    c_limited = c_axis.max - c_axis.min < 36000.0
    while True:
        best = None
        # C turns: the nearest first; others only when the C limits cut the pass short
        tries = [(0, b) for b in order] + [(j, b) for j in (-1, 1, -2, 2) for b in order]
        for turns, branch_p in tries:
            if turns and not c_limited:
                break
            c0 = c_ref + TWO_PI * turns
            ak, ck = _follow(tilt_l, phi_l, axes_l, start, branch_p, c0, cone, pole_l)
            joints = joints_from_angles(machine, tips[start:], ak * s[3], ck * s[4], part_origin)
            ok = within_limits(machine, joints)
            reach = len(ok) if ok.all() else int(np.argmin(ok))  # points inside, from start
            if reach == len(ok) and best is not None and best[0] == reach:
                # both A signs reach the end: the start the machine reaches sooner
                if rapid_seconds(machine, q_here, joints[0]) < rapid_seconds(
                    machine, q_here, best[1][0]
                ):
                    best = (reach, joints)
                break
            if best is None or reach > best[0]:
                best = (reach, joints)
            if reach == len(ok) and (q_here is None or turns or branch_p != order[0]):
                break
        reach, joints = best
        last = start + reach - 1  # last point inside the limits on the best branch
        if reach == n - start:
            segments.append(Segment(start, n - 1, joints))
            return segments
        if last <= start:
            # cannot even cut the CL segment start → start+1 on either branch
            i = start + 1
            why = limit_violation(machine, joints[1]) if len(joints) > 1 else ""
            raise UnsafeError(
                f"pass {pass_index}, point {i}: the move from point {start} cannot stay on one "
                f"A branch inside the limits ({why})"
            )
        segments.append(Segment(start, last, joints[:reach]))
        start = last
        c_ref = joints[reach - 1, 4] * s[4]
        if q_here is not None:
            q_here = joints[reach - 1]
