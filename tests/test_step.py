"""STEP faces through OpenCascade: the converted surfaces and trim loops against
OpenCascade's own evaluation, area and topology; the job route and bad input."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from occ_helpers import quiet, write_step
from OCP.BRep import BRep_Builder, BRep_Tool
from OCP.BRepBuilderAPI import (
    BRepBuilderAPI_MakeEdge,
    BRepBuilderAPI_MakeFace,
    BRepBuilderAPI_MakeWire,
    BRepBuilderAPI_NurbsConvert,
)
from OCP.collections import Array1_gp_Pnt, Array2_gp_Pnt
from OCP.Geom import (
    Geom_BezierSurface,
    Geom_Circle,
    Geom_ConicalSurface,
    Geom_CylindricalSurface,
    Geom_OffsetSurface,
    Geom_Plane,
    Geom_SphericalSurface,
    Geom_SurfaceOfLinearExtrusion,
    Geom_SurfaceOfRevolution,
    Geom_ToroidalSurface,
)
from OCP.GeomAPI import GeomAPI_PointsToBSpline, GeomAPI_ProjectPointOnSurf
from OCP.gp import gp_Ax1, gp_Ax2, gp_Ax3, gp_Dir, gp_Pnt, gp_Vec
from OCP.STEPControl import STEPControl_AsIs
from OCP.TopoDS import TopoDS, TopoDS_Compound

from sculptcam.errors import InputError
from sculptcam.geometry import io_step
from sculptcam.geometry.faces import inside_loops, measure, signed_area
from sculptcam.geometry.surface import load_surface

ROOT = Path(__file__).resolve().parents[1]
SAMPLE = ROOT / "samples" / "step_face"
PART = SAMPLE / "part.step"
FLOOR = 8  # the sample's untrimmed rational B-spline floor


def _kinds_shape():
    """A compound of faces of every surface type OpenCascade writes to STEP, and a plane
    with a circular hole; returns (shape, expected kinds in order)."""

    def ax(x, y, z):
        return gp_Ax3(gp_Pnt(x, y, z), gp_Dir(0.0, 0.0, 1.0))

    def face(surface, *bounds):
        return BRepBuilderAPI_MakeFace(surface, *bounds, 1e-7).Face()

    profile_points = Array1_gp_Pnt(1, 5)
    for i, (x, z) in enumerate([(12, 0), (15, 5), (13, 10), (16, 15), (14, 20)], start=1):
        profile_points.SetValue(i, gp_Pnt(float(x), 0.0, float(z)))
    profile = GeomAPI_PointsToBSpline(profile_points).Curve()
    poles = Array2_gp_Pnt(1, 3, 1, 3)
    for i in range(3):
        for j in range(3):
            z = 3.0 * ((i - 1) ** 2 - (j - 1) ** 2)
            poles.SetValue(i + 1, j + 1, gp_Pnt(60.0 + 10 * i, 60.0 + 10 * j, z))
    bezier = Geom_BezierSurface(poles)
    faces = [
        (face(Geom_SphericalSurface(ax(0, 0, 0), 20.0), 0.3, 2.0, 0.1, 1.2), "sphere"),
        (face(Geom_ConicalSurface(ax(50, 0, 0), 0.4, 8.0), 0.0, 4.0, 0.0, 15.0), "cone"),
        (face(Geom_ToroidalSurface(ax(100, 0, 0), 25.0, 6.0), 0.2, 1.5, -1.0, 2.0), "torus"),
        (face(Geom_CylindricalSurface(ax(0, 60, 0), 10.0), 0.0, 2 * math.pi, 0.0, 20.0),
         "cylinder"),
        (face(Geom_SurfaceOfRevolution(profile, gp_Ax1(gp_Pnt(0, 0, 0), gp_Dir(0, 0, 1))),
              0.0, 2.0, 0.0, 1.0), "revolution"),
        (face(Geom_SurfaceOfLinearExtrusion(profile, gp_Dir(0.2, 1.0, 0.1)), 0.0, 1.0, 0.0,
              12.0), "extrusion"),
        (BRepBuilderAPI_MakeFace(bezier, 1e-7).Face(), "bspline"),  # STEP writes a B-spline
        (face(Geom_OffsetSurface(bezier, 2.0), 0.0, 1.0, 0.0, 1.0), "offset"),
    ]  # fmt: skip
    plate = face(Geom_Plane(ax(0, 120, 0)), -20.0, 20.0, -10.0, 10.0)
    circle = Geom_Circle(gp_Ax2(gp_Pnt(0, 120, 0), gp_Dir(0, 0, -1)), 4.0)
    hole = BRepBuilderAPI_MakeWire(BRepBuilderAPI_MakeEdge(circle).Edge()).Wire()
    maker = BRepBuilderAPI_MakeFace(plate)
    maker.Add(hole)
    faces.append((maker.Face(), "plane"))
    builder = BRep_Builder()
    compound = TopoDS_Compound()
    builder.MakeCompound(compound)
    for f, _ in faces:
        builder.Add(compound, f)
    return compound, [k for _, k in faces]


@pytest.fixture(scope="module")
def kinds_step(tmp_path_factory):
    shape, kinds = _kinds_shape()
    return write_step(shape, tmp_path_factory.mktemp("step") / "kinds.step"), kinds


def _grid(surface, n=9):
    s, t = np.meshgrid(np.linspace(0, 1, n), np.linspace(0, 1, n), indexing="ij")
    return surface.from_normalized(s.ravel(), t.ravel())


def _unit(a):
    return a / np.linalg.norm(a, axis=-1, keepdims=True)


def _ocp_point_normal(gs, u, v):
    p, du, dv = gp_Pnt(), gp_Vec(), gp_Vec()
    gs.D1(float(u), float(v), p, du, dv)
    n = np.cross([du.X(), du.Y(), du.Z()], [dv.X(), dv.Y(), dv.Z()])
    return np.array([p.X(), p.Y(), p.Z()]), n / np.linalg.norm(n)


def _ours(surface, u, v):
    S, Su, Sv = surface.first_derivatives(u, v)
    return S, _unit(np.cross(Su, Sv))


def _converted_ocp_surface(path, index):
    """OpenCascade's own NURBS surface of the face (the file's one for a B-spline face)."""
    face = io_step.read_step(path).faces[index]
    if io_step._kind(face) != "bspline":
        face = TopoDS.Face(BRepBuilderAPI_NurbsConvert(face, True).Shape())
    return BRep_Tool.Surface_s(face)


def _check_face(path, index):
    """Our surface against OpenCascade's: the same NURBS to 1e-9 at the same parameters,
    and against the file's own surface within the stated conversion error."""
    face = io_step.load_step_face(path, index)
    u, v = _grid(face.surface)
    S, N = _ours(face.surface, u, v)
    ocp = _converted_ocp_surface(path, index)
    size = float(np.ptp(S, axis=0).max())
    for k in range(len(u)):
        p, n = _ocp_point_normal(ocp, u[k], v[k])
        assert np.linalg.norm(S[k] - p) <= 1e-9 * max(1.0, size), (index, k)
        assert np.linalg.norm(N[k] - n) <= 1e-9, (index, k)
    original = BRep_Tool.Surface_s(io_step.read_step(path).faces[index])
    for k in range(len(u)):
        proj = GeomAPI_ProjectPointOnSurf(gp_Pnt(*map(float, S[k])), original)
        assert proj.LowerDistance() <= face.conversion_error + 1e-9, (index, k)
        a, b = proj.LowerDistanceParameters()
        _, n = _ocp_point_normal(original, a, b)
        # the same side (the conversion keeps the orientation), within the stated angle
        assert np.linalg.norm(N[k] - n) <= face.normal_error + 1e-9, (index, k)
    return face


