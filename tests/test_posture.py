"""Posture along a cutting direction (§4.1): the A-map rule and its interpolation."""

import numpy as np
import pytest
from helpers import synthetic_amap

from sculptcam.geometry import analytic
from sculptcam.sampling import sample_surface
from sculptcam.toolpath.posture import (
    _feasible_at,
    _feasible_one,
    _nearest_feasible_bins,
    axes_at,
    beta_of,
    continuous_axes,
    feasible_cell_axes,
    posture_field,
    sample_axes,
    sample_postures,
    tangent_from_beta,
)


@pytest.fixture(scope="module")
def plane_samples(plane):
    return sample_surface(plane, ((0, 1), (0, 1)), 21, 11)


def test_upright_only_where_no_tilt_is_feasible(plane_samples):
    """λ = 0 feasible everywhere: the rule leans the first λ step (1°) toward the
    cutting direction, except where λ = 0 is the only feasible posture."""
    amap = synthetic_amap(np.zeros((plane_samples.m, 72)))
    amap.feasible[3, :, 1:] = False  # sample 3: upright only
    field = posture_field(plane_samples, amap)
    beta = 0.3
    d = np.tile([np.cos(beta), np.sin(beta), 0.0], (plane_samples.m, 1))
    V = sample_axes(field, np.arange(plane_samples.m), d)
    l = np.radians(1.0)
    lean = [np.sin(l) * np.cos(beta), np.sin(l) * np.sin(beta), np.cos(l)]
    assert np.allclose(np.delete(V, 3, axis=0), lean)
    assert np.allclose(V[3], plane_samples.normals[3])
    assert not field.usable[0, :, 0].any() and field.usable[3, :, 0].all()


def test_small_tilts_keep_their_side_on_a_curved_surface():
    """On a sphere, neighbours' normals differ by ~1° while λ_min is 0° or 1°: the
    blend (tilt vectors in the point's own frame) keeps every tilt toward the cutting
    direction, so the tip (CL, upright points leaning toward the feed) moves smoothly
    along a pass (it jumps R − r_f to the other side wherever the tilt flips)."""
    from sculptcam.geometry.cutter import Cutter, cl_point

    surf = analytic.sphere_cap(60.0, 60.0)
    (u0, u1), (v0, v1) = surf.domain
    dom = ((u0 + 0.3 * (u1 - u0), u0 + 0.9 * (u1 - u0)), (v0, v0 + 0.1 * (v1 - v0)))
    smp = sample_surface(surf, dom, 41, 41)
    lm = np.where(np.random.default_rng(2).random((smp.m, 72)) < 0.5, 0.0, 1.0)
    field = posture_field(smp, synthetic_amap(lm))
    # the pass: a line of a finer grid, off the coarse samples
    fine = sample_surface(surf, (dom[0], (dom[1][0] + 0.013, dom[1][1] - 0.011)), 197, 3)
    pick = np.arange(1, fine.m, 3)  # u-major: the middle v of each u
    P, n = fine.points[pick], fine.normals[pick]
    feed = np.gradient(P, axis=0)
    feed = unit_rows(feed - np.sum(feed * n, axis=1, keepdims=True) * n)
    V = axes_at(field, P, feed, normals=n)
    lam = np.degrees(np.arccos(np.clip(np.sum(V * n, axis=1), -1, 1)))
    assert lam.min() > 0.0 and lam.max() < 1.0 + 1e-9
    side = V - np.sum(V * n, axis=1, keepdims=True) * n
    assert np.all(np.sum(side * feed, axis=1) > 0.99 * np.linalg.norm(side, axis=1))
    tips = cl_point(Cutter(6.0, 0.5, 35.0), P, n, V, lean=feed)
    step_cc = np.linalg.norm(np.diff(P, axis=0), axis=1)
    assert np.max(np.linalg.norm(np.diff(tips, axis=0), axis=1) - step_cc) < 0.2


def unit_rows(a):
    return a / np.linalg.norm(a, axis=1, keepdims=True)


def test_tilt_leans_toward_the_cutting_direction(plane_samples):
    lam = 10.0
    field = posture_field(plane_samples, synthetic_amap(np.full((plane_samples.m, 72), lam)))
    for beta in np.radians([0.0, 37.0, 200.0]):
        d = np.array([[np.cos(beta), np.sin(beta), 0.0]])
        V = sample_axes(field, np.array([5]), d)[0]
        l = np.radians(lam)
        assert np.allclose(V, [np.sin(l) * np.cos(beta), np.sin(l) * np.sin(beta), np.cos(l)])


