"""The real controller as the oracle: small posted programs run on LinuxCNC.

A headless LinuxCNC 2.9 simulation of the shipped machine (limits, pivots,
switchable xyzac-trt kinematics, the tool table holding the job's tool length;
`benchmarks/linuxcnc`) runs the golden two-pass case posted in both modes: it
must finish with no error, the tip following the CL path. A block that is
inside the Z travel for the tip but not for the spindle's gauge line is refused
by the controller, as by `verify`. Marked slow: each run starts LinuxCNC and
runs in real time (about 20 s).
"""

import shutil
import sys
from pathlib import Path

import pytest

from sculptcam.postproc.options import PostOptions, blend_tolerance
from sculptcam.postproc.process import post_process

HERE = Path(__file__).parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent / "benchmarks" / "linuxcnc"))
import lcnc  # noqa: E402
from rs274.helpers import CASES, INFO, MACHINE_FILE, TOOL_LENGTH, machine_file  # noqa: E402

pytestmark = pytest.mark.slow


@pytest.fixture(autouse=True)
def _controller():
    # the controller is an oracle of the suite, as rs274 is: missing, it is a failed
    # install step (.ci/run installs linuxcnc-uspace), not a reason to skip
    assert shutil.which("linuxcnc"), "install linuxcnc-uspace (see .ci/run)"


def _run(tmp_path, text: str, name: str):
    program = tmp_path / name
    program.write_text(text)
    m = lcnc.load_machine(MACHINE_FILE)
    cfg = lcnc.write_config(tmp_path / f"cfg_{program.stem}", m, tool_length=TOOL_LENGTH)
    rr = lcnc.run_linuxcnc(cfg, program, timeout=240, log=lambda *_: None)
    return lcnc.analyse(rr.records, lcnc.parse_program(program, m), m)


@pytest.mark.parametrize("tcp", [False, True], ids=["joint", "tcp"])
def test_a_posted_program_runs_on_the_controller_with_the_real_tool_length(tmp_path, tcp):
    cl, box = CASES["two_passes"]()
    options = PostOptions(tcp=tcp, tool_length=TOOL_LENGTH)
    text = post_process(machine_file(), cl, options, box, INFO).program
    res = _run(tmp_path, text, f"two_passes_{'tcp' if tcp else 'joint'}.ngc")
    assert res["errors"] == [] and res["completed"], res.get("errors")
    # the tolerance budget the post plans with: the joint interpolation's bow off the
    # straight blocks (linearize_tol), the blending (G64 P) and the output rounding
    budget = options.linearize_tol + blend_tolerance(machine_file(), options) + 3e-4
    assert res["tracking"]["tip_distance_mm"]["max"] < budget
    if tcp:  # the controller's axis follows the CL axis (the post subdivides)
        assert res["tracking"]["axis_angle_deg"]["max"] < 0.05


def test_the_controller_refuses_a_block_only_the_gauge_line_leaves(tmp_path):
    """Z 150 for the tip is inside the machine file's Z ≤ 185; the gauge line of the
    65 mm tool is at 215: LinuxCNC refuses the block, naming its line, as verify does."""
    text = (
        "%\nG21 G17 G40 G49 G80 G90 G94\nM429\nG10 L2 P1 X0 Y0 Z0 A0 C0\nG54\nT1 M6\nG43 H1\n"
        "G0 X0 Y0 Z20\nG0 Z150\nM2\n%\n"
    )
    res = _run(tmp_path, text, "gauge.ngc")
    assert not res["completed"]
    assert any(e["line"] == 9 and "limit" in e["text"] for e in res["errors"]), res["errors"]


def test_the_tracking_finds_the_nearest_segment_beside_a_cluster_of_tiny_ones():
    """`lcnc.nearest_segments` against the brute-force minimum over every segment: a
    polyline whose points crowd together (0.0001 mm apart, as where a CL path turns on
    the spot) beside long segments, and points around them (seeded)."""
    import numpy as np

    rng = np.random.default_rng(7)
    corner = np.array([5.0, 0.0, 0.0])
    crowd = corner + np.cumsum(np.full((300, 3), 1e-4 / np.sqrt(3.0)), axis=0)
    poly = np.r_[[[0.0, 0.0, 0.0]], [corner], crowd, [[5.2, 4.0, 0.3]], [[9.0, 4.5, 0.0]]]
    P0, P1 = poly[:-1], poly[1:]
    pts = np.r_[
        corner + rng.normal(scale=0.01, size=(300, 3)),
        rng.uniform([0.0, -0.5, -0.5], [9.0, 5.0, 0.5], size=(300, 3)),
    ]
    _, _, dist = lcnc.nearest_segments(pts, P0, P1, 0.1)
    d = P1 - P0
    t = np.clip(np.einsum("pij,ij->pi", pts[:, None] - P0, d) / np.einsum("ij,ij->i", d, d), 0, 1)
    brute = np.linalg.norm(pts[:, None] - (P0 + t[..., None] * d), axis=2).min(axis=1)
    assert np.allclose(dist, brute, rtol=0.0, atol=1e-12)
