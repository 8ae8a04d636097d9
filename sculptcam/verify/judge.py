"""Judge a program by re-simulating it.

``verify_program(text, part, machine, settings)`` reads the G-code (our reader, or LinuxCNC's
``rs274``), interpolates every move the way the controller does
(`check.interpolate`), cuts a blade grid on the design surface with the
resulting poses (`simulate.simulate`), checks the holder against the part and
the whole tool (cutter body, holder) against every obstacle over all moves,
links and rapids included (`collide.segment_collisions`), checks the machine
(`check.machine_check`) and returns the report dict and the arrays behind it.
It uses the part (`Part`: the design surface, the cutter, the tool with its
holder and spindle, the obstacles, the setup) and the machine, never the planner:
any program for that machine can be checked, hand-edited or not.

Choices (documented here and in the report's ``settings``):

* **Blade spacing.** `simulate.grid_spacing(cutter, h)` is the spacing that
  reads a cusp of height h to within h/10 (with the sharpest profile, r_f).
  On a whole part that is often millions of blades (chair seat: 0.027 mm,
  31 M), so the coarse grid is capped at ``max_blades`` (120 000): its spacing is
  ``max(grid_spacing, √(area / max_blades))`` along the surface (u and v
  counts from the arc lengths of the parameter lines). The coarse grid gives
  the map, the 99th percentile and the uncut area. Then *refinement*: around
  the ``refine`` highest local maxima of the coarse heights and the
  ``refine`` deepest local minima below ``gouge_tol / 2``, a patch of ±1
  coarse cell is re-sampled at ``grid_spacing`` and simulated again; the
  maximum scallop and the gouge depth are the extremes over both grids.
  A ridge or a dip narrower than the coarse spacing that lies away from
  every refined extreme can still be under-read: the report states the coarse
  spacing as ``blade_spacing_mm``.
* **Blades** run from ``below`` under the surface (deepest gouge measured) to
  the stock allowance ``stock`` above it (height of an uncut blade).
* **Sub-steps.** Every move is cut into ``ceil(D / Δs)`` sub-steps, with D
  `check.move_reach`'s bound on how far any point of the cutting part moves
  (reach ``hypot(L, R)``) and ``Δs`` = `simulate.substep_length` for an
  error ``eps = h / 10`` with the cusp-flank rule (tool section r_f − h; ``2 eps``
  for a flat end), κ_max the largest |κ| of the surface on the blade grid.
* **Collisions.** The tool is `Part.tool`: the holder continued upward
  by the spindle (as wide as the holder's top, reaching across the scene).
  Part: the holder and spindle (there is no separate non-cutting shank:
  the whole 0…L counts as cutting, and a flank that touches the part is a
  gouge in the simulation) against the coarse blade points. Obstacles: the
  cutter body from the tip, the holder and the spindle against points of the obstacle
  meshes (`collide.mesh_surface_points`, ``obstacle_spacing``). Each move is
  sampled with ``collision_tol`` (`collide.segment_collisions`), and any
  sample within ``collision_tol`` of touching counts (the holder is never
  allowed to touch). ``collisions`` counts distinct (block, tool part, object)
  triples. The collision poses are interpolated like the machine with at most
  ``COLLISION_STEP`` of tool-point motion between them (the check samples finer
  itself), and each object is checked only along runs of moves that can reach
  its bounding box.
* **Pose culling.** The cut simulation gets only the poses whose tip lies
  within ``hypot(L, R)`` plus the blade length of the blades' bounding box:
  the others cannot touch a blade (high rapids, retracts).
* **Limits first.** Before anything is sub-stepped, every block is checked
  against the axis limits (`check.block_limit_violations`: block ends, and TCP
  moves at bounded samples), with Z at the spindle's gauge line
  (the tip's Z plus ``tool_length``) where the machine file's limits hold for
  it (``limits_at: gauge_line``, `Machine.limit_offset`). A program that leaves
  them is judged at once: the report names the first violating line, and the
  cut simulation and the collision check are skipped (``simulated: false``), so
  no absurd coordinate can make the sub-steps allocate without bound.

**Safe** means every check holds: no axis-limit violation, no gouge beyond
``gouge_tol``, a remaining height of at most h (``scallop``) everywhere on the
blade grids (an untouched blade stands at the stock height, so uncut surface
fails it too), no collision, and a program that ends with M2/M30 or ``%``.
Each failed check is one line of ``problems``.
"""

from __future__ import annotations

