"""Helpers shared by the test modules (the fixtures built on them are in conftest.py).

- paths: ROOT, the committed samples (ANALYTIC, CHAIR);
- planning on analytic surfaces: `synthetic_amap`, `context`;
- random directions and frames: `random_unit`, `random_frames`;
- the command in a child process: `run_cli`; a verification's report: `verification_report`;
- job files: `plane_yaml`, `write_tiny_job` (test_run's tiny job), `write_probe_job`
  (the probes' and fault tests' job), `chair_seat_41`;
- the degenerate surfaces of the fixture catalogue: `collapsed_triangle`,
  `flat_bicubic`, `paraboloid`, `monkey_saddle`.

Test modules import them as ``from helpers import ...`` (tests/ is on sys.path, as
for ``rs274.helpers``); benchmarks add tests/ to sys.path first.
"""

from __future__ import annotations

import copy
import os
import subprocess
import sys
import types
from pathlib import Path

import numpy as np
import yaml

from sculptcam.geometry.analytic import plane
from sculptcam.geometry.surface import NurbsSurface, save_surface

ROOT = Path(__file__).resolve().parents[1]


def run_cli(*args, cwd, timeout: float = 120):
    """``python -m sculptcam ARGS`` in ``cwd`` (this tree first on the path), its
    output captured as text: the CompletedProcess."""
    return subprocess.run(
        [sys.executable, "-m", "sculptcam", *(str(a) for a in args)],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=timeout,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
    )


#: the exact analytic surfaces written by samples/make_samples.py
ANALYTIC = ROOT / "samples" / "analytic"
CHAIR = ROOT / "samples" / "chair_seat"


# --------------------------------------------------------------------------
# planning on analytic surfaces


def synthetic_amap(lam_min_deg, lam_step=1.0):
    """An A-map whose feasible set at each (point, θ) is λ ≥ λ_min (NaN: empty bin)."""
    lam_min_deg = np.asarray(lam_min_deg, dtype=float)
    k = lam_min_deg.shape[1]
    lam = np.arange(0.0, 90.0 + 1e-9, lam_step)
    with np.errstate(invalid="ignore"):
        feas = lam[None, None, :] >= lam_min_deg[..., None]
    return types.SimpleNamespace(
        theta_deg=np.arange(k) * 360.0 / k,
        lambda_deg=lam,
        feasible=feas & np.isfinite(lam_min_deg)[..., None],
        lambda_min_deg=lam_min_deg,
        lambda_max_deg=np.where(np.isfinite(lam_min_deg), 90.0, np.nan),
    )


def context(surface, nu, nv, cutter, tau, h, lam=0.0, **tolerances):
    """A planning context on ``surface`` sampled ``nu × nv`` over its whole domain, with
    a synthetic A-map allowing λ ≥ ``lam`` (deg) at 72 θ bins everywhere, and
    ``Tolerances(tau, h, **tolerances)``."""
    from sculptcam.job import Tolerances
    from sculptcam.sampling import sample_surface
    from sculptcam.toolpath.planner import make_context

    smp = sample_surface(surface, ((0, 1), (0, 1)), nu, nv)
    amap = synthetic_amap(np.full((smp.m, 72), lam))
    return make_context(surface, smp, amap, cutter, Tolerances(tau, h, **tolerances))


# --------------------------------------------------------------------------
# random directions and frames


def random_unit(rng, n):
    """``n`` unit vectors, uniform on the sphere, (n, 3)."""
    v = rng.normal(size=(n, 3))
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def random_frames(rng, m):
    """``m`` random right-handed local frames (rows X_L, Y_L, Z_L), normals facing up."""
    q, _ = np.linalg.qr(rng.normal(size=(m, 3, 3)))
    q[:, 2] *= np.sign(q[:, 2, 2])[:, None]  # normals facing up
    q[:, 1] = np.cross(q[:, 2], q[:, 0])  # right-handed rows X_L, Y_L, Z_L
    return q


# --------------------------------------------------------------------------
# job files


def plane_yaml(size_x, size_y) -> str:
    """A surface file: the bilinear plane z = 0 over x ∈ [0, size_x], y ∈ [0, size_y]
    (mm), knots [0, 1] both ways. The numbers are written as given (20 or 6.0)."""
    return f"""type: nurbs
degree_u: 1
degree_v: 1
knots_u: [0, 0, 1, 1]
knots_v: [0, 0, 1, 1]
control_points:
  - [[0, 0, 0], [0, {size_y}, 0]]
  - [[{size_x}, 0, 0], [{size_x}, {size_y}, 0]]
"""


