"""The program reader as a strict interpreter, held to LinuxCNC's own ``rs274``.

Each program of the table below runs through `read_program` and through ``rs274 -g``
(its canonical calls mapped by `parse_rs274`): the same motion blocks, program
positions and joints, whatever units, incremental moves, parameters, expressions,
work, G92 and tool length offsets they use. Programs LinuxCNC rejects are refused
by the reader too, naming their line; programs outside the subset are refused with
their line and word. The rs274 tests skip when LinuxCNC is not installed
(``.ci/run`` installs it).
"""

from __future__ import annotations

import math
import shutil
from pathlib import Path

import numpy as np
import pytest

from sculptcam.errors import InputError
from sculptcam.machine.spec import load_machine
from sculptcam.verify.reader import Rs274Error, parse_rs274, read_program, run_rs274

ROOT = Path(__file__).resolve().parents[1]
# limits for the tip of the 65 mm tool the shipped Z travel is made for (-120…120)
M = load_machine(ROOT / "configs" / "machines" / "xyzac-trt.yaml").for_tool(65.0)
ORIGIN = np.array([1.0, -2.0, 3.0])

needs_rs274 = pytest.mark.skipif(
    shutil.which("rs274") is None, reason="LinuxCNC's rs274 is not installed (linuxcnc-uspace)"
)

#: name → (program, max |Δ| of positions in mm: rs274 prints 4 decimals in the units in force)
AGREE = {
    "units": (
        "G21 G0 X10 Y5 Z3\nG20\nG0 X1 Y-0.5\nG1 Z0.25 F10\nG21\nG1 X20 F500\nM2\n",
        3e-3,
    ),
    "incremental": (
        "G0 X1 Y2 Z3 A4 C5\nG91\nG0 X1.5 Y-2 Z0.25 A-3 C10\nG1 X-4 F100\nG1 C-725\n"
        "G90\nG0 X0\nM2\n",
        1e-4,
    ),
    "incremental inches": ("G20 G91\nG0 X1 Y0.5\nG1 Z-0.1 F5\nG90 G21\nG0 X3\nM2\n", 3e-3),
    "parameters": (
        "#1=12.5\n#2=[#1*2]\n#<depth>=-1.5\n#3=1 #4=#3\n#3=7 G0 X#1 Y#2 Z#<depth> A#4\n"
        "##3=4\nG0 X#7\n#[1+1]=3\nG0 Y#2 C#3\n#<Two Words>=2\nG0 Z#<twowords>\nM2\n",
        1e-4,
    ),
    "expressions": (
        "G0 X[1+2*3**2] Y[-7 MOD 3] Z[7 MOD -3]\nG0 X[ROUND[-2.5]] Y[FIX[-2.5]] Z[FUP[-2.5]]\n"
        "G0 X[ATAN[1]/[-1]] Y[SQRT[2]*SIN[30]] Z[ABS[-3]/COS[60]]\n"
        "G0 X[EXP[1]] Y[LN[10]] Z[TAN[45]+ACOS[0.5]-ASIN[0.5]]\n"
        "#1=2\nG0 X[2**3**2/8] Y-[1] Z-#1\nG0 X[1--1] Y+[3] Z[2*-3] A[-[2]**2]\nM2\n",
        1e-4,
    ),
    "work offsets": (
        "G10 L2 P1 X5 Y-3 Z2 A10 C20\nG0 X0 Y0 Z0 A0 C0\nG10 L2 P2 X-7\nG55\nG0 X1\n"
        "G91 G0 X1\nG90\nG10 L20 P2 Y2\nG0 Y0\nG10 L2 P0 Z4\nG0 Z1\nG59.3 G0 X0\nG54\n"
        "G0 X2\nM2\n",
        1e-4,
    ),
    "G92": (
        "G0 X10 Y5 Z2\nG92 X0 Y1\nG0 X2\nG92.2\nG0 X2\nG92.3\nG0 X3\nG92.1\nG0 X4\n"
        "G92 X1\nG10 L20 P1 X1\nG0 X2\nM2\n",
        1e-4,
    ),
    "tool lengths": (
        "G10 L1 P1 Z35\nG10 L1 P2 Z20\nT1 M6\nG43 H1\nG0 X1 Z50\nG43 H2\nG0 X2\nG0 Z40\n"
        "G49\nG0 X3 Z100\nG43\nG0 Y1\nM2\n",
        3e-3,  # rs274 prints the tool table in inches
    ),
    "inch offsets": (
        "G20\nG10 L2 P1 X1 Y0.5\nG10 L1 P1 Z1.5\nT1 M6 G43 H1\nG0 X0 Y0 Z2\nG92 X1\nG0 X0\n"
        "G21\nG0 X10\nM2\n",
        3e-3,
    ),
    "feeds and TCP": (
        "G10 L2 P1 X1 Y2 Z3\nG54\nG94 F100 G1 X1 Z30\nG93 G1 X2 F2\nG1 A10 F3\nG94\n"
        "G1 X3 F50\nM428\nG1 Y4 A-10 C30 F200\nG1 X-5 Z25 A-20 C-40\nM429\nG0 Z50\nM2\n",
        1e-4,
    ),
    "comments, spaces and case": (
        "(head) g0 x1 (a) y2 ; rest (x\nN10 G0 X 1 0\nn20 g1 f100 z -1.5\n\nG0 Z 1 0 .5\nM2\n",
        1e-4,
    ),
    "percent": ("%\nG0 X1\nG0 Y2\n%\nG0 X99\n", 1e-4),
    "M30": ("G0 X1\nM30\nG0 X99\n", 1e-4),
}


