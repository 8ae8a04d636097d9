"""IGES reader for entity 128 (rational B-spline surface) and entity 144 (trimmed surface).

A small reader of the fixed-format (80-column) IGES sections of our own:
`pyiges` 0.3 reads the knots, weights and control points of entity 128 but
misreads its parameter range (``v1`` comes from the entity type number, and
``u0`` from the wrong position) and has no error reporting, so it is not
used here.

What is read
------------
- Global section: parameter and record delimiters (fields 1, 2) and the
  model units (fields 14, 15). Only millimetre files are accepted (flag 2, or
  flag 3 with name ``MM``); anything else — including a missing flag, which
  IGES defines as inches — is an `InputError`, never a silent rescale.
- Directory entries: entity type, parameter pointer and line count, and the
  transformation matrix pointer. An entity 128 with a transformation (entity
  124, chains followed) gets it applied to its control points, so the surface
  is in the file's model (part) frame.
- Parameter data of entity 128: K1, K2, M1, M2, PROP1–5, knots S and T,
  weights and control points (first index fastest, as in the standard),
  U0 U1 V0 V1. Trailing associativity/property pointers are ignored.
  ``index`` counts entity-128 entries in directory order, whatever their
  status (a base surface of a trimmed surface counts too).
- A face's base surface (below) with an unclamped (periodic-form) knot
  vector, as OpenCascade writes closed surfaces, is clamped at its domain ends
  (``knots[degree]``, ``knots[-degree-1]``) by knot insertion, exactly; a
  surface picked by ``index`` must be clamped.
- The parameter range U0..U1 × V0..V1 must lie inside the knot domain; when
  it is a strict sub-range (beyond 1e-9 of the domain's size) the surface is
  restricted to it exactly by knot insertion (`NurbsSurface.restricted`), so
  the returned knot domain is always the IGES parameter range.

Numbers are read in IGES syntax only (ASCII digits, optional ``E``/``D``
exponent) and must be finite: ``INF``, ``NAN``, ``1.0D999`` or Python-only
spellings (``1_0``) are errors, and an integer field takes a real only when
it is integral (``2.0``). A transformation or a ``weight · point`` product
that overflows is an error too.

Faces
-----
`load_iges_face` reads the file's faces, numbered in directory order: every
entity 144 (trimmed surface), and every entity 128 that no 144 or 142 stands
on. A 144's base surface must be an entity 128 (read as above); its loops are
the parameter-space curves (BPTR) of its 142 curves on surface: entities 110
(line), 100 (circular arc, as exact rational quadratics), 126 (rational
B-spline curve, restricted to its V0..V1) and 102 (composite of those), each
with its transformation. N1 = 0 makes the surface's parameter rectangle the
outer loop. A loop that does not close in parameter space, a 142 without a
parameter-space curve, or a base surface of another type is an error.

`occ_iges_faces` gives the same faces, in the same numbering, as OpenCascade
reads them (its IGES reader transfers each face's entity on its own), for
tessellating them as check surfaces (`check_surfaces`).

Every problem is an `InputError` naming the file and the field, for entity
data ``entity128[i] (D<seq>).<field>`` and ``entity144[i] (D<seq>).<field>``.
"""

from __future__ import annotations

import math
import re
from functools import lru_cache
from pathlib import Path

import numpy as np

from sculptcam.errors import ArgumentError, InputError
from sculptcam.geometry.faces import CadFace, TrimCurve, TrimLoop, fit_domain
from sculptcam.geometry.surface import NurbsSurface, SurfaceFieldError, _num, _restrict_axis

_MM_FLAG = 2
# IGES numbers, ASCII only: Python's int()/float() also take "1_0", "inf", "nan", "²"
_INTEGER = re.compile(r"[+-]?[0-9]+")
_REAL = re.compile(r"[+-]?([0-9]+\.?[0-9]*|\.[0-9]+)([EeDd][+-]?[0-9]+)?")
_MAX_DIGITS = 300  # longer integers (int() refuses > 4300 digits) are no IGES count


class _Hollerith(str):
    """A Hollerith string parameter (``nH...``)."""