#: the tiny job of test_run: a 20 × 15 mm plane, 13 × 11 samples, 24 θ bins, 5° steps
TINY_JOB = """name: tiny
surface: {file: plane.yaml}
cutter: {radius: 3, corner_radius: 1, length: 25, holder: [{radius: 8, length: 20}]}
tolerances: {profile: 0.1, scallop: 0.1}
sampling: {u: 13, v: 11}
amap: {theta_bins: 24, lambda_step: 5.0, max_tilt: 30.0}
post: {feed: 1500, clearance: 10}
output: out
"""


def write_tiny_job(folder: Path) -> Path:
    """Write the tiny job (``plane.yaml`` and ``job.yaml``, output ``out/``) into
    ``folder``; returns the job file's path."""
    (folder / "plane.yaml").write_text(plane_yaml(20, 15))
    (folder / "job.yaml").write_text(TINY_JOB)
    return folder / "job.yaml"


#: a small valid job: a 50 × 40 mm plane on a 7 × 7 grid, 8 θ bins, 15° λ steps
PROBE_JOB = {
    "name": "probe",
    "surface": {"file": "part.surface.yaml"},
    "cutter": {"radius": 5.0, "corner_radius": 1.0, "length": 30.0},
    "tolerances": {"profile": 0.1, "scallop": 0.2},
    "sampling": {"u": 7, "v": 7},
    "amap": {"theta_bins": 8, "lambda_step": 15.0},
    "output": "out",
}


def write_probe_job(folder: Path, file: str = "job.yaml", **changes) -> Path:
    """`PROBE_JOB` with the top-level ``changes`` as ``folder / file``, its plane beside it
    (``part.surface.yaml``); returns the job file's path."""
    save_surface(folder / "part.surface.yaml", plane(50.0, 40.0))
    path = folder / file
    path.write_text(yaml.safe_dump({**copy.deepcopy(PROBE_JOB), **changes}, sort_keys=False))
    return path


def chair_seat_41():
    """The chair seat on a 41 × 41 grid, 24 θ bins, 3° steps (a subset of the
    benchmark): (job, samples, the A-map stage's inputs)."""
    import dataclasses

    from sculptcam.job import AmapSettings, Sampling, load_job
    from sculptcam.pipeline.amap import job_inputs
    from sculptcam.pipeline.sample import sample_job

    job = load_job(CHAIR / "job.yaml")
    job = dataclasses.replace(job, sampling=Sampling(41, 41), amap=AmapSettings(24, 3.0, 90.0))
    samples = sample_job(job)
    return job, samples, job_inputs(job, samples)


# --------------------------------------------------------------------------
# degenerate surfaces (exact; their closed forms are checked in test_fixtures.py)


def collapsed_triangle(size: float = 10.0) -> NurbsSurface:
    """The flat triangle (0, 0, 0), (size, 0, 0), (0, size, 0) as a bilinear patch
    whose v = 1 edge collapses to the apex (0, size, 0): ``Su = 0`` along it.
    Knot domain [0, 1]²; normal +Z (Su × Sv); κ = 0 everywhere."""
    apex = [0.0, size, 0.0]
    cp = np.array([[[0.0, 0.0, 0.0], apex], [[size, 0.0, 0.0], apex]])
    k = np.array([0.0, 0.0, 1.0, 1.0])
    return NurbsSurface(1, 1, k, k.copy(), cp, np.ones((2, 2)))


def flat_bicubic() -> NurbsSurface:
    """A rational bicubic patch lying in z = 0 over roughly [0, 30] × [0, 20] mm, its
    control net wobbled in the plane and its knots non-uniform: a curved
    parametrisation of a flat patch. Normal +Z; κ_max = κ_min = 0 exactly."""
    rng = np.random.default_rng(20)
    x, y = np.meshgrid(np.linspace(0, 30, 5), np.linspace(0, 20, 5), indexing="ij")
    cp = np.stack([x, y, np.zeros_like(x)], -1)
    cp[1:-1, 1:-1, :2] += rng.uniform(-1.5, 1.5, (3, 3, 2))
    k = np.array([0.0] * 4 + [0.3] + [1.0] * 4)
    return NurbsSurface(3, 3, k, k.copy(), cp, rng.uniform(0.7, 1.4, (5, 5)))


