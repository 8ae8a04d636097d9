"""How high the scene reaches under the tool while a link turns or traverses.

During a high link the tool stands vertical in the machine frame. These sweeps
give the formula Z the tip must stay above: `box_sweep` over the corners of the
clearance box, `rotation_sweep` while A and C turn with the tool's XY held, and
`traverse_sweep` along a straight XY move at fixed A and C, both of the latter
against the scene's samples (`machine.setup.ClearancePoints`) and the tool's
radius profile. Cell culling (`geometry.cells.Cells`) skips the samples that
cannot come near the tool; the answers are those of a sweep over every sample,
to the bit. The frames and the formula/program signs are `docs/conventions.md`'s.
"""

from __future__ import annotations

import math

import numpy as np

from sculptcam.machine.kinematics import joints_from_angles
from sculptcam.machine.spec import Machine


def box_corners(box) -> np.ndarray:
    """The eight corners of a box.

    Parameters
    ----------
    box : (2, 3) float, mm: min and max corners

    Returns
    -------
    (8, 3) float, mm
    """
    box = np.asarray(box, dtype=float)
    idx = np.array([[i, j, k] for i in (0, 1) for j in (0, 1) for k in (0, 1)])
    return np.stack([box[idx[:, 0], 0], box[idx[:, 1], 1], box[idx[:, 2], 2]], -1)


def formula_z(machine: Machine, joints) -> np.ndarray:
    """Formula (upward) Z of program joints.

    Parameters
    ----------
    joints : (..., 5) float, program joints (mm, rad)

    Returns
    -------
    (...,) float, mm, Z times the Z axis's direction
    """
    return np.asarray(joints)[..., 2] * machine.directions[2]


#: rad, largest rotary step between the poses `rotation_sweep` samples (≤ 1°)
LINK_STEP = math.radians(0.5)
#: point-poses transformed at once in the link sweeps (memory bound)
LINK_CHUNK = 2_000_000


def box_sweep(machine, corners, origin, q_from, q_to) -> float:
    """Formula Z of the highest clearance-box corner swept through a reorientation.

    Parameters
    ----------
    corners : (8, 3) float, mm, part frame (`box_corners`)
    origin : (3,) float, mm, W: the part origin in the table frame at A = C = 0
    q_from, q_to : (5,) float, program joints whose A, C the turn goes between,
        sampled at least every degree

    Returns
    -------
    float, mm
    """
    span = max(abs(q_to[3] - q_from[3]), abs(q_to[4] - q_from[4]))
    steps = int(math.ceil(math.degrees(span))) + 1
    s = np.linspace(0.0, 1.0, steps + 1)[:, None]
    a = q_from[3] + s * (q_to[3] - q_from[3])
    c = q_from[4] + s * (q_to[4] - q_from[4])
    j = joints_from_angles(machine, corners[None, :, :], a, c, origin)
    return float(formula_z(machine, j).max())


def _segment_distance(xy, p0, p1) -> np.ndarray:
    """XY distance of points from the segment p0 → p1.

    Parameters
    ----------
    xy : (..., 2) float, mm
    p0, p1 : (2,) float, mm

    Returns
    -------
    (...,) float, mm
    """
    d = p1 - p0
    dd = float(d @ d)
    if dd <= 0.0:
        return np.linalg.norm(xy - p0, axis=-1)
    t = np.clip(((xy - p0) @ d) / dd, 0.0, 1.0)
    return np.linalg.norm(xy - (p0 + t[..., None] * d), axis=-1)


def _profile_height(profile, dist, pad) -> np.ndarray:
    """h(d): how far above the tip the lowest part of the tool wider than d − pad starts.

    Parameters
    ----------
    profile : ((z0, radius), ...) float, mm, from the tip up
        (`machine.setup.ClearancePoints.profile`)
    dist : (...,) float, mm, distances d from the tool axis
    pad : float or (...,) float, mm

    Returns
    -------
    (...,) float, mm; inf where no part of the tool is that wide
    """
    h = np.full(np.shape(dist), np.inf)
    for z0, radius in profile:
        h = np.where(radius > dist - pad, np.minimum(h, z0), h)
    return h


#: mm, slack on the cell bounds of the link sweeps (`geometry.cells.Cells`): far
#: above the rounding of the coordinates compared, far below anything a link height notices
CULL_EPS = 1e-6
#: poses whose points `rotation_sweep` computes together (at least 2, see there)
SWEEP_GROUP = 8


def _rotation_poses(machine, q_from, da, dc, s):
    """Formula rotations and shifts of the table at poses ``s`` ∈ [0, 1] of a turn.

    A table point at ``rel`` from the C centre is at machine ``rot @ rel + shift``
    (formula coordinates): Rx(a) Rz(c) rel + r + d − Rx(a) d, with A and C moving
    joint-linearly from ``q_from``'s by ``da``, ``dc`` (program radians).

    Parameters
    ----------
    q_from : (5,) float, program joints where the turn starts
    da, dc : float, rad, the turn's program ΔA and ΔC
    s : (poses,) float, fractions of the turn

    Returns
    -------
    rot : (poses, 3, 3) float
    shift : (poses, 3) float, mm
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
    """[start, stop) pose ranges: chunks of ``per`` poses cut in pieces of ``size``.

    Returns
    -------
    (groups, 2) int

    Notes
    -----
    A piece has at least two poses unless its chunk has one: a matrix product
    gives every entry the same bits for any choice of its rows and columns,
    but only while there are at least two of each (one column is another BLAS
    routine). So `rotation_sweep`'s values are those of a plain sweep over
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
    """Point indices (k,) int for a matrix product: one row alone is repeated (`_pose_groups`)."""
    return np.r_[rows, rows] if len(rows) == 1 else rows


