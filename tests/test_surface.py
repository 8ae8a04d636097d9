"""NurbsSurface: evaluation against geomdl, domain handling, file round trips and validation."""

from __future__ import annotations

import json

import numpy as np
import pytest
from geomdl import NURBS

from sculptcam.errors import InputError
from sculptcam.geometry import analytic
from sculptcam.geometry.surface import NurbsSurface, SurfaceFieldError, load_surface, save_surface


def random_knots(rng, degree, n_ctrl, lo, hi, repeat=True):
    """Clamped knots on [lo, hi], non-uniform, with one interior knot repeated (if room)."""
    n_int = n_ctrl - degree - 1
    interior = np.sort(rng.uniform(lo, hi, n_int))
    if repeat and n_int >= 2 and degree >= 2:
        interior[1] = interior[0]  # multiplicity 2 (≤ degree)
    interior = np.sort(interior)
    return np.r_[[lo] * (degree + 1), interior, [hi] * (degree + 1)]


def random_surface(rng, p=3, q=2, nu=7, nv=6, dom=((-3.0, 5.5), (10.0, 12.5))):
    ku = random_knots(rng, p, nu, *dom[0])
    kv = random_knots(rng, q, nv, *dom[1])
    cp = rng.uniform(-50, 50, (nu, nv, 3))
    w = rng.uniform(0.3, 3.0, (nu, nv))
    return NurbsSurface(p, q, ku, kv, cp, w)


def to_geomdl(s: NurbsSurface) -> NURBS.Surface:
    """geomdl twin. We feed ``ctrlptsw``: homogeneous (w·x, w·y, w·z, w), v fastest."""
    g = NURBS.Surface(normalize_kv=False)
    g.degree_u, g.degree_v = s.degree_u, s.degree_v
    nu, nv = s.weights.shape
    g.ctrlpts_size_u, g.ctrlpts_size_v = nu, nv
    g.ctrlptsw = [
        [*(s.control_points[i, j] * s.weights[i, j]), s.weights[i, j]]
        for i in range(nu)
        for j in range(nv)
    ]
    g.knotvector_u = list(s.knots_u)
    g.knotvector_v = list(s.knots_v)
    return g


def test_derivatives_match_geomdl_on_random_rational_surfaces():
    rng = np.random.default_rng(20261214)
    for trial in range(4):
        s = random_surface(rng, p=3 - trial % 2, q=2 + trial % 2)
        assert np.unique(s.knots_u[s.degree_u + 1 : -s.degree_u - 1]).size < (
            s.knots_u.size - 2 * (s.degree_u + 1)
        )  # a repeated interior knot is really there
        g = to_geomdl(s)
        (u0, u1), (v0, v1) = s.domain
        uu = np.r_[rng.uniform(u0, u1, 12), u0, u1]
        vv = np.r_[rng.uniform(v0, v1, 12), v1, v0]
        d = s.derivatives(uu, vv)
        for k, (u, v) in enumerate(zip(uu, vv, strict=True)):
            skl = np.array(g.derivatives(float(u), float(v), order=2), dtype=float)
            ours = {
                (0, 0): d.S, (1, 0): d.Su, (0, 1): d.Sv,
                (2, 0): d.Suu, (1, 1): d.Suv, (0, 2): d.Svv,
            }  # fmt: skip
            for (i, j), arr in ours.items():
                ref = skl[i, j]
                scale = max(1.0, np.abs(ref).max())
                assert np.abs(arr[k] - ref).max() <= 1e-9 * scale, (trial, k, i, j)
        assert np.allclose(s.evaluate(uu, vv), d.S, rtol=0, atol=1e-12)