import math
import re
import shutil
import time
from dataclasses import asdict, dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from sculptcam.cutsim import simulate as sim
from sculptcam.errors import InputError
from sculptcam.geometry.cutter import Cutter
from sculptcam.geometry.frames import local_geometry
from sculptcam.verify import check
from sculptcam.verify.collide import (
    SHANK,
    mesh_surface_points,
    part_name,
    point_tree,
    segment_collisions,
    segment_samples,
)

#: gouge depth beyond which a program is unsafe (mm), the issue's 0.005 mm
GOUGE_TOL = 0.005
#: blade cap of the coarse grid: ~15 s of simulation on a chair-seat raster
#: (0.43 mm spacing there; 100 k blades measured 12.9 s with 92 k cutting poses)
MAX_BLADES = 120_000
#: fine points per patch side at most (a patch spans two coarse cells)
MAX_PATCH = 41
#: fewest coarse blades for which the collision check runs in a forked worker
#: while the cut simulation runs here (`verify_program`)
BACKGROUND_BLADES = 20_000
#: largest motion of any tool point between the poses handed to the collision
#: check (mm); it samples finer itself (``collision_tol``), the machine's joint
#: interpolation between such poses differs from their lerp/slerp by < 0.01 mm
COLLISION_STEP = 1.0
#: motion rs274 would interpolate itself (arcs, canned cycles, probing): refused
#: with its program line before rs274 runs (our own reader refuses it by itself)
_UNSUPPORTED = re.compile(r"\bG0*(2|3|5|5\.1|5\.2|12|13|33|38\.\d|73|76|8[1-9])(?![0-9.])")


@dataclass(frozen=True)
class VerifySettings:
    """How a program is judged (mm). See the module docstring for each choice.

    ``spacing`` overrides the coarse blade spacing (None: `grid_spacing`, capped
    at ``max_blades``); ``substep_eps`` the sub-step error (None: h / 10);
    ``tool_length`` the tool length (mm, gauge line to tip: the tool table's),
    for the Z limits of the spindle's gauge line on a machine whose limits hold
    there (0: the limits apply to the tip).
    """

    scallop: float
    gouge_tol: float = GOUGE_TOL
    max_blades: int = MAX_BLADES
    stock: float = 0.5
    below: float = 1.0
    refine: int = 64
    collision_tol: float = 0.05
    obstacle_spacing: float = 0.5
    spacing: float | None = None
    substep_eps: float | None = None
    tool_length: float = 0.0

    @classmethod
    def for_scallop(cls, h: float, **overrides) -> VerifySettings:
        """The settings for a scallop height h (mm): the stock allowance max(0.5, 5 h)."""
        base = cls(scallop=float(h), stock=max(0.5, 5.0 * float(h)))
        return cls(**{**asdict(base), **overrides})

    @property
    def eps(self) -> float:
        """Allowed discretisation error of the pose sub-steps (default h / 10), mm."""
        return self.substep_eps if self.substep_eps is not None else self.scallop / 10.0


@dataclass(frozen=True)
class Verification:
    """A verify result: the report and the arrays behind it (for the pictures).

    report : dict, JSON-ready (see `sculptcam.verify.report`)
    blades : BladeGrid, the coarse grid (u-major, ``grid`` = (nu, nv))
    remaining : (n,) float, mm, remaining height per coarse blade (the stock
        height everywhere when the simulation was skipped)
    grid : (nu, nv)
    fine_points, fine_remaining : (f, 3), (f,) the refined patches
    moves : ProgramMoves
    poses : check.Poses (the block end poses only when the simulation was skipped)
    problems : list of str, one line per reason the program is unsafe
    """

    report: dict
    blades: sim.BladeGrid
    remaining: np.ndarray
    grid: tuple[int, int]
    fine_points: np.ndarray
    fine_remaining: np.ndarray
    moves: object
    poses: check.Poses
    problems: list = field(default_factory=list)

    @property
    def safe(self) -> bool:
        """Every check holds (see the module docstring)."""
        return not self.problems


# --------------------------------------------------------------------------
# reading


@dataclass(frozen=True)
class Part:
    """What a program is judged against, in the part frame.

    surface : NurbsSurface, the design surface
    sign : float, ±1, the normal's side (`geometry.frames.normal_sign`)
    domain : ((s0, s1), (t0, t1)), the machined rectangle, normalised
    cutter : Cutter, the cutter and holder as the job names them
    tool : Cutter, ``cutter`` with the spindle above its holder (`Cutter.with_spindle`)
    obstacles : tuple of (name, trimesh.Trimesh), every obstacle mesh
    origin : (3,) float, mm, W: the part origin in the table frame, for a program
        that does not state its own ``(PART_ORIGIN …)``
    """

    surface: object
    sign: float
    domain: tuple
    cutter: Cutter
    tool: Cutter
    obstacles: tuple = ()
    origin: tuple = (0.0, 0.0, 0.0)


