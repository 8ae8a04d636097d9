"""CL data → machine motion: solutions, linearisation, links, limits, time.

`plan_motion` turns passes of CL points into a `Motion`: a list of steps
(cutting runs as arrays, link moves, kinematics switches) with every target in
machine joints and in the part frame, checked against the limits. The dialect
(`dialects.py`) only formats it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from sculptcam.errors import InputError, UnsafeError
from sculptcam.geometry.scene import sample_margin
from sculptcam.machine.kinematics import (
    LIMIT_EPS,
    bridge_branches,
    forward,
    joints_from_angles,
    limit_violation,
    plan_pass,
    within_limits,
)
from sculptcam.machine.setup import ClearancePoints, auto_part_origin
from sculptcam.machine.spec import AXIS_TOL_DEG, Machine
from sculptcam.postproc.cldata import ClPath
from sculptcam.postproc.linearize import linearize

#: interior poses checked at least in each TCP block
TCP_CHECKS = 3
#: mm: most a joint may exceed its limit between the poses checked in a TCP block
TCP_EPS = 1e-6
#: poses checked at once (memory bound)
TCP_CHUNK = 200_000


@dataclass(frozen=True)
class PostOptions:
    """What the post needs from the job (`pipeline.post.post_options`).

    tcp : bool, tool-centre-point output (else identity kinematics, joints)
    feed : mm/min, tip feed of cutting moves
    spindle : rpm; tool : tool number; clearance : mm; coolant : flood|mist|off
    linearize_tol : mm, tip deviation allowed under joint interpolation
    part_origin : None ('auto') or (x, y, z) mm, W in the table frame
    profile_tol : mm, the job's profile tolerance τ: linearisation plus the
        controller's blending (G64 P, `blend_tolerance`) stay within it
    job_file : the job file, named by errors in these settings
    """

    tcp: bool = False
    feed: float = 2000.0
    spindle: float = 12000.0
    tool: int = 1
    clearance: float = 20.0
    coolant: str = "flood"
    linearize_tol: float = 0.01
    part_origin: tuple[float, float, float] | None = None
    profile_tol: float = 0.1
    job_file: str | None = None



@dataclass(frozen=True)
class Move:
    """One link move. kind: 'rapid' | 'feed'; targets in joints and in the part frame."""

    kind: str
    joints: np.ndarray
    tip: np.ndarray
    axis: np.ndarray
    time: float
    tcp: bool


@dataclass(frozen=True)
class Cut:
    """A cutting run on one branch: moves to rows 1… (row 0 is where the approach ended).

    joints (k, 5), tips (k, 3), axes (k, 3), times (k,) minutes (times[0] = 0),
    source (k,) CL index + fraction, pass_index, segment (within the pass).
    """

    joints: np.ndarray
    tips: np.ndarray
    axes: np.ndarray
    times: np.ndarray
    source: np.ndarray
    pass_index: int
    segment: int
    tcp: bool


@dataclass(frozen=True)
class Switch:
    """Kinematics switch: tcp True (M428) or False (M429)."""

    tcp: bool


@dataclass(frozen=True)
class Note:
    """A comment line in the program."""

    text: str


@dataclass(frozen=True)
class Stop:
    """Spindle and coolant off (before the rotaries go home)."""


@dataclass(frozen=True)
class Motion:
    """Everything the dialects format. Angles in radians, program values."""

    steps: list
    part_origin: np.ndarray
    part_bbox: np.ndarray
    options: PostOptions
    clearance_bbox: np.ndarray | None = None
    summary: dict = field(default_factory=dict)


def check_tolerances(machine: Machine, options: PostOptions) -> None:
    """linearize_tol against the output resolution and the profile tolerance.

    Raises
    ------
    InputError
        Naming ``post.linearize_tol``: not above half the output resolution
        (rounding alone moves a coordinate that far), or not below
        ``tolerances.profile`` (no room left for the blending tolerance).
    """
    half = 0.5 * 10.0 ** (-machine.linear_decimals)
    tol = options.linearize_tol
    if not tol > half:
        raise InputError(
            f"must be > half the output resolution ({half:g} mm for "
            f"{machine.linear_decimals} decimals of machine {machine.name}), got {tol:g} "
            "(tolerances.profile / 10 when not set)",
            options.job_file,
            "post.linearize_tol",
        )
    if not blend_tolerance(machine, options) > 0.0:
        raise InputError(
            f"must leave at least one output step ({2 * half:g} mm) of tolerances.profile "
            f"({options.profile_tol:g} mm) for the controller's blending (G64 P), got {tol:g}",
            options.job_file,
            "post.linearize_tol",
        )


def blend_tolerance(machine: Machine, options: PostOptions) -> float:
    """G64 P, mm: the path blending tolerance.

    The blending's deviation adds to the linearisation's, so the two share the
    profile tolerance τ: P = min(linearize_tol, τ − linearize_tol), rounded down
    to the output resolution (0 when nothing is left; P0 would mean no limit).
    """
    step = 10.0 ** (-machine.linear_decimals)
    p = min(options.linearize_tol, options.profile_tol - options.linearize_tol)
    return max(0.0, math.floor(p / step + 1e-9) * step)


def block_time(machine: Machine, q0, q1, length, feed: float | None, rapid: bool = False):
    """Minutes per block: max(programmed time, each axis's travel / its max velocity).

    q0, q1 : (..., 5) program joints; length : (...,) mm tip travel in the part
    frame; feed : mm/min or None (rapid: no programmed time).
    """
    travel = np.abs(np.asarray(q1) - np.asarray(q0))
    vmax = machine.rapid_velocity if rapid else machine.feed_velocity
    t_axes = (travel / vmax).max(axis=-1)
    if feed is None:
        return t_axes
    return np.maximum(np.asarray(length) / feed, t_axes)


def _corners(box) -> np.ndarray:
    box = np.asarray(box, dtype=float)
    idx = np.array([[i, j, k] for i in (0, 1) for j in (0, 1) for k in (0, 1)])
    return np.stack([box[idx[:, 0], 0], box[idx[:, 1], 1], box[idx[:, 2], 2]], -1)


def _zk(machine: Machine, joints) -> np.ndarray:
    """Formula (upward) Z of program joints."""
    return np.asarray(joints)[..., 2] * machine.directions[2]


#: rad, largest rotary step between the poses `_rotation_sweep` samples (≤ 1°)
LINK_STEP = math.radians(0.5)
#: point-poses transformed at once in the link sweeps (memory bound)
LINK_CHUNK = 2_000_000


def _box_sweep(machine, corners, origin, q_from, q_to) -> float:
    """Formula Z of the highest clearance-box corner swept through the reorientation."""
    span = max(abs(q_to[3] - q_from[3]), abs(q_to[4] - q_from[4]))
    steps = int(math.ceil(math.degrees(span))) + 1
    s = np.linspace(0.0, 1.0, steps + 1)[:, None]
    a = q_from[3] + s * (q_to[3] - q_from[3])
    c = q_from[4] + s * (q_to[4] - q_from[4])
    j = joints_from_angles(machine, corners[None, :, :], a, c, origin)
    return float(_zk(machine, j).max())


def _segment_distance(xy, p0, p1) -> np.ndarray:
    """XY distance of points (..., 2) from the segment p0 → p1."""
    d = p1 - p0
    dd = float(d @ d)
    if dd <= 0.0:
        return np.linalg.norm(xy - p0, axis=-1)
    t = np.clip(((xy - p0) @ d) / dd, 0.0, 1.0)
    return np.linalg.norm(xy - (p0 + t[..., None] * d), axis=-1)


def _profile_height(profile, dist, pad) -> np.ndarray:
    """h(d): how far above the tip the lowest part of the tool wider than d − pad starts.

    ``profile`` is ((z0, radius), ...) from the tip up (`cldata.ClearancePoints`);
    inf where no part is that wide.
    """
    h = np.full(np.shape(dist), np.inf)
    for z0, radius in profile:
        h = np.where(radius > dist - pad, np.minimum(h, z0), h)
    return h


#: mm, slack on the cell bounds of the link sweeps (`cells.Cells`): far above the
#: rounding of the coordinates compared, far below anything a link height notices
CULL_EPS = 1e-6
#: poses whose points `_rotation_sweep` computes together (at least 2, see there)
SWEEP_GROUP = 8


def _rotation_poses(machine, q_from, da, dc, s):
    """Formula rotations and shifts of the table at poses ``s`` ∈ [0, 1] of a turn.

    A table point at ``rel`` from the C centre is at machine ``rot @ rel + shift``
    (formula coordinates): Rx(a) Rz(c) rel + r + d − Rx(a) d, with A and C moving
    joint-linearly from ``q_from``'s by ``da``, ``dc`` (program radians).

    Returns
    -------
    rot : (poses, 3, 3) float; shift : (poses, 3) float, mm
    """
    sign = np.asarray(machine.directions, dtype=float)
    r = np.asarray(machine.rot_point, dtype=float)
    d = np.array([0.0, machine.y_offset, machine.z_offset])
    a = (q_from[3] + s * da) * sign[3]
    c = (q_from[4] + s * dc) * sign[4]
    ca, sa, cc, sc = np.cos(a), np.sin(a), np.cos(c), np.sin(c)
    rot = np.zeros((len(s), 3, 3))
    rot[:, 0, 0], rot[:, 0, 1] = cc, -sc
    rot[:, 1, 0], rot[:, 1, 1], rot[:, 1, 2] = ca * sc, ca * cc, -sa
    rot[:, 2, 0], rot[:, 2, 1], rot[:, 2, 2] = sa * sc, sa * cc, ca
    shift = r + d - np.stack([np.zeros_like(a), ca * d[1] - sa * d[2], sa * d[1] + ca * d[2]], -1)
    return rot, shift


def _pose_groups(count: int, per: int, size: int) -> np.ndarray:
    """(groups, 2) int: [start, stop) pose ranges, chunks of ``per`` cut in pieces of ``size``.

    A piece has at least two poses unless its chunk has one: a matrix product
    gives every entry the same bits for any choice of its rows and columns,
    but only while there are at least two of each (one column is another BLAS
    routine). So `_rotation_sweep`'s values are those of a plain sweep over
    every point in chunks of ``per`` poses, to the bit.
    """
    out = []
    for c0 in range(0, count, per):
        c1 = min(count, c0 + per)
        cuts = [*range(c0, c1, size), c1]
        if len(cuts) > 2 and cuts[-1] - cuts[-2] == 1:
            del cuts[-2]
        out.extend(zip(cuts[:-1], cuts[1:], strict=True))
    return np.array(out, dtype=int).reshape(-1, 2)


def _two_rows(rows) -> np.ndarray:
    """Point indices for a matrix product: one row alone is repeated (see `_pose_groups`)."""
    return np.r_[rows, rows] if len(rows) == 1 else rows


def _rotation_sweep(machine, scene, origin, xy, q_from, q_to, known_xy=True) -> float:
    """Formula Z of the highest scene point that can reach the tool while A, C turn.

    During a link the tool (cutter and holder, largest radius ρ = ``scene.radius``)
    is vertical in the machine frame, its axis at program ``xy``. The rotaries turn
    joint-linearly from ``q_from``'s A, C to ``q_to``'s. Only scene points whose
    machine-frame XY distance from the tool axis gets below ρ can hit it; the
    answer is the highest machine z of those (the tip at or above it clears them).

    Bound. The rotation is sampled at n + 1 poses, δa = |ΔA|/n, δc = |ΔC|/n ≤
    LINK_STEP (0.5°). A table point p moves at speed ≤ |Ȧ| |Rz(C)(p − r) − d| +
    |Ċ| |p − r| ≤ (|Ȧ| + |Ċ|) ρ_p with ρ_p = |p + W − r| + |d| (r the C centre,
    d the A offset), so between two samples it stays within μ_p = (δa + δc) ρ_p of
    both (at 0.5° steps μ_p < 0.0175 ρ_p: 2.6 mm at 150 mm). Every scene point lies
    within σ = ``scene.spacing`` of a sample. A sample counts when its XY distance
    from the tool axis is below ρ + σ + μ_p, and then with its z + σ + μ_p: any
    scene point that comes within ρ of the axis at any time is then counted at
    least as high as it ever is there.

    With a radius profile (``scene.profile``) a sample at distance d counts only
    against the parts of the tool wider than d − σ − μ_p, the lowest of which
    starts h(d) above the tip: the tip must pass above z + σ + μ_p − h(d).

    Without ``known_xy`` (the program's first link: XY unknown at the start)
    every sample counts.

    Culling (the answer is the same, to the bit, as over every sample at every
    pose): the samples are grouped in cells (``scene.cells``), each of which
    bounds what its samples need at each pose (`_rotation_bounds`). The poses
    are taken in groups (`_pose_groups`), highest bound first, and in each only
    the samples of the cells whose bound beats the highest need found so far;
    a group whose bound does not is skipped, and so are all after it.
    """
    profile = scene.profile or ((0.0, float(scene.radius)),)
    pts = scene.points
    sigma, rho = float(scene.spacing), float(scene.radius)
    step, rot, shift = _turn(machine, q_from, q_to)
    n = len(rot) - 1
    per = max(1, LINK_CHUNK // max(1, len(pts)))
    best = -np.inf
    if not known_xy:
        rel, mu = _turn_motion(machine, pts, origin, step)
        for i0 in range(0, n + 1, per):
            rt, sh = rot[i0 : i0 + per], shift[i0 : i0 + per]
            z = rel @ rt[:, 2, :].T + sh[:, 2]  # (points, poses)
            best = max(best, float((z + (sigma + mu)[:, None]).max()))
        return best
    cells = scene.cells
    if cells.count == 0:
        return best
    tool = np.asarray(xy, dtype=float) * machine.directions[:2]  # formula XY of the tool axis
    groups = _pose_groups(n + 1, per, SWEEP_GROUP)
    # each cell's bound over each group of poses, a chunk of whole groups at a time
    bound = np.empty((cells.count, len(groups)))
    per_c = max(1, LINK_CHUNK // cells.count)
    h = 0
    while h < len(groups):
        g, h = h, h + 1
        while h < len(groups) and groups[h, 1] - groups[g, 0] <= per_c:
            h += 1
        p0, p1 = groups[g, 0], groups[h - 1, 1]
        b = _rotation_bounds(machine, scene, origin, xy, step, rot[p0:p1], shift[p0:p1])
        bound[:, g:h] = np.maximum.reduceat(b, groups[g:h, 0] - p0, axis=1)
    group_bound = bound.max(axis=0)
    for g in np.argsort(-group_bound, kind="stable"):
        if not group_bound[g] > best:
            break  # this group and all after it cannot beat best
        g0, g1 = groups[g]
        rows = _two_rows(cells.members(np.flatnonzero(bound[:, g] > best)))
        rr, mu = _turn_motion(machine, pts[rows], origin, step)
        rt, sh = rot[g0:g1], shift[g0:g1]
        z = rr @ rt[:, 2, :].T + sh[:, 2]  # (points, poses)
        pad = np.broadcast_to((sigma + mu)[:, None], z.shape)
        x = rr @ rt[:, 0, :].T + (sh[:, 0] - tool[0])
        y = rr @ rt[:, 1, :].T + (sh[:, 1] - tool[1])
        near = x * x + y * y < (rho + pad) ** 2
        if not near.any():
            continue
        # only the parts of the tool wider than dist − pad reach the point; the
        # lowest of them starts h above the tip (`_traverse_sweep`)
        zn, pn = z[near], pad[near]
        h = _profile_height(profile, np.sqrt(x[near] ** 2 + y[near] ** 2), pn)
        best = max(best, float((zn + pn - h).max()))
    return best


def _turn(machine, q_from, q_to):
    """The poses `_rotation_sweep` samples of a turn from ``q_from``'s A, C to ``q_to``'s.

    Returns
    -------
    step : float, rad, (|ΔA| + |ΔC|) / n: a point ρ_p from the rotary centres
        moves at most step · ρ_p between two of the n + 1 poses
    rot, shift : (n + 1, 3, 3), (n + 1, 3): the poses (`_rotation_poses`)
    """
    da, dc = float(q_to[3] - q_from[3]), float(q_to[4] - q_from[4])
    n = max(1, int(math.ceil(max(abs(da), abs(dc)) / LINK_STEP - 1e-9)))
    rot, shift = _rotation_poses(machine, q_from, da, dc, np.linspace(0.0, 1.0, n + 1))
    return (abs(da) + abs(dc)) / n, rot, shift


def _turn_motion(machine, points, origin, step):
    """Scene points (part frame) in the table frame from the C centre, and their motion.

    Returns
    -------
    rel : (m, 3) float, mm; mu : (m,) float, mm, step · (|rel| + |d|), the most
        each point moves between two poses of a turn (`_turn`)
    """
    r = np.asarray(machine.rot_point, dtype=float)
    d = np.array([0.0, machine.y_offset, machine.z_offset])
    rel = points + np.asarray(origin, dtype=float) - r
    reach = np.linalg.norm(rel, axis=1) + float(np.linalg.norm(d))
    return rel, step * reach


def _rotation_bounds(machine, scene, origin, xy, step, rot, shift) -> np.ndarray:
    """(cells, poses) float, mm: the most a sample of each cell needs at each pose of a turn.

    A sample p of cell k (``scene.cells``: centre c, radius R) at pose i counts
    in `_rotation_sweep` with z_p + σ + μ_p − h(d_p) where d_p < ρ + σ + μ_p, d_p
    its XY distance from the tool axis. The motion is rigid, so |z_p − z_c| ≤ R
    and d_p ≥ d_c − R; with μ_k = step (|c + W − r| + R + |d|) ≥ μ_p and h
    nondecreasing in d − pad, that is at most z_c + R + σ + μ_k − h(d_c − R)
    (with σ + μ_k as the pad), and needs d_c < ρ + σ + μ_k + R; −inf where not.
    R is grown by CULL_EPS for the rounding.
    """
    profile = scene.profile or ((0.0, float(scene.radius)),)
    sigma, rho = float(scene.spacing), float(scene.radius)
    cells = scene.cells
    tool = np.asarray(xy, dtype=float) * machine.directions[:2]
    relc = cells.centre + (np.asarray(origin, dtype=float) - np.asarray(machine.rot_point))
    grow = cells.radius + CULL_EPS
    reach = np.linalg.norm(relc, axis=1) + grow + math.hypot(machine.y_offset, machine.z_offset)
    pad_k = (sigma + step * reach + CULL_EPS)[:, None]
    grow = grow[:, None]
    bound = np.empty((cells.count, len(rot)))
    per = max(1, LINK_CHUNK // max(1, cells.count))
    for i0 in range(0, len(rot), per):
        rt, sh = rot[i0 : i0 + per], shift[i0 : i0 + per]
        x = relc @ rt[:, 0, :].T + (sh[:, 0] - tool[0])
        y = relc @ rt[:, 1, :].T + (sh[:, 1] - tool[1])
        z = relc @ rt[:, 2, :].T + sh[:, 2]
        dist = np.sqrt(x * x + y * y)
        top = z + grow + pad_k - _profile_height(profile, dist - grow, pad_k)
        bound[:, i0 : i0 + per] = np.where(dist < rho + pad_k + grow, top, -np.inf)
    return bound


#: cells `_traverse_sweep` computes first (the batches double after)
TRAVERSE_BATCH = 8


def _traverse_sweep(machine, scene, origin, q, xy0, xy1) -> float:
    """Formula Z the tip must be above for the tool to move from ``xy0`` to ``xy1``.

    A and C stay at ``q``'s. A sample at machine XY distance d from the segment
    is touched by the parts of the tool wider than d − σ, the lowest of which
    starts h(d) above the tip (``scene.profile``: 0 for the cutter, L for the
    holder, …; without a profile the tool is ρ wide from the tip): the tip must
    pass above z + σ − h(d). The scene's dense samples (``scene.fine``) are used
    when there are: one pose is cheap, and a small σ keeps a wall that stands
    next to the holder (at the holder clearance) from counting when the tool
    moves away from it.

    Culling (the same answer as over every sample, to the bit): the cells of
    samples are taken highest bound first (`_traverse_bounds`), until the next
    bound does not beat the highest need found.
    """
    profile = scene.profile or ((0.0, float(scene.radius)),)
    scene = scene.fine if scene.fine is not None else scene
    pts = scene.points
    sigma, rho = float(scene.spacing), float(scene.radius)
    sign = np.asarray(machine.directions, dtype=float)
    p0 = np.asarray(xy0, dtype=float) * sign[:2]
    p1 = np.asarray(xy1, dtype=float) * sign[:2]
    best = -np.inf
    if scene.cells.count == 0:
        return best
    bound = _traverse_bounds(machine, scene, profile, origin, q, p0, p1)
    order = np.argsort(-bound, kind="stable")
    i, size = 0, TRAVERSE_BATCH
    while i < len(order) and bound[order[i]] > best:
        batch = order[i : i + size]
        i, size = i + size, 2 * size
        rows = _two_rows(scene.cells.members(batch[bound[batch] > best]))
        j = joints_from_angles(machine, pts[rows], q[3], q[4], origin)
        dist = _segment_distance(j[:, :2] * sign[:2], p0, p1)
        near = dist < rho + sigma
        if near.any():
            z = _zk(machine, j)[near]
            need = z + sigma - _profile_height(profile, dist[near], sigma)
            best = max(best, float(need.max()))
    return best


def _traverse_bounds(machine, scene, profile, origin, q, p0, p1) -> np.ndarray:
    """(cells,) float, mm: the most a sample of each cell needs on a traverse (`_traverse_sweep`).

    ``scene`` the samples used (the fine ones), ``p0``, ``p1`` the formula XY
    ends. A cell (centre c, radius R) at machine XY distance d_c from the
    segment and at z_c: its samples are within R of that (a rigid motion), so
    they need at most z_c + R + σ − h(d_c − R), h nondecreasing; none of them
    is near where d_c ≥ ρ + σ + R (−inf). R is grown by CULL_EPS for the rounding.
    """
    sigma, rho = float(scene.spacing), float(scene.radius)
    sign = np.asarray(machine.directions, dtype=float)
    cells = scene.cells
    jc = joints_from_angles(machine, cells.centre, q[3], q[4], origin)
    grow = cells.radius + CULL_EPS
    dist = _segment_distance(jc[:, :2] * sign[:2], p0, p1)
    top = _zk(machine, jc) + grow + sigma - _profile_height(profile, dist - grow, sigma)
    return np.where(dist < rho + sigma + grow, top, -np.inf)


def _top(machine) -> float:
    """Formula Z of the highest tip position the Z axis reaches."""
    z_axis = machine.axis("Z")
    return z_axis.max if machine.directions[2] > 0 else -z_axis.min


#: the least fraction of ``post.clearance`` a link keeps where the Z travel ends
MIN_CLEARANCE = 0.5

#: the least lift (mm) of a low link where the Z travel leaves less than
#: MIN_CLEARANCE of the clearance: with the table tilted far, neighbouring passes
#: under an overhang end near the top of Z; a short joint move between them, lifted
#: this much and checked against the dense scene with the tool's radius profile,
#: is still a safe link (chair seat, A-map plan: pass 32 → 33, 4 mm and 12° apart)
SHORT_LIFT = 2.0


def _fit_height(machine, sweep, clearance):
    """Link height for a swept scene top: + clearance, down to MIN_CLEARANCE of it
    (or SHORT_LIFT mm, if that is less) where the Z travel ends.

    Returns None when even that is beyond the Z limit.
    """
    top = _top(machine)
    if sweep + clearance <= top:
        return sweep + clearance
    if top >= sweep + _least_clearance(clearance):
        return top
    return None


class LinkError(UnsafeError):
    """No way to link to a pass from where the tool is (`plan_motion` may cut another
    pass first); exit 3 like every `UnsafeError`."""


def _least_clearance(clearance: float) -> float:
    """The least lift over the swept scene a link keeps where the Z travel ends, mm."""
    return min(MIN_CLEARANCE * clearance, SHORT_LIFT)


def _height_error(machine, where, sweep, what, clearance) -> LinkError:
    z_axis = machine.axis("Z")
    least = _least_clearance(clearance)
    return LinkError(
        f"{where}: reorienting needs the tip at Z ≥ {sweep + least:.1f} "
        f"({what} swept to {sweep:.1f} plus {least:g} mm), "
        f"beyond the Z limit {z_axis.min:g}…{z_axis.max:g}"
    )


def _link_height(
    machine,
    corners,
    origin,
    q_from,
    q_to,
    clearance,
    where,
    scene=None,
    known_xy=True,
) -> float:
    """Formula Z at which the tool clears the part while it turns over q_from.

    Without ``scene`` (`cldata.ClearancePoints`): the highest corner of the
    clearance box swept through the reorientation. With it: the highest scene
    point under the tool's footprint during the reorientation (`_rotation_sweep`;
    routes with traverses are `_plan_link`'s). Plus ``clearance``; down to
    MIN_CLEARANCE of it near the Z limit.
    """
    if scene is None:
        sweep = _box_sweep(machine, corners, origin, q_from, q_to)
        what = "part"
    else:
        sweep = _rotation_sweep(machine, scene, origin, q_from[:2], q_from, q_to, known_xy)
        what = "scene under the tool"
    sweep = float(max(sweep, _zk(machine, q_from), _zk(machine, q_to)))
    z = _fit_height(machine, sweep, clearance)
    if z is None:
        raise _height_error(machine, where, sweep, what, clearance)
    return z


def _routes(machine, q_from, q_to, final_traverse: bool):
    """Candidate XY routes for a reorientation from ``q_from`` to ``q_to``, best first.

    Each is a list of waypoints (program XY, angles from q_from or q_to) the tool
    visits at the link height after its retract at q_from's XY: turn here, then go
    over q_to ('here'); go over q_to, then turn ('there'); or go to a parking
    place at an X or Y travel limit, turn there, then go over q_to ('park'),
    nearest parking first. Last, the same through the level table (A = 0, C
    kept), where a steeply tilted part stands high: level it here, go over q_to
    (or to a parking place), turn to q_to's angles there. Without
    ``final_traverse`` (going home) the route ends where the turn ends.
    """
    xy0, xy1 = np.asarray(q_from[:2], dtype=float), np.asarray(q_to[:2], dtype=float)
    a0, a1 = np.asarray(q_from[3:], dtype=float), np.asarray(q_to[3:], dtype=float)
    tail = [(xy1, a1)] if final_traverse else []
    routes = [[(xy0, a1), *tail]]
    if final_traverse and not np.allclose(xy0, xy1):
        routes.append([(xy1, a0), (xy1, a1)])
    parks = []
    lo, hi = machine.lower, machine.upper
    for k in (0, 1):
        for edge in (lo[k], hi[k]):
            p = xy0.copy()
            p[k] = edge
            cost = float(np.linalg.norm(p - xy0) + (np.linalg.norm(xy1 - p) if tail else 0.0))
            parks.append((cost, k, edge, p))
    parks = [p for _, _, _, p in sorted(parks, key=lambda t: (t[0], t[1], t[2]))]
    for p in parks:
        routes.append([(p, a0), (p, a1), *tail])
    if final_traverse:
        level = np.array([0.0, a0[1]])
        routes.append([(xy0, level), (xy1, level), (xy1, a1)])
        for p in parks:
            routes.append([(xy0, level), (p, level), (p, a1), (xy1, a1)])
    return routes


def _route_sweep(machine, scene, origin, q_from, route) -> float:
    """Formula Z of the highest scene point under the tool along a route (`_routes`)."""
    best = -np.inf
    xy, ang = np.asarray(q_from[:2], dtype=float), np.asarray(q_from[3:], dtype=float)
    for nxy, nang in route:
        q0 = np.r_[xy, 0.0, ang]
        q1 = np.r_[nxy, 0.0, nang]
        if not np.array_equal(nang, ang):
            best = max(best, _rotation_sweep(machine, scene, origin, xy, q0, q1))
        if not np.array_equal(nxy, xy):
            best = max(best, _traverse_sweep(machine, scene, origin, q1, xy, nxy))
        xy, ang = nxy, nang
    return best


#: mm, most a scene point moves relative to the tool between the poses `_low_link_clear` checks
LOW_LINK_STEP = 0.25


#: poses `_low_link_clear` tests together against the samples of the cells near them
LOW_LINK_GROUP = 16
#: poses whose cells `_low_link_clear` tests at once
LOW_LINK_BLOCK = 128


def _low_link_clear(machine, scene, origin, q_from, q_to, clearance) -> bool:
    """The tool clears the scene on a low link.

    The low link: retract along the tool axis by ``clearance`` over q_from, one
    joint-linear move to ``clearance`` over q_to, approach along the axis. The
    tool is the ρ-column from the tip upward (`cldata.ClearancePoints`): the
    retract and the approach stay in the columns of the cutting postures, free
    at a feasible posture. The move is sampled at poses between which no scene
    point moves more than LOW_LINK_STEP relative to the tool (tool travel +
    (|ΔA| + |ΔC|) × the point's distance from the rotary centres, as in
    `_rotation_sweep`); each pose tests the tool — its radius profile
    (``scene.profile``, the spindle going on above the holder) grown by that
    motion and the sample spacing, the largest radius within that distance along
    the axis — against the scene's dense samples (``scene.fine``), culled to
    those that can come that near at all.

    Culling (the same verdict as testing every sample at every pose): only the
    samples and poses `_low_link_batches` yields are tested, a batch at a time
    (a link that hits usually does so early).
    """
    profile = scene.profile or ((0.0, float(scene.radius)),)
    scene = scene.fine if scene.fine is not None else scene
    sign = np.asarray(machine.directions, dtype=float)
    a = np.array(q_from, dtype=float)
    b = np.array(q_to, dtype=float)
    a[2] += clearance * sign[2]
    b[2] += clearance * sign[2]
    sigma = float(scene.spacing)
    grid = scene.grid
    n_grid = grid.n * grid.n if grid is not None else 0
    surface_hits, at_hit = [], []
    for at, q, rows, mu, n in _low_link_batches(machine, scene, profile, origin, a, b):
        touch = _low_link_touch(machine, origin, profile, sigma, q, scene.points[rows], mu)
        if touch.any():
            if grid is None:
                return False  # no finer sampling to look with
            hit = rows[touch.any(axis=0)]
            zero = np.zeros(len(hit))
            if _low_link_hits(machine, origin, profile, 0.0, q, scene.points[hit], zero):
                return False  # a scene point itself inside the tool at a pose
            surface_hits.append(hit)
            at_hit.append(at[touch.any(axis=1)] / n)  # fractions of the move
            step = 1.0 / n  # between two of the n + 1 poses
    if not surface_hits:
        return True
    hits = np.unique(np.concatenate(surface_hits))
    on_surface = hits[hits < n_grid]
    dense, sigma_d = grid.refine(on_surface) if len(on_surface) else (np.zeros((0, 3)), 0.0)
    on_mesh = scene.points[hits[hits >= n_grid]]
    if len(on_mesh):
        fine = LOW_LINK_FINE_STEP * 2.0
        dense = np.vstack([dense, grid.refine_meshes(on_mesh, sigma, fine)])
        sigma_d = max(sigma_d, sample_margin(fine))
    # a sample that cleared at a pose clears every scene point within σ of it from
    # the pose before to the pose after (`_low_link_batches`' n + 1 poses): look
    # again only around the other poses
    frac = np.unique(np.concatenate(at_hit))
    spans = np.column_stack([np.maximum(frac - step, 0.0), np.minimum(frac + step, 1.0)])
    return _low_link_dense_clear(machine, origin, profile, dense, sigma_d, a, b, spans)


#: mm, most a dense sample moves relative to the tool between the poses
#: `_low_link_dense_clear` checks
LOW_LINK_FINE_STEP = 0.05


def _low_link_dense_clear(machine, origin, profile, pts, sigma, a, b, spans=None) -> bool:
    """The low link's second look where samples came within σ + μ of the tool: the
    surface's grid cells around those samples sampled densely
    (`cldata.SurfaceGrid.refine`), and the mesh faces near them
    (`cldata.SurfaceGrid.refine_meshes`: every mesh point within σ of such a sample
    is within the fine margin of a fine sample), tested at poses
    `LOW_LINK_FINE_STEP` apart with the tool grown by the dense spacing ``sigma``
    plus that motion. Every other scene point is within σ of a sample that cleared
    with σ. (Under the chair seat's arch the cutter's flank runs 0.49 mm from the
    arch's leg at a 49° lean: the 0.58 mm mesh margin alone refused every low link
    there, and no high route fits the Z travel.) ``spans`` (k, 2): the fractions of
    the move to look at (default all of it)."""
    if not len(pts):
        return True
    if spans is None:
        spans = np.array([[0.0, 1.0]])
    travel, turn = _link_motion(a, b)
    _, reach = _turn_motion(machine, pts, origin, 1.0)
    n = _link_poses(travel, turn, reach, LOW_LINK_FINE_STEP)
    mu = (travel + turn * reach) / n
    grid_s = np.arange(n + 1) / n
    inside = np.zeros(n + 1, dtype=bool)
    for s0, s1 in spans:
        inside |= (grid_s >= s0 - 1.0 / n) & (grid_s <= s1 + 1.0 / n)
    s = grid_s[inside]
    per = max(1, LINK_CHUNK // max(1, len(pts)))
    for i0 in range(0, len(s), per):
        q = a + s[i0 : i0 + per, None] * (b - a)
        if _low_link_hits(machine, origin, profile, sigma, q, pts, mu):
            return False
    return True


def _low_link_batches(machine, scene, profile, origin, a, b):
    """The poses and samples `_low_link_clear` tests, in batches.

    ``scene`` the samples used (the fine ones), ``a``, ``b`` the program joints
    of the move (lifted). First the samples that can come near the tool at all
    (`_low_link_near`); they set the poses (no sample moves more than
    LOW_LINK_STEP between two). Then, LOW_LINK_BLOCK poses at a time, the cells
    (``scene.cells``, centre and radius R) of those samples that can touch
    the tool at each pose: a sample within R of the centre (a rigid motion),
    with μ_k ≥ μ_p, touches only if the centre does with R added to the pad
    σ + μ_k, against the widest part of the tool within that pad along the
    axis. R is grown by CULL_EPS for the rounding.

    Yields
    ------
    at : (poses,) int, the poses' numbers (0 … n, of n + 1 from ``a`` to ``b``)
    q : (poses, 5) float, their program joints
    rows : (points,) int, indices of the samples (``scene.points``) to test there
    mu : (points,) float, mm, those samples' motion between poses
    n : int, the move's last pose number
    """
    sign = np.asarray(machine.directions, dtype=float)
    sigma = float(scene.spacing)
    idx, reach, travel, turn = _low_link_near(machine, scene, origin, a, b)
    if len(idx) == 0:
        return
    cells = scene.cells
    n = _link_poses(travel, turn, reach, LOW_LINK_STEP)
    mu = (travel + turn * reach) / n  # (points,)
    s = np.linspace(0.0, 1.0, n + 1)
    tops = [z for z, _ in profile[1:]] + [math.inf]
    sub = cells.subset(idx)
    grow = sub.radius + CULL_EPS
    pad_k = sigma + sub.cell_max(mu)
    block = max(1, min(LOW_LINK_BLOCK, LINK_CHUNK // sub.count))
    for i0 in range(0, n + 1, block):
        q = a + s[i0 : i0 + block, None] * (b - a)
        j = joints_from_angles(machine, sub.centre[None], q[:, 3:4], q[:, 4:5], origin)
        j = j[..., :3] * sign[:3]
        tool = q[:, :3] * sign[:3]
        dz = j[..., 2] - tool[:, 2:3]
        lo, hi = dz - grow - pad_k, dz + grow + pad_k
        rad = np.zeros(dz.shape)
        for (z0, radius), z1 in zip(profile, tops, strict=True):
            rad = np.where((hi >= z0) & (lo < z1), np.maximum(rad, radius), rad)
        dist = np.hypot(j[..., 0] - tool[:, :1], j[..., 1] - tool[:, 1:2])
        touch = (dist < rad + pad_k + grow) & (hi >= 0.0)  # (poses, cells)
        poses = np.flatnonzero(touch.any(axis=1))
        for g0 in range(0, len(poses), LOW_LINK_GROUP):
            at = poses[g0 : g0 + LOW_LINK_GROUP]
            rows = sub.members(np.flatnonzero(touch[at].any(axis=0)))
            # the joints as a plain pass over all poses computes them (a + s (b − a))
            yield i0 + at, a + s[i0 + at, None] * (b - a), idx[rows], mu[rows], n


def _link_motion(a, b) -> tuple[float, float]:
    """A joint move's tool travel (mm) and turn |ΔA| + |ΔC| (rad)."""
    return float(np.linalg.norm(b[:3] - a[:3])), abs(b[3] - a[3]) + abs(b[4] - a[4])


def _link_poses(travel: float, turn: float, reach, step: float) -> int:
    """Poses after the first of a joint move (travel, turn) so that no point whose
    distance from the rotary centres is in ``reach`` moves more than ``step`` mm."""
    return max(1, int(math.ceil((travel + turn * float(np.max(reach))) / step)))


def _low_link_near(machine, scene, origin, a, b):
    """The samples that can come near the low link's tool at all (`_low_link_batches`).

    Those within their whole motion (+ ρ + σ) of the tool column at ``a``. By
    cells first (centre c, radius R; a sample's distance from the rotary
    centres is within R of the centre's): a cell whose every sample is
    surely in (by CULL_EPS) is taken whole, one whose every sample is surely
    out is dropped, and the samples of the cells left are tested one by one.

    Returns
    -------
    idx : (m,) int, ascending, indices of the samples (``scene.points``)
    reach : (m,) float, mm, their distance from the rotary centres (|p + W − r| + |d|)
    travel : float, mm, the tool's travel; turn : float, rad, |ΔA| + |ΔC|
    """
    sign = np.asarray(machine.directions, dtype=float)
    sigma, rho = float(scene.spacing), float(scene.radius)
    r = np.asarray(machine.rot_point, dtype=float)
    d = float(np.linalg.norm([0.0, machine.y_offset, machine.z_offset]))
    origin = np.asarray(origin, dtype=float)
    travel, turn = _link_motion(a, b)
    pts, cells = scene.points, scene.cells
    if cells.count == 0:
        return np.zeros(0, dtype=int), np.zeros(0), travel, turn
    t0 = a[:3] * sign[:3]
    jc = joints_from_angles(machine, cells.centre, a[3], a[4], origin)[:, :3] * sign[:3]
    grow = cells.radius + CULL_EPS
    centre_reach = np.linalg.norm(cells.centre + origin - r, axis=1) + d
    far = rho + sigma + travel + turn * (centre_reach + grow)  # the most any sample may be
    close = rho + sigma + travel + turn * (centre_reach - grow)  # the least
    dxy = np.hypot(jc[:, 0] - t0[0], jc[:, 1] - t0[1])
    dz = jc[:, 2] - t0[2]
    maybe = (dxy - grow < far) & (dz + grow >= rho - far)
    sure = (dxy + grow < close - CULL_EPS) & (dz - grow >= rho - close + CULL_EPS)
    edge = cells.members(np.flatnonzero(maybe & ~sure))
    j0 = joints_from_angles(machine, pts[edge], a[3], a[4], origin)[:, :3] * sign[:3]
    reach = np.linalg.norm(pts[edge] + origin - r, axis=1)
    reach += d
    motion = travel + turn * reach
    near = np.hypot(j0[:, 0] - t0[0], j0[:, 1] - t0[1]) < rho + sigma + motion
    near &= j0[:, 2] - t0[2] >= -(sigma + motion)
    idx = np.sort(np.r_[cells.members(np.flatnonzero(sure)), edge[near]])
    reach = np.linalg.norm(pts[idx] + origin - r, axis=1)
    reach += d
    return idx, reach, travel, turn


def _low_link_hits(machine, origin, profile, sigma, q, pts, mu) -> bool:
    """Whether a sample ``pts`` (part frame) touches the low link's tool at a pose ``q``.

    q : (poses, 5) program joints; mu : (points,) mm, each sample's motion
    between poses. The tool is grown by σ + μ (`_low_link_clear`).
    """
    return bool(_low_link_touch(machine, origin, profile, sigma, q, pts, mu).any())


def _low_link_touch(machine, origin, profile, sigma, q, pts, mu) -> np.ndarray:
    """(poses, points) bool: which sample touches the grown tool at which pose ``q``
    (`_low_link_hits`)."""
    sign = np.asarray(machine.directions, dtype=float)
    tops = [z for z, _ in profile[1:]] + [math.inf]
    j = joints_from_angles(machine, pts[None], q[:, 3:4], q[:, 4:5], origin)
    j = j[..., :3] * sign[:3]  # (poses, points, 3) formula machine coordinates
    tool = q[:, :3] * sign[:3]
    dx, dy = j[..., 0] - tool[:, :1], j[..., 1] - tool[:, 1:2]
    dz = j[..., 2] - tool[:, 2:3]
    pad = sigma + mu
    rad = np.zeros(dz.shape)
    for (z0, radius), z1 in zip(profile, tops, strict=True):
        over = (dz + pad >= z0) & (dz - pad < z1)
        rad = np.where(over, np.maximum(rad, radius), rad)
    return (dx * dx + dy * dy < (rad + pad) ** 2) & (dz >= -pad)


def _plan_link(
    machine, corners, origin, q_from, q_to, clearance, where, scene, final_traverse, low=True
):
    """How a link goes from q_from to q_to (program joints).

    With ``scene`` the high routes of `_routes` are tried in order: retract along
    the tool axis to the link height, turn and traverse there, approach along the
    new axis. The first whose swept scene clears with the whole ``clearance``
    below the Z limit wins; next the low link (`_low_link_clear`: ``clearance``
    along the tool axis, one joint move, ``clearance`` back along the new axis),
    where ``low`` (lifting less where the Z travel ends, but at least
    MIN_CLEARANCE of it, or SHORT_LIFT mm when that is less; lower lifts
    too); else the lowest high route if it clears with MIN_CLEARANCE of the
    clearance. Retracting along the tool axis is always free at a feasible
    posture: the spindle continues the tool upward (`cldata.ClearancePoints`).
    Without ``scene``: the box rule, turning over q_from (`_link_height`).

    Returns
    -------
    zl : float, formula Z of the link height (nan for the low link)
    waypoints : list of program joints: at zl after the retract (the last one
        over q_to); for the low link q_from and q_to each ``clearance`` up

    Raises
    ------
    UnsafeError
        When no route clears the scene within the Z limit (named by ``where``).
    """
    ends = float(max(_zk(machine, q_from), _zk(machine, q_to)))
    if scene is None:
        route = _routes(machine, q_from, q_to, final_traverse)[0]
        zl = _link_height(machine, corners, origin, q_from, q_to, clearance, where)
        return zl, _at(machine, route, zl)
    top = _top(machine)
    best = None
    for route in _routes(machine, q_from, q_to, final_traverse):
        sweep = max(ends, _route_sweep(machine, scene, origin, q_from, route))
        if sweep + clearance <= top:
            return sweep + clearance, _at(machine, route, sweep + clearance)
        if best is None or sweep < best[0]:
            best = (sweep, route)
    # the low link lifts by the clearance, or as much as the Z travel leaves (≥ MIN_CLEARANCE)
    # (under an overhang a full lift can put the spindle where the turn swings the
    # overhang into it: lower lifts, down to SHORT_LIFT, are tried next)
    lift = min(clearance, top - float(_zk(machine, q_from)), top - float(_zk(machine, q_to)))
    if low and final_traverse:
        least = _least_clearance(clearance)
        lifts = sorted({lift, 0.5 * lift, 0.25 * lift, SHORT_LIFT}, reverse=True)
        for h in lifts:
            if least <= h <= lift and _low_link_clear(machine, scene, origin, q_from, q_to, h):
                up = np.r_[0.0, 0.0, h * machine.directions[2], 0.0, 0.0]
                q0, q1 = np.asarray(q_from, dtype=float), np.asarray(q_to, dtype=float)
                return math.nan, [q0 + up, q1 + up]
    if best is None:
        raise LinkError(f"{where}: no route for the link")
    zl = _fit_height(machine, best[0], clearance)
    if zl is None:
        raise _height_error(machine, where, best[0], "scene under the tool", clearance)
    return zl, _at(machine, best[1], zl)


def _at(machine, route, zl):
    return [_with_z(machine, np.r_[xy, 0.0, ang], zl) for xy, ang in route]


def _with_z(machine, q, zk) -> np.ndarray:
    out = np.array(q, dtype=float)
    out[2] = zk * machine.directions[2]
    return out


class _Builder:
    """Accumulates steps; tracks the current joints and kinematics mode."""

    def __init__(self, machine: Machine, options: PostOptions, origin, corners, scene=None):
        self.m = machine
        self.o = options
        self.origin = origin
        self.corners = corners
        self.scene = scene
        self.steps: list = []
        self.q = None  # current joints (unknown at program start)
        self.tcp = False

    def switch(self, tcp: bool) -> None:
        if tcp != self.tcp:
            self.steps.append(Switch(tcp))
            self.tcp = tcp

    def move(self, kind: str, q, feed_length: float = 0.0) -> None:
        """Append a move to ``q`` (program joints; NaN = axis not commanded)."""
        q = np.asarray(q, dtype=float)
        known = np.isfinite(q)
        # axes not commanded stand in at mid-range, so only the commanded ones are judged
        judged = np.where(known, q, 0.5 * (self.m.lower + self.m.upper))
        if not within_limits(self.m, judged):
            raise UnsafeError(f"link move: {limit_violation(self.m, judged)}")
        tip, axis = forward(self.m, q, self.origin)
        if self.q is None:
            t = 0.0
        else:
            prev = np.where(np.isfinite(self.q), self.q, q)
            here = np.where(known, q, prev)
            here = np.where(np.isfinite(here), here, 0.0)
            prev = np.where(np.isfinite(prev), prev, here)
            if kind == "rapid":
                t = float(block_time(self.m, prev, here, 0.0, None, rapid=True))
            else:
                t = float(block_time(self.m, prev, here, feed_length, self.o.feed))
            q = np.where(known, q, self.q)
        self.steps.append(Move(kind, q, tip, axis, t, self.tcp))
        self.q = q

    def link(self, q_start, where: str, first: bool) -> None:
        """Retract, reorient when clear, rapid at the clearance height, approach."""
        m, clear = self.m, self.o.clearance
        if first and self.scene is not None:
            # XY unknown at the start: Z up over everything at A0 C0, X and Y over the
            # start (still A0 C0), then orient there or where it is clear (`_plan_link`)
            home = np.zeros(5)
            z_all = _link_height(
                m, self.corners, self.origin, home, home, clear, where, self.scene, known_xy=False
            )
            here = np.r_[q_start[:3], 0.0, 0.0]
            z_turn, route = _plan_link(
                m, self.corners, self.origin, here, q_start, clear, where, self.scene, True, False
            )
            zl = max(z_all, z_turn)
            self.steps.append(Note("safe start from A0 C0: Z up, then X and Y, then A and C"))
            self.move("rapid", _with_z(m, np.full(5, np.nan), zl))
            self.move("rapid", _with_z(m, here, zl))
            for q in route[:-1]:  # the last waypoint: over the start, below
                self.move("rapid", _with_z(m, q, zl))
        elif first:
            # from A0 C0 (the program's assumed start): Z to the height that clears the
            # part's sweep to the first orientation, then orient, then over the start
            zl = _link_height(m, self.corners, self.origin, np.zeros(5), q_start, clear, where)
            self.steps.append(Note("safe start from A0 C0: Z up, then A and C, then X and Y"))
            self.move("rapid", _with_z(m, np.full(5, np.nan), zl))
            self.move("rapid", _with_z(m, np.r_[np.nan, np.nan, 0.0, q_start[3:]], zl))
        else:
            q_end = self.q
            zl, route = _plan_link(
                m, self.corners, self.origin, q_end, q_start, clear, where, self.scene, True
            )
            if not math.isfinite(zl):
                # the low link: along the axis, one joint move, along the new axis
                lift = float(_zk(m, route[1]) - _zk(m, q_start))
                self.steps.append(Note(f"{where}: low link, {lift:.4g} mm along the tool axis"))
                self.move("rapid", route[0])
                self.switch(False)
                self.move("rapid", route[1])
                self.switch(self.o.tcp)
                self.move("feed", q_start, feed_length=lift)
                return
            self.move("rapid", _with_z(m, q_end, zl))  # retract along the tool axis
            self.switch(False)
            if len(route) > 2 or not np.allclose(route[0][:2], q_end[:2]):
                self.steps.append(Note(f"{where}: reorient clear of the scene"))
            for q in route[:-1]:  # reorient (the last waypoint: over the start, below)
                self.move("rapid", q)
        self.move("rapid", _with_z(m, q_start, zl))  # over the start at the clearance height
        self.switch(self.o.tcp)
        z0 = _zk(m, q_start)
        if zl > z0 + clear + 1e-9:
            self.move("rapid", _with_z(m, q_start, z0 + clear))
        length = min(zl - z0, clear)
        self.move("feed", q_start, feed_length=length)

    def retract_home(self) -> None:
        """Retract along the axis, spindle and coolant off, rotaries back to A0 C0 (C unwound).

        The rotaries turn over the last point, or at a parking place when the
        scene swept there is too high (`_plan_link`).
        """
        m = self.m
        home = np.r_[self.q[:3], 0.0, 0.0]
        zl, route = _plan_link(
            m, self.corners, self.origin, self.q, home, self.o.clearance, "end", self.scene, False
        )  # no low link: final_traverse False
        self.move("rapid", _with_z(m, self.q, zl))
        self.switch(False)
        self.steps.append(Stop())
        if len(route) > 1:
            self.steps.append(Note("end: rotaries home clear of the scene"))
        for q in route:
            self.move("rapid", q)


#: passes after an unreachable one tried before it (`plan_motion`)
REORDER_TRIES = 8


def _transaction(b: _Builder, fn, *args) -> None:
    """``fn(*args)`` on the builder, undone (steps, joints, mode) if it raises."""
    n, q, tcp = len(b.steps), b.q, b.tcp
    try:
        fn(*args)
    except BaseException:
        del b.steps[n:]
        b.q, b.tcp = q, tcp
        raise


def plan_motion(
    machine: Machine,
    cl: ClPath,
    options: PostOptions,
    part_bbox,
    clearance_bbox=None,
    clearance_points: ClearancePoints | None = None,
) -> Motion:
    """Plan the whole program's motion.

    Parameters
    ----------
    machine : Machine
    cl : ClPath, part frame
    options : PostOptions
    part_bbox : (2, 3) float, mm, part frame: the part's bounding box (the setup
        for ``part_origin`` 'auto')
    clearance_bbox : (2, 3) float, mm, part frame, or None: everything links must
        clear (the whole part ∪ the obstacles, `cldata.job_boxes`); None: ``part_bbox``
    clearance_points : `cldata.ClearancePoints` or None: samples (part frame) of the
        whole part and the obstacles with the tool's radius; when given, link heights
        count only the points under the tool's footprint (`_plan_link`) instead
        of the clearance box's corners

    Raises
    ------
    InputError
        For a linearize_tol the output resolution or the profile tolerance
        cannot honour (`check_tolerances`).
    UnsafeError
        Naming the pass and point (or link) when something cannot stay inside
        the machine's limits.
    """
    check_tolerances(machine, options)
    box = np.asarray(part_bbox, dtype=float).reshape(2, 3)
    clear_box = box if clearance_bbox is None else np.asarray(clearance_bbox, dtype=float)
    clear_box = clear_box.reshape(2, 3)
    if options.part_origin is None:
        origin = auto_part_origin(box, machine.rot_point)
    else:
        origin = np.asarray(options.part_origin, dtype=float)
    corners = _corners(clear_box)
    b = _Builder(machine, options, origin, corners, clearance_points)

    def emit(k: int) -> None:
        """Link to pass k and cut it (all its segments)."""
        sl = cl.pass_slice(k)
        tips, axes = cl.tips[sl], cl.axes[sl]
        c_now = 0.0 if b.q is None else float(b.q[4])
        # points where the pass can change A branch, if it has to (kinematics)
        tips, axes, source = bridge_branches(machine, tips, axes, origin)
        segments = plan_pass(machine, tips, axes, origin, c_now, k)
        for si, seg in enumerate(segments):
            st, sp = seg.start, seg.stop
            p, v, q = tips[st : sp + 1], axes[st : sp + 1], seg.joints
            if options.tcp:
                src = np.arange(st, sp + 1, dtype=float)
                _check_tcp(machine, p, q, origin, k, src)
            else:
                p, v, q, src = linearize(
                    machine, p, v, q, options.linearize_tol, origin, pass_index=k, first_index=st
                )
                src = src + st
            # back to the pass's own CL point numbering (bridging points are fractional)
            src = np.interp(src, np.arange(len(source), dtype=float), source)
            _check_axes(machine, q, v, k, src)
            if not options.tcp:
                ok = within_limits(machine, q)
                if not ok.all():
                    i = int(np.argmin(ok))
                    raise UnsafeError(
                        f"pass {k}, point {int(src[i])}: {limit_violation(machine, q[i])} "
                        "between CL points (linearised block)"
                    )
            where = f"link to pass {k}" + (f" (segment {si})" if si else "")
            if si == 0:
                b.steps.append(Note(f"pass {k}: CL points 0-{int(source[-1])}"))
            else:
                at = f"{source[st]:g}"
                b.steps.append(Note(f"pass {k} split at CL point {at}: other A branch"))
            b.link(q[0], where, first=b.q is None)
            length = np.r_[0.0, np.linalg.norm(np.diff(p, axis=0), axis=1)]
            times = np.r_[0.0, block_time(machine, q[:-1], q[1:], length[1:], options.feed)]
            b.steps.append(Cut(q, p, v, times, src, k, si, b.tcp))
            b.q = q[-1]

    # passes in their order; where the link to one is impossible, the next few
    # passes after it are tried first (the impossible one comes right after them)
    todo = list(range(cl.passes))
    while todo:
        k = todo[0]
        try:
            _transaction(b, emit, k)
            todo.pop(0)
            continue
        except LinkError as err:
            if len(todo) < 2:
                raise
            first_error = err
        for pos in range(1, min(len(todo), 1 + REORDER_TRIES)):
            n0 = len(b.steps)
            b.steps.append(
                Note(f"pass {todo[pos]} cut before pass {k}: no link to pass {k} from here")
            )
            try:
                _transaction(b, emit, todo[pos])
            except LinkError:
                del b.steps[n0:]
                continue
            todo.pop(pos)
            break
        else:
            raise first_error
    n_segments = sum(isinstance(step, Cut) for step in b.steps)
    cl_points = len(cl.tips)
    b.retract_home()
    motion = Motion(b.steps, origin, box, options, clear_box)
    motion.summary.update(_summary(machine, motion, cl.passes, n_segments, cl_points))
    return motion


def tcp_samples(machine: Machine, tips, joints, eps: float = TCP_EPS) -> np.ndarray:
    """How many poses to check inside each TCP block so no joint excess between them hides.

    Under TCP kinematics the control moves the tip straight (part frame) and A, C
    linearly, so joint XYZ follow ``J(s) = r + d + Rx(A(s))(Rz(C(s))(p(s) − r) − d)``,
    s ∈ [0, 1]. With α = |ΔA|, γ = |ΔC| (rad), ṗ = |Δp| and R ≥ |Rz(C)(p − r) − d|,
    each coordinate has |J''| ≤ M = (α + γ)² R + 2 (α + γ) ṗ, so between samples
    h apart it exceeds the larger sample by at most M h² / 8. n samples (h = 1/(n − 1))
    with M h² / 8 ≤ eps bound the unseen excess by eps; at least TCP_CHECKS inside,
    and at least one per degree of A or C.

    Parameters
    ----------
    tips : (k + 1, 3) float, mm, part frame; joints : (k + 1, 5) program joints
    eps : mm

    Returns
    -------
    (k,) int, samples per block including both ends
    """
    tips = np.asarray(tips, dtype=float)
    q = np.asarray(joints, dtype=float)
    r, d = (
        np.asarray(machine.rot_point, dtype=float),
        np.array([0.0, machine.y_offset, machine.z_offset]),
    )
    turn = np.abs(np.diff(q[:, 3])) + np.abs(np.diff(q[:, 4]))
    travel = np.linalg.norm(np.diff(tips, axis=0), axis=1)
    reach = np.linalg.norm(tips - r, axis=1)
    radius = np.maximum(reach[:-1], reach[1:]) + np.linalg.norm(d)
    bound = turn**2 * radius + 2.0 * turn * travel
    n = np.ceil(np.sqrt(bound / (8.0 * eps))).astype(int) + 1
    per_degree = np.ceil(np.degrees(np.maximum(np.abs(np.diff(q[:, 3])), np.abs(np.diff(q[:, 4])))))
    return np.maximum.reduce([n, per_degree.astype(int) + 1, np.full(len(n), TCP_CHECKS + 2)])


def _check_axes(machine, joints, axes, pass_index, src) -> None:
    """Every pose's tool axis within AXIS_TOL_DEG of the wanted one (held C in the cone)."""
    _, got = forward(machine, joints)
    cos = np.clip(np.einsum("ij,ij->i", got, axes), -1.0, 1.0)
    err = np.degrees(np.arccos(cos))
    if err.max() > AXIS_TOL_DEG:
        i = int(np.argmax(err))
        where = (
            f"point {src[i]:g}" if src[i] == int(src[i]) else f"between CL points near {src[i]:.2f}"
        )
        raise UnsafeError(
            f"pass {pass_index}, {where}: the tool axis is {err[i]:.3f}° off the CL axis "
            f"(at most {AXIS_TOL_DEG:g}°; singularity cone {machine.singularity_cone:g}°)"
        )


def _check_tcp(machine, tips, joints, origin, pass_index, src) -> None:
    """TCP blocks: the control moves the tip straight and A, C linearly; check poses between.

    Sampled densely enough (`tcp_samples`) that a limit excess between samples is
    below TCP_EPS; blocks are taken in chunks of at most TCP_CHUNK poses.
    """
    tips = np.asarray(tips, dtype=float)
    joints = np.asarray(joints, dtype=float)
    counts = tcp_samples(machine, tips, joints)
    ends = np.cumsum(counts)
    b0 = 0
    while b0 < len(counts):
        # the blocks b0 … b1 − 1: at least one, at most TCP_CHUNK poses otherwise
        base = ends[b0] - counts[b0]
        b1 = max(b0 + 1, int(np.searchsorted(ends, base + TCP_CHUNK, side="right")))
        _check_tcp_blocks(machine, tips, joints, origin, pass_index, src, counts, b0, b1)
        b0 = b1


def _check_tcp_blocks(machine, tips, joints, origin, pass_index, src, counts, b0, b1) -> None:
    n = counts[b0:b1]
    block = np.repeat(np.arange(b0, b1), n)
    first = np.repeat(np.cumsum(n) - n, n)
    s = (np.arange(block.size) - first) / (counts[block] - 1.0)
    p = tips[block] + s[:, None] * (tips[block + 1] - tips[block])
    a = joints[block, 3] + s * (joints[block + 1, 3] - joints[block, 3])
    c = joints[block, 4] + s * (joints[block + 1, 4] - joints[block, 4])
    q = joints_from_angles(machine, p, a, c, origin)
    ok = within_limits(machine, q)
    if ok.all():
        return
    bad = np.flatnonzero(~ok)
    i = int(block[bad[0]])
    inside = bad[block[bad] == i]
    # the worst pose of that block for the first axis it breaks
    for k in range(5):
        lo, hi = machine.lower[k] - LIMIT_EPS, machine.upper[k] + LIMIT_EPS
        if np.any((q[inside, k] < lo) | (q[inside, k] > hi)):
            break
    over = np.maximum(q[inside, k] - machine.upper[k], machine.lower[k] - q[inside, k])
    worst = q[inside[int(np.argmax(over))]]
    raise UnsafeError(
        f"pass {pass_index}, point {int(src[i + 1])}: {limit_violation(machine, worst)} "
        "between CL points (TCP block)"
    )


def _summary(machine, motion: Motion, passes, segments, cl_points) -> dict:
    a_all, c_all, t_total, t_cut = [], [], 0.0, 0.0
    for step in motion.steps:
        if isinstance(step, Cut):
            a_all.append(step.joints[:, 3])
            c_all.append(step.joints[:, 4])
            t_cut += float(step.times.sum())
        elif isinstance(step, Move):
            t_total += step.time
            if step.joints is not None and np.isfinite(step.joints[3]):
                a_all.append(step.joints[3:4])
                c_all.append(step.joints[4:5])
    a = np.degrees(np.concatenate(a_all))
    c = np.degrees(np.concatenate(c_all))
    return {
        "passes": passes,
        "segments": segments,
        "links": segments - 1,
        "cl_points": cl_points,
        "a_range": [round(float(a.min()), 4), round(float(a.max()), 4)],
        "c_range": [round(float(c.min()), 4), round(float(c.max()), 4)],
        "time_min": round(t_total + t_cut, 4),
        "cut_time_min": round(t_cut, 4),
        "part_origin": [round(float(x), 4) + 0.0 for x in motion.part_origin],
        "tcp": motion.options.tcp,
    }
