"""Trimming pass ends that other passes already cut (ours; the paper is silent).

Where fronts of passes meet, a pass often runs on over ground its neighbours
have cut already: the adjacent-path algorithm drops a station only when its
whole strip is covered *at the time it is planned* (`adjacent.Coverage`), and
passes planned later (the other side, the edge passes) cover more. Here the
written passes' cut is simulated piece by piece on the rest step's blade grid
(`rest.Cut`'s grid: `cutsim.simulate`, poses sub-stepped to h/10, the tool
moved straight between written points): each pass is cut into pieces of about
`PIECE` mm between written points, and each piece's remaining heights are kept
for the blades it can reach (`cutsim.simulate.reachable`). Then, pass by pass
in order, a piece at either end of a pass is dropped while no blade it reaches
would then stand above ``max(KEEP · h, its height with every piece)``, the
minimum over the pieces left (a whole pass goes when all its pieces do);
sweeps repeat until none drops. What is left of a pass is a run of its own
written points, postures and CL points unchanged, so every check those passed
still holds; the links change, and the verification simulates them as always.

Only ends are trimmed: a piece dropped from the middle of a pass would split it
and add a link (a retract on this post) for a few millimetres of cut. The
coarse grid can miss a cusp between blades; the rest step that follows refines
the highest maxima (`rest.REFINE`) and cuts any island left above
`rest.THRESHOLD` · h.
"""

from __future__ import annotations

import numpy as np

from sculptcam.toolpath.plan import PlanContext

#: mm of pass per piece: the shortest trim (pieces run between written points,
#: so a piece is at least one CC step)
PIECE = 2.5
#: fraction of h a blade may rise to when pieces are dropped (a blade already
#: higher may not rise at all); the rest of h is margin for the cusps between
#: blades that the coarse grid does not see (chair seat, A-map / iso-planar plan:
#: 0.9 trimmed 318 / 1174 mm more than 0.8 before the rest step, which then
#: put back most of it in 5 / 8 more rest passes: 6298 / 8114 mm against
#: 6329 / 8442 mm, links 1178 / 997 against 987 / 859 mm)
KEEP = 0.8


def pieces(cc: np.ndarray, length: float) -> list[tuple[int, int]]:
    """Written-point index ranges ``(a, b)`` (inclusive, consecutive pieces share an
    end) that cut a pass with CC points ``cc`` (k, 3) into runs of about ``length``
    mm; a pass of one point is one piece (0, 0)."""
    cc = np.asarray(cc, dtype=float)
    k = len(cc)
    d = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(cc, axis=0), axis=1))])
    if k < 2 or d[-1] <= 0.0:
        return [(0, max(k - 1, 0))]
    n = max(1, int(round(d[-1] / length)))
    inner = np.searchsorted(d, np.linspace(0.0, d[-1], n + 1)[1:-1]).clip(1, k - 2)
    cuts = np.unique(np.concatenate([[0], inner, [k - 1]]))
    return [(int(a), int(b)) for a, b in zip(cuts[:-1], cuts[1:], strict=True)]


def piece_cuts(ctx: PlanContext, passes: list[dict], h: float, length: float | None = None):
    """Each piece's cut on the rest step's blade grid.

    Returns
    -------
    (spans, blade, piece, height, n_blades): ``spans`` [(pass, a, b)] per piece;
    entries ``blade[e]`` cut to ``height[e]`` by piece ``piece[e]`` (the blades a
    piece can reach that it lowers below the stock top), sorted by blade then piece;
    the grid's blade count.
    """
    from scipy.spatial import cKDTree

    from sculptcam.cutsim import simulate as sim
    from sculptcam.toolpath import rest

    length = PIECE if length is None else length
    _, pts, nrm, spacing = rest._grid(ctx, h)
    below, above = rest.BELOW, rest.ABOVE * h
    tree = cKDTree(pts)
    spans, blade, piece, height = [], [], [], []
    for i, p in enumerate(passes):
        pose_tips, pose_axes, at = rest.pass_poses(ctx, p, h)
        for a, b in pieces(p["cc"], length):
            tips, axes = pose_tips[at[a] : at[b] + 1].copy(), pose_axes[at[a] : at[b] + 1].copy()
            # a piece ends on its written pose itself (`subdivide` keeps a run's last)
            tips[-1], axes[-1] = p["cl"][b], p["axis"][b]
            near = sim.reachable(ctx.cutter, tree, tips, axes, max(below, above))
            sub = sim.blade_grid(pts[near], nrm[near], below, above, spacing=spacing)
            cut = sim.simulate(ctx.cutter, sub, tips, axes, workers=ctx.workers)
            low = cut < above
            blade.append(near[low])
            height.append(cut[low])
            piece.append(np.full(int(low.sum()), len(spans)))
            spans.append((i, a, b))
    blade, piece, height = (
        np.concatenate(blade).astype(np.int64),
        np.concatenate(piece).astype(np.int64),
        np.concatenate(height),
    )
    order = np.lexsort((piece, blade))
    return spans, blade[order], piece[order], height[order], len(pts)


