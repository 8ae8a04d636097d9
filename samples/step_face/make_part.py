"""Build the STEP sample: a rational B-spline floor between two walls, one wall drilled.

Run from anywhere: ``python samples/step_face/make_part.py`` (needs the ``step``
extra, OpenCascade's ``OCP``). Writes ``part.step`` and ``walls.stl`` (the two
walls tessellated to 0.05 mm, the job's obstacle) beside this script;
deterministic.

The floor is a bicubic rational B-spline face over x ∈ [0, 60], y ∈ [0, 40] mm
(6 × 5 control points, interior knots u 0.45, 0.75 and v 0.6, weights between 0.85 and
1.25) whose heights rise from about 8 to 15 mm in a saddle. It is extruded 12 mm
down into a block; two walls (x ∈ [0, 60], y ∈ [−6, 0] and [40, 46], up to z =
28) stand on its long sides, and the wall at y = 40 has a hole of radius 3 mm
through it along y at x = 30, z = 22. The floor face stays untrimmed (its
boundary is its parameter rectangle): ``job.yaml`` machines it. The walls'
inner faces are planes trimmed by the floor's edge curves, the drilled wall's
faces have the hole as an inner loop, and the hole is a cylinder.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import trimesh
from OCP.BRep import BRep_Tool
from OCP.BRepAlgoAPI import BRepAlgoAPI_Cut, BRepAlgoAPI_Fuse
from OCP.BRepBuilderAPI import BRepBuilderAPI_MakeFace
from OCP.BRepMesh import BRepMesh_IncrementalMesh
from OCP.BRepPrimAPI import BRepPrimAPI_MakeBox, BRepPrimAPI_MakeCylinder, BRepPrimAPI_MakePrism
from OCP.collections import Array1_double, Array1_int, Array2_double, Array2_gp_Pnt
from OCP.Geom import Geom_BSplineSurface
from OCP.gp import gp_Ax2, gp_Dir, gp_Pnt, gp_Vec
from OCP.IFSelect import IFSelect_RetDone
from OCP.Interface import Interface_Static
from OCP.Message import Message
from OCP.ShapeUpgrade import ShapeUpgrade_UnifySameDomain
from OCP.STEPControl import STEPControl_AsIs, STEPControl_Writer
from OCP.TopAbs import TopAbs_FACE, TopAbs_REVERSED
from OCP.TopExp import TopExp_Explorer
from OCP.TopLoc import TopLoc_Location
from OCP.TopoDS import TopoDS

HERE = Path(__file__).resolve().parent
LENGTH, WIDTH = 60.0, 40.0  # floor: x ∈ [0, LENGTH], y ∈ [0, WIDTH]
DEPTH = 12.0  # the block under the floor
WALL, WALL_TOP = 6.0, 28.0  # wall thickness, wall top z
HOLE = (30.0, 22.0, 3.0)  # hole through the y = WIDTH wall: x, z, radius


def floor_surface() -> Geom_BSplineSurface:
    """The floor: bicubic, 6 × 5 poles, knots u (0, 0.45, 0.75, 1), v (0, 0.6, 1), rational."""
    nu, nv = 6, 5
    poles = Array2_gp_Pnt(1, nu, 1, nv)
    weights = Array2_double(1, nu, 1, nv)
    for i in range(nu):
        for j in range(nv):
            x = LENGTH * i / (nu - 1)
            y = WIDTH * j / (nv - 1)
            s, t = 2.0 * i / (nu - 1) - 1.0, 2.0 * j / (nv - 1) - 1.0
            z = 11.0 + 2.5 * s * s - 2.0 * t * t + 0.8 * s * t + 0.6 * (i == 2) * (j == 3)
            poles.SetValue(i + 1, j + 1, gp_Pnt(x, y, z))
            weights.SetValue(i + 1, j + 1, 1.0 + 0.25 * ((i + 2 * j) % 3 - 0.6) / 1.4)
    uk, um = Array1_double(1, 4), Array1_int(1, 4)
    vk, vm = Array1_double(1, 3), Array1_int(1, 3)
    for k, (a, b) in enumerate(((0.0, 4), (0.45, 1), (0.75, 1), (1.0, 4)), start=1):
        uk.SetValue(k, a)
        um.SetValue(k, b)
    for k, (a, b) in enumerate(((0.0, 4), (0.6, 1), (1.0, 4)), start=1):
        vk.SetValue(k, a)
        vm.SetValue(k, b)
    return Geom_BSplineSurface(poles, weights, uk, vk, um, vm, 3, 3)


def _hole():
    x, z, r = HOLE
    axis = gp_Ax2(gp_Pnt(x, WIDTH - 1.0, z), gp_Dir(0.0, 1.0, 0.0))
    return BRepPrimAPI_MakeCylinder(axis, r, WALL + 2.0).Shape()


def build_walls():
    """The two walls with the hole, as one shape."""
    bottom = 8.0 - DEPTH - 1.0  # below the block's lowest point
    left, right = (
        BRepPrimAPI_MakeBox(gp_Pnt(0.0, y0, bottom), LENGTH, WALL, WALL_TOP - bottom).Shape()
        for y0 in (-WALL, WIDTH)
    )
    return BRepAlgoAPI_Cut(BRepAlgoAPI_Fuse(left, right).Shape(), _hole()).Shape()


def build_part():
    """The solid (a TopoDS_Shape): the floor's block fused with the walls."""
    face = BRepBuilderAPI_MakeFace(floor_surface(), 1e-7).Face()
    block = BRepPrimAPI_MakePrism(face, gp_Vec(0.0, 0.0, -DEPTH)).Shape()
    part = BRepAlgoAPI_Fuse(block, build_walls()).Shape()
    unify = ShapeUpgrade_UnifySameDomain(part, True, True, True)
    unify.Build()
    return unify.Shape()


