"""Every malformed job, surface, mesh or machine file: exit 2, one line naming file and field.

Each case starts from a valid job (a small plane with an obstacle, on the
reference machine), breaks one thing, and runs `sculptcam validate` and
`sculptcam sample` in a fresh process, as a user would.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import trimesh
import yaml
from helpers import run_cli

from sculptcam.cli import main
from sculptcam.geometry.analytic import plane
from sculptcam.geometry.surface import save_surface

GOOD_JOB = {
    "name": "t",
    "surface": {"file": "part.surface.yaml", "index": 0, "normal": "auto"},
    "obstacles": ["box.stl"],
    "cutter": {
        "radius": 5.0,
        "corner_radius": 1.0,
        "length": 30.0,
        "holder": [{"radius": 10.0, "length": 20.0}],
    },
    "tolerances": {"profile": 0.1, "scallop": 0.05},
    "sampling": {"u": 11, "v": 11},
    "machine": "xyzac-trt",
    "output": "out",
}


def _write_scene(folder: Path, job: dict) -> Path:
    save_surface(folder / "part.surface.yaml", plane(50.0, 40.0))
    trimesh.creation.box(extents=(10, 10, 10)).export(folder / "box.stl")
    path = folder / "job.yaml"
    path.write_text(yaml.safe_dump(job, sort_keys=False))
    return path


def _surface_edit(edit):
    def apply(folder: Path):
        path = folder / "part.surface.yaml"
        data = yaml.safe_load(path.read_text())
        edit(data)
        path.write_text(yaml.safe_dump(data, sort_keys=False))

    return apply


def _set(dotted: str, value):
    def apply(job: dict):
        node = job
        keys = dotted.split(".")
        for k in keys[:-1]:
            node = node.setdefault(k, {})
        node[keys[-1]] = value

    return apply


def _delete(dotted: str):
    def apply(job: dict):
        node = job
        keys = dotted.split(".")
        for k in keys[:-1]:
            node = node[k]
        del node[keys[-1]]

    return apply


def _reverse_knots(d):
    d["knots_u"] = list(reversed(d["knots_u"]))


def _drop_control_row(d):
    d["control_points"] = d["control_points"][:-1]
    if "weights" in d:
        d["weights"] = d["weights"][:-1]


def _zero_weight(d):
    rows = len(d["control_points"])
    cols = len(d["control_points"][0])
    w = np.ones((rows, cols))
    w[0, 0] = 0.0
    d["weights"] = w.tolist()


def _write_garbage_mesh(folder: Path):
    (folder / "box.stl").write_bytes(b"\x00\x01 this is not a mesh \xff" * 3)


def _write_bad_iges(folder: Path):
    (folder / "part.igs").write_text("not an IGES file\n")


def _write_machine_missing_limits(folder: Path):
    from importlib.resources import files

    src = files("sculptcam.configs").joinpath("machines", "xyzac-trt.yaml").read_text()
    data = yaml.safe_load(src)
    data.pop("limits", None)
    data.pop("axes", None)
    (folder / "bad_machine.yaml").write_text(yaml.safe_dump(data))


# (case id, job edit, file edit, text the message must name: file, field)
CASES = [
    ("missing-surface-file-field", _delete("surface.file"), None, ("job.yaml", "surface.file")),
    ("unknown-top-key", _set("cuter", {"radius": 1}), None, ("job.yaml", "cuter")),
    ("unknown-nested-key", _set("cutter.raduis", 5.0), None, ("job.yaml", "cutter.raduis")),
    ("wrong-type", _set("sampling.u", "many"), None, ("job.yaml", "sampling.u")),
    (
        "negative-tolerance",
        _set("tolerances.scallop", -0.1),
        None,
        ("job.yaml", "tolerances.scallop"),
    ),
    (
        "stand-off-not-below-scallop",
        _set("tolerances.outward", 0.05),
        None,
        ("job.yaml", "tolerances.outward"),
    ),
    (
        "corner-larger-than-radius",
        _set("cutter.corner_radius", 6.0),
        None,
        ("job.yaml", "cutter.corner_radius"),
    ),
    ("missing-cutter-radius", _delete("cutter.radius"), None, ("job.yaml", "cutter.radius")),
    (
        "bad-holder",
        _set("cutter.holder", [{"radius": -1.0, "length": 5.0}]),
        None,
        ("job.yaml", "cutter.holder[0].radius"),
    ),
    (
        "domain-reversed",
        _set("surface.domain", {"u": [0.6, 0.2]}),
        None,
        ("job.yaml", "surface.domain.u"),
    ),
    ("bad-normal-policy", _set("surface.normal", "up"), None, ("job.yaml", "surface.normal")),
    ("bad-strategy", _set("strategy", "zigzag"), None, ("job.yaml", "strategy")),
    ("bad-part-origin", _set("post.part_origin", [1, 2]), None, ("job.yaml", "post.part_origin")),
    (
        "nan-part-origin",
        _set("post.part_origin", [float("nan"), 0, 0]),
        None,
        ("job.yaml", "post.part_origin"),
    ),
    ("infinite-feed", _set("post.feed", float("inf")), None, ("job.yaml", "post.feed")),
    ("theta-bins-too-few", _set("amap.theta_bins", 2), None, ("job.yaml", "amap.theta_bins")),
    ("unknown-machine", _set("machine", "hexapod-9000"), None, ("job.yaml", "machine")),
    (
        "missing-surface-file",
        _set("surface.file", "nowhere.yaml"),
        None,
        ("job.yaml", "surface.file"),
    ),
    ("missing-obstacle-file", _set("obstacles", ["gone.stl"]), None, ("job.yaml", "obstacles[0]")),
    ("decreasing-knots", None, _surface_edit(_reverse_knots), ("part.surface.yaml", "knots_u")),
    (
        "wrong-control-point-count",
        None,
        _surface_edit(_drop_control_row),
        ("part.surface.yaml", "control_points"),
    ),
    ("zero-weight", None, _surface_edit(_zero_weight), ("part.surface.yaml", "weights")),
    ("unreadable-mesh", None, _write_garbage_mesh, ("box.stl",)),
    ("garbage-iges", _set("surface.file", "part.igs"), _write_bad_iges, ("part.igs",)),
    (
        "machine-file-missing-limits",
        _set("machine", "bad_machine.yaml"),
        _write_machine_missing_limits,
        ("bad_machine.yaml",),
    ),
]


def test_good_job_validates(tmp_path):
    job = _write_scene(tmp_path, GOOD_JOB)
    p = run_cli("validate", str(job), cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    assert p.stdout.startswith("ok")


@pytest.mark.parametrize("case,job_edit,file_edit,names", CASES, ids=[c[0] for c in CASES])
@pytest.mark.parametrize("command", ["validate", "sample"])
def test_bad_input_exit_2_one_line(tmp_path, capsys, case, job_edit, file_edit, names, command):
    job = yaml.safe_load(yaml.safe_dump(GOOD_JOB))
    if job_edit:
        job_edit(job)
    path = _write_scene(tmp_path, job)
    if file_edit:
        file_edit(tmp_path)
    if command == "sample" and case in ("unreadable-mesh", "machine-file-missing-limits"):
        command = "validate"  # sampling reads neither meshes nor the machine
    # In-process: an exception other than a SculptcamError propagates and fails the test.
    code = main([command, str(path), "-q"])
    err = capsys.readouterr().err
    assert code == 2, (code, err)
    lines = err.strip().splitlines()
    assert len(lines) == 1, lines
    for text in names:
        assert text in lines[0], (text, lines[0])
    assert not (tmp_path / "out" / "samples.npz").exists()


@pytest.mark.parametrize("case", ["unknown-nested-key", "decreasing-knots", "unreadable-mesh"])
def test_real_process_one_line_no_traceback(tmp_path, case):
    _, job_edit, file_edit, names = next(c for c in CASES if c[0] == case)
    job = yaml.safe_load(yaml.safe_dump(GOOD_JOB))
    if job_edit:
        job_edit(job)
    path = _write_scene(tmp_path, job)
    if file_edit:
        file_edit(tmp_path)
    p = run_cli("validate", str(path), cwd=tmp_path)
    assert p.returncode == 2
    assert "Traceback" not in p.stderr
    assert len(p.stderr.strip().splitlines()) == 1
    assert all(text in p.stderr for text in names)


def test_usage_errors_exit_2(tmp_path):
    p = run_cli("sample", cwd=tmp_path)  # missing JOB
    assert p.returncode == 2
    assert len(p.stderr.strip().splitlines()) == 1
    p = run_cli("validate", str(tmp_path / "nope.yaml"), cwd=tmp_path)
    assert p.returncode == 2
    assert "nope.yaml" in p.stderr


def test_job_not_a_mapping(tmp_path):
    (tmp_path / "job.yaml").write_text("- just\n- a list\n")
    p = run_cli("validate", str(tmp_path / "job.yaml"), cwd=tmp_path)
    assert p.returncode == 2
    assert "job.yaml" in p.stderr and "mapping" in p.stderr


def test_invalid_yaml_names_line(tmp_path):
    (tmp_path / "job.yaml").write_text("name: [unclosed\ncutter: {radius: 1}\n")
    p = run_cli("validate", str(tmp_path / "job.yaml"), cwd=tmp_path)
    assert p.returncode == 2
    assert "job.yaml" in p.stderr and "line" in p.stderr
