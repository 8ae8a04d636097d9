"""The written pass: cutting at breaks, axis slerp, tip refinement, link order.

Oracles: a plain loop (`split_at_breaks`), great-circle identities (`slerp_rows`),
the offset circle of a cylinder and a brute-force signed distance (`refine_tips`),
the link cost d + LINK_TURN_MM · turn computed here (`nearest_end_order`).
"""

import dataclasses
import math

import numpy as np
import pytest
from helpers import random_unit, synthetic_amap

from sculptcam.geometry import analytic
from sculptcam.geometry.cutter import Cutter, cl_point, signed_distance
from sculptcam.job import Tolerances
from sculptcam.sampling import sample_surface
from sculptcam.toolpath import plan as P
from sculptcam.toolpath import planner as stage
from sculptcam.toolpath.posture import axes_from_local, carried_frames, local_angles

# ---------------------------------------------------------------------------
# split_at_breaks


def reference_pieces(brk):
    """Row lists of the pieces: a flagged row starts a new piece; one-row pieces go."""
    pieces, cur = [], []
    for i, flag in enumerate(brk):
        if flag:
            pieces.append(cur)
            cur = [i]
        else:
            cur.append(i)
    pieces.append(cur)
    return [p for p in pieces if len(p) >= 2]


def test_split_at_breaks_matches_a_plain_loop():
    rng = np.random.default_rng(7)
    patterns = [
        np.zeros(6, bool),
        np.array([1, 0, 0, 1, 1, 0, 0, 1], bool),  # first, consecutive and last flagged
        np.array([0, 1, 0, 1, 0], bool),  # only one-row pieces after the first
    ]
    patterns += [rng.random(int(rng.integers(1, 15))) < 0.35 for _ in range(200)]
    for brk in patterns:
        n = len(brk)
        out = {
            "cc": rng.normal(size=(n, 3)),
            "uv": rng.normal(size=(n, 2)),
            "axis": rng.normal(size=(n, 3)),
            "row": np.arange(n),
            "break": brk.copy(),
        }
        pieces = P.split_at_breaks(out)
        expected = reference_pieces(brk)
        assert len(pieces) == len(expected)
        for piece, rows in zip(pieces, expected, strict=True):
            assert set(piece) == {"cc", "uv", "axis", "row"}  # "break" removed
            for key in piece:
                assert np.array_equal(piece[key], out[key][rows])


def test_split_at_breaks_without_break_key_is_one_piece():
    out = {"cc": np.arange(12.0).reshape(4, 3), "uv": np.arange(8.0).reshape(4, 2)}
    (piece,) = P.split_at_breaks(out)
    assert np.array_equal(piece["cc"], out["cc"]) and np.array_equal(piece["uv"], out["uv"])
    assert P.split_at_breaks({"cc": np.zeros((1, 3))}) == []


# ---------------------------------------------------------------------------
# slerp_rows


def angle(a, b):
    return np.arctan2(np.linalg.norm(np.cross(a, b), axis=-1), np.sum(a * b, axis=-1))


def test_slerp_rows_is_the_constant_speed_great_circle():
    rng = np.random.default_rng(11)
    A, B = random_unit(rng, 300), random_unit(rng, 300)
    t = np.concatenate([[0.0, 1.0, 0.5], rng.random(20)])
    for a, b in zip(A, B, strict=True):
        omega = angle(a, b)
        if omega > math.pi - 1e-3:
            continue  # antipodal: no unique great circle
        V = P.slerp_rows(a, b, t)
        assert V.shape == (len(t), 3)
        assert np.allclose(np.linalg.norm(V, axis=1), 1.0, atol=1e-12)
        assert np.allclose(V[0], a, atol=1e-12) and np.allclose(V[1], b, atol=1e-12)
        assert np.allclose(angle(a[None], V), t * omega, atol=1e-9)
        assert np.allclose(angle(V, b[None]), (1 - t) * omega, atol=1e-9)
        # on the great circle through a and b
        assert np.allclose(V @ np.cross(a, b), 0.0, atol=1e-12)


def test_slerp_rows_of_equal_or_nearly_equal_vectors():
    a = np.array([0.0, 0.6, 0.8])
    t = np.linspace(0, 1, 7)
    assert np.allclose(P.slerp_rows(a, a, t), a, atol=1e-15)
    b = a + np.array([1e-11, 0.0, 0.0])
    b /= np.linalg.norm(b)
    V = P.slerp_rows(a, b, t)
    assert np.allclose(np.linalg.norm(V, axis=1), 1.0) and np.allclose(V, a, atol=1e-10)


