"""What every planner shares: the surface patch, the posture field, the cutter and
the tolerances (`PlanContext`), and turning a pass's parameters into CC points
with normals, feeds, tool axes and CL points (`finish_pass`).

Internal spacings (conventions, documented in `toolpath.planner` too):

- ``trace_step`` (0.25 mm): arclength step of plane-section marching and of
  the dense sampling the chord-deviation checks use.
- ``max_step`` (2R): the longest CC step. On flat regions τ allows any step;
  the cap is d₀'s upper bound, the distance over which the S-map judged the
  direction, so a longer step would leave the region the choice was made for.
- ``station`` (R/2): the current pass is sampled at its CC points, with extra
  stations so no two are further apart than this, before the next pass's
  candidate points are found (the paper uses CC points only; on flat regions
  those can be 2R apart, too sparse to control the scallop between them).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from sculptcam.errors import ArgumentError
from sculptcam.geometry.cutter import Cutter, cl_point
from sculptcam.geometry.frames import slerp_rows
from sculptcam.parallel import pmap
from sculptcam.toolpath import smooth
from sculptcam.toolpath.posture import (
    AROUND,
    CONTINUITY_STEP,
    PostureField,
    _angle,
    _feasible_at,
    axes_at,
    axes_from_local,
    carried_frames,
    continuous_axes,
    feasible_cell_axes,
    local_angles,
)
from sculptcam.toolpath.stripwidth import widths
from sculptcam.toolpath.surfwalk import Patch, cross, subdivide, unit

FEED_REACH = 2  # stations either side for the feed at a station (smooths the planes)

#: how the written postures are chosen (`finish_pass`): ``rule``, the §4.1 rule made
#: continuous, station by station; ``smooth``, a pass's postures chosen together
#: (`smooth_station_axes`, an extension beyond the paper)
POSTURES = ("rule", "smooth")


@dataclass(frozen=True)
class PlanContext:
    """Inputs every planner reads.

    patch : Patch (machining rectangle, knot domain; normal sign)
    field : PostureField (samples + A-map)
    cutter : Cutter (geometry.cutter)
    profile : float, τ, the chord's tolerance above the surface (material left), mm
    scallop : float, h, the most material the plan may leave anywhere, mm
    inward : float, the chord's tolerance below the surface (into the material:
        the convex stretches), mm; None means τ (the paper's symmetric rule)
    outward : float, how far the written tool may stand off the surface between
        two written points (`refine_tips`), mm; None means τ, and the strips are
        then planned for h itself (`strip_scallop`)
    postures : str, `POSTURES`: how `finish_pass` chooses the written postures

    ``memo`` is the context's cache of the pass geometries it has computed
    (`pass_geometry`, `remember_pieces`: the same pass is measured when it joins the
    coverage, again for the edge passes' coverage and end reach, and when it is
    written; each entry depends only on the context and its key, so a cached entry
    is the entry recomputed). Forked workers inherit it and return the entries they
    add, which the parent merges (`adjacent.both_sides`); a copy of the context
    (`dataclasses.replace`) starts with an empty cache.
    """

    patch: Patch
    field: PostureField
    cutter: Cutter
    profile: float
    scallop: float
    inward: float | None = None
    outward: float | None = None
    trace_step: float = 0.25
    workers: int | None = None
    postures: str = "rule"
    memo: dict = field(default_factory=dict, init=False, repr=False, compare=False)

    def __post_init__(self):
        if self.postures not in POSTURES:
            raise ArgumentError(
                f"unknown postures {self.postures!r} (expected one of {', '.join(POSTURES)})"
            )

    @property
    def strip_scallop(self) -> float:
        """The scallop the strips between passes are planned for: h − ``outward``, mm
        (the stand-off of the written tool between its points adds to it)."""
        return self.scallop - (0.0 if self.outward is None else self.outward)

    @property
    def max_step(self) -> float:
        return 2.0 * self.cutter.radius

    @property
    def station(self) -> float:
        return 0.5 * self.cutter.radius


def feeds_of(points: np.ndarray, normals: np.ndarray, reach: int = 1) -> np.ndarray:
    """Unit feed directions along a pass: differences ``reach`` points either side
    (fewer near the ends), projected onto the tangent planes. (n, 3)."""
    n = len(points)
    if n < 2:
        return np.zeros_like(points)
    i = np.arange(n)
    d = points[np.minimum(i + reach, n - 1)] - points[np.maximum(i - reach, 0)]
    d = d - np.sum(d * normals, axis=1, keepdims=True) * normals
    return unit(d)


def pass_geometry(
    ctx: PlanContext, uv: np.ndarray, reach: int = 1, max_step=None, around: int = AROUND
) -> dict:
    """CC points, normals, feeds and axes of a pass given by its parameters (n, 2).

    Axes: the §4.1 rule at each point (`posture.axes_at`), made continuous
    along the pass (`posture.continuous_axes`: no step of the rule larger than
    5° where a feasible posture nearer the previous axis exists). ``around``: how
    many of the nearest samples' A-maps must accept each posture (default
    `posture.AROUND`, the written pass's rule: planning and `finish_pass` see the
    same postures).
    """
    uv = np.asarray(uv)
    key = _geometry_key(uv, reach, max_step, around)
    known = ctx.memo.get(key)
    if known is not None:
        return dict(known)
    geo = _pass_geometry(ctx, uv, reach, max_step, around)
    # kept read-only: a caller that wrote into a remembered array would change the
    # next caller's pass (none does; this makes sure)
    geo = {k: np.array(v) for k, v in geo.items()}
    for v in geo.values():
        v.flags.writeable = False
    ctx.memo[key] = geo
    return dict(geo)


def _geometry_key(uv: np.ndarray, reach, max_step, around) -> tuple:
    steps = None if max_step is None else np.asarray(max_step, dtype=float)
    return (
        "pass_geometry",
        uv.dtype.str,
        uv.shape,
        uv.tobytes(),
        int(reach),
        None if steps is None else (steps.shape, steps.tobytes()),
        int(around),
    )


def known_station_geometry(ctx: PlanContext, uv: np.ndarray):
    """The context's remembered entry ``(key, geometry)`` of `station_geometry` for the
    pass ``uv``, or None (`adjacent.both_sides` hands it to its worker with the pass)."""
    st, _, limit = station_index(ctx, uv)
    key = _geometry_key(np.asarray(st), FEED_REACH, limit, AROUND)
    known = ctx.memo.get(key)
    return None if known is None else (key, known)


def _pass_geometry(ctx: PlanContext, uv, reach, max_step, around) -> dict:
    g = ctx.patch.local(uv)
    pts, nrm = g["S"], g["n"]
    feeds = feeds_of(pts, nrm, reach)
    axes = axes_at(ctx.field, pts, feeds, normals=nrm, around=around)
    if max_step is None:
        max_step = CONTINUITY_STEP
    _, near = ctx.field.tree.query(pts, k=min(max(1, around), ctx.field.samples.m))
    near = np.asarray(near).reshape(len(pts), -1)
    axes = continuous_axes(ctx.field, near, axes, max_step, normals=nrm)
    if around > 1:
        axes = lean_off_bound(ctx, near, axes, nrm)
    return {"uv": uv, "cc": pts, "normal": nrm, "feed": feeds, "axis": axes}


#: how far (rad) a posture keeps above the lower bound of the A-maps around it
#: (`lean_off_bound`)
LEAN_MARGIN = np.radians(0.25)


def lean_off_bound(ctx: PlanContext, near: np.ndarray, axes: np.ndarray, normals) -> np.ndarray:
    """``axes`` leaning `LEAN_MARGIN` more where leaning that much less would leave the
    A-maps of the samples ``near`` (N, A) (and leaning more stays inside them).

    The A-maps are checked with the tool at the sample points; between them the
    heel's clearance is interpolated. On the chair seat's dish a posture at the
    four samples' λ_min gouged 0.011 mm with the flat bottom's rim 11 mm from
    the contact; the rim rises about 0.19 mm per degree of lean.
    """
    frames = carried_frames(ctx.field, near[:, 0], normals)
    lam = np.arccos(np.clip(np.sum(frames[:, 2, :] * axes, axis=1), -1.0, 1.0))
    theta = local_angles(frames, axes)
    low = lam > LEAN_MARGIN
    if not low.any():
        return axes
    down = axes_from_local(frames, lam - LEAN_MARGIN, theta)
    near_bound = low & ~_feasible_at(ctx.field, near, down, frames)
    if not near_bound.any():
        return axes
    i = np.flatnonzero(near_bound)
    up = axes_from_local(frames[i], lam[i] + LEAN_MARGIN, theta[i])
    ok = _feasible_at(ctx.field, near[i], up, frames[i])
    out = axes.copy()
    out[i[ok]] = up[ok]
    return out


def station_index(ctx: PlanContext, uv: np.ndarray):
    """A pass's stations: its CC points plus uv-linear subdivisions so that no gap
    exceeds ``ctx.station``; the row of each CC point among them; and the continuity
    limit per station (`CONTINUITY_STEP` at every station. Dividing it among the
    stations of a CC step, so that neighbouring CC points stay within 5°, was
    measured on the chair seat: the A-map's 1° × 5° cells rarely hold a posture
    that close, the fallback steps add up to 16–20° anyway, and the A-map plan
    grew from 105 to 186 passes with more ground uncut).

    Returns
    -------
    stations (N, 2), rows (n,) int, max_step (N,) radians
    """
    stations, rows = subdivide(ctx.patch, np.asarray(uv, dtype=float), ctx.station)
    return stations, rows, np.full(len(stations), CONTINUITY_STEP)


def station_geometry(ctx: PlanContext, uv: np.ndarray, around: int = AROUND):
    """`pass_geometry` over a pass's stations (feeds from `FEED_REACH` stations either
    side, continuity limits of `station_index`): the postures the pass is cut with.

    Returns (stations geometry dict, rows of the CC points)."""
    st, rows, limit = station_index(ctx, uv)
    return pass_geometry(ctx, st, reach=FEED_REACH, max_step=limit, around=around), rows


def finish_pass(ctx: PlanContext, uv: np.ndarray) -> dict:
    """The written pass: CC points, normals, feeds, axes and CL (tool tip) points.

    Postures come from `pass_geometry` over the pass's *stations* (its CC points
    with subdivisions ≤ ``ctx.station``, feeds from two stations either side),
    read at the CC points: exactly the axes the strip widths were computed with
    when the next pass was placed (`adjacent.candidates`, `adjacent.Coverage`),
    so the scallop the plan promised is the one it cuts. (Over the CC points
    alone, up to 2R apart, the continuity rule's 5° steps and the feeds differ.)
    The postures must be accepted by the A-maps of all `posture.AROUND` samples
    around each station, while planning too (on the chair seat a posture the
    nearest sample alone accepted gouged by 0.023 mm; planning with the nearest
    sample alone placed the next pass for strips up to 5× wider than the written
    postures cut, and left a 3 mm uncut crescent where two fronts met).
    Upright points (λ = 0) are placed at the λ → 0⁺ limit toward the feed
    (`cutter.cl_point`'s ``lean``), so the tip never jumps by R − r_f.

    Between two written points the machine turns the axis from one posture to the
    other; where that passes a station at a posture outside the station's A-map
    (its λ has to rise and fall between two CC points, for instance), the station
    is written too (`posture_rows`): the chord rule spaces CC points for the
    surface, not for the postures the tool needs on the way.

    With ``ctx.postures == "smooth"`` the stations' postures are chosen together
    (`smooth_station_axes`) before the rows are picked, and every later check holds
    them to the strips of the planned postures.
    """
    geo, at = station_geometry(ctx, uv, around=AROUND)
    planned = None
    if ctx.postures == "smooth" and len(geo["cc"]) >= 2:
        axes, planned = smooth_station_axes(ctx, geo)
        geo = dict(geo, axis=axes)
    rows = posture_rows(ctx, geo, at, planned)
    out = {key: value[rows] for key, value in geo.items()}
    out["cc"] = ctx.patch.points(out["uv"])
    out["cl"] = cl_point(ctx.cutter, out["cc"], out["normal"], out["axis"], lean=out["feed"])
    return refine_tips(ctx, out)


#: relative narrowing of a station's strip (slerped axis vs planned) that writes it
STRIP_SHRINK = 0.01

#: axis turn between two written points above which `refine_tips` checks the
#: halfway posture against the A-maps (rad)
CHECK_TURN = np.radians(2.0)

#: shortest CC step `refine_tips` halves, mm, unless the axis turns by more than
#: `MIN_TIP_TURN` across it
MIN_TIP_STEP = 0.05

#: axis turn across a gap above which `refine_tips` halves it however short its CC
#: step (rad): where a pass pivots about a CC point (a tilted tool's lean changing by
#: 10° over 0.04 mm at a pass end) the tip moves on an arc about the contact and the
#: machine's straight tip move cuts inside it (0.014 mm deep on the bridge sample at
#: a 10° turn, 5 mm from the contact)
MIN_TIP_TURN = np.radians(0.5)

#: most times `refine_tips` halves one gap (a gap 2⁻²⁰ of a step is a point)
MAX_TIP_DEPTH = 20

#: how far (rad) the halfway lean may fall below both ends' leans before
#: `refine_tips` checks it against the A-maps, however little the axis turns (where
#: a pass pivots about a sharp corner the lean's side swings round at λ_min while
#: the axis turns < 1° per step; the slerp between leans 3° toward sides 30° apart
#: passes 2.9°, and the flat bottom's heel, 11 mm away, cut the chair seat's dish
#: by 0.017 mm)
LEAN_DIP = np.radians(0.05)


def refine_tips(ctx: PlanContext, out: dict) -> dict:
    """Midpoints where the machine's straight tip move would leave the surface.

    Between two written points the tip moves on the straight CL segment while the
    axis turns (slerp). At the CC midpoint (uv halfway along the pass) the tool
    with the halfway axis touches the surface with its tip at ``cl_mid``; the
    machine's tip is at the CL midpoint instead. Their difference along the
    normal is how far the tool passes into (below ``−inward``) or off (above ``outward``)
    the surface there: the chord rule measures the CC curve, this measures the
    tool, whose tip path bends where the axis turns (on the chair seat a 3 mm step
    with a 1.8° turn at λ = 1° dipped 0.0055 mm between two exact poses). Such a
    gap is split at its midpoint, recursively, down to `MIN_TIP_STEP` (and, where the
    axis turns across it by more than `MIN_TIP_TURN`, further: a pivot).

    Where the axis turns more than `CHECK_TURN`, or the halfway lean falls more
    than `LEAN_DIP` below both ends' (a pivot), and the halfway axis is outside
    the A-maps around the midpoint (where a
    pass turns sharply its lean turns with the feed, and the slerp between two
    leans 3° apart passed λ = 1.9° where 3° was needed: 0.047 mm gouge), the
    midpoint is written with the rule's own posture if that is accepted and
    within `CONTINUITY_STEP` of both ends; else, if the ends are more than that
    apart, the gap is marked ``break`` (`split_at_breaks`).
    """
    inward = ctx.profile if ctx.inward is None else ctx.inward
    outward = ctx.profile if ctx.outward is None else ctx.outward
    k_around = min(AROUND, ctx.field.samples.m)
    rows = [{key: out[key][i] for key in out} for i in range(len(out["cc"]))]
    for r in rows:
        r["break"] = False
    result = [rows[0]]
    for target in rows[1:]:
        stack = [(result[-1], target, 0)]
        done = []
        while stack:
            p, q, depth = stack.pop()
            if p is None:  # a break's first point: written as it is
                done.append(q)
                continue
            mid = None
            if depth < MAX_TIP_DEPTH and (
                np.linalg.norm(q["cc"] - p["cc"]) > MIN_TIP_STEP
                or float(p["axis"] @ q["axis"]) < np.cos(MIN_TIP_TURN)
            ):
                mid = _midpoint(ctx, p, q)
                turned = (
                    float(p["axis"] @ q["axis"]) < np.cos(CHECK_TURN)
                    or _lean(mid) < min(_lean(p), _lean(q)) - LEAN_DIP
                )
                if turned:
                    _, near = ctx.field.tree.query(mid["cc"][None], k=k_around)
                    near = np.asarray(near).reshape(1, -1)
                    frame = carried_frames(ctx.field, near[:, 0], mid["normal"][None])
                if turned and not _feasible_at(ctx.field, near, mid["axis"][None], frame)[0]:
                    # the turn passes a posture the A-maps refuse: write the rule's
                    # posture there if it is accepted and within the continuity
                    # step of both ends, else (a big turn) cut no further here
                    rule = axes_at(
                        ctx.field, mid["cc"][None], mid["feed"][None],
                        normals=mid["normal"][None], around=k_around,
                    )[0]  # fmt: skip
                    cos_step = np.cos(CONTINUITY_STEP)
                    if (
                        _feasible_at(ctx.field, near, rule[None], frame)[0]
                        and float(rule @ p["axis"]) >= cos_step
                        and float(rule @ q["axis"]) >= cos_step
                    ):
                        mid = _with_axis(ctx, mid, rule)
                        stack.append((mid, q, depth + 1))
                        stack.append((p, mid, depth + 1))
                        continue
                    if float(p["axis"] @ q["axis"]) < cos_step:
                        # the pass breaks between p and q: the piece before ends at
                        # the midpoint with (nearly) p's posture, the piece after
                        # starts there with q's, so no ground between them is left
                        # uncut; both halves are refined again (they may break
                        # nearer p or q), down to MIN_TIP_STEP
                        left = _posture_near(ctx, mid, p["axis"], near, frame)
                        right = dict(_posture_near(ctx, mid, q["axis"], near, frame))
                        right["break"] = True
                        stack.append((right, q, depth + 1))
                        stack.append((None, right, depth + 1))
                        stack.append((p, left, depth + 1))
                        continue
                if _tip_within(ctx, mid, 0.5 * (p["cl"] + q["cl"]), inward, outward):
                    mid = None
            elif depth >= MAX_TIP_DEPTH and float(p["axis"] @ q["axis"]) < np.cos(MIN_TIP_TURN):
                # a turn on the spot the halving cannot resolve (the postures on
                # either side of one CC point fall apart): the tool pivots about the
                # point through exact poses where the A-maps accept every one of
                # them, else the pass breaks here instead of swinging the tool
                pivot = _pivot(ctx, p, q, k_around)
                if pivot is None:
                    q = dict(q, **{"break": True})
                else:
                    done.extend(pivot)
            if mid is None:
                done.append(q)
            else:
                stack.append((mid, q, depth + 1))
                stack.append((p, mid, depth + 1))
        # ``done`` holds the points in pass order (left halves are popped first)
        result.extend(done)
    return {key: np.array([r[key] for r in result]) for key in [*out, "break"]}


#: degrees: the most a turn on the spot (`_pivot`) may lean the tool beyond both ends'
#: leans to pass round postures the A-maps refuse, and the step it tries them in
PIVOT_LIFT_DEG = 30.0
PIVOT_LIFT_STEP_DEG = 1.0


def _pivot(ctx, p: dict, q: dict, k_around: int) -> list[dict] | None:
    """The poses of a turn on the spot from ``p``'s axis to ``q``'s at ``q``'s CC point.

    The tool keeps touching the CC point (each pose has its exact CL point) while
    its axis turns in steps of at most `MIN_TIP_TURN`, so the straight tip moves
    between them stay within a negligible sag of the arc the tip turns on. The
    route is the great circle between the two axes where the A-maps around the
    point accept every pose on it; else, with the leans λ and azimuths θ of the
    local frame, to a common lean, round in θ at that lean, and back, at the
    common lean nearest the ends' (in steps of `PIVOT_LIFT_STEP_DEG`, up to
    `PIVOT_LIFT_DEG` above the larger end lean or below the smaller) whose every
    pose the A-maps accept: below the smallest free lean a fillet cutter gouges
    behind the contact, above the largest the holder meets the scene, and the
    way round is through the free band between them. None when no route is
    free: the pass breaks there instead of swinging the tool through refused
    postures.
    """
    turn = float(np.arccos(np.clip(p["axis"] @ q["axis"], -1.0, 1.0)))
    if turn <= MIN_TIP_TURN:
        return []
    _, near = ctx.field.tree.query(q["cc"][None], k=k_around)
    near = np.asarray(near).reshape(1, -1)
    frame = carried_frames(ctx.field, near[:, 0], q["normal"][None])

    def free(axes):
        idx = np.repeat(near, len(axes), axis=0)
        return bool(np.all(_feasible_at(ctx.field, idx, axes, np.repeat(frame, len(axes), 0))))

    here = dict(q, **{"break": False})
    k = int(np.ceil(turn / MIN_TIP_TURN))
    axes = slerp_rows(p["axis"], q["axis"], np.arange(1, k) / k)
    if free(axes):
        return [_with_axis(ctx, here, a) for a in axes]
    x, y, n = frame[0]
    lean = [float(np.arccos(np.clip(v @ n, -1.0, 1.0))) for v in (p["axis"], q["axis"])]
    az = [float(np.arctan2(v @ y, v @ x)) for v in (p["axis"], q["axis"])]
    d_az = (az[1] - az[0] + np.pi) % (2.0 * np.pi) - np.pi
    steps = np.radians(np.arange(0.0, PIVOT_LIFT_DEG + 1e-9, PIVOT_LIFT_STEP_DEG))
    # the common lean nearest the ends' first: up from the larger, down from the smaller
    tops = [t for s in steps for t in (max(lean) + s, min(lean) - s)]
    for top in tops:
        if not 0.0 <= top < np.radians(89.0):
            continue
        legs = []
        for a, b, t0, t1 in ((az[0], az[0], lean[0], top), (az[0], az[0] + d_az, top, top),
                             (az[0] + d_az, az[0] + d_az, top, lean[1])):  # fmt: skip
            span = abs(t1 - t0) + abs(b - a) * np.sin(top)
            if span <= 1e-12:
                continue
            m = max(1, int(np.ceil(span / MIN_TIP_TURN)))
            s = np.arange(1, m + 1) / m
            th, la = a + s * (b - a), t0 + s * (t1 - t0)
            legs.append(
                np.sin(la)[:, None] * (np.cos(th)[:, None] * x + np.sin(th)[:, None] * y)
                + np.cos(la)[:, None] * n
            )
        axes = unit(np.concatenate(legs)[:-1])  # the last pose is q's own
        if free(axes):
            return [_with_axis(ctx, here, a) for a in axes]
    return None


def _tip_within(ctx, mid: dict, tip: np.ndarray, inward: float, outward: float) -> bool:
    """Whether the machine's tool at ``tip`` with ``mid``'s axis (the halfway pose of a
    gap: straight tip move, slerped axis) stays within ``inward`` of the surface below
    and ``outward`` above, against the tool touching it at ``mid`` (a `_midpoint`).

    The machine's tool is the touching one moved by δ = tip − ``mid["cl"]``. Along the
    normal that moves it off (δ·n > 0) or into the surface. Across it, the flat
    bottom, tilted by the lean λ, comes down by up to |δ_t| tan λ over the ground
    near the contact, where its edge stands r_f (1 − cos λ) above the tangent plane.
    A lean of 4° whose side swings while the CC point stays put moves the tip 3 mm
    along a chord of its circle about the contact, 0.27 mm inside the circle, and
    the bottom cut the bridge sample 0.05 mm deep; so that drop counts against
    ``inward`` too.
    """
    n = mid["normal"]
    delta = tip - mid["cl"]
    dev = float(delta @ n)
    across = float(np.linalg.norm(delta - dev * n))
    lean = min(_lean(mid), np.radians(89.0))
    edge = ctx.cutter.corner_radius * (1.0 - np.cos(lean))
    drop = max(0.0, across * np.tan(lean) - edge)
    return -inward <= dev - drop and dev <= outward


def split_at_breaks(out: dict) -> list[dict]:
    """A written pass (`finish_pass`) cut apart where `refine_tips` found that the
    axis turn between two points passes postures the A-maps refuse (the feasible
    postures there fall apart, e.g. under the chair seat's arch the tool leans
    −Y on one side of a point and +Y on the other): the post-processor links the
    pieces (retract, reorient, approach) instead of swinging the tool through the
    obstacle. Pieces of one point are dropped (there is no move to cut). The
    ``break`` key is removed."""
    brk = np.asarray(out.get("break", np.zeros(len(out["cc"]), dtype=bool)), dtype=bool)
    keys = [k for k in out if k != "break"]
    starts = [0, *np.flatnonzero(brk).tolist(), len(brk)]
    pieces = []
    for a, b in zip(starts[:-1], starts[1:], strict=True):
        if b - a >= 2:
            pieces.append({k: np.asarray(out[k])[a:b] for k in keys})
    return pieces


def _lean(point: dict) -> float:
    """The angle between a pass point's axis and its normal, rad."""
    return _angle(float(point["axis"] @ point["normal"]))


def _pieces_key(uv) -> tuple:
    uv = np.asarray(uv)
    return ("written_pieces", uv.dtype.str, uv.shape, uv.tobytes())


def _write(ctx: PlanContext, uv) -> list[dict]:
    """The written pieces of one pass (`finish_pass`, then `split_at_breaks`)."""
    return split_at_breaks(finish_pass(ctx, np.asarray(uv)))


def remember_pieces(ctx: PlanContext, uv) -> None:
    """Write the pass ``uv`` now (`finish_pass`, `split_at_breaks`) and keep its pieces
    in the context for `written_pieces` (a pure function of the context and ``uv``:
    `adjacent.both_sides`'s worker writes the passes while the right side is planned)."""
    key = _pieces_key(uv)
    if key not in ctx.memo:
        pieces = _write(ctx, uv)
        for piece in pieces:
            for v in piece.values():
                if isinstance(v, np.ndarray):
                    v.flags.writeable = False
        ctx.memo[key] = pieces


def written_pieces(ctx: PlanContext, uvs, owners: bool = False):
    """The written pieces of passes given by their CC parameters, in order
    (`finish_pass`, `split_at_breaks`; over ``ctx.workers`` cores, `sculptcam.parallel.pmap`).
    Passes written before (`remember_pieces`) are taken from the context (copies).
    With ``owners``, also the index into ``uvs`` of each piece's pass (a pass may
    be written as several pieces, or as none)."""
    uvs = list(uvs)
    known = [ctx.memo.get(_pieces_key(uv)) for uv in uvs]
    todo = [i for i, k in enumerate(known) if k is None]
    fresh = pmap(
        lambda uv: _write(ctx, uv), [uvs[i] for i in todo], workers=ctx.workers, first_here=True
    )
    out, owner = [], []
    fresh = iter(fresh)
    for i, pieces in enumerate(known):
        if pieces is None:
            pieces = next(fresh)
        else:
            pieces = [{k: np.array(v) for k, v in piece.items()} for piece in pieces]
        out.extend(pieces)
        owner.extend([i] * len(pieces))
    return (out, owner) if owners else out


def _posture_near(ctx, point: dict, axis, near, frame) -> dict:
    """``point`` with ``axis`` if the A-maps around it (``near`` (1, A), carried
    ``frame``) accept it there, else with their usable cell nearest ``axis``."""
    if _feasible_at(ctx.field, near, axis[None], frame)[0]:
        return _with_axis(ctx, point, axis)
    cells = feasible_cell_axes(ctx.field, int(near[0, 0]), frame[0], also=near[0, 1:])
    if cells.shape[0] == 0:
        return _with_axis(ctx, point, axis)
    return _with_axis(ctx, point, cells[int(np.argmax(cells @ axis))])


def _with_axis(ctx, point: dict, axis: np.ndarray) -> dict:
    """``point`` (a `_midpoint` dict) with another tool axis and its CL point."""
    cl = cl_point(
        ctx.cutter, point["cc"][None], point["normal"][None], axis[None], lean=point["feed"][None]
    )[0]
    return dict(point, axis=axis, cl=cl)


def _midpoint(ctx, p, q) -> dict:
    """The pass point halfway (in uv) between written points ``p`` and ``q``: its CC
    point, normal, feed, the slerped axis (the one the machine passes there anyway;
    `posture_rows` has already written the stations where that leaves the A-map)
    and the CL point that puts the tool on the CC point with it."""
    uv = 0.5 * (p["uv"] + q["uv"])
    g = ctx.patch.local(uv[None])
    cc, n = g["S"][0], g["n"][0]
    f = p["feed"] + q["feed"]
    f = unit((f - (f @ n) * n)[None])[0]
    V = slerp_rows(p["axis"], q["axis"], np.array([0.5]))[0]
    cl = cl_point(ctx.cutter, cc[None], n[None], V[None], lean=f[None])[0]
    return {"uv": uv, "cc": cc, "normal": n, "feed": f, "axis": V, "cl": cl, "break": False}


def posture_rows(ctx: PlanContext, geo: dict, at: np.ndarray, planned=None) -> np.ndarray:
    """Station rows to write: the CC rows ``at``, plus every station where the axis
    slerped between the written neighbours (by arclength) leaves the station's A-map
    (`posture._feasible_at` at its nearest sample, in its own frame) or narrows the
    station's strip on either side by more than `STRIP_SHRINK` of the width the
    next pass was placed with (the plan's scallop holds only for the planned
    postures: on the chair seat, lens-shaped scallops up to 0.19 mm sat halfway
    along 12 mm steps). A gap with such a station is split at the worst-placed one
    (farthest from both ends), and its two halves are checked in turn; each gap is
    checked once. ``planned`` : (2, N) float, mm, the (w_left, w_right) the strips were
    planned with (default: those of ``geo``'s axes).
    """
    pts, axes, nrm, feeds = geo["cc"], geo["axis"], geo["normal"], geo["feed"]
    kb = ctx.patch.normal_curvature(geo["uv"], unit(cross(nrm, feeds)))
    if planned is None:
        planned = np.array(widths(ctx.cutter, nrm, feeds, axes, kb, ctx.strip_scallop))
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
    _, around = ctx.field.tree.query(pts, k=min(AROUND, ctx.field.samples.m))
    around = np.asarray(around).reshape(len(pts), -1)
    frames = carried_frames(ctx.field, around[:, 0], nrm)
    first = sorted({int(r) for r in at})
    rows = set(first)
    gaps = list(zip(first[:-1], first[1:], strict=True))
    while gaps:
        a, b = gaps.pop()
        if b - a < 2:
            continue
        mid = np.arange(a + 1, b)
        t = (s[mid] - s[a]) / max(s[b] - s[a], 1e-12)
        V = slerp_rows(axes[a], axes[b], t)
        bad = ~_feasible_at(ctx.field, around[mid], V, frames[mid])
        w = np.array(widths(ctx.cutter, nrm[mid], feeds[mid], V, kb[mid], ctx.strip_scallop))
        bad |= np.any(w < (1.0 - STRIP_SHRINK) * planned[:, mid], axis=0)
        if bad.any():
            tc = t[bad]
            c = int(mid[bad][np.argmax(np.minimum(tc, 1 - tc))])
            rows.add(c)
            gaps += [(a, c), (c, b)]
    return np.array(sorted(rows), dtype=int)


#: a cell whose second-order strip (`smooth.strip_proxy`) is below this fraction of
#: the planned posture's is not offered to the optimiser (`smooth_station_axes`)
PROXY_KEEP = 0.97

#: the optimiser's pull toward the planned posture: cost per radian off it, per station
PULL = 1e-3


def smooth_station_axes(ctx: PlanContext, geo: dict) -> tuple[np.ndarray, np.ndarray]:
    """A pass's station axes chosen together: the least total turn (`smooth.best_postures`)
    over the postures each station may be written with.

    A station may take its planned posture (``geo["axis"]``: the §4.1 rule made
    continuous, the posture the strips and the next passes were planned with) or a
    (θ, λ) grid cell of its A-maps that

    - is usable in the A-maps of all `posture.AROUND` samples around it, read in the
      station's carried frame (the written postures' cell test, `posture._feasible_at`),
      after the lean margin (`lean_off_bound`);
    - keeps both strip half-widths at least (1 − `STRIP_SHRINK`) of the planned
      posture's (the scallop between this pass and its neighbours was planned with
      those; `posture_rows` holds the slerps between written points to the same);
    - at the pass's first and last station, keeps the cut's reach along the feed
      likewise (`adjacent.end_reach`: the edge passes were placed with it).

    Cells whose second-order strip is below `PROXY_KEEP` of the planned posture's are
    skipped before the exact widths (`smooth.strip_proxy`: on both chair-seat plans
    every cell that keeps its strips exactly has a proxy of at least 0.990 of the
    planned posture's). The cost is Σ∠ΔV between
    neighbouring stations, with steps above `smooth.MAX_STEP` penalised, plus `PULL`
    per radian off the planned posture (among equally smooth choices, the planned
    one), plus `smooth.TIP_WEIGHT` per mm the tip's offset from the CC point changes
    between neighbouring stations beyond the larger of their distance and the planned
    postures' own change there (a lean that swings round at a small λ moves the tip
    by up to 2(R − r_f), and the straight tip move between them sweeps the flat
    bottom through the surface), plus `smooth.ROTARY_WEIGHT` per radian the A/C
    machine's rotary axes turn between neighbouring stations (`smooth.rotary_angles`:
    near the pole a small turn of the axis is a large turn of C). The planned
    postures are one of the choices, so the chosen axes turn no more than theirs do
    (in angle, steps above the continuity step, tip moves beyond the allowance and
    rotary turns counted).

    Returns
    -------
    axes : (N, 3) float, unit, the stations' axes
    planned : (2, N) float, mm, the planned postures' (w_left, w_right)
    """
    pts, nrm, feeds, rule = geo["cc"], geo["normal"], geo["feed"], geo["axis"]
    N = len(pts)
    h = ctx.strip_scallop
    kb = ctx.patch.normal_curvature(geo["uv"], unit(cross(nrm, feeds)))
    planned = np.array(widths(ctx.cutter, nrm, feeds, rule, kb, h))
    _, near = ctx.field.tree.query(pts, k=min(AROUND, ctx.field.samples.m))
    near = np.asarray(near).reshape(N, -1)
    frames = carried_frames(ctx.field, near[:, 0], nrm)
    cells, point = smooth.free_cells(ctx.field, near, frames)
    low = PROXY_KEEP * smooth.strip_proxy(ctx.cutter, nrm, feeds, rule, kb, h)
    proxy = smooth.strip_proxy(ctx.cutter, nrm[point], feeds[point], cells, kb[point], h)
    cells, point = cells[proxy >= low[point]], point[proxy >= low[point]]
    cells = lean_off_bound(ctx, near[point], cells, nrm[point])
    keep = 1.0 - STRIP_SHRINK
    (left,) = widths(ctx.cutter, nrm[point], feeds[point], cells, kb[point], h, sides=(1,))
    ok = left >= keep * planned[0, point]
    i = np.flatnonzero(ok)  # the right side only where the left one holds
    (right,) = widths(ctx.cutter, nrm[point[i]], feeds[point[i]], cells[i], kb[point[i]], h,
                      sides=(-1,))  # fmt: skip
    ok[i] = right >= keep * planned[1, point[i]]
    for end in (0, N - 1):
        at = np.flatnonzero(ok & (point == end))
        if at.size:
            reach = _end_reach(ctx, geo, end, np.vstack([rule[end], cells[at]]))
            ok[at[reach[1:] < keep * reach[0]]] = False
    axes = np.concatenate([rule, cells[ok]])
    owner = np.concatenate([np.arange(N), point[ok]])
    order = np.argsort(owner, kind="stable")  # each station's planned posture first
    axes, owner = axes[order], owner[order]
    offsets = np.searchsorted(owner, np.arange(N + 1))
    off = 2.0 * np.arcsin(np.minimum(1.0, 0.5 * np.linalg.norm(axes - rule[owner], axis=1)))
    tips = cl_point(ctx.cutter, pts[owner], nrm[owner], axes, lean=feeds[owner]) - pts[owner]
    own = tips[offsets[:-1]]  # the planned postures' tip offsets
    free = np.maximum(
        np.linalg.norm(np.diff(pts, axis=0), axis=1), np.linalg.norm(np.diff(own, axis=0), axis=1)
    )
    choice, _ = smooth.best_postures(
        axes, offsets, node_cost=PULL * off, tips=tips, tip_free=free,
        rotary=smooth.rotary_angles(axes),
    )  # fmt: skip
    return axes[offsets[:-1] + choice], planned


def _end_reach(ctx: PlanContext, geo: dict, row: int, axes: np.ndarray) -> np.ndarray:
    """How far the cut reaches along the feed beyond station ``row`` with each of
    ``axes`` (M, 3), mm (M,) (`adjacent.end_reach`'s measure)."""
    n, f = geo["normal"][row], geo["feed"][row]
    m = len(axes)
    kf = ctx.patch.normal_curvature(geo["uv"][row][None], f[None])
    b = unit(cross(n[None], f[None]))
    wl, wr = widths(
        ctx.cutter, np.tile(n, (m, 1)), np.tile(b, (m, 1)), axes, np.repeat(kf, m),
        ctx.strip_scallop,
    )  # fmt: skip
    return np.minimum(wl, wr)
