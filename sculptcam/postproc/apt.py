"""APT cutter-location data (ISO 4343 style), the file third-party verifiers read.

Machine independent: part frame, tool tip and unit tool axis per CL point::

    PARTNO/<job>
    UNITS/MM
    MULTAX/ON
    CUTTER/d, r, e, f, alpha, beta, h     (fillet-end: 2R, r_f, R - r_f, r_f, 0, 0, L)
    LOADTL/1
    SPINDL/12000,CLW
    COOLNT/FLOOD
    TLAXIS/i,j,k                          (at the start of each pass)
    RAPID
    GOTO/x,y,z,i,j,k                      (approach point, clearance along the axis)
    FEDRAT/2000,MMPM
    GOTO/x,y,z,i,j,k                      (every CL point)
    RAPID
    GOTO/x,y,z,i,j,k                      (retract along the axis)
    ...
    FINI
"""

from __future__ import annotations

import numpy as np

from sculptcam.postproc.cldata import ClPath
from sculptcam.postproc.dialects import ProgramInfo, fmt


def _v(values, decimals) -> str:
    return ",".join(fmt(float(x), decimals) for x in values)


def apt_text(
    cl: ClPath,
    info: ProgramInfo,
    feed: float,
    clearance: float,
    tool: int = 1,
    spindle: float = 12000.0,
    coolant: str = "flood",
) -> str:
    """The CL file as text.

    Parameters
    ----------
    cl : ClPath, part frame
    info : ProgramInfo (name, cutter)
    feed : mm/min; clearance : mm along the tool axis for approach and retract
    """
    name = "".join(ch if ch.isprintable() else " " for ch in info.name).upper()[:66]
    r, rf, length = info.cutter_radius, info.corner_radius, info.cutter_length
    lines = [
        f"PARTNO/{name}",
        "UNITS/MM",
        "MULTAX/ON",
        f"CUTTER/{_v([2 * r, rf, r - rf, rf, 0.0, 0.0, length], 4)}",
        f"LOADTL/{tool}",
        f"SPINDL/{fmt(spindle, 1)},CLW",
        f"COOLNT/{'FLOOD' if coolant == 'flood' else 'MIST' if coolant == 'mist' else 'OFF'}",
    ]
    for k in range(cl.passes):
        sl = cl.pass_slice(k)
        tips, axes = cl.tips[sl], cl.axes[sl]
        lines.append(f"$$ PASS {k}")
        lines.append(f"TLAXIS/{_v(axes[0], 6)}")
        lines.append("RAPID")
        lines.append(f"GOTO/{_v(tips[0] + clearance * axes[0], 4)},{_v(axes[0], 6)}")
        lines.append(f"FEDRAT/{fmt(feed, 4)},MMPM")
        rows = np.concatenate([tips, axes], axis=1)
        lines.extend(f"GOTO/{_v(row[:3], 4)},{_v(row[3:], 6)}" for row in rows)
        lines.append("RAPID")
        lines.append(f"GOTO/{_v(tips[-1] + clearance * axes[-1], 4)},{_v(axes[-1], 6)}")
    lines.append("FINI")
    return "\n".join(lines) + "\n"
