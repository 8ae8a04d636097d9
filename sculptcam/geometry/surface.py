"""Exact NURBS surfaces: evaluation, rational derivatives, surface files.

A `NurbsSurface` is a clamped tensor-product rational B-spline in the part
frame (mm). Evaluation uses `scipy.interpolate.NdBSpline` on the homogeneous
coordinates ``(w·P, w)`` and the quotient rule (docs/conventions.md), vectorised over
any broadcast shape of ``(u, v)``.

Parameters are in the surface's own knot domain ``((u0, u1), (v0, v1))``,
which need not be ``[0, 1]``; `NurbsSurface.from_normalized` and
`NurbsSurface.to_normalized` convert from and to ``[0, 1]²``. A point outside
the domain by more than a relative slack of 1e-12 of the domain's scale
(``max(u1 - u0, |u0|, |u1|)``) raises ValueError; inside that slack it is
clamped. Nothing is extrapolated.

At an interior knot of multiplicity m the surface is only C^(degree − m) there;
derivatives of higher order are the one-sided limits from above (the knot
span that starts at the knot), as in geomdl and scipy; at the domain's upper
end they are the limits from below.

Validity (checked by the constructor; `load_surface` reports the same checks
as `InputError` naming the file and the field): degrees ≥ 1; knot vectors
finite, non-decreasing, clamped (the first and the last ``degree + 1`` knots
equal, ``u0 < u1``), interior multiplicity at most ``degree`` (so the surface
is continuous); ``len(knots) = n_ctrl + degree + 1``; control points finite,
``(nu, nv, 3)``; weights finite, > 0, ``(nu, nv)``; ``weight · point`` finite (the
homogeneous coordinates that are evaluated).

Surface files
-------------
``.yaml``/``.yml``/``.json`` hold the docs/conventions.md mapping (``type: nurbs``
optional, ``weights`` optional — all 1 — and ``units`` optional but ``mm`` if
given; any other key is an error, since it is usually a typo). A file may
instead hold several surfaces as a list under the single key ``surfaces:``;
``index`` picks one (a single-surface file is index 0 only). Fields inside a
list are named ``surfaces[i].field``. ``.igs``/``.iges`` files are read by
`sculptcam.geometry.io_iges` (entity 128, ``index`` among the file's
entity-128 surfaces in file order). ``.step``/``.stp`` files are read by
`sculptcam.geometry.io_step` (``index`` is the face; only an untrimmed face is
a surface to machine).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.interpolate import NdBSpline

from sculptcam.errors import ArgumentError, InputError
from sculptcam.fileio import write_text
from sculptcam.yamlsafe import kind, load_json, load_yaml, show

DOMAIN_SLACK = 1e-12  # relative; see the module docstring

_KEYS = ("type", "degree_u", "degree_v", "knots_u", "knots_v", "control_points", "weights", "units")


class SurfaceFieldError(ArgumentError):
    """A surface definition is invalid; ``field`` names the offending field."""

    def __init__(self, field: str, problem: str):
        self.field = field
        self.problem = problem
        super().__init__(f"{field}: {problem}")


@dataclass(frozen=True)
class SurfaceDerivatives:
    """Point and partial derivatives up to second order.

    Attributes
    ----------
    S, Su, Sv, Suu, Suv, Svv : (..., 3) float, part frame, mm per parameter unit^k
    """

    S: np.ndarray
    Su: np.ndarray
    Sv: np.ndarray
    Suu: np.ndarray
    Suv: np.ndarray
    Svv: np.ndarray


def _num(x) -> str:
    """A float as its shortest exact repr."""
    return repr(float(x))


def _float_array(value, name: str, expected: str) -> np.ndarray:
    """``value`` as a float array, or a SurfaceFieldError for ragged or non-numeric input."""
    try:
        return np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise SurfaceFieldError(
            name, f"expected {expected}, got a ragged or non-numeric value"
        ) from None


def check_knots(knots, degree: int, name: str) -> np.ndarray:
    """Validate one knot vector; return it as a float array.

    Raises
    ------
    SurfaceFieldError
        Naming ``name`` with the exact problem.
    """
    k = _float_array(knots, name, "a list of numbers")
    if k.ndim != 1:
        raise SurfaceFieldError(name, f"expected a list of numbers, got shape {k.shape}")
    if not np.all(np.isfinite(k)):
        i = int(np.flatnonzero(~np.isfinite(k))[0])
        raise SurfaceFieldError(name, f"knots must be finite (index {i}: {k[i]!r})")
    if k.size < 2 * (degree + 1):
        raise SurfaceFieldError(
            name,
            f"expected at least {2 * (degree + 1)} knots for degree {degree}, got {k.size}",
        )
    bad = np.flatnonzero(np.diff(k) < 0)
    if bad.size:
        i = int(bad[0])
        raise SurfaceFieldError(
            name, f"knots must be non-decreasing (index {i}: {_num(k[i])} > {_num(k[i + 1])})"
        )
    p = degree
    if not (np.all(k[: p + 1] == k[0]) and np.all(k[-p - 1 :] == k[-1])):
        raise SurfaceFieldError(
            name,
            f"knots must be clamped: the first and last {p + 1} (degree + 1) knots must be "
            f"equal, got {[float(x) for x in k[: p + 1]]} ... {[float(x) for x in k[-p - 1 :]]}",
        )
    if not k[0] < k[-1]:
        raise SurfaceFieldError(name, f"empty knot domain [{_num(k[0])}, {_num(k[-1])}]")
    interior = k[p + 1 : -p - 1]
    if interior.size:
        values, counts = np.unique(interior, return_counts=True)
        if np.any(counts > p):
            j = int(np.argmax(counts > p))
            raise SurfaceFieldError(
                name,
                f"interior knot {_num(values[j])} has multiplicity {counts[j]} > degree {p} "
                "(the surface would be discontinuous)",
            )
    return k


def check_surface(degree_u, degree_v, knots_u, knots_v, control_points, weights):
    """Validate all parts of a surface; return them as arrays (weights may be None → ones).

    Raises
    ------
    SurfaceFieldError
        The first problem found, naming its field.
    """
    for name, d in (("degree_u", degree_u), ("degree_v", degree_v)):
        if isinstance(d, bool) or not isinstance(d, int | np.integer):
            raise SurfaceFieldError(name, f"expected an integer, got {show(d)}")
        if d < 1:
            raise SurfaceFieldError(name, f"must be >= 1, got {show(d)}")
    ku = check_knots(knots_u, int(degree_u), "knots_u")
    kv = check_knots(knots_v, int(degree_v), "knots_v")
    nu = ku.size - degree_u - 1
    nv = kv.size - degree_v - 1
    cp = _float_array(control_points, "control_points", "a nu × nv grid of [x, y, z]")
    expected = (
        f"expected {nu} × {nv} points for degree_u {degree_u}, degree_v {degree_v}, "
        f"{ku.size} knots_u and {kv.size} knots_v (n = knots - degree - 1)"
    )
    if cp.ndim != 3 or cp.shape[2] != 3:
        raise SurfaceFieldError(
            "control_points", f"expected a nu × nv grid of [x, y, z], got shape {cp.shape}"
        )
    if cp.shape[:2] != (nu, nv):
        raise SurfaceFieldError("control_points", f"{expected}, got {cp.shape[0]} × {cp.shape[1]}")
    if not np.all(np.isfinite(cp)):
        i, j, c = (int(x) for x in np.argwhere(~np.isfinite(cp))[0])
        raise SurfaceFieldError(f"control_points[{i}][{j}]", f"must be finite, got {cp[i, j, c]}")
    if weights is None:
        w = np.ones((nu, nv))
    else:
        w = _float_array(weights, "weights", f"{nu} × {nv} numbers like control_points")
        if w.shape != (nu, nv):
            raise SurfaceFieldError(
                "weights", f"expected {nu} × {nv} like control_points, got shape {w.shape}"
            )
        bad = ~(np.isfinite(w) & (w > 0))
        if np.any(bad):
            i, j = (int(x) for x in np.argwhere(bad)[0])
            got = w[i, j]
            got_s = str(int(got)) if np.isfinite(got) and got == int(got) else repr(float(got))
            raise SurfaceFieldError(f"weights[{i}][{j}]", f"must be > 0, got {got_s}")
    with np.errstate(over="ignore"):
        finite = np.isfinite(cp * w[..., None]).all(axis=-1)
    if not finite.all():  # the homogeneous coordinates are what gets evaluated
        i, j = (int(x) for x in np.argwhere(~finite)[0])
        raise SurfaceFieldError(
            f"control_points[{i}][{j}]",
            f"w·P overflows (weight {_num(w[i, j])} × point "
            f"[{', '.join(_num(c) for c in cp[i, j])}])",
        )
    return int(degree_u), int(degree_v), ku, kv, cp, w


@dataclass(frozen=True, eq=False)
class NurbsSurface:
    """A clamped rational tensor-product B-spline surface, part frame, mm.

    Attributes
    ----------
    degree_u, degree_v : int, ≥ 1
    knots_u : (nu + degree_u + 1,) float, clamped, non-decreasing
    knots_v : (nv + degree_v + 1,) float
    control_points : (nu, nv, 3) float, mm; first index along u
    weights : (nu, nv) float, > 0

    Raises
    ------
    SurfaceFieldError (a ValueError)
        When any part is invalid (see the module docstring).
    """

    degree_u: int
    degree_v: int
    knots_u: np.ndarray
    knots_v: np.ndarray
    control_points: np.ndarray
    weights: np.ndarray
    _spline: NdBSpline = field(init=False, repr=False)
    _box: tuple = field(init=False, repr=False)

    def __post_init__(self):
        p, q, ku, kv, cp, w = check_surface(
            self.degree_u,
            self.degree_v,
            self.knots_u,
            self.knots_v,
            self.control_points,
            self.weights,
        )
        for name, value in (
            ("degree_u", p),
            ("degree_v", q),
            ("knots_u", ku),
            ("knots_v", kv),
            ("control_points", cp),
            ("weights", w),
        ):
            if isinstance(value, np.ndarray):
                value = value.copy()
                value.flags.writeable = False
            object.__setattr__(self, name, value)
        homogeneous = np.concatenate([cp * w[..., None], w[..., None]], axis=-1)
        object.__setattr__(
            self, "_spline", NdBSpline((ku, kv), homogeneous, (p, q), extrapolate=False)
        )
        lo, hi = np.array([ku[0], kv[0]]), np.array([ku[-1], kv[-1]])
        slack = DOMAIN_SLACK * np.maximum(hi - lo, np.maximum(np.abs(lo), np.abs(hi)))
        object.__setattr__(self, "_box", (lo, hi, slack))

    @property
    def domain(self) -> tuple[tuple[float, float], tuple[float, float]]:
        """Knot domain ``((u0, u1), (v0, v1))``."""
        return (
            (float(self.knots_u[0]), float(self.knots_u[-1])),
            (float(self.knots_v[0]), float(self.knots_v[-1])),
        )

    @staticmethod
    def _stack(u, v) -> np.ndarray:
        if np.ndim(u) == 0 and np.ndim(v) == 0:  # fast path for scalar marching loops
            return np.array([u, v], dtype=float)
        u, v = np.broadcast_arrays(np.asarray(u, dtype=float), np.asarray(v, dtype=float))
        return np.stack([u, v], axis=-1)

    def _outside(self, xi) -> np.ndarray:
        lo, hi, slack = self._box
        return ~((xi >= lo - slack) & (xi <= hi + slack))  # also catches NaN

    def in_domain(self, u, v):
        """Whether ``(u, v)`` is accepted by evaluation: inside the knot domain up to
        the relative slack `DOMAIN_SLACK` (which evaluation clamps away).

        Returns
        -------
        inside : bool or (...,) bool array, the broadcast shape of u, v
        """
        return ~np.any(self._outside(self._stack(u, v)), axis=-1)

    def _clamp(self, u, v) -> np.ndarray:
        """Broadcast, check against the domain (with slack) and clamp; return (..., 2)."""
        lo, hi, _ = self._box
        xi = self._stack(u, v)
        bad = self._outside(xi)
        if bad.any():
            k = int(np.argwhere(bad)[0][-1])
            got = xi[..., k][bad[..., k]].flat[0]
            bounds = f"[{_num(lo[k])}, {_num(hi[k])}]"
            raise ArgumentError(f"{'uv'[k]} = {_num(got)} is outside the knot domain {bounds}")
        return np.minimum(np.maximum(xi, lo), hi)

    def evaluate(self, u, v) -> np.ndarray:
        """Surface points.

        Parameters
        ----------
        u, v : array_like, broadcastable, knot domain

        Returns
        -------
        points : (..., 3) float, mm, part frame
        """
        h = self._spline(self._clamp(u, v))
        return h[..., :3] / h[..., 3:]

    def first_derivatives(self, u, v) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Point and first partials only (half the cost of `derivatives`).

        Returns
        -------
        S, Su, Sv : (..., 3) float, part frame
        """
        xi = self._clamp(u, v)
        ev = self._spline
        h, hu, hv = ev(xi), ev(xi, nu=(1, 0)), ev(xi, nu=(0, 1))
        w = h[..., 3:]
        S = h[..., :3] / w
        return S, (hu[..., :3] - hu[..., 3:] * S) / w, (hv[..., :3] - hv[..., 3:] * S) / w

    def derivatives(self, u, v) -> SurfaceDerivatives:
        """Point and all rational partial derivatives up to second order.

        Parameters
        ----------
        u, v : array_like, broadcastable, knot domain

        Returns
        -------
        SurfaceDerivatives with (..., 3) arrays
        """
        xi = self._clamp(u, v)
        ev = self._spline
        h = ev(xi)
        hu, hv = ev(xi, nu=(1, 0)), ev(xi, nu=(0, 1))
        huu, huv, hvv = ev(xi, nu=(2, 0)), ev(xi, nu=(1, 1)), ev(xi, nu=(0, 2))
        w = h[..., 3:]
        wu, wv, wuu, wuv, wvv = (a[..., 3:] for a in (hu, hv, huu, huv, hvv))
        S = h[..., :3] / w
        Su = (hu[..., :3] - wu * S) / w
        Sv = (hv[..., :3] - wv * S) / w
        Suu = (huu[..., :3] - 2 * wu * Su - wuu * S) / w
        Svv = (hvv[..., :3] - 2 * wv * Sv - wvv * S) / w
        Suv = (huv[..., :3] - wu * Sv - wv * Su - wuv * S) / w
        return SurfaceDerivatives(S, Su, Sv, Suu, Suv, Svv)

    def restricted(self, u_range, v_range) -> NurbsSurface:
        """The same surface on a sub-domain ``u_range × v_range`` (exact, knot insertion).

        Parameters
        ----------
        u_range, v_range : (float, float), inside the knot domain, increasing

        Returns
        -------
        NurbsSurface whose knot domain is ``u_range × v_range`` and whose points
        equal this surface's there (to rounding).
        """
        if (tuple(map(float, u_range)), tuple(map(float, v_range))) == self.domain:
            return self
        hw = np.concatenate([self.control_points * self.weights[..., None],
                             self.weights[..., None]], axis=-1)  # fmt: skip
        ku, hw = _restrict_axis(self.knots_u, self.degree_u, hw, *u_range, "u")
        kv, hw_t = _restrict_axis(self.knots_v, self.degree_v, hw.swapaxes(0, 1), *v_range, "v")
        hw = hw_t.swapaxes(0, 1)
        w = hw[..., 3]
        return NurbsSurface(self.degree_u, self.degree_v, ku, kv, hw[..., :3] / w[..., None], w)

    def from_normalized(self, s, t) -> tuple[np.ndarray, np.ndarray]:
        """Map ``[0, 1]²`` to the knot domain (affine); returns (u, v) arrays."""
        (u0, u1), (v0, v1) = self.domain
        s, t = np.asarray(s, dtype=float), np.asarray(t, dtype=float)
        return u0 + s * (u1 - u0), v0 + t * (v1 - v0)

    def to_normalized(self, u, v) -> tuple[np.ndarray, np.ndarray]:
        """Map knot-domain parameters to ``[0, 1]²`` (affine); returns (s, t) arrays."""
        (u0, u1), (v0, v1) = self.domain
        u, v = np.asarray(u, dtype=float), np.asarray(v, dtype=float)
        return (u - u0) / (u1 - u0), (v - v0) / (v1 - v0)


