"""Golden programs for small hand-made CL paths, compared whole, and what each must show.

Regenerate after an intended change with SCULPTCAM_UPDATE_GOLDEN=1 (the run then
fails once, so a regeneration is never mistaken for a pass); review the diff.
"""

import math
import os
import sys
from pathlib import Path

import numpy as np
import pytest

from sculptcam.errors import UnsafeError
from sculptcam.postproc.options import PostOptions
from sculptcam.postproc.process import post_process
from sculptcam.verify.reader import read_program

sys.path.insert(0, str(Path(__file__).parent))
from rs274.helpers import (  # noqa: E402
    CASES,
    INFO,
    TOOL_LENGTH,
    beyond_limits,
    commanded_axes,
    machine,
    machine_file,
)

GOLDEN = Path(__file__).parent / "golden"
M = machine()
ORIGINS = {"other_branch": (0.0, 0.0, 0.0)}
PROGRAMS = [(name, False) for name in CASES] + [("pole_crossing", True), ("two_passes", True)]


def golden_name(name, tcp):
    return f"{name}{'_tcp' if tcp else ''}.ngc"


def make(name, tcp):
    cl, box = CASES[name]()
    options = PostOptions(tcp=tcp, part_origin=ORIGINS.get(name), tool_length=TOOL_LENGTH)
    return post_process(machine_file(), cl, options, box, INFO), cl


def compare(path: Path, text: str):
    if os.environ.get("SCULPTCAM_UPDATE_GOLDEN"):
        path.write_text(text)
        pytest.fail(f"regenerated {path.name}; unset SCULPTCAM_UPDATE_GOLDEN and re-run")
    assert text == path.read_text(), f"{path.name} differs from the golden file"


@pytest.mark.parametrize("name, tcp", PROGRAMS)
def test_golden_program(name, tcp):
    result, _ = make(name, tcp)
    compare(GOLDEN / golden_name(name, tcp), result.program)


def test_golden_apt():
    result, _ = make("two_passes", False)
    compare(GOLDEN / "two_passes.apt", result.apt)


def test_deterministic_bytes_and_house_format():
    a, _ = make("two_passes", False)
    b, _ = make("two_passes", False)
    assert a.program.encode() == b.program.encode()
    lines = a.program.splitlines()
    assert lines[0] == lines[-1] == "%" and lines[-2] == "M2"
    assert all(line == line.rstrip() for line in lines)
    words = " ".join(line for line in lines if not line.startswith("("))
    assert "-0 " not in words + " " and "e-" not in words and "E" not in words.replace("G", "")
    assert "G21 G17 G40 G49 G80 G90 G94 G64 P0.01" in lines
    assert lines.index("M429") < lines.index("T1 M6") < lines.index("G43 H1")
    assert "(PART_ORIGIN X0 Y0 Z-4)" in lines
    g1 = [line for line in lines if line.startswith("G1 ")]
    assert g1 and all(" F" in line for line in g1)  # G93: F on every G1


def _cut_moves(name, tcp=False):
    result, cl = make(name, tcp)
    moves = read_program(result.program, M)
    return moves, result


def test_pole_crossing_flips_a_and_holds_c():
    moves, _ = _cut_moves("pole_crossing")
    cut = moves.kind == 1
    a, c = np.degrees(moves.words[cut, 3]), np.degrees(moves.words[cut, 4])
    assert a.min() == pytest.approx(-20) and a.max() == pytest.approx(20)
    assert np.all(np.diff(a) >= 0)  # through zero, no swing
    assert np.allclose(c, 90.0)


def test_c_wrap_is_cumulative_without_jumps():
    moves, result = _cut_moves("c_wrap")
    c = np.degrees(moves.words[moves.kind == 1, 4])
    assert c.min() == pytest.approx(-540.0)
    assert np.abs(np.diff(c)).max() <= 15.0 + 1e-9
    assert result.summary["c_range"] == [-540.0, 0.0]
    assert result.program.splitlines()[-5:-2] == ["M9", "G0 A0 C0", "G94"]


def test_other_branch_program_uses_positive_a():
    moves, result = _cut_moves("other_branch")
    assert np.allclose(np.degrees(moves.words[moves.kind == 1, 3]), 45.0)
    assert result.summary["a_range"] == [0.0, 45.0]


def test_split_pass_links_between_branches():
    _, result = _cut_moves("must_split")
    lines = result.program.splitlines()
    at = lines.index("(pass 0 split at CL point 12: other A branch)")
    link = lines[at + 1 : at + 5]
    assert [line.split()[0] for line in link] == ["G0"] * 4
    assert link[0].startswith("G0 Z") and link[1].startswith("G0 A-50 C-90")
    assert result.summary["segments"] == 2 and result.summary["links"] == 1


def test_beyond_the_limits_is_unsafe_and_named():
    cl, box = beyond_limits()
    with pytest.raises(UnsafeError, match=r"^pass 1, point 1: A = -105\.000° beyond the A limit"):
        post_process(M, cl, PostOptions(), box, INFO)


def test_tcp_program_is_in_the_part_frame():
    moves, result = _cut_moves("two_passes", tcp=True)
    cl, _ = CASES["two_passes"]()
    cut = (moves.kind == 1) & moves.tcp
    # every CL point is a TCP block target as written, in the part frame
    d = np.linalg.norm(cl.tips[:, None] - moves.words[cut][None, :, :3], axis=2).min(axis=1)
    assert d.max() < 1e-4
    text = result.program
    assert "M428" in text and "G93" not in text
    assert "G10 L2 P1 X0 Y0 Z-4 A0 C0" in text


def _apt_moves(text):
    """(rapid flags (k,), poses (k, 6)) of an APT file's GOTOs."""
    rapid, poses, pending = [], [], False
    for line in text.splitlines():
        if line == "RAPID":
            pending = True
        elif line.startswith("GOTO/"):
            poses.append([float(x) for x in line[5:].split(",")])
            rapid.append(pending)
            pending = False
    return np.array(rapid), np.array(poses)


@pytest.mark.parametrize("name", ["two_passes", "must_split", "c_wrap"])
@pytest.mark.parametrize("tcp", [False, True], ids=["identity", "tcp"])
def test_apt_links_are_the_programs_links(name, tcp):
    # a verifier reading the APT must see the program's air moves (retract, clearance
    # height, reorientation, approach), not rapids straight from pass to pass
    result, cl = make(name, tcp)
    rapid, poses = _apt_moves(result.apt)
    moves = read_program(result.program, M)
    known = (moves.kind == 0) & commanded_axes(result.program).all(axis=1)
    want = np.c_[moves.tips[known], moves.axes[known]]
    got = poses[rapid]
    j = 0  # every program rapid is an APT rapid, in order
    for w in want:
        while j < len(got) and np.abs(got[j] - w).max() > 2e-4:
            j += 1
        assert j < len(got), f"program rapid to {np.round(w, 3)} missing from the APT"
    # reorientations are written every ≤ 5° of A or C, and the feed GOTOs are the CL path
    both = rapid[1:] & rapid[:-1]
    cos = np.einsum("ij,ij->i", poses[1:, 3:], poses[:-1, 3:])[both]
    assert np.degrees(np.arccos(np.clip(cos, -1, 1))).max() <= 5.0 * math.sqrt(2) + 1e-6
    feed = poses[~rapid]
    d = np.linalg.norm(cl.tips[:, None, :] - feed[None, :, :3], axis=2).min(axis=1)
    assert d.max() < 1e-4