def read_moves(text: str, machine, origin, *, parser: str = "own", path=None, tool_lengths=None):
    """The program's motion blocks (`ProgramMoves`).

    Parameters
    ----------
    parser : 'own' (sculptcam's interpreter of a G-code subset, `reader.read_program`)
        or 'rs274' (LinuxCNC's interpreter, which must be installed; ``path`` is
        then the program file)
    path : the program file, for messages (and for rs274)
    tool_lengths : {tool: length mm}, optional, for the own reader's G43

    A program without a ``(PART_ORIGIN …)`` line is read with ``origin`` (W, (3,) mm).
    Both readers start from every axis at 0; with rs274 a report's ``line`` is
    rs274's canonical-call number. Anything a reader cannot map is an InputError
    naming the line (own) or the call (rs274): arcs, canned cycles and probing
    are refused before rs274 runs, with their program line.
    """
    from sculptcam.verify.reader import (
        Rs274Error,
        parse_rs274,
        part_origin_of,
        read_program,
        run_rs274,
    )

    try:
        origin = part_origin_of(text)
    except InputError:  # the setup's W as a PART_ORIGIN line would state it (1e-6 mm)
        origin = np.array([float(f"{float(x):.6f}") for x in origin])
    if parser == "own":
        return read_program(text, machine, tool_lengths, origin=origin, path=path)
    if parser != "rs274":
        raise InputError(f"unknown parser {parser!r} (expected own or rs274)", path)
    for number, raw in enumerate(text.splitlines(), start=1):
        body = re.sub(r"\([^)]*\)", "", raw).upper()
        body = body.split(";", 1)[0]
        m = _UNSUPPORTED.search(body)
        if m:
            raise InputError(
                f"{m.group(0)} is not supported (verify simulates G0 and G1 moves only); "
                "post the program with straight moves",
                path,
                f"line {number}",
            )
    if shutil.which("rs274") is None:
        raise InputError(
            "--parser rs274 needs LinuxCNC's rs274 (Debian package linuxcnc-uspace)", path
        )
    if path is None:
        raise InputError("the rs274 parser needs the program as a file", None)
    try:
        out = run_rs274(path, machine)
    except Rs274Error as exc:
        raise InputError(f"rs274 rejected the program: {exc}", path) from exc
    try:
        return parse_rs274(out, machine, origin)
    except InputError as exc:
        raise InputError(exc.problem, path, exc.field) from None


# --------------------------------------------------------------------------
# blades


def _line_lengths(points: np.ndarray) -> tuple[float, float]:
    """Largest polyline length along u and along v of a (a, b, 3) grid of points."""
    du = np.linalg.norm(np.diff(points, axis=0), axis=2).sum(axis=0).max()
    dv = np.linalg.norm(np.diff(points, axis=1), axis=2).sum(axis=1).max()
    return float(du), float(dv)


def _surface_points(surface, sign, u, v):
    """Points, unit normals toward the tool and |Su × Sv| at (u, v) arrays."""
    S, Su, Sv = surface.first_derivatives(u, v)
    cross = np.cross(Su, Sv) * sign
    jac = np.linalg.norm(cross, axis=-1)
    scale = np.abs(S).max(initial=1.0)
    bad = ~(jac > 1e-12 * scale * scale)
    with np.errstate(invalid="ignore", divide="ignore"):
        normals = cross / jac[..., None]
    if bad.any():  # degenerate points: the frames module's fallback normal
        geo = local_geometry(surface, u[bad], v[bad], sign)
        normals[bad] = geo.normals
    return S, normals, jac


