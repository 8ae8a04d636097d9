"""Corrections of a candidate pass (§5.2–5.3 of the paper).

`rh_lh` — the RH and LH correction algorithms. The candidate CC points of the
next pass lie on the instantaneous planes of the current pass's stations at
the maximum step-over ΔW_k (scallop h); ΔW_m = min ΔW_k is the lower bound,
and P_m stays. (The caller may pass a tighter, local lower bound per station:
`adjacent.next_passes` uses the least ΔW_k within a few cutter radii; P_m, the
station of the least ΔW_k overall, still stays.) RH (k = m+1 … n): from the
new P_{k−1}, the directions β_k
(to the candidate) and β'_k (to the point at ΔW_m) bound an arc that is
sampled uniformly (`ARC_SAMPLES`); the S-map at P_{k−1} picks β_o, and the
new P_k is the point of station k's section (between ΔW_m and ΔW_k) seen from
P_{k−1} under β_o — the intersection of the instantaneous plane with the
normal plane along β_o. LH (k = m−1 … 1): the S-map optima at the candidate
and at the ΔW_m point give angular deviations α₀, α₁ from the directions
toward the new P_{k+1}; same sign → the one of the two with the smaller PCR,
otherwise the step-over of Eq. 2,
``ΔW = ΔW_m + |α₁| / (|α₀| + |α₁|) (ΔW_k − ΔW_m)``.
Every corrected step-over stays in [ΔW_m, ΔW_k], so the scallop bound holds;
the step-overs are then averaged over `SMOOTH` stations and clipped back into
their ranges (`smooth_within`), which removes the zigzag that point-by-point
choices on estimated S-maps make.

`step_forward` — the final correction: the pass is mapped to (u, v), linked by
line segments there, and CC points are relocated along that polyline so that
every step is the longest whose chord stays within τ of the surface curve
S(polyline) (checked on points every ``trace_step``, with the maximum refined
between samples), capped at ``max_step``. The first and last points stay.
"""

from __future__ import annotations

import numpy as np

from sculptcam.toolpath.plan import PlanContext
from sculptcam.toolpath.posture import beta_of
from sculptcam.toolpath.smap import TIE_FRACTION, TIE_PCR, smap_at, smaps_at, wrap
from sculptcam.toolpath.surfwalk import _CLIP, Sections, longest_chord, subdivide

ARC_SAMPLES = 9
SMOOTH = 5
SECTION_SAMPLES = 33


def _densify(ctx: PlanContext, uv: np.ndarray):
    """Points every ≤ trace_step along S(polyline in uv): (uv_dense, points, s)."""
    uvd, _ = subdivide(ctx.patch, uv, ctx.trace_step)
    P = ctx.patch.points(uvd)
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(P, axis=0), axis=1))])
    return uvd, P, s


