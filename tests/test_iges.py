"""IGES entity 128 reader, tested on files written by the small writer below."""

from __future__ import annotations

import numpy as np
import pytest

from sculptcam.errors import InputError
from sculptcam.geometry import analytic
from sculptcam.geometry.io_iges import count_iges_surfaces, load_iges_surface
from sculptcam.geometry.surface import NurbsSurface, load_surface

# ----------------------------------------------------------------------------- writer


def _h(s: str) -> str:
    return f"{len(s)}H{s}"


def _num(x) -> str:
    return str(x) if isinstance(x, int) else repr(float(x))


def entity_128(surface: NurbsSurface, param_range=None) -> list[str]:
    """Entity 128 parameters (after the type number) in the standard's order."""
    nu, nv = surface.weights.shape
    (u0, u1), (v0, v1) = param_range or surface.domain
    poly = int(np.all(surface.weights == surface.weights.flat[0]))
    out = [nu - 1, nv - 1, surface.degree_u, surface.degree_v, 0, 0, poly, 0, 0]
    out += list(surface.knots_u) + list(surface.knots_v)
    out += [surface.weights[i, j] for j in range(nv) for i in range(nu)]  # first index fastest
    out += [c for j in range(nv) for i in range(nu) for c in surface.control_points[i, j]]
    out += [u0, u1, v0, v1]
    return [_num(x) for x in out]


