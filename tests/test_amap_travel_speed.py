"""The compiled ML travel and LG masks against their numpy references, cell for cell.

The travel kernel decides most postures from algebraic sines and cosines and
falls back to the reference's formulas near a limit; the LG kernel repeats
the reference's arithmetic in loops. Both must give the numpy masks exactly:
on chair-seat points (under the arch, at the travel limits) and on seeded
random and constructed border-line cases.
"""

import dataclasses
import sys
from pathlib import Path

import numpy as np
import pytest

from sculptcam.amap._travel import XYZ_SLACK, travel_compiled
from sculptcam.amap.gouge import curvature_tolerance, lg_mask
from sculptcam.amap.limits import MachineReach, lambda_grid, ml_mask, theta_grid, travel_mask
from sculptcam.geometry.cutter import Cutter, axis_from_posture, cl_point, contact_curvatures
from sculptcam.machine.kinematics import inverse

sys.path.insert(0, str(Path(__file__).parent))
from helpers import random_frames as _random_frames  # noqa: E402
from rs274.helpers import machine  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
M = machine()
CUTTER = Cutter(6.0, 0.5, 35.0)
LAM = np.radians(lambda_grid(1.0, 90.0))
THETA = np.radians(theta_grid(72))


def _with_axes(machine_, **changes):
    """The machine with some axes' fields replaced: ``C={"min": -30.0}``."""
    axes = tuple(
        dataclasses.replace(a, **changes[a.name]) if a.name in changes else a for a in machine_.axes
    )
    return dataclasses.replace(machine_, axes=axes)


def _rotation(axis, angle):
    """Rotation matrix about ``axis`` by ``angle`` (Rodrigues): rows X_L, Y_L, Z_L."""
    k = np.asarray(axis, float) / np.linalg.norm(axis)
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(angle) * kx + (1 - np.cos(angle)) * kx @ kx


def _both(reach, points, frames, lam, theta, where=None):
    ref = travel_mask(reach, CUTTER, points, frames, lam, theta, compiled=False)
    fast = travel_mask(reach, CUTTER, points, frames, lam, theta, where, compiled=True)
    return (ref if where is None else ref & where), fast


@pytest.fixture(scope="module")
def chair():
    from sculptcam.job import load_job
    from sculptcam.pipeline.amap import job_inputs
    from sculptcam.pipeline.sample import sample_job

    job = load_job(ROOT / "samples" / "chair_seat" / "job.yaml")
    samples = sample_job(job)
    return job, samples, job_inputs(job, samples)


@pytest.mark.slow
def test_chair_seat_travel_equals_the_reference_under_the_arch_and_at_the_limits(chair):
    job, samples, inp = chair
    reach, cutter = inp["reach"], inp.get("cutter", job.cutter)
    assert cutter.radius == CUTTER.radius and cutter.corner_radius == CUTTER.corner_radius
    nu, nv = samples.shape
    v = (np.arange(samples.m) % nv) / (nv - 1)
    # every 307th point with v ≥ 0.36 (under the arch) and every 401st of the
    # rest; the seat's far corners are where X, Y, Z run out of travel
    idx = np.r_[np.nonzero(v >= 0.36)[0][::307], np.nonzero(v < 0.36)[0][::401]]
    points, frames = samples.points[idx], samples.frames[idx]
    ml = ml_mask(frames, LAM, THETA, inp["tilt_range_deg"])
    ref, fast = _both(reach, points, frames, LAM, THETA)
    travel_rejects = ml & ~ref
    assert travel_rejects.any(axis=(1, 2)).sum() >= 20  # points at the travel limits
    assert (ml & ref).sum() > 0.9 * ml.sum()
    assert np.array_equal(ref, fast)
    _, fast_ml = _both(reach, points, frames, LAM, THETA, ml)
    assert np.array_equal(ref & ml, fast_ml)


def test_chair_seat_lg_equals_the_reference(chair):
    job, samples, inp = chair
    kt = curvature_tolerance(job.cutter, inp["tol"])
    k1, k2 = samples.k_max[::19], samples.k_min[::19]
    ref = lg_mask(job.cutter, k1, k2, LAM, THETA, kt, compiled=False)
    fast = lg_mask(job.cutter, k1, k2, LAM, THETA, kt, compiled=True)
    assert ref.any() and not ref.all()
    assert np.array_equal(ref, fast)


MACHINES = {
    "sample": M,
    # C under a turn: C decides, every posture takes the reference's formulas
    "short_c": _with_axes(M, C={"min": -30.0, "max": 200.0}),
    # reversed directions: the program values' limits flip in the kernel's bands
    "reversed": _with_axes(M, X={"direction": -1}, Y={"direction": -1}, A={"direction": -1}),
    # a tilt both branches reach, and A limits cutting both
    "narrow_a": _with_axes(M, A={"min": -40.0, "max": 35.0}),
}


