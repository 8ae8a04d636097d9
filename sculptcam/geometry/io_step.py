"""STEP faces (AP203, AP214, AP242) through OpenCascade, as NURBS surfaces with trims.

Needs the ``step`` extra (``pip install 'sculptcam[step]'``: OpenCascade's
``OCP`` wheel, ``cadquery-ocp-novtk`` 8); without it every call is an
`InputError` saying so.

What is read
------------
OpenCascade's STEP reader transfers every root of the file into one shape,
in millimetres whatever unit the file states (the reader converts). The
faces are numbered from 0 in the order OpenCascade's topology explorer first
meets them (a face shared by two shells counts once); ``sculptcam faces FILE``
lists them, and a job names one by ``surface.face``.

Each face (`load_step_face`) becomes a `CadFace`:

- **surface**: a B-spline face's surface is taken as it is (poles, weights,
  knots with their multiplicities; a periodic one made non-periodic and
  clamped at its bounds, which changes nothing of its points). Any other
  surface — plane, cylinder, cone, sphere, torus, surface of revolution or
  extrusion, offset, Bézier — goes
  through OpenCascade's NURBS conversion of the face
  (``BRepBuilderAPI_NurbsConvert``), which also recomputes the face's
  parameter-space curves on the new surface. The conversion error is
  *measured*: the largest distance from a `ERROR_GRID`² grid of points of the
  converted surface to the file's own surface (OpenCascade's projection) and
  the largest angle between the two normals there, each times `ERROR_MARGIN`
  for the points between the grid's, are stated in ``CadFace.conversion_error``
  and ``CadFace.normal_error``. Conversions of the elementary
  surfaces are exact (rational) up to rounding; a face whose error exceeds
  `CONVERSION_TOL` is refused when it is taken as a surface to machine.
  The surface is then restricted (exactly, by knot insertion) to the
  parameter box of its loops.
- **loops**: every wire of the face, the outer one first
  (``BRepTools::OuterWire``), each edge's curve on the face converted to a
  2-D rational B-spline (exact for lines and circles), oriented as the wire
  runs. They are in the parameter space of the returned surface.
- **name** of the STEP face entity where the file gives it one, and the face's
  **colour** where the file gives one (the face's own, else its solid's), as the
  file's sRGB components in [0, 1].

Every problem is an `InputError` naming the file and the field: ``(file)``
for a file OpenCascade cannot read or that holds no face, ``face`` (or
``faces[i]``) for an index out of range or a face that cannot be converted.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

from sculptcam.errors import InputError
from sculptcam.geometry.faces import CadFace, TrimCurve, TrimLoop, fit_domain
from sculptcam.geometry.surface import NurbsSurface, SurfaceFieldError

#: mm: the largest conversion error a face taken as a surface to machine may have
CONVERSION_TOL = 1e-6
#: points per side of the grid the conversion error is measured on
ERROR_GRID = 13
#: the stated conversion errors are the largest found on that grid times this factor,
#: for the points between the grid's
ERROR_MARGIN = 2.0

_KINDS = {
    "GeomAbs_Plane": "plane",
    "GeomAbs_Cylinder": "cylinder",
    "GeomAbs_Cone": "cone",
    "GeomAbs_Sphere": "sphere",
    "GeomAbs_Torus": "torus",
    "GeomAbs_BezierSurface": "bezier",
    "GeomAbs_BSplineSurface": "bspline",
    "GeomAbs_SurfaceOfRevolution": "revolution",
    "GeomAbs_SurfaceOfExtrusion": "extrusion",
    "GeomAbs_OffsetSurface": "offset",
    "GeomAbs_OtherSurface": "other",
}


def _ocp(path):
    """Import OpenCascade (quietly: its console printers removed), or say how to get it."""
    try:
        import OCP  # noqa: F401
        from OCP.Message import Message
    except ImportError as exc:
        raise InputError(
            "reading STEP needs OpenCascade: pip install 'sculptcam[step]' "
            f"(cadquery-ocp-novtk; {exc})",
            path,
            "(file)",
        ) from exc
    messenger = Message.DefaultMessenger_s()
    for printer in list(messenger.Printers()):
        messenger.RemovePrinter(printer)


@dataclass(frozen=True)
class StepFaceInfo:
    """What `sculptcam faces` lists for one face, measured by OpenCascade.

    Attributes
    ----------
    index : int
    kind : str (see `CadFace.kind`)
    area : float, mm²
    bbox : (2, 3) float, mm: min and max corners
    loops : int, the face's wires
    reversed : bool, the face's outward side is −Su × Sv of its surface
    name, colour : as in `CadFace`
    """

    index: int
    kind: str
    area: float
    bbox: np.ndarray
    loops: int
    reversed: bool
    name: str | None
    colour: tuple[float, float, float] | None


class _Model:
    """A read STEP file: its faces, names and colours (OpenCascade objects).

    Read once by OpenCascade's XDE reader, which keeps the file's colours and names
    on the very shapes it returns.
    """

    def __init__(self, path: Path):
        from OCP.IFSelect import IFSelect_RetDone
        from OCP.STEPCAFControl import STEPCAFControl_Reader
        from OCP.TCollection import TCollection_ExtendedString
        from OCP.TDocStd import TDocStd_Document
        from OCP.TopAbs import TopAbs_FACE
        from OCP.TopExp import TopExp_Explorer
        from OCP.TopoDS import TopoDS
        from OCP.XCAFDoc import XCAFDoc_DocumentTool

        self.path = path
        reader = STEPCAFControl_Reader()
        reader.SetColorMode(True)
        reader.SetNameMode(True)
        status = reader.ReadFile(str(path))
        if status != IFSelect_RetDone:
            raise InputError(f"OpenCascade cannot read it as STEP ({status.name})", path, "(file)")
        doc = TDocStd_Document(TCollection_ExtendedString("XmlXCAF"))
        if not reader.Transfer(doc):
            raise InputError("OpenCascade cannot transfer the file's shapes", path, "(file)")
        self.shapes = XCAFDoc_DocumentTool.ShapeTool_s(doc.Main())
        self.colour_tool = XCAFDoc_DocumentTool.ColorTool_s(doc.Main())
        self.doc = doc  # the tools live in it
        self.shape = self.shapes.GetOneShape()
        faces = []
        explorer = TopExp_Explorer(self.shape, TopAbs_FACE)
        seen: dict[int, list] = {}
        while explorer.More():
            face = TopoDS.Face(explorer.Current())
            bucket = seen.setdefault(hash(face), [])
            if not any(face.IsSame(f) for f in bucket):
                bucket.append(face)
                faces.append(face)
            explorer.Next()
        if not faces:
            raise InputError("the STEP file holds no face", path, "(file)")
        self.faces = faces
        self.converted: dict[int, CadFace] = {}
        transfer = reader.ChangeReader().WS().TransferReader()
        self.names = [_entity_name(transfer, f) for f in faces]
        self.colours = [self._colour(f) for f in faces]

    def _colour(self, face):
        """The face's surface (or generic) colour, else its solid's, as the file's sRGB."""
        from OCP.Quantity import Quantity_Color, Quantity_TOC_sRGB
        from OCP.TDF import TDF_Label
        from OCP.XCAFDoc import XCAFDoc_ColorGen, XCAFDoc_ColorSurf, XCAFDoc_ColorTool

        colour = Quantity_Color()
        kinds = (XCAFDoc_ColorSurf, XCAFDoc_ColorGen)
        found = any(self.colour_tool.GetColor(face, kind, colour) for kind in kinds)
        if not found:
            label = TDF_Label()
            if self.shapes.Search(face, label, True, True, True):
                found = any(XCAFDoc_ColorTool.GetColor_s(label, kind, colour) for kind in kinds)
        if not found:
            return None
        return tuple(round(float(c), 6) for c in colour.Values(Quantity_TOC_sRGB))


