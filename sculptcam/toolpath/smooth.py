"""A pass's postures chosen together: the shortest path over its free cells.

An extension beyond the paper. §4.1 picks each CC point's posture on its own
(the θ bin nearest the cutting direction, its smallest allowed λ), and the
A-map's λ_min changes from bin to bin and from sample to sample; along a pass
whose lean the A-maps bound from below (the chair seat's back rest, under the
arch) the axis then rises and falls by several degrees between neighbouring
points, and Σ|ΔV| counts every rise and fall. Here the postures of all the
points of a pass are chosen at once (the configuration-space view of five-axis
posture planning): every point has a set of candidate axes (its free A-map
cells), and the path through one candidate per point whose total turn is least
is found exactly by a dynamic programme over the points (`best_postures`).

Cost of a choice c_0 … c_{n−1} (one candidate per point, candidate axes V,
tip offsets C):

    Σ_i node[c_i]
    + Σ_i weight_i · (φ_i + jump_weight · max(0, φ_i − max_step))
    + Σ_i tip_weight · max(0, |C[c_{i+1}] − C[c_i]| − tip_free_i)
    + Σ_i weight_i · rotary_weight · (|Δt_i| + |Δa_i|)

with φ_i = ∠(V[c_i], V[c_{i+1}]), radians (2 asin(|ΔV|/2): the angle, not the
chord, so a turn spread over several steps costs what one step of the whole
turn costs, and the penalty above ``max_step`` makes the spread turn the
cheaper one). ``node`` (≥ 0) and ``weight`` (> 0) are the caller's: a small
pull toward a preferred posture, and a per-step weight (1 for Σ∠ΔV, the
numerator of the average PCR; 1/|ΔP| for a length-weighted rate).

The last term is for the tool tip. A fillet-end cutter touches the surface
R − r_f from its axis, on the side it leans away from, so the tip's offset
from the CC point (``C``, mm) turns with the lean's azimuth, whatever the
lean: at λ = 3° a lean that swings from lagging to leading turns the axis by
6° and moves the tip by 2(R − r_f). The machine moves the tip straight
between two written points, so such a swing sweeps the flat bottom across
the surface (on the chair seat's dish, 0.09 mm deep). A change of the offset
beyond ``tip_free_i`` (mm, the caller's allowance) costs ``tip_weight`` per mm.

The rotary term is for the machine's rotary axes. On the A/C table-tilting
machine the project posts for (the part frame aligned with the table at
A = C = 0), a tool axis V is reached with |A| = t = acos(V_z), its tilt from
the table's Z, and C = the azimuth a of V about Z (up to the branch's sign and
half turn, the same along a pass). The machine turns A by |Δt| and C by |Δa|
(a taken the short way round) between two postures, and near the pole (t
small) a posture change the angle term finds cheap can turn C by tens of
degrees: a lean of 3° that swings from one side to the other turns the axis by
6° and C by 180°. The rotary axes set the pace of a five-axis cut on the
controller (their rate and acceleration limits; every block that moves them
blends parabolically, docs/machines.md), so each radian of A or C costs
``rotary_weight`` times what a radian of axis turn costs. ``rotary`` (M, 2)
holds each candidate's (t, a), radians (`rotary_angles`).

Exactness: the programme keeps, for every candidate of point i, the least cost
of any choice of points 0 … i ending there, and its predecessor; the minimum
over the last point's candidates, traced back, is a least-cost choice (ties go
to the lower candidate index, at every point, so the result is deterministic).
With M_i candidates at point i it costs Σ M_i M_{i+1} angle evaluations, in a
compiled loop (`_least_cost`) that skips a predecessor whose own cost already
reaches the best found (every step costs ≥ 0).

`free_cells` lists the candidates the planner offers: the (θ, λ) grid cells
usable in the A-maps of all the samples around a point, built in the point's
carried frame (the cell test of `posture._feasible_at` then holds on the
grid). `strip_proxy` is the second-order strip half-width the planner uses to
skip cells that cannot keep the planned strip before it computes the exact one
(`plan.smooth_station_axes` states the constraints).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from sculptcam.errors import ArgumentError
from sculptcam.machine.kinematics import azimuth
from sculptcam.toolpath.surfwalk import cross, unit

#: a step between neighbouring points above which each further radian costs
#: `JUMP_WEIGHT` more (rad): the continuity rule's step (`posture.CONTINUITY_STEP`)
MAX_STEP = math.radians(5.0)
JUMP_WEIGHT = 10.0
#: the cost of each mm the tip offset changes beyond its allowance, rad/mm
TIP_WEIGHT = 1.0
#: the cost of each radian the rotary axes turn (A and C), per radian of axis turn
ROTARY_WEIGHT = 1.0


def rotary_angles(axes) -> np.ndarray:
    """The A/C table-tilting machine's rotary coordinates of tool axes (..., 3): (tilt
    from the part's Z, azimuth about it), radians (..., 2) (module docstring; the
    azimuth is `machine.kinematics.azimuth`'s, 0 at the pole)."""
    V = np.asarray(axes, dtype=float)
    tilt = np.arccos(np.clip(V[..., 2], -1.0, 1.0))
    return np.stack([tilt, azimuth(V)], axis=-1)


