"""The planners: a strategy over a planning context → `ToolPaths`.

Strategies:

- ``amap`` — the paper's method (§5): the initial path (`initial`), then
  adjacent passes on its right side, then on its left side (`adjacent`,
  `correct`), until the domain is covered.
- ``isoplanar`` — the baseline of ref. [25] (`isoplanar`).

Both then have the pass ends that other passes cut already trimmed off
(`trim.trim_passes`), and get rest passes where the written passes' simulated
cut leaves more than 0.95 h (`rest.rest_passes`).

Cutting order and links (ours, documented): every pass is planned in the sense
of the pass it was grown from (the initial path's sense for the A-map plan,
+β* for iso-planar; A-map order: the left-side passes from the farthest in, the
initial path, the right-side passes outward; iso-planar order: by plane offset;
then the edge passes, `adjacent.edge_passes`). The written order is then
nearest-end first (`nearest_end_order`: from the first pass, each next one is
the pass whose start or end is nearest, cut backwards if its end is), which
keeps the tool poses, and so the coverage, path length and PCR, and makes the
links short. A link joins the CL
point ending one pass to the CL point starting the next (its length is
``link_length_mm``; the post-processor adds the retract).
"""

from __future__ import annotations

import math

import numpy as np

from sculptcam.errors import InputError
from sculptcam.toolpath.adjacent import Coverage, both_sides, edge_passes
from sculptcam.toolpath.initial import initial_path
from sculptcam.toolpath.isoplanar import isoplanar_paths
from sculptcam.toolpath.paths import ToolPaths
from sculptcam.toolpath.plan import PlanContext, remember_pieces, written_pieces
from sculptcam.toolpath.posture import posture_field
from sculptcam.toolpath.rest import rest_passes
from sculptcam.toolpath.surfwalk import Patch
from sculptcam.toolpath.trim import trim_passes

STRATEGIES = ("amap", "isoplanar")


def make_context(
    surface, samples, amap, cutter, tolerances, workers=None, postures: str = "rule"
) -> PlanContext:
    """The planning context from a surface, its samples (grid over the machining
    rectangle) and their A-map.

    ``tolerances`` has ``profile`` (τ), ``scallop`` (h), ``inward`` (the chord's
    tolerance below the surface) and ``outward_resolved`` (how far the written tool
    may stand off the surface between its points, its default applied; the strips
    are planned for h − outward), as a job's tolerances do. ``workers``: processes
    the planner may use (None: every core; the plan does not depend on it).
    ``postures``: how the written postures are chosen (`plan.POSTURES`; both
    strategies use it).
    """
    bounds = np.column_stack([samples.uv.min(axis=0), samples.uv.max(axis=0)])
    sign = float(samples.meta.get("normal_sign", 1.0))
    return PlanContext(
        patch=Patch(surface, bounds, sign),
        field=posture_field(samples, amap),
        cutter=cutter,
        profile=float(tolerances.profile),
        scallop=float(tolerances.scallop),
        inward=float(tolerances.inward),
        outward=float(tolerances.outward_resolved),
        workers=workers,
        postures=postures,
    )


#: mm of link distance one degree of axis turn counts as in `nearest_end_order`
LINK_TURN_MM = 1.0


#: keys of a written pass whose rows follow the cutting order (`plan.finish_pass`)
PASS_ROWS = ("cc", "normal", "axis", "cl", "uv")


def nearest_end_order(passes: list[dict], first: int = 0) -> tuple[list[dict], list[int]]:
    """Cut the passes nearest-end first: each next pass is the one whose start or
    end CL point is nearest the end of the last (reversed when its end is), the
    distance counting `LINK_TURN_MM` per degree the tool axis turns in the link
    (under the chair seat's arch a link that turns the axis 60° between two ends
    4 mm apart has no room to do it; a pass with a similar posture is linked
    there instead, and the big turns happen where the tool is in the open).

    Coverage does not change (the same tool poses, only their order and sense),
    nor do path length and PCR (symmetric); links get short, so that the
    post-processor can link neighbouring ends low instead of crossing the part
    (on a steeply tilted table the part's rim may stand at the top of the Z
    travel). Ties go to the earlier pass, then to its own sense.

    Returns
    -------
    (passes, order): the reordered passes and, for each, its index in the input
    """
    if not passes:
        return [], []
    starts = np.array([np.asarray(p["cl"], dtype=float)[0] for p in passes])
    ends = np.array([np.asarray(p["cl"], dtype=float)[-1] for p in passes])
    a_start = np.array([np.asarray(p["axis"], dtype=float)[0] for p in passes])
    a_end = np.array([np.asarray(p["axis"], dtype=float)[-1] for p in passes])
    left = list(range(len(passes)))
    left.remove(first)
    out, order = [passes[first]], [first]
    end, axis = ends[first], a_end[first]
    while left:
        best = None
        for k in left:
            for flip, there, ax in ((False, starts[k], a_start[k]), (True, ends[k], a_end[k])):
                turn = math.degrees(math.acos(max(-1.0, min(1.0, float(ax @ axis)))))
                d = float(np.linalg.norm(there - end)) + LINK_TURN_MM * turn
                if best is None or d < best[0] - 1e-9:
                    best = (d, k, flip)
        _, k, flip = best
        left.remove(k)
        p = dict(passes[k])
        if flip:
            for key in PASS_ROWS:
                p[key] = np.asarray(p[key])[::-1].copy()
        out.append(p)
        order.append(k)
        end, axis = np.asarray(p["cl"], dtype=float)[-1], np.asarray(p["axis"], dtype=float)[-1]
    return out, order


