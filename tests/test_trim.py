"""Trimming pass ends other passes cut already (`toolpath.trim`).

On a plane a ball end of radius R leaves, at distance d from the CC polyline it
ran along, R − √(R² − d²): the closed form the trimmed plan is checked with. The
bookkeeping (`trim.choose`) is checked against a brute-force recomputation of
every blade's height from the pieces that stay, on the plane and on seeded
random tables; `simulate.reachable` against an unculled simulation.
"""

import numpy as np
import pytest
from helpers import context
from scipy.spatial import cKDTree

from sculptcam.cutsim import simulate as sim
from sculptcam.geometry import analytic
from sculptcam.geometry.cutter import Cutter
from sculptcam.toolpath import rest, trim
from sculptcam.toolpath.plan import finish_pass

R, H = 2.0, 0.1
SIDE = 14.0  # the plane: x, y ∈ [−7, 7]; (u, v) = (x + 7, y + 7)


@pytest.fixture(scope="module")
def ctx():
    return context(analytic.plane(SIDE, SIDE), 15, 15, Cutter(R, R, 20.0), 0.01, H, outward=0.0)


def _line(ctx, a, b, n=15):
    uv = np.asarray(a, float) + np.linspace(0.0, 1.0, n)[:, None] * np.subtract(b, a)
    return finish_pass(ctx, uv)


def _plan(ctx):
    """Passes along X 1.167 mm apart over the whole plane (up to 0.087 mm between
    them; 2√(2Rh − h²) = 1.249 mm at h), then three along Y, 0.8 mm apart (0.040
    mm), over the right-hand band x ∈ [5, 7] that the X passes cut too: they come
    later, so the X passes' right ends go, not them."""
    ys = np.linspace(0.0, SIDE, 13)  # 1.167 mm apart
    xs = [_line(ctx, (0.0, y), (SIDE, y)) for y in ys]
    band = [_line(ctx, (u, 0.0), (u, SIDE)) for u in (SIDE - 2.0, SIDE - 1.2, SIDE - 0.4)]
    return xs + band


def ball_height(points, passes):
    """The closed form: R − √(R² − d²), d the distance to the nearest CC polyline."""
    best = np.full(len(points), np.inf)
    for p in passes:
        cc = np.asarray(p["cc"])[:, :2]
        if len(cc) == 1:
            d = np.linalg.norm(points - cc[0], axis=1)
        else:
            a, b = cc[:-1], cc[1:]
            ab = b - a
            t = np.clip(
                np.einsum("pkj,kj->pk", points[:, None] - a[None], ab) / np.sum(ab * ab, axis=1),
                0.0,
                1.0,
            )
            d = np.linalg.norm(points[:, None] - (a[None] + t[..., None] * ab[None]), axis=2).min(1)
        best = np.minimum(best, d)
    return np.where(best < R, R - np.sqrt(np.maximum(R * R - best * best, 0.0)), np.inf)


def _grid_points(n=141):
    g = np.linspace(-SIDE / 2, SIDE / 2, n)
    return np.stack(np.meshgrid(g, g, indexing="ij"), axis=-1).reshape(-1, 2)


@pytest.mark.slow
def test_the_ends_the_band_cuts_are_trimmed_and_the_plane_stays_within_h(ctx):
    passes = _plan(ctx)
    pts = _grid_points()
    assert ball_height(pts, passes).max() <= H  # the plan was within h: the test's premise
    out, index, info = trim.trim_passes(ctx, passes)
    assert index == list(range(len(passes)))  # nothing gone whole ...
    x_ends = [float(np.asarray(p["cc"])[-1, 0]) for p in out[:-3]]
    # ... but every X pass ends short of the right edge, inside the band (the test
    # can fail: untrimmed they end at x = 7)
    assert max(x_ends) < SIDE / 2 - 1.0 and min(x_ends) > SIDE / 2 - 2.4 - 2 * R
    full = sum(np.linalg.norm(np.diff(p["cc"], axis=0), axis=1).sum() for p in passes)
    kept = sum(np.linalg.norm(np.diff(p["cc"], axis=0), axis=1).sum() for p in out)
    assert info["trimmed_mm"] == pytest.approx(full - kept, abs=1e-6) and info["trimmed_mm"] > 12
    # the closed form after the trim: still within h everywhere
    assert ball_height(pts, out).max() <= H
    # the rule on the rest step's blades, by a fresh simulation of what is left
    # (not the per-piece bookkeeping): no blade above max(KEEP · h, its height before)
    _, _, before = rest.remaining_height(ctx, passes, H)
    _, _, after = rest.remaining_height(ctx, out, H)
    assert np.all(after <= np.maximum(trim.KEEP * H, before) + 1e-9)


