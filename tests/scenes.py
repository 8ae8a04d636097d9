"""A-map test scenes: analytic sample sets (exact points, normals, curvatures, frames)
and seeded random patches with an obstacle, for tests and benchmarks.

The analytic sets let the A-map be checked against closed forms without a NURBS
surface; `random_scene` is what the fast map is held to its brute-force twin on
(`twins/amap_brute.py`).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from sculptcam.geometry.cutter import Cutter, HolderSegment
from sculptcam.samples import Samples

#: the A-map tests' tool (a bull nose with one holder segment) and part tolerance, mm
CUTTER = Cutter(6.0, 0.5, 35.0, (HolderSegment(10.0, 30.0),))
TOL = 1e-3


def _samples(uv, points, normals, k_max, k_min, frames, shape, name) -> Samples:
    return Samples(
        np.asarray(uv, float),
        np.asarray(points, float),
        np.asarray(normals, float),
        np.asarray(k_max, float),
        np.asarray(k_min, float),
        np.asarray(frames, float),
        tuple(shape),
        {"units": "mm", "scene": name},
    )


def plane_samples(size_x: float, size_y: float, nu: int, nv: int, z: float = 0.0) -> Samples:
    """The plane z = const over [0, size_x] × [0, size_y], normal +Z, frame = part axes."""
    x, y = np.meshgrid(np.linspace(0, size_x, nu), np.linspace(0, size_y, nv), indexing="ij")
    m = x.size
    pts = np.column_stack([x.ravel(), y.ravel(), np.full(m, z)])
    normals = np.tile([0.0, 0.0, 1.0], (m, 1))
    frames = np.tile(np.eye(3), (m, 1, 1))
    uv = np.column_stack([x.ravel() / size_x, y.ravel() / size_y])
    return _samples(uv, pts, normals, np.zeros(m), np.zeros(m), frames, (nu, nv), "plane")


def trough_samples(radius: float, length: float, angle_deg: float, nu: int, nv: int) -> Samples:
    """Inside of a cylinder of radius ρ with axis along X at height ρ (concave toward the tool).

    u runs along the axis (x ∈ [0, length]); v over the angle t ∈ [−angle/2, angle/2]
    from the bottom line. κ_max = 1/ρ around (X_L = (0, cos t, sin t)), κ_min = 0
    along the axis (Y_L = −X).
    """
    half = np.radians(angle_deg) / 2
    x, t = np.meshgrid(np.linspace(0, length, nu), np.linspace(-half, half, nv), indexing="ij")
    x, t = x.ravel(), t.ravel()
    m = x.size
    s, c = np.sin(t), np.cos(t)
    pts = np.column_stack([x, radius * s, radius - radius * c])
    normals = np.column_stack([np.zeros(m), -s, c])
    X = np.column_stack([np.zeros(m), c, s])
    Y = np.cross(normals, X)
    frames = np.stack([X, Y, normals], axis=1)
    uv = np.column_stack([x / length, (t + half) / (2 * half)])
    return _samples(
        uv, pts, normals, np.full(m, 1.0 / radius), np.zeros(m), frames, (nu, nv), "trough"
    )


def bowl_samples(radius: float, angle_deg: float, nu: int, nv: int) -> Samples:
    """Inside of a sphere of radius ρ centred at (0, 0, ρ), within angle/2 of the bottom.

    Parameterised by (x, y) on a square grid of the projected cap; umbilic: κ = 1/ρ,
    frame X_L = part +X projected onto the tangent plane.
    """
    reach = radius * np.sin(np.radians(angle_deg) / 2) / np.sqrt(2)
    grid = np.linspace(-reach, reach, nu), np.linspace(-reach, reach, nv)
    x, y = np.meshgrid(*grid, indexing="ij")
    x, y = x.ravel(), y.ravel()
    z = radius - np.sqrt(radius**2 - x**2 - y**2)
    pts = np.column_stack([x, y, z])
    normals = (np.array([0.0, 0.0, radius]) - pts) / radius
    X = np.array([1.0, 0.0, 0.0]) - normals[:, 0:1] * normals
    X /= np.linalg.norm(X, axis=1, keepdims=True)
    Y = np.cross(normals, X)
    m = x.size
    uv = np.column_stack([(x + reach) / (2 * reach), (y + reach) / (2 * reach)])
    k = np.full(m, 1.0 / radius)
    return _samples(uv, pts, normals, k, k, np.stack([X, Y, normals], 1), (nu, nv), "bowl")


def wall_points(x: float, y_range, z_range, spacing: float) -> np.ndarray:
    """Points on the vertical plane x = const (a wall), on a square grid, mm."""
    ys = np.arange(y_range[0], y_range[1] + 1e-9, spacing)
    zs = np.arange(z_range[0], z_range[1] + 1e-9, spacing)
    Y, Z = np.meshgrid(ys, zs, indexing="ij")
    return np.column_stack([np.full(Y.size, x), Y.ravel(), Z.ravel()])


def random_scene(seed):
    """A random bicubic patch with a ball-shaped obstacle above it.

    Returns (samples on a 26 × 26 grid, a random cutter, the obstacle's points
    sampled every 1 mm, the matching sample margin).
    """
    import trimesh

    from sculptcam.geometry.scene import sample_margin, sample_mesh
    from sculptcam.geometry.surface import NurbsSurface
    from sculptcam.sampling import sample_surface

    rng = np.random.default_rng(seed)
    n = 6
    x, y = np.meshgrid(np.linspace(0, 50, n), np.linspace(0, 50, n), indexing="ij")
    z = rng.uniform(-5, 5, (n, n))
    ctrl = np.stack([x, y, z], -1)
    knots = np.concatenate([[0] * 4, np.linspace(0, 1, n - 2)[1:-1], [1] * 4])
    surf = NurbsSurface(3, 3, knots, knots, ctrl, np.ones((n, n)))
    smp = sample_surface(surf, ((0, 1), (0, 1)), 26, 26)
    ball = trimesh.creation.icosphere(subdivisions=2, radius=rng.uniform(4, 8))
    ball.apply_translation([rng.uniform(10, 40), rng.uniform(10, 40), rng.uniform(20, 45)])
    spacing = 1.0
    cutter = Cutter(rng.uniform(3, 6), 0.0, 25.0, (HolderSegment(rng.uniform(5, 9), 15.0),))
    cutter = dataclasses.replace(cutter, corner_radius=float(rng.choice([0.0, 1.0, cutter.radius])))
    return smp, cutter, sample_mesh(ball, spacing), sample_margin(spacing)


# --------------------------------------------------------------------------
# the bridge: a wavy surface under a fixture that spans it


def bridge_module():
    """``samples/bridge/make_bridge.py`` as a module (the surface, the fixture mesh
    and the job of the bridge sample)."""
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "samples" / "bridge" / "make_bridge.py"
    spec = importlib.util.spec_from_file_location("make_bridge", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def write_bridge_job(folder, *, height=None, nu=66, nv=44, theta_bins=36, lambda_step=2.0):
    """A small bridge job in ``folder``: the bridge sample's wave and cutter under its
    fixture with the beam's underside at ``height`` mm (default the sample's), on an
    ``nu × nv`` grid with the given A-map resolution; output ``out/``. Returns the
    job file's path."""
    from sculptcam.geometry.surface import save_surface

    mb = bridge_module()
    save_surface(folder / "bridge.surface.yaml", mb.wavy_surface())
    mb.bridge_mesh(mb.BRIDGE_HEIGHT if height is None else height).export(folder / "bridge.stl")
    job = mb.job_text((nu, nv), theta_bins, lambda_step)
    (folder / "job.yaml").write_text(job)
    return folder / "job.yaml"