def rotation_sweep(machine, scene, origin, xy, q_from, q_to, known_xy=True) -> float:
    """Formula Z (mm) of the highest scene point that can reach the tool while A, C turn.

    Parameters
    ----------
    scene : `machine.setup.ClearancePoints`, part frame
    origin : (3,) float, mm, W: the part origin in the table frame at A = C = 0
    xy : (2,) float, mm, program XY of the tool axis
    q_from, q_to : (5,) float, program joints whose A, C the turn goes between
    known_xy : bool, False where XY is unknown (the program's first link)

    Returns
    -------
    float, mm; -inf when no sample can reach the tool

    Notes
    -----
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
        rel, mu = turn_motion(machine, pts, origin, step)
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
        rr, mu = turn_motion(machine, pts[rows], origin, step)
        rt, sh = rot[g0:g1], shift[g0:g1]
        z = rr @ rt[:, 2, :].T + sh[:, 2]  # (points, poses)
        pad = np.broadcast_to((sigma + mu)[:, None], z.shape)
        x = rr @ rt[:, 0, :].T + (sh[:, 0] - tool[0])
        y = rr @ rt[:, 1, :].T + (sh[:, 1] - tool[1])
        near = x * x + y * y < (rho + pad) ** 2
        if not near.any():
            continue
        # only the parts of the tool wider than dist − pad reach the point; the
        # lowest of them starts h above the tip (`traverse_sweep`)
        zn, pn = z[near], pad[near]
        h = _profile_height(profile, np.sqrt(x[near] ** 2 + y[near] ** 2), pn)
        best = max(best, float((zn + pn - h).max()))
    return best


def _turn(machine, q_from, q_to):
    """The poses `rotation_sweep` samples of a turn from ``q_from``'s A, C to ``q_to``'s.

    Returns
    -------
    step : float, rad, (|ΔA| + |ΔC|) / n: a point ρ_p from the rotary centres
        moves at most step · ρ_p between two of the n + 1 poses
    rot : (n + 1, 3, 3) float, the poses' rotations (`_rotation_poses`)
    shift : (n + 1, 3) float, mm, their shifts
    """
    da, dc = float(q_to[3] - q_from[3]), float(q_to[4] - q_from[4])
    n = max(1, int(math.ceil(max(abs(da), abs(dc)) / LINK_STEP - 1e-9)))
    rot, shift = _rotation_poses(machine, q_from, da, dc, np.linspace(0.0, 1.0, n + 1))
    return (abs(da) + abs(dc)) / n, rot, shift


def turn_motion(machine, points, origin, step):
    """Scene points in the table frame from the C centre, and their motion.

    Parameters
    ----------
    points : (m, 3) float, mm, part frame
    origin : (3,) float, mm, W
    step : float, rad, the turn between two poses (`_turn`)

    Returns
    -------
    rel : (m, 3) float, mm, the points from the C centre r
    mu : (m,) float, mm, step · (|rel| + |d|): the most each point moves
        between two poses of a turn
    """
    r = np.asarray(machine.rot_point, dtype=float)
    d = np.array([0.0, machine.y_offset, machine.z_offset])
    rel = points + np.asarray(origin, dtype=float) - r
    reach = np.linalg.norm(rel, axis=1) + float(np.linalg.norm(d))
    return rel, step * reach


def _rotation_bounds(machine, scene, origin, xy, step, rot, shift) -> np.ndarray:
    """The most a sample of each cell needs at each pose of a turn.

    Parameters
    ----------
    scene : `machine.setup.ClearancePoints`, part frame
    origin : (3,) float, mm, W
    xy : (2,) float, mm, program XY of the tool axis
    step, rot, shift : the turn's poses (`_turn`)

    Returns
    -------
    (cells, poses) float, mm; -inf where no sample of the cell can be near

    Notes
    -----
    A sample p of cell k (``scene.cells``: centre c, radius R) at pose i counts
    in `rotation_sweep` with z_p + σ + μ_p − h(d_p) where d_p < ρ + σ + μ_p, d_p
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


#: cells `traverse_sweep` computes first (the batches double after)
TRAVERSE_BATCH = 8


def traverse_sweep(machine, scene, origin, q, xy0, xy1) -> float:
    """Formula Z (mm) the tip must be above for the tool to move from ``xy0`` to ``xy1``.

    Parameters
    ----------
    scene : `machine.setup.ClearancePoints`, part frame
    origin : (3,) float, mm, W
    q : (5,) float, program joints whose A, C the traverse is at
    xy0, xy1 : (2,) float, mm, program XY of the traverse's ends

    Returns
    -------
    float, mm; -inf when no sample is near the traverse

    Notes
    -----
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
            z = formula_z(machine, j)[near]
            need = z + sigma - _profile_height(profile, dist[near], sigma)
            best = max(best, float(need.max()))
    return best


def _traverse_bounds(machine, scene, profile, origin, q, p0, p1) -> np.ndarray:
    """The most a sample of each cell needs on a traverse (`traverse_sweep`).

    Parameters
    ----------
    scene : `machine.setup.ClearancePoints`, the samples used (the fine ones)
    profile : ((z0, radius), ...) float, mm, the tool's radius profile
    origin : (3,) float, mm, W
    q : (5,) float, program joints whose A, C the traverse is at
    p0, p1 : (2,) float, mm, formula XY of the traverse's ends

    Returns
    -------
    (cells,) float, mm; -inf where no sample of the cell can be near

    Notes
    -----
    A cell (centre c, radius R) at machine XY distance d_c from the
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
    top = formula_z(machine, jc) + grow + sigma - _profile_height(profile, dist - grow, sigma)
    return np.where(dist < rho + sigma + grow, top, -np.inf)
