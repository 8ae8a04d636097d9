"""Benchmark: a 3-axis ball-end raster of a job's surface, timed by the controller model.

The reference a five-axis finish is measured against: what a shop does with a
3-axis machine and a ball-end mill. The raster is planned by drop-cutter on
the job's surface and timed with the same controller time model
(`sculptcam.machine.timing`) and machine file as `sculptcam post`'s
"controller" time, with A = C = 0 throughout. Prints one JSON object.

    python benchmarks/bench_raster3.py                       # chair seat, along X and along Y
    python benchmarks/bench_raster3.py JOB --radius 6 --along x
    python benchmarks/bench_raster3.py --along y --passes 80   # a given pass count, no search

Method
------
- **Surface mesh.** The job's surface (`surface.domain` of its file) is
  evaluated on a uniform (u, v) grid and split into triangles. The grid
  spacing follows from the largest principal curvature κ so that a triangle's
  sag κ d²/8 over its diagonal d stays within ``--mesh-sag`` (default
  0.001 mm).
- **Drop-cutter.** At an (x, y) the ball's centre is put as high as any
  triangle demands: for each triangle the facet case (the centre at R along
  the facet's normal, contact inside the facet), its three edges (a circle of
  radius √(R² − d²) in the edge's vertical plane resting on the edge, contact
  within the edge) and its vertices (centre at √(R² − d²) above the vertex).
  The tip is the centre less R. Triangles come from a uniform XY bucket grid
  of their boxes grown by R; a triangle whose top plus R is below the best
  centre so far is skipped. A ball whose XY disc meets no triangle touches
  nothing.
- **Passes.** Parallel lines along X (``--along x``: y constant) or along Y,
  a constant step-over s over the whole surface, the first and the last pass
  with the tool centre on the edges of the surface's XY projection. A pass is
  sampled every ``--sample`` mm (default 0.1) and cut only where the tool
  centre is over the surface's projection (the run ends located by bisection):
  there the ball touches the surface; elsewhere nothing is cut.
- **Points along a pass.** From the dense drop-cutter samples, the fewest
  points such that the chord between two written points stays within the
  job's ``tolerances.inward`` below the sampled tip path (into the material
  on convex stretches) and within ``tolerances.outward`` (resolved:
  min(τ, h/5)) above it: the chord bounds the five-axis planner's own chords
  follow; both are within the profile tolerance τ. The controller's blending
  (the ``G64 P`` the post writes for the job) adds at most P.
- **Step-over rule.** The largest constant step for which the material
  left, measured on the actual surface everywhere (between every two
  neighbouring passes and at the edges), is at most h: the program's tip
  polylines sweep the ball (a capsule per segment), and at surface points on
  a grid (``--measure`` mm across the passes, 0.5 mm along them) the material
  left is the distance along the surface normal to the first capsule the
  normal line enters (negative: the point is inside the tool, a gouge). The
  highest grid values are refined by golden-section search across the
  passes. The pass count is searched (`search_passes`): from the flat ball's
  step 2√(2Rh − h²) upward by a fit of the measured scallop to a + b s²,
  then bisection, so that n passes stay within h and n − 1 do not. The
  slope across the passes sets the step: passes s apart in XY are
  s / cos α apart on a surface sloping by α across them. The ball alone cuts
  here (the shank above it would only remove more on steep walls). Where the
  surface falls away at an edge across the passes, the ball over the edge
  touches it R sin α uphill and leaves R (1 − √(1 − tan² α)) at the edge
  itself; that counts against h like any cusp.
- **Links.** Zig-zag: each pass is cut in the opposite sense of the one
  before. From the end of a run to the start of the next, the link stays at
  cutting height (a drop-cutter feed along the straight XY line, written
  with the same chord rule) when the two are within ``--low-link`` step-overs
  (default 1.5) of each other in XY; else the tool rises (G0) ``post.clearance``
  above the highest of both ends and the drop-cutter height along the line,
  traverses, descends to 1 mm above the start and feeds in. The program
  starts with that descent over the first point and ends with a retract of
  ``post.clearance``.
- **Time.** Every block becomes a segment of `machine.timing.program_time`
  in the machine's joint coordinates (identity kinematics, A = C = 0: the tip
  times the axis directions), G94 at the job's ``post.feed``, rapids at the
  velocity limits, blended at the job's ``G64 P``
  (`postproc.options.blend_tolerance`), under the controller limits of the
  job's machine file (`machine.timing.controller_limits`). The programmed
  time (each block at its feed held to the axis velocity limits, no
  acceleration) is reported beside it.
- **Obstacles.** The raster ignores the job's obstacles (the chair seat's
  arch): a vertical Ø2R ball with the job's holder may collide where the arch
  spans the seat. The report counts the CL points where the tool (ball, shank
  up to the job's cutter length, the job's holder; and with the spindle above
  it) contains a sample of an obstacle mesh (1 mm spacing).

Output
------
``raster`` per direction: passes, step-over, the measured max scallop (and
where), the max gouge, CL points, CC and CL path length, link length (low
and high), the controller time: total, cutting, links, air (the first
descent and the last retract); the programmed times (total and cutting), and
the step search's trials; ``obstacles`` the collision counts; ``seconds`` the
benchmark's own runtime per part.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numba import njit

ROOT = Path(__file__).resolve().parent.parent
DEFAULT_JOB = ROOT / "samples" / "chair_seat" / "job.yaml"

#: mm, the approach feed's height above a run's first point after a high link
APPROACH = 1.0
#: mm, along-pass spacing of the surface points the scallop is measured at
MEASURE_ALONG = 0.5
#: mm, how far along the normal the material left is followed (beyond: uncut)
T_MAX = 1.0
#: surface grid points refined by golden-section search across the passes
REFINE = 400
#: the pass search gives up at this many times the flat ball's pass count
MAX_PASS_FACTOR = 8


# ---------------------------------------------------------------------------
# Bucket grid over XY boxes


def bucket(boxes: np.ndarray, grow: float, cell: float):
    """A uniform XY grid listing the items whose box, grown by ``grow``, meets each cell.

    Parameters
    ----------
    boxes : (n, 4) float, mm, ``xmin, xmax, ymin, ymax`` of each item
    grow : float, mm, added on every side
    cell : float, mm, the cell size

    Returns
    -------
    grid : (x0, y0, cell, nx, ny) of the grid
    start, items : CSR lists: cell ``iy * nx + ix`` holds ``items[start[c]:start[c + 1]]``
    """
    x0 = float(boxes[:, 0].min() - grow)
    y0 = float(boxes[:, 2].min() - grow)
    nx = int(math.ceil((boxes[:, 1].max() + grow - x0) / cell)) + 1
    ny = int(math.ceil((boxes[:, 3].max() + grow - y0) / cell)) + 1
    ix0 = np.floor((boxes[:, 0] - grow - x0) / cell).astype(np.int64)
    ix1 = np.floor((boxes[:, 1] + grow - x0) / cell).astype(np.int64)
    iy0 = np.floor((boxes[:, 2] - grow - y0) / cell).astype(np.int64)
    iy1 = np.floor((boxes[:, 3] + grow - y0) / cell).astype(np.int64)
    start, items = _csr(ix0, ix1, iy0, iy1, nx, ny)
    return (x0, y0, float(cell), nx, ny), start, items


@njit(cache=True)
def _csr(ix0, ix1, iy0, iy1, nx, ny):
    count = np.zeros(nx * ny + 1, np.int64)
    for k in range(ix0.size):
        for iy in range(iy0[k], iy1[k] + 1):
            for ix in range(ix0[k], ix1[k] + 1):
                count[iy * nx + ix + 1] += 1
    start = np.cumsum(count)
    fill = start[:-1].copy()
    items = np.empty(start[-1], np.int64)
    for k in range(ix0.size):
        for iy in range(iy0[k], iy1[k] + 1):
            for ix in range(ix0[k], ix1[k] + 1):
                c = iy * nx + ix
                items[fill[c]] = k
                fill[c] += 1
    return start, items


# ---------------------------------------------------------------------------
# Drop-cutter: a ball of radius R dropped onto triangles


@njit(cache=True)
def _drop_triangle(x, y, ax, ay, az, bx, by, bz, cx, cy, cz, R, best, cc):
    """Raise ``best`` (ball-centre z) to what one triangle demands; ``cc`` the contact.

    Vertex, edge and facet cases. Returns the new ``best``; ``cc`` (3,) is
    overwritten with the contact point whenever ``best`` rises.
    """
    R2 = R * R
    # vertices
    for px, py, pz in ((ax, ay, az), (bx, by, bz), (cx, cy, cz)):
        d2 = (x - px) ** 2 + (y - py) ** 2
        if d2 <= R2:
            z = pz + math.sqrt(R2 - d2)
            if z > best:
                best = z
                cc[0], cc[1], cc[2] = px, py, pz
    # edges: a circle of radius sqrt(R² − d²) in the edge's vertical plane on the edge line
    for px, py, pz, qx, qy, qz in (
        (ax, ay, az, bx, by, bz),
        (bx, by, bz, cx, cy, cz),
        (cx, cy, cz, ax, ay, az),
    ):
        ex, ey = qx - px, qy - py
        le2 = ex * ex + ey * ey
        if le2 < 1e-24:
            continue
        le = math.sqrt(le2)
        sc = ((x - px) * ex + (y - py) * ey) / le  # along the edge, mm
        d2 = (x - px) ** 2 + (y - py) ** 2 - sc * sc
        if d2 > R2:
            continue
        r = math.sqrt(max(R2 - d2, 0.0))
        m = (qz - pz) / le
        root = math.sqrt(1.0 + m * m)
        s_contact = sc + r * m / root
        if 0.0 <= s_contact <= le:
            z = pz + m * sc + r * root
            if z > best:
                best = z
                f = s_contact / le
                cc[0], cc[1], cc[2] = px + f * ex, py + f * ey, pz + f * (qz - pz)
    # facet
    ux, uy, uz = bx - ax, by - ay, bz - az
    vx, vy, vz = cx - ax, cy - ay, cz - az
    nx = uy * vz - uz * vy
    ny = uz * vx - ux * vz
    nz = ux * vy - uy * vx
    nn = math.sqrt(nx * nx + ny * ny + nz * nz)
    if nn > 0.0:
        nx, ny, nz = nx / nn, ny / nn, nz / nn
        if nz < 0.0:
            nx, ny, nz = -nx, -ny, -nz
        if nz > 1e-12:
            zc = az + (R - nx * (x - ax) - ny * (y - ay)) / nz
            # contact point: centre − R n, tested in the XY projection
            qx, qy = x - R * nx, y - R * ny
            if zc > best and _inside_xy(qx, qy, ax, ay, bx, by, cx, cy):
                best = zc
                cc[0], cc[1], cc[2] = qx, qy, zc - R * nz
    return best


@njit(cache=True)
def _inside_xy(x, y, ax, ay, bx, by, cx, cy):
    """(x, y) in the closed XY projection of a triangle (any orientation)."""
    d1 = (bx - ax) * (y - ay) - (by - ay) * (x - ax)
    d2 = (cx - bx) * (y - by) - (cy - by) * (x - bx)
    d3 = (ax - cx) * (y - cy) - (ay - cy) * (x - cx)
    eps = 1e-12 * (abs(d1) + abs(d2) + abs(d3))
    neg = d1 < -eps or d2 < -eps or d3 < -eps
    pos = d1 > eps or d2 > eps or d3 > eps
    return not (neg and pos)


@njit(cache=True)
def drop_cutter(
    qx, qy, V, T, tbox, start, items, czmax, offsets, gaps, gx0, gy0, cell, gnx, gny, R
):
    """Tip heights of a vertical ball of radius R dropped at (qx, qy) onto a triangle mesh.

    The cells around the query are visited nearest first (``offsets``); a cell
    or a triangle is skipped when its top, raised by the most the ball can
    gain at its XY distance d (√(R² − d²)), does not reach the best centre so
    far.

    Parameters
    ----------
    qx, qy : (m,) float, mm
    V : (nv, 3) float, vertices; T : (nt, 3) int, triangles
    tbox : (nt, 5) float, each triangle's xmin, xmax, ymin, ymax, zmax
    start, items : the triangles' `bucket` (boxes not grown)
    czmax : (cells,) float, the highest triangle top in each cell (−inf: empty)
    offsets, gaps : (k, 2) int and (k,) float, `cell_offsets`
    gx0, gy0, cell, gnx, gny : the bucket grid
    R : float, mm

    Returns
    -------
    tip : (m,) float, mm, the tip z (−inf: the ball touches no triangle)
    inside : (m,) bool, (qx, qy) lies in the XY projection of some triangle
    cc : (m, 3) float, mm, the contact point (NaN where the ball touches nothing)
    """
    m = qx.size
    tip = np.full(m, -np.inf)
    inside = np.zeros(m, np.bool_)
    cc = np.full((m, 3), np.nan)
    here = np.empty(3)
    R2 = R * R
    top = -np.inf
    for c in range(czmax.size):
        top = max(top, czmax[c])
    for i in range(m):
        x, y = qx[i], qy[i]
        ix = int(math.floor((x - gx0) / cell))
        iy = int(math.floor((y - gy0) / cell))
        best = -np.inf
        hit = False
        if 0 <= ix < gnx and 0 <= iy < gny:
            c = iy * gnx + ix
            for k in range(start[c], start[c + 1]):
                t = items[k]
                if tbox[t, 0] <= x <= tbox[t, 1] and tbox[t, 2] <= y <= tbox[t, 3]:
                    a, b, e = T[t, 0], T[t, 1], T[t, 2]
                    if _inside_xy(x, y, V[a, 0], V[a, 1], V[b, 0], V[b, 1], V[e, 0], V[e, 1]):
                        hit = True
                        break
        for o in range(offsets.shape[0]):
            jx, jy = ix + offsets[o, 0], iy + offsets[o, 1]
            # XY distance from the query to the cell
            cx0 = gx0 + jx * cell
            cy0 = gy0 + jy * cell
            dx = max(cx0 - x, 0.0, x - cx0 - cell)
            dy = max(cy0 - y, 0.0, y - cy0 - cell)
            d2 = dx * dx + dy * dy
            if d2 > R2:
                continue
            if top + math.sqrt(R2 - gaps[o] * gaps[o]) <= best:
                break  # no cell from here on is nearer than gaps[o]: none can do better
            gain = math.sqrt(R2 - d2)
            if jx < 0 or jy < 0 or jx >= gnx or jy >= gny:
                continue
            c = jy * gnx + jx
            if czmax[c] + gain <= best:
                continue
            for k in range(start[c], start[c + 1]):
                t = items[k]
                dx = max(tbox[t, 0] - x, 0.0, x - tbox[t, 1])
                dy = max(tbox[t, 2] - y, 0.0, y - tbox[t, 3])
                d2 = dx * dx + dy * dy
                if d2 > R2 or tbox[t, 4] + math.sqrt(R2 - d2) <= best:
                    continue
                a, b, e = T[t, 0], T[t, 1], T[t, 2]
                best = _drop_triangle(
                    x, y, V[a, 0], V[a, 1], V[a, 2], V[b, 0], V[b, 1], V[b, 2],
                    V[e, 0], V[e, 1], V[e, 2], R, best, here,
                )  # fmt: skip
        tip[i] = best - R
        inside[i] = hit
        if best > -np.inf:
            cc[i] = here
    return tip, inside, cc


def cell_offsets(R: float, cell: float) -> tuple[np.ndarray, np.ndarray]:
    """Cell offsets whose cells can be within R of a point in cell (0, 0), nearest first.

    Returns
    -------
    offsets : (k, 2) int
    gaps : (k,) float, mm, non-decreasing: the least distance from any point of
        cell (0, 0) to the offset cell, so a search can stop at the first
        offset whose gap is too far for any triangle to matter
    """
    k = int(math.ceil(R / cell)) + 1
    i, j = np.meshgrid(np.arange(-k, k + 1), np.arange(-k, k + 1), indexing="ij")
    gap = np.hypot(np.maximum(np.abs(i) - 1, 0), np.maximum(np.abs(j) - 1, 0)) * cell
    keep = gap <= R
    order = np.argsort(gap[keep], kind="stable")
    offsets = np.ascontiguousarray(np.c_[i[keep], j[keep]][order].astype(np.int64))
    return offsets, np.ascontiguousarray(gap[keep][order], dtype=float)


@dataclass
class Mesh:
    """A triangle mesh ready for `drop_cutter` with a ball of radius ``radius``.

    Attributes
    ----------
    vertices : (nv, 3) float, mm; triangles : (nt, 3) int
    radius : float, mm, the ball's radius
    cell : float, mm, the bucket size (default: twice the longest triangle box side)
    tbox : (nt, 5) float, each triangle's xmin, xmax, ymin, ymax, zmax
    grid, start, items : the triangles' `bucket`; czmax : (cells,) float, each
        cell's highest triangle top; offsets, gaps : `cell_offsets` for the radius
    """

    vertices: np.ndarray
    triangles: np.ndarray
    radius: float
    cell: float | None = None

    def __post_init__(self):
        V, T = self.vertices, self.triangles
        tri = V[T]
        self.tbox = np.column_stack(
            [
                tri[:, :, 0].min(1),
                tri[:, :, 0].max(1),
                tri[:, :, 1].min(1),
                tri[:, :, 1].max(1),
                tri[:, :, 2].max(1),
            ]
        )
        if self.cell is None:
            side = np.maximum(self.tbox[:, 1] - self.tbox[:, 0], self.tbox[:, 3] - self.tbox[:, 2])
            self.cell = float(max(2.0 * side.max(), 1e-3 * self.radius))
        self.grid, self.start, self.items = bucket(self.tbox[:, :4], 0.0, self.cell)
        counts = np.diff(self.start)
        owner = np.repeat(np.arange(counts.size), counts)
        self.czmax = np.full(counts.size, -np.inf)
        np.maximum.at(self.czmax, owner, self.tbox[self.items, 4])
        self.offsets, self.gaps = cell_offsets(self.radius, self.cell)

    def drop(self, x, y) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(tip z, inside projection, contact) at points (x, y): `drop_cutter` on this mesh."""
        x = np.ascontiguousarray(np.broadcast_to(np.asarray(x, float), np.shape(y)).ravel())
        y = np.ascontiguousarray(np.broadcast_to(np.asarray(y, float), x.shape).ravel())
        return drop_cutter(
            x, y, self.vertices, self.triangles, self.tbox, self.start, self.items,
            self.czmax, self.offsets, self.gaps, *self.grid, float(self.radius),
        )  # fmt: skip

    @property
    def bounds(self) -> np.ndarray:
        """(2, 3) float, the vertices' box."""
        return np.array([self.vertices.min(0), self.vertices.max(0)])


