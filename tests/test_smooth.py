"""A pass's postures chosen together (`toolpath.smooth`, `plan.smooth_station_axes`).

Oracles: exhaustive enumeration of every choice on small seeded corridors (the
same least cost as the dynamic programme), closed forms (a constant axis costs
0; a lean corridor that rises by Δ costs Δ; a forced jump costs its angle plus
the penalty above the step), the second-order strip of a fillet end without
side tilt and of a ball end, and the written postures' own checks (the A-map
cell test of the samples around, the planned strip widths).
"""

import dataclasses
import itertools
import math

import numpy as np
import pytest
from helpers import random_unit, synthetic_amap

from sculptcam.errors import ArgumentError
from sculptcam.geometry import analytic
from sculptcam.geometry.cutter import Cutter, cl_point
from sculptcam.job import Tolerances
from sculptcam.sampling import sample_surface
from sculptcam.toolpath import plan as P
from sculptcam.toolpath import smooth
from sculptcam.toolpath.planner import make_context
from sculptcam.toolpath.posture import (
    AROUND,
    _feasible_at,
    carried_frames,
    feasible_cell_axes,
    posture_field,
)
from sculptcam.toolpath.stripwidth import widths
from sculptcam.toolpath.surfwalk import cross, unit


def angle(a, b):
    """Angle between unit vectors (..., 3), computed differently from the module."""
    return np.arctan2(np.linalg.norm(np.cross(a, b), axis=-1), np.sum(a * b, axis=-1))


def machine_turn(a, b):
    """|ΔA| + |ΔC| of an A/C table-tilting machine between tool axes a and b (3,) on one
    branch, rad, from the machine's own inverse kinematics (A = −tilt, C = atan2(−x, −y)),
    C the short way round."""
    (ta, ca), (tb, cb) = (
        (math.acos(max(-1.0, min(1.0, v[2]))), math.atan2(0.0 - v[0], 0.0 - v[1])) for v in (a, b)
    )
    dc = (cb - ca) % (2.0 * math.pi)
    return abs(tb - ta) + min(dc, 2.0 * math.pi - dc)


def brute_force(axes, offsets, ok, node, weights, max_step, jump_weight, tips=None, free=None,
                tip_weight=0.0, rotary_weight=0.0):  # fmt: skip
    """Every choice of one admissible candidate per point: (least cost, its choices)."""
    n = len(offsets) - 1
    ranges = [[j for j in range(offsets[i], offsets[i + 1]) if ok[j]] for i in range(n)]
    best, arg = math.inf, []
    for pick in itertools.product(*ranges):
        cost = sum(node[j] for j in pick)
        for i in range(n - 1):
            phi = float(angle(axes[pick[i]], axes[pick[i + 1]]))
            cost += weights[i] * (phi + jump_weight * max(0.0, phi - max_step))
            if tips is not None:
                moved = float(np.linalg.norm(tips[pick[i + 1]] - tips[pick[i]]))
                cost += tip_weight * max(0.0, moved - free[i])
            if rotary_weight:
                cost += weights[i] * rotary_weight * machine_turn(axes[pick[i]], axes[pick[i + 1]])
        if cost < best - 1e-12:
            best, arg = cost, [pick]
        elif abs(cost - best) <= 1e-12:
            arg.append(pick)
    return best, arg


