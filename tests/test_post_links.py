"""Footprint-aware link heights: only scene points under the tool during a link count."""

import math
import shutil
import sys
from pathlib import Path

import numpy as np
import pytest

from sculptcam.errors import UnsafeError
from sculptcam.machine.kinematics import forward, joints_from_angles
from sculptcam.machine.setup import ClearancePoints
from sculptcam.postproc import links, plan
from sculptcam.postproc.cldata import ClPath
from sculptcam.postproc.lowlink import low_link_clear
from sculptcam.postproc.motion import Cut, Move
from sculptcam.postproc.options import PostOptions
from sculptcam.postproc.process import post_process
from sculptcam.postproc.sweeps import formula_z, rotation_sweep, traverse_sweep
from sculptcam.verify.reader import parse_rs274, read_program, run_rs274

sys.path.insert(0, str(Path(__file__).parent))
from rs274.helpers import INFO, INI, check_program, commanded_axes, machine, tilted  # noqa: E402

M = machine()
RHO = 10.0
OPT = PostOptions(profile_tol=0.1, linearize_tol=0.01)


def _case():
    """Two passes on a small plate; the link turns the axis from azimuth 0° to 90°."""
    x = np.linspace(-15.0, 15.0, 7)
    p0 = np.c_[x, np.full(7, -5.0), np.full(7, 5.0)]
    p1 = np.c_[x[::-1], np.full(7, 5.0), np.full(7, 5.0)]
    cl = ClPath.from_passes(
        [(p0, tilted(np.full(7, 30.0), 0.0)), (p1, tilted(np.full(7, 30.0), 90.0))]
    )
    g = np.linspace(-20.0, 20.0, 21)
    gx, gy = np.meshgrid(g, g)
    plate = np.c_[gx.ravel(), gy.ravel(), np.full(gx.size, 5.0)]
    box = np.array([[-20.0, -20.0, 0.0], [20.0, 20.0, 5.0]])
    return cl, plate, box


def _wall():
    """A wide wall far from the plate (y 70…80, up to z 60), all along X."""
    x, y, z = np.meshgrid(
        np.arange(-150.0, 150.1, 5.0), np.arange(70.0, 80.1, 2.5), np.arange(0.0, 60.1, 2.5)
    )
    return np.c_[x.ravel(), y.ravel(), z.ravel()]


def _scene(points):
    return ClearancePoints(np.asarray(points, dtype=float), RHO, 1.0)


def _air_pairs(joints, kind):
    """Consecutive rapids at one Z with known XY: the link's reorientation and traverse."""
    for i in range(1, len(joints)):
        a, b = joints[i - 1], joints[i]
        if kind[i] == 0 and np.all(np.isfinite(a)) and np.all(np.isfinite(b)) and a[2] == b[2]:
            yield a, b


