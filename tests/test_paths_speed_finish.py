"""Passes written ahead by the sides' worker (`adjacent.both_sides`'s ``meanwhile``,
`plan.remember_pieces`) and remembered coverage discs (`adjacent.pass_discs`) against
the same work done fresh on a context that remembers nothing, bit for bit."""

import dataclasses

import numpy as np
import pytest
from helpers import context
from test_paths_speed_sides import cylinder_context, spy_sides

from sculptcam.geometry import analytic
from sculptcam.geometry.cutter import Cutter
from sculptcam.toolpath import adjacent
from sculptcam.toolpath import plan as plan_mod
from sculptcam.toolpath.adjacent import Coverage, both_sides, edge_passes, propagate
from sculptcam.toolpath.initial import initial_path
from sculptcam.toolpath.plan import known_station_geometry, remember_pieces, written_pieces


def _ctx(workers=None):
    ctx = context(analytic.saddle(0.01, 30.0), 17, 17, Cutter(2.0, 2.0, 20.0), 0.05, 0.05)
    return dataclasses.replace(ctx, workers=workers)


def _same_pieces(a, b):
    assert len(a) == len(b)
    for x, y in zip(a, b, strict=True):
        assert list(x) == list(y)
        for k in x:
            assert x[k].dtype == y[k].dtype and x[k].shape == y[k].shape
            assert x[k].tobytes() == y[k].tobytes(), k


@pytest.fixture(scope="module")
def planned():
    ctx = _ctx()
    uv0 = initial_path(ctx)[0]
    cov = Coverage()
    cov.add(ctx, uv0, 0)
    right, left = both_sides(ctx, uv0, cov, 0, meanwhile=lambda uv: remember_pieces(ctx, uv))
    return ctx, uv0, right, left


def _fresh_sides(uv0):
    fresh = _ctx()
    cov = Coverage()
    cov.add(fresh, uv0, 0)
    right = propagate(fresh, uv0, -1, cov, 0)
    return fresh, right, propagate(fresh, uv0, +1, cov, 0)


@pytest.mark.slow
def test_sides_with_a_worker_writing_are_the_sequential_sides(planned, monkeypatch):
    ctx, uv0, right, left = planned
    fresh, r2, l2 = _fresh_sides(uv0)
    assert len(right) >= 2 and len(left) >= 2
    assert [uv.tobytes() for _, uv in r2] == [uv.tobytes() for _, uv in right]
    assert [uv.tobytes() for _, uv in l2] == [uv.tobytes() for _, uv in left]
    ordered = [uv for _, uv in reversed(left)] + [uv0] + [uv for _, uv in right]
    got = written_pieces(ctx, ordered)  # what the worker wrote, if anything, and the rest
    _same_pieces(got, written_pieces(dataclasses.replace(fresh, workers=1), ordered))


@pytest.mark.slow
def test_the_worker_writes_the_passes_it_is_sent_as_fresh_ones(planned, monkeypatch):
    """`_left_worker` run here: its side, then the initial pass, its side's passes and
    the right side's passes from the inbox, until the last one is written (stop)."""
    import queue
    import threading

    _, uv0, right, left = planned
    ctx = _ctx(workers=1)
    cov = Coverage()
    cov.add(ctx, uv0, 0)
    inbox, stop = queue.Queue(), threading.Event()
    for _, uv in right:
        entry = known_station_geometry(ctx, uv) if len(uv) % 2 else None
        assert entry is None  # this context has not planned the right side
        entry = known_station_geometry(planned[0], uv) if len(uv) % 2 else None
        inbox.put((uv, entry))  # some with the geometry the sides' context has
    done = []

    def meanwhile(uv):
        remember_pieces(ctx, uv)
        done.append(uv)
        if uv is right[-1][1]:
            stop.set()

    monkeypatch.setattr(adjacent, "_NICE", 0)  # run here: keep this process's priority
    # (its side is planned without the right side's passes: the replay decides later)
    got_left, log, memo, taken = adjacent._left_worker(
        ctx, uv0, cov.copy(), 0, meanwhile, inbox, stop
    )
    assert len(got_left) >= 2 and log and taken == len(right)
    assert len(done) == 1 + len(got_left) + len(right) and inbox.empty()
    ordered = [uv for _, uv in reversed(got_left)] + [uv0] + [uv for _, uv in right]
    keys = [plan_mod._pieces_key(uv) for uv in ordered]
    assert all(k in memo for k in keys)
    # the geometries sent along are not sent back (the parent has them)
    sent = [known_station_geometry(planned[0], uv) for _, uv in right if len(uv) % 2]
    assert sent and all(e is not None and e[0] not in memo for e in sent)
    # written from the remembered pieces alone (nothing left to finish: a finish_pass
    # that raised would show it), then against a fresh context's
    real = plan_mod.finish_pass
    monkeypatch.setattr(plan_mod, "finish_pass", lambda *a: 1 / 0)
    got = written_pieces(ctx, ordered)
    monkeypatch.setattr(plan_mod, "finish_pass", real)
    fresh = _ctx(workers=1)
    _same_pieces(got, written_pieces(fresh, ordered))
    # what is handed out is a copy: writing into it leaves the remembered pass alone
    again = written_pieces(ctx, ordered)
    again[0]["cl"][:] = 0.0
    _same_pieces(written_pieces(ctx, ordered), got)