def _insert_knot(knots, degree, ctrl, x):
    """Boehm insertion of one knot ``x`` (interior) into a curve; ctrl is (n, ...)."""
    p = degree
    n = ctrl.shape[0]
    k = int(np.searchsorted(knots, x, side="right")) - 1  # knots[k] <= x < knots[k + 1]
    k = min(k, n - 1)
    new = np.empty((n + 1, *ctrl.shape[1:]))
    new[: k - p + 1] = ctrl[: k - p + 1]
    new[k + 1 :] = ctrl[k:]
    for i in range(k - p + 1, k + 1):
        a = (x - knots[i]) / (knots[i + p] - knots[i])
        new[i] = a * ctrl[i] + (1 - a) * ctrl[i - 1]
    return np.insert(knots, k + 1, x), new


def _restrict_axis(knots, degree, ctrl, a, b, name):
    """Knots and control rows (axis 0) of the curve family restricted to [a, b]."""
    lo, hi = float(knots[0]), float(knots[-1])
    if not (lo <= a < b <= hi):
        raise ArgumentError(f"{name} range [{_num(a)}, {_num(b)}] is not an increasing range "
                         f"inside the knot domain [{_num(lo)}, {_num(hi)}]")  # fmt: skip
    p = degree
    for x in (a, b):
        if lo < x < hi:
            for _ in range(p - int(np.count_nonzero(knots == x))):
                knots, ctrl = _insert_knot(knots, p, ctrl, x)
    first = int(np.count_nonzero(knots < a)) + int(np.count_nonzero(knots == a)) - p - 1
    last = int(np.count_nonzero(knots < b)) - 1
    inner = knots[(knots > a) & (knots < b)]
    new_knots = np.r_[[a] * (p + 1), inner, [b] * (p + 1)]
    return new_knots, ctrl[first : last + 1]


