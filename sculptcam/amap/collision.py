"""Exact point tests of the tool against point clouds, per θ as λ intervals.

The rotation model
------------------
For λ > 0 the tool of posture (θ, λ) at a contact P is the *upright* tool
U_θ — axis n, tip at ``P − (R − r_f) m`` — turned by λ about the line
through the tube centre ``C = P + r_f n`` along ``p = n × m`` (m = the tilt
direction). Check: the turn keeps C (it is on the line) and takes n to V; the
tip lands on the CL point of `docs/conventions.md` (tests/test_cutter.py
checks it).
So a point q with coordinates (a, b, c) about C in (m, p, n) is inside the tool
at λ iff its turn back, ``(a', c') = s (cos(φ + λ), sin(φ + λ))`` with
``(a, c) = s (cos φ, sin φ)``, lies in the meridian-plane section of U_θ at b.
For a cylinder of the tool (flank, holder) that section is a rectangle, and
the λ set where a circle meets a rectangle has a closed form: two arcs in
``a'`` times two arcs in ``c'`` (`rect_intervals`).

What is tested where
--------------------
- near stage (RG for part points, GC for obstacles): points within
  `near_radius` of P — samples, obstacle points and the RG refinement
  points (`Scene.near_cloud`) — against the exact cutting part (torus corner, bottom,
  flank), candidates from the bounding cylinder's closed form, then the exact
  signed distance at the candidate grid cells;
- far stage (GC, RG when the point is a part point within `near_radius`):
  every point against the cutter's flank cylinder and each holder cylinder,
  exact closed forms, with cluster culling: a cluster (ball of radius ε)
  gets the intervals of the cylinders grown by ε (a superset) and is opened
  only where those reach grid cells not yet settled.
The torus zone (heights below the tube centre) lies within
``hypot(2R − r_f, r_f) + r_f`` of P, so a point beyond `near_radius` can only
meet the cylinders, and the two stages together test the whole tool against
every point.

"Inside" means ``sd < −tol`` for part points (``tol`` the gouge tolerance) and
``sd < margin`` for obstacle points (``margin`` covers the gaps between mesh
samples: a mesh face entering the tool has a sample within ``margin`` of the
entry, so the test never misses it).

The compiled kernel
-------------------
`point_blocked` runs the compiled kernel (`_kernel`, over the stages
`_kfar`, `_knear`, `_khint`) when numba is there, and the numpy code below
otherwise; the two give the same cells. The kernels read the scene as one
record (`kernel_record`: `_records.Kernel`), made the first time it is needed
and kept, with the kernel's counters and the hint's scratch, in the scene's
own `KernelState` (``Scene.state``), so two scenes never share them.

Why this is not the verification's collision check
--------------------------------------------------
sculptcam has three collision engines and keeps them apart. This one
decides feasibility before any path exists: it works on posture cones,
closed-form λ intervals of every point per θ bin over the (θ, λ) cells of
the A-map, which no per-pose test could afford at 6 552 cells per sample.
The post-processor's link sweeps (`postproc`) are the ρ-column of the link
planner: the tool's radius profile swept through the machine's rotary moves.
`verify.collide` checks the program's own moves, pose by pose, with an
engine independent of this one on purpose, so that a bug in one is caught
by the other.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from sculptcam.amap._records import Level as LevelRecord
from sculptcam.geometry.cutter import (
    Cutter,
    cutter_profile_sd,
    holder_rows,
    holder_spans,
    tool_profile_sd,
)

TWO_PI = 2.0 * np.pi


def _wrap(x):
    """Angle into (−π, π]."""
    return x - TWO_PI * np.ceil((x - np.pi) / TWO_PI)


@dataclass(frozen=True)
class Rect:
    """A tool cylinder in the upright frame: radius, heights c0..c1 above the tube centre."""

    radius: float
    c0: float
    c1: float


def merged_spans(cutter: Cutter) -> list[tuple[float, float, float]]:
    """`holder_spans` with consecutive segments of one radius joined into one cylinder.

    The tool is the union of its segments; a holder and the spindle of the
    same radius (`Cutter.with_spindle`) are one cylinder. Joined, the test is
    one cylinder fewer, and a point on the seam inside the radius counts as
    inside (two separate boxes shrunk by the gouge tolerance leave a slab of
    twice the tolerance between them there).
    """
    spans: list[tuple[float, float, float]] = []
    for rad, z0, z1 in holder_spans(cutter):
        if spans and spans[-1][0] == rad and spans[-1][2] == z0:
            spans[-1] = (rad, spans[-1][1], z1)
        else:
            spans.append((rad, z0, z1))
    return spans


def tool_rects(cutter: Cutter) -> tuple[Rect, ...]:
    """The flank cylinder and the holder cylinders (heights from the tube centre)."""
    r = cutter.corner_radius
    rects = [Rect(cutter.radius, 0.0, cutter.length - r)]
    rects += [Rect(rad, z0 - r, z1 - r) for rad, z0, z1 in merged_spans(cutter)]
    return tuple(rects)


def bounding_rect(cutter: Cutter) -> Rect:
    """The cylinder around the whole cutting part (tip to L)."""
    r = cutter.corner_radius
    return Rect(cutter.radius, -r, cutter.length - r)


def near_radius(cutter: Cutter, slack: float = 0.0) -> float:
    """Distance from P beyond which no point can be in the torus zone of the tool, mm."""
    R, r = cutter.radius, cutter.corner_radius
    return float(np.hypot(2 * R - r, r) + r + slack + 1e-6)


def reach(cutter: Cutter) -> float:
    """Largest distance from the tube centre to any tool point, mm."""
    Rp, r = cutter.torus_radius, cutter.corner_radius
    far = [(cutter.radius, cutter.length - r)]
    far += [(rad, z1 - r) for rad, _, z1 in holder_spans(cutter)]
    return float(max(np.hypot(Rp + rad, max(abs(h), cutter.corner_radius)) for rad, h in far))


@functools.lru_cache(maxsize=64)
def lowest_height(cutter: Cutter, lam_top: float) -> float:
    """Lowest height above the tangent plane any tool point reaches for 0 ≤ λ ≤ λ_top, mm.

    The cutting part is convex and touches the plane, so it never goes below
    it; a holder wider than R − r_f can, at large tilts.
    """
    Rp, r = cutter.torus_radius, cutter.corner_radius
    lam = np.linspace(0.0, lam_top, 2001)
    low = 0.0
    for rect in tool_rects(cutter)[1:]:
        # Lowest point of the turned rectangle: front edge (a' = −R' + ρ) at c0.
        h = r + rect.c0 * np.cos(lam) - (rect.radius - Rp) * np.sin(lam)
        low = min(low, float(h.min()))
    # The λ grid is fine, but the true minimum may fall between samples; the
    # curvature of h in λ is at most its amplitude, so pad by amplitude·Δλ²/8.
    return (
        low
        - 1e-6
        - max((rc.radius + abs(rc.c0)) for rc in tool_rects(cutter)) * (lam_top / 2000) ** 2
    )


def rect_intervals(s, phi, b, rect: Rect, offset: float, grow, lam_hi: float):
    """λ intervals in (0, λ_hi] where points turned by λ lie in a tool cylinder.

    Parameters
    ----------
    s, phi : (P,) float, polar coordinates (mm, rad) of (a, c) about the tube centre
    b : (P,) float, mm, coordinate along the turning line p
    rect : Rect; offset : float, R − r_f (the upright axis is at a' = −offset)
    grow : float or (P,), mm, grow the cylinder by this in radius and at both
        ends (negative shrinks)
    lam_hi : float, radians

    Returns
    -------
    lo, hi : (P, 4) float, radians; empty where lo > hi
    """
    # Growing a cylinder by g (radius and both ends) contains every ball of
    # radius ε ≤ g that meets the cylinder grown by g − ε: one rule serves
    # points (g = margin or −tol) and cluster balls (g = ε − shrink).
    radius = rect.radius + grow
    hw2 = radius * radius - b * b
    ok = (hw2 >= 0) & (radius > 0)
    hw = np.sqrt(np.maximum(hw2, 0.0))
    xa, xb = -offset - hw, -offset + hw
    ya, yb = rect.c0 - grow, rect.c1 + grow
    ok &= (xa <= s) & (xb >= -s) & (ya <= s) & (yb >= -s) & (ya <= yb)
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = np.where(s > 0, 1.0 / s, np.inf)
    a1 = np.arccos(np.clip(xa * inv, -1.0, 1.0))
    a2 = np.arccos(np.clip(xb * inv, -1.0, 1.0))
    b1 = np.arccos(np.clip(ya * inv, -1.0, 1.0))
    b2 = np.arccos(np.clip(yb * inv, -1.0, 1.0))
    cx, wx = 0.5 * (a1 + a2), 0.5 * (a1 - a2)
    cy, wy = 0.5 * (b1 + b2), 0.5 * (b1 - b2)
    win_c, win_w = 0.5 * lam_hi, 0.5 * lam_hi
    los, his = [], []
    for sx in (1.0, -1.0):
        for sy in (1.0, -1.0):
            c1 = sx * cx
            c2 = 0.5 * np.pi + sy * cy
            d = _wrap(c2 - c1)
            lo = np.maximum(-wx, d - wy)
            hi = np.minimum(wx, d + wy)
            mid = c1 + 0.5 * (lo + hi) - phi
            half = 0.5 * (hi - lo)
            mid = win_c + _wrap(mid - win_c)
            lo_l = np.maximum(mid - half, win_c - win_w)
            hi_l = np.minimum(mid + half, win_c + win_w)
            good = ok & (hi >= lo) & (hi_l >= lo_l)
            los.append(np.where(good, lo_l, np.inf))
            his.append(np.where(good, hi_l, -np.inf))
    return np.stack(los, -1), np.stack(his, -1)


def cell_ranges(lo, hi, step: float, n: int):
    """Grid cells (indices 1..n−1, λ_i = i·step) inside closed intervals [lo, hi]."""
    with np.errstate(invalid="ignore"):
        i0 = np.ceil(lo / step - 1e-12)
        i1 = np.floor(hi / step + 1e-12)
    i0 = np.clip(np.nan_to_num(i0, posinf=n, neginf=n), 1, n).astype(np.int64)
    i1 = np.clip(np.nan_to_num(i1, posinf=-1, neginf=-1), -1, n - 1).astype(np.int64)
    return i0, i1


def raster(jt, i0, i1, k: int, n: int) -> np.ndarray:
    """(k, n) bool: cells [i0, i1] of θ bin jt set, for ragged intervals (any shape)."""
    jt = np.broadcast_to(jt, i0.shape).ravel()
    i0, i1 = i0.ravel(), i1.ravel()
    good = i0 <= i1
    jt, i0, i1 = jt[good], i0[good], i1[good]
    width = n + 1
    diff = np.bincount(jt * width + i0, minlength=k * width) - np.bincount(
        jt * width + i1 + 1, minlength=k * width
    )
    return np.cumsum(diff.reshape(k, width), axis=1)[:, :n] > 0


def expand_cells(i0, i1):
    """Flatten ragged cell ranges: (row index into i0, cell index) for every covered cell."""
    count = np.maximum(i1 - i0 + 1, 0)
    rows = np.repeat(np.arange(i0.size), count)
    start = np.repeat(i0 - np.concatenate([[0], np.cumsum(count)[:-1]]), count)
    return rows, start + np.arange(rows.size)


# ---------------------------------------------------------------------------
# Point clouds and clusters


class Level(LevelRecord):
    """One level of the cluster hierarchy (voxels of one size).

    The arrays the kernels take (`_records.Level`: each cluster's ball
    ``centres``, ``radii``, its representative ``rep`` near the centre, its
    points' ``shrink``, its children ``children[offsets[c]:offsets[c + 1]]``
    in the next level, or its points in the last, and the disc holding its
    points: each point's offset from the centre is at most ``disc_half``
    along the unit ``disc_normal`` and at most ``disc_radius`` across it,
    `disc_bounds`; the part's clusters are thin patches of the surface, much
    thinner than their balls), with

    size : float, the voxel edge, mm
    tree : cKDTree over ``centres``
    """

    def __new__(cls, size: float, tree: cKDTree, *arrays: np.ndarray) -> Level:
        self = super().__new__(cls, *arrays)
        self.size = size
        self.tree = tree
        return self

    def __getnewargs__(self):  # pickling (the scene goes to worker processes)
        return (self.size, self.tree, *self)

    @property
    def max_radius(self) -> float:
        return float(self.radii.max()) if self.radii.size else 0.0


@dataclass(frozen=True)
class Cloud:
    """Points the tool must not enter, with culling structures.

    points : (N, 3) float, mm; obstacle : (N,) bool (False = part surface)
    shrink : (N,) float, mm: ``tol`` for part points, ``−margin`` for obstacles
    tree : cKDTree over points
    levels : cluster hierarchy, coarsest first; the last level's children are points
    grid : (N,) int64 or None: each point's flat index in the (u, v) grid of
        ``grid_shape`` it was sampled on (−1: obstacles, points off the grid)
    grid_shape : (gu, gv) or None
    grid_at : (gu·gv,) int64 or None: the point at each grid node (−1: none)
    """

    points: np.ndarray
    obstacle: np.ndarray
    shrink: np.ndarray
    tree: cKDTree
    levels: tuple
    grid: np.ndarray | None = None
    grid_shape: tuple | None = None
    grid_at: np.ndarray | None = None


def disc_bounds(points, inverse, centres):
    """(normal, radius, half) of a disc around each cluster's centre holding its points.

    ``inverse`` (N,): each point's cluster. The normal is the direction of the
    least spread of the cluster's points (any unit vector would do: the
    bounds below hold for it); ``half`` and ``radius`` are the largest offset
    along it and across it, padded (relative 1e-9, absolute 1e-6 mm) so that
    they hold for the kernel's own rounding of the points' coordinates.
    """
    nc = centres.shape[0]
    d = points - centres[inverse]
    cov = np.zeros((nc, 3, 3))
    np.add.at(cov, inverse, d[:, :, None] * d[:, None, :])
    _, vec = np.linalg.eigh(cov)
    normal = vec[:, :, 0]  # eigh sorts the eigenvalues ascending
    normal /= np.linalg.norm(normal, axis=1)[:, None]
    along = np.einsum("ij,ij->i", d, normal[inverse])
    across = np.linalg.norm(d - along[:, None] * normal[inverse], axis=1)
    half = np.zeros(nc)
    radius = np.zeros(nc)
    np.maximum.at(half, inverse, np.abs(along))
    np.maximum.at(radius, inverse, across)
    return normal, radius * (1.0 + 1e-9) + 1e-6, half * (1.0 + 1e-9) + 1e-6


def _voxel_keys(points, obstacle, lo, size):
    keys = np.floor((points - lo) / size).astype(np.int64)
    return np.column_stack([keys, obstacle.astype(np.int64)])


def build_cloud(
    part,
    obstacles=None,
    *,
    tol: float,
    margin: float,
    sizes=(6.0, 1.5),
    grid=None,
    grid_shape=None,
) -> Cloud:
    """Index part and obstacle points in a voxel hierarchy (``sizes`` in mm, coarsest first).

    Each size must be an integer multiple of the next, so a voxel lies in
    exactly one voxel of the coarser level. Part and obstacle points are keyed
    apart, so every cluster has one kind (one shrink value). ``grid`` (one
    flat index into ``grid_shape`` per part point, −1 for none) records the
    (u, v) grid the part points were sampled on (`Cloud.grid`), for
    `carry_hint`.
    """
    part = np.asarray(part, float).reshape(-1, 3)
    obst = np.zeros((0, 3)) if obstacles is None else np.asarray(obstacles, float).reshape(-1, 3)
    points = np.concatenate([part, obst])
    obstacle = np.concatenate([np.zeros(len(part), bool), np.ones(len(obst), bool)])
    n = points.shape[0]
    gidx = None
    if grid is not None:
        gidx = np.concatenate([np.asarray(grid, np.int64), np.full(len(obst), -1, np.int64)])
    lo = points.min(axis=0) - 1e-6 if n else np.zeros(3)
    if n:
        # Store the points cluster by cluster (coarsest voxel, then finer ones):
        # the kernel walks a cluster's members, children and centres in memory
        # order instead of jumping about the cloud.
        order = [_voxel_keys(points, obstacle, lo, size) for size in sorted(sizes, reverse=True)]
        cols = [c[:, d] for c in reversed(order) for d in (3, 2, 1, 0)]
        perm = np.lexsort(cols)
        points, obstacle = points[perm], obstacle[perm]
        if gidx is not None:
            gidx = gidx[perm]
    shrink = np.where(obstacle, -margin, tol)
    levels = []
    # Finest first: points → voxels, then voxels → coarser voxels.
    child_of = None
    for size in sorted(sizes):
        keys = _voxel_keys(points, obstacle, lo, size)
        # The points are sorted voxel by voxel at every level: number the
        # voxels in that order (a coarse voxel's children get consecutive ids).
        change = np.ones(n, bool)
        change[1:] = (keys[1:] != keys[:-1]).any(axis=1)
        inverse = np.cumsum(change) - 1
        nc = int(change.sum())
        counts = np.bincount(inverse, minlength=nc)
        centres = np.zeros((nc, 3))
        np.add.at(centres, inverse, points)
        centres /= np.maximum(counts, 1)[:, None]
        dist = np.linalg.norm(points - centres[inverse], axis=1)
        radii = np.zeros(nc)
        np.maximum.at(radii, inverse, dist)
        by = np.lexsort((np.arange(n), dist, inverse))
        first = np.concatenate([[0], np.cumsum(counts)])
        rep = by[first[:-1]]
        if child_of is None:
            children = np.argsort(inverse, kind="stable")
            offsets = first
        else:
            # Children are the finer clusters; each lies in one coarse voxel.
            parent = inverse[child_of]
            children = np.argsort(parent, kind="stable")
            offsets = np.concatenate([[0], np.cumsum(np.bincount(parent, minlength=nc))])
        levels.append(
            Level(
                size,
                cKDTree(centres),
                centres,
                radii,
                rep,
                shrink[rep],
                offsets,
                children,
                *disc_bounds(points, inverse, centres),
            )  # fmt: skip
        )
        # One representative point per cluster, to key the next (coarser) level.
        child_of = rep
    grid_at = None
    if gidx is not None:
        grid_shape = (int(grid_shape[0]), int(grid_shape[1]))
        grid_at = np.full(grid_shape[0] * grid_shape[1], -1, np.int64)
        on = gidx >= 0
        grid_at[gidx[on]] = np.flatnonzero(on)
    else:
        grid_shape = None
    return Cloud(
        points, obstacle, shrink, cKDTree(points), tuple(reversed(levels)), gidx, grid_shape,
        grid_at,
    )  # fmt: skip


# ---------------------------------------------------------------------------
# The per-point kernel


class KernelState:
    """What the compiled kernel keeps for one scene in one process: its record, its counters.

    ``stats`` (8,) int64: the work counters `_kernel.point_kernel` accumulates
    (`scene_stats`); ``record``: the scene as the kernels take it
    (`_records.Kernel`, with the carry memo), built the first time a compiled
    kernel runs (`kernel_record`). A pickled copy starts empty: each worker
    process builds its own.
    """

    def __init__(self):
        self.stats = np.zeros(8, np.int64)
        self.record = None

    def __reduce__(self):
        return (KernelState, ())


@dataclass(frozen=True)
class Scene:
    """What the per-point kernel reads (angles in radians, lengths in mm), and its state.

    ``state`` (`KernelState`, not an argument) belongs to this scene: the
    compiled kernel's arrays and counters, made when first needed; a scene
    made anew (`dataclasses.replace`) gets its own.
    """

    cutter: Cutter
    cloud: Cloud
    theta: np.ndarray
    lam: np.ndarray
    tol: float
    margin: float
    compiled: bool = True
    theta_deg: np.ndarray | None = None
    lam_deg: np.ndarray | None = None
    near_cloud: Cloud | None = None
    state: KernelState = field(default_factory=KernelState, init=False, repr=False, compare=False)

    @property
    def near(self) -> Cloud:
        """The cloud of the near stage (samples + refinement + obstacles), else `cloud`."""
        return self.cloud if self.near_cloud is None else self.near_cloud

    @property
    def step(self) -> float:
        return float(self.lam[1] - self.lam[0]) if self.lam.size > 1 else 1.0

    @property
    def lam_hi(self) -> float:
        return float(self.lam[-1])


def _label(cloud: Cloud, idx, dist, r_near):
    """True where a blocking point counts as rear gouging (a part point near the contact)."""
    return ~cloud.obstacle[idx] & (dist <= r_near)


def point_blocked(scene: Scene, P, F, settled=None) -> tuple[np.ndarray, np.ndarray]:
    """Cells where the tool at contact P (frame F) enters a cloud point.

    Parameters
    ----------
    P : (3,) float, mm; F : (3, 3) float, rows X_L, Y_L, Z_L
    settled : (k, n) bool or None, cells already rejected (skipped; their
        result is left False). None tests every cell.

    Returns
    -------
    rg, gc : (k, n) bool — blocked by part points near the contact (rear
        gouging) / by other part points or obstacles (global collision). A
        cell blocked by both is reported under ``rg`` only.
    """
    cutter, cloud = scene.cutter, scene.cloud
    k, n = scene.theta.size, scene.lam.size
    R, r, Rp = cutter.radius, cutter.corner_radius, cutter.torus_radius
    step, lam_hi = scene.step, scene.lam_hi
    settled = np.zeros((k, n), bool) if settled is None else settled.copy()
    rg = np.zeros((k, n), bool)
    gc = np.zeros((k, n), bool)
    if cloud.points.shape[0] == 0:
        return rg, gc
    slack = max(scene.tol, scene.margin)
    r_near = near_radius(cutter, slack)
    ct, st = np.cos(scene.theta), np.sin(scene.theta)
    P = np.asarray(P, float)
    F = np.asarray(F, float)

    def mark(j, cells, is_rg):
        rg[j[is_rg], cells[is_rg]] = True
        keep = ~is_rg & ~rg[j, cells]
        gc[j[keep], cells[keep]] = True
        settled[j, cells] = True

    nc = scene.near
    if scene.compiled and len(cloud.levels) == 2 and len(nc.levels) == 2:
        _compiled(scene, P, F, settled, rg, gc)
        return rg, gc
    near = np.asarray(nc.tree.query_ball_point(P, r_near), dtype=np.int64)
    near.sort()
    loc_near = (nc.points[near] - P) @ F.T
    dist_near = np.linalg.norm(loc_near, axis=1)

    # --- λ = 0: the tool stands on its flat bottom, tip at P, for every θ.
    if n and not settled[:, 0].all():
        hit_rg, hit_gc = _upright_hits(scene, P, F, near, loc_near, dist_near, r_near)
        free0 = ~settled[:, 0]
        rg[:, 0] = hit_rg & free0
        gc[:, 0] = hit_gc & ~hit_rg & free0
        settled[:, 0] |= rg[:, 0] | gc[:, 0]

    # --- near stage: exact cutting part against points near the contact.
    shrink = nc.shrink[near]
    keep = loc_near[:, 2] > shrink  # the convex cutting part stays above the tangent plane
    idx, loc, shrink = near[keep], loc_near[keep], shrink[keep]
    if idx.size:
        x, y, h = loc[:, 0:1], loc[:, 1:2], loc[:, 2:3]
        b_all = -x * st + y * ct
        pi, j = np.nonzero(np.abs(b_all) < R - shrink[:, None])
        if pi.size:
            a = x[pi, 0] * ct[j] + y[pi, 0] * st[j]
            b = b_all[pi, j]
            c = h[pi, 0] - r
            s, phi = np.hypot(a, c), np.arctan2(c, a)
            lo, hi = rect_intervals(s, phi, b, bounding_rect(cutter), Rp, -shrink[pi], lam_hi)
            i0, i1 = cell_ranges(lo.ravel(), hi.ravel(), step, n)
            rows, cells = expand_cells(i0, i1)
            pr = rows // lo.shape[1]
            jj = j[pr]
            open_ = ~settled[jj, cells]
            pr, jj, cells = pr[open_], jj[open_], cells[open_]
            ang = phi[pr] + scene.lam[cells]
            ap, cp = s[pr] * np.cos(ang), s[pr] * np.sin(ang)
            sd = cutter_profile_sd(cutter, np.hypot(ap + Rp, b[pr]), cp + r)
            hit = sd < -shrink[pi[pr]]
            mark(jj[hit], cells[hit], ~nc.obstacle[idx[pi[pr[hit]]]])

    # --- far stage: flank and holder cylinders against every point, clustered.
    _far_stage(scene, P, F, r_near, settled, mark, ct, st)
    return rg, gc


def scene_stats(scene: Scene) -> np.ndarray:
    """(8,) int64: the compiled kernel's work counters for this scene in this process.

    See `_kernel.point_kernel`; they live in the scene's `KernelState`.
    """
    return scene.state.stats


def box_inside(cutter: Cutter, rho, z, grow):
    """Inside a tool cylinder (flank or holder) grown by ``grow`` in radius and at both ends.

    For obstacle points (grow = margin > 0) this box growth is a superset of
    the rounded offset (``sd < margin``) near the cylinders' rims; the A-map
    and its brute-force twin both use the union of the two (conservative).
    For part points (grow = −tol) it is the exact erosion, implied by ``sd < −tol``
    (holder segments of one radius joined: `merged_spans`).
    """
    grow = np.asarray(grow, float)
    spans = [(cutter.radius, cutter.corner_radius, cutter.length)] + merged_spans(cutter)
    hit = np.zeros(np.broadcast(rho, z, grow).shape, bool)
    for rad, z0, z1 in spans:
        hit |= (rho <= rad + grow) & (z >= z0 - grow) & (z <= z1 + grow) & (rad + grow > 0)
    return hit


def tool_hit(cutter: Cutter, rho, z, grow):
    """A point (axial coordinates) counts as hit: ``sd < grow`` or inside a grown cylinder."""
    return (tool_profile_sd(cutter, rho, z) < grow) | box_inside(cutter, rho, z, grow)


def ball_may_hit(cutter: Cutter, rho, z, radius, grow):
    """A ball (centre in axial coordinates) may contain a hit point (`tool_hit`): conservative."""
    slack = np.where(grow > 0, grow * np.sqrt(2.0), grow)
    return tool_profile_sd(cutter, rho, z) < radius + slack


def have_compiled() -> bool:
    """True when the numba kernel (`_kernel`) is importable."""
    try:
        import sculptcam.amap._kernel  # noqa: F401
    except ImportError:
        return False
    return True


def _record_cloud(cloud: Cloud, grid: tuple):
    """A two-level cloud as the kernels take it (`_records.Cloud`), with its ``grid``."""
    from sculptcam.amap._records import Cloud as CloudRecord

    top, fine = cloud.levels
    return CloudRecord(
        cloud.points, cloud.shrink, cloud.obstacle, LevelRecord(*top), LevelRecord(*fine), *grid,
    )  # fmt: skip


def _grids(scene: Scene):
    """((grid, grid_at, gu, gv) of the far cloud, of the near cloud, (nfu, nfv)) for the hint.

    Without the sample grid (`make_scene` ``grid_shape``) the hint is not
    carried and every grid is one node with no point; a near cloud off any
    grid has no node for any point.
    """
    cloud, near = scene.cloud, scene.near
    if cloud.grid is None:
        none = (np.full(1, -1, np.int64), np.full(1, -1, np.int64), 1, 1)
        return none, none, (1, 1)
    gu, gv = cloud.grid_shape
    if near.grid is not None:
        ngrid = (near.grid, near.grid_at, *near.grid_shape)
    else:
        ngrid = (np.full(near.points.shape[0], -1, np.int64), np.full(1, -1, np.int64), 1, 1)
    ngu, ngv = ngrid[2], ngrid[3]
    nfu = (ngu - 1) // (gu - 1) if gu > 1 else 1
    nfv = (ngv - 1) // (gv - 1) if gv > 1 else 1
    return (cloud.grid, cloud.grid_at, gu, gv), ngrid, (int(nfu), int(nfv))


def kernel_record(scene: Scene):
    """The scene as the compiled kernels take it (`_records.Kernel`), made once per process.

    The tool (the cutter with its holder rows joined, `merged_spans`; the
    flank and holder cylinders, `tool_rects`), the grids, both clouds with
    their clusters and sample grids, the cluster-query radii (level-0 centres
    around the tube centre, the near cloud's two levels around P, each with
    1e-9 mm of rounding room), `_far_rg_free`, and the scene's state (the
    counters, the carry memo). Kept in ``scene.state``.
    """
    state = scene.state
    if state.record is not None:
        return state.record
    from sculptcam.amap._records import Grid, Kernel

    cutter, cloud, near = scene.cutter, scene.cloud, scene.near
    r_near = near_radius(cutter, max(scene.tol, scene.margin))
    rects = np.array([[rc.radius, rc.c0, rc.c1] for rc in tool_rects(cutter)], float)
    l0, _ = cloud.levels
    n0, n1 = near.levels
    far_grid, near_grid, (nfu, nfv) = _grids(scene)
    size = 2 * max(cloud.points.shape[0], near.points.shape[0]) + 2
    state.record = Kernel(
        cutter.record(),
        holder_rows(merged_spans(cutter)),
        rects,
        Grid(np.cos(scene.theta), np.sin(scene.theta), scene.lam),
        _record_cloud(near, near_grid),
        _record_cloud(cloud, far_grid),
        float(r_near),
        float(lowest_height(cutter, scene.lam_hi)),
        float(reach(cutter) + l0.max_radius + scene.margin + 1e-9),
        float(r_near + n1.max_radius + n0.max_radius + 1e-9),
        float(r_near + n1.max_radius + 1e-9),
        bool(_far_rg_free(scene, r_near)),
        nfu,
        nfv,
        state.stats,
        np.full(size, -1, np.int64),
    )
    return state.record


def clusters_in_reach(kr, P, F) -> tuple[np.ndarray, np.ndarray]:
    """(near1, nodes0): the clusters `_kernel.point_kernel` is given at contact P (frame F).

    ``kr`` the scene's `_records.Kernel`. Every cluster within the radii
    (brute force over the coarse centres, sorted): the near cloud's fine
    clusters around P, the far cloud's level-0 clusters around the tube
    centre. The kernel culls each one it is given, so the boundary's
    rounding (1e-9 mm) only adds clusters that find nothing.
    """
    from sculptcam.amap._kcells import within, within2

    n0 = kr.near.top
    nodes0 = within(kr.far.top.centres, P + kr.cutter.corner_radius * F[2], kr.radius0)
    near1 = within2(n0.centres, n0.offsets, n0.children, kr.near.fine.centres, P, kr.rn0, kr.rn1)
    return near1, nodes0


def _far_rg_free(scene: Scene, r_near: float) -> bool:
    """No part point within ``r_near`` of the contact can enter a holder cylinder.

    Such a point is tested against the holder rows only (the near stage met
    it with the cutting part) and would be RG: its height above the tube
    centre along the axis is at most r_near + r_f, below every holder row's
    start grown by the part points' growth (−tol). `_kernel.point_kernel`
    then labels every far-stage hit GC, which a hint needs.
    """
    rects = tool_rects(scene.cutter)
    part = ~scene.cloud.obstacle
    if len(rects) < 2 or not part.any():
        return True
    g_max = float(-scene.cloud.shrink[part].min())
    lowest = float(min(rc.c0 for rc in rects[1:])) - g_max
    return lowest > r_near + scene.cutter.corner_radius + 1e-6


def _compiled(scene, P, F, settled, rg, gc, who=None, hint=None, late=None):
    """`_kernel.point_kernel` at contact P (frame F) on these cells, from ``hint`` if given."""
    from sculptcam.amap._kernel import point_kernel
    from sculptcam.amap._records import Cells

    kr = kernel_record(scene)
    if who is None:
        who = np.full(settled.shape, -1, np.int64)
    has_hint = hint is not None
    if not has_hint:
        hint = np.empty((0, 0), np.int64)
    if late is None:
        late = np.zeros((0, 0), np.bool_)
    near1, nodes0 = clusters_in_reach(kr, P, F)
    far_free = has_hint and kr.far_free
    point_kernel(kr, P, F, near1, nodes0, Cells(settled, rg, gc, who), hint, has_hint, far_free,
                 late)  # fmt: skip


def can_hint(scene: Scene) -> bool:
    """True when `point_blocked_hinted` runs for this scene (the compiled two-level kernel)."""
    return (
        scene.compiled
        and scene.cloud.points.shape[0] > 0
        and len(scene.cloud.levels) == 2
        and len(scene.near.levels) == 2
    )


def point_blocked_hinted(scene: Scene, P, F, settled, hint, late=None):
    """`point_blocked` (compiled kernel, `can_hint`) starting from a neighbour's blockers.

    Parameters
    ----------
    P, F, settled : as `point_blocked` (``settled`` not None)
    hint : (k, n) int64 or None, the ``who`` of a neighbouring contact
        (carried along: `carry_hint`): the point that blocked each cell
        there (< 0: none). Those points are tested first where that keeps
        every cell and every label that reaches the A-map as without the
        hint (`_kernel.point_kernel`: when no obstacle point is near the
        contact and `_far_rg_free`), so cells blocked here too settle before
        the search.
    late : (k, n) bool or None: the cells around the neighbour's run ends
        (`amap._late_cells`), whose far-stage hints wait for the near stage

    Returns
    -------
    rg, gc : as `point_blocked` (the same cells blocked; inside a blocked run
        a cell may be GC where `point_blocked` says RG)
    who : (k, n) int64, the blockers found here (the next contact's hint)
    """
    k, n = scene.theta.size, scene.lam.size
    settled = settled.copy()
    rg = np.zeros((k, n), bool)
    gc = np.zeros((k, n), bool)
    who = np.full((k, n), -1, np.int64)
    P = np.asarray(P, float)
    F = np.asarray(F, float)
    _compiled(scene, P, F, settled, rg, gc, who, hint, late)
    return rg, gc, who


def carry_hint(scene: Scene, hint, Pp, Fp, P, F, du: int, dv: int) -> np.ndarray:
    """A neighbour's ``who`` carried to this contact (`_khint.carry_hint`): the next hint.

    (Pp, Fp): the neighbour, (du, dv) sample-grid nodes before (P, F). Without
    the sample grid (`make_scene` ``grid_shape``) the hint is returned as it is.
    """
    from sculptcam.amap._khint import carry_hint as _carry

    if scene.cloud.grid is None:
        return hint
    return _carry(
        kernel_record(scene), np.ascontiguousarray(hint, np.int64), np.asarray(Pp, float),
        np.asarray(Fp, float), np.asarray(P, float), np.asarray(F, float), int(du), int(dv),
    )  # fmt: skip


def _upright_hits(scene, P, F, near, loc_near, dist_near, r_near):
    """(rg, gc) booleans for the λ = 0 pose (tip at P, axis n)."""
    cutter, cloud, nc = scene.cutter, scene.cloud, scene.near
    hit = tool_hit(
        cutter, np.hypot(loc_near[:, 0], loc_near[:, 1]), loc_near[:, 2], -nc.shrink[near]
    )
    is_rg = _label(nc, near[hit], dist_near[hit], r_near)
    hit_rg, hit_gc = bool(is_rg.any()), bool((~is_rg).any())
    if hit_gc and hit_rg:
        return True, True
    top = max([cutter.length] + [z1 for _, _, z1 in holder_spans(cutter)])
    wide = max([cutter.radius] + [rad for rad, _, _ in holder_spans(cutter)])
    levels = cloud.levels
    radius = np.hypot(top, wide) + levels[0].max_radius + scene.margin
    nodes = np.asarray(levels[0].tree.query_ball_point(P, radius), dtype=np.int64)
    for li, lv in enumerate(levels):
        if nodes.size == 0:
            break
        loc = (lv.centres[nodes] - P) @ F.T
        rho = np.hypot(loc[:, 0], loc[:, 1])
        nodes = nodes[ball_may_hit(cutter, rho, loc[:, 2], lv.radii[nodes], -lv.shrink[nodes])]
        nodes = _children(lv, nodes)
        if li == len(levels) - 1 and nodes.size:
            lm = (cloud.points[nodes] - P) @ F.T
            hit = tool_hit(cutter, np.hypot(lm[:, 0], lm[:, 1]), lm[:, 2], -cloud.shrink[nodes])
            is_rg = _label(cloud, nodes[hit], np.linalg.norm(lm[hit], axis=1), r_near)
            hit_rg |= bool(is_rg.any())
            hit_gc |= bool((~is_rg).any())
    return hit_rg, hit_gc


def _children(lv: Level, nodes, j=None):
    """Children of ``nodes`` (with their θ bins ``j`` repeated, if given)."""
    counts = lv.offsets[nodes + 1] - lv.offsets[nodes]
    pair = np.repeat(np.arange(nodes.size), counts)
    first = np.repeat(lv.offsets[nodes] - np.concatenate([[0], np.cumsum(counts)[:-1]]), counts)
    kids = lv.children[first + np.arange(pair.size)]
    return kids if j is None else (kids, j[pair])


def _rect_cells(scene, s, phi, b, grow):
    """Cell ranges (P, 4·rects) of the flank and holder cylinders."""
    cutter = scene.cutter
    i0s, i1s = [], []
    for rect in tool_rects(cutter):
        lo, hi = rect_intervals(s, phi, b, rect, cutter.torus_radius, grow, scene.lam_hi)
        i0, i1 = cell_ranges(lo, hi, scene.step, scene.lam.size)
        i0s.append(i0)
        i1s.append(i1)
    return np.concatenate(i0s, axis=1), np.concatenate(i1s, axis=1)


def _far_stage(scene, P, F, r_near, settled, mark, ct, st):
    cutter, cloud = scene.cutter, scene.cloud
    k, n = scene.theta.size, scene.lam.size
    r = cutter.corner_radius
    C = P + r * F[2]
    rho_max = max(rc.radius for rc in tool_rects(cutter))
    h_floor = lowest_height(cutter, scene.lam_hi)
    levels = cloud.levels
    lv0 = levels[0]
    nodes = np.asarray(
        lv0.tree.query_ball_point(C, reach(cutter) + lv0.max_radius + scene.margin),
        dtype=np.int64,
    )
    if nodes.size == 0:
        return
    nodes.sort()
    loc = (lv0.centres[nodes] - P) @ F.T
    grow = lv0.radii[nodes] - lv0.shrink[nodes]
    b_all = -loc[:, 0:1] * st + loc[:, 1:2] * ct
    ok = (np.abs(b_all) - np.maximum(grow, 0)[:, None] <= rho_max) & (
        loc[:, 2:3] + grow[:, None] >= h_floor
    )
    pi, j = np.nonzero(ok)
    nodes = nodes[pi]
    for li, lv in enumerate(levels):
        if nodes.size == 0:
            return
        loc = (lv.centres[nodes] - P) @ F.T
        grow = lv.radii[nodes] - lv.shrink[nodes]
        a = loc[:, 0] * ct[j] + loc[:, 1] * st[j]
        b = -loc[:, 0] * st[j] + loc[:, 1] * ct[j]
        c = loc[:, 2] - r
        ok = (np.abs(b) - np.maximum(grow, 0) <= rho_max) & (loc[:, 2] + grow >= h_floor)
        nodes, j, a, b, c, grow = nodes[ok], j[ok], a[ok], b[ok], c[ok], grow[ok]
        p0, p1 = _rect_cells(scene, np.hypot(a, c), np.arctan2(c, a), b, grow)
        live = (p0 <= p1).any(axis=1)
        nodes, j, p0, p1 = nodes[live], j[live], p0[live], p1[live]
        if nodes.size == 0:
            return
        # Sure hits: each cluster's representative point, exact.
        _exact_points(scene, lv.rep[nodes], j, P, F, settled, mark, r_near, ct, st)
        # Open the clusters that could still block an unsettled cell.
        S = np.concatenate([np.zeros((k, 1), np.int64), np.cumsum(settled, axis=1)], axis=1)
        jj = np.broadcast_to(j[:, None], p0.shape)
        hi_c = np.clip(p1, -1, n - 1)
        lo_c = np.clip(p0, 0, n)
        covered = S[jj, hi_c + 1] - S[jj, lo_c]
        need = ((p0 <= p1) & (covered < hi_c - lo_c + 1)).any(axis=1)
        nodes, j = _children(lv, nodes[need], j[need])
        if li == len(levels) - 1:
            _exact_points(scene, nodes, j, P, F, settled, mark, r_near, ct, st)


def _exact_points(scene, idx, j, P, F, settled, mark, r_near, ct, st):
    """Exact flank/holder intervals of cloud points ``idx`` at θ bins ``j``; marks hits."""
    if idx.size == 0:
        return
    cloud, r = scene.cloud, scene.cutter.corner_radius
    lm = (cloud.points[idx] - P) @ F.T
    a = lm[:, 0] * ct[j] + lm[:, 1] * st[j]
    b = -lm[:, 0] * st[j] + lm[:, 1] * ct[j]
    c = lm[:, 2] - r
    i0, i1 = _rect_cells(scene, np.hypot(a, c), np.arctan2(c, a), b, -cloud.shrink[idx])
    _mark_ranges(cloud, idx, np.linalg.norm(lm, axis=1), j, i0, i1, settled, mark, r_near)


def _mark_ranges(cloud, idx, dist, j, i0, i1, settled, mark, r_near):
    """Mark the unsettled cells of ragged ranges as blocked, labelled per point."""
    rows, cells = expand_cells(i0.ravel(), i1.ravel())
    if rows.size == 0:
        return
    pr = rows // i0.shape[1]
    jj = j[pr]
    open_ = ~settled[jj, cells]
    pr, jj, cells = pr[open_], jj[open_], cells[open_]
    mark(jj, cells, _label(cloud, idx[pr], dist[pr], r_near))


def chunk_blocked(scene: Scene, points, frames, reason, index=None, rg_code=3, gc_code=4) -> None:
    """`amap._reasons`' hinted loop (`can_hint`) over a chunk in one compiled call.

    The same per-point steps as `carry_hint`, `_khint.late_cells` and
    `point_blocked_hinted` called point by point (`_kernel.chunk_reasons`):
    ``reason`` (c, k, n) int8 gets ``rg_code`` / ``gc_code`` at the open cells
    they block. ``index``: the points' sample indices (neighbours' blockers
    are carried along when the scene knows the sample grid).
    """
    from sculptcam.amap._kernel import chunk_reasons

    points = np.ascontiguousarray(points, float)
    frames = np.ascontiguousarray(frames, float)
    carry = index is not None and scene.cloud.grid is not None
    index = np.arange(points.shape[0]) if index is None else np.asarray(index, np.int64)
    chunk_reasons(
        kernel_record(scene), points, frames, index, bool(carry), reason, int(rg_code),
        int(gc_code),
    )  # fmt: skip
