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

from sculptcam.machine import Machine
from sculptcam.postproc.post import Cut, Motion, Move, Note, Stop, Switch

DIALECTS = ("linuxcnc",)
#: the interpreter's feed clamp: rate = max(RATE_FLOOR, length × F) under G93
RATE_FLOOR = 0.1


@dataclass(frozen=True)
class ProgramInfo:
    """Words for the header: job name, cutter, tolerances (mm)."""

    name: str
    cutter_radius: float
    corner_radius: float
    cutter_length: float
    profile_tol: float
    scallop_tol: float

    @classmethod
    def from_job(cls, job) -> ProgramInfo:
        c = job.cutter
        t = job.tolerances
        return cls(job.name, c.radius, c.corner_radius, c.length, t.profile, t.scallop)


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
        f"gauge length {fmt(info.cutter_length, 4)} mm"
    )


class _Writer:
    """Formats moves with modal words, snapping sub-resolution XYZ changes."""

    def __init__(self, machine: Machine, motion: Motion):
        self.m = machine
        self.motion = motion
        self.tcp_program = motion.options.tcp
        self.lin = machine.linear_decimals
        self.ang = machine.angular_decimals
        self.res = 10.0 ** (-self.lin)
        self.snap_max = min(0.5 * motion.options.linearize_tol, 5e-4)
        # G54 offset: W in TCP programs (program = part frame), zero for identity output
        self.offset = motion.part_origin if self.tcp_program else np.zeros(3)
        self.last = [None] * 5  # last emitted values (rounded), current mode's coordinates
        self.last_text = [None] * 5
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

    def emit(self, code: str, values, minutes: float | None, force: bool = False) -> bool:
        """One motion line; ``minutes`` gives the G93 F word. False if nothing moved."""
        names = "XYZAC"
        out_vals = list(self.last)
        texts = list(self.last_text)
        parts = []
        for k in range(5):
            v = float(values[k])
            if not math.isfinite(v):
                continue
            if k < 3:
                if self.last[k] is not None and abs(v - self.last[k]) < self.res and not force:
                    continue  # snap: no sub-resolution XYZ change
                text = fmt(v, self.lin)
            else:
                text = fmt(v, self.ang)
            if text == self.last_text[k] and not force:
                continue
            texts[k] = text
            out_vals[k] = float(text)
        if minutes is not None and self.g93:
            # the interpreter's clamp: a tiny XYZ change on a rotary block runs it too fast
            d = [
                out_vals[k] - self.last[k]
                for k in range(3)
                if self.last[k] is not None and texts[k] != self.last_text[k]
            ]
            length = math.sqrt(sum(x * x for x in d))
            if 0.0 < length < self.snap_max and length / minutes < RATE_FLOOR:
                for k in range(3):
                    texts[k], out_vals[k] = self.last_text[k], self.last[k]
        for k in range(5):
            if texts[k] is not None and (texts[k] != self.last_text[k] or force):
                parts.append(f"{names[k]}{texts[k]}")
        if not parts:
            return False
        if minutes is not None:
            if self.g93:
                parts.append(f"F{fmt_feed(1.0 / max(minutes, 1e-9))}")
            elif not self.feed_set:
                parts.append(f"F{fmt_feed(self.motion.options.feed)}")
                self.feed_set = True
        self.lines.append(" ".join([code, *parts]))
        self.last, self.last_text = out_vals, texts
        return True


def linuxcnc(machine: Machine, motion: Motion, info: ProgramInfo) -> str:
    """The whole program as text (``%``-wrapped, M2-terminated, Unix newlines)."""
    o = motion.options
    w = _Writer(machine, motion)
    W = motion.part_origin
    L = w.lines
    tol = o.linearize_tol
    L.append("%")
    L.append(_comment(f"sculptcam post, dialect linuxcnc: {info.name}"))
    L.append(_comment(f"job: {info.name}"))
    L.append(_comment(f"{_cutter_words(info)}, tool T{o.tool}"))
    L.append(
        _comment(
            f"tolerances: profile {fmt(info.profile_tol, 4)} mm, scallop "
            f"{fmt(info.scallop_tol, 4)} mm, linearisation {fmt(tol, 4)} mm"
        )
    )
    a_ax, c_ax = machine.axis("A"), machine.axis("C")
    L.append(
        _comment(
            f"machine: {machine.name}, kinematics {machine.kinematics}, A {fmt(a_ax.min, 3)} to "
            f"{fmt(a_ax.max, 3)} deg, C {fmt(c_ax.min, 3)} to {fmt(c_ax.max, 3)} deg"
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
    L.append(f"G21 G17 G40 G49 G80 G90 G94 G64 P{fmt(tol, 4)}")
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
                w.emit("G1", vals, step.time, force)
            force = False
        elif isinstance(step, Cut):
            if not o.tcp and not w.g93:
                L.append("G93")
                w.g93 = True
            for i in range(1, len(step.joints)):
                vals = w.words(tcp, step.joints[i], step.tips[i], step.axes[i])
                w.emit("G1", vals, step.times[i], force)
                force = False
    if w.g93:
        L.append("G94")
    L.append("M2")
    L.append("%")
    return "\n".join(L) + "\n"
