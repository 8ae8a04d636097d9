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

from pathlib import Path

import numpy as np

from sculptcam.errors import InputError


def load_obstacle(path):
    """Load an obstacle mesh (STL, OBJ, PLY) in the part frame.

    Raises
    ------
    InputError
        Naming the file when it is missing, unreadable, or has no triangles.
    """
    import trimesh

    path = Path(path)
    if not path.is_file():
        raise InputError("obstacle mesh not found", path)
    try:
        mesh = trimesh.load(path, force="mesh", process=False)
    except Exception as exc:  # noqa: BLE001 - trimesh raises many types for bad files
        raise InputError(f"cannot read obstacle mesh ({type(exc).__name__}: {exc})", path) from exc
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise InputError("obstacle mesh has no triangles", path)
    if not np.all(np.isfinite(mesh.vertices)):
        raise InputError("obstacle mesh has non-finite vertex coordinates", path)
    return mesh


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
        raise ValueError(f"spacing must be > 0, got {spacing}")
    vertices, faces = trimesh.remesh.subdivide_to_size(
        np.asarray(mesh.vertices, float), np.asarray(mesh.faces), max_edge=float(spacing)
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
    """Samples of every obstacle mesh (see `sample_mesh`), stacked, mm."""
    parts = [sample_mesh(load_obstacle(p), spacing) for p in paths]
    return np.concatenate(parts) if parts else np.zeros((0, 3))