def grid_mesh(points: np.ndarray, radius: float) -> Mesh:
    """A `Mesh` of a (nu, nv, 3) grid of surface points, two triangles per cell."""
    nu, nv = points.shape[:2]
    idx = np.arange(nu * nv).reshape(nu, nv)
    a, b = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel()
    c, d = idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    T = np.concatenate([np.c_[a, b, c], np.c_[a, c, d]])
    V = np.ascontiguousarray(points.reshape(-1, 3), dtype=float)
    return Mesh(V, T.astype(np.int64), radius)


# ---------------------------------------------------------------------------
# Chords along a tip path


@njit(cache=True)
def reduce_chords(s, z, inward, outward):
    """The fewest samples whose chords stay within the bounds of every sample between.

    Greedy from the first sample: the next kept sample is the farthest one for
    which the chord z, at every sample between, is at most ``inward`` below
    and at most ``outward`` above the sampled z.

    Parameters
    ----------
    s : (n,) float, increasing, the position along the path, mm
    z : (n,) float, the tip height there, mm

    Returns
    -------
    keep : (k,) int, indices, first and last included
    """
    n = s.size
    keep = np.empty(n, np.int64)
    k = 0
    i = 0
    keep[k] = 0
    k += 1
    while i < n - 1:
        j = i + 1
        while j + 1 < n:
            jj = j + 1
            ok = True
            for q in range(i + 1, jj):
                f = (s[q] - s[i]) / (s[jj] - s[i])
                dev = z[i] + f * (z[jj] - z[i]) - z[q]
                if dev > outward or -dev > inward:
                    ok = False
                    break
            if not ok:
                break
            j = jj
        keep[k] = j
        k += 1
        i = j
    return keep[:k]