def test_the_programme_finds_the_exhaustive_minimum():
    rng = np.random.default_rng(2201)
    for trial in range(300):
        n = int(rng.integers(1, 6))
        counts = rng.integers(1, 6, size=n)
        offsets = np.concatenate([[0], np.cumsum(counts)])
        M = int(offsets[-1])
        # near one another, like the cells of neighbouring points (and some far)
        base = random_unit(rng, 1)[0] if trial % 6 != 1 else np.array([0.0, 0.0, 1.0])
        axes = unit(base + rng.normal(scale=0.05 if trial % 2 else 0.6, size=(M, 3)))
        ok = rng.random(M) < 0.7
        for i in range(n):  # at least one admissible candidate per point
            ok[offsets[i] + int(rng.integers(counts[i]))] = True
        node = rng.random(M) * 0.05 * (trial % 3 != 0)
        weights = rng.uniform(0.2, 3.0, size=max(n - 1, 0))
        max_step = float(rng.uniform(0.0, 0.2))
        jump = float(rng.choice([0.0, 1.0, 10.0]))
        tip = {}
        if trial % 4:  # tip offsets of about a cutter's radius, and allowances
            tip = {"tips": rng.normal(scale=3.0, size=(M, 3)),
                   "free": rng.uniform(0.0, 4.0, size=max(n - 1, 0)),
                   "tip_weight": float(rng.uniform(0.0, 2.0))}  # fmt: skip
        if trial % 3 == 1:  # the rotary axes' turn, near the pole on some trials
            tip["rotary_weight"] = float(rng.choice([0.5, 1.0, 4.0]))
        choice, cost = smooth.best_postures(
            axes, offsets, ok, node, weights, max_step, jump,
            tip.get("tips"), tip.get("free"), tip.get("tip_weight", smooth.TIP_WEIGHT),
            rotary=smooth.rotary_angles(axes) if "rotary_weight" in tip else None,
            rotary_weight=tip.get("rotary_weight", 0.0),
        )  # fmt: skip
        want, picks = brute_force(axes, offsets, ok, node, weights, max_step, jump, **tip)
        assert cost == pytest.approx(want, rel=1e-9, abs=1e-12)
        got = tuple(int(offsets[i] + choice[i]) for i in range(n))
        assert all(ok[j] for j in got)
        assert all(0 <= choice[i] < counts[i] for i in range(n))
        # the choice returned costs what the programme says: it is one of the minima
        assert got in picks or brute_force(
            axes, offsets, np.isin(np.arange(M), got), node, weights, max_step, jump, **tip
        )[0] == pytest.approx(want, rel=1e-9, abs=1e-12)


def test_duplicate_candidates_go_to_the_lower_index():
    rng = np.random.default_rng(5)
    for _ in range(20):
        # every point offers three axes of its own, each twice: a copy never wins
        own = [random_unit(rng, 3) for _ in range(5)]
        axes = np.concatenate([np.concatenate([a, a]) for a in own])
        choice, _ = smooth.best_postures(axes, np.arange(0, 31, 6))
        assert np.all(choice < 3)


def meridian(lam_deg):
    """Axes tilted λ (deg) from +Z toward +X: all on one great circle."""
    lam = np.radians(np.asarray(lam_deg, dtype=float))
    return np.stack([np.sin(lam), np.zeros_like(lam), np.cos(lam)], axis=-1)


def corridor(lo_deg, width_deg, grid_deg):
    """Candidates on ``grid_deg`` at every point, admissible within [lo, lo + width]."""
    n = len(lo_deg)
    axes = np.concatenate([meridian(grid_deg)] * n)
    lam = np.tile(grid_deg, n)
    lo = np.repeat(lo_deg, len(grid_deg))
    ok = (lam >= lo - 1e-9) & (lam <= lo + width_deg + 1e-9)
    return axes, np.arange(n + 1) * len(grid_deg), ok, lam


def test_a_corridor_that_admits_a_constant_axis_costs_nothing():
    rng = np.random.default_rng(17)
    for _ in range(20):
        n, k = int(rng.integers(2, 12)), int(rng.integers(1, 30))
        common = random_unit(rng, 1)[0]
        axes, offsets, ok = [], [0], []
        for _ in range(n):
            others = random_unit(rng, k)
            at = int(rng.integers(k + 1))
            axes.append(np.insert(others, at, common, axis=0))
            ok.append(np.insert(rng.random(k) < 0.5, at, True))
            offsets.append(offsets[-1] + k + 1)
        axes, ok = np.concatenate(axes), np.concatenate(ok)
        choice, cost = smooth.best_postures(axes, np.array(offsets), ok)
        chosen = axes[np.array(offsets[:-1]) + choice]
        assert cost == 0.0
        assert np.array_equal(chosen, np.tile(common, (n, 1)))


