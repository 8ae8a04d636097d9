"""The part on the machine's table: the automatic part origin and what links must clear.

`auto_part_origin` places the part's bounding box on the C axis with its lowest
point on the table; `clearance_points` samples the whole surface and every
obstacle mesh so that the post-processor's links can be checked against them.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from sculptcam.errors import ArgumentError
from sculptcam.geometry.cells import Cells


def surface_bbox(surface, domain=((0.0, 1.0), (0.0, 1.0)), n: int = 101) -> np.ndarray:
    """Bounding box of a surface sampled on an n × n grid over a normalised domain.

    Parameters
    ----------
    surface : NurbsSurface (``from_normalized``, ``evaluate``)
    domain : ((s0, s1), (t0, t1)), normalised sub-rectangle of [0, 1]²

    Returns
    -------
    (2, 3) float, mm, part frame: min and max corners
    """
    (s0, s1), (t0, t1) = domain
    s, t = np.meshgrid(np.linspace(s0, s1, n), np.linspace(t0, t1, n), indexing="ij")
    u, v = surface.from_normalized(s, t)
    points = np.asarray(surface.evaluate(u, v), dtype=float).reshape(-1, 3)
    return np.stack([points.min(axis=0), points.max(axis=0)])


@dataclass(frozen=True)
class ClearancePoints:
    """Scene samples for footprint-aware link heights (`postproc.plan.plan_motion`).

    Attributes
    ----------
    points : (n, 3) float, mm, part frame: samples of the whole surface and of
        every obstacle mesh
    radius : float, mm, ρ: the tool's largest radius (cutter and holder)
    spacing : float, mm: every scene point is within ``spacing`` of a sample

    fine : ClearancePoints or None: a denser sampling of the same scene, for the
        low links' close-range test (`postproc.lowlink.low_link_clear`)
    profile : ((z0, radius), ...) or None: the tool's radius from height z0 (mm
        along the axis from the tip) up to the next entry; the last one goes on
        without end (the spindle). None: ρ = ``radius`` all the way up.

    The tool is a ρ-column unbounded upward: the spindle continues the holder's
    top (the A-map's model, docs/amap.md), so nothing is ever above the tool.

    cells : `cells.Cells` of ``points`` (made here): the link sweeps skip the
        cells that cannot come near the tool
    grid : `SurfaceGrid` or None: when the first ``grid.n²`` points are the
        surface's grid, what refines it locally (`postproc.lowlink.low_link_clear`)
    """

    points: np.ndarray
    radius: float
    spacing: float
    fine: ClearancePoints | None = None
    profile: tuple[tuple[float, float], ...] | None = None
    grid: SurfaceGrid | None = field(default=None, repr=False, compare=False)
    cells: Cells = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        pts = np.asarray(self.points, dtype=float).reshape(-1, 3)
        if not np.all(np.isfinite(pts)):
            raise ArgumentError("clearance points must be finite")
        if not (self.radius > 0 and self.spacing >= 0):
            raise ArgumentError(
                f"need radius > 0 and spacing ≥ 0, got {self.radius}, {self.spacing}"
            )
        object.__setattr__(self, "points", pts)
        object.__setattr__(self, "cells", Cells.of(pts))


@dataclass(frozen=True)
class SurfaceGrid:
    """The samples of a `ClearancePoints`: first the surface's n × n grid over its
    whole normalised domain, row-major (point i·n + j at (i, j)), then the obstacle
    meshes' samples (``meshes``, sampled ``mesh_spacing`` apart)."""

    surface: object
    n: int
    meshes: tuple = ()
    mesh_spacing: float = 0.0

    def refine_meshes(self, near, reach: float, spacing: float) -> np.ndarray:
        """Samples ``spacing`` apart of the meshes' faces within ``reach`` of the points
        ``near`` (k, 3), kept where within ``reach`` + their margin of one of them."""
        import trimesh
        from scipy.spatial import cKDTree

        from sculptcam.geometry.scene import sample_margin

        near = np.asarray(near, dtype=float).reshape(-1, 3)
        if not len(near) or not self.meshes:
            return np.zeros((0, 3))
        tree = cKDTree(near)
        out = []
        for mesh in self.meshes:
            v, f = np.asarray(mesh.vertices, float), np.asarray(mesh.faces)
            # the faces near, those cut to the coarse spacing and the near ones of
            # them cut finely (only what is near is ever subdivided)
            for size in (None, max(self.mesh_spacing, spacing), spacing):
                if size is not None:
                    v, f = trimesh.remesh.subdivide_to_size(v, f, max_edge=float(size))
                tri = v[f]
                centre = tri.mean(axis=1)
                size_f = np.linalg.norm(tri - centre[:, None], axis=2).max(axis=1)
                d, _ = tree.query(centre)
                f = f[d <= reach + size_f]
                if not len(f):
                    break
            if len(f):
                pts = np.unique(np.round(v[np.unique(f)], 9), axis=0)
                d, _ = tree.query(pts)
                out.append(pts[d <= reach + sample_margin(spacing)])
        return np.concatenate(out) if out else np.zeros((0, 3))

    def refine(self, nodes, sub: int = 8) -> tuple[np.ndarray, float]:
        """Dense samples of every grid cell with a corner among ``nodes`` (indices
        < n²), each cell sampled (sub + 1) × (sub + 1); and their spacing: every
        point of those cells is within it of a dense sample (the largest sub-cell
        diagonal)."""
        n = self.n
        nodes = np.unique(np.asarray(nodes, dtype=int))
        i, j = np.divmod(nodes, n)
        ci = np.clip(np.concatenate([i - 1, i - 1, i, i]), 0, n - 2)
        cj = np.clip(np.concatenate([j - 1, j, j - 1, j]), 0, n - 2)
        cells = np.unique(ci * (n - 1) + cj)
        ci, cj = np.divmod(cells, n - 1)
        f = np.linspace(0.0, 1.0, sub + 1)
        s = (ci[:, None, None] + f[None, :, None]) / (n - 1)
        t = (cj[:, None, None] + f[None, None, :]) / (n - 1)
        s, t = np.broadcast_arrays(s, t)
        u, v = self.surface.from_normalized(s, t)
        pts = np.asarray(self.surface.evaluate(u.ravel(), v.ravel()), dtype=float)
        g = pts.reshape(len(cells), sub + 1, sub + 1, 3)
        diag = max(
            float(np.linalg.norm(g[:, 1:, 1:] - g[:, :-1, :-1], axis=-1).max()),
            float(np.linalg.norm(g[:, 1:, :-1] - g[:, :-1, 1:], axis=-1).max()),
        )
        return pts, diag


#: mm, obstacle mesh sample spacing for `job_clearance_points`
CLEARANCE_MESH_SPACING = 2.0


#: surface grid (n × n over the whole knot domain) for `job_clearance_points`
CLEARANCE_SURFACE_GRID = 201


def clearance_points(cutter, surface, meshes, mesh_spacing, n, fine) -> ClearancePoints:
    """`job_clearance_points` for a surface and obstacle meshes already read."""
    from sculptcam.geometry.scene import sample_margin, sample_mesh

    s, t = np.meshgrid(np.linspace(0.0, 1.0, n), np.linspace(0.0, 1.0, n), indexing="ij")
    u, v = surface.from_normalized(s, t)
    grid = np.asarray(surface.evaluate(u, v), dtype=float).reshape(n, n, 3)
    diag = max(
        float(np.linalg.norm(grid[1:, 1:] - grid[:-1, :-1], axis=-1).max()),
        float(np.linalg.norm(grid[1:, :-1] - grid[:-1, 1:], axis=-1).max()),
    )
    parts = [grid.reshape(-1, 3)]
    spacing = diag
    if meshes:
        # as `scene.obstacle_points` samples them
        parts.append(np.concatenate([sample_mesh(mesh, mesh_spacing) for mesh in meshes]))
        spacing = max(spacing, sample_margin(mesh_spacing))
    radius = max([cutter.radius, *(h.radius for h in cutter.holder)])
    profile = [(0.0, float(cutter.radius))]
    z = float(cutter.length)
    for h in cutter.holder:
        profile.append((z, float(h.radius)))
        z += float(h.length)
    return ClearancePoints(
        np.concatenate(parts),
        float(radius),
        float(spacing),
        fine,
        tuple(profile),
        grid=SurfaceGrid(surface, n, tuple(meshes), float(mesh_spacing)),
    )


def auto_part_origin(part_bbox, rot_point=(0.0, 0.0, 0.0)) -> np.ndarray:
    """The 'auto' setup: bounding box centred on the C axis, lowest point on the table (z = 0).

    Parameters
    ----------
    part_bbox : (2, 3) float, mm, part frame: min and max corners
    rot_point : (3,) float, mm, the C-axis centre (only x, y are used)

    Returns
    -------
    (3,) float, W: the part origin in the table frame at A = C = 0
    """
    box = np.asarray(part_bbox, dtype=float)
    centre = 0.5 * (box[0] + box[1])
    return np.array([rot_point[0] - centre[0], rot_point[1] - centre[1], -box[0, 2]])
