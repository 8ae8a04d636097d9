"""Programs that must never verify SAFE, through the CLI: limits, units, offsets, the end.

A 6 × 4 mm plane cut by a ball end of radius 3 (the job of test_verify_stage) is
verified with hand-written programs, each one probe: a move beyond the X limit
written plainly, as an expression, through a parameter, in incremental mode or
in inches; numbers LinuxCNC rejects; a program cut before its end; a remaining
height above h. Each exits 3 (unsafe) or 2 (refused) with one line on stderr
naming the program line, never 0.
"""

from __future__ import annotations

import math
import shutil
import tracemalloc
from pathlib import Path

import numpy as np
import pytest
from helpers import plane_yaml

from sculptcam.cli import main
from sculptcam.job import load_job
from sculptcam.machine.kinematics import within_limits
from sculptcam.machine.spec import load_machine
from sculptcam.pipeline.verify import verify_program, verify_settings
from sculptcam.verify import check
from sculptcam.verify.reader import read_program

MACHINE = Path(__file__).resolve().parents[1] / "configs" / "machines" / "xyzac-trt.yaml"
R = 3.0  # ball-end radius
SIZE_X, SIZE_Y = 6.0, 4.0
#: the program's setup: the plane centred on the C axis (G54 = W, program = part frame)
HEAD = """%
(PART_ORIGIN X-3 Y-2 Z0)
G21 G17 G40 G49 G80 G90 G94
M429
G10 L2 P1 X-3 Y-2 Z0 A0 C0
G54
T1 M6
G43 H1
S12000 M3
M8
G0 Z20
"""
HEAD_LINES = HEAD.count("\n")
TAIL = "G0 Z20\nM5\nM9\nM2\n%\n"


def raster(step):
    """Ball-end passes along X every ``step`` over the plane, tip on the surface."""
    ys = np.arange(0.0, SIZE_Y + 1e-9, step)
    if ys[-1] < SIZE_Y - 1e-9:
        ys = np.append(ys, SIZE_Y)
    return "".join(f"G0 X0 Y{y:.4f}\nG1 Z0 F500\nG1 X{SIZE_X:g}\nG0 Z5\n" for y in ys)


@pytest.fixture
def job(tmp_path):
    (tmp_path / "plane.yaml").write_text(plane_yaml(SIZE_X, SIZE_Y))
    (tmp_path / "job.yaml").write_text(
        "name: plane\nsurface: {file: plane.yaml}\n"
        f"cutter: {{radius: {R}, corner_radius: {R}, length: 30, "
        "holder: [{radius: 8, length: 20}]}\n"
        "tolerances: {profile: 0.1, scallop: 0.05}\n"
        "post: {feed: 1500, clearance: 15}\noutput: out\n"
    )
    return load_job(tmp_path / "job.yaml")


def run_cli(job, text, capsys, name="probe.ngc"):
    """Exit code and the stderr lines of ``sculptcam verify`` on ``text``."""
    path = job.path.parent / name
    path.write_text(text)
    out = job.path.parent / "rep"
    code = main(["verify", str(job.path), "--program", str(path), "-q", "-o", str(out)])
    err = [s for s in capsys.readouterr().err.splitlines() if s.strip()]
    return code, err


#: probe → (lines after HEAD, exit code, the line it names (1-based in the lines), words)
PROBES = {
    "X beyond its limit, A and C never set": ("G1 X500 F100\n", 3, 1, "X = 497.000 mm"),
    "an expression": ("G1 X[300] F100\n", 3, 1, "X = 297.000 mm"),
    "a parameter": ("#1=300\nG1 X#1 F100\n", 3, 2, "X = 297.000 mm"),
    # G10 L2 P1 X-3 on the active G54 made the program X of the machine's 0 +3: 3 + 300
    "incremental moves": ("G91\nG1 X150 F100\nG1 X150\nG90\n", 3, 3, "X = 300.000 mm"),
    "inches": ("G20\nG1 Y60 F10\nG21\n", 3, 2, "Y = 1522.000 mm"),
    "a huge fixed-point number": ("G0 X1000000000\n", 3, 1, "X = 999999997.000 mm"),
    "exponent notation": ("G0 X1e9\n", 2, 1, "exponent notation"),
    "a nan word": ("G1 X nan F100\n", 2, 1, "'NAN' is not a number"),
    "an infinite expression": ("G0 X[10**400]\n", 2, 1, "infinite"),
    "an arc": ("G0 X0 Y0\nG2 X6 Y0 I3 J0 F100\n", 2, 2, "G2 is not supported"),
}