def design_blades(surface, domain, sign, spacing_req: float, settings: VerifySettings):
    """The coarse blade grid over the normalised ``domain``.

    Returns
    -------
    blades : BladeGrid (uv in the knot domain)
    grid : (nu, nv)
    weights : (n,) float, mm², surface area each blade stands for (trapezoid rule)
    area : float, mm²
    kappa_max : float, 1/mm, largest |κ| over a 41 × 41 grid of the domain
    """
    (s0, s1), (t0, t1) = domain
    s = np.linspace(s0, s1, 41)
    t = np.linspace(t0, t1, 41)
    us, vs = surface.from_normalized(*np.meshgrid(s, t, indexing="ij"))
    geo = local_geometry(surface, us, vs, sign)
    lu, lv = _line_lengths(geo.points)
    kappa = float(np.nanmax(np.abs(np.stack([geo.k_max, geo.k_min]))))
    # area on the probe grid: |Su × Sv| du dv, trapezoid
    _, _, jac = _surface_points(surface, sign, us, vs)
    uu, vv = us[:, 0], vs[0, :]
    area = float(np.trapezoid(np.trapezoid(jac, vv, axis=1), uu))
    if settings.spacing is not None:
        spacing = float(settings.spacing)
    else:
        spacing = max(spacing_req, math.sqrt(area / settings.max_blades))
    nu = max(2, math.ceil(lu / spacing - 1e-9) + 1)
    nv = max(2, math.ceil(lv / spacing - 1e-9) + 1)
    s = np.linspace(s0, s1, nu)
    t = np.linspace(t0, t1, nv)
    u, v = surface.from_normalized(*np.meshgrid(s, t, indexing="ij"))
    pts, nrm, jac = _surface_points(surface, sign, u, v)
    # trapezoid weights in u and v times the Jacobian
    wu = np.gradient(u[:, 0]) if nu > 1 else np.ones(1)
    wv = np.gradient(v[0, :]) if nv > 1 else np.ones(1)
    wu[[0, -1]] *= 0.5
    wv[[0, -1]] *= 0.5
    weights = (jac * wu[:, None] * wv[None, :]).ravel()
    uv = np.column_stack([u.ravel(), v.ravel()])
    blades = sim.blade_grid(
        pts.reshape(-1, 3),
        nrm.reshape(-1, 3),
        settings.below,
        settings.stock,
        spacing=spacing,
        uv=uv,
    )
    return blades, (nu, nv), weights, float(weights.sum()), kappa


def _local_extremes(height: np.ndarray, grid, sign: float) -> np.ndarray:
    """Flat indices of the grid's local maxima of ``sign * height`` (3 × 3), best first."""
    from scipy.ndimage import maximum_filter

    g = (sign * height).reshape(grid)
    peak = g >= maximum_filter(g, size=3, mode="nearest")
    idx = np.flatnonzero(peak.ravel())
    return idx[np.argsort(-(sign * height)[idx], kind="stable")]


def refine_patches(surface, sign, blades, grid, centres, spacing_req, settings):
    """Fine blades (spacing ``spacing_req``) over ±1 coarse cell around ``centres``."""
    nu, nv = grid
    uv = blades.uv.reshape(nu, nv, 2)
    pts_all, nrm_all, uv_all = [], [], []
    for c in centres:
        i, j = divmod(int(c), nv)
        i0, i1 = max(i - 1, 0), min(i + 1, nu - 1)
        j0, j1 = max(j - 1, 0), min(j + 1, nv - 1)
        u0, u1 = uv[i0, j, 0], uv[i1, j, 0]
        v0, v1 = uv[i, j0, 1], uv[i, j1, 1]
        n_u = min(MAX_PATCH, max(2, math.ceil((i1 - i0) * blades.spacing / spacing_req) + 1))
        n_v = min(MAX_PATCH, max(2, math.ceil((j1 - j0) * blades.spacing / spacing_req) + 1))
        u, v = np.meshgrid(np.linspace(u0, u1, n_u), np.linspace(v0, v1, n_v), indexing="ij")
        p, n, _ = _surface_points(surface, sign, u.ravel(), v.ravel())
        pts_all.append(p)
        nrm_all.append(n)
        uv_all.append(np.column_stack([u.ravel(), v.ravel()]))
    if not pts_all:
        return None
    return sim.blade_grid(
        np.concatenate(pts_all),
        np.concatenate(nrm_all),
        settings.below,
        settings.stock,
        spacing=spacing_req,
        uv=np.concatenate(uv_all),
    )


# --------------------------------------------------------------------------
# collisions


def _box_distance(points, lo, hi) -> np.ndarray:
    """Distance from points (n, 3) to the axis-aligned box [lo, hi] (0 inside)."""
    return np.linalg.norm(points - np.clip(points, lo, hi), axis=1)


def _near_runs(tips, lo, hi, radius):
    """(start, stop) pose ranges whose moves can come within ``radius`` of the box.

    A move counts when one of its end poses does; callers pass poses no farther
    apart than the slack already included in ``radius``.
    """
    near = _box_distance(tips, lo, hi) <= radius
    if tips.shape[0] < 2:
        return []
    moves = near[:-1] | near[1:]
    edges = np.diff(np.concatenate([[0], moves.astype(np.int8), [0]]))
    starts = np.flatnonzero(edges == 1)
    stops = np.flatnonzero(edges == -1)
    return [(int(a), int(b) + 1) for a, b in zip(starts, stops, strict=True)]