def test_sample_faces_match_opencascade():
    n = io_step.count_step_faces(PART)
    assert n == 15
    kinds = []
    for i in range(n):
        face = _check_face(PART, i)
        kinds.append(face.kind)
        if face.kind == "bspline":
            assert face.conversion_error == 0.0
        else:
            assert face.conversion_error <= io_step.CONVERSION_TOL
    assert kinds.count("bspline") == 2 and kinds.count("cylinder") == 1
    assert kinds.count("plane") == 12


def test_floor_is_the_file_bspline_exactly():
    face = io_step.load_step_face(PART, FLOOR)
    s = face.surface
    assert not face.trimmed and len(face.loops) == 1
    assert (s.degree_u, s.degree_v) == (3, 3)
    assert s.control_points.shape == (6, 5, 3)
    assert list(s.knots_u) == [0, 0, 0, 0, 0.45, 0.75, 1, 1, 1, 1]
    assert list(s.knots_v) == [0, 0, 0, 0, 0.6, 1, 1, 1, 1]
    assert np.ptp(s.weights) > 0.3  # rational
    assert load_surface(PART, FLOOR).control_points.tobytes() == s.control_points.tobytes()


def test_every_surface_type(kinds_step):
    path, kinds = kinds_step
    assert io_step.count_step_faces(path) == len(kinds)
    for i, kind in enumerate(kinds):
        face = _check_face(path, i)
        assert face.kind == kind
        if kind == "offset":  # approximated: measured, and beyond the machining bound
            assert 1e-7 < face.conversion_error < 1e-3
            assert 1e-8 < face.normal_error < 1e-3
        elif kind != "bspline":
            assert face.conversion_error <= 1e-10 and face.normal_error <= 1e-10
        assert face.trimmed == (i == len(kinds) - 1)


