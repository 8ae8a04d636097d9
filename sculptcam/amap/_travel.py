"""Compiled (numba) twin of `limits.travel_mask`: same formulas, in loops.

Why: in numpy the travel half of ML costs about 17 ms per chair-seat point
(6 552 postures, two inverse solutions each, many temporaries) — as much as
the whole compiled collision kernel. In loops it is a few hundred
floating-point operations per posture. `limits.travel_mask` stays the
reference the tests compare this one to.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

TWO_PI = 2.0 * math.pi


@njit(cache=True)
def _inside(x, y, z, a, c, sign, lo, hi, eps):
    v = (x, y, z, a)
    for k in range(4):
        p = sign[k] * v[k]
        if p < lo[k] - eps or p > hi[k] + eps:
            return False
    # C: some turn c + 2πk inside the limits (program value sign·c + 2πk)
    p = sign[4] * c
    k0 = math.ceil((lo[4] - eps - p) / TWO_PI)
    return p + TWO_PI * k0 <= hi[4] + eps


@njit(cache=True)
def travel_kernel(points, frames, lam, theta, R, rf, rot, d, origin, sign, lo, hi, eps, out):
    """out[i, j, l] = posture (θ_j, λ_l) at point i reachable (see `limits.travel_mask`)."""
    m = points.shape[0]
    # The angles' sines and cosines once (the same calls, so the same values).
    cts = np.empty(theta.size)
    sts = np.empty(theta.size)
    for j in range(theta.size):
        cts[j], sts[j] = math.cos(theta[j]), math.sin(theta[j])
    sls = np.empty(lam.size)
    cls = np.empty(lam.size)
    for ll in range(lam.size):
        sls[ll], cls[ll] = math.sin(lam[ll]), math.cos(lam[ll])
    for i in range(m):
        X, Y, Z = frames[i, 0], frames[i, 1], frames[i, 2]
        for j in range(theta.size):
            ct, st = cts[j], sts[j]
            for ll in range(lam.size):
                if not out[i, j, ll]:
                    continue
                sl, cl = sls[ll], cls[ll]
                lx, ly, lz = sl * ct, sl * st, cl
                vx = lx * X[0] + ly * Y[0] + lz * Z[0]
                vy = lx * X[1] + ly * Y[1] + lz * Z[1]
                vz = lx * X[2] + ly * Y[2] + lz * Z[2]
                # CL point: P + r_f (n − V) + (R − r_f) unit(n − (n·V) V)
                nv = Z[0] * vx + Z[1] * vy + Z[2] * vz
                px, py, pz = Z[0] - nv * vx, Z[1] - nv * vy, Z[2] - nv * vz
                pn = math.sqrt(px * px + py * py + pz * pz)
                if pn > 1e-12:
                    px, py, pz = px / pn, py / pn, pz / pn
                else:
                    px, py, pz = 0.0, 0.0, 0.0
                tx = points[i, 0] + rf * (Z[0] - vx) + (R - rf) * px
                ty = points[i, 1] + rf * (Z[1] - vy) + (R - rf) * py
                tz = points[i, 2] + rf * (Z[2] - vz) + (R - rf) * pz
                # table frame, from the C centre
                qx, qy, qz = (
                    tx + origin[0] - rot[0],
                    ty + origin[1] - rot[1],
                    tz + origin[2] - rot[2],
                )
                tilt = math.acos(min(1.0, max(-1.0, vz)))
                phi = math.atan2(0.0 - vx, 0.0 - vy)
                ok = False
                for b in range(2):
                    a = -tilt if b == 0 else tilt
                    c = phi if b == 0 else phi + math.pi
                    cc, sc = math.cos(c), math.sin(c)
                    # xyz = r + d + Rx(a)(Rz(c) q − d)
                    ux = cc * qx - sc * qy - d[0]
                    uy = sc * qx + cc * qy - d[1]
                    uz = qz - d[2]
                    ca, sa = math.cos(a), math.sin(a)
                    x = rot[0] + d[0] + ux
                    y = rot[1] + d[1] + ca * uy - sa * uz
                    z = rot[2] + d[2] + sa * uy + ca * uz
                    if _inside(x, y, z, a, c, sign, lo, hi, eps):
                        ok = True
                        break
                out[i, j, ll] = ok


@njit(cache=True)
def tilt_kernel(frames, cosl, sinl, ct, st, z_in_lo, z_in_hi, z_out_lo, z_out_hi, out, unsure):
    """The tilt-range half of ML (`limits.ml_mask`) where it is certain.

    The axis' Z component ``z = cos λ·Z_z + sin λ·(cos θ·X_z + sin θ·Y_z)``;
    a posture is in range when ``z_in_lo < z < z_in_hi``, out of range when
    ``z < z_out_lo`` or ``z > z_out_hi`` (bounds padded so that rounding
    cannot flip the numpy reference's decision); a point with any posture in
    between is flagged in ``unsure`` (the caller computes it the numpy way).
    """
    for i in range(frames.shape[0]):
        xz = frames[i, 0, 2]
        yz = frames[i, 1, 2]
        zz = frames[i, 2, 2]
        for j in range(ct.size):
            u = ct[j] * xz + st[j] * yz
            for ll in range(cosl.size):
                z = cosl[ll] * zz + sinl[ll] * u
                if z > z_in_lo and z < z_in_hi:
                    out[i, j, ll] = True
                elif z < z_out_lo or z > z_out_hi:
                    out[i, j, ll] = False
                else:
                    unsure[i] = True


def travel_compiled(reach, cutter, points, frames, lam, theta, where=None) -> np.ndarray:
    """(m, k, n) bool: `limits.travel_mask` by the compiled kernel, only inside ``where``."""
    m = reach.machine
    lo, hi = reach.limits()
    points = np.ascontiguousarray(points, dtype=float)
    frames = np.ascontiguousarray(frames, dtype=float)
    shape = (points.shape[0], theta.size, lam.size)
    out = np.ones(shape, bool) if where is None else np.array(where, dtype=bool, copy=True)
    travel_kernel(
        points,
        frames,
        np.ascontiguousarray(lam, dtype=float),
        np.ascontiguousarray(theta, dtype=float),
        float(cutter.radius),
        float(cutter.corner_radius),
        np.asarray(m.rot_point, dtype=float),
        np.array([0.0, m.y_offset, m.z_offset]),
        np.asarray(reach.part_origin, dtype=float),
        np.asarray(m.directions, dtype=float),
        lo,
        hi,
        1e-9,
        out,
    )
    return out