@pytest.mark.parametrize("name", sorted(MACHINES))
def test_random_frames_and_points_equal_the_reference(name):
    rng = np.random.default_rng(17 + len(name))
    m = 30
    points = np.c_[rng.uniform(-130, 130, m), rng.uniform(-130, 130, m), rng.uniform(-40, 70, m)]
    frames = _random_frames(rng, m)
    frames[:4] = np.eye(3)  # vertical normals: λ = 0 is the pole (A = 0, C by convention)
    lam = np.radians(np.r_[0.0, 0.05, np.arange(1, 91, 6.0), 90.0])
    theta = np.radians(np.arange(0, 360, 15.0))
    reach = MachineReach(MACHINES[name], (3.0, -4.0, 12.0), 20.0, 5.0)
    ref, fast = _both(reach, points, frames, lam, theta)
    assert ref.any() and not ref.all()
    assert np.array_equal(ref, fast)
    where = rng.random(ref.shape) < 0.6
    ref_w, fast_w = _both(reach, points, frames, lam, theta, where)
    assert np.array_equal(ref_w, fast_w)
    # the kernel decided all of it itself but on the flat frames, where θ = 120°
    # puts branch P's C exactly on the short C travel's −30° (= 330°)
    unsure = travel_compiled(reach, CUTTER, points, frames, lam, theta)[1]
    assert not unsure[4:].any() and unsure.any() == (name == "short_c")


@pytest.mark.parametrize("name", ["sample", "short_c"])
def test_near_the_pole_and_the_upright_threshold_equal_the_reference(name):
    # Normals a hair off vertical (C ill-conditioned at λ = 0) and tilts around
    # the reference's n ∥ V threshold (|n − (n·V)V| = sin λ ≤ 1e-12): the
    # kernel leaves these points to the reference's formulas.
    rng = np.random.default_rng(3)
    m = 12
    points = np.c_[rng.uniform(-60, 60, m), rng.uniform(-60, 60, m), rng.uniform(-20, 40, m)]
    frames = _random_frames(rng, m)
    angles = (0.0, 1e-12, 1e-9, 1e-6, 1e-4)
    for i, angle in enumerate(angles):
        frames[i] = _rotation(rng.normal(size=3), angle)
    reach = MachineReach(MACHINES[name], (3.0, -4.0, 12.0), 20.0, 5.0)
    theta = np.radians(np.arange(0, 360, 30.0))
    pole = np.r_[0.0, np.radians([10.0, 40.0])]
    ref, fast = _both(reach, points, frames, pole, theta)
    assert np.array_equal(ref, fast)
    unsure = travel_compiled(reach, CUTTER, points, frames, pole, theta)[1]
    assert unsure[1:4].all() and not unsure[0] and not unsure[5:].any()
    for tiny in (3e-13, 1e-12, 2e-12, 1e-9, 1e-7):
        lam = np.r_[tiny, np.radians(20.0)]
        ref, fast = _both(reach, points, frames, lam, theta)
        assert ref.any()
        assert np.array_equal(ref, fast)
        # the tip's radial direction is uncertain there
        assert travel_compiled(reach, CUTTER, points, frames, lam, theta)[1].all()


def _postures(rng, m):
    """m random reachable-looking postures: frames, λ, θ (one each), contact points."""
    frames = _random_frames(rng, m)
    lam = rng.uniform(0.05, 1.5, m)
    theta = rng.uniform(0, 2 * np.pi, m)
    points = np.c_[rng.uniform(-60, 60, m), rng.uniform(-60, 60, m), rng.uniform(-20, 30, m)]
    return frames, lam, theta, points


@pytest.mark.parametrize("offset", [0.0, 3e-10, -3e-10, 0.3 * XYZ_SLACK, -3 * XYZ_SLACK])
def test_postures_moved_onto_an_xyz_limit_equal_the_reference(offset):
    # Move each contact point so that one joint coordinate of branch N lands on
    # its limit (± offset): within the slack the kernel must take the
    # reference's formulas, beyond it its own decision must still agree.
    rng = np.random.default_rng(23)
    m = 60
    reach = MachineReach(M, (0.0, 0.0, 10.0), 20.0, 5.0)
    lo, hi = reach.limits()
    frames, lam, theta, points = _postures(rng, m)
    axes = axis_from_posture(frames, lam, theta)
    tips = cl_point(CUTTER, points, frames[:, 2], axes)
    jn, _ = inverse(M, tips, axes, reach.part_origin)
    k = rng.integers(0, 3, m)
    top = rng.random(m) < 0.5
    target = np.where(top, hi[k] + 1e-9, lo[k] - 1e-9) + offset * np.where(top, 1.0, -1.0)
    # joints = r + d + Rx(a)(Rz(c) q − d): a shift s of q moves them by Rx(a) Rz(c) s
    a, c = jn[:, 3], jn[:, 4]
    ca, sa, cc, sc = np.cos(a), np.sin(a), np.cos(c), np.sin(c)
    rz = np.stack(
        [np.c_[cc, -sc, 0 * cc], np.c_[sc, cc, 0 * cc], np.c_[0 * cc, 0 * cc, 1 + 0 * cc]], 1
    )
    rx = np.stack(
        [np.c_[1 + 0 * ca, 0 * ca, 0 * ca], np.c_[0 * ca, ca, -sa], np.c_[0 * ca, sa, ca]], 1
    )
    rot = rx @ rz
    points = points + rot[np.arange(m), k] * (target - jn[np.arange(m), k])[:, None]
    jn2, _ = inverse(M, cl_point(CUTTER, points, frames[:, 2], axes), axes, reach.part_origin)
    assert np.abs(jn2[np.arange(m), k] - target).max() < 1e-11  # on the limit, to rounding
    # within the slack the kernel leaves the point to the reference's formulas
    # (unless A or another coordinate rules branch N out for certain)
    unsure = np.array([
        travel_compiled(reach, CUTTER, points[[i]], frames[[i]], lam[[i]], theta[[i]])[1][0]
        for i in range(m)
    ])  # fmt: skip
    if abs(offset) < XYZ_SLACK:
        assert unsure.sum() >= m // 2
    else:
        assert not unsure.any()
    ref = np.empty(m, bool)
    for i in range(m):
        one = slice(i, i + 1)
        r, f = _both(reach, points[one], frames[one], lam[one], theta[one])
        assert r[0, 0, 0] == f[0, 0, 0], (i, offset)
        ref[i] = r[0, 0, 0]
    assert ref.any() and not ref.all()