def finish_plan(ctx: PlanContext, passes: list[dict], fixed=(), progress=None):
    """Trim the pass ends other passes cut already (`trim.trim_passes`; the passes
    ``fixed``, the initial path's pieces, stay whole), then cut what is left above h
    (`rest.rest_passes`).

    Returns (passes with the rest passes after them, the new index of each input
    pass or None, trim info, rest info).
    """
    passes, index, trim_info = trim_passes(ctx, passes, fixed=fixed)
    if progress is not None:
        progress(f"trimmed {trim_info['trimmed_mm']:.0f} mm, {trim_info['passes_removed']} passes")
    rest, rest_info = rest_passes(ctx, passes, progress)
    return passes + rest, index, trim_info, rest_info


def written_amap(ctx: PlanContext, progress=None) -> tuple[list[dict], list[int], dict]:
    """The A-map plan's written passes (§5) before the trim and the rest step: the
    left-side passes from the outside in, the initial path, the right-side passes
    outward, the edge passes.

    Returns (passes, the indices of the initial path's pieces among them, info).
    """
    uv0, info = initial_path(ctx)
    if progress is not None:
        progress(f"initial path: {len(uv0)} CC points from uv {info['start_uv']}")
    coverage = Coverage()
    coverage.add(ctx, uv0, 0)
    # the worker that plans the left side writes the passes while the right side is planned
    right, left = both_sides(ctx, uv0, coverage, 0, meanwhile=lambda uv: remember_pieces(ctx, uv))
    if progress is not None:
        progress(f"right side: {len(right)} passes")
        progress(f"left side: {len(left)} passes")
    ordered = [uv for _, uv in reversed(left)] + [uv0] + [uv for _, uv in right]
    edges = edge_passes(ctx, ordered)
    passes, owner = written_pieces(ctx, ordered + edges, owners=True)
    first = [k for k, i in enumerate(owner) if i == len(left)]  # the initial path's pieces
    info = {
        **info,
        "left_passes": len(left),
        "right_passes": len(right),
        "edge_passes": len(edges),
    }
    return passes, first, info


def plan_amap(ctx: PlanContext, progress=None) -> ToolPaths:
    """The A-map / S-map plan (§5): initial path, right side, left side (`written_amap`),
    then `finish_plan`."""
    passes, first, info = written_amap(ctx, progress)
    passes, index, info["trim"], info["rest"] = finish_plan(ctx, passes, first, progress)
    passes, order = nearest_end_order(passes)
    initial = order.index(index[first[0]]) if first else -1
    return ToolPaths.from_passes(passes, "amap", initial_pass=initial, info=info)


def plan_isoplanar(ctx: PlanContext, progress=None) -> ToolPaths:
    """The iso-planar baseline plan."""
    uvs, info = isoplanar_paths(ctx)
    if progress is not None:
        progress(f"iso-planar: β* = {info['beta_deg']:.1f}°, {len(uvs)} passes")
    passes = written_pieces(ctx, uvs)
    passes, _, info["trim"], info["rest"] = finish_plan(ctx, passes, (), progress)
    passes, _ = nearest_end_order(passes)
    return ToolPaths.from_passes(passes, "isoplanar", initial_pass=-1, info=info)


def plan(ctx: PlanContext, strategy: str, progress=None) -> ToolPaths:
    """Plan with ``strategy`` ('amap' | 'isoplanar')."""
    if strategy == "amap":
        return plan_amap(ctx, progress)
    if strategy == "isoplanar":
        return plan_isoplanar(ctx, progress)
    raise InputError(
        f"unknown strategy {strategy!r} (expected one of {', '.join(STRATEGIES)})",
        field="strategy",
    )
