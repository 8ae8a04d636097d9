"""G-code dialects. `linuxcnc`: the xyzac-trt sample configuration (switchkins).

Identity output (``tcp: false``): ``M429``, XYZ are tool-tip joint coordinates
with G43 active (work offset G54 zeroed), cutting moves in G93 inverse time with
F on every G1. TCP output (``tcp: true``): ``M428``, XYZ the tool tip in the
part frame (G54 = the part origin W), G94 tip feed; links reorient under M429.
Deterministic bytes: fixed-point numbers without trailing zeros, never ``-0``,
no timestamps, no trailing spaces.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sculptcam.errors import UnsafeError
from sculptcam.machine.kinematics import LIMIT_EPS, joints_from_angles
from sculptcam.machine.spec import AXES, Machine
from sculptcam.postproc.motion import Cut, Motion, Move, Note, Stop, Switch
from sculptcam.postproc.options import PostOptions, blend_tolerance
from sculptcam.postproc.tcp import blend_stops

DIALECTS = ("linuxcnc",)
#: degrees: where a joint-mode cutting run's direction (XYZ, and A, C scaled by the
#: tip's distance from the rotation point) turns by more than this, the block ending
#: there stops exactly (G61) instead of blending (`corner_stops`)
CORNER_STOP_DEG = 45.0
#: the interpreter's feed clamp: rate = max(RATE_FLOOR, length × F) under G93
RATE_FLOOR = 0.1


@dataclass(frozen=True)
class ProgramInfo:
    """Words for the header.

    Attributes
    ----------
    name : str, the job's name
    cutter_radius, corner_radius, cutter_length : float, mm, R, r_f and L
    profile_tol, scallop_tol : float, mm, the job's τ and h
    """

    name: str
    cutter_radius: float
    corner_radius: float
    cutter_length: float
    profile_tol: float
    scallop_tol: float


def corner_stops(
    machine: Machine, joints, tips, part_origin, tcp: bool, options: PostOptions | None = None
) -> np.ndarray:
    """(k,) bool: the rows of a cutting run whose block ends in an exact stop (G61).

    LinuxCNC's ``G64 P`` bounds the blend's deviation in the coordinates it plans
    in, X Y Z; under identity kinematics the rotaries blend over the same
    stretch, and at the tip's distance r from the rotation point an angle error
    δ moves the tip by about r δ: where A reversed within a chair-seat pass the
    controller's tip went 0.0062 mm into the surface with P 0.002 mm. So a
    joint run stops exactly where its direction in (X, Y, Z, r A, r C) turns by
    more than CORNER_STOP_DEG, and at its last row (the turn into the retract);
    the approach feed before it stops too (`linuxcnc`). Under TCP the controller
    plans the tip itself, whose blend P bounds, but A and C still blend at a
    corner and turn the tool about the tip, by an angle that depends on how
    much their rate per unit length changes there and on how fast the blend
    is: a TCP run stops where the controller's blend would turn the axis more
    than `tcp.TCP_BLEND_AXIS_DEG` off the commanded one or take the tip further
    off the path than the linearisation and blending tolerances together (the
    tip's linearisation error is zero under TCP), `tcp.blend_stops`.

    Parameters
    ----------
    joints : (k, 5) float, program joints (mm, rad)
    tips : (k, 3) float, mm, part frame
    part_origin : (3,) float, mm, W
    tcp : bool, the run's kinematics mode
    options : PostOptions, the run's feed and tolerances (needed under TCP)
    """
    q = np.asarray(joints, dtype=float)
    if tcp:
        if options is None:
            raise ValueError("corner_stops: a TCP run needs the post options (feed, tolerances)")
        blend = blend_tolerance(machine, options)
        return blend_stops(machine, tips, q, options.feed, blend, options.linearize_tol + blend)
    stop = np.zeros(len(q), dtype=bool)
    stop[-1] = True
    if len(q) < 3:
        return stop
    d = np.diff(q, axis=0)
    table = np.asarray(tips, dtype=float) + np.asarray(part_origin, dtype=float)
    reach = np.linalg.norm(table - np.asarray(machine.rot_point, dtype=float), axis=1)
    lever = 0.5 * (reach[:-1] + reach[1:])
    u = np.c_[d[:, :3], d[:, 3:] * lever[:, None]]
    n = np.linalg.norm(u, axis=1)
    moving = (n[:-1] > 1e-9) & (n[1:] > 1e-9)
    cos = np.einsum("ij,ij->i", u[:-1], u[1:]) / np.where(moving, n[:-1] * n[1:], 1.0)
    stop[1:-1] = moving & (cos < math.cos(math.radians(CORNER_STOP_DEG)))
    return stop


def fmt(value: float, decimals: int) -> str:
    """Fixed point, trailing zeros dropped, never ``-0`` (``1.5``, ``-2``, ``0``)."""
    text = f"{value:.{decimals}f}"
    if "." in text:
        text = text.rstrip("0").rstrip(".")
    if text in ("-0", ""):
        text = "0"
    return text


def fmt_feed(f: float) -> str:
    """A feed word value: 5 significant digits, fixed point."""
    digits = max(0, 4 - int(math.floor(math.log10(abs(f))))) if f > 0 else 0
    return fmt(f, min(digits, 8))


def _comment(text: str) -> str:
    clean = "".join(ch if ch.isprintable() and ch not in "()" else " " for ch in text)
    return "(" + " ".join(clean.split()) + ")"


def _cutter_words(info: ProgramInfo) -> str:
    r, rf = info.cutter_radius, info.corner_radius
    kind = "ball-end" if rf >= r else ("flat-end" if rf == 0 else "fillet-end")
    return (
        f"cutter: {kind} D{fmt(2 * r, 4)} corner R{fmt(rf, 4)} "
        f"length {fmt(info.cutter_length, 4)} mm below the holder"
    )


class _Writer:
    """Formats moves with modal words; keeps G93 rotary blocks clear of the rate clamp.

    Under G93 this build's interpreter runs a block at ``max(0.1, length × F)``
    with ``length`` the XYZ length if XYZ move at all (else the ABC length), so
    a rotary block with a small XYZ change (``0 < L × F < 0.1``) would finish in
    ``L / 0.1`` minutes: its rotaries far too fast. Such a block is

    - snapped (its XYZ change dropped) when ``L ≤ snap_max`` = √3 output steps
      (``√3 · 10^-linear_decimals``): the tip is then off by at most that much,
      the same order as the rounding of every coordinate, and the next block
      starts from the written position, so the error does not build up;
    - otherwise split into k = ⌈L / snap_max⌉ pairs: a rotary-only block (A, C
      advanced by 1/k, XYZ held, its share of the G93 time, so its ABC rate is
      the programmed one) then an XYZ-only block (XYZ advanced by 1/k, at the
      programmed tip feed). Between the pairs the tip is off the joint-linear
      path by at most L / k + rounding ≤ 1.5 snap_max.

    Every G1 written under G93 is checked against the clamp (`_line`): one that
    would still be clamped raises UnsafeError.
    """

    def __init__(self, machine: Machine, motion: Motion):
        self.m = machine
        self.motion = motion
        self.tcp_program = motion.options.tcp
        self.lin = machine.linear_decimals
        self.ang = machine.angular_decimals
        self.res = 10.0 ** (-self.lin)
        self.snap_max = math.sqrt(3.0) * self.res
        # G54 offset: W in TCP programs (program = part frame), zero for identity output
        self.offset = motion.part_origin if self.tcp_program else np.zeros(3)
        self.last = [None] * 5  # last emitted values (rounded), current mode's coordinates
        self.last_text = [None] * 5
        self.tcp = False  # the kinematics mode in force
        # the words' limits, both modes: XYZ words plus the G54 offset (the joints under
        # M429, the world position under M428) inside the X Y Z limits; A, C in degrees
        lo, hi = machine.lower.copy(), machine.upper.copy()
        lo[:3] -= self.offset
        hi[:3] -= self.offset
        lo[3:], hi[3:] = np.degrees(lo[3:]), np.degrees(hi[3:])
        self.lo, self.hi = lo, hi
        self.lines: list[str] = []
        self.g93 = False
        self.feed_set = False

    def words(self, tcp: bool, joints, tip, axis):
        """Program values (mm, degrees) of one target in the current mode."""
        if tcp:
            xyz = np.asarray(tip, dtype=float)
        else:
            xyz = np.asarray(joints[:3], dtype=float) - self.offset
        ac = np.degrees(np.asarray(joints[3:], dtype=float))
        return np.r_[xyz, ac]

    def rows(self, tcp: bool, joints, tips) -> list:
        """`words` of many targets at once: (k, 5) joints and (k, 3) tips → k lists of 5."""
        joints = np.asarray(joints, dtype=float)
        xyz = np.asarray(tips, dtype=float) if tcp else joints[:, :3] - self.offset
        return np.c_[xyz, np.degrees(joints[:, 3:])].tolist()

    def _texts(self, values, force: bool):
        """Rounded words of a target: (texts, values), unchanged axes keep the last ones."""
        out_vals = list(self.last)
        texts = list(self.last_text)
        for k in range(5):
            v = float(values[k])
            if not math.isfinite(v):
                continue
            if k < 3:
                if self.last[k] is not None and abs(v - self.last[k]) < self.res and not force:
                    continue  # snap: no sub-resolution XYZ change
                text = self._inside(k, v, self.lin)
            else:
                text = self._inside(k, v, self.ang)
            if text == self.last_text[k] and not force:
                continue
            texts[k] = text
            out_vals[k] = float(text)
        return texts, out_vals

    def _inside(self, k: int, v: float, decimals: int) -> str:
        """Word k's text for value ``v``, rounded into the limits.

        A value inside its limit (or beyond it by the limit checks' slack) whose
        rounding would cross the limit is written one step inside it instead;
        one beyond that is written as it is (`_check` then refuses the block).
        """
        text = fmt(v, decimals)
        scale = 10.0**decimals
        if float(text) > self.hi[k] and v <= self.hi[k] + LIMIT_EPS:
            text = fmt(math.floor(self.hi[k] * scale + 1e-6) / scale, decimals)
        elif float(text) < self.lo[k] and v >= self.lo[k] - LIMIT_EPS:
            text = fmt(math.ceil(self.lo[k] * scale - 1e-6) / scale, decimals)
        return text

    def _check(self, code: str, parts, vals) -> None:
        """Refuse a block whose rounded words leave the limits (UnsafeError naming its line).

        The words as written: under M429 the joints (plus the G54 offset); under
        M428 the world position (the tip plus the G54 offset) and the joints the
        controller computes from the rounded tip and angles.
        """
        known = [k for k in range(5) if vals[k] is not None]
        where = f"program line {len(self.lines) + 1} ({' '.join([code, *parts])})"
        for k in known:
            if not self.lo[k] - LIMIT_EPS <= vals[k] <= self.hi[k] + LIMIT_EPS:
                limits = self._limit_words(k)
                frame = "world " if self.tcp and k < 3 else ""
                raise UnsafeError(
                    f"{where}: {frame}{AXES[k]} {vals[k] + (self.offset[k] if k < 3 else 0.0):g} "
                    f"beyond the {AXES[k]} limit {limits}"
                )
        if self.tcp and len(known) == 5:
            q = joints_from_angles(
                self.m,
                np.asarray(vals[:3], dtype=float),
                math.radians(vals[3]),
                math.radians(vals[4]),
                self.motion.part_origin,
            )
            lo, hi = self.m.lower, self.m.upper
            for k in range(3):
                if not lo[k] - LIMIT_EPS <= q[k] <= hi[k] + LIMIT_EPS:
                    limits = self._limit_words(k)
                    raise UnsafeError(
                        f"{where}: joint {AXES[k]} {q[k]:.7g} (from the rounded TCP words) "
                        f"beyond the {AXES[k]} limit {limits}"
                    )

    def _limit_words(self, k: int) -> str:
        ax = self.m.axes[k]
        return self.m.z_words() if k == 2 else f"{ax.min:g}…{ax.max:g}"

    def _changed(self, texts, force: bool) -> list[int]:
        return [
            k for k in range(5) if texts[k] is not None and (texts[k] != self.last_text[k] or force)
        ]

    def _xyz_length(self, vals) -> float:
        d = [vals[k] - self.last[k] for k in range(3) if self.last[k] is not None]
        return math.sqrt(sum(x * x for x in d))

    def _line(self, code: str, texts, vals, minutes: float | None, force: bool) -> bool:
        """Write one block to ``texts``; check a G93 G1 against the rate clamp."""
        names = "XYZAC"
        changed = self._changed(texts, force)
        if not changed:
            return False
        parts = [f"{names[k]}{texts[k]}" for k in changed]
        if minutes is not None:
            if self.g93:
                f_text = fmt_feed(1.0 / max(minutes, 1e-9))
                parts.append(f"F{f_text}")
                if all(x is not None for x in self.last):
                    length = self._xyz_length(vals)
                    if length <= 1e-7:  # the interpreter then uses the ABC length
                        length = math.sqrt(sum((vals[k] - self.last[k]) ** 2 for k in (3, 4)))
                    if 0.0 < length and length * float(f_text) < RATE_FLOOR:
                        raise UnsafeError(
                            f"program line {len(self.lines) + 1}: the G93 block "
                            f"{' '.join([code, *parts])} would be run at the interpreter's minimum "
                            f"rate {RATE_FLOOR:g} (length × F = {length * float(f_text):.3g})"
                        )
            elif not self.feed_set:
                parts.append(f"F{fmt_feed(self.motion.options.feed)}")
                self.feed_set = True
        self._check(code, parts, vals)
        self.lines.append(" ".join([code, *parts]))
        self.last, self.last_text = list(vals), list(texts)
        return True

    def emit(self, code: str, values, minutes: float | None, force: bool = False) -> bool:
        """One motion (one block, or more under G93, see the class); False if nothing moved."""
        texts, vals = self._texts(values, force)
        changed = self._changed(texts, force)
        known = all(x is not None for x in self.last)
        if minutes is None or not self.g93 or not known or force:
            return self._line(code, texts, vals, minutes, force)
        length = self._xyz_length(vals)
        rotary = any(k >= 3 for k in changed)
        if not (rotary and length > 0.0 and length / max(minutes, 1e-9) < RATE_FLOOR * 1.001):
            return self._line(code, texts, vals, minutes, force)
        if length <= self.snap_max:
            texts[:3], vals[:3] = self.last_text[:3], self.last[:3]
            return self._line(code, texts, vals, minutes, force)
        pieces = math.ceil(length / self.snap_max)
        start = list(self.last)
        target = np.asarray(values, dtype=float)
        target = np.where(np.isfinite(target), target, np.asarray(start, dtype=float))
        for i in range(1, pieces + 1):
            f = i / pieces
            mid = np.asarray(start) + f * (target - np.asarray(start)) if i < pieces else target
            t, v = self._texts(mid, False)
            t[:3], v[:3] = self.last_text[:3], self.last[:3]  # rotary only
            self._line(code, t, v, minutes / pieces, False)
            t, v = self._texts(mid, False)
            t[3:], v[3:] = self.last_text[3:], self.last[3:]  # then XYZ only
            step = self._xyz_length(v)
            if step > 0.0:
                self._line(code, t, v, step / self.motion.options.feed, False)
        return True


def linuxcnc(machine: Machine, motion: Motion, info: ProgramInfo, gauge=None) -> str:
    """The whole program as text (``%``-wrapped, M2-terminated, Unix newlines).

    Parameters
    ----------
    machine : Machine, with its limits for the tip (`Machine.for_tool` of the
        options' tool length), as the motion was planned with
    motion : Motion, from `plan.plan_motion`
    info : ProgramInfo, header words
    gauge : Machine or None, the machine as its file states it, for the
        header's words on where the Z limits hold (None: ``machine``)

    Returns
    -------
    str

    Raises
    ------
    UnsafeError
        Naming the program line of a G93 block the interpreter's rate clamp
        would slow down (`_Writer`).
    """
    o = motion.options
    w = _Writer(machine, motion)
    W = motion.part_origin
    L = w.lines
    tol = o.linearize_tol
    blend = blend_tolerance(machine, o)
    L.append("%")
    L.append(_comment(f"sculptcam post, dialect linuxcnc: {info.name}"))
    L.append(_comment(f"job: {info.name}"))
    L.append(_comment(f"{_cutter_words(info)}, tool T{o.tool}"))
    L.append(
        _comment(
            f"tool length: T{o.tool} {fmt(o.tool_length, 4)} mm from the spindle gauge line to "
            f"the tip, for the tool table; G43 H{o.tool} applies it"
        )
    )
    L.append(
        _comment(
            f"tolerances: profile {fmt(info.profile_tol, 4)} mm, scallop "
            f"{fmt(info.scallop_tol, 4)} mm, linearisation {fmt(tol, 4)} mm, "
            f"blending G64 P{fmt(blend, machine.linear_decimals)} mm"
        )
    )
    a_ax, c_ax, z_ax = machine.axis("A"), machine.axis("C"), machine.axis("Z")
    gauge = gauge if gauge is not None else machine
    z_file = gauge.axis("Z")
    where = "spindle gauge line" if gauge.limits_at == "gauge_line" else "tool tip"
    L.append(
        _comment(
            f"machine: {machine.name}, kinematics {machine.kinematics}, A {fmt(a_ax.min, 3)} to "
            f"{fmt(a_ax.max, 3)} deg, C {fmt(c_ax.min, 3)} to {fmt(c_ax.max, 3)} deg, "
            f"Z {fmt(z_file.min, 4)} to {fmt(z_file.max, 4)} mm at the {where}, "
            f"tip Z {fmt(z_ax.min, 4)} to {fmt(z_ax.max, 4)} mm with this tool"
        )
    )
    if o.tcp:
        L.append(
            _comment(
                f"output: TCP kinematics {machine.tcp_on}, XYZ = tool tip in the part frame, "
                "G54 = part origin, G94 tip feed"
            )
        )
    else:
        L.append(
            _comment(
                f"output: identity kinematics {machine.tcp_off}, XYZ = tool-tip joint "
                "coordinates with G43, G93 inverse-time feed"
            )
        )
    how = "auto: part bounding box centred on the C axis, lowest point on the table"
    if o.part_origin is not None:
        how = "given by the job"
    L.append(
        _comment(
            f"setup: part origin at X{fmt(W[0], 4)} Y{fmt(W[1], 4)} Z{fmt(W[2], 4)} in the "
            f"table frame at A0 C0, {how}"
        )
    )
    L.append(f"(PART_ORIGIN X{fmt(W[0], 4)} Y{fmt(W[1], 4)} Z{fmt(W[2], 4)})")
    g64 = f"G64 P{fmt(blend, machine.linear_decimals)}"
    L.append(f"G21 G17 G40 G49 G80 G90 G94 {g64}")
    L.append(machine.tcp_off)
    off = W if o.tcp else np.zeros(3)
    L.append(f"G10 L2 P1 X{fmt(off[0], 4)} Y{fmt(off[1], 4)} Z{fmt(off[2], 4)} A0 C0")
    L.append("G54")
    L.append(f"T{o.tool} M6")
    L.append(f"G43 H{o.tool}")
    L.append(f"S{fmt(o.spindle, 1)} M3")
    if o.coolant != "off":
        L.append("M8" if o.coolant == "flood" else "M7")

    tcp = False
    force = False
    for step in motion.steps:
        if isinstance(step, Note):
            L.append(_comment(step.text))
        elif isinstance(step, Switch):
            tcp = step.tcp
            w.tcp = tcp
            L.append(machine.tcp_on if tcp else machine.tcp_off)
            w.last = [None] * 5
            w.last_text = [None] * 5
            force = True
        elif isinstance(step, Stop):
            L.append("M5")
            if o.coolant != "off":
                L.append("M9")
        elif isinstance(step, Move):
            vals = w.words(tcp, step.joints, step.tip, step.axis)
            if step.kind == "rapid":
                w.emit("G0", vals, None, force)
            else:
                if not o.tcp and not w.g93:
                    L.append("G93")
                    w.g93 = True
                # a feed move is an approach: it ends in an exact stop (`corner_stops`)
                L.append("G61")
                w.emit("G1", vals, step.time, force)
                L.append(g64)
            force = False
        elif isinstance(step, Cut):
            if not o.tcp and not w.g93:
                L.append("G93")
                w.g93 = True
            rows, times = w.rows(tcp, step.joints, step.tips), step.times.tolist()
            stops = step.stops
            for i in range(1, len(rows)):
                if stops[i]:
                    L.append("G61")
                w.emit("G1", rows[i], times[i], force)
                if stops[i]:
                    L.append(g64)
                force = False
    if w.g93:
        L.append("G94")
    L.append("M2")
    L.append("%")
    return "\n".join(L) + "\n"
