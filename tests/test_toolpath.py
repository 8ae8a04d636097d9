"""Tool paths on analytic surfaces: closed forms, coverage, boundaries, determinism."""

import numpy as np
import pytest
from helpers import context, synthetic_amap

from sculptcam.geometry import analytic
from sculptcam.geometry.cutter import Cutter
from sculptcam.job import Tolerances
from sculptcam.sampling import sample_surface
from sculptcam.toolpath.adjacent import candidates, stations
from sculptcam.toolpath.correct import smooth_within, step_forward
from sculptcam.toolpath.initial import trace_initial
from sculptcam.toolpath.paths import read_paths, round_floats, write_paths
from sculptcam.toolpath.planner import make_context, plan


@pytest.fixture(scope="module")
def plane_ctx():
    return context(analytic.plane(24.0, 12.0), 25, 13, Cutter(2.0, 2.0, 20.0), 0.01, 0.02)


@pytest.fixture(scope="module")
def plane_plans(plane_ctx):
    return {s: plan(plane_ctx, s) for s in ("amap", "isoplanar")}


def test_step_forward_on_a_cylinder_is_the_sagitta_chord():
    """Around a cylinder of radius ρ every full step is the chord 2√(2ρτ − τ²)."""
    rho, tau = 30.0, 0.1
    surf = analytic.cylinder(rho, 40.0, 120.0)
    ctx = context(surf, 9, 9, Cutter(6.0, 0.5, 30.0), tau, 0.1)
    (u0, u1), (v0, v1) = surf.domain
    uv = np.column_stack([np.full(5, 20.0), np.linspace(v0, v1, 5)])
    out = step_forward(ctx, uv)
    P = ctx.patch.points(out)
    chords = np.linalg.norm(np.diff(P, axis=0), axis=1)
    expected = 2 * np.sqrt(2 * rho * tau - tau * tau)
    assert len(chords) >= 5
    assert np.allclose(chords[:-1], expected, rtol=1e-5)
    assert chords[-1] <= expected * (1 + 1e-9)
    assert np.allclose(out[[0, -1]], uv[[0, -1]])  # the ends stay


def test_initial_path_steps_on_a_cylinder_and_ends_on_the_boundary(cylinder_trough):
    """With V = n the smoothest direction is along the rulings (PCR 0); a path started
    on a circular edge runs straight along X to the far edge in 2R steps."""
    surf = cylinder_trough  # ρ 30, 40 mm long, 120°
    ctx = context(surf, 41, 41, Cutter(3.0, 0.5, 30.0), 0.1, 0.1)
    (u0, u1), (v0, v1) = surf.domain
    uv = trace_initial(ctx, np.array([u0, 0.5 * (v0 + v1)]), np.array([1.0, 0.0]))
    assert uv[-1, 0] == pytest.approx(u1)
    assert np.allclose(uv[:, 1], 0.5 * (v0 + v1))
    steps = np.linalg.norm(np.diff(ctx.patch.points(uv), axis=0), axis=1)
    assert np.allclose(steps[:-1], 6.0, rtol=1e-6)  # max_step = 2R
    assert steps[-1] == pytest.approx(4.0, rel=1e-6)  # 40 = 6 · 6 + 4
    assert len(steps) == 7


def test_strips_are_planned_for_the_scallop_less_the_outward_bound(plane_ctx):
    # job h = 0.02, τ = 0.01: the written tool may stand off min(τ, h / 5) = 0.004
    assert plane_ctx.outward == pytest.approx(0.004)
    assert plane_ctx.strip_scallop == pytest.approx(0.02 - 0.004)


def test_ball_end_step_over_on_a_plane_is_closed_form(plane_ctx):
    R, h = 2.0, plane_ctx.strip_scallop  # the strips' h (job h less the stand-off)
    uv = np.array([[0.0, 6.0], [24.0, 6.0]])
    st = stations(plane_ctx, uv)
    for side in (+1, -1):
        cand = candidates(plane_ctx, st, side)
        assert np.allclose(cand.dW, 2 * np.sqrt(2 * R * h - h * h), rtol=1e-6)