# ---------------------------------------------------------------------------
# refine_tips on a cylinder (ρ = 20, axis y = 0, z = ρ), passed around its arc

RHO = 20.0
TAU, TAU_IN = 0.01, 0.002
U0 = 30.0  # x = U0 − L/2 = 0


def cyl_context(normal, cutter):
    """'flip': the outside (convex, normal away from the axis); 'keep': the trough."""
    surf = analytic.cylinder(RHO, 60.0, 120.0)
    smp = sample_surface(surf, ((0, 1), (0, 1)), 9, 9, normal=normal)
    amap = synthetic_amap(np.zeros((smp.m, 72)))
    return stage.make_context(surf, smp, amap, cutter, Tolerances(TAU, 0.05, TAU_IN))


def phi_of(points):
    return np.arctan2(points[..., 1], RHO - points[..., 2])


def tangent(phi):
    return np.stack([np.zeros_like(phi), np.cos(phi), np.sin(phi)], axis=-1)


def written_pass(ctx, v, lam_deg):
    """A hand-written pass at x = 0: axes tilted λ toward the feed (in the arc's plane)."""
    uv = np.column_stack([np.full(len(v), U0), v])
    g = ctx.patch.local(uv)
    cc, n = g["S"], g["n"]
    feed = tangent(phi_of(cc))
    lam = math.radians(lam_deg)
    axis = math.cos(lam) * n + math.sin(lam) * feed
    cl = cl_point(ctx.cutter, cc, n, axis, lean=feed)
    return {"uv": uv, "cc": cc, "normal": n, "feed": feed, "axis": axis, "cl": cl}


def tip_deviation(ctx, p, q):
    """The docstring's measure, recomputed: machine tip (CL lerp, axis slerp) minus the
    tip of the tool touching the surface at the uv midpoint, along the normal there."""
    uv = 0.5 * (p["uv"] + q["uv"])
    S = ctx.patch.surface.evaluate(uv[0], uv[1])
    n = ctx.patch.local(uv[None])["n"][0]
    V = P.slerp_rows(p["axis"], q["axis"], np.array([0.5]))[0]
    feed = tangent(phi_of(S))
    tip = cl_point(ctx.cutter, S, n, V, lean=feed)
    return float((0.5 * (p["cl"] + q["cl"]) - tip) @ n)


def rows_of(out):
    return [{k: out[k][i] for k in out} for i in range(len(out["cc"]))]


# λ ≥ 2°: with every λ feasible the posture field uses no λ = 0 cell (`usable_cells`),
# so an upright halfway axis would be refused and the gap marked ``break``
CASES = [
    ("flip", Cutter(3.0, 3.0, 30.0), 2.0),
    ("flip", Cutter(3.0, 3.0, 30.0), 5.0),
    ("flip", Cutter(3.0, 1.0, 30.0), 2.0),
    ("flip", Cutter(3.0, 1.0, 30.0), 5.0),
    ("keep", Cutter(3.0, 3.0, 30.0), 5.0),
    ("keep", Cutter(3.0, 1.0, 30.0), 5.0),
]


@pytest.mark.parametrize("normal, cutter, lam", CASES)
def test_refine_tips_keeps_the_straight_tip_move_within_tolerance(normal, cutter, lam):
    ctx = cyl_context(normal, cutter)
    src = written_pass(ctx, np.array([0.5, 0.62, 1.5]), lam)  # steps ≈ 4.6 and 15 mm
    out = P.refine_tips(ctx, src)
    assert set(out) == {*src, "break"} and not out["break"].any()
    n = len(out["cc"])
    assert n > 3 * len(src["cc"])  # the long steps were split
    # the written rows stay, in order, first and last unchanged
    v = out["uv"][:, 1]
    assert np.all(np.diff(v) > 0)
    for i in (0, -1):
        for key in src:
            assert np.array_equal(out[key][i], src[key][i])
    for j, vj in enumerate(src["uv"][:, 1]):
        (i,) = np.flatnonzero(v == vj)
        for key in src:
            assert np.array_equal(out[key][i], src[key][j])
    # new rows: points of the surface; axes on the great circle of their written gap
    # at dyadic fractions of its turn (halving in uv halves the slerp); CL points
    # that put the tool on the CC points
    g = ctx.patch.local(out["uv"])
    assert np.allclose(out["cc"], g["S"], atol=1e-9)
    assert np.allclose(out["normal"], g["n"], atol=1e-12)
    assert np.allclose(out["feed"], tangent(phi_of(out["cc"])), atol=1e-9)
    tips = cl_point(ctx.cutter, out["cc"], out["normal"], out["axis"], lean=out["feed"])
    assert np.allclose(out["cl"], tips, atol=1e-9)
    for j in range(len(src["cc"]) - 1):
        a, b = src["axis"][j], src["axis"][j + 1]
        inner = out["axis"][(v > src["uv"][j, 1]) & (v < src["uv"][j + 1, 1])]
        t = angle(a[None], inner) / angle(a, b)
        assert np.allclose(inner @ np.cross(a, b), 0.0, atol=1e-12)
        assert np.allclose(t * 1024, np.round(t * 1024), atol=1e-6)
        assert np.allclose(inner, P.slerp_rows(a, b, t), atol=1e-12)
    # every gap longer than MIN_TIP_STEP: the straight tip move is within [−τ_in, τ]
    rows = rows_of(out)
    long_gaps = 0
    for p, q in zip(rows[:-1], rows[1:], strict=True):
        if np.linalg.norm(q["cc"] - p["cc"]) <= P.MIN_TIP_STEP:
            continue
        long_gaps += 1
        dev = tip_deviation(ctx, p, q)
        assert -TAU_IN - 1e-12 <= dev <= TAU + 1e-12, (p["uv"], q["uv"], dev)
    assert long_gaps == n - 1
    # without refinement the long steps are far outside: the test can fail
    raw = rows_of(src)
    worst = max(abs(tip_deviation(ctx, p, q)) for p, q in zip(raw[:-1], raw[1:], strict=True))
    assert worst > 10 * TAU