# ---------------------------------------------------------------------------
# Material left: the normal line from a surface point into the swept ball


@njit(cache=True)
def _capsule_interval(px, py, pz, nx, ny, nz, a, b, R):
    """(entry, exit) of the line p + t n through the capsule of segment a–b, radius R."""
    t_in, t_out = np.inf, -np.inf
    for cx, cy, cz in ((a[0], a[1], a[2]), (b[0], b[1], b[2])):
        wx, wy, wz = px - cx, py - cy, pz - cz
        bb = wx * nx + wy * ny + wz * nz
        cc = wx * wx + wy * wy + wz * wz - R * R
        disc = bb * bb - cc
        if disc >= 0.0:
            r = math.sqrt(disc)
            t_in = min(t_in, -bb - r)
            t_out = max(t_out, -bb + r)
    dx, dy, dz = b[0] - a[0], b[1] - a[1], b[2] - a[2]
    L = math.sqrt(dx * dx + dy * dy + dz * dz)
    if L > 1e-12:
        ux, uy, uz = dx / L, dy / L, dz / L
        wx, wy, wz = px - a[0], py - a[1], pz - a[2]
        wu = wx * ux + wy * uy + wz * uz
        nu = nx * ux + ny * uy + nz * uz
        qx, qy, qz = wx - wu * ux, wy - wu * uy, wz - wu * uz
        mx, my, mz = nx - nu * ux, ny - nu * uy, nz - nu * uz
        A = mx * mx + my * my + mz * mz
        B = qx * mx + qy * my + qz * mz
        C = qx * qx + qy * qy + qz * qz - R * R
        lo, hi = -np.inf, np.inf
        ok = True
        if A > 1e-18:
            disc = B * B - A * C
            if disc >= 0.0:
                r = math.sqrt(disc)
                lo, hi = (-B - r) / A, (-B + r) / A
            else:
                ok = False
        elif C > 0.0:
            ok = False
        if ok:
            # the slab 0 ≤ wu + t nu ≤ L
            if abs(nu) > 1e-18:
                s0, s1 = -wu / nu, (L - wu) / nu
                if s0 > s1:
                    s0, s1 = s1, s0
                lo, hi = max(lo, s0), min(hi, s1)
            elif wu < 0.0 or wu > L:
                ok = False
        if ok and lo <= hi:
            t_in = min(t_in, lo)
            t_out = max(t_out, hi)
    return t_in, t_out


