"""Tool-path metrics by hand."""

import numpy as np
import pytest

from sculptcam.toolpath.metrics import KEYS, metrics, pcr, ratios


def test_metrics_by_hand():
    cc = np.array([[0, 0, 0], [3, 4, 0], [6, 8, 0], [0, 10, 0], [0, 12, 0]], float)
    up = np.array([0, 0, 1.0])
    tilt = np.array([np.sin(0.1), 0, np.cos(0.1)])
    axes = np.array([up, up, tilt, up, up])
    cl = cc + np.array([0, 0, 1.0])
    offsets = np.array([0, 3, 5])
    m = metrics(cc, axes, cl, offsets)
    assert set(m) == set(KEYS)
    assert m["passes"] == 2 and m["cc_points"] == 5
    assert m["path_length_mm"] == pytest.approx(5 + 5 + 2)
    assert m["link_length_mm"] == pytest.approx(np.hypot(6, 2))
    dv = 2 * np.sin(0.05)
    assert m["avg_pcr_per_mm"] == pytest.approx(dv / 12)
    assert m["max_pcr_per_mm"] == pytest.approx(dv / 5)
    assert m["max_axis_step_deg"] == pytest.approx(np.degrees(0.1))


def test_constant_posture_path_has_zero_pcr():
    rng = np.random.default_rng(2)
    cc = np.cumsum(rng.uniform(0.1, 1.0, (30, 3)), axis=0)
    axes = np.tile(np.array([0.3, 0.1, 0.9]) / np.linalg.norm([0.3, 0.1, 0.9]), (30, 1))
    m = metrics(cc, axes, cc, np.array([0, 12, 30]))
    assert m["avg_pcr_per_mm"] == 0.0 and m["max_pcr_per_mm"] == 0.0
    assert m["max_axis_step_deg"] == pytest.approx(0.0, abs=1e-6)
    assert np.all(pcr(cc, axes) == 0.0)


def test_ratios():
    a = {k: 2.0 for k in KEYS}
    b = {k: 4.0 for k in KEYS}
    b["link_length_mm"] = 0.0
    r = ratios(a, b)
    assert r["passes"] == 0.5 and r["link_length_mm"] is None


def _normal_path(surface, uv):
    """CC points and unit normals (V = n, the axis that follows the surface) along uv."""
    from sculptcam.geometry.frames import local_geometry

    g = local_geometry(surface, uv[:, 0], uv[:, 1])
    return g.points, g.normals


def _floor_and_pcr(surface, uv):
    from sculptcam.toolpath.metrics import normal_turn_floor

    cc, n = _normal_path(surface, uv)
    m = metrics(cc, n, cc, np.array([0, len(uv)]))
    return normal_turn_floor(surface, uv, cc, np.array([0, len(uv)])), m["avg_pcr_per_mm"]


def test_normal_turn_floor_on_a_cylinder_is_zero_and_a_path_along_the_axis_meets_it():
    from sculptcam.geometry import analytic

    cyl = analytic.cylinder(20.0, 40.0, 120.0)
    (u0, u1), (v0, v1) = cyl.domain
    vm = 0.5 * (v0 + v1)
    along = np.column_stack([np.linspace(u0, u1, 81), np.full(81, vm)])
    floor, p = _floor_and_pcr(cyl, along)
    assert floor == pytest.approx(0.0, abs=1e-9) and p == pytest.approx(0.0, abs=1e-9)
    around = np.column_stack([np.full(81, 0.5 * (u0 + u1)), np.linspace(v0, v1, 81)])
    floor, p = _floor_and_pcr(cyl, around)
    # κ_min = 0 everywhere: the floor stays 0 while a path around the arc turns at 1/ρ
    assert floor == pytest.approx(0.0, abs=1e-9)
    assert p == pytest.approx(1 / 20.0, rel=1e-3)


def test_normal_turn_floor_on_a_sphere_is_one_over_rho():
    from sculptcam.geometry import analytic

    cap = analytic.sphere_cap(30.0, 60.0)
    (u0, u1), (v0, v1) = cap.domain
    meridian = np.column_stack([np.linspace(u0 + 0.1 * (u1 - u0), u1, 101), np.full(101, 0.3)])
    floor, p = _floor_and_pcr(cap, meridian)
    assert floor == pytest.approx(1 / 30.0, rel=1e-9)
    assert p == pytest.approx(1 / 30.0, rel=1e-3)


def test_no_path_on_a_saddle_turns_the_normal_slower_than_the_floor():
    """Random smooth paths, seeded, fine steps: Σ|Δn| ≥ floor · length; the line y = 0
    runs along the smaller |κ| there, so its PCR equals the floor."""
    from sculptcam.geometry import analytic

    sad = analytic.saddle(0.01, 60.0)
    rng = np.random.default_rng(41)
    for _ in range(12):
        start = rng.uniform(-20.0, 20.0, 2)
        heading = rng.uniform(0.0, 2 * np.pi) + np.cumsum(rng.normal(0.0, 0.02, 400))
        uv = start + np.cumsum(0.1 * np.column_stack([np.cos(heading), np.sin(heading)]), axis=0)
        inside = np.all(np.abs(uv) <= 29.0, axis=1)
        uv = uv[: len(uv) if inside.all() else int(np.argmin(inside))]  # up to where it leaves
        assert len(uv) >= 50
        floor, p = _floor_and_pcr(sad, uv)
        assert floor > 0.0
        assert p >= floor * (1 - 1e-4)
    line = np.column_stack([np.linspace(-25.0, 25.0, 501), np.zeros(501)])
    floor, p = _floor_and_pcr(sad, line)
    assert p == pytest.approx(floor, rel=1e-4)