def test_derivatives_exactly_at_repeated_interior_knots_are_right_sided_like_geomdl():
    # u: degree 2, knot 0.4 twice (C0: Su jumps); v: degree 3, knot 2.5 twice (C1: Svv jumps)
    rng = np.random.default_rng(9)
    ku = np.r_[[0.0] * 3, 0.4, 0.4, 0.7, [1.0] * 3]
    kv = np.r_[[2.0] * 4, 2.5, 2.5, [3.0] * 4]
    s = NurbsSurface(2, 3, ku, kv, rng.uniform(-10, 10, (6, 6, 3)), rng.uniform(0.5, 2, (6, 6)))
    g = to_geomdl(s)
    for u, v in ((0.4, 2.5), (0.4, 2.8), (0.15, 2.5)):
        d = s.derivatives(u, v)
        skl = np.array(g.derivatives(u, v, order=2), dtype=float)
        for (i, j), arr in {(0, 0): d.S, (1, 0): d.Su, (0, 1): d.Sv, (2, 0): d.Suu,
                            (1, 1): d.Suv, (0, 2): d.Svv}.items():  # fmt: skip
            assert np.abs(arr - skl[i, j]).max() <= 1e-12 * max(1.0, np.abs(skl[i, j]).max())
    # and that side is the limit from above (larger parameter), not from below
    h = 1e-7
    d, S = s.derivatives(0.4, 2.5), s.evaluate(0.4, 2.5)
    right_u = (s.evaluate(0.4 + h, 2.5) - S) / h
    left_u = (S - s.evaluate(0.4 - h, 2.5)) / h
    right_vv = (s.derivatives(0.4, 2.5 + h).Sv - d.Sv) / h
    left_vv = (d.Sv - s.derivatives(0.4, 2.5 - h).Sv) / h
    for ours, right, left in ((d.Su, right_u, left_u), (d.Svv, right_vv, left_vv)):
        scale = np.abs(ours).max()
        assert np.abs(ours - right).max() <= 1e-5 * scale
        assert np.abs(ours - left).max() > 0.1 * scale  # the jump is real


def test_polynomial_surface_matches_geomdl_bspline():
    from geomdl import BSpline

    rng = np.random.default_rng(7)
    s = random_surface(rng, p=2, q=3, nu=5, nv=6, dom=((0.0, 1.0), (-2.0, -1.0)))
    s = NurbsSurface(s.degree_u, s.degree_v, s.knots_u, s.knots_v, s.control_points,
                     np.ones(s.weights.shape))  # fmt: skip
    g = BSpline.Surface(normalize_kv=False)
    g.degree_u, g.degree_v = 2, 3
    g.ctrlpts_size_u, g.ctrlpts_size_v = 5, 6
    g.ctrlpts = s.control_points.reshape(-1, 3).tolist()  # v fastest
    g.knotvector_u, g.knotvector_v = list(s.knots_u), list(s.knots_v)
    u, v = 0.37, -1.21
    skl = np.array(g.derivatives(u, v, order=2))
    d = s.derivatives(u, v)
    for (i, j), arr in {(0, 0): d.S, (1, 0): d.Su, (0, 1): d.Sv, (2, 0): d.Suu,
                        (1, 1): d.Suv, (0, 2): d.Svv}.items():  # fmt: skip
        assert np.allclose(arr, skl[i, j], rtol=1e-11, atol=1e-9)


def test_broadcast_shapes_and_normalized_round_trip():
    rng = np.random.default_rng(3)
    s = random_surface(rng)
    s_, t_ = np.meshgrid(np.linspace(0, 1, 4), np.linspace(0, 1, 5), indexing="ij")
    u, v = s.from_normalized(s_, t_)
    assert s.evaluate(u, v).shape == (4, 5, 3)
    assert s.derivatives(u[:, :1], v[:1, :]).Suv.shape == (4, 5, 3)
    assert s.evaluate(u[0, 0], v[0, 0]).shape == (3,)
    back = s.to_normalized(u, v)
    assert np.allclose(back[0], s_, atol=1e-15) and np.allclose(back[1], t_, atol=1e-15)
    assert s.domain == ((-3.0, 5.5), (10.0, 12.5))