T = np.linspace(0.0, 1.0, 9)  # fractions along a segment


def ball_gap(normal, R, cl0, cl1, V):
    """Closed form along a ball-end's straight move: the ball centre
    C(t) = CL(t) + R V(t) against the offset circle (radius ρ ± R about the axis);
    + off the surface, − into it."""
    C = cl0 * (1 - T[:, None]) + cl1 * T[:, None] + R * V
    dist = np.hypot(C[:, 1], C[:, 2] - RHO)
    return dist - (RHO + R) if normal == "flip" else (RHO - R) - dist


@pytest.mark.parametrize("normal, lam", [("flip", 2.0), ("flip", 5.0), ("keep", 5.0)])
def test_refined_ball_end_move_brute_force(normal, lam):
    """Dense CL samples on every refined segment: the ball's signed distance to dense
    surface points (`cutter.signed_distance`) equals the offset-circle closed form and
    stays within [−τ_in, τ] over the whole move, not only at the midpoint."""
    R = 3.0
    ctx = cyl_context(normal, Cutter(R, R, 30.0))
    out = P.refine_tips(ctx, written_pass(ctx, np.array([0.5, 0.62, 1.5]), lam))
    rows = rows_of(out)
    dphi = np.linspace(-0.05, 0.05, 801)  # ±1 mm of arc, 2.5 µm apart
    for p, q in zip(rows[:-1], rows[1:], strict=True):
        V = P.slerp_rows(p["axis"], q["axis"], T)
        closed = ball_gap(normal, R, p["cl"], q["cl"], V)
        assert np.all(closed >= -TAU_IN - 1e-7) and np.all(closed <= TAU + 1e-7)
        tips = p["cl"] * (1 - T[:, None]) + q["cl"] * T[:, None]
        centre = tips + R * V
        phi_c = np.arctan2(centre[:, 1], RHO - centre[:, 2])  # nearest arc point
        phi = phi_c[:, None] + dphi[None, :]
        pts = np.stack([np.zeros_like(phi), RHO * np.sin(phi), RHO - RHO * np.cos(phi)], -1)
        sd = signed_distance(ctx.cutter, pts, tips[:, None], V[:, None], holder=False)
        assert np.allclose(sd.min(axis=1), closed, atol=2e-6)


def test_refine_tips_leaves_a_fine_pass_unchanged():
    ctx = cyl_context("flip", Cutter(3.0, 3.0, 30.0))
    # arc steps ≈ 0.4 mm: sagitta 0.4² / (8ρ) = 0.001 mm ≤ τ_in
    v = np.linspace(0.9, 1.1, 9)
    src = written_pass(ctx, v, 5.0)
    steps = np.linalg.norm(np.diff(src["cc"], axis=0), axis=1)
    assert np.all(steps**2 / (8 * RHO) < TAU_IN) and np.all(steps > P.MIN_TIP_STEP)
    raw = rows_of(src)
    for p, q in zip(raw[:-1], raw[1:], strict=True):
        assert -TAU_IN <= tip_deviation(ctx, p, q) <= TAU
    out = P.refine_tips(ctx, src)
    assert not out["break"].any()
    for key in src:
        assert np.array_equal(out[key], src[key])