@pytest.mark.parametrize("strategy", ["amap", "isoplanar"])
@pytest.mark.slow
def test_plane_passes_are_spaced_by_the_step_over_and_cover_the_domain(
    plane_ctx, plane_plans, strategy
):
    tp = plane_plans[strategy]
    h = plane_ctx.strip_scallop  # the strips' h
    stepover = 2 * np.sqrt(2 * 2.0 * h - h**2)
    # coverage: every point of the rectangle is within half a step-over of a pass
    xs, ys = np.meshgrid(np.linspace(-12, 12, 97), np.linspace(-6, 6, 97))
    grid = np.column_stack([xs.ravel(), ys.ravel()])
    seg_a, seg_b = [], []
    for i in range(tp.passes):
        P = tp.cc[tp.pass_slice(i), :2]
        seg_a.append(P[:-1])
        seg_b.append(P[1:])
    a, b = np.concatenate(seg_a), np.concatenate(seg_b)
    ab = b - a
    t = np.clip(
        np.einsum("gsd,sd->gs", grid[:, None, :] - a[None], ab) / np.sum(ab * ab, axis=1), 0, 1
    )
    d = np.linalg.norm(grid[:, None, :] - (a[None] + t[..., None] * ab[None]), axis=2).min(axis=1)
    assert d.max() <= stepover / 2 * (1 + 1e-3)
    # passes run along X on the plane, neighbours one step-over apart (the last may be closer)
    y = np.sort([tp.cc[tp.pass_slice(i), 1].mean() for i in range(tp.passes)])
    gaps = np.diff(y)
    assert gaps.max() <= stepover * (1 + 1e-3)
    assert np.median(gaps) == pytest.approx(stepover, rel=2e-3)
    assert tp.metrics()["avg_pcr_per_mm"] == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize("strategy", ["amap", "isoplanar"])
@pytest.mark.slow
def test_paths_stay_inside_the_domain_and_end_on_its_boundary(plane_ctx, plane_plans, strategy):
    tp = plane_plans[strategy]
    lo, hi = plane_ctx.patch.lo, plane_ctx.patch.hi
    assert np.all(tp.uv >= lo - 1e-9) and np.all(tp.uv <= hi + 1e-9)
    for i in range(tp.passes):
        for end in tp.uv[tp.pass_slice(i)][[0, -1]]:
            assert np.min(np.abs(np.concatenate([end - lo, end - hi]))) < 1e-6


@pytest.mark.slow
def test_paths_json_is_byte_identical_and_reads_back(tmp_path, plane_ctx, plane_plans):
    tp = plane_plans["amap"]
    kw = {"cutter": {"radius": 2.0}, "tolerances": {"profile": 0.01}, "inputs_key": "k"}
    a = write_paths(tmp_path / "a.json", tp, **kw).read_bytes()
    again = plan(plane_ctx, "amap")
    b = write_paths(tmp_path / "b.json", again, **kw).read_bytes()
    assert a == b
    back = read_paths(tmp_path / "a.json")
    assert back.passes == tp.passes and back.initial_pass == tp.initial_pass
    assert np.allclose(back.cc, tp.cc, atol=1e-6)
    import json

    data = json.loads(a)
    assert data["inputs_key"] == "k" and data["units"] == "mm"
    assert set(data["passes"][0]) == {"cc", "normal", "axis", "cl", "uv"}
    assert data["metrics"] == round_floats(back.metrics(), 9)


def test_smoothed_step_overs_stay_in_their_ranges():
    rng = np.random.default_rng(4)
    lo = rng.uniform(1.0, 2.0, 40)
    hi = lo + rng.uniform(0.0, 1.0, 40)
    s = np.where(rng.random(40) < 0.5, lo, hi)  # alternating extremes: a zigzag
    out = smooth_within(s, lo, hi)
    assert np.all(out >= lo - 1e-12) and np.all(out <= hi + 1e-12)
    assert np.abs(np.diff(out)).sum() < np.abs(np.diff(s)).sum()