def choose(spans, blade, piece, height, n_blades, limit_h: float, above: float, fixed=()):
    """Which pieces stay: `trim_passes`'s greedy rule on the entries of `piece_cuts`.

    spans, blade, piece, height, n_blades : as `piece_cuts` returns them (entries
        sorted by blade, one per blade and piece)
    limit_h : mm, the height a blade may rise to (``KEEP · h``); a blade higher
        with every piece may not rise at all
    above : mm, an uncut blade's height
    fixed : passes (the pass indices of ``spans``) whose pieces all stay

    Returns (n_pieces,) bool, True for the pieces that stay: per pass a run from
    piece to piece (only ends go), none of whose end pieces could go as well.
    """
    n_pieces = len(spans)
    base = np.full(n_blades, above)
    np.minimum.at(base, blade, height)
    limit = np.maximum(limit_h, base)
    # per piece: the entries of every blade it reaches (CSR by blade); its blades in
    # ascending order (entries sorted by blade, a stable sort by piece keeps that)
    starts = np.searchsorted(blade, np.arange(n_blades + 1))
    by_piece = np.argsort(piece, kind="stable")
    first = np.searchsorted(piece[by_piece], np.arange(n_pieces + 1))
    rows = []
    for s in range(n_pieces):
        bl = blade[by_piece[first[s] : first[s + 1]]]
        counts = starts[bl + 1] - starts[bl]
        ent = np.repeat(starts[bl], counts) + (
            np.arange(int(counts.sum())) - np.repeat(np.cumsum(counts) - counts, counts)
        )
        rows.append((bl, np.repeat(np.arange(len(bl)), counts), ent))

    def droppable(s, alive):
        bl, local, ent = rows[s]
        keep = alive[piece[ent]] & (piece[ent] != s)
        new = np.full(len(bl), above)
        np.minimum.at(new, local[keep], height[ent[keep]])
        return bool(np.all(new <= limit[bl]))

    return peel_ends(spans, droppable, fixed)


def peel_ends(spans, droppable, fixed=()) -> np.ndarray:
    """The greedy order of `choose`: pass by pass (``spans`` [(pass, a, b)] per
    piece), drop the first piece while ``droppable(piece, alive)``, then the last,
    sweeping until none drops; passes in ``fixed`` keep every piece. Returns the
    pieces' alive flags."""
    alive = np.ones(len(spans), dtype=bool)
    by_pass: dict[int, list[int]] = {}
    for s, (i, _, _) in enumerate(spans):
        by_pass.setdefault(i, []).append(s)
    fixed = set(fixed)
    changed = True
    while changed:
        changed = False
        for i, own in by_pass.items():
            if i in fixed:
                continue
            for end in (0, -1):
                live = [s for s in own if alive[s]]
                while live and droppable(live[end], alive):
                    alive[live[end]] = False
                    live.pop(end)
                    changed = True
    return alive


def trim_passes(ctx: PlanContext, passes: list[dict], fixed=(), h: float | None = None):
    """The written ``passes`` with the ends other passes cut already trimmed off.

    fixed : indices of passes left whole (the initial path's pieces).
    h : the scallop (default the job's, ``ctx.scallop``).

    Returns
    -------
    (passes, index, info): the trimmed passes in order (passes with nothing left
    are gone), ``index[k]`` the new index of input pass k (None if gone), and
    ``{"trimmed_mm", "passes_removed"}``.
    """
    from sculptcam.toolpath import rest

    h = ctx.scallop if h is None else h
    if not passes:
        return [], [], {"trimmed_mm": 0.0, "passes_removed": 0}
    spans, blade, piece, height, n = piece_cuts(ctx, passes, h)
    alive = choose(spans, blade, piece, height, n, KEEP * h, rest.ABOVE * h, fixed)
    keep: dict[int, list[tuple[int, int]]] = {}
    for s, (i, a, b) in enumerate(spans):
        if alive[s]:
            keep.setdefault(i, []).append((a, b))
    out, index, trimmed = [], [], 0.0
    for i, p in enumerate(passes):
        cc = np.asarray(p["cc"], dtype=float)
        full = float(np.linalg.norm(np.diff(cc, axis=0), axis=1).sum())
        if i not in keep:
            index.append(None)
            trimmed += full
            continue
        a, b = keep[i][0][0], keep[i][-1][1]
        k = len(cc)
        q = {
            key: (v[a : b + 1] if isinstance(v, np.ndarray) and len(v) == k else v)
            for key, v in p.items()
        }
        trimmed += full - float(np.linalg.norm(np.diff(cc[a : b + 1], axis=0), axis=1).sum())
        index.append(len(out))
        out.append(q)
    info = {"trimmed_mm": round(trimmed, 3), "passes_removed": index.count(None)}
    return out, index, info