def write_mesh(shape, path: Path, deflection: float = 0.05) -> None:
    """Tessellate ``shape`` (chordal deflection in mm) and write it as a binary STL."""
    BRepMesh_IncrementalMesh(shape, deflection, False, 0.2, False)
    vertices, triangles = [], []
    explorer = TopExp_Explorer(shape, TopAbs_FACE)
    while explorer.More():
        face = TopoDS.Face(explorer.Current())
        location = TopLoc_Location()
        mesh = BRep_Tool.Triangulation_s(face, location)
        trsf = location.Transformation()
        base = len(vertices)
        for i in range(1, mesh.NbNodes() + 1):
            p = mesh.Node(i).Transformed(trsf)
            vertices.append((p.X(), p.Y(), p.Z()))
        for i in range(1, mesh.NbTriangles() + 1):
            a, b, c = mesh.Triangle(i).Get()
            if face.Orientation() == TopAbs_REVERSED:
                a, b = b, a
            triangles.append((base + a - 1, base + b - 1, base + c - 1))
        explorer.Next()
    mesh = trimesh.Trimesh(np.array(vertices), np.array(triangles), process=True)
    path.write_bytes(mesh.export(file_type="stl"))


def write_step(shape, path: Path) -> None:
    """Write ``shape`` as an AP214 STEP file in millimetres."""
    Interface_Static.SetCVal_s("write.step.schema", "AP214IS")
    Interface_Static.SetCVal_s("write.step.unit", "MM")
    writer = STEPControl_Writer()
    writer.Transfer(shape, STEPControl_AsIs)
    if writer.Write(str(path)) != IFSelect_RetDone:
        raise SystemExit(f"cannot write {path}")
    # the header's time stamp, fixed so that the file is the same on every run
    text = re.sub(r"FILE_NAME\('([^']*)','[^']*'", r"FILE_NAME('\1','2000-01-01T00:00:00'",
                  path.read_text(), count=1)  # fmt: skip
    path.write_text(text)


def main() -> None:
    messenger = Message.DefaultMessenger_s()
    for printer in list(messenger.Printers()):
        messenger.RemovePrinter(printer)
    write_step(build_part(), HERE / "part.step")
    write_mesh(build_walls(), HERE / "walls.stl")


if __name__ == "__main__":
    main()
