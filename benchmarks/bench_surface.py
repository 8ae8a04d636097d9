"""Time `local_geometry` (and its parts) on a 201 × 201 grid of a bicubic surface.

Also `closest_point` (2000 points) and `point_on_plane_curve` (a step-forward
search, 0.5–1.5 mm, one call at a time as a planner makes them).

Prints one JSON object: seconds (best of ``--repeat``) and µs per point.
Usage: ``python benchmarks/bench_surface.py [--n 201] [--repeat 5]``
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from sculptcam.geometry.frames import local_geometry
from sculptcam.geometry.inversion import closest_point, point_on_plane_curve
from sculptcam.geometry.surface import NurbsSurface


def bicubic(rng) -> NurbsSurface:
    """Rational bicubic, 8 × 8 control points, non-uniform knots, domain [0, 120] × [0, 80]."""
    x, y = np.meshgrid(np.linspace(0, 120, 8), np.linspace(0, 80, 8), indexing="ij")
    z = 10 * np.sin(x / 30) * np.cos(y / 25) + rng.uniform(-1, 1, (8, 8))
    ku = np.r_[[0.0] * 4, 20.0, 45.0, 60.0, 95.0, [120.0] * 4]
    kv = np.r_[[0.0] * 4, 10.0, 30.0, 30.0, 55.0, [80.0] * 4]
    return NurbsSurface(3, 3, ku, kv, np.stack([x, y, z], -1), rng.uniform(0.8, 1.2, (8, 8)))


def best_of(fn, repeat):
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--n", type=int, default=201)
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    rng = np.random.default_rng(0)
    s = bicubic(rng)
    t = np.linspace(0, 1, args.n)
    u, v = s.from_normalized(*np.meshgrid(t, t, indexing="ij"))
    m = u.size
    t_geo = best_of(lambda: local_geometry(s, u, v), args.repeat)
    t_der = best_of(lambda: s.derivatives(u, v), args.repeat)
    pts = s.evaluate(rng.uniform(0, 120, 2000), rng.uniform(0, 80, 2000))
    pts = pts + rng.normal(scale=0.5, size=pts.shape)
    t_cp = best_of(lambda: closest_point(s, pts), max(1, args.repeat // 2))
    start = np.array([60.0, 40.0])
    p0 = s.evaluate(*start)

    def step_forward():
        for i in range(100):
            point_on_plane_curve(s, start, p0, [0, 1, 0], [1, 0, 0], 0.5 + 0.01 * i)

    t_pc = best_of(step_forward, max(1, args.repeat // 2)) / 100
    out = {
        "grid": [args.n, args.n],
        "points": m,
        "local_geometry_seconds": round(t_geo, 6),
        "local_geometry_us_per_point": round(1e6 * t_geo / m, 3),
        "derivatives_seconds": round(t_der, 6),
        "derivatives_us_per_point": round(1e6 * t_der / m, 3),
        "closest_point_points": len(pts),
        "closest_point_seconds": round(t_cp, 6),
        "closest_point_us_per_point": round(1e6 * t_cp / len(pts), 3),
        "point_on_plane_curve_ms_per_call": round(1e3 * t_pc, 3),
    }
    print(json.dumps(out, indent=2, sort_keys=True))


if __name__ == "__main__":
    main()
