"""Faces of a STEP or IGES model as check surfaces (obstacles tessellated by OpenCascade).

The oracles are OpenCascade's own: its distance between shapes
(``BRepExtrema_DistShapeShape``) for the mesh vertices, its evaluation of each
face (``BRepAdaptor_Surface`` inside the face by ``BRepClass_FaceClassifier``)
for the face points the mesh must come within the tolerance of, and a closed
form (a cylinder's volume) for the orientation of the triangles.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import trimesh
import yaml
from occ_helpers import quiet, write_step
from OCP.BRep import BRep_Builder
from OCP.BRepAdaptor import BRepAdaptor_Surface
from OCP.BRepBuilderAPI import BRepBuilderAPI_MakeFace, BRepBuilderAPI_MakeVertex
from OCP.BRepClass import BRepClass_FaceClassifier
from OCP.BRepExtrema import BRepExtrema_DistShapeShape
from OCP.BRepPrimAPI import BRepPrimAPI_MakeBox, BRepPrimAPI_MakeCylinder
from OCP.BRepTools import BRepTools
from OCP.collections import Array2_gp_Pnt
from OCP.Geom import Geom_BSplineSurface
from OCP.GeomAPI import GeomAPI_PointsToBSplineSurface
from OCP.gp import gp_Ax1, gp_Ax2, gp_Dir, gp_Pnt, gp_Pnt2d, gp_Trsf, gp_Vec
from OCP.IGESControl import IGESControl_Writer
from OCP.TopAbs import TopAbs_FACE, TopAbs_IN, TopAbs_ON
from OCP.TopExp import TopExp_Explorer
from OCP.TopLoc import TopLoc_Location
from OCP.TopoDS import TopoDS, TopoDS_Compound

from sculptcam.cli import main
from sculptcam.errors import InputError
from sculptcam.geometry.check_surfaces import (
    DEFAULT_TOLERANCE,
    CheckSurfaces,
    load_check_surfaces,
    tessellate,
)
from sculptcam.geometry.io_iges import iges_face_entity, occ_iges_faces
from sculptcam.geometry.io_step import read_step
from sculptcam.job import load_job

#: mm: how far a mesh vertex may be from its face (OpenCascade evaluates the surface
#: at the node; the distance tool's own accuracy is far below this)
ON_FACE = 1e-7


def _compound(*shapes):
    builder = BRep_Builder()
    compound = TopoDS_Compound()
    builder.MakeCompound(compound)
    for shape in shapes:
        builder.Add(compound, shape)
    return compound


def _faces(shape) -> list:
    out = []
    explorer = TopExp_Explorer(shape, TopAbs_FACE)
    while explorer.More():
        out.append(TopoDS.Face(explorer.Current()))
        explorer.Next()
    return out


def _bspline_face(x0=0.0, y0=0.0, size=(40.0, 30.0), z0=5.0):
    """A doubly curved bicubic patch over [x0, x0 + a] × [y0, y0 + b]."""
    a, b = size
    n, m = 7, 6
    poles = Array2_gp_Pnt(1, n, 1, m)
    for i in range(n):
        for j in range(m):
            x, y = x0 + a * i / (n - 1), y0 + b * j / (m - 1)
            z = z0 + 2.0 * math.sin(math.pi * i / (n - 1)) * math.cos(1.3 * j / (m - 1))
            poles.SetValue(i + 1, j + 1, gp_Pnt(x, y, z))
    surface = GeomAPI_PointsToBSplineSurface(poles, 3, 3).Surface()
    assert isinstance(surface, Geom_BSplineSurface)
    return BRepBuilderAPI_MakeFace(surface, 1e-7).Face()


def _cylinder(radius=5.0, height=10.0):
    axis = gp_Ax2(gp_Pnt(0, 0, 0), gp_Dir(0, 0, 1))
    return BRepPrimAPI_MakeCylinder(axis, radius, height).Shape()


def _face_points(face, n=25) -> np.ndarray:
    """Points of the face by OpenCascade's evaluation: an n × n grid over its parameter
    box, the points the face classifier puts inside or on the face."""
    umin, umax, vmin, vmax = BRepTools.UVBounds_s(face)
    surface = BRepAdaptor_Surface(face)
    points = []
    for u in np.linspace(umin, umax, n):
        for v in np.linspace(vmin, vmax, n):
            state = BRepClass_FaceClassifier(face, gp_Pnt2d(u, v), 1e-9).State()
            if state in (TopAbs_IN, TopAbs_ON):
                p = surface.Value(u, v)
                points.append((p.X(), p.Y(), p.Z()))
    return np.array(points)


def _distance_to_mesh(points, vertices, triangles, tolerance) -> np.ndarray:
    """Distance from each point to the triangle mesh (trimesh's closest point on
    triangles), over every triangle whose centroid is near enough to hold the nearest
    point within 2 × tolerance; inf where none is."""
    from scipy.spatial import cKDTree

    corners = vertices[triangles]
    centroids = corners.mean(axis=1)
    reach = float(np.linalg.norm(corners - centroids[:, None], axis=2).max()) + 2 * tolerance
    tree = cKDTree(centroids)
    out = np.full(len(points), np.inf)
    for i, near in enumerate(tree.query_ball_point(points, reach)):
        if near:
            closest = trimesh.triangles.closest_point(
                corners[near], np.repeat(points[i : i + 1], len(near), axis=0)
            )
            out[i] = float(np.linalg.norm(closest - points[i], axis=1).min())
    return out


def _distance_to_shape(points, shape) -> np.ndarray:
    out = []
    for p in points:
        vertex = BRepBuilderAPI_MakeVertex(gp_Pnt(*map(float, p))).Vertex()
        dist = BRepExtrema_DistShapeShape(vertex, shape)
        assert dist.IsDone()
        out.append(dist.Value())
    return np.array(out)


@pytest.mark.parametrize("tolerance", [0.05, DEFAULT_TOLERANCE])
def test_vertices_on_the_faces_and_faces_within_the_tolerance(tolerance):
    """A cylinder (a periodic face and two discs) and a B-spline patch: every vertex is
    on the faces (1e-7 mm), every sampled face point within the tolerance of the mesh."""
    faces = _faces(_cylinder()) + [_bspline_face(x0=20.0)]
    vertices, triangles, empty = tessellate(faces, tolerance)
    assert not empty and len(triangles) > 0
    shape = _compound(*faces)
    step = max(1, len(vertices) // 400)  # the distance tool takes ~1 ms per vertex
    assert _distance_to_shape(vertices[::step], shape).max() <= ON_FACE
    for face in faces:
        points = _face_points(face)
        assert len(points) > 100
        assert _distance_to_mesh(points, vertices, triangles, tolerance).max() <= tolerance


def test_a_finer_tolerance_gives_a_closer_mesh():
    """On the curved patch the mesh's largest distance to the face points follows the
    tolerance down (so the tessellation is remade, not a finer one reused)."""
    face = _bspline_face()
    points = _face_points(face)
    worst = {}
    for tolerance in (0.1, 0.01, 0.1):
        vertices, triangles, _ = tessellate([face], tolerance)
        worst.setdefault(tolerance, []).append(
            _distance_to_mesh(points, vertices, triangles, tolerance).max()
        )
    assert worst[0.1][0] == worst[0.1][1]  # the same mesh again: nothing left on the face
    assert worst[0.01][0] < worst[0.1][0] / 3


def test_locations_applied_and_orientation_respected():
    """A located (rotated, moved) solid tessellates onto its moved faces (not the faces
    where they stand without their location), within the tolerance of every point of
    them, and a closed solid's triangles face outward: the merged mesh's signed volume
    is the cylinder's, +π r² h (within the chords' sagitta)."""
    radius, height = 5.0, 10.0
    solid = _cylinder(radius, height)
    trsf = gp_Trsf()
    trsf.SetRotation(gp_Ax1(gp_Pnt(1, 2, 3), gp_Dir(1, 1, 0)), 0.7)
    moved_trsf = gp_Trsf()
    moved_trsf.SetTranslation(gp_Vec(10, -4, 2))
    trsf = moved_trsf.Multiplied(trsf)
    moved = solid.Moved(TopLoc_Location(trsf))
    v0, t0, _ = tessellate(_faces(solid), DEFAULT_TOLERANCE)
    v1, t1, _ = tessellate(_faces(moved), DEFAULT_TOLERANCE)
    assert _distance_to_shape(v1[::3], moved).max() <= ON_FACE
    assert np.median(_distance_to_shape(v1[::3], solid)) > 1.0  # the two cross
    for face in _faces(moved):
        points = _face_points(face, 15)
        assert _distance_to_mesh(points, v1, t1, DEFAULT_TOLERANCE).max() <= DEFAULT_TOLERANCE
    for vertices, triangles in ((v0, t0), (v1, t1)):
        mesh = trimesh.Trimesh(vertices, triangles, process=True)
        assert mesh.is_watertight
        exact = math.pi * radius**2 * height
        assert mesh.volume == pytest.approx(exact, rel=5e-3)
        assert mesh.volume < exact  # chords inside a convex solid


# ----------------------------------------------------------------------------- jobs

#: the machined patch spans x ∈ [0, 40]; the block stands beside it, x ∈ [44, 54], and
#: rises above the patch, so a tool leaning toward it from near x = 40 meets it
BLOCK = ((44.0, -5.0, 0.0), (54.0, 35.0, 30.0))


@pytest.fixture(scope="module")
def part(tmp_path_factory) -> Path:
    """A STEP file: face 0 the B-spline patch to machine, faces 1 to 6 a block beside it."""
    lo, hi = BLOCK
    block = BRepPrimAPI_MakeBox(gp_Pnt(*lo), gp_Pnt(*hi)).Shape()
    path = tmp_path_factory.mktemp("part") / "part.step"
    write_step(_compound(_bspline_face(), block), path)
    assert len(read_step(path).faces) == 7
    return path


@pytest.fixture(scope="module")
def part_iges(part, tmp_path_factory) -> Path:
    """The same part written as IGES by OpenCascade (trimmed surfaces, entity 144)."""
    quiet()
    writer = IGESControl_Writer("MM", 0)
    writer.AddShape(read_step(part).shape)
    writer.ComputeModel()
    path = tmp_path_factory.mktemp("iges") / "part.igs"
    assert writer.Write(str(path))
    return path


def _job(folder: Path, part: Path, obstacles, **extra) -> Path:
    data = {
        "name": "t",
        "surface": {"file": str(part), "face": 0, "normal": "auto",
                    "domain": {"u": [0.5, 1.0], "v": [0.3, 0.7]}},
        "obstacles": obstacles,
        "cutter": {"radius": 3.0, "corner_radius": 1.0, "length": 20.0,
                   "holder": [{"radius": 6.0, "length": 20.0}]},
        "tolerances": {"profile": 0.05, "scallop": 0.05},
        "sampling": {"u": 5, "v": 3},
        "amap": {"theta_bins": 12, "lambda_step": 6.0, "max_tilt": 60.0},
        "machine": "xyzac-trt",
        "output": "out",
        **extra,
    }  # fmt: skip
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / "job.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def _run(capsys, *args):
    rc = main(list(args))
    out, err = capsys.readouterr()
    return rc, out, err


def test_rest_leaves_out_the_machined_face(part, part_iges, tmp_path):
    """``faces: rest`` is the block's six faces when the patch is the job's surface, all
    seven faces of another file; the mesh holds exactly the block's faces."""
    job = load_job(_job(tmp_path, part, [{"file": str(part), "faces": "rest"}]))
    (entry,) = job.obstacles
    assert isinstance(entry, CheckSurfaces) and entry.machined == 0
    mesh = load_check_surfaces(entry)
    lo, hi = BLOCK
    assert np.allclose(mesh.bounds, [lo, hi], atol=1e-9)  # no vertex of the patch
    assert np.allclose(mesh.area, 2 * (10 * 40 + 10 * 30 + 40 * 30), rtol=1e-12)
    other = CheckSurfaces(part_iges, "rest")
    whole = load_check_surfaces(other)  # a file the job's surface is not in: every face
    one = load_check_surfaces(CheckSurfaces(part_iges, (0,)))
    others = load_check_surfaces(CheckSurfaces(part_iges, (1, 2, 3, 4, 5, 6)))
    assert len(whole.faces) == len(one.faces) + len(others.faces)
    assert whole.bounds[0][0] == pytest.approx(0.0, abs=1e-6)


