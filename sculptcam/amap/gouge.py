"""LG — local gouging (curvature test at the contact).

The cutter's curvature tensor at the contact, minus the surface shape
operator in the same tangent basis, must be positive semidefinite
(`docs/conventions.md`, "Local gouging"). In the local frame the shape
operator is diag(κ_max, κ_min); the tool tensor is ``κ_m m mᵀ + κ_p p pᵀ`` with
m = (cos θ, sin θ), p = (−sin θ, cos θ). At λ = 0 a cutter with R − r_f > 0
touches with its flat bottom (tensor 0).

Rear gouging (the heel and body against the surface near the contact) is an
exact point test; it lives with the other point tests in `collision`.
"""

from __future__ import annotations

import numpy as np

from sculptcam.geometry.cutter import Cutter, contact_curvatures


def curvature_tolerance(cutter: Cutter, tol: float) -> float:
    """Curvature slack (1/mm) equivalent to a gouge depth ``tol`` over the cutter radius.

    A curvature excess Δκ over a contact patch of radius R digs about
    Δκ R² / 2 deep; Δκ = 2 tol / R² is the excess worth ``tol`` mm.
    """
    return 2.0 * tol / cutter.radius**2


def lg_mask(
    cutter: Cutter, k_max, k_min, lam, theta, kappa_tol: float = 0.0, compiled=None
) -> np.ndarray:
    """Postures free of local gouging.

    Parameters
    ----------
    k_max, k_min : (m,) float, 1/mm, principal curvatures (κ > 0 toward the tool)
    lam : (n,) float, radians; theta : (k,) float, radians
    kappa_tol : float, 1/mm, slack added to the tool tensor (see `curvature_tolerance`)
    compiled : bool or None: the numba twin (`_lg`, the same arithmetic in
        loops); None: when available

    Returns
    -------
    ok : (m, k, n) bool
    """
    if compiled is None:
        try:
            import sculptcam.amap._lg  # noqa: F401

            compiled = True
        except ImportError:
            compiled = False
    k_max = np.asarray(k_max, float)
    k_min = np.asarray(k_min, float)
    c = np.cos(theta)
    s = np.sin(theta)
    k_m, k_p = contact_curvatures(cutter, lam)
    if compiled:
        from sculptcam.amap._lg import lg_kernel

        out = np.empty((k_max.size, c.size, k_m.size), bool)
        lg_kernel(
            np.ascontiguousarray(k_max.ravel()), np.ascontiguousarray(k_min.ravel()),
            np.ascontiguousarray(c, float), np.ascontiguousarray(s, float),
            np.ascontiguousarray(k_m, float), np.ascontiguousarray(k_p, float),
            float(kappa_tol), out,
        )  # fmt: skip
        return out
    k_max = k_max[:, None, None]
    k_min = k_min[:, None, None]
    c = c[None, :, None]
    s = s[None, :, None]
    k_m = k_m[None, None, :]
    k_p = k_p[None, None, :]
    a = k_m - (k_max * c * c + k_min * s * s) + kappa_tol
    b = k_p - (k_max * s * s + k_min * c * c) + kappa_tol
    off = (k_max - k_min) * s * c
    with np.errstate(invalid="ignore", divide="ignore"):
        schur = np.where(a > 0, b - off * off / a, -off * off)
    return (a >= 0) & (b >= 0) & (schur >= 0)


def lg_min_tilt_trough(cutter: Cutter, rho: float) -> float:
    """Closed form: smallest tilt along a concave cylinder's axis, radius ρ (radians).

    ``sin λ = (R − r_f) / (ρ − r_f)`` (`docs/conventions.md`, "Local gouging"); NaN
    when no tilt works.
    """
    q = cutter.torus_radius / (rho - cutter.corner_radius)
    return float(np.arcsin(q)) if 0 <= q <= 1 else float("nan")
