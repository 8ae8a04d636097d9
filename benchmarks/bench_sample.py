"""Benchmark: the sampling stage on the chair seat (201 × 201). Prints JSON.

Usage: python benchmarks/bench_sample.py [JOB] [--repeat N]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from sculptcam.job import load_job
from sculptcam.pipeline.sample import job_surface
from sculptcam.sampling import sample_surface

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("job", nargs="?", default=str(ROOT / "samples/chair_seat/job.yaml"))
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    job = load_job(args.job)
    surface = job_surface(job)
    nu, nv = job.sampling.u, job.sampling.v
    times = []
    for _ in range(args.repeat):
        t0 = time.perf_counter()
        samples = sample_surface(surface, job.surface.domain, nu, nv, job.surface.normal)
        times.append(time.perf_counter() - t0)
    best = min(times)
    print(
        json.dumps(
            {
                "benchmark": "sample",
                "job": job.name,
                "points": samples.m,
                "grid": [nu, nv],
                "seconds_best": round(best, 4),
                "seconds_median": round(sorted(times)[len(times) // 2], 4),
                "points_per_second": round(samples.m / best),
                "us_per_point": round(1e6 * best / samples.m, 3),
                "repeat": args.repeat,
            },
            indent=2,
            sort_keys=True,
        )
    )


if __name__ == "__main__":
    main()
