"""Check: do a plan's passes cut the whole ``surface.domain`` within the scallop h?

Simulates the cut of a ``paths.json`` (its CL points and tool axes, cut from the
first to the last point of every pass, poses interpolated in the part frame:
tip lerp, axis slerp, sub-steps from `cutsim.simulate.substeps` at h/10) with
the verification's point-vector simulation on the design surface's blade grid
(`verify.judge.design_blades`, refined around the highest coarse maxima), and
prints JSON: the largest remaining height (scallop or uncut stock), where it
is (uv, normalised), the area left above h, and the same split into the four
edge strips (within R of each edge) and the interior. Links are not cut (the
post-processor retracts). ``--follow-surface`` keeps the tool on the surface
between CC points, so what is left is the scallop between passes alone (the
chord deviation τ of the straight moves adds up to τ on concave ground).

    python benchmarks/check_coverage.py /tmp/paths_work/paths.json
    python benchmarks/check_coverage.py /tmp/paths_work/paths.isoplanar.json --spacing 0.3

This is a script, not a test: the chair seat's simulation takes tens of seconds.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def surface_following(job, paths, step: float = 0.25):
    """The plan's passes with the tool kept on the surface between CC points: each
    (u, v) segment subdivided to ≤ ``step`` mm, CC point and normal evaluated there,
    axis slerped between the CC points' axes, CL point from docs/conventions.md. Cutting
    these isolates the scallop between passes from the chord deviation τ.

    Returns a list of (tips (k, 3), axes (k, 3)) per pass.
    """
    from sculptcam.cutsim import simulate as sim
    from sculptcam.geometry.cutter import cl_point
    from sculptcam.geometry.frames import normal_sign
    from sculptcam.pipeline.sample import job_surface

    surface = job_surface(job)
    sign = normal_sign(surface, job.surface.normal)
    out = []
    for i in range(paths.passes):
        sl = paths.pass_slice(i)
        uv, cc, ax = paths.uv[sl], paths.cc[sl], paths.axes[sl]
        if len(uv) < 2:
            continue
        seg = np.linalg.norm(np.diff(cc, axis=0), axis=1)
        counts = np.maximum(1, np.ceil(seg / step)).astype(np.int64)
        # parameters lerped like the tips, axes slerped (sim.subdivide does both)
        uv3 = np.column_stack([uv, np.zeros(len(uv))])
        uvd, axd = sim.subdivide(uv3, ax, counts)
        d = surface.derivatives(uvd[:, 0], uvd[:, 1])
        n = np.cross(d.Su, d.Sv) * sign
        n /= np.linalg.norm(n, axis=1, keepdims=True)
        out.append((cl_point(job.cutter, d.S, n, axd), axd))
    return out


def simulate_paths(
    job, paths, *, spacing=None, max_blades=120_000, refine=64, follow_surface=False
):
    """Remaining heights of a plan's cut on the job's design surface.

    Returns a dict: blades (BladeGrid), grid, height (coarse), fine_points, fine_height.
    """
    from sculptcam.cutsim import simulate as sim
    from sculptcam.geometry.frames import normal_sign
    from sculptcam.pipeline.sample import job_surface
    from sculptcam.pipeline.verify import verify_settings
    from sculptcam.verify.judge import (
        _local_extremes,
        design_blades,
        refine_patches,
    )

    surface = job_surface(job)
    sign = normal_sign(surface, job.surface.normal)
    h = float(job.tolerances.scallop)
    settings = verify_settings(job, max_blades=max_blades, refine=refine, spacing=spacing)
    cutter = job.cutter
    spacing_req = sim.grid_spacing(cutter, h)
    blades, grid, _, _, kappa = design_blades(
        surface, job.surface.domain, sign, spacing_req, settings
    )
    tips, axes = [], []
    if follow_surface:
        moves = surface_following(job, paths)
    else:
        moves = [
            (paths.cl[paths.pass_slice(i)], paths.axes[paths.pass_slice(i)])
            for i in range(paths.passes)
        ]
    for t, a in moves:
        if len(t) >= 2:
            t, a = sim.subdivide(t, a, sim.substeps(cutter, t, a, kappa, settings.eps))
        tips.append(t)
        axes.append(a)
    tips, axes = np.concatenate(tips), np.concatenate(axes)
    height = sim.simulate(cutter, blades, tips, axes)
    fine_pts, fine_h = np.zeros((0, 3)), np.zeros(0)
    maxima = _local_extremes(height, grid, +1.0)
    maxima = maxima[height[maxima] > 0.0][:refine]
    if maxima.size and blades.spacing > spacing_req * (1 + 1e-9):
        fine = refine_patches(surface, sign, blades, grid, maxima, spacing_req, settings)
        fine_h = sim.simulate(cutter, fine, tips, axes)
        fine_pts = fine.points
    return {
        "blades": blades,
        "grid": grid,
        "height": height,
        "fine_points": fine_pts,
        "fine_height": fine_h,
        "surface": surface,
        "follow_surface": follow_surface,
    }


def report(job, paths, result) -> dict:
    h = float(job.tolerances.scallop)
    R = float(job.cutter.radius)
    blades, height = result["blades"], result["height"]
    surface = result["surface"]
    uvn = np.column_stack(surface.to_normalized(blades.uv[:, 0], blades.uv[:, 1]))
    pts = blades.points.reshape(*result["grid"], 3)
    # edge strips: blades within R (arclength along the grid lines) of an edge
    du = np.concatenate(
        [np.zeros((1, pts.shape[1])), np.linalg.norm(np.diff(pts, axis=0), axis=2)]
    ).cumsum(axis=0)
    dv = np.concatenate(
        [np.zeros((pts.shape[0], 1)), np.linalg.norm(np.diff(pts, axis=1), axis=2)], axis=1
    ).cumsum(axis=1)
    zones = {
        "u0": (du <= R).ravel(),
        "u1": ((du[-1:] - du) <= R).ravel(),
        "v0": (dv <= R).ravel(),
        "v1": ((dv[:, -1:] - dv) <= R).ravel(),
    }
    zones["interior"] = ~(zones["u0"] | zones["u1"] | zones["v0"] | zones["v1"])
    cell = blades.spacing**2
    i = int(np.argmax(height))
    out = {
        "paths": paths.strategy,
        "follow_surface": bool(result.get("follow_surface", False)),
        "scallop_mm": h,
        "blade_spacing_mm": round(blades.spacing, 4),
        "blades": int(height.size),
        "max_remaining_mm": round(float(height.max()), 4),
        "max_at_uv_normalised": [round(float(x), 4) for x in uvn[i]],
        "max_at_xyz": [round(float(x), 3) for x in blades.points[i]],
        "area_above_h_mm2": round(float(np.count_nonzero(height > h) * cell), 2),
        "uncut_blades": int(np.count_nonzero(height >= blades.above - 1e-9)),
        "zones": {},
    }
    for name, mask in zones.items():
        hz = height[mask]
        out["zones"][name] = {
            "max_remaining_mm": round(float(hz.max()), 4) if hz.size else None,
            "area_above_h_mm2": round(float(np.count_nonzero(hz > h) * cell), 2),
        }
    if result["fine_height"].size:
        out["fine_max_remaining_mm"] = round(float(result["fine_height"].max()), 4)
        out["fine_blades"] = int(result["fine_height"].size)
    out["max_remaining_all_mm"] = max(
        out["max_remaining_mm"], out.get("fine_max_remaining_mm", -np.inf)
    )
    out["ok"] = bool(out["max_remaining_all_mm"] <= h + 1e-9)
    return out


def main(argv=None) -> int:
    from sculptcam.job import load_job
    from sculptcam.toolpath.paths import read_paths

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("paths", help="a paths.json")
    ap.add_argument("--job", default=str(ROOT / "samples" / "chair_seat" / "job.yaml"))
    ap.add_argument("--spacing", type=float, default=None, help="coarse blade spacing, mm")
    ap.add_argument("--max-blades", type=int, default=120_000)
    ap.add_argument("--png", default=None, help="draw the remaining height to this PNG")
    ap.add_argument(
        "--follow-surface",
        action="store_true",
        help="keep the tool on the surface between CC points (scallop only, no chord error)",
    )
    args = ap.parse_args(argv)
    job = load_job(args.job)
    paths = read_paths(args.paths)
    result = simulate_paths(
        job,
        paths,
        spacing=args.spacing,
        max_blades=args.max_blades,
        follow_surface=args.follow_surface,
    )
    out = report(job, paths, result)
    if args.png:
        _plot(job, paths, result, args.png)
    json.dump(out, sys.stdout, indent=2, sort_keys=True)
    sys.stdout.write("\n")
    return 0


def _plot(job, paths, result, png):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    h = float(job.tolerances.scallop)
    P = result["blades"].points
    fig, ax = plt.subplots(figsize=(9, 8))
    sc = ax.scatter(P[:, 0], P[:, 1], c=np.clip(result["height"], 0, 3 * h), s=1, cmap="magma")
    fig.colorbar(sc, ax=ax, label="remaining height, mm (clipped at 3h)")
    for i in range(paths.passes):
        sl = paths.pass_slice(i)
        ax.plot(paths.cc[sl, 0], paths.cc[sl, 1], "c-", lw=0.5)
    ax.set_aspect("equal")
    fig.savefig(png, dpi=130)
    plt.close(fig)


if __name__ == "__main__":
    sys.exit(main())