def _entity_name(transfer, face) -> str | None:
    """The name of the STEP entity a face came from, if it has a non-empty one."""
    item = transfer.EntityFromShapeResult(face, 1)
    if item is None or not hasattr(item, "Name"):
        return None
    name = item.Name()
    text = name.ToCString() if name is not None else ""
    return text or None


@lru_cache(maxsize=4)
def _read_cached(path: str, stamp: tuple) -> _Model:
    return _Model(Path(path))


def read_step(path) -> _Model:
    """Read a STEP file once per process (again when its size or time changes)."""
    path = Path(path)
    _ocp(path)
    try:
        st = os.stat(path)
    except OSError as exc:
        raise InputError(f"cannot read: {exc.strerror}", path, "(file)") from exc
    if not path.is_file():
        raise InputError("not a file", path, "(file)")
    try:
        with open(path, "rb") as fh:
            fh.read(1)
    except OSError as exc:
        raise InputError(f"cannot read: {exc.strerror}", path, "(file)") from exc
    return _read_cached(str(path.resolve()), (st.st_size, st.st_mtime_ns))


def _pick(model: _Model, index, field: str):
    n = len(model.faces)
    if isinstance(index, bool) or not isinstance(index, int) or not 0 <= index < n:
        raise InputError(
            f"out of range: the file has {n} face{'s' if n != 1 else ''} (0 to {n - 1}), "
            f"got {index!r}",
            model.path,
            field,
        )
    return model.faces[index]


