"""The rest step's refinement with remembered fine patches against fresh ones, bit for bit."""

import numpy as np
from helpers import context
from scipy.ndimage import maximum_filter

from sculptcam.cutsim import simulate as sim
from sculptcam.geometry import analytic
from sculptcam.geometry.cutter import Cutter
from sculptcam.toolpath.rest import REFINE, REFINE_ABOVE, Cut, _refined_maxima

H = 0.05


def _saddle_grid(lo: float, hi: float):
    """The rest step's blade grid on a small saddle, and the surface over the middle
    of it (fractions [lo, hi) of each side), where the test poses go."""
    ctx = context(analytic.saddle(0.01, 30.0), 17, 17, Cutter(2.0, 2.0, 20.0), H, H)
    uv = Cut(ctx, H).uv
    nu, nv = uv.shape[:2]
    middle = uv[int(lo * nu) : int(hi * nu), int(lo * nv) : int(hi * nv)]
    return ctx, uv, ctx.patch.local(middle.reshape(-1, 2))


def test_remembered_fine_patches_refine_as_fresh_ones():
    h = H
    ctx, uv, g = _saddle_grid(1 / 3, 2 / 3)
    nu, nv = uv.shape[:2]
    rng = np.random.default_rng(61)
    # poses over the middle of the rectangle, tool along the normal, a little above
    pick = rng.choice(len(g["S"]), size=400, replace=False)
    tips = g["S"][pick] + rng.uniform(-0.02, 0.08, size=(400, 1)) * g["n"][pick]
    axes = g["n"][pick]
    fine = sim.grid_spacing(ctx.cutter, h)
    known = {}
    base = rng.uniform(0.0, 1.2 * h, size=(nu, nv))
    for rnd in range(3):
        # the rounds' heights: mostly the same maxima, some new
        height = np.minimum(base, rng.uniform(0.3 * h, 1.5 * h, size=(nu, nv)))
        peaks = (height >= maximum_filter(height, size=3, mode="nearest")) & (
            height > REFINE_ABOVE * h
        )
        idx = np.flatnonzero(peaks.ravel())
        cells = set(idx[np.argsort(-height.ravel()[idx], kind="stable")][:REFINE].tolist())
        before = set(known)
        got = _refined_maxima(ctx, uv, height, tips, axes, fine, h, known)
        want = _refined_maxima(ctx, uv, height, tips, axes, fine, h)
        assert got.view(np.int64).tobytes() == want.view(np.int64).tobytes()
        assert (got != height).any() and (got >= height).all()
        assert cells <= set(known)
        if rnd:
            assert cells & before  # some cells remembered from an earlier round
    # a remembered patch is its cell's surface evaluated alone
    for c in sorted(known)[:6]:
        i, j = divmod(c, nv)
        lo_uv = uv[max(i - 1, 0), max(j - 1, 0)]
        hi_uv = uv[min(i + 1, nu - 1), min(j + 1, nv - 1)]
        k = int(round(np.sqrt(len(known[c][0]))))
        s = np.linspace(0.0, 1.0, k)
        grid = np.stack(np.meshgrid(s, s, indexing="ij"), axis=-1).reshape(-1, 2)
        alone = ctx.patch.local(lo_uv + grid * (hi_uv - lo_uv))
        assert k * k == len(known[c][0])
        assert np.array_equal(alone["S"], known[c][0]) and np.array_equal(alone["n"], known[c][1])
    assert len(known) > 1


def test_remembered_fine_heights_cut_with_new_poses_only_match_fresh_ones():
    """Rounds append poses; cells refined before are cut with the new poses only and
    their minimum taken: the refined heights equal a fresh refinement, bit for bit."""
    h = H
    ctx, uv, g = _saddle_grid(1 / 4, 3 / 4)
    nu, nv = uv.shape[:2]
    rng = np.random.default_rng(67)
    fine = sim.grid_spacing(ctx.cutter, h)
    known, heights = {}, {}
    tips, axes = np.zeros((0, 3)), np.zeros((0, 3))
    base = rng.uniform(0.0, 1.2 * h, size=(nu, nv))
    reused = 0
    for _ in range(4):
        pick = rng.choice(len(g["S"]), size=150, replace=False)
        tips = np.vstack([tips, g["S"][pick] + rng.uniform(-0.02, 0.08, (150, 1)) * g["n"][pick]])
        axes = np.vstack([axes, g["n"][pick]])
        height = np.minimum(base, rng.uniform(0.3 * h, 1.5 * h, size=(nu, nv)))
        before = {c: n for c, (_, n) in heights.items()}
        got = _refined_maxima(ctx, uv, height, tips, axes, fine, h, known, heights)
        want = _refined_maxima(ctx, uv, height, tips, axes, fine, h)
        assert got.view(np.int64).tobytes() == want.view(np.int64).tobytes()
        assert (got != height).any()
        reused += sum(1 for c in before if before[c] < len(tips) and heights[c][1] == len(tips))
    assert reused > 0  # some cells were cut with new poses only
