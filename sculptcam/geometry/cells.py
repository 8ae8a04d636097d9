"""Scene points grouped in grid cells, for culling in the link sweeps (`post`).

A cell is a ball: every point of it lies within ``radius`` of its ``centre``.
A rigid motion keeps that true, so one transformed centre bounds all the
points of its cell, and a cell that cannot come near the tool is skipped
whole (the sweeps then compute the points of the cells left exactly as they
would all of them).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: mm, edge of the grid cells `Cells.of` groups scene points in
CELL_SIZE = 12.0


@dataclass(frozen=True)
class Cells:
    """Points grouped by cell: cell k holds points ``order[starts[k]:starts[k + 1]]``.

    Attributes
    ----------
    order : (n,) int, point indices, cell by cell (ascending within a cell)
    starts : (k + 1,) int, where each cell's indices begin in ``order``
    cell : (n,) int, the cell of each point (by point index)
    centre : (k, 3) float, mm, the centre of each cell's points' bounding box
    radius : (k,) float, mm, the largest distance of a cell's points from its centre
    """

    order: np.ndarray
    starts: np.ndarray
    cell: np.ndarray
    centre: np.ndarray
    radius: np.ndarray

    @classmethod
    def of(cls, points, size: float = CELL_SIZE) -> Cells:
        """Group (n, 3) points in cubes of edge ``size`` (mm); empty cubes make no cell."""
        pts = np.asarray(points, dtype=float).reshape(-1, 3)
        if len(pts) == 0:
            empty = np.zeros(0, dtype=int)
            return cls(empty, np.zeros(1, dtype=int), empty, np.zeros((0, 3)), np.zeros(0))
        ijk = np.floor((pts - pts.min(axis=0)) / size).astype(np.int64)
        order = np.lexsort((ijk[:, 2], ijk[:, 1], ijk[:, 0]))  # stable: ascending within a cell
        key = ijk[order]
        first = np.r_[True, np.any(key[1:] != key[:-1], axis=1)]
        starts = np.r_[np.flatnonzero(first), len(pts)]
        cell = np.empty(len(pts), dtype=int)
        cell[order] = np.cumsum(first) - 1
        sorted_pts = pts[order]
        lo = np.minimum.reduceat(sorted_pts, starts[:-1], axis=0)
        hi = np.maximum.reduceat(sorted_pts, starts[:-1], axis=0)
        centre = 0.5 * (lo + hi)
        dist = np.linalg.norm(sorted_pts - np.repeat(centre, np.diff(starts), axis=0), axis=1)
        radius = np.maximum.reduceat(dist, starts[:-1])
        return cls(order, starts, cell, centre, radius)

    @property
    def count(self) -> int:
        return len(self.starts) - 1

    def members(self, ks) -> np.ndarray:
        """Point indices of the cells ``ks`` (int array), cell by cell."""
        ks = np.asarray(ks, dtype=int)
        lo = self.starts[ks]
        size = self.starts[ks + 1] - lo
        shift = np.repeat(lo - (np.cumsum(size) - size), size)
        return self.order[shift + np.arange(int(size.sum()))]

    def subset(self, idx) -> Cells:
        """The same cells over the points ``idx`` only, numbered by their place in ``idx``.

        Cells left empty are dropped; the others keep their centre and radius
        (still a bound for fewer points).
        """
        idx = np.asarray(idx, dtype=int)
        c = self.cell[idx]
        order = np.argsort(c, kind="stable")
        first = np.r_[True, c[order][1:] != c[order][:-1]] if len(idx) else np.zeros(0, bool)
        starts = np.r_[np.flatnonzero(first), len(idx)]
        ks = c[order][starts[:-1]]
        cell = np.empty(len(idx), dtype=int)
        cell[order] = np.cumsum(first) - 1
        return Cells(order, starts, cell, self.centre[ks], self.radius[ks])

    def cell_max(self, values) -> np.ndarray:
        """(k,) the largest of (n,) per-point ``values`` in each cell."""
        return np.maximum.reduceat(np.asarray(values)[self.order], self.starts[:-1])
