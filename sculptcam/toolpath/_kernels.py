"""Compiled (numba) twins of the planners' hot loops — the same arithmetic, in loops.

Why: `stripwidth.widths` traces the cutter's outline at 97 angles and bisects
24 times per side; numpy does each of those steps as ~20 small array calls, and
the planners call it ~3 000 times on a chair-seat plan with a few dozen points
each (10–15 s of call overhead). Here each point is traced in one loop
(`crossings`; the cutter's outline is `geometry._profile.support`, the support
point every kernel shares). Likewise the A-map cell test `posture._feasible_one`, ~46 000
calls of ~40 small array operations each, after its angles (`feasible_cells`).
What stays in numpy: ``arccos`` and ``arctan2``, whose float64 ufuncs here are
SIMD implementations that differ from libm's in the last bit.

Bit-identity (the plans must not change by one bit): every expression keeps
numpy's order of operations, including its sums over three components, which
numpy's reduction over a short last axis adds left to right, ``(a0 + a1) + a2``;
``math.cos``/``math.sin`` are the libm functions numpy's float64 ufuncs call;
numba does not contract ``a * b + c`` into a fused multiply-add without
``fastmath``. tests/test_paths_speed.py compares each kernel with the numpy
code it replaces, bit for bit.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from sculptcam.geometry._profile import sum3, support
from sculptcam.geometry.cutter import CutterRecord


@njit(cache=True)
def _height_minus(x, y, kappa, scallop):
    """`stripwidth.height_above` less the scallop (same operation order)."""
    t = 1.0 - kappa * y
    q = kappa * kappa * x * x + t * t
    return (2.0 * y - kappa * (x * x + y * y)) / (1.0 + math.sqrt(q)) - scallop


@njit(cache=True)
def _outline_xy(c, s, xh, yh, tip, ax, cut):
    """Section coordinates (x, y) of the support point of one cutter (tip, axis ``ax``)
    in direction ``c · xh + s · yh`` (`geometry.cutter.support_points`, then the two projections);
    the support point is `geometry._profile.support`'s."""
    w0 = c * xh[0] + s * yh[0]
    w1 = c * xh[1] + s * yh[1]
    w2 = c * xh[2] + s * yh[2]
    q0, q1, q2 = support(w0, w1, w2, tip, ax, cut)
    x = sum3(q0 * xh[0], q1 * xh[1], q2 * xh[2])
    y = sum3(q0 * yh[0], q1 * yh[1], q2 * yh[2])
    return x, y


@njit(cache=True)
def crossings(xh, yh, tip, axes, kappa, psi, cos_psi, sin_psi, scallop, r, R, L, bisect):
    """Where each cutter's outline, traced over the angles ``psi`` (K,) from the contact,
    first rises more than ``scallop`` above the osculating circle (`stripwidth.widths`:
    the first coarse angle above, ``bisect`` halvings of its bracket, then the linear
    interpolation of the heights at the bracket's ends). The cutter: corner radius
    ``r``, radius ``R``, length ``L`` (mm).

    Returns (xq, yq) : (N,) float each, the crossing in section coordinates.
    """
    n = xh.shape[0]
    k = psi.size
    cut = CutterRecord(R, r, R - r, L)
    xq = np.empty(n)
    yq = np.empty(n)
    for i in range(n):
        kb = kappa[i]
        # the first coarse angle above (numpy: argmax of the mask, the last angle
        # when none is), at least the second; ``found``: the mask there
        first = k - 1
        found = False
        for j in range(k):
            x, y = _outline_xy(cos_psi[j], sin_psi[j], xh[i], yh[i], tip[i], axes[i], cut)
            if _height_minus(x, y, kb, scallop) > 0:
                first = j
                found = True
                break
        if first < 1:
            first = 1
            x, y = _outline_xy(cos_psi[1], sin_psi[1], xh[i], yh[i], tip[i], axes[i], cut)
            found = _height_minus(x, y, kb, scallop) > 0
        lo = psi[first - 1]
        hi = psi[first]
        for _ in range(bisect):
            mid = 0.5 * (lo + hi)
            x, y = _outline_xy(math.cos(mid), math.sin(mid), xh[i], yh[i], tip[i], axes[i], cut)
            if _height_minus(x, y, kb, scallop) > 0:
                hi = mid
            else:
                lo = mid
        xl, yl = _outline_xy(math.cos(lo), math.sin(lo), xh[i], yh[i], tip[i], axes[i], cut)
        xu, yu = _outline_xy(math.cos(hi), math.sin(hi), xh[i], yh[i], tip[i], axes[i], cut)
        dl = _height_minus(xl, yl, kb, scallop)
        du = _height_minus(xu, yu, kb, scallop)
        span = du - dl
        if span > 1e-300:
            # np.clip(-dl / span, 0, 1): NaN stays, -0.0 becomes 0.0
            frac = -dl / span
            if not math.isnan(frac):
                frac = frac if frac > 0.0 else 0.0
                frac = frac if frac < 1.0 else 1.0
        else:
            frac = 0.0
        if found:
            xq[i] = xl + frac * (xu - xl)
            yq[i] = yl + frac * (yu - yl)
        else:
            xq[i] = xu
            yq[i] = yu
    return xq, yq


@njit(cache=True)
def _right_index(grid, v):
    """``np.searchsorted(grid, v, side="right")``: numpy's binary search, NaN last."""
    lo = 0
    hi = grid.size
    while lo < hi:
        mid = lo + ((hi - lo) >> 1)
        g = grid[mid]
        # numpy's NaN-aware "v < g": NaN sorts after every number
        if v < g or (g != g and v == v):
            hi = mid
        else:
            lo = mid + 1
    return lo


@njit(cache=True)
def feasible_cells(idx, lam, th, theta0, step, usable, lam_min, grid, strict, nan_bin):
    """`posture._feasible_one` after its angles, over the columns of ``idx`` (N, A) at
    once: whether each posture (λ, θ) (N,) lies in a cell of every column's A-map
    whose corners are usable (``strict``: at both θ bins; else at one of them).

    usable : (m, k, n) bool; lam_min : (m, k) float; grid : (n,) the λ values;
    theta0, step : the first θ bin and the bin width (radians); nan_bin : what
    ``numpy`` makes of ``floor(NaN).astype(int)`` (the bin a NaN angle reads).
    """
    n_rows, n_cols = idx.shape
    k = usable.shape[1]
    n = grid.size
    out = np.empty(n_rows, dtype=np.bool_)
    for r in range(n_rows):
        x = (th[r] - theta0) / step
        x0 = math.floor(x + 1e-9)
        b = nan_bin if math.isnan(x0) else int(x0)
        t0 = b % k
        t1 = t0 if abs(x - x0) <= 1e-9 else (t0 + 1) % k
        lr = lam[r]
        l0 = _right_index(grid, lr + 1e-9) - 1
        l0 = min(max(l0, 0), n - 1)
        on_grid = abs(grid[l0] - lr) <= 1e-9
        l1 = l0 if on_grid else min(l0 + 1, n - 1)
        result = lr <= grid[n - 1] + 1e-9
        for c in range(n_cols):
            if not result:
                break
            i = idx[r, c]
            ok = True
            either = False
            for t in (t0, t1):
                first = 0
                for j in range(n):
                    if usable[i, t, j]:
                        first = j
                        break
                low_ok = (l1 == first) and (lr >= lam_min[i, t] - 1e-12)
                this = (usable[i, t, l0] or low_ok) and usable[i, t, l1]
                ok = ok and this
                either = either or this
            result = ok if strict else either
        out[r] = result
    return out