@pytest.mark.slow
def test_loops_bound_the_face_area(kinds_step):
    """The loops and the surface give OpenCascade's area (scanlines inside the loops) and
    bounding box."""
    path, kinds = kinds_step
    for p, count in ((PART, io_step.count_step_faces(PART)), (path, len(kinds))):
        for i in range(count):
            info = io_step.face_info(p, i)
            area, bbox = measure(io_step.load_step_face(p, i))
            assert area == pytest.approx(info.area, rel=1e-4), (p.name, i)
            assert np.abs(bbox - info.bbox).max() < 1e-4 * np.ptp(info.bbox), (p.name, i)


def test_areas_in_closed_form(kinds_step):
    """`measure` against closed forms: a sphere zone, a cylinder, the plate with a hole."""
    path, kinds = kinds_step
    sphere, cylinder, plate = (io_step.load_step_face(path, i) for i in (0, 3, len(kinds) - 1))
    assert measure(sphere)[0] == pytest.approx(400.0 * 1.7 * (math.sin(1.2) - math.sin(0.1)),
                                               rel=1e-9)  # fmt: skip
    assert measure(cylinder)[0] == pytest.approx(2 * math.pi * 10.0 * 20.0, rel=1e-9)
    # the hole's polyline chords leave a sliver of the circle: well under 1e-5 of the area
    assert measure(plate)[0] == pytest.approx(800.0 - 16.0 * math.pi, rel=1e-5)


def test_hole_loop_is_the_circle(kinds_step):
    """The plate's inner loop maps onto the circle of radius 4 about (0, 120, 0)."""
    path, kinds = kinds_step
    face = io_step.load_step_face(path, len(kinds) - 1)
    assert [loop.outer for loop in face.loops] == [True, False]
    uv = face.loops[1].polyline()
    pts = face.surface.evaluate(uv[:, 0], uv[:, 1])
    r = np.hypot(pts[:, 0], pts[:, 1] - 120.0)
    assert np.abs(r - 4.0).max() < 1e-3 and np.abs(pts[:, 2]).max() < 1e-12
    assert face.loops[1].gap() < 1e-9
    # inside: the plate but not the hole
    u = np.array([-15.0, 0.0, 3.0, 5.0])
    v = np.array([5.0, 0.0, 0.0, 0.0])
    assert inside_loops(face.loops, u, v).tolist() == [True, False, False, True]


def test_periodic_cylinder_made_clamped():
    """The drilled hole: a full periodic cylinder, clamped and still untrimmed."""
    face = io_step.load_step_face(PART, 14)
    assert face.kind == "cylinder" and not face.trimmed
    (u0, u1), _ = face.surface.domain
    assert u1 - u0 == pytest.approx(2 * math.pi)
    u, v = _grid(face.surface, 33)
    S = face.surface.evaluate(u, v)
    assert np.hypot(S[:, 0] - 30.0, S[:, 2] - 22.0) == pytest.approx(3.0, abs=1e-12)