def tool_reach(cutter, clearance: float = 0.0) -> float:
    """Farthest point of the tool (cutter and holder) from the tip, mm."""
    top = cutter.total_length + clearance
    rad = max([cutter.radius] + [h.radius for h in cutter.holder]) + clearance
    return math.hypot(top, rad)


def _collisions(part, poses, part_points, settings, progress):
    """Collision records (sorted by block) and the obstacle point count.

    ``poses`` are interpolated like the machine with steps of at most
    ``COLLISION_STEP`` for every tool point; each object is checked only along
    the runs of moves that can reach its bounding box.
    """
    cutter = part.tool
    objects = [("part", part_points, None)]
    for label, mesh in part.obstacles:
        objects.append(
            (f"obstacle {label}", mesh_surface_points(mesh, settings.obstacle_spacing), 0.0)
        )
    radius = tool_reach(cutter, settings.collision_tol) + COLLISION_STEP
    found = {}
    n_obstacle = 0
    objects = [o for o in objects if o[1].shape[0]]
    # the check's samples of a run of poses are the same for every object: kept
    # for the objects after the first, dropped at the last one's use
    samples = {}
    for n_obj, (name, points, shank_from) in enumerate(objects):
        last = n_obj == len(objects) - 1
        if name != "part":
            n_obstacle += points.shape[0]
        tree = point_tree(points)
        lo, hi = points.min(axis=0), points.max(axis=0)
        for k in range(poses.chains.size - 1):
            sl = poses.chain(k)
            for a, b in _near_runs(poses.tips[sl], lo, hi, radius):
                run = samples.pop((k, a, b), None) if last else samples.get((k, a, b))
                if run is None:
                    run = segment_samples(
                        cutter, poses.tips[sl][a:b], poses.axes[sl][a:b], tol=settings.collision_tol
                    )
                    if not last:
                        samples[k, a, b] = run
                hits = segment_collisions(
                    cutter,
                    poses.tips[sl][a:b],
                    poses.axes[sl][a:b],
                    points,
                    tol=settings.collision_tol,
                    shank_from=shank_from,
                    tree=tree,
                    samples=run,
                )
                for h in hits:
                    pose = sl.start + a + h["move"] + 1
                    block = int(poses.block[pose])
                    what = (
                        "tool body"
                        if h["segment"] == SHANK
                        else part_name(cutter, h["segment"], part.cutter)
                    )
                    key = (block, what, name)
                    if key not in found or h["depth"] > found[key]["depth_mm"]:
                        found[key] = {
                            "block": block,
                            "tool": what,
                            "object": name,
                            "point": [round(float(x), 4) for x in points[h["point"]]],
                            "depth_mm": float(h["depth"]),
                            "points_inside": int(h["count"]),
                        }
        if progress is not None:
            progress(f"collisions: {name} checked ({points.shape[0]} points)")
    return [found[k] for k in sorted(found)], n_obstacle


# --------------------------------------------------------------------------
# the stage


def _gouge_examples(cutter, blades, height, idx, poses, moves, limit):
    """Where the deepest gouges are and which block cut them."""
    out = []
    tree = cKDTree(poses.tips)
    reach = math.hypot(cutter.length, cutter.radius) + blades.below + blades.above
    for b in idx[:limit]:
        p = blades.points[b]
        near = np.asarray(tree.query_ball_point(p, reach), dtype=int)
        line = block = None
        if near.size:
            t_in, _ = sim.line_cutter_interval(
                cutter,
                poses.tips[near],
                poses.axes[near],
                np.broadcast_to(p, (near.size, 3)),
                np.broadcast_to(blades.normals[b], (near.size, 3)),
            )
            if np.isfinite(t_in).any():
                j = int(near[np.nanargmin(t_in)])
                block = int(poses.block[j])
                line = int(moves.line[block])
        ex = {
            "point": [round(float(x), 4) for x in p],
            "depth_mm": round(float(-height[b]), 6),
            "line": line,
            "block": block,
        }
        if blades.uv is not None:
            ex["uv"] = [round(float(x), 6) for x in blades.uv[b]]
        out.append(ex)
    return out


