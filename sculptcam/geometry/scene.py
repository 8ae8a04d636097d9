"""Obstacles: meshes in the part frame, and dense point samples of their surfaces.

The A-map tests the tool against points, so an obstacle mesh is turned into
points no farther than ``spacing`` apart along its surface: every face is
subdivided until its longest edge is ≤ ``spacing`` and the vertices are kept.
Any point of a face with edges ≤ e is within e/√3 of one of its vertices
(the circumradius of an acute triangle with edges ≤ e is at most e/√3, and
for an obtuse one the farthest point is nearer), so a tool that reaches into
the obstacle surface has a sample within ``margin = spacing/√3`` of where it
enters: testing the samples against the tool grown by ``margin`` never misses
a collision (conservative by at most ``margin``).
"""

from __future__ import annotations

import struct
import zlib
from pathlib import Path

import numpy as np

from sculptcam.errors import ArgumentError, InputError

#: what trimesh's loaders raise for a file they cannot parse (plain Python over numpy);
#: ImportError: an optional module a loader needs for this file (charset_normalizer to
#: guess the encoding of text that is not UTF-8)
MESH_READ_ERRORS = (
    ValueError,
    TypeError,
    KeyError,
    IndexError,
    AttributeError,
    EOFError,
    OSError,
    struct.error,
    zlib.error,
    NotImplementedError,
    AssertionError,
    ImportError,
)
#: largest obstacle mesh file read, bytes
MAX_MESH_BYTES = 256 * 2**20
#: most obstacle sample points a job may ask for (`sample_count`)
MAX_OBSTACLE_POINTS = 10_000_000


def load_obstacle(path):
    """Load an obstacle mesh (STL, OBJ, PLY) in the part frame; faces of a STEP or
    IGES file (a `check_surfaces.CheckSurfaces`) come tessellated
    (`check_surfaces.load_check_surfaces`).

    Raises
    ------
    InputError
        Naming the file when it is missing, larger than `MAX_MESH_BYTES`,
        unreadable, has no triangles, a face that names a missing vertex, or a
        vertex coordinate that is not finite or beyond ±`surface.MAX_COORDINATE`
        mm.
    """
    import trimesh

    from sculptcam.geometry.check_surfaces import CheckSurfaces, load_check_surfaces
    from sculptcam.geometry.surface import MAX_COORDINATE

    if isinstance(path, CheckSurfaces):
        return load_check_surfaces(path)
    path = Path(path)
    if not path.is_file():
        raise InputError("obstacle mesh not found", path)
    if path.stat().st_size > MAX_MESH_BYTES:
        raise InputError(
            f"obstacle mesh is {path.stat().st_size / 2**20:.0f} MiB, more than the "
            f"{MAX_MESH_BYTES // 2**20} MiB a mesh file may have",
            path,
        )
    try:
        mesh = trimesh.load(path, force="mesh", process=False)
    except ImportError as exc:
        raise InputError(
            "cannot read obstacle mesh: it is neither a well-formed binary mesh nor UTF-8 "
            f"text, and reading it needs the module {exc.name or '?'!r}, which is not "
            "installed",
            path,
        ) from exc
    except MESH_READ_ERRORS as exc:
        raise InputError(
            f"cannot read obstacle mesh ({type(exc).__name__}: {' '.join(str(exc).split())})",
            path,
        ) from exc
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise InputError("obstacle mesh has no triangles", path)
    vertices, faces = np.asarray(mesh.vertices), np.asarray(mesh.faces)
    if faces.min() < 0 or faces.max() >= len(vertices):
        raise InputError(
            f"obstacle mesh has a face naming vertex {int(faces.max())} of {len(vertices)}", path
        )
    if not np.all(np.isfinite(vertices)):
        raise InputError("obstacle mesh has non-finite vertex coordinates", path)
    far = float(np.abs(vertices).max())
    if far > MAX_COORDINATE:
        raise InputError(
            f"obstacle mesh has a vertex coordinate of {far:g} mm, beyond ±{MAX_COORDINATE:g} mm",
            path,
        )
    return mesh