def _both(tmp_path, text):
    path = tmp_path / "p.ngc"
    path.write_text(text)
    own = read_program(text, M, origin=ORIGIN)
    rs = parse_rs274(run_rs274(path, M), M, ORIGIN)
    return own, rs


@needs_rs274
@pytest.mark.parametrize("name", list(AGREE))
def test_the_reader_moves_as_rs274_does(name, tmp_path):
    text, tol = AGREE[name]
    own, rs = _both(tmp_path, text)
    assert own.kind.size > 0 and np.array_equal(own.kind, rs.kind)
    assert np.array_equal(own.tcp, rs.tcp)
    assert np.array_equal(own.inverse_time, rs.inverse_time)
    # program positions (mm, rad) and the tip joints, to rs274's printed digits
    assert np.abs(own.words[:, :3] - rs.words[:, :3]).max() <= tol
    assert np.abs(own.words[:, 3:] - rs.words[:, 3:]).max() <= 2e-6
    assert np.abs(own.joints[:, :3] - rs.joints[:, :3]).max() <= tol
    assert np.abs(own.joints[:, 3:] - rs.joints[:, 3:]).max() <= 2e-6
    # feeds: G94 in mm/min (inches scaled), G93 the inverse time rs274's rate / length gives
    assert np.allclose(own.feed, rs.feed, rtol=2e-4, atol=1e-3, equal_nan=True)
    assert own.end.code == rs.end.code


@needs_rs274
def test_the_table_exercises_what_it_names(tmp_path):
    """The programs above are not trivial: offsets, units and tool lengths move the joints."""
    own, _ = _both(tmp_path, AGREE["units"][0])
    assert own.words[1, 0] == pytest.approx(25.4) and own.words[2, 2] == pytest.approx(6.35)
    own, _ = _both(tmp_path, AGREE["incremental"][0])
    assert own.words[2, 0] == pytest.approx(-1.5)  # 1 + 1.5 - 4
    assert math.degrees(own.words[3, 4]) == pytest.approx(-710.0)
    own, _ = _both(tmp_path, AGREE["parameters"][0])
    assert own.words[0].tolist()[:3] == [12.5, 25.0, -1.5]
    assert math.degrees(own.words[0, 3]) == pytest.approx(0.0)  # #4 = the old #3 (0)
    assert own.words[1, 0] == 4.0  # ##3 = 4 set #7
    own, _ = _both(tmp_path, AGREE["work offsets"][0])
    assert own.joints[0, :3].tolist() == [5.0, -3.0, 2.0]
    own, _ = _both(tmp_path, AGREE["tool lengths"][0])
    # G43 H2 with tool 1 (35 mm) loaded: the tip is 15 mm lower than the program says
    assert own.joints[1, 2] - own.words[1, 2] == pytest.approx(-15.0)
    assert own.joints[3, 2] - own.words[3, 2] == pytest.approx(-35.0)  # G49