def _split_params(text: str, pd: str, rd: str, where: str, file) -> list[str]:
    """Split free-format parameter text up to the record delimiter."""
    out: list[str] = []
    field = ""
    i, n = 0, len(text)
    while i < n:
        c = text[i]
        if c == pd or c == rd:
            out.append(field if isinstance(field, _Hollerith) else field.strip())
            field = ""
            i += 1
            if c == rd:
                return out
            continue
        count = field.strip()
        if c in "Hh" and not isinstance(field, _Hollerith) and _INTEGER.fullmatch(count):
            if count[0] in "+-" or len(count) > _MAX_DIGITS or int(count) > n - i - 1:
                raise InputError(
                    f"Hollerith string {count[:20]}{'...' if len(count) > 20 else ''}H "
                    "runs past the end",
                    file,
                    where,
                )
            k = int(count)
            field = _Hollerith(text[i + 1 : i + 1 + k])
            i += 1 + k
            continue
        if isinstance(field, _Hollerith):
            if c.isspace():
                i += 1
                continue
            raise InputError(f"unexpected {c!r} after Hollerith string {field!r}", file, where)
        field += c
        i += 1
    raise InputError(f"missing record delimiter {rd!r}", file, where)


def _delimiters(g: str, file) -> tuple[str, str]:
    """Parameter and record delimiters from the start of the Global section."""
    bad = InputError(
        "cannot read the parameter/record delimiters at the start of the Global section",
        file,
        "global",
    )
    if g.startswith("1H"):
        pd, pos = g[2:3], 3
    elif g.startswith(","):
        pd, pos = ",", 0  # field 1 empty: the default ',' ends it
    else:
        raise bad
    if not pd or g[pos : pos + 1] != pd:
        raise bad
    pos += 1
    if g.startswith("1H", pos) and len(g) > pos + 2:
        return pd, g[pos + 2]
    if g[pos : pos + 1] in (pd, ";"):
        return pd, ";"
    raise bad


def _records(path: Path):
    try:
        text = path.read_text(encoding="latin-1")
    except OSError as exc:
        raise InputError(f"cannot read: {exc}", path, "(file)") from exc
    sections = {"S": [], "G": [], "D": [], "P": [], "T": []}
    for no, raw in enumerate(text.splitlines(), start=1):
        line = raw.rstrip("\r\n")
        if not line.strip():
            continue
        if len(line) >= 73 and line[72] == "C":
            raise InputError("compressed IGES is not supported", path, f"line {no}")
        if len(line) < 73 or line[72] not in sections:
            got = repr(line[72]) if len(line) >= 73 else f"a {len(line)}-character line"
            raise InputError(
                "not an IGES fixed-format record: expected the section letter "
                f"(S, G, D, P or T) in column 73, got {got}",
                path,
                f"line {no}",
            )
        sections[line[72]].append((no, line.ljust(80)))
    if not sections["G"] or not sections["D"]:
        raise InputError("not an IGES file: no Global or Directory section", path, "(file)")
    return sections


def _int(token: str, file, where: str, default: int | None = None) -> int:
    """An integer parameter; a real with an integral value (``2.0``, ``2.0D0``) is accepted."""
    t = token.strip()
    if not t:
        if default is not None:
            return default
        raise InputError("missing (empty parameter)", file, where)
    if _INTEGER.fullmatch(t) and len(t) <= _MAX_DIGITS:
        return int(t)
    if _REAL.fullmatch(t):
        f = float(t.replace("D", "E").replace("d", "e"))
        if math.isfinite(f) and f.is_integer():
            return int(f)
    raise InputError(f"expected an integer, got {t!r}", file, where)


def _float(token: str, file, where: str) -> float:
    """A real parameter: finite, IGES syntax (``D`` exponents allowed)."""
    t = token.strip()
    if not t:
        raise InputError("missing (empty parameter)", file, where)
    if not _REAL.fullmatch(t):
        raise InputError(f"expected a number, got {t!r}", file, where)
    f = float(t.replace("D", "E").replace("d", "e"))
    if not math.isfinite(f):
        raise InputError(f"expected a finite number, got {t!r}", file, where)
    return f


def _check_units(globals_: list[str], file):
    flag = _int(globals_[13], file, "global.units_flag (field 14)", 1) if len(globals_) > 13 else 1
    name = str(globals_[14]).strip().upper() if len(globals_) > 14 else ""
    if flag == _MM_FLAG or (flag == 3 and name == "MM"):
        return
    names = {1: "INCH", 2: "MM", 3: name or "(named)", 4: "FT", 5: "MI", 6: "M", 7: "KM",
             8: "MIL", 9: "UM", 10: "CM", 11: "UIN"}  # fmt: skip
    raise InputError(
        f"only millimetre files are supported, got unit flag {flag} "
        f"({names.get(flag, 'unknown')}); convert the file to mm",
        file,
        "global.units_flag (field 14)",
    )


