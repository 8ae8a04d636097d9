"""The tool length in every limit check: machine limits at the spindle gauge line.

The shipped machine states its X Y Z limits at the gauge line (``limits_at:
gauge_line``), as LinuxCNC applies them with ``G43``: the tip's Z limits are the
file's less the tool length. The post plans with them, states the length in the
program's header and keeps planned retracts ``retract_margin`` below the top;
verify checks the gauge line (tip + tool length) as the controller does, so a
block inside for the tip and outside for the gauge line is refused, exit 3,
naming its line.
"""

import re
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import yaml

from sculptcam.errors import InputError
from sculptcam.job import load_job
from sculptcam.machine.spec import load_machine
from sculptcam.postproc.options import PostOptions
from sculptcam.postproc.process import post_process
from sculptcam.verify.reader import read_program

sys.path.insert(0, str(Path(__file__).parent))
from rs274.helpers import CASES, INFO, MACHINE_FILE, TOOL_LENGTH, machine_file  # noqa: E402


def _with_z_max(machine, z_max, margin=None):
    z = machine.axes[2]
    out = replace(machine, axes=(*machine.axes[:2], replace(z, max=z_max), *machine.axes[3:]))
    return out if margin is None else replace(out, retract_margin=margin)


def _post(machine, name="two_passes", tool_length=TOOL_LENGTH, **options):
    cl, box = CASES[name]()
    return post_process(machine, cl, PostOptions(tool_length=tool_length, **options), box, INFO)


def _tip_z(machine, result, tool_length=TOOL_LENGTH):
    moves = read_program(result.program, machine.for_tool(tool_length))
    return moves.joints[:, 2]


def test_for_tool_moves_only_the_z_limits_and_keeps_tip_machines():
    m = machine_file()
    tip = m.for_tool(40.0)
    assert tip.axis("Z").min == m.axis("Z").min - 40.0
    assert tip.axis("Z").max == m.axis("Z").max - 40.0
    assert [(a.min, a.max) for a in tip.axes if a.name != "Z"] == [
        (a.min, a.max) for a in m.axes if a.name != "Z"
    ]
    assert (m.limit_offset(40.0), tip.limit_offset(40.0)) == (40.0, 0.0)
    at_tip = replace(m, limits_at="tip")
    assert at_tip.for_tool(40.0) is at_tip and at_tip.limit_offset(40.0) == 0.0


def test_the_header_states_the_tool_length_and_where_the_limits_hold():
    text = _post(machine_file()).program
    assert "(tool length: T1 65 mm from the spindle gauge line to the tip" in text
    assert "Z -55 to 185 mm at the spindle gauge line, tip Z -120 to 120 mm with this tool" in text


def test_the_tool_length_moves_the_tips_z_range():
    """The same CL path posted for a 65 and a 100 mm tool: the programs' tip Z differ only
    where the travel's top bounds a link, and stay inside the tip's limits for each."""
    m = _with_z_max(machine_file(), 100.0)
    for length in (65.0, 50.0):
        z = _tip_z(m, _post(m, tool_length=length), length)
        assert np.nanmax(z) <= 100.0 - length - m.retract_margin + 1e-9


@pytest.mark.parametrize("z_max", [100.0, 90.0])
def test_planned_retracts_keep_the_retract_margin_below_the_top(z_max):
    """With the Z travel too short for the whole clearance, links rise to the top less
    the margin, never to the limit itself."""
    m = _with_z_max(machine_file(), z_max)
    z = _tip_z(m, _post(m))
    assert np.nanmax(z) == pytest.approx(z_max - TOOL_LENGTH - m.retract_margin, abs=1e-9)