def test_trimmed_faces_refused_as_surfaces():
    for i in (0, 10):  # an end face (12 edges), the drilled wall (a hole)
        face = io_step.load_step_face(PART, i)
        assert face.trimmed
        with pytest.raises(InputError, match="trimmed") as err:
            load_surface(PART, i)
        assert str(PART) in str(err.value) and "face" in str(err.value)


def test_offset_face_refused_beyond_the_conversion_bound(kinds_step):
    path, kinds = kinds_step
    with pytest.raises(InputError, match=r"conversion is off by .* more than 1e-06 mm"):
        load_surface(path, kinds.index("offset"))


def test_bad_files(tmp_path):
    garbage = tmp_path / "garbage.step"
    garbage.write_text("ISO-10303-21;\nHEADER;\nnot step at all\n")
    with pytest.raises(InputError, match=r"garbage.step: \(file\): OpenCascade cannot read"):
        io_step.count_step_faces(garbage)
    with pytest.raises(InputError, match=r"\(file\): cannot read"):
        io_step.count_step_faces(tmp_path / "missing.step")
    empty = write_step(TopoDS_Compound(), tmp_path / "empty.step")
    with pytest.raises(InputError, match="no"):
        io_step.count_step_faces(empty)
    with pytest.raises(InputError, match=r"face: out of range: the file has 15 faces"):
        io_step.load_step_face(PART, 15)


def test_face_opencascade_cannot_convert(tmp_path, monkeypatch):
    """A face OpenCascade cannot convert: its NURBS conversion fails (the converter
    raising as OpenCascade does)."""
    import shutil

    from OCP.Standard import Standard_Failure

    part = shutil.copy(PART, tmp_path / "part.step")  # not the converted faces of PART

    def failing(*args, **kwargs):
        raise Standard_Failure("BRepBuilderAPI_NurbsConvert failed")

    monkeypatch.setattr("OCP.BRepBuilderAPI.BRepBuilderAPI_NurbsConvert", failing)
    with pytest.raises(InputError, match=r"face 14 \(cylinder\): OpenCascade cannot convert"):
        io_step.load_step_face(part, 14)


def test_loops_close_and_holes_run_against_the_outer_loop(kinds_step):
    """Every loop closes; a hole runs the other way round from its face's outer loop (the
    wires' orientation on the face, as OpenCascade gives them)."""
    path, kinds = kinds_step
    for p, i in [*((PART, i) for i in range(15)), (path, len(kinds) - 1)]:
        face = io_step.load_step_face(p, i)
        areas = [signed_area(loop.polyline()) for loop in face.loops]
        for loop in face.loops:
            assert loop.gap() < 1e-9, (p.name, i)
        for a in areas[1:]:
            assert a * areas[0] < 0, (p.name, i)


@pytest.mark.slow
def test_sample_is_current(tmp_path):
    """make_part.py writes the committed part.step and walls.stl byte for byte."""
    script = tmp_path / "make_part.py"
    script.write_text((SAMPLE / "make_part.py").read_text())
    subprocess.run([sys.executable, str(script)], check=True, capture_output=True)
    assert (tmp_path / "part.step").read_bytes() == PART.read_bytes()
    assert (tmp_path / "walls.stl").read_bytes() == (SAMPLE / "walls.stl").read_bytes()


def _srgb(c: float) -> float:
    """The sRGB transfer function (IEC 61966-2-1) of a linear component."""
    return 12.92 * c if c <= 0.0031308 else 1.055 * c ** (1 / 2.4) - 0.055


