"""Check surfaces: faces of a STEP or IGES model as an obstacle mesh.

A job may name the rest of a CAD model as an obstacle,
``obstacles: [{file: part.step, faces: rest}]``, or a list of its faces,
``faces: [3, 5, 7]`` (numbered as ``sculptcam faces`` lists them). The faces
are tessellated by OpenCascade into one triangle mesh per entry, which every
check that uses an obstacle mesh then uses as it uses a mesh file (the
A-map's global collision, the post-processor's links, the verification).

The tessellation
----------------
The chosen faces are gathered into one compound and copied (so the model that
`io_step.read_step` keeps is never meshed in place, and a finer mesh left on
it cannot stand in for the one asked for), then meshed by
``BRepMesh_IncrementalMesh`` with the entry's linear deflection
(``tolerance``, mm, absolute) and an angular deflection of
`ANGULAR_DEFLECTION`, serially. Each face's triangulation
(``BRep_Tool.Triangulation``) is taken with the face's location applied, and
its triangles turned round where the face is reversed in its shell, so every
triangle's normal points out of the solid. Faces that share an edge in the
file (a STEP shell) meet at the same points along it; IGES faces are read one
by one and are meshed each along its own boundary.

Every vertex lies on its face (OpenCascade evaluates the surface at the
node); every point of a face is within ``tolerance`` of the mesh (the linear
deflection bounds the chord error; `tests/test_step_obstacles.py` measures
both on B-spline, cylindrical and planar faces). The default tolerance,
`DEFAULT_TOLERANCE` = 0.01 mm, is a tenth of the default scallop height and
under a tenth of the smallest margin the A-map grows the tool by for
obstacle samples (0.25 mm spacing / √3 = 0.144 mm), so the chord error adds
little to what the checks already allow, while a part of a few hundred
millimetres stays at some 10⁵ triangles.
"""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

from sculptcam.errors import InputError

#: mm: the default chordal tolerance (linear deflection) of the tessellation
DEFAULT_TOLERANCE = 0.01
#: rad: the tessellation's angular deflection (the most two adjacent triangles of a
#: curved face turn against each other)
ANGULAR_DEFLECTION = 0.2
#: what ``faces`` takes for every face but the machined ones
REST = "rest"
STEP_SUFFIXES = (".step", ".stp")
IGES_SUFFIXES = (".igs", ".iges")


@dataclass(frozen=True)
class CheckSurfaces:
    """An obstacle given as faces of a STEP or IGES file.

    It stands where an obstacle mesh's path stands (``os.fspath`` and ``str`` give
    the CAD file), and `load_check_surfaces` turns it into the mesh.

    Attributes
    ----------
    file : Path, the STEP or IGES file (absolute)
    faces : 'rest' or tuple of int, face indices as ``sculptcam faces`` lists them
    tolerance : float, mm, > 0: the tessellation's linear deflection
    machined : int or None, the job's machined surface when it is in ``file``:
        a STEP face index (``surface.face``), or for IGES an entity-128 index
        (``surface.index``: every face standing on that surface is machined)
    source : Path or None, the job file errors name
    field : str, the job field errors name (``obstacles[0]``)
    """

    file: Path
    faces: str | tuple[int, ...] = REST
    tolerance: float = DEFAULT_TOLERANCE
    machined: int | None = None
    source: Path | None = None
    field: str = "obstacles"

    def __fspath__(self) -> str:
        return str(self.file)

    def __str__(self) -> str:
        return str(self.file)

    @property
    def step(self) -> bool:
        """True for a STEP file, False for IGES."""
        return self.file.suffix.lower() in STEP_SUFFIXES

    def digest(self) -> str:
        """sha256, hex, of the file's bytes and the selection: what the mesh depends on."""
        h = hashlib.sha256(Path(self.file).read_bytes())
        faces = self.faces if isinstance(self.faces, str) else list(self.faces)
        selection = {"faces": faces, "tolerance": self.tolerance, "machined": self.machined,
                     "angular": ANGULAR_DEFLECTION}  # fmt: skip
        h.update(json.dumps(selection, sort_keys=True).encode())
        return h.hexdigest()