def test_local_lower_bound_is_the_least_step_over_within_reach_along_the_pass():
    """`local_minimum` against a brute-force loop over every pair of stations, on a
    wavy polyline with uneven spacing (seeded); a narrow spot lowers the bound of
    the stations within reach only."""
    from sculptcam.toolpath.adjacent import local_minimum

    rng = np.random.default_rng(12)
    for _ in range(20):
        n = int(rng.integers(2, 60))
        steps = rng.uniform(0.05, 3.0, n - 1)
        s = np.concatenate([[0.0], np.cumsum(steps)])
        pts = np.column_stack([s, 2.0 * np.sin(0.3 * s), np.zeros(n)])
        arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
        values = rng.uniform(1.0, 9.0, n)
        values[rng.random(n) < 0.1] = np.inf  # stations that do not bound the others
        reach = float(rng.uniform(0.5, 15.0))
        brute = np.array(
            [min(values[j] for j in range(n) if abs(arc[j] - arc[i]) <= reach) for i in range(n)]
        )
        assert np.array_equal(local_minimum(pts, values, reach), brute)
    pts = np.column_stack([np.arange(30.0), np.zeros(30), np.zeros(30)])
    values = np.full(30, 8.0)
    values[10] = 3.0
    lo = local_minimum(pts, values, 4.0)
    assert np.all(lo[6:15] == 3.0) and np.all(lo[:6] == 8.0) and np.all(lo[15:] == 8.0)


def test_a_narrow_station_lowers_the_correction_bound_only_within_reach(plane_ctx, monkeypatch):
    """`next_passes` hands RH/LH the least ΔW_k within LOW_REACH·R of each station: one
    station's step-over halved lowers the bound of its neighbours within reach, and
    no other station's."""
    import dataclasses

    from sculptcam.toolpath import adjacent

    uv = np.array([[0.0, 6.0], [24.0, 6.0]])
    st = stations(plane_ctx, uv)
    narrow = len(st) // 2
    real_candidates, real_rh_lh = adjacent.candidates, adjacent.rh_lh

    def narrowed(*args, **kw):
        c = real_candidates(*args, **kw)
        dW = c.dW.copy()
        dW[narrow] *= 0.5
        return dataclasses.replace(c, dW=dW)

    seen = []

    def spy(ctx, sec, lo, hi, m, normals_at):
        seen.append((np.array(lo), np.array(hi), m))
        return real_rh_lh(ctx, sec, lo, hi, m, normals_at)

    monkeypatch.setattr(adjacent, "candidates", narrowed)
    monkeypatch.setattr(adjacent, "rh_lh", spy)
    assert adjacent.next_passes(plane_ctx, uv, +1)
    ((lo, hi, m),) = seen
    assert len(lo) == len(st) and m == narrow
    x = plane_ctx.patch.points(st)[:, 0]
    near = np.abs(x - x[narrow]) <= adjacent.LOW_REACH * 2.0 + 1e-9  # R = 2
    assert np.all(lo[near] == hi[narrow])
    assert np.all(lo[~near] == hi[~near]) and np.all(hi[~near] > 1.9 * hi[narrow])


def _distance_to_passes(points: np.ndarray, passes: list[np.ndarray]) -> np.ndarray:
    """Smallest distance (mm) from each point (g, 2) to any pass polyline (k_i, 2)."""
    a = np.concatenate([p[:-1] for p in passes])
    b = np.concatenate([p[1:] for p in passes])
    ab = b - a
    L2 = np.maximum(np.sum(ab * ab, axis=1), 1e-300)
    t = np.clip(np.einsum("gsd,sd->gs", points[:, None, :] - a[None], ab) / L2, 0, 1)
    foot = a[None] + t[..., None] * ab[None]
    return np.linalg.norm(points[:, None, :] - foot, axis=2).min(axis=1)


def _plane_grid(n: int = 121) -> np.ndarray:
    """Points of the 24 × 12 plane, its edges and corners included (XY, mm)."""
    xs, ys = np.meshgrid(np.linspace(-12, 12, 2 * n - 1), np.linspace(-6, 6, n))
    return np.column_stack([xs.ravel(), ys.ravel()])


BALL_REACH = np.sqrt(2 * 2.0 * 0.02 - 0.02**2)  # R = 2, h = 0.02: half the step-over