def test_a_rising_lean_corridor_is_followed_smoothly_at_its_closed_form_cost():
    # the lean may lie within 10° above a floor that rises 1° a point from 10° to 40°:
    # any choice turns at least 20° (from ≤ 20° at the first point to ≥ 40° at the
    # last); the least-cost one rises monotonically in steps the corridor sets
    lo = np.linspace(10.0, 40.0, 31)
    grid = np.arange(0.0, 61.0, 1.0)
    axes, offsets, ok, lam = corridor(lo, 10.0, grid)
    choice, cost = smooth.best_postures(axes, offsets, ok)
    picked = offsets[:-1] + choice
    assert cost == pytest.approx(math.radians(20.0), abs=1e-12)
    assert np.all(ok[picked])
    steps = np.diff(lam[picked])
    assert np.all(steps >= 0) and steps.max() <= 1.0 + 1e-9  # smooth: ≤ the floor's rise
    assert lam[picked][0] == 20.0 and lam[picked][-1] == 40.0


def test_a_forced_jump_costs_its_angle_plus_the_penalty():
    # 10–20° for ten points, then 35–45°: a 15° step is unavoidable
    lo = np.array([10.0] * 10 + [35.0] * 10)
    grid = np.arange(0.0, 61.0, 1.0)
    axes, offsets, ok, lam = corridor(lo, 10.0, grid)
    for jump in (0.0, 10.0):
        choice, cost = smooth.best_postures(axes, offsets, ok, jump_weight=jump)
        picked = offsets[:-1] + choice
        step = math.radians(15.0)
        assert cost == pytest.approx(step + jump * (step - smooth.MAX_STEP), abs=1e-12)
        assert np.count_nonzero(np.diff(lam[picked])) == 1
    # one point in between that admits everything: the step splits in two, and the
    # penalty is paid on what exceeds two steps
    lo = np.array([10.0] * 10 + [0.0] + [35.0] * 10)
    axes, offsets, ok, lam = corridor(lo, 10.0, grid)
    ok[offsets[10] : offsets[11]] = True
    choice, cost = smooth.best_postures(axes, offsets, ok)
    want = math.radians(15.0) + smooth.JUMP_WEIGHT * (math.radians(15.0) - 2 * smooth.MAX_STEP)
    assert cost == pytest.approx(want, abs=1e-12)


def test_the_tip_term_keeps_the_lean_on_its_side():
    # a lean of 3° toward +X at both ends; between them a lean of 3° toward −X (6° of
    # axis turn either way, but the tip offset swings by 2R') or one of 20° toward +X
    # (34° of turn in all, the tip barely moves)
    Rp = 5.5
    axes = meridian([3.0, -3.0, 20.0, 3.0])
    tips = np.array([[-Rp, 0, 0], [Rp, 0, 0], [-Rp, 0, 0.2], [-Rp, 0, 0]])
    offsets = np.array([0, 1, 3, 4])
    flip, swing = math.radians(12.0), math.radians(34.0)
    penalty = 2 * smooth.JUMP_WEIGHT * (math.radians(17.0) - smooth.MAX_STEP)
    choice, cost = smooth.best_postures(axes, offsets)
    assert choice[1] == 0 and cost == pytest.approx(flip + 2 * smooth.JUMP_WEIGHT * math.radians(1))
    for free in (0.0, 1.0):
        choice, cost = smooth.best_postures(axes, offsets, tips=tips, tip_free=[free, free])
        assert choice[1] == 1  # the same side, at the cost of the turn
        assert cost == pytest.approx(swing + penalty + 2 * max(0.0, 0.2 - free))
    # a weak tip term leaves the flip the cheaper one
    choice, cost = smooth.best_postures(axes, offsets, tips=tips, tip_weight=0.01)
    assert choice[1] == 0
    assert cost == pytest.approx(flip + 2 * smooth.JUMP_WEIGHT * math.radians(1) + 0.01 * 4 * Rp)