def test_refine_tips_stops_at_min_tip_step():
    """With τ_in ≈ 0 every gap dips too far; steps ≤ MIN_TIP_STEP are kept, longer
    ones are halved down to it."""
    ctx = dataclasses.replace(cyl_context("flip", Cutter(3.0, 3.0, 30.0)), inward=1e-12)
    src = written_pass(ctx, np.linspace(1.0, 1.008, 5), 5.0)  # ≈ 0.04 mm steps
    steps = np.linalg.norm(np.diff(src["cc"], axis=0), axis=1)
    assert np.all(steps < P.MIN_TIP_STEP) and np.all(steps > 0.5 * P.MIN_TIP_STEP)
    out = P.refine_tips(ctx, src)
    for key in src:
        assert np.array_equal(out[key], src[key])
    src = written_pass(ctx, np.array([1.0, 1.013]), 5.0)  # ≈ 0.26 mm: halved 3 times
    out = P.refine_tips(ctx, src)
    steps = np.linalg.norm(np.diff(out["cc"], axis=0), axis=1)
    assert len(out["cc"]) == 9
    assert np.all(steps <= P.MIN_TIP_STEP) and np.all(steps > 0.5 * P.MIN_TIP_STEP)


# ---------------------------------------------------------------------------
# nearest_end_order: distance + LINK_TURN_MM per degree of axis turn


def tilted(deg):
    a = math.radians(deg)
    return np.array([0.0, math.sin(a), math.cos(a)])


def a_pass(start, end, axis_start, axis_end, n=4):
    t = np.linspace(0, 1, n)[:, None]
    cl = np.asarray(start, float) * (1 - t) + np.asarray(end, float) * t
    axis = np.array([axis_start] * (n - 1) + [axis_end])
    return {
        "cl": cl,
        "cc": cl - 1.0,
        "normal": axis.copy(),
        "axis": axis,
        "uv": np.column_stack([np.arange(n), np.zeros(n)]).astype(float),
    }


def link_cost(end, axis, there, ax):
    turn = math.degrees(math.acos(max(-1.0, min(1.0, float(ax @ axis)))))
    return float(np.linalg.norm(np.asarray(there) - end)) + stage.LINK_TURN_MM * turn


def expected_next(first, candidates):
    """(index, flipped) of the cheapest end among the candidates, by the formula."""
    end, axis = first["cl"][-1], first["axis"][-1]
    costs = []
    for k, c in enumerate(candidates, start=1):
        costs.append((link_cost(end, axis, c["cl"][0], c["axis"][0]), k, False))
        costs.append((link_cost(end, axis, c["cl"][-1], c["axis"][-1]), k, True))
    best = min(costs, key=lambda c: c[0])
    assert sorted(c[0] for c in costs)[1] - best[0] > 1e-3  # a clear winner
    return best[1], best[2]


def test_link_order_prefers_no_turn_between_equally_near_ends():
    z = tilted(0.0)
    first = a_pass([-50, 0, 0], [0, 0, 0], z, z)
    turning = a_pass([5, 0, 0], [5, 80, 0], tilted(60.0), tilted(60.0))  # 5 mm, 60°
    straight = a_pass([0, -80, 0], [0, -5, 0], z, z)  # 5 mm (its end), 0°
    passes = [first, turning, straight]
    k, flip = expected_next(first, passes[1:])
    assert (k, flip) == (2, True)
    out, order = stage.nearest_end_order(passes)
    assert order == [0, 2, 1]
    assert np.array_equal(out[1]["cl"], straight["cl"][::-1])
    assert np.array_equal(out[1]["axis"], straight["axis"][::-1])
    # equal distances: without the turn term the earlier pass (the turning one) would win
    end = first["cl"][-1]
    assert np.linalg.norm(turning["cl"][0] - end) == np.linalg.norm(straight["cl"][-1] - end)


def test_link_order_a_much_nearer_end_beats_a_small_turn():
    z = tilted(0.0)
    first = a_pass([-50, 0, 0], [0, 0, 0], z, z)
    near = a_pass([1, 0, 0], [1, 80, 0], tilted(3.0), z)  # 1 mm, 3° at its start
    far = a_pass([0, -10, 0], [-60, -60, 0], z, z)  # 10 mm, 0°
    passes = [first, far, near]
    k, flip = expected_next(first, passes[1:])
    assert (k, flip) == (2, False)
    _, order = stage.nearest_end_order(passes)
    assert order[:2] == [0, 2]
    # the turn counts: 1 mm + 3° costs more than the bare 1 mm
    assert link_cost(first["cl"][-1], z, near["cl"][0], near["axis"][0]) > 1.0 + 1e-6


