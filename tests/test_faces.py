"""IGES trimmed surfaces (entity 144) against the STEP route, the `faces` command, and
STEP faces in jobs: the untrimmed face samples, everything else is one line, exit 2."""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest
from OCP.BRepBuilderAPI import BRepBuilderAPI_NurbsConvert
from OCP.IGESControl import IGESControl_Controller, IGESControl_Writer
from test_iges import LINE_110, entity_128, write_iges

from sculptcam.cli import main
from sculptcam.errors import InputError
from sculptcam.geometry import analytic, io_iges, io_step
from sculptcam.geometry.faces import measure
from sculptcam.geometry.inversion import closest_point
from sculptcam.geometry.surface import load_surface

ROOT = Path(__file__).resolve().parents[1]
SAMPLE = ROOT / "samples" / "step_face"
PART = SAMPLE / "part.step"
FLOOR = 8


@pytest.fixture(scope="module")
def part_iges(tmp_path_factory):
    """The sample part written as IGES by OpenCascade (faces mode: entity 144 on 128
    surfaces with 142 curves whose parameter-space curves are 102 of 126)."""
    shape = io_step.read_step(PART).shape
    IGESControl_Controller.Init_s()
    writer = IGESControl_Writer("MM", 0)
    writer.AddShape(BRepBuilderAPI_NurbsConvert(shape, True).Shape())
    writer.ComputeModel()
    path = tmp_path_factory.mktemp("iges") / "part.igs"
    assert writer.Write(str(path))
    return path


def _segment_distance(points, polyline):
    """Distance from each point (n, 2) to a polyline (m, 2)."""
    a, b = polyline[:-1], polyline[1:]
    d = b - a
    t = np.einsum("nmk,mk->nm", points[:, None, :] - a[None], d) / np.maximum(
        np.einsum("mk,mk->m", d, d), 1e-300
    )
    q = a[None] + np.clip(t, 0, 1)[..., None] * d[None]
    return np.linalg.norm(points[:, None, :] - q, axis=-1).min(axis=1)


def _loop_points(face):
    """Points of the face's loops on its surface, and the loops' dense 3-D polylines."""
    out = []
    for loop in face.loops:
        uv = loop.polyline()
        (u0, u1), (v0, v1) = face.surface.domain
        uv = np.clip(uv, [u0, v0], [u1, v1])
        out.append(face.surface.evaluate(uv[:, 0], uv[:, 1]))
    return out


@pytest.mark.slow
def test_iges_faces_are_the_step_faces(part_iges):
    """Every face read from OpenCascade's IGES of the sample is its STEP face: the same
    surface (the file's B-spline at the same parameters; a converted face, whose
    parameters may run otherwise, point for point onto the other's surface), the same
    loops, the same area. IGES writes 10 significant digits."""
    n = io_step.count_step_faces(PART)
    assert io_iges.count_iges_faces(part_iges) == n
    for i in range(n):
        step = io_step.load_step_face(PART, i)
        iges = io_iges.load_iges_face(part_iges, i)
        s, t = np.meshgrid(np.linspace(0, 1, 7), np.linspace(0, 1, 7), indexing="ij")
        u, v = step.surface.from_normalized(s.ravel(), t.ravel())
        a, su, sv = step.surface.first_derivatives(u, v)
        outward = np.cross(su, sv) * (-1.0 if step.reversed else 1.0)
        uv, _, distance = closest_point(iges.surface, a)
        assert distance.max() < 1e-7, i
        _, su, sv = iges.surface.first_derivatives(uv[:, 0], uv[:, 1])
        theirs = np.cross(su, sv) * (-1.0 if iges.reversed else 1.0)
        cos = np.einsum("ij,ij->i", outward, theirs) / (
            np.linalg.norm(outward, axis=1) * np.linalg.norm(theirs, axis=1)
        )
        assert cos.min() > 1 - 1e-9, i  # the same outward side (a reversed face's
        # surface is written reversed in IGES)
        same = (
            len(step.surface.knots_u) == len(iges.surface.knots_u)
            and np.allclose(step.surface.knots_u, iges.surface.knots_u, atol=1e-9)
            and np.allclose(step.surface.control_points, iges.surface.control_points, atol=1e-7)
        )
        assert same or i != FLOOR
        if same:  # the same parameters: the same loops in parameter space
            assert np.abs(a - iges.surface.evaluate(u, v)).max() < 1e-7, i
            for ls, li in zip(step.loops, iges.loops, strict=True):
                size = max(np.ptp(step.surface.domain, axis=1))
                ps, pi = ls.polyline(), li.polyline()
                assert _segment_distance(ps, pi).max() < 1e-4 * size, i
                assert _segment_distance(pi, ps).max() < 1e-4 * size, i
        assert len(step.loops) == len(iges.loops), i
        assert step.trimmed == iges.trimmed, i
        for ps, pi in zip(_loop_points(step), _loop_points(iges), strict=True):
            # each loop runs along the other within the polylines' chords (0.05 mm here)
            near = np.linalg.norm(ps[:, None] - pi[None], axis=-1).min(axis=1)
            assert near.max() < 0.05, i
        assert measure(step)[0] == pytest.approx(measure(iges)[0], rel=1e-6), i
    assert not io_iges.load_iges_face(part_iges, FLOOR).trimmed
    assert len(io_iges.load_iges_face(part_iges, 10).loops) == 2  # the drilled wall