def test_names_and_colours(tmp_path):
    """A face's colour (written by OpenCascade's XDE writer, linear RGB 0.8, 0.1, 0.2)
    reads as the file's sRGB; a face entity's name reads as it is."""
    from OCP.BRepPrimAPI import BRepPrimAPI_MakeBox
    from OCP.Quantity import Quantity_Color, Quantity_TOC_RGB
    from OCP.STEPCAFControl import STEPCAFControl_Writer
    from OCP.TCollection import TCollection_ExtendedString
    from OCP.TDocStd import TDocStd_Document
    from OCP.TopAbs import TopAbs_FACE
    from OCP.TopExp import TopExp_Explorer
    from OCP.XCAFDoc import XCAFDoc_ColorSurf, XCAFDoc_DocumentTool

    quiet()
    box = BRepPrimAPI_MakeBox(10.0, 20.0, 30.0).Shape()
    doc = TDocStd_Document(TCollection_ExtendedString("XmlXCAF"))
    shapes = XCAFDoc_DocumentTool.ShapeTool_s(doc.Main())
    colours = XCAFDoc_DocumentTool.ColorTool_s(doc.Main())
    label = shapes.AddShape(box, False)
    first = TopExp_Explorer(box, TopAbs_FACE).Current()
    sub = shapes.AddSubShape(label, first)
    colours.SetColor(sub, Quantity_Color(0.8, 0.1, 0.2, Quantity_TOC_RGB), XCAFDoc_ColorSurf)
    writer = STEPCAFControl_Writer()
    writer.SetColorMode(True)
    assert writer.Transfer(doc, STEPControl_AsIs)
    path = tmp_path / "box.step"
    writer.Write(str(path))
    text = path.read_text()
    assert text.count("ADVANCED_FACE(''") == 6
    path.write_text(text.replace("ADVANCED_FACE(''", "ADVANCED_FACE('lid'", 1))
    infos = [io_step.face_info(path, i) for i in range(io_step.count_step_faces(path))]
    coloured = [f for f in infos if f.colour is not None]
    assert len(coloured) == 1
    assert coloured[0].colour == pytest.approx([_srgb(0.8), _srgb(0.1), _srgb(0.2)], abs=1e-6)
    assert [f.name for f in infos].count("lid") == 1
    assert sum(f.name is not None for f in infos) == 1


@pytest.mark.slow
def test_sample_job_runs_end_to_end(tmp_path):
    """The sample job on a coarse grid (31 × 31, 24 θ bins, 3° λ steps; 13 s here): the
    STEP floor between its walls is machined and verified safe."""
    import json

    import yaml

    job = SAMPLE / "job.yaml"
    data = yaml.safe_load(job.read_text())
    data["surface"]["file"] = str(PART)
    data["obstacles"] = [str(SAMPLE / o) for o in data["obstacles"]]
    data["sampling"] = {"u": 31, "v": 31}
    data["amap"].update(theta_bins=24, lambda_step=3.0)
    data["output"] = "out"
    path = tmp_path / "job.yaml"
    path.write_text(yaml.safe_dump(data))
    p = subprocess.run([sys.executable, "-m", "sculptcam", "run", str(path), "-q"],
                       capture_output=True, text=True, timeout=600)  # fmt: skip
    assert p.returncode == 0 and p.stderr == "", p.stderr
    report = json.loads((tmp_path / "out" / "report.json").read_text())
    assert report["safe"] and report["collisions"] == 0 and report["gouge_points"] == 0
    assert report["max_scallop_mm"] <= data["tolerances"]["scallop"]
    assert (tmp_path / "out" / "program.ngc").is_file()


@pytest.mark.parametrize(("schema", "header"), [
    ("AP203", "CONFIG_CONTROL_DESIGN"),
    ("AP214IS", "AUTOMOTIVE_DESIGN"),
    ("AP242DIS", "AP242_MANAGED_MODEL_BASED_3D_ENGINEERING"),
])  # fmt: skip
def test_application_protocols(tmp_path, schema, header):
    """The sample solid written as AP203, AP214 and AP242 reads as the same faces: the
    floor the same NURBS to the last bit."""
    from OCP.Interface import Interface_Static

    shape = io_step.read_step(PART).shape
    Interface_Static.SetCVal_s("write.step.schema", schema)
    try:
        path = write_step(shape, tmp_path / f"part_{schema}.step")
    finally:
        Interface_Static.SetCVal_s("write.step.schema", "AP214IS")
    assert header in path.read_text()[:2000]
    assert io_step.count_step_faces(path) == io_step.count_step_faces(PART)
    ours = io_step.load_step_face(path, FLOOR).surface
    theirs = io_step.load_step_face(PART, FLOOR).surface
    assert ours.control_points.tobytes() == theirs.control_points.tobytes()
    assert ours.weights.tobytes() == theirs.weights.tobytes()
    kinds = [io_step.load_step_face(path, i).kind for i in range(15)]
    assert kinds == [io_step.load_step_face(PART, i).kind for i in range(15)]