#: programs LinuxCNC rejects: (program, the line our reader names)
REJECTED = {
    "zero feed": ("G1 X1\nM2\n", 1),
    "no motion mode": ("X10\nM2\n", 1),
    "two X words": ("G0 X1 X2\nM2\n", 1),
    "two motion codes": ("G0 G1 X1 F1\nM2\n", 1),
    "division by zero": ("G0 X0\nG0 X[1/0]\nM2\n", 2),
    "negative sqrt": ("G0 X[SQRT[-1]]\nM2\n", 1),
    "mod by zero": ("G0 X[7 MOD 0]\nM2\n", 1),
    "infinite": ("G0 X[10**400]\nM2\n", 1),
    "negative to a fraction": ("G0 X[-8**[1/3]]\nM2\n", 1),
    "exponent": ("G0 X1\nG0 X1e3\nM2\n", 2),
    "nan": ("G0 Xnan\nM2\n", 1),
    "two points": ("G0 X1.2.3\nM2\n", 1),
    "F missing in G93": ("G93 G1 X1 F1\nG1 X2\nM2\n", 2),
    "G94 clears F": ("G94 F100\nG94\nG1 X1\nM2\n", 3),
    "nested comment": ("G0 X1 (a (b) c)\nM2\n", 1),
    "unclosed comment": ("G0 X1 (abc\nM2\n", 1),
    "unset named parameter": ("G0 X#<undefined>\nM2\n", 1),
    "N in the middle": ("N10 G0 X1\nG0 X2 N30\nM2\n", 2),
    "ATAN without its slash": ("G0 X[ATAN[1]]\nM2\n", 1),
    "G10 L2 P out of range": ("G10 L2 P10 X4\nM2\n", 1),
    "G92 without axes": ("G92\nM2\n", 1),
    "two stops": ("G0 X1 M30 M2\nM2\n", 1),
    "two coolant codes": ("M7 M8\nM2\n", 1),
    "negative F": ("G1 F-1 X1\nM2\n", 1),
    "axes with G80": ("G0 X1\nG80 X2\nM2\n", 2),
    "no end": ("G0 X1\nG0 X2\n", None),  # rs274 refuses; ours reports it (ProgramEnd)
}


@needs_rs274
@pytest.mark.parametrize("name", list(REJECTED))
def test_what_rs274_rejects_the_reader_refuses(name, tmp_path):
    text, line = REJECTED[name]
    path = tmp_path / "p.ngc"
    path.write_text(text)
    with pytest.raises(Rs274Error):
        run_rs274(path, M)
    if line is None:
        end = read_program(text, M, origin=ORIGIN).end
        assert not end.ended and end.line == 2
        return
    with pytest.raises(InputError, match=f"^p.ngc: line {line}: "):
        read_program(text, M, origin=ORIGIN, path="p.ngc")


#: valid LinuxCNC outside the subset: (program, line, words the message names)
OUTSIDE = {
    "arc": ("G0 X0\nG2 X1 Y1 I1 F100\nM2\n", 2, "G2 is not supported"),
    "dwell": ("G4 P1\nM2\n", 1, "G4 is not supported (dwell)"),
    "block delete": ("G0 X1\n/G0 X2\nM2\n", 2, "block delete"),
    "O-word": ("o100 if [1]\nM2\n", 1, "O-words"),
    "relational": ("G0 X[1 EQ 1]\nM2\n", 1, "EQ"),
    "system parameter": ("G0 X#5420\nM2\n", 1, "#5420"),
    "predefined parameter": ("G0 X#<_x>\nM2\n", 1, "#<_x>"),
    "feed per revolution": ("G95\nM2\n", 1, "G95"),
    "program stop": ("G0 X1\nM0\nM2\n", 2, "M0"),
    "machine coordinates": ("G53 G0 X1\nM2\n", 1, "G53"),
    "B axis": ("G0 B1\nM2\n", 1, "no B axis"),
    "rotation": ("G10 L2 P1 R10\nM2\n", 1, "R"),
    "unknown G-code": ("G7.5\nM2\n", 1, "G7.5"),
    "G92 on an unknown Z": ("G10 L1 P1 Z0\nT2 M6 G43 H2\nG92 Z0\nM2\n", 3, "Z position"),
    "tip unknown": ("T1 M6\nG0 X1\nM2\n", 2, "tool tip is unknown"),
    "Z unknown": ("T1 M6 G43 H1\nG0 X1\nG0 Z5 X2\nM2\n", 2, "Z position"),
}


