"""Benchmark: point-vector simulation and holder checks of a raster on a square.

A zig-zag raster with step-over w from the scallop rule on a 100 × 100 mm
surface (plane ``z = 0`` or a gentle wave), blades at ``grid_spacing(h)``,
poses sub-stepped with ``substeps(eps = h/10)``. Prints one JSON object:
blades, poses, seconds, blade-pose tests per second (exact line/cutter
intersections actually evaluated and, separately, blade-pose pairs covered —
blades × poses within R + stock of the axis, what a brute force would test),
wall and CPU seconds with the load average (the machine may be shared),
plus the worst scallop and the holder-check time.

    python benchmarks/bench_verify.py [--cutter ball|fillet] [--h 0.1] [--size 100]
"""

from __future__ import annotations

import argparse
import json
import os
import time

import numpy as np

from sculptcam.geometry.cutter import Cutter, HolderSegment
from sculptcam.verify import simulate as sim
from sculptcam.verify.collide import holder_collisions, segment_collisions


def raster(size, w):
    ys = np.arange(0.0, size + 1e-9, w)
    tips = []
    for k, y in enumerate(ys):
        xs = (0.0, size) if k % 2 == 0 else (size, 0.0)
        tips += [[xs[0], y, 0.0], [xs[1], y, 0.0]]
    return np.array(tips)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cutter", choices=["ball", "fillet"], default="ball")
    ap.add_argument("--h", type=float, default=0.1, help="scallop height, mm")
    ap.add_argument("--size", type=float, default=100.0, help="side of the square, mm")
    args = ap.parse_args()

    holder = (HolderSegment(radius=8.0, length=20.0), HolderSegment(radius=16.0, length=40.0))
    if args.cutter == "ball":
        cutter = Cutter(radius=5.0, corner_radius=5.0, length=30.0, holder=holder)
        w = 2.0 * np.sqrt(2.0 * 5.0 * args.h - args.h**2)
    else:
        cutter = Cutter(radius=5.0, corner_radius=1.0, length=30.0, holder=holder)
        w = 2.0 * cutter.torus_radius + 2.0 * np.sqrt(2.0 * 1.0 * args.h - args.h**2)
    w *= 0.999  # just inside the tolerance
    h_exact = (
        5.0 - np.sqrt(25.0 - (w / 2) ** 2)
        if args.cutter == "ball"
        else 1.0 - np.sqrt(1.0 - (w / 2 - cutter.torus_radius) ** 2)
    )

    t0 = time.perf_counter()
    s = sim.grid_spacing(cutter, args.h)
    g = np.arange(0.0, args.size + 1e-9, s)
    x, y = np.meshgrid(g, g, indexing="ij")
    pts = np.stack([x.ravel(), y.ravel(), np.zeros(x.size)], axis=1)
    nrm = np.tile([0.0, 0.0, 1.0], (pts.shape[0], 1))
    blades = sim.blade_grid(pts, nrm, below=0.5, above=0.5, spacing=s)
    prog = raster(args.size, w)
    axes0 = np.tile([0.0, 0.0, 1.0], (prog.shape[0], 1))
    k = sim.substeps(cutter, prog, axes0, 0.0, args.h / 10)
    tips, axes = sim.subdivide(prog, axes0, k)
    t_setup = time.perf_counter() - t0

    # count the exact tests by wrapping the kernel (same arrays, no copy)
    n_tests = [0]
    kernel = sim.line_cutter_interval

    def counted(*a):
        n_tests[0] += a[3].shape[0]
        return kernel(*a)

    sim.line_cutter_interval = counted
    t0 = time.perf_counter()
    c0 = time.process_time()
    height = sim.simulate(cutter, blades, tips, axes)
    t_sim = time.perf_counter() - t0
    c_sim = time.process_time() - c0
    sim.line_cutter_interval = kernel

    # pairs covered: each pose's blades within R + stock of its tip (plane, vertical axis)
    per_pose = np.pi * (cutter.radius + 0.5) ** 2 / s**2
    covered = per_pose * tips.shape[0]
    inner = (
        (pts[:, 0] > 10)
        & (pts[:, 0] < args.size - 10)
        & (pts[:, 1] > 10)
        & (pts[:, 1] < args.size - 10)
    )

    # holder checks against the part's own surface points (clear: holder is 30 mm up)
    t0 = time.perf_counter()
    hc = holder_collisions(cutter, tips, axes, pts)
    t_hold = time.perf_counter() - t0
    t0 = time.perf_counter()
    sc = segment_collisions(cutter, prog, axes0, pts, tol=0.5)
    t_seg = time.perf_counter() - t0

    print(
        json.dumps(
            {
                "cutter": args.cutter,
                "h_mm": args.h,
                "stepover_mm": round(float(w), 6),
                "spacing_mm": round(float(s), 6),
                "blades": int(pts.shape[0]),
                "program_points": int(prog.shape[0]),
                "poses": int(tips.shape[0]),
                "setup_s": round(t_setup, 3),
                "seconds": round(t_sim, 3),
                "cpu_seconds": round(c_sim, 3),
                "load_avg_1min": round(os.getloadavg()[0], 2),
                "exact_tests": int(n_tests[0]),
                "exact_tests_per_s": round(n_tests[0] / t_sim),
                "blade_pose_pairs_covered": int(covered),
                "blade_pose_pairs_per_s": round(covered / t_sim),
                "max_scallop_mm": round(float(height[inner].max()), 7),
                "expected_scallop_mm": round(float(h_exact), 7),
                "discretisation_bound_mm": args.h / 10,
                "min_height_mm": round(float(height[inner].min()), 9),
                "holder_check_s": round(t_hold, 3),
                "holder_hits": len(hc),
                "segment_check_s": round(t_seg, 3),
                "segment_hits": len(sc),
            }
        )
    )


if __name__ == "__main__":
    main()
