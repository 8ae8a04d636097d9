"""Program readers: our own block parser and the rs274 canonical-call parser agree."""

import math
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from sculptcam.errors import InputError
from sculptcam.verify.reader import parse_rs274, read_program, run_rs274

sys.path.insert(0, str(Path(__file__).parent))
from rs274.helpers import INI, machine  # noqa: E402

M = machine()

PROGRAM = """%
(PART_ORIGIN X1 Y2 Z3)
G21 G90 G94
M429
G10 L2 P1 X1 Y2 Z3 A0 C0
G54
G00 X10 Y0 Z50 A0 C90
G93
G01 Z40 F100
G1 A-10 F50
M428
G94
G1 X0 Y-10 Z5 A-10 C90 F2000
M429
M2
%
"""


def test_own_reader_modal_words_offsets_and_modes():
    moves = read_program(PROGRAM, M)
    assert moves.kind.tolist() == [0, 1, 1, 1]
    assert moves.tcp.tolist() == [False, False, False, True]
    assert moves.inverse_time.tolist() == [False, True, True, False]
    assert np.isnan(moves.feed[0]) and moves.feed[1:].tolist() == [100, 50, 2000]
    # modal fill: the A-only block keeps X10 Y0 Z40 C90
    assert np.allclose(moves.words[2], [10, 0, 40, math.radians(-10), math.radians(90)])
    # identity: joints = words + G54; tip from the forward kinematics, part frame
    assert np.allclose(moves.joints[0, :3], [11, 2, 53])
    assert np.allclose(moves.part_origin, [1, 2, 3])
    # TCP: words are the tip in the part frame
    assert np.allclose(moves.tips[3], [0, -10, 5])
    assert np.allclose(moves.axes[3], [math.sin(math.radians(-10)), 0, math.cos(math.radians(10))])


def test_rs274_reader_agrees_with_own_reader(tmp_path):
    path = tmp_path / "p.ngc"
    path.write_text(PROGRAM)
    own = read_program(PROGRAM, M)
    rs = parse_rs274(run_rs274(path, M, INI), M, own.part_origin)
    assert np.array_equal(rs.kind, own.kind) and np.array_equal(rs.tcp, own.tcp)
    assert np.abs(rs.joints - own.joints).max() < 1e-4
    assert np.abs(rs.tips - own.tips).max() < 1e-4
    assert rs.inverse_time.tolist() == own.inverse_time.tolist()


def test_program_without_setup_line_is_refused():
    with pytest.raises(InputError, match="PART_ORIGIN"):
        read_program("G0 X1\nM2\n", M)


def test_number_format_examples():
    from sculptcam.postproc.dialects import fmt, fmt_feed

    assert [fmt(x, 4) for x in (1.5, -2.0, -0.00004, 0.0, -0.0, 12.34567, 1e7)] == [
        "1.5",
        "-2",
        "0",
        "0",
        "0",
        "12.3457",
        "10000000",
    ]
    feeds = [fmt_feed(x) for x in (886.2519, 0.0123456, 123456.7)]
    assert feeds == ["886.25", "0.012346", "123457"]


@given(st.floats(min_value=-1e6, max_value=1e6, allow_nan=False), st.integers(1, 6))
def test_number_format_is_fixed_point_and_never_minus_zero(x, decimals):
    from sculptcam.postproc.dialects import fmt

    text = fmt(x, decimals)
    assert "e" not in text.lower() and text != "-0" and not text.endswith(".")
    assert not ("." in text and text.endswith("0"))
    assert abs(float(text) - x) <= 0.5 * 10.0**-decimals + 1e-9 * max(1.0, abs(x))
