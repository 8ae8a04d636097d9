"""Rest passes: cut again where the planned passes leave more than h (ours).

Where fronts of passes meet, at the ends of runs and under the arch, the
adjacent-path algorithm's conservative coverage model can still leave small
islands of stock (a fraction of a per cent of the chair seat's area, up to
0.5 mm high). The written passes' cut is simulated here with the verification's
point-vector method (`cutsim.simulate`: blades along the normals over the
machining rectangle, at most `MAX_BLADES`, the `REFINE` highest maxima looked
at again at `cutsim.simulate.grid_spacing` as `verify` does; poses sub-stepped
to h/10; the tool moved straight between written points in the part frame,
links not cut). Blades left more than `THRESHOLD` · h are grouped into
islands (8-connected on the grid); islands that lie in a row (`chains`:
within `JOIN` · R of each other and all within `STRAIGHT` · R of one straight
line, e.g. a scallop ridge between two passes that reads just above the
threshold in pieces; a bent row in straight runs) are cut together. Each
island or row gets one pass, a straight line in (u, v) through its centre
along its longest extent (or along the nearest written pass, for an island of
one or two blades), reaching `MARGIN` mm beyond its ends (along the edge, on
it, for an island on an edge of the rectangle), relocated by the step-forward
rule and written like every pass (`plan.finish_pass`, `plan.split_at_breaks`).
This is repeated up to `ROUNDS` times; islands a rest pass could not clear
stay for the verification to report.
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from sculptcam.toolpath.correct import step_forward
from sculptcam.toolpath.plan import PlanContext, written_pieces

#: fraction of h above which a blade counts as left (margin for the verification's
#: finer blades around the maxima)
THRESHOLD = 0.95
#: mm a rest pass reaches beyond its island's ends
MARGIN = 1.0
#: rounds of simulate-and-fill
ROUNDS = 3
#: most blades of the simulation grid
MAX_BLADES = 150_000
#: the coarse grid's highest local maxima looked at again on fine blades (1024: every
#: maximum above REFINE_ABOVE · h on the chair seat's plans, 571 on the iso-planar
#: one; 256 left a 0.1126 mm cusp at (10, 130.6) whose neighbouring maxima, 0.06 mm
#: on the coarse blades, ranked below the cut), and the most fine blades along a
#: patch's side
REFINE = 1024
#: only maxima above this fraction of h are refined (0.7 missed a 0.12 mm cusp
#: of the chair seat's iso-planar plan that read 0.06 on the coarse grid)
REFINE_ABOVE = 0.5
MAX_PATCH = 41
#: islands within this many cutter radii of each other may share a rest pass ...
JOIN = 1.0
#: ... when all their blades lie within this many cutter radii of one straight line
STRAIGHT = 0.25
#: mm of blade below the surface (the deepest gouge measured), and the stock
#: above it in units of h (an uncut blade's height)
BELOW = 0.5
ABOVE = 5.0


def _grid(ctx: PlanContext, h: float):
    """The blade grid over the machining rectangle: uv (nu, nv, 2), points, normals."""
    from sculptcam.cutsim.simulate import grid_spacing

    lo, hi = ctx.patch.lo, ctx.patch.hi
    probe = np.stack(
        np.meshgrid(np.linspace(lo[0], hi[0], 21), np.linspace(lo[1], hi[1], 21), indexing="ij"),
        axis=-1,
    )
    P = ctx.patch.points(probe.reshape(-1, 2)).reshape(21, 21, 3)
    lu = float(np.linalg.norm(np.diff(P, axis=0), axis=2).sum(axis=0).max())
    lv = float(np.linalg.norm(np.diff(P, axis=1), axis=2).sum(axis=1).max())
    spacing = max(grid_spacing(ctx.cutter, h), np.sqrt(lu * lv / MAX_BLADES))
    nu = max(2, int(np.ceil(lu / spacing)) + 1)
    nv = max(2, int(np.ceil(lv / spacing)) + 1)
    uv = np.stack(
        np.meshgrid(np.linspace(lo[0], hi[0], nu), np.linspace(lo[1], hi[1], nv), indexing="ij"),
        axis=-1,
    )
    g = ctx.patch.local(uv.reshape(-1, 2))
    return uv, g["S"], g["n"], spacing


def pass_poses(ctx: PlanContext, p: dict, h: float):
    """One written pass's poses (tips, axes), sub-stepped to h/10 as `verify` does
    (each move on its own), and ``at``: the index of each written point among them."""
    from sculptcam.cutsim import simulate as sim

    smp = ctx.field.samples
    kappa = float(np.max(np.abs(np.concatenate([smp.k_max, smp.k_min]))))
    t, a = np.asarray(p["cl"], dtype=float), np.asarray(p["axis"], dtype=float)
    if len(t) < 2:
        return t, a, np.zeros(len(t), dtype=np.int64)
    counts = sim.substeps(ctx.cutter, t, a, kappa, h / 10.0, h)
    t, a = sim.subdivide(t, a, counts)
    return t, a, np.concatenate([[0], np.cumsum(counts)])


def _poses(ctx: PlanContext, passes: list[dict], h: float):
    """The passes' poses (tips, axes), sub-stepped to h/10 as `verify` does."""
    poses = [pass_poses(ctx, p, h) for p in passes]
    tips = [np.zeros((0, 3))] + [t for t, _, _ in poses]
    axes = [np.zeros((0, 3))] + [a for _, a, _ in poses]
    return np.concatenate(tips), np.concatenate(axes)