def step_forward(ctx: PlanContext, uv: np.ndarray) -> np.ndarray:
    """Relocate CC points along the (u, v) polyline ``uv`` (n, 2): longest τ steps
    (with ``ctx.inward``, the chord's part below the surface is held to that instead).

    Returns
    -------
    uv : (k, 2) float, knot domain; first and last rows equal the input's.
    """
    uv = np.asarray(uv, dtype=float)
    keep = np.concatenate([[True], np.any(np.abs(np.diff(uv, axis=0)) > 1e-12, axis=1)])
    uv = uv[keep]
    if len(uv) < 2:
        return uv
    uvd, P, s = _densify(ctx, uv)
    N = ctx.patch.local(uvd)["n"] if ctx.inward is not None else None
    total = float(s[-1])
    last = len(s) - 2

    def uv_at(x: float) -> np.ndarray:
        # np.clip(np.searchsorted(...) - 1, 0, len(s) - 2) on a scalar, without the wrappers
        i = min(max(int(s.searchsorted(x, side="right")) - 1, 0), last)
        span = s[i + 1] - s[i]
        f = 0.0 if span <= 0 else min(max((x - s[i]) / span, 0.0), 1.0)
        return uvd[i] * (1 - f) + uvd[i + 1] * f

    out = [uv[0]]
    a = 0.0
    while total - a > 1e-9:
        s_cap = min(total, a + ctx.max_step)
        i0 = int(np.searchsorted(s, a, side="right"))
        i1 = int(np.searchsorted(s, s_cap, side="left"))
        start = ctx.patch.points(uv_at(a))
        dense = np.vstack([start, P[i0:i1]])
        s_loc = np.concatenate([[0.0], s[i0:i1] - a])
        normals = None if N is None else np.vstack([N[i0 : i0 + 1], N[i0:i1]])

        def endpoint(x, a=a):
            return ctx.patch.points(uv_at(a + x))

        step = longest_chord(
            dense, s_loc, endpoint, ctx.profile, s_cap - a, normals=normals, inward=ctx.inward
        )
        step = max(step, min(ctx.trace_step, s_cap - a))  # always progress
        a = a + step
        out.append(uv[-1] if total - a <= 1e-9 else uv_at(a))
    return np.array(out)


def _section_points(ctx: PlanContext, sec: Sections, k: int, lo: float, hi: float):
    s = np.linspace(lo, hi, SECTION_SAMPLES)
    uv = _at_row(sec, k, s)
    return s, uv, ctx.patch.points(uv)


def _at_row(sec: Sections, k: int, s: np.ndarray) -> np.ndarray:
    """uv on section row k at arclengths ``s`` (q,)."""
    s = _CLIP(s, 0.0, sec.end[k])
    row_s, row_uv = sec.s[k], sec.uv[k]
    idx = _CLIP(row_s.searchsorted(s, side="right") - 1, 0, row_s.size - 2)
    span = row_s[idx + 1] - row_s[idx]
    f = np.divide(s - row_s[idx], span, out=np.zeros_like(s), where=span > 1e-15)
    f = _CLIP(f, 0, 1)[:, None]
    return row_uv[idx] * (1 - f) + row_uv[idx + 1] * f


def _s_toward(ctx, sec, k, lo, hi, origin, beta_o):
    """Arclength on section k in [lo, hi] whose point is seen from ``origin`` under β_o."""
    if hi - lo < 1e-9:
        return hi
    s, _, pts = _section_points(ctx, sec, k, lo, hi)
    diff = wrap(beta_of(pts - origin) - beta_o)
    sign = np.sign(diff)
    cross = np.flatnonzero(sign[:-1] * sign[1:] <= 0)
    if cross.size == 0:
        return float(s[int(np.argmin(np.abs(diff)))])
    i = int(cross[0])
    d0, d1 = diff[i], diff[i + 1]
    f = 0.0 if d1 == d0 else float(_CLIP(d0 / (d0 - d1), 0.0, 1.0))
    return float(s[i] + f * (s[i + 1] - s[i]))