@njit(cache=True)
def material_left(P, N, A, B, start, items, gx0, gy0, cell, gnx, gny, R, t_max):
    """Material left above surface points by balls swept along segments.

    Parameters
    ----------
    P, N : (m, 3) float, surface points and unit normals toward the tool
    A, B : (k, 3) float, the segments' ends: ball centres, mm
    start, items, gx0, gy0, cell, gnx, gny : the segments' `bucket` (grown by R + t_max)
    R : float, mm, ball radius; t_max : float, mm, how far the normal line is followed

    Returns
    -------
    left : (m,) float, mm: the distance along the normal from the point to the
        first swept ball it enters (negative: the point is inside one, a gouge
        that deep along the normal); inf when none within ``t_max``
    """
    m = P.shape[0]
    out = np.full(m, np.inf)
    for i in range(m):
        px, py, pz = P[i, 0], P[i, 1], P[i, 2]
        ix = int(math.floor((px - gx0) / cell))
        iy = int(math.floor((py - gy0) / cell))
        if ix < 0 or iy < 0 or ix >= gnx or iy >= gny:
            continue
        c = iy * gnx + ix
        best = np.inf
        for k in range(start[c], start[c + 1]):
            s = items[k]
            t_in, t_out = _capsule_interval(px, py, pz, N[i, 0], N[i, 1], N[i, 2], A[s], B[s], R)
            if t_out >= 0.0 and t_in <= t_max and t_in < best:
                best = t_in
        out[i] = best
    return out


# ---------------------------------------------------------------------------
# The raster


@dataclass
class Setup:
    """What the raster needs from the job."""

    surface: object
    domain: tuple
    sign: float
    radius: float
    scallop: float
    inward: float
    outward: float
    feed: float
    clearance: float
    blend: float
    machine: object
    sample: float
    measure: float
    low_link: float
    mesh: Mesh = None
    mesh_spacing: float = 0.0
    kappa_max: float = 0.0
    facing_down: float = 0.0


