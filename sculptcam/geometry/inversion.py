"""Point inversion and plane sections of a NURBS surface.

- `closest_point`: foot points of 3D points on the surface (projected Newton
  on ``½|S − P|²`` inside the knot domain, started from the nearest samples
  of a grid).
- `intersect_plane`: march the curve surface ∩ plane in equal chord steps.
- `point_on_plane_curve`: the point on that curve at a given chord distance.

Tolerances: a curve point is accepted when it is on the plane and at the
wanted chord distance to within ``1e-12 · max(1, |S|)`` mm; the Newton solves
stop when the parameter update is below 1e-15 of the domain. All parameters
are in the surface's knot domain.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from sculptcam.errors import ArgumentError, SculptcamError
from sculptcam.geometry.surface import NurbsSurface

_REL = 1e-12
_UV_STOP = 1e-15


def _dot(a, b):
    return np.einsum("...i,...i->...", a, b)


def _bounds(surface):
    (u0, u1), (v0, v1) = surface.domain
    lo, hi = np.array([u0, v0]), np.array([u1, v1])
    return lo, hi, hi - lo


# ----------------------------------------------------------------------------- closest point


def closest_point(surface: NurbsSurface, points, *, start_uv=None, grid=(41, 41), max_iter=60):
    """Closest surface points (foot points) of 3D points.

    Parameters
    ----------
    surface : NurbsSurface
    points : (n, 3) or (3,) float, mm, part frame
    start_uv : (2,) or (n, 2) float, optional
        Newton start in the knot domain. Without it, the 3 nearest samples of a
        ``grid`` (uniform in normalised parameters, `scipy.spatial.cKDTree`)
        are each tried and the nearest result kept.
    grid : (int, int)
        Sample grid size when ``start_uv`` is None.
    max_iter : int
        Newton iteration cap.

    Returns
    -------
    uv : (n, 2) float, knot domain
    foot : (n, 3) float, mm; ``S(uv)``
    distance : (n,) float, mm; ``|points − foot|``

    Notes
    -----
    Newton uses the full Hessian of ``½|S − P|²`` when it is positive
    definite, else Gauss–Newton; bound constraints are handled by fixing a
    parameter that sits on its bound while the gradient pushes outward
    (projected Newton) plus a backtracking line search, so at an interior
    result ``S − P`` is normal to the tangent plane and at a boundary result
    it is normal to the boundary curve (or the result is a corner). The
    result is a local minimum; the grid starts make it the global one unless
    the grid is too coarse for the surface.
    """
    P = np.asarray(points, dtype=float).reshape(-1, 3)
    n = len(P)
    lo, hi, _ = _bounds(surface)
    if start_uv is None:
        s = np.linspace(0.0, 1.0, grid[0])
        t = np.linspace(0.0, 1.0, grid[1])
        U, V = surface.from_normalized(*np.meshgrid(s, t, indexing="ij"))
        samples = surface.evaluate(U, V).reshape(-1, 3)
        k = min(3, len(samples))
        _, idx = cKDTree(samples).query(P, k=k)
        idx = idx.reshape(n, k)
        starts = np.stack([U.ravel()[idx], V.ravel()[idx]], axis=-1)
    else:
        k = 1
        starts = np.broadcast_to(np.asarray(start_uv, dtype=float), (n, 2))[:, None, :]
    targets = np.repeat(P, k, axis=0)
    uv = _project_newton(surface, targets, starts.reshape(-1, 2), lo, hi, max_iter)
    foot = surface.evaluate(uv[:, 0], uv[:, 1])
    dist = np.linalg.norm(foot - targets, axis=1).reshape(n, k)
    best = np.argmin(dist, axis=1)
    pick = np.arange(n) * k + best
    return uv[pick], foot[pick], dist[np.arange(n), best]


def _objective(surface, P, uv):
    r = surface.evaluate(uv[:, 0], uv[:, 1]) - P
    return 0.5 * _dot(r, r)


def _project_newton(surface, P, uv, lo, hi, max_iter):
    uv = np.clip(np.array(uv, dtype=float), lo, hi)
    width = hi - lo
    active = np.ones(len(uv), bool)
    for _ in range(max_iter):
        i = np.flatnonzero(active)
        if i.size == 0:
            break
        d = surface.derivatives(uv[i, 0], uv[i, 1])
        r = d.S - P[i]
        g = np.stack([_dot(r, d.Su), _dot(r, d.Sv)], -1)
        jj = np.stack([_dot(d.Su, d.Su), _dot(d.Su, d.Sv), _dot(d.Sv, d.Sv)], -1)
        hh = jj + np.stack([_dot(r, d.Suu), _dot(r, d.Suv), _dot(r, d.Svv)], -1)
        pd = (hh[:, 0] > 0) & (hh[:, 0] * hh[:, 2] - hh[:, 1] ** 2 > 1e-12 * jj[:, 0] * jj[:, 2])
        H = np.where(pd[:, None], hh, jj)  # Gauss–Newton where the Hessian is not PD
        cur = uv[i]
        fixed = ((cur <= lo) & (g > 0)) | ((cur >= hi) & (g < 0))
        step = np.zeros_like(cur)
        both = ~fixed[:, 0] & ~fixed[:, 1]
        det = H[:, 0] * H[:, 2] - H[:, 1] ** 2
        with np.errstate(invalid="ignore", divide="ignore"):
            su = -(H[:, 2] * g[:, 0] - H[:, 1] * g[:, 1]) / det
            sv = -(H[:, 0] * g[:, 1] - H[:, 1] * g[:, 0]) / det
            only_u = ~fixed[:, 0] & fixed[:, 1]
            only_v = fixed[:, 0] & ~fixed[:, 1]
            step[:, 0] = np.where(both, su, np.where(only_u, -g[:, 0] / H[:, 0], 0.0))
            step[:, 1] = np.where(both, sv, np.where(only_v, -g[:, 1] / H[:, 2], 0.0))
        step = np.where(np.isfinite(step), step, 0.0)
        f0 = 0.5 * _dot(r, r)
        # f is only known to about ε·|S|·|r|: accept Newton steps within that noise
        f_noise = 1e-14 * np.linalg.norm(d.S, axis=1).clip(1.0) * (np.sqrt(2 * f0) + 1e-14)
        new = np.clip(cur + step, lo, hi)
        todo = np.ones(len(i), bool)
        for _ls in range(40):
            f1 = _objective(surface, P[i[todo]], new[todo])
            ok = f1 <= f0[todo] + f_noise[todo]
            t = np.flatnonzero(todo)
            todo[t[ok]] = False
            if not todo.any():
                break
            step[todo] *= 0.5
            new[todo] = np.clip(cur[todo] + step[todo], lo, hi)
        new[todo] = cur[todo]  # no decrease found: at the minimum to rounding
        moved = np.abs(new - cur) / width
        uv[i] = new
        active[i] = ~(np.all(moved <= _UV_STOP, axis=1) | todo)
    return uv


# ----------------------------------------------------------------------------- plane sections


def _unit_or_raise(a):
    """``a / |a|`` for one vector; ValueError for a zero (or NaN) vector.

    (Not `frames._unit`, which maps zero vectors to zero, row-wise.)
    """
    a = np.asarray(a, dtype=float)
    n = np.linalg.norm(a)
    if not n > 0:
        raise ArgumentError(f"zero vector {a.tolist()}")
    return a / n


def _curve_tangent(surface, uv, m):
    """(uv tangent scaled to unit 3D speed, 3D unit tangent) of the plane-section curve."""
    _, Su, Sv = surface.first_derivatives(uv[0], uv[1])
    gu, gv = _dot(Su, m), _dot(Sv, m)
    tuv = np.array([-gv, gu])
    t3 = tuv[0] * Su + tuv[1] * Sv
    speed = np.linalg.norm(t3)
    if not speed > 1e-14 * max(1.0, np.linalg.norm(Su) * np.linalg.norm(Sv)):
        raise ArgumentError(
            f"the plane is tangent to the surface (or the surface is degenerate) at uv "
            f"{uv.tolist()}: the section curve has no direction there"
        )
    return tuv / speed, t3 / speed


def _onto_plane(surface, uv, p0, m, lo, hi):
    """Minimal-norm Newton onto the plane (start points)."""
    uv = np.clip(np.array(uv, dtype=float), lo, hi)
    for _ in range(50):
        S, Su, Sv = surface.first_derivatives(uv[0], uv[1])
        F = _dot(S - p0, m)
        g = np.array([_dot(Su, m), _dot(Sv, m)])
        if abs(F) <= _REL * max(1.0, np.linalg.norm(S)) or not g @ g > 0:
            break
        uv = np.clip(uv - F * g / (g @ g), lo, hi)
    return uv


def _chord_newton(surface, uv, centre, h, p0, m, lo, hi, width):
    """Solve (S − p0)·m = 0, |S − centre| = h from ``uv``.

    Returns ('ok', uv), ('out', uv_outside) when an iterate leaves the domain,
    or ('fail', uv).
    """
    uv = np.array(uv, dtype=float)
    for _ in range(40):
        if not surface.in_domain(*uv):
            return "out", uv
        S, Su, Sv = surface.first_derivatives(*np.clip(uv, lo, hi))
        r = S - centre
        F = np.array([_dot(S - p0, m), 0.5 * (_dot(r, r) - h * h)])
        tol = _REL * max(1.0, np.linalg.norm(S))
        if abs(F[0]) <= tol and abs(F[1]) <= tol * max(h, tol):
            return "ok", np.clip(uv, lo, hi)
        J = np.array([[_dot(Su, m), _dot(Sv, m)], [_dot(r, Su), _dot(r, Sv)]])
        try:
            delta = np.linalg.solve(J, -F)
        except np.linalg.LinAlgError:
            return "fail", uv
        uv = uv + delta
        if np.all(np.abs(delta) <= _UV_STOP * width):
            return ("ok", np.clip(uv, lo, hi)) if surface.in_domain(*uv) else ("out", uv)
    return "fail", uv


def _boundary_point(surface, uv_in, uv_out, p0, m, lo, hi, width):
    """Where the section curve leaves the domain, between uv_in (inside) and uv_out."""
    delta = uv_out - uv_in
    cands = []
    for k in (0, 1):
        for bound in (lo[k], hi[k]):
            if delta[k] != 0:
                a = (bound - uv_in[k]) / delta[k]
                if 0 <= a <= 1 + 1e-9 and (uv_out[k] - bound) * (bound - uv_in[k]) >= 0:
                    cands.append((a, k, bound))
    # also the other edge through each corner, in case the curve leaves through a corner
    for k in (0, 1):
        for bound in (lo[k], hi[k]):
            if not any(c[1] == k and c[2] == bound for c in cands):
                cands.append((np.inf, k, bound))
    best = None
    for a, k, bound in sorted(cands):
        j = 1 - k
        q = uv_in + (0.5 if not np.isfinite(a) else min(a, 1.0)) * delta
        q[k] = bound
        q[j] = np.clip(q[j], lo[j], hi[j])
        for _ in range(50):
            S, Su, Sv = surface.first_derivatives(q[0], q[1])
            F = _dot(S - p0, m)
            dF = _dot(Sv if j == 1 else Su, m)
            if abs(F) <= _REL * max(1.0, np.linalg.norm(S)):
                dist = np.linalg.norm(q - uv_in)
                if best is None or dist < best[0]:
                    best = (dist, q.copy())
                break
            if dF == 0:
                break
            q[j] = np.clip(q[j] - F / dF, lo[j], hi[j])
        if best is not None and np.isfinite(a):
            break
    if best is None:
        return np.clip(uv_out, lo, hi)  # no exact crossing found: clamp (documented)
    return best[1]


def _exit_within(surface, uv, S, uv_out, h, p0, m, lo, hi, width):
    """The boundary point where the curve leaves the domain, if it is within chord h of S."""
    b = _boundary_point(surface, uv, uv_out, p0, m, lo, hi, width)
    on_plane = abs(_dot(surface.evaluate(b[0], b[1]) - p0, m)) <= 1e3 * _REL * max(
        1.0, np.linalg.norm(S)
    )
    if on_plane and np.linalg.norm(surface.evaluate(b[0], b[1]) - S) <= h * (1 + 1e-9):
        return b
    return None


def _chord_step(surface, uv, S, tuv, t3, h, p0, m, lo, hi, width):
    """One chord step of length ``h`` (halved while it converges backward) along ``t3``.

    Returns ('boundary', uv_b, None, h) when the curve leaves the domain within
    the step (``uv_b`` exactly on the boundary), else ('ok', uv_new, S_new, h_used).
    """
    for _halve in range(30):
        pred = uv + h * tuv
        if not surface.in_domain(*pred):
            boundary = _exit_within(surface, uv, S, pred, h, p0, m, lo, hi, width)
            if boundary is not None:
                return "boundary", boundary, None, h
            pred = np.clip(pred, lo, hi)  # the curve turns back inside: march on
        status, new = _chord_newton(surface, pred, S, h, p0, m, lo, hi, width)
        if status == "ok":
            S_new = surface.evaluate(new[0], new[1])
            if _dot(S_new - S, t3) > 0:
                return "ok", new, S_new, h
            # converged backward: the step is too long for the curvature
        elif status == "out":
            boundary = _exit_within(surface, uv, S, new, h, p0, m, lo, hi, width)
            if boundary is not None:
                return "boundary", boundary, None, h
            # a Newton overshoot, not a real exit: retry shorter
        h *= 0.5
    raise SculptcamError(f"plane section marching failed near uv {uv.tolist()}")


def _march(surface, uv_start, p0, m, direction, step, max_length, stop_chord=None):
    lo, hi, width = _bounds(surface)
    if not step > 0:
        raise ArgumentError(f"step must be > 0, got {step}")
    uv = _onto_plane(surface, uv_start, p0, m, lo, hi)
    S0 = surface.evaluate(uv[0], uv[1])
    close_tol = 1e3 * _REL * max(1.0, np.linalg.norm(S0))  # "back at the start", mm
    tuv, t3 = _curve_tangent(surface, uv, m)
    if _dot(t3, direction) < 0:
        tuv, t3 = -tuv, -t3
    pts = [uv]
    total = 0.0
    S = S0
    for _ in range(10_000_000):
        h = min(step, max_length - total)
        if h <= 0:
            break
        if stop_chord is None and total > 2.5 * step:
            # Near the start after going round: aim the step exactly at it, if the curve
            # heads there. It is an ordinary step, so it finds a boundary exit on the
            # way (a gap in the loop narrower than the step), and closure is declared
            # only when it really lands on the start.
            to_start = S0 - S
            chord = np.linalg.norm(to_start)
            if close_tol < chord < step and chord <= h and _dot(t3, to_start) > 0:
                h = chord
        status, new, S_new, h = _chord_step(surface, uv, S, tuv, t3, h, p0, m, lo, hi, width)
        if status == "boundary":
            if np.any(np.abs(new - uv) > _UV_STOP * width):
                pts.append(new)
            break
        total += h
        chord_start = np.linalg.norm(S_new - S0)
        if stop_chord is None and total > 2.5 * step and chord_start <= close_tol:
            pts.append(pts[0].copy())  # closed section loop: back at the start, exactly
            break
        pts.append(new)
        if stop_chord is not None and chord_start >= stop_chord:
            break
        t_prev = t3
        tuv, t3 = _curve_tangent(surface, new, m)
        if _dot(t3, t_prev) < 0:
            tuv, t3 = -tuv, -t3
        uv, S = new, S_new
    return np.array(pts)


def intersect_plane(
    surface: NurbsSurface,
    uv_start,
    plane_point,
    plane_normal,
    direction,
    step: float,
    max_length: float = np.inf,
) -> np.ndarray:
    """March the section curve surface ∩ plane from ``uv_start``.

    Parameters
    ----------
    surface : NurbsSurface
    uv_start : (2,) float, knot domain; a point on the plane (it is first
        corrected onto the plane, minimal-norm Newton)
    plane_point : (3,) float, mm
    plane_normal : (3,) float, any length
    direction : (3,) float, part frame; the march goes the way whose 3D tangent
        has a positive component along it
    step : float, mm
        Chord length between consecutive points (exact, except that a step is
        halved when the curve turns too sharply for it, and the last one).
    max_length : float, mm
        Stop after this total chord length (the last step is shortened so the
        sum is exactly ``max_length``).

    Returns
    -------
    uv : (k, 2) float, knot domain; ``uv[0]`` is the start. The march ends on
        the domain boundary (last point exactly on it, and on the plane), at
        ``max_length``, or — for a closed section loop inside the domain — by
        repeating the start point. Closure is declared only when, after going
        round, a chord step aimed at the start (checked for a boundary exit like
        every step) lands exactly on it; a gap in the loop narrower than the step
        therefore ends the march on the boundary at the gap's far side.

    Raises
    ------
    ValueError
        If the plane is tangent to the surface where the march needs a
        direction, or ``step`` is not positive.
    """
    p0 = np.asarray(plane_point, dtype=float)
    m = _unit_or_raise(plane_normal)
    return _march(surface, uv_start, p0, m, np.asarray(direction, float), step, max_length)


def point_on_plane_curve(
    surface: NurbsSurface,
    uv_start,
    plane_point,
    plane_normal,
    direction,
    distance: float,
    *,
    substeps: int = 1,
):
    """The point of the section curve at chord distance ``distance`` from ``S(uv_start)``.

    Follows the curve surface ∩ plane from ``uv_start`` in the sense of
    ``direction`` (as `intersect_plane`, in ``substeps`` chord steps of
    ``distance / substeps``) to its first point whose chord distance from the
    start is exactly ``distance`` (solved by Newton on the plane and the
    sphere of radius ``distance`` about the start).

    Parameters
    ----------
    substeps : int, ≥ 1
        1 (default, about 1 ms) solves directly from the tangent predictor,
        right for step-forward/step-over distances well below the section's
        radius of curvature; more sub-steps follow a section that turns
        sharply within ``distance`` more safely. A step that would converge
        backward is halved automatically either way.

    Returns
    -------
    uv : (2,) float, knot domain, or None when the curve reaches the domain
        boundary (or closes on itself) before getting that far.
    """
    if not distance > 0:
        raise ArgumentError(f"distance must be > 0, got {distance}")
    if not (isinstance(substeps, int) and substeps >= 1):
        raise ArgumentError(f"substeps must be an integer >= 1, got {substeps!r}")
    p0 = np.asarray(plane_point, dtype=float)
    m = _unit_or_raise(plane_normal)
    lo, hi, width = _bounds(surface)
    pts = _march(
        surface, uv_start, p0, m, np.asarray(direction, float), distance / substeps, np.inf,
        distance,
    )  # fmt: skip
    if len(pts) < 2:
        return None
    S0 = surface.evaluate(pts[0, 0], pts[0, 1])
    last = surface.evaluate(pts[-1, 0], pts[-1, 1])
    c_b = np.linalg.norm(last - S0)
    if c_b < distance * (1 - 1e-12):
        return None
    if abs(c_b - distance) <= _REL * max(1.0, np.linalg.norm(S0)):
        return pts[-1]  # the last chord step already ended on the sphere
    before = surface.evaluate(pts[-2, 0], pts[-2, 1])
    c_a = np.linalg.norm(before - S0)
    f = (distance - c_a) / (c_b - c_a) if c_b > c_a else 1.0
    start = pts[-2] + f * (pts[-1] - pts[-2])  # chord-interpolated start between the bracket
    status, uv = _chord_newton(surface, start, S0, distance, p0, m, lo, hi, width)
    if status != "ok":
        return None
    return uv
