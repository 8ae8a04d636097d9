"""The planner time model (`machine.timing`) held to closed forms, and the machine file's
accelerations to LinuxCNC's sample configuration."""

import configparser
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from sculptcam.errors import InputError
from sculptcam.machine.spec import load_machine
from sculptcam.machine.timing import (
    PARABOLIC,
    STOP,
    TANGENT,
    Limits,
    controller_limits,
    program_time,
)

ROOT = Path(__file__).resolve().parents[1]
MACHINE = ROOT / "configs" / "machines" / "xyzac-trt.yaml"
SAMPLE_INI = Path(
    "/usr/share/doc/linuxcnc/examples/sample-configs/sim/axis/vismach/5axis/"
    "table-rotary-tilting/xyzac-trt.ini"
)
#: the sample's limits: 20 mm/s, 30 deg/s, 300 mm/s² and deg/s² on every axis
LIM = Limits(np.array([20.0, 20, 20, 30, 30]), np.full(5, 300.0))
A = 300.0


def run(points, rapid=False, inverse_time=False, feed=600.0, limits=LIM, tolerance=0.0):
    """Blocks through ``points`` (k, 5): k - 1 moves."""
    p = np.asarray(points, dtype=float)
    return program_time(p[:-1], p[1:], rapid, inverse_time, feed, limits, tolerance)


def trapezoid(length, v, a):
    """Rest to rest along a straight line: cruising, or a triangle."""
    if length >= v * v / a:
        return length / v + v / a
    return 2.0 * math.sqrt(length / a)


def test_a_straight_move_that_reaches_its_feed():
    # X 100 mm at F600 (10 mm/s): t = L / v + v / a
    t = run([[0, 0, 0, 0, 0], [100, 0, 0, 0, 0]], feed=600.0)
    assert t.total == pytest.approx(100 / 10 + 10 / A, rel=1e-12)
    assert t.nominal[0] == pytest.approx(10.0)
    assert t.peak_velocity[0] == pytest.approx(10.0)


def test_a_straight_move_too_short_for_its_feed():
    # 0.1 mm at 10 mm/s needs 1/3 mm to reach speed: t = 2 √(L / a)
    t = run([[0, 0, 0, 0, 0], [0, 0.1, 0, 0, 0]], feed=600.0)
    assert t.total == pytest.approx(2 * math.sqrt(0.1 / A), rel=1e-12)
    assert t.peak_velocity[0] == pytest.approx(math.sqrt(A * 0.1))


def test_a_feed_above_the_axis_limit_runs_at_the_limit():
    t = run([[0, 0, 0, 0, 0], [0, 0, -50, 0, 0]], feed=6000.0)
    assert t.total == pytest.approx(50 / 20 + 20 / A)


def test_a_diagonal_move_projects_the_axis_limits():
    # X and Y 30 mm each: 30 / 20 s at the axis limit, path speed 20 √2, accel 300 √2
    t = run([[0, 0, 0, 0, 0], [30, 30, 0, 0, 0]], rapid=True)
    r2 = math.sqrt(2)
    assert t.total == pytest.approx(trapezoid(30 * r2, 20 * r2, A * r2))
    # the linear velocity limit caps the path speed
    slow = Limits(LIM.velocity, LIM.acceleration, linear_velocity=25.0)
    t = run([[0, 0, 0, 0, 0], [30, 30, 0, 0, 0]], rapid=True, limits=slow)
    assert t.total == pytest.approx(trapezoid(30 * math.sqrt(2), 25.0, A * math.sqrt(2)))


def test_a_rotary_only_block():
    # C 90° at 30°/s, 300°/s²: 90 / 30 + 30 / 300
    t = run([[0, 0, 0, 0, 0], [0, 0, 0, 0, 90]], rapid=True)
    assert t.total == pytest.approx(3.0 + 0.1)
    # G94 on a rotary-only block: F is deg/min
    t = run([[0, 0, 0, 0, 0], [0, 0, 0, 45, 0]], feed=600.0)
    assert t.total == pytest.approx(45 / 10 + 10 / A)