def verify_program(
    text: str,
    part: Part,
    machine,
    settings: VerifySettings,
    *,
    parser: str = "own",
    path=None,
    progress=None,
    on_heights=None,
    workers: int | None = None,
) -> Verification:
    """Verify a program's G-code against a part on a machine (see the module docstring).

    Parameters
    ----------
    text : str, the program
    part : Part, the design surface, the cutter and tool, the obstacles, the setup
    machine : Machine
    settings : VerifySettings
    parser : 'own' | 'rs274'
    path : the program file (messages; required for rs274)
    progress : callable(str), optional, one line per step
    on_heights : callable(blades, remaining, grid, moves), optional, called
        once the coarse heights are known (before the refinement and the
        collision check finish): the arrays the Verification will hold
    workers : int or None, processes the verification may use (None: every core);
        the report does not depend on it

    Returns
    -------
    Verification

    Large jobs (≥ ``BACKGROUND_BLADES`` blades, two cores) run the collision
    check in a forked worker (`parallel.Background`) while the cut simulation
    runs here: the same function on the same inputs, so the same records.
    """
    from sculptcam.parallel import Background, can_fork

    say = progress or (lambda _msg: None)
    cutter = part.cutter
    times = {}
    t0 = time.perf_counter()
    moves = read_moves(text, machine, part.origin, parser=parser, path=path)
    if moves.kind.size == 0:
        raise InputError("the program has no motion blocks", path)
    times["read_s"] = time.perf_counter() - t0

    # the axis limits before anything is sub-stepped (bounded memory)
    t0 = time.perf_counter()
    violations = check.block_limit_violations(
        machine, moves, machine.limit_offset(settings.tool_length)
    )
    times["limits_s"] = time.perf_counter() - t0
    if violations:
        return _limits_failed(part, machine, settings, moves, violations, times, parser, on_heights)

    t0 = time.perf_counter()
    surface, sign = part.surface, part.sign
    spacing_req = sim.grid_spacing(cutter, settings.scallop)
    blades, grid, weights, area, kappa = design_blades(
        surface, part.domain, sign, spacing_req, settings
    )
    times["blades_s"] = time.perf_counter() - t0

    # the collision check needs only the moves and the blade points: alongside
    collide = Background(
        _collide_stage,
        part,
        machine,
        moves,
        blades.points,
        settings,
        what="verify: collision check",
        fork=can_fork(workers) and blades.points.shape[0] >= BACKGROUND_BLADES,
    )
    try:  # the sub-steps on (the collision check runs in ``collide``)
        t0 = time.perf_counter()
        # the chord rule that also holds on cusp flanks (`simulate.substep_length`)
        ds = sim.substep_length(cutter, kappa, settings.eps, settings.scallop)
        reach = math.hypot(cutter.length, cutter.radius)
        counts = np.maximum(1, np.ceil(check.move_reach(machine, moves, reach) / ds - 1e-12))
        poses = check.interpolate(machine, moves, counts.astype(np.int64))
        times["interpolate_s"] = time.perf_counter() - t0
        say(
            f"{moves.kind.size} blocks → {poses.count} poses (Δs {ds:.3f} mm), "
            f"{blades.points.shape[0]} blades at {blades.spacing:.3f} mm"
        )

        t0 = time.perf_counter()
        # only poses whose tool can reach a blade: tip within hypot(L, R) + blade length
        # of the blades' box (the others cannot cut, so dropping them changes nothing)
        lo, hi = blades.points.min(axis=0), blades.points.max(axis=0)
        cut_reach = reach + max(blades.below, blades.above)
        live = _box_distance(poses.tips, lo, hi) <= cut_reach
        sim_tips, sim_axes = poses.tips[live], poses.axes[live]
        height = sim.simulate(cutter, blades, sim_tips, sim_axes, workers=workers)
        times["simulate_s"] = time.perf_counter() - t0
        say(f"cut simulation: {int(live.sum())} poses cut {blades.points.shape[0]} blades")
        if on_heights is not None:
            on_heights(blades, height, grid, moves)

        t0 = time.perf_counter()
        maxima = _local_extremes(height, grid, +1.0)
        maxima = maxima[height[maxima] > 0.0][: settings.refine]
        minima = _local_extremes(height, grid, -1.0)
        minima = minima[height[minima] < -0.5 * settings.gouge_tol][: settings.refine]
        centres = np.concatenate([maxima, minima])
        fine_pts = np.zeros((0, 3))
        fine_h = np.zeros(0)
        fine_uv = np.zeros((0, 2))
        if centres.size and blades.spacing > spacing_req * (1 + 1e-9):
            fine = refine_patches(surface, sign, blades, grid, centres, spacing_req, settings)
            fine_h = sim.simulate(cutter, fine, sim_tips, sim_axes, workers=workers)
            fine_pts, fine_uv = fine.points, fine.uv
        else:
            centres = centres[:0]
        times["refine_s"] = time.perf_counter() - t0
        say(f"refined: {int(centres.size)} patches, {int(fine_h.size)} fine blades")

        t0 = time.perf_counter()
        mc = check.machine_check(
            machine,
            moves,
            poses,
            machine.limit_offset(settings.tool_length),
            blend_tolerance=check.program_blend_tolerance(text),
            # the own reader's moves carry program lines; rs274's its call numbers
            exact=check.exact_stop_lines(text) if parser == "own" else None,
        )
        times["machine_s"] = time.perf_counter() - t0
        say(f"machine check: {poses.count} poses")

        t0 = time.perf_counter()
        collisions, n_obstacle, n_collision_poses, _, lines = collide.result()
        for line in lines:
            say(line)
        # what the verification spent on it here: its seconds in-process, the wait for
        # the worker otherwise (so the times add up to the wall time of the verification)
        times["collide_s"] = time.perf_counter() - t0

        for c in collisions:
            c["line"] = int(moves.line[c["block"]])
        all_h = np.concatenate([height, fine_h])
        gouge_mask = height < -settings.gouge_tol
        deepest = np.flatnonzero(gouge_mask)
        deepest = deepest[np.argsort(height[deepest], kind="stable")]
        examples = _gouge_examples(cutter, blades, height, deepest, poses, moves, check.EXAMPLES)
        uncut = weights[height > settings.scallop].sum()
        max_gouge = max(0.0, float(-all_h.min()))
        highest = _highest(blades, height, fine_pts, fine_h, fine_uv)
        report = {
            "simulated": True,
            "max_scallop_mm": float(max(0.0, all_h.max())),
            "max_scallop_at": highest,
            "p99_scallop_mm": float(max(0.0, np.percentile(height, 99))),
            "max_gouge_mm": max_gouge,
            "gouge_points": int(np.count_nonzero(gouge_mask))
            + int(np.count_nonzero(fine_h < -settings.gouge_tol)),
            "gouge_examples": examples,
            "uncut_area_pct": float(100.0 * uncut / area) if area > 0 else 0.0,
            "uncut_blades": int(np.count_nonzero(height >= settings.stock)),
            "collisions": len(collisions),
            "collision_examples": collisions[: check.EXAMPLES],
            **mc,
            "surface_area_mm2": area,
            "blades": int(blades.points.shape[0]),
            "blade_grid": [int(grid[0]), int(grid[1])],
            "blade_spacing_mm": float(blades.spacing),
            "blade_spacing_required_mm": float(spacing_req),
            "fine_blades": int(fine_h.size),
            "refined_patches": int(centres.size),
            "poses": poses.count,
            "cutting_poses": int(live.sum()),
            "collision_poses": n_collision_poses,
            "substep_mm": ds,
            "obstacle_points": n_obstacle,
            "kappa_max_per_mm": kappa,
            "parser": parser,
            "program_end": moves.end.as_dict() if moves.end is not None else None,
            "settings": asdict(settings),
            "verify_times_s": {k: round(v, 3) for k, v in times.items()},
        }
        problems = []
        if mc["axis_limit_violations"]:
            problems.append(_limit_problem(mc))
        if max_gouge > settings.gouge_tol:
            where = examples[0] if examples else None
            at = f" at {where['point']} (line {where['line']})" if where else ""
            problems.append(f"gouge {max_gouge:.4f} mm > {settings.gouge_tol:g} mm{at}")
        if report["max_scallop_mm"] > settings.scallop:
            problems.append(_scallop_problem(report["max_scallop_mm"], highest, settings))
        if collisions:
            c = collisions[0]
            problems.append(
                f"{len(collisions)} collision(s): first {c['tool']} touches the {c['object']} "
                f"at {c['point']} (line {c['line']})"
            )
        if moves.end is not None and not moves.end.ended:
            problems.append(moves.end.problem())
        report["safe"] = not problems
        report["problems"] = problems
        return Verification(report, blades, height, grid, fine_pts, fine_h, moves, poses, problems)
    finally:
        collide.cancel()  # only if it still runs: an error here stopped the verification