# ----------------------------------------------------------------------------- files


def _nested_numbers(value, field: str, depth: int, points: bool = False):
    """Check ``value`` is a rectangular nested list of finite numbers ``depth`` deep.

    With ``points``, every innermost list must be a point ``[x, y, z]``; the
    error then names that point (``control_points[i][j]``), whichever row it is in.
    """
    if depth == 0:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise SurfaceFieldError(field, f"expected a number, got {show(value)}")
        try:
            number = float(value)
        except OverflowError:  # an integer beyond the float range
            number = math.inf
        if not math.isfinite(number):
            raise SurfaceFieldError(field, f"must be finite, got {show(value)}")
        return number
    if not isinstance(value, list | tuple):
        raise SurfaceFieldError(field, f"expected a list, got {show(value)}")
    rows = [_nested_numbers(x, f"{field}[{i}]", depth - 1, points) for i, x in enumerate(value)]
    if points and depth == 1 and len(rows) != 3:
        raise SurfaceFieldError(field, f"expected [x, y, z], got {len(rows)} numbers")
    if depth > 1 and rows:
        n0 = len(rows[0])
        for i, r in enumerate(rows):
            if len(r) != n0:
                raise SurfaceFieldError(
                    f"{field}[{i}]", f"expected {n0} entries like {field}[0], got {len(r)}"
                )
    return rows