def test_the_rotary_axis_limits_a_combined_move():
    # X 10 mm with C 90°: C needs 3 s at 30°/s, so the path runs at 10/3 mm/s with
    # 10 / (90 / 300) mm/s²: C's own trapezoid, 3 + 30 / 300 s
    t = run([[0, 0, 0, 0, 0], [10, 0, 0, 0, 90]], rapid=True)
    assert t.total == pytest.approx(3.0 + 30.0 / A)
    # and the same time at any feed that asks for more
    t = run([[0, 0, 0, 0, 0], [10, 0, 0, 0, 90]], inverse_time=True, feed=60.0)
    assert t.total == pytest.approx(3.0 + 30.0 / A)


def test_inverse_time_blocks_run_one_over_f_minutes():
    # G93 F30: 2 s for 10 mm (5 mm/s); no accelerations: exactly 1/F min
    none = Limits(LIM.velocity, np.full(5, np.inf))
    t = run([[0, 0, 0, 0, 0], [10, 0, 0, 0, 0]], inverse_time=True, feed=30.0, limits=none)
    assert t.total == pytest.approx(2.0)
    t = run([[0, 0, 0, 0, 0], [10, 0, 0, 0, 0]], inverse_time=True, feed=30.0)
    assert t.total == pytest.approx(2.0 + 5.0 / A)
    # a rotary-only G93 block: the A/C length sets the rate
    t = run([[0, 0, 0, 0, 0], [0, 0, 0, 3, 4]], inverse_time=True, feed=30.0, limits=none)
    assert t.total == pytest.approx(2.0)
    # the interpreter's floor: length × F below 0.1 units/min runs at 0.1 units/min
    t = run([[0, 0, 0, 0, 0], [0.001, 0, 0, 0, 0]], inverse_time=True, feed=1.0, limits=none)
    assert t.total == pytest.approx(0.001 / (0.1 / 60))


def test_a_corner_at_exact_stop_is_two_moves():
    pts = [[0, 0, 0, 0, 0], [50, 0, 0, 0, 0], [50, 5, 0, 0, 0]]
    t = run(pts, feed=600.0, tolerance=None)
    assert list(t.junction) == [STOP, STOP]
    assert t.total == pytest.approx(trapezoid(50, 10, A) + trapezoid(5, 10, A))
    assert t.seconds[0] == pytest.approx(trapezoid(50, 10, A))


def test_a_blended_corner_passes_at_the_blend_arc_speed():
    # a 90° corner of XYZ-only moves under G64 P0.01: the blend arc through the corner
    # (half angle 45°, within the tolerance) is faster than a kink or a parabolic blend
    tol = 0.01
    pts = [[0, 0, 0, 0, 0], [50, 0, 0, 0, 0], [50, 5, 0, 0, 0]]
    t = run(pts, feed=600.0, tolerance=tol)
    assert list(t.junction) == [TANGENT, STOP]
    theta = math.pi / 4
    radius = math.tan(theta) * math.cos(theta) * tol / (1 - math.sin(theta))
    v = math.sqrt(A * math.sqrt(0.75) * radius)

    def ramp(length, v0, v1, vmax=10.0):  # trapezoid from v0 to v1
        d = (2 * vmax**2 - v0**2 - v1**2) / (2 * A)
        return (2 * vmax - v0 - v1) / A + (length - d) / vmax

    assert t.total == pytest.approx(ramp(50, 0, v) + ramp(5, v, 0), rel=1e-12)
    assert t.total < run(pts, feed=600.0, tolerance=None).total


def test_collinear_moves_are_one_move():
    # tangent junctions keep the speed: two halves take as long as the whole
    pts = [[0, 0, 0, 0, 0], [40, 0, 0, 0, 0], [100, 0, 0, 0, 0]]
    t = run(pts, feed=600.0, tolerance=0.001)
    assert t.junction[0] == TANGENT
    assert t.total == pytest.approx(trapezoid(100, 10, A))