def write_iges(
    path, entities, *, units_flag=2, units_name="MM", pd=",", rd=";", global_fields=None
):
    """Write a fixed-format IGES file.

    entities : list of (type, params (list of str, after the type), transform D seq or 0)
    """
    lines = []

    def emit(text, letter, seq):
        assert len(text) <= 72
        lines.append(f"{text:<72}{letter}{seq:7d}")

    emit("sculptcam test writer", "S", 1)
    g = global_fields or [
        _h(pd), _h(rd), _h("sculptcam-test"), _h("test.igs"), _h("sculptcam"), _h("0.1"),
        "32", "38", "6", "308", "15", _h("sculptcam-test"), "1.0", str(units_flag),
        _h(units_name), "1", "1.0", _h("20261214.120000"), "1.0E-6", "1000.0", _h("eng"),
        _h("sculptcam"), "11", "0", _h("20261214.120000"),
    ]  # fmt: skip
    gtext = pd.join(g) + rd
    for k in range(0, len(gtext), 72):
        emit(gtext[k : k + 72], "G", k // 72 + 1)
    d_lines, p_lines = [], []
    for n, (etype, params, transform) in enumerate(entities):
        dseq = 2 * n + 1
        tokens = [str(etype), *params]
        chunks, cur = [], ""
        for i, tok in enumerate(tokens):
            piece = tok + (rd if i == len(tokens) - 1 else pd)
            if len(cur) + len(piece) > 64:
                chunks.append(cur)
                cur = ""
            cur += piece
        chunks.append(cur)
        first = len(p_lines) + 1
        for c in chunks:
            p_lines.append(f"{c:<64} {dseq:7d}P{len(p_lines) + 1:7d}")
        d_lines.append(
            f"{etype:8d}{first:8d}{0:8d}{0:8d}{0:8d}{0:8d}{transform:8d}{0:8d}{'00000000':>8}"
            f"D{dseq:7d}"
        )
        d_lines.append(
            f"{etype:8d}{0:8d}{0:8d}{len(chunks):8d}{0:8d}{'':8}{'':8}{'':8}{0:8d}D{dseq + 1:7d}"
        )
    lines += d_lines + p_lines
    ng = (len(gtext) + 71) // 72
    lines.append(f"{f'S{1:7d}G{ng:7d}D{len(d_lines):7d}P{len(p_lines):7d}':<72}T{1:7d}")
    path.write_text("\n".join(lines) + "\n", encoding="latin-1")  # the reader's encoding
    return path


def random_rational(rng):
    ku = np.r_[[-2.0] * 4, -1.3, -1.3, 0.4, [3.5] * 4]
    kv = np.r_[[100.0] * 3, 100.25, [101.0] * 3]
    return NurbsSurface(3, 2, ku, kv, rng.uniform(-40, 40, (7, 4, 3)), rng.uniform(0.5, 2, (7, 4)))


LINE_110 = (110, ["0.0", "0.0", "0.0", "10.0", "0.0", "0.0"], 0)

# ----------------------------------------------------------------------------- tests


def test_round_trip_is_exact(tmp_path):
    s = random_rational(np.random.default_rng(1))
    path = write_iges(tmp_path / "a.igs", [(128, entity_128(s), 0)])
    back = load_surface(path)
    for name in ("knots_u", "knots_v", "control_points", "weights"):
        assert np.array_equal(getattr(back, name), getattr(s, name)), name
    assert (back.degree_u, back.degree_v) == (3, 2)
    u, v = np.meshgrid(np.linspace(-2, 3.5, 7), np.linspace(100, 101, 5), indexing="ij")
    assert np.array_equal(back.evaluate(u, v), s.evaluate(u, v))


def test_index_picks_among_entity_128_in_file_order_and_agrees_with_pyiges(tmp_path, torus_patch):
    import pyiges

    rng = np.random.default_rng(2)
    s0, s1 = random_rational(rng), torus_patch
    path = write_iges(
        tmp_path / "b.iges", [LINE_110, (128, entity_128(s0), 0), (128, entity_128(s1), 0)]
    )
    assert count_iges_surfaces(path) == 2
    got = load_iges_surface(path, 1)
    assert np.array_equal(got.control_points, s1.control_points)
    assert np.array_equal(load_iges_surface(path, 0).weights, s0.weights)
    # an independent reader of the same file (pyiges reads knots, weights and points right)
    ref = pyiges.read(str(path)).bspline_surfaces()
    assert len(ref) == 2
    assert np.array_equal(ref[1].knot1, s1.knots_u) and np.array_equal(ref[1].knot2, s1.knots_v)
    nu, nv = s1.weights.shape
    assert np.array_equal(ref[1].weights, s1.weights.T.ravel())
    assert np.array_equal(
        ref[1].control_points(), s1.control_points.transpose(1, 0, 2).reshape(-1, 3)
    )
    with pytest.raises(InputError) as e:
        load_surface(path, index=2)
    assert str(e.value) == f"{path}: index: out of range: file has 2 entity-128 surfaces, got 2"
    with pytest.raises(InputError, match="index: out of range: file has 0 entity-128 surfaces"):
        load_surface(write_iges(tmp_path / "none.igs", [LINE_110]))


def test_transformation_matrix_is_applied(tmp_path):
    s = analytic.saddle(0.02, 30.0)
    c, si = np.cos(0.3), np.sin(0.3)
    R = np.array([[c, -si, 0], [si, c, 0], [0, 0, 1]])
    T = np.array([5.0, -2.0, 7.5])
    params = [_num(x) for x in np.c_[R, T].ravel()]
    shift = [_num(x) for x in [1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 100.0]]
    # D1: the surface → D3 (rotation + T) → D5 (z += 100)
    path = write_iges(
        tmp_path / "t.igs", [(128, entity_128(s), 3), (124, params, 5), (124, shift, 0)]
    )
    got = load_surface(path)
    expect = s.control_points @ R.T + T + [0, 0, 100.0]
    assert np.allclose(got.control_points, expect, atol=1e-12)
    assert np.allclose(got.evaluate(0.0, 0.0), R @ [0, 0, 0] + T + [0, 0, 100], atol=1e-12)


def test_parameter_sub_range_is_restricted_exactly(tmp_path):
    s = random_rational(np.random.default_rng(3))
    rng_ = ((-1.3, 2.0), (100.1, 101.0))
    path = write_iges(tmp_path / "sub.igs", [(128, entity_128(s, param_range=rng_), 0)])
    got = load_surface(path)
    assert got.domain == rng_
    u = np.random.default_rng(4).uniform(-1.3, 2.0, 50)
    v = np.random.default_rng(5).uniform(100.1, 101.0, 50)
    assert np.allclose(got.evaluate(u, v), s.evaluate(u, v), atol=1e-11, rtol=0)


def test_other_delimiters_and_fortran_exponents(tmp_path):
    s = analytic.cylinder(10.0, 20.0, 100.0)
    params = [p.replace("e", "D") for p in entity_128(s)]
    path = write_iges(tmp_path / "d.igs", [(128, params, 0)], pd="/", rd="!")
    got = load_surface(path)
    assert np.allclose(got.control_points, s.control_points, atol=0)


def _malformed(tmp_path, name, params=None, **kw):
    s = analytic.saddle(0.02, 30.0)
    return write_iges(tmp_path / name, [(128, params or entity_128(s), 0)], **kw)


BAD = [
    # (name, how to build, field, fragment)
    ("short.igs", lambda p: entity_128(analytic.saddle(0.02, 30.0))[:-5],
     "entity128[0] (D1)", "expected 61 parameters for K1=2, K2=2, M1=2, M2=2, got 56"),
    ("zero_w.igs", lambda p: p[:22] + ["0.0"] + p[23:],
     "entity128[0] (D1).weights[1][0]", "must be > 0, got 0"),
    ("knots.igs", lambda p: p[:11] + ["20.0"] + p[12:],
     "entity128[0] (D1).knots_u", "knots must be non-decreasing (index 2: 20.0 > 15.0)"),
    ("unclamped.igs", lambda p: p[:9] + ["-16.0"] + p[10:],
     "entity128[0] (D1).knots_u", "knots must be clamped"),
    ("text.igs", lambda p: p[:32] + ["abc"] + p[33:],
     "entity128[0] (D1).control_points[2]", "expected a number, got 'abc'"),
    ("range.igs", lambda p: p[:-4] + ["-5.0", "25.0"] + p[-2:],
     "entity128[0] (D1).U0 U1 V0 V1", "parameter range [-5.0, 25.0] × [-15.0, 15.0] is not "
     "an increasing range inside the knot domain [-15.0, 15.0] × [-15.0, 15.0]"),
    ("range2.igs", lambda p: p[:-2] + ["5.0", "-5.0"],
     "entity128[0] (D1).U0 U1 V0 V1", "is not an increasing range inside the knot domain"),
    ("degree.igs", lambda p: p[:2] + ["0"] + p[3:], "entity128[0] (D1).M1", "must be >= 1, got 0"),
    # integer fields that are not finite integers (int(inf) / int(nan) used to escape)
    ("k1_huge.igs", lambda p: ["1.0D999"] + p[1:],
     "entity128[0] (D1).K1", "expected an integer, got '1.0D999'"),
    ("k2_inf.igs", lambda p: p[:1] + ["INF"] + p[2:],
     "entity128[0] (D1).K2", "expected an integer, got 'INF'"),
    ("m1_nan.igs", lambda p: p[:2] + ["NAN"] + p[3:],
     "entity128[0] (D1).M1", "expected an integer, got 'NAN'"),
    ("m2_frac.igs", lambda p: p[:3] + ["2.5"] + p[4:],
     "entity128[0] (D1).M2", "expected an integer, got '2.5'"),
    # real fields: overflow, INF/NAN and Python-only spellings are not IGES numbers
    ("knot_huge.igs", lambda p: p[:12] + ["1.0D999"] + p[13:],
     "entity128[0] (D1).knots_u[3]", "expected a finite number, got '1.0D999'"),
    ("w_nan.igs", lambda p: p[:21] + ["NAN"] + p[22:],
     "entity128[0] (D1).weights[0]", "expected a number, got 'NAN'"),
    ("cp_inf.igs", lambda p: p[:31] + ["-Infinity"] + p[32:],
     "entity128[0] (D1).control_points[1]", "expected a number, got '-Infinity'"),
    ("underscore.igs", lambda p: p[:30] + ["1_0"] + p[31:],
     "entity128[0] (D1).control_points[0]", "expected a number, got '1_0'"),
    ("hollerith_digit.igs", lambda p: p[:30] + ["1²Hx"] + p[31:],
     "entity128[0] (D1).control_points[0]", "expected a number, got '1²Hx'"),
    # finite weight and point whose product w·P overflows (evaluation would give NaN)
    ("wp_overflow.igs", lambda p: p[:21] + ["4.0"] + p[22:30] + ["1.0E308"] + p[31:],
     "entity128[0] (D1).control_points[0][0]", "w·P overflows"),
]  # fmt: skip


@pytest.mark.parametrize(("name", "edit", "field", "fragment"), BAD)
def test_malformed_entity_data(tmp_path, name, edit, field, fragment):
    p = entity_128(analytic.saddle(0.02, 30.0))
    path = _malformed(tmp_path, name, edit(p))
    with pytest.raises(InputError) as e:
        load_surface(path)
    assert e.value.file == str(path) and e.value.field == field
    assert fragment in e.value.problem
    assert str(e.value).startswith(f"{path}: {field}: ")


def test_non_finite_transformation_and_global_and_directory_fields(tmp_path):
    s = analytic.saddle(0.02, 30.0)
    eye = ["1.0", "0.0", "0.0", "0.0", "0.0", "1.0", "0.0", "0.0", "0.0", "0.0", "1.0", "0.0"]
    for params, field, fragment in (
        (["INF", *eye[1:]], "D3 transformation: parameter 1", "expected a number, got 'INF'"),
        ([*eye[:3], "1.0D400", *eye[4:]], "D3 transformation: parameter 4",
         "expected a finite number, got '1.0D400'"),
        (["1.0D308", *eye[1:]], "D3 transformation", "overflow"),  # 1e308 × 15 mm → inf
    ):  # fmt: skip
        path = write_iges(tmp_path / "t.igs", [(128, entity_128(s), 3), (124, params, 0)])
        with pytest.raises(InputError) as e:
            load_surface(path)
        assert e.value.field == field and fragment in e.value.problem, str(e.value)
    path = _malformed(tmp_path, "flag.igs", units_flag="1.0D999")
    with pytest.raises(InputError) as e:
        load_surface(path)
    assert e.value.field == "global.units_flag (field 14)"
    assert e.value.problem == "expected an integer, got '1.0D999'"
    good = _malformed(tmp_path, "good.igs").read_text().splitlines()
    for text, fragment in (("NAN", "'NAN'"), ("1.0D999", "'1.0D999'"), ("9" * 5, None)):
        lines = [f"{text:>8}" + ln[8:] if ln[72] == "D" and int(ln[73:]) == 1 else ln
                 for ln in good]  # fmt: skip
        (tmp_path / "dir.igs").write_text("\n".join(lines) + "\n")
        if fragment is None:  # a finite integer type: just not a surface
            assert count_iges_surfaces(tmp_path / "dir.igs") == 0
            continue
        with pytest.raises(InputError) as e:
            load_surface(tmp_path / "dir.igs")
        assert e.value.field.endswith(": entity type")
        assert e.value.problem == f"expected an integer, got {fragment}"
    # a Hollerith count of 5000 digits (int() refuses more than 4300) over many Global lines
    big = [_h(","), _h(";"), "9" * 5000 + "Hx"]
    path = write_iges(tmp_path / "holl.igs", [LINE_110], global_fields=big)
    with pytest.raises(InputError) as e:
        load_surface(path)
    assert e.value.field == "global" and "Hollerith string 999" in e.value.problem


def test_garbage_and_file_level_errors(tmp_path):
    garbage = tmp_path / "garbage.igs"
    garbage.write_text("solid cube\n  facet normal 0 0 1\nendsolid\n")
    with pytest.raises(InputError, match=r"garbage\.igs: line 1: not an IGES fixed-format"):
        load_surface(garbage)
    binary = tmp_path / "bin.igs"
    binary.write_bytes(bytes(range(256)) * 4)
    with pytest.raises(InputError, match=r"bin\.igs: line \d+: not an IGES"):
        load_surface(binary)
    with pytest.raises(InputError, match=r"global\.units_flag \(field 14\): only millimetre"):
        load_surface(_malformed(tmp_path, "inch.igs", units_flag=1, units_name="INCH"))
    assert load_surface(_malformed(tmp_path, "named.igs", units_flag=3)).degree_u == 2
    good = _malformed(tmp_path, "good.igs").read_text().splitlines()
    # truncate the Parameter section: the pointer runs past its end
    cut = [ln for ln in good if ln[72] != "P" or int(ln[73:]) < 2]
    (tmp_path / "cut.igs").write_text("\n".join(cut) + "\n")
    with pytest.raises(InputError, match=r"cut\.igs: D1 parameter data: parameter lines 1\.\.\d"):
        load_surface(tmp_path / "cut.igs")
    # odd directory section
    odd = [ln for ln in good if not (ln[72] == "D" and int(ln[73:]) == 2)]
    (tmp_path / "odd.igs").write_text("\n".join(odd) + "\n")
    with pytest.raises(InputError, match=r"odd\.igs: line \d+: the Directory section"):
        load_surface(tmp_path / "odd.igs")
    # a wrong entity type in the parameter data
    wrong = [ln.replace("128,", "126,", 1) if ln[72] == "P" else ln for ln in good]
    (tmp_path / "wrong.igs").write_text("\n".join(wrong) + "\n")
    with pytest.raises(InputError, match=r"entity type 126 does not match"):
        load_surface(tmp_path / "wrong.igs")
    no_rd = [ln.replace(";", " ") if ln[72] == "P" else ln for ln in good]
    (tmp_path / "nord.igs").write_text("\n".join(no_rd) + "\n")
    with pytest.raises(InputError, match=r"missing record delimiter"):
        load_surface(tmp_path / "nord.igs")
    with pytest.raises(InputError, match=r"nothere\.igs: \(file\): cannot read"):
        load_surface(tmp_path / "nothere.igs")


HOSTILE = ["1.0D999", "INF", "NAN", "-Infinity", "1.0E308", "-1", "0", "99999999", "1.5", "",
           "1_0", "0x10", "2H", "3Hab", "1²Hx", "9" * 400, "1e-320", "-0", ";", ","]  # fmt: skip


def _mutate(lines, rng):
    """One or two random edits of a fixed-format IGES file (list of 80-column lines).

    Mostly a parameter or directory field replaced by a hostile token (where
    the reader's conversions live), else a character, a duplicated, deleted
    or truncated line.
    """
    lines = list(lines)
    for _ in range(int(rng.integers(1, 3))):
        i = int(rng.integers(len(lines)))
        ln = lines[i]
        letter = ln[72] if len(ln) > 72 else ""
        kind = int(rng.integers(8))
        token = HOSTILE[int(rng.integers(len(HOSTILE)))]
        if kind < 5 and letter in ("G", "P"):  # a parameter token
            width = 64 if letter == "P" else 72
            toks = ln[:width].split(",")
            toks[int(rng.integers(len(toks)))] = token
            lines[i] = ",".join(toks)[:width].ljust(width) + ln[width:]
        elif kind < 5 and letter == "D":  # a directory field
            j = 8 * int(rng.integers(9))
            lines[i] = ln[:j] + f"{token[:8]:>8}" + ln[j + 8 :]
        elif kind == 5:  # one character of the data columns
            j = int(rng.integers(72))
            lines[i] = ln[:j] + ",;H0123456789.-+ED ²é\x00"[int(rng.integers(22))] + ln[j + 1 :]
        elif kind == 6 and rng.integers(2):
            lines.insert(i, ln)
        elif kind == 6:
            del lines[i]
        else:
            lines[i] = ln[: int(rng.integers(80))]
    return lines


@pytest.mark.slow
def test_fuzzed_files_give_a_surface_or_an_input_error(tmp_path):
    """Seeded mutations of a valid file (sub-range, transformation): never another exception."""
    s = random_rational(np.random.default_rng(6))
    c, si = np.cos(0.3), np.sin(0.3)
    xform = [_num(x) for x in np.c_[[[c, -si, 0], [si, c, 0], [0, 0, 1]], [1, 2, 3]].ravel()]
    sub = ((-1.3, 2.0), (100.1, 101.0))
    good = write_iges(tmp_path / "good.igs", [LINE_110, (128, entity_128(s, sub), 5),
                                              (124, xform, 0)])  # fmt: skip
    lines = good.read_text(encoding="latin-1").splitlines()
    assert load_surface(good).domain == sub
    rng = np.random.default_rng(20261214)
    outcomes = {"surface": 0, "InputError": 0}
    path = tmp_path / "fuzz.igs"
    for _ in range(400):
        path.write_text("\n".join(_mutate(lines, rng)) + "\n", encoding="latin-1")
        try:
            got = load_surface(path)
        except InputError as exc:
            assert exc.file == str(path) and exc.field and exc.problem
            outcomes["InputError"] += 1
            continue
        U, V = np.meshgrid(*(np.linspace(a, b, 3) for a, b in got.domain), indexing="ij")
        with np.errstate(all="raise"):
            assert np.all(np.isfinite(got.evaluate(U, V)))
        outcomes["surface"] += 1
    assert min(outcomes.values()) >= 20, outcomes  # both outcomes really exercised
