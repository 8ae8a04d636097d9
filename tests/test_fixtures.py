"""The fixture catalogue (conftest.py) holds what its docstrings say, against closed forms."""

import numpy as np
import pytest
from helpers import random_frames, random_unit, synthetic_amap

from sculptcam.geometry import analytic
from sculptcam.geometry.frames import local_geometry, normal_sign
from sculptcam.geometry.surface import load_surface
from sculptcam.job import load_job


def _grid(s, n=21):
    t = np.linspace(0.0, 1.0, n)
    return s.from_normalized(*np.meshgrid(t, t, indexing="ij"))


def test_plane_and_analytic_surfaces_have_their_documented_domains_and_forms(
    plane, cylinder_trough, sphere_cap, torus_patch, saddle
):
    assert plane.domain == ((0.0, 20.0), (0.0, 10.0))
    assert np.allclose(plane.evaluate(20.0, 10.0), [10, 5, 0]) and normal_sign(plane, "auto") == 1
    g = local_geometry(cylinder_trough, *_grid(cylinder_trough))
    assert cylinder_trough.domain == ((0.0, 40.0), (0.0, 2.0))
    assert np.allclose(np.hypot(g.points[..., 1], g.points[..., 2] - 30.0), 30.0, atol=1e-9)
    assert np.allclose(g.k_max, 1 / 30) and np.allclose(g.k_min, 0.0, atol=1e-12)
    assert sphere_cap.domain == ((0.0, 1.0), (0.0, 4.0))
    g = local_geometry(sphere_cap, *_grid(sphere_cap))
    assert np.allclose(np.linalg.norm(g.points, axis=-1), 20.0, atol=1e-9)
    assert g.points[..., 2].min() == pytest.approx(20.0 * np.cos(np.radians(60)))
    assert torus_patch.domain == ((0.0, 1.0), (0.0, 2.0))
    P = torus_patch.evaluate(*_grid(torus_patch))
    assert np.allclose(np.hypot(np.hypot(P[..., 0], P[..., 1]) - 30.0, P[..., 2]), 8.0)
    assert np.degrees(np.arctan2(P[..., 1], P[..., 0])).max() == pytest.approx(45.0)
    assert saddle.domain == ((-15.0, 15.0), (-15.0, 15.0))
    P = saddle.evaluate(*_grid(saddle))
    assert np.allclose(P[..., 2], 0.01 * (P[..., 0] ** 2 - P[..., 1] ** 2), atol=1e-12)


def test_the_committed_analytic_samples_are_the_analytic_surfaces(analytic_samples):
    made = {  # samples/make_samples.py
        "plane": analytic.plane(100.0, 80.0),
        "cylinder": analytic.cylinder(40.0, 100.0, 120.0),
        "sphere_cap": analytic.sphere_cap(50.0, 60.0),
        "torus_patch": analytic.torus_patch(60.0, 20.0, 90.0, 90.0),
        "saddle": analytic.saddle(0.005, 100.0),
    }
    assert sorted(analytic_samples) == sorted(made)
    for name, s in analytic_samples.items():
        assert np.array_equal(s.control_points, made[name].control_points), name
        assert np.array_equal(s.weights, made[name].weights), name


def test_the_pole_is_a_collapsed_edge_with_the_sphere_s_curvature(pole):
    s, u, v = pole
    assert u.shape == v.shape == (9,) and np.all(u == 0.0)
    g = local_geometry(s, u, v, normal_sign(s, "auto"))
    assert g.degenerate.all()
    assert np.allclose(g.points, [0, 0, 20], atol=1e-12)
    assert np.allclose(g.normals, [0, 0, 1], atol=1e-12)
    assert np.allclose([g.k_max, g.k_min], -1 / 20, rtol=1e-8)


def test_the_collapsed_triangle_edge_is_degenerate_and_flat(collapsed_edge):
    u = np.linspace(0.0, 1.0, 7)
    d = collapsed_edge.derivatives(u, np.ones_like(u))
    assert np.all(d.Su == 0) and np.all(np.linalg.norm(d.Sv, axis=1) > 1)
    edge = local_geometry(collapsed_edge, u, np.ones_like(u))
    assert edge.degenerate.all()
    assert np.allclose(edge.points, [0, 10, 0], atol=0) and np.allclose(edge.normals, [0, 0, 1])
    inside = local_geometry(collapsed_edge, *_grid(collapsed_edge, 9))
    assert inside.degenerate.sum() == 9  # the v = 1 row only
    for g in (edge, inside):
        assert np.all(g.k_max == 0) and np.all(g.k_min == 0)


def test_the_flat_patch_is_flat_however_it_is_parametrised(flat_patch):
    u, v = _grid(flat_patch, 41)
    d = flat_patch.derivatives(u, v)
    assert np.ptp(np.linalg.norm(d.Su, axis=-1)) > 1  # not an affine parametrisation
    assert np.abs(d.Suv).max() > 1e-3
    g = local_geometry(flat_patch, u, v)
    assert not g.degenerate.any() and np.all(g.points[..., 2] == 0)
    assert np.all(g.normals == [0, 0, 1])
    assert np.all(g.k_max == 0) and np.all(g.k_min == 0)


def test_the_umbilic_and_the_flat_point_are_at_the_origin(umbilic_point, flat_point):
    rng = np.random.default_rng(21)
    u, v = rng.uniform(-15, 15, (2, 400))
    P = umbilic_point.evaluate(u, v)
    assert np.allclose(P, np.c_[u, v, 0.01 * (u**2 + v**2)], atol=1e-12)
    g = local_geometry(umbilic_point, np.r_[0.0, u], np.r_[0.0, v])
    gap = g.k_max - g.k_min
    assert g.k_max[0] == pytest.approx(0.02) and gap[0] < 1e-12
    assert gap[1:].min() > 1e-7  # the origin is the only umbilic
    assert np.allclose(g.frames[0], np.eye(3), atol=1e-12)  # umbilic rule: X_L = +X
    P = flat_point.evaluate(u, v)
    assert np.allclose(P, np.c_[u, v, 0.001 * (u**3 - 3 * u * v**2)], atol=1e-10)
    g = local_geometry(flat_point, np.r_[0.0, u], np.r_[0.0, v])
    assert np.allclose(g.normals[0], [0, 0, 1], atol=1e-15)
    assert abs(g.k_max[0]) < 1e-15 and abs(g.k_min[0]) < 1e-15
    assert np.abs(g.k_max[1:] - g.k_min[1:]).min() > 1e-7


def test_the_tiny_job_is_a_small_plane_job(tiny_job):
    job = load_job(tiny_job)
    assert (job.sampling.u, job.sampling.v) == (13, 11) and job.amap.theta_bins == 24
    assert job.output == (tiny_job.parent / "out").resolve()
    s = load_surface(job.surface.file)
    assert np.allclose(s.evaluate(1.0, 1.0), [20, 15, 0])


def test_random_directions_frames_and_the_synthetic_amap():
    rng = np.random.default_rng(22)
    assert np.allclose(np.linalg.norm(random_unit(rng, 50), axis=1), 1.0)
    F = random_frames(rng, 50)
    assert np.allclose(F @ np.swapaxes(F, 1, 2), np.eye(3), atol=1e-12)
    assert np.allclose(np.linalg.det(F), 1.0) and np.all(F[:, 2, 2] > 0)
    amap = synthetic_amap([[0.0, 10.5, np.nan]])
    assert amap.feasible.shape == (1, 3, 91)
    assert amap.feasible[0, 0].all() and not amap.feasible[0, 2].any()
    assert amap.feasible[0, 1].sum() == 90 - 10
