"""Rest passes on a plane, against the closed form of a ball end's cut.

A ball end of radius R on a plane leaves, at distance y from a pass, the height
R − √(R² − y²); two passes 1 mm apart with h = 0.02 mm (step-over 0.56 mm) leave an
island between them. One rest pass along it, halfway, brings every point of the
strip within h (closed form, not the simulation the rest step itself uses).
"""

import numpy as np
import pytest
from helpers import context

from sculptcam.geometry import analytic
from sculptcam.geometry.cutter import Cutter
from sculptcam.toolpath import rest
from sculptcam.toolpath.plan import finish_pass

R, H = 2.0, 0.02
W, L = 1.4, 24.0  # the strip: y ∈ [−0.7, 0.7], x ∈ [−12, 12]


@pytest.fixture(scope="module")
def ctx():
    return context(analytic.plane(L, W), 25, 5, Cutter(R, R, 20.0), 0.01, H)


def _pass_at(ctx, y):
    u = np.linspace(0.0, L, 13)
    return finish_pass(ctx, np.column_stack([u, np.full_like(u, y + W / 2)]))


def ball_height(y, ys):
    d = np.abs(np.asarray(y)[:, None] - np.asarray(ys)[None, :])
    h = np.where(d < R, R - np.sqrt(np.maximum(R * R - d * d, 0.0)), np.inf)
    return h.min(axis=1)


@pytest.mark.slow
def test_one_rest_pass_fills_the_island_between_two_passes(ctx):
    passes = [_pass_at(ctx, -0.5), _pass_at(ctx, 0.5)]
    y = np.linspace(-W / 2, W / 2, 281)
    assert ball_height(y, [-0.5, 0.5]).max() > 3 * H  # the island: the test can fail
    assert ctx.scallop == pytest.approx(H)
    new, info = rest.rest_passes(ctx, passes)
    assert info["rounds"][0]["islands"] == 1 and info["rest_passes"] == len(new) >= 1
    assert info["rounds"][-1]["islands"] == 0
    ys = [-0.5, 0.5]
    for p in new:
        cc = np.asarray(p["cc"])
        assert np.ptp(cc[:, 1]) < 1e-9  # straight along the island (X)
        assert np.ptp(cc[:, 0]) > 0.8 * L  # its whole length
        assert np.all(ctx.patch.inside(np.asarray(p["uv"]), tol=1e-9))
        ys.append(float(cc[0, 1]))
    # the closed form over the strip, with the rest pass(es): within h everywhere
    assert ball_height(y, ys).max() <= H


def test_no_rest_pass_where_nothing_is_left(ctx):
    passes = [_pass_at(ctx, y) for y in (-0.5, 0.0, 0.5)]
    new, info = rest.rest_passes(ctx, passes)
    assert new == [] and info["rounds"] == [
        {
            "islands": 0,
            "max_remaining_mm": pytest.approx(
                ball_height(np.linspace(-W / 2, W / 2, 281), [-0.5, 0.0, 0.5]).max(), abs=2e-3
            ),
        }
    ]


def test_a_round_cuts_the_grid_with_its_new_passes_only(ctx):
    """The coarse heights are a minimum over poses: cutting the earlier heights with
    the new passes alone gives the heights of all the passes."""
    a, b = [_pass_at(ctx, -0.5)], [_pass_at(ctx, 0.5)]
    _, h_all, c_all = rest.remaining_height(ctx, a + b, H)
    cut = rest.Cut(ctx, H)
    cut.add(a)
    before = cut.coarse
    cut.add(b)
    h_inc, c_inc = cut.height(), cut.coarse
    np.testing.assert_allclose(c_inc, c_all, rtol=0, atol=1e-9)
    np.testing.assert_allclose(h_inc, h_all, rtol=0, atol=1e-9)
    assert (before > c_all + 0.01).any()  # the second pass cut something


def _blob(centre, rng, k=5, r=0.2):
    """A small island: k blades around ``centre`` (3,) within r mm."""
    return np.asarray(centre, float) + rng.uniform(-r, r, (k, 3)) * [1, 1, 0]


def test_islands_in_a_row_share_one_rest_pass_and_far_ones_do_not():
    rng = np.random.default_rng(3)
    row = [_blob([2.5 * i, 0.0, 0.0], rng) for i in range(8)]  # 2.5 mm apart, straight
    far = [_blob([0.0, 30.0, 0.0], rng), _blob([40.0, 30.0, 0.0], rng)]
    groups = rest.chains(row + far, join=6.0, straight=1.5)
    assert groups == [list(range(8)), [8], [9]]


def test_a_bent_row_is_cut_in_straight_runs_and_an_l_in_its_two_arms():
    rng = np.random.default_rng(5)
    # an L: 6 islands along X, then 6 along Y from its end
    arm_x = [_blob([2.0 * i, 0.0, 0.0], rng) for i in range(6)]
    arm_y = [_blob([10.0, 2.0 * (i + 1), 0.0], rng) for i in range(6)]
    groups = rest.chains(arm_x + arm_y, join=3.0, straight=1.0)
    assert len(groups) == 2 and sorted(len(g) for g in groups) in ([5, 7], [6, 6])
    # an arc of radius 40 mm over 60°: sagitta ≈ 5.4 mm, so no single straight run
    phi = np.radians(np.linspace(0.0, 60.0, 25))
    arc = [_blob([40 * np.cos(p), 40 * np.sin(p), 0.0], rng, r=0.05) for p in phi]
    groups = rest.chains(arc, join=2.5, straight=0.5)
    assert 1 < len(groups) < len(arc)


def test_chains_partition_the_islands_into_straight_linked_runs():
    """Random scatters (seeded): every island in exactly one group; each group's blades
    within ``straight`` of its principal line; each island of a group within ``join``
    of another of the group (groups of two or more)."""
    rng = np.random.default_rng(8)
    join, straight = 3.0, 0.8
    for _ in range(30):
        n = int(rng.integers(1, 25))
        pts = [
            _blob(rng.uniform(0.0, 20.0, 3) * [1, 1, 0], rng, k=int(rng.integers(1, 6)))
            for _ in range(n)
        ]
        groups = rest.chains(pts, join, straight)
        assert sorted(i for g in groups for i in g) == list(range(n))
        for g in groups:
            if len(g) < 2:
                continue
            q = np.concatenate([pts[i] for i in g])
            d = q - q.mean(axis=0)
            axis = np.linalg.svd(d, full_matrices=False)[2][0]
            assert np.linalg.norm(d - np.outer(d @ axis, axis), axis=1).max() <= straight + 1e-12
            for i in g:
                gap = min(
                    np.min(np.linalg.norm(pts[i][:, None] - pts[j][None], axis=2))
                    for j in g
                    if j != i
                )
                assert gap <= join
