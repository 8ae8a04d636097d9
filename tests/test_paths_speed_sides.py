"""The A-map plan's two sides planned at once (`adjacent.both_sides`) against the
sequential plan, bit for bit, and the coverage log's replay against a direct check."""

import dataclasses

import numpy as np
import pytest
from helpers import context
from scipy.spatial import cKDTree

from sculptcam import parallel
from sculptcam.geometry import analytic
from sculptcam.geometry.cutter import Cutter
from sculptcam.toolpath import adjacent
from sculptcam.toolpath.adjacent import Coverage, _Recording, both_sides, propagate, replay
from sculptcam.toolpath.initial import initial_path


def _discs(rng, n, ids):
    return rng.uniform(0.0, 50.0, size=(n, 3)), rng.uniform(0.5, 3.0, size=n), np.full(n, ids)


def _direct(discs, q, exclude):
    """Whether each point of ``q`` lies in a disc of a pass other than ``exclude`` (loop)."""
    out = np.zeros(len(q), dtype=bool)
    for P, r, ids in discs:
        d = np.linalg.norm(q[:, None, :] - P[None], axis=2)
        out |= np.any((d <= r[None]) & (ids[None] != exclude), axis=1)
    return out


def test_replay_agrees_exactly_when_the_other_discs_change_no_answer():
    rng = np.random.default_rng(53)
    start = Coverage()
    first = _discs(rng, 60, 0)
    start._append(*first)
    rec = _Recording(start)
    added = [first]
    queries = []
    for k in range(1, 5):
        disc = _discs(rng, 40, 2 * k + 1)
        rec._append(*disc)
        added.append(disc)
        q = rng.uniform(0.0, 50.0, size=(80, 3))
        got = rec.covered(q, 2 * k + 1)
        assert np.array_equal(got, _direct(added, q, 2 * k + 1))
        queries.append((q, 2 * k + 1, got))
    assert len(rec.log) == 8 and len(start._pts) == 1  # the start is left alone
    # replayed on the coverage it started from: every answer agrees
    again = start.copy()
    assert replay(again, rec.log)
    assert len(again._pts) == 5
    # another pass's discs far from every query change nothing
    far = start.copy()
    far._append(rng.uniform(200.0, 250.0, size=(30, 3)), np.full(30, 2.0), np.full(30, 2))
    assert replay(far, rec.log)
    # a disc around a point some query found bare changes its answer
    q, exclude, got = queries[2]
    bare = q[np.flatnonzero(~got)[0]]
    near = start.copy()
    near._append(bare[None], np.array([0.25]), np.array([2]))
    assert not _direct([(bare[None], np.array([0.25]), np.array([2]))], q, exclude).all()
    assert not replay(near, rec.log)
    # ... unless it belongs to the excluded pass
    own = start.copy()
    own._append(bare[None], np.array([0.25]), np.array([exclude]))
    assert replay(own, rec.log)
    assert isinstance(again._tree, cKDTree)


@pytest.fixture(scope="module")
def saddle_ctx():
    ctx = context(analytic.saddle(0.01, 30.0), 17, 17, Cutter(2.0, 2.0, 20.0), 0.05, 0.05)
    uv0 = initial_path(ctx)[0]
    return ctx, uv0, _sequential(ctx, uv0)


def _sequential(ctx, uv0):
    cov = Coverage()
    cov.add(ctx, uv0, 0)
    right = propagate(ctx, uv0, -1, cov, 0)
    return right, propagate(ctx, uv0, +1, cov, 0), cov


def _same(a, b):
    return len(a) == len(b) and all(
        x[0] == y[0] and x[1].shape == y[1].shape and np.array_equal(x[1], y[1])
        for x, y in zip(a, b, strict=True)
    )


@pytest.mark.parametrize("agree", [True, False], ids=["replayed", "planned-again"])
@pytest.mark.slow
def test_both_sides_at_once_are_the_sequential_sides(saddle_ctx, agree, monkeypatch):
    ctx, uv0, (want_r, want_l, want_cov) = saddle_ctx
    forked = parallel.can_fork(ctx.workers)
    assert len(want_r) >= 2 and len(want_l) >= 2
    calls = []
    real = adjacent.replay

    def spy(cov, log):
        calls.append(len(log))
        return real(cov, log) and agree

    monkeypatch.setattr(adjacent, "replay", spy)
    cov = Coverage()
    cov.add(ctx, uv0, 0)
    right, left = both_sides(ctx, uv0, cov, 0)
    assert not forked or (calls and calls[0] > 0)  # the worker's log was replayed
    assert _same(right, want_r) and _same(left, want_l)
    # the shared coverage ends as the sequential one: the same discs in the same order
    for mine, theirs in zip(cov._all, want_cov._all, strict=True):
        assert np.array_equal(mine, theirs)


@pytest.mark.slow
def test_both_sides_serially_are_the_sequential_sides(saddle_ctx):
    ctx, uv0, (want_r, want_l, _) = saddle_ctx
    ctx = dataclasses.replace(ctx, workers=1)
    cov = Coverage()
    cov.add(ctx, uv0, 0)
    right, left = both_sides(ctx, uv0, cov, 0)
    assert _same(right, want_r) and _same(left, want_l)


def cylinder_context():
    """A context whose sides never meet in a coverage query: the worker's log replays."""
    return context(analytic.cylinder(30.0, 40.0, 120.0), 13, 13, Cutter(2.0, 2.0, 20.0), 0.05, 0.05)


def spy_sides(monkeypatch):
    """Plan the sides at once even on one core (forking needs no second one), and record
    this process's replays (log length, answer) and `propagate` sides (the worker's
    calls are its own); returns (replays, sides, the real propagate)."""
    monkeypatch.setattr(parallel, "default_workers", lambda: 2)  # a worker forks no further
    replays, sides = [], []
    real_replay, real_propagate = adjacent.replay, adjacent.propagate

    def spy_replay(cov, log):
        replays.append((len(log), real_replay(cov, log)))
        return replays[-1][1]

    def spy_propagate(ctx, uv, side, *a, **k):
        sides.append(side)
        return real_propagate(ctx, uv, side, *a, **k)

    monkeypatch.setattr(adjacent, "replay", spy_replay)
    monkeypatch.setattr(adjacent, "propagate", spy_propagate)
    return replays, sides, real_propagate


@pytest.fixture(scope="module")
def cylinder_ctx():
    ctx = cylinder_context()
    uv0 = initial_path(ctx)[0]
    return ctx, uv0, _sequential(ctx, uv0)


@pytest.mark.slow
def test_both_sides_take_the_workers_side_when_its_log_replays(cylinder_ctx, monkeypatch):
    """The branch that keeps the worker's left side: the replay agrees, the left side
    is not planned again here, and the plan and coverage are the sequential ones."""
    ctx, uv0, (want_r, want_l, want_cov) = cylinder_ctx
    assert len(want_r) >= 2 and len(want_l) >= 2
    replays, sides, _ = spy_sides(monkeypatch)
    cov = Coverage()
    cov.add(ctx, uv0, 0)
    right, left = both_sides(ctx, uv0, cov, 0)
    assert len(replays) == 1 and replays[0][0] > 0 and replays[0][1]  # the log replayed
    assert sides == [-1]  # the left side is the worker's
    assert _same(right, want_r) and _same(left, want_l)
    assert len(cov._pts) == len(want_cov._pts)
    for mine, theirs in zip(cov._all, want_cov._all, strict=True):
        assert np.array_equal(mine, theirs)
    assert np.array_equal(cov._tree.data, want_cov._tree.data)
