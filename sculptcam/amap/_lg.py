"""Compiled (numba) twin of `gouge.lg_mask`: the same operations, in loops.

Why: in numpy the LG mask costs 0.1–0.4 ms per chair-seat point (six
(m, k, n) temporaries for 6 552 postures); in loops it is a dozen
floating-point operations per posture, the θ-only terms once per bin. The
arithmetic is the reference's, operation for operation and in its order
(IEEE, no fast-math, so no fused multiply-adds), so every a, b and Schur
complement is bit-for-bit the reference's; the sines, cosines and tool
curvatures come from the caller (the reference's numpy calls).
"""

from __future__ import annotations

from numba import njit


@njit(cache=True)
def lg_kernel(k_max, k_min, c, s, k_m, k_p, kappa_tol, out):
    """out[i, j, l] = no local gouging at point i, θ_j (cos c[j], sin s[j]), λ_l.

    ``a = k_m − (κ_max c² + κ_min s²) + tol``, ``b = k_p − (κ_max s² + κ_min c²) + tol``,
    ``off = (κ_max − κ_min) s c``: PSD when a ≥ 0, b ≥ 0 and the Schur
    complement ``b − off²/a`` (``−off²`` where a ≤ 0) ≥ 0 (see `gouge.lg_mask`).
    """
    for i in range(k_max.size):
        k1, k2 = k_max[i], k_min[i]
        for j in range(c.size):
            cj, sj = c[j], s[j]
            t_a = k1 * cj * cj + k2 * sj * sj
            t_b = k1 * sj * sj + k2 * cj * cj
            off = (k1 - k2) * sj * cj
            oo = off * off
            for ll in range(k_m.size):
                a = k_m[ll] - t_a + kappa_tol
                b = k_p[ll] - t_b + kappa_tol
                if a > 0:
                    ok = b >= 0 and b - oo / a >= 0
                else:
                    ok = a >= 0 and b >= 0 and -oo >= 0
                out[i, j, ll] = ok