def load_setup(job_file, radius, sample, measure, low_link, mesh_sag):
    """The job's surface, tolerances, machine and post settings, and the surface mesh."""
    from sculptcam.geometry.frames import normal_sign
    from sculptcam.job import load_job
    from sculptcam.machine.spec import load_machine
    from sculptcam.pipeline.post import post_options
    from sculptcam.pipeline.sample import job_surface
    from sculptcam.postproc.options import blend_tolerance
    from sculptcam.sampling import sample_surface

    job = load_job(job_file)
    surface = job_surface(job)
    machine = load_machine(job.machine).for_tool(job.tool_length)
    tol = job.tolerances
    setup = Setup(
        surface=surface,
        domain=job.surface.domain,
        sign=normal_sign(surface, job.surface.normal),
        radius=float(radius),
        scallop=float(tol.scallop),
        inward=float(tol.inward),
        outward=float(tol.outward_resolved),
        feed=float(job.post.feed),
        clearance=float(job.post.clearance),
        blend=float(blend_tolerance(machine, post_options(job))),
        machine=machine,
        sample=float(sample),
        measure=float(measure),
        low_link=float(low_link),
    )
    coarse = sample_surface(surface, job.surface.domain, 101, 101, job.surface.normal)
    kappa = float(max(np.abs(coarse.k_max).max(), np.abs(coarse.k_min).max(), 1e-6))
    diagonal = math.sqrt(8.0 * mesh_sag / kappa)
    spacing = diagonal / math.sqrt(2.0)
    pts = coarse.points.reshape(*coarse.shape, 3)
    len_u = np.linalg.norm(np.diff(pts, axis=0), axis=2).sum(0).max()
    len_v = np.linalg.norm(np.diff(pts, axis=1), axis=2).sum(1).max()
    nu = int(math.ceil(len_u / spacing)) + 1
    nv = int(math.ceil(len_v / spacing)) + 1
    setup.mesh = grid_mesh(surface_grid(surface, job.surface.domain, nu, nv)[0], setup.radius)
    tri = setup.mesh.vertices[setup.mesh.triangles]
    setup.mesh_spacing = float(np.linalg.norm(tri - np.roll(tri, 1, axis=1), axis=2).max())
    setup.kappa_max = kappa
    # the tool comes from +Z: the normals toward it point up
    up = coarse.normals[:, 2]
    if float(up.mean()) < 0.0:
        setup.sign, up = -setup.sign, -up
    setup.facing_down = float(np.mean(up <= 0.0))
    return job, setup


def surface_grid(surface, domain, nu, nv, sign=1.0):
    """Points and unit normals (times ``sign``) of a (nu, nv) grid over a normalised domain."""
    (s0, s1), (t0, t1) = domain
    s, t = np.meshgrid(np.linspace(s0, s1, nu), np.linspace(t0, t1, nv), indexing="ij")
    u, v = surface.from_normalized(s, t)
    S, Su, Sv = surface.first_derivatives(u, v)
    n = np.cross(Su, Sv) * sign
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    return S, n, (u, v)


def _frame(along: str):
    """(along, across) unit vectors in XY."""
    if along == "x":
        return np.array([1.0, 0.0]), np.array([0.0, 1.0])
    return np.array([0.0, 1.0]), np.array([1.0, 0.0])


def _line_runs(setup: Setup, origin, direction, a0, a1):
    """Cut runs on the line origin + a·direction, a in [a0, a1].

    Returns
    -------
    list of (a, xy, tip z, contact) per run, sampled every ``setup.sample`` mm
    and at both ends (the edges of the projection)
    """
    mesh = setup.mesh
    n = max(2, int(math.ceil((a1 - a0) / setup.sample)) + 1)
    a = np.linspace(a0, a1, n)
    xy = origin + a[:, None] * direction
    z, inside, cc = mesh.drop(xy[:, 0], xy[:, 1])
    runs = []
    k = 0
    while k < n:
        if not inside[k]:
            k += 1
            continue
        j = k
        while j + 1 < n and inside[j + 1]:
            j += 1
        lo = _edge(mesh, origin, direction, a[k - 1], a[k]) if k > 0 else a[k]
        hi = _edge(mesh, origin, direction, a[j + 1], a[j]) if j + 1 < n else a[j]
        ends = origin + np.array([lo, hi])[:, None] * direction
        z_end, _, cc_end = mesh.drop(ends[:, 0], ends[:, 1])
        aa = np.r_[lo, a[k : j + 1], hi]
        zz = np.r_[z_end[0], z[k : j + 1], z_end[1]]
        cs = np.r_[cc_end[:1], cc[k : j + 1], cc_end[1:]]
        keep = np.r_[True, np.diff(aa) > 1e-9]
        aa, zz, cs = aa[keep], zz[keep], cs[keep]
        runs.append((aa, origin + aa[:, None] * direction, zz, cs))
        k = j + 1
    return runs


def _edge(mesh: Mesh, origin, direction, a_out, a_in, iterations=30):
    """The last position toward ``a_out`` still over the projection (bisection)."""
    for _ in range(iterations):
        mid = 0.5 * (a_out + a_in)
        p = origin + mid * direction
        _, inside, _ = mesh.drop(np.array([p[0]]), np.array([p[1]]))
        if inside[0]:
            a_in = mid
        else:
            a_out = mid
    return a_in


def _written(setup: Setup, a, pts, z):
    """The indices of the written points of a sampled run: `reduce_chords` of its samples."""
    return reduce_chords(np.asarray(a, float), np.asarray(z, float), setup.inward, setup.outward)


def plan_passes(setup: Setup, along: str, count: int):
    """The cutting runs of ``count`` zig-zag passes, in cutting order.

    Returns
    -------
    runs : list of (k, 3) float, written tip points, each run in its cutting sense
    contacts : list of (k, 3) float, their contact points
    step : float, mm, the step-over
    """
    d, e = _frame(along)
    lo, hi = setup.mesh.bounds
    a0, a1 = float(lo[:2] @ d), float(hi[:2] @ d)
    b0, b1 = float(lo[:2] @ e), float(hi[:2] @ e)
    eps = 1e-7 * (b1 - b0)
    b = np.linspace(b0 + eps, b1 - eps, count)
    runs, contacts = [], []
    for k, bk in enumerate(b):
        line = []
        for aa, pts, zz, cc in _line_runs(setup, bk * e, d, a0 - 1.0, a1 + 1.0):
            keep = _written(setup, aa, pts, zz)
            line.append((np.c_[pts[keep], zz[keep]], cc[keep]))
        if k % 2:
            line = [(t[::-1], c[::-1]) for t, c in line[::-1]]
        runs.extend(t for t, _ in line)
        contacts.extend(c for _, c in line)
    return runs, contacts, float(b[1] - b[0]) if count > 1 else 0.0