def _directory(sections, path):
    d = sections["D"]
    if len(d) % 2:
        raise InputError(
            "the Directory section must have two lines per entity", path, f"line {d[-1][0]}"
        )
    entries = {}
    order = []
    for k in range(0, len(d), 2):
        (no1, l1), (_no2, l2) = d[k], d[k + 1]
        seq = k + 1
        where = f"D{seq} (line {no1})"
        entry = {
            "seq": seq,
            "line": no1,
            "type": _int(l1[0:8], path, f"{where}: entity type"),
            "pointer": _int(l1[8:16], path, f"{where}: parameter pointer"),
            "transform": _int(l1[48:56], path, f"{where}: transformation pointer", 0),
            "count": _int(l2[24:32], path, f"{where}: parameter line count"),
        }
        entries[seq] = entry
        order.append(seq)
    return entries, order


def _params(entry, sections, pd, rd, path):
    p = sections["P"]
    first, count = entry["pointer"], entry["count"]
    where = f"D{entry['seq']} parameter data"
    if first < 1 or count < 1 or first + count - 1 > len(p):
        raise InputError(
            f"parameter lines {first}..{first + count - 1} are not in the Parameter "
            f"section ({len(p)} lines)",
            path,
            where,
        )
    text = "".join(line[:64] for _, line in p[first - 1 : first - 1 + count])
    tokens = _split_params(text, pd, rd, where, path)
    etype = _int(tokens[0], path, f"{where}: entity type")
    if etype != entry["type"]:
        raise InputError(
            f"entity type {etype} does not match the directory entry's {entry['type']}",
            path,
            where,
        )
    return tokens


def _transform(entries, seq, sections, pd, rd, path):
    """Compose the 124 chain starting at directory entry ``seq`` → (R, T)."""
    R, T = np.eye(3), np.zeros(3)
    seen = set()
    while seq:
        where = f"D{seq} transformation"
        if seq in seen:
            raise InputError("cyclic transformation pointers", path, where)
        seen.add(seq)
        e = entries.get(seq)
        if e is None or e["type"] != 124:
            raise InputError("transformation pointer does not name an entity 124", path, where)
        t = _params(e, sections, pd, rd, path)
        if len(t) < 13:
            raise InputError(f"expected 12 parameters, got {len(t) - 1}", path, where)
        m = np.array([_float(x, path, f"{where}: parameter {i + 1}") for i, x in
                      enumerate(t[1:13])]).reshape(3, 4)  # fmt: skip
        # inner transform first, then this one: x ↦ m_R (R x + T) + m_T
        with np.errstate(over="ignore", invalid="ignore"):
            R, T = m[:, :3] @ R, m[:, :3] @ T + m[:, 3]
        if not (np.all(np.isfinite(R)) and np.all(np.isfinite(T))):
            raise InputError("the composed transformation overflows", path, where)
        seq = e["transform"]
    return R, T


def _is_clamped(knots, p) -> bool:
    return bool(np.all(knots[: p + 1] == knots[0]) and np.all(knots[-p - 1 :] == knots[-1]))


def _clamped(cp, w, ku, kv, p, q, path, base):
    """An unclamped (periodic-form) knot vector clamped at its domain ends
    ``knots[p]``, ``knots[-p-1]`` by knot insertion: the same surface there, exactly."""
    ordered = all(np.all(np.isfinite(k)) and np.all(np.diff(k) >= 0) for k in (ku, kv))
    if not ordered or (_is_clamped(ku, p) and _is_clamped(kv, q)):
        return cp, w, ku, kv  # the surface's own checks name what is wrong
    h = np.concatenate([cp * w[..., None], w[..., None]], axis=-1)
    try:
        if not _is_clamped(ku, p):
            ku, h = _restrict_axis(ku, p, h, float(ku[p]), float(ku[-p - 1]), "u")
        if not _is_clamped(kv, q):
            kv, ht = _restrict_axis(kv, q, h.swapaxes(0, 1), float(kv[q]), float(kv[-q - 1]), "v")
            h = ht.swapaxes(0, 1)
    except (ArgumentError, ValueError, IndexError) as exc:
        raise InputError(f"cannot clamp the knot vectors: {exc}", path, f"{base}.knots") from exc
    return h[..., :3] / h[..., 3:], h[..., 3], ku, kv