def rh_lh(
    ctx: PlanContext,
    sec: Sections,
    lo: np.ndarray,
    hi: np.ndarray,
    m: int,
    normals_at,
) -> np.ndarray:
    """The RH and LH corrections over one run of stations.

    Parameters
    ----------
    sec : Sections, one row per station (the instantaneous planes, toward the new pass)
    lo, hi : (n,) float, admissible step-overs per station (ΔW_m and ΔW_k, both
        clipped at the boundary), mm
    m : int, the station of ΔW_m (kept)
    normals_at : callable uv (k, 2) -> unit normals (k, 3)

    Returns
    -------
    s : (n,) float, corrected step-over (arclength along each section), mm
    """
    n = len(lo)
    R = ctx.cutter.radius
    s_new = np.array(hi, dtype=float)
    s_new[m] = hi[m]

    def point(k: int, s: float) -> np.ndarray:
        return ctx.patch.points(_at_row(sec, k, np.array([s])))[0]

    # RH: k = m+1 … n-1, each from the corrected previous point; near-ties in the
    # S-map (see smap.SMap.best) go to the current heading
    p_prev_prev = None
    for k in range(m + 1, n):
        uv_prev = _at_row(sec, k - 1, np.array([s_new[k - 1]]))
        p_prev = ctx.patch.points(uv_prev)[0]
        pc, pp = point(k, hi[k]), point(k, lo[k])
        bc, bp = float(beta_of(pc - p_prev)), float(beta_of(pp - p_prev))
        sm = smap_at(ctx.field, p_prev, normals_at(uv_prev)[0], R)
        arc = bc + np.linspace(0.0, 1.0, ARC_SAMPLES) * float(wrap(bp - bc))
        pcr = sm.along(arc)
        tied = np.flatnonzero(pcr <= pcr.min() + TIE_PCR + TIE_FRACTION * float(np.ptp(pcr)))
        heading = beta_of(p_prev - p_prev_prev) if p_prev_prev is not None else bc
        beta_o = float(arc[tied[np.argmin(np.abs(wrap(arc[tied] - heading)))]])
        p_prev_prev = p_prev
        s_new[k] = _s_toward(ctx, sec, k, lo[k], hi[k], p_prev, beta_o)
    # LH: k = m-1 … 0, each toward the corrected next point. The S-maps at the
    # candidate and at the ΔW_m point do not depend on the corrections: all of them
    # at once (`smaps_at`, the same maps as one by one)
    lh = [k for k in range(m - 1, -1, -1) if not hi[k] - lo[k] < 1e-9]
    ends, maps = {}, {}
    if lh:
        for k in lh:
            uvc = _at_row(sec, k, np.array([hi[k], lo[k]]))
            ends[k] = (ctx.patch.points(uvc), normals_at(uvc))
        both = smaps_at(
            ctx.field,
            np.concatenate([ends[k][0] for k in lh]),
            np.concatenate([ends[k][1] for k in lh]),
            R,
        )
        maps = {k: (both[2 * j], both[2 * j + 1]) for j, k in enumerate(lh)}
    for k in range(m - 1, -1, -1):
        if hi[k] - lo[k] < 1e-9:
            s_new[k] = hi[k]
            continue
        p_next = point(k + 1, s_new[k + 1])
        pc, pp = ends[k][0]
        bc, bp = float(beta_of(p_next - pc)), float(beta_of(p_next - pp))
        smc, smp = maps[k]
        vc, _ = smc.best(center=bc)
        vp, _ = smp.best(center=bp)
        a0, a1 = float(wrap(bc - vc)), float(wrap(bp - vp))
        if a0 * a1 > 0 or (a0 == 0 and a1 == 0):
            pcr_c, pcr_p = float(smc.along(bc)), float(smp.along(bp))
            s_new[k] = hi[k] if pcr_c <= pcr_p else lo[k]
        else:
            s_new[k] = lo[k] + abs(a1) / (abs(a0) + abs(a1)) * (hi[k] - lo[k])
    return smooth_within(s_new, lo, hi)


def smooth_within(
    s: np.ndarray, lo: np.ndarray, hi: np.ndarray, window: int = SMOOTH
) -> np.ndarray:
    """Moving average of the step-overs (``window`` stations), kept inside [lo, hi].

    The RH/LH choices are made point by point on estimated S-maps; alternating
    choices at the two ends of [ΔW_m, ΔW_k] would zigzag the pass and every pass
    offset from it. Averaging the step-over (not the points) keeps each one in
    its admissible range, so the scallop bound and ΔW_m still hold.
    """
    if len(s) < 3 or window < 2:
        return np.clip(s, lo, hi)
    half = window // 2
    pad = np.pad(s, half, mode="edge")
    kernel = np.ones(2 * half + 1) / (2 * half + 1)
    return np.clip(np.convolve(pad, kernel, mode="valid"), lo, hi)