def test_iges_faces_are_the_step_faces(part, part_iges):
    """OpenCascade's faces of the IGES file, in sculptcam's IGES numbering, tessellate to
    the STEP file's block within the IGES file's precision (10 digits), and the rest of
    an IGES job's surface (faces on entity-128 surface 0) is the block."""
    assert len(occ_iges_faces(part_iges)) == 7
    step = load_check_surfaces(CheckSurfaces(part, (1, 2, 3, 4, 5, 6)))
    iges = load_check_surfaces(CheckSurfaces(part_iges, "rest", machined=0))
    assert np.allclose(iges.bounds, step.bounds, atol=1e-6)
    assert iges.area == pytest.approx(step.area, rel=1e-9)
    (index,) = [i for i in range(7) if iges_face_entity(part_iges, i)[1] == 0]
    patch = load_check_surfaces(CheckSurfaces(part_iges, (index,)))
    assert _distance_to_shape(patch.vertices[::9], read_step(part).faces[0]).max() <= 1e-6


def test_step_obstacle_is_seen_and_the_same_as_its_stl(part, tmp_path, capsys):
    """validate reads the STEP obstacle; the A-map blocks postures by it (against the job
    without it) and is the A-map of the same tessellation written as STL, bit for bit."""
    step_job = _job(tmp_path / "step", part, [{"file": str(part), "faces": "rest"}])
    rc, out, err = _run(capsys, "validate", str(step_job), "--json", "-q")
    assert rc == 0, err
    info = json.loads(out)
    mesh = load_check_surfaces(load_job(step_job).obstacles[0])
    assert info["obstacles"] == [{"file": str(part), "triangles": len(mesh.faces)}]
    stl = tmp_path / "block.stl"
    stl.write_bytes(mesh.export(file_type="stl"))
    stl_job = _job(tmp_path / "stl", part, [str(stl)])
    free_job = _job(tmp_path / "free", part, [])
    maps = {}
    for name, job in (("step", step_job), ("stl", stl_job), ("free", free_job)):
        rc, _, err = _run(capsys, "amap", str(job), "--workers", "1", "-q", "--json")
        assert rc == 0, err
        with np.load(job.parent / "out" / "amap.npz") as z:
            maps[name] = {k: z[k] for k in z.files if k != "meta"}
    for key, value in maps["step"].items():
        assert np.array_equal(value, maps["stl"][key], equal_nan=True), key
    step = np.unpackbits(maps["step"]["feasible"], axis=-1).astype(bool)
    free = np.unpackbits(maps["free"]["feasible"], axis=-1).astype(bool)
    assert not (step & ~free).any()  # an obstacle only takes postures away
    assert (free & ~step).sum() > 0  # and the block takes some