def test_what_is_left_of_a_pass_is_a_run_of_its_own_written_rows(ctx):
    passes = _plan(ctx)
    out, index, _ = trim.trim_passes(ctx, passes)
    rows = {"uv", "cc", "normal", "feed", "axis", "cl", "break"}  # `plan.finish_pass`'s
    for i, k in enumerate(index):
        p, q = passes[i], out[k]
        assert set(p) == set(q) == rows
        a = int(np.flatnonzero(np.all(p["cc"] == q["cc"][0], axis=1))[0])
        for key in rows:
            np.testing.assert_array_equal(q[key], p[key][a : a + len(q["cc"])])


def test_pieces_run_from_end_to_end_sharing_their_ends():
    rng = np.random.default_rng(4)
    for _ in range(200):
        k = int(rng.integers(2, 40))
        steps = rng.exponential(1.0, k - 1) * (rng.random(k - 1) > 0.2)  # some repeats
        cc = np.c_[np.concatenate([[0.0], np.cumsum(steps)]), np.zeros((k, 2))]
        got = trim.pieces(cc, 2.5)
        assert got[0][0] == 0 and got[-1][1] == k - 1
        assert all(a < b for a, b in got)
        assert all(got[j][1] == got[j + 1][0] for j in range(len(got) - 1))
    # degenerate passes: one piece, whole
    assert trim.pieces(np.zeros((3, 3)), 2.5) == [(0, 2)]
    assert trim.pieces(np.zeros((1, 3)), 2.5) == [(0, 0)]
    # repeated last points stay in the last piece; a 10 mm pass makes 4 pieces
    cc = np.c_[[0.0, 2.5, 5.0, 7.5, 10.0, 10.0, 10.0], np.zeros((7, 2))]
    assert trim.pieces(cc, 2.5) == [(0, 1), (1, 2), (2, 3), (3, 6)]


@pytest.mark.slow
def test_a_pass_the_others_cover_goes_whole_unless_fixed(ctx):
    passes = _plan(ctx)
    # a second copy of an X pass: one of the two goes whole, the first one met
    twin = {k: np.array(v) for k, v in passes[5].items()}
    out, index, info = trim.trim_passes(ctx, passes[:6] + [twin] + passes[6:])
    assert info["passes_removed"] == 1 and index[5] is None and index[6] is not None
    kept = out[index[6]]["cc"]  # (its right end trimmed by the band, like every X pass)
    np.testing.assert_array_equal(kept, twin["cc"][: len(kept)])
    # fixed: the initial path stays whole, and its copy goes
    out, index, _ = trim.trim_passes(ctx, [twin] + passes, fixed=(0,))
    np.testing.assert_array_equal(out[index[0]]["cc"], twin["cc"])
    assert index[6] is None


def _brute_heights(spans, blade, piece, height, n, alive, above):
    out = np.full(n, above)
    for e in range(len(blade)):
        if alive[piece[e]]:
            out[blade[e]] = min(out[blade[e]], height[e])
    return out


def _check_choice(spans, blade, piece, height, n, limit_h, above, fixed=()):
    alive = trim.choose(spans, blade, piece, height, n, limit_h, above, fixed)
    every = np.ones(len(spans), dtype=bool)
    base = _brute_heights(spans, blade, piece, height, n, every, above)
    limit = np.maximum(limit_h, base)
    assert np.all(_brute_heights(spans, blade, piece, height, n, alive, above) <= limit)
    by_pass = {}
    for s, (i, _, _) in enumerate(spans):
        by_pass.setdefault(i, []).append(s)
    for i, own in by_pass.items():
        live = np.flatnonzero(alive[own])
        if i in fixed:
            assert alive[own].all()
            continue
        if not live.size:
            continue
        # a run from end to end of the pass's pieces that stay ...
        assert np.all(np.diff(live) == 1)
        # ... whose end pieces cannot go: dropping either raises some blade too far
        for s in {own[live[0]], own[live[-1]]}:
            trial = alive.copy()
            trial[s] = False
            assert np.any(_brute_heights(spans, blade, piece, height, n, trial, above) > limit)
    return alive