def test_outside_domain_raises_and_slack_clamps():
    s = random_surface(np.random.default_rng(4))
    (u0, u1), (v0, v1) = s.domain
    with pytest.raises(ValueError, match="outside the knot domain"):
        s.evaluate(u1 + 1e-6, v0)
    with pytest.raises(ValueError, match="outside the knot domain"):
        s.derivatives(u0, np.array([v0, v0 - 1e-3]))
    with pytest.raises(ValueError, match="outside"):
        s.evaluate(np.nan, v0)
    inside = s.evaluate(u1, v1)
    assert np.array_equal(s.evaluate(u1 + 1e-13 * (u1 - u0), v1 + 1e-14), inside)
    assert np.all(np.isfinite(inside))


def test_out_of_domain_messages_print_plain_numbers():
    s = analytic.plane(10.0, 20.0)  # domain [0, 10] × [0, 20]
    with pytest.raises(ValueError) as e:
        s.evaluate(10.000001, 0.0)
    assert str(e.value) == "u = 10.000001 is outside the knot domain [0.0, 10.0]"
    with pytest.raises(ValueError) as e:
        s.derivatives(np.array([1.0, 2.0]), np.float64(-0.5))
    assert str(e.value) == "v = -0.5 is outside the knot domain [0.0, 20.0]"
    with pytest.raises(ValueError) as e:
        s.restricted((np.float64(-1.0), 5), (0, 1))
    assert str(e.value) == (
        "u range [-1.0, 5.0] is not an increasing range inside the knot domain [0.0, 10.0]"
    )


def test_in_domain_agrees_with_what_evaluation_accepts():
    s = random_surface(np.random.default_rng(8))  # domain (-3, 5.5) × (10, 12.5)
    (u0, u1), (v0, v1) = s.domain
    su, sv = 1e-12 * 8.5, 1e-12 * 12.5  # DOMAIN_SLACK × max(width, |lo|, |hi|)
    u = np.array([u0 - 2 * su, u0 - 0.5 * su, u0, 1.0, u1, u1 + 0.5 * su, u1 + 2 * su, np.nan])
    v = np.array([v0 - 2 * sv, v0 - 0.5 * sv, v0, 11.0, v1, v1 + 0.5 * sv, v1 + 2 * sv, 11.0])
    U, V = np.meshgrid(u, v, indexing="ij")
    inside = s.in_domain(U, V)
    assert inside.shape == U.shape and inside.dtype == bool
    for a, b, ok in zip(U.ravel(), V.ravel(), inside.ravel(), strict=True):
        try:
            s.evaluate(a, b)
            accepted = True
        except ValueError:
            accepted = False
        assert accepted == ok, (a, b)
    assert inside.sum() == 5 * 6 and s.in_domain(1.0, 11.0) and not s.in_domain(u1 + 1e-9, 11.0)


def test_surface_is_immutable():
    s = analytic.plane(10, 20)
    with pytest.raises(ValueError):
        s.control_points[0, 0, 0] = 1.0


def test_yaml_round_trip_is_exact(tmp_path):
    rng = np.random.default_rng(5)
    s = random_surface(rng)
    # awkward floats: tiny, huge, many digits
    cp = s.control_points.copy()
    cp[0, 0] = [1e-05, 1.2345678901234567e17, -0.1]
    s = NurbsSurface(s.degree_u, s.degree_v, s.knots_u, s.knots_v, cp, s.weights)
    path = tmp_path / "s.yaml"
    save_surface(path, s)
    back = load_surface(path)
    for name in ("knots_u", "knots_v", "control_points", "weights"):
        assert np.array_equal(getattr(back, name), getattr(s, name)), name
    assert (back.degree_u, back.degree_v) == (s.degree_u, s.degree_v)
    save_surface(tmp_path / "t.yaml", back)
    assert (tmp_path / "t.yaml").read_bytes() == path.read_bytes()


