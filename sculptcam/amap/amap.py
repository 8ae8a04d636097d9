"""The accessibility map (paper §3): feasibility over (θ, λ) at every sample point.

For sample point i, θ bin j (θ_j = 360°·j/k in the local frame) and tilt
λ_l = l·step (up to min(max_tilt, 90°)), ``feasible[i, j, l]`` says the
cutter and holder at that posture interfere with nothing:

- ML: the machine reaches the axis (`limits.ml_mask`);
- LG: no local gouging at the contact (`gouge.lg_mask`);
- RG: no part point near the contact inside the tool (`collision`, exact);
- GC: no other part point or obstacle point inside the tool (`collision`).

Every rejected cell records the first constraint, in that order, that
rejects it. ``lambda_min`` is the smallest feasible λ of a bin,
``lambda_max`` the top of the feasible run that starts there, and
``bound_min`` / ``bound_max`` name what stops the run below / above:
``none`` (λ_min = 0), ``ML``, ``LG``, ``RG``, ``GC``, or ``max_tilt`` (the run
reaches the end of the λ grid). For a bin with nothing feasible both bounds
are the constraint that rejects most of its cells, and both λ are NaN.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from sculptcam.amap.collision import (
    Scene,
    build_cloud,
    can_hint,
    carry_hint,
    chunk_blocked,
    have_compiled,
    point_blocked,
    point_blocked_hinted,
)
from sculptcam.amap.gouge import curvature_tolerance, lg_mask
from sculptcam.amap.limits import lambda_grid, ml_mask, theta_grid, travel_mask
from sculptcam.errors import InputError
from sculptcam.geometry.cutter import Cutter
from sculptcam.parallel import pmap

BOUND_NAMES = ("none", "ML", "LG", "RG", "GC", "max_tilt")
NONE, ML, LG, RG, GC, MAX_TILT = range(6)
CONSTRAINTS = ("ML", "LG", "RG", "GC")


@dataclass(frozen=True)
class AccessMap:
    """A-maps of m sample points over k θ bins and n λ values.

    Attributes
    ----------
    theta_deg : (k,) float, degrees, θ_j = 360·j/k in the local frame
    lambda_deg : (n,) float, degrees, λ_l = l·step
    feasible : (m, k, n) bool
    lambda_min_deg, lambda_max_deg : (m, k) float, degrees, NaN where a bin is empty
    bound_min, bound_max : (m, k) int8, codes into ``bound_names``
    bound_names : tuple of str
    meta : dict, JSON-serialisable (key, cutter, settings, tolerances)
    """

    theta_deg: np.ndarray
    lambda_deg: np.ndarray
    feasible: np.ndarray
    lambda_min_deg: np.ndarray
    lambda_max_deg: np.ndarray
    bound_min: np.ndarray
    bound_max: np.ndarray
    bound_names: tuple = BOUND_NAMES
    meta: dict = field(default_factory=dict)

    @property
    def m(self) -> int:
        return int(self.feasible.shape[0])

    @property
    def empty(self) -> np.ndarray:
        """(m,) bool: points where no posture at all is feasible."""
        return ~self.feasible.any(axis=(1, 2))

    def subset(self, index) -> AccessMap:
        """The maps at ``index`` (array or mask)."""
        return AccessMap(
            self.theta_deg,
            self.lambda_deg,
            self.feasible[index],
            self.lambda_min_deg[index],
            self.lambda_max_deg[index],
            self.bound_min[index],
            self.bound_max[index],
            self.bound_names,
            dict(self.meta),
        )


def save_amap(path, amap: AccessMap) -> Path:
    """Write ``amap.npz`` atomically (feasible bit-packed along λ, metadata as JSON)."""
    from sculptcam.fileio import write_npz

    meta = {
        **amap.meta,
        "bound_names": list(amap.bound_names),
        "lambda_count": int(amap.lambda_deg.size),
    }
    return write_npz(
        path,
        theta_deg=amap.theta_deg,
        lambda_deg=amap.lambda_deg,
        feasible=np.packbits(amap.feasible, axis=-1),
        lambda_min_deg=amap.lambda_min_deg,
        lambda_max_deg=amap.lambda_max_deg,
        bound_min=amap.bound_min.astype(np.int8),
        bound_max=amap.bound_max.astype(np.int8),
        meta=np.asarray(json.dumps(meta, sort_keys=True)),
    )


def load_amap(path) -> AccessMap:
    """Read ``amap.npz``; InputError naming the file if it is not a whole one.

    Whole: it reads (`fileio.read_npz`), and with k θ bins and n λ values the
    packed ``feasible`` is (m, k, ⌈n/8⌉) bytes, the λ bounds (m, k) floats, the
    bound codes (m, k) int8 codes into ``bound_names``.
    """
    from sculptcam.fileio import read_npz

    path = Path(path)
    names = ("theta_deg", "lambda_deg", "feasible", "lambda_min_deg", "lambda_max_deg")
    arrays = read_npz(path, (*names, "bound_min", "bound_max", "meta"))
    try:
        meta = json.loads(str(arrays["meta"]))
        n = int(meta["lambda_count"])
    except (KeyError, ValueError, TypeError) as exc:
        raise InputError(f"not a sculptcam amap file ({exc})", path) from exc
    _check_shapes(arrays, n, path)
    feasible = np.unpackbits(arrays["feasible"], axis=-1, count=n).view(bool)  # 0/1 bytes
    return AccessMap(
        arrays["theta_deg"],
        arrays["lambda_deg"],
        feasible,
        arrays["lambda_min_deg"],
        arrays["lambda_max_deg"],
        arrays["bound_min"],
        arrays["bound_max"],
        tuple(meta.get("bound_names", BOUND_NAMES)),
        meta,
    )


def _check_shapes(arrays: dict, n: int, path) -> None:
    """InputError naming ``path`` unless the arrays of an ``amap.npz`` fit together."""
    theta, packed = arrays["theta_deg"], arrays["feasible"]
    k = theta.shape[0] if theta.ndim == 1 else -1
    m = packed.shape[0] if packed.ndim == 3 else -1
    want = {
        "theta_deg": ((k,), "f"),
        "lambda_deg": ((n,), "f"),
        "feasible": ((m, k, (n + 7) // 8), "u"),
        "lambda_min_deg": ((m, k), "f"),
        "lambda_max_deg": ((m, k), "f"),
        "bound_min": ((m, k), "i"),
        "bound_max": ((m, k), "i"),
    }
    for name, (shape, kind) in want.items():
        a = arrays[name]
        if k < 1 or m < 0 or a.shape != shape or a.dtype.kind != kind:
            raise InputError(
                f"not a sculptcam amap file ({name} is {a.dtype} {a.shape}, expected "
                f"{shape} for {n} λ values)",
                path,
            )
    for name in ("bound_min", "bound_max"):
        codes = arrays[name]
        if codes.size and (codes.min() < 0 or codes.max() >= len(BOUND_NAMES)):
            raise InputError(f"not a sculptcam amap file ({name} has unknown codes)", path)


def bounds(reason: np.ndarray, lambda_deg: np.ndarray):
    """λ_min, λ_max and their bounding constraints from per-cell reasons.

    Parameters
    ----------
    reason : (..., n) int, 0 feasible, else the rejecting constraint's code
    lambda_deg : (n,) float

    Returns
    -------
    lambda_min_deg, lambda_max_deg : (...) float (NaN where empty)
    bound_min, bound_max : (...) int8
    """
    n = reason.shape[-1]
    feas = reason == 0
    anyf = feas.any(axis=-1)
    imin = np.argmax(feas, axis=-1)
    ar = np.arange(n)
    after = ~feas & (ar > imin[..., None])
    has_end = after.any(axis=-1)
    iend = np.where(has_end, np.argmax(after, axis=-1), n)
    take = np.take_along_axis
    below = take(reason, np.maximum(imin - 1, 0)[..., None], axis=-1)[..., 0]
    above = take(reason, np.minimum(iend, n - 1)[..., None], axis=-1)[..., 0]
    b_min = np.where(imin == 0, NONE, below)
    b_max = np.where(has_end, above, MAX_TILT)
    counts = np.stack([(reason == c).sum(axis=-1) for c in (ML, LG, RG, GC)], axis=-1)
    dominant = np.argmax(counts, axis=-1) + ML
    b_min = np.where(anyf, b_min, dominant).astype(np.int8)
    b_max = np.where(anyf, b_max, dominant).astype(np.int8)
    lmin = np.where(anyf, lambda_deg[imin], np.nan)
    lmax = np.where(anyf, lambda_deg[iend - 1], np.nan)
    return lmin, lmax, b_min, b_max


def make_scene(
    cutter: Cutter,
    settings,
    part_points,
    obstacle_points=None,
    *,
    tol: float,
    margin: float,
    refine_points=None,
    sizes=(6.0, 1.5),
    compiled: bool | None = None,
    grid_shape=None,
) -> Scene:
    """The kernel's inputs: grids (radians) and the indexed part + obstacle points.

    ``refine_points`` (extra part surface points, a finer grid) join the near
    stage only: they are tested against the cutting part within
    `collision.near_radius` of the contact, where thin rear gouges hide.
    ``grid_shape`` (nu, nv): the part points are that (u, v) grid, row by row
    (the samples), and the refine points, if their count fits, the nodes of a
    grid f times finer without the sample nodes, row by row
    (`stage.refine_points`); the clouds then know each point's node, and a
    neighbour's blockers are carried along with the contact (`carry_hint`).
    """
    part_points = np.asarray(part_points, float).reshape(-1, 3)
    grid = fine = None
    if grid_shape is not None and grid_shape[0] * grid_shape[1] == part_points.shape[0]:
        grid = np.arange(part_points.shape[0], dtype=np.int64)
        fine = _fine_grid(grid_shape, 0 if refine_points is None else len(refine_points))
    cloud = build_cloud(
        part_points, obstacle_points, tol=tol, margin=margin, sizes=sizes, grid=grid,
        grid_shape=grid_shape,
    )  # fmt: skip
    near_cloud = None
    if refine_points is not None and len(refine_points):
        part = np.concatenate([part_points, np.asarray(refine_points, float)])
        near_cloud = build_cloud(
            part, obstacle_points, tol=tol, margin=margin, sizes=sizes,
            grid=None if fine is None else fine[1], grid_shape=None if fine is None else fine[0],
        )  # fmt: skip
    theta_deg = theta_grid(settings.theta_bins)
    lam_deg = lambda_grid(settings.lambda_step, settings.max_tilt)
    theta, lam = np.radians(theta_deg), np.radians(lam_deg)
    if compiled is None:
        compiled = have_compiled()
    return Scene(
        cutter,
        cloud,
        theta,
        lam,
        float(tol),
        float(margin),
        bool(compiled),
        theta_deg,
        lam_deg,
        near_cloud,
    )


def _fine_grid(shape, extra: int):
    """((gu, gv), node of each sample then each extra point), or None when ``extra`` fits no grid.

    The extra points are the nodes of a grid f times finer than ``shape``
    without the sample nodes, row by row (`stage.refine_points`).
    """
    nu, nv = int(shape[0]), int(shape[1])
    for f in range(2, 9):
        gu, gv = f * (nu - 1) + 1, f * (nv - 1) + 1
        if gu * gv - nu * nv == extra:
            i, j = np.meshgrid(np.arange(gu), np.arange(gv), indexing="ij")
            node = (i * gv + j).ravel()
            is_sample = ((i % f == 0) & (j % f == 0)).ravel()
            ii, jj = np.meshgrid(np.arange(nu), np.arange(nv), indexing="ij")
            samples = (f * ii * gv + f * jj).ravel()
            return (gu, gv), np.concatenate([samples, node[~is_sample]]).astype(np.int64)
    return None


def _late_cells(reason) -> np.ndarray:
    """(k, n) bool: the cells within one λ step of those whose label reaches the A-map.

    ``reason`` (k, n): a contact's reasons. Per θ bin the cell below λ_min
    and the cell above the feasible run (`bounds`), each with the cells on
    either side; every cell of a bin with nothing feasible.
    """
    k, n = reason.shape
    feas = reason == 0
    anyf = feas.any(axis=1)
    imin = np.argmax(feas, axis=1)
    after = ~feas & (np.arange(n) > imin[:, None])
    has_end = after.any(axis=1)
    iend = np.argmax(after, axis=1)
    late = np.zeros((k, n), bool)
    rows = np.arange(k)
    for d in (-2, -1, 0):
        i = imin + d
        ok = anyf & (i >= 0)
        late[rows[ok], i[ok]] = True
    for d in (-1, 0, 1):
        i = iend + d
        ok = anyf & has_end & (i < n)
        late[rows[ok], i[ok]] = True
    late[~anyf] = True
    return late


def _reasons(
    scene: Scene,
    points,
    frames,
    k_max,
    k_min,
    tilt_range,
    kappa_tol,
    reach=None,
    hinted=True,
    index=None,
    chunked=True,
):
    """(c, k, n) int8 reasons for a chunk of sample points.

    ML is the tilt range and, with ``reach`` (`limits.MachineReach`), the axis
    travel at the posture's CL point (`limits.travel_mask`). With ``hinted``
    (and the compiled kernel) each point starts from the previous point's
    blockers (`collision.point_blocked_hinted`; the chunk's points are grid
    neighbours): the same reasons, found sooner. With ``index`` (the points'
    indices in the samples) and a scene that knows the sample grid, those
    blockers are carried along with the contact (`collision.carry_hint`).
    ``chunked``: the hinted loop in one compiled call (`collision.chunk_blocked`;
    False: point by point here, its twin).
    """
    ml = ml_mask(frames, scene.lam, scene.theta, tilt_range)
    if reach is not None:
        ml = travel_mask(reach, scene.cutter, points, frames, scene.lam, scene.theta, where=ml)
    lg = lg_mask(scene.cutter, k_max, k_min, scene.lam, scene.theta, kappa_tol)
    reason = np.where(ml, np.where(lg, 0, LG), ML).astype(np.int8)
    hinted = hinted and can_hint(scene)
    if hinted and chunked:
        # the loop below, hinted, in one compiled call (the same steps)
        chunk_blocked(scene, points, frames, reason, index, RG, GC)
        return reason
    if hinted:
        from sculptcam.amap._kernel import late_cells
    who = None
    shape = scene.cloud.grid_shape
    last = -1
    for i in range(points.shape[0]):
        settled = reason[i] != 0
        if settled.all():
            continue
        if hinted:
            if who is not None and index is not None and shape is not None:
                du, dv = divmod(int(index[i]), shape[1])
                pu, pv = divmod(int(index[last]), shape[1])
                du, dv = du - pu, dv - pv
                if max(abs(du), abs(dv)) <= 2:
                    who = carry_hint(
                        scene, who, points[last], frames[last], points[i], frames[i], du, dv
                    )
            late = None if who is None else late_cells(reason[last])
            rg, gc, who = point_blocked_hinted(scene, points[i], frames[i], settled, who, late)
            last = i
        else:
            rg, gc = point_blocked(scene, points[i], frames[i], settled)
        reason[i][rg] = RG
        reason[i][gc & ~rg] = GC
    return reason


def _run_chunk(scene, samples, tilt_range, kappa_tol, reach, i0: int, i1: int):
    """The A-maps of samples i0…i1: (i0, feasible bit-packed along λ, `bounds`)."""
    reason = _reasons(
        scene,
        samples.points[i0:i1],
        samples.frames[i0:i1],
        samples.k_max[i0:i1],
        samples.k_min[i0:i1],
        tilt_range,
        kappa_tol,
        reach,
        index=np.arange(i0, i1),
    )
    return i0, np.packbits(reason == 0, axis=-1), bounds(reason, scene.lam_deg)


def compute_amap(
    samples,
    cutter: Cutter,
    settings,
    tilt_range_deg: tuple[float, float],
    *,
    obstacle_points=None,
    refine=None,
    tol: float = 1e-3,
    margin: float = 0.0,
    workers: int | None = None,
    progress=None,
    chunk: int = 128,
    meta: dict | None = None,
    reach=None,
) -> AccessMap:
    """A-maps at every sample point.

    Parameters
    ----------
    samples : Samples (points, frames, k_max, k_min; plain arrays, no surface needed)
    cutter : Cutter (with holder)
    settings : AmapSettings (theta_bins, lambda_step °, max_tilt °)
    tilt_range_deg : (lo, hi), degrees, the machine's reachable angle between
        the tool axis and part +Z (`Machine.tool_tilt_range_deg`)
    obstacle_points : (q, 3) float or None, mm, samples of obstacle surfaces
        (`scene.sample_mesh`); tested with the tool grown by ``margin``
    refine : (q, 3) float or None, mm, extra part surface points (a finer grid),
        tested against the cutting part near the contact (rear gouging), so
        thin gouges between samples are found
    tol : float, mm, gouge tolerance: a part point counts as cut when it is
        more than ``tol`` inside the tool; also sets the LG curvature slack
        (`gouge.curvature_tolerance`)
    margin : float, mm, obstacle sampling margin (`scene.sample_mesh`)
    reach : `limits.MachineReach` or None: also require the machine's axis
        travel at every posture's CL point (ML)
    workers : int or None, processes over chunks of points (None: every core; the
        maps do not depend on it, `sculptcam.parallel.pmap`)
    progress : callable (done, total) or None

    Returns
    -------
    AccessMap
    """
    scene = make_scene(
        cutter, settings, samples.points, obstacle_points, tol=tol, margin=margin,
        refine_points=refine, grid_shape=samples.shape,
    )  # fmt: skip
    kappa_tol = curvature_tolerance(cutter, tol)
    m, k, n = samples.m, scene.theta.size, scene.lam.size
    packed = np.zeros((m, k, (n + 7) // 8), np.uint8)
    lmin = np.full((m, k), np.nan)
    lmax = np.full((m, k), np.nan)
    bmin = np.zeros((m, k), np.int8)
    bmax = np.zeros((m, k), np.int8)
    starts = list(range(0, m, chunk))
    done = 0

    def store(_index, result):
        nonlocal done
        i0, bits, (a, b, c, d) = result
        i1 = i0 + bits.shape[0]
        packed[i0:i1], lmin[i0:i1], lmax[i0:i1], bmin[i0:i1], bmax[i0:i1] = bits, a, b, c, d
        done += i1 - i0
        if progress is not None:
            progress(done, m)

    tilt_range = tuple(tilt_range_deg)
    pmap(
        lambda i0: _run_chunk(scene, samples, tilt_range, kappa_tol, reach, i0, min(i0 + chunk, m)),
        starts,
        workers=workers,
        min_items=2,
        on_result=store,
        first_here=True,
    )
    feasible = np.unpackbits(packed, axis=-1, count=n).view(bool)  # 0/1 bytes: no copy
    info = {
        "units": {"angles": "deg", "lengths": "mm"},
        "cutter": cutter.as_dict(),
        "theta_bins": int(settings.theta_bins),
        "lambda_step": float(settings.lambda_step),
        "max_tilt": float(settings.max_tilt),
        "tilt_range_deg": [float(x) for x in tilt_range_deg],
        "travel": None if reach is None else [float(x) for x in reach.part_origin],
        "tol": float(tol),
        "margin": float(margin),
        "part_points": int(samples.m),
        "refine_points": 0 if refine is None else int(len(refine)),
        "obstacle_points": 0 if obstacle_points is None else int(len(obstacle_points)),
        "bound_names": list(BOUND_NAMES),
    }
    info.update(meta or {})
    return AccessMap(
        scene.theta_deg,
        scene.lam_deg,
        feasible,
        lmin,
        lmax,
        bmin,
        bmax,
        BOUND_NAMES,
        info,
    )


def point_detail(scene: Scene, point, frame, k_max, k_min, tilt_range_deg, reach=None) -> dict:
    """Every constraint's mask at one point (for plots and `amap --at`).

    Returns
    -------
    dict of (k, n) bool arrays ``ML``, ``LG``, ``RG``, ``GC`` (True = that
    constraint rejects the cell; RG/GC tested on every cell, not only the
    cells ML/LG leave), and ``reason`` (k, n) int8 with the A-map's priority.
    """
    frames = np.asarray(frame, float)[None]
    kappa_tol = curvature_tolerance(scene.cutter, scene.tol)
    ml = ml_mask(frames, scene.lam, scene.theta, tilt_range_deg)[0]
    if reach is not None:
        ml &= travel_mask(
            reach, scene.cutter, np.asarray(point, float)[None], frames, scene.lam, scene.theta
        )[0]
    lg = lg_mask(scene.cutter, [k_max], [k_min], scene.lam, scene.theta, kappa_tol)[0]
    rg, gc = point_blocked(scene, point, frame, None)
    reason = np.where(~ml, ML, np.where(~lg, LG, np.where(rg, RG, np.where(gc, GC, 0))))
    return {"ML": ~ml, "LG": ~lg, "RG": rg, "GC": gc, "reason": reason.astype(np.int8)}