def link(setup: Setup, end, start, step):
    """The link from a run's end to the next run's start.

    Returns
    -------
    kind : 'low' or 'high'
    points : (k, 3) float, the link's tip points from ``end`` to ``start`` (both included)
    rapid : (k − 1,) bool, which of its moves are rapids
    """
    gap = float(np.hypot(*(start[:2] - end[:2])))
    n = max(2, int(math.ceil(gap / setup.sample)) + 1)
    f = np.linspace(0.0, 1.0, n)
    xy = end[:2] + f[:, None] * (start[:2] - end[:2])
    z, _, _ = setup.mesh.drop(xy[:, 0], xy[:, 1])
    z[0], z[-1] = end[2], start[2]
    if gap <= setup.low_link * step + 1e-9:
        # a ball that touches nothing along the line stays at the higher end's height
        free = ~np.isfinite(z)
        z[free] = max(end[2], start[2])
        keep = _written(setup, f * gap, xy, z)
        pts = np.c_[xy[keep], z[keep]]
        return "low", pts, np.zeros(len(pts) - 1, bool)
    top = max(float(np.nanmax(np.where(np.isfinite(z), z, -np.inf))), end[2], start[2])
    high = top + setup.clearance
    pts = np.array(
        [
            end,
            [end[0], end[1], high],
            [start[0], start[1], high],
            [start[0], start[1], start[2] + APPROACH],
            start,
        ]
    )
    return "high", pts, np.array([True, True, True, False])


def program(setup: Setup, runs, step):
    """The raster's blocks: start and end tip points, rapid flags and kinds.

    Returns
    -------
    start, end : (b, 3) float; rapid : (b,) bool; kind : (b,) array of 'cut',
    'low', 'high' (the link moves) and 'air' (the first descent, the last retract)
    """
    S, E, rapid, kind = [], [], [], []

    def moves(points, fast, what):
        S.append(points[:-1])
        E.append(points[1:])
        rapid.append(np.broadcast_to(fast, (len(points) - 1,)))
        kind.append(np.full(len(points) - 1, what))

    first = runs[0][0]
    moves(
        np.array([first + [0, 0, setup.clearance], first + [0, 0, APPROACH], first]),
        np.array([True, False]),
        "air",
    )
    for k, run in enumerate(runs):
        moves(run, False, "cut")
        if k + 1 < len(runs):
            what, pts, fast = link(setup, run[-1], runs[k + 1][0], step)
            moves(pts, fast, what)
    last = runs[-1][-1]
    moves(np.array([last, last + [0, 0, setup.clearance]]), True, "air")
    return np.concatenate(S), np.concatenate(E), np.concatenate(rapid), np.concatenate(kind)


def raster_time(setup: Setup, start, end, rapid):
    """The controller model's `Timing` of the blocks (G94 at the feed, A = C = 0)."""
    from sculptcam.machine.timing import controller_limits, program_time

    m = setup.machine
    sign = m.directions[:3]
    b = len(start)
    s5 = np.c_[start * sign, np.zeros((b, 2))]
    e5 = np.c_[end * sign, np.zeros((b, 2))]
    return program_time(
        s5, e5, rapid, np.zeros(b, bool), np.full(b, setup.feed),
        controller_limits(m), setup.blend,
    )  # fmt: skip


# ---------------------------------------------------------------------------
# Scallop measurement


@dataclass
class Probe:
    """Surface points the material left is measured at."""

    points: np.ndarray
    normals: np.ndarray
    uv: np.ndarray
    across: int  # which parameter (0: u, 1: v) runs across the passes
    step: float  # the across parameter's grid step


def make_probe(setup: Setup, along: str) -> Probe:
    """A (u, v) grid: ``setup.measure`` mm across the passes, `MEASURE_ALONG` along them."""
    surface = setup.surface
    S, n, _ = surface_grid(surface, setup.domain, 41, 41, setup.sign)
    d, _ = _frame(along)
    du = np.linalg.norm(np.diff(S, axis=0), axis=2).sum(0).max()
    dv = np.linalg.norm(np.diff(S, axis=1), axis=2).sum(1).max()
    # the parameter whose lines run most along the passes
    gu = np.abs(np.diff(S, axis=0)[..., :2] @ d).sum()
    gv = np.abs(np.diff(S, axis=1)[..., :2] @ d).sum()
    across = 1 if gu >= gv else 0
    lengths = (du, dv)
    spacing = [MEASURE_ALONG, MEASURE_ALONG]
    spacing[across] = setup.measure
    nu = int(math.ceil(lengths[0] / spacing[0])) + 1
    nv = int(math.ceil(lengths[1] / spacing[1])) + 1
    P, N, (u, v) = surface_grid(surface, setup.domain, nu, nv, setup.sign)
    (s0, s1), (t0, t1) = setup.domain
    (u0, u1), (v0, v1) = surface.domain
    step = ((s1 - s0) * (u1 - u0) / (nu - 1), (t1 - t0) * (v1 - v0) / (nv - 1))[across]
    return Probe(
        np.ascontiguousarray(P.reshape(-1, 3)),
        np.ascontiguousarray(N.reshape(-1, 3)),
        np.c_[u.ravel(), v.ravel()],
        across,
        float(step),
    )


class Swept:
    """The balls swept along a program's cutting moves, for `material_left`."""

    def __init__(self, start, end, R):
        self.A = np.ascontiguousarray(start + [0.0, 0.0, R])
        self.B = np.ascontiguousarray(end + [0.0, 0.0, R])
        self.R = float(R)
        boxes = np.c_[
            np.minimum(self.A[:, 0], self.B[:, 0]),
            np.maximum(self.A[:, 0], self.B[:, 0]),
            np.minimum(self.A[:, 1], self.B[:, 1]),
            np.maximum(self.A[:, 1], self.B[:, 1]),
        ]
        self.grid, self.start, self.items = bucket(boxes, R + T_MAX, 2.0)

    def left(self, P, N) -> np.ndarray:
        """`material_left` at points P with normals N."""
        return material_left(
            np.ascontiguousarray(P, dtype=float), np.ascontiguousarray(N, dtype=float),
            self.A, self.B, self.start, self.items, *self.grid, self.R, T_MAX,
        )  # fmt: skip


def _left_at(setup: Setup, swept: Swept, uv):
    S, Su, Sv = setup.surface.first_derivatives(uv[:, 0], uv[:, 1])
    n = np.cross(Su, Sv) * setup.sign
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    return swept.left(S, n)