@pytest.mark.parametrize("name", list(OUTSIDE))
def test_what_the_subset_leaves_out_is_refused_with_its_line(name):
    text, line, words = OUTSIDE[name]
    with pytest.raises(InputError) as info:
        read_program(text, M, origin=ORIGIN, path="p.ngc")
    message = str(info.value)
    assert message.startswith(f"p.ngc: line {line}: ") and words in message
    assert "\n" not in message


def test_nothing_after_the_end_is_read():
    moves = read_program("G0 X1\nM2\nG0 X2\nG2 X1 I1\n", M, origin=ORIGIN)
    assert moves.kind.size == 1 and moves.end.code == "M2" and moves.end.line == 2
    moves = read_program("%\nG0 X1\n%\nG0 X2 (not read)\nQ\n", M, origin=ORIGIN)
    assert moves.kind.size == 1 and moves.end.code == "%" and moves.end.line == 3


def test_the_end_state_names_what_is_still_on():
    text = "T1 M6 G43 H1\nS1000 M3\nM8\nM7\nG0 Z10\nG0 X5\n"
    end = read_program(text, M, origin=ORIGIN).end
    assert (end.code, end.line, end.spindle, end.coolant) == (None, 6, "M3", "M7 M8")
    assert end.problem() == (
        "program ends without M2/M30 at line 6 (spindle still on: M3, coolant still on: M7 M8)"
    )
    end = read_program(text + "M5 M9\nM2\n", M, origin=ORIGIN).end
    assert end.ended and end.problem() is None and end.spindle == "off"


def test_tool_lengths_given_to_the_reader_place_the_tip():
    text = "T1 M6\nG49\nG0 Z100\nG43 H1\nG0 Z100\nG43 H2\nG0 Z100\nM2\n"
    moves = read_program(text, M, {1: 35.0, 2: 50.0}, origin=ORIGIN)
    # G49: program Z is the gauge line, the tip 35 below; H1: the tip; H2: 15 above it
    assert moves.joints[:, 2].tolist() == [100.0 - 35.0, 100.0, 115.0]
    assert moves.words[:, 2].tolist() == [100.0, 100.0, 100.0]
    with pytest.raises(InputError, match="line 3: .*tool tip is unknown"):
        read_program(text, M, origin=ORIGIN)  # tool 1's length is needed under G49


def test_the_start_is_every_axis_at_zero():
    moves = read_program("G0 Z10\nG91 G0 X1 C5\nM2\n", M, origin=ORIGIN)
    assert np.isfinite(moves.joints).all()
    assert moves.words[0].tolist() == [0.0, 0.0, 10.0, 0.0, 0.0]
    assert moves.words[1, :3].tolist() == [1.0, 0.0, 10.0]
    assert math.degrees(moves.words[1, 4]) == pytest.approx(5.0)


def test_a_random_plain_program_reads_to_the_bit():
    """Plain fixed-point words (what the post writes) are read exactly as ``float`` reads them."""
    rng = np.random.default_rng(20)
    values = np.round(rng.uniform(-150.0, 150.0, (200, 5)), 4)
    lines = ["G10 L2 P1 X-3.25 Y7 Z0.5 A0 C0", "G54", "G93"]
    lines += [
        f"G1 X{x:.4f} Y{y:.4f} Z{z:.4f} A{a:.4f} C{c:.4f} F{k + 1}"
        for k, (x, y, z, a, c) in enumerate(values)
    ]
    moves = read_program("\n".join(lines + ["M2"]), M, origin=ORIGIN)
    words = np.array([[float(f"{v:.4f}") for v in row] for row in values])
    assert np.array_equal(moves.words[:, :3], words[:, :3])
    assert np.array_equal(moves.words[:, 3:], np.radians(words[:, 3:]))
    assert np.array_equal(moves.joints[:, :3], words[:, :3] + np.array([-3.25, 7.0, 0.5]))
    assert np.array_equal(moves.feed, np.arange(1.0, 201.0))