class Cut:
    """The written passes' cut on the rest step's blade grid (built once), kept across
    rounds: the coarse heights are a minimum over poses, so each `add` cuts them with
    the new passes only; `height` refines the highest maxima with every pose."""

    def __init__(self, ctx: PlanContext, h: float):
        from sculptcam.cutsim import simulate as sim

        self.ctx, self.h = ctx, h
        self.uv, pts, nrm, self.spacing = _grid(ctx, h)
        self.points = pts
        self.blades = sim.blade_grid(pts, nrm, BELOW, ABOVE * h, spacing=self.spacing)
        self.coarse = np.full(self.uv.shape[:2], self.blades.above)
        self.tips, self.axes = np.zeros((0, 3)), np.zeros((0, 3))
        # the refined cells' fine surface points and normals, by cell (the same each round)
        self.patches: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        # their fine heights and how many of the poses they were cut with (a minimum
        # over poses: a later round cuts them with the new poses only)
        self.fine_cut: dict[int, tuple[np.ndarray, int]] = {}

    def add(self, passes: list[dict]) -> None:
        from sculptcam.cutsim import simulate as sim

        tips, axes = _poses(self.ctx, passes, self.h)
        cut = sim.simulate(self.ctx.cutter, self.blades, tips, axes, workers=self.ctx.workers)
        self.coarse = np.minimum(self.coarse, cut.reshape(self.coarse.shape))
        self.tips, self.axes = np.vstack([self.tips, tips]), np.vstack([self.axes, axes])

    def height(self) -> np.ndarray:
        """The coarse heights (nu, nv) with the highest maxima refined (as `verify`
        does: a cell whose patch holds a blade higher counts at that height)."""
        from sculptcam.cutsim import simulate as sim

        fine = sim.grid_spacing(self.ctx.cutter, self.h)
        if not len(self.tips) or self.spacing <= fine * (1 + 1e-9):
            return self.coarse
        return _refined_maxima(
            self.ctx,
            self.uv,
            self.coarse,
            self.tips,
            self.axes,
            fine,
            self.h,
            self.patches,
            self.fine_cut,
        )


