"""The S-map (§4.2): PCR estimates along directions, on analytic surfaces."""

import numpy as np
import pytest
from helpers import synthetic_amap

from sculptcam.geometry import analytic
from sculptcam.sampling import sample_surface
from sculptcam.toolpath.posture import posture_field
from sculptcam.toolpath.smap import SMap, neighbourhood_radius, smap_at


def test_constant_posture_on_a_plane_has_zero_pcr():
    surf = analytic.plane(30.0, 30.0)
    smp = sample_surface(surf, ((0, 1), (0, 1)), 31, 31)
    field = posture_field(smp, synthetic_amap(np.full((smp.m, 72), 0.0)))
    sm = smap_at(field, smp.points[480], smp.normals[480], 3.0)
    assert sm.beta.size > 8
    assert np.allclose(sm.pcr, 0.0, atol=1e-12)


def test_cylinder_pcr_is_zero_along_the_axis_and_one_over_rho_around():
    """With V = n on a cylinder of radius ρ, |ΔV| / |ΔP| = 1/ρ between points of one
    circle and 0 along a ruling: the S-map's minimum is along ±X, its maximum ≈ 1/ρ."""
    rho = 40.0
    surf = analytic.cylinder(rho, 60.0, 90.0)
    smp = sample_surface(surf, ((0, 1), (0, 1)), 61, 63)
    field = posture_field(smp, synthetic_amap(np.zeros((smp.m, 72))))
    i = 30 * 63 + 31
    sm = smap_at(field, smp.points[i], smp.normals[i], 6.0)
    best_beta, best = sm.best()
    worst_beta, worst = sm.worst()
    assert best == pytest.approx(0.0, abs=1e-9)
    assert min(abs(np.sin(best_beta)), abs(np.sin(best_beta - np.pi))) < 0.05
    assert worst == pytest.approx(1.0 / rho, rel=0.02)
    assert abs(np.sin(worst_beta)) > 0.95
    assert float(sm.along(np.pi / 2)) == pytest.approx(1.0 / rho, rel=0.05)


def test_neighbourhood_radius_rule():
    assert neighbourhood_radius(0.01, -0.2, 6.0) == pytest.approx(5.0)
    assert neighbourhood_radius(0.0, 0.0, 6.0) == pytest.approx(12.0)
    assert neighbourhood_radius(0.05, 0.01, 6.0) == pytest.approx(12.0)


def test_interpolation_between_nearest_nodes_is_periodic():
    sm = SMap(np.radians([10.0, 100.0, 350.0]), np.array([1.0, 2.0, 3.0]), 1.0)
    assert float(sm.along(np.radians(55.0))) == pytest.approx(1.5)
    assert float(sm.along(np.radians(0.0))) == pytest.approx(2.0)  # halfway 350 → 10
    assert sm.best() == (pytest.approx(np.radians(10.0)), 1.0)
    assert sm.worst()[1] == 3.0
    # within ±90° of 200°: nodes 350° is 150° away, 100° is 100° away → an end of the window
    b, p = sm.best(center=np.radians(200.0))
    assert np.degrees(b) == pytest.approx(110.0) and p == pytest.approx(float(sm.along(b)))
