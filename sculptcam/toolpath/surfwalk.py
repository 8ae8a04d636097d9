"""Walking on the part surface: plane sections, chords and boundary crossings.

Everything here works in the surface's own knot domain, restricted to the
machining rectangle (the job's ``surface.domain`` mapped to knots). A `Patch`
wraps any surface object with ``evaluate(u, v)`` and ``derivatives(u, v)``
(`sculptcam.geometry.surface.NurbsSurface`) plus that rectangle and the normal
sign (docs/conventions.md: the normal points toward the tool).

The tool-path algorithms of §5 of the paper all move along *plane sections*
of the surface: the normal plane along a cutting direction (initial path, RH
correction), the instantaneous plane ⟂ the feed (step-over), a vertical plane
(iso-planar). `trace_sections` marches many such curves at once (vectorised
over rows), with a fixed arclength step, a Newton corrector onto the plane and
an exact stop on the rectangle's boundary (the last point lies on it).
Arclength is the sum of chords of that step (error ≈ step³κ²/24 per step).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from sculptcam.geometry.frames import DEGENERATE_TOL, local_geometry


def unit(a: np.ndarray) -> np.ndarray:
    """Rows of ``a`` scaled to unit length (zero rows stay zero)."""
    a = np.asarray(a, dtype=float)
    # np.linalg.norm(a, axis=-1, keepdims=True) without its wrapper (the same ufuncs)
    n = np.sqrt(np.add.reduce(a * a, axis=-1, keepdims=True))
    return np.divide(a, n, out=np.zeros_like(a), where=n > 1e-300)


def _norm(a: np.ndarray, axis: int) -> np.ndarray:
    """``np.linalg.norm(a, axis=axis)`` of a real float array without its wrapper: the
    same ``sqrt(add.reduce(a * a, axis))`` numpy computes for one axis."""
    return np.sqrt(np.add.reduce(a * a, axis=axis))


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``np.cross`` of 3-vectors (…, 3), broadcast: the same products and differences
    in the same order (so the same bits), without its axis handling (the planners
    make ~80 000 such calls on a few rows each)."""
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    if a.ndim == 1 and b.ndim == 1:  # elementwise products: the same bits on a row
        return cross(a[None], b[None])[0]
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    cp = np.empty(np.broadcast_shapes(a.shape, b.shape))
    cp0, cp1, cp2 = cp[..., 0], cp[..., 1], cp[..., 2]
    np.multiply(a1, b2, out=cp0)
    tmp = np.multiply(a2, b1)
    cp0 -= tmp
    np.multiply(a2, b0, out=cp1)
    np.multiply(a0, b2, out=tmp)
    cp1 -= tmp
    np.multiply(a0, b1, out=cp2)
    np.multiply(a1, b0, out=tmp)
    cp2 -= tmp
    return cp


#: the ufunc ``np.clip`` calls after its argument checks
_CLIP = getattr(getattr(np, "_core", None), "umath", None)
_CLIP = getattr(_CLIP, "clip", None) or np.clip