def test_lambda_is_interpolated_between_bins_and_nearest_feasible_bin_used():
    surf = analytic.plane(4.0, 4.0)
    smp = sample_surface(surf, ((0, 1), (0, 1)), 3, 3)
    lm = np.full((smp.m, 8), np.nan)  # 45° bins
    lm[:, 0], lm[:, 1] = 4.0, 8.0  # feasible at θ = 0° and 45° only
    field = posture_field(smp, synthetic_amap(lm))
    frames = smp.frames
    # direction at 22.5° (between the two feasible bins): θ kept, λ = 6°
    d = np.cos(np.radians(22.5)) * frames[0, 0] + np.sin(np.radians(22.5)) * frames[0, 1]
    lam, th = sample_postures(field, np.array([0]), d[None])
    assert np.degrees(lam[0]) == pytest.approx(6.0)
    assert np.degrees(th[0]) == pytest.approx(22.5)
    # direction at 120°: nearest feasible bin is 45° (75° away; 0° is 120° away)
    d = np.cos(np.radians(120)) * frames[0, 0] + np.sin(np.radians(120)) * frames[0, 1]
    lam, th = sample_postures(field, np.array([0]), d[None])
    assert np.degrees(th[0]) == pytest.approx(45.0)
    assert np.degrees(lam[0]) == pytest.approx(8.0)


def test_nearest_feasible_bins_against_brute_force():
    rng = np.random.default_rng(3)
    ok = rng.random((50, 24)) < 0.2
    ok[:, 0] |= ~ok.any(axis=1)
    got = _nearest_feasible_bins(ok)
    k = ok.shape[1]
    for i in range(ok.shape[0]):
        feas = np.flatnonzero(ok[i])
        for j in range(k):
            dist = np.minimum((feas - j) % k, (j - feas) % k)
            assert dist.min() == min((got[i, j] - j) % k, (j - got[i, j]) % k)
            assert ok[i, got[i, j]]


def test_interpolated_axis_is_inverse_distance_blend(plane_samples):
    """axes_at against a naive loop over the 12 neighbours."""
    rng = np.random.default_rng(11)
    lm = rng.uniform(0.0, 12.0, (plane_samples.m, 1)).repeat(72, axis=1)
    amap = synthetic_amap(lm, lam_step=0.5)
    amap.feasible[:] = True  # every blend is accessible: no safety fallback here
    field = posture_field(plane_samples, amap)
    P = np.array([[1.3, -0.7, 0.0], [-4.2, 2.1, 0.0]])
    d = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    got = axes_at(field, P, d)
    for p, dd, g in zip(P, d, got, strict=True):
        dist = np.linalg.norm(plane_samples.points - p, axis=1)
        near = np.argsort(dist)[:12]
        V = sample_axes(field, near, np.tile(dd, (12, 1)))
        w = 1.0 / dist[near]
        # on a plane every frame is the same: the tilt vector is V's (x, y) scaled
        # by λ / sin λ, and the blend is their weighted mean
        lam = np.arccos(V[:, 2])
        tilt = V[:, :2] * (lam / np.sin(lam))[:, None]
        t = (w[:, None] * tilt).sum(axis=0) / w.sum()
        lb = np.linalg.norm(t)
        ref = np.array([np.sin(lb) * t[0] / lb, np.sin(lb) * t[1] / lb, np.cos(lb)])
        assert np.allclose(g, ref, atol=1e-12)
    # at a sample point the interpolation returns that sample's own posture
    i = 17
    at = axes_at(field, plane_samples.points[i : i + 1], d[:1])
    assert np.allclose(at, sample_axes(field, np.array([i]), d[:1]))


def test_empty_amap_point_is_refused(plane_samples):
    from sculptcam.errors import UnsafeError

    lm = np.zeros((plane_samples.m, 72))
    lm[7] = np.nan
    with pytest.raises(UnsafeError, match="empty A-map"):
        posture_field(plane_samples, synthetic_amap(lm))


def test_tangent_from_beta_keeps_the_xy_angle():
    rng = np.random.default_rng(5)
    n = rng.normal(size=(20, 3))
    n[:, 2] = np.abs(n[:, 2]) + 0.3
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    beta = rng.uniform(0, 2 * np.pi, 20)
    t = tangent_from_beta(n, beta)
    assert np.allclose(np.sum(t * n, axis=1), 0.0, atol=1e-12)
    assert np.allclose(np.linalg.norm(t, axis=1), 1.0)
    assert np.allclose(np.cos(beta_of(t) - beta), 1.0)