def _highest(blades, height, fine_points, fine_h, fine_uv) -> dict:
    """Where the remaining height is highest: point and uv of that blade (coarse or fine)."""
    if fine_h.size and fine_h.max() > height.max():
        k = int(np.argmax(fine_h))
        point, uv = fine_points[k], fine_uv[k] if fine_uv.size else None
    else:
        k = int(np.argmax(height))
        point = blades.points[k]
        uv = blades.uv[k] if blades.uv is not None else None
    return {
        "point": [round(float(x), 4) for x in point],
        "uv": None if uv is None else [round(float(x), 6) for x in uv],
    }


def _scallop_problem(value: float, at: dict, settings: VerifySettings) -> str:
    """The report's line for a remaining height above h."""
    what = "uncut stock (no move reaches it)" if value >= settings.stock - 1e-9 else ""
    where = f"at {at['point']} (uv {at['uv']})"
    return (
        f"remaining height {value:.4f} mm > h = {settings.scallop:g} mm (max scallop must be "
        f"≤ h) {where}{'; ' + what if what else ''}"
    )


def _limit_problem(mc: dict) -> str:
    e = mc["axis_limit_examples"][0]
    return (
        f"{mc['axis_limit_violations']} axis-limit violation(s): first at line "
        f"{e['line']}: {e['what']}"
    )