def test_the_key_follows_the_selection(part, tmp_path):
    """The A-map's key changes with the faces and the tolerance, not only the file."""
    from sculptcam.pipeline.artifacts import stage_keys

    keys = set()
    entries = ({"file": str(part), "faces": "rest"}, {"file": str(part), "faces": [1, 2]},
               {"file": str(part), "faces": "rest", "tolerance": 0.02})  # fmt: skip
    for k, entry in enumerate(entries):
        keys.add(stage_keys(load_job(_job(tmp_path / str(k), part, [entry])))["amap"])
    assert len(keys) == 3


def _one_line(capsys, job, field, problem):
    rc, out, err = _run(capsys, "validate", str(job))
    assert rc == 2 and out == "", err
    assert len(err.strip().splitlines()) == 1, err
    assert field in err and problem in err, err
    return err


@pytest.mark.parametrize(("entry", "field", "problem"), [
    ({"faces": [1, 7]}, "obstacles[0].faces[1]", "face 7 out of range: part.step has 7 faces"),
    ({"faces": [0, 2]}, "obstacles[0].faces[0]", "is the job's machined surface"),
    ({"faces": "all"}, "obstacles[0].faces", "expected rest or a non-empty list"),
    ({"faces": [1, 2.5]}, "obstacles[0].faces", "expected rest or a non-empty list"),
    ({"faces": []}, "obstacles[0].faces", "expected rest or a non-empty list"),
    ({"faces": [True]}, "obstacles[0].faces", "expected rest or a non-empty list"),
    ({"faces": [2, 2]}, "obstacles[0].faces", "face 2 is listed twice"),
    ({}, "obstacles[0].faces", "missing required field"),
    ({"faces": "rest", "tolerance": 0}, "obstacles[0].tolerance", "must be > 0"),
    ({"faces": "rest", "tolerance": -0.01}, "obstacles[0].tolerance", "must be > 0"),
    ({"faces": "rest", "colour": 1}, "obstacles[0].colour", "unknown key"),
])  # fmt: skip
def test_bad_selections(part, tmp_path, capsys, entry, field, problem):
    job = _job(tmp_path, part, [{"file": str(part), **entry}])
    err = _one_line(capsys, job, field, problem)
    assert str(job) in err