def lean(tilt_deg, azimuth_deg):
    t, a = np.radians(tilt_deg), np.radians(azimuth_deg)
    return np.array([np.sin(t) * np.cos(a), np.sin(t) * np.sin(a), np.cos(t)])


def test_the_rotary_term_keeps_c_still_near_the_pole():
    # a 3 deg lean toward +x; next, the same lean toward -x (6 deg of axis turn, but C
    # turns half a revolution) or a 9.5 deg lean toward +x (6.5 deg, A only)
    axes = np.array([lean(3.0, 0.0), lean(3.0, 180.0), lean(9.5, 0.0)])
    offsets = np.array([0, 1, 3])
    choice, cost = smooth.best_postures(axes, offsets, max_step=1.0, rotary_weight=1.0)
    assert choice.tolist() == [0, 0]  # without the rotary term: the swing, 6 deg
    assert cost == pytest.approx(math.radians(6.0), rel=1e-9)
    rot = smooth.rotary_angles(axes)
    np.testing.assert_allclose(rot[:, 0], np.radians([3.0, 3.0, 9.5]), atol=1e-12)
    choice, cost = smooth.best_postures(axes, offsets, max_step=1.0, rotary=rot, rotary_weight=1.0)
    assert choice.tolist() == [0, 1]  # the lean grows instead: 6.5 deg of turn and of A
    assert cost == pytest.approx(2.0 * math.radians(6.5), rel=1e-9)
    swing = smooth.step_cost(axes[0], axes[1], max_step=1.0, rotary_weight=1.0)
    assert swing == pytest.approx(math.radians(6.0) + math.pi, rel=1e-9)


def test_malformed_inputs_are_refused():
    axes = meridian([0.0, 5.0, 10.0, 15.0])
    with pytest.raises(ArgumentError, match="no admissible"):
        smooth.best_postures(axes, [0, 2, 4], [True, True, False, False])
    with pytest.raises(ArgumentError, match="offsets"):
        smooth.best_postures(axes, [0, 3, 2, 4])
    with pytest.raises(ArgumentError, match="offsets"):
        smooth.best_postures(axes, [0, 2, 3])
    with pytest.raises(ArgumentError, match="weights"):
        smooth.best_postures(axes, [0, 2, 4], weights=[0.0])
    with pytest.raises(ArgumentError, match="no admissible"):
        smooth.best_postures(axes, [0, 0, 4])  # a point without candidates
    with pytest.raises(ArgumentError, match="tip"):
        smooth.best_postures(axes, [0, 2, 4], tips=np.zeros((3, 3)))
    with pytest.raises(ArgumentError, match="tip"):
        smooth.best_postures(axes, [0, 2, 4], tips=np.zeros((4, 3)), tip_free=[-1.0])
    with pytest.raises(ArgumentError, match="rotary"):
        smooth.best_postures(axes, [0, 2, 4], rotary=np.zeros((4, 3)))
    with pytest.raises(ArgumentError, match="rotary"):
        smooth.best_postures(axes, [0, 2, 4], rotary=np.zeros((4, 2)), rotary_weight=-1.0)


def test_step_cost_is_the_angle_plus_the_penalty():
    a, b = meridian([3.0, 11.0])
    phi = math.radians(8.0)
    assert smooth.step_cost(a, b) == pytest.approx(phi + 10.0 * (phi - math.radians(5.0)))
    assert smooth.step_cost(a, b, 2.0, max_step=1.0) == pytest.approx(2.0 * phi)
    tip = smooth.step_cost(a, b, 1.0, 1.0, 10.0, np.zeros(3), np.array([0.0, 3.0, 4.0]), 2.0)
    assert tip == pytest.approx(phi + smooth.TIP_WEIGHT * 3.0)


