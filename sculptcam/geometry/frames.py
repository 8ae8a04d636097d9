"""Normals, principal curvatures and local frames (docs/conventions.md).

Conventions
-----------
- ``n`` is the unit normal toward the tool: ``sign · (Su × Sv) / |Su × Sv|``.
- ``κ = II(w, w) / I(w, w)`` with ``II`` from ``Suu·n, Suv·n, Svv·n``: a surface
  bending toward the tool has κ > 0; the outside of a sphere of radius ρ has
  κ = −1/ρ. ``k_max ≥ k_min``.
- Local frame rows ``X_L, Y_L, Z_L``: ``Z_L = n``, ``X_L`` the principal
  direction of ``k_max``, ``Y_L = Z_L × X_L`` (right-handed).

Choices
-------
- Curvatures come from the symmetric shape operator in an orthonormal
  tangent basis (docs/conventions.md); its eigen-pair is taken in closed form,
  ``k = m ± hypot((a − c)/2, b)``, direction angle ``½ atan2(2b, a − c)``, which
  is stable (no ``H² − K``).
- Umbilic/flat: a point is treated as umbilic when
  ``k_max − k_min ≤ umbilic_atol + umbilic_rtol · max(|k_max|, |k_min|)``
  (defaults 1e-9 1/mm and 1e-7). There ``X_L`` is the part +X axis projected
  onto the tangent plane, or +Y projected when the projection of +X is shorter
  than ``ref_tol`` (default 1e-3).
- Sign of ``X_L``: a principal direction is a line; we orient it so its
  part-frame x component is positive, or, when ``|x| ≤ 1e-9``, its y
  component, then z. Neighbouring frames on generic surfaces therefore do not
  flip; the rule can only switch where X_L is perpendicular to +X (e.g. on a
  torus around Z at one azimuth). Callers that walk a path or grid can use
  `align_frames` to keep X_L continuous relative to a neighbour.
- Degenerate points (``|Su × Sv| ≤ 1e-9 · (|Su|² + |Sv|²) / 2``, e.g. the
  collapsed pole edge of `analytic.sphere_cap`): the point itself stays
  exact; the curvatures are extrapolated from three points stepped into the
  domain toward its centre by h, 2h, 4h (h = 1e-3 of the domain in
  normalised parameters): ``k ≈ (8 k(h) − 6 k(2h) + k(4h)) / 3``, which
  removes the O(h) and O(h²) terms (about 1e-9 relative at a spheroid's
  pole, where rounding, growing like ε/h², and truncation balance); the
  normal is the exact limit ``Su × Suv`` (or ``Suv × Sv``) of a collapsed
  edge when it exists, else extrapolated the same way; X_L comes from the
  point at h, re-orthonormalised about the normal (and the umbilic rule
  applies as usual). Such points are flagged in
  ``LocalGeometry.degenerate``; no NaN is ever returned.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sculptcam.errors import ArgumentError
from sculptcam.geometry.surface import NurbsSurface, SurfaceDerivatives

DEGENERATE_TOL = 1e-9
_DEGENERATE_STEP = 1e-3
_SIGN_TOL = 1e-9


@dataclass(frozen=True)
class LocalGeometry:
    """Differential geometry at surface points.

    Attributes
    ----------
    points : (..., 3) float, mm, part frame
    normals : (..., 3) float, unit, toward the tool
    k_max, k_min : (...) float, 1/mm, κ > 0 bending toward the tool, k_max ≥ k_min
    frames : (..., 3, 3) float, rows X_L, Y_L, Z_L, orthonormal, right-handed
    degenerate : (...) bool, True where Su × Sv vanishes (fallback used)
    """

    points: np.ndarray
    normals: np.ndarray
    k_max: np.ndarray
    k_min: np.ndarray
    frames: np.ndarray
    degenerate: np.ndarray


def _dot(a, b):
    return np.einsum("...i,...i->...", a, b)


def _unit(a):
    n = np.linalg.norm(a, axis=-1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(n > 0, a / np.where(n > 0, n, 1), 0.0)


def normal_sign(surface: NurbsSurface, policy: str) -> float:
    """The factor applied to ``Su × Sv`` to get the normal toward the tool.

    Parameters
    ----------
    policy : {'keep', 'flip', 'auto'}
        'keep' → +1, 'flip' → −1, 'auto' → the sign that makes the
        area-weighted mean normal (∑ Su × Sv over a 32 × 32 midpoint grid,
        which avoids degenerate edges) have +Z. A surface whose mean normal has
        zero Z to within 1e-9 of the mean |Su × Sv| (a vertical wall) gets +1.
    """
    if policy == "keep":
        return 1.0
    if policy == "flip":
        return -1.0
    if policy != "auto":
        raise ArgumentError(f"normal policy must be one of 'keep', 'flip', 'auto', got {policy!r}")
    s = (np.arange(32) + 0.5) / 32
    u, v = surface.from_normalized(*np.meshgrid(s, s, indexing="ij"))
    d = surface.derivatives(u, v)
    cross = np.cross(d.Su, d.Sv)
    z = cross[..., 2].sum()
    # a wall (mean normal horizontal to rounding) keeps +1 deterministically
    if abs(z) <= 1e-9 * np.linalg.norm(cross, axis=-1).sum():
        return 1.0
    return -1.0 if z < 0 else 1.0


def shape_operator(d: SurfaceDerivatives, normals):
    """Orthonormal tangent basis and the symmetric shape operator in it.

    Parameters
    ----------
    d : SurfaceDerivatives, (..., 3) arrays
    normals : (..., 3) float, unit, toward the tool

    Returns
    -------
    E1, E2 : (..., 3) float, unit; ``E1 = Su/|Su|``, ``E2 = n × E1``
    K : (..., 2, 2) float, 1/mm, symmetric; ``κ(w) = xᵀ K x`` for the unit tangent
        ``w = x₁ E1 + x₂ E2``. Not meaningful at degenerate points (finite there).
    """
    n = np.asarray(normals, dtype=float)
    e1 = _unit(d.Su)
    e2 = np.cross(n, e1)
    a11 = np.linalg.norm(d.Su, axis=-1)
    a12 = _dot(d.Sv, e1)
    a22 = _dot(d.Sv, e2)
    L, M, N = _dot(d.Suu, n), _dot(d.Suv, n), _dot(d.Svv, n)
    with np.errstate(invalid="ignore", divide="ignore"):
        # A = [[a11, a12], [0, a22]];  A⁻¹ = [[1/a11, −a12/(a11 a22)], [0, 1/a22]]
        i11 = 1 / a11
        i12 = -a12 / (a11 * a22)
        i22 = 1 / a22
        # K = A⁻ᵀ II A⁻¹
        k11 = i11 * i11 * L
        k12 = i11 * (i12 * L + i22 * M)
        k22 = i12 * i12 * L + 2 * i12 * i22 * M + i22 * i22 * N
    K = np.stack([np.stack([k11, k12], -1), np.stack([k12, k22], -1)], -2)
    K = np.where(np.isfinite(K), K, 0.0)
    return e1, e2, K


def _principal(K):
    """Closed-form eigen-pair of symmetric 2×2: (k_max, k_min, cos, sin) of the k_max direction."""
    a, b, c = K[..., 0, 0], K[..., 0, 1], K[..., 1, 1]
    m = (a + c) / 2
    r = np.hypot((a - c) / 2, b)
    phi = 0.5 * np.arctan2(2 * b, a - c)
    return m + r, m - r, np.cos(phi), np.sin(phi)


def _principal_dirs(e1, e2, K):
    """k_max, k_min and the (unoriented) k_max direction in the part frame."""
    k_max, k_min, c, s = _principal(K)
    return k_max, k_min, c[..., None] * e1 + s[..., None] * e2


def _complete(normals, x_dir, k_max, k_min, umbilic_rtol, umbilic_atol, ref_tol):
    """Orient X_L, apply the umbilic rule and stack the frame rows X_L, Y_L, Z_L."""
    # orient the line deterministically: +x, else +y, else +z component
    sgn = np.ones(k_max.shape)
    decided = np.zeros(k_max.shape, bool)
    for axis in range(3):
        comp = x_dir[..., axis]
        take = ~decided & (np.abs(comp) > _SIGN_TOL)
        sgn = np.where(take & (comp < 0), -1.0, sgn)
        decided |= take
    x_dir = x_dir * sgn[..., None]
    umbilic = (k_max - k_min) <= umbilic_atol + umbilic_rtol * np.maximum(
        np.abs(k_max), np.abs(k_min)
    )
    px = np.array([1.0, 0.0, 0.0]) - normals[..., 0:1] * normals
    py = np.array([0.0, 1.0, 0.0]) - normals[..., 1:2] * normals
    use_x = np.linalg.norm(px, axis=-1, keepdims=True) >= ref_tol
    ref = _unit(np.where(use_x, px, py))
    x_dir = np.where(umbilic[..., None], ref, x_dir)
    # re-orthogonalise against n (removes rounding) and complete the frame
    x_dir = _unit(x_dir - _dot(x_dir, normals)[..., None] * normals)
    return np.stack([x_dir, np.cross(normals, x_dir), normals], axis=-2)


def _raw(surface, u, v, sign):
    d = surface.derivatives(u, v)
    cr = np.cross(d.Su, d.Sv)
    size = np.linalg.norm(cr, axis=-1)
    scale = 0.5 * (_dot(d.Su, d.Su) + _dot(d.Sv, d.Sv))
    degenerate = ~(size > DEGENERATE_TOL * scale)
    normals = sign * _unit(cr)
    return d, normals, degenerate


def local_geometry(
    surface: NurbsSurface,
    u,
    v,
    sign: float = 1.0,
    *,
    umbilic_rtol: float = 1e-7,
    umbilic_atol: float = 1e-9,
    ref_tol: float = 1e-3,
) -> LocalGeometry:
    """Points, normals, principal curvatures and local frames.

    Parameters
    ----------
    surface : NurbsSurface
    u, v : array_like, broadcastable, knot domain
    sign : float, ±1
        Normal sign from `normal_sign`.
    umbilic_rtol, umbilic_atol : float
        Umbilic test (module docstring); atol in 1/mm.
    ref_tol : float
        Below this length of the projected +X, the umbilic frame uses +Y.

    Returns
    -------
    LocalGeometry with arrays of the broadcast shape of ``u, v``
    """
    if sign not in (1.0, -1.0):
        raise ArgumentError(f"sign must be +1 or -1, got {sign!r}")
    u, v = np.broadcast_arrays(np.asarray(u, dtype=float), np.asarray(v, dtype=float))
    d, normals, degenerate = _raw(surface, u, v, sign)
    e1, e2, K = shape_operator(d, normals)
    k_max, k_min, x_dir = _principal_dirs(e1, e2, K)
    if np.any(degenerate):
        idx = np.nonzero(degenerate)
        n_fb, kmax_fb, kmin_fb, x_fb = _degenerate_fallback(surface, u[idx], v[idx], sign, d, idx)
        normals, k_max, k_min, x_dir = (a.copy() for a in (normals, k_max, k_min, x_dir))
        normals[idx], k_max[idx], k_min[idx], x_dir[idx] = n_fb, kmax_fb, kmin_fb, x_fb
    frames = _complete(normals, x_dir, k_max, k_min, umbilic_rtol, umbilic_atol, ref_tol)
    return LocalGeometry(d.S, normals, k_max, k_min, frames, degenerate)


def _degenerate_fallback(surface, u, v, sign, d, idx):
    """Normal, curvatures and k_max direction at degenerate points (module docstring)."""
    s, t = surface.to_normalized(u, v)
    ds, dt = 0.5 - s, 0.5 - t
    length = np.hypot(ds, dt)
    length = np.where(length > 0, length, 1.0)
    ds, dt = ds / length, dt / length
    out = []
    for h in (_DEGENERATE_STEP, 2 * _DEGENERATE_STEP, 4 * _DEGENERATE_STEP):
        uh, vh = surface.from_normalized(np.clip(s + h * ds, 0, 1), np.clip(t + h * dt, 0, 1))
        dh, n, _ = _raw(surface, uh, vh, sign)
        e1, e2, K = shape_operator(dh, n)
        out.append((n, *_principal_dirs(e1, e2, K)))
    (n1, a1, b1, x1), (n2, a2, b2, _), (n4, a4, b4, _) = out

    def extrapolate(f1, f2, f4):  # removes the O(h) and O(h²) terms
        return (8 * f1 - 6 * f2 + f4) / 3

    # Normal: at a collapsed edge Sv = 0 (or Su = 0), and Su × Sv ≈ δ (Su × Suv) (or
    # δ (Suv × Sv)); that limit is exact. Use it where it exists and agrees with the
    # stepped normal, else extrapolate the stepped normals.
    Su, Sv, Suv = d.Su[idx], d.Sv[idx], d.Suv[idx]
    lim = np.cross(Su, Suv) + np.cross(Suv, Sv)
    lim = _unit(lim) * np.where(_dot(lim, n1) < 0, -1.0, 1.0)[..., None]
    n = np.where((_dot(lim, n1) > 0.9)[..., None], lim, _unit(extrapolate(n1, n2, n4)))
    ka, kb = extrapolate(a1, a2, a4), extrapolate(b1, b2, b4)
    return n, np.maximum(ka, kb), np.minimum(ka, kb), x1


def align_frames(frames, reference):
    """Flip X_L and Y_L (a rotation by π about Z_L) where X_L · reference < 0.

    The pointwise sign rule cannot keep a principal-direction field continuous
    everywhere (e.g. around a torus X_L ⟂ +X somewhere); a caller that walks a
    path or a grid can align each frame with its predecessor's X_L instead.

    Parameters
    ----------
    frames : (..., 3, 3) float, rows X_L, Y_L, Z_L
    reference : (..., 3) float, broadcastable, part frame

    Returns
    -------
    frames : (..., 3, 3) float, still right-handed
    """
    frames = np.array(frames, dtype=float)
    flip = _dot(frames[..., 0, :], np.asarray(reference, dtype=float)) < 0
    frames[..., 0, :] = np.where(flip[..., None], -frames[..., 0, :], frames[..., 0, :])
    frames[..., 1, :] = np.where(flip[..., None], -frames[..., 1, :], frames[..., 1, :])
    return frames


def slerp_rows(a: np.ndarray, b: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Unit vectors along the great circle from unit ``a`` (3,) to ``b`` (3,) at
    fractions ``t`` (k,); (k, 3)."""
    omega = float(np.arccos(np.clip(a @ b, -1.0, 1.0)))
    t = np.asarray(t, dtype=float)[:, None]
    if omega < 1e-9:
        v = a * (1 - t) + b * t
        return v / np.linalg.norm(v, axis=1, keepdims=True)
    return (np.sin((1 - t) * omega) * a + np.sin(t * omega) * b) / np.sin(omega)
