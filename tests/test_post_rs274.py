"""Every generated program through LinuxCNC's own interpreter (`rs274 -g`) and back.

rs274 must be installed (CI installs linuxcnc-uspace); a missing rs274 fails
these tests loudly instead of skipping them.
"""

import shutil
import sys
from pathlib import Path

import numpy as np
import pytest

from sculptcam.postproc.cldata import ClPath
from sculptcam.postproc.options import PostOptions
from sculptcam.postproc.process import post_process
from sculptcam.verify.reader import Rs274Error, run_rs274

sys.path.insert(0, str(Path(__file__).parent))
from rs274.helpers import CASES, INFO, check_program, machine  # noqa: E402

M = machine()
ORIGINS = {"other_branch": (0.0, 0.0, 0.0)}


def test_rs274_is_installed():
    assert shutil.which("rs274"), "rs274 missing: install linuxcnc-uspace (see .ci/run)"


@pytest.mark.parametrize("tcp", [False, True], ids=["identity", "tcp"])
@pytest.mark.parametrize("name", list(CASES))
def test_case_passes_rs274_and_reads_back(tmp_path, name, tcp):
    cl, box = CASES[name]()
    result = post_process(M, cl, PostOptions(tcp=tcp, part_origin=ORIGINS.get(name)), box, INFO)
    path = tmp_path / f"{name}.ngc"
    path.write_text(result.program)
    check_program(path, result.program, M, cl, 0.01, tcp)


def wavy_passes(seed=5, passes=6, points=60):
    """Seeded smooth passes over a wavy patch, axes tilted up to ~40° (varying azimuth)."""
    rng = np.random.default_rng(seed)
    out = []
    for k in range(passes):
        x = np.linspace(-40.0, 40.0, points)
        if k % 2:
            x = x[::-1]
        y = np.full(points, -25.0 + 10.0 * k)
        z = 8.0 + 3.0 * np.sin(x / 9.0) * np.cos(y / 13.0)
        phase = rng.uniform(0, 2 * np.pi)
        tilt = np.radians(20.0 + 20.0 * np.sin(x / 15.0 + phase))
        az = np.radians(40.0 * k) + x / 30.0
        axes = np.c_[np.sin(tilt) * np.cos(az), np.sin(tilt) * np.sin(az), np.cos(tilt)]
        out.append((np.c_[x, y, z], axes))
    return ClPath.from_passes(out), np.array([[-40.0, -25.0, 5.0], [40.0, 25.0, 11.0]])


@pytest.mark.parametrize("tcp", [False, True], ids=["identity", "tcp"])
def test_wavy_program_passes_rs274_and_reads_back(tmp_path, tcp):
    cl, box = wavy_passes()
    options = PostOptions(tcp=tcp, linearize_tol=0.005, part_origin=(5.0, -3.0, 2.0))
    result = post_process(M, cl, options, box, INFO)
    path = tmp_path / "wavy.ngc"
    path.write_text(result.program)
    numbers = check_program(path, result.program, M, cl, 0.005, tcp)
    assert numbers["tip_err"] <= 1e-3 and numbers["axis_err"] <= 0.01


def test_checker_catches_an_interpreter_error(tmp_path):
    cl, box = CASES["pole_crossing"]()
    text = post_process(M, cl, PostOptions(), box, INFO).program.replace("G0 Z", "G0 Z1e3", 1)
    path = tmp_path / "bad.ngc"
    path.write_text(text)
    with pytest.raises(Rs274Error, match="exit 1"):
        run_rs274(path, M, Path(__file__).parent / "rs274" / "xyzac-trt.ini")


def test_checker_catches_a_moved_block(tmp_path):
    cl, box = CASES["pole_crossing"]()
    text = post_process(M, cl, PostOptions(), box, INFO).program
    lines = text.splitlines()
    i = next(k for k, line in enumerate(lines) if line.startswith("G1 Y0 "))
    lines[i] = lines[i].replace("Y0 ", "Y0.01 ")
    bad = "\n".join(lines) + "\n"
    path = tmp_path / "moved.ngc"
    path.write_text(bad)
    with pytest.raises(AssertionError, match="CL point missed"):
        check_program(path, bad, M, cl, 0.01, False)


def test_library_stub_ini_works_without_the_test_ini(tmp_path):
    cl, box = CASES["two_passes"]()
    path = tmp_path / "tcp.ngc"
    path.write_text(post_process(M, cl, PostOptions(tcp=True), box, INFO).program)
    out = run_rs274(path, M)
    assert 'MESSAGE("M428")' in out and 'MESSAGE("M429")' in out


def test_rotary_blocks_near_the_c_axis_are_not_sped_up_by_the_rate_clamp(tmp_path):
    # the tip sits 0.4 µm off the C axis while C turns: joint XYZ changes are
    # sub-resolution; written as-is, rs274 would run them at 0.1 mm/min × …
    az = np.linspace(0.0, 120.0, 25)
    tips = np.tile([4e-4, 0.0, 5.0], (25, 1))
    axes = np.c_[
        np.sin(np.radians(20)) * np.cos(np.radians(az)),
        np.sin(np.radians(20)) * np.sin(np.radians(az)),
        np.full(25, np.cos(np.radians(20))),
    ]
    cl = ClPath.from_passes([(tips, axes)])
    box = np.array([[-5.0, -5.0, 0.0], [5.0, 5.0, 5.0]])
    result = post_process(M, cl, PostOptions(part_origin=(0.0, 0.0, 0.0)), box, INFO)
    path = tmp_path / "rotary.ngc"
    path.write_text(result.program)
    check_program(path, result.program, M, cl, 0.01, False)
    rotary = [line for line in result.program.splitlines() if line.startswith("G1 C")]
    assert len(rotary) >= 20  # only C (and F) words: XYZ changes snapped


@pytest.mark.parametrize("rho, step", [(2e-3, 20.0), (3e-3, 30.0), (1.5e-3, 45.0), (2e-2, 20.0)])
def test_rotary_blocks_just_beyond_the_snap_window_are_not_sped_up(tmp_path, rho, step):
    # the reviewer's case: tip 2 µm off the C axis, tilt 20°, C in steps of 20°: each
    # block's joint XYZ change (~0.7 µm) is above the old snap window but L × F < 0.1,
    # so rs274 would run it at 0.1 mm/min of XYZ and the rotaries far too fast
    az = np.arange(0.0, 181.0, step)
    n = len(az)
    tips = np.tile([rho, 0.0, 5.0], (n, 1))
    t = np.radians(20.0)
    axes = np.c_[
        np.sin(t) * np.cos(np.radians(az)),
        np.sin(t) * np.sin(np.radians(az)),
        np.full(n, np.cos(t)),
    ]
    cl = ClPath.from_passes([(tips, axes)])
    box = np.array([[-5.0, -5.0, 0.0], [5.0, 5.0, 5.0]])
    result = post_process(M, cl, PostOptions(part_origin=(0.0, 0.0, 0.0)), box, INFO)
    path = tmp_path / "rotary.ngc"
    path.write_text(result.program)
    check_program(path, result.program, M, cl, 0.01, False)  # asserts: no clamped G93 block