# ---------------------------------------------------------------------------
# the second-order strip


def test_strip_proxy_closed_forms():
    h = 0.05
    lam = np.radians(np.arange(1.0, 80.0, 3.0))
    n = np.tile([0.0, 0.0, 1.0], (len(lam), 1))
    f = np.tile([1.0, 0.0, 0.0], (len(lam), 1))
    V = np.stack([np.sin(lam), np.zeros_like(lam), np.cos(lam)], axis=-1)  # lead, no side tilt
    fillet = Cutter(6.0, 0.5, 35.0)
    got = smooth.strip_proxy(fillet, n, f, V, np.zeros(len(lam)), h)
    assert np.allclose(got, np.sqrt(2 * h * (5.5 / np.sin(lam) + 0.5)), rtol=1e-12)
    # across a concave section of curvature κ_b: √(2h / (1/R_eff − κ_b))
    kb = 0.01
    got = smooth.strip_proxy(fillet, n, f, V, np.full(len(lam), kb), h)
    fits = 1 / (5.5 / np.sin(lam) + 0.5) <= kb  # at 1°: the section is flatter than the tool
    assert np.array_equal(fits, lam < math.radians(2.0))
    assert np.allclose(got[fits], math.sqrt(2 * h / 1e-9))
    want = np.sqrt(2 * h / (1 / (5.5 / np.sin(lam[~fits]) + 0.5) - kb))
    assert np.allclose(got[~fits], want, rtol=1e-12)
    ball = Cutter(4.0, 4.0, 30.0)  # any posture: R_eff = R
    rng = np.random.default_rng(3)
    Vr = unit(random_unit(rng, 50) * [1, 1, 0.2] + [0, 0, 1.0])
    got = smooth.strip_proxy(ball, np.tile(n[0], (50, 1)), np.tile(f[0], (50, 1)), Vr,
                             np.zeros(50), h)  # fmt: skip
    assert np.allclose(got, math.sqrt(2 * h * 4.0), rtol=1e-9)


def test_strip_proxy_ranks_postures_like_the_exact_strip():
    # on a plane, tilts 5…60°, side angles within ±30°: the second-order strip is within
    # a few per cent of the exact half-widths' mean
    rng = np.random.default_rng(9)
    cutter = Cutter(6.0, 0.5, 35.0)
    m = 400
    lam = np.radians(rng.uniform(5.0, 60.0, m))
    side = np.radians(rng.uniform(-30.0, 30.0, m))
    V = np.stack([np.sin(lam) * np.cos(side), np.sin(lam) * np.sin(side), np.cos(lam)], -1)
    n = np.tile([0.0, 0.0, 1.0], (m, 1))
    f = np.tile([1.0, 0.0, 0.0], (m, 1))
    left, right = widths(cutter, n, f, V, np.zeros(m), 0.01)
    proxy = smooth.strip_proxy(cutter, n, f, V, np.zeros(m), 0.01)
    assert np.allclose(proxy, 0.5 * (left + right), rtol=0.03)


# ---------------------------------------------------------------------------
# the free cells


def test_free_cells_are_the_cells_every_sample_around_accepts():
    rng = np.random.default_rng(31)
    surf = analytic.plane(20.0, 10.0)
    smp = sample_surface(surf, ((0, 1), (0, 1)), 11, 6)
    lm = rng.uniform(1.0, 40.0, size=(smp.m, 72))
    lm[rng.random(lm.shape) < 0.2] = np.nan  # empty bins
    amap = synthetic_amap(lm)
    amap.feasible[rng.random(amap.feasible.shape) < 0.1] = False  # holes
    field = posture_field(smp, amap)
    pts = np.column_stack([rng.uniform(-9, 9, 40), rng.uniform(-4, 4, 40), np.zeros(40)])
    _, near = field.tree.query(pts, k=AROUND)
    frames = carried_frames(field, near[:, 0], np.tile([0.0, 0.0, 1.0], (40, 1)))
    cells, point = smooth.free_cells(field, near, frames)
    assert np.all(np.diff(point) >= 0)
    assert np.all(_feasible_at(field, near[point], cells, frames[point]))
    for i in range(40):
        want = feasible_cell_axes(field, int(near[i, 0]), frames[i], also=near[i, 1:])
        both = field.usable[near[i, 0]] & np.all(field.usable[near[i, 1:]], axis=0)
        mine = cells[point == i]
        if both.any():
            assert np.allclose(mine, want, atol=1e-15, rtol=0)
        else:
            assert len(mine) == 0