def _surface_128(entry, index, entries, sections, pd, rd, path, clamp=False) -> NurbsSurface:
    base = f"entity128[{index}] (D{entry['seq']})"
    t = _params(entry, sections, pd, rd, path)
    names = ["K1", "K2", "M1", "M2", "PROP1", "PROP2", "PROP3", "PROP4", "PROP5"]
    if len(t) < 10:
        raise InputError(f"expected at least 10 parameters, got {len(t) - 1}", path, base)
    K1, K2, M1, M2 = (_int(t[i + 1], path, f"{base}.{names[i]}") for i in range(4))
    for name, val in zip(names[:4], (K1, K2, M1, M2), strict=True):
        if val < (1 if name.startswith("M") else 0):
            raise InputError(f"must be >= {1 if name[0] == 'M' else 0}, got {val}", path,
                             f"{base}.{name}")  # fmt: skip
    nku, nkv = K1 + M1 + 2, K2 + M2 + 2
    n_ctrl = (K1 + 1) * (K2 + 1)
    need = 10 + nku + nkv + 4 * n_ctrl + 4
    if len(t) < need:
        raise InputError(
            f"expected {need - 1} parameters for K1={K1}, K2={K2}, M1={M1}, M2={M2}, "
            f"got {len(t) - 1}",
            path,
            base,
        )

    def floats(start, count, name):
        return np.array([_float(t[start + i], path, f"{base}.{name}[{i}]") for i in range(count)])

    pos = 10
    ku = floats(pos, nku, "knots_u")
    pos += nku
    kv = floats(pos, nkv, "knots_v")
    pos += nkv
    w = floats(pos, n_ctrl, "weights").reshape(K2 + 1, K1 + 1).T
    pos += n_ctrl
    cp = floats(pos, 3 * n_ctrl, "control_points").reshape(K2 + 1, K1 + 1, 3).transpose(1, 0, 2)
    pos += 3 * n_ctrl
    u0, u1, v0, v1 = floats(pos, 4, "U0 U1 V0 V1")
    if entry["transform"]:
        R, T = _transform(entries, entry["transform"], sections, pd, rd, path)
        with np.errstate(over="ignore", invalid="ignore"):
            cp = cp @ R.T + T
        if not np.all(np.isfinite(cp)):
            raise InputError(
                "the transformed control points overflow",
                path,
                f"D{entry['transform']} transformation",
            )
    if clamp:
        cp, w, ku, kv = _clamped(cp, w, ku, kv, M1, M2, path, base)
    try:
        surface = NurbsSurface(M1, M2, ku, kv, cp, w)
    except SurfaceFieldError as exc:
        raise InputError(exc.problem, path, f"{base}.{exc.field}") from exc
    (a0, a1), (b0, b1) = surface.domain
    tol_u = 1e-9 * max(a1 - a0, abs(a0), abs(a1))
    tol_v = 1e-9 * max(b1 - b0, abs(b0), abs(b1))
    if not (a0 - tol_u <= u0 < u1 <= a1 + tol_u and b0 - tol_v <= v0 < v1 <= b1 + tol_v):
        raise InputError(
            f"parameter range [{_num(u0)}, {_num(u1)}] × [{_num(v0)}, {_num(v1)}] is not an "
            f"increasing range inside the knot domain [{_num(a0)}, {_num(a1)}] × "
            f"[{_num(b0)}, {_num(b1)}]",
            path,
            f"{base}.U0 U1 V0 V1",
        )
    u0, u1 = (a0 if abs(u0 - a0) <= tol_u else u0), (a1 if abs(u1 - a1) <= tol_u else u1)
    v0, v1 = (b0 if abs(v0 - b0) <= tol_v else v0), (b1 if abs(v1 - b1) <= tol_v else v1)
    if (u0, u1, v0, v1) != (a0, a1, b0, b1):
        try:
            surface = surface.restricted((u0, u1), (v0, v1))
        except ValueError as exc:  # SurfaceFieldError too: the restricted net is invalid
            raise InputError(
                f"cannot restrict the surface to the parameter range: {exc}",
                path,
                f"{base}.U0 U1 V0 V1",
            ) from exc
    return surface


def _parse(path: Path):
    sections = _records(path)
    g = "".join(line[:72] for _, line in sections["G"])
    pd, rd = _delimiters(g, path)
    globals_ = _split_params(g, pd, rd, "global", path)
    _check_units(globals_, path)
    entries, order = _directory(sections, path)
    return sections, pd, rd, entries, [s for s in order if entries[s]["type"] == 128]