def _error(spec: CheckSurfaces, problem: str, field: str = "") -> InputError:
    where = f"{spec.field}.faces{field}"
    return InputError(problem, spec.source if spec.source is not None else spec.file, where)


def _machined_faces(spec: CheckSurfaces, count: int) -> set[int]:
    """Indices of the faces that are the job's machined surface (none in another file)."""
    if spec.machined is None:
        return set()
    if spec.step:
        return {spec.machined} if spec.machined < count else set()
    from sculptcam.geometry.io_iges import iges_face_entity

    return {i for i in range(count) if iges_face_entity(spec.file, i)[1] == spec.machined}


def selected_faces(spec: CheckSurfaces) -> tuple[int, ...]:
    """The face indices an entry stands for, checked against its file.

    Raises
    ------
    InputError
        The file cannot be read; naming the job's ``obstacles[i].faces``: an index
        out of range, a listed face that is the job's machined surface, or ``rest``
        leaving no face.
    """
    name = spec.file.name
    count = _face_count(spec)
    machined = _machined_faces(spec, count)
    if spec.faces == REST:
        chosen = tuple(i for i in range(count) if i not in machined)
        if not chosen:
            faces = ", ".join(str(i) for i in sorted(machined))
            raise _error(
                spec,
                f"rest leaves no face: {name} has {count} face{'s' if count != 1 else ''} "
                f"and the machined surface is face{'s' if len(machined) != 1 else ''} {faces}",
            )
        return chosen
    for k, index in enumerate(spec.faces):
        if not 0 <= index < count:
            raise _error(
                spec,
                f"face {index} out of range: {name} has {count} face{'s' if count != 1 else ''} "
                f"(0 to {count - 1}; `sculptcam faces {name}` lists them)",
                f"[{k}]",
            )
        if index in machined:
            raise _error(
                spec,
                f"face {index} of {name} is the job's machined surface; it cannot also be "
                "a check surface",
                f"[{k}]",
            )
    return tuple(spec.faces)


def _face_count(spec: CheckSurfaces) -> int:
    if spec.step:
        from sculptcam.geometry.io_step import count_step_faces

        return count_step_faces(spec.file)
    from sculptcam.geometry.io_iges import count_iges_faces

    return count_iges_faces(spec.file)


def _occ_faces(spec: CheckSurfaces, indices) -> list:
    """The OpenCascade faces ``indices`` of the entry's file."""
    if spec.step:
        from sculptcam.geometry.io_step import read_step

        faces = read_step(spec.file).faces
        return [faces[i] for i in indices]
    from sculptcam.geometry.io_iges import occ_iges_faces

    faces = occ_iges_faces(spec.file)
    return [faces[i] for i in indices]


