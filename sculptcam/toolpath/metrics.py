"""Tool-path metrics (the paper's Table 1 and a few more).

Definitions (docs/conventions.md):

- ``passes``: number of passes; ``cc_points``: CC points over all passes.
- ``path_length_mm``: Σ|ΔP| over consecutive CC points of each pass (cutting moves).
- ``link_length_mm``: Σ of the straight distances between the CL point ending one
  pass and the CL point starting the next, in cutting order (the air moves as
  a direct link; retract heights are the post-processor's).
- ``avg_pcr_per_mm``: Σ|ΔV| / Σ|ΔP| over the cutting moves (Eq. 1 summed).
- ``max_pcr_per_mm``: the largest |ΔV|/|ΔP| of one cutting move.
- ``max_axis_step_deg``: the largest angle between the tool axes of two
  neighbouring CC points of a pass, degrees.

Not in ``metrics`` (a diagnostic of the comparison, `normal_turn_floor`): the
length-weighted mean of min(|κ_max|, |κ_min|) over the cutting moves. Along a
unit direction at angle φ from the κ_max direction, Rodrigues' formula gives
the normal's turn rate |dn/ds|² = κ_max² cos²φ + κ_min² sin²φ ≥ min(κ_max², κ_min²),
so no path over the same ground turns the surface normal more slowly than the
floor. A tool axis that leans a few degrees from the normal by the §4.1 rule
turns with it (to within the lean), so on ground where the rule's lean is small
the floor bounds the average PCR of *any* plan from below. `strip_length_floor`
is the like bound on the path length: the area over the widest strip the
rule's postures allow at each point in any direction.
"""

from __future__ import annotations

import numpy as np

KEYS = (
    "passes",
    "cc_points",
    "path_length_mm",
    "link_length_mm",
    "avg_pcr_per_mm",
    "max_pcr_per_mm",
    "max_axis_step_deg",
)


def pcr(cc: np.ndarray, axes: np.ndarray) -> np.ndarray:
    """PCR of each move of one pass (Eq. 1): |V_{i+1} − V_i| / |P_{i+1} − P_i|, 1/mm."""
    dP = np.linalg.norm(np.diff(cc, axis=0), axis=1)
    dV = np.linalg.norm(np.diff(axes, axis=0), axis=1)
    return np.divide(dV, dP, out=np.zeros_like(dV), where=dP > 1e-12)


def metrics(cc: np.ndarray, axes: np.ndarray, cl: np.ndarray, offsets: np.ndarray) -> dict:
    """Table-1 metrics of ragged passes (``offsets`` (passes + 1,)); see the module docstring."""
    offsets = np.asarray(offsets, dtype=int)
    length = 0.0
    turn = 0.0
    max_pcr = 0.0
    max_step = 0.0
    link = 0.0
    for i in range(len(offsets) - 1):
        a, b = offsets[i], offsets[i + 1]
        P, V = cc[a:b], axes[a:b]
        if b - a >= 2:
            dP = np.linalg.norm(np.diff(P, axis=0), axis=1)
            dV = np.linalg.norm(np.diff(V, axis=0), axis=1)
            length += float(dP.sum())
            turn += float(dV.sum())
            max_pcr = max(max_pcr, float(pcr(P, V).max()))
            cosang = np.clip(np.sum(V[1:] * V[:-1], axis=1), -1.0, 1.0)
            max_step = max(max_step, float(np.degrees(np.arccos(cosang)).max()))
        if i > 0:
            link += float(np.linalg.norm(cl[a] - cl[offsets[i] - 1]))
    return {
        "passes": int(len(offsets) - 1),
        "cc_points": int(offsets[-1]),
        "path_length_mm": length,
        "link_length_mm": link,
        "avg_pcr_per_mm": turn / length if length > 0 else 0.0,
        "max_pcr_per_mm": max_pcr,
        "max_axis_step_deg": max_step,
    }


def normal_turn_floor(surface, uv: np.ndarray, cc: np.ndarray, offsets: np.ndarray) -> float:
    """Σ min(|κ_max|, |κ_min|)·|ΔP| / Σ|ΔP| over the cutting moves of ragged passes, 1/mm.

    κ at each move's uv midpoint (`frames.local_geometry`); see the module docstring.
    """
    from sculptcam.geometry.frames import local_geometry

    offsets = np.asarray(offsets, dtype=int)
    # moves i → i + 1 within a pass: every point but the last of each pass
    within = np.ones(max(int(offsets[-1]), 0), dtype=bool)
    within[offsets[1:][offsets[1:] > offsets[:-1]] - 1] = False  # (empty passes: none)
    moves = np.flatnonzero(within)
    if moves.size == 0:
        return 0.0
    dP = np.linalg.norm(cc[moves + 1] - cc[moves], axis=1)
    mid = 0.5 * (uv[moves] + uv[moves + 1])
    g = local_geometry(surface, mid[:, 0], mid[:, 1])
    k = np.minimum(np.abs(g.k_max), np.abs(g.k_min))
    total = float(dP.sum())
    return float((k * dP).sum()) / total if total > 0 else 0.0


def strip_length_floor(ctx, scallop: float, cells: int = 50, directions: int = 36) -> float:
    """The length no plan with the §4.1 postures can cut the surface in with scallop h, mm.

    At the centres of ``cells`` × ``cells`` equal cells of the machining rectangle
    (uv), the widest full strip w_left + w_right (`stripwidth.widths`, the rule's
    planning posture, h = ``scallop``) over ``directions`` feed directions evenly in
    the part X–Y plane; the floor is Σ cell area / widest strip (midpoint rule).
    Passes that leave no scallop above h are at most one strip apart, so a plan's
    length is at least the area over its widest strips (the boundary and the
    fronts where passes meet only add to it).
    """
    from sculptcam.toolpath.posture import axes_at, tangent_from_beta
    from sculptcam.toolpath.stripwidth import widths
    from sculptcam.toolpath.surfwalk import cross, unit

    (u0, u1), (v0, v1) = ctx.patch.bounds
    du, dv = (u1 - u0) / cells, (v1 - v0) / cells
    uu, vv = np.meshgrid(u0 + du * (np.arange(cells) + 0.5), v0 + dv * (np.arange(cells) + 0.5))
    uv = np.column_stack([uu.ravel(), vv.ravel()])
    g = ctx.patch.local(uv)
    P, N = g["S"], g["n"]
    area = np.linalg.norm(cross(g["Su"], g["Sv"]), axis=1) * du * dv
    widest = np.zeros(len(uv))
    for beta in 2 * np.pi * np.arange(directions) / directions:
        f = tangent_from_beta(N, np.full(len(uv), beta))
        axes = axes_at(ctx.field, P, f, normals=N)
        kb = ctx.patch.normal_curvature(uv, unit(cross(N, f)))
        left, right = widths(ctx.cutter, N, f, axes, kb, scallop, sides=(1, -1))
        widest = np.maximum(widest, left + right)
    with np.errstate(divide="ignore"):  # no strip anywhere: no plan at all (inf)
        return float(np.sum(area / widest))


def ratios(a: dict, b: dict) -> dict:
    """a / b per metric key (None where b is 0)."""
    return {k: (float(a[k]) / float(b[k]) if float(b[k]) != 0 else None) for k in KEYS}
