"""Cell lists, θ-bin runs and cluster queries of the A-map kernels, compiled (numba).

- `bins`, `seg_total`, `seg_at`: the θ bins a cluster can reach, as sorted runs;
- `envelope`, `shrink_envelope`: per θ bin the first and last open cell;
- `collect`, `compact`, `sort_rows`: a pair's open candidate cells, sorted,
  without repeats (branch-free: the settled pattern defeats the branch
  predictor);
- `block`: a cell settled by the point that blocks it;
- `within`, `within2`: the clusters in reach of a contact (the cKDTree ball
  queries of the numpy kernel, sorted).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from sculptcam.amap._kturn import TWO_PI


@njit(cache=True, inline="always", error_model="numpy")
def sort_rows(rows, lo, hi):
    """Sort rows ``rows[lo:hi]`` (int64 (start, end) pairs) by start in place: a few rows."""
    for u in range(lo + 1, hi):
        v = u
        while v > lo and rows[v - 1, 0] > rows[v, 0]:
            t0 = rows[v - 1, 0]
            t1 = rows[v - 1, 1]
            rows[v - 1, 0] = rows[v, 0]
            rows[v - 1, 1] = rows[v, 1]
            rows[v, 0] = t0
            rows[v, 1] = t1
            v -= 1


@njit(cache=True, inline="always", error_model="numpy")
def bins(x, y, W, k, uniform, segs):
    """θ bins where |b| = |−x sin θ + y cos θ| may be ≤ W, as sorted runs ``segs[:count]``.

    b = ρ sin(ψ − θ) with (x, y) = ρ (cos ψ, sin ψ): the bins within
    asin(W/ρ) of ψ and of ψ + π, one bin more on each side (θ_j = 2πj/k when
    ``uniform``; otherwise every bin). The caller still tests b itself.
    """
    rho = math.sqrt(x * x + y * y)
    if not uniform or rho <= W * (1.0 + 1e-9) + 1e-9:
        segs[0, 0] = 0
        segs[0, 1] = k - 1
        return 1
    alpha = math.asin(W / rho)
    psi = math.atan2(y, x)
    dth = TWO_PI / k
    n = 0
    for half in range(2):
        centre = psi + half * math.pi
        j0 = int(math.floor((centre - alpha) / dth)) - 1
        j1 = int(math.ceil((centre + alpha) / dth)) + 1
        if j1 - j0 + 1 >= k:
            segs[0, 0] = 0
            segs[0, 1] = k - 1
            return 1
        shift = (j0 // k) * k
        j0 -= shift
        j1 -= shift
        if j1 < k:
            segs[n, 0] = j0
            segs[n, 1] = j1
            n += 1
        else:
            segs[n, 0] = j0
            segs[n, 1] = k - 1
            segs[n + 1, 0] = 0
            segs[n + 1, 1] = j1 - k
            n += 2
    # Sort the (≤ 4) runs by start and merge overlapping ones.
    sort_rows(segs, 0, n)
    m = 0
    for u in range(n):
        if m > 0 and segs[u, 0] <= segs[m - 1, 1] + 1:
            segs[m - 1, 1] = max(segs[m - 1, 1], segs[u, 1])
        else:
            segs[m, 0] = segs[u, 0]
            segs[m, 1] = segs[u, 1]
            m += 1
    return m


@njit(cache=True, inline="always", error_model="numpy")
def seg_total(segs, n):
    """Bins in the runs ``segs[:n]``."""
    tot = 0
    for u in range(n):
        tot += segs[u, 1] - segs[u, 0] + 1
    return tot


@njit(cache=True, inline="always", error_model="numpy")
def seg_at(segs, n, jj):
    """The jj-th bin of the runs ``segs[:n]`` (ascending)."""
    for u in range(n):
        w = segs[u, 1] - segs[u, 0] + 1
        if jj < w:
            return segs[u, 0] + jj
        jj -= w
    return -1


@njit(cache=True, error_model="numpy")
def envelope(settled, lo, hi):
    """Per θ bin the first and last unsettled cell with index ≥ 1 (lo > hi: none)."""
    k, n = settled.shape
    for j in range(k):
        lo[j] = n
        hi[j] = 0
        for i in range(1, n):
            if not settled[j, i]:
                lo[j] = i
                break
        for i in range(n - 1, 0, -1):
            if not settled[j, i]:
                hi[j] = i
                break


@njit(cache=True, inline="always", error_model="numpy")
def shrink_envelope(settled, j, lo, hi):
    """Move bin j's envelope (`envelope`) past cells settled since."""
    while lo[j] <= hi[j] and settled[j, lo[j]]:
        lo[j] += 1
    while hi[j] >= lo[j] and settled[j, hi[j]]:
        hi[j] -= 1


