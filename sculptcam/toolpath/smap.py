"""The smoothness map (S-map) at a point: PCR along every cutting direction (§4.2).

Step 1 (discrete PCRs): the neighbourhood of P is the sample points P_j with
``|P P_j| ≤ d₀``, ``d₀ = min(1 / max(|κ_max|, |κ_min|), 2R)`` (R the cutter's
outer radius; κ from the sample nearest to P). Each P_j gives a direction
β_j (the angle of the X–Y projection of P P_j from +X), the posture of P along
β_j (`posture.axes_at`, interpolated) and of P_j along β_j (its own A-map), and
``PCR_j = |V_j − V| / |P_j − P|`` (Eq. 1).

Convention (ours, documented): only the outer ring ``d₀/2 ≤ |P P_j| ≤ d₀``
is used when it holds at least `MIN_RING` points (else the whole disc), thinned
evenly to at most `MAX_NODES` nodes (a 201 × 201 grid puts ~500 points in the
ring of a 12 mm d₀; 160 keep the angular resolution near 2°). A
short baseline divides the A-map's λ quantisation (one λ step, typically 1°)
by a small distance and turns it into spurious PCR; the outer ring measures
the posture change over the distance the paper chose for it.

Step 2 (any direction): PCR(β) is the linear interpolation, periodic in β,
between the two β_j nearest to β. Its extrema are therefore at nodes, which is
how `SMap.best` and `SMap.worst` find them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sculptcam.toolpath.posture import (
    PostureField,
    beta_of,
    combine_neighbours,
    sample_axes,
    tangent_from_beta,
)
from sculptcam.toolpath.surfwalk import unit

MIN_RING = 8
MAX_NODES = 160
TIE_PCR = 1e-7  # 1/mm: PCRs closer than this are equal when picking a direction
TIE_FRACTION = 0.1  # of the PCR range in the window: near-minimal directions tie
TWO_PI = 2 * np.pi


def wrap(angle):
    """Angle(s) wrapped to (−π, π]."""
    return np.pi - np.mod(np.pi - np.asarray(angle, dtype=float), TWO_PI)


@dataclass(frozen=True)
class SMap:
    """PCR along directions at one point.

    Attributes
    ----------
    beta : (k,) float, radians in [0, 2π), sorted (the nodes β_j)
    pcr : (k,) float, 1/mm
    d0 : float, neighbourhood radius used, mm
    """

    beta: np.ndarray
    pcr: np.ndarray
    d0: float

    def along(self, beta) -> np.ndarray:
        """PCR(β) by periodic linear interpolation between the nearest nodes, 1/mm."""
        beta = np.mod(np.asarray(beta, dtype=float), TWO_PI)
        if self.beta.size == 1:
            return np.full(beta.shape, float(self.pcr[0]))
        return np.interp(beta, self.beta, self.pcr, period=TWO_PI)

    def best(self, center: float | None = None, half_width: float = np.pi / 2):
        """(β, PCR) of the smallest PCR, optionally only within ``center ± half_width``.

        The interpolant is piecewise linear, so its minimum over an interval is
        at a node or at an end of the interval. Near-ties — within `TIE_PCR` plus
        `TIE_FRACTION` of the PCR range inside the window — go to the direction
        nearest ``center``: the S-map is an estimate (A-map λ steps, neighbour
        sampling), and among equally smooth directions the path keeps going
        straight (exactly straight on a plane) instead of zigzagging on noise.
        """
        return self._extreme(np.argmin, center, half_width)

    def worst(self, center: float | None = None, half_width: float = np.pi / 2):
        """(β, PCR) of the largest PCR (see `best`)."""
        return self._extreme(np.argmax, center, half_width)

    def _extreme(self, pick, center, half_width):
        if center is None:
            i = int(pick(self.pcr))
            return float(self.beta[i]), float(self.pcr[i])
        inside = np.abs(wrap(self.beta - center)) <= half_width
        ends = np.mod(np.array([center - half_width, center + half_width]), TWO_PI)
        cand_b = np.concatenate([self.beta[inside], ends, [np.mod(center, TWO_PI)]])
        cand_p = np.concatenate([self.pcr[inside], self.along(ends), self.along([center])])
        # near-ties go to the direction nearest the centre: straight on
        target = cand_p[int(pick(cand_p))]
        tol = TIE_PCR + TIE_FRACTION * float(np.ptp(cand_p))
        tied = np.flatnonzero(np.abs(cand_p - target) <= tol)
        i = int(tied[np.argmin(np.abs(wrap(cand_b[tied] - center)))])
        return float(cand_b[i]), float(cand_p[i])


def neighbourhood_radius(k_max: float, k_min: float, cutter_radius: float) -> float:
    """d₀ = min(1 / max(|κ_max|, |κ_min|), 2R), mm (§4.2)."""
    k = max(abs(float(k_max)), abs(float(k_min)))
    return float(min(1.0 / k if k > 0 else np.inf, 2.0 * cutter_radius))


def smap_at(
    field: PostureField, point: np.ndarray, normal: np.ndarray, cutter_radius: float
) -> SMap:
    """The S-map at a surface point (sample or not).

    Parameters
    ----------
    point : (3,) float, mm, on the surface
    normal : (3,) float, unit surface normal there (for the direction tangents)
    cutter_radius : float, R, mm
    """
    samples = field.samples
    point = np.asarray(point, dtype=float)
    _, nearest = field.tree.query(point)
    d0 = neighbourhood_radius(samples.k_max[nearest], samples.k_min[nearest], cutter_radius)
    ball = field.tree.query_ball_point(point, d0)
    idx, rel, dist = _neighbours(field, point, d0, ball)
    nd, ni = field.tree.query(point, k=field.neighbours)
    nd = np.broadcast_to(np.atleast_1d(nd), (idx.size, np.size(nd)))
    ni = np.broadcast_to(np.atleast_1d(ni), (idx.size, np.size(ni)))
    beta, pcr = _beta_pcr(field, idx, rel, dist, np.broadcast_to(normal, (idx.size, 3)), nd, ni)
    order = np.lexsort((pcr, beta))
    return SMap(beta[order], pcr[order], d0)


def _beta_pcr(field: PostureField, idx, rel, dist, normals, nd, ni):
    """The S-map's directions β and PCRs at its neighbour samples ``idx`` (q,)
    (`smap_at`, `_smaps`): ``rel`` (q, 3), ``dist`` (q,) from the point, ``normals``
    (q, 3) the point's normal per row, ``nd``/``ni`` (q, k) the point's nearest
    samples per row (`combine_neighbours`)."""
    beta = beta_of(rel)
    dirs = tangent_from_beta(normals, beta)
    V0, _ = combine_neighbours(field, nd, ni, dirs, normals=normals)
    # neighbour j moves along the same global direction, on its own tangent plane
    nj = field.samples.normals[idx]
    dirs_j = unit(dirs - np.sum(dirs * nj, axis=1, keepdims=True) * nj)
    Vj = sample_axes(field, idx, dirs_j)
    return beta, np.linalg.norm(Vj - V0, axis=1) / dist


def _neighbours(field: PostureField, point, d0: float, ball):
    """The S-map's neighbour samples of ``point`` among ``ball`` (the samples within d0).

    The ring beyond d0/2 when it has MIN_RING points, evenly thinned to
    MAX_NODES; the nearest few when nothing is within d0.

    Returns
    -------
    idx : (q,) int; rel : (q, 3) float, mm, from ``point``; dist : (q,) float, mm
    """
    samples = field.samples
    idx = np.asarray(ball, dtype=int)
    rel = samples.points[idx] - point
    dist = np.linalg.norm(rel, axis=1)
    keep = dist > 1e-9
    ring = keep & (dist >= 0.5 * d0)
    if np.count_nonzero(ring) >= MIN_RING:
        keep = ring
    idx, rel, dist = idx[keep], rel[keep], dist[keep]
    if idx.size > MAX_NODES:  # even thinning (index order is u-major, so spatially even)
        order = np.argsort(idx, kind="stable")
        pick = order[np.linspace(0, idx.size - 1, MAX_NODES).round().astype(int)]
        idx, rel, dist = idx[pick], rel[pick], dist[pick]
    if idx.size == 0:  # isolated point: no neighbours within d0, take the nearest few
        dd, idx = field.tree.query(point, k=min(MIN_RING + 1, samples.m))
        idx = np.atleast_1d(idx)[np.atleast_1d(dd) > 1e-9]
        rel = samples.points[idx] - point
        dist = np.linalg.norm(rel, axis=1)
    return idx, rel, dist


def smaps_at(field, points, normals, cutter_radius, chunk: int = 64) -> list[SMap]:
    """`smap_at` for each row of ``points`` (N, 3), ``normals`` (N, 3), the same S-maps
    to the bit: each point's neighbourhood is found as `smap_at` finds it, and the
    postures of all points' directions are blended in one batch (every step is row by
    row, so batching changes no value; ``chunk`` points at a time bound the memory).
    Where the planners need many S-maps at known points (the LH correction, the
    iso-planar direction search) this saves the per-call overhead of ~100 small
    array operations per S-map."""
    points = np.asarray(points, dtype=float).reshape(-1, 3)
    normals = np.asarray(normals, dtype=float).reshape(-1, 3)
    out: list[SMap] = []
    for a in range(0, len(points), chunk):
        out += _smaps(field, points[a : a + chunk], normals[a : a + chunk], cutter_radius)
    return out


def _smaps(field: PostureField, points, normals, cutter_radius) -> list[SMap]:
    samples = field.samples
    if len(points) == 0:
        return []
    _, nearest = field.tree.query(points)
    nearest = np.atleast_1d(nearest)
    d0s = [neighbourhood_radius(samples.k_max[i], samples.k_min[i], cutter_radius) for i in nearest]
    balls = field.tree.query_ball_point(points, np.array(d0s), return_sorted=False)
    nd_all, ni_all = field.tree.query(points, k=field.neighbours)
    nd_all = np.asarray(nd_all).reshape(len(points), -1)
    ni_all = np.asarray(ni_all).reshape(len(points), -1)
    idxs, rels, dists = [], [], []
    for point, d0, ball in zip(points, d0s, balls, strict=True):
        idx, rel, dist = _neighbours(field, point, d0, ball)  # as `smap_at`
        idxs.append(idx)
        rels.append(rel)
        dists.append(dist)
    sizes = np.array([len(i) for i in idxs])
    idx = np.concatenate(idxs)
    rel = np.concatenate(rels)
    dist = np.concatenate(dists)
    normal = np.repeat(normals, sizes, axis=0)
    nd = np.repeat(nd_all, sizes, axis=0)
    ni = np.repeat(ni_all, sizes, axis=0)
    beta, pcr = _beta_pcr(field, idx, rel, dist, normal, nd, ni)
    out = []
    for d0, b, p in zip(
        d0s,
        np.split(beta, np.cumsum(sizes)[:-1]),
        np.split(pcr, np.cumsum(sizes)[:-1]),
        strict=True,
    ):
        order = np.lexsort((p, b))
        out.append(SMap(b[order], p[order], d0))
    return out
