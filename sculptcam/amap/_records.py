"""The records the compiled A-map kernels take (plain named tuples of arrays and scalars).

`collision.kernel_record` builds a `Kernel` once per scene and process; the
kernels (`_kernel`, `_kfar`, `_knear`, `_khint`) read their inputs from it
instead of taking fifty arrays each. numba passes a named tuple as its
fields: reading one is free, and a record built in compiled code (`Cells`,
`Work`) costs nothing either. Taking an array out of a record costs a
reference count, so the kernels take their arrays out once, at the top, and
hand them to the helpers in their hot loops. They unpack a record by position
(``ct, st, lam = kr.grid``, ``points, shrink, obstacle = kr.far[:3]``), so the
order of the fields is part of the records. `collision.Level` is a `Level`
itself, with its voxel size and k-d tree beside the fields. Lengths in mm,
angles in radians.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from sculptcam.geometry.cutter import CutterRecord


class Grid(NamedTuple):
    """The (θ, λ) grid of the A-map.

    ct, st : (k,) float, cos θ_j and sin θ_j
    lam : (n,) float, λ_i, radians
    """

    ct: np.ndarray
    st: np.ndarray
    lam: np.ndarray


class Level(NamedTuple):
    """One level of a cloud's cluster hierarchy (`collision.Level`).

    centres, radii : (c, 3), (c,) float, balls holding every point below a cluster
    rep : (c,) int64, a point near each centre
    shrink : (c,) float, the shrink of the cluster's points (one kind per cluster)
    offsets, children : (c + 1,), (·,) int64, each cluster's children in the next
        level, or its points in the last, ``children[offsets[c]:offsets[c + 1]]``
    disc_normal, disc_radius, disc_half : (c, 3), (c,), (c,) float, a disc
        holding each cluster's points (`collision.disc_bounds`)
    """

    centres: np.ndarray
    radii: np.ndarray
    rep: np.ndarray
    shrink: np.ndarray
    offsets: np.ndarray
    children: np.ndarray
    disc_normal: np.ndarray
    disc_radius: np.ndarray
    disc_half: np.ndarray


class Cloud(NamedTuple):
    """A point cloud with its two cluster levels and its sample grid (`collision.Cloud`).

    points : (N, 3) float; shrink : (N,) float (tol for part points, −margin
    for obstacle points); obstacle : (N,) bool
    top, fine : Level, the coarse (level 0) and fine (level 1) clusters
    grid, grid_at : (N,) and (gu·gv,) int64, each point's node of the (gu, gv)
        sample grid and the point at each node (−1: none); (1,) all −1 when
        the hint is not carried
    gu, gv : int
    """

    points: np.ndarray
    shrink: np.ndarray
    obstacle: np.ndarray
    top: Level
    fine: Level
    grid: np.ndarray
    grid_at: np.ndarray
    gu: int
    gv: int


class Kernel(NamedTuple):
    """Everything the per-point kernel reads that is the same at every contact, and its state.

    cutter : CutterRecord, the cutter
    holders : (h, 3) float, its holder rows (radius, z0, z1), segments of one
        radius merged (`collision.merged_spans`)
    rects : (T, 3) float, the flank and holder cylinders (radius, c0, c1),
        heights from the tube centre (`collision.tool_rects`)
    grid : Grid
    near, far : Cloud, the near stage's cloud (samples, refinement points,
        obstacles) and the far stage's (samples, obstacles)
    r_near : float, `collision.near_radius`
    h_floor : float, the lowest height any tool point reaches (`collision.lowest_height`)
    radius0 : float, level-0 far clusters within this of the tube centre are tested
    rn0, rn1 : float, near clusters within these of the contact (levels 0 and 1)
    far_free : bool, `collision._far_rg_free`: every far-stage hit is GC
    nfu, nfv : int, the near grid's nodes per sample-grid node along u and v
    stats : (8,) int64, work counters, accumulated (see `_kernel.point_kernel`)
    memo : (> every hint code,) int64, all −1, `_khint.carry_hint`'s scratch
    """

    cutter: CutterRecord
    holders: np.ndarray
    rects: np.ndarray
    grid: Grid
    near: Cloud
    far: Cloud
    r_near: float
    h_floor: float
    radius0: float
    rn0: float
    rn1: float
    far_free: bool
    nfu: int
    nfv: int
    stats: np.ndarray
    memo: np.ndarray


class Cells(NamedTuple):
    """One contact's (k, n) cell state, updated in place by the kernels.

    settled : bool, cells decided (rejected before, or blocked here)
    rg, gc : bool, blocked as rear gouging / as global collision
    who : int64, the point that blocked each cell (2q + 1: near cloud point q,
        2q: far cloud point q; −1: none)
    """

    settled: np.ndarray
    rg: np.ndarray
    gc: np.ndarray
    who: np.ndarray


class Work(NamedTuple):
    """Scratch arrays of one contact's stages (allocated once per contact).

    env_lo, env_hi : (k,) int64, per θ bin the first and last open cell (`_kcells.envelope`)
    buf : (8 (T + 1), 2) int64, closed-form cell ranges
    segs : (4, 2) int64, runs of θ bins (`_kcells.bins`)
    cells0, cells1 : (n,) int64, cell lists
    """

    env_lo: np.ndarray
    env_hi: np.ndarray
    buf: np.ndarray
    segs: np.ndarray
    cells0: np.ndarray
    cells1: np.ndarray