@pytest.mark.parametrize("name", list(PROBES))
def test_a_probe_is_never_safe_and_names_its_line(name, job, capsys):
    lines, code, at, words = PROBES[name]
    exit_code, err = run_cli(job, HEAD + lines + raster(1.0) + TAIL, capsys)
    assert exit_code == code
    assert len(err) == 1 and f"line {HEAD_LINES + at}: " in err[0] and words in err[0]
    if code == 3:
        assert "limit" in err[0] and "simulation and collision check skipped" in err[0]


def test_the_raster_itself_is_safe(job, capsys):
    """The probes' carrier: every probe above fails because of its own lines only."""
    assert run_cli(job, HEAD + raster(1.0) + TAIL, capsys) == (0, [])


def test_a_program_cut_before_its_end_is_unsafe(job, capsys):
    """Our own kind of program cut in half: no M2, the spindle and coolant still on."""
    full = (HEAD + raster(1.0) + TAIL).splitlines()
    half = full[: len(full) // 2]
    code, err = run_cli(job, "\n".join(half) + "\n", capsys, name="half.ngc")
    assert code == 3 and len(err) == 1
    assert (
        f"program ends without M2/M30 at line {len(half)} (spindle still on: M3, coolant "
        "still on: M8)"
    ) in err[0]
    # an unsafe program's report is named so that make does not take it for the target
    report = (job.path.parent / "rep" / "half.UNSAFE.report.json").read_text()
    assert '"code": null' in report and '"spindle": "M3"' in report


def test_a_remaining_height_above_h_is_unsafe_where_it_is(job, capsys):
    """Passes 1.2 mm apart leave cusps of R − √(R² − 0.6²) = 0.0606 mm > h = 0.05 mm."""
    text = HEAD + raster(1.2) + TAIL
    cusp = R - math.sqrt(R * R - 0.6**2)
    # blades every 0.05 mm put a row on every cusp line y = 0.6 + 1.2 k, and sub-steps of
    # exactly 0.05 mm (simulate.substep_length's chord rule with ρ = R − h) a pose over
    # every blade: the discrete maximum is the closed form's
    rho = R - 0.05
    eps = (rho - math.sqrt(rho * rho - 0.05**2 / 4.0)) * (1.0 + 1e-9)
    settings = verify_settings(job, spacing=0.05, substep_eps=eps)
    v = verify_program(job, text, settings=settings)
    r = v.report
    assert r["max_scallop_mm"] == pytest.approx(cusp, abs=1e-6) and not v.safe
    assert v.problems == [
        f"remaining height {r['max_scallop_mm']:.4f} mm > h = 0.05 mm (max scallop must be ≤ h) "
        f"at {r['max_scallop_at']['point']} (uv {r['max_scallop_at']['uv']})"
    ]
    y = r["max_scallop_at"]["point"][1]
    assert min(abs(y - (0.6 + 1.2 * k)) for k in range(3)) < 1e-6
    code, err = run_cli(job, text, capsys)
    assert code == 3 and len(err) == 1 and "remaining height" in err[0] and "> h = 0.05" in err[0]


def test_a_huge_coordinate_costs_no_memory(job):
    """G0 X1000000000 is judged on its block ends: no sub-steps (28 GiB before)."""
    text = HEAD + "G0 X1000000000\n" + raster(1.0) + TAIL
    settings = verify_settings(job, max_blades=5_000)
    tracemalloc.start()
    try:
        v = verify_program(job, text, settings=settings)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < 64 * 2**20
    assert not v.safe and v.report["simulated"] is False
    assert v.report["axis_limit_examples"][0]["line"] == HEAD_LINES + 1
    assert v.report["max_scallop_mm"] is None and v.report["collisions"] is None
    assert v.poses.count == v.moves.kind.size  # the block ends only


def test_the_z_limit_applies_to_the_gauge_line(job):
    """A block at Z 150 is inside the machine's Z ≤ 185 for the tip, outside for the gauge
    line of the job's 50 mm tool (a 30 mm cutter in a 20 mm holder): 200 mm."""
    text = HEAD + raster(1.0) + "G0 Z150\n" + TAIL
    line = HEAD_LINES + raster(1.0).count("\n") + 1
    machine = load_machine(job.machine)
    assert machine.limits_at == "gauge_line" and machine.axis("Z").max == 185.0
    assert job.tool_length == 50.0
    moves = read_program(text, machine)
    assert check.block_limit_violations(machine, moves) == []
    found = check.block_limit_violations(machine, moves, tool_length=50.0)
    assert [e["line"] for e in found] == [line]
    assert found[0]["what"].startswith("Z = 200.000 mm (spindle gauge line")
    settings = verify_settings(job, max_blades=5_000)  # the job's tool length
    assert settings.tool_length == 50.0
    v = verify_program(job, text, settings=settings)
    assert not v.safe and v.report["simulated"] is False
    assert v.problems[0].startswith(f"1 axis-limit violation(s): first at line {line}: Z = 200")
    # the same block on a machine whose limits hold for the tip: inside
    tip_settings = verify_settings(job, max_blades=5_000, tool_length=0.0)
    assert verify_program(job, text, settings=tip_settings).report["axis_limit_violations"] == 0


def test_a_tcp_move_is_checked_inside_with_bounded_samples():
    """A full C turn in TCP mode with the tip 175 mm from the C axis: both ends are inside
    (X 150, Y 90), the joints in between sweep a circle of radius 175 beyond Y ≤ 100."""
    machine = load_machine(MACHINE)
    text = "G0 X150 Y90 Z10\nM428\nG1 C360 F1000\nM429\nM2\n"
    moves = read_program(text, machine, origin=(0.0, 0.0, 0.0))
    assert within_limits(machine, moves.joints).all()
    found = check.block_limit_violations(machine, moves)
    assert [(e["line"], e["interior"]) for e in found] == [(3, True)]
    assert found[0]["what"].startswith("Y = ") and "inside the TCP move" in found[0]["what"]
    # the same program in joint mode: a straight joint move, inside iff its ends are
    joint = read_program(text.replace("M428\n", ""), machine, origin=(0.0, 0.0, 0.0))
    assert check.block_limit_violations(machine, joint) == []


needs_rs274 = pytest.mark.skipif(
    shutil.which("rs274") is None, reason="LinuxCNC's rs274 is not installed (linuxcnc-uspace)"
)


@needs_rs274
@pytest.mark.parametrize(
    ("lines", "code", "words"),
    [
        ("G1 X500 F100\n", 3, "X = 497.000 mm beyond the X limit"),
        ("G20\nG1 Y60 F10\nG21\n", 3, "Y = 1522.000 mm beyond the Y limit"),
        ("G4 P1\n", 2, "DWELL cannot be verified"),
        ("G0 X0 Y0\nG2 X6 Y0 I3 J0 F100\n", 2, f"line {HEAD_LINES + 2}: G2 is not supported"),
    ],
)
def test_the_rs274_route_is_never_safe_either(lines, code, words, job, capsys):
    path = job.path.parent / "probe.ngc"
    path.write_text(HEAD + lines + raster(1.0) + TAIL)
    args = ["verify", str(job.path), "--program", str(path), "-q", "--parser", "rs274"]
    assert main([*args, "-o", str(job.path.parent / "rep")]) == code
    err = [s for s in capsys.readouterr().err.splitlines() if s.strip()]
    assert len(err) == 1 and words in err[0]