def _rect_142(surface_seq, curve_seq):
    return (142, ["0", str(surface_seq), str(curve_seq), "0", "1"], 0)


def _line(a, b):
    return (110, [repr(float(a[0])), repr(float(a[1])), "0.0",
                  repr(float(b[0])), repr(float(b[1])), "0.0"], 0)  # fmt: skip


def _trimmed_file(tmp_path, name, *, hole=True, close=True, bptr=True, base=None):
    """An IGES file of one 144 face: a plane patch [0, 40] × [0, 20] (u = x, v = y), outer
    loop a square of lines inset by 2, and a hole: a full circle (entity 100) of radius 3
    about (10, 10) or a 126 quarter-circle quadrilateral."""
    plane = analytic.plane(40.0, 20.0) if base is None else base
    e = []  # D seq = 2 * position + 1
    e.append((128, entity_128(plane), 0))  # D1
    pts = [(2, 2), (38, 2), (38, 18), (2, 18), (2, 2 if close else 3)]
    for a, b in zip(pts[:-1], pts[1:], strict=True):
        e.append(_line(a, b))  # D3 D5 D7 D9
    e.append((102, ["4", "3", "5", "7", "9"], 0))  # D11
    e.append((142, ["0", "1", "11" if bptr else "0", "0", "1"], 0))  # D13
    n_inner = 0
    if hole:
        e.append((100, ["0.0", "10.0", "10.0", "13.0", "10.0", "13.0", "10.0"], 0))  # D15
        e.append((142, ["0", "1", "15", "0", "1"], 0))  # D17
        n_inner = 1
    inner = ["17"] if hole else []
    e.append((144, ["1", "1", str(n_inner), "13", *inner], 0))
    return write_iges(tmp_path / name, e)


def test_iges_144_with_lines_and_a_circle(tmp_path):
    path = _trimmed_file(tmp_path, "plate.igs")
    assert io_iges.count_iges_faces(path) == 1  # the 128 is the 144's base, not a face
    face = io_iges.load_iges_face(path, 0)
    assert face.trimmed and [loop.outer for loop in face.loops] == [True, False]
    assert face.surface.domain == ((2.0, 38.0), (2.0, 18.0))  # restricted to the loops' box
    area, bbox = measure(face)
    assert area == pytest.approx(36 * 16 - math.pi * 9, rel=1e-5)
    assert bbox[:, :2] == pytest.approx(np.array([[-18.0, -8.0], [18.0, 8.0]]))  # centred
    uv = face.loops[1].polyline()
    assert np.hypot(uv[:, 0] - 10, uv[:, 1] - 10) == pytest.approx(3.0, abs=1e-12)
    # an untrimmed surface by index still reads as ever
    assert load_surface(path, 0).domain == ((0.0, 40.0), (0.0, 20.0))


def test_iges_144_bad_input(tmp_path):
    with pytest.raises(InputError, match=r"entity144\[0\] \(D\d+\)\.PTO: the trim loop is not "
                       "closed in parameter space"):  # fmt: skip
        io_iges.load_iges_face(_trimmed_file(tmp_path, "open.igs", close=False), 0)
    with pytest.raises(InputError, match=r"\(142\)\.BPTR: the curve on surface has no "
                       "parameter-space curve"):  # fmt: skip
        io_iges.load_iges_face(_trimmed_file(tmp_path, "nobptr.igs", bptr=False), 0)
    with pytest.raises(InputError, match=r"face: out of range: the file has 1 face"):
        io_iges.load_iges_face(_trimmed_file(tmp_path, "plate.igs"), 1)
    # a base surface of another type
    lines = write_iges(tmp_path / "plane108.igs", [
        (108, ["0.0", "0.0", "1.0", "0.0", "0", "0.0", "0.0", "0.0", "0.0"], 0),  # D1
        LINE_110,  # D3
        (142, ["0", "1", "3", "0", "1"], 0),  # D5
        (144, ["1", "1", "0", "5"], 0),  # D7
    ])  # fmt: skip
    with pytest.raises(InputError, match=r"\.PTS: its base surface is entity 108 \(plane\)"):
        io_iges.load_iges_face(lines, 0)


def _run(capsys, *args):
    rc = main(list(args))
    out, err = capsys.readouterr()
    return rc, out, err