def surface_from_mapping(data, prefix: str = "") -> NurbsSurface:
    """Build a surface from a docs/conventions.md mapping.

    Raises
    ------
    SurfaceFieldError
        With ``prefix`` prepended to the field name.
    """
    try:
        if not isinstance(data, dict):
            raise SurfaceFieldError("(surface)", f"expected a mapping, got {kind(data)}")
        unknown = sorted(str(k) for k in data if k not in _KEYS)
        if unknown:
            raise SurfaceFieldError(
                unknown[0], f"unknown field (expected one of: {', '.join(_KEYS)})"
            )
        for key in ("degree_u", "degree_v", "knots_u", "knots_v", "control_points"):
            if key not in data:
                raise SurfaceFieldError(key, "missing")
        if data.get("type", "nurbs") != "nurbs":
            raise SurfaceFieldError("type", f"expected 'nurbs', got {show(data['type'])}")
        if data.get("units", "mm") != "mm":
            raise SurfaceFieldError("units", f"must be 'mm', got {show(data['units'])}")
        ku = _nested_numbers(data["knots_u"], "knots_u", 1)
        kv = _nested_numbers(data["knots_v"], "knots_v", 1)
        cp = _nested_numbers(data["control_points"], "control_points", 3, points=True)
        w = data.get("weights")
        if w is not None:
            w = _nested_numbers(w, "weights", 2)
        return NurbsSurface(
            data["degree_u"], data["degree_v"], np.array(ku), np.array(kv),
            np.array(cp, dtype=float).reshape(len(cp), len(cp[0]) if cp else 0, 3),
            None if w is None else np.array(w, dtype=float),
        )  # fmt: skip
    except SurfaceFieldError as exc:
        if prefix:
            raise SurfaceFieldError(f"{prefix}{exc.field}", exc.problem) from None
        raise