def _mapping(**overrides):
    m = {
        "type": "nurbs",
        "degree_u": 1,
        "degree_v": 2,
        "knots_u": [0, 0, 0.5, 1, 1],
        "knots_v": [0, 0, 0, 1, 1, 1],
        "control_points": [[[i, j, 0.1 * i * j] for j in range(3)] for i in range(3)],
        "weights": [[1, 1, 1], [1, 2, 1], [1, 1, 1]],
        "units": "mm",
    }
    m.update(overrides)
    return {k: v for k, v in m.items() if v is not None}


def test_json_and_multi_surface_yaml(tmp_path):
    p = tmp_path / "s.json"
    p.write_text(json.dumps(_mapping()))
    s = load_surface(p)
    assert s.weights[1, 1] == 2 and s.domain == ((0.0, 1.0), (0.0, 1.0))
    import yaml

    q = tmp_path / "multi.yml"
    q.write_text(yaml.safe_dump({"surfaces": [_mapping(), _mapping(degree_u=2,
                 knots_u=[0, 0, 0, 1, 1, 1])]}))  # fmt: skip
    assert load_surface(q, index=1).degree_u == 2
    assert load_surface(q, index=0).degree_u == 1
    with pytest.raises(InputError) as e:
        load_surface(q, index=2)
    assert str(e.value) == f"{q}: index: out of range: file has 2 surfaces, got 2"
    w = tmp_path / "noweights.yaml"
    w.write_text(yaml.safe_dump(_mapping(weights=None, units=None, type=None)))
    assert np.array_equal(load_surface(w).weights, np.ones((3, 3)))


CP_3x3 = [[[i, j, 0] for j in range(3)] for i in range(3)]