@pytest.mark.slow
def test_faces_command_step_and_iges(capsys, part_iges):
    rc, out, err = _run(capsys, "faces", str(PART), "--json")
    assert rc == 0 and err == ""
    data = json.loads(out)
    assert data["count"] == 15 and [r["index"] for r in data["faces"]] == list(range(15))
    floor = data["faces"][FLOOR]
    assert floor["kind"] == "bspline" and not floor["trimmed"] and floor["loops"] == 1
    assert floor["area"] == pytest.approx(io_step.face_info(PART, FLOOR).area, rel=1e-4)
    assert floor["bbox"][1][2] == pytest.approx(13.3611, abs=1e-3)
    kinds = [r["kind"] for r in data["faces"]]
    assert kinds.count("plane") == 12 and kinds.count("cylinder") == 1
    assert sum(r["trimmed"] for r in data["faces"]) == 7
    assert sum(r["loops"] == 2 for r in data["faces"]) == 2  # both faces of the drilled wall
    rc, out, _ = _run(capsys, "faces", str(PART))
    lines = out.splitlines()
    assert rc == 0 and lines[0] == "part.step: 15 faces" and len(lines) == 17
    assert lines[2 + FLOOR].split()[:5] == ["8", "bspline", "2422.100", "1", "untrimmed"]
    rc, out, _ = _run(capsys, "faces", str(part_iges), "--json")
    rows = json.loads(out)["faces"]
    assert rc == 0 and len(rows) == 15
    assert [r["trimmed"] for r in rows] == [r["trimmed"] for r in data["faces"]]
    assert rows[FLOOR]["surface_index"] == FLOOR and rows[FLOOR]["area"] == pytest.approx(
        floor["area"], rel=1e-6
    )


def test_faces_command_bad_files(capsys, tmp_path):
    garbage = tmp_path / "garbage.stp"
    garbage.write_text("not a STEP file\n")
    for path, fragment in (
        (garbage, "garbage.stp: (file): OpenCascade cannot read it as STEP"),
        (tmp_path / "missing.step", "missing.step: (file): file not found"),
        (ROOT / "README.md", "README.md: (file): not a CAD file"),
    ):
        rc, out, err = _run(capsys, "faces", str(path))
        assert rc == 2 and out == "" and len(err.strip().splitlines()) == 1
        assert fragment in err


def _job(tmp_path, surface: str) -> Path:
    for name in ("part.step", "walls.stl"):
        if not (tmp_path / name).exists():
            shutil.copy(SAMPLE / name, tmp_path / name)
    text = (SAMPLE / "job.yaml").read_text()
    start = text.index("surface:")
    end = text.index("\n", start)
    path = tmp_path / "job.yaml"
    path.write_text(text[:start] + f"surface: {surface}" + text[end:])
    return path


@pytest.mark.parametrize(("surface", "field", "fragment"), [
    ("{file: part.step, face: 10}", "surface.face",
     "face 10 (plane) of part.step is trimmed (1 inner loop); machining a trimmed face is "
     "not implemented"),
    ("{file: part.step, face: 4}", "surface.face",
     "face 4 (plane) of part.step is trimmed (its outer loop is not its parameter rectangle)"),
    ("{file: part.step, face: 15}", "surface.face",
     "out of range: part.step has 15 faces (0 to 14), got 15"),
    ("{file: part.step}", "surface.face", "missing required field for a STEP file"),
    ("{file: part.step, index: 8}", "surface.index",
     "a STEP file's faces are picked by surface.face"),
    ("{file: part.step, faces: [8, 7]}", "surface.faces",
     "machining several faces as one region is not implemented"),
    ("{file: walls.stl, face: 1}", "surface.face", "surface.face picks a face of a STEP file"),
])  # fmt: skip
def test_step_face_jobs_refused(capsys, tmp_path, surface, field, fragment):
    job = _job(tmp_path, surface)
    rc, out, err = _run(capsys, "validate", str(job))
    assert rc == 2 and out == "" and len(err.strip().splitlines()) == 1, err
    assert f"{job}: {field}: " in err and fragment in err, err


def test_untrimmed_step_face_samples(capsys, tmp_path):
    """The sample job's face samples as the same surface read directly."""
    job = _job(tmp_path, "{file: part.step, face: 8, normal: auto, "
                         "domain: {u: [0, 1], v: [0.2, 0.8]}}")  # fmt: skip
    rc, out, err = _run(capsys, "validate", str(job), "--json")
    assert rc == 0, err
    info = json.loads(out)["surface"]
    assert info["index"] == FLOOR and info["degree"] == [3, 3]
    rc, out, err = _run(capsys, "sample", str(job), "-o", str(tmp_path / "out"), "--json", "-q")
    assert rc == 0, err
    from sculptcam.samples import load_samples

    samples = load_samples(tmp_path / "out" / "samples.npz")
    surface = io_step.load_step_face(PART, FLOOR).surface
    assert samples.shape == (81, 49)
    assert samples.uv[:, 1].min() == pytest.approx(0.2) and samples.uv[:, 1].max() == 0.8
    points = surface.evaluate(samples.uv[:, 0], samples.uv[:, 1])
    assert np.abs(samples.points - points).max() < 1e-12
    assert np.all(samples.normals[:, 2] > 0)  # normal: auto, the side facing +Z