# ---------------------------------------------------------------------------
# a break leaves no ground uncut


def _two_sides_context():
    """A plane whose A-maps allow λ ≥ 30° only in the θ windows 80…100° (lean +Y) and
    260…280° (lean −Y): a pass along +X cannot turn from one side to the other."""
    surf = analytic.plane(20.0, 10.0)
    smp = sample_surface(surf, ((0, 1), (0, 1)), 21, 11)
    th = np.arange(72) * 5.0
    lm = np.full((smp.m, 72), np.nan)
    lm[:, ((th >= 80) & (th <= 100)) | ((th >= 260) & (th <= 280))] = 30.0
    return stage.make_context(surf, smp, synthetic_amap(lm), Cutter(3.0, 1.0, 30.0),
                              Tolerances(TAU, 0.05, TAU_IN))  # fmt: skip


def test_a_break_splits_the_gap_so_the_pieces_meet():
    ctx = _two_sides_context()
    x = np.array([-6.0, -2.0, 2.0])
    uv = np.column_stack([(x + 10.0) / 20.0, np.full(3, 0.5)])
    g = ctx.patch.local(uv)
    cc, n = g["S"], g["n"]
    feed = np.tile([1.0, 0.0, 0.0], (3, 1))
    s = math.sin(math.radians(30.0))
    c = math.cos(math.radians(30.0))
    axis = np.array([[0.0, s, c], [0.0, s, c], [0.0, -s, c]])  # +Y, +Y, then −Y
    src = {"uv": uv, "cc": cc, "normal": n, "feed": feed, "axis": axis,
           "cl": cl_point(ctx.cutter, cc, n, axis, lean=feed)}  # fmt: skip
    out = P.refine_tips(ctx, src)
    assert out["break"].sum() == 1
    first, second = P.split_at_breaks(out)
    # the pieces meet: the first ends where the second starts (the gap's midpoint)
    assert np.allclose(first["cc"][-1], second["cc"][0], atol=1e-12)
    assert np.allclose(first["cc"][-1], 0.5 * (cc[1] + cc[2]), atol=1e-9)
    # each piece keeps its side's posture up to there, with its own CL point
    assert np.allclose(first["axis"], axis[0], atol=1e-12)
    assert np.allclose(second["axis"], axis[2], atol=1e-12)
    for piece in (first, second):
        tips = cl_point(ctx.cutter, piece["cc"], piece["normal"], piece["axis"],
                        lean=piece["feed"])  # fmt: skip
        assert np.allclose(piece["cl"], tips, atol=1e-9)
    # together they cover the pass from its first CC point to its last
    assert np.allclose(first["cc"][0], cc[0]) and np.allclose(second["cc"][-1], cc[-1])


# ---------------------------------------------------------------------------
# lean_off_bound


def test_a_posture_on_the_lower_bound_leans_a_margin_more(plane):
    surf = plane
    smp = sample_surface(surf, ((0, 1), (0, 1)), 21, 11)
    amap = synthetic_amap(np.full((smp.m, 72), 10.0))  # λ ≥ 10° at every θ
    amap.feasible[:, 36:, 11:] = False  # θ ≥ 180°: only λ = 10° itself
    ctx = stage.make_context(surf, smp, amap, Cutter(3.0, 1.0, 30.0), Tolerances(TAU, 0.05))
    pts = np.array([[0.3, 0.2, 0.0]] * 4)
    _, near = ctx.field.tree.query(pts, k=4)
    n = np.tile([0.0, 0.0, 1.0], (4, 1))
    frames = carried_frames(ctx.field, near[:, 0], n)
    lam = np.radians([10.0, 20.0, 10.0, 10.5])
    th = np.radians([30.0, 30.0, 200.0, 30.0])
    out = P.lean_off_bound(ctx, near, axes_from_local(frames, lam, th), n)
    got = np.degrees(np.arccos(np.clip(out[:, 2], -1, 1)))  # plane: the lean itself
    margin = np.degrees(P.LEAN_MARGIN)
    assert got[0] == pytest.approx(10.0 + margin)  # on the bound: raised
    assert got[1] == pytest.approx(20.0)  # far from it: kept
    assert got[2] == pytest.approx(10.0)  # raising would leave the map: kept
    assert got[3] == pytest.approx(10.5)  # a margin above already: kept
    assert np.allclose(local_angles(frames, out), th)  # the lean's side is kept
