"""Holder (and shank) collisions with the part and obstacles, over every pose and move.

The holder is a stack of coaxial cylinders from height L upward along the tool
axis (`docs/conventions.md`, "The cutter"). It must never touch anything: the
part surface or any obstacle. Surfaces are represented by dense point samples
(the part's own surface samples, :func:`mesh_surface_points` for obstacle
meshes); a sample inside a holder cylinder is a collision. A holder that ends
up buried in an obstacle without any surface sample inside it must have
crossed the obstacle's surface on the way in, and :func:`segment_collisions`
over every move of the program (links and rapids included) finds that
crossing, provided the program starts clear.

Clearance ``c`` grows every cylinder by ``c`` radially and axially, a
conservative stand-in for the true c-offset (its edges are sharp instead of
rounded, so it reaches up to (√2 - 1) c farther at the rims).

Penetration depth of a point inside the grown stack: the distance to the
nearest boundary face of the stack measured perpendicular to that face — the
side wall of its segment, or a bottom, top or step face where that face is
exposed (a step face between segments of radii a < b is exposed for a < ρ ≤ b).

Two kernels give the same records: ``compiled`` (default) walks a k-d tree of
the points per pose (`sculptcam.cutsim._kernels.holder_hits`: nodes outside
every piece skipped, nodes inside one piece counted whole), so a holder
buried in an obstacle costs about its boundary, not the thousands of points
inside it; ``numpy`` (`_hits_numpy`) tests every point near the stack and is
the reference the tests compare to.

Why a collision engine of its own: sculptcam has three, on purpose. The
A-map's global-collision test (`amap.collision`) decides which postures are
feasible before any path exists: it works on posture cones, closed-form λ
intervals per (θ, λ) cell of the A-map, with clusters culled against grown
cylinders. The post-processor's link sweeps (`postproc`) are the link
planner's own test: the tool as a ρ-column swept through the machine's
rotary moves at a chosen height. This module checks the program as written:
the poses the controller moves through, sampled along every move, with an
engine independent of the planner's (only the cutter's profile,
`geometry._profile`, is common), so that a bug in one is caught by the
other. Merged, the verification would agree with the planner by
construction.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from scipy.spatial import cKDTree

from sculptcam.cutsim.simulate import _axis_angles, subdivide
from sculptcam.errors import ArgumentError
from sculptcam.geometry.cutter import Cutter

if TYPE_CHECKING:
    from sculptcam.cutsim._kernels import KdTree

SHANK = -1
"""``segment`` value of a hit on the tool body (the ``shank_from`` option)."""


def _stack(cutter: Cutter, clearance: float):
    """Holder segments as arrays (radius, z0, z1), grown by the clearance."""
    if not cutter.holder:
        return np.zeros(0), np.zeros(0), np.zeros(0)
    rad = np.array([h.radius for h in cutter.holder], dtype=float)
    lens = np.array([h.length for h in cutter.holder], dtype=float)
    z1 = cutter.length + np.cumsum(lens)
    z0 = z1 - lens
    return rad + clearance, z0 - clearance, z1 + clearance


def _holder_depth(rho, z, rad, z0, z1):
    """Depth of points (ρ, z) in the stack, and the deepest segment; depth < 0 outside.

    rho, z : (m,); rad, z0, z1 : (k,) grown stack. Returns (depth (m,), segment (m,)).
    """
    k = rad.size
    m = rho.size
    best = np.full(m, -np.inf)
    seg = np.full(m, -2, dtype=np.int64)
    for i in range(k):
        inside = (rho <= rad[i]) & (z >= z0[i]) & (z <= z1[i])
        if not inside.any():
            continue
        d = rad[i] - rho
        bottom = z - z0[i]
        top = z1[i] - z
        if i == 0:
            d = np.minimum(d, bottom)
        else:
            # the step face below is exposed where the lower segment is narrower
            d = np.where(rho > rad[i - 1], np.minimum(d, bottom), d)
        if i == k - 1:
            d = np.minimum(d, top)
        else:
            d = np.where(rho > rad[i + 1], np.minimum(d, top), d)
        better = inside & (d > best)
        best[better] = d[better]
        seg[better] = i
    return best, seg


def _shank_depth(rho, z, cutter: Cutter, shank_from: float, clearance: float):
    """Depth of points in the tool body above height ``shank_from`` (grown by c).

    The body is the cutter solid; depth is measured to its side (the cylinder
    ρ = R + c, or the rounded bottom grown by c), the faces at ``shank_from``
    and L being internal. Returns depth (m,), < 0 outside.
    """
    r, rp = cutter.corner_radius, cutter.torus_radius
    side = cutter.radius + clearance - rho
    lower = r + clearance - np.hypot(np.maximum(rho - rp, 0.0), z - r)
    d = np.where(z >= r, side, np.where(r > 0.0, lower, side))
    z_lo = shank_from if shank_from > 0.0 else -clearance
    if shank_from <= 0.0 and r == 0.0:
        d = np.minimum(d, z + clearance)  # the flat bottom face is exposed
    outside = (z < z_lo) | (z > cutter.length)
    return np.where(outside, -np.inf, d)


def _pose_coords(tips, axes, pose, points):
    w = points - tips[pose]
    a = axes[pose]
    z = np.einsum("ij,ij->i", w, a)
    w -= z[:, None] * a  # the radial vector itself: no cancellation near the axis
    return np.sqrt(np.einsum("ij,ij->i", w, w)), z


def _deepest(group_a, group_b, depth, pt, count):
    """Per (a, b) group: the deepest row's a, b, point, depth and the summed count."""
    order = np.lexsort((-depth, group_b, group_a))
    ga, gb = group_a[order], group_b[order]
    first = np.ones(order.size, dtype=bool)
    first[1:] = (ga[1:] != ga[:-1]) | (gb[1:] != gb[:-1])
    starts = np.flatnonzero(first)
    counts = np.add.reduceat(count[order], starts) if order.size else count[:0]
    rows = order[starts]
    return group_a[rows], group_b[rows], pt[rows], depth[rows], counts, rows