def surface_to_mapping(surface: NurbsSurface) -> dict:
    """The docs/conventions.md mapping of a surface (plain Python floats)."""
    return {
        "type": "nurbs",
        "degree_u": surface.degree_u,
        "degree_v": surface.degree_v,
        "knots_u": [float(x) for x in surface.knots_u],
        "knots_v": [float(x) for x in surface.knots_v],
        "control_points": surface.control_points.tolist(),
        "weights": surface.weights.tolist(),
        "units": "mm",
    }


def _yaml_float(x) -> str:
    # repr is exact; YAML 1.1 (PyYAML) reads "1e-05" as a string, so give it a dot.
    s = repr(float(x))
    if "e" in s and "." not in s:
        s = s.replace("e", ".0e", 1)
    return s


def _flow(values) -> str:
    return "[" + ", ".join(_yaml_float(x) for x in values) + "]"


def save_surface(path, surface: NurbsSurface) -> None:
    """Write ``surface`` as a docs/conventions.md YAML file, atomically.

    Floats are written as their exact ``repr``, so `load_surface` gives the
    identical arrays back.
    """
    lines = [
        "type: nurbs",
        f"degree_u: {surface.degree_u}",
        f"degree_v: {surface.degree_v}",
        f"knots_u: {_flow(surface.knots_u)}",
        f"knots_v: {_flow(surface.knots_v)}",
        "control_points:",
    ]
    for row in surface.control_points:
        lines.append("  - [" + ", ".join(_flow(p) for p in row) + "]")
    lines.append("weights:")
    for row in surface.weights:
        lines.append(f"  - {_flow(row)}")
    lines.append("units: mm")
    write_text(path, "\n".join(lines) + "\n")


