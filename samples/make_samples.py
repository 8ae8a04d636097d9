"""Build the committed samples: the chair seat of the paper's Fig. 8 and the analytic surfaces.

Run from anywhere: ``python samples/make_samples.py``. Outputs are deterministic
and committed; the tests check that they are current.

Chair seat: a bicubic B-spline fitted by tensor-product least squares to

    z = 16 X² + 20 max(Y, 0)² − 9 exp(−((Y + 1)/0.45)²) + 7 exp(−(X/0.28)² − ((Y + 0.55)/0.32)²)

with X = (x − 80)/80, Y = (y − 70)/70 over x ∈ [0, 160], y ∈ [0, 140] mm. The
parameters are u = x and v = y (knot domains [0, 160] × [0, 140]); control
points stand at the Greville abscissae, so x(u) = u and y(v) = v exactly. The
term max(Y, 0)² is only C¹ at y = 70, so v has a double knot there. The fit's
maximum deviation (checked on a 1601 × 1401 grid) goes into ``fit.json``.

Arch: a tube of radius 6 mm along x = 80 + 110 cos t, y = 105, z = 70 sin t,
t ∈ [0, π], closed with flat caps at z = 0 (both ends stand outside the seat).

Analytic surfaces (`sculptcam.geometry.analytic`), each with a job
(``analytic/NAME.job.yaml``) that machines it with the chair seat's cutter and
tolerances and no obstacle.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import trimesh
from scipy.interpolate import BSpline

from sculptcam.geometry import analytic
from sculptcam.geometry.surface import NurbsSurface, save_surface

HERE = Path(__file__).resolve().parent
SPANS_X, SPANS_Y = 32, 28  # 5 mm knot spacing; max deviation 0.0007 mm


def seat_height(x, y):
    """The chair-seat design function z(x, y), mm."""
    X = (x - 80.0) / 80.0
    Y = (y - 70.0) / 70.0
    return (
        16.0 * X**2
        + 20.0 * np.maximum(Y, 0.0) ** 2
        - 9.0 * np.exp(-(((Y + 1.0) / 0.45) ** 2))
        + 7.0 * np.exp(-((X / 0.28) ** 2) - ((Y + 0.55) / 0.32) ** 2)
    )


def clamped_knots(a: float, b: float, spans: int, extra=()) -> np.ndarray:
    """Clamped cubic knots with ``spans`` uniform spans and ``extra`` added interior knots."""
    inner = sorted([*np.linspace(a, b, spans + 1)[1:-1], *extra])
    return np.array([a] * 4 + inner + [b] * 4, dtype=float)


def greville(knots: np.ndarray, degree: int = 3) -> np.ndarray:
    """Greville abscissae: the control-point parameters that give linear precision."""
    n = len(knots) - degree - 1
    return np.array([knots[i + 1 : i + 1 + degree].mean() for i in range(n)])


def fit_chair_seat() -> tuple[NurbsSurface, dict]:
    """Least-squares bicubic fit of the seat; returns the surface and its fit report."""
    tx = clamped_knots(0.0, 160.0, SPANS_X)
    ty = clamped_knots(0.0, 140.0, SPANS_Y, extra=(70.0,))  # C¹ at y = 70
    xs = np.linspace(0.0, 160.0, 8 * SPANS_X + 1)
    ys = np.linspace(0.0, 140.0, 8 * SPANS_Y + 1)
    bx = BSpline.design_matrix(xs, tx, 3).toarray()
    by = BSpline.design_matrix(ys, ty, 3).toarray()
    z = seat_height(xs[:, None], ys[None, :])
    # Tensor-product least squares is separable: solve along x, then along y.
    c = np.linalg.lstsq(bx, z, rcond=None)[0]
    c = np.linalg.lstsq(by, c.T, rcond=None)[0].T
    gx, gy = greville(tx), greville(ty)
    ctrl = np.stack(np.broadcast_arrays(gx[:, None], gy[None, :], c), axis=-1)
    surface = NurbsSurface(3, 3, tx, ty, ctrl, np.ones(c.shape))

    xd = np.linspace(0.0, 160.0, 1601)
    yd = np.linspace(0.0, 140.0, 1401)
    u, v = np.meshgrid(xd, yd, indexing="ij")
    pts = surface.evaluate(u, v)
    dev = pts[..., 2] - seat_height(pts[..., 0], pts[..., 1])
    xy_err = max(np.abs(pts[..., 0] - u).max(), np.abs(pts[..., 1] - v).max())
    report = {
        "function": "z = 16X^2 + 20max(Y,0)^2 - 9exp(-((Y+1)/0.45)^2) "
        "+ 7exp(-(X/0.28)^2-((Y+0.55)/0.32)^2), X=(x-80)/80, Y=(y-70)/70",
        "control_points": list(c.shape),
        "knot_spacing_mm": [160.0 / SPANS_X, 140.0 / SPANS_Y],
        "check_grid": [len(xd), len(yd)],
        "max_deviation_mm": round(float(np.abs(dev).max()), 7),
        "rms_deviation_mm": round(float(np.sqrt(np.mean(dev**2))), 7),
        "max_xy_parameter_error_mm": float(f"{xy_err:.3g}"),
    }
    return surface, report


def arch_mesh(tube_radius=6.0, rings=181, around=36) -> trimesh.Trimesh:
    """The closed tube over the back of the seat (watertight, outward normals)."""
    t = np.linspace(0.0, np.pi, rings)
    centre = np.column_stack([80.0 + 110.0 * np.cos(t), np.full_like(t, 105.0), 70.0 * np.sin(t)])
    tangent = np.column_stack([-110.0 * np.sin(t), np.zeros_like(t), 70.0 * np.cos(t)])
    tangent /= np.linalg.norm(tangent, axis=1, keepdims=True)
    n1 = np.tile([0.0, 1.0, 0.0], (rings, 1))
    n2 = np.cross(tangent, n1)
    phi = np.linspace(0.0, 2 * np.pi, around, endpoint=False)
    ring = (
        centre[:, None, :]
        + tube_radius * np.cos(phi)[None, :, None] * n1[:, None, :]
        + tube_radius * np.sin(phi)[None, :, None] * n2[:, None, :]
    )
    verts = [ring.reshape(-1, 3), centre[[0, -1]]]
    faces = []
    for i in range(rings - 1):
        for j in range(around):
            a, b = i * around + j, i * around + (j + 1) % around
            c, d = a + around, b + around
            faces += [[a, b, d], [a, d, c]]
    first, last = rings * around, rings * around + 1
    for j in range(around):
        faces.append([first, (j + 1) % around, j])
        faces.append([last, (rings - 1) * around + j, (rings - 1) * around + (j + 1) % around])
    mesh = trimesh.Trimesh(np.vstack(verts), np.array(faces), process=True)
    mesh.fix_normals()
    return mesh


#: the chair seat's cutter and holder (the analytic jobs machine with it too)
SEAT_CUTTER = (
    "{radius: 6.0, corner_radius: 0.5, length: 35.0, holder: [{radius: 10.0, length: 30.0}]}"
)
#: the post section of the jobs that state one
POST = "{dialect: linuxcnc, tcp: false, feed: 2000, spindle: 12000, tool: 1, clearance: 20.0}"


def job_yaml(
    comment: str,
    name: str,
    surface: str,
    cutter: str,
    sampling: tuple[int, int],
    *,
    domain: str | None = None,
    obstacles: tuple[str, ...] = (),
    theta_bins: int = 72,
    lambda_step: float = 1.0,
    post: str | None = POST,
    paths: str | None = None,
    output: str = "out",
) -> str:
    """The text of a sample's job file.

    Parameters
    ----------
    comment : str, the lines of the header comment (without ``#``)
    name : str, the job's name
    surface : str, the surface file, next to the job (index 0, normal auto)
    cutter : str, the ``cutter`` mapping in YAML flow style
    sampling : (u, v), the sample grid
    domain : str or None, the ``surface.domain`` mapping in flow style, if any
    obstacles : the obstacle mesh files, next to the job
    theta_bins, lambda_step : the A-map's resolution (tilts up to 90°)
    post : str or None, the ``post`` mapping in flow style; None leaves it out
    paths : str or None, the ``paths`` mapping in flow style; None leaves it out
    output : str, the output folder

    Returns
    -------
    str
        The job in the samples' layout: every job shares the chair seat's
        tolerances, strategy and machine.
    """
    where = f"file: {surface}, index: 0, normal: auto" + (f", domain: {domain}" if domain else "")
    lines = [*(f"# {line}" for line in comment.splitlines()), f"name: {name}"]
    lines.append(f"surface: {{{where}}}")
    if obstacles:
        lines.append(f"obstacles: [{', '.join(obstacles)}]")
    lines += [
        f"cutter: {cutter}",
        "tolerances: {profile: 0.1, scallop: 0.1}",
        f"sampling: {{u: {sampling[0]}, v: {sampling[1]}}}",
        f"amap: {{theta_bins: {theta_bins}, lambda_step: {lambda_step}, max_tilt: 90.0}}",
        "strategy: amap",
        *([f"paths: {paths}"] if paths is not None else []),
        "machine: xyzac-trt",
    ]
    if post is not None:
        lines.append(f"post: {post}")
    lines.append(f"output: {output}")
    return "\n".join(lines) + "\n"


CHAIR_JOB = job_yaml(
    "The paper's Fig. 8 benchmark: a chair seat under an arch (see samples/make_samples.py).",
    "chair-seat",
    "chair_seat.surface.yaml",
    SEAT_CUTTER,
    (201, 201),
    domain="{u: [0, 1], v: [0, 1]}",
    obstacles=("arch.stl",),
    paths="{postures: smooth}",
)


def analytic_job(name: str) -> str:
    """The job of the analytic surface ``name``: the chair seat's cutter and
    tolerances, no obstacle, no post section."""
    comment = (
        f"{ANALYTIC_TITLES[name]}.\n"
        "Written by samples/make_samples.py: the chair seat's cutter and tolerances, no obstacle."
    )
    return job_yaml(
        comment, name, f"{name}.surface.yaml", SEAT_CUTTER, (101, 101), post=None,
        output=f"out/{name}",
    )  # fmt: skip


ANALYTIC_TITLES = {
    "plane": "A flat 100 × 80 mm plate",
    "cylinder": "A rational cylinder trough, radius 40 mm, 100 mm long, 120°",
    "sphere_cap": "A sphere cap, radius 50 mm, 60° from the pole (its u = 0 edge is the pole)",
    "torus_patch": "A torus patch, radii 60 and 20 mm, 90° × 90°",
    "saddle": "A saddle z = 0.005 (x² − y²) over 100 × 100 mm",
}


def analytic_surfaces() -> dict[str, NurbsSurface]:
    """The exact analytic test surfaces (see sculptcam.geometry.analytic for their geometry)."""
    return {
        "plane": analytic.plane(100.0, 80.0),
        "cylinder": analytic.cylinder(40.0, 100.0, 120.0),
        "sphere_cap": analytic.sphere_cap(50.0, 60.0),
        "torus_patch": analytic.torus_patch(60.0, 20.0, 90.0, 90.0),
        "saddle": analytic.saddle(0.005, 100.0),
    }


def build(root: Path = HERE) -> dict:
    """Write every sample under ``root``; returns the chair-seat fit report."""
    seat_dir = root / "chair_seat"
    seat_dir.mkdir(parents=True, exist_ok=True)
    surface, report = fit_chair_seat()
    save_surface(seat_dir / "chair_seat.surface.yaml", surface)
    (seat_dir / "fit.json").write_text(json.dumps(report, indent=2, sort_keys=True) + "\n")
    arch_mesh().export(seat_dir / "arch.stl")
    (seat_dir / "job.yaml").write_text(CHAIR_JOB)

    analytic_dir = root / "analytic"
    analytic_dir.mkdir(parents=True, exist_ok=True)
    for name, surf in analytic_surfaces().items():
        save_surface(analytic_dir / f"{name}.surface.yaml", surf)
        (analytic_dir / f"{name}.job.yaml").write_text(analytic_job(name))
    return report


if __name__ == "__main__":
    print(json.dumps(build(), indent=2, sort_keys=True))