def count_iges_surfaces(path) -> int:
    """Number of entity-128 surfaces in an IGES file."""
    return len(_parse(Path(path))[4])


def load_iges_surface(path, index: int = 0) -> NurbsSurface:
    """Read the ``index``-th entity-128 surface (directory order) of an IGES file.

    Parameters
    ----------
    path : path-like, ``.igs`` / ``.iges``
    index : int, ≥ 0

    Returns
    -------
    NurbsSurface in the file's model frame, mm

    Raises
    ------
    InputError
        Naming the file and the field (``index``, ``line N``, ``global...``,
        ``entity128[i] (D<seq>).<field>``).
    """
    path = Path(path)
    sections, pd, rd, entries, surfaces = _parse(path)
    if isinstance(index, bool) or not isinstance(index, int) or not 0 <= index < len(surfaces):
        n = len(surfaces)
        raise InputError(
            f"out of range: file has {n} entity-128 surface{'s' if n != 1 else ''}, got {index!r}",
            path,
            "index",
        )
    return _surface_128(entries[surfaces[index]], index, entries, sections, pd, rd, path)


# ----------------------------------------------------------------------------- faces

#: IGES surface entity types a face may stand on, and how `sculptcam faces` names them
_SURFACE_KINDS = {128: "bspline", 108: "plane", 190: "plane", 120: "revolution",
                  122: "extrusion", 140: "offset", 192: "cylinder", 194: "cone",
                  196: "sphere", 198: "torus", 118: "ruled", 114: "parametric spline"}  # fmt: skip


def _face_entries(path: Path):
    """The file's faces in directory order: every entity 144, and every entity 128 that no
    144 or 142 stands on (a face of its own, untrimmed). Read once per process while the
    file's size and time stay the same.

    Returns
    -------
    parsed : what `_parse` returns
    faces : list of directory sequence numbers
    """
    try:
        st = path.stat()
    except OSError as exc:
        raise InputError(f"cannot read: {exc.strerror}", path, "(file)") from exc
    return _face_entries_cached(path, (str(path.resolve()), st.st_size, st.st_mtime_ns))


@lru_cache(maxsize=4)
def _face_entries_cached(path: Path, stamp: tuple):
    parsed = _parse(path)
    sections, pd, rd, entries, surfaces = parsed
    bases = set()
    for seq, e in entries.items():
        if e["type"] in (142, 144):
            t = _params(e, sections, pd, rd, path)
            k = 2 if e["type"] == 142 else 1
            if len(t) > k:
                bases.add(_int(t[k], path, f"D{seq} parameter data: surface pointer", 0))
    faces = [s for s in sorted(entries) if entries[s]["type"] == 144
             or (entries[s]["type"] == 128 and s not in bases)]  # fmt: skip
    return parsed, faces


def count_iges_faces(path) -> int:
    """Number of faces (entity 144, and entity 128 standing alone) in an IGES file."""
    return len(_face_entries(Path(path))[1])


def _entity(entries, seq, path, where, types):
    e = entries.get(seq)
    if e is None or e["type"] not in types:
        got = "nothing" if e is None else f"an entity {e['type']}"
        names = " or ".join(str(t) for t in types)
        raise InputError(f"pointer {seq} names {got}, expected an entity {names}", path, where)
    return e


def _curve_points_transform(entries, e, sections, pd, rd, path, points):
    """Apply the entity's 124 chain to (n, 3) points."""
    if not e["transform"]:
        return points
    R, T = _transform(entries, e["transform"], sections, pd, rd, path)
    return points @ R.T + T