def _read_mapping(path: Path):
    """The file's data by the bounded readers (`sculptcam.yamlsafe`: no YAML anchors or
    aliases, nothing nested deeper than its MAX_DEPTH); an error without a line names
    ``(file)``."""
    try:
        if path.suffix.lower() == ".json":
            return load_json(path)
        return load_yaml(path)
    except InputError as exc:
        if exc.field is not None:
            raise
        raise InputError(exc.problem, path, "(file)") from exc


def _load_mapping_file(path: Path, index: int) -> NurbsSurface:
    data = _read_mapping(path)
    if isinstance(data, dict) and "surfaces" in data:
        extra = sorted(str(k) for k in data if k != "surfaces")
        if extra:
            raise InputError("unknown field next to 'surfaces' (expected only 'surfaces')",
                             path, extra[0])  # fmt: skip
        items = data["surfaces"]
        if not isinstance(items, list) or not items:
            raise InputError("expected a non-empty list of surfaces", path, "surfaces")
        prefix = lambda i: f"surfaces[{i}]."  # noqa: E731
    else:
        items = [data]
        prefix = lambda i: ""  # noqa: E731
    if isinstance(index, bool) or not isinstance(index, int) or not 0 <= index < len(items):
        raise InputError(
            f"out of range: file has {len(items)} surface{'s' if len(items) != 1 else ''}, "
            f"got {index!r}",
            path,
            "index",
        )
    try:
        return surface_from_mapping(items[index], prefix(index))
    except SurfaceFieldError as exc:
        raise InputError(exc.problem, path, exc.field) from exc


#: mm: the largest |coordinate| a control point (or an obstacle vertex) may have; no
#: machine is 100 m long, and squares of such numbers stay far from overflow
MAX_COORDINATE = 1e5
#: most the largest weight may exceed the smallest by, as a factor
WEIGHT_RATIO = 1e12
#: points per side of the grid the regularity check evaluates the normal on
REGULAR_GRID = 17
#: relative size of |Su × Sv| below which a point is degenerate (`frames.DEGENERATE_TOL`)
_DEGENERATE_TOL = 1e-9