# ---------------------------------------------------------------------------
# the written pass


def saw_context():
    """A plane whose A-maps allow λ ≥ 8° in the even θ bins and λ ≥ 14° in the odd
    ones: a pass whose direction turns reads alternate bins, and the rule's lean saws."""
    surf = analytic.plane(40.0, 40.0)
    smp = sample_surface(surf, ((0, 1), (0, 1)), 41, 41)
    lm = np.where(np.arange(72) % 2 == 0, 8.0, 14.0)
    amap = synthetic_amap(np.tile(lm, (smp.m, 1)))
    return make_context(surf, smp, amap, Cutter(3.0, 1.0, 30.0), Tolerances(0.01, 0.05))


def arc_uv(n=25, radius=14.0, sweep=math.pi / 2):
    """A quarter circle about the plane's centre, in uv."""
    t = np.linspace(0.0, sweep, n)
    x, y = radius * np.cos(t), radius * np.sin(t)
    return np.column_stack([(x + 20.0) / 40.0, (y + 20.0) / 40.0])


def turn(axes):
    return float(angle(axes[1:], axes[:-1]).sum())


def test_smoothed_station_axes_turn_less_and_keep_every_constraint():
    ctx = dataclasses.replace(saw_context(), postures="smooth")
    geo, _ = P.station_geometry(ctx, arc_uv())
    rule = geo["axis"]
    axes, planned = P.smooth_station_axes(ctx, geo)
    nrm, feeds = geo["normal"], geo["feed"]
    # the rule saws between 8° and 14° as the feed crosses the bins
    lean = np.degrees(angle(rule, nrm))
    assert lean.max() - lean.min() > 4.0
    assert turn(axes) < 0.5 * turn(rule)
    # every posture is a cell the four samples around accept, in the station's frame
    _, near = ctx.field.tree.query(geo["cc"], k=AROUND)
    frames = carried_frames(ctx.field, near[:, 0], nrm)
    assert np.all(_feasible_at(ctx.field, near, axes, frames))
    # with the lean margin where the A-maps' lower bound is near (`plan.lean_off_bound`)
    assert np.allclose(P.lean_off_bound(ctx, near, axes, nrm), axes, atol=1e-15, rtol=0)
    # and keeps both strips the next passes were planned with
    kb = ctx.patch.normal_curvature(geo["uv"], unit(cross(nrm, feeds)))
    left, right = widths(ctx.cutter, nrm, feeds, axes, kb, ctx.strip_scallop)
    want = np.array(widths(ctx.cutter, nrm, feeds, rule, kb, ctx.strip_scallop))
    assert np.allclose(planned, want)
    assert np.all(left >= (1 - P.STRIP_SHRINK) * planned[0])
    assert np.all(right >= (1 - P.STRIP_SHRINK) * planned[1])
    # the tip's offset from the contact changes no faster than the allowance (the CC
    # step, or the planned postures' own change)
    tip = [cl_point(ctx.cutter, geo["cc"], nrm, a, lean=feeds) - geo["cc"] for a in (rule, axes)]
    moved = [np.linalg.norm(np.diff(t, axis=0), axis=1) for t in tip]
    step = np.linalg.norm(np.diff(geo["cc"], axis=0), axis=1)
    assert np.all(moved[1] <= np.maximum(step, moved[0]) + 1e-9)
    # the pass's ends reach as far along the feed as planned (the edge passes' measure)
    for end in (0, len(axes) - 1):
        reach = P._end_reach(ctx, geo, end, np.vstack([rule[end], axes[end]]))
        assert reach[1] >= (1 - P.STRIP_SHRINK) * reach[0]


