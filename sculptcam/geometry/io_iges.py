"""IGES reader for entity 128 (rational B-spline surface).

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
- The parameter range U0..U1 × V0..V1 must lie inside the knot domain; when
  it is a strict sub-range (beyond 1e-9 of the domain's size) the surface is
  restricted to it exactly by knot insertion (`NurbsSurface.restricted`), so
  the returned knot domain is always the IGES parameter range.

Numbers are read in IGES syntax only (ASCII digits, optional ``E``/``D``
exponent) and must be finite: ``INF``, ``NAN``, ``1.0D999`` or Python-only
spellings (``1_0``) are errors, and an integer field takes a real only when
it is integral (``2.0``). A transformation or a ``weight · point`` product
that overflows is an error too.

Every problem is an `InputError` naming the file and the field, for entity
data ``entity128[i] (D<seq>).<field>``.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np

from sculptcam.errors import InputError
from sculptcam.geometry.surface import NurbsSurface, SurfaceFieldError, _num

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


def _surface_128(entry, index, entries, sections, pd, rd, path) -> NurbsSurface:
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