def remaining_height(ctx: PlanContext, passes: list[dict], h: float):
    """Remaining height (nu, nv) of the written ``passes`` over the machining rectangle,
    with the grid's uv (nu, nv, 2) and the coarse heights alone (`Cut`)."""
    cut = Cut(ctx, h)
    cut.add(passes)
    return cut.uv, cut.height(), cut.coarse


def _refined_maxima(ctx, uv, height, tips, axes, fine, h, known=None, cut=None):
    """``height`` with its `REFINE` highest local maxima replaced by the highest fine
    blade (``fine`` mm apart) over ±1 cell around each.

    known : dict or None, the fine points and normals of cells refined before (cell
        index → (S, n)), read and extended here: a cell's patch depends only on the
        grid, and the surface is evaluated point by point, so a remembered patch is
        the one evaluated again, to the bit (the rounds refine mostly the same cells).
    cut : dict or None, the fine heights of cells refined before and how many of
        ``tips`` (a prefix: poses are only ever appended) they were cut with (cell →
        (heights, count)), read and extended here. A blade's height is its stock
        top lowered to the least entry over the poses, each pose's entry computed
        alone, so cutting remembered blades with the new poses only and taking the
        minimum is the fresh height to the bit.
    """
    from scipy.ndimage import maximum_filter

    from sculptcam.cutsim import simulate as sim

    nu, nv = height.shape
    peak = (height >= maximum_filter(height, size=3, mode="nearest")) & (height > REFINE_ABOVE * h)
    idx = np.flatnonzero(peak.ravel())
    idx = idx[np.argsort(-height.ravel()[idx], kind="stable")][:REFINE]
    if not idx.size:
        return height
    known = {} if known is None else known
    new, patches = [], []
    for c in idx:
        c = int(c)
        if c in known:
            continue
        i, j = divmod(c, nv)
        lo_uv = uv[max(i - 1, 0), max(j - 1, 0)]
        hi_uv = uv[min(i + 1, nu - 1), min(j + 1, nv - 1)]
        d = ctx.patch.points(np.array([lo_uv, hi_uv]))
        k = min(MAX_PATCH, max(2, int(np.ceil(np.linalg.norm(d[1] - d[0]) / fine)) + 1))
        s = np.linspace(0.0, 1.0, k)
        g = np.stack(np.meshgrid(s, s, indexing="ij"), axis=-1).reshape(-1, 2)
        new.append(c)
        patches.append(lo_uv + g * (hi_uv - lo_uv))
    if new:
        g = ctx.patch.local(np.concatenate(patches))
        at = np.cumsum([len(p) for p in patches])[:-1]
        for c, S, n in zip(new, np.split(g["S"], at), np.split(g["n"], at), strict=True):
            known[c] = (S, n)
    cut = {} if cut is None else cut
    count = len(tips)

    def cut_cells(cells, first):
        """Fine heights of ``cells`` cut with poses ``first:``, one array per cell."""
        sizes = [len(known[c][0]) for c in cells]
        S = np.concatenate([known[c][0] for c in cells])
        n = np.concatenate([known[c][1] for c in cells])
        blades = sim.blade_grid(S, n, BELOW, ABOVE * h, spacing=fine)
        fine_h = sim.simulate(ctx.cutter, blades, tips[first:], axes[first:], workers=ctx.workers)
        return np.split(fine_h, np.cumsum(sizes)[:-1])

    cells = [int(c) for c in idx]
    fresh = [c for c in cells if c not in cut]
    if fresh:
        for c, part in zip(fresh, cut_cells(fresh, 0), strict=True):
            cut[c] = (part, count)
    # remembered cells, grouped by how many poses they have seen, cut with the rest
    for first in sorted({cut[c][1] for c in cells if cut[c][1] < count}):
        older = [c for c in cells if cut[c][1] == first]
        for c, part in zip(older, cut_cells(older, first), strict=True):
            cut[c] = (np.minimum(cut[c][0], part), count)
    out = height.copy()
    for c in cells:
        out.flat[c] = max(out.flat[c], float(cut[c][0].max()))
    return out