@dataclass(frozen=True)
class PointTree:
    """Points in the compiled kernel's k-d tree (`sculptcam.cutsim._kernels.KdTree`).

    Build once with :func:`point_tree` and pass as ``tree`` to reuse it
    between calls on the same points.
    """

    points: np.ndarray
    kd: KdTree


def point_tree(points) -> PointTree:
    """A :class:`PointTree` over points (n, 3) float, mm."""
    from sculptcam.cutsim import _kernels as kn

    points = np.ascontiguousarray(points, dtype=float).reshape(-1, 3)
    return PointTree(points, kn.kd_tree(points))


def _hits(cutter, tips, axes, points, tree, clearance, shank_from, kernel, chunk=1 << 16):
    """Per (pose, segment) with points inside: pose, segment, deepest point, depth, count.

    ``kernel`` 'compiled' walks a :class:`PointTree` (built here unless
    ``tree`` is one); 'numpy' is the per-point reference (`_hits_numpy`) over
    a cKDTree. Both give the same rows (ties in depth: the lowest point index).
    """
    if kernel == "numpy":
        if not isinstance(tree, cKDTree):
            tree = cKDTree(points)
        return _hits_numpy(cutter, tips, axes, points, tree, clearance, shank_from)
    if kernel != "compiled":
        raise ArgumentError(f"kernel must be 'compiled' or 'numpy', got {kernel!r}")
    from sculptcam.cutsim import _kernels as kn

    rad, z0, z1 = _stack(cutter, clearance)
    i64 = np.zeros(0, np.int64)
    if (rad.size == 0 and shank_from is None) or tips.shape[0] == 0 or points.shape[0] == 0:
        return i64, i64, i64, np.zeros(0), i64
    index = None
    if not isinstance(tree, PointTree) or tree.points.shape != points.shape:
        # only the points the stack can reach from these tips: the tree is
        # then built over the neighbourhood of the poses, not the whole object
        top = max(z1.max(initial=0.0), cutter.length + clearance)
        far = np.hypot(top, max(rad.max(initial=0.0), cutter.radius + clearance)) + 1e-6
        lo, hi = tips.min(axis=0) - far, tips.max(axis=0) + far
        index = np.flatnonzero(np.all((points >= lo) & (points <= hi), axis=1))
        if index.size == 0:
            return i64, i64, i64, np.zeros(0), i64
        tree = point_tree(points[index])
    shank = shank_from is not None
    s_lo = (shank_from if shank_from > 0.0 else -clearance) if shank else 0.0
    r = float(cutter.corner_radius)
    # plain Python scalars: numpy ones would compile another specialisation
    stack = kn.Stack(
        np.ascontiguousarray(rad, dtype=float),
        np.ascontiguousarray(z0, dtype=float),
        np.ascontiguousarray(z1, dtype=float),
        bool(shank),
        float(cutter.radius + clearance),
        float(s_lo),
        float(cutter.length),
        cutter.record(),
        float(clearance),
        bool(shank and shank_from <= 0.0 and r == 0.0),
    )
    tips = np.ascontiguousarray(tips)
    axes = np.ascontiguousarray(axes)
    # chunks of poses bound the kernel's output buffers (one row per pose and piece)
    parts = []
    for c0 in range(0, tips.shape[0], chunk):
        g = kn.holder_hits(tips[c0 : c0 + chunk], axes[c0 : c0 + chunk], tree.kd, stack)
        parts.append((g[0] + c0, *g[1:]))
    pose, seg, pt, depth, count = (np.concatenate(x) for x in zip(*parts, strict=True))
    if index is not None:
        pt = index[pt]
    return pose, seg, pt, depth, count