def test_the_look_ahead_limits_the_speed_of_many_short_segments():
    # 200 collinear 0.05 mm segments at 50 mm/s²: the planner sees 50 segments ahead,
    # so it may only go as fast as it can stop within 2.5 mm: √(2 a 2.5) < 20 mm/s
    lim = Limits(np.full(5, 20.0), np.full(5, 50.0))
    x = np.arange(201) * 0.05
    pts = np.zeros((201, 5))
    pts[:, 0] = x
    t = run(pts, rapid=True, limits=lim, tolerance=0.001)
    v = math.sqrt(2 * 50.0 * 50 * 0.05)
    assert t.end_velocity[100] == pytest.approx(v, rel=1e-9)
    assert t.end_velocity[-1] == 0.0
    assert t.total > x[-1] / v


def test_parabolic_blends_overlap_segments_that_turn_the_rotaries():
    # two equal moves of L = 0.5 mm that turn C by 0.5°: path acceleration a = 300 mm/s².
    # The first ends parabolic, at a' = a / 2: a triangle of 2 √(L / a'). The second
    # ends in a stop and keeps a: 2 √(L / a). The second starts once the first slows
    # below the blend velocity a' t_b, t_b = min(L / √(a' L), L / √(a L)) = √(L / a),
    # so the first's time is 2 √(L / a') − √(L / a)
    pts = [[0, 0, 0, 0, 0], [0.5, 0, 0, 0, 0.5], [1.0, 0, 0, 0, 1.0]]
    t = run(pts, rapid=True, tolerance=0.0)
    assert list(t.junction) == [PARABOLIC, STOP]
    L, half = 0.5, A / 2
    first = 2 * math.sqrt(L / half) - math.sqrt(L / A)
    assert t.seconds[0] == pytest.approx(first)
    assert t.total == pytest.approx(first + 2 * math.sqrt(L / A))


def test_the_blend_tolerance_slows_a_turning_parabolic_blend():
    # a 10° turn between two 2 mm moves that turn C by 1°, under G64 P0.002: X sets the
    # first one's acceleration (a = 300 mm/s², a' = 150 at its parabolic end); the blend
    # starts at 2 √(a' T / cos θ), θ half the supplement of the turn (3.7 mm/s, below the
    # 14.8 mm/s the segments' lengths allow)
    turn = math.radians(10)
    pts = [[0, 0, 0, 0, 0], [2, 0, 0, 0, 1], [2 + 2 * math.cos(turn), 2 * math.sin(turn), 0, 0, 2]]
    tol = 0.002
    t = run(pts, rapid=True, tolerance=tol)
    half = A / 2
    v_blend = 2 * math.sqrt(half * tol / math.cos((math.pi - turn) / 2))
    first = 2 * math.sqrt(2 / half)
    assert v_blend == pytest.approx(3.7, abs=0.05)
    assert t.seconds[0] == pytest.approx(first - v_blend / half)
    assert t.total > run(pts, rapid=True, tolerance=0.0).total


def test_a_wait_stops_the_blend_and_pauses():
    # a kinematics switch between two moves that turn C: no overlap, the first keeps
    # the half acceleration of its parabolic end, then the machine stands
    pts = [[0, 0, 0, 0, 0], [0.5, 0, 0, 0, 0.5], [1.0, 0, 0, 0, 1.0]]
    p = np.asarray(pts, float)
    t = program_time(p[:-1], p[1:], True, False, 0.0, LIM, 0.0, stop_after=[True, False])
    L, half = 0.5, A / 2
    assert t.seconds[0] == pytest.approx(2 * math.sqrt(L / half) + LIM.sync_pause)
    assert t.total == pytest.approx(t.seconds[0] + 2 * math.sqrt(L / A))