@pytest.mark.parametrize("beta_deg", [25.0, 160.0])
@pytest.mark.slow
def test_oblique_isoplanar_passes_leave_no_boundary_gap(plane_ctx, beta_deg):
    """Coverage with the exact criterion of a ball end on a plane: the material within
    h of the plane is removed exactly within √(2Rh − h²) of the contact path, so every
    point of the domain (edges and corners included) must be that close to a pass.
    Planes at 25° meet the edges obliquely; without the edge passes the wedges between
    pass ends on the edges stay uncut (the test fails then too)."""
    from sculptcam.toolpath.isoplanar import isoplanar_paths

    uvs, info = isoplanar_paths(plane_ctx, beta=np.radians(beta_deg))
    xy = [plane_ctx.patch.points(uv)[:, :2] for uv in uvs if len(uv) >= 2]
    grid = _plane_grid()
    d = _distance_to_passes(grid, xy)
    assert d.max() <= BALL_REACH * (1 + 1e-3)
    k = info["edge_passes"]
    assert k >= 1
    without = _distance_to_passes(grid, xy[: len(xy) - k])
    assert without.max() > 1.2 * BALL_REACH  # the gap the edge passes close
    # edge passes lie on the rectangle's boundary
    lo, hi = plane_ctx.patch.lo, plane_ctx.patch.hi
    for uv in uvs[len(uvs) - k :]:
        on = np.isclose(uv, lo, atol=1e-9) | np.isclose(uv, hi, atol=1e-9)
        assert np.all(on[:, 0]) or np.all(on[:, 1])


def test_edge_passes_close_the_wedges_of_oblique_passes(plane_ctx):
    """Straight passes at 20° to the X edges, one step-over apart, from edge to edge:
    the ground between their ends on the edges is cut only by the edge passes."""
    from sculptcam.toolpath.adjacent import edge_passes

    stepover = 2 * BALL_REACH
    beta = np.radians(20.0)
    d, m = np.array([np.cos(beta), np.sin(beta)]), np.array([-np.sin(beta), np.cos(beta)])
    corners = np.array([[-12, -6], [12, -6], [12, 6], [-12, 6]], dtype=float)
    c_lo, c_hi = (corners @ m).min(), (corners @ m).max()
    passes = []
    for c in np.arange(c_lo + BALL_REACH, c_hi, stepover):
        # the chord of the line m·x = c inside the rectangle (plane: uv = xy + (12, 6))
        lo, hi = np.array([-12.0, -6.0]), np.array([12.0, 6.0])
        t0, t1 = (lo - c * m) / d, (hi - c * m) / d
        s0, s1 = np.minimum(t0, t1).max(), np.maximum(t0, t1).min()
        if s1 - s0 < 1e-6:
            continue
        uv = c * m + np.array([s0, s1])[:, None] * d + [12.0, 6.0]
        for row, j in (
            (0, int(np.argmax(np.minimum(t0, t1)))),
            (1, int(np.argmin(np.maximum(t0, t1)))),
        ):
            uv[row, j] = 0.0 if abs(uv[row, j]) < abs(uv[row, j] - (24, 12)[j]) else (24, 12)[j]
        passes.append(uv)
    grid = _plane_grid()
    before = _distance_to_passes(grid, [p - [12.0, 6.0] for p in passes])
    assert before.max() > 1.2 * BALL_REACH
    edges = edge_passes(plane_ctx, passes)
    allp = [p - [12.0, 6.0] for p in passes] + [plane_ctx.patch.points(e)[:, :2] for e in edges]
    after = _distance_to_passes(grid, allp)
    assert after.max() <= BALL_REACH * (1 + 2e-3)


@pytest.fixture(scope="module")
def ramp_ctx():
    """A plane whose smallest allowed tilt rises from 2° to 20° along the direction 30°:
    the smoothest direction (PCR 0) runs along the iso-λ lines, at 120°, so the A-map
    plan's passes meet every edge obliquely."""
    surf = analytic.plane(24.0, 12.0)
    smp = sample_surface(surf, ((0, 1), (0, 1)), 49, 25)
    s = smp.points[:, 0] * np.cos(np.radians(30)) + smp.points[:, 1] * np.sin(np.radians(30))
    lam = 2.0 + 18.0 * (s - s.min()) / np.ptp(s)
    amap = synthetic_amap(np.repeat(lam[:, None], 72, axis=1))
    return make_context(surf, smp, amap, Cutter(2.0, 2.0, 20.0), Tolerances(0.01, 0.02))


@pytest.fixture(scope="module")
def ramp_plan(ramp_ctx):
    return plan(ramp_ctx, "amap")