def check_area(surface: NurbsSurface, path) -> None:
    """InputError naming the file when the surface has (numerically) no area.

    That is when its normal Su × Sv vanishes (relative to |Su|² + |Sv|², as in
    `frames`) at every point of a `REGULAR_GRID`² grid over its whole domain: every
    control point the same point, or all on one line. A surface degenerate only
    at some points (a pole, a collapsed edge) has an area: `frames` gives those
    points the limit normal.
    """
    n = REGULAR_GRID
    s, t = np.meshgrid(np.linspace(0.0, 1.0, n), np.linspace(0.0, 1.0, n), indexing="ij")
    u, v = surface.from_normalized(s.ravel(), t.ravel())
    with np.errstate(all="ignore"):
        _, su, sv = surface.first_derivatives(u, v)
        size = np.linalg.norm(np.cross(su, sv), axis=-1)
        scale = 0.5 * (np.einsum("...i,...i", su, su) + np.einsum("...i,...i", sv, sv))
        regular = np.isfinite(size) & (size > _DEGENERATE_TOL * scale) & (scale > 0)
    if not regular.any():
        raise InputError(
            f"the surface has no area: its normal Su × Sv vanishes at all {n} × {n} points of "
            "a grid over its domain (are the control points all one point, or on one line?)",
            path,
            "control_points",
        )


def check_machinable(surface: NurbsSurface, path) -> None:
    """InputError naming the file and field for a surface no machine can cut.

    - a control point with a coordinate beyond ±`MAX_COORDINATE` mm;
    - weights spread more than `WEIGHT_RATIO` apart (their ratios underflow).
    """
    cp = surface.control_points
    big = np.abs(cp) > MAX_COORDINATE
    if big.any():
        i, j, c = (int(x) for x in np.argwhere(big)[0])
        raise InputError(
            f"coordinate {_num(cp[i, j, c])} mm is beyond ±{MAX_COORDINATE:g} mm",
            path,
            f"control_points[{i}][{j}]",
        )
    w = surface.weights
    if float(w.max()) > WEIGHT_RATIO * float(w.min()):
        i, j = (int(x) for x in np.unravel_index(np.argmin(w), w.shape))
        raise InputError(
            f"weight {_num(w[i, j])} is more than {WEIGHT_RATIO:g} times smaller than the "
            f"largest ({_num(w.max())})",
            path,
            f"weights[{i}][{j}]",
        )


def load_surface(path, index: int = 0) -> NurbsSurface:
    """Read a surface file (YAML/JSON per docs/conventions.md, IGES entity 128, or a
    STEP face).

    Parameters
    ----------
    path : path-like, ``.yaml``, ``.yml``, ``.json``, ``.igs``, ``.iges``, ``.step`` or ``.stp``
    index : int
        Which surface: among ``surfaces:`` of a YAML/JSON file, among the
        entity-128 surfaces of an IGES file in file order, or the face of a STEP
        file (`sculptcam.geometry.io_step`; a trimmed face is refused).

    Raises
    ------
    InputError
        Naming the file and the field for every problem, including a surface
        without area (`check_area`).
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix in (".yaml", ".yml", ".json"):
        surface = _load_mapping_file(path, index)
        check_area(surface, path)
        return surface
    if suffix in (".igs", ".iges"):
        from sculptcam.geometry.io_iges import load_iges_surface

        surface = load_iges_surface(path, index)
        check_area(surface, path)
        return surface
    if suffix in (".step", ".stp"):
        from sculptcam.geometry.io_step import load_step_surface

        surface = load_step_surface(path, index)
        check_area(surface, path)
        return surface
    raise InputError(
        f"unknown surface file type {path.suffix!r} (expected .yaml, .yml, .json, .igs, .iges, "
        ".step, .stp)",
        path,
        "(file)",
    )


def grid_uv(surface: NurbsSurface, domain, nu: int, nv: int) -> np.ndarray:
    """Knot-domain parameters of an ``nu × nv`` grid over a normalised sub-rectangle.

    Returns
    -------
    uv : (nu * nv, 2) float, u-major (index ``i * nv + j``)
    """
    (s0, s1), (t0, t1) = domain
    s, t = np.meshgrid(np.linspace(s0, s1, nu), np.linspace(t0, t1, nv), indexing="ij")
    u, v = surface.from_normalized(s.ravel(), t.ravel())
    return np.column_stack([u, v])