def test_the_post_and_the_verification_report_the_same_controller_time():
    import sys

    sys.path.insert(0, str(Path(__file__).parent))
    from rs274.helpers import CASES, INFO, machine

    from sculptcam.postproc.options import PostOptions
    from sculptcam.postproc.process import post_process
    from sculptcam.verify import check
    from sculptcam.verify.reader import read_program

    m = machine()
    cl, box = CASES["two_passes"]()
    res = post_process(m, cl, PostOptions(), box, INFO)
    moves = read_program(res.program, m)
    assert check.program_blend_tolerance(res.program) == pytest.approx(0.01)
    # the G61 lines the post writes at corners and approaches: exact stops in both
    exact = check.exact_stop_lines(res.program)
    assert exact.sum() > 0
    ctrl = check.controller_times(m, moves, check.program_blend_tolerance(res.program), exact)
    # the post's estimate starts once its safe start has named every axis (3 moves)
    s = res.summary
    assert ctrl[3:].sum() == pytest.approx(s["time_min"], abs=2e-4)
    assert s["time_min"] == pytest.approx(
        s["cut_time_min"] + s["link_time_min"] + s["rapid_time_min"], abs=2e-4
    )
    # the accelerations cost time: above the programmed time at the velocity limits
    assert s["time_min"] > s["nominal_time_min"]


def test_rapid_to_feed_stops():
    p = np.array([[0, 0, 0, 0, 0], [0, 0, 10, 0, 0], [0, 0, 0, 0, 0]], float)
    t = program_time(p[:-1], p[1:], [True, False], False, [np.nan, 600.0], LIM, 0.002)
    assert t.junction[0] == STOP
    assert t.total == pytest.approx(trapezoid(10, 20, A) + trapezoid(10, 10, A))


def test_blocks_that_do_not_move_take_no_time():
    pts = [[0, 0, 0, 0, 0], [0, 0, 0, 0, 0], [1e-9, 0, 0, 0, np.nan], [10, 0, 0, 0, 0]]
    t = run(pts, feed=600.0)
    assert t.seconds[:2].tolist() == [0.0, 0.0]
    assert t.total == pytest.approx(trapezoid(10, 10, A))


def test_without_accelerations_the_time_is_the_nominal_one(tmp_path):
    data = yaml.safe_load(MACHINE.read_text())
    for axis in data["axes"].values():
        axis.pop("acceleration")
    path = tmp_path / "m.yaml"
    path.write_text(yaml.safe_dump(data))
    m = load_machine(path)
    assert all(a.acceleration is None for a in m.axes)
    lim = controller_limits(m)
    pts = [[0, 0, 0, 0, 0], [10, 0, 0, 0, 30], [10, 5, 0, 0, 30], [10, 5, 5, 0, 30]]
    t = run(pts, inverse_time=True, feed=100.0, limits=lim, tolerance=0.002)
    assert t.total == pytest.approx(t.nominal.sum())
    assert t.nominal[0] == pytest.approx(1.0)  # C: 30° at 30°/s
    assert t.nominal[1] == pytest.approx(0.6)  # 1/F min
    assert t.nominal[2] == pytest.approx(0.6)  # an XYZ-only corner costs nothing


@pytest.mark.parametrize("value", [0, -300, "fast", True])
def test_a_bad_acceleration_is_refused(tmp_path, value):
    data = yaml.safe_load(MACHINE.read_text())
    data["axes"]["C"]["acceleration"] = value
    path = tmp_path / "m.yaml"
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(InputError, match=r"m\.yaml: axes\.C\.acceleration"):
        load_machine(path)


def test_the_machine_file_accelerations_are_the_sample_ini_ones():
    assert SAMPLE_INI.is_file(), "install linuxcnc-uspace (see .ci/run)"
    ini = configparser.ConfigParser(strict=False, interpolation=None)
    # the sample indents its keys: read every line stripped
    ini.read_string("\n".join(line.strip() for line in SAMPLE_INI.read_text().splitlines()))
    m = load_machine(MACHINE)
    for j, ax in enumerate(m.axes):
        assert float(ini[f"AXIS_{ax.name}"]["MAX_ACCELERATION"]) == ax.acceleration
        assert float(ini[f"JOINT_{j}"]["MAX_ACCELERATION"]) == ax.acceleration
    lim = controller_limits(m)
    assert lim.velocity.tolist() == [20, 20, 20, 30, 30]
    assert lim.acceleration.tolist() == [300] * 5