#: report keys of the cut simulation and the collision check, None when skipped
_SIMULATION_KEYS = (
    "max_scallop_mm",
    "max_scallop_at",
    "p99_scallop_mm",
    "max_gouge_mm",
    "gouge_points",
    "uncut_area_pct",
    "uncut_blades",
    "collisions",
    "fine_blades",
    "refined_patches",
    "cutting_poses",
    "collision_poses",
    "substep_mm",
    "obstacle_points",
    "kappa_max_per_mm",
)


def _limits_failed(part, machine, settings, moves, violations, times, parser, on_heights):
    """The Verification of a program that leaves the axis limits: judged without simulation.

    The machine check runs on the block end poses only (bounded); the cut
    simulation and the collision check are skipped, their report keys are None
    and ``simulated`` is False. The blade grid is built (for the pictures) and
    every blade stands at the stock height, as no move has been simulated.
    """
    t0 = time.perf_counter()
    spacing_req = sim.grid_spacing(part.cutter, settings.scallop)
    blades, grid, _, area, _ = design_blades(
        part.surface, part.domain, part.sign, spacing_req, settings
    )
    remaining = np.full(blades.points.shape[0], float(settings.stock))
    times["blades_s"] = time.perf_counter() - t0
    if on_heights is not None:
        on_heights(blades, remaining, grid, moves)
    t0 = time.perf_counter()
    poses = check.interpolate(machine, moves, np.ones(moves.kind.size, dtype=np.int64))
    mc = check.machine_check(
        machine, moves, poses, machine.limit_offset(settings.tool_length), violations=violations
    )
    times["machine_s"] = time.perf_counter() - t0
    first = violations[0]
    report = {
        "simulated": False,
        "skipped": (
            f"line {first['line']} leaves the axis limits: the cut simulation and the "
            "collision check did not run"
        ),
        **{k: None for k in _SIMULATION_KEYS},
        "gouge_examples": [],
        "collision_examples": [],
        **mc,
        "surface_area_mm2": area,
        "blades": int(blades.points.shape[0]),
        "blade_grid": [int(grid[0]), int(grid[1])],
        "blade_spacing_mm": float(blades.spacing),
        "blade_spacing_required_mm": float(spacing_req),
        "poses": poses.count,
        "parser": parser,
        "program_end": moves.end.as_dict() if moves.end is not None else None,
        "settings": asdict(settings),
        "verify_times_s": {k: round(v, 3) for k, v in times.items()},
    }
    problems = [_limit_problem(mc) + " (cut simulation and collision check skipped)"]
    if moves.end is not None and not moves.end.ended:
        problems.append(moves.end.problem())
    report["safe"] = False
    report["problems"] = problems
    empty = np.zeros((0, 3)), np.zeros(0)
    return Verification(report, blades, remaining, grid, *empty, moves, poses, problems)


def _collide_stage(part, machine, moves, points, settings):
    """Collision records, obstacle points, collision poses, seconds and progress lines."""
    t0 = time.perf_counter()
    far = tool_reach(part.tool, settings.collision_tol)
    c_counts = np.ceil(check.move_reach(machine, moves, far) / COLLISION_STEP - 1e-12)
    c_poses = check.interpolate(machine, moves, np.maximum(1, c_counts).astype(np.int64))
    lines = []
    collisions, n_obstacle = _collisions(part, c_poses, points, settings, lines.append)
    return collisions, n_obstacle, c_poses.count, time.perf_counter() - t0, lines