def _quadratic_bezier_axis(h):
    """Bézier control abscissae of t ↦ t and Bézier coefficients of t ↦ t² on [−h, h]."""
    return np.array([-h, 0.0, h]), np.array([h * h, -h * h, h * h])


def paraboloid(a: float, size: float) -> NurbsSurface:
    """``z = a (x² + y²)`` over ``|x|, |y| ≤ size/2``: an exact biquadratic Bézier patch
    with ``S(u, v) = (u, v, z)`` (knot domain the square itself). Its only umbilic
    is the origin, κ_max = κ_min = 2a there (normal +Z)."""
    h = size / 2
    x, sq = _quadratic_bezier_axis(h)
    cp = np.empty((3, 3, 3))
    cp[..., 0] = x[:, None]
    cp[..., 1] = x[None, :]
    cp[..., 2] = a * (sq[:, None] + sq[None, :])
    k = np.array([-h, -h, -h, h, h, h])
    return NurbsSurface(2, 2, k, k.copy(), cp, np.ones((3, 3)))


def monkey_saddle(c: float, size: float) -> NurbsSurface:
    """``z = c (x³ − 3 x y²)`` over ``|x|, |y| ≤ size/2``: an exact Bézier patch of degree
    3 × 2 with ``S(u, v) = (u, v, z)`` (control values from the blossoms). The origin
    is a flat point: zero slope and κ_max = κ_min = 0 there."""
    h = size / 2
    x1 = np.array([-h, -h / 3, h / 3, h])  # blossom of x, degree 3
    x3 = np.array([-(h**3), h**3, -(h**3), h**3])  # blossom of x³
    y1, y2 = _quadratic_bezier_axis(h)  # blossoms of y and y², degree 2
    cp = np.empty((4, 3, 3))
    cp[..., 0] = x1[:, None]
    cp[..., 1] = y1[None, :]
    cp[..., 2] = c * (x3[:, None] - 3 * x1[:, None] * y2[None, :])
    ku = np.array([-h] * 4 + [h] * 4)
    kv = np.array([-h] * 3 + [h] * 3)
    return NurbsSurface(3, 2, ku, kv, cp, np.ones((4, 3)))


class UnitSquareSurface:
    """A duck-typed surface over [0, 1]² whose normalised parameters are its knots;
    a subclass gives ``point(u, v)`` → (..., 3) on broadcast arrays."""

    def from_normalized(self, s, t):
        return np.asarray(s, dtype=float), np.asarray(t, dtype=float)

    def evaluate(self, u, v):
        u, v = np.broadcast_arrays(np.asarray(u, dtype=float), np.asarray(v, dtype=float))
        return self.point(u, v)


def verification_report(**kw) -> dict:
    """A verification's report (`verify.judge`'s keys, a safe plan's made-up numbers)
    with ``kw`` on top: the report tests' input."""
    r = {
        "max_scallop_mm": 0.0812345678,
        "p99_scallop_mm": 0.07,
        "max_gouge_mm": 0.0012,
        "gouge_points": 0,
        "gouge_examples": [],
        "uncut_area_pct": 0.25,
        "uncut_blades": 0,
        "collisions": 0,
        "collision_examples": [],
        "axis_limit_violations": 0,
        "axis_limit_examples": [],
        "max_axis_step": {k: {"value": 1.0, "line": 10} for k in "XYZAC"},
        "max_a_deg_per_mm": {"value": 0.5, "line": 12},
        "max_c_deg_per_mm": {"value": 2.5, "line": 14},
        "a_range_deg": [-30.0, 0.0],
        "c_range_deg": [-10.0, 10.0],
        "machining_time_min": 12.5,
        "cutting_time_min": 11.0,
        "rapid_time_min": 1.5,
        "feed_length_mm": 9000.0,
        "blocks": 1000,
        "unknown_moves": 2,
        "surface_area_mm2": 22400.0,
        "blades": 300000,
        "blade_grid": [600, 500],
        "blade_spacing_mm": 0.27,
        "blade_spacing_required_mm": 0.027,
        "fine_blades": 5000,
        "refined_patches": 64,
        "poses": 50000,
        "substep_mm": 0.2,
        "obstacle_points": 9000,
        "settings": {"scallop": 0.1, "gouge_tol": 0.005},
        "safe": True,
        "problems": [],
    }
    r.update(kw)
    return r