BAD_FILES = [
    # (mapping overrides, field, message fragment)
    (dict(knots_u=[0, 0, 0.6, 0.5, 1]), "knots_u",
     "knots must be non-decreasing (index 2: 0.6 > 0.5)"),
    (dict(control_points=[[[i, j, 0] for j in range(3)] for i in range(4)]), "control_points",
     "expected 3 × 3 points for degree_u 1, degree_v 2, 5 knots_u and 6 knots_v"),
    (dict(weights=[[1, 1, 1], [1, 1, 1], [1, 0, 1]]), "weights[2][1]", "must be > 0, got 0"),
    (dict(weights=[[1, 1, 1], [1, -2.5, 1], [1, 1, 1]]), "weights[1][1]",
     "must be > 0, got -2.5"),
    (dict(knots_v=[0, 0, 0.1, 1, 1, 1]), "knots_v", "knots must be clamped"),
    (dict(knots_u=[0, 0, 0.5, 1, 2]), "knots_u", "knots must be clamped"),
    (dict(control_points=[[[i, j] for j in range(3)] for i in range(3)]),
     "control_points[0][0]", "expected [x, y, z], got 2 numbers"),
    (dict(control_points=[[[0, 0, 0]] * 3, [[0, 0, 0]] * 2, [[0, 0, 0]] * 3]),
     "control_points[1]", "expected 3 entries like control_points[0], got 2"),
    # ragged points across rows (rows of equal length, points of unequal length)
    (dict(control_points=[[[0, 0, 0], [1, 0, 0], [2, 0, 0]], [[0, 1], [1, 1], [2, 1]],
                          [[0, 2, 0], [1, 2, 0], [2, 2, 0]]]),
     "control_points[1][0]", "expected [x, y, z], got 2 numbers"),
    (dict(control_points=[[[0, 0, 0], [1, 0, 0], [2, 0, 0]], [[0, 1, 0], [1, 1, 0], [2, 1, 0]],
                          [[0, 2, 0], [1, 2, 0], [2, 2, 0, 7]]]),
     "control_points[2][2]", "expected [x, y, z], got 4 numbers"),
    (dict(control_points=[[[0, 0, 0]] * 3, [[0, 0, 0], [0, 0], [0, 0]], [[0, 0, 0]] * 3]),
     "control_points[1][1]", "expected [x, y, z], got 2 numbers"),
    (dict(control_points=[[[0, 0, 0]] * 3, [[0, 0, 0]] * 3, [[0, 0, 0], [0, 0, float("inf")],
                          [0, 0, 0]]]), "control_points[2][1][2]", "must be finite, got inf"),
    (dict(control_points=[[[0, 0, 0]] * 3, [[0, 0, 0]] * 3, [[0, 0, 0], 5, [0, 0, 0]]]),
     "control_points[2][1]", "expected a list, got 5"),
    (dict(weights=[[1, 1, 1], [1, 1], [1, 1, 1]]), "weights[1]",
     "expected 3 entries like weights[0], got 2"),
    (dict(weights=[[1, 1, 1], [1, [1], 1], [1, 1, 1]]), "weights[1][1]",
     "expected a number, got [1]"),
    (dict(weights=[[1, 1, 1], [1, 1, float("nan")], [1, 1, 1]]), "weights[1][2]",
     "must be finite, got nan"),
    (dict(weights=[[1, 1], [1, 1], [1, 1]]), "weights", "expected 3 × 3 like control_points"),
    (dict(control_points=[[[i, j, 0] for j in range(3)] for i in range(2)]
          + [[[2, 0, 0], [2, 1, 1e308], [2, 2, 0]]], weights=[[1, 1, 1], [1, 1, 1], [1, 4, 1]]),
     "control_points[2][1]", "w·P overflows (weight 4.0 × point [2.0, 1.0, 1e+308])"),
    (dict(weights=[[1, 1, 1], [1, "x", 1], [1, 1, 1]]), "weights[1][1]",
     "expected a number, got 'x'"),
    (dict(knots_u=None), "knots_u", "missing"),
    (dict(control_points=None), "control_points", "missing"),
    (dict(degree_u=0, knots_u=[0, 1, 1], control_points=CP_3x3), "degree_u",
     "must be >= 1, got 0"),
    (dict(degree_v=2.5), "degree_v", "expected an integer, got 2.5"),
    (dict(units="inch"), "units", "must be 'mm', got 'inch'"),
    (dict(type="mesh"), "type", "expected 'nurbs', got 'mesh'"),
    (dict(knot_u=[0, 1]), "knot_u", "unknown field"),
    (dict(knots_v=[0, 0, 0, 0.5, 0.5, 0.5, 1, 1, 1],
          control_points=[[[i, j, 0] for j in range(6)] for i in range(3)],
          weights=None), "knots_v", "interior knot 0.5 has multiplicity 3 > degree 2"),
    (dict(knots_u=[0, 0, float("nan"), 1, 1]), "knots_u[2]", "must be finite, got nan"),
]  # fmt: skip


@pytest.mark.parametrize(("overrides", "field", "fragment"), BAD_FILES)
def test_validation_errors_name_file_and_field(tmp_path, overrides, field, fragment):
    import yaml

    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(_mapping(**overrides)))
    with pytest.raises(InputError) as e:
        load_surface(path)
    assert e.value.file == str(path)
    assert e.value.field == field
    assert fragment in e.value.problem
    assert str(e.value).startswith(f"{path}: {field}: ")
    assert e.value.exit_code == 2


def test_file_level_errors(tmp_path):
    bad_yaml = tmp_path / "bad.yaml"
    bad_yaml.write_text("degree_u: [1\n")
    with pytest.raises(InputError, match=r"bad\.yaml: line \d+: not valid YAML"):
        load_surface(bad_yaml)
    bad_json = tmp_path / "bad.json"
    bad_json.write_text("{")
    with pytest.raises(InputError, match=r"bad\.json: line 1: not valid JSON"):
        load_surface(bad_json)
    not_map = tmp_path / "list.yaml"
    not_map.write_text("- 1\n- 2\n")
    with pytest.raises(InputError, match=r"list\.yaml: \(surface\): expected a mapping"):
        load_surface(not_map)
    with pytest.raises(InputError, match=r"x\.stl: \(file\): unknown surface file type"):
        load_surface(tmp_path / "x.stl")
    with pytest.raises(InputError, match=r"missing\.yaml: \(file\): cannot read"):
        load_surface(tmp_path / "missing.yaml")
    import yaml

    multi = tmp_path / "multi.yaml"
    multi.write_text(yaml.safe_dump({"surfaces": [_mapping(), _mapping(weights=[[1, 1]])]}))
    with pytest.raises(InputError) as e:
        load_surface(multi, 1)
    assert e.value.field == "surfaces[1].weights"