def _brute_force_clear(joints, kind, points, origin, rho=RHO, step_deg=0.1):
    """Every rapid at the link height: joint-linear, checked every ≤ 0.1° and ≤ 0.2 mm."""
    checked = 0
    for a, b in _air_pairs(joints, kind):
        span = max(abs(b[3] - a[3]), abs(b[4] - a[4]))
        n = max(
            2, math.ceil(math.degrees(span) / step_deg), math.ceil(np.hypot(*(b[:2] - a[:2])) / 0.2)
        )
        for chunk in np.array_split(np.linspace(0.0, 1.0, n + 1), max(1, n // 50)):
            q = a + chunk[:, None] * (b - a)
            j = joints_from_angles(M, points[None], q[:, 3:4], q[:, 4:5], origin)
            under = np.hypot(j[..., 0] - q[:, :1], j[..., 1] - q[:, 1:2]) < rho
            z_tip = q[:, 2:3] * M.directions[2]
            over = (j[..., 2] * M.directions[2] >= z_tip) & under
            assert not over.any(), (a, b, np.argwhere(over)[:3])
        checked += 1
    return checked


def _post(cl, box, scene=None, bbox=None, tmp=None):
    """The program and its blocks' joints (NaN where not commanded yet) and kinds."""
    res = post_process(M, cl, OPT, box, INFO, clearance_bbox=bbox, clearance_points=scene)
    own = read_program(res.program, M)
    moves = own
    if tmp is not None and shutil.which("rs274"):
        path = tmp / "prog.ngc"
        path.write_text(res.program)
        check_program(path, res.program, M, cl, OPT.linearize_tol, False)
        moves = parse_rs274(run_rs274(path, M, INI), M, own.part_origin)
    joints = np.where(commanded_axes(res.program), moves.joints, np.nan)
    return res, joints, moves.kind, own.part_origin


@pytest.fixture
def high_links(monkeypatch):
    """Low links refused: the links between passes take the high routes."""
    monkeypatch.setattr(links, "low_link_clear", lambda *args, **kwargs: False)


def _link_z(joints, kind):
    """Formula Z of the rapids between the two passes (the second air run)."""
    return [a[2] * M.directions[2] for a, _ in _air_pairs(joints, kind)]


@pytest.mark.slow
def test_a_wide_obstacle_far_from_the_footprint_no_longer_raises_the_link(tmp_path, high_links):
    cl, plate, box = _case()
    wall = _wall()
    bbox = np.stack([np.minimum(box[0], wall.min(0)), np.maximum(box[1], wall.max(0))])
    # the box rule: the wall's corners swept through the tilt ask for more than Z allows
    with pytest.raises(UnsafeError, match="reorienting needs the tip"):
        post_process(M, cl, OPT, box, INFO, clearance_bbox=bbox)
    scene = _scene(np.r_[plate, wall])
    res, joints, kind, origin = _post(cl, box, scene, bbox, tmp_path)
    plain, pj, pk, _ = _post(cl, box, _scene(plate))
    # the link between the passes (and the end) are as low as without the wall
    zs, zp = _link_z(joints, kind), _link_z(pj, pk)
    # the last three: retract → reorient → traverse between the passes, then home
    assert len(zs) >= 4 and len(zp) >= 4
    assert zs[-3:] == pytest.approx(zp[-3:])
    top = float((joints_from_angles(M, wall, 0.0, 0.0, origin)[:, 2] * M.directions[2]).max())
    assert max(zs[-3:]) < top  # below the wall's top: the wall only counts where it is
    assert _brute_force_clear(joints, kind, np.r_[plate, wall], origin) >= 3


def test_an_obstacle_under_the_footprint_during_the_reorientation_still_raises_it(
    tmp_path, high_links
):
    cl, plate, box = _case()
    _, joints, kind, origin = _post(cl, box, _scene(plate))
    pairs = list(_air_pairs(joints, kind))
    # the reorientation between the passes: same XY, A and C turning
    a, b = next(
        (p, q) for p, q in pairs[1:] if np.allclose(p[:2], q[:2]) and abs(q[4] - p[4]) > 0.5
    )
    z0 = a[2] * M.directions[2]
    # a pillar right under the tool half way through the turn, 15 mm above the old link
    mid = 0.5 * (a + b)
    mid[2] = (z0 + 15.0) * M.directions[2]
    tip, _ = forward(M, mid, origin)
    ring = (
        tip
        + np.c_[
            np.cos(np.linspace(0, 2 * np.pi, 9)), np.sin(np.linspace(0, 2 * np.pi, 9)), np.zeros(9)
        ]
    )
    pillar = np.r_[tip[None], ring, tip[None] - [0.0, 0.0, 10.0]]
    # at both ends of the turn the pillar is far from the tool: only the sweep finds it
    for q in (a, b):
        j = joints_from_angles(M, tip, q[3], q[4], origin)
        assert np.hypot(j[0] - q[0], j[1] - q[1]) > 2 * RHO
    pts = np.r_[plate, pillar]
    with pytest.raises(AssertionError):
        _brute_force_clear(joints, kind, pts, origin)  # the old link would hit it
    _, j2, k2, o2 = _post(cl, box, _scene(pts), tmp=tmp_path)
    assert _link_z(j2, k2)[-3] > z0 + 15.0 + OPT.clearance
    assert _brute_force_clear(j2, k2, pts, o2) >= 3


def test_footprint_sweep_bounds_a_point_between_rotation_samples():
    """A point passing under the tool between two 0.5° samples is still counted."""
    origin = np.zeros(3)
    q0 = np.array([0.0, 0.0, 0.0, 0.0, 0.0])
    q1 = np.array([0.0, 0.0, 0.0, 0.0, math.radians(90.0)])
    # a far point whose path crosses the tool's column between samples: (R, 0) turning
    # through 90° about the C axis; the tool sits on its path at 0.25° + k·0.5°
    r = 150.0
    ang = math.radians(0.25 + 40 * 0.5) * M.directions[4]
    tool = joints_from_angles(M, np.array([r, 0.0, 30.0]), 0.0, ang, origin)
    q0[:2] = q1[:2] = tool[:2]
    scene = ClearancePoints(np.array([[r, 0.0, 30.0]]), 0.05, 0.0)
    z = rotation_sweep(M, scene, origin, q0[:2], q0, q1)
    assert z >= tool[2] * M.directions[2]
    # and a point that never comes near is not counted
    scene = ClearancePoints(np.array([[0.0, 0.0, 30.0]]), 1.0, 0.0)
    assert rotation_sweep(M, scene, origin, q0[:2], q0, q1) == -np.inf


def _pillar(tip, height):
    """A thin pillar (points) of radius 1 around a part-frame point, down ``height`` from it."""
    ring = np.c_[np.cos(np.linspace(0, 2 * np.pi, 9)), np.sin(np.linspace(0, 2 * np.pi, 9))]
    zs = tip[2] - np.linspace(0.0, height, 11)
    return np.array([[tip[0] + dx, tip[1] + dy, z] for z in zs for dx, dy in [(0, 0), *ring]])


def test_a_turn_blocked_over_both_passes_happens_away_from_them(tmp_path, high_links):
    """Pillars that sweep under the tool mid-turn over the end and over the start."""
    cl, plate, box = _case()
    res, _, _, origin = _post(cl, box, _scene(plate))
    # the end of the first pass, the same place at the second's angles, the second's start
    cuts = [step for step in res.motion.steps if isinstance(step, Cut)]
    a, start = cuts[0].joints[-1], cuts[1].joints[0]
    b = np.r_[a[:3], start[3:]]
    top = M.axis("Z").max
    pillars = []
    for xy in (a[:2], start[:2]):
        # the table point under the tool half way through the turn, near the Z limit
        mid = np.r_[xy, top - 5.0, 0.5 * (a[3:] + b[3:])]
        tip, _ = forward(M, mid, origin)
        pillars.append(_pillar(tip, 30.0))
    pts = np.r_[plate, *pillars]
    # turning over either pass would need the tip above the Z limit
    here = links._routes(M, a, b, True)[0]  # turn over the end, then go over the start
    sweep = max(a[2], b[2], links._route_sweep(M, _scene(pts), origin, a, here))
    assert links._fit_height(M, sweep, OPT.clearance) is None
    res, j2, k2, o2 = _post(cl, box, _scene(pts), tmp=tmp_path)
    assert "reorient clear of the scene" in res.program
    assert _brute_force_clear(j2, k2, pts, o2) >= 4
    # the turns between the passes happen at an X or Y travel limit or to and from the
    # level table (A = 0), on whichever of the routes that clear is the quickest
    steps = res.motion.steps
    cuts = [i for i, step in enumerate(steps) if isinstance(step, Cut)]
    moves = [step.joints for step in steps[cuts[0] + 1 : cuts[1]] if isinstance(step, Move)]
    pairs = zip(moves[:-1], moves[1:], strict=True)
    turns = [(p, q) for p, q in pairs if not np.allclose(p[3:], q[3:])]
    lo, hi = M.lower, M.upper
    assert turns and all(
        np.isclose(p[0], lo[0])
        or np.isclose(p[0], hi[0])
        or np.isclose(p[1], lo[1])
        or np.isclose(p[1], hi[1])
        or p[3] == 0.0
        or q[3] == 0.0
        for p, q in turns
    )
    _quickest_of_all_routes(_scene(pts), o2, a, b)


def _quickest_of_all_routes(scene, origin, a, b):
    """`links.plan_link`'s high route against every route swept and timed."""
    q_from = np.r_[a[:2], a[2] - 30.0 * M.directions[2], a[3:]]
    q_to = np.r_[b[:2], q_from[2], b[3:]]
    setup = links.LinkSetup(M, origin, None, OPT.clearance, scene)
    zl, route = links.plan_link(setup, q_from, q_to, "test", low=False)
    ends = max(formula_z(M, q_from), formula_z(M, q_to))
    top = links._top(M)
    timed = []
    for r in links._routes(M, q_from, q_to, True):
        sweep = max(ends, links._route_sweep(M, scene, origin, q_from, r))
        if sweep + OPT.clearance <= top:
            z = sweep + OPT.clearance
            timed.append((links._route_seconds(M, q_from, q_to, r, z, OPT.clearance), z))
    assert timed
    got = links._route_seconds(M, q_from, q_to, [(q[:2], q[3:]) for q in route], zl, OPT.clearance)
    assert got == pytest.approx(min(t for t, _ in timed))


def _brute_low_clear(machine, points, origin, qa, qb, profile, step=0.02):
    """Dense joint-linear poses (≤ 0.02 mm of point motion apart), the exact profile."""
    sign = np.asarray(machine.directions, dtype=float)
    span = np.linalg.norm(qb[:3] - qa[:3]) + (abs(qb[3] - qa[3]) + abs(qb[4] - qa[4])) * 300.0
    n = max(2, int(math.ceil(span / step)))
    tops = [z for z, _ in profile[1:]] + [math.inf]
    for s in np.linspace(0.0, 1.0, n + 1):
        q = qa + s * (qb - qa)
        j = joints_from_angles(machine, points, q[3], q[4], origin) * sign
        d = np.hypot(j[:, 0] - q[0] * sign[0], j[:, 1] - q[1] * sign[1])
        dz = j[:, 2] - formula_z(machine, q)
        for (z0, r), z1 in zip(profile, tops, strict=True):
            if np.any((dz >= z0) & (dz < z1) & (d < r)):
                return False
    return True


@pytest.mark.slow
def test_low_link_check_is_never_optimistic_against_a_dense_brute_force():
    rng = np.random.default_rng(21)
    profile = ((0.0, 3.0), (20.0, 6.0), (35.0, 8.0))
    origin = np.zeros(3)
    agree = clear = 0
    for _ in range(40):
        tip = np.r_[rng.uniform(-20, 20, 2), 0.0]
        qa = np.r_[tip, math.radians(rng.uniform(-2, 0)), math.radians(rng.uniform(-60, 60))]
        qb = qa + np.r_[rng.uniform(-3, 3, 3), np.radians(rng.uniform(-2, 2, 2))]
        # a floor under the tip and posts around it at 8.5…16 mm, up to 60 mm high
        g = np.linspace(-30, 30, 31)
        floor = np.c_[np.repeat(g, 31), np.tile(g, 31), np.full(961, -1.0)]
        ang, rad = rng.uniform(0, 2 * np.pi, 12), rng.uniform(8.5, 16.0, 12)
        posts = np.concatenate(
            [
                np.c_[
                    np.full(13, r * np.cos(t)), np.full(13, r * np.sin(t)), np.linspace(0, 60, 13)
                ]
                for r, t in zip(rad, ang, strict=True)
            ]
        )
        pts = np.r_[floor, posts]
        tip_part, _ = forward(M, qa, origin)
        pts = pts + [tip_part[0], tip_part[1], tip_part[2]]
        scene = ClearancePoints(pts, 8.0, 0.0, None, profile)
        fast = low_link_clear(M, scene, origin, qa, qb, 5.0)
        up = np.r_[0, 0, 5.0 * M.directions[2], 0, 0]
        brute = _brute_low_clear(M, pts, origin, qa + up, qb + up, profile)
        assert not (fast and not brute)
        agree += fast == brute
        clear += brute
    assert clear >= 5 and agree >= 0.7 * 40  # conservative, but not blind


def test_a_link_no_high_route_clears_goes_low(tmp_path, monkeypatch):
    cl, plate, box = _case()
    sweep = links._route_sweep

    def blocked(machine, scene, origin, q_from, route):
        # between the passes no high route clears (the first link and going home do)
        if np.any(route[-1][1] != 0.0) and np.any(np.asarray(q_from[3:]) != 0.0):
            return 1e6
        return sweep(machine, scene, origin, q_from, route)

    monkeypatch.setattr(links, "_route_sweep", blocked)
    # and no low link keeps the air gap: the low link without it, after the high routes
    clear = links.low_link_clear
    monkeypatch.setattr(
        links, "low_link_clear", lambda *a, air=0.0: air == 0.0 and clear(*a, air=air)
    )
    res, joints, kind, origin = _post(cl, box, _scene(plate), tmp=tmp_path)
    assert "low link, 20 mm along the tool axis" in res.program
    assert _brute_force_clear(joints, kind, plate, origin) >= 1
    # the link between the passes: retract, one joint move, approach (no rapid at a height)
    lines = res.program.splitlines()
    i = next(k for k, t in enumerate(lines) if "low link" in t)
    assert lines[i + 1].startswith("G0") and lines[i + 2].startswith("G0")


def _brute_needed(machine, points, origin, q0, q1, xy, profile, samples=2001):
    """Lowest tip height clearing the tool (exact profile) along a rotation over ``xy``,
    or along a traverse q0 → q1 at q1's angles when the angles are equal."""
    sign = np.asarray(machine.directions, dtype=float)
    need = -np.inf
    for s in np.linspace(0.0, 1.0, samples):
        q = q0 + s * (q1 - q0)
        j = joints_from_angles(machine, points, q[3], q[4], origin) * sign
        tool = (xy if xy is not None else q[:2]) * sign[:2]
        d = np.hypot(j[:, 0] - tool[0], j[:, 1] - tool[1])
        for z0, r in profile:
            hit = d < r
            if hit.any():
                need = max(need, float((j[hit, 2] - z0).max()))
    return need


@pytest.mark.slow
def test_profile_aware_sweeps_are_never_below_a_dense_brute_force():
    rng = np.random.default_rng(33)
    profile = ((0.0, 3.0), (20.0, 6.0), (35.0, 8.0))
    origin = np.zeros(3)
    lower = 0
    for _ in range(12):
        pts = np.c_[rng.uniform(-40, 40, 400), rng.uniform(-40, 40, 400), rng.uniform(0, 60, 400)]
        scene = ClearancePoints(pts, 8.0, 0.0, None, profile)
        q0 = np.r_[rng.uniform(-20, 20, 2), 80.0, np.radians(rng.uniform(-30, 0, 2))]
        q1 = q0 + np.r_[0, 0, 0, np.radians(rng.uniform(-10, 10, 2))]
        fast = rotation_sweep(M, scene, origin, q0[:2], q0, q1)
        brute = _brute_needed(M, pts, origin, q0, q1, q0[:2], profile)
        assert fast >= brute - 1e-9
        plain = ClearancePoints(pts, 8.0, 0.0)  # no profile: ρ from the tip
        lower += fast < rotation_sweep(M, plain, origin, q0[:2], q0, q1)
        # a traverse at q1's angles
        q2 = q1 + np.r_[rng.uniform(-30, 30, 2), 0, 0, 0]
        fast_t = traverse_sweep(M, scene, origin, q1, q1[:2], q2[:2])
        assert fast_t >= _brute_needed(M, pts, origin, q1, q2, None, profile) - 1e-9
    assert lower >= 6  # the profile lets the tip pass lower than the ρ-column would


def test_routes_end_with_levelling_the_table_and_home_has_none():
    q0 = np.array([10.0, -20.0, 50.0, math.radians(-60.0), math.radians(30.0)])
    q1 = np.array([-5.0, 40.0, 10.0, math.radians(-70.0), math.radians(80.0)])
    routes = links._routes(M, q0, q1, True)
    assert len(routes) == 2 + 4 + 1 + 4
    for r in routes:  # every route ends over q1 at its angles
        assert np.allclose(r[-1][0], q1[:2]) and np.allclose(r[-1][1], q1[3:])
    for r in routes[6:]:  # levelled: A = 0 with q0's C, before anything else
        assert np.allclose(r[0][1], [0.0, q0[4]]) and np.allclose(r[0][0], q0[:2])
    home = links._routes(M, q0, np.r_[q0[:3], 0.0, 0.0], False)
    assert len(home) == 1 + 4 and all(np.allclose(r[-1][1], 0.0) for r in home)


def _three_passes():
    x = np.linspace(-15.0, 15.0, 7)
    passes = [
        (np.c_[x, np.full(7, y), np.full(7, 5.0)], tilted(np.full(7, 20.0), az))
        for y, az in ((-8.0, 0.0), (0.0, 90.0), (8.0, 180.0))
    ]
    return ClPath.from_passes(passes)


def _refusing(monkeypatch, refuse):
    """Links refused from the end of pass a to pass b for every (a, b) in ``refuse``."""
    real = plan._Builder.link

    def link(self, q_start, where, first):
        cuts = [step for step in self.steps if isinstance(step, Cut)]
        to = int(where.split()[3])
        if cuts and (cuts[-1].pass_index, to) in refuse:
            raise links.LinkError(f"{where}: refused by the test")
        return real(self, q_start, where, first)

    monkeypatch.setattr(plan._Builder, "link", link)


def test_an_impossible_link_cuts_a_later_pass_first(monkeypatch):
    cl, (_, _, box) = _three_passes(), _case()
    _refusing(monkeypatch, {(0, 1)})
    res = post_process(M, cl, OPT, box, INFO)
    order = [step.pass_index for step in res.motion.steps if isinstance(step, Cut)]
    assert order == [0, 2, 1]  # pass 2 first; pass 1 then linked from pass 2's end
    assert "(pass 2 cut before pass 1: no link to pass 1 from here)" in res.program
    assert res.summary["passes"] == 3 and res.summary["segments"] == 3
    assert res.summary["cl_points"] == len(cl.tips)
    # every way on refused: the first error is the one reported
    _refusing(monkeypatch, {(0, 1), (0, 2)})
    with pytest.raises(UnsafeError, match="link to pass 1: refused by the test"):
        post_process(M, cl, OPT, box, INFO)
