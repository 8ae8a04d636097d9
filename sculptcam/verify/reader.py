"""Reading programs back: our own LinuxCNC blocks, or LinuxCNC's `rs274` interpreter.

Both readers return a `ProgramMoves`: every motion block's end pose in machine
joints and in the part frame, with the kinematics mode it ran in. The verify
stage and the tests use them to check a program against its CL data.

- `read_program(text, machine)` parses the program's own blocks (the subset
  the linuxcnc dialect writes: G0/G1, G93/G94, G10 L2 P1, XYZAC, F, the TCP
  switch M-codes, ``(PART_ORIGIN …)``).
- `run_rs274(path, ini=None)` runs ``rs274 -g`` (exit 0 or `Rs274Error`), and
  `parse_rs274(output, machine, part_origin)` reads its canonical calls
  (``STRAIGHT_TRAVERSE``/``STRAIGHT_FEED`` in program coordinates, the G5X
  offset, feed rates and the stub-remap markers ``MESSAGE("M428")``).
"""

from __future__ import annotations

import math
import re
import shutil
import subprocess
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from sculptcam.errors import InputError
from sculptcam.machine.kinematics import forward, joints_from_angles
from sculptcam.machine.spec import Machine


@dataclass(frozen=True)
class ProgramMoves:
    """Motion blocks of a program, in order.

    Attributes
    ----------
    kind : (b,) int, 0 rapid (G0), 1 feed (G1)
    tcp : (b,) bool, TCP kinematics active
    words : (b, 5) float, program X Y Z (mm) A C (rad) after modal fill
    joints : (b, 5) float, machine joints (identity: words + G54 offset; TCP: inverse)
    tips : (b, 3) float, mm, part frame
    axes : (b, 3) float, unit, part frame
    feed : (b,) float, the F word in force (G93: 1/min; G94: mm/min; NaN for G0)
    inverse_time : (b,) bool, G93 in force
    line : (b,) int, 1-based program line (own reader) or rs274 call number
    part_origin : (3,) float, W
    """

    kind: np.ndarray
    tcp: np.ndarray
    words: np.ndarray
    joints: np.ndarray
    tips: np.ndarray
    axes: np.ndarray
    feed: np.ndarray
    inverse_time: np.ndarray
    line: np.ndarray
    part_origin: np.ndarray


_WORD = re.compile(r"([A-Z])([-+]?[0-9]*\.?[0-9]+)")
_ORIGIN = re.compile(r"\(PART_ORIGIN X([-0-9.]+) Y([-0-9.]+) Z([-0-9.]+)\)")


def part_origin_of(text: str) -> np.ndarray:
    """W from the program's ``(PART_ORIGIN X… Y… Z…)`` line."""
    m = _ORIGIN.search(text)
    if m is None:
        raise InputError("no (PART_ORIGIN X… Y… Z…) line in the program")
    return np.array([float(g) for g in m.groups()])


def _assemble(machine, kind, tcp, words, offsets, feed, inv, line, origin) -> ProgramMoves:
    words = np.asarray(words, dtype=float).reshape(-1, 5)
    offsets = np.asarray(offsets, dtype=float).reshape(-1, 3)
    tcp = np.asarray(tcp, dtype=bool)
    joints = words.copy()
    joints[:, :3] = words[:, :3] + offsets
    tips, axes = forward(machine, joints, origin)
    if tcp.any():
        # TCP: the XYZ words are the tip in the program frame = table frame - G54
        table = words[tcp, :3] + offsets[tcp]
        tips[tcp] = table - origin
        joints[tcp] = joints_from_angles(machine, tips[tcp], words[tcp, 3], words[tcp, 4], origin)
    return ProgramMoves(
        np.asarray(kind, dtype=int),
        tcp,
        words,
        joints,
        tips,
        axes,
        np.asarray(feed, dtype=float),
        np.asarray(inv, dtype=bool),
        np.asarray(line, dtype=int),
        np.asarray(origin, dtype=float),
    )


class _Blocks:
    """Motion blocks as a reader meets them; `assemble` makes the ProgramMoves."""

    FIELDS = ("kind", "tcp", "words", "off", "feed", "inv", "line")

    def __init__(self):
        self.columns = {k: [] for k in self.FIELDS}

    def add(self, kind, tcp, words, offset, feed, inverse_time, line) -> None:
        row = (kind, tcp, list(words), list(offset), feed, inverse_time, line)
        for name, value in zip(self.FIELDS, row, strict=True):
            self.columns[name].append(value)

    def assemble(self, machine: Machine, part_origin) -> ProgramMoves:
        return _assemble(machine, *(self.columns[k] for k in self.FIELDS), part_origin)


