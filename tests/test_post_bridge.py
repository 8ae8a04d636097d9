"""Branch reach, branch bridging and the low link's lifts, against brute-force twins.

Machine: the real LinuxCNC sample configs/machines/xyzac-trt.yaml (A −100…50°, so
tilts above 50° are on branch N only; the table moves the part, so a point far
from the C axis lands at different X/Y on the two branches).
"""

import math
from pathlib import Path

import numpy as np
import pytest

from sculptcam.errors import UnsafeError
from sculptcam.machine.kinematics import (
    branch_reach,
    bridge_branches,
    forward,
    inverse,
    plan_pass,
)
from sculptcam.machine.setup import ClearancePoints
from sculptcam.machine.spec import load_machine
from sculptcam.postproc import links
from sculptcam.postproc.links import LinkSetup

ROOT = Path(__file__).resolve().parents[1]
# limits for the tip of the 65 mm tool the shipped Z travel is made for (-120…120)
M = load_machine(ROOT / "configs" / "machines" / "xyzac-trt.yaml").for_tool(65.0)
ORIGIN = np.array([5.0, -10.0, 20.0])
DEPTH = 12


def _axes(tilt_deg, azim_deg):
    t, p = np.radians(tilt_deg), np.radians(azim_deg)
    return np.stack([np.sin(t) * np.cos(p), np.sin(t) * np.sin(p), np.cos(t)], -1)


def _cloud(seed, n=4000):
    """Seeded CL points: tips spread beyond the X/Y travel, tilts 0.01…110°.

    Tilts stay outside the 0.005° singularity cone (where C is held, not the
    formula's): the twin below is the plain two-branch inverse.
    """
    rng = np.random.default_rng(seed)
    tips = rng.uniform([-190.0, -190.0, -70.0], [190.0, 190.0, 70.0], (n, 3))
    axes = _axes(rng.uniform(0.01, 110.0, n), rng.uniform(0.0, 360.0, n))
    return tips, axes


def _twin_reach(tips, axes, origin=ORIGIN):
    """Brute force: both inverse solutions, each checked against the limits by hand."""
    jn, jp = inverse(M, tips, axes, origin)
    lo, hi = M.lower - 1e-9, M.upper + 1e-9
    for j in (jn, jp):  # the oracle itself: each solution reproduces the CL point
        tip, axis = forward(M, j, origin)
        assert np.allclose(tip, tips, atol=1e-9) and np.allclose(axis, axes, atol=1e-12)
    return np.all((jn >= lo) & (jn <= hi), -1), np.all((jp >= lo) & (jp <= hi), -1)


def _slerp(a, b, t):
    """Axis slerp as a rotation of ``a`` about a × b by t times the angle (Rodrigues)."""
    n = np.cross(a, b)
    omega = math.atan2(np.linalg.norm(n), float(a @ b))
    n = n / np.linalg.norm(n)
    w = t * omega
    return a * math.cos(w) + np.cross(n, a) * math.sin(w) + n * (n @ a) * (1 - math.cos(w))


def _points_on(t0, t1, a0, a1, ts):
    tips = t0[None] * (1 - ts[:, None]) + t1[None] * ts[:, None]
    axes = np.array([_slerp(a0, a1, t) for t in ts])
    return tips, axes


@pytest.mark.parametrize("seed", [11, 12])
def test_branch_reach_matches_the_two_inverse_solutions(seed):
    tips, axes = _cloud(seed)
    ok_n, ok_p = branch_reach(M, tips, axes, ORIGIN)
    tw_n, tw_p = _twin_reach(tips, axes)
    np.testing.assert_array_equal(ok_n, tw_n)
    np.testing.assert_array_equal(ok_p, tw_p)
    # the cloud exercises every case: N only, P only, both, neither
    assert (ok_n & ~ok_p).sum() > 50 and (ok_p & ~ok_n).sum() > 20
    assert (ok_n & ok_p).sum() > 50 and (~ok_n & ~ok_p).sum() > 50
    # P only at tilts the P branch can reach (A ≤ 50°), by X/Y/Z travel on N
    tilt = np.degrees(np.arccos(axes[:, 2]))
    assert tilt[ok_p & ~ok_n].max() <= 50.0 + 1e-9