def best_postures(
    axes,
    offsets,
    admissible=None,
    node_cost=None,
    weights=None,
    max_step: float = MAX_STEP,
    jump_weight: float = JUMP_WEIGHT,
    tips=None,
    tip_free=None,
    tip_weight: float = TIP_WEIGHT,
    rotary=None,
    rotary_weight: float = ROTARY_WEIGHT,
) -> tuple[np.ndarray, float]:
    """The least-cost choice of one admissible candidate axis per point (module docstring).

    Parameters
    ----------
    axes : (M, 3) float, unit, the candidates of every point, point after point
    offsets : (n + 1,) int, point i's candidates are ``axes[offsets[i]:offsets[i + 1]]``
        (non-decreasing, ``offsets[0] = 0``, ``offsets[n] = M``)
    admissible : (M,) bool or None, which candidates may be chosen (default all)
    node_cost : (M,) float ≥ 0 or None, radians, the cost of choosing each candidate
        (default 0)
    weights : (n − 1,) float > 0 or None, the weight of each step i → i + 1 (default 1)
    max_step : float, radians, the step above which `jump_weight` applies
    jump_weight : float ≥ 0, the extra cost per radian of a step above ``max_step``
    tips : (M, 3) float or None, mm, each candidate's tip offset from its CC point
        (default: none, no tip term)
    tip_free : (n − 1,) float ≥ 0 or None, mm, how much the tip offset may change on
        each step before it costs (default 0)
    tip_weight : float ≥ 0, rad/mm, the cost of each mm beyond ``tip_free``
    rotary : (M, 2) float or None, radians, each candidate's (tilt, azimuth)
        (`rotary_angles`; default: none, no rotary term)
    rotary_weight : float ≥ 0, the cost of each radian of |Δtilt| and |Δazimuth|

    Returns
    -------
    choice : (n,) int, the chosen candidate of each point, counted within the point's
        own candidates (0 … M_i − 1)
    cost : float, radians, the choice's total cost

    Raises
    ------
    ArgumentError
        On malformed arrays, or when a point has no admissible candidate.
    """
    axes = np.ascontiguousarray(axes, dtype=np.float64)
    offsets = np.ascontiguousarray(offsets, dtype=np.int64)
    if axes.ndim != 2 or axes.shape[1] != 3:
        raise ArgumentError(f"axes must be (M, 3), got {axes.shape}")
    n = offsets.size - 1
    M = axes.shape[0]
    if n < 1 or offsets[0] != 0 or offsets[-1] != M or np.any(np.diff(offsets) < 0):
        raise ArgumentError("offsets must run from 0 to len(axes), non-decreasing")
    ok = np.ones(M, dtype=np.bool_) if admissible is None else np.asarray(admissible, bool)
    node = np.zeros(M) if node_cost is None else np.asarray(node_cost, dtype=np.float64)
    w = np.ones(max(n - 1, 0)) if weights is None else np.asarray(weights, dtype=np.float64)
    if ok.shape != (M,) or node.shape != (M,) or w.shape != (max(n - 1, 0),):
        raise ArgumentError("admissible and node_cost must be (M,), weights (n − 1,)")
    if np.any(node < 0) or np.any(w <= 0) or jump_weight < 0:
        raise ArgumentError("node costs and the jump weight must be ≥ 0, weights > 0")
    if tips is None:
        C, tip_weight = np.zeros((M, 3)), 0.0
    else:
        C = np.ascontiguousarray(tips, dtype=np.float64)
    free = np.zeros(max(n - 1, 0)) if tip_free is None else np.asarray(tip_free, np.float64)
    if C.shape != (M, 3) or free.shape != (max(n - 1, 0),):
        raise ArgumentError("tips must be (M, 3), tip_free (n − 1,)")
    if np.any(free < 0) or tip_weight < 0:
        raise ArgumentError("tip allowances and the tip weight must be ≥ 0")
    if rotary is None:
        rot, rotary_weight = np.zeros((M, 2)), 0.0
    else:
        rot = np.ascontiguousarray(rotary, dtype=np.float64)
    if rot.shape != (M, 2) or rotary_weight < 0:
        raise ArgumentError("rotary must be (M, 2), the rotary weight ≥ 0")
    has = np.add.reduceat(ok.astype(np.int64), offsets[:-1]) if M else np.zeros(n, int)
    has = np.where(np.diff(offsets) > 0, has, 0)
    if np.any(has == 0):
        i = int(np.flatnonzero(has == 0)[0])
        raise ArgumentError(f"point {i} has no admissible candidate")
    chosen, cost = _least_cost(
        axes, offsets, np.ascontiguousarray(ok), np.ascontiguousarray(node),
        np.ascontiguousarray(w), float(max_step), float(jump_weight), C,
        np.ascontiguousarray(free), float(tip_weight), rot, float(rotary_weight),
    )  # fmt: skip
    return chosen - offsets[:-1], float(cost)


