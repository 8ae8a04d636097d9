"""The fixture catalogue: planes, the analytic surfaces, the degenerate cases, small jobs.

Surfaces are exact NURBS (`sculptcam.geometry.analytic`, `helpers`), immutable
(`NurbsSurface` arrays are read-only), so they are built once per session. Each
docstring gives the numbers; test_fixtures.py holds every fixture to its closed form.
Plain helper functions (and the builders behind these fixtures) are in helpers.py.

Tests over ~1.5 s carry the ``slow`` marker (pyproject.toml): ``python -m pytest -q
-m "not slow"`` is the quick loop, ``python -m pytest -q`` runs everything.
"""

from __future__ import annotations

import signal

import numpy as np
import pytest
from helpers import (
    ANALYTIC,
    chair_seat_41,
    collapsed_triangle,
    flat_bicubic,
    monkey_saddle,
    paraboloid,
    write_tiny_job,
)

from sculptcam.geometry import analytic
from sculptcam.geometry.surface import load_surface

# --------------------------------------------------------------------------
# the process's signal handlers


@pytest.fixture(autouse=True)
def signals_left_alone():
    """Every test leaves SIGINT and SIGTERM as it found them: the commands that
    test_faults starts inherit an ignored signal, and a test that changed one would
    change what every later test in the process sees."""
    before = signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)
    yield
    after = signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)
    assert after == before, f"SIGINT, SIGTERM handlers {before} -> {after}"


# --------------------------------------------------------------------------
# planes


@pytest.fixture(scope="session")
def plane():
    """``analytic.plane(20, 10)``: z = 0 over x ∈ [−10, 10], y ∈ [−5, 5]; knot domain
    [0, 20] × [0, 10], ``(u, v) = (x + 10, y + 5)``; normal +Z, κ = 0 (umbilic)."""
    return analytic.plane(20.0, 10.0)


# --------------------------------------------------------------------------
# the analytic surfaces


@pytest.fixture(scope="session")
def cylinder_trough():
    """``analytic.cylinder(30, 40, 120)``: the inside of a cylinder of radius ρ = 30
    with axis y = 0, z = 30 along X, x ∈ [−20, 20], 120° of arc about the bottom
    line; u ∈ [0, 40] along X, v ∈ [0, 2] around. κ_max = 1/30, κ_min = 0."""
    return analytic.cylinder(30.0, 40.0, 120.0)


@pytest.fixture(scope="session")
def sphere_cap():
    """``analytic.sphere_cap(20, 60)``: the outside of the sphere of radius 20 about the
    origin within 60° of the pole (0, 0, 20); u ∈ [0, 1] from the pole (u = 0 is
    the collapsed pole edge), v ∈ [0, 4] around. κ_max = κ_min = −1/20 (umbilic)."""
    return analytic.sphere_cap(20.0, 60.0)


@pytest.fixture(scope="session")
def torus_patch():
    """``analytic.torus_patch(30, 8, 90, 120)``: R = 30, r = 8, φ ∈ [−45°, 45°] (u),
    ψ ∈ [30°, 150°] (v), centred on the top of the tube: convex on the outer
    side, a saddle on the inner side (cos ψ < 0); knot domain [0, 1] × [0, 2]."""
    return analytic.torus_patch(30.0, 8.0, 90.0, 120.0)


@pytest.fixture(scope="session")
def saddle():
    """``analytic.saddle(0.01, 30)``: z = 0.01 (x² − y²) over |x|, |y| ≤ 15, knot
    domain the square itself; κ = ±0.02 at the origin, κ_max > 0 > κ_min everywhere."""
    return analytic.saddle(0.01, 30.0)


@pytest.fixture(scope="session")
def analytic_samples():
    """The committed samples/analytic/*.surface.yaml, loaded: name → NurbsSurface
    (plane, cylinder, sphere_cap, torus_patch, saddle; parameters in
    samples/make_samples.py)."""
    return {
        p.name.removesuffix(".surface.yaml"): load_surface(p)
        for p in sorted(ANALYTIC.glob("*.surface.yaml"))
    }


# --------------------------------------------------------------------------
# degenerate cases


@pytest.fixture(scope="session")
def pole(sphere_cap):
    """The collapsed u = 0 edge of `sphere_cap`: ``(surface, u, v)`` with u = 0 and
    v = 0, 0.5, …, 4 (nine parameter points, all of them the pole (0, 0, 20))."""
    v = np.linspace(0.0, 4.0, 9)
    return sphere_cap, np.zeros_like(v), v


@pytest.fixture(scope="session")
def collapsed_edge():
    """`helpers.collapsed_triangle`: the flat triangle (0, 0), (10, 0), (0, 10) in z = 0,
    a bilinear patch over [0, 1]² whose v = 1 edge is the apex (Su = 0 there)."""
    return collapsed_triangle(10.0)


@pytest.fixture(scope="session")
def flat_patch():
    """`helpers.flat_bicubic`: a rational bicubic lying in z = 0 with a curved
    parametrisation (wobbled net, knots [0, 0.3, 1]): normal +Z, κ = 0 exactly."""
    return flat_bicubic()


@pytest.fixture(scope="session")
def umbilic_point():
    """`helpers.paraboloid(0.01, 30)`: z = 0.01 (x² + y²), |x|, |y| ≤ 15, umbilic at the
    origin (u, v) = (0, 0) with κ_max = κ_min = 0.02."""
    return paraboloid(0.01, 30.0)


@pytest.fixture(scope="session")
def flat_point():
    """`helpers.monkey_saddle(0.001, 30)`: z = 0.001 (x³ − 3xy²), |x|, |y| ≤ 15, a flat
    point (zero slope, κ_max = κ_min = 0) at the origin (u, v) = (0, 0)."""
    return monkey_saddle(0.001, 30.0)


# --------------------------------------------------------------------------
# small jobs


@pytest.fixture(scope="module")
def tiny_job(tmp_path_factory):
    """`helpers.write_tiny_job` in a fresh folder per test module: the path of its
    job.yaml (a 20 × 15 mm plane, 13 × 11 samples, 24 θ bins; output out/)."""
    return write_tiny_job(tmp_path_factory.mktemp("tiny"))


@pytest.fixture(scope="module")
def chair_seat_41_inputs():
    """`helpers.chair_seat_41`, once per test module: (job, samples, A-map inputs) of
    the chair seat on a 41 × 41 grid with 24 θ bins and 3° steps."""
    return chair_seat_41()