@pytest.mark.slow
def test_the_initial_pass_is_the_written_initial_path_after_trimming(ramp_ctx, ramp_plan):
    """`plan_amap` keeps the initial path whole through the trim and points at it."""
    from sculptcam.toolpath.initial import initial_path
    from sculptcam.toolpath.plan import written_pieces

    ctx = ramp_ctx
    (own,) = written_pieces(ctx, [initial_path(ctx)[0]])
    got = ramp_plan.cc[ramp_plan.pass_slice(ramp_plan.initial_pass)]
    assert ramp_plan.info["trim"]["trimmed_mm"] > 0  # the trim ran and cut something
    assert np.array_equal(got, own["cc"]) or np.array_equal(got, own["cc"][::-1])


@pytest.mark.slow
def test_plan_amap_fixes_the_initial_path_and_follows_its_index_through_the_trim(
    ramp_ctx, monkeypatch
):
    """With a trim that drops the first written pass whole (a left-side pass) and
    records what it was told to keep, the plan's initial pass is still the initial
    path, and the trim was told to keep exactly its pieces."""
    from sculptcam.toolpath import planner as stage
    from sculptcam.toolpath.initial import initial_path
    from sculptcam.toolpath.plan import written_pieces

    seen = {}

    def drop_first(ctx, passes, fixed=()):
        seen["fixed"], seen["passes"] = list(fixed), passes
        return (
            passes[1:],
            [None] + list(range(len(passes) - 1)),
            {"trimmed_mm": 1.0, "passes_removed": 1},
        )

    monkeypatch.setattr(stage, "trim_passes", drop_first)
    tp = stage.plan_amap(ramp_ctx)
    (own,) = written_pieces(ramp_ctx, [initial_path(ramp_ctx)[0]])
    assert tp.info["left_passes"] >= 1 and len(seen["fixed"]) == 1
    assert np.array_equal(seen["passes"][seen["fixed"][0]]["cc"], own["cc"])
    got = tp.cc[tp.pass_slice(tp.initial_pass)]
    assert np.array_equal(got, own["cc"]) or np.array_equal(got, own["cc"][::-1])


@pytest.mark.slow
def test_oblique_amap_plan_covers_the_domain(ramp_plan):
    """Exact ball-end-on-a-plane criterion as above. The one allowance: in a corner
    beyond the outermost pass, the triangle it leaves with the two edge passes has an
    in-radius up to ~1.1 × √(2Rh − h²) (its scallop 0.024 mm for h = 0.02); every other
    point is within the reach."""
    tp = ramp_plan
    P = tp.cc[tp.pass_slice(tp.initial_pass)]
    heading = np.degrees(np.arctan2(P[-1, 1] - P[0, 1], P[-1, 0] - P[0, 0])) % 180.0
    assert abs(heading - 120.0) < 10.0  # along the iso-λ lines: oblique to every edge
    assert tp.info["edge_passes"] >= 2
    grid = _plane_grid()
    d = _distance_to_passes(grid, [tp.cc[tp.pass_slice(i), :2] for i in range(tp.passes)])
    assert d.max() <= 1.1 * BALL_REACH
    far = grid[d > BALL_REACH * (1 + 1e-3)]
    corners = np.array([[-12, -6], [12, -6], [12, 6], [-12, 6]], dtype=float)
    assert np.all(np.min(np.linalg.norm(far[:, None] - corners[None], axis=2), axis=1) < 1.5)


