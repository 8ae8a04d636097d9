"""Machine files: the sample configuration's numbers, schema errors naming file and field."""

import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from sculptcam.errors import InputError
from sculptcam.machine.spec import load_machine

MACHINE = Path(__file__).parent.parent / "configs" / "machines" / "xyzac-trt.yaml"


def test_sample_configuration_values():
    m = load_machine(MACHINE)
    assert m.kinematics == "xyzac-trt"
    assert m.rot_point == (0.0, 0.0, 0.0)
    assert (m.y_offset, m.z_offset) == (20.0, 10.0)
    limits = {a.name: (a.min, a.max) for a in m.axes}
    assert limits == {
        "X": (-200, 200),
        "Y": (-100, 100),
        "Z": (-55, 185),  # at the gauge line: the sample's -120…120 for a 65 mm tool's tip
        "A": (-100, 50),
        "C": (-36000, 36000),
    }
    assert (m.limits_at, m.retract_margin) == ("gauge_line", 0.5)
    tip = m.for_tool(65.0)
    assert (tip.axis("Z").min, tip.axis("Z").max, tip.limits_at) == (-120, 120, "tip")
    assert tip.for_tool(30.0) is tip  # limits already at the tip stay
    assert [a.min for a in tip.axes if a.name != "Z"] == [a.min for a in m.axes if a.name != "Z"]
    assert m.directions.tolist() == [1, 1, 1, 1, 1]
    assert m.preferred_a_sign == "negative"
    assert (m.tcp_on, m.tcp_off) == ("M428", "M429")
    # INI MAX_VELOCITY 20 mm/s and 30 deg/s
    assert m.feed_velocity[0] == 1200 and m.feed_velocity[3] == pytest.approx(math.radians(1800))
    assert np.allclose(m.lower[3:], np.radians([-100, -36000]))


def test_tool_tilt_range():
    assert load_machine(MACHINE).tool_tilt_range_deg() == (0.0, 100.0)


def _write(tmp_path, data, name="m.yaml"):
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data))
    return path


def _sample():
    return yaml.safe_load(MACHINE.read_text())


def test_tilt_range_of_a_range_not_containing_the_vertical_is_refused(tmp_path):
    data = _sample()
    data["axes"]["A"].update(min=10, max=50)
    with pytest.raises(InputError, match=r"m\.yaml: axes\.A: the A range must contain 0"):
        load_machine(_write(tmp_path, data))


def test_tilt_range_follows_the_a_limits(tmp_path):
    data = _sample()
    data["axes"]["A"].update(min=-30, max=120)
    assert load_machine(_write(tmp_path, data)).tool_tilt_range_deg() == (0.0, 120.0)


@pytest.mark.parametrize(
    "edit, field, words",
    [
        (lambda d: d.update(kinematics="xyz-bc"), "kinematics", "expected one of xyzac-trt"),
        (lambda d: d["axes"].pop("C"), "axes.C", "missing required axis"),
        (lambda d: d["axes"]["A"].update(direction=2), "axes.A.direction", "expected 1 or -1"),
        (lambda d: d["axes"]["X"].update(min=300), "axes.X.min", "must be < max"),
        (lambda d: d["axes"]["Y"].update(feed_velocity=0), "axes.Y.feed_velocity", "must be > 0"),
        (lambda d: d["pivot"].update(y_offset="20"), "pivot.y_offset", "expected a number"),
        (lambda d: d.update(preferred_a_sign="up"), "preferred_a_sign", "expected one of"),
        (lambda d: d.update(spindle=1), "spindle", "unknown key"),
        (lambda d: d["controller"].update(tcp_on="G428"), "controller.tcp_on", "M-code"),
        (lambda d: d["pivot"].update(rot_point=[0, 0]), "pivot.rot_point", "expected [x, y, z]"),
    ],
)
def test_schema_errors_name_file_and_field(tmp_path, edit, field, words):
    data = _sample()
    edit(data)
    path = _write(tmp_path, data)
    with pytest.raises(InputError) as info:
        load_machine(path)
    assert info.value.file == str(path)
    assert info.value.field == field
    assert words in info.value.problem


def test_missing_and_malformed_files(tmp_path):
    with pytest.raises(InputError, match="machine file not found"):
        load_machine(tmp_path / "nope.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("axes: [1, 2\n")
    with pytest.raises(InputError, match="not valid YAML"):
        load_machine(bad)


SAMPLE_INI = Path(
    "/usr/share/doc/linuxcnc/examples/sample-configs/sim/axis/vismach/5axis/"
    "table-rotary-tilting/xyzac-trt.ini"
)


def test_machine_file_mirrors_the_linuxcnc_sample_ini():
    # the INI ships with linuxcnc-uspace (installed by .ci/run, like rs274)
    assert SAMPLE_INI.is_file(), "install linuxcnc-uspace (see .ci/run)"
    import configparser

    ini = configparser.ConfigParser(strict=False, interpolation=None)
    ini.read_string(SAMPLE_INI.read_text())
    m = load_machine(MACHINE)
    # the sample's limits, for the tip of the 65 mm tool the shipped Z travel is made for
    tip = m.for_tool(65.0)
    for ax in tip.axes:
        section = ini[f"AXIS_{ax.name}"]
        assert float(section["MIN_LIMIT"]) == ax.min
        assert float(section["MAX_LIMIT"]) == ax.max
        assert float(section["MAX_VELOCITY"]) * 60.0 == ax.feed_velocity == ax.rapid_velocity
    text = SAMPLE_INI.read_text()
    assert "sets :y-offset     20" in text and "sets :z-offset     10" in text
    assert (m.y_offset, m.z_offset) == (20.0, 10.0)
    for axis in "xyz":
        assert f"setp xyzac-trt-kins.{axis}-rot-point 0" in text
    assert "REMAP = M428" in text and "REMAP = M429" in text


@pytest.mark.parametrize("cone", [0.0051, 2.0, 4.9])
def test_a_singularity_cone_wider_than_the_axis_tolerance_allows_is_refused(tmp_path, cone):
    data = _sample()
    data["singularity_cone"] = cone
    with pytest.raises(InputError, match=r"m\.yaml: singularity_cone: must be ≤ 0\.005 degrees"):
        load_machine(_write(tmp_path, data))
    data["singularity_cone"] = 0.005
    assert load_machine(_write(tmp_path, data)).singularity_cone == 0.005