def test_rest_leaving_no_face(tmp_path, capsys):
    """A file whose only face is the machined one has no rest."""
    path = write_step(_bspline_face(), tmp_path / "patch.step")
    job = _job(tmp_path, path, [{"file": str(path), "faces": "rest"}])
    _one_line(capsys, job, "obstacles[0].faces", "rest leaves no face: patch.step has 1 face")


def test_unreadable_and_wrong_files(part, tmp_path, capsys):
    """A file OpenCascade cannot read names that file; a mesh or a missing file named as
    check surfaces names the job's field."""
    bad = tmp_path / "bad.step"
    bad.write_text("ISO-10303-21;\nHEADER;\nnot step at all\n")
    job = _job(tmp_path, part, [{"file": str(bad), "faces": "rest"}])
    err = _one_line(capsys, job, "(file)", "OpenCascade cannot read it as STEP")
    assert f"{bad}: (file)" in err
    bad_iges = tmp_path / "bad.igs"
    bad_iges.write_text("not an IGES file\n")
    job = _job(tmp_path, part, [{"file": str(bad_iges), "faces": [0]}])
    err = _one_line(capsys, job, str(bad_iges), "")
    stl = tmp_path / "x.stl"
    trimesh.creation.box().export(stl)
    job = _job(tmp_path, part, [{"file": str(stl), "faces": "rest"}])
    _one_line(capsys, job, "obstacles[0].file", "check surfaces come from a STEP or IGES file")
    job = _job(tmp_path, part, [{"file": "gone.step", "faces": "rest"}])
    _one_line(capsys, job, "obstacles[0].file", "file not found")
    with pytest.raises(InputError, match="cannot read it as STEP"):
        load_check_surfaces(CheckSurfaces(bad, "rest"))
