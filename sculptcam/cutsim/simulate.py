"""Point-vector ("mow the grass") cut simulation of a five-axis program.

A blade is a line segment along the design-surface normal through a surface
point ``p``: parameter ``t`` (mm) runs along the normal ``n`` from ``-below``
(under the design surface) to ``+above`` (the stock allowance). Every tool pose
cuts each blade it meets in one interval ``[t_in, t_out]`` (the cutter solid is
convex, `docs/conventions.md`, "Point-vector simulation"); the blade's remaining
height is the lowest cut entry, ``min t_in`` over all poses. Positive = material
left above the design surface (scallop, uncut), negative = gouge.

The cutter solid (tool frame: axial height ``z`` from the tip along the unit
axis ``V``, radial distance ``ρ`` from the axis; `docs/conventions.md`, "The
cutter"), whose profile and line interval are `geometry.cutter`'s (numpy) and
`geometry._profile`'s (compiled, `_kernels`):

* lower part, ``0 ≤ z ≤ r_f``: the Minkowski sum of the disc of radius
  ``R' = R - r_f`` (perpendicular to ``V``, centred at ``tip + r_f V``) and a
  ball of radius ``r_f``, cut by the plane ``z = r_f``. That is the flat bottom
  disc of radius R' plus the torus/fillet corner.
* the cylinder ``ρ ≤ R`` for ``r_f ≤ z ≤ L``. The whole height ``0…L`` counts
  as cutting (the cutter has no separate flute length): a flank or shank that
  touches the design surface shows up here as a gouge, not as a collision.
  Holder cylinders (above ``L``) are checked by :mod:`sculptcam.verify.collide`.

Pose interpolation: :func:`simulate` only sees discrete poses. The caller
interpolates between program points the way the machine moves — joint-linear
in joint mode, through the machine kinematics module (``postproc``) — with at
least :func:`substeps` sub-steps per segment, and passes the dense list.
:func:`densify` (tip lerp + axis slerp) is the part-frame interpolation used
by the tests and by callers whose moves are linear in the part frame.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from sculptcam.errors import ArgumentError
from sculptcam.geometry.cutter import Cutter, outside_distance
from sculptcam.geometry.cutter import line_interval as line_cutter_interval

# (blade, pose) pairs screened at once in simulate(): bounds temporary memory
_PAIR_CHUNK = 1 << 20
# poses screened together against the same blade heights
_POSE_CHUNK = 4
# a pose that would lower a blade by less than this (mm) may be skipped
_HEIGHT_TOL = 1e-9
# the compiled simulation takes each chunk's poses coarse to fine (every 16th first)
_ORDER_LEVELS = 4


# --------------------------------------------------------------------------
# blades, spacing, sub-steps


@dataclass(frozen=True)
class BladeGrid:
    """Blades of the point-vector simulation.

    Attributes
    ----------
    points : (n, 3) float, mm, part frame
        Design-surface points.
    normals : (n, 3) float, unit
        Surface normals (out of the material, toward the tool).
    below : float, mm
        Blade length under the surface (deepest gouge that is measured).
    above : float, mm
        Stock allowance above the surface (height of an uncut blade).
    spacing : float, mm
        Sampling distance of the points (for reports and plots).
    uv : (n, 2) float or None
        Surface parameters of the points, when the caller has them.
    """

    points: np.ndarray
    normals: np.ndarray
    below: float
    above: float
    spacing: float
    uv: np.ndarray | None = None


def blade_grid(points, normals, below, above, *, spacing=None, uv=None) -> BladeGrid:
    """Blades at caller-sampled surface points.

    Parameters
    ----------
    points : (n, 3) float, mm
    normals : (n, 3) float; normalised here
    below, above : float, mm
        ``below ≥ 0``, ``above > 0``.
    spacing : float, optional
        The sampling distance; default: the median nearest-neighbour distance.
    uv : (n, 2) float, optional
    """
    points = np.ascontiguousarray(points, dtype=float)
    normals = np.asarray(normals, dtype=float)
    if points.ndim != 2 or points.shape[1] != 3 or normals.shape != points.shape:
        raise ArgumentError(
            f"points and normals must both be (n, 3), got {points.shape} and {normals.shape}"
        )
    nn = np.linalg.norm(normals, axis=1)
    if np.any(~(nn > 1e-12)):
        raise ArgumentError("normals must be non-zero and finite")
    normals = np.ascontiguousarray(normals / nn[:, None])
    if not below >= 0.0:
        raise ArgumentError(f"below must be >= 0, got {below}")
    if not above > 0.0:
        raise ArgumentError(f"above must be > 0, got {above}")
    if uv is not None:
        uv = np.asarray(uv, dtype=float)
        if uv.shape != (points.shape[0], 2):
            raise ArgumentError(f"uv must be ({points.shape[0]}, 2), got {uv.shape}")
    if spacing is None:
        if points.shape[0] > 1:
            d, _ = cKDTree(points).query(points, k=2)
            spacing = float(np.median(d[:, 1]))
        else:
            spacing = 0.0
    return BladeGrid(points, normals, float(below), float(above), float(spacing), uv)


def grid_spacing(cutter: Cutter, scallop_h: float) -> float:
    """Blade spacing that measures a scallop of height h to within h/10.

    Two cutter profiles of curvature radius ρ that meet at height h form a
    cusp whose flanks have slope ``m = √(2hρ - h²) / (ρ - h)`` (≈ √(2h/ρ)).
    With a square grid of spacing s the ridge line passes within s/2 of a
    blade, which then reads at most ``m s / 2`` low; ``s = h / (5 m)`` keeps
    that below h/10. The sharpest cusp-forming profile is the smallest
    radius of the cutting edge: r_f for a fillet or ball end (every
    cross-section of the torus is an ellipse offset by r_f, never sharper),
    and R for a flat end (its cross-section across the feed is an ellipse of
    semi-axes R and R sin λ whose bottom has radius R / sin λ ≥ R).

    Parameters
    ----------
    cutter : Cutter
    scallop_h : float, mm
        The scallop height tolerance h of the job.

    Returns
    -------
    float, mm
    """
    h = float(scallop_h)
    if not h > 0.0:
        raise ArgumentError(f"scallop_h must be > 0, got {scallop_h}")
    m = _cusp_slope(cutter, h)
    if m is None:
        # the cusp is steeper than 45°; fall back to the height itself
        return h / 5.0
    return float(h / (5.0 * m))


def _cusp_slope(cutter: Cutter, h: float) -> float | None:
    """Flank slope of the sharpest cusp of height h (see `grid_spacing`); None: steeper than 45°."""
    rho = cutter.corner_radius if cutter.corner_radius > 0.0 else cutter.radius
    if h >= rho:
        return None
    return float(np.sqrt(2.0 * h * rho - h * h) / (rho - h))


def substep_length(cutter: Cutter, kappa_surface_max, eps, scallop_h=None) -> float:
    """Largest motion Δs of any tool point between poses for a false ridge ≤ eps (mm).

    ``√(8 ε / (1/r_f + κ_max))``, or ``2 ε`` for a flat end; see `substeps`.
    With ``scallop_h`` the bound also holds on the flanks of cusps: the ridge
    is measured along the blade (the design-surface normal), and where the
    tool surface is tilted by φ across the feed its section along the feed has
    curvature up to ``1 / (r_f cos φ)`` (Meusnier's theorem). Where the
    remaining height is at most h, the tilt is at most that of the sharpest
    cusp of `grid_spacing`, ``cos φ = (r_f - h) / r_f``, so the tool section
    radius is ``ρ_T = r_f - h`` (``r_f / √2`` for ``h ≥ (1 - 1/√2) r_f``,
    i.e. flanks up to 45°: steeper ones, higher than such an h, read higher
    still, never lower). The step is then the exact chord rule of a circle of
    curvature ``κ = 1/ρ_T + κ_max``: ``Δs = 2 √(ε (2/κ - ε))`` (exact for
    the tool over a plane; the second-order rule above is 1 % short there).
    """
    if not eps > 0.0:
        raise ArgumentError(f"eps must be > 0, got {eps}")
    ks = abs(float(kappa_surface_max))
    r = cutter.corner_radius
    if r <= 0.0:
        return 2.0 * float(eps)
    if scallop_h is None:
        return float(np.sqrt(8.0 * eps / (1.0 / r + ks)))
    rho_t = max(r - float(scallop_h), r / np.sqrt(2.0))
    rho = 1.0 / (1.0 / rho_t + ks)
    if eps >= rho:
        return float(rho)  # a ridge that tall: no useful chord bound; one radius
    return float(2.0 * np.sqrt(eps * (2.0 * rho - eps)))


def _axis_angles(axes):
    """Angles (rad) between consecutive unit axes, stable for small angles."""
    a0 = axes[:-1]
    a1 = axes[1:]
    return 2.0 * np.arctan2(np.linalg.norm(a1 - a0, axis=1), np.linalg.norm(a1 + a0, axis=1))


def substeps(cutter: Cutter, tips, axes, kappa_surface_max, eps, scallop_h=None):
    """Sub-steps per program segment so discrete poses stay within eps.

    Between tool instances Δs apart the false ridge is
    ``(Δs²/8)(κ_T - κ_S)`` (`docs/conventions.md`). The tool curvature along any
    direction is at most ``1/r_f`` (meridian of the torus; ``1/R`` for a
    ball end) and the surface is taken as convex with ``κ_S = -κ_max``, the
    worst case, so ``Δs ≤ √(8 ε / (1/r_f + κ_max))``. A flat end
    (``r_f = 0``) cuts with a sharp rim: the ridge between two notches with
    flank slopes tan λ and cot λ is ``Δs sin λ cos λ ≤ Δs / 2``, so
    ``Δs ≤ 2 ε``.

    Δs bounds the displacement of every point of the cutting part between
    sub-steps: ``|Δtip| + Δφ √(L² + R²)`` for a segment that moves the tip by
    Δtip and turns the axis by Δφ (a rotation about the tip moves a point of
    the solid by at most its distance from the tip times the angle).

    Parameters
    ----------
    cutter : Cutter
    tips : (p, 3) float, mm
    axes : (p, 3) float, unit
    kappa_surface_max : float, 1/mm
        Largest |κ| of the surface under the segments (≥ 0).
    eps : float, mm
        Allowed discretisation error (h/10 for a scallop tolerance h).
    scallop_h : float, optional, mm
        The scallop tolerance h: the bound then also holds on the flanks of
        cusps up to height h (`substep_length`); without it, where the tool
        surface faces the blade (cusp centres, flat floors).

    Returns
    -------
    (p - 1,) int, ≥ 1
        Number of sub-steps per segment (``k`` sub-steps = ``k - 1`` poses
        inserted).
    """
    tips = np.asarray(tips, dtype=float)
    axes = np.asarray(axes, dtype=float)
    ds = substep_length(cutter, kappa_surface_max, eps, scallop_h)
    reach = np.hypot(cutter.length, cutter.radius)
    move = np.linalg.norm(np.diff(tips, axis=0), axis=1) + _axis_angles(axes) * reach
    return np.maximum(1, np.ceil(move / ds - 1e-12)).astype(np.int64)


def subdivide(tips, axes, counts):
    """Split segment i into ``counts[i]`` equal parts: tip lerp, axis slerp.

    Parameters
    ----------
    tips : (p, 3) float, mm
    axes : (p, 3) float, unit
    counts : (p - 1,) int ≥ 1

    Returns
    -------
    tips, axes : (1 + Σ counts, 3) float
        The original poses are kept exactly (the last one too).
    """
    tips = np.asarray(tips, dtype=float)
    axes = np.asarray(axes, dtype=float)
    counts = np.asarray(counts, dtype=np.int64)
    if tips.shape[0] < 2:
        return tips.copy(), axes.copy()
    seg = np.repeat(np.arange(counts.size), counts)
    start = np.cumsum(counts) - counts
    f = (np.arange(seg.size) - start[seg]) / counts[seg]
    p0, p1 = tips[seg], tips[seg + 1]
    new_tips = p0 + f[:, None] * (p1 - p0)
    a0, a1 = axes[seg], axes[seg + 1]
    ang = _axis_angles(axes)[seg]
    with np.errstate(divide="ignore", invalid="ignore"):
        sa = np.sin(ang)
        w0 = np.where(sa > 1e-12, np.sin((1.0 - f) * ang) / sa, 1.0 - f)
        w1 = np.where(sa > 1e-12, np.sin(f * ang) / sa, f)
    v = w0[:, None] * a0 + w1[:, None] * a1
    v /= np.linalg.norm(v, axis=1)[:, None]
    return np.vstack([new_tips, tips[-1:]]), np.vstack([v, axes[-1:]])


def densify(tips, axes, max_step_mm, max_angle_deg):
    """Insert poses so no step moves the tip more than ``max_step_mm`` or
    turns the axis more than ``max_angle_deg`` (tip lerp, axis slerp).

    This is interpolation in the part frame. A machine in joint mode moves
    joint-linearly; that interpolation is the caller's, through the
    kinematics module.

    Returns
    -------
    tips, axes : (q, 3) float
    """
    tips = np.asarray(tips, dtype=float)
    axes = np.asarray(axes, dtype=float)
    if tips.shape[0] < 2:
        return tips.copy(), axes.copy()
    step = np.linalg.norm(np.diff(tips, axis=0), axis=1) / max_step_mm
    turn = np.degrees(_axis_angles(axes)) / max_angle_deg
    counts = np.maximum(1, np.ceil(np.maximum(step, turn) - 1e-12)).astype(np.int64)
    return subdivide(tips, axes, counts)


# --------------------------------------------------------------------------
# simulation


def _batches(cutter, tips, axes, span, max_poses):
    """Split consecutive poses into batches whose motion stays within ``span``."""
    p = tips.shape[0]
    if p == 0:
        return []
    reach = np.hypot(cutter.length, cutter.radius)
    move = np.zeros(p)
    if p > 1:
        move[1:] = np.linalg.norm(np.diff(tips, axis=0), axis=1) + _axis_angles(axes) * reach
    cum = np.cumsum(move)
    bounds = [0]
    start = 0
    while start < p:
        end = int(np.searchsorted(cum, cum[start] + span, side="right"))
        end = min(max(end, start + 1), start + max_poses, p)
        bounds.append(end)
        start = end
    return list(zip(bounds[:-1], bounds[1:], strict=True))


def _candidates(tree, mask, cutter, tips, axes, reach):
    """Blade indices whose points can lie within ``reach`` of any batch pose's axis.

    ``mask`` is an all-False scratch array of one flag per blade, left all-False.
    """
    length = cutter.length
    m = max(1, int(np.ceil(length / max(reach, 1e-9))))
    hs = np.linspace(0.0, length, m + 1)
    # points along every axis at heights hs: (B, m+1, 3)
    pts = tips[:, None, :] + hs[None, :, None] * axes[:, None, :]
    centres = pts.mean(axis=0)
    spread = np.linalg.norm(pts - centres[None], axis=2).max(axis=0)
    half = 0.5 * length / m
    radii = np.hypot(reach, half) + spread
    hits = tree.query_ball_point(centres, radii, return_sorted=False)
    # the balls overlap: de-duplicate through a scratch mask (cheaper than a sort)
    for h in hits:
        mask[h] = True
    idx = np.flatnonzero(mask)
    mask[idx] = False
    return idx


def reachable(cutter: Cutter, tree, tips, axes, margin: float) -> np.ndarray:
    """Sorted indices of the points of ``tree`` (a cKDTree of blade points) within
    ``R + margin`` of the axis (tip to tip + L·axis) of any of the poses, by
    batches of poses whose motion stays within R (`_candidates`). With ``margin
    = max(below, above)`` a superset of the blades `simulate` can cut (each
    such blade has a point within that margin of the solid, which lies within R
    of the axis): the numpy kernel's own culling, a superset of the compiled
    kernel's."""
    tips = np.ascontiguousarray(tips, dtype=float).reshape(-1, 3)
    axes = np.ascontiguousarray(axes, dtype=float).reshape(-1, 3)
    mask = np.zeros(tree.n, dtype=bool)
    reach = cutter.radius + margin
    found = [
        _candidates(tree, mask, cutter, tips[b0:b1], axes[b0:b1], reach)
        for b0, b1 in _batches(cutter, tips, axes, cutter.radius, 1024)
    ]
    if len(found) == 1:
        return found[0]  # sorted, unique (`_candidates`)
    for idx in found:
        mask[idx] = True
    return np.flatnonzero(mask)


def _thin_matmul(a, b, rows=64):
    """``a @ b`` for tall ``a`` (k, 4) and thin ``b`` (4, B), as stacked small products.

    One large product with a tiny inner dimension makes a threaded BLAS spin
    up all its threads; on a loaded machine that is 70× slower than the same
    work as a stack of (64, 4) products, which stay single-threaded.
    """
    k = a.shape[0]
    pad = (-k) % rows
    if pad:
        a = np.vstack([a, np.zeros((pad, a.shape[1]), dtype=a.dtype)])
    out = np.matmul(a.reshape(-1, rows, a.shape[1]), b)
    return out.reshape(-1, b.shape[1])[:k]


def _cut_batch(cutter, blades, height, cand, pts_c, nrm_c, bt, ba):
    """Cut the candidate blades ``cand`` (points, normals ``pts_c, nrm_c``) with poses ``bt, ba``.

    Screen first (coarse in float32, then exact in float64): a pose can lower a blade below its
    current height h only if the cutter meets the remaining segment
    ``[-below, h - _HEIGHT_TOL]``, and it can only meet that segment if the
    distance from the segment's midpoint to the solid (closed form of
    `outside_distance`) is at most its half-length. Pairs that fail cannot
    lower the height by more than _HEIGHT_TOL; the rest get the exact
    line/cutter interval.
    """
    below, above = blades.below, blades.above
    top = height[cand] - _HEIGHT_TOL
    live = top > -below
    if not live.all():
        cand, top, pts_c, nrm_c = cand[live], top[live], pts_c[live], nrm_c[live]
    if cand.size == 0:
        return
    half = 0.5 * (top + below)
    mid = pts_c + (0.5 * (top - below))[:, None] * nrm_c
    origin = bt.mean(axis=0)
    mid_o = mid - origin
    tip_o = bt - origin
    # Coarse screen of every (blade, pose) pair in float32: z = (m - tip)·V
    # and X = |m - tip|² - |m|² from two matrix products, then the closed-form
    # distance of `outside_distance` against the half-length plus a margin.
    # With M = max|m| + max|tip| (relative to the batch) and u = 2⁻²⁴, ρ² is
    # off by at most ~16 u M², so ρ by at most 4 √u M (|√(x+ε) - √x| ≤ √ε)
    # and z by ~8 u M; the distance is 1-Lipschitz in (ρ, z), so the margin
    # 1e-3 + 4 √u M + 8 u M keeps the coarse screen conservative.
    f32 = np.float32
    mm = np.einsum("ij,ij->i", mid_o, mid_o)
    tt = np.einsum("ij,ij->i", tip_o, tip_o)
    big_m = np.sqrt(mm.max()) + np.sqrt(tt.max())
    u = 2.0**-24
    margin = 1e-3 + 4.0 * np.sqrt(u) * big_m + 8.0 * u * big_m
    k = mid_o.shape[0]
    m1 = np.empty((k, 4), dtype=f32)
    m1[:, :3] = mid_o
    m1[:, 3] = 1.0
    zv = np.empty((4, bt.shape[0]), dtype=f32)
    zv[:3] = ba.T
    zv[3] = -np.einsum("ij,ij->i", tip_o, ba)
    xv = np.empty((4, bt.shape[0]), dtype=f32)
    xv[:3] = -2.0 * tip_o.T
    xv[3] = tt
    r, rp, big_r, length = (
        f32(cutter.corner_radius),
        f32(cutter.torus_radius),
        f32(cutter.radius),
        f32(cutter.length),
    )
    z = _thin_matmul(m1, zv)
    rho = _thin_matmul(m1, xv)
    rho += mm.astype(f32)[:, None]
    rho -= z * z
    np.maximum(rho, 0.0, out=rho)
    np.sqrt(rho, out=rho)
    low = z < r
    # lower part: (max(ρ - R', 0), z - r) against half + r; above: (max(ρ - R, 0), max(z - L, 0))
    rho -= np.where(low, rp, big_r)
    np.maximum(rho, 0.0, out=rho)
    dz = np.where(low, z - r, np.maximum(z - length, 0.0))
    rho *= rho
    dz *= dz
    rho += dz
    lim = (half + margin).astype(f32)[:, None] + np.where(low, r, f32(0.0))
    lim *= lim
    jj, ii = np.nonzero(rho <= lim)
    if jj.size == 0:
        return
    # fine screen of the surviving pairs in float64 (rounding ~1e-14 mm)
    w = mid_o[jj] - tip_o[ii]
    zz = np.einsum("ij,ij->i", w, ba[ii])
    w -= zz[:, None] * ba[ii]
    dist = outside_distance(cutter, np.sqrt(np.einsum("ij,ij->i", w, w)), zz)
    keep = dist <= half[jj] + 1e-10
    jj, ii = jj[keep], ii[keep]
    if jj.size == 0:
        return
    blade = cand[jj]
    t_in, t_out = line_cutter_interval(cutter, bt[ii], ba[ii], pts_c[jj], nrm_c[jj])
    cut = (t_in <= above) & (t_out >= -below)
    if cut.any():
        np.minimum.at(height, blade[cut], np.maximum(t_in[cut], -below))


def simulate(
    cutter: Cutter,
    blades: BladeGrid,
    tips,
    axes,
    *,
    progress: Callable[[int, int], None] | None = None,
    batch_span: float | None = None,
    kernel: str = "compiled",
    workers: int | None = None,
) -> np.ndarray:
    """Remaining height per blade after every pose of the program.

    Parameters
    ----------
    cutter : Cutter
    blades : BladeGrid
    tips : (p, 3) float, mm, part frame
        Dense pose list: CL points (tips), already interpolated the way the
        machine moves (see :func:`substeps`, :func:`densify`).
    axes : (p, 3) float, unit, part frame
    progress : callable(done, total), optional
        Called after each batch of poses.
    batch_span : float, optional
        Motion (mm) covered by one batch of poses; default R (numpy kernel).
    kernel : 'compiled' | 'numpy'
        'compiled' (default): the numba loops of `sculptcam.cutsim._kernels`,
        one pose at a time over a tree of the blade points; 'numpy': the
        vectorised reference described below. Both give the unculled
        minimum to 1e-9 mm.
    workers : int or None, processes the compiled kernel may use (None: every
        core); the heights do not depend on it (`_simulate_split`)

    Returns
    -------
    (n,) float, mm
        The lowest cut entry along each blade, clipped to ``[-below,
        above]``: > 0 material left above the design surface, < 0 gouge.
        Blades never touched report ``+above``.

    Notes
    -----
    A pose cuts a blade where its interval ``[t_in, t_out]`` overlaps the
    blade ``[-below, above]``; the blade is then cut down to
    ``max(t_in, -below)`` (mowing: whatever lies above the entry is removed,
    also when the tool passes below the surface point).

    Culling, all conservative: a cKDTree over the surface points gives, per
    batch of consecutive poses (motion ≤ ``batch_span``), the blades within
    ``R + max(below, above)`` of the axes (0…L). Poses then go in chunks of
    four; a (blade, pose) pair is intersected exactly only if the cutter can
    reach the blade's *remaining* segment ``[-below, h - 1e-9]`` (h its height
    so far): the distance from the segment midpoint to the solid (closed form
    in the tool frame) must not exceed half its length — screened in float32
    with a margin that covers its rounding, then in float64. A pose skipped this way could
    have lowered the height by at most 1e-9 mm, so the result equals the
    unculled minimum to 1e-9 mm.
    """
    tips = np.ascontiguousarray(tips, dtype=float).reshape(-1, 3)
    axes = np.ascontiguousarray(axes, dtype=float).reshape(-1, 3)
    if axes.shape != tips.shape:
        raise ArgumentError(
            f"tips and axes must have the same shape, got {tips.shape}, {axes.shape}"
        )
    if kernel == "compiled":
        return _simulate_split(cutter, blades, tips, axes, progress, workers)
    if kernel != "numpy":
        raise ArgumentError(f"kernel must be 'compiled' or 'numpy', got {kernel!r}")
    pts = blades.points
    below, above = blades.below, blades.above
    height = np.full(pts.shape[0], above)
    p = tips.shape[0]
    if p == 0 or pts.shape[0] == 0:
        return height
    reach = cutter.radius + max(below, above)
    span = float(batch_span) if batch_span is not None else cutter.radius
    tree = cKDTree(pts)
    mask = np.zeros(pts.shape[0], dtype=bool)
    max_poses = 1024
    done = 0
    for b0, b1 in _batches(cutter, tips, axes, span, max_poses):
        bt, ba = tips[b0:b1], axes[b0:b1]
        cand = _candidates(tree, mask, cutter, bt, ba, reach)
        # small chunks of poses: each chunk screens against the heights its
        # predecessors left, so poses that cannot cut deeper are skipped
        step = max(1, min(_POSE_CHUNK, _PAIR_CHUNK // max(cand.size, 1)))
        pts_c, nrm_c = pts[cand], blades.normals[cand]
        for c0 in range(0, b1 - b0 if cand.size else 0, step):
            c1 = c0 + step
            _cut_batch(cutter, blades, height, cand, pts_c, nrm_c, bt[c0:c1], ba[c0:c1])
        done += b1 - b0
        if progress is not None:
            progress(done, p)
    return height


def _coarse_to_fine(n, levels):
    """Indices 0…n-1, every 2^levels-th first, then the midpoints between them, and so on.

    The cut heights are a minimum over poses, so any order gives the same
    result; this one lets the sparse poses cut each blade close to its final
    height first, so the dense ones in between fail the screen instead of
    each lowering it a little (measured: 2.5-3× fewer exact tests on the
    chair seat).
    """
    idx = np.arange(n)
    parts = [idx[:: 1 << levels]]
    for level in range(levels, 0, -1):
        step = 1 << level
        parts.append(idx[step // 2 :: step])
    return np.concatenate(parts)


#: fewest blades and poses worth splitting the compiled simulation over both cores
SPLIT_BLADES = 20_000
SPLIT_POSES = 20_000


def _simulate_split(cutter, blades, tips, axes, progress=None, workers=None):
    """`_simulate_compiled`'s heights, the poses split in two interleaved halves
    (every other pose: the same work each) when the job is large and no progress
    is asked for, the halves cut by forked workers (`sculptcam.parallel.pmap`)
    where ``workers`` allows: the heights are a minimum over poses, so the
    minimum of the two halves' is the whole program's (to the 1e-9 mm of the
    screen; tests/test_simulate.py compares the two). The split does not depend
    on the worker count, so neither do the heights. Splitting the blades instead
    is slower: the kd-tree walk per pose is most of the cost."""
    from sculptcam.parallel import pmap

    p = len(tips)
    n = blades.points.shape[0]
    if progress is not None or n < SPLIT_BLADES or p < SPLIT_POSES:
        return _simulate_compiled(cutter, blades, tips, axes, progress)[0]
    parts = pmap(
        lambda k: _simulate_compiled(cutter, blades, tips[k::2], axes[k::2])[0],
        [0, 1],
        workers=workers,
        min_items=2,
    )
    return np.minimum(parts[0], parts[1])


def _simulate_compiled(cutter, blades, tips, axes, progress=None, chunk=4096):
    """`simulate` with the compiled kernel; also returns the number of exact tests made.

    The same screen and exact interval as the numpy path, but one pose at a
    time against the heights all earlier poses left, over a kd-tree of the
    blade points: a node is skipped when the distance from its centre to the
    cutter solid exceeds its radius plus ``max(below, above)`` (no blade
    segment of the node can then meet the solid), a leaf when the solid
    misses a ball around its blades' *remaining* segments (`_kernels.cut`).
    Each chunk of poses is taken coarse to fine (`_coarse_to_fine`).
    """
    from sculptcam.cutsim import _kernels as kn

    pts = blades.points
    height = np.full(pts.shape[0], blades.above)
    p = tips.shape[0]
    if p == 0 or pts.shape[0] == 0:
        return height, 0
    tree = kn.kd_tree(pts)
    state = blade_state(tree, blades)
    cut = cutter.record()
    n_exact = 0
    for c0 in range(0, p, chunk):
        c1 = min(c0 + chunk, p)
        order = c0 + _coarse_to_fine(c1 - c0, _ORDER_LEVELS)
        n_exact += kn.cut(tips[order], axes[order], tree, state, cut)
        if progress is not None:
            progress(c1, p)
    height[tree.perm] = state.height
    return height, int(n_exact)


def blade_state(tree, blades: BladeGrid):
    """The compiled kernel's `_kernels.Blades` for ``blades`` over their `_kernels.KdTree`:
    uncut (heights ``above``), in the tree's order."""
    from sculptcam.cutsim import _kernels as kn

    normals = np.ascontiguousarray(blades.normals[tree.perm])
    nbar, sigma = kn.leaf_normals(normals, tree.lo, tree.hi, tree.first_leaf)
    return kn.Blades(
        normals,
        np.full(normals.shape[0], float(blades.above)),
        nbar,
        sigma,
        np.full(nbar.shape[0], blades.above - _HEIGHT_TOL),
        float(blades.below),
        float(blades.above),
        _HEIGHT_TOL,
    )
