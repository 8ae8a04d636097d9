"""The 3-axis ball-end raster benchmark (benchmarks/bench_raster3.py) against closed forms.

Drop-cutter on a tilted plane (exact), a sphere and a cylinder (exact up to
the mesh's own sag, which bounds the error from one side), single triangles
against a brute-force twin (the vertex, edge and facet cases), the swept
ball's material left between two passes on a plane (the circular cusp), the
chord reduction against its own bounds, and the whole raster on a flat plate
(the step-over search lands on the pass count the flat cusp formula gives).
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

import bench_raster3 as r3  # noqa: E402

R = 6.0


def graph_mesh(f, x, y, radius=R):
    """A `Mesh` of z = f(x, y) on the grid x × y."""
    X, Y = np.meshgrid(x, y, indexing="ij")
    return r3.grid_mesh(np.stack([X, Y, f(X, Y)], axis=-1), radius)


def circumradius(tri):
    """Circumradii of 3D triangles (k, 3, 3)."""
    a = np.linalg.norm(tri[:, 1] - tri[:, 2], axis=1)
    b = np.linalg.norm(tri[:, 0] - tri[:, 2], axis=1)
    c = np.linalg.norm(tri[:, 0] - tri[:, 1], axis=1)
    area2 = np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    return a * b * c / (2.0 * area2)


def test_drop_on_tilted_plane_is_exact():
    a, b, c = 0.3, -0.45, 2.0
    grid = np.linspace(-30.0, 30.0, 31)
    mesh = graph_mesh(lambda X, Y: a * X + b * Y + c, grid, grid)
    rng = np.random.default_rng(1)
    x, y = rng.uniform(-15.0, 15.0, (2, 300))
    tip, inside, cc = mesh.drop(x, y)
    exact = a * x + b * y + c + R * (math.sqrt(1.0 + a * a + b * b) - 1.0)
    assert np.abs(tip - exact).max() < 1e-9
    assert inside.all()
    # the contact lies on the plane, R from the centre along the plane's normal
    n = np.array([-a, -b, 1.0]) / math.sqrt(1.0 + a * a + b * b)
    centre = np.c_[x, y, tip + R]
    assert np.abs(cc - (centre - R * n)).max() < 1e-9


def test_drop_on_sphere_within_the_mesh_sag():
    rs = 30.0
    grid = np.linspace(-18.0, 18.0, 61)
    mesh = graph_mesh(lambda X, Y: np.sqrt(rs * rs - X * X - Y * Y), grid, grid)
    rng = np.random.default_rng(2)
    x, y = rng.uniform(-10.0, 10.0, (2, 300))
    tip, inside, _ = mesh.drop(x, y)
    exact = np.sqrt((rs + R) ** 2 - x * x - y * y) - R
    # the facets lie between the sphere and the one smaller by the sag over their
    # circumcircles, and a ball dropped on a higher surface stops higher
    rho = circumradius(mesh.vertices[mesh.triangles])
    sag = float((rs - np.sqrt(rs * rs - rho * rho)).max())
    assert 0.0 < sag < 0.02
    inner = np.sqrt((rs - sag + R) ** 2 - x * x - y * y) - R
    assert (tip <= exact + 1e-9).all()
    assert (tip >= inner - 1e-9).all()
    assert (exact - tip).max() > 0.1 * (exact - inner).max()  # the mesh is not the sphere
    assert inside.all()


def test_drop_on_cylinder_within_the_mesh_sag():
    rc = 20.0
    x_grid = np.linspace(-20.0, 20.0, 5)  # generators: the facets are exact along them
    angle = np.linspace(-1.0, 1.0, 41)
    y_grid = rc * np.sin(angle)
    mesh = graph_mesh(lambda X, Y: np.sqrt(rc * rc - Y * Y), x_grid, y_grid)
    rng = np.random.default_rng(3)
    x = rng.uniform(-10.0, 10.0, 300)
    y = rng.uniform(-10.0, 10.0, 300)
    tip, _, cc = mesh.drop(x, y)
    exact = np.sqrt((rc + R) ** 2 - y * y) - R
    # the facets (chords between generators) lie between the cylinder and the one
    # smaller by the chords' sag
    sag = rc * (1.0 - math.cos((angle[1] - angle[0]) / 2.0))
    inner = np.sqrt((rc - sag + R) ** 2 - y * y) - R
    assert (tip <= exact + 1e-9).all()
    assert (tip >= inner - 1e-9).all()
    # each contact is on the mesh: on or inside the cylinder, within the sag
    r = np.hypot(cc[:, 1], cc[:, 2])
    assert (r <= rc + 1e-9).all() and (r >= rc - sag - 1e-9).all()


def brute_triangle(tri, x, y, radius, n=120, m=4000):
    """Highest ball centre over dense samples of one triangle: its interior and its edges."""
    s, t = np.meshgrid(np.linspace(0, 1, n), np.linspace(0, 1, n), indexing="ij")
    keep = s + t <= 1.0
    s, t = s[keep], t[keep]
    inner = tri[0] + s[:, None] * (tri[1] - tri[0]) + t[:, None] * (tri[2] - tri[0])
    f = np.linspace(0.0, 1.0, m)[:, None]
    edges = [tri[i] + f * (tri[(i + 1) % 3] - tri[i]) for i in range(3)]
    q = np.concatenate([inner, *edges])
    d2 = (q[:, 0] - x) ** 2 + (q[:, 1] - y) ** 2
    ok = d2 <= radius * radius
    if not ok.any():
        return -np.inf
    return float((q[ok, 2] + np.sqrt(radius * radius - d2[ok])).max())


def test_single_triangles_against_brute_force():
    """Random triangles and queries near them: every case (vertex, edge, facet) is met."""
    rng = np.random.default_rng(4)
    here = np.empty(3)
    for _ in range(60):
        tri = rng.uniform(-5.0, 5.0, (3, 3)) * [1.0, 1.0, 0.6]
        x, y = rng.uniform(-9.0, 9.0, 2)
        got = r3._drop_triangle(x, y, *tri[0], *tri[1], *tri[2], R, -np.inf, here)
        want = brute_triangle(tri, x, y, R)
        if want == -np.inf:
            assert got == -np.inf
            continue
        # the samples lie on the triangle: the exact answer is at least theirs
        assert got >= want - 1e-9
        assert got <= want + 2e-3
        # the contact is on the triangle and R from the centre
        assert abs(np.linalg.norm(here - [x, y, got]) - R) < 1e-9


def test_vertex_and_edge_cases_closed_form():
    """A horizontal triangle at z = 1: beyond a vertex, beside an edge, over the facet."""
    tri = np.array([[0.0, 0.0, 1.0], [10.0, 0.0, 1.0], [0.0, 10.0, 1.0]])
    here = np.empty(3)

    def drop(x, y):
        return r3._drop_triangle(x, y, *tri[0], *tri[1], *tri[2], R, -np.inf, here)

    # beyond the vertex (0, 0) toward (−3, −4): distance 5
    assert drop(-3.0, -4.0) == pytest.approx(1.0 + math.sqrt(R * R - 25.0), abs=1e-12)
    assert np.allclose(here, tri[0])
    # beside the edge y = 0 at distance 4
    assert drop(5.0, -4.0) == pytest.approx(1.0 + math.sqrt(R * R - 16.0), abs=1e-12)
    assert np.allclose(here, [5.0, 0.0, 1.0])
    # over the facet
    assert drop(2.0, 2.0) == pytest.approx(1.0 + R, abs=1e-12)
    # too far from everything
    assert drop(-5.0, -5.0) == -np.inf
    # a sloped edge (0, 0, 0)–(10, 0, 5) seen from y = −3: the circle of radius √(R² − 9)
    # in the edge's vertical plane rests on the line z = x/2
    tri2 = np.array([[0.0, 0.0, 0.0], [10.0, 0.0, 5.0], [0.0, 10.0, -20.0]])
    got = r3._drop_triangle(5.0, -3.0, *tri2[0], *tri2[1], *tri2[2], R, -np.inf, here)
    assert got == pytest.approx(2.5 + math.sqrt(R * R - 9.0) * math.sqrt(1.25), abs=1e-12)


def test_material_left_between_two_passes_on_a_plane():
    s = 2.4
    x = np.linspace(-20.0, 20.0, 41)
    passes = [np.c_[x, np.full_like(x, 0.0), np.zeros_like(x)],
              np.c_[x, np.full_like(x, s), np.zeros_like(x)]]  # fmt: skip
    start = np.concatenate([p[:-1] for p in passes])
    end = np.concatenate([p[1:] for p in passes])
    swept = r3.Swept(start, end, R)
    rng = np.random.default_rng(5)
    py = rng.uniform(0.0, s, 400)
    px = rng.uniform(-10.0, 10.0, 400)
    P = np.c_[px, py, np.zeros_like(px)]
    N = np.tile([0.0, 0.0, 1.0], (400, 1))
    left = swept.left(P, N)
    d = np.minimum(py, s - py)
    assert np.abs(left - (R - np.sqrt(R * R - d * d))).max() < 1e-9
    # a tool 0.01 mm too low gouges the point under it by 0.01 mm
    deep = r3.Swept(start - [0.0, 0.0, 0.01], end - [0.0, 0.0, 0.01], R)
    assert deep.left(np.array([[0.0, 0.0, 0.0]]), N[:1])[0] == pytest.approx(-0.01, abs=1e-12)
    # far from every pass nothing is cut
    assert np.isinf(swept.left(np.array([[0.0, 30.0, 0.0]]), N[:1])[0])


def test_chords_within_bounds_and_maximal():
    """Greedy chords on a convex arc: within both bounds; one sample further breaks one."""
    rho = 40.0
    s = np.linspace(-30.0, 30.0, 601)
    z = np.sqrt(rho * rho - s * s)
    inward, outward = 0.002, 0.02
    keep = r3.reduce_chords(s, z, inward, outward)
    assert keep[0] == 0 and keep[-1] == len(s) - 1

    def worst(i, j):
        f = (s[i + 1 : j] - s[i]) / (s[j] - s[i])
        dev = z[i] + f * (z[j] - z[i]) - z[i + 1 : j]
        return dev.max(initial=0.0), (-dev).max(initial=0.0)

    for i, j in zip(keep[:-1], keep[1:], strict=True):
        above, below = worst(i, j)
        assert above <= outward and below <= inward
        if j + 1 < len(s):
            above, below = worst(i, j + 1)
            assert above > outward or below > inward
    # on a convex arc the chords lie below it: the inward bound sets the spacing
    chord = 2.0 * math.sqrt(2.0 * rho * inward)
    assert np.diff(s[keep])[:-1].max() <= chord + 1e-9


def plate_setup(size=(20.0, 16.0)):
    from sculptcam.geometry.analytic import plane
    from sculptcam.machine.spec import load_machine

    surface = plane(*size)
    setup = r3.Setup(
        surface=surface, domain=((0.0, 1.0), (0.0, 1.0)), sign=1.0, radius=R, scallop=0.1,
        inward=0.002, outward=0.02, feed=2000.0, clearance=20.0, blend=0.002,
        machine=load_machine(ROOT / "configs" / "machines" / "xyzac-trt.yaml"),
        sample=0.1, measure=0.05, low_link=1.5,
    )  # fmt: skip
    S, _, _ = r3.surface_grid(surface, setup.domain, 3, 3)
    setup.mesh = r3.grid_mesh(S, R)
    return setup


def test_plate_raster_step_search_and_links():
    """A 20 × 16 mm plate along X: the flat cusp R − √(R² − (s/2)²) decides the passes.

    Nine passes (s = 2 mm) leave 0.0839 mm, eight (s = 2.286 mm) 0.1098 mm > h.
    """
    setup = plate_setup()
    probe = r3.make_probe(setup, "x")
    out = r3.plan(setup, "x", probe)
    s = 16.0 / 8
    assert out["passes"] == 9
    assert out["step_over_mm"] == pytest.approx(s, abs=1e-4)
    assert out["max_scallop_mm"] == pytest.approx(R - math.sqrt(R * R - (s / 2) ** 2), abs=1e-5)
    trials = {t["passes"]: t["max_scallop_mm"] for t in out["trials"]}
    s8 = 16.0 / 7
    assert trials[8] == pytest.approx(R - math.sqrt(R * R - (s8 / 2) ** 2), abs=1e-4)
    assert out["max_gouge_mm"] < 1e-9
    # straight passes: two points each, the tool centre from edge to edge
    assert out["cl_points"] == 18
    assert out["cl_path_mm"] == pytest.approx(9 * 20.0, abs=1e-4)
    assert out["cc_path_mm"] == pytest.approx(9 * 20.0, abs=1e-4)
    # zig-zag with aligned ends: every link stays down, one step-over long
    assert out["low_links"] == 8 and out["high_links"] == 0
    assert out["link_length_mm"] == pytest.approx(8 * s, abs=1e-4)
    # the controller needs at least the programmed time; X and Y are held to 20 mm/s
    assert out["time_min"] >= out["nominal_time_min"] - 1e-9
    assert out["nominal_cut_time_min"] >= 180.0 / 20.0 / 60.0 - 1e-9


def test_far_link_lifts_to_clearance():
    setup = plate_setup()
    end = np.array([10.0, -8.0, 0.0])
    start = np.array([-10.0, 8.0, 0.0])
    kind, pts, rapid = r3.link(setup, end, start, 2.0)
    assert kind == "high"
    assert pts[1, 2] == pytest.approx(20.0) and pts[2, 2] == pytest.approx(20.0)
    assert np.allclose(pts[-1], start) and pts[-2, 2] == pytest.approx(r3.APPROACH)
    assert rapid.tolist() == [True, True, True, False]
    kind, pts, rapid = r3.link(setup, end, end + [0.0, 2.5, 0.0], 2.0)
    assert kind == "low" and not rapid.any() and np.allclose(pts[:, 2], 0.0)


def test_tilted_plate_cusp_grows_with_the_slope():
    """On z = y·tan α the passes are s / cos α apart along the surface: the cusp follows.

    At the downhill edge the tool centre stops over the edge and touches the
    plate R sin α uphill of it: the edge keeps R (1 − √(1 − tan² α)).
    """
    from sculptcam.geometry.surface import NurbsSurface

    slope = 0.5
    cp = np.array(
        [[[-10.0, -8.0, -8.0 * slope], [-10.0, 8.0, 8.0 * slope]],
         [[10.0, -8.0, -8.0 * slope], [10.0, 8.0, 8.0 * slope]]]
    )  # fmt: skip
    knots = np.array([0.0, 0.0, 1.0, 1.0])
    setup = plate_setup()
    setup.surface = NurbsSurface(1, 1, knots, knots, cp, np.ones((2, 2)))
    setup.mesh = r3.grid_mesh(r3.surface_grid(setup.surface, setup.domain, 3, 3)[0], R)
    probe = r3.make_probe(setup, "x")
    out = r3.plan(setup, "x", probe, count=9)
    assert out["max_scallop_mm"] == pytest.approx(R * (1 - math.sqrt(1 - slope**2)), abs=1e-5)
    assert out["max_scallop_at"][1] == pytest.approx(-8.0, abs=0.01)
    # the links at the uphill edge bend where the ball starts resting on the edge;
    # their chords stay within the inward bound (and the 0.1 mm sampling's sag)
    assert out["max_gouge_mm"] <= setup.inward + 2e-4
    assert out["cl_path_mm"] == pytest.approx(9 * 20.0, abs=1e-4)
    # between the passes, away from the edges: the cusp of passes s / cos α apart
    runs, _, step = r3.plan_passes(setup, "x", 9)
    start, end, _, kind = r3.program(setup, runs, step)
    inner = np.abs(probe.points[:, 1]) < 6.0
    part = r3.Probe(
        probe.points[inner], probe.normals[inner], probe.uv[inner], probe.across, probe.step
    )
    cutting = (kind == "cut") | (kind == "low")
    got = r3.measure(setup, part, start, end, cutting)["max_scallop_mm"]
    half = step * math.sqrt(1.0 + slope * slope) / 2.0
    assert got == pytest.approx(R - math.sqrt(R * R - half * half), abs=1e-5)


def test_pass_search_against_a_linear_scan():
    """The search returns the fewest passes within h, as a scan from 2 upward does."""
    rng = np.random.default_rng(6)
    for _ in range(40):
        span = rng.uniform(20.0, 200.0)
        a, b = rng.uniform(0.0, 0.05), rng.uniform(0.005, 0.06)
        calls = []

        def scallop(n, a=a, b=b, span=span, calls=calls):
            calls.append(n)
            return a + b * (span / (n - 1)) ** 2

        got = r3.search_passes(span, R, 0.1, scallop)
        assert len(calls) < 20
        want = next(n for n in range(2, 100000) if scallop(n) <= 0.1)
        assert got == want
    # a scallop that more passes cannot bring within h: the search stops at its cap
    calls = []
    got = r3.search_passes(100.0, R, 0.1, lambda n: calls.append(n) or 0.2)
    assert got == max(calls) and len(calls) < 20
    assert got == r3.MAX_PASS_FACTOR * (math.ceil(100.0 / (2 * math.sqrt(1.2 - 0.01))) + 1)