def test_remembered_pieces_are_the_written_ones(monkeypatch):
    ctx = _ctx(workers=1)
    rng = np.random.default_rng(71)
    uvs = [
        np.column_stack([np.linspace(a, b, 9), np.full(9, v)])
        for a, b, v in rng.uniform(0.05, 0.95, size=(4, 3))
    ]
    want = written_pieces(_ctx(workers=1), uvs)
    for uv in uvs[1::2]:
        remember_pieces(ctx, uv)
    assert sum(1 for k in ctx.memo if k[0] == "written_pieces") == 2
    _same_pieces(written_pieces(ctx, uvs), want)


@pytest.mark.slow
def test_remembered_discs_build_the_fresh_coverage(planned):
    ctx, uv0, right, left = planned
    ordered = [uv for _, uv in reversed(left)] + [uv0] + [uv for _, uv in right]
    fresh = _ctx()
    a, b = Coverage(), Coverage()
    for i, uv in enumerate(ordered):
        a.add(ctx, uv, i)  # remembered from the sides (and the worker's side)
        b.add(fresh, uv, i)
    for x, y in zip(a._all, b._all, strict=True):
        assert x.tobytes() == y.tobytes()
    assert len(a._all[0]) > 0
    got, want = edge_passes(ctx, ordered), edge_passes(fresh, ordered)
    assert [uv.tobytes() for uv in got] == [uv.tobytes() for uv in want]


@pytest.mark.slow
def test_the_workers_side_and_writing_when_its_log_replays(monkeypatch):
    """`planned` on a context where the replay agrees: the worker's left side is kept
    (not planned again here), and the passes it wrote are the fresh ones."""
    ctx = cylinder_context()
    uv0 = initial_path(ctx)[0]
    replays, sides, real_propagate = spy_sides(monkeypatch)
    cov = Coverage()
    cov.add(ctx, uv0, 0)
    right, left = both_sides(ctx, uv0, cov, 0, meanwhile=lambda uv: remember_pieces(ctx, uv))
    assert [answer for _, answer in replays] == [True] and sides == [-1]
    monkeypatch.setattr(adjacent, "propagate", real_propagate)
    fresh = cylinder_context()
    cov2 = Coverage()
    cov2.add(fresh, uv0, 0)
    r2 = propagate(fresh, uv0, -1, cov2, 0)
    l2 = propagate(fresh, uv0, +1, cov2, 0)
    assert len(right) >= 2 and len(left) >= 2
    assert [uv.tobytes() for _, uv in r2] == [uv.tobytes() for _, uv in right]
    assert [uv.tobytes() for _, uv in l2] == [uv.tobytes() for _, uv in left]
    for x, y in zip(cov._all, cov2._all, strict=True):
        assert x.tobytes() == y.tobytes()
    ordered = [uv for _, uv in reversed(left)] + [uv0] + [uv for _, uv in right]
    got = written_pieces(ctx, ordered)
    _same_pieces(got, written_pieces(dataclasses.replace(fresh, workers=1), ordered))