def test_a_retract_exactly_at_an_off_grid_limit_is_rounded_inside():
    """Margin 0 and a Z limit between two output steps (35.00006 for the tip): the retract
    planned exactly at the limit is written one step inside (Z35), not rounded over it
    (Z35.0001), and every written block is inside for the gauge line."""
    m = _with_z_max(machine_file(), 100.00006, margin=0.0)
    result = _post(m)
    assert re.search(r"^G0 .*Z35(\s|$)", result.program, re.M)
    assert "Z35.0001" not in result.program
    assert np.nanmax(_tip_z(m, result)) == 35.0
    moves = read_program(result.program, m)  # the file's limits, at the gauge line
    assert np.nanmax(moves.joints[:, 2]) + TOOL_LENGTH <= m.axis("Z").max


def test_the_same_path_is_refused_where_only_the_gauge_line_leaves_the_travel():
    """Inside for the tip with no tool length; the 65 mm tool puts the gauge line beyond
    the top: the post refuses it (exit 3, UnsafeError) naming the link."""
    from sculptcam.errors import UnsafeError

    m = _with_z_max(machine_file(), 40.0)
    _post(m, tool_length=0.0)
    with pytest.raises(UnsafeError, match=r"beyond the Z limit .*tool length 65 mm"):
        _post(m)


@pytest.fixture
def plane_job(tmp_path):
    from helpers import plane_yaml

    (tmp_path / "plane.yaml").write_text(plane_yaml(20.0, 16.0))
    (tmp_path / "job.yaml").write_text(
        "name: plane\nsurface: {file: plane.yaml}\n"
        "cutter: {radius: 3, corner_radius: 3, length: 30, holder: [{radius: 8, length: 20}]}\n"
        "tolerances: {profile: 0.1, scallop: 0.05}\n"
        "post: {feed: 1500, clearance: 15}\noutput: out\n"
    )
    return tmp_path / "job.yaml"


def test_the_job_tool_length_defaults_to_cutter_and_holder(plane_job):
    job = load_job(plane_job)
    assert job.tool_length == 50.0
    data = yaml.safe_load(plane_job.read_text())
    data["post"]["tool_length"] = 62.5
    plane_job.write_text(yaml.safe_dump(data))
    assert load_job(plane_job).tool_length == 62.5


def test_a_tool_length_shorter_than_cutter_and_holder_is_refused(plane_job):
    data = yaml.safe_load(plane_job.read_text())
    data["post"]["tool_length"] = 45.0
    plane_job.write_text(yaml.safe_dump(data))
    with pytest.raises(InputError, match=r"job\.yaml: post\.tool_length: must be ≥ the cutter's"):
        load_job(plane_job)


def test_verify_refuses_a_block_only_the_gauge_line_leaves_exit_3_naming_the_line(
    plane_job, capsys
):
    """``sculptcam verify``: G0 Z150 is inside Z ≤ 185 for the tip, beyond it for the
    gauge line of the job's 50 mm tool: exit 3, the line named."""
    from sculptcam.cli import main

    text = (
        "%\nG21 G17 G40 G49 G80 G90 G94\nM429\nG10 L2 P1 X0 Y0 Z0 A0 C0\nG54\nT1 M6\nG43 H1\n"
        "G0 X0 Y0 Z20\nG0 Z150\nM2\n%\n"
    )
    program = plane_job.parent / "probe.ngc"
    program.write_text(text)
    code = main(
        [
            "verify",
            str(plane_job),
            "--program",
            str(program),
            "-q",
            "-o",
            str(program.parent / "rep"),
        ]
    )
    err = capsys.readouterr().err
    assert code == 3, err
    assert re.search(r"line 9: Z = 200\.000 mm \(spindle gauge line", err)


@pytest.mark.parametrize(
    "key, value, problem",
    [
        ("limits_at", "nose", r"limits_at: expected one of gauge_line, tip, got 'nose'"),
        ("retract_margin", -1, r"retract_margin: expected a number of mm from 0"),
        ("retract_margin", 500, r"retract_margin: expected a number of mm from 0"),
    ],
)
def test_machine_file_limit_fields_are_checked(tmp_path, key, value, problem):
    data = yaml.safe_load(MACHINE_FILE.read_text())
    data[key] = value
    path = tmp_path / "m.yaml"
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(InputError, match=rf"m\.yaml: {problem}"):
        load_machine(path)
