"""What the machine does with a program: how it moves between blocks, limits, steps, time.

The blocks come from a program reader (`sculptcam.verify.reader`): every
motion block's end pose in machine joints and in the part frame, with the
kinematics mode it ran in. Between two blocks the controller moves

* in joint (identity) mode (M429): X Y Z A C linearly in joint space; the tip
  in the part frame follows ``forward(joints)`` (a bowed curve when A or C turn);
* in TCP mode (M428): the tip linearly in the part frame, A and C linearly.

`interpolate` reproduces that motion at sub-steps small enough for the cut
simulation and the collision check (`move_reach` bounds how far any point of
the tool moves during a move). `block_limit_violations` checks the axis limits
before anything is sub-stepped, with memory bounded whatever the program says;
`machine_check` judges the program against the machine file: axis limits (every
block end, and the interior of TCP moves, where the joints are not linear), the
largest per-move axis steps, the largest A and C change per mm of cutting, and
the machining time from the feeds and the axis velocity limits.

Limits apply where LinuxCNC applies them: the joint limits to the joints with
Z at the spindle's gauge line (the tip's joint Z plus the tool length: the tool
is vertical in the machine frame of a table-tilting machine), and in TCP mode
the axis limits to the world position too (the tip in the table frame, i.e. the
program position plus the work offsets, with the tool length added to Z).

The readers start every axis at the machine's start position, so every block
is known. The move into the first block starts wherever the machine stands
before the program and is not interpolated. A block with a non-finite axis
(from a reader that could not place it) counts as unknown: its moves are
counted and reported, never interpolated.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

import numpy as np

from sculptcam.machine.kinematics import (
    LIMIT_EPS,
    axis_from_angles,
    forward,
    joints_from_angles,
    within_limits,
)
from sculptcam.machine.spec import AXES, Machine
from sculptcam.machine.timing import controller_limits, program_time
from sculptcam.verify.reader import ProgramMoves

#: at most this many examples of each problem kind are listed in a report
EXAMPLES = 5


@dataclass(frozen=True)
class Poses:
    """Dense tool poses along a program, interpolated the way the machine moves.

    Attributes
    ----------
    tips : (q, 3) float, mm, part frame
    axes : (q, 3) float, unit, part frame
    joints : (q, 5) float, program X Y Z (mm) A C (rad)
    block : (q,) int, index of the block whose move reaches this pose (a chain's
        first pose: the block it starts at)
    frac : (q,) float, fraction of that move (1 at the block's end pose)
    chains : (c + 1,) int, offsets of runs of consecutive known moves (poses
        of different chains are not joined by a move)
    feed : (q,) bool, the pose lies on a feed (G1) move
    """

    tips: np.ndarray
    axes: np.ndarray
    joints: np.ndarray
    block: np.ndarray
    frac: np.ndarray
    chains: np.ndarray
    feed: np.ndarray

    @property
    def count(self) -> int:
        return int(self.tips.shape[0])

    def chain(self, k: int) -> slice:
        return slice(int(self.chains[k]), int(self.chains[k + 1]))


def known_blocks(moves: ProgramMoves) -> np.ndarray:
    """(b,) bool: blocks whose end pose has all five axes."""
    return np.all(np.isfinite(moves.joints), axis=1)


def known_moves(moves: ProgramMoves) -> np.ndarray:
    """(b,) bool: move i (block i-1 → block i) has a known start and end (False for i = 0)."""
    k = known_blocks(moves)
    out = np.zeros(k.shape, dtype=bool)
    out[1:] = k[1:] & k[:-1]
    return out


def _pivot(machine: Machine):
    r = np.asarray(machine.rot_point, dtype=float)
    d = np.array([0.0, machine.y_offset, machine.z_offset])
    return r, d


def move_reach(machine: Machine, moves: ProgramMoves, reach: float) -> np.ndarray:
    """Upper bound of how far any tool point within ``reach`` of the tip moves, per move.

    Joint mode (joints linear): with ``M = max |J - r - d|`` over the two end
    joints (the norm of an affine function is convex, so its maximum over the
    move is at an end), the tip moves at most ``|ΔXYZ| + |ΔA| M + |ΔC| (M + |d|)``
    (``Rx(-A)`` turns a vector of length ≤ M, then ``Rz(-C)`` a point at most
    ``M + |d|`` from the C axis), and the tool axis turns by at most
    ``|ΔA| + |ΔC|``, which moves a point ``reach`` from the tip by that times
    ``reach``. TCP mode: ``|Δtip| + (|ΔA| + |ΔC|) reach``.

    Parameters
    ----------
    reach : float, mm, the farthest tool point from the tip

    Returns
    -------
    (b,) float, mm; 0 for move 0 and for unknown moves
    """
    q = moves.joints
    b = q.shape[0]
    out = np.zeros(b)
    ok = known_moves(moves)
    if not ok.any():
        return out
    i = np.flatnonzero(ok)
    q0, q1 = q[i - 1], q[i]
    r, d = _pivot(machine)
    dq = np.abs(q1 - q0)
    turn = dq[:, 3] + dq[:, 4]
    m = np.maximum(
        np.linalg.norm(q0[:, :3] * machine.directions[:3] - r - d, axis=1),
        np.linalg.norm(q1[:, :3] * machine.directions[:3] - r - d, axis=1),
    )
    joint = (
        np.linalg.norm(dq[:, :3], axis=1)
        + dq[:, 3] * m
        + dq[:, 4] * (m + np.linalg.norm(d))
        + turn * reach
    )
    tcp = np.linalg.norm(moves.tips[i] - moves.tips[i - 1], axis=1) + turn * reach
    out[i] = np.where(moves.tcp[i], tcp, joint)
    return out


def interpolate(machine: Machine, moves: ProgramMoves, counts) -> Poses:
    """Poses along every known move, ``counts[i]`` equal sub-steps for move i.

    Parameters
    ----------
    counts : (b,) int ≥ 1 (entries of unknown moves are ignored)

    Returns
    -------
    Poses; the block end poses are kept exactly.
    """
    counts = np.maximum(np.asarray(counts, dtype=np.int64), 1)
    ok = known_moves(moves)
    kb = known_blocks(moves)
    origin = moves.part_origin
    q_all = moves.joints
    # a chain starts at every known block that is not reached by a known move
    starts = np.flatnonzero(kb & ~ok)
    mv = np.flatnonzero(ok)
    n_per = counts[mv]
    # rows: chain-start poses (frac 1 at their block), then the sub-steps of each move
    seg = np.repeat(mv, n_per)
    first = np.cumsum(n_per) - n_per
    f = (np.arange(seg.size) - np.repeat(first, n_per) + 1) / np.repeat(n_per, n_per)
    q0, q1 = q_all[seg - 1], q_all[seg]
    joints = q0 + f[:, None] * (q1 - q0)
    tips, axes = forward(machine, joints, origin)
    tcp = moves.tcp[seg]
    if tcp.any():
        t0, t1 = moves.tips[seg - 1][tcp], moves.tips[seg][tcp]
        ft = f[tcp, None]
        tips[tcp] = t0 + ft * (t1 - t0)
        a, c = joints[tcp, 3], joints[tcp, 4]
        axes[tcp] = axis_from_angles(machine, a, c)
        joints[tcp] = joints_from_angles(machine, tips[tcp], a, c, origin)
    # exact end poses (no round-off from the lerp)
    end = f == 1.0
    joints[end] = q1[end]
    tips[end] = moves.tips[seg[end]]
    axes[end] = moves.axes[seg[end]]
    # merge chain starts and sub-steps in program order: a start at block s sorts
    # before the sub-steps of move s + 1
    key = np.concatenate([starts.astype(float), seg - 1 + f])
    order = np.argsort(key, kind="stable")
    block = np.concatenate([starts, seg])[order]
    frac = np.concatenate([np.ones(starts.size), f])[order]
    all_joints = np.concatenate([q_all[starts], joints])[order]
    all_tips = np.concatenate([moves.tips[starts], tips])[order]
    all_axes = np.concatenate([moves.axes[starts], axes])[order]
    is_start = np.concatenate([np.ones(starts.size, bool), np.zeros(seg.size, bool)])[order]
    chains = np.append(np.flatnonzero(is_start), block.size).astype(np.int64)
    feed = moves.kind[block] == 1
    feed[is_start] = False
    return Poses(all_tips, all_axes, all_joints, block, frac, chains, feed)


def _gauge(machine: Machine, joints: np.ndarray, tool_length: float) -> np.ndarray:
    """Joints with Z moved from the tip to the spindle's gauge line (program values)."""
    if tool_length == 0.0:
        return joints
    out = np.array(joints, dtype=float, copy=True)
    out[..., 2] = out[..., 2] + tool_length
    return out


def _world(moves: ProgramMoves, tips: np.ndarray, tool_length: float) -> np.ndarray:
    """World XYZ of TCP poses: the tip in the table frame plus the tool length along Z."""
    w = tips + moves.part_origin
    w[..., 2] += tool_length
    return w


def _words(machine: Machine, joint, world=None, tool_length: float = 0.0) -> str:
    """The first axis of a pose outside its limits, in words ('' when inside).

    ``joint`` (5,) the gauge-line joints; ``world`` (3,) the TCP world position or None.
    """
    lo, hi = machine.lower, machine.upper
    eps = LIMIT_EPS
    for k, name in enumerate(AXES):
        v = float(joint[k])
        if not math.isfinite(v):
            return f"{name} = NaN (not a number)"
        if v < lo[k] - eps or v > hi[k] + eps:
            ax = machine.axis(name)
            shown = math.degrees(v) if k >= 3 else v
            unit = "°" if k >= 3 else " mm"
            text = f"{shown:.3f}" if abs(shown) < 1e9 else f"{shown:.6g}"
            gauge = (
                f" (spindle gauge line: tip + tool length {tool_length:g} mm)"
                if k == 2 and tool_length != 0.0
                else ""
            )
            return f"{name} = {text}{unit}{gauge} beyond the {name} limit {ax.min:g}…{ax.max:g}"
    if world is not None:
        for k, name in enumerate(AXES[:3]):
            v = float(world[k])
            if v < lo[k] - eps or v > hi[k] + eps:
                ax = machine.axis(name)
                text = f"{v:.3f}" if abs(v) < 1e9 else f"{v:.6g}"
                return (
                    f"world {name} = {text} mm (TCP: tip in the table frame"
                    f"{' + tool length' if k == 2 and tool_length != 0.0 else ''}) beyond "
                    f"the {name} limit {ax.min:g}…{ax.max:g}"
                )
    return ""


def _inside(machine: Machine, joints, world=None) -> np.ndarray:
    ok = within_limits(machine, joints)
    if world is not None:
        lo, hi = machine.lower[:3], machine.upper[:3]
        ok &= np.all((world >= lo - LIMIT_EPS) & (world <= hi + LIMIT_EPS), axis=-1)
    return ok


#: largest tip travel (mm) and A + C turn (degrees) between the samples of a TCP
#: move in `block_limit_violations`; samples per chunk of work
TCP_STEP_MM = 1.0
TCP_STEP_DEG = 0.5
CHUNK = 1 << 16


def _tcp_samples(machine, moves, i, f):
    """Joints and tips of TCP moves ``i`` (block i - 1 → i) at fractions ``f``."""
    q0, q1 = moves.joints[i - 1], moves.joints[i]
    t0, t1 = moves.tips[i - 1], moves.tips[i]
    tips = t0 + f[:, None] * (t1 - t0)
    a = q0[:, 3] + f * (q1[:, 3] - q0[:, 3])
    c = q0[:, 4] + f * (q1[:, 4] - q0[:, 4])
    return joints_from_angles(machine, tips, a, c, moves.part_origin), tips


def block_limit_violations(machine: Machine, moves: ProgramMoves, tool_length: float = 0.0):
    """Blocks outside the axis limits, found without sub-stepping the program.

    Block end poses are checked at once (joints with the gauge line; TCP blocks
    their world position too). Inside a joint move nothing more is needed: the
    joints are linear, so the move stays in the limit box iff its ends do, and a
    TCP move's world position is linear too. The joints of a TCP move are not:
    each TCP move whose ends are inside is sampled every ``TCP_STEP_MM`` of tip
    travel and ``TCP_STEP_DEG`` of A + C turn, ``CHUNK`` samples at a time, so
    the memory is bounded whatever the program (its ends inside the limits bound
    the sample count too). The move into the first block is checked at its end.

    Parameters
    ----------
    tool_length : float, mm, gauge length of the tool: Z limits apply to the
        joint Z + tool length (0: to the tip)

    Returns
    -------
    list of dict (as `limit_violations`), one per offending block, in block order
    """
    out = {}
    b = moves.kind.shape[0]
    if b == 0:
        return []
    tcp = moves.tcp
    gauge = _gauge(machine, moves.joints, tool_length)
    world = np.where(tcp[:, None], _world(moves, moves.tips, tool_length), 0.0)
    ends_ok = _inside(machine, gauge, np.where(tcp[:, None], world, machine.lower[:3]))
    for i in np.flatnonzero(~ends_ok):
        out[int(i)] = {
            "block": int(i),
            "line": int(moves.line[i]),
            "what": _words(machine, gauge[i], world[i] if tcp[i] else None, tool_length),
            "interior": False,
        }
    # TCP moves with both ends inside: their joints at bounded samples
    i = np.flatnonzero(tcp[1:] & ends_ok[1:] & ends_ok[:-1]) + 1
    if i.size:
        travel = np.linalg.norm(moves.tips[i] - moves.tips[i - 1], axis=1)
        dq = np.abs(moves.joints[i, 3:] - moves.joints[i - 1, 3:]).sum(axis=1)
        n = np.maximum(
            np.ceil(travel / TCP_STEP_MM), np.ceil(np.degrees(dq) / TCP_STEP_DEG)
        ).astype(np.int64)
        n = np.maximum(n, 1)
        inner = n - 1  # samples strictly inside each move
        keep = inner > 0
        i, n, inner = i[keep], n[keep], inner[keep]
        stop = np.cumsum(inner)
        start = stop - inner
        total = int(stop[-1]) if stop.size else 0
        for s0 in range(0, total, CHUNK):
            s = np.arange(s0, min(total, s0 + CHUNK))
            j = np.searchsorted(stop, s, side="right")
            f = (s - start[j] + 1) / n[j]
            joints, tips = _tcp_samples(machine, moves, i[j], f)
            g = _gauge(machine, joints, tool_length)
            w = _world(moves, tips, tool_length)
            bad = np.flatnonzero(~_inside(machine, g, w))
            for k in bad:
                blk = int(i[j[k]])
                if blk not in out:
                    out[blk] = {
                        "block": blk,
                        "line": int(moves.line[blk]),
                        "what": _words(machine, g[k], w[k], tool_length) + " (inside the TCP move)",
                        "interior": True,
                    }
    return [out[k] for k in sorted(out)]


def limit_violations(
    machine: Machine, moves: ProgramMoves, poses: Poses | None = None, tool_length: float = 0.0
) -> list:
    """Blocks (and TCP-move interior poses) outside the machine's axis limits.

    Under joint interpolation the joints between two in-limit ends stay inside
    the (box-shaped) limits, so block ends suffice; TCP moves are checked at
    their interpolated poses too. Z limits apply to the gauge line (joint Z +
    ``tool_length``), and TCP poses' world positions to the X Y Z limits.

    Returns
    -------
    list of dict, one per offending block: ``block``, ``line``, ``what``
        (the axis, its value and the limit), ``interior`` (True when only an
        interpolated pose of a TCP move is outside).
    """
    out = {}
    kb = known_blocks(moves)
    tcp = moves.tcp
    q = np.where(np.isfinite(moves.joints), moves.joints, 0.0)
    gauge = _gauge(machine, q, tool_length)
    world = _world(moves, np.where(np.isfinite(moves.tips), moves.tips, 0.0), tool_length)
    world = np.where(tcp[:, None], world, machine.lower[:3])
    bad = kb & ~_inside(machine, gauge, world)
    for i in np.flatnonzero(bad):
        out[int(i)] = {
            "block": int(i),
            "line": int(moves.line[i]),
            "what": _words(machine, gauge[i], world[i] if tcp[i] else None, tool_length),
            "interior": False,
        }
    if poses is not None and poses.count:
        inner = np.flatnonzero(tcp[poses.block] & (poses.frac < 1.0))
        g = _gauge(machine, poses.joints[inner], tool_length)
        w = _world(moves, poses.tips[inner], tool_length)
        for j in np.flatnonzero(~_inside(machine, g, w)):
            i = int(poses.block[inner[j]])
            if i not in out:
                out[i] = {
                    "block": i,
                    "line": int(moves.line[i]),
                    "what": _words(machine, g[j], w[j], tool_length) + " (inside the TCP move)",
                    "interior": True,
                }
    return [out[k] for k in sorted(out)]


def block_times(machine: Machine, moves: ProgramMoves, lengths) -> np.ndarray:
    """Minutes per move: max(programmed time, each axis's travel / its velocity limit).

    Programmed time: G93 ``1 / F``; G94 ``length / F`` (LinuxCNC's length: the
    XYZ travel, or the A/C travel in degrees when XYZ do not move); rapids only
    the axis limits (at the rapid velocities). Unknown moves count 0.

    Parameters
    ----------
    lengths : (b,) float, mm, XYZ joint travel of each move
    """
    ok = known_moves(moves)
    t = np.zeros(moves.kind.shape[0])
    i = np.flatnonzero(ok)
    if i.size == 0:
        return t
    dq = np.abs(moves.joints[i] - moves.joints[i - 1])
    rapid = moves.kind[i] == 0
    vmax = np.where(rapid[:, None], machine.rapid_velocity, machine.feed_velocity)
    t_axes = (dq / vmax).max(axis=1)
    f = moves.feed[i]
    xyz = np.asarray(lengths)[i]
    rot = np.degrees(np.hypot(dq[:, 3], dq[:, 4]))
    length = np.where(xyz > 1e-7, xyz, rot)
    with np.errstate(divide="ignore", invalid="ignore"):
        prog = np.where(moves.inverse_time[i], 1.0 / f, length / f)
    prog = np.where(rapid | ~np.isfinite(prog), 0.0, prog)
    t[i] = np.maximum(prog, t_axes)
    return t


_PATH_MODE = re.compile(r"G0*6(1(?:\.1)?|4)(?![0-9.])(?:P([0-9]*\.?[0-9]+))?")


def program_blend_tolerance(text: str) -> float | None:
    """The first path-control mode of a program: ``G64 P`` in mm (0: no P), None for G61, G61.1.

    Comments are skipped; a program without G61 or G64 blends (LinuxCNC's
    default mode, no tolerance): 0.
    """
    for raw in text.splitlines():
        line = re.sub(r"\([^)]*\)|;.*", "", raw).upper().replace(" ", "")
        m = _PATH_MODE.search(line)
        if m:
            return float(m.group(2) or 0.0) if m.group(1) == "4" else None
    return 0.0


def exact_stop_lines(text: str) -> np.ndarray:
    """(lines + 1,) bool: program lines (1-based) with G61 or G61.1 in force after them.

    The path-control mode is modal (group 13): G61/G61.1 stop exactly at the end
    of every move until a G64; comments are skipped. Index 0 is unused.
    """
    rows = text.splitlines()
    out = np.zeros(len(rows) + 1, dtype=bool)
    exact = False
    for i, raw in enumerate(rows, start=1):
        line = re.sub(r"\([^)]*\)|;.*", "", raw).upper().replace(" ", "")
        for m in _PATH_MODE.finditer(line):
            exact = m.group(1) != "4"
        out[i] = exact
    return out


def controller_times(
    machine: Machine,
    moves: ProgramMoves,
    blend_tolerance: float | None = 0.0,
    exact: np.ndarray | None = None,
) -> np.ndarray:
    """Minutes per move as the controller's trajectory planner runs it (`machine.timing`).

    The planner's coordinates are the joints under identity kinematics and the
    tool tip (part frame) under TCP, A and C in degrees; ``blend_tolerance`` is
    the program's ``G64 P`` in mm (0: ``G64`` without P; None: exact stop).
    ``exact`` (`exact_stop_lines`, indexed by ``moves.line``): the moves written
    under G61 stop at their end. A kinematics switch (the remapped M-code waits
    for motion to end) stops the machine. Unknown moves count 0.
    """
    ok = known_moves(moves)
    tcp = moves.tcp[:, None]
    ac = np.degrees(moves.joints[:, 3:])
    end = np.c_[np.where(tcp, moves.tips, moves.joints[:, :3]), ac]
    # a move starts from the previous pose in its own mode's coordinates
    tips0 = np.r_[moves.tips[:1], moves.tips[:-1]]
    joints0 = np.r_[moves.joints[:1, :3], moves.joints[:-1, :3]]
    start = np.c_[np.where(tcp, tips0, joints0), np.r_[ac[:1], ac[:-1]]]
    start = np.where(ok[:, None], start, end)
    stops = np.zeros(len(moves.kind), dtype=bool)
    if exact is not None:
        lines = np.clip(moves.line, 0, len(exact) - 1)
        stops = exact[lines] & (moves.line < len(exact))
    timing = program_time(
        start,
        end,
        moves.kind == 0,
        moves.inverse_time,
        np.where(np.isfinite(moves.feed), moves.feed, 0.0),
        controller_limits(machine),
        blend_tolerance,
        stop_after=np.r_[moves.tcp[1:] != moves.tcp[:-1], False] | stops,
    )
    return timing.seconds / 60.0


def machine_check(
    machine: Machine,
    moves: ProgramMoves,
    poses: Poses,
    tool_length: float = 0.0,
    violations: list | None = None,
    blend_tolerance: float | None = 0.0,
    exact: np.ndarray | None = None,
) -> dict:
    """Axis limits, steps, rotary rates and time of a program (JSON-ready).

    ``tool_length`` (mm) as in `limit_violations`; ``violations`` replaces the
    limit check with a list the caller has (`block_limit_violations`);
    ``blend_tolerance`` (mm) is the program's ``G64 P`` and ``exact`` its G61
    lines (`controller_times`).

    Returns
    -------
    dict with
        ``axis_limit_violations`` (int) and ``axis_limit_examples`` (the first
        few, each with block, line and what),
        ``max_axis_step`` ({X, Y, Z: mm, A, C: deg} over all known moves, and
        the program line of each), ``max_a_deg_per_mm`` / ``max_c_deg_per_mm``
        (largest |ΔA| and |ΔC| per mm of tip travel over feed moves that move
        the tip at least 1 µm, with their lines), ``a_range_deg``,
        ``c_range_deg``, ``machining_time_min``, ``cutting_time_min``,
        ``rapid_time_min`` (programmed times held to the velocity limits),
        ``controller_time_min``, ``controller_feed_time_min``,
        ``controller_rapid_time_min`` (the controller's trajectory planner with
        the machine's accelerations, `controller_times`),
        ``feed_length_mm`` (tip path in the part frame),
        ``blocks``, ``unknown_moves`` (moves from a block with a non-finite axis;
        0 from both readers).
    """
    if violations is None:
        violations = limit_violations(machine, moves, poses, tool_length)
    viol = violations
    ok = known_moves(moves)
    i = np.flatnonzero(ok)
    q = moves.joints
    dq = np.abs(q[i] - q[i - 1]) if i.size else np.zeros((0, 5))
    steps = {}
    for k, name in enumerate(AXES):
        if dq.shape[0] == 0:
            steps[name] = {"value": 0.0, "line": None}
            continue
        j = int(np.argmax(dq[:, k]))
        value = float(dq[j, k])
        steps[name] = {
            "value": math.degrees(value) if k >= 3 else value,
            "line": int(moves.line[i[j]]),
        }
    # tip path length per move from the dense poses (the bowed path in joint mode)
    seg_len = np.zeros(q.shape[0])
    if poses.count > 1:
        d = np.linalg.norm(np.diff(poses.tips, axis=0), axis=1)
        start = np.zeros(poses.count, dtype=bool)
        start[poses.chains[:-1]] = True
        np.add.at(seg_len, poses.block[1:], np.where(start[1:], 0.0, d))
    xyz_len = np.zeros(q.shape[0])
    if i.size:
        xyz_len[i] = np.linalg.norm(q[i, :3] - q[i - 1, :3], axis=1)
    times = block_times(machine, moves, xyz_len)
    ctrl = controller_times(machine, moves, blend_tolerance, exact)
    feed = ok & (moves.kind == 1)
    fi = np.flatnonzero(feed & (seg_len >= 1e-3))
    rates = {}
    for k, name in ((3, "a"), (4, "c")):
        if fi.size == 0:
            rates[name] = {"value": 0.0, "line": None}
            continue
        r = np.degrees(np.abs(q[fi, k] - q[fi - 1, k])) / seg_len[fi]
        j = int(np.argmax(r))
        rates[name] = {"value": float(r[j]), "line": int(moves.line[fi[j]])}
    kb = known_blocks(moves)
    a = np.degrees(q[kb, 3]) if kb.any() else np.zeros(1)
    c = np.degrees(q[kb, 4]) if kb.any() else np.zeros(1)
    return {
        "axis_limit_violations": len(viol),
        "axis_limit_examples": viol[:EXAMPLES],
        "max_axis_step": steps,
        "max_a_deg_per_mm": rates["a"],
        "max_c_deg_per_mm": rates["c"],
        "a_range_deg": [float(a.min()), float(a.max())],
        "c_range_deg": [float(c.min()), float(c.max())],
        "machining_time_min": float(times.sum()),
        "cutting_time_min": float(times[feed].sum()),
        "rapid_time_min": float(times[ok & (moves.kind == 0)].sum()),
        "controller_time_min": float(ctrl.sum()),
        "controller_feed_time_min": float(ctrl[feed].sum()),
        "controller_rapid_time_min": float(ctrl[ok & (moves.kind == 0)].sum()),
        "feed_length_mm": float(seg_len[feed].sum()),
        "blocks": int(q.shape[0]),
        "unknown_moves": int(np.count_nonzero(~ok[1:])) if q.shape[0] > 1 else 0,
    }
