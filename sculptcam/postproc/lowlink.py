"""The low link's clearance test: a short joint move between two lifted postures.

A low link retracts along the tool axis by a lift over the end of one pass,
makes one joint-linear move to the same lift over the start of the next and
approaches along the new axis (`links.plan_link` decides when). The tool leans
during the move, so the check is not a height: `low_link_clear` tests the
tool's radius profile, grown by the motion between checked poses and the
sample spacing, against the scene's dense samples at every pose, and looks a
second time, denser still, where samples came within that pad
(`machine.setup.SurfaceGrid.refine`, `refine_meshes`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from sculptcam.geometry.scene import sample_margin
from sculptcam.machine.kinematics import joints_from_angles
from sculptcam.machine.spec import Machine
from sculptcam.postproc.sweeps import CULL_EPS, LINK_CHUNK, turn_motion

#: mm, most a scene point moves relative to the tool between the poses `low_link_clear` checks
LOW_LINK_STEP = 0.25
#: poses `low_link_clear` tests together against the samples of the cells near them
LOW_LINK_GROUP = 16
#: poses whose cells `low_link_clear` tests at once
LOW_LINK_BLOCK = 128
#: mm, most a dense sample moves relative to the tool between the poses `_dense_clear` checks
LOW_LINK_FINE_STEP = 0.05


@dataclass(frozen=True)
class _Move:
    """The low link's joint move and the tool that makes it.

    Attributes
    ----------
    machine : Machine
    origin : (3,) float, mm, W: the part origin in the table frame at A = C = 0
    profile : ((z0, radius), ...) float, mm, the tool's radius from height z0
        along the axis up to the next entry, the last without end (the spindle)
    a, b : (5,) float, program joints (mm, rad) of the move's ends, lifted
    air : float, mm, the gap the move keeps to the surface (`low_link_clear`);
        the culls (`_near`, `_batches`) pad every sample by it
    """

    machine: Machine
    origin: np.ndarray
    profile: tuple
    a: np.ndarray
    b: np.ndarray
    air: float = 0.0


def low_link_clear(machine, scene, origin, q_from, q_to, clearance, air: float = 0.0) -> bool:
    """Whether the tool clears the scene on a low link.

    Parameters
    ----------
    machine : Machine
    scene : `machine.setup.ClearancePoints`, part frame
    origin : (3,) float, mm, W
    q_from, q_to : (5,) float, program joints (mm, rad): the end of one pass and
        the start of the next
    clearance : float, mm, the lift along the tool axis at both ends
    air : float, mm: the gap the tool keeps to the surface during the move, on top
        of the sampling margins (the tool's profile grown by it on every side);
        the obstacles' samples keep only the margins. Where the scene has no
        surface grid (``scene.grid`` None) every sample keeps it

    Returns
    -------
    bool

    Notes
    -----
    The low link: retract along the tool axis by ``clearance`` over q_from, one
    joint-linear move to ``clearance`` over q_to, approach along the axis. The
    tool is the ρ-column from the tip upward (`machine.setup.ClearancePoints`):
    the retract and the approach stay in the columns of the cutting postures,
    free at a feasible posture. The move is sampled at poses between which no
    scene point moves more than LOW_LINK_STEP relative to the tool (tool travel
    + (|ΔA| + |ΔC|) × the point's distance from the rotary centres, as in
    `sweeps.rotation_sweep`); each pose tests the tool — its radius profile
    (``scene.profile``, the spindle going on above the holder) grown by that
    motion and the sample spacing, the largest radius within that distance
    along the axis — against the scene's dense samples (``scene.fine``), culled
    to those that can come that near at all.

    Culling (the same verdict as testing every sample at every pose): only the
    samples and poses `_batches` yields are tested, a batch at a time (a link
    that hits usually does so early).

    The air gap is for the surface only: a pass not cut yet has its finishing
    allowance standing above the design surface the samples are on, and a
    rapid must stay out of it; an obstacle is where its mesh is.
    """
    profile = scene.profile or ((0.0, float(scene.radius)),)
    scene = scene.fine if scene.fine is not None else scene
    sign = np.asarray(machine.directions, dtype=float)
    a = np.array(q_from, dtype=float)
    b = np.array(q_to, dtype=float)
    a[2] += clearance * sign[2]
    b[2] += clearance * sign[2]
    move = _Move(machine, origin, profile, a, b, float(air))
    sigma = float(scene.spacing)
    grid = scene.grid
    n_grid = grid.n * grid.n if grid is not None else len(scene.points)

    def gap(rows):  # the air each sample keeps: the surface grid's, not the meshes'
        return np.where(rows < n_grid, move.air, 0.0)

    surface_hits, at_hit = [], []
    for at, q, rows, mu, n in _batches(move, scene):
        touch = _touch(move, q, scene.points[rows], sigma + mu + gap(rows))
        if touch.any():
            if grid is None:
                return False  # no finer sampling to look with
            hit = rows[touch.any(axis=0)]
            if _touch(move, q, scene.points[hit], gap(hit)).any():
                return False  # a scene point itself inside the tool (and its air) at a pose
            surface_hits.append(hit)
            at_hit.append(at[touch.any(axis=1)] / n)  # fractions of the move
            step = 1.0 / n  # between two of the n + 1 poses
    if not surface_hits:
        return True
    hits = np.unique(np.concatenate(surface_hits))
    on_surface = hits[hits < n_grid]
    dense, sigma_d = grid.refine(on_surface) if len(on_surface) else (np.zeros((0, 3)), 0.0)
    air = np.full(len(dense), move.air)
    on_mesh = scene.points[hits[hits >= n_grid]]
    if len(on_mesh):
        fine = LOW_LINK_FINE_STEP * 2.0
        near_mesh = grid.refine_meshes(on_mesh, sigma, fine)
        dense = np.vstack([dense, near_mesh])
        air = np.r_[air, np.zeros(len(near_mesh))]
        sigma_d = max(sigma_d, sample_margin(fine))
    # a sample that cleared at a pose clears every scene point within σ of it from
    # the pose before to the pose after (`_batches`' n + 1 poses): look again only
    # around the other poses
    frac = np.unique(np.concatenate(at_hit))
    spans = np.column_stack([np.maximum(frac - step, 0.0), np.minimum(frac + step, 1.0)])
    return _dense_clear(move, dense, sigma_d, spans, air)


def _dense_clear(move: _Move, pts, sigma: float, spans=None, air=0.0) -> bool:
    """The low link's second look where samples came within σ + μ of the tool.

    Parameters
    ----------
    move : _Move
    pts : (m, 3) float, mm, part frame: the surface's grid cells around those
        samples sampled densely (`machine.setup.SurfaceGrid.refine`), and the
        mesh faces near them (`SurfaceGrid.refine_meshes`: every mesh point
        within σ of such a sample is within the fine margin of a fine sample)
    sigma : float, mm, the dense spacing: every scene point there is within it
        of a dense sample
    spans : (k, 2) float or None, the fractions of the move to look at (default
        all of it)
    air : (m,) float or float, mm, the gap each point keeps (`low_link_clear`)

    Returns
    -------
    bool

    Notes
    -----
    The poses are `LOW_LINK_FINE_STEP` apart, the tool grown by ``sigma`` plus
    that motion and the point's air. Every other scene point is within σ of a sample that cleared
    with σ. (Under the chair seat's arch the cutter's flank runs 0.49 mm from
    the arch's leg at a 49° lean: the 0.58 mm mesh margin alone refuses every
    low link there, and no high route fits the Z travel.)
    """
    if not len(pts):
        return True
    if spans is None:
        spans = np.array([[0.0, 1.0]])
    a, b = move.a, move.b
    travel, turn = _link_motion(a, b)
    _, reach = turn_motion(move.machine, pts, move.origin, 1.0)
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
        if _touch(move, q, pts, sigma + mu + air).any():
            return False
    return True


def _batches(move: _Move, scene):
    """The poses and samples `low_link_clear` tests, in batches.

    Parameters
    ----------
    move : _Move
    scene : `machine.setup.ClearancePoints`, the samples used (the fine ones)

    Yields
    ------
    at : (poses,) int, the poses' numbers (0 … n, of n + 1 from ``move.a`` to ``move.b``)
    q : (poses, 5) float, their program joints
    rows : (points,) int, indices of the samples (``scene.points``) to test there
    mu : (points,) float, mm, those samples' motion between poses
    n : int, the move's last pose number

    Notes
    -----
    First the samples that can come near the tool at all (`_near`); they set
    the poses (no sample moves more than LOW_LINK_STEP between two). Then,
    LOW_LINK_BLOCK poses at a time, the cells (``scene.cells``, centre and
    radius R) of those samples that can touch the tool at each pose: a sample
    within R of the centre (a rigid motion), with μ_k ≥ μ_p, touches only if
    the centre does with R added to the pad σ + μ_k, against the widest part of
    the tool within that pad along the axis. R is grown by CULL_EPS for the
    rounding.
    """
    machine, origin, profile, a, b = move.machine, move.origin, move.profile, move.a, move.b
    sign = np.asarray(machine.directions, dtype=float)
    sigma = float(scene.spacing) + move.air
    idx, reach, travel, turn = _near(move, scene)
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
        j = machine_points(machine, origin, sub.centre, q)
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
    """Poses after the first of a joint move so that no point moves more than ``step`` mm.

    ``travel`` mm and ``turn`` rad are the move's (`_link_motion`); ``reach``
    (m,) float, mm, the points' distances from the rotary centres.
    """
    return max(1, int(math.ceil((travel + turn * float(np.max(reach))) / step)))


def _near(move: _Move, scene):
    """The samples that can come near the low link's tool at all (`_batches`).

    Those within their whole motion (+ ρ + σ) of the tool column at ``move.a``.
    By cells first (centre c, radius R; a sample's distance from the rotary
    centres is within R of the centre's): a cell whose every sample is surely in
    (by CULL_EPS) is taken whole, one whose every sample is surely out is
    dropped, and the samples of the cells left are tested one by one.

    Returns
    -------
    idx : (m,) int, ascending, indices of the samples (``scene.points``)
    reach : (m,) float, mm, their distance from the rotary centres (|p + W − r| + |d|)
    travel : float, mm, the tool's travel
    turn : float, rad, |ΔA| + |ΔC|
    """
    machine, a, b = move.machine, move.a, move.b
    sign = np.asarray(machine.directions, dtype=float)
    sigma, rho = float(scene.spacing) + move.air, float(scene.radius)
    r = np.asarray(machine.rot_point, dtype=float)
    d = float(np.linalg.norm([0.0, machine.y_offset, machine.z_offset]))
    origin = np.asarray(move.origin, dtype=float)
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


def machine_points(machine, origin, pts, q) -> np.ndarray:
    """Formula machine coordinates of part-frame points at each pose's A and C.

    Parameters
    ----------
    machine : Machine
    origin : (3,) float, mm, W
    pts : (points, 3) float, mm, part frame
    q : (poses, 5) float, program joints (only A and C are read)

    Returns
    -------
    (poses, points, 3) float, mm: where each point is in the machine frame (the
    formulas' signs, as `machine.kinematics.joints_from_angles` times the
    directions) with the table at that pose's A and C

    Notes
    -----
    The same rigid motion as `joints_from_angles`, written as one rotation
    Rx(A) Rz(C) per pose and a matrix product over the points: the sines and
    cosines are taken once per pose, not once per (pose, point). Equal to
    `joints_from_angles` to rounding (about 1e-13 mm).
    """
    rot, shift = _rotations(machine, np.asarray(q, dtype=float).reshape(-1, 5))
    r = np.asarray(machine.rot_point, dtype=float)
    rel = np.asarray(pts, dtype=float) + np.asarray(origin, dtype=float) - r
    return np.matmul(rel[None], rot.transpose(0, 2, 1)) + shift[:, None, :]


def _rotations(machine, q):
    """Each pose's rigid motion of the table: (poses, 3, 3) Rx(A) Rz(C) and (poses, 3) shift.

    A point p (part frame) is at ``rot @ (p + W − r) + shift`` in formula machine
    coordinates, r the C centre and d the A centre's offset from it:
    ``shift = r + d − Rx(A) d`` (`machine.kinematics.joints_from_angles`).
    """
    sign = np.asarray(machine.directions, dtype=float)
    a = q[:, 3] * sign[3]
    c = q[:, 4] * sign[4]
    r = np.asarray(machine.rot_point, dtype=float)
    d = np.array([0.0, machine.y_offset, machine.z_offset])
    ca, sa, cc, sc = np.cos(a), np.sin(a), np.cos(c), np.sin(c)
    zero, one = np.zeros_like(a), np.ones_like(a)
    rx = np.stack([one, zero, zero, zero, ca, -sa, zero, sa, ca], -1).reshape(-1, 3, 3)
    rz = np.stack([cc, -sc, zero, sc, cc, zero, zero, zero, one], -1).reshape(-1, 3, 3)
    return np.ascontiguousarray(rx @ rz), np.ascontiguousarray(r + d - rx @ d)


def _touch(move: _Move, q, pts, pad) -> np.ndarray:
    """Which sample touches the tool, grown by ``pad``, at which pose.

    Parameters
    ----------
    move : _Move (its machine, origin and profile)
    q : (poses, 5) float, program joints
    pts : (points, 3) float, mm, part frame
    pad : (points,) float or float, mm, σ + μ (+ air): the spacing plus each
        sample's motion between poses (`low_link_clear`)

    Returns
    -------
    (poses, points) bool

    Notes
    -----
    Compiled (`_touch_kernel`); `_touch_numpy` is the same test in numpy, the
    reference the tests compare it with.
    """
    rel, rot, shift, tool, z0, z1, radius, pad = _touch_inputs(move, q, pts, pad)
    out = np.empty((len(rot), len(rel)), dtype=np.bool_)
    if out.size:
        _touch_kernel(rel, rot, shift, tool, z0, z1, radius, pad, out)
    return out


def _touch_inputs(move: _Move, q, pts, pad):
    """The arrays `_touch_kernel` reads: the points about the C centre, each pose's
    rotation and shift (`machine_points`), the tool tips (formula machine
    coordinates), the profile's bands and the pads."""
    machine, profile = move.machine, move.profile
    sign = np.asarray(machine.directions, dtype=float)
    q = np.asarray(q, dtype=float).reshape(-1, 5)
    pts = np.asarray(pts, dtype=float).reshape(-1, 3)
    rot, shift = _rotations(machine, q)
    r = np.asarray(machine.rot_point, dtype=float)
    rel = np.ascontiguousarray(pts + np.asarray(move.origin, dtype=float) - r)
    tool = np.ascontiguousarray(q[:, :3] * sign[:3])
    z0 = np.array([z for z, _ in profile], dtype=float)
    z1 = np.array([z for z, _ in profile[1:]] + [math.inf], dtype=float)
    radius = np.array([rad for _, rad in profile], dtype=float)
    pad = np.ascontiguousarray(np.broadcast_to(np.asarray(pad, dtype=float), len(rel)))
    return rel, rot, shift, tool, z0, z1, radius, pad


@njit(cache=True, error_model="numpy")
def _touch_kernel(rel, rot, shift, tool, z0, z1, radius, pad, out):  # pragma: no cover - numba
    """`_touch`'s test, compiled: ``out[p, i]`` whether point i touches the tool at pose p.

    The point's machine position is ``rot[p] @ rel[i] + shift[p]``; it touches
    when it is no more than its pad below the tip and within the pad of the
    widest profile band that reaches within the pad of its height along the
    axis (the same comparisons as `_touch_numpy`).
    """
    n_pose, n_pt = out.shape
    n_band = len(z0)
    for p in range(n_pose):
        m = rot[p]
        tx, ty, tz = tool[p, 0], tool[p, 1], tool[p, 2]
        sx, sy, sz = shift[p, 0], shift[p, 1], shift[p, 2]
        for i in range(n_pt):
            x, y, z = rel[i, 0], rel[i, 1], rel[i, 2]
            pd = pad[i]
            dz = m[2, 0] * x + m[2, 1] * y + m[2, 2] * z + sz - tz
            if dz < -pd:
                out[p, i] = False
                continue
            dx = m[0, 0] * x + m[0, 1] * y + m[0, 2] * z + sx - tx
            dy = m[1, 0] * x + m[1, 1] * y + m[1, 2] * z + sy - ty
            rad = 0.0
            for k in range(n_band):
                if dz + pd >= z0[k] and dz - pd < z1[k] and radius[k] > rad:
                    rad = radius[k]
            out[p, i] = dx * dx + dy * dy < (rad + pd) * (rad + pd)


def _touch_numpy(move: _Move, q, pts, pad) -> np.ndarray:
    """`_touch` in numpy (the reference of the compiled kernel)."""
    rel, rot, shift, tool, z0, z1, radius, pad = _touch_inputs(move, q, pts, pad)
    j = np.matmul(rel[None], rot.transpose(0, 2, 1)) + shift[:, None, :]
    dx, dy = j[..., 0] - tool[:, :1], j[..., 1] - tool[:, 1:2]
    dz = j[..., 2] - tool[:, 2:3]
    rad = np.zeros(dz.shape)
    for lo, hi, width in zip(z0, z1, radius, strict=True):
        over = (dz + pad >= lo) & (dz - pad < hi)
        rad = np.where(over, np.maximum(rad, width), rad)
    return (dx * dx + dy * dy < (rad + pad) ** 2) & (dz >= -pad)
