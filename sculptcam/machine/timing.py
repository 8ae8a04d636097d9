"""Machining time: a model of LinuxCNC 2.9's trajectory planner.

The controller does not run a block at its programmed rate: it plans every
straight move as a segment with a velocity and an acceleration limit and joins
the segments by blending. This module computes, from the blocks' end poses,
feed modes and feed words, the time the planner takes. It follows the
planner's source (LinuxCNC 2.9, ``src/emc/task/emccanon.cc``,
``src/emc/tp/tp.c``, ``tc.c``, ``blendmath.c``):

- **Segment limits** (``getStraightVelocity``, ``getStraightAcceleration``).
  A segment's length L is its XYZ length, or its A/C length (degrees) when XYZ
  do not move. Its velocity limit is ``L / max_k(d_k / v_k)`` and its
  acceleration limit ``L / max_k(d_k / a_k)`` over the axes k that move by
  d_k: the per-axis limits projected on the segment's direction in the
  planner's coordinates (the joints under identity kinematics, the world pose
  under TCP). The requested velocity is the feed: G94 ``F / 60``; G93
  ``max(0.1, L_i × F) / 60`` (the interpreter's rate, L_i the XYZ length, or
  the A/C length when XYZ do not move: a nominal duration of ``1 / F`` min);
  rapids run at the velocity limit. XYZ moves are also held to the linear
  velocity limit (``[TRAJ]MAX_LINEAR_VELOCITY``).
- **Velocity profile**: trapezoidal (``tpCalculateTrapezoidalAccel``).
- **Junctions** under ``G64`` (``tpHandleBlendArc``, ``tpSetupTangent``,
  ``tpChooseBestBlend``). A junction where either segment turns A or C, or
  between a rapid and a feed, is never tangent. Between two feeds (or two
  rapids) such a junction is a *parabolic blend*: the segment ends at zero
  speed and runs at half its acceleration (``tcGetOverallMaxAccel``), and the
  next segment starts accelerating once the current one, on its final
  deceleration, is slower than the blend velocity (``tcIsBlending``,
  ``tpComputeBlendVelocity``: bounded by both segments' triangle velocities
  and by ``2 √(a T / cos θ)`` with T the ``G64 P`` tolerance and θ half the
  angle between the XYZ directions). The two segments then overlap in time.
  Between XYZ-only segments the planner compares a tangent "kink"
  (``tpSetupTangent``: the velocity at which the direction change stays
  within a tenth of the axes' accelerations), a parabolic blend and a blend
  arc (``blendComputeParameters``), and uses the fastest. Tangent junctions
  keep their speed; their end velocities come from a backward pass over at
  most ``ARC_BLEND_OPTIMIZATION_DEPTH`` segments (``tpRunOptimization``, the
  planner's look-ahead) and a forward pass. Rapid ↔ feed changes, reversals
  of XYZ-only moves and ``G61`` stop exactly.
- **Waits**: after an M-code that waits for motion to end (the remapped
  kinematics switch ``M428``/``M429`` reads a HAL pin), the queue runs dry:
  the last segment stops, still at the half acceleration of its parabolic
  end, and the machine stands for `SYNC_PAUSE` before the next move.

The time of a block is from the start of its segment to the start of the
next one (a parabolic blend's overlap shortens the earlier block), so the
times add up to the program's time. Not modelled: the servo cycle's
quantisation (at most one cycle per segment), feed override, spindle
synchronisation, arcs, and starvation of the interpreter or the motion queue.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sculptcam.machine.spec import Machine

#: mm or deg: a smaller axis displacement counts as none (``CART_FUZZ``)
FUZZ = 1e-8
#: mm: the interpreter's "XYZ moves" threshold for the G93 rate
G93_XYZ_EPS = 1e-7
#: units/min: the interpreter's lowest G93 rate
G93_RATE_FLOOR = 0.1
#: ``[TRAJ]ARC_BLEND_OPTIMIZATION_DEPTH`` default: the look-ahead, in segments
LOOKAHEAD = 50
#: ``[TRAJ]ARC_BLEND_TANGENT_KINK_RATIO`` default
KINK_RATIO = 0.1
#: degrees: a direction reversal closer than this to 180° stops exactly
SHARP_CORNER_DEG = 2.0
#: s, the stand-still at a kinematics switch: the motion queue runs dry, the task
#: (10 ms cycle) runs the remapped M-code and queues the next move; measured on the
#: LinuxCNC 2.9 simulator (docs/machines.md, "Machining time")
SYNC_PAUSE = 0.02
#: normal share of a blend arc's acceleration (``BLEND_ACC_RATIO_NORMAL``)
ARC_NORMAL_RATIO = math.sqrt(1.0 - 0.5**2)

STOP, PARABOLIC, TANGENT = 0, 1, 2


@dataclass(frozen=True)
class Limits:
    """The controller's limits, in program units (mm, degrees, seconds).

    Attributes
    ----------
    velocity : (5,) float, mm/s and deg/s, each axis's velocity limit (X Y Z A C)
    acceleration : (5,) float, mm/s² and deg/s², each axis's acceleration limit
        (inf: none)
    linear_velocity : float, mm/s, the XYZ path speed limit
        (``[TRAJ]MAX_LINEAR_VELOCITY``; inf: none)
    cycle_time : float, s, the planner's period (the servo period)
    lookahead : int, segments, ``[TRAJ]ARC_BLEND_OPTIMIZATION_DEPTH``
    sync_pause : float, s, how long the machine stands at a block after which the
        interpreter waits for motion to end (`SYNC_PAUSE`)
    """

    velocity: np.ndarray
    acceleration: np.ndarray
    linear_velocity: float = math.inf
    cycle_time: float = 0.001
    lookahead: int = LOOKAHEAD
    sync_pause: float = SYNC_PAUSE


def controller_limits(machine: Machine, linear_velocity: float = math.inf) -> Limits:
    """The limits LinuxCNC runs a machine file with.

    Each axis's velocity limit is the larger of its ``feed_velocity`` and
    ``rapid_velocity`` (a controller has one ``MAX_VELOCITY`` per axis; the
    post keeps feeds within ``feed_velocity`` by their F words); its
    acceleration is the machine file's ``acceleration`` (inf when the file has
    none: the estimate is then the programmed time held to the velocity
    limits, plus `SYNC_PAUSE` at each wait).

    Parameters
    ----------
    machine : Machine
    linear_velocity : float, mm/s, the XYZ path speed limit (inf: none)

    Returns
    -------
    Limits
    """
    vel = np.array([max(a.feed_velocity, a.rapid_velocity) / 60.0 for a in machine.axes])
    acc = np.array(
        [math.inf if a.acceleration is None else float(a.acceleration) for a in machine.axes]
    )
    return Limits(vel, acc, float(linear_velocity))


@dataclass(frozen=True)
class Timing:
    """The planner's time for a sequence of blocks.

    Attributes
    ----------
    seconds : (b,) float, s, each block's time: from the start of its segment to
        the start of the next one (the last block: to its end); 0 for a block
        that does not move
    nominal : (b,) float, s, each block's programmed time held to the axis
        velocity limits (no acceleration)
    junction : (b,) int, how each block ends: `STOP`, `PARABOLIC` or `TANGENT`
    peak_velocity : (b,) float, units/s, the highest path speed of each segment
    end_velocity : (b,) float, units/s, the path speed at the end of each segment
        (0 unless its junction is `TANGENT`)
    """

    seconds: np.ndarray
    nominal: np.ndarray
    junction: np.ndarray
    peak_velocity: np.ndarray
    end_velocity: np.ndarray

    @property
    def total(self) -> float:
        """s, the whole sequence."""
        return float(self.seconds.sum())


def segments(start, end, rapid, inverse_time, feed, limits: Limits):
    """Length, velocity and acceleration limits of every segment (``emccanon.cc``).

    Returns
    -------
    length : (b,) units (mm, or deg for A/C-only segments)
    cart : (b,) bool, XYZ move; ang : (b,) bool, A/C move
    vel : (b,) units/s, the velocity the planner aims at
    acc : (b,) units/s², the segment's acceleration limit
    nominal : (b,) s, programmed time held to the velocity limits
    unit : (b, 3) the XYZ direction ((1, 0, 0) when XYZ do not move)
    moving : (b,) bool, the segment has a length
    """
    delta = np.asarray(end, dtype=float) - np.asarray(start, dtype=float)
    delta = np.where(np.isfinite(delta), delta, 0.0)
    d = np.abs(delta)
    d = np.where(d < FUZZ, 0.0, d)
    xyz = np.linalg.norm(np.where(d[:, :3] > 0.0, delta[:, :3], 0.0), axis=1)
    abc = np.linalg.norm(np.where(d[:, 3:] > 0.0, delta[:, 3:], 0.0), axis=1)
    cart = xyz > 0.0
    ang = abc > 0.0
    length = np.where(cart, xyz, abc)
    with np.errstate(divide="ignore", invalid="ignore"):
        t_vel = (d / limits.velocity).max(axis=1)
        t_acc = (d / limits.acceleration).max(axis=1)
        vmax = np.where(t_vel > 0.0, length / t_vel, 0.0)
        acc = np.where(t_acc > 0.0, length / t_acc, np.inf)
        # the interpreter's G93 rate: XYZ length if XYZ move at all, else the A/C length
        raw = np.linalg.norm(delta[:, :3], axis=1)
        l_int = np.where(np.abs(delta[:, :3]).max(axis=1) > G93_XYZ_EPS, raw, abc)
        f = np.asarray(feed, dtype=float)
        rate = np.where(inverse_time, np.maximum(G93_RATE_FLOOR, l_int * f), f) / 60.0
        req = np.where(rapid, vmax, np.where(np.isfinite(rate) & (rate > 0.0), rate, 0.0))
        vel = np.minimum(req, vmax)
        vel = np.minimum(vel, length / limits.cycle_time)
        vel = np.where(cart, np.minimum(vel, limits.linear_velocity), vel)
        nominal = np.where(vel > 0.0, length / vel, 0.0)
        unit = np.where(cart[:, None], delta[:, :3] / np.where(cart, xyz, 1.0)[:, None], 0.0)
    unit[~cart] = (1.0, 0.0, 0.0)
    moving = length > 0.0
    vel = np.where(moving, vel, 0.0)
    return length, cart, ang, vel, acc, nominal, unit, moving


def _blend_velocity(a0, l0, v0, a1, l1, v1, cos_dir, tolerance):
    """``tpComputeBlendVelocity``: the current segment's speed when the next one starts.

    a0, l0, v0 : this segment's acceleration (units/s²), length, target speed;
    a1, l1, v1 : the next one's; cos_dir : cosine of the angle between their XYZ
    directions; tolerance : ``G64 P`` (0: none).
    """
    reach0 = min(math.sqrt(a0 * l0), v0)
    reach1 = min(math.sqrt(a1 * l1), v1)
    if reach0 <= 0.0 or reach1 <= 0.0:
        return 0.0, 0.0
    t_reach = min(l0 / reach0, l1 / reach1)
    t_blend = min(t_reach, max(reach0 / a0, reach1 / a1))
    vb0 = min(reach0, t_blend * a0)
    vb1 = min(reach1, t_blend * a1)
    theta = math.acos(max(-1.0, min(1.0, -cos_dir))) / 2.0
    cos_theta = math.cos(theta)
    if tolerance > 0.0 and cos_theta > math.cos(math.pi / 2.0 - 1e-3):
        v_tol = 2.0 * math.sqrt(a0 * tolerance / cos_theta)
        vb0, vb1 = min(vb0, v_tol), min(vb1, v_tol)
    return vb0, math.sin(theta) * (vb0 + vb1) / 2.0


def _xyz_junction(i, length, vel, acc, unit, limits, tolerance):
    """Junction type, velocity limit and acceleration reduction between XYZ-only segments.

    ``tpSetupTangent`` (the kink), ``estimateParabolicBlendPerformance`` and
    ``blendComputeParameters`` (the blend arc), compared as ``tpChooseBestBlend``.
    """
    u0, u1 = unit[i], unit[i + 1]
    cos_dir = float(np.dot(u0, u1))
    if 1.0 + cos_dir < math.radians(SHARP_CORNER_DEG) ** 2:
        return STOP, 0.0, 0.0
    if not (math.isfinite(acc[i]) and math.isfinite(acc[i + 1])):
        return STOP, 0.0, 0.0  # no acceleration limit: the junction costs nothing
    v_max = min(vel[i], vel[i + 1])
    a_inst = v_max / limits.cycle_time + acc[i + 1]
    bound = limits.acceleration[:3]
    with np.errstate(divide="ignore", invalid="ignore"):
        scale = float(np.max(np.where(bound > 0, np.abs(a_inst * (u1 - u0)) / bound, 0.0)))
    if scale < KINK_RATIO:
        return TANGENT, v_max, scale
    kink_vel = v_max * KINK_RATIO / scale
    # parabolic: both segments at half acceleration
    _, v_net = _blend_velocity(
        acc[i] / 2, length[i], vel[i], acc[i + 1] / 2, length[i + 1], vel[i + 1], cos_dir, tolerance
    )
    perf_parabolic = v_net / 2.0
    # blend arc through the corner, within the tolerance and half of each segment
    theta = math.acos(max(-1.0, min(1.0, -cos_dir))) / 2.0
    v_arc = 0.0
    if tolerance > 0.0 and 0.0 < theta < math.pi / 2.0:
        d_tol = math.cos(theta) * tolerance / (1.0 - math.sin(theta))
        d_geom = min(length[i] / 2.0, length[i + 1] / 2.0, d_tol)
        radius = math.tan(theta) * d_geom
        a_max = float(np.min(bound))
        v_arc = min(math.sqrt(a_max * ARC_NORMAL_RATIO * radius), max(vel[i], vel[i + 1]))
    best = max(perf_parabolic, kink_vel, v_arc)
    if best == perf_parabolic:
        return PARABOLIC, 0.0, 0.0
    if best == kink_vel:
        return TANGENT, kink_vel, KINK_RATIO
    return TANGENT, v_arc, 0.0


def _trapezoid(length, vmax, acc, v0, v1):
    """(duration s, speed at the start of the final deceleration) of a trapezoid."""
    if length <= 0.0:
        return 0.0, 0.0
    if not math.isfinite(acc):
        return length / vmax, vmax
    d_ramps = (2.0 * vmax * vmax - v0 * v0 - v1 * v1) / (2.0 * acc)
    if length >= d_ramps:
        return (vmax - v0) / acc + (vmax - v1) / acc + (length - d_ramps) / vmax, vmax
    peak = math.sqrt(max(0.0, (2.0 * acc * length + v0 * v0 + v1 * v1) / 2.0))
    peak = max(peak, v0, v1)
    return (2.0 * peak - v0 - v1) / acc, peak


def program_time(
    start,
    end,
    rapid,
    inverse_time,
    feed,
    limits: Limits,
    tolerance: float | None = 0.0,
    stop_after=None,
) -> Timing:
    """The planner's time for a sequence of straight blocks.

    Parameters
    ----------
    start, end : (b, 5) float, mm and degrees, each block's start and end pose in
        the planner's coordinates: the program's X Y Z A C (joints under identity
        kinematics, the tool tip under TCP: only differences count); NaN: the
        axis does not move
    rapid : (b,) bool, G0 (else G1)
    inverse_time : (b,) bool, G93 in force
    feed : (b,) float, the F word in force (G93: 1/min; G94: mm/min, or deg/min
        for A/C-only blocks); ignored for rapids
    limits : Limits
    tolerance : float or None, mm: the ``G64 P`` blending tolerance (0: ``G64``
        without P, no tolerance limit); None: exact stop at every block (``G61``)
    stop_after : (b,) bool or None: the interpreter waits for motion to end after
        the block (an M-code that synchronises, such as the remapped kinematics
        switch): the planner stops there, and the machine stands for
        ``limits.sync_pause``

    Returns
    -------
    Timing
    """
    start = np.asarray(start, dtype=float).reshape(-1, 5)
    end = np.asarray(end, dtype=float).reshape(-1, 5)
    b = start.shape[0]
    rapid = np.broadcast_to(np.asarray(rapid, dtype=bool), (b,))
    inverse_time = np.broadcast_to(np.asarray(inverse_time, dtype=bool), (b,))
    feed = np.broadcast_to(np.asarray(feed, dtype=float), (b,))
    sync = np.zeros(b, dtype=bool) if stop_after is None else np.asarray(stop_after, dtype=bool)
    length, cart, ang, vel, acc, nominal, unit, moving = segments(
        start, end, rapid, inverse_time, feed, limits
    )
    idx = np.flatnonzero(moving & (vel > 0.0))
    n = idx.size
    seconds = np.zeros(b)
    junction = np.zeros(b, dtype=int)
    peak = np.zeros(b)
    if n == 0:
        return Timing(seconds, nominal, junction, peak, np.zeros(b))
    L, V, A, U = length[idx], vel[idx], acc[idx], unit[idx]
    rot = ang[idx]
    rap = rapid[idx]
    # a wait after a block that does not move counts at the last segment before it
    waits = np.zeros(n, dtype=bool)
    last = np.searchsorted(idx, np.flatnonzero(sync), side="right") - 1
    waits[last[last >= 0]] = True
    tol = 0.0 if tolerance is None else float(tolerance)

    # junction types (the last segment stops)
    kind = np.full(n, STOP)
    kink_vel = np.zeros(n)
    reduce = np.zeros(n)
    chosen = np.zeros(n, dtype=bool)  # a parabolic blend chosen over a kink or an arc
    if tolerance is not None:
        for i in range(n - 1):
            if rap[i] != rap[i + 1]:
                continue
            if rot[i] or rot[i + 1]:
                kind[i] = PARABOLIC
                continue
            kind[i], kink_vel[i], reduce[i] = _xyz_junction(i, L, V, A, U, limits, tol)
            chosen[i] = kind[i] == PARABOLIC
        # at a wait the queue runs dry: no segment follows to blend with, and the last
        # one keeps the parabolic end it was queued with (half its acceleration)
        kind[waits] = PARABOLIC
        reduce[waits] = 0.0
        chosen[waits] = False

    # acceleration: reduced by a kink on either side; halved by a parabolic end, and
    # at the start of a segment whose parabolic blend was chosen (``blend_prev``)
    blend_prev = np.r_[False, chosen[:-1]]
    reduce_prev = np.r_[0.0, np.where(kind[:-1] == TANGENT, reduce[:-1], 0.0)]
    a_eff = A * (1.0 - np.maximum(np.where(kind == TANGENT, reduce, 0.0), reduce_prev))
    a_eff = np.where(blend_prev | (kind == PARABOLIC), 0.5 * a_eff, a_eff)

    # end velocities of tangent junctions: backward pass within the look-ahead, forward pass
    v_end = np.zeros(n)
    tangent = kind == TANGENT
    if tangent.any():
        cap = np.where(tangent, np.minimum(np.minimum(V, np.r_[V[1:], 0.0]), kink_vel), 0.0)
        reach = 2.0 * np.where(np.isfinite(a_eff), a_eff, 1e300) * L
        csum = np.r_[0.0, np.cumsum(reach)]
        for i in range(n - 1, -1, -1):
            if not tangent[i]:
                continue
            nxt = v_end[i + 1] if i + 1 < n else 0.0
            v = min(cap[i], math.sqrt(nxt * nxt + reach[i + 1]))
            horizon = min(n, i + 1 + limits.lookahead)
            v = min(v, math.sqrt(csum[horizon] - csum[i + 1]))
            v_end[i] = v
        v_in = 0.0
        for i in range(n):
            v_end[i] = min(v_end[i], math.sqrt(v_in * v_in + reach[i]))
            v_in = v_end[i] if tangent[i] else 0.0

    # times: each segment's own trapezoid, shifted by the blends
    t_start = np.zeros(n)
    t_end = np.zeros(n)
    pk = np.zeros(n)
    s, prev_end = 0.0, 0.0
    for i in range(n):
        v0 = v_end[i - 1] if i > 0 and kind[i - 1] == TANGENT else 0.0
        v1 = v_end[i] if kind[i] == TANGENT else 0.0
        dur, v_dec = _trapezoid(L[i], V[i], a_eff[i], v0, v1)
        t_start[i], t_end[i], pk[i] = s, s + dur, v_dec
        if kind[i] == PARABOLIC and not waits[i] and math.isfinite(a_eff[i]):
            vb, _ = _blend_velocity(
                a_eff[i],
                L[i],
                V[i],
                a_eff[i + 1],
                L[i + 1],
                V[i + 1],
                float(np.dot(U[i], U[i + 1])),
                tol,
            )
            overlap = min(vb, v_dec) / a_eff[i]
            # the next segment starts when this one blends, once this one is current
            nxt = max(s + dur - overlap, prev_end)
        else:
            nxt = s + dur + (limits.sync_pause if waits[i] else 0.0)
        prev_end = max(prev_end, s + dur)
        s = max(nxt, s)
    total_end = max(prev_end, s)
    starts = np.r_[t_start, total_end]
    seconds[idx] = np.diff(starts)
    junction[idx] = kind
    peak[idx] = pk
    v_out = np.zeros(b)
    v_out[idx] = np.where(kind == TANGENT, v_end, 0.0)
    return Timing(seconds, nominal, junction, peak, v_out)