def read_program(text: str, machine: Machine) -> ProgramMoves:
    """Parse a program written by the linuxcnc dialect (modal XYZAC, G93/G94, TCP switch)."""
    origin = part_origin_of(text)
    pos = [math.nan] * 5
    offset = [0.0, 0.0, 0.0]
    motion, tcp, inv, f = None, False, False, math.nan
    out = _Blocks()
    on, off = machine.tcp_on, machine.tcp_off
    for number, raw in enumerate(text.splitlines(), start=1):
        body = re.sub(r"\([^)]*\)", "", raw).strip().upper()
        if not body or body == "%":
            continue
        words = _WORD.findall(body)
        codes = [f"{w}{float(v):g}" for w, v in words if w in "GM"]  # G00 → G0
        values = {w: float(v) for w, v in words}
        if "G10" in codes:
            if values.get("L") == 2 and values.get("P") == 1:
                offset = [values.get(a, o) for a, o in zip("XYZ", offset, strict=True)]
            continue
        if on in codes:
            tcp = True
        if off in codes:
            tcp = False
        if "G93" in codes:
            inv = True
        if "G94" in codes:
            inv = False
        if "G0" in codes:
            motion = 0
        if "G1" in codes:
            motion = 1
        if "F" in values:
            f = values["F"]
        axis_words = [a for a in "XYZAC" if a in values]
        if not axis_words or motion is None:
            continue
        for k, a in enumerate("XYZAC"):
            if a in values:
                pos[k] = values[a] if k < 3 else math.radians(values[a])
        out.add(motion, tcp, pos, offset, f if motion == 1 else math.nan, inv, number)
    return out.assemble(machine, origin)


class Rs274Error(Exception):
    """`rs274 -g` rejected a program (its message and offending line)."""


_STUB = """o<{name}>sub
(MSG,{code})
o<{name}>endsub
M2
"""


def write_stub_ini(folder, machine: Machine) -> Path:
    """An INI whose remaps of the TCP switch M-codes only print a marker (``MESSAGE("M428")``)."""
    folder = Path(folder)
    subs = folder / "subs"
    subs.mkdir(parents=True, exist_ok=True)
    lines = ["[RS274NGC]", f"SUBROUTINE_PATH = {subs}"]
    for code in (machine.tcp_on, machine.tcp_off):
        name = f"{code.lower()}stub"
        (subs / f"{name}.ngc").write_text(_STUB.format(name=name, code=code))
        lines.append(f"REMAP = {code} modalgroup=10 ngc={name}")
    lines += ["", "[TRAJ]", "LINEAR_UNITS = mm", "ANGULAR_UNITS = deg", ""]
    ini = folder / "stub.ini"
    ini.write_text("\n".join(lines))
    return ini


def run_rs274(program, machine: Machine, ini=None, timeout: float = 120.0) -> str:
    """Run ``rs274 -g`` on a program file; its canonical-call output.

    Parameters
    ----------
    program : path of the .ngc file
    ini : INI with the stub remaps; None writes one for ``machine`` in a temp folder

    Raises
    ------
    FileNotFoundError
        When ``rs274`` is not installed (Debian package linuxcnc-uspace).
    Rs274Error
        When the interpreter rejects the program (non-zero exit).
    """
    exe = shutil.which("rs274")
    if exe is None:
        raise FileNotFoundError("rs274 not found: install linuxcnc-uspace")
    with tempfile.TemporaryDirectory(prefix="sculptcam-rs274-") as tmp:
        ini_path = Path(ini) if ini is not None else write_stub_ini(tmp, machine)
        p = subprocess.run(
            [exe, "-g", "-i", str(ini_path), str(Path(program).resolve())],
            capture_output=True,
            text=True,
            timeout=timeout,
            cwd=ini_path.parent,  # the INI's SUBROUTINE_PATH is relative to the working folder
            stdin=subprocess.DEVNULL,
        )
    if p.returncode != 0:
        raise Rs274Error(f"rs274 exit {p.returncode}: {p.stderr.strip()}")
    return p.stdout


_CALL = re.compile(r"^\s*(\d+)\s+N\.+\s+([A-Z_0-9]+)\((.*)\)\s*$")


def parse_rs274(output: str, machine: Machine, part_origin) -> ProgramMoves:
    """Motion blocks from rs274's canonical calls (angles printed in degrees)."""
    offset = [0.0, 0.0, 0.0]
    tcp, inv, rate = False, False, math.nan
    out = _Blocks()
    for raw in output.splitlines():
        m = _CALL.match(raw)
        if m is None:
            continue
        number, name, args = int(m.group(1)), m.group(2), m.group(3)
        if name == "SET_G5X_OFFSET":
            vals = [float(x) for x in args.split(",")]
            offset = vals[1:4]
        elif name == "MESSAGE":
            text = args.strip('"')
            if text == machine.tcp_on:
                tcp = True
            elif text == machine.tcp_off:
                tcp = False
        elif name == "COMMENT" and "feed mode set to inverse time" in args:
            inv = True
        elif name == "COMMENT" and "feed mode set to units per minute" in args:
            inv = False
        elif name == "SET_FEED_RATE":
            rate = float(args)
        elif name in ("STRAIGHT_TRAVERSE", "STRAIGHT_FEED"):
            x, y, z, a, _b, c = (float(t) for t in args.split(",")[:6])
            feed = name == "STRAIGHT_FEED"
            # rs274 prints program coordinates; keep the offset for the joints
            words = [x, y, z, math.radians(a), math.radians(c)]
            out.add(int(feed), tcp, words, offset, rate if feed else math.nan, inv, number)
    return out.assemble(machine, part_origin)