def _levels(mesh, spacing: float) -> np.ndarray:
    """Per face, how many halvings `sample_mesh`'s subdivision takes it through."""
    corners = np.asarray(mesh.vertices, float)[np.asarray(mesh.faces)]
    longest = np.linalg.norm(corners - np.roll(corners, 1, axis=1), axis=2).max(axis=1)
    return np.ceil(np.log2(np.maximum(longest / float(spacing), 1.0)))


def sample_count(mesh, spacing: float) -> int:
    """An upper bound of `sample_mesh`'s point count: a face halved d times becomes 4^d
    faces with about half as many new vertices (an overestimate where faces share)."""
    return int(np.sum(4.0 ** _levels(mesh, spacing)) / 2 + len(mesh.vertices))


def check_obstacle_size(mesh, spacing: float, path) -> None:
    """InputError naming the file when sampling it at ``spacing`` would take more than
    `MAX_OBSTACLE_POINTS` points (a mesh far larger than any machine's work space)."""
    count = sample_count(mesh, spacing)
    if count > MAX_OBSTACLE_POINTS:
        area = float(mesh.area)
        raise InputError(
            f"obstacle mesh ({area:.3g} mm² of faces) needs ~{count:.2g} sample points at "
            f"{spacing:.3g} mm spacing, more than {MAX_OBSTACLE_POINTS:.0e}; crop it to "
            "what the tool can reach",
            path,
        )


def sample_margin(spacing: float) -> float:
    """Distance within which every surface point has a sample, for `sample_mesh`, mm."""
    return float(spacing) / np.sqrt(3.0)


def sample_mesh(mesh, spacing: float) -> np.ndarray:
    """Points on a mesh surface, at most ``spacing`` apart along every face.

    Parameters
    ----------
    mesh : trimesh.Trimesh
    spacing : float, mm, the longest edge after subdivision

    Returns
    -------
    points : (q, 3) float, mm, deterministic (no random sampling), unique
    """
    import trimesh

    if not spacing > 0:
        raise ArgumentError(f"spacing must be > 0, got {spacing}")
    levels = int(_levels(mesh, spacing).max(initial=0.0))
    vertices, faces = trimesh.remesh.subdivide_to_size(
        np.asarray(mesh.vertices, float),
        np.asarray(mesh.faces),
        max_edge=float(spacing),
        max_iter=max(10, levels + 1),  # trimesh's default 10 refuses faces longer than 2¹⁰·spacing
    )
    return np.unique(np.round(vertices, 9), axis=0)


def obstacle_spacing(cutter_radius: float, length: float, lambda_step_deg: float) -> float:
    """Mesh sample spacing matched to the cutter and the λ step, mm.

    One λ step moves a tool point at distance ℓ from the contact by ℓ·Δλ; at
    the cutter's gauge length that is L·Δλ. The samples are spaced so the
    margin they need (spacing/√3) stays within about a λ step there, and never
    coarser than R/4 or finer than 0.25 mm.
    """
    return float(np.clip(length * np.radians(lambda_step_deg), 0.25, cutter_radius / 4))


def obstacle_points(paths, spacing: float) -> np.ndarray:
    """Samples of every obstacle mesh (see `sample_mesh`), stacked, mm.

    Raises
    ------
    InputError
        Naming a mesh `load_obstacle` refuses, or one that needs more than
        `MAX_OBSTACLE_POINTS` samples (`check_obstacle_size`).
    """
    parts = []
    for p in paths:
        mesh = load_obstacle(p)
        check_obstacle_size(mesh, spacing, p)
        parts.append(sample_mesh(mesh, spacing))
    return np.concatenate(parts) if parts else np.zeros((0, 3))