def test_libyaml_reads_a_surface_file_as_the_pure_python_parser_does(tmp_path, monkeypatch):
    """The fast parser gives the same mapping; a bad file gets the pure parser's line."""
    from pathlib import Path

    import yaml

    from sculptcam import yamlsafe

    seat = (
        Path(__file__).resolve().parents[1] / "samples" / "chair_seat" / "chair_seat.surface.yaml"
    )
    text = seat.read_text(encoding="utf-8")
    assert yamlsafe.load_yaml(seat, text) == yaml.safe_load(text)
    bad = "degree_u: [1\n"
    with pytest.raises(yaml.YAMLError) as pure:
        yaml.safe_load(bad)
    with pytest.raises(InputError) as fast:
        yamlsafe.load_yaml("bad.yaml", bad)
    assert fast.value.field == f"line {pure.value.problem_mark.line + 1}"
    assert pure.value.problem in fast.value.problem
    # Without libyaml the pure parser reads it, to the same surface.
    fast_surface = load_surface(seat)
    monkeypatch.setattr(yamlsafe, "CBoundedLoader", None)
    slow_surface = load_surface(seat)
    np.testing.assert_array_equal(fast_surface.control_points, slow_surface.control_points)
    np.testing.assert_array_equal(fast_surface.weights, slow_surface.weights)
    np.testing.assert_array_equal(fast_surface.knots_u, slow_surface.knots_u)


def test_constructor_raises_field_errors():
    with pytest.raises(SurfaceFieldError, match="knots_u: knots must be non-decreasing"):
        NurbsSurface(1, 1, np.array([0, 0, 2, 1, 1.0]), np.array([0, 0, 1, 1.0]),
                     np.zeros((3, 2, 3)), np.ones((3, 2)))  # fmt: skip
    with pytest.raises(ValueError, match="control_points"):
        NurbsSurface(1, 1, np.array([0, 0, 1, 1.0]), np.array([0, 0, 1, 1.0]),
                     np.zeros((2, 2, 2)), np.ones((2, 2)))  # fmt: skip
    # ragged or non-numeric nested lists passed straight to the constructor
    k = [0, 0, 1, 1]
    ragged = [[[0, 0, 0], [1, 0, 0]], [[0, 1], [1, 1]]]
    for args, field in (
        ((k, k, ragged, None), "control_points"),
        ((k, k, [[["a", 0, 0]] * 2] * 2, None), "control_points"),
        ((k, k, np.zeros((2, 2, 3)), [[1, 1], [1]]), "weights"),
        (([0, [0], 1, 1], k, np.zeros((2, 2, 3)), None), "knots_u"),
    ):
        with pytest.raises(SurfaceFieldError) as e:
            NurbsSurface(1, 1, *args)
        assert e.value.field == field and "ragged or non-numeric" in e.value.problem