def test_blend_outside_the_nearest_amap_falls_back_to_its_posture(plane_samples):
    lm = np.zeros((plane_samples.m, 72))
    lm[plane_samples.points[:, 0] > 0.5] = 30.0  # a step in λ_min across x = 0.5
    field = posture_field(plane_samples, synthetic_amap(lm))
    P = np.array([[1.2, 0.3, 0.0]])  # nearest sample has λ_min = 30°, blend is lower
    d = np.array([[0.0, 1.0, 0.0]])
    V, nearest = axes_at(field, P, d, return_nearest=True)
    assert np.allclose(V, sample_axes(field, nearest, d))
    assert np.degrees(np.arccos(V[0, 2])) == pytest.approx(30.0)


def _two_window_field(plane_samples):
    """Feasible θ windows, λ ≥ 30°: A = 50°…130° everywhere; B = 300°…340° only for x > 0.

    Feeding along +X (θ = 0) the nearest feasible bin is 50° (A) for x < 0 and
    340° (B) beyond; between the two the band through θ = 0 is blocked (and no
    λ < 30° is feasible), so the rule's axis flips across it by ~45°.
    """
    th = np.arange(72) * 5.0
    lm = np.full((plane_samples.m, 72), np.nan)
    lm[:, (th >= 50) & (th <= 130)] = 30.0
    right = plane_samples.points[:, 0] > 0.0
    lm[np.ix_(right, (th >= 300) & (th <= 340))] = 30.0
    return posture_field(plane_samples, synthetic_amap(lm))


def _steps_deg(V):
    return np.degrees(np.arccos(np.clip(np.sum(V[1:] * V[:-1], axis=1), -1.0, 1.0)))


def test_rule_flips_across_a_blocked_band_but_the_pass_stays_continuous(plane_samples):
    field = _two_window_field(plane_samples)
    x = np.linspace(-9.0, 9.0, 37)
    P = np.column_stack([x, np.full_like(x, 0.3), np.zeros_like(x)])
    d = np.tile([1.0, 0.0, 0.0], (len(x), 1))
    rule, nearest = axes_at(field, P, d, return_nearest=True)
    assert _steps_deg(rule).max() > 30.0  # the rule alone jumps across the band
    V = continuous_axes(field, nearest, rule)
    assert _steps_deg(V).max() < 5.0 + 1e-6
    assert np.allclose(np.linalg.norm(V, axis=1), 1.0)
    assert _feasible_at(field, nearest, V).all()
    # every replaced axis is an exact feasible cell of its nearest sample's A-map
    changed = np.flatnonzero(np.any(np.abs(V - rule) > 1e-12, axis=1))
    assert changed.size > 0
    for i in changed:
        cells = feasible_cell_axes(field, int(nearest[i]))
        assert np.min(np.linalg.norm(cells - V[i], axis=1)) < 1e-12
    # where the rule does not jump it is kept
    assert np.allclose(V[: np.flatnonzero(x > 0)[0]], rule[: np.flatnonzero(x > 0)[0]])


def _island_field(plane_samples, gap: bool):
    """λ ≥ 40° feasible for x < 0; beyond, λ ≥ 2° (with ``gap``: only 2…6° and ≥ 40°)."""
    lam = np.arange(0.0, 90.0 + 1e-9, 1.0)
    right = plane_samples.points[:, 0] > 0.0
    lm = np.where(right, 2.0, 40.0)[:, None] * np.ones((1, 72))
    amap = synthetic_amap(lm)
    if gap:
        amap.feasible[np.ix_(right, np.arange(72), np.flatnonzero((lam > 6) & (lam < 40)))] = False
    return posture_field(plane_samples, amap)


def _tilts_deg(V):
    return np.degrees(np.arccos(np.clip(V[:, 2], -1.0, 1.0)))  # plane: normal +Z