def _hits_numpy(cutter, tips, axes, points, tree, clearance, shank_from, chunk=128):
    """`_hits` per point: every point in balls covering the stack, tested one by one."""
    rad, z0, z1 = _stack(cutter, clearance)
    pieces = [(r_, a, b) for r_, a, b in zip(rad, z0, z1, strict=True)]
    if shank_from is not None:
        lo = shank_from if shank_from > 0.0 else -clearance
        pieces.append((cutter.radius + clearance, lo, cutter.length))
    i64 = np.zeros(0, np.int64)
    empty = (i64, i64, i64, np.zeros(0), i64)
    if not pieces or tips.shape[0] == 0 or points.shape[0] == 0:
        return empty
    # cover every piece by balls along the axis, spaced at most its radius apart
    centres_h, radii = [], []
    for r_, a, b in pieces:
        n = max(1, int(np.ceil((b - a) / r_)))
        hs = a + (np.arange(n) + 0.5) * (b - a) / n
        centres_h.append(hs)
        radii.append(np.full(n, np.hypot(r_, 0.5 * (b - a) / n)))
    hs = np.concatenate(centres_h)
    rr = np.concatenate(radii)
    m = hs.size
    n_pts = points.shape[0]
    parts = []
    # chunks of poses bound the memory when many points are near the holder
    for c0 in range(0, tips.shape[0], chunk):
        ct, ca = tips[c0 : c0 + chunk], axes[c0 : c0 + chunk]
        centres = (ct[:, None, :] + hs[None, :, None] * ca[:, None, :]).reshape(-1, 3)
        found = tree.query_ball_point(centres, np.tile(rr, ct.shape[0]), return_sorted=False)
        lens = np.fromiter((len(f) for f in found), dtype=np.int64, count=len(found))
        if lens.sum() == 0:
            continue
        pt = np.concatenate([np.asarray(f, dtype=np.int64) for f in found if f])
        pose = np.repeat(np.arange(len(found)) // m, lens)
        key = np.unique(pose * n_pts + pt)
        pose, pt = key // n_pts, key % n_pts
        rho, z = _pose_coords(ct, ca, pose, points[pt])
        depth, seg = _holder_depth(rho, z, rad, z0, z1)
        if shank_from is not None:
            ds = _shank_depth(rho, z, cutter, shank_from, clearance)
            use = ds > depth
            depth = np.where(use, ds, depth)
            seg = np.where(use, SHANK, seg)
        ok = depth >= 0.0
        if ok.any():
            g = _deepest(
                pose[ok] + c0, seg[ok], depth[ok], pt[ok], np.ones(int(ok.sum()), np.int64)
            )
            parts.append(g[:5])
    if not parts:
        return empty
    return tuple(np.concatenate(x) for x in zip(*parts, strict=True))


def _report(pose, seg, pt, depth, count):
    """Records, one per (pose, segment), sorted by pose then segment."""
    return [
        {
            "pose": int(p),
            "point": int(j),
            "depth": float(d),
            "segment": int(k),
            "count": int(c),
        }
        for p, k, j, d, c in zip(pose, seg, pt, depth, count, strict=True)
    ]


def holder_collisions(
    cutter: Cutter,
    tips,
    axes,
    points,
    *,
    clearance: float = 0.0,
    shank_from: float | None = None,
    tree: cKDTree | PointTree | None = None,
    kernel: str = "compiled",
) -> list[dict]:
    """Poses where a holder cylinder (or the tool body) contains a surface point.

    Parameters
    ----------
    cutter : Cutter
    tips : (p, 3) float, mm, part frame
    axes : (p, 3) float, unit, part frame
    points : (n, 3) float, mm
        Part surface samples and obstacle samples (:func:`mesh_surface_points`).
    clearance : float, mm
        Grow every cylinder by this much (radially and axially).
    shank_from : float, optional, mm
        Also check the tool body (the cutter solid) from this height above
        the tip up to L, e.g. the non-cutting shank above the flutes; 0
        checks the whole cutter, for obstacles that must not even be cut.
    tree : PointTree or cKDTree, optional
        A tree over ``points`` to reuse between calls (:func:`point_tree` for
        the compiled kernel, a cKDTree for the numpy one; the other kind is
        rebuilt).
    kernel : 'compiled' | 'numpy'
        The numba tree walk (default) or the per-point numpy reference; the
        same records.

    Returns
    -------
    list of dict, sorted by pose then segment
        One per (pose, segment) that contains points: ``pose`` index,
        ``point`` index of the deepest point, its ``depth`` (mm, ≥ 0; see the
        module notes), ``segment`` (holder index from the bottom, or
        ``SHANK`` = -1 for the tool body) and ``count`` of points inside.
    """
    tips = np.asarray(tips, dtype=float).reshape(-1, 3)
    axes = np.asarray(axes, dtype=float).reshape(-1, 3)
    points = np.asarray(points, dtype=float).reshape(-1, 3)
    hits = _hits(cutter, tips, axes, points, tree, float(clearance), shank_from, kernel)
    return _report(*hits)


def segment_collisions(
    cutter: Cutter,
    tips,
    axes,
    points,
    *,
    tol: float,
    clearance: float = 0.0,
    shank_from: float | None = None,
    tree: cKDTree | PointTree | None = None,
    kernel: str = "compiled",
    samples=None,
) -> list[dict]:
    """Collisions along the straight moves between consecutive poses.

    Each move (tip lerp, axis slerp — for joint-linear moves pass poses
    already densified through the kinematics) is sampled so that between
    samples no point of the holder moves more than ``2 tol``: a move that
    shifts the tip by Δp and turns the axis by Δφ moves a point at distance
    ℓ from the tip by at most ``|Δp| + Δφ ℓ``, with ℓ the farthest holder
    point (``hypot(top, max radius)`` grown by the clearance), so it gets
    ``ceil((|Δp| + Δφ ℓ) / (2 tol))`` sub-steps. Each sample is checked with
    the holder grown by ``clearance + tol``: a point that touches the
    clearance-grown holder at any instant is then inside the tested holder at
    the nearest sample, so no contact slips between samples; a report may be
    a false alarm by at most ``tol``.

    Parameters
    ----------
    cutter, tips, axes, points, clearance, shank_from, tree, kernel
        As in :func:`holder_collisions`.
    tol : float, mm
        Sampling tolerance (> 0).
    samples : optional, `segment_samples` of these tips, axes, tol and clearance
        (computed here when None)

    Returns
    -------
    list of dict, sorted by move then segment
        One per (move, segment) with points inside at some sample: ``move``
        (index i of the move from pose i to i + 1), ``s`` (fraction along it
        of the sample with the deepest point), ``point``, ``depth`` (mm, at
        that sample, into the clearance-grown holder; values in ``(-tol, 0]``
        mean "within tol of touching"), ``segment``, ``count`` (points over
        all samples of the move).
    """
    if not tol > 0.0:
        raise ArgumentError(f"tol must be > 0, got {tol}")
    points = np.asarray(points, dtype=float).reshape(-1, 3)
    if samples is None:
        samples = segment_samples(cutter, tips, axes, tol=tol, clearance=clearance)
    if samples is None:
        return []
    st, sa, mv, frac = samples
    c = float(clearance)
    pose, seg, pt, depth, count = _hits(cutter, st, sa, points, tree, c + tol, shank_from, kernel)
    if pose.size == 0:
        return []
    mv_, seg_, pt_, depth_, count_, rows = _deepest(mv[pose], seg, depth - tol, pt, count)
    return [
        {
            "move": int(i),
            "s": float(frac[pose[r]]),
            "point": int(j),
            "depth": float(d),
            "segment": int(k),
            "count": int(n),
        }
        for i, k, j, d, n, r in zip(mv_, seg_, pt_, depth_, count_, rows, strict=True)
    ]


def segment_samples(cutter: Cutter, tips, axes, *, tol: float, clearance: float = 0.0):
    """The samples `segment_collisions` checks along the moves between the poses.

    They depend on the tool, the poses, ``tol`` and ``clearance`` only, not on the
    points: a caller checking several objects along the same poses computes them
    once and passes them as ``samples``.

    Returns
    -------
    (tips, axes, move, frac) or None (fewer than two poses): the sample poses
    (s, 3) each, and per sample the index of its move and its fraction along it.
    """
    tips = np.asarray(tips, dtype=float).reshape(-1, 3)
    axes = np.asarray(axes, dtype=float).reshape(-1, 3)
    if tips.shape[0] < 2:
        return None
    c = float(clearance)
    rad, _, z1 = _stack(cutter, c)
    top = z1[-1] if z1.size else cutter.length + c
    reach = np.hypot(max(top, cutter.length + c), max(rad.max(initial=0.0), cutter.radius + c))
    move = np.linalg.norm(np.diff(tips, axis=0), axis=1) + _axis_angles(axes) * reach
    counts = np.maximum(1, np.ceil(move / (2.0 * tol) - 1e-12)).astype(np.int64)
    st, sa = subdivide(tips, axes, counts)
    # sample -> (move, fraction); the last sample is the end of the last move
    mv = np.append(np.repeat(np.arange(counts.size), counts), counts.size - 1)
    start = np.cumsum(counts) - counts
    frac = np.append((np.arange(st.shape[0] - 1) - start[mv[:-1]]) / counts[mv[:-1]], 1.0)
    return st, sa, mv, frac


def mesh_surface_points(mesh, spacing: float) -> np.ndarray:
    """Samples of a triangle mesh's surface, every surface point within spacing/√3.

    Exact subdivision, no randomness: a triangle whose longest edge is e is
    cut into k² similar triangles, ``k = ceil(e / spacing)``, and their
    vertices (a barycentric grid) are the samples. Every point of a triangle
    with longest edge ≤ s lies within s/√3 of one of its vertices (the
    circumradius of an acute triangle; less for an obtuse one), so every
    surface point is within ``spacing / √3`` of a sample.

    How to choose the spacing: a holder cylinder that goes deeper than
    ``spacing/√3`` into an obstacle's surface contains a sample. So take
    ``spacing ≤ √3 · clearance``: every real touch of the bare holder then has
    a sample inside the clearance-grown holder. The holder radius does not
    enter the bound; a spacing much below it is still wise so that depths and
    counts are meaningful.

    Parameters
    ----------
    mesh : trimesh.Trimesh
    spacing : float, mm

    Returns
    -------
    (n, 3) float, mm
        Samples (mesh vertices included; points on shared edges repeat).
    """
    if not spacing > 0.0:
        raise ArgumentError(f"spacing must be > 0, got {spacing}")
    tri = np.asarray(mesh.triangles, dtype=float)
    if tri.size == 0:
        return np.zeros((0, 3))
    edges = np.stack(
        [
            np.linalg.norm(tri[:, 1] - tri[:, 0], axis=1),
            np.linalg.norm(tri[:, 2] - tri[:, 1], axis=1),
            np.linalg.norm(tri[:, 0] - tri[:, 2], axis=1),
        ],
        axis=1,
    ).max(axis=1)
    ks = np.maximum(1, np.ceil(edges / spacing - 1e-12)).astype(np.int64)
    out = []
    for k in np.unique(ks):
        i, j = np.meshgrid(np.arange(k + 1), np.arange(k + 1), indexing="ij")
        keep = (i + j) <= k
        b1 = i[keep] / k
        b2 = j[keep] / k
        b0 = 1.0 - b1 - b2
        t = tri[ks == k]
        pts = (
            b0[None, :, None] * t[:, None, 0]
            + b1[None, :, None] * t[:, None, 1]
            + b2[None, :, None] * t[:, None, 2]
        )
        out.append(pts.reshape(-1, 3))
    return np.vstack(out)


def part_name(cutter: Cutter, segment: int, job_cutter: Cutter) -> str:
    """Words for holder segment ``segment`` of `job_tool`'s cutter: the spindle is the last."""
    if len(cutter.holder) > len(job_cutter.holder) and segment == len(cutter.holder) - 1:
        return "spindle"
    return f"holder segment {segment}"
