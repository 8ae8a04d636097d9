"""The compiled (numba) per-point A-map kernel: the driver over its stages.

`point_kernel` decides the RG and GC cells of one contact, `chunk_reasons`
runs it over a chunk of neighbouring sample points in one call, each point
starting from its predecessor's blockers. The numpy kernel in `collision`
(`point_blocked` without the compiled path) is the reference the tests
compare this one to, and the fallback without numba. The stages:

- `_kfar.upright`: λ = 0, the tool on its flat bottom;
- `_khint.seed_cells`: the neighbour's blockers, carried along
  (`_khint.carry_hint`), tested first;
- `_knear.near_stage`: the exact cutting part against the points near the
  contact (rear gouging, thin obstacles);
- `_kfar.far_stage`: the flank, holder and spindle cylinders against every
  point, clusters depth-first;
- `_knear.relabel`: the near stage's label at the tentatively labelled
  cells whose label reaches the output.

The rotation model's closed forms are in `_kturn`, the cell bookkeeping in
`_kcells`, the A-map's tests on the tool's profile in `_kprofile` (the
profile itself in `geometry._profile`); the kernels take the records of
`_records` (`Kernel`: the scene, `Cells`: a contact's cells, `Work`: its
scratch arrays).

Why compiled: the numpy kernel spends ~0.2 s per chair-seat point, almost
all of it in the closed forms over tens of thousands of (cluster, θ) pairs,
whose arrays are too small for numpy to run at full speed and too many to
prune level by level. In loops each pair is tested depth-first, a cluster's
representative marks its cells at once, and a cluster is opened only while
its grown intervals still reach open cells, which prunes far more. Where the
time goes (chair seat, the stage's tool, one core, chunks of 64 points,
carried hints): about 2.1 ms per point, of which the far stage's pass 1
45 %, the near stage 29 %, pass 2 12 %, the hints' tests 10 %, relabelling
4.5 %, and carrying the hint in `chunk_reasons` 0.11 ms. Every shortcut only
skips work that would find nothing and the order of the tests is fixed, so
the map is the same cell for cell (`docs/amap.md`, "How it is made fast").
With the final map given as settled the kernel would be only about a third
faster: most of the time goes to proving the free cells free.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from sculptcam.amap._kcells import within, within2
from sculptcam.amap._kfar import far_stage, upright
from sculptcam.amap._khint import carry_hint, late_cells, seed_cells
from sculptcam.amap._knear import near_stage, relabel
from sculptcam.amap._kturn import TWO_PI, local
from sculptcam.amap._records import Cells, Work

__all__ = ["chunk_reasons", "late_cells", "point_kernel", "within", "within2"]


@njit(cache=True, error_model="numpy")
def point_kernel(kr, P, F, near1, nodes0, cells, hint, has_hint, far_rg_free, late):
    """RG/GC cells at one contact; updates ``cells`` (`_records.Cells`, (k, n) each) in place.

    Parameters
    ----------
    kr : `_records.Kernel`, the scene
    P : (3,) float, mm, the contact; F : (3, 3) float, its frame (rows X_L, Y_L, Z_L)
    near1 : (·,) int64, the near cloud's fine clusters in reach (`_kcells.within2`)
    nodes0 : (·,) int64, the far cloud's level-0 clusters in reach of the tube centre
    cells : `_records.Cells`; ``settled`` the cells decided before (ML, LG),
        ``rg``, ``gc`` the cells blocked here, ``who`` (int64) at each cell
        blocked with λ > 0 the blocking point — 2q + 1 for point q of the
        near cloud, 2q for point q of the far cloud — for `_khint.seed_cells`
        at the next contact; other cells are left as they are
    hint : (k, n) int64, a neighbouring contact's ``who`` (with ``has_hint``)
    has_hint : bool
    far_rg_free : bool, the caller's bound: a part point within ``r_near`` of
        P cannot enter the holder cylinders, so every far-stage hit is GC
    late : (k, n) bool, or (0, 0): the cells around the neighbour's run ends,
        whose far-stage hints wait for the near stage (see below)

    Notes
    -----
    With ``has_hint`` the hint's points are tested first (`seed_cells`),
    near-stage points before the near stage, far-stage points after it, so
    that cells blocked here too are settled before the search and fewer
    clusters are opened. The cells and labels are the same as without it
    when no obstacle point is within ``r_near`` of P (then every near-stage
    hit is RG, and the near stage, first in the order, labels every cell it
    blocks) and ``far_rg_free``; otherwise the hint is ignored.

    ``kr.stats`` (8,) int64 accumulates work counters: level-0 pairs with
    candidate cells, their cells, child-ball tests, their cells, point
    tests, their cells, near-stage pairs, near-stage exact cells.
    """
    ct = kr.grid.ct
    st = kr.grid.st
    lam = kr.grid.lam
    r_near = kr.r_near
    npoints = kr.near.points
    nobstacle = kr.near.obstacle
    noff1 = kr.near.fine.offsets
    nkids1 = kr.near.fine.children
    k = ct.shape[0]
    n = lam.shape[0]
    work = Work(
        np.empty(k, np.int64),
        np.empty(k, np.int64),
        np.empty((8 * (kr.rects.shape[0] + 1), 2), np.int64),
        np.empty((4, 2), np.int64),
        np.empty(n, np.int64),
        np.empty(n, np.int64),
    )
    # θ_j = 2πj/k (the A-map's grid)? Then a cluster's bins come from its
    # direction (`_kcells.bins`) instead of testing every bin.
    uniform = k > 0
    for j in range(k):
        tj = TWO_PI * j / k
        if abs(ct[j] - math.cos(tj)) > 1e-12 or abs(st[j] - math.sin(tj)) > 1e-12:
            uniform = False
    upright(kr, P, F, near1, nodes0, cells)
    cosl = np.cos(lam)
    sinl = np.sin(lam)
    use_hint = has_hint and far_rg_free
    if use_hint:
        for t in range(near1.shape[0]):
            i1 = near1[t]
            for w in range(noff1[i1], noff1[i1 + 1]):
                q = nkids1[w]
                if nobstacle[q]:
                    x, y, h = local(P, F, npoints[q])
                    if math.sqrt(x * x + y * y + h * h) <= r_near + 1e-9:
                        use_hint = False
    # With a hint, the neighbour's far-stage blockers are tested first, then
    # its near-stage ones: a cell the far ones settle skips the near stage.
    # Its GC label is tentative (`tent`): a near point may block it too, and
    # the near stage, first in the order without the hint, would have made
    # it RG. The cells whose label reached the output at the neighbour
    # (``late``: around its bins' run ends) wait for the near stage, as
    # without the hint, so their labels are exact; the others whose label
    # reaches the output here get the near stage's test at the end
    # (`relabel`).
    tent = np.zeros((k, n), np.bool_)
    if use_hint:
        seed_cells(kr, P, F, hint, 0, cells, tent, late, 1)
        seed_cells(kr, P, F, hint, 1, cells, tent, late, 0)
    near_stage(kr, P, F, cosl, sinl, uniform, near1, cells, work, lam[n - 1] <= 0.5 * math.pi)
    if use_hint:
        seed_cells(kr, P, F, hint, 0, cells, tent, late, 2)
    far_stage(kr, P, F, cosl, sinl, uniform, nodes0, cells, work)
    if use_hint:
        relabel(kr, P, F, cosl, sinl, uniform, near1, cells, tent, work)


@njit(cache=True, error_model="numpy")
def chunk_reasons(kr, points, frames, index, carry, reason, rg_code, gc_code):
    """`amap._reasons`' loop over a chunk's points, hinted, in one call (the same calls).

    Parameters
    ----------
    kr : `_records.Kernel`
    points : (c, 3) float, mm; frames : (c, 3, 3) float: the chunk's contacts
    index : (c,) int64, their sample indices (row-major in the (gu, gv) grid)
    carry : bool, carry the blockers along the grid (`_khint.carry_hint`)
    reason : (c, k, n) int8, 0 at the open cells; RG and GC written there
    rg_code, gc_code : int, the codes written

    Notes
    -----
    For each point with an open cell, in order: the previous point's
    blockers carried along (`carry_hint`, when ``carry`` and the two are
    within two grid nodes), the late cells (`late_cells`), the clusters in
    reach (`within`, `within2`, as `collision.clusters_in_reach` takes them)
    and `point_kernel`. One call per chunk: a Python-level call per point
    costs more than carrying its hint.
    """
    m, k, n = reason.shape
    r = kr.cutter.corner_radius
    gv = kr.far.gv
    c0 = kr.far.top.centres
    n0 = kr.near.top
    n1c = kr.near.fine.centres
    who = np.full((k, n), -1, np.int64)
    empty_hint = np.empty((0, 0), np.int64)
    empty_late = np.zeros((0, 0), np.bool_)
    have = False
    last = -1
    for i in range(m):
        settled = np.empty((k, n), np.bool_)
        open_ = False
        for j in range(k):
            for t in range(n):
                settled[j, t] = reason[i, j, t] != 0
                open_ |= not settled[j, t]
        if not open_:
            continue
        P = points[i]
        F = frames[i]
        if have:
            hint = who
            if carry:
                du = index[i] // gv - index[last] // gv
                dv = index[i] % gv - index[last] % gv
                if max(abs(du), abs(dv)) <= 2:
                    hint = carry_hint(kr, who, points[last], frames[last], P, F, du, dv)
            late = late_cells(reason[last])
        else:
            hint = empty_hint
            late = empty_late
        C = np.empty(3)
        for d in range(3):
            C[d] = P[d] + r * F[2, d]
        nodes0 = within(c0, C, kr.radius0)
        near1 = within2(n0.centres, n0.offsets, n0.children, n1c, P, kr.rn0, kr.rn1)
        rg = np.zeros((k, n), np.bool_)
        gc = np.zeros((k, n), np.bool_)
        who = np.full((k, n), -1, np.int64)
        ff = kr.far_free and have
        point_kernel(kr, P, F, near1, nodes0, Cells(settled, rg, gc, who), hint, have, ff, late)
        for j in range(k):
            for t in range(n):
                if rg[j, t]:
                    reason[i, j, t] = rg_code
                elif gc[j, t]:
                    reason[i, j, t] = gc_code
        have = True
        last = i
