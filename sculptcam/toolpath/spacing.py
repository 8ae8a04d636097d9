"""Whether a sampling grid is fine enough for the surface's curvature (`sampling_check`).

The A-maps are computed at the sample points, and the planner accepts a posture
between samples when the A-maps of the samples around it do. Where the surface
bends toward the tool (κ > 0 along a grid edge) it rises between two samples
``s`` apart by up to the chord error ``κ s² / 8`` above what the samples show, so
the bottom and the heel of a tool placed by those A-maps may stand that much
closer to the ground between them than any sample saw. Where it bends away (a
convex stretch) the ground falls away from the tool, which touches convex ground
at one point only, and nothing is hidden.

The rule: every grid edge's chord error ``κ⁺ s² / 8`` must stay within
``budget``, the part of the verification's gouge limit the plan's chords leave
(`docs/toolpaths.md`, "Sampling"). So the spacing an edge needs is

    s* = √(8 · budget / κ⁺),

with κ⁺ the larger of the edge's normal curvatures at its two ends (0 where both
are ≤ 0). A grid coarser than that somewhere is named with the sample counts that
bring every edge within it (at the same proportions along each edge).

A second rule holds the grid to the A-map's holder clearance c
(`amap.holder_clearance`): a posture the A-maps of a cell's four samples accept
is written at CC points anywhere in the cell, so the tool stands up to half the
cell's diagonal away from where each sample's map placed it, and only the
clearance the maps grew the holder by covers that. Every cell's half diagonal
must stay within c (a 2 mm grid under a fixture put the holder 0.5 mm into it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sculptcam.errors import ArgumentError

#: the needed counts scale the intervals by this much more than the worst edge asks:
#: the chords of a non-uniform parametrisation (a rational arc) do not shrink exactly
#: in proportion
COUNT_MARGIN = 1.05


@dataclass(frozen=True)
class SamplingCheck:
    """A sampling grid against the chord-error rule (module docstring).

    chord_error : float, mm, the largest κ⁺ s² / 8 over the grid edges
    budget : float, mm, what it may be
    spacing : float, mm, that edge's length s
    needed : float, mm, the spacing that edge needs, √(8 budget / κ⁺) (inf: flat or convex)
    curvature : float, 1/mm, that edge's κ⁺
    point : (3,) tuple, mm, the edge's midpoint
    grid : (nu, nv), the grid checked
    counts : (nu, nv), the least sample counts that keep every edge within the budget
        and every cell's half diagonal within the clearance
    half_diagonal : float, mm, the largest half diagonal of a grid cell
    clearance : float, mm, what it may be (inf: not checked)
    """

    chord_error: float
    budget: float
    spacing: float
    needed: float
    curvature: float
    point: tuple
    grid: tuple
    counts: tuple
    half_diagonal: float = 0.0
    clearance: float = math.inf

    @property
    def coarse(self) -> bool:
        """Whether some edge's chord error exceeds the budget, or some cell's half
        diagonal the clearance."""
        return self.chord_error > self.budget or self.half_diagonal > self.clearance

    def message(self) -> str:
        """One line naming the grid, where it is too coarse, and what it needs."""
        x, y, z = self.point
        why = []
        if self.chord_error > self.budget:
            why.append(
                f"{self.spacing:.3g} mm apart at [{x:.4g}, {y:.4g}, {z:.4g}], where the "
                f"surface bends toward the tool by {self.curvature:.3g} 1/mm, it rises "
                f"{self.chord_error:.3g} mm between samples above what the A-maps see, "
                f"more than the {self.budget:.3g} mm the gouge limit leaves (it needs "
                f"{self.needed:.3g} mm there)"
            )
        if self.half_diagonal > self.clearance:
            why.append(
                f"a grid cell's half diagonal is {self.half_diagonal:.3g} mm, more than the "
                f"{self.clearance:.3g} mm holder clearance that covers the tool between "
                "samples"
            )
        return (
            f"sampling: {self.grid[0]} × {self.grid[1]} samples are too coarse: "
            + "; ".join(why)
            + f" (sampling: {{u: {self.counts[0]}, v: {self.counts[1]}}} or finer)"
        )


def edge_curvatures(frames, k_max, k_min, directions) -> np.ndarray:
    """Normal curvature along ``directions`` (..., 3) at points with local ``frames``
    (..., 3, 3), rows X_L, Y_L, Z_L, and principal curvatures (Euler's formula
    κ = κ_max cos²φ + κ_min sin²φ, φ from X_L in the tangent plane), 1/mm."""
    x = np.einsum("...i,...i->...", directions, frames[..., 0, :])
    y = np.einsum("...i,...i->...", directions, frames[..., 1, :])
    r2 = x * x + y * y
    with np.errstate(invalid="ignore", divide="ignore"):
        c2 = np.where(r2 > 0.0, x * x / r2, 1.0)
    return k_max * c2 + k_min * (1.0 - c2)


def sampling_check(samples, budget: float, clearance: float = math.inf) -> SamplingCheck:
    """The sampling grid of ``samples`` (`sculptcam.samples.Samples`, a (nu, nv) grid)
    against the chord-error rule for ``budget`` (mm, > 0) and the half-diagonal rule
    for the holder ``clearance`` (mm; inf: not checked).

    Every edge between neighbouring samples along u and along v counts, with its
    length s (the chord) and κ⁺, the larger of the normal curvatures along it at its
    two ends, clipped at 0. The needed counts scale each direction's intervals by
    its largest s / s* (and both by the largest half diagonal over the clearance),
    with a margin of `COUNT_MARGIN`.
    """
    if not budget > 0.0:
        raise ArgumentError(f"budget must be > 0, got {budget}")
    nu, nv = (int(n) for n in samples.shape)
    pts = np.asarray(samples.points, dtype=float).reshape(nu, nv, 3)
    frames = np.asarray(samples.frames, dtype=float).reshape(nu, nv, 3, 3)
    kmax = np.asarray(samples.k_max, dtype=float).reshape(nu, nv)
    kmin = np.asarray(samples.k_min, dtype=float).reshape(nu, nv)
    best = None
    ratios = []
    for axis in (0, 1):
        if pts.shape[axis] < 2:
            ratios.append(0.0)
            continue
        lo = [slice(None)] * 2
        hi = [slice(None)] * 2
        lo[axis], hi[axis] = slice(None, -1), slice(1, None)
        lo, hi = tuple(lo), tuple(hi)
        d = pts[hi] - pts[lo]
        s = np.linalg.norm(d, axis=-1)
        with np.errstate(invalid="ignore", divide="ignore"):
            t = np.where(s[..., None] > 0.0, d / s[..., None], 0.0)
        k = np.maximum(
            edge_curvatures(frames[lo], kmax[lo], kmin[lo], t),
            edge_curvatures(frames[hi], kmax[hi], kmin[hi], t),
        )
        k = np.maximum(k, 0.0)
        err = k * s * s / 8.0
        # s / s* = s √(κ⁺ / (8 budget)): the factor this direction's intervals must shrink by
        ratios.append(float(np.max(s * np.sqrt(k / (8.0 * budget)))))
        at = np.unravel_index(int(np.argmax(err)), err.shape)
        if best is None or err[at] > best[0]:
            mid = 0.5 * (pts[lo][at] + pts[hi][at])
            best = (float(err[at]), float(s[at]), float(k[at]), tuple(float(c) for c in mid))
    err, s, k, mid = best if best is not None else (0.0, 0.0, 0.0, (0.0, 0.0, 0.0))
    needed = math.sqrt(8.0 * budget / k) if k > 0.0 else math.inf
    half = 0.0
    if nu > 1 and nv > 1:
        diag = np.maximum(
            np.linalg.norm(pts[1:, 1:] - pts[:-1, :-1], axis=-1),
            np.linalg.norm(pts[1:, :-1] - pts[:-1, 1:], axis=-1),
        )
        half = 0.5 * float(diag.max())
    if half > clearance:
        ratios = [max(r, half / clearance) for r in ratios]
    counts = tuple(
        n if r <= 1.0 else int(math.ceil((n - 1) * r * COUNT_MARGIN - 1e-9)) + 1
        for n, r in zip((nu, nv), ratios, strict=True)
    )
    return SamplingCheck(
        err, float(budget), s, needed, k, mid, (nu, nv), counts, half, float(clearance)
    )


def chord_budget(gouge_limit: float, inward: float) -> float:
    """The chord error the sampling may cost, mm: the verification's gouge limit less
    the chords' and joint moves' own allowance below the surface (``inward``), at
    least a fifth of the limit."""
    return max(float(gouge_limit) - float(inward), 0.2 * float(gouge_limit))