class _SplineCalls:
    """Direct calls of a `NurbsSurface`'s tensor-product spline (scipy's
    ``NdBSpline``), for the planners' many small evaluations.

    ``surface.evaluate`` and ``first_derivatives`` spend ~60 µs per call checking
    and reshaping around ~8 µs of spline evaluation; the planners make ~400 000
    such calls on a chair-seat plan. This does what those methods do — the same
    clamp into the knot domain, the same compiled evaluation (scipy's
    ``_dierckx.evaluate_ndbspline``, with the arguments ``NdBSpline.__call__``
    builds), the same rational arithmetic — so the values are the same to the
    bit (tests/test_paths_speed.py compares them). `build` returns None where
    the surface or scipy is not what this expects; NaN input goes the slow way
    (so the surface raises its own error).
    """

    def __init__(self, spline, box, evaluate):
        c = spline._c
        c1 = c.reshape(c.shape[:2] + (-1,))
        self._args = (spline._t, spline._len_t, spline._k)
        self._tail = (
            bool(spline.extrapolate),
            c1.ravel(),
            c1.shape[-1],
            np.asarray([st // c1.dtype.itemsize for st in c1.strides], dtype=np.int64),
            spline._indices_k1d,
        )
        self._width = c.shape[2:]
        self._lo, self._hi = box[0], box[1]
        self._eval = evaluate
        self._nu = {o: np.asarray(o, dtype=np.int64) for o in ((0, 0), (1, 0), (0, 1))}

    @classmethod
    def build(cls, surface):
        try:
            from scipy.interpolate import NdBSpline, _dierckx

            from sculptcam.geometry.surface import NurbsSurface
        except ImportError:  # pragma: no cover - another scipy layout
            return None
        spline = getattr(surface, "_spline", None)
        box = getattr(surface, "_box", None)
        evaluate = getattr(_dierckx, "evaluate_ndbspline", None)
        needed = ("_c", "_t", "_len_t", "_k", "_indices_k1d", "extrapolate")
        if (
            type(surface) is not NurbsSurface
            or type(spline) is not NdBSpline
            or evaluate is None
            or box is None
            or not all(hasattr(spline, a) for a in needed)
            or spline._c.dtype != np.float64
            or spline._c.ndim != 3
        ):
            return None
        calls = cls(spline, box, evaluate)
        return calls if calls.agrees(surface) else None

    def agrees(self, surface) -> bool:
        """The calls give the surface methods' values at the domain's centre, without error.

        The evaluation is scipy's private function: where this scipy's takes
        other arguments or gives other values, `build` falls back to the
        public methods.
        """
        try:
            uv = 0.5 * (np.asarray(self._lo, float) + np.asarray(self._hi, float))
            uv = uv.reshape(1, 2)
            got = (self.points(uv), *self.first(uv))
            want = (surface.evaluate(uv[:, 0], uv[:, 1]),)
            want += surface.first_derivatives(uv[:, 0], uv[:, 1])
            return all(
                np.array_equal(np.reshape(a, -1), np.reshape(b, -1))
                for a, b in zip(got, want, strict=True)
            )
        except (TypeError, ValueError, AttributeError, IndexError):
            # scipy's private call takes other arguments here: the slow, public way
            return False

    def _flat(self, uv):
        """(M, 2) contiguous clamped parameters, or None for NaN (the slow way raises)."""
        xi = np.ascontiguousarray(uv.reshape(-1, 2))
        if np.isnan(xi).any():
            return None
        return np.minimum(np.maximum(xi, self._lo), self._hi)

    def _h(self, xi, shape, order):
        out = self._eval(xi, *self._args, self._nu[order], *self._tail)
        return out.reshape(shape + self._width)

    def points(self, uv):
        xi = self._flat(uv)
        if xi is None:
            return None
        h = self._h(xi, uv.shape[:-1], (0, 0))
        return h[..., :3] / h[..., 3:]

    def first(self, uv):
        xi = self._flat(uv)
        if xi is None:
            return None
        shape = uv.shape[:-1]
        h, hu, hv = (self._h(xi, shape, o) for o in ((0, 0), (1, 0), (0, 1)))
        w = h[..., 3:]
        S = h[..., :3] / w
        return S, (hu[..., :3] - hu[..., 3:] * S) / w, (hv[..., :3] - hv[..., 3:] * S) / w


@dataclass(frozen=True)
class Patch:
    """A surface restricted to a knot-domain rectangle, with the tool-side normal.

    Attributes
    ----------
    surface : object with ``evaluate(u, v)`` and ``derivatives(u, v)``
    bounds : (2, 2) float, ``[[u0, u1], [v0, v1]]``, knot domain
    sign : float, +1 or −1, multiplies ``Su × Sv`` to give the tool-side normal
    """

    surface: object
    bounds: np.ndarray
    sign: float = 1.0
    _calls: object = field(init=False, repr=False, compare=False, default=None)

    def __post_init__(self):
        object.__setattr__(self, "_calls", _SplineCalls.build(self.surface))

    @property
    def lo(self) -> np.ndarray:
        return self.bounds[:, 0]

    @property
    def hi(self) -> np.ndarray:
        return self.bounds[:, 1]

    def clip(self, uv: np.ndarray) -> np.ndarray:
        """``uv`` clamped into the rectangle."""
        b = self.bounds
        return _CLIP(uv, b[:, 0], b[:, 1])

    def inside(self, uv: np.ndarray, tol: float = 0.0) -> np.ndarray:
        """Rows of ``uv`` inside the rectangle (with absolute slack ``tol``)."""
        return np.all((uv >= self.lo - tol) & (uv <= self.hi + tol), axis=-1)

    def points(self, uv: np.ndarray) -> np.ndarray:
        """Surface points at ``uv`` (…, 2) → (…, 3), mm."""
        uv = self.clip(np.asarray(uv, dtype=float))
        if self._calls is not None and uv.shape[-1:] == (2,):
            out = self._calls.points(uv)
            if out is not None:
                return out
        return self.surface.evaluate(uv[..., 0], uv[..., 1])

    def local(self, uv: np.ndarray, second: bool = False) -> dict:
        """Point, first derivatives, unit normal (and the second fundamental form).

        Returns a dict with ``S, Su, Sv, n`` (…, 3) and, with ``second``,
        ``L, M, N`` (…,) (second fundamental form coefficients with ``n``).
        """
        uv = self.clip(np.asarray(uv, dtype=float))
        if not second:
            # the same S, Su, Sv as `derivatives` (same evaluations, same arithmetic)
            # without the three second-order evaluations nobody reads here
            got = None
            if self._calls is not None and uv.shape[-1:] == (2,):
                got = self._calls.first(uv)
            if got is None and hasattr(self.surface, "first_derivatives"):
                got = self.surface.first_derivatives(uv[..., 0], uv[..., 1])
            if got is not None:
                S, Su, Sv = got
                return {"S": S, "Su": Su, "Sv": Sv, "n": self._normals(uv, Su, Sv)}
        d = self.surface.derivatives(uv[..., 0], uv[..., 1])
        n = self._normals(uv, d.Su, d.Sv)
        out = {"S": d.S, "Su": d.Su, "Sv": d.Sv, "n": n}
        if second:
            out["L"] = np.add.reduce(d.Suu * n, axis=-1)
            out["M"] = np.add.reduce(d.Suv * n, axis=-1)
            out["N"] = np.add.reduce(d.Svv * n, axis=-1)
        return out

    def _normals(self, uv: np.ndarray, Su: np.ndarray, Sv: np.ndarray) -> np.ndarray:
        """Unit normals toward the tool; where Su × Sv vanishes (a pole, a collapsed
        edge: |Su × Sv| ≤ `frames.DEGENERATE_TOL` · (|Su|² + |Sv|²) / 2, whose direction
        is rounding noise) the limit normal there (`frames.local_geometry`)."""
        c = cross(Su, Sv)
        n = unit(c) * self.sign
        size = np.add.reduce(Su * Su, axis=-1) + np.add.reduce(Sv * Sv, axis=-1)
        scale = 0.5 * DEGENERATE_TOL * size
        bad = ~(np.add.reduce(c * c, axis=-1) > scale * scale)
        if not bad.any():
            return n
        n = np.array(n, dtype=float)
        n[bad] = local_geometry(self.surface, uv[bad][:, 0], uv[bad][:, 1], self.sign).normals
        return n

    def to_uv_direction(self, g: dict, t: np.ndarray) -> np.ndarray:
        """Parameter direction ``duv`` whose image ``Su du + Sv dv`` best matches ``t``."""
        E = np.add.reduce(g["Su"] * g["Su"], axis=-1)
        F = np.add.reduce(g["Su"] * g["Sv"], axis=-1)
        G = np.add.reduce(g["Sv"] * g["Sv"], axis=-1)
        a = np.add.reduce(g["Su"] * t, axis=-1)
        b = np.add.reduce(g["Sv"] * t, axis=-1)
        det = E * G - F * F
        det = np.where(np.abs(det) < 1e-300, 1e-300, det)
        return np.stack([(G * a - F * b) / det, (E * b - F * a) / det], axis=-1)

    def normal_curvature(self, uv: np.ndarray, t: np.ndarray) -> np.ndarray:
        """Normal curvature II(t, t)/I(t, t) along tangent ``t`` (…, 3), 1/mm."""
        g = self.local(uv, second=True)
        tt = t - np.add.reduce(t * g["n"], axis=-1, keepdims=True) * g["n"]
        duv = self.to_uv_direction(g, tt)
        du, dv = duv[..., 0], duv[..., 1]
        II = g["L"] * du * du + 2 * g["M"] * du * dv + g["N"] * dv * dv
        img = g["Su"] * du[..., None] + g["Sv"] * dv[..., None]
        I = np.add.reduce(img * img, axis=-1)
        return np.divide(II, I, out=np.zeros_like(II), where=I > 1e-300)


@dataclass(frozen=True)
class Sections:
    """Plane-section polylines traced from many start points (one row each).

    Attributes
    ----------
    s : (N, K) float, cumulative arclength from the start, non-decreasing, mm
    uv : (N, K, 2) float, knot domain (rows repeat their last point once stopped)
    points : (N, K, 3) float, mm
    end : (N,) float, arclength reached, mm
    hit : (N,) bool, the row stopped on the rectangle's boundary
    """

    s: np.ndarray
    uv: np.ndarray
    points: np.ndarray
    end: np.ndarray
    hit: np.ndarray

    def at(self, s_query: np.ndarray) -> np.ndarray:
        """uv at arclength ``s_query`` (N,) per row, clipped to [0, end]; (N, 2)."""
        s_query = np.minimum(np.maximum(np.asarray(s_query, dtype=float), 0.0), self.end)
        n, k = self.s.shape
        idx = np.empty(n, dtype=int)
        for i in range(n):
            idx[i] = self.s[i].searchsorted(s_query[i], side="right") - 1
        idx = _CLIP(idx, 0, k - 2)
        rows = np.arange(n)
        s0, s1 = self.s[rows, idx], self.s[rows, idx + 1]
        span = s1 - s0
        frac = np.divide(s_query - s0, span, out=np.zeros_like(span), where=span > 1e-15)
        frac = _CLIP(frac, 0.0, 1.0)[:, None]
        return self.uv[rows, idx] * (1 - frac) + self.uv[rows, idx + 1] * frac


def _project_to_plane(patch: Patch, uv, plane_p, plane_n, iterations: int = 3):
    """Newton (minimum-norm in uv) onto the plane ``plane_n · (S − plane_p) = 0``."""
    for _ in range(iterations):
        g = patch.local(uv)
        f = np.add.reduce((g["S"] - plane_p) * plane_n, axis=-1)
        gu = np.add.reduce(g["Su"] * plane_n, axis=-1)
        gv = np.add.reduce(g["Sv"] * plane_n, axis=-1)
        den = gu * gu + gv * gv
        den = np.where(den < 1e-300, 1e-300, den)
        uv = patch.clip(uv - (f / den)[:, None] * np.stack([gu, gv], axis=-1))
    return uv


def _project_fixed(patch: Patch, uv, plane_p, plane_n, g, iterations: int = 3):
    """Chord-Newton onto the plane with the derivatives ``g`` of the step's start (a step
    is short, so the gradient barely changes: linear convergence at a tiny rate)."""
    gu = np.add.reduce(g["Su"] * plane_n, axis=-1)
    gv = np.add.reduce(g["Sv"] * plane_n, axis=-1)
    den = gu * gu + gv * gv
    den = np.where(den < 1e-300, 1e-300, den)
    grad = np.stack([gu, gv], axis=-1) / den[:, None]
    for _ in range(iterations):
        f = np.add.reduce((patch.points(uv) - plane_p) * plane_n, axis=-1)
        uv = patch.clip(uv - f[:, None] * grad)
    return uv


def _onto_boundary(patch: Patch, uv_prev, uv_new, plane_p, plane_n):
    """Where the parameter segment ``uv_prev → uv_new`` leaves the rectangle, on the plane.

    Returns (uv, crossed) with uv on the boundary for crossed rows.
    """
    lo, hi = patch.lo, patch.hi
    d = uv_new - uv_prev
    with np.errstate(divide="ignore", invalid="ignore"):
        t_lo = np.where(uv_new <= lo, (lo - uv_prev) / d, np.inf)
        t_hi = np.where(uv_new >= hi, (hi - uv_prev) / d, np.inf)
    t_lo = np.where(np.isnan(t_lo), 0.0, t_lo)
    t_hi = np.where(np.isnan(t_hi), 0.0, t_hi)
    t_all = np.minimum(t_lo, t_hi)
    which = np.argmin(t_all, axis=1)
    t = _CLIP(t_all[np.arange(len(uv_prev)), which], 0.0, 1.0)
    crossed = np.isfinite(t_all.min(axis=1))
    uv = uv_prev + t[:, None] * d
    rows = np.flatnonzero(crossed)
    if rows.size:
        fixed = which[rows]
        value = np.where(t_lo[rows, fixed] <= t_hi[rows, fixed], lo[fixed], hi[fixed])
        free = 1 - fixed
        sub = uv[rows].copy()
        sub[np.arange(rows.size), fixed] = value
        for _ in range(4):  # 1-D Newton along the boundary edge onto the plane
            g = patch.local(sub)
            f = np.add.reduce((g["S"] - plane_p[rows]) * plane_n[rows], axis=-1)
            dS = np.where(free[:, None] == 0, g["Su"], g["Sv"])
            df = np.add.reduce(dS * plane_n[rows], axis=-1)
            df = np.where(np.abs(df) < 1e-300, 1e-300, df)
            step = f / df
            sub[np.arange(rows.size), free] -= step
            sub = patch.clip(sub)
            sub[np.arange(rows.size), fixed] = value
        uv[rows] = sub
    return uv, crossed


def trace_sections(
    patch: Patch,
    uv0: np.ndarray,
    plane_n: np.ndarray,
    direction: np.ndarray,
    length: np.ndarray | float,
    step: float,
) -> Sections:
    """March the curves surface ∩ plane from ``uv0`` for ``length`` of arclength.

    Parameters
    ----------
    uv0 : (N, 2) float, start points (on their planes), knot domain
    plane_n : (N, 3) float, unit plane normals (planes through S(uv0))
    direction : (N, 3) float, initial direction of travel (projected onto the curve tangent)
    length : (N,) or float, arclength to travel, mm
    step : float, arclength step, mm

    Returns
    -------
    Sections; a row stops early, exactly on the boundary, when it leaves the rectangle.
    """
    uv0 = patch.clip(np.atleast_2d(np.asarray(uv0, dtype=float)))
    n_rows = uv0.shape[0]
    plane_n = unit(np.broadcast_to(plane_n, (n_rows, 3)))
    length = np.broadcast_to(np.asarray(length, dtype=float), (n_rows,)).copy()
    g = patch.local(uv0)
    plane_p = g["S"]
    tangent = unit(cross(g["n"], plane_n))
    flip = np.add.reduce(tangent * np.broadcast_to(direction, (n_rows, 3)), axis=-1) < 0
    tangent[flip] *= -1
    k_steps = int(np.ceil(max(float(length.max(initial=0.0)), 0.0) / step)) + 1
    S_all = np.empty((n_rows, k_steps + 1))
    UV = np.empty((n_rows, k_steps + 1, 2))
    P = np.empty((n_rows, k_steps + 1, 3))
    S_all[:, 0], UV[:, 0], P[:, 0] = 0.0, uv0, plane_p
    s = np.zeros(n_rows)
    active = length > 0
    hit = np.zeros(n_rows, dtype=bool)
    uv, pt = uv0.copy(), plane_p.copy()
    for k in range(1, k_steps + 1):
        rows = np.flatnonzero(active)
        if not rows.size:
            # every row stopped: the rest of each row repeats its last point
            S_all[:, k:] = s[:, None]
            UV[:, k:] = uv[:, None]
            P[:, k:] = pt[:, None]
            break
        # every row still marching (the usual case): views instead of copies
        sel = slice(None) if rows.size == n_rows else rows
        h = np.minimum(step, length[sel] - s[sel])
        gr = patch.local(uv[sel])
        t = unit(cross(gr["n"], plane_n[sel]))
        t *= np.where(np.add.reduce(t * tangent[sel], axis=-1) < 0, -1.0, 1.0)[:, None]
        duv = patch.to_uv_direction(gr, t * h[:, None])
        raw = uv[sel] + duv
        cand = _project_fixed(patch, patch.clip(raw), plane_p[sel], plane_n[sel], gr)
        leaving = ~patch.inside(raw) | np.any((cand <= patch.lo) | (cand >= patch.hi), axis=1)
        new = cand
        stop = np.zeros(rows.size, dtype=bool)
        if np.any(leaving):
            o = np.flatnonzero(leaving)
            target = np.where(patch.inside(raw[o])[:, None], cand[o], raw[o])
            bnd, crossed = _onto_boundary(
                patch, uv[rows[o]], target, plane_p[rows[o]], plane_n[rows[o]]
            )
            new = cand.copy()
            new[o] = np.where(crossed[:, None], bnd, cand[o])
            stop[o] = crossed
        new_pt = patch.points(new)
        chord = _norm(new_pt - pt[sel], -1)
        tangent[sel] = np.where(chord[:, None] > 1e-12, unit(new_pt - pt[sel]), tangent[sel])
        s[sel] += chord
        uv[sel], pt[sel] = new, new_pt
        hit[sel] |= stop
        done = stop | (s[sel] >= length[sel] - 1e-12) | (chord < 1e-12)
        active[rows[done]] = False
        S_all[:, k], UV[:, k], P[:, k] = s, uv, pt
    scale = 1e-12 * np.maximum(1.0, np.abs(patch.bounds).max(axis=1))
    on_edge = np.any((uv <= patch.lo + scale) | (uv >= patch.hi - scale), axis=1)
    hit |= on_edge & (s > 0)
    return Sections(S_all, UV, P, s.copy(), hit)


def subdivide(patch: Patch, uv: np.ndarray, step: float) -> tuple[np.ndarray, np.ndarray]:
    """A uv polyline (n, 2) with each segment split uv-linearly into pieces no longer
    than ``step`` on the surface (measured by the chord of its ends).

    Returns (uv_dense (N, 2), rows (n,) int: where each input row lands)."""
    seg = np.linalg.norm(np.diff(patch.points(uv), axis=0), axis=1)
    pieces = np.maximum(1, np.ceil(seg / step).astype(int))
    parts = [uv[:1]]
    for i, k in enumerate(pieces):
        t = (np.arange(1, k + 1) / k)[:, None]
        parts.append(uv[i] * (1 - t) + uv[i + 1] * t)
    return np.concatenate(parts), np.concatenate([[0], np.cumsum(pieces)]).astype(int)


def chord_deviation(points: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    """Largest distance from ``points`` (k, 3) to the segment ``a``–``b``, with a parabolic
    refinement of the maximum between samples (exact for circular arcs sampled evenly)."""
    if len(points) == 0:
        return 0.0
    ab = b - a
    L2 = float(ab @ ab)
    if L2 < 1e-300:
        d = np.linalg.norm(points - a, axis=1)
    else:
        t = _CLIP((points - a) @ ab / L2, 0.0, 1.0)
        d = np.linalg.norm(points - (a + t[:, None] * ab), axis=1)
    return _refined_max(d)


def _refined_max(d: np.ndarray) -> float:
    """The largest of samples ``d`` (k,), raised to the vertex of the parabola through
    it and its neighbours where that is higher (exact for circular arcs sampled
    evenly)."""
    i = int(np.argmax(d))
    best = float(d[i])
    if 0 < i < len(d) - 1:
        y0, y1, y2 = d[i - 1], d[i], d[i + 1]
        den = y0 - 2 * y1 + y2
        if den < 0:
            best = max(best, float(y1 - (y0 - y2) ** 2 / (8 * den)))
    return best


def chord_ratio(points, normals, a, b, profile: float, inward: float) -> float:
    """Largest deviation of ``points`` (k, 3) from the segment ``a``–``b`` as a fraction
    of its tolerance: ``profile`` where the chord passes above the curve (along the
    ``normals`` (k, 3), material left), ``inward`` where it passes below (into the
    material). Parabolic refinement of the maximum as in `chord_deviation`."""
    if len(points) == 0:
        return 0.0
    ab = b - a
    L2 = float(ab @ ab)
    t = _CLIP((points - a) @ ab / L2, 0.0, 1.0) if L2 >= 1e-300 else np.zeros(len(points))
    gap = (a + t[:, None] * ab) - points
    d = _norm(gap, 1)
    return _refined_max(d / np.where(np.add.reduce(gap * normals, axis=1) < 0.0, inward, profile))


def longest_chord(
    dense: np.ndarray,
    s_dense: np.ndarray,
    endpoint,
    profile: float,
    s_max: float,
    *,
    normals: np.ndarray | None = None,
    inward: float | None = None,
    iterations: int = 40,
) -> float:
    """The largest arclength ``s ≤ s_max`` whose chord from ``dense[0]`` to ``endpoint(s)``
    keeps every curve point within ``profile``.

    Parameters
    ----------
    dense : (K, 3) float, curve points at arclengths ``s_dense`` (K,), ``s_dense[0] = 0``
    endpoint : callable ``s -> (3,)`` exact curve point at arclength ``s``
    profile : float, profile tolerance, mm
    s_max : float, largest admissible step (the curve's end or a cap), mm
    normals, inward : (K, 3) unit surface normals at ``dense`` and the tolerance
        below the surface (mm): with them, ``profile`` bounds the chord only where it
        passes above the curve and ``inward`` where it passes below (`chord_ratio`)
    """
    a = dense[0]
    signed = normals is not None and inward is not None
    if signed:
        normals = np.asarray(normals, dtype=float)

    def dev(s: float) -> float:
        inner = (s_dense > 1e-12) & (s_dense < s - 1e-12)
        if signed:
            return chord_ratio(dense[inner], normals[inner], a, endpoint(s), profile, inward)
        return chord_deviation(dense[inner], a, endpoint(s)) / profile

    if dev(s_max) <= 1.0:
        return float(s_max)
    # first dense node whose chord exceeds its tolerance (all nodes at once), then
    # bisect the bracket
    sel = (s_dense > 1e-12) & (s_dense < s_max)
    nodes, pts = s_dense[sel], dense[sel]
    lo, hi = 0.0, float(s_max)
    if nodes.size:
        ab = pts - a  # chord to node k
        L2 = np.maximum(np.add.reduce(ab * ab, axis=1), 1e-300)
        rel = pts - a  # point j
        t = _CLIP(np.einsum("jd,kd->kj", rel, ab) / L2[:, None], 0.0, 1.0)
        gap = t[..., None] * ab[:, None, :] - rel[None, :, :]
        d = _norm(gap, 2)
        if signed:
            below = np.einsum("kjd,jd->kj", gap, normals[sel]) < 0.0
            d = d / np.where(below, inward, profile)
        else:
            d = d / profile
        before = np.arange(nodes.size)[None, :] < np.arange(nodes.size)[:, None]
        dev_nodes = np.where(before, d, 0.0).max(axis=1)
        over = np.flatnonzero(dev_nodes > 1.0)
        if over.size:
            hi = float(nodes[over[0]])
            lo = float(nodes[over[0] - 1]) if over[0] > 0 else 0.0
        else:
            lo = float(nodes[-1])
    for _ in range(iterations):
        mid = 0.5 * (lo + hi)
        if dev(mid) <= 1.0:
            lo = mid
        else:
            hi = mid
        if hi - lo < 1e-9 * max(1.0, hi):
            break
    return lo