@njit(cache=True, inline="always", error_model="numpy")
def collect(rng, r0, m, settled, j, e0, e1, cells):
    """The unsettled cells of ranges ``rng[r0:r0 + m]`` in bin j, sorted, without repeats.

    Only cells in the bin's envelope e0..e1 (`envelope`: the others are
    settled) are looked at. The ranges are sorted by start in place (there
    are a few), then each is swept from past the last cell written, so no
    cell is written twice; the sweep is branch-free (every cell is stored,
    the count advances past the unsettled ones), as the settled pattern is
    hard to predict. Writes ``cells[:count]``; returns count.
    """
    sort_rows(rng, r0, r0 + m)
    count = 0
    nxt = e0  # the first cell not yet swept
    for u in range(r0, r0 + m):
        i1 = min(rng[u, 1], e1)
        for i in range(max(rng[u, 0], nxt), i1 + 1):
            cells[count] = i
            count += 1 - np.int64(settled[j, i])
        nxt = max(nxt, i1 + 1)
    return count


@njit(cache=True, inline="always", error_model="numpy")
def block(cells, j, i, code, is_rg):
    """Settle cell (j, i) of ``cells`` (`_records.Cells`), blocked by point ``code``.

    ``code`` is the blocker as ``cells.who`` records it; the cell is RG when
    ``is_rg``, else GC. A cell is blocked at most once per stage, so taking
    the arrays out of the record here costs little.
    """
    cells.settled[j, i] = True
    cells.who[j, i] = code
    if is_rg:
        cells.rg[j, i] = True
    else:
        cells.gc[j, i] = True


@njit(cache=True, error_model="numpy")
def compact(cells, ncell, settled, j):
    """Drop settled cells from the list; returns the new length."""
    m = 0
    for u in range(ncell):
        if not settled[j, cells[u]]:
            cells[m] = cells[u]
            m += 1
    return m


@njit(cache=True, inline="always", error_model="numpy")
def close_to(centres, i, C, r2):
    """Whether ``centres[i]`` lies within √r2 of C (the boundary included)."""
    dx = centres[i, 0] - C[0]
    dy = centres[i, 1] - C[1]
    dz = centres[i, 2] - C[2]
    return dx * dx + dy * dy + dz * dz <= r2


@njit(cache=True, error_model="numpy")
def within(centres, C, radius):
    """Sorted indices of the ``centres`` within ``radius`` of C (the boundary included)."""
    r2 = radius * radius
    out = np.empty(centres.shape[0], np.int64)
    m = 0
    for i in range(centres.shape[0]):
        if close_to(centres, i, C, r2):
            out[m] = i
            m += 1
    return out[:m]


@njit(cache=True, error_model="numpy")
def within2(c0, off0, kids0, c1, C, r0, r1):
    """Sorted level-1 clusters within ``r1`` of C: children of the level-0 ones within ``r0``."""
    top = within(c0, C, r0)
    r2 = r1 * r1
    cnt = 0
    for t in range(top.shape[0]):
        cnt += off0[top[t] + 1] - off0[top[t]]
    out = np.empty(cnt, np.int64)
    m = 0
    for t in range(top.shape[0]):
        i0 = top[t]
        for u in range(off0[i0], off0[i0 + 1]):
            i1 = kids0[u]
            if close_to(c1, i1, C, r2):
                out[m] = i1
                m += 1
    return np.sort(out[:m])