def _direction(ctx: PlanContext, uv_island: np.ndarray, centre: np.ndarray, passes) -> np.ndarray:
    """Unit (u, v) direction of the rest pass through an island."""
    g = ctx.patch.local(centre[None])
    scale = np.array([np.linalg.norm(g["Su"][0]), np.linalg.norm(g["Sv"][0])])
    if len(uv_island) >= 3:
        d = (uv_island - centre) * scale
        _, s, vt = np.linalg.svd(d, full_matrices=False)
        if s[0] > 1.5 * (s[1] if len(s) > 1 else 0.0):
            return unit_uv(vt[0] / scale)
    # roundish or tiny: along the nearest written pass
    best, where = np.inf, None
    P0 = ctx.patch.points(centre[None])[0]
    for p in passes:
        cc = np.asarray(p["cc"], dtype=float)
        if len(cc) < 2:
            continue
        k = int(np.argmin(np.linalg.norm(cc - P0, axis=1)))
        dist = float(np.linalg.norm(cc[k] - P0))
        if dist < best:
            k1 = min(k + 1, len(cc) - 1)
            k0 = k1 - 1
            best, where = dist, np.asarray(p["uv"], dtype=float)[[k0, k1]]
    if where is None:
        return np.array([1.0, 0.0])
    return unit_uv(where[1] - where[0])


def unit_uv(d: np.ndarray) -> np.ndarray:
    n = float(np.linalg.norm(d))
    return d / n if n > 0 else np.array([1.0, 0.0])


def island_pass(ctx: PlanContext, uv_island: np.ndarray, passes) -> np.ndarray | None:
    """The (u, v) polyline of the rest pass through one island (None: too short)."""
    centre = uv_island.mean(axis=0)
    d = _direction(ctx, uv_island, centre, passes)
    edge = _edge_of(ctx, uv_island)
    if edge is not None:
        # stock left on an edge (where passes end with a steep lean, their cut
        # reaches little beyond the end): the rest pass runs along that edge
        fixed, value = edge
        d = np.zeros(2)
        d[1 - fixed] = 1.0
        centre = centre.copy()
        centre[fixed] = value
    g = ctx.patch.local(centre[None])
    speed = float(np.linalg.norm(g["Su"][0] * d[0] + g["Sv"][0] * d[1]))  # mm per uv unit
    t = (uv_island - centre) @ d
    a = float(t.min()) - MARGIN / speed
    b = float(t.max()) + MARGIN / speed
    ends = ctx.patch.clip(np.array([centre + a * d, centre + b * d]))
    length = float(np.linalg.norm(ctx.patch.points(ends[1:]) - ctx.patch.points(ends[:1])))
    if length < 2.0 * ctx.trace_step:
        return None
    n = max(2, int(np.ceil(length / ctx.station)) + 1)
    line = ends[0] + (ends[1] - ends[0]) * np.linspace(0.0, 1.0, n)[:, None]
    return step_forward(ctx, line)


def _edge_of(ctx: PlanContext, uv_island: np.ndarray):
    """(coordinate index, value) of the rectangle edge an island hugs (some of its
    blades on it, none farther than R/2 from it), or None."""
    lo, hi = ctx.patch.lo, ctx.patch.hi
    tol = 1e-9 * np.maximum(1.0, np.abs(ctx.patch.bounds).max(axis=1))
    g = ctx.patch.local(uv_island.mean(axis=0)[None])
    speed = np.array([np.linalg.norm(g["Su"][0]), np.linalg.norm(g["Sv"][0])])  # mm per uv
    for j in (0, 1):
        for value in (lo[j], hi[j]):
            off = np.abs(uv_island[:, j] - value)
            if np.any(off <= tol[j]) and float(off.max()) * speed[j] <= 0.5 * ctx.cutter.radius:
                return j, float(value)
    return None