def tessellate(faces, tolerance: float, angular: float = ANGULAR_DEFLECTION):
    """Triangles of OpenCascade faces at a chordal tolerance.

    Parameters
    ----------
    faces : sequence of TopoDS_Face
    tolerance : float, mm, > 0: linear deflection (absolute)
    angular : float, rad, > 0: angular deflection

    Returns
    -------
    vertices : (n, 3) float, mm, in the faces' frame (their locations applied)
    triangles : (t, 3) int, vertex indices, counter-clockwise seen from the face's
        outward side (a reversed face's triangles turned round)
    empty : list of int, positions in ``faces`` of faces OpenCascade left without
        triangles
    """
    from OCP.BRep import BRep_Builder, BRep_Tool
    from OCP.BRepBuilderAPI import BRepBuilderAPI_Copy
    from OCP.BRepMesh import BRepMesh_IncrementalMesh
    from OCP.TopAbs import TopAbs_FACE, TopAbs_REVERSED
    from OCP.TopExp import TopExp_Explorer
    from OCP.TopLoc import TopLoc_Location
    from OCP.TopoDS import TopoDS, TopoDS_Compound

    builder = BRep_Builder()
    compound = TopoDS_Compound()
    builder.MakeCompound(compound)
    for face in faces:
        builder.Add(compound, face)
    copy = BRepBuilderAPI_Copy(compound, True, False).Shape()
    BRepMesh_IncrementalMesh(copy, float(tolerance), False, float(angular), False)
    vertices, triangles, empty = [], [], []
    base = 0
    explorer = TopExp_Explorer(copy, TopAbs_FACE)
    k = 0
    while explorer.More():
        face = TopoDS.Face(explorer.Current())
        location = TopLoc_Location()
        mesh = BRep_Tool.Triangulation_s(face, location)
        if mesh is None or mesh.NbTriangles() == 0:
            empty.append(k)
        else:
            trsf = location.Transformation()
            nodes = np.empty((mesh.NbNodes(), 3))
            for i in range(mesh.NbNodes()):
                p = mesh.Node(i + 1).Transformed(trsf)
                nodes[i] = (p.X(), p.Y(), p.Z())
            tri = np.array([mesh.Triangle(i + 1).Get() for i in range(mesh.NbTriangles())],
                           dtype=np.int64) - 1  # fmt: skip
            if face.Orientation() == TopAbs_REVERSED:
                tri = tri[:, [1, 0, 2]]
            vertices.append(nodes)
            triangles.append(tri + base)
            base += len(nodes)
        k += 1
        explorer.Next()
    if not vertices:
        return np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64), empty
    return np.concatenate(vertices), np.concatenate(triangles), empty


@lru_cache(maxsize=8)
def _mesh_cached(spec_key: CheckSurfaces, stamp: tuple, indices: tuple[int, ...]):
    faces = _occ_faces(spec_key, indices)
    vertices, triangles, empty = tessellate(faces, spec_key.tolerance)
    if empty:
        raise _error(
            spec_key,
            f"OpenCascade could not tessellate face {indices[empty[0]]} of {spec_key.file.name}",
        )
    vertices.setflags(write=False)
    triangles.setflags(write=False)
    return vertices, triangles


def load_check_surfaces(spec: CheckSurfaces):
    """The entry's faces as one triangle mesh (see the module docstring).

    Read and tessellated once per process while the file's size and time stay the
    same; each call returns a new mesh.

    Returns
    -------
    trimesh.Trimesh, part frame, mm; not processed (no vertex merged or face dropped)

    Raises
    ------
    InputError
        Naming the CAD file when it cannot be read; naming the job's
        ``obstacles[i].faces`` for a selection that does not fit the file
        (`selected_faces`), a face OpenCascade cannot tessellate, or a vertex
        beyond ±`surface.MAX_COORDINATE` mm.
    """
    import trimesh

    from sculptcam.geometry.surface import MAX_COORDINATE

    path = Path(spec.file)
    if path.suffix.lower() not in STEP_SUFFIXES + IGES_SUFFIXES:
        raise InputError(
            f"not a CAD file: expected .step, .stp, .igs or .iges, got "
            f"{path.suffix or 'no suffix'!r}",
            path,
            "(file)",
        )
    if spec.step:
        from sculptcam.geometry.io_step import read_step

        read_step(path)  # the file's own errors first (OpenCascade missing, unreadable)
    try:
        st = os.stat(path)
    except OSError as exc:
        raise InputError(f"cannot read: {exc.strerror}", path, "(file)") from exc
    indices = selected_faces(spec)
    vertices, triangles = _mesh_cached(spec, (st.st_size, st.st_mtime_ns), indices)
    far = float(np.abs(vertices).max())
    if not far <= MAX_COORDINATE:
        raise _error(
            spec,
            f"the tessellated faces reach a coordinate of {far:g} mm, beyond "
            f"±{MAX_COORDINATE:g} mm",
        )
    return trimesh.Trimesh(vertices.copy(), triangles.copy(), process=False)