def _kind(face) -> str:
    from OCP.BRepAdaptor import BRepAdaptor_Surface

    return _KINDS.get(BRepAdaptor_Surface(face).GetType().name, "other")


def _wires(face) -> list:
    """The face's wires, the outer one first."""
    from OCP.BRepTools import BRepTools
    from OCP.TopAbs import TopAbs_WIRE
    from OCP.TopExp import TopExp_Explorer
    from OCP.TopoDS import TopoDS

    outer = BRepTools.OuterWire_s(face)
    wires = [outer] if not outer.IsNull() else []
    explorer = TopExp_Explorer(face, TopAbs_WIRE)
    while explorer.More():
        wire = TopoDS.Wire(explorer.Current())
        if not any(wire.IsSame(w) for w in wires):
            wires.append(wire)
        explorer.Next()
    return wires


def face_info(path, index: int) -> StepFaceInfo:
    """Type, area, bounding box and loop count of one face, by OpenCascade (its default
    surface integration: within about 1e-4 of the area on the faces of the tests; its
    adaptive one can be further off)."""
    from OCP.Bnd import Bnd_Box
    from OCP.BRepBndLib import BRepBndLib
    from OCP.BRepGProp import BRepGProp
    from OCP.GProp import GProp_GProps
    from OCP.TopAbs import TopAbs_REVERSED

    model = read_step(path)
    face = _pick(model, index, "face")
    props = GProp_GProps()
    BRepGProp.SurfaceProperties_s(face, props)
    box = Bnd_Box()
    BRepBndLib.AddOptimal_s(face, box, False, False)
    lo, hi = box.CornerMin(), box.CornerMax()
    bbox = np.array([[lo.X(), lo.Y(), lo.Z()], [hi.X(), hi.Y(), hi.Z()]])
    return StepFaceInfo(
        index=index,
        kind=_kind(face),
        area=float(props.Mass()),
        bbox=bbox,
        loops=len(_wires(face)),
        reversed=face.Orientation() == TopAbs_REVERSED,
        name=model.names[index],
        colour=model.colours[index],
    )


def count_step_faces(path) -> int:
    """Number of faces in a STEP file."""
    return len(read_step(path).faces)


def _bspline_surface(gs, path, field) -> NurbsSurface:
    """A Geom_BSplineSurface as a NurbsSurface, exactly (periodic made non-periodic)."""
    from OCP.Geom import Geom_BSplineSurface

    if gs.IsUPeriodic() or gs.IsVPeriodic():
        gs = Geom_BSplineSurface(gs)  # a copy: the file's surface stays as it is
        if gs.IsUPeriodic():
            gs.SetUNotPeriodic()
        if gs.IsVPeriodic():
            gs.SetVNotPeriodic()
        gs.Segment(*gs.Bounds())  # clamps the ends the non-periodic form leaves open
    nu, nv = gs.NbUPoles(), gs.NbVPoles()
    cp = np.empty((nu, nv, 3))
    w = np.empty((nu, nv))
    for i in range(nu):
        for j in range(nv):
            p = gs.Pole(i + 1, j + 1)
            cp[i, j] = (p.X(), p.Y(), p.Z())
            w[i, j] = gs.Weight(i + 1, j + 1)

    def flat(n, knot, mult):
        return np.repeat([knot(k) for k in range(1, n + 1)], [mult(k) for k in range(1, n + 1)])

    ku = flat(gs.NbUKnots(), gs.UKnot, gs.UMultiplicity)
    kv = flat(gs.NbVKnots(), gs.VKnot, gs.VMultiplicity)
    try:
        return NurbsSurface(gs.UDegree(), gs.VDegree(), ku, kv, cp, w)
    except SurfaceFieldError as exc:
        raise InputError(f"its B-spline surface is not one sculptcam takes: {exc}", path,
                         field) from exc  # fmt: skip


