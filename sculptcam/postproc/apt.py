"""APT cutter-location data (ISO 4343 style), the file third-party verifiers read.

Part frame, tool tip and unit tool axis (MULTAX). The motion is the program's:
every link (retract along the axis, traverse at the clearance height,
reorientation, approach) is written as the tool-tip poses the machine passes
through, so a verifier that follows the GOTOs sees the same air moves as the
G-code instead of rapids straight across the part::

    PARTNO/<job>
    UNITS/MM
    MULTAX/ON
    CUTTER/d, r, e, f, alpha, beta, h     (fillet-end: 2R, r_f, R - r_f, r_f, 0, 0, L)
    LOADTL/1
    SPINDL/12000,CLW
    COOLNT/FLOOD
    $$ PASS 0                             (each pass, and each split of one)
    TLAXIS/i,j,k                          (the axis a link move ends with, when new)
    RAPID
    GOTO/x,y,z,i,j,k                      (each link pose; reorientations every ≤ 5°)
    FEDRAT/2000,MMPM
    GOTO/x,y,z,i,j,k                      (the approach, then every CL point)
    ...
    SPINDL/OFF
    COOLNT/OFF
    FINI
"""

from __future__ import annotations

import math

import numpy as np

from sculptcam.machine.kinematics import forward
from sculptcam.machine.spec import Machine
from sculptcam.postproc.dialects import ProgramInfo, fmt
from sculptcam.postproc.motion import Cut, Motion, Move, Note, Stop

#: degrees of A or C between the poses written for a reorientation (the chords
#: between them stay within r (1 − cos 2.5°) < 0.1 % of r of the machine's arc)
REORIENT_STEP_DEG = 5.0


def _v(values, decimals) -> str:
    return ",".join(fmt(float(x), decimals) for x in values)


def _goto(tip, axis) -> str:
    return f"GOTO/{_v(tip, 4)},{_v(axis, 6)}"


def apt_text(machine: Machine, motion: Motion, info: ProgramInfo) -> str:
    """The CL file as text, following the planned motion (links included).

    Parameters
    ----------
    machine : Machine (to follow reorientations through the poses the machine takes)
    motion : Motion, from `plan.plan_motion`
    info : ProgramInfo (name, cutter)

    Returns
    -------
    str
    """
    o = motion.options
    name = "".join(ch if ch.isprintable() else " " for ch in info.name).upper()[:66]
    r, rf, length = info.cutter_radius, info.corner_radius, info.cutter_length
    coolant = {"flood": "FLOOD", "mist": "MIST"}.get(o.coolant, "OFF")
    lines = [
        f"PARTNO/{name}",
        "UNITS/MM",
        "MULTAX/ON",
        f"CUTTER/{_v([2 * r, rf, r - rf, rf, 0.0, 0.0, length], 4)}",
        f"LOADTL/{o.tool}",
        f"SPINDL/{fmt(o.spindle, 1)},CLW",
        f"COOLNT/{coolant}",
    ]
    q_prev = None  # joints of the last pose (NaN: not known at the program start)
    axis_text = last_goto = None

    def tlaxis(axis) -> None:
        nonlocal axis_text
        text = _v(axis, 6)
        if text != axis_text:
            lines.append(f"TLAXIS/{text}")
            axis_text = text

    for step in motion.steps:
        if isinstance(step, Note) and step.text.startswith("pass "):
            lines.append(f"$$ {step.text.upper()}")
        elif isinstance(step, Stop):
            lines.extend(["SPINDL/OFF", "COOLNT/OFF"])
        elif isinstance(step, Move) and step.kind == "rapid":
            poses = [(step.tip, step.axis)]
            q = step.joints
            if q_prev is not None and np.isfinite(q_prev).all() and np.isfinite(q).all():
                # a reorientation runs under identity kinematics: the joints move linearly
                turn = math.degrees(float(np.abs(q[3:] - q_prev[3:]).max()))
                n = max(1, math.ceil(turn / REORIENT_STEP_DEG))
                s = (np.arange(1, n + 1) / n)[:, None]
                tips, axes = forward(machine, q_prev + s * (q - q_prev), motion.part_origin)
                poses = list(zip(tips, axes, strict=True))
            for k, (tip, axis) in enumerate(poses):
                goto = _goto(tip, axis)
                if not np.isfinite(tip).all() or goto == last_goto:
                    continue  # the safe start (XY not known yet), or no motion
                if k == len(poses) - 1:
                    tlaxis(axis)  # the axis reached (reorientation poses carry theirs)
                lines.extend(["RAPID", goto])
                last_goto = goto
            q_prev = q
        elif isinstance(step, Move):  # the approach
            tlaxis(step.axis)
            last_goto = _goto(step.tip, step.axis)
            lines.extend([f"FEDRAT/{fmt(o.feed, 4)},MMPM", last_goto])
            q_prev = step.joints
        elif isinstance(step, Cut):
            on_cl = step.source == np.floor(step.source)
            on_cl[0] = False  # row 0 is where the approach ended
            rows = zip(step.tips[on_cl], step.axes[on_cl], strict=True)
            lines.extend(_goto(t, a) for t, a in rows)
            axis_text = _v(step.axes[-1], 6)
            last_goto = _goto(step.tips[-1], step.axes[-1])
            q_prev = step.joints[-1]
    lines.append("FINI")
    return "\n".join(lines) + "\n"
