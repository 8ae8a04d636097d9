"""The A-map's tests against the tool's profile, compiled (numba).

The profile itself (signed distances of the cutting part and the holder
rows) is `geometry._profile`'s, shared with every other kernel; here are the
A-map's rules on top of it: a point's hit with growth (`tool_hit`, the
compiled `collision.tool_hit`), a cluster ball's (`ball_may_hit`), the
upright tool's box bound (`upright_far`), and the near stage's corner-band
rejects (`corner_miss`, `corner_band_run`), which skip the exact distance
where a point cannot be cut.
"""

from __future__ import annotations

import math

from numba import njit

from sculptcam.geometry._profile import tool_sd


@njit(cache=True, error_model="numpy")
def tool_hit(rho, z, cut, holders, grow):
    """Does the point (ρ, z) count as hit, with growth ``grow`` (mm)? (`collision.tool_hit`)

    ``tool_sd < grow``, or inside a cylinder of the tool (the flank from r_f
    to L, each holder row; ``cut`` a `CutterRecord`, ``holders`` (h, 3)
    rows) grown by ``grow`` in radius and at both ends.
    """
    R = cut.radius
    r = cut.corner_radius
    L = cut.length
    if tool_sd(rho, z, cut, holders) < grow:
        return True
    if rho <= R + grow and z >= r - grow and z <= L + grow and R + grow > 0.0:
        return True
    for h in range(holders.shape[0]):
        rad = holders[h, 0]
        if rho <= rad + grow and z >= holders[h, 1] - grow and z <= holders[h, 2] + grow:
            if rad + grow > 0.0:
                return True
    return False


@njit(cache=True, inline="always", error_model="numpy")
def upright_far(rho, h, cut, holders):
    """A lower bound on `tool_sd` (ρ, h): the least over the tool's parts of their box bounds.

    The cutter lies in ρ ≤ R, z ≥ 0 (bound max(ρ − R, −h)); a holder segment
    in ρ ≤ its radius, z ≥ its start (max(ρ − radius, start − h)). Each
    part's signed distance is at least its bound, inside and out, and
    `tool_sd` is their least.
    """
    low = max(rho - cut.radius, -h)
    for t in range(holders.shape[0]):
        low = min(low, max(rho - holders[t, 0], holders[t, 1] - h))
    return low


@njit(cache=True, error_model="numpy")
def ball_may_hit(rho, z, cut, holders, radius, grow):
    """May a ball (centre (ρ, z), radius mm) hold a point that `tool_hit` with ``grow``?

    Conservative (`collision.ball_may_hit`): ``tool_sd < radius + slack``,
    the slack √2·grow covering the grown cylinders' corners.
    """
    slack = grow * math.sqrt(2.0) if grow > 0.0 else grow
    return tool_sd(rho, z, cut, holders) < radius + slack


@njit(cache=True, inline="always", error_model="numpy")
def corner_miss(dr, qb, cp, Rp, rr2):
    """Is a point surely not cut, for being in the corner band outside the tube?

    ``(dr, qb)`` its coordinates across the axis, ``cp`` its height above the
    tube centre (upright frame), ``rr2 = (r_f − shrink + 1e-9)²``. Below the
    tube centre and beyond the flat bottom (ρ > R − r_f) the cutting part is
    the tube; a point farther than r_f − shrink from the tube's centre circle
    is not ``shrink`` inside the tool, and for an obstacle (shrink = −margin)
    not within the margin of it either (the bottom and the flank are farther
    still). So `cutter_sd` < −shrink is false there; the 1e-9 mm keeps the
    answer clear of rounding. Skips the exact distance for most near-stage
    candidates.
    """
    if cp >= 0.0:
        return False
    rho2 = dr * dr + qb * qb
    if rho2 <= Rp * Rp:
        return False
    dx = math.sqrt(rho2) - Rp
    return dx * dx + cp * cp > rr2


@njit(cache=True, inline="always", error_model="numpy")
def corner_band_run(ap_lo, ap_hi, cp_hi, far, rr2, Rp):
    """Is a near member, turned over a run of cells, in `corner_miss`'s band at every one?

    ``[ap_lo, ap_hi]``, ``cp_hi``: its turned coordinates' ranges over the
    run, padded for rounding; ``far``: its distance qs from the tube centre
    is beyond √``rr2`` (+1e-9 in the squares); ``rr2 = (r_f − shrink + 1e-9)²``.
    Below the centre plane (cp < 0) the band needs ρ > R' and a distance
    from the tube's centre circle beyond √rr2, where ρ = ‖(ap + R', b)‖:

    - ahead of the tube centre (ap > 0): ρ − R' ≥ ap ≥ 0, so the distance
      is at least ‖(ap, cp)‖ = qs, the same at every λ;
    - behind the axis (X = ap + R' < −R'): ρ ≥ |X| > R', so the distance is
      at least ‖(|X| − R', cp)‖ at the run's least |X| and |cp|.

    Either way `cutter_sd` < −shrink is false at every cell of the run.
    Without branches, for the near stage's vectorised first test.
    """
    xh = ap_hi + Rp
    dx = -xh - Rp
    return (cp_hi < 0.0) & (
        (far & (ap_lo > 0.0)) | ((xh < -Rp) & (dx * dx + cp_hi * cp_hi > rr2 + 1e-9))
    )