def _trim_curve(edge, face) -> TrimCurve:
    """The edge's curve on the face as a 2-D rational B-spline, oriented as in its wire."""
    from OCP.BRep import BRep_Tool
    from OCP.Geom2d import Geom2d_BSplineCurve, Geom2d_TrimmedCurve
    from OCP.Geom2dConvert import Geom2dConvert
    from OCP.TopAbs import TopAbs_REVERSED

    first, last = BRep_Tool.Range_s(edge, face)
    pcurve = BRep_Tool.CurveOnSurface_s(edge, face, first, last)
    if pcurve is None:
        raise ValueError("an edge of the face has no curve in the face's parameter space")
    bs = Geom2dConvert.CurveToBSplineCurve_s(Geom2d_TrimmedCurve(pcurve, first, last))
    bs = Geom2d_BSplineCurve(bs)  # a copy to orient
    if bs.IsPeriodic():
        bs.SetNotPeriodic()
    if edge.Orientation() == TopAbs_REVERSED:
        bs.Reverse()
    n = bs.NbPoles()
    poles = np.array([(bs.Pole(i).X(), bs.Pole(i).Y()) for i in range(1, n + 1)])
    weights = np.array([bs.Weight(i) for i in range(1, n + 1)])
    knots = np.repeat(
        [bs.Knot(k) for k in range(1, bs.NbKnots() + 1)],
        [bs.Multiplicity(k) for k in range(1, bs.NbKnots() + 1)],
    )
    return TrimCurve(bs.Degree(), knots, poles, weights)


def _loops(face) -> tuple[TrimLoop, ...]:
    from OCP.BRepTools import BRepTools_WireExplorer

    loops = []
    for k, wire in enumerate(_wires(face)):
        curves = []
        explorer = BRepTools_WireExplorer(wire, face)
        while explorer.More():
            curves.append(_trim_curve(explorer.Current(), face))
            explorer.Next()
        loops.append(TrimLoop(tuple(curves), outer=k == 0))
    return tuple(loops)


def _conversion_error(surface: NurbsSurface, original, n: int = ERROR_GRID):
    """Largest distance (mm) and normal angle (rad) between an n × n grid of ``surface``
    and the Geom surface ``original`` at the nearest points (OpenCascade's projection),
    each times `ERROR_MARGIN`."""
    from OCP.GeomAPI import GeomAPI_ProjectPointOnSurf
    from OCP.gp import gp_Pnt, gp_Vec

    s, t = np.meshgrid(np.linspace(0, 1, n), np.linspace(0, 1, n), indexing="ij")
    u, v = surface.from_normalized(s.ravel(), t.ravel())
    S, Su, Sv = surface.first_derivatives(u, v)
    ours = np.cross(Su, Sv)
    distance = angle = 0.0
    p, du, dv = gp_Pnt(), gp_Vec(), gp_Vec()
    for point, normal in zip(S, ours, strict=True):
        proj = GeomAPI_ProjectPointOnSurf(gp_Pnt(*map(float, point)), original)
        if proj.NbPoints() == 0:
            return math.inf, math.inf
        distance = max(distance, float(proj.LowerDistance()))
        a, b = proj.LowerDistanceParameters()
        original.D1(a, b, p, du, dv)
        theirs = np.cross([du.X(), du.Y(), du.Z()], [dv.X(), dv.Y(), dv.Z()])
        size = float(np.linalg.norm(theirs) * np.linalg.norm(normal))
        if size > 0:  # a pole has no normal to compare
            cos = float(np.dot(theirs, normal)) / size
            sin = float(np.linalg.norm(np.cross(theirs, normal))) / size
            angle = max(angle, math.atan2(sin, cos))
    return ERROR_MARGIN * distance, ERROR_MARGIN * angle


