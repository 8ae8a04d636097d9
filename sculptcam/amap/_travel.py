"""Compiled (numba) twin of `limits.travel_mask`: its decisions, cheaper.

Why: in numpy the travel half of ML costs about 17 ms per chair-seat point
(6 552 postures, two inverse solutions each, many temporaries) — as much as
the whole compiled collision kernel. In loops, with the inverse's angles'
sines and cosines found algebraically from the axis (no acos, atan2, sin or
cos per posture), it is some 60 floating-point operations per posture. The
kernel decides only what rounding cannot flip (postures more than
`XYZ_SLACK` from an X, Y, Z limit, more than `VZ_PAD` in vz from an A limit,
more than `C_SLACK` from a C limit) and flags the points with any other
posture; `limits.travel_mask` computes those points the numpy way, so the
mask is the reference's, cell for cell.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from sculptcam.machine.kinematics import LIMIT_EPS

TWO_PI = 2.0 * math.pi


@njit(cache=True)
def _c_state(c, sign_c, lo_c, hi_c, eps):
    """C (formula value, rad): 1 some turn inside the limits, -1 none, 0 too close to tell.

    The reference's test (`limits.MachineReach.reachable`): the first turn
    ``p + 2πk`` above ``lo − eps`` (p = sign·c) is at most ``hi + eps``; the
    reference's C may differ from ``c`` by rounding and a whole turn.
    """
    p = sign_c * c
    g = (lo_c - eps - p) / TWO_PI
    if abs(g - round(g)) < C_SLACK:
        return 0
    first = p + TWO_PI * math.ceil(g)
    if abs(first - (hi_c + eps)) < C_SLACK:
        return 0
    return 1 if first <= hi_c + eps else -1


@njit(cache=True)
def travel_kernel(
    points, frames, lam, theta, R, rf, rot, d, origin, box, a_band, c_free, sign_c, lo_c, hi_c,
    eps, out, unsure,
):  # fmt: skip
    """out[i, j, l] = posture (θ_j, λ_l) at point i reachable (see `limits.travel_mask`).

    Only where ``out`` is True on entry (the ``where`` mask). Branch N of the
    inverse (A = −tilt, C = φ = atan2(−vx, −vy)) has cos C = −vy/h,
    sin C = −vx/h (h = |V_xy|; C = 0 exactly at the pole), cos A = vz,
    sin A = −√((1 − vz)(1 + vz)); branch P (A = +tilt, C = φ + π) the
    opposite C and A signs. These are the reference's cos(atan2(…)),
    sin(acos(…)) to a few ulps, so X, Y, Z differ from the reference's by
    ~1e-12 mm: a branch whose X, Y, Z are all more than the slack inside
    their limits, or one of them more than it outside, is decided as the
    reference decides it (``box``, see `xyz_box`); A is decided on vz
    (``a_band``, see `a_bands`); C only when not ``c_free`` (its travel
    spans less than a turn plus the slack). In doubt too: postures near the
    pole (h or sin A under 1e-7 |q|: there V's own rounding turns C enough to
    move X, Y, Z by the slack) and near the CL formula's n ∥ V threshold
    (|n − (n·V)V| between 1e-13 and 1e-6 (R − r_f)). A point with any posture
    in doubt is flagged in ``unsure`` (the caller computes it the numpy way).
    """
    m = points.shape[0]
    # The grid angles' sines and cosines once per call.
    cts = np.empty(theta.size)
    sts = np.empty(theta.size)
    for j in range(theta.size):
        cts[j], sts[j] = math.cos(theta[j]), math.sin(theta[j])
    sls = np.empty(lam.size)
    cls = np.empty(lam.size)
    for ll in range(lam.size):
        sls[ll], cls[ll] = math.sin(lam[ll]), math.cos(lam[ll])
    # X, Y, Z (formula values): certainly inside in (in_lo, in_hi), outside
    # below out_lo or above out_hi
    xi0, xi1, xo0, xo1 = box[0, 0], box[0, 1], box[0, 2], box[0, 3]
    yi0, yi1, yo0, yo1 = box[1, 0], box[1, 1], box[1, 2], box[1, 3]
    zi0, zi1, zo0, zo1 = box[2, 0], box[2, 1], box[2, 2], box[2, 3]
    rx, ry, rz = rot[0] + d[0], rot[1] + d[1], rot[2] + d[2]
    ox, oy, oz = origin[0] - rot[0], origin[1] - rot[1], origin[2] - rot[2]
    for i in range(m):
        X, Y, Z = frames[i, 0], frames[i, 1], frames[i, 2]
        # tip = P + r_f (n − V) + (R − r_f) unit(n − (n·V) V), from the C centre
        cx = points[i, 0] + rf * Z[0] + ox
        cy = points[i, 1] + rf * Z[1] + oy
        cz = points[i, 2] + rf * Z[2] + oz
        doubt = False
        for j in range(theta.size):
            if doubt:
                break
            ct, st = cts[j], sts[j]
            for ll in range(lam.size):
                if not out[i, j, ll]:
                    continue
                sl, cl = sls[ll], cls[ll]
                lx, ly, lz = sl * ct, sl * st, cl
                vx = lx * X[0] + ly * Y[0] + lz * Z[0]
                vy = lx * X[1] + ly * Y[1] + lz * Z[1]
                vz = lx * X[2] + ly * Y[2] + lz * Z[2]
                nv = Z[0] * vx + Z[1] * vy + Z[2] * vz
                px, py, pz = Z[0] - nv * vx, Z[1] - nv * vy, Z[2] - nv * vz
                pn = math.sqrt(px * px + py * py + pz * pz)
                # The reference's n ∥ V test is |perp| ≤ 1e-12; near it, or where
                # perp's rounding (~1e-16) turns its direction by more than the
                # slack allows, the tip is not certain
                if pn > 1e-13 and (pn < 1e-11 or pn < 1e-6 * (R - rf)):
                    doubt = True
                    break
                f = (R - rf) / pn if pn > 1e-12 else 0.0
                qx = cx - rf * vx + f * px
                qy = cy - rf * vy + f * py
                qz = cz - rf * vz + f * pz
                h = math.sqrt(vx * vx + vy * vy)
                zc = min(1.0, max(-1.0, vz))
                sa = math.sqrt((1.0 - zc) * (1.0 + zc))  # sin(acos vz), a few ulps
                if sl == 0.0 and Z[0] == 0.0 and Z[1] == 0.0:
                    cn, sn = 1.0, 0.0  # exactly the pole: C = 0 (`kinematics.azimuth`)
                elif min(h, sa) < 1e-7 * (abs(qx) + abs(qy) + abs(qz)) or h < 1e-100:
                    # Near the pole C and A are ill-conditioned: V's rounding
                    # (~1e-16) moves X, Y, Z by ~1e-16 |q| / h
                    doubt = True
                    break
                else:
                    ih = 1.0 / h
                    cn, sn = -vy * ih, -vx * ih
                phi = 0.0
                if not c_free:
                    phi = math.atan2(0.0 - vx, 0.0 - vy)
                # Rz(C_N) q; branch P has −(that)
                wx = cn * qx - sn * qy
                wy = sn * qx + cn * qy
                uz = qz - d[2]
                ok = False
                cell_doubt = False
                for b in range(2):
                    if vz < a_band[b, 2] or vz > a_band[b, 3]:
                        continue  # A outside
                    unsure_b = not (vz > a_band[b, 0] and vz < a_band[b, 1])
                    if b == 0:
                        ux, uy, sb = wx - d[0], wy - d[1], -sa
                    else:
                        ux, uy, sb = -wx - d[0], -wy - d[1], sa
                    # xyz = r + d + Rx(A)(Rz(C) q − d)
                    x = rx + ux
                    if x < xo0 or x > xo1:
                        continue
                    y = ry + zc * uy - sb * uz
                    if y < yo0 or y > yo1:
                        continue
                    z = rz + sb * uy + zc * uz
                    if z < zo0 or z > zo1:
                        continue
                    if not c_free:
                        c_ok = _c_state(phi if b == 0 else phi + math.pi, sign_c, lo_c, hi_c, eps)
                        if c_ok < 0:
                            continue
                        unsure_b = unsure_b or c_ok == 0
                    # (written so that NaN is a doubt, never a decision)
                    if (
                        not unsure_b
                        and xi0 < x < xi1 and yi0 < y < yi1 and zi0 < z < zi1
                    ):  # fmt: skip
                        ok = True
                        break
                    cell_doubt = True
                if cell_doubt and not ok:
                    doubt = True
                    break
                out[i, j, ll] = ok
        if doubt:
            unsure[i] = True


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


def travel_compiled(reach, cutter, points, frames, lam, theta, where=None):
    """`limits.travel_mask` by the compiled kernel, only inside ``where``, where it is certain.

    Returns
    -------
    ok : (m, k, n) bool, the mask (rows of unsure points undefined)
    unsure : (m,) bool, points with a posture too close to a limit to decide
        here (the caller computes them the reference's way)
    """
    m = reach.machine
    lo, hi = reach.limits()
    eps = LIMIT_EPS
    sign = np.asarray(m.directions, dtype=float)
    points = np.ascontiguousarray(points, dtype=float)
    frames = np.ascontiguousarray(frames, dtype=float)
    shape = (points.shape[0], theta.size, lam.size)
    out = np.ones(shape, bool) if where is None else np.array(where, dtype=bool, copy=True)
    unsure = np.zeros(shape[0], bool)
    # Some turn C + 2πk is inside [lo − eps, hi + eps] for every C when the
    # travel is a turn longer (with room for the rounding of C + 2πk).
    c_free = bool(hi[4] - lo[4] + 2.0 * eps > TWO_PI + 1e-6)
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
        xyz_box(sign, lo, hi, eps),
        a_bands(sign[3], lo[3], hi[3], eps),
        c_free,
        float(sign[4]),
        float(lo[4]),
        float(hi[4]),
        eps,
        out,
        unsure,
    )
    return out, unsure


#: mm: the kernel decides X, Y, Z only this far from a limit (its values
#: differ from the reference's by ~1e-12 mm)
XYZ_SLACK = 1e-7
#: the kernel decides A only this far in vz from a limit (rounding: ~1e-16)
VZ_PAD = 1e-12
#: rad (and turns): the kernel decides C only this far from a limit
C_SLACK = 1e-9


def xyz_box(sign, lo, hi, eps: float) -> np.ndarray:
    """(3, 4) float: per X, Y, Z the formula values certainly inside the limits, or outside.

    The program value ``sign·v`` must lie in [lo − eps, hi + eps]. Row:
    (in_lo, in_hi, out_lo, out_hi): inside when in_lo < v < in_hi, outside
    when v < out_lo or v > out_hi, padded by `XYZ_SLACK`.
    """
    box = np.empty((3, 4))
    for k in range(3):
        v_lo, v_hi = (lo[k] - eps, hi[k] + eps) if sign[k] > 0 else (-(hi[k] + eps), -(lo[k] - eps))
        box[k] = (v_lo + XYZ_SLACK, v_hi - XYZ_SLACK, v_lo - XYZ_SLACK, v_hi + XYZ_SLACK)
    return box


def a_bands(sign_a: float, lo_a: float, hi_a: float, eps: float) -> np.ndarray:
    """(2, 4) float: per branch (N, P) the vz band where A is certainly inside, or outside.

    Branch N has A = −tilt, P has A = +tilt (tilt = acos vz in [0, π]); the
    program value ``sign_a·A`` must lie in [lo − eps, hi + eps], i.e. tilt in
    [t_lo, t_hi], i.e. cos t_hi ≤ vz ≤ cos t_lo. Row: (in_lo, in_hi, out_lo,
    out_hi): inside when in_lo < vz < in_hi, outside when vz < out_lo or
    vz > out_hi, padded by `VZ_PAD`; a branch A never reaches is outside for
    every vz.
    """
    bands = np.empty((2, 4))
    for b, turn in enumerate((-1.0, 1.0)):
        s = sign_a * turn  # program A = s · tilt
        t_lo, t_hi = (lo_a - eps, hi_a + eps) if s > 0 else (-(hi_a + eps), -(lo_a - eps))
        if t_hi < 0.0 or t_lo > math.pi or t_lo > t_hi:
            bands[b] = (np.inf, -np.inf, np.inf, -np.inf)
            continue
        z_lo = -np.inf if t_hi >= math.pi else math.cos(t_hi)
        z_hi = np.inf if t_lo <= 0.0 else math.cos(t_lo)
        bands[b] = (z_lo + VZ_PAD, z_hi - VZ_PAD, z_lo - VZ_PAD, z_hi + VZ_PAD)
    return bands