def test_tilts_exactly_at_the_a_limits_equal_the_reference():
    # Flat frame: the tilt is λ itself, put on A's limits (100° on N, 50° on P,
    # and the narrow machine's 40° / 35°) and a hair either side.
    reach_m = [
        MachineReach(M, (0.0, 0.0, 10.0)),
        MachineReach(MACHINES["narrow_a"], (0.0, 0.0, 10.0)),
    ]
    deg = np.array([35.0, 40.0, 50.0, 100.0])
    lam = np.radians(np.r_[deg, deg + 1e-9, deg - 1e-9, deg + 1e-7, deg - 1e-7])
    theta = np.radians(np.arange(0, 360, 5.0))
    rng = np.random.default_rng(31)
    points = np.c_[rng.uniform(-30, 30, 8), rng.uniform(-30, 30, 8), rng.uniform(-10, 10, 8)]
    frames = np.repeat(np.eye(3)[None], 8, 0)
    for reach in reach_m:
        ref, fast = _both(reach, points, frames, lam, theta)
        assert ref.any() and not ref.all()
        assert np.array_equal(ref, fast)


def test_compiled_lg_equals_the_reference_on_random_and_border_line_curvatures():
    rng = np.random.default_rng(41)
    lam = np.radians(np.r_[0.0, lambda_grid(3.0, 90.0)[1:]])
    theta = np.radians(theta_grid(24))  # includes θ = 0, 90°, 180°: s or c exactly 0 or 1
    cutters = [CUTTER, Cutter(6.0, 6.0, 35.0), Cutter(5.0, 0.0, 30.0), Cutter(8.0, 2.0, 40.0)]
    for cutter in cutters:
        k_m, k_p = contact_curvatures(cutter, lam)
        finite = np.isfinite(k_m)
        kt = curvature_tolerance(cutter, 1e-3)
        k1 = rng.normal(0, 0.3, 200)
        k2 = np.minimum(k1, rng.normal(0, 0.3, 200))
        # border lines: the bin θ = 0 has a = k_m − κ_max + tol, b = k_p − κ_min + tol
        k1[:20] = (k_m[finite][rng.integers(0, finite.sum(), 20)] + kt) if finite.any() else 1.0
        k2[20:40] = k_p[rng.integers(1, lam.size, 20)] + kt
        k1[40:60] = k2[40:60]  # umbilics: off = 0
        k1[60:70] = k2[60:70] = 0.0  # a plane
        k1[70], k2[71] = np.nan, np.inf
        for tol in (kt, 0.0, -kt):
            with np.errstate(invalid="ignore"):  # the NaN and inf rows
                ref = lg_mask(cutter, k1, k2, lam, theta, tol, compiled=False)
            fast = lg_mask(cutter, k1, k2, lam, theta, tol, compiled=True)
            assert ref.any() and not ref.all()
            assert np.array_equal(ref, fast)
        # the border-line rows do flip within the grid (they are border lines)
        ref = lg_mask(cutter, k1[:40], k2[:40], lam, theta, kt, compiled=False)
        assert ref.any() and not ref.all()


def test_nan_points_and_frames_are_unreachable_as_in_the_reference():
    reach = MachineReach(M, (3.0, -4.0, 12.0), 20.0, 5.0)
    rng = np.random.default_rng(9)
    points = np.c_[rng.uniform(-60, 60, 4), rng.uniform(-60, 60, 4), rng.uniform(-20, 40, 4)]
    frames = _random_frames(rng, 4)
    points[1, 0] = np.nan
    frames[2, 0, 1] = np.nan
    lam, theta = np.radians([0.0, 10.0, 45.0]), np.radians([0.0, 90.0, 200.0])
    with np.errstate(invalid="ignore"):
        ref, fast = _both(reach, points, frames, lam, theta)
    assert ref[[0, 3]].any() and not ref[[1, 2]].any()
    assert np.array_equal(ref, fast)