def _disjoint_pairs(seed, count):
    """Seeded pairs (N only, P only), in both orders: neighbours sharing no branch."""
    tips, axes = _cloud(seed)
    ok_n, ok_p = branch_reach(M, tips, axes, ORIGIN)
    n_only, p_only = np.flatnonzero(ok_n & ~ok_p), np.flatnonzero(ok_p & ~ok_n)
    rng = np.random.default_rng(seed + 100)
    pairs = []
    for k in range(count):
        i, j = int(rng.choice(n_only)), int(rng.choice(p_only))
        if k % 2:
            i, j = j, i
        pairs.append((tips[[i, j]], axes[[i, j]]))
    return pairs


PAIRS = _disjoint_pairs(21, 40)


@pytest.mark.slow
def test_bridge_inserts_points_on_the_segment_reachable_on_both_branches():
    bridged = covered = 0
    for tips, axes in PAIRS:
        bt, ba, bs = bridge_branches(M, tips, axes, ORIGIN, DEPTH)
        # the input's rows are kept, at integer sources, first and last
        assert bs[0] == 0.0 and bs[-1] == 1.0
        np.testing.assert_array_equal(bt[[0, -1]], tips)
        np.testing.assert_array_equal(ba[[0, -1]], axes)
        assert np.all(np.diff(bs) > 0)
        inner = bs[1:-1]
        assert len(inner) <= 1  # one disjoint segment: one bridge point at most
        ts = np.linspace(0.0, 1.0, 2001)
        st, sa = _points_on(tips[0], tips[1], axes[0], axes[1], ts)
        sn, sp = _twin_reach(st, sa)
        both, neither = sn & sp, ~sn & ~sp
        # Brute force: a segment reachable all along on some branch goes from N only
        # to P only through points reachable on both (both reach sets are closed);
        # where they span more than the bisection's resolution 2^-depth (+ the scan's
        # step) a bridge point must be found. Narrower runs it may honestly step over;
        # a segment that leaves the limits on both branches somewhere cannot be cut
        # whatever is inserted (bisection may stop at such a midpoint).
        width = both.sum() / (len(ts) - 1)
        if not neither.any() and width > 2.0**-DEPTH + 1.0 / (len(ts) - 1):
            covered += 1
            assert len(inner) == 1, (tips, axes, width)
        if len(inner):
            bridged += 1
            t = float(inner[0])
            assert 0.0 < t < 1.0 and t * 2**DEPTH == pytest.approx(round(t * 2**DEPTH))
            et, ea = _points_on(tips[0], tips[1], axes[0], axes[1], np.array([t]))
            np.testing.assert_allclose(bt[1], et[0], atol=1e-9)
            np.testing.assert_allclose(ba[1], ea[0], atol=1e-12)
            tn, tp = _twin_reach(bt[1:2], ba[1:2])
            assert tn[0] and tp[0]
        else:
            assert neither.any() or width <= 2.0**-DEPTH + 1.0 / (len(ts) - 1)
            # not bridged: `plan_pass` names the segment
            with pytest.raises(UnsafeError, match="cannot stay on one A branch"):
                plan_pass(M, bt, ba, ORIGIN)
    assert covered >= 20 and bridged >= covered