def step_cost(
    a, b, weight=1.0, max_step: float = MAX_STEP, jump_weight: float = JUMP_WEIGHT,
    tip_a=None, tip_b=None, tip_free=0.0, tip_weight: float = TIP_WEIGHT,
    rotary_weight: float = 0.0,
):  # fmt: skip
    """The cost of the step between unit axes ``a`` and ``b`` (..., 3), with tip offsets
    ``tip_a``, ``tip_b`` (..., 3) mm or None and the rotary term of ``rotary_weight``
    (module docstring), radians."""
    chord = np.linalg.norm(np.asarray(b, dtype=float) - np.asarray(a, dtype=float), axis=-1)
    phi = 2.0 * np.arcsin(np.minimum(1.0, 0.5 * chord))
    cost = weight * (phi + jump_weight * np.maximum(0.0, phi - max_step))
    if tip_a is not None:
        moved = np.linalg.norm(np.asarray(tip_b, float) - np.asarray(tip_a, float), axis=-1)
        cost = cost + tip_weight * np.maximum(0.0, moved - tip_free)
    if rotary_weight > 0.0:
        ra, rb = rotary_angles(a), rotary_angles(b)
        turn = np.abs(np.angle(np.exp(1j * (rb[..., 1] - ra[..., 1]))))
        cost = cost + weight * rotary_weight * (np.abs(rb[..., 0] - ra[..., 0]) + turn)
    return cost


@njit(cache=True)
def _step(axes, a, b, max_step, jump_weight):
    d0 = axes[b, 0] - axes[a, 0]
    d1 = axes[b, 1] - axes[a, 1]
    d2 = axes[b, 2] - axes[a, 2]
    half = 0.5 * math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
    phi = 2.0 * math.asin(half if half < 1.0 else 1.0)
    over = phi - max_step
    return phi + jump_weight * over if over > 0.0 else phi


@njit(cache=True)
def _tip_step(tips, a, b, free, tip_weight):
    d0 = tips[b, 0] - tips[a, 0]
    d1 = tips[b, 1] - tips[a, 1]
    d2 = tips[b, 2] - tips[a, 2]
    over = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2) - free
    return tip_weight * over if over > 0.0 else 0.0


@njit(cache=True)
def _rotary_step(rot, a, b, rotary_weight):
    d = abs(rot[b, 1] - rot[a, 1])
    if d > math.pi:
        d = 2.0 * math.pi - d
    return rotary_weight * (abs(rot[b, 0] - rot[a, 0]) + d)