def _arc_100(t, e, entries, sections, pd, rd, path, where) -> list[TrimCurve]:
    """Entity 100 (counter-clockwise circular arc) as exact rational quadratic pieces."""
    if len(t) < 8:
        raise InputError(f"expected 7 parameters, got {len(t) - 1}", path, where)
    zt, x1, y1, x2, y2, x3, y3 = (_float(t[i], path, f"{where}: parameter {i}")
                                  for i in range(1, 8))  # fmt: skip
    c = np.array([x1, y1])
    r = math.hypot(x2 - x1, y2 - y1)
    if not r > 0:
        raise InputError("circular arc of radius 0", path, where)
    a0 = math.atan2(y2 - y1, x2 - x1)
    a1 = math.atan2(y3 - y1, x3 - x1)
    if a1 <= a0 + 1e-12:
        a1 += 2 * math.pi
    n = max(1, math.ceil((a1 - a0) / (math.pi / 2) - 1e-9))
    step = (a1 - a0) / n
    poles, weights = [], []
    for k in range(n):
        a, m = a0 + k * step, a0 + (k + 0.5) * step
        if k == 0:
            poles.append(c + r * np.array([math.cos(a), math.sin(a)]))
            weights.append(1.0)
        poles.append(c + r / math.cos(step / 2) * np.array([math.cos(m), math.sin(m)]))
        weights.append(math.cos(step / 2))
        poles.append(c + r * np.array([math.cos(a + step), math.sin(a + step)]))
        weights.append(1.0)
    knots = [0.0] * 3 + [float(k) for k in range(1, n) for _ in range(2)] + [float(n)] * 3
    p3 = np.column_stack([np.array(poles), np.full(len(poles), zt)])
    p3 = _curve_points_transform(entries, e, sections, pd, rd, path, p3)
    return [TrimCurve(2, np.array(knots), p3[:, :2], np.array(weights))]


def _curve_126(t, e, entries, sections, pd, rd, path, where) -> list[TrimCurve]:
    """Entity 126 (rational B-spline curve), restricted to its V0..V1, as a trim curve."""
    if len(t) < 7:
        raise InputError(f"expected at least 6 parameters, got {len(t) - 1}", path, where)
    K, M = _int(t[1], path, f"{where}.K"), _int(t[2], path, f"{where}.M")
    if K < 0 or M < 1:
        raise InputError(f"expected K >= 0 and M >= 1, got K={K}, M={M}", path, where)
    need = 7 + (K + M + 2) + (K + 1) + 3 * (K + 1) + 2
    if len(t) < need:
        raise InputError(f"expected {need - 1} parameters for K={K}, M={M}, got {len(t) - 1}",
                         path, where)  # fmt: skip
    pos = 7
    knots = np.array([_float(t[pos + i], path, f"{where}.knots[{i}]") for i in range(K + M + 2)])
    pos += K + M + 2
    w = np.array([_float(t[pos + i], path, f"{where}.weights[{i}]") for i in range(K + 1)])
    pos += K + 1
    pts = np.array([_float(t[pos + i], path, f"{where}.points[{i}]")
                    for i in range(3 * (K + 1))]).reshape(K + 1, 3)  # fmt: skip
    pos += 3 * (K + 1)
    v0, v1 = _float(t[pos], path, f"{where}.V0"), _float(t[pos + 1], path, f"{where}.V1")
    pts = _curve_points_transform(entries, e, sections, pd, rd, path, pts)
    try:
        if not (knots[M] <= v0 < v1 <= knots[-M - 1]):
            raise ArgumentError(f"V0..V1 [{_num(v0)}, {_num(v1)}] is not inside the knot "
                                f"domain [{_num(knots[M])}, {_num(knots[-M - 1])}]")  # fmt: skip
        if (v0, v1) == (knots[0], knots[-1]) and _is_clamped(knots, M):
            curve = TrimCurve(M, knots, pts[:, :2], w)
        else:  # a sub-range, or an unclamped (periodic-form) knot vector
            h = np.column_stack([pts[:, :2] * w[:, None], w])
            knots, h = _restrict_axis(knots, M, h, v0, v1, "t")
            curve = TrimCurve(M, knots, h[:, :2] / h[:, 2:], h[:, 2])
    except ArgumentError as exc:
        raise InputError(str(exc), path, where) from exc
    return [curve]


def _curves_2d(seq, entries, sections, pd, rd, path, where, depth=0) -> list[TrimCurve]:
    """A parameter-space curve (entity 100, 102, 110 or 126) as trim curves in order."""
    e = _entity(entries, seq, path, where, (100, 102, 110, 126))
    here = f"{where} -> D{seq} (entity {e['type']})"
    t = _params(e, sections, pd, rd, path)
    if e["type"] == 102:
        if depth > 8:
            raise InputError("composite curves nested too deep", path, here)
        n = _int(t[1], path, f"{here}.N") if len(t) > 1 else 0
        if n < 1 or len(t) < 2 + n:
            raise InputError(f"expected N >= 1 curve pointers, got {len(t) - 2}", path, here)
        out = []
        for k in range(n):
            ptr = _int(t[2 + k], path, f"{here}.DE[{k}]")
            out += _curves_2d(ptr, entries, sections, pd, rd, path, here, depth + 1)
        return out
    if e["type"] == 110:
        if len(t) < 7:
            raise InputError(f"expected 6 parameters, got {len(t) - 1}", path, here)
        p = np.array([_float(t[i], path, f"{here}: parameter {i}") for i in range(1, 7)])
        p = _curve_points_transform(entries, e, sections, pd, rd, path, p.reshape(2, 3))
        if np.array_equal(p[0, :2], p[1, :2]):
            return []  # a line of no length: nothing of the loop
        return [TrimCurve(1, np.array([0.0, 0.0, 1.0, 1.0]), p[:, :2], np.ones(2))]
    if e["type"] == 100:
        return _arc_100(t, e, entries, sections, pd, rd, path, here)
    return _curve_126(t, e, entries, sections, pd, rd, path, here)


