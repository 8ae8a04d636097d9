"""Cutter posture along a cutting direction (§4.1 of the paper).

Rule at a sample point P (from its A-map): take the θ bin closest to the
cutting direction's angle in P's local frame (docs/conventions.md: θ from X_L about
Z_L), and the smallest allowed λ at that θ (``amap.lambda_min_deg``). Between
two feasible bins the posture is continuous: θ is the direction's own angle and
λ the linear interpolation of the two bins' λ_min (so a path whose direction
turns slowly gets a slowly turning axis, not 5° jumps); when the nearest bin
has no feasible λ, the nearest feasible bin (circular distance) is used with
its own θ and λ_min. The axis is ``V_local = (sin λ cos θ, sin λ sin θ, cos λ)``
in the rows X_L, Y_L, Z_L of the frame.

Smallest λ above 0 (ours, documented): a fillet-end cutter's tip is not a
continuous function of the posture at λ = 0. Upright on its flat bottom the
contact is the bottom's centre; tilted by any λ > 0 it is on the torus and the
tip has jumped by R − r_f toward the tilt. A pass that mixes λ = 0 and small-λ
points moves its tip by up to 2(R − r_f) between neighbouring CC points and
gouges in between (chair seat: 53 tilt-side flips in 1127 steps, tip jumps up
to 18 mm, 0.4 mm gouges). Placing the upright points at the λ → 0⁺ limit
instead keeps the tip continuous but moves the flat bottom R − r_f ahead of
where the A-map checked it (on the seat's dish a 0.125 mm gouge 11 mm ahead of
the contact). So the rule's "smallest allowed λ" is the smallest allowed λ of
the A-map's grid *above 0* — a lead of at least one ``lambda_step`` toward the
cutting direction, the usual minimum lead of a bull-nose finishing cut — and
the λ = 0 cells are used only at sample points where no λ > 0 cell is feasible
at any θ (``PostureField.usable``). Those points are placed at the λ → 0⁺
limit toward the feed (`plan.finish_pass` passes the feed as ``lean`` to
`cutter.cl_point`), so even there the tip does not jump.

At an arbitrary surface point: the postures of its ``neighbours`` (default 12,
within the paper's 10–15) nearest sample points along the same direction are
combined by inverse-distance weights as *tilt vectors*: each neighbour's
posture is λ_j toward the angle δ_j from the cutting direction (in its own
local frame), carried to the point's own frame (its exact normal, X_L of the
nearest sample projected on its tangent plane) as λ_j (cos(θ_d + δ_j),
sin(θ_d + δ_j)), θ_d being the direction's angle there; the weighted mean
vector gives λ (its length) and θ. Blending the axis vectors themselves, as
before, mixed in the neighbours' normals, which differ by about the sample
spacing times the curvature (≈ 1° on the chair seat): at small λ that noise
turned the tilt to random sides. Safety: when the blended posture is not
feasible in the A-map of the nearest sample point (checked on its (θ, λ) grid,
the posture read in the carried frame), that sample's own posture (carried the
same way) is used instead, so the interpolation never leaves the accessible
space.

Continuity along a pass (ours, documented; `continuous_axes`): walking the
pass's CC points in order, when the rule's axis at a point turns more than
`CONTINUITY_STEP` (5°) from the previous point's axis (the nearest feasible θ
bin switched, e.g. across a band the A-map blocks), the axis is instead a
feasible cell of the nearest sample's A-map (its exact (θ_j, λ_i) grid
postures, carried to the point's frame like the blend, so never an infeasible
one; only ``usable`` cells): among the cells within
`CONTINUITY_STEP` of the previous axis the one nearest the rule's axis (the
axis steers back toward the rule at a bounded rate), or, when no cell is that
close, the cell nearest the previous axis. Points where the rule stays within
the step keep the rule's axis. A step the forward sweep cannot avoid (the side
it kept closes) is then spread backward: from the pass's end, a point whose
step to the next exceeds the limit takes, if one exists, its feasible cell
within the limit of the next axis that is nearest its own; the backward result
is kept only if it lowers the pass's largest step.

Continuity does not hold a lean the rule has left (`STUCK_LIMIT`): where the kept
axis leans more than 20° beyond the rule's and no cell within the step brings it
a quarter step nearer the rule (the leans in between are blocked: an island of
steep leans), the point takes the rule's axis, a jump that `plan.refine_tips`
turns into a break of the written pass. On the chair seat a pass leaving the
arch kept its 37–51° lean for 75 mm where the rule leans 3° (the low leans'
cells were refused by one of the four samples around): its strips narrowed from
5 to 1 mm and left a 3 mm wide uncut crescent beside the next pass.

Directions: a cutting direction is a 3-D vector; at each sample it is projected
onto the sample's tangent plane. `tangent_from_beta` gives the tangent with a
given angle β in the part X–Y plane (docs/conventions.md).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from sculptcam.errors import ArgumentError, UnsafeError
from sculptcam.samples import Samples
from sculptcam.toolpath._kernels import feasible_cells
from sculptcam.toolpath.surfwalk import cross, unit

NEIGHBOURS = 12
#: sample points whose A-maps must all accept a posture at a CC point (the corners
#: of the sample-grid cell it lies in; ours, see `_feasible_at`)
AROUND = 4
CONTINUITY_STEP = np.radians(5.0)
#: how much more than the rule's the kept axis may lean where no cell within the
#: step brings it nearer (`continuous_axes`: beyond it, the axis jumps to the rule)
STUCK_LIMIT = np.radians(20.0)
#: the least fraction of the step a kept axis must gain toward the rule's per point
STUCK_GAIN = 0.25


def tangent_from_beta(normals: np.ndarray, beta: np.ndarray) -> np.ndarray:
    """Unit tangents whose projection on the part X–Y plane has angle ``beta``.

    Parameters
    ----------
    normals : (..., 3) float, unit
    beta : (...,) float, radians from +X

    Returns
    -------
    (..., 3) float, unit, ⟂ normals. Where the normal is nearly horizontal
    (|n_z| < 0.05) the direction (cos β, sin β, 0) is projected orthogonally.
    """
    c, s = np.cos(beta), np.sin(beta)
    nx, ny, nz = normals[..., 0], normals[..., 1], normals[..., 2]
    safe = np.abs(nz) >= 0.05
    z = np.where(safe, -(nx * c + ny * s) / np.where(safe, nz, 1.0), 0.0)
    t = np.stack([c, s, z], axis=-1)
    t = (
        t
        - np.where(safe, 0.0, 1.0)[..., None]
        * np.add.reduce(t * normals, axis=-1)[..., None]
        * normals
    )
    return unit(t)


def beta_of(vectors: np.ndarray) -> np.ndarray:
    """Angle in [0, 2π) of the X–Y projection of ``vectors`` (..., 3), radians."""
    return np.mod(np.arctan2(vectors[..., 1], vectors[..., 0]), 2 * np.pi)


@dataclass(frozen=True)
class PostureField:
    """Posture lookup over the sample points (build with `posture_field`).

    Attributes
    ----------
    samples : Samples
    tree : cKDTree over ``samples.points``
    theta : (k,) float, radians, A-map θ bins (local frame)
    lam_min : (m, k) float, radians, NaN where no λ is feasible at that θ
    nearest_bin : (m, k) int, nearest bin with a feasible λ (circular)
    feasible : (m, k, n) bool, the A-map
    lam_grid : (n,) float, radians, the A-map λ values
    usable : (m, k, n) bool, the cells the rule picks from: ``feasible`` without
        the λ = 0 column at points that have a feasible λ > 0 cell
    neighbours : int
    """

    samples: Samples
    tree: cKDTree
    theta: np.ndarray
    lam_min: np.ndarray
    nearest_bin: np.ndarray
    feasible: np.ndarray
    lam_grid: np.ndarray
    usable: np.ndarray
    neighbours: int = NEIGHBOURS


def _nearest_feasible_bins(ok: np.ndarray) -> np.ndarray:
    """(m, k) index of the nearest True bin along axis 1 (circular); −1 where a row is empty."""
    m, k = ok.shape
    out = np.where(ok, np.arange(k)[None, :], -1)
    for d in range(1, k // 2 + 1):
        unset = out < 0
        if not unset.any():
            break
        for shift in (d, -d):  # +d first: deterministic tie-break toward larger θ
            cand = np.roll(np.arange(k), -shift)  # bin j looks at j + shift
            hit = unset & ok[:, cand] & (out < 0)
            out = np.where(hit, cand[None, :], out)
    return out


def posture_field(samples: Samples, amap, neighbours: int = NEIGHBOURS) -> PostureField:
    """Prepare the posture lookup for ``samples`` and their A-map.

    Raises
    ------
    UnsafeError
        If a sample point has no feasible posture at all (call
        `amap.regions.require_accessible` first for a message naming the region).
    """
    feasible = np.asarray(amap.feasible, dtype=bool)
    lam_grid = np.radians(np.asarray(amap.lambda_deg, dtype=float))
    if feasible.shape[0] != samples.m:
        raise ArgumentError(
            f"A-map has {feasible.shape[0]} points, samples have {samples.m}: not the same grid"
        )
    usable = usable_cells(feasible, lam_grid)
    ok = usable.any(axis=2)
    empty = ~ok.any(axis=1)
    if empty.any():
        i = int(np.flatnonzero(empty)[0])
        u, v = samples.uv[i]
        raise UnsafeError(
            f"{int(empty.sum())} sample points have an empty A-map (first at u={u:.6g}, "
            f"v={v:.6g}); no tool path can reach them"
        )
    # the A-map's own λ_min where it is above 0 (the grid value for our A-maps, a
    # continuous one for analytic test maps), else the first usable λ cell
    given = np.radians(np.asarray(amap.lambda_min_deg, dtype=float))
    first = lam_grid[np.argmax(usable, axis=2)]
    with np.errstate(invalid="ignore"):
        lam_min = np.where(ok, np.where(given > 0, given, first), np.nan)
    return PostureField(
        samples=samples,
        tree=cKDTree(samples.points),
        theta=np.radians(np.asarray(amap.theta_deg, dtype=float)),
        lam_min=lam_min,
        nearest_bin=_nearest_feasible_bins(ok),
        feasible=feasible,
        lam_grid=lam_grid,
        usable=usable,
        neighbours=min(int(neighbours), samples.m),
    )


def usable_cells(feasible: np.ndarray, lam_grid: np.ndarray) -> np.ndarray:
    """The A-map cells the rule picks from: ``feasible`` (m, k, n) without its λ = 0
    column at the points that have any feasible λ > 0 cell (module docstring)."""
    usable = np.array(feasible, dtype=bool, copy=True)
    if lam_grid.size > 1 and lam_grid[0] == 0.0:
        tilted = usable[:, :, 1:].any(axis=(1, 2))
        usable[tilted, :, 0] = False
    return usable


def local_angles(frames: np.ndarray, vectors: np.ndarray) -> np.ndarray:
    """θ in [0, 2π) of ``vectors`` (..., 3) in the local frames (..., 3, 3) (rows X_L, Y_L, Z_L)."""
    x = np.add.reduce(frames[..., 0, :] * vectors, axis=-1)
    y = np.add.reduce(frames[..., 1, :] * vectors, axis=-1)
    return np.mod(np.arctan2(y, x), 2 * np.pi)


def sample_postures(
    field: PostureField, idx: np.ndarray, directions: np.ndarray, with_direction: bool = False
):
    """Posture (λ, θ) at sample points ``idx`` along ``directions`` (§4.1).

    Parameters
    ----------
    idx : (...,) int, sample indices
    directions : (..., 3) float, cutting directions, part frame (projected here)
    with_direction : also return the directions' own angles in the local frames

    Returns
    -------
    lam, theta : (...,) float, radians, local frames of the samples (and the
    directions' angles there with ``with_direction``)
    """
    frames = field.samples.frames[idx]
    th = local_angles(frames, directions)
    k = field.theta.size
    step = 2 * np.pi / k
    x = (th - field.theta[0]) / step
    b0 = np.floor(x).astype(int) % k
    b1 = (b0 + 1) % k
    frac = x - np.floor(x)
    l0 = field.lam_min[idx, b0]
    l1 = field.lam_min[idx, b1]
    both = np.isfinite(l0) & np.isfinite(l1)
    near = np.where(frac < 0.5, b0, b1)
    nb = field.nearest_bin[idx, near]
    lam = np.where(both, (1 - frac) * np.where(both, l0, 0) + frac * np.where(both, l1, 0), 0.0)
    lam = np.where(both, lam, field.lam_min[idx, nb])
    theta = np.where(both, th, field.theta[nb])
    if with_direction:
        return lam, theta, th
    return lam, theta


def axes_from_local(frames: np.ndarray, lam: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """Unit tool axes, part frame, from postures in local frames (docs/conventions.md)."""
    sl = np.sin(lam)
    loc = np.stack([sl * np.cos(theta), sl * np.sin(theta), np.cos(lam)], axis=-1)
    return np.einsum("...i,...ij->...j", loc, frames)


def sample_axes(field: PostureField, idx: np.ndarray, directions: np.ndarray) -> np.ndarray:
    """Tool axes (…, 3) at sample points ``idx`` along ``directions`` (§4.1)."""
    lam, theta = sample_postures(field, idx, directions)
    return axes_from_local(field.samples.frames[idx], lam, theta)


def carried_frames(field: PostureField, nearest: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """Local frames (N, 3, 3) at surface points: Z_L their unit ``normals``, X_L the
    nearest sample's X_L projected on the tangent plane, Y_L = Z_L × X_L (rows)."""
    n = np.asarray(normals, dtype=float)
    xs = field.samples.frames[nearest, 0]
    x = unit(xs - np.add.reduce(xs * n, axis=-1, keepdims=True) * n)
    return np.stack([x, cross(n, x), n], axis=-2)


def _feasible_at(field: PostureField, idx: np.ndarray, axes: np.ndarray, frames=None):
    """`_feasible_one` at every column of ``idx`` (N,) or (N, A): a posture at a CC
    point between samples counts as accessible only when each of the samples
    around it (`AROUND`, the grid cell's corners) accepts it, read in the CC
    point's frame. The nearest sample alone is not enough: the A-map boundary
    moves between samples (on the chair seat a posture the nearest sample,
    0.5 mm away, accepted gouged the CC point by 0.023 mm). With one column (the
    planners' check) the θ rule is the lenient one (see `_feasible_one`)."""
    idx = np.asarray(idx, dtype=int)
    if idx.ndim == 1:
        return _feasible_one(field, idx, axes, frames, strict_theta=False)
    if frames is None:
        frames = field.samples.frames[idx[:, 0]]
    # every column reads the same posture in the same frames: its angles once, then
    # all columns' cells in one compiled loop (`_kernels.feasible_cells`)
    return _feasible_cols(field, idx, axes, frames, strict=idx.shape[1] > 1)


#: the θ bin numpy's ``floor(NaN).astype(int)`` names (what a NaN angle reads)
with np.errstate(invalid="ignore"):
    _NAN_BIN = int(np.array([np.nan]).astype(int)[0])


def _feasible_cols(field: PostureField, idx: np.ndarray, axes, frames, strict: bool):
    """`_feasible_one` over every column of ``idx`` (N, A), all required, compiled
    (`_kernels.feasible_cells`; `_feasible_one_numpy` is the twin)."""
    z = np.clip(np.add.reduce(frames[:, 2, :] * axes, axis=-1), -1.0, 1.0)
    lam = np.arccos(z)
    th = local_angles(frames, axes)
    return feasible_cells(
        np.ascontiguousarray(idx, dtype=np.int64),
        np.ascontiguousarray(lam),
        np.ascontiguousarray(th),
        float(field.theta[0]),
        2 * np.pi / field.theta.size,
        field.usable,
        field.lam_min,
        field.lam_grid,
        bool(strict),
        _NAN_BIN,
    )


def _feasible_one(
    field: PostureField, idx: np.ndarray, axes: np.ndarray, frames=None, strict_theta=True
):
    """Whether each axis lies inside a grid cell of sample ``idx``'s A-map whose
    corners are all usable (`_feasible_one_numpy` states the rule; this is its
    compiled twin, `_kernels.feasible_cells`)."""
    idx = np.asarray(idx, dtype=int)
    if frames is None:
        frames = field.samples.frames[idx]
    return _feasible_cols(field, idx[:, None], axes, frames, strict=strict_theta)


def _feasible_one_numpy(
    field: PostureField, idx: np.ndarray, axes: np.ndarray, frames=None, strict_theta=True
):
    """Whether each axis lies inside a grid cell of sample ``idx``'s A-map whose
    corners are all usable.

    The A-map is sampled on its (θ, λ) grid; an axis counts as accessible when
    the cells at the two θ bins either side of its θ and the two λ steps either
    side of its λ are all feasible (fewer where θ or λ is on the grid). "Within
    a cell of a feasible one" is not enough on either axis: at λ = 0 the flat
    bottom reaches R − r_f further than at any λ > 0 (a blend tilted 0.2° sat
    where only 1° clears the dish: 0.125 mm gouge), and the global-collision
    boundary can be steep in θ (under the chair seat's arch the tool at
    θ = 100° clears the arch by 1.8 mm and at 105° is 1.9 mm inside it, so a
    posture at 104° sat 0.8 mm inside).
    The posture is read in ``frames`` (default: the samples' own; the planners
    pass `carried_frames` at their CC points). With ``strict_theta`` false one of
    the two θ bins suffices (the planners' check: requiring both steps the
    postures along θ boundaries, and on the chair seat doubled the A-map plan's
    passes; the written postures are held to both, `plan.finish_pass`).
    """
    if frames is None:
        frames = field.samples.frames[idx]
    z = np.clip(np.add.reduce(frames[:, 2, :] * axes, axis=-1), -1.0, 1.0)
    lam = np.arccos(z)
    th = local_angles(frames, axes)
    k = field.theta.size
    x = (th - field.theta[0]) / (2 * np.pi / k)
    x0 = np.floor(x + 1e-9)
    t0 = x0.astype(int) % k
    t1 = np.where(np.abs(x - x0) <= 1e-9, t0, (t0 + 1) % k)
    grid = field.lam_grid
    n = grid.size
    l0 = np.clip(np.searchsorted(grid, lam + 1e-9, side="right") - 1, 0, n - 1)
    on_grid = np.abs(grid[l0] - lam) <= 1e-9
    l1 = np.where(on_grid, l0, np.minimum(l0 + 1, n - 1))
    inside = lam <= grid[-1] + 1e-9
    ok = np.ones(len(idx), dtype=bool)
    either = np.zeros(len(idx), dtype=bool)
    for t in (t0, t1):
        cells = field.usable[idx, t]  # (N, n)
        first = np.argmax(cells, axis=1)
        # below the first usable cell, but not below the map's own λ_min there
        # (analytic test maps state a λ_min between grid values)
        with np.errstate(invalid="ignore"):
            low_ok = (l1 == first) & (lam >= field.lam_min[idx, t] - 1e-12)
        rows = np.arange(len(idx))
        this = (cells[rows, l0] | low_ok) & cells[rows, l1]
        ok &= this
        either |= this
    return (ok if strict_theta else either) & inside


def axes_at(
    field: PostureField,
    points: np.ndarray,
    directions: np.ndarray,
    *,
    normals: np.ndarray | None = None,
    return_nearest: bool = False,
    around: int = 1,
):
    """Tool axes at arbitrary surface points along cutting directions (§4.1).

    Parameters
    ----------
    points : (N, 3) float, mm, on the surface
    directions : (N, 3) float, cutting directions, part frame
    normals : (N, 3) float, unit, the surface normals at ``points`` (default: the
        nearest samples'; pass the exact ones: the postures are built on them)
    around : int, how many of the nearest samples must accept the blend (1 while
        planning; `AROUND` for the written postures, `plan.finish_pass`)

    Returns
    -------
    axes : (N, 3) float, unit, part frame (and the nearest sample index with
    ``return_nearest``)
    """
    points = np.atleast_2d(points)
    directions = np.atleast_2d(directions)
    dist, idx = field.tree.query(points, k=field.neighbours)
    axes, nearest = combine_neighbours(
        field,
        dist.reshape(len(points), -1),
        idx.reshape(len(points), -1),
        directions,
        normals=None if normals is None else np.atleast_2d(normals),
        around=around,
    )
    if return_nearest:
        return axes, nearest
    return axes


def combine_neighbours(field: PostureField, dist, idx, directions, normals=None, around=1):
    """Inverse-distance blend of the neighbours' postures as tilt vectors (the core of
    `axes_at`; module docstring).

    dist, idx : (N, k) from ``field.tree.query``; directions : (N, 3); normals :
    (N, 3) unit normals at the points (default: the nearest samples'); around: how
    many of the nearest samples must accept the blend (`_feasible_at`).
    Returns (axes (N, 3), nearest sample index (N,)).
    """
    nearest = idx[:, 0]
    if normals is None:
        normals = field.samples.normals[nearest]
    frames = carried_frames(field, nearest, normals)
    dirs = np.broadcast_to(directions[:, None, :], idx.shape + (3,))
    lam, theta, th = sample_postures(field, idx, dirs, with_direction=True)
    delta = theta - th
    ang = local_angles(frames, directions)[:, None] + delta
    tilt = lam[..., None] * np.stack([np.cos(ang), np.sin(ang)], axis=-1)
    exact = dist[:, :1] < 1e-9
    w = np.where(exact, (dist < 1e-9).astype(float), 1.0 / np.maximum(dist, 1e-9))
    mean = np.einsum("nk,nkj->nj", w, tilt) / np.add.reduce(w, axis=1, keepdims=True)
    axes = axes_from_local(
        frames, np.hypot(mean[:, 0], mean[:, 1]), np.arctan2(mean[:, 1], mean[:, 0])
    )
    around = idx[:, : max(1, int(around))]
    bad = ~_feasible_at(field, around, axes, frames)
    if bad.any():
        own = axes_from_local(frames, lam[:, 0], ang[:, 0])
        axes[bad] = own[bad]
        # the sample's own rule can sit between cells too (or outside a corner's
        # map): then the usable cell of the nearest sample, accepted by the
        # others around, nearest to that axis (an exact grid posture)
        for i in np.flatnonzero(bad & ~_feasible_at(field, around, axes, frames)):
            cells = feasible_cell_axes(field, int(nearest[i]), frames[i], also=around[i, 1:])
            axes[i] = cells[int(np.argmax(cells @ own[i]))]
    return axes, nearest


def feasible_cell_axes(field: PostureField, i: int, frame=None, also=()) -> np.ndarray:
    """Part-frame unit axes (M, 3) of the usable (θ, λ) cells of sample ``i``'s A-map,
    built in ``frame`` (3, 3) (default: the sample's own local frame); with ``also``
    (sample indices), only the cells usable in those samples' A-maps too (all of
    ``i``'s cells when none is)."""
    mask = field.usable[i]
    also = np.asarray(also, dtype=int).ravel()
    if also.size:
        both = mask & np.all(field.usable[also], axis=0)
        if both.any():
            mask = both
    tb, lb = np.nonzero(mask)
    if frame is None:
        frame = field.samples.frames[i]
    # `axes_from_local` with the grid's sines and cosines looked up, not recomputed
    # per cell (elementwise functions: the same values)
    sl = np.sin(field.lam_grid)[lb]
    loc = np.stack([sl * np.cos(field.theta)[tb], sl * np.sin(field.theta)[tb]], axis=-1)
    loc = np.concatenate([loc, np.cos(field.lam_grid)[lb][:, None]], axis=-1)
    return np.einsum("...i,...ij->...j", loc, frame)


def continuous_axes(
    field: PostureField,
    nearest: np.ndarray,
    axes: np.ndarray,
    max_step: float = CONTINUITY_STEP,
    normals: np.ndarray | None = None,
) -> np.ndarray:
    """The rule's ``axes`` (n, 3) along a pass, made continuous (see the module docstring).

    Parameters
    ----------
    nearest : (n,) or (n, A) int, the nearest sample of each CC point (whose A-map's
        cells are the candidates), or the samples around it, nearest first (the
        candidates must be accepted by all of them where some are)
    axes : (n, 3) float, unit, the §4.1 rule's axes in pass order
    max_step : float or (n,) float, radians, the largest step the rule may take before
        it is replaced (per point: entry i bounds the step from point i − 1 to i)

    Returns
    -------
    (n, 3) float, unit; the first axis is the rule's.
    """
    out = np.array(axes, dtype=float, copy=True)
    cos_steps = np.broadcast_to(np.cos(np.asarray(max_step, dtype=float)), (len(out),))
    around = np.asarray(nearest, dtype=int)
    if around.ndim == 1:
        around = around[:, None]
    nearest = around[:, 0]
    if normals is None:
        normals = field.samples.normals[nearest]
    frames = carried_frames(field, nearest, normals)
    cells: dict[int, np.ndarray] = {}

    def cells_of(i):
        if i not in cells:
            cells[i] = feasible_cell_axes(field, int(nearest[i]), frames[i], also=around[i, 1:])
        return cells[i]

    for i in range(1, len(out)):
        prev = out[i - 1]
        cos_step = float(cos_steps[i])
        if float(out[i] @ prev) >= cos_step:
            continue
        cand = cells_of(i)
        if cand.shape[0] == 0:
            continue
        to_prev = cand @ prev
        close = to_prev >= cos_step
        if close.any():
            j = int(np.flatnonzero(close)[np.argmax(cand[close] @ axes[i])])
            excess = _angle(float(prev @ normals[i])) - _angle(float(axes[i] @ normals[i]))
            if excess > STUCK_LIMIT:
                gain = _angle(float(axes[i] @ prev)) - _angle(float(cand[j] @ axes[i]))
                if gain < STUCK_GAIN * float(np.arccos(cos_step)):
                    # stuck leaning far more than the rule (no cell within the step
                    # leads back down): jump to the rule's axis rather than cut with
                    # the narrow strips of a steep lean
                    continue
        else:
            j = int(np.argmax(to_prev))
        out[i] = cand[j]
    # a step the forward sweep could not avoid (the previous side closes): spread
    # it backward over the points before it where a close feasible cell exists
    back = out.copy()
    for i in range(len(back) - 2, -1, -1):
        nxt = back[i + 1]
        cos_step = float(cos_steps[i + 1])
        if float(back[i] @ nxt) >= cos_step:
            continue
        cand = cells_of(i)
        close = cand @ nxt >= cos_step if cand.shape[0] else np.zeros(0, dtype=bool)
        if not close.any():
            continue
        back[i] = cand[int(np.flatnonzero(close)[np.argmax(cand[close] @ back[i])])]
    if _max_turn(back) < _max_turn(out):
        out = back
    return out


def _angle(cos: float) -> float:
    return float(np.arccos(min(1.0, max(-1.0, cos))))


def _max_turn(axes: np.ndarray) -> float:
    """Smallest cosine between neighbouring axes, negated (larger = a bigger step)."""
    if len(axes) < 2:
        return -1.0
    return -float(np.min(np.add.reduce(axes[1:] * axes[:-1], axis=1)))
