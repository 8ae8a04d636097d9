"""Strip widths of the tilted fillet-end cutter against the offset surface section."""

import numpy as np
import pytest

from sculptcam.geometry.cutter import Cutter, support_points
from sculptcam.toolpath.stripwidth import (
    arclength_to_foot,
    contact_to_tip,
    height_above,
    widths,
    widths_from_polygon,
)

UP = np.array([[0.0, 0.0, 1.0]])
FEED = np.array([[1.0, 0.0, 0.0]])


def axis(lam_deg, theta_deg=0.0):
    lam, th = np.radians(lam_deg), np.radians(theta_deg)
    return np.array([[np.sin(lam) * np.cos(th), np.sin(lam) * np.sin(th), np.cos(lam)]])


@pytest.mark.parametrize("R,h", [(5.0, 0.01), (3.0, 0.05), (6.0, 0.1)])
def test_ball_end_on_plane_closed_form(R, h):
    wl, wr = widths(Cutter(R, R, 30.0), UP, FEED, UP, 0.0, h)
    expected = np.sqrt(2 * R * h - h * h)
    assert wl[0] == pytest.approx(expected, rel=1e-9)
    assert wr[0] == pytest.approx(expected, rel=1e-9)


def test_formula_sheet_ball_widths_flat_convex_concave():
    # FORMULAS.md: R = 5, h = 0.01: 0.63214 flat, 0.56527 convex ρ 20, 0.73012 concave ρ 20
    ball = Cutter(5.0, 5.0, 30.0)
    got = [sum(widths(ball, UP, FEED, UP, k, 0.01))[0] for k in (0.0, -1 / 20, 1 / 20)]
    assert got == pytest.approx([0.63214, 0.56527, 0.73012], abs=2e-5)


def test_fillet_end_untilted_on_plane():
    c = Cutter(6.0, 0.5, 30.0)
    wl, wr = widths(c, UP, FEED, UP, 0.0, 0.1)
    expected = 5.5 + np.sqrt(2 * 0.5 * 0.1 - 0.01)
    # upright is traced at a 1e-6 rad lean (stripwidth.UPRIGHT_TILT): ~R·1e-6 off
    assert wl[0] == pytest.approx(expected, rel=1e-5)
    assert wr[0] == pytest.approx(expected, rel=1e-5)


@pytest.mark.parametrize("rho", [20.0, 40.0, 400.0])
def test_fillet_end_upright_on_a_convex_cylinder_closed_form(rho):
    """Flat bottom on a convex section of radius ρ: the bottom line meets the offset
    circle at x = √(2ρh + h²), arclength ρ·atan(x/ρ) to its foot, while that is on the
    bottom (x ≤ R − r_f); and upright is the limit of a tiny lead toward the feed."""
    c, h = Cutter(6.0, 0.5, 30.0), 0.1
    wl, wr = widths(c, UP, FEED, UP, -1.0 / rho, h)
    x = np.sqrt(2 * rho * h + h * h)
    if x <= 5.5:
        assert wl[0] == pytest.approx(rho * np.arctan(x / rho), rel=1e-5)
    lead = widths(c, UP, FEED, axis(1e-3), -1.0 / rho, h)
    assert wl[0] == pytest.approx(lead[0][0], rel=1e-4) and wr[0] == pytest.approx(wl[0])


@pytest.mark.parametrize("lam", [5.0, 10.0, 20.0])
def test_lead_tilt_matches_second_order_rule(lam):
    c = Cutter(6.0, 0.5, 30.0)
    h = 0.02
    wl, wr = widths(c, UP, FEED, axis(lam), 0.0, h)
    r_eff = 5.5 / np.sin(np.radians(lam)) + 0.5
    assert wl[0] == pytest.approx(wr[0], rel=1e-9)  # no side tilt: symmetric
    assert 2 * wl[0] == pytest.approx(np.sqrt(8 * h * r_eff), rel=0.02)


def test_width_shrinks_with_tilt_and_side_tilt_makes_sides_differ():
    c = Cutter(6.0, 0.5, 30.0)
    w = [widths(c, UP, FEED, axis(lam), 0.0, 0.1)[0][0] for lam in (3.0, 8.0, 15.0)]
    assert w[0] > w[1] > w[2]
    wl, wr = widths(c, UP, FEED, axis(10.0, 30.0), 0.0, 0.1)
    assert abs(wl[0] - wr[0]) > 0.1


def test_fast_outline_agrees_with_polygon_twin():
    """The vectorised bisection against a dense polygon of the same convex outline."""
    c = Cutter(6.0, 0.5, 35.0)
    rng = np.random.default_rng(7)
    for _ in range(6):
        V = axis(rng.uniform(1, 25), rng.uniform(0, 360))
        kappa = rng.uniform(-0.03, 0.03)
        h = rng.uniform(0.01, 0.1)
        psi = np.linspace(0, 2 * np.pi, 20000, endpoint=False)
        x_hat, y_hat = np.array([0.0, 1.0, 0.0]), np.array([0.0, 0.0, 1.0])  # n × f, n
        wdir = np.cos(psi)[:, None] * x_hat + np.sin(psi)[:, None] * y_hat
        tip = contact_to_tip(c, UP, V)
        pts = support_points(c, tip, V, wdir[None])[0]
        poly = np.column_stack([pts @ x_hat, pts @ y_hat])
        wl_p, wr_p = widths_from_polygon(poly, (0.0, 0.0), kappa, h)
        wl, wr = widths(c, UP, FEED, V, kappa, h)
        assert wl[0] == pytest.approx(wl_p, abs=2e-3)
        assert wr[0] == pytest.approx(wr_p, abs=2e-3)


def test_section_helpers():
    # height above the circle of curvature κ through the origin: on the circle it is 0
    k = 0.05
    phi = np.linspace(-1, 1, 7)
    x, y = np.sin(phi) / k, (1 - np.cos(phi)) / k
    assert np.allclose(height_above(x, y, k), 0.0, atol=1e-12)
    assert np.allclose(arclength_to_foot(x, y, k), phi / k)
    assert height_above(0.0, 0.3, k) == pytest.approx(0.3)
    assert height_above(2.0, 0.5, 0.0) == pytest.approx(0.5)


def test_widths_agree_with_the_cutter_silhouette_contract():
    """`geometry.cutter.silhouette` (view = feed, up = normal) through the polygon twin."""
    from sculptcam.geometry.cutter import cl_point, silhouette

    c = Cutter(6.0, 0.5, 35.0)
    rng = np.random.default_rng(21)
    for _ in range(5):
        V = axis(rng.uniform(1, 20), rng.uniform(0, 360))
        kappa, h = rng.uniform(-0.02, 0.02), rng.uniform(0.02, 0.1)
        poly = silhouette(c, V[0], FEED[0], UP[0], n=4096)
        tip = cl_point(c, np.zeros((1, 3)), UP, V)[0]
        x_hat, y_hat = np.cross(UP[0], FEED[0]), UP[0]
        contact = np.array([-tip @ x_hat, -tip @ y_hat])  # the CC point (origin) from the tip
        wl_p, wr_p = widths_from_polygon(poly, contact, kappa, h)
        wl, wr = widths(c, UP, FEED, V, kappa, h)
        assert wl[0] == pytest.approx(wl_p, abs=5e-3)
        assert wr[0] == pytest.approx(wr_p, abs=5e-3)
        # and the CL formula of DESIGN.md §3 is the one the strip code uses
        assert np.allclose(tip, contact_to_tip(c, UP, V)[0], atol=1e-12)
