"""The planned motion the dialects format: its steps and their times.

A `Motion` is a list of steps (cutting runs as arrays, link moves, kinematics
switches, notes, the stop) with every target in program joints and in the part
frame, already checked against the machine's limits (`plan.plan_motion`). The
dialect (`dialects.py`) and the APT writer (`apt.py`) only format it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from sculptcam.machine.spec import Machine
from sculptcam.postproc.options import PostOptions


@dataclass(frozen=True)
class Move:
    """One link move.

    Attributes
    ----------
    kind : str, 'rapid' | 'feed'
    joints : (5,) float, program joints (mm, rad) of the target
    tip : (3,) float, mm, the target's tool tip, part frame
    axis : (3,) float, unit, the target's tool axis, part frame
    time : float, min, the block's time estimate (`block_time`)
    tcp : bool, the kinematics mode the move is written in
    """

    kind: str
    joints: np.ndarray
    tip: np.ndarray
    axis: np.ndarray
    time: float
    tcp: bool


@dataclass(frozen=True)
class Cut:
    """A cutting run on one branch: moves to rows 1… (row 0 is where the approach ended).

    Attributes
    ----------
    joints : (k, 5) float, program joints (mm, rad)
    tips : (k, 3) float, mm, tool tips, part frame
    axes : (k, 3) float, unit, tool axes, part frame
    times : (k,) float, min, block times (``times[0] = 0``)
    source : (k,) float, the pass's CL point number of each row (+ a fraction
        for a point the linearisation or a branch bridge inserted)
    pass_index : int, the pass (0-based, as ``passes[k]`` in the paths file)
    segment : int, the piece of the pass (a pass is split where it changes branch)
    tcp : bool, the kinematics mode the run is written in
    stops : (k,) bool, the rows whose block ends in an exact stop
        (`dialects.corner_stops`: decided once, read by the writer and the time model)
    """

    joints: np.ndarray
    tips: np.ndarray
    axes: np.ndarray
    times: np.ndarray
    source: np.ndarray
    pass_index: int
    segment: int
    tcp: bool
    stops: np.ndarray


@dataclass(frozen=True)
class Switch:
    """Kinematics switch: tcp True (M428) or False (M429)."""

    tcp: bool


@dataclass(frozen=True)
class Note:
    """A comment line in the program."""

    text: str


@dataclass(frozen=True)
class Stop:
    """Spindle and coolant off (before the rotaries go home)."""


@dataclass(frozen=True)
class Motion:
    """Everything the dialects format. Angles in radians, program values.

    Attributes
    ----------
    steps : list of `Move`, `Cut`, `Switch`, `Note`, `Stop`, in program order
    part_origin : (3,) float, mm, W: the part origin in the table frame at A = C = 0
    part_bbox : (2, 3) float, mm, part frame: the setup box
    options : PostOptions
    clearance_bbox : (2, 3) float, mm, part frame, or None: the box links clear
    summary : dict, JSON-ready facts of the plan (`plan.plan_motion`)
    """

    steps: list
    part_origin: np.ndarray
    part_bbox: np.ndarray
    options: PostOptions
    clearance_bbox: np.ndarray | None = None
    summary: dict = field(default_factory=dict)


def block_time(machine: Machine, q0, q1, length, feed: float | None, rapid: bool = False):
    """Minutes per block: max(programmed time, each axis's travel / its max velocity).

    Parameters
    ----------
    q0, q1 : (..., 5) float, program joints at the block's ends (mm, rad)
    length : (...,) float, mm, tip travel in the part frame
    feed : float, mm/min, or None: no programmed time (rapids)
    rapid : bool, the axes at their rapid velocities (else their feed velocities)

    Returns
    -------
    (...,) float, min
    """
    travel = np.abs(np.asarray(q1) - np.asarray(q0))
    vmax = machine.rapid_velocity if rapid else machine.feed_velocity
    t_axes = (travel / vmax).max(axis=-1)
    if feed is None:
        return t_axes
    return np.maximum(np.asarray(length) / feed, t_axes)


def rotary_demand(machine: Machine, joints, tips, feed: float):
    """The A and C rates a cutting run's programmed feed asks for, and where they set the pace.

    Parameters
    ----------
    machine : Machine
    joints : (k, 5) float, program joints (mm, rad) of a cutting run's poses
    tips : (k, 3) float, mm, their tool tips, part frame
    feed : float, mm/min, the programmed tip feed

    Returns
    -------
    rates : (k − 1, 2) float, deg/s: |ΔA| and |ΔC| of each block over its time at
        the programmed feed (tip length / feed); NaN where the tip does not move
        (a turn on the spot asks for any rate)
    limited : (k − 1,) bool, the rotaries, not the feed or X, Y, Z, set the
        block's rate: an axis of A and C needs longer at its velocity limit
        (``feed_velocity``) than the tip at the feed and than each of X, Y, Z at
        its own limit
    """
    q = np.asarray(joints, dtype=float)
    dq = np.abs(np.diff(q, axis=0))
    length = np.linalg.norm(np.diff(np.asarray(tips, dtype=float), axis=0), axis=1)
    t_feed = length / float(feed)  # min
    moving = length > 0.0
    rates = np.full((len(dq), 2), np.nan)
    rates[moving] = np.degrees(dq[moving, 3:]) / (60.0 * t_feed[moving, None])
    t_axes = dq / machine.feed_velocity
    limited = t_axes[:, 3:].max(axis=1) > np.maximum(t_feed, t_axes[:, :3].max(axis=1))
    return rates, limited