def measure(setup: Setup, probe: Probe, start, end, cutting) -> dict:
    """Max material left (scallop) and max gouge over the probe, refined across the passes."""
    swept = Swept(start[cutting], end[cutting], setup.radius)
    left = swept.left(probe.points, probe.normals)
    finite = np.isfinite(left)
    grid_max = float(left[finite].max()) if finite.any() else math.inf
    # golden-section search across the passes around the highest grid values
    top = np.argsort(np.where(finite, left, -np.inf))[::-1][:REFINE]
    (u0, u1), (v0, v1) = setup.surface.domain
    lo_dom = np.array([u0, v0])[probe.across]
    hi_dom = np.array([u1, v1])[probe.across]
    base = probe.uv[top].copy()
    lo = np.maximum(base[:, probe.across] - probe.step, lo_dom)
    hi = np.minimum(base[:, probe.across] + probe.step, hi_dom)
    g = (math.sqrt(5.0) - 1.0) / 2.0

    def f(x):
        uv = base.copy()
        uv[:, probe.across] = x
        val = _left_at(setup, swept, uv)
        return np.where(np.isfinite(val), val, -np.inf)

    x1, x2 = hi - g * (hi - lo), lo + g * (hi - lo)
    f1, f2 = f(x1), f(x2)
    for _ in range(25):
        right = f1 < f2
        lo = np.where(right, x1, lo)
        hi = np.where(right, hi, x2)
        x1n = np.where(right, x2, hi - g * (hi - lo))
        x2n = np.where(right, lo + g * (hi - lo), x1)
        fn = f(np.where(right, x2n, x1n))
        f1, f2 = np.where(right, f2, fn), np.where(right, fn, f1)
        x1, x2 = x1n, x2n
    at = probe.points[top[0]] if top.size else np.full(3, np.nan)
    refined = grid_max
    best = np.where(f1 >= f2, f1, f2)
    if best.size and best.max() > grid_max:
        k = int(np.argmax(best))
        uv = base[k : k + 1].copy()
        uv[0, probe.across] = np.where(f1 >= f2, x1, x2)[k]
        refined = float(best[k])
        at = setup.surface.evaluate(uv[:, 0], uv[:, 1])[0]
    return {
        "max_scallop_mm": refined,
        "max_scallop_at": at,
        "grid_max_scallop_mm": grid_max,
        "max_gouge_mm": float(max(0.0, -left[finite].min())) if finite.any() else 0.0,
        "uncut_points": int((~finite).sum()),
        "probe_points": int(left.size),
    }


# ---------------------------------------------------------------------------
# One direction


def plan(setup: Setup, along: str, probe: Probe, count: int | None = None) -> dict:
    """Plan, measure and time the raster along one direction (pass count searched or given)."""
    d, e = _frame(along)
    lo, hi = setup.mesh.bounds
    span = float((hi[:2] - lo[:2]) @ e)
    R, h = setup.radius, setup.scallop
    trials = []
    cache = {}

    def attempt(n):
        if n not in cache:
            runs, contacts, step = plan_passes(setup, along, n)
            start, end, rapid, kind = program(setup, runs, step)
            cut = (kind == "cut") | (kind == "low")
            m = measure(setup, probe, start, end, cut)
            cache[n] = (runs, contacts, step, start, end, rapid, kind, m)
            trials.append(
                {"passes": n, "step_over_mm": round(step, 4),
                 "max_scallop_mm": round(m["max_scallop_mm"], 5)}
            )  # fmt: skip
        return cache[n]

    if count is None:
        count = search_passes(span, R, h, lambda n: attempt(n)[-1]["max_scallop_mm"])
    runs, contacts, step, start, end, rapid, kind, m = attempt(count)
    timing = raster_time(setup, start, end, rapid)
    minutes = timing.seconds / 60.0
    nominal = timing.nominal / 60.0
    length = np.linalg.norm(end - start, axis=1)
    cut = kind == "cut"
    is_link = (kind == "low") | (kind == "high")
    cc = sum(float(np.linalg.norm(np.diff(c, axis=0), axis=1).sum()) for c in contacts)
    return {
        "along": along,
        "passes": count,
        "runs": len(runs),
        "step_over_mm": round(step, 4),
        "scallop_h_mm": h,
        "max_scallop_mm": round(m["max_scallop_mm"], 5),
        "max_scallop_at": [round(float(c), 3) for c in m["max_scallop_at"]],
        "grid_max_scallop_mm": round(m["grid_max_scallop_mm"], 5),
        "max_gouge_mm": round(m["max_gouge_mm"], 5),
        "uncut_probe_points": m["uncut_points"],
        "probe_points": m["probe_points"],
        "cl_points": int(sum(len(r) for r in runs)),
        "cl_path_mm": round(float(length[cut].sum()), 1),
        "cc_path_mm": round(cc, 1),
        "link_length_mm": round(float(length[is_link].sum()), 1),
        "low_links": int(_count_links(kind, "low")),
        "high_links": int(_count_links(kind, "high")),
        "low_link_mm": round(float(length[kind == "low"].sum()), 1),
        "high_link_mm": round(float(length[kind == "high"].sum()), 1),
        "blocks": int(len(kind)),
        "time_min": round(float(minutes.sum()), 3),
        "cut_time_min": round(float(minutes[cut].sum()), 3),
        "link_time_min": round(float(minutes[is_link].sum()), 3),
        "air_time_min": round(float(minutes[kind == "air"].sum()), 3),
        "nominal_time_min": round(float(nominal.sum()), 3),
        "nominal_cut_time_min": round(float(nominal[cut].sum()), 3),
        "trials": sorted(trials, key=lambda t: t["passes"]),
        "_program": (start, end, kind),
    }