def test_analytic_surfaces_lie_on_their_surfaces():
    rng = np.random.default_rng(11)

    def params(s, n=400):
        (u0, u1), (v0, v1) = s.domain
        return rng.uniform(u0, u1, n), rng.uniform(v0, v1, n)

    P = analytic.cylinder(10.0, 50.0, 200.0).evaluate(*params(analytic.cylinder(10, 50, 200)))
    assert np.allclose(np.hypot(P[:, 1], P[:, 2] - 10.0), 10.0, atol=1e-12, rtol=0)
    assert P[:, 2].max() > 10.0  # 200° reaches above the axis
    s = analytic.sphere_cap(20.0, 70.0)
    P = s.evaluate(*params(s))
    assert np.allclose(np.linalg.norm(P, axis=1), 20.0, atol=1e-12, rtol=0)
    assert P[:, 2].min() >= 20.0 * np.cos(np.radians(70.0)) - 1e-12
    s = analytic.torus_patch(30.0, 8.0, 120.0, 250.0)
    P = s.evaluate(*params(s))
    assert np.allclose(np.hypot(np.hypot(P[:, 0], P[:, 1]) - 30.0, P[:, 2]), 8.0, atol=1e-12)
    s = analytic.saddle(0.02, 40.0)
    u, v = params(s)
    assert np.allclose(s.evaluate(u, v), np.stack([u, v, 0.02 * (u**2 - v**2)], -1), atol=1e-12)
    assert s.domain == ((-20.0, 20.0), (-20.0, 20.0))
    s = analytic.plane(10.0, 20.0)
    assert np.allclose(s.evaluate(10.0, 0.0), [5.0, -10.0, 0.0])


def test_restricted_is_the_same_surface_on_the_sub_domain():
    rng = np.random.default_rng(9)
    s = random_surface(rng)
    (u0, u1), (v0, v1) = s.domain
    interior_knot = float(s.knots_u[s.degree_u + 1])  # restricting at an existing knot
    ranges = [
        ((-1.0, 4.0), (10.5, 12.0)),
        ((u0, 1.0), (11.0, v1)),
        ((interior_knot, u1), (v0, v1)),
        (tuple(np.sort(rng.uniform(u0, u1, 2))), tuple(np.sort(rng.uniform(v0, v1, 2)))),
    ]
    for ur, vr in ranges:
        r = s.restricted(ur, vr)
        assert r.domain == (tuple(map(float, ur)), tuple(map(float, vr)))
        u = np.r_[rng.uniform(*ur, 60), ur]
        v = np.r_[rng.uniform(*vr, 60), vr]
        a, b = r.derivatives(u, v), s.derivatives(u, v)
        scale = np.abs(s.control_points).max()
        assert np.allclose(a.S, b.S, atol=1e-12 * scale, rtol=0)
        assert np.allclose(a.Suv, b.Suv, atol=1e-9 * scale, rtol=1e-9)
    whole = s.restricted(*s.domain)
    assert np.array_equal(whole.control_points, s.control_points)
    with pytest.raises(ValueError, match="u range"):
        s.restricted((2.0, 1.0), (v0, v1))
    with pytest.raises(ValueError, match="v range"):
        s.restricted((u0, u1), (v0, v1 + 1))


DATA = __import__("pathlib").Path(__file__).parent / "data"


@pytest.mark.parametrize(
    ("name", "make"),
    [
        ("cylinder_trough.yaml", lambda: analytic.cylinder(10.0, 40.0, 120.0)),
        ("saddle.yaml", lambda: analytic.saddle(0.01, 40.0)),
    ],
)
def test_golden_surface_files(tmp_path, name, make):
    """save_surface output compared whole with the checked-in fixture, and read back exactly."""
    out = tmp_path / name
    save_surface(out, make())
    assert out.read_text() == (DATA / name).read_text()
    back, ref = load_surface(DATA / name), make()
    assert np.array_equal(back.control_points, ref.control_points)
    assert np.array_equal(back.weights, ref.weights)


def test_first_derivatives_agree_with_derivatives():
    s = random_surface(np.random.default_rng(12))
    (u0, u1), (v0, v1) = s.domain
    u, v = np.linspace(u0, u1, 9), np.linspace(v0, v1, 9)
    S, Su, Sv = s.first_derivatives(u, v)
    d = s.derivatives(u, v)
    assert np.array_equal(S, d.S) and np.array_equal(Su, d.Su) and np.array_equal(Sv, d.Sv)
    with pytest.raises(ValueError, match="v = "):
        s.first_derivatives(u0, v1 + 1.0)