def test_plan_pass_succeeds_after_bridging_where_it_could_not_stay_on_one_branch():
    cases = 0
    for tips, axes in PAIRS:
        bt, ba, _ = bridge_branches(M, tips, axes, ORIGIN, DEPTH)
        if len(bt) == 2:
            continue
        with pytest.raises(UnsafeError, match="cannot stay on one A branch"):
            plan_pass(M, tips, axes, ORIGIN)
        segs = plan_pass(M, bt, ba, ORIGIN)
        assert [(s.start, s.stop) for s in segs] == [(0, 1), (1, 2)]
        for s in segs:
            q = s.joints
            assert np.all((q >= M.lower - 1e-9) & (q <= M.upper + 1e-9))
            tip, axis = forward(M, q, ORIGIN)
            np.testing.assert_allclose(tip, bt[s.start : s.stop + 1], atol=1e-8)
            np.testing.assert_allclose(axis, ba[s.start : s.stop + 1], atol=1e-9)
            # one branch per segment: A keeps its sign
            assert np.all(q[:, 3] <= 0) or np.all(q[:, 3] >= 0)
        cases += 1
    assert cases >= 20


# ---------------------------------------------------------------------------
# the low link's lifts


def _far_scene():
    """A few scene points far from any tool posture used below: the high routes'
    sweep is then the link ends' own Z."""
    pts = np.array([[0.0, 0.0, -300.0], [10.0, 0.0, -300.0]])
    return ClearancePoints(pts, 5.0, 1.0)


@pytest.mark.parametrize(
    "z_from, clearance, below",
    [
        (110.0, 20.0, 6.0),  # lift 10: asks 10, 5 → 5
        (110.0, 20.0, 2.2),  # lift 10: asks 10, 5, 2.5, 2 → 2
        (110.0, 20.0, 1.0),  # lift 10: nothing clears → the high route at the Z top
        (117.5, 4.0, 2.2),  # lift 2.5 (least 2): asks 2.5, then not 1.25, 2 → 2
        (116.0, 6.0, 2.5),  # lift 4 (least 2): asks 4, 2, then not 1 → 2
        (119.0, 8.0, 10.0),  # lift 1 < least 2: no low link asked at all
    ],
)
def test_low_link_tries_lower_lifts_down_to_the_least(monkeypatch, z_from, clearance, below):
    asked = []

    def clear(machine, scene, origin, q_from, q_to, h, air=0.0):
        asked.append((h, air, h < below))
        return h < below

    monkeypatch.setattr(links, "low_link_clear", clear)
    q_from = np.array([10.0, 5.0, z_from, math.radians(-30.0), 0.3])
    q_to = np.array([12.0, 4.0, z_from - 1.0, math.radians(-32.0), 0.35])
    top = links._top(M)
    lift = min(clearance, top - z_from, top - (z_from - 1.0))
    least = min(links.MIN_CLEARANCE * clearance, links.SHORT_LIFT)
    try:
        setup = LinkSetup(M, ORIGIN, None, clearance, _far_scene())
        zl, way = links.plan_link(setup, q_from, q_to, "test")
    except UnsafeError:
        zl, way = None, None
    # only lifts from the least up to the full one
    hs = [h for h, _, _ in asked]
    assert all(least - 1e-12 <= h <= lift + 1e-12 for h in hs), (hs, least, lift)
    assert set(hs) <= {lift, 0.5 * lift, 0.25 * lift, links.SHORT_LIFT}
    cands = sorted(
        {h for h in (lift, 0.5 * lift, 0.25 * lift, links.SHORT_LIFT) if least <= h <= lift}
    )
    with_air = [h for h, air, _ in asked if air == links.LOW_AIR]
    if any(h < below for h in cands):
        # the air gap asked first, least lift first, until one clears: that one
        first = min(h for h in cands if h < below)
        assert with_air == [h for h in cands if h <= first] and hs == with_air
        assert math.isnan(zl) and len(way) == 2
        up = np.array([0.0, 0.0, first, 0.0, 0.0])
        np.testing.assert_allclose(way[0], q_from + up, atol=1e-12)
        np.testing.assert_allclose(way[1], q_to + up, atol=1e-12)
    else:
        # every lift with the air gap (ascending), then without it (descending)
        without = [h for h, air, _ in asked if air == 0.0]
        assert with_air == cands and without == cands[::-1]
        assert zl is None or (math.isfinite(zl) and zl <= top)  # a high route, or UnsafeError
