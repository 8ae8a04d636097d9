"""The LH correction's S-maps shared with the sides' worker (`adjacent._MapShare`)
against `smaps_at` on the whole batch, bit for bit: shares computed here, taken by
the worker, split between both, a worker that stops answering; and the right side
planned with a forked worker sharing them against the sequential one."""

import multiprocessing as mp

import numpy as np
import pytest
from test_toolpath import context

from sculptcam.geometry import analytic
from sculptcam.geometry.cutter import Cutter
from sculptcam.toolpath import adjacent
from sculptcam.toolpath.adjacent import Coverage, _MapShare, propagate
from sculptcam.toolpath.initial import initial_path
from sculptcam.toolpath.smap import smaps_at

pytestmark = pytest.mark.skipif(
    "fork" not in mp.get_all_start_methods(), reason="the worker is forked"
)


@pytest.fixture(scope="module")
def saddle():
    ctx = context(analytic.saddle(0.01, 30.0), 17, 17, Cutter(2.0, 2.0, 20.0), 0.05, 0.05)
    rng = np.random.default_rng(71)
    lo, hi = ctx.patch.lo, ctx.patch.hi
    g = ctx.patch.local(lo + rng.uniform(0.05, 0.95, size=(23, 2)) * (hi - lo))
    return ctx, g["S"], g["n"]


def _same_maps(a, b):
    assert len(a) == len(b)
    for x, y in zip(a, b, strict=True):
        assert np.array_equal(x.beta, y.beta) and np.array_equal(x.pcr, y.pcr)
        assert x.d0 == y.d0


def _serve_until(share, stop):
    while not stop.is_set():
        share.serve(adjacent._POLL)


def test_shared_maps_are_the_batchs_maps(saddle, monkeypatch):
    ctx, P, N = saddle
    R = ctx.cutter.radius
    want = smaps_at(ctx.field, P, N, R)
    monkeypatch.setattr(adjacent, "SHARE_CHUNK", 3)  # 8 shares
    fork = mp.get_context("fork")
    share = _MapShare(ctx, fork)
    try:
        # the worker not serving yet: computed here, nothing sent
        _same_maps(share(P, N, R)(), want)
        assert share.sent == 0
        share.serving.set()
        # every share claimed here
        _same_maps(share(P, N, R)(), want)
        assert share.sent == 1 and share.shared == 0
        # every share taken by the "worker" (here, before collecting)
        collect = share(P, N, R)
        assert share.serve(1.0)  # the previous request first: its shares are gone
        assert share.serve(1.0) and not share.serve(0.01)
        _same_maps(collect(), want)
        assert share.shared == 8
        # a share claimed by a worker that never answers: computed here after the wait
        monkeypatch.setattr(adjacent, "_SHARE_WAIT", 0.01)
        collect = share(P, N, R)
        with share.state.get_lock():
            share.state[1] = 2
        _same_maps(collect(), want)
        assert share.dead and share.shared == 8
        _same_maps(share(P, N, R)(), want)  # then no more requests
        assert share.sent == 3
    finally:
        share.close(None)


def test_right_side_with_a_forked_worker_sharing_is_the_sequential_side(saddle, monkeypatch):
    ctx = saddle[0]
    uv0 = initial_path(ctx)[0]
    cov = Coverage()
    cov.add(ctx, uv0, 0)
    want = propagate(ctx, uv0, -1, cov, 0)
    monkeypatch.setattr(adjacent, "SHARE_CHUNK", 2)
    fork = mp.get_context("fork")
    share = _MapShare(ctx, fork)
    stop = fork.Event()
    worker = fork.Process(target=_serve_until, args=(share, stop), daemon=True)
    worker.start()
    try:
        share.serving.set()
        cov = Coverage()
        cov.add(ctx, uv0, 0)
        got = propagate(ctx, uv0, -1, cov, 0, lh_maps=share)
    finally:
        stop.set()
        worker.join(10.0)
        share.close(None)
    assert share.sent > 0 and not share.dead
    assert len(got) == len(want)
    for (la, a), (lb, b) in zip(got, want, strict=True):
        assert la == lb and np.array_equal(a, b)