def load_step_face(path, index: int, field: str = "face") -> CadFace:
    """Face ``index`` of a STEP file as a NURBS surface with its trim loops.

    Parameters
    ----------
    path : path-like, a STEP file
    index : int, 0 ≤ index < `count_step_faces`
    field : str, how an error names the index (``face`` or ``faces[i]``)

    Returns
    -------
    CadFace, part frame, mm (see the module docstring)

    Raises
    ------
    InputError
        The file cannot be read, the index is out of range, or the face cannot
        be converted.
    """
    path = Path(path)
    model = read_step(path)
    face = _pick(model, index, field)
    if index not in model.converted:
        model.converted[index] = _convert(model, face, index, field, path)
    return model.converted[index]


def _convert(model: _Model, face, index: int, field: str, path: Path) -> CadFace:
    from OCP.BRep import BRep_Tool
    from OCP.BRepBuilderAPI import BRepBuilderAPI_NurbsConvert
    from OCP.Geom import Geom_BSplineSurface
    from OCP.Standard import Standard_Failure
    from OCP.TopAbs import TopAbs_REVERSED
    from OCP.TopoDS import TopoDS

    kind = _kind(face)
    where = f"{field} {index} ({kind})" if field == "face" else field
    original = BRep_Tool.Surface_s(face)
    try:
        if kind == "bspline":
            work = face
        else:
            work = TopoDS.Face(BRepBuilderAPI_NurbsConvert(face, True).Shape())
        gs = BRep_Tool.Surface_s(work)
        if not isinstance(gs, Geom_BSplineSurface):
            raise InputError(
                f"OpenCascade's NURBS conversion gave a {gs.DynamicType().Name()}, "
                "not a B-spline surface",
                path,
                where,
            )
        surface = _bspline_surface(gs, path, where)
        loops = _loops(work)
    except (Standard_Failure, ValueError) as exc:
        raise InputError(f"OpenCascade cannot convert the face: {exc}", path, where) from exc
    if not loops:
        raise InputError("the face has no boundary wire", path, where)
    for k, loop in enumerate(loops):
        gap = loop.gap()
        (u0, u1), (v0, v1) = surface.domain
        if gap > 1e-6 * max(u1 - u0, v1 - v0):
            raise InputError(
                f"trim loop {k} is not closed in parameter space (gap {gap:.3g})", path, where
            )
    periods = (
        gs.UPeriod() if gs.IsUPeriodic() else 0.0,
        gs.VPeriod() if gs.IsVPeriodic() else 0.0,
    )
    surface, loops = fit_domain(surface, loops, periods, path, where)
    error, normal_error = (0.0, 0.0) if kind == "bspline" else _conversion_error(surface, original)
    return CadFace(
        index=index,
        kind=kind,
        surface=surface,
        loops=loops,
        conversion_error=error,
        normal_error=normal_error,
        reversed=work.Orientation() == TopAbs_REVERSED,
        name=model.names[index],
        colour=model.colours[index],
    )


def machinable_face(face: CadFace, path, field: str = "face", source: str = "") -> NurbsSurface:
    """The face's surface when sculptcam can machine the face as it is, else InputError.

    Refused: a face whose conversion error exceeds `CONVERSION_TOL`, and a trimmed
    face (its loops are not its parameter rectangle): trimmed machining is not
    implemented, and the whole surface would run past the face's real edge.

    Parameters
    ----------
    face : CadFace
    path, field : the file and field the error names
    source : the CAD file's name, said in the message when ``path`` is another file
    """
    what = f"face {face.index} ({face.kind}){f' of {source}' if source else ''}"
    if not face.conversion_error <= CONVERSION_TOL:
        raise InputError(
            f"{what}: OpenCascade's NURBS conversion is off by "
            f"{face.conversion_error:.3g} mm, more than {CONVERSION_TOL:g} mm",
            path,
            field,
        )
    if face.trimmed:
        inner = len(face.loops) - 1
        why = f"{inner} inner loop{'s' if inner != 1 else ''}" if inner else (
            "its outer loop is not its parameter rectangle")  # fmt: skip
        raise InputError(
            f"{what} is trimmed ({why}); machining a trimmed face is "
            "not implemented (`sculptcam faces` marks the untrimmed ones)",
            path,
            field,
        )
    return face.surface


def load_step_surface(path, index: int = 0) -> NurbsSurface:
    """The surface of STEP face ``index`` when it can be machined (`machinable_face`)."""
    return machinable_face(load_step_face(path, index), path, "face")