def test_the_planned_postures_are_kept_where_nothing_else_keeps_the_strip():
    # λ ≥ 8° at every θ: the rule's posture (least λ toward the feed) has the widest
    # strip, and no other cell keeps it within 1 %: nothing changes
    surf = analytic.plane(40.0, 40.0)
    smp = sample_surface(surf, ((0, 1), (0, 1)), 21, 21)
    amap = synthetic_amap(np.full((smp.m, 72), 8.0))
    ctx = make_context(surf, smp, amap, Cutter(3.0, 1.0, 30.0), Tolerances(0.01, 0.05),
                       postures="smooth")  # fmt: skip
    uv = np.column_stack([np.linspace(0.1, 0.9, 9), np.full(9, 0.43)])
    geo, _ = P.station_geometry(ctx, uv)
    axes, _ = P.smooth_station_axes(ctx, geo)
    assert np.allclose(axes, geo["axis"], atol=1e-12, rtol=0)


def test_the_written_pass_with_smooth_postures():
    rule_ctx = saw_context()
    ctx = dataclasses.replace(rule_ctx, postures="smooth")
    uv = arc_uv()
    rule, smoothed = P.finish_pass(rule_ctx, uv), P.finish_pass(ctx, uv)
    assert turn(smoothed["axis"]) < 0.5 * turn(rule["axis"])
    # the written postures pass the written pass's own cell test
    _, near = ctx.field.tree.query(smoothed["cc"], k=AROUND)
    frames = carried_frames(ctx.field, near[:, 0], smoothed["normal"])
    assert np.all(_feasible_at(ctx.field, near, smoothed["axis"], frames))
    assert not smoothed["break"].any()
    # the first and last CC points are the pass's own
    assert np.allclose(smoothed["uv"][[0, -1]], uv[[0, -1]])


def test_postures_default_to_the_rule_and_are_checked():
    ctx = saw_context()
    assert ctx.postures == "rule"
    with pytest.raises(ArgumentError, match="postures"):
        dataclasses.replace(ctx, postures="smoothest")


# ---------------------------------------------------------------------------
# the job's option


def tiny_job(tmp_path, extra=""):
    from helpers import write_tiny_job

    from sculptcam.job import load_job

    path = write_tiny_job(tmp_path)
    if extra:
        path.write_text(path.read_text() + extra)
    return load_job(path)


def test_the_job_option_and_the_stage_keys(tmp_path):
    from sculptcam.errors import InputError
    from sculptcam.job import digest
    from sculptcam.pipeline.artifacts import stage_keys

    plain = tiny_job(tmp_path)
    rule = tiny_job(tmp_path, "paths: {postures: rule}\n")
    smoothed = tiny_job(tmp_path, "paths: {postures: smooth}\n")
    assert plain.paths.postures == rule.paths.postures == "rule"
    assert smoothed.paths.postures == "smooth"
    keys = stage_keys(plain)
    # a job that does not ask for smooth postures keeps its keys, to the formula
    assert stage_keys(rule) == keys
    assert keys["paths"] == digest(
        "paths/6", keys["amap"], dataclasses.asdict(plain.tolerances), plain.strategy
    )
    other = stage_keys(smoothed)
    assert {k for k in keys if keys[k] != other[k]} == {"paths", "post"}
    for bad, field in (("{postures: smoothest}", "paths.postures"), ("{posture: rule}", "paths")):
        with pytest.raises(InputError) as err:
            tiny_job(tmp_path, f"paths: {bad}\n")
        assert field in str(err.value)