@pytest.mark.parametrize("gap", [False, True])
def test_a_lean_the_rule_has_left_ramps_down_or_jumps_back(plane_samples, gap):
    """Leaving ground where only steep leans are feasible: with a feasible ramp the
    axis comes down at most 5° per point; where the leans between are blocked it does
    not stay 38° steeper than the rule (narrow strips) but jumps back to the rule."""
    field = _island_field(plane_samples, gap)
    x = np.linspace(-9.0, 9.0, 37)
    P = np.column_stack([x, np.full_like(x, 0.3), np.zeros_like(x)])
    d = np.tile([1.0, 0.0, 0.0], (len(x), 1))
    rule, nearest = axes_at(field, P, d, return_nearest=True)
    V = continuous_axes(field, nearest, rule)
    assert _feasible_at(field, nearest, V).all()
    tilt, far = _tilts_deg(V), x > 2.0
    assert np.all(tilt[x < -1.0] >= 40.0 - 1e-9)
    if gap:
        assert np.all(tilt[far] <= 6.0 + 1e-9)  # back on the rule's side
        assert np.count_nonzero(_steps_deg(V) > 5.0 + 1e-6) == 1  # one jump
    else:
        assert _steps_deg(V).max() < 5.0 + 1e-6
        assert np.allclose(V[-5:], rule[-5:])  # down on the rule by the end


def test_continuity_keeps_a_smooth_rule_unchanged(plane_samples):
    field = posture_field(plane_samples, synthetic_amap(np.full((plane_samples.m, 72), 10.0)))
    t = np.linspace(0.0, 1.5, 30)
    P = np.column_stack([6 * np.cos(t) - 3, 3 * np.sin(t) - 1.5, np.zeros_like(t)])
    d = np.column_stack([-np.sin(t), np.cos(t), np.zeros_like(t)])
    rule, nearest = axes_at(field, P, d, return_nearest=True)
    assert np.array_equal(continuous_axes(field, nearest, rule), rule)


def test_pass_geometry_axes_are_continuous(plane_samples, plane):
    from sculptcam.geometry.cutter import Cutter
    from sculptcam.toolpath.plan import PlanContext, pass_geometry
    from sculptcam.toolpath.surfwalk import Patch

    field = _two_window_field(plane_samples)
    ctx = PlanContext(
        patch=Patch(plane, np.array([[0.0, 20.0], [0.0, 10.0]]), 1.0),
        field=field,
        cutter=Cutter(radius=3.0, corner_radius=1.0, length=30.0),
        profile=0.01,
        scallop=0.01,
    )
    uv = np.column_stack([np.linspace(1.0, 19.0, 37), np.full(37, 5.3)])
    g = pass_geometry(ctx, uv)
    assert _steps_deg(g["axis"]).max() < 5.0 + 1e-6
    _, nearest = field.tree.query(g["cc"])
    assert _feasible_at(field, nearest, g["axis"]).all()


def test_feasible_at_needs_both_lambda_cells_either_side(plane_samples):
    """λ_min = 1° (λ = 0 blocked): 0.2° is not accessible although it is within a cell
    of a feasible one; 1.5° (between the feasible 1° and 2° cells) is; so is 1° itself."""
    field = posture_field(plane_samples, synthetic_amap(np.ones((plane_samples.m, 72))))
    F = plane_samples.frames[:1]
    idx = np.zeros(4, dtype=int)
    lam = np.radians([0.2, 1.0, 1.5, 0.0])
    th = np.radians([12.5, 12.5, 12.5, 0.0])
    V = np.column_stack([np.sin(lam) * np.cos(th), np.sin(lam) * np.sin(th), np.cos(lam)]) @ F[0]
    assert _feasible_at(field, idx, V).tolist() == [False, True, True, False]


def test_feasible_at_needs_both_theta_bins_either_side(plane_samples):
    """Bin 20 (100°) feasible, bin 21 (105°) not: held to both θ bins, 104° is not
    accessible (under the chair seat's arch such a posture sat 0.8 mm inside the
    arch), 100° is."""
    lm = np.full((plane_samples.m, 72), np.nan)
    lm[:, 20] = 30.0
    field = posture_field(plane_samples, synthetic_amap(lm))
    F = plane_samples.frames[0]
    lam, th = np.radians([40.0, 40.0, 40.0]), np.radians([104.0, 100.0, 97.0])
    V = np.column_stack([np.sin(lam) * np.cos(th), np.sin(lam) * np.sin(th), np.cos(lam)]) @ F
    idx = np.zeros(3, dtype=int)
    assert _feasible_one(field, idx, V, strict_theta=True).tolist() == [False, True, False]
    # the planners' check (one sample) takes either bin; the written postures' (the
    # samples around, here twice the same) both
    assert _feasible_at(field, idx, V).tolist() == [True, True, True]
    assert _feasible_at(field, np.c_[idx, idx], V).tolist() == [False, True, False]