@pytest.mark.slow
def test_choose_against_brute_force_on_the_plane(ctx):
    passes = _plan(ctx)
    spans, blade, piece, height, n = trim.piece_cuts(ctx, passes, H)
    alive = _check_choice(spans, blade, piece, height, n, trim.KEEP * H, 5 * H)
    assert not alive.all()


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_choose_against_brute_force_on_random_tables(seed):
    rng = np.random.default_rng(seed)
    n_blades, n_pass = 60, 6
    spans = [(i, j, j + 1) for i in range(n_pass) for j in range(int(rng.integers(1, 6)))]
    entries = []
    for s in range(len(spans)):
        for b in rng.choice(n_blades, size=int(rng.integers(1, 12)), replace=False):
            entries.append((int(b), s, float(rng.uniform(0.0, 0.5))))
    entries.sort()
    blade, piece, height = (np.array(c) for c in zip(*entries, strict=True))
    _check_choice(spans, blade, piece, height, n_blades, 0.3, 0.5, fixed=(2,))


def test_reachable_needs_the_longer_of_the_blade_ends():
    """Blades leaning out from an upright flat end, 1 mm below and 0.1 mm above their
    points: those 3.4–4 mm from the axis are cut by their lower ends, farther than
    R + 0.1 from the axis; R + max(below, above) finds them all."""
    rng = np.random.default_rng(12)
    cutter = Cutter(3.0, 0.0, 15.0)
    rho, phi = rng.uniform(2.0, 4.5, 3000), rng.uniform(0.0, 2 * np.pi, 3000)
    pts = np.c_[rho * np.cos(phi), rho * np.sin(phi), np.full(3000, 0.5)]
    nrm = np.c_[0.98 * np.cos(phi), 0.98 * np.sin(phi), np.full(3000, 0.2)]
    grid = sim.blade_grid(pts, nrm, 1.0, 0.1)
    tips, axes = np.zeros((1, 3)), np.array([[0.0, 0.0, 1.0]])
    cut = np.flatnonzero(sim.simulate(cutter, grid, tips, axes) < 0.1)
    tree = cKDTree(pts)
    assert np.all(np.isin(cut, sim.reachable(cutter, tree, tips, axes, 1.0)))
    assert not np.all(np.isin(cut, sim.reachable(cutter, tree, tips, axes, 0.1)))


def test_reachable_blades_are_every_blade_the_poses_cut():
    rng = np.random.default_rng(11)
    cutter = Cutter(3.0, 1.0, 15.0)
    xy = rng.uniform(-20, 20, (4000, 2))
    pts = np.column_stack([xy, 0.05 * xy[:, 0] ** 2 / 20])
    nrm = np.tile([0.0, 0.0, 1.0], (len(pts), 1))
    tips = np.column_stack([np.linspace(-10, 10, 30), np.zeros(30), np.full(30, 0.2)])
    tilt = np.radians(np.linspace(0, 50, 30))
    axes = np.column_stack([np.sin(tilt), np.zeros(30), np.cos(tilt)])
    grid = sim.blade_grid(pts, nrm, 0.5, 0.5)
    cut = sim.simulate(cutter, grid, tips, axes)
    near = sim.reachable(cutter, cKDTree(pts), tips, axes, 0.5)
    assert np.all(np.diff(near) > 0)
    outside = np.setdiff1d(np.arange(len(pts)), near)
    assert (cut[near] < 0.5).any() and np.all(cut[outside] == 0.5)
    sub = sim.blade_grid(pts[near], nrm[near], 0.5, 0.5)
    np.testing.assert_array_equal(sim.simulate(cutter, sub, tips, axes), cut[near])