def search_passes(span: float, R: float, h: float, scallop) -> int:
    """The fewest passes over ``span`` whose measured max scallop ``scallop(n)`` is ≤ h.

    Starts at the flat ball's step 2√(2Rh − h²). Until a count above h and
    one within h are known, the next guess fits the two latest measurements
    as a + b s² (one: b s²) and aims at 0.999 h; then it bisects between the
    most passes known to exceed h and the fewest known within it. Assumes the
    scallop does not grow with the pass count. Material that more passes do
    not remove (at an edge along the passes, say) could keep it above h: the
    search stops at `MAX_PASS_FACTOR` times the first guess and returns that
    count, whose scallop then exceeds h.
    """
    flat = 2.0 * math.sqrt(2.0 * R * h - h * h)
    n = max(2, int(math.ceil(span / flat)) + 1)
    n_max = MAX_PASS_FACTOR * n
    seen = {}
    lo = hi = None  # most passes above h, fewest within h
    while hi is None or lo is None or hi - lo > 1:
        if n not in seen:
            seen[n] = scallop(n)
        if seen[n] <= h:
            hi = n if hi is None else min(hi, n)
        else:
            lo = n if lo is None else max(lo, n)
        if hi == 2 or (hi is None and n >= n_max):
            break
        if lo is not None and hi is not None:
            n = (lo + hi) // 2
            continue
        recent = sorted(seen, key=lambda k: abs(k - n))[:2]
        s = [span / (k - 1) for k in recent]
        c = [seen[k] for k in recent]
        b = (c[1] - c[0]) / (s[1] ** 2 - s[0] ** 2) if len(recent) == 2 else 0.0
        if b > 0.0:
            target = math.sqrt(max(0.999 * h - (c[0] - b * s[0] ** 2), 1e-12) / b)
        else:
            target = s[0] * math.sqrt(0.999 * h / max(c[0], 1e-12))
        guess = max(2, int(math.ceil(span / target)) + 1)
        n = min(max(guess, n + 1), n_max) if hi is None else min(guess, n - 1)
    return n_max if hi is None else hi


def _count_links(kind, what):
    k = np.asarray(kind) == what
    return int(np.count_nonzero(k[1:] & ~k[:-1]) + int(k[:1].sum()))


# ---------------------------------------------------------------------------
# Obstacles


def obstacle_hits(job, setup: Setup, programs: dict) -> dict:
    """CL points at which the vertical tool contains an obstacle sample, per direction."""
    if not job.obstacles:
        return {"obstacles": [], "note": "the job has no obstacles"}
    from scipy.spatial import cKDTree

    from sculptcam.geometry.cutter import Cutter, signed_distance
    from sculptcam.geometry.scene import load_obstacle, sample_mesh

    pts = np.concatenate([sample_mesh(load_obstacle(p), 1.0) for p in job.obstacles])
    tool = Cutter(setup.radius, setup.radius, job.cutter.length, job.cutter.holder)
    reach = float(np.ptp(np.r_[pts, setup.mesh.vertices], axis=0).max()) + 100.0
    spindle = tool.with_spindle(reach)
    width = max([tool.radius, *[h.radius for h in tool.holder]])
    tree = cKDTree(pts[:, :2])
    out = {
        "obstacles": [Path(p).name for p in job.obstacles],
        "obstacle_samples": int(len(pts)),
        "tool": {"radius": setup.radius, "corner_radius": setup.radius,
                 "length": job.cutter.length,
                 "holder": [{"radius": h.radius, "length": h.length} for h in tool.holder]},
    }  # fmt: skip
    for along, (start, end, kind) in programs.items():
        tips = np.unique(np.r_[start[kind == "cut"], end[kind == "cut"]], axis=0)
        axis = np.array([0.0, 0.0, 1.0])
        hit_tool = np.zeros(len(tips), bool)
        hit_spindle = np.zeros(len(tips), bool)
        for i, near in enumerate(tree.query_ball_point(tips[:, :2], width)):
            if near:
                q = pts[near]
                hit_tool[i] = bool((signed_distance(tool, q, tips[i], axis) < 0).any())
                hit_spindle[i] = bool((signed_distance(spindle, q, tips[i], axis) < 0).any())
        out[along] = {
            "cl_points": int(len(tips)),
            "hit_cutter_or_holder": int(hit_tool.sum()),
            "hit_with_spindle": int(hit_spindle.sum()),
        }
    return out


# ---------------------------------------------------------------------------


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("job", nargs="?", default=str(DEFAULT_JOB))
    p.add_argument("--radius", type=float, default=6.0, help="ball radius R, mm (default 6)")
    p.add_argument("--along", choices=("x", "y", "both"), default="both")
    p.add_argument("--passes", type=int, default=None, help="pass count (default: searched)")
    p.add_argument("--sample", type=float, default=0.1, help="drop-cutter spacing, mm")
    p.add_argument("--measure", type=float, default=0.05, help="probe spacing across, mm")
    p.add_argument("--low-link", type=float, default=1.5, help="low-link reach, step-overs")
    p.add_argument("--mesh-sag", type=float, default=0.001, help="mesh sag bound, mm")
    p.add_argument("--no-obstacles", action="store_true", help="skip the obstacle count")
    args = p.parse_args(argv)

    t0 = time.perf_counter()
    job, setup = load_setup(
        args.job, args.radius, args.sample, args.measure, args.low_link, args.mesh_sag
    )
    t1 = time.perf_counter()
    seconds = {"setup": round(t1 - t0, 2)}
    rasters, programs = {}, {}
    for along in ("x", "y") if args.along == "both" else (args.along,):
        t = time.perf_counter()
        probe = make_probe(setup, along)
        r = plan(setup, along, probe, args.passes)
        programs[along] = r.pop("_program")
        rasters[along] = r
        seconds[f"along_{along}"] = round(time.perf_counter() - t, 2)
    t = time.perf_counter()
    obstacles = (
        {"note": "not counted (--no-obstacles)"}
        if args.no_obstacles
        else obstacle_hits(job, setup, programs)
    )
    seconds["obstacles"] = round(time.perf_counter() - t, 2)
    seconds["total"] = round(time.perf_counter() - t0, 2)
    out = {
        "job": str(Path(args.job)),
        "ball_radius_mm": setup.radius,
        "feed_mm_min": setup.feed,
        "clearance_mm": setup.clearance,
        "blend_tolerance_mm": setup.blend,
        "chord_inward_mm": setup.inward,
        "chord_outward_mm": setup.outward,
        "sample_mm": setup.sample,
        "low_link_step_overs": setup.low_link,
        "mesh": {
            "triangles": int(len(setup.mesh.triangles)),
            "longest_edge_mm": round(setup.mesh_spacing, 4),
            "kappa_max_per_mm": round(setup.kappa_max, 5),
            "sag_bound_mm": round(setup.kappa_max * setup.mesh_spacing**2 / 8, 5),
        },
        "surface_share_facing_down": round(setup.facing_down, 5),
        "machine": setup.machine.name,
        "time_model": "sculptcam.machine.timing.program_time, G94, A = C = 0",
        "obstacles_ignored": (
            "the raster ignores the job's obstacles: a vertical ball with its holder "
            "may collide with them (counted under 'obstacles')"
        ),
        "raster": rasters,
        "obstacles": obstacles,
        "seconds": seconds,
    }
    print(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