def test_nearest_end_order_keeps_every_pose_and_shortens_the_links():
    from sculptcam.toolpath.metrics import metrics
    from sculptcam.toolpath.paths import ToolPaths
    from sculptcam.toolpath.planner import nearest_end_order

    rng = np.random.default_rng(8)
    passes = []
    for k in range(9):  # one-way rasters: every pass starts at x = 0
        n = int(rng.integers(3, 7))
        cc = np.c_[np.linspace(0.0, 50.0, n), np.full(n, 4.0 * k), rng.uniform(0, 1, n)]
        axis = rng.normal(size=(n, 3)) * 0.1 + [0, 0, 1]
        axis /= np.linalg.norm(axis, axis=1, keepdims=True)
        passes.append(
            {"cc": cc, "normal": np.tile([0.0, 0.0, 1.0], (n, 1)), "axis": axis,
             "cl": cc + 0.5 * axis, "uv": cc[:, :2] / 50.0}
        )  # fmt: skip
    out, order = nearest_end_order(passes)
    assert sorted(order) == list(range(9)) and order[0] == 0
    before = ToolPaths.from_passes(passes, "amap")
    after = ToolPaths.from_passes(out, "amap")
    # the same poses (cl, axis rows), only their order and sense
    key = lambda t: np.lexsort(np.c_[t.cl, t.axes].T)  # noqa: E731
    assert np.array_equal(
        np.c_[before.cl, before.axes][key(before)], np.c_[after.cl, after.axes][key(after)]
    )
    m0, m1 = metrics(before.cc, before.axes, before.cl, before.offsets), after.metrics()
    assert m1["path_length_mm"] == pytest.approx(m0["path_length_mm"])
    assert m1["avg_pcr_per_mm"] == pytest.approx(m0["avg_pcr_per_mm"])
    assert m1["link_length_mm"] < 0.5 * m0["link_length_mm"]  # zig-zag instead of one-way
    for p, k in zip(out, order, strict=True):  # each pass as planned or reversed, whole
        same = np.array_equal(p["cl"], passes[k]["cl"])
        assert same or np.array_equal(p["cl"], passes[k]["cl"][::-1])
        assert np.array_equal(p["uv"], passes[k]["uv"] if same else passes[k]["uv"][::-1])


@pytest.mark.parametrize("convex", [True, False])
def test_signed_chord_holds_the_inward_side_to_its_own_tolerance(convex):
    """An arc of radius ρ sampled densely: the chord of a circle lies inside it, so on a
    convex arc (normals outward) it passes below the surface and the longest step is
    the sagitta chord of inward; on a concave one (normals inward) that of τ."""
    from sculptcam.toolpath.surfwalk import longest_chord

    rho, tau, inward = 30.0, 0.1, 0.002
    s = np.linspace(0.0, 20.0, 801)
    P = np.column_stack([rho * np.sin(s / rho), rho * np.cos(s / rho), np.zeros_like(s)])
    n = P / rho if convex else -P / rho

    def endpoint(x):
        return np.array([rho * np.sin(x / rho), rho * np.cos(x / rho), 0.0])

    got = longest_chord(P, s, endpoint, tau, 20.0, normals=n, inward=inward)
    tol = inward if convex else tau
    chord = 2 * np.sqrt(2 * rho * tol - tol * tol)
    assert 2 * rho * np.sin(got / (2 * rho)) == pytest.approx(chord, rel=2e-3)
    # without normals: the symmetric rule, τ on both sides
    sym = longest_chord(P, s, endpoint, tau, 20.0)
    chord = 2 * np.sqrt(2 * rho * tau - tau * tau)
    assert 2 * rho * np.sin(sym / (2 * rho)) == pytest.approx(chord, rel=2e-3)


@pytest.mark.parametrize("strategy", ["amap", "isoplanar"])
@pytest.mark.slow
def test_a_plan_over_both_cores_is_the_serial_plan(plane_ctx, plane_plans, strategy):
    import dataclasses

    forked = plane_plans[strategy]  # planned with every core
    for workers in (1, 3):
        other = plan(dataclasses.replace(plane_ctx, workers=workers), strategy)
        for key in ("cc", "cl", "axes", "uv", "normals"):
            assert np.array_equal(getattr(other, key), getattr(forked, key))
        assert other.metrics() == forked.metrics()


@pytest.mark.slow
def test_strip_length_floor_on_a_plane_is_the_area_over_the_ball_end_step_over(
    plane_ctx, plane_plans
):
    """Upright ball end (R = 2) on the 24 × 12 plane: the strip is 2√(2Rh − h²) in every
    direction, so the floor is 288 mm² over it; the plane plans are no shorter."""
    from sculptcam.toolpath.metrics import strip_length_floor

    h = 0.05
    w = 2 * np.sqrt(2 * 2.0 * h - h * h)
    assert strip_length_floor(plane_ctx, h, cells=8, directions=12) == pytest.approx(
        288.0 / w, rel=1e-6
    )
    floor = strip_length_floor(plane_ctx, plane_ctx.strip_scallop, cells=8, directions=12)
    for tp in plane_plans.values():
        assert floor <= tp.metrics()["path_length_mm"] <= 1.2 * floor