def _rectangle(surface: NurbsSurface) -> TrimLoop:
    (u0, u1), (v0, v1) = surface.domain
    corners = [(u0, v0), (u1, v0), (u1, v1), (u0, v1), (u0, v0)]
    return TrimLoop(tuple(TrimCurve(1, np.array([0.0, 0.0, 1.0, 1.0]), np.array([a, b]),
                                    np.ones(2))
                          for a, b in zip(corners[:-1], corners[1:], strict=True)),
                    outer=True)  # fmt: skip


def load_iges_face(path, index: int, field: str = "face") -> CadFace:
    """Face ``index`` of an IGES file (`count_iges_faces`) with its trim loops.

    An entity 144 gives its base surface (it must be an entity 128: read as
    `load_iges_surface` reads it) and its loops: the outer boundary (the surface's
    parameter rectangle when N1 = 0) and the inner ones, each an entity 142 whose
    parameter-space curve (BPTR: entity 100, 102, 110 or 126, with their
    transformations) is read; a loop must close in parameter space. An entity 128
    standing alone is a face bounded by its parameter rectangle. The surface is then
    restricted (exactly) to its loops' parameter box.

    Returns
    -------
    CadFace (``kind`` ``bspline``; ``conversion_error`` 0: the file's B-spline as it is)

    Raises
    ------
    InputError
        Naming the file and the field (``face``, ``entity144[i] (D<seq>)...``).
    """
    path = Path(path)
    parsed, faces = _face_entries(path)
    sections, pd, rd, entries, surfaces = parsed
    n = len(faces)
    if isinstance(index, bool) or not isinstance(index, int) or not 0 <= index < n:
        raise InputError(
            f"out of range: the file has {n} face{'s' if n != 1 else ''} (entity 144, or 128 "
            f"standing alone), got {index!r}",
            path,
            field,
        )
    seq = faces[index]
    entry = entries[seq]
    if entry["type"] == 128:
        k = surfaces.index(seq)
        surface = _surface_128(entry, k, entries, sections, pd, rd, path, clamp=True)
        return CadFace(index=index, kind="bspline", surface=surface, loops=(_rectangle(surface),))
    base = f"entity144[{index}] (D{seq})"
    t = _params(entry, sections, pd, rd, path)
    if len(t) < 5:
        raise InputError(f"expected at least 4 parameters, got {len(t) - 1}", path, base)
    pts = _int(t[1], path, f"{base}.PTS")
    n1, n2 = _int(t[2], path, f"{base}.N1"), _int(t[3], path, f"{base}.N2")
    if n1 not in (0, 1) or n2 < 0 or len(t) < 5 + n2:
        raise InputError(f"expected N1 0 or 1 and N2 >= 0 inner pointers, got N1={n1}, "
                         f"N2={n2} with {len(t) - 5} pointers", path, base)  # fmt: skip
    surf = entries.get(pts)
    if surf is None or surf["type"] != 128:
        got = "nothing" if surf is None else f"entity {surf['type']}"
        kind = _SURFACE_KINDS.get(surf["type"], "other") if surf is not None else "?"
        raise InputError(f"its base surface is {got} ({kind}); only entity 128 (rational "
                         "B-spline surface) is read", path, f"{base}.PTS")  # fmt: skip
    surface = _surface_128(surf, surfaces.index(pts), entries, sections, pd, rd, path, clamp=True)
    loops = []
    pointers = [(_int(t[4], path, f"{base}.PTO"), True)] if n1 else []
    pointers += [(_int(t[5 + k], path, f"{base}.PTI[{k}]"), False) for k in range(n2)]
    if not n1:
        loops.append(_rectangle(surface))
    for k, (ptr, outer) in enumerate(pointers):
        where = f"{base}.{'PTO' if outer else f'PTI[{k - n1}]'}"
        cos = _entity(entries, ptr, path, where, (142,))
        c = _params(cos, sections, pd, rd, path)
        if len(c) < 4:
            raise InputError(f"expected 5 parameters, got {len(c) - 1}", path, f"{where} (142)")
        bptr = _int(c[3], path, f"{where} (142).BPTR", 0)
        if bptr == 0:
            raise InputError("the curve on surface has no parameter-space curve (BPTR 0); "
                             "only parameter-space trims are read", path,
                             f"{where} (142).BPTR")  # fmt: skip
        curves = _curves_2d(bptr, entries, sections, pd, rd, path, f"{where} (142).BPTR")
        if not curves:
            raise InputError("the trim loop has no curve", path, where)
        loop = TrimLoop(tuple(curves), outer=outer)
        (u0, u1), (v0, v1) = surface.domain
        gap = loop.gap()
        if gap > 1e-6 * max(u1 - u0, v1 - v0):
            raise InputError(f"the trim loop is not closed in parameter space (gap "
                             f"{gap:.3g})", path, where)  # fmt: skip
        loops.append(loop)
    surface, loops = fit_domain(surface, tuple(loops), (0.0, 0.0), path, base)
    return CadFace(index=index, kind="bspline", surface=surface, loops=loops)


