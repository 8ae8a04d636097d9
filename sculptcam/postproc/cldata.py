"""CL data the post-processor reads: the paths file's ``passes[].cl`` and ``passes[].axis``.

In memory a tool path is ragged (STYLE.md): ``tips (n, 3)``, ``axes (n, 3)``
and ``offsets (passes + 1,)``; pass k is ``tips[offsets[k]:offsets[k + 1]]``.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from sculptcam.errors import InputError
from sculptcam.postproc.cells import Cells

#: how far from 1 an axis length may be before it is an error
UNIT_TOL = 1e-6


@dataclass(frozen=True)
class ClPath:
    """Cutter-location data of several passes.

    Attributes
    ----------
    tips : (n, 3) float, mm, tool tip (CL point), part frame
    axes : (n, 3) float, unit, tool axis tip → spindle, part frame
    offsets : (passes + 1,) int, pass k is rows offsets[k]:offsets[k+1]
    """

    tips: np.ndarray
    axes: np.ndarray
    offsets: np.ndarray

    def __post_init__(self):
        if self.tips.shape != self.axes.shape or self.tips.ndim != 2 or self.tips.shape[1] != 3:
            raise ValueError(f"tips and axes must both be (n, 3), got {self.tips.shape}")
        if self.offsets[0] != 0 or self.offsets[-1] != len(self.tips):
            raise ValueError("offsets must start at 0 and end at n")
        if np.any(np.diff(self.offsets) < 2):
            raise ValueError("every pass needs at least 2 CL points")

    @property
    def passes(self) -> int:
        return len(self.offsets) - 1

    def pass_slice(self, k: int) -> slice:
        return slice(int(self.offsets[k]), int(self.offsets[k + 1]))

    @classmethod
    def from_passes(cls, passes) -> ClPath:
        """From a list of (tips (m, 3), axes (m, 3)) pairs; axes are normalised."""
        tips = np.concatenate([np.asarray(t, dtype=float).reshape(-1, 3) for t, _ in passes])
        axes = np.concatenate([np.asarray(a, dtype=float).reshape(-1, 3) for _, a in passes])
        axes = axes / np.linalg.norm(axes, axis=1, keepdims=True)
        sizes = [len(np.asarray(t).reshape(-1, 3)) for t, _ in passes]
        return cls(tips, axes, np.concatenate([[0], np.cumsum(sizes)]).astype(int))


def _vectors(value, file, field: str, unit: bool) -> np.ndarray:
    if not isinstance(value, list) or not value:
        raise InputError("expected a non-empty list of [x, y, z]", file, field)
    for i, row in enumerate(value):
        if (
            not isinstance(row, list)
            or len(row) != 3
            or any(isinstance(x, bool) or not isinstance(x, int | float) for x in row)
        ):
            raise InputError(f"expected [x, y, z] numbers, got {row!r}", file, f"{field}[{i}]")
        if not all(math.isfinite(x) for x in row):
            raise InputError(f"expected finite numbers, got {row!r}", file, f"{field}[{i}]")
    arr = np.asarray(value, dtype=float)
    if unit:
        length = np.linalg.norm(arr, axis=1)
        bad = np.flatnonzero(np.abs(length - 1.0) > UNIT_TOL)
        if bad.size:
            i = int(bad[0])
            raise InputError(f"not a unit vector (|v| = {length[i]:.9g})", file, f"{field}[{i}]")
        arr = arr / length[:, None]
    return arr


def read_paths(path, cutter=None) -> ClPath:
    """Read a paths file (JSON), validating what the post needs.

    Parameters
    ----------
    path : the paths file
    cutter : Cutter or None; when given and the file records its ``cutter``, the two
        must agree (CL points made for another cutter would gouge or leave stock)

    Raises
    ------
    InputError
        Naming the file and the field (``passes[3].axis[7]: not a unit vector``).
    """
    path = Path(path)
    if not path.is_file():
        raise InputError("paths file not found", path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise InputError(f"not valid JSON: {exc}", path) from exc
    if not isinstance(data, dict):
        raise InputError("expected a JSON object", path)
    units = data.get("units", "mm")
    if units != "mm":
        raise InputError(f"expected 'mm', got {units!r}", path, "units")
    recorded = data.get("cutter")
    if cutter is not None and isinstance(recorded, dict):
        for key in ("radius", "corner_radius", "length"):
            got = recorded.get(key)
            want = getattr(cutter, key)
            if isinstance(got, int | float) and not math.isclose(got, want, abs_tol=1e-9):
                raise InputError(
                    f"the paths were made for {key} {got:g} mm but the job's cutter has "
                    f"{want:g} mm",
                    path,
                    f"cutter.{key}",
                )
    passes = data.get("passes")
    if not isinstance(passes, list) or not passes:
        raise InputError("expected a non-empty list of passes", path, "passes")
    pairs = []
    for k, item in enumerate(passes):
        if not isinstance(item, dict):
            raise InputError("expected an object", path, f"passes[{k}]")
        for key in ("cl", "axis"):
            if key not in item:
                raise InputError("missing required field", path, f"passes[{k}].{key}")
        cl = _vectors(item["cl"], path, f"passes[{k}].cl", unit=False)
        ax = _vectors(item["axis"], path, f"passes[{k}].axis", unit=True)
        if len(cl) != len(ax):
            raise InputError(
                f"expected as many axes as CL points ({len(cl)}), got {len(ax)}",
                path,
                f"passes[{k}].axis",
            )
        if len(cl) < 2:
            raise InputError("a pass needs at least 2 CL points, got 1", path, f"passes[{k}].cl")
        pairs.append((cl, ax))
    return ClPath.from_passes(pairs)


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


def job_boxes(job) -> tuple[np.ndarray, np.ndarray]:
    """The two boxes the post needs from a job: the setup box and the clearance box.

    - setup box: the part's bounding box for ``post.part_origin: auto``. The part is
      the whole surface (all of its knot domain, 101 × 101 points), not only the
      ``surface.domain`` sub-rectangle that is machined.
    - clearance box: what the tool must clear in links (retract, reorient,
      traverse): the whole surface ∪ the bounds of every obstacle mesh.

    Parameters
    ----------
    job : Job (``surface.file``, ``surface.index``, ``obstacles``)

    Returns
    -------
    setup_bbox, clearance_bbox : (2, 3) float, mm, part frame: min and max corners

    Raises
    ------
    InputError
        Naming the surface or obstacle file when it cannot be read.
    """
    from sculptcam.geometry.scene import load_obstacle
    from sculptcam.geometry.surface import load_surface

    setup = surface_bbox(load_surface(job.surface.file, job.surface.index))
    clearance = setup.copy()
    for path in job.obstacles:
        bounds = np.asarray(load_obstacle(path).bounds, dtype=float)
        clearance = np.stack(
            [np.minimum(clearance[0], bounds[0]), np.maximum(clearance[1], bounds[1])]
        )
    return setup, clearance


@dataclass(frozen=True)
class ClearancePoints:
    """Scene samples for footprint-aware link heights (`post.plan_motion`).

    Attributes
    ----------
    points : (n, 3) float, mm, part frame: samples of the whole surface and of
        every obstacle mesh
    radius : float, mm, ρ: the tool's largest radius (cutter and holder)
    spacing : float, mm: every scene point is within ``spacing`` of a sample

    fine : ClearancePoints or None: a denser sampling of the same scene, for the
        low links' close-range test (`post._low_link_clear`)
    profile : ((z0, radius), ...) or None: the tool's radius from height z0 (mm
        along the axis from the tip) up to the next entry; the last one goes on
        without end (the spindle). None: ρ = ``radius`` all the way up.

    The tool is a ρ-column unbounded upward: the spindle continues the holder's
    top (the A-map's model, docs/amap.md), so nothing is ever above the tool.

    cells : `cells.Cells` of ``points`` (made here): the link sweeps skip the
        cells that cannot come near the tool
    grid : `SurfaceGrid` or None: when the first ``grid.n²`` points are the
        surface's grid, what refines it locally (`post._low_link_clear`)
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
            raise ValueError("clearance points must be finite")
        if not (self.radius > 0 and self.spacing >= 0):
            raise ValueError(f"need radius > 0 and spacing ≥ 0, got {self.radius}, {self.spacing}")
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


def job_clearance_points(
    job,
    mesh_spacing: float = CLEARANCE_MESH_SPACING,
    n: int = CLEARANCE_SURFACE_GRID,
    fine: bool = True,
) -> ClearancePoints:
    """What links must clear, as points: the whole surface and every obstacle mesh.

    The surface is sampled on an n × n grid over its whole knot domain; a point of
    a grid cell is within the cell's longer diagonal of a corner (up to the sag
    between samples, as for `job_boxes`). Obstacle meshes are subdivided to edges
    ≤ ``mesh_spacing`` (`scene.sample_mesh`): every mesh point is within
    ``mesh_spacing`` / √3 of a sample. ``spacing`` is the larger of the two;
    ``radius`` is the largest of the cutter's and the holder segments' radii.
    With ``fine``, ``.fine`` is the same at half the spacings (grid 2n − 1, mesh
    edges ``mesh_spacing``/2), for the low links' close-range test.

    Raises
    ------
    InputError
        Naming the surface or obstacle file when it cannot be read.
    """
    from sculptcam.geometry.scene import load_obstacle
    from sculptcam.geometry.surface import load_surface

    # each file read once for both samplings
    surface = load_surface(job.surface.file, job.surface.index)
    meshes = [load_obstacle(path) for path in job.obstacles]
    dense = None
    if fine:
        dense = _clearance_points(job.cutter, surface, meshes, mesh_spacing / 2.0, 2 * n - 1, None)
    return _clearance_points(job.cutter, surface, meshes, mesh_spacing, n, dense)


def _clearance_points(cutter, surface, meshes, mesh_spacing, n, fine) -> ClearancePoints:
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