def chains(points: list[np.ndarray], join: float, straight: float) -> list[list[int]]:
    """Groups of islands (indices into ``points``, each (k_i, 3) mm) one straight pass
    can cut together: the connected components of "some blade of one within ``join``
    of some blade of the other", kept whole when every blade lies within ``straight``
    of the component's principal line, else cut into runs that do, in order along
    that line (each next island within ``join`` of one already in the run)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    n = len(points)
    if n == 0:
        return []
    owner = np.concatenate([np.full(len(p), i) for i, p in enumerate(points)])
    allp = np.concatenate(points)
    pairs = cKDTree(allp).query_pairs(join, output_type="ndarray")
    a, b = owner[pairs[:, 0]], owner[pairs[:, 1]]
    keep = a != b
    graph = coo_matrix((np.ones(int(keep.sum())), (a[keep], b[keep])), shape=(n, n))
    _, comp = connected_components(graph, directed=False)
    linked = {(int(min(x, y)), int(max(x, y))) for x, y in zip(a[keep], b[keep], strict=True)}

    def spread(members):
        """Largest distance of the members' blades from their principal line, mm."""
        q = allp[np.isin(owner, members)]
        d = q - q.mean(axis=0)
        axis = np.linalg.svd(d, full_matrices=False)[2][0]
        return float(np.linalg.norm(d - np.outer(d @ axis, axis), axis=1).max()), axis

    groups = []
    for c in range(int(comp.max()) + 1):
        members = [int(i) for i in np.flatnonzero(comp == c)]
        if len(members) == 1:
            groups.append(members)
            continue
        width, axis = spread(members)
        if width <= straight:
            groups.append(members)
            continue
        # a bent row: straight runs of it, in order along its principal line
        centres = np.array([points[i].mean(axis=0) for i in members])
        run = []
        for i in [members[k] for k in np.argsort(centres @ axis, kind="stable")]:
            if run and (
                not any((min(i, j), max(i, j)) in linked for j in run)
                or spread(run + [i])[0] > straight
            ):
                groups.append(run)
                run = []
            run.append(i)
        groups.append(run)
    return sorted(sorted(g) for g in groups)


def rest_passes(ctx: PlanContext, passes: list[dict], progress=None) -> tuple[list[dict], dict]:
    """Written rest passes for the islands ``passes`` (written, `plan.finish_pass`) leave.

    Returns (new passes, info: islands found per round, rest passes, the largest
    remaining height before and after, mm).
    """
    h = ctx.scallop
    out: list[dict] = []
    info = {"rounds": [], "rest_passes": 0}
    cut, new = Cut(ctx, h), passes
    uv = cut.uv
    for _ in range(ROUNDS):
        cut.add(new)
        height = cut.height()
        left = height > THRESHOLD * h
        labels, n = ndimage.label(left, structure=np.ones((3, 3), dtype=bool))
        info["rounds"].append(
            {"islands": int(n), "max_remaining_mm": round(float(height.max()), 4)}
        )
        if n == 0:
            break
        R = ctx.cutter.radius
        where = ndimage.value_indices(labels, ignore_value=0)  # row-major, as labels == k
        cells = [np.ravel_multi_index(where[k], labels.shape) for k in range(1, n + 1)]
        pts = cut.points.reshape(-1, 3)
        groups = chains([pts[c] for c in cells], JOIN * R, STRAIGHT * R)
        uvf = uv.reshape(-1, 2)
        lines = [
            island_pass(ctx, uvf[np.concatenate([cells[k] for k in g])], passes + out)
            for g in groups
        ]
        lines = [line for line in lines if line is not None and len(line) >= 2]
        new = written_pieces(ctx, lines)
        if not new:
            break
        out.extend(new)
        if progress is not None:
            progress(f"rest passes: {n} islands, {len(new)} passes")
    info["rest_passes"] = len(out)
    return out, info