def iges_face_entity(path, index: int) -> tuple[int, int | None, str]:
    """Where face ``index`` comes from: its directory sequence number, the entity-128
    index of its base surface (None when that is not an entity 128) and the base
    surface's kind."""
    path = Path(path)
    (sections, pd, rd, entries, surfaces), faces = _face_entries(path)
    seq = faces[index]
    if entries[seq]["type"] == 128:
        return seq, surfaces.index(seq), "bspline"
    t = _params(entries[seq], sections, pd, rd, path)
    pts = _int(t[1], path, f"entity144[{index}] (D{seq}).PTS") if len(t) > 1 else 0
    e = entries.get(pts)
    if e is None:
        return seq, None, "?"
    return (
        seq,
        (surfaces.index(pts) if e["type"] == 128 else None),
        _SURFACE_KINDS.get(e["type"], f"entity {e['type']}"),
    )


def occ_iges_faces(path) -> list:
    """The file's faces as OpenCascade faces, numbered as `load_iges_face` numbers them.

    OpenCascade's IGES reader (``IGESControl_Reader``, which converts the model to
    millimetres) transfers each face's entity (directory sequence number s is
    entity (s + 1)/2) on its own. Read once per process while the file's size and
    time stay the same. Needs the ``step`` extra (OpenCascade).

    Returns
    -------
    list of TopoDS_Face, one per face of `count_iges_faces`

    Raises
    ------
    InputError
        Naming the file: OpenCascade is missing or cannot read the file; naming
        ``face i``: OpenCascade makes no single face of the entity.
    """
    path = Path(path)
    _, faces = _face_entries(path)  # our reader's checks and numbering first
    st = path.stat()
    return _occ_faces_cached(str(path.resolve()), (st.st_size, st.st_mtime_ns), tuple(faces))


@lru_cache(maxsize=4)
def _occ_faces_cached(path: str, stamp: tuple, sequences: tuple[int, ...]) -> list:
    from sculptcam.geometry.io_step import _ocp

    _ocp(path)
    from OCP.IFSelect import IFSelect_RetDone
    from OCP.IGESControl import IGESControl_Reader
    from OCP.TopAbs import TopAbs_FACE
    from OCP.TopExp import TopExp_Explorer
    from OCP.TopoDS import TopoDS

    reader = IGESControl_Reader()
    status = reader.ReadFile(path)
    if status != IFSelect_RetDone:
        raise InputError(f"OpenCascade cannot read it as IGES ({status.name})", path, "(file)")
    out = []
    for index, seq in enumerate(sequences):
        reader.ClearShapes()
        found = []
        if reader.TransferOne((seq + 1) // 2):
            explorer = TopExp_Explorer(reader.OneShape(), TopAbs_FACE)
            while explorer.More():
                found.append(TopoDS.Face(explorer.Current()))
                explorer.Next()
        if len(found) != 1:
            raise InputError(
                f"OpenCascade makes {len(found)} faces of entity D{seq}, expected one",
                path,
                f"face {index}",
            )
        out.append(found[0])
    return out