@njit(cache=True)
def _least_cost(
    axes, offsets, ok, node, weights, max_step, jump_weight, tips, free, tip_weight, rot,
    rotary_weight,
):  # fmt: skip
    """The dynamic programme of `best_postures`: (global index of each point's chosen
    candidate (n,), total cost)."""
    n = offsets.size - 1
    M = axes.shape[0]
    best = np.full(M, np.inf)
    back = np.full(M, -1, dtype=np.int64)
    for b in range(offsets[0], offsets[1]):
        if ok[b]:
            best[b] = node[b]
    for i in range(1, n):
        w = weights[i - 1]
        allow = free[i - 1]
        for b in range(offsets[i], offsets[i + 1]):
            if not ok[b]:
                continue
            low = np.inf
            arg = -1
            for a in range(offsets[i - 1], offsets[i]):
                if best[a] >= low:  # also skips the inadmissible (inf)
                    continue
                step = _step(axes, a, b, max_step, jump_weight)
                if rotary_weight > 0.0:
                    step += _rotary_step(rot, a, b, rotary_weight)
                total = best[a] + w * step
                if tip_weight > 0.0:
                    total += _tip_step(tips, a, b, allow, tip_weight)
                if total < low:
                    low = total
                    arg = a
            if arg >= 0:
                best[b] = low + node[b]
                back[b] = arg
    end = -1
    low = np.inf
    for b in range(offsets[n - 1], offsets[n]):
        if best[b] < low:
            low = best[b]
            end = b
    chosen = np.empty(n, dtype=np.int64)
    chosen[n - 1] = end
    for i in range(n - 1, 0, -1):
        chosen[i - 1] = back[chosen[i]]
    return chosen, low


def free_cells(field, near: np.ndarray, frames: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The grid cells usable in the A-maps of all the samples ``near`` each point.

    Parameters
    ----------
    field : posture.PostureField
    near : (N, A) int, the samples around each point (`posture.AROUND` of them)
    frames : (N, 3, 3) float, the points' carried local frames (rows X_L, Y_L, Z_L)

    Returns
    -------
    axes : (M, 3) float, unit, part frame: the cells' postures (θ_j, λ_i) built in the
        points' frames, point after point, each point's in (θ, λ) order
    point : (M,) int, the point each row belongs to (non-decreasing)
    """
    near = np.asarray(near, dtype=np.int64)
    mask = np.all(field.usable[near], axis=1)  # (N, k, n)
    point, tb, lb = np.nonzero(mask)
    sl = np.sin(field.lam_grid)[lb]
    loc = np.stack(
        [sl * np.cos(field.theta)[tb], sl * np.sin(field.theta)[tb], np.cos(field.lam_grid)[lb]],
        axis=-1,
    )
    return np.einsum("mi,mij->mj", loc, frames[point]), point


def strip_proxy(cutter, normals, feeds, axes, kappa_b, scallop) -> np.ndarray:
    """Second-order strip half-width √(2h / (1/R_eff − κ_b)) of each posture, mm (N,).

    1/R_eff = det T / T_ff, T the torus curvature tensor at the contact
    (docs/conventions.md, "Effective radius across the feed"); where 1/R_eff ≤ κ_b
    (the cutter fits the section) the width is taken as that of a 1e-9 difference.
    A ranking, not a width: within a few per cent of `stripwidth.widths` except where
    the curvatures nearly match.
    """
    n = np.asarray(normals, dtype=float)
    V = np.asarray(axes, dtype=float)
    f = np.asarray(feeds, dtype=float)
    c = np.clip(np.sum(V * n, axis=-1), -1.0, 1.0)
    s = np.sqrt(np.maximum(0.0, 1.0 - c * c))
    m = unit(V - c[..., None] * n)
    p = cross(n, m)
    r = cutter.corner_radius
    k_m = 1.0 / r if r > 0 else np.inf
    k_p = s / (cutter.radius - r + r * s)
    mf, pf = np.sum(m * f, axis=-1), np.sum(p * f, axis=-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        t_ff = k_m * mf * mf + k_p * pf * pf
        inv = np.where(np.isinf(k_m), k_p / np.maximum(mf * mf, 1e-300), k_m * k_p / t_ff)
    gap = np.maximum(np.nan_to_num(inv, nan=np.inf) - np.asarray(kappa_b, dtype=float), 1e-9)
    return np.sqrt(2.0 * scallop / gap)
