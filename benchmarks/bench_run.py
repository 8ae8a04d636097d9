"""Benchmark: `verify` on the chair seat, and the whole `run` (JSON on stdout).

Wall-clock seconds and this process's CPU seconds (on a shared machine the
wall clock includes waiting for the CPU). Two measurements:

* ``verify`` — (without the job's obstacles, see `bench_verify`) a
  planner-independent program for the chair seat: one-way iso-parametric
  passes along v at a step-over from the scallop rule for the job's cutter
  (10° lead toward the feed, CL points from the exact contact formula), posted
  in TCP mode by the real post-processor and verified with the default
  settings. Reports blades, poses and the verify stage times.
* ``run`` — ``sculptcam.pipeline.run.run_job`` on the job (default the chair seat) into
  a fresh folder, for the job's strategy or both; reports the stage times and
  the report numbers. Skipped with ``--verify-only``.
* ``tail`` (``--tail DIR``) — the run after the A-map and the paths: a fresh
  folder seeded with DIR's ``samples.npz``, ``amap.npz`` and paths files (reused
  as current), so the post, the verification, the pictures and the writing run;
  ``--serial`` also runs it with one worker (``workers=1``: collision check and
  pictures in-process, the cut simulation on one core) for a like-for-like
  comparison at the same load.
  Wall seconds, CPU seconds of this process and of its (joined) workers.

    python benchmarks/bench_run.py [--job samples/chair_seat/job.yaml] [--both] [--verify-only]
        [--tail DIR [--serial] [--repeat N]]
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent


def raster_program(job):
    """A one-way v-direction raster on the job's surface, posted for the job's machine."""
    from sculptcam.geometry.cutter import cl_point
    from sculptcam.geometry.frames import local_geometry, normal_sign
    from sculptcam.machine.spec import load_machine
    from sculptcam.pipeline.post import post_options, program_info
    from sculptcam.pipeline.sample import job_surface
    from sculptcam.pipeline.setup import job_boxes
    from sculptcam.postproc.cldata import ClPath
    from sculptcam.postproc.process import post_process

    surface = job_surface(job)
    sign = normal_sign(surface, job.surface.normal)
    c = job.cutter
    h = job.tolerances.scallop
    tilt = np.radians(10.0)
    # flat-part strip width of the tilted fillet end: 2 (R'/sin λ + r) effective radius
    r_eff = c.torus_radius / np.sin(tilt) + c.corner_radius
    w = 2.0 * np.sqrt(2.0 * r_eff * h - h * h) * 0.9
    (s0, s1), (t0, t1) = job.surface.domain
    probe = local_geometry(surface, *surface.from_normalized(np.linspace(s0, s1, 101), 0.5), sign)
    length_u = float(np.linalg.norm(np.diff(probe.points, axis=0), axis=1).sum())
    n_pass = int(np.ceil(length_u / w)) + 1
    passes = []
    for s in np.linspace(s0, s1, n_pass):
        # the last 8 % of v (the seat's rising back edge) needs more A than the
        # machine's Y travel allows with this simple lead: left uncut here
        t = np.linspace(t0, t0 + 0.92 * (t1 - t0), 141)
        u, v = surface.from_normalized(np.full(t.shape, s), t)
        g = local_geometry(surface, u, v, sign)
        # lead: tilt toward the feed direction (the v tangent in the cutting sense)
        _, _, sv = surface.first_derivatives(u, v)
        sv = sv - np.sum(sv * g.normals, axis=1, keepdims=True) * g.normals
        sv /= np.linalg.norm(sv, axis=1, keepdims=True)
        axes = np.cos(tilt) * g.normals + np.sin(tilt) * sv
        passes.append((cl_point(c, g.points, g.normals, axes), axes))
    cl = ClPath.from_passes(passes)
    machine = load_machine(job.machine)
    # links clear the part only (not the arch): the real post refuses the arch's
    # clearance height on this machine for a tool reoriented at the first pass
    import dataclasses

    box, clear = job_boxes(dataclasses.replace(job, obstacles=()))
    # TCP output: joint-mode linearisation of this naive raster does not converge
    # where its axis passes near the vertical (C swings), which the planner avoids
    options = dataclasses.replace(post_options(job), tcp=True)
    res = post_process(machine, cl, options, box, program_info(job), clearance_bbox=clear)
    return res.program, n_pass, w


def bench_verify(job):
    """Verify the raster for the job without its obstacles: the raster's links are
    not planned around them (the post cannot clear the arch on this machine), and
    a program that runs its holder through an obstacle for hundreds of blocks
    measures the collision kernel's many-hits path (minutes), not a normal check."""
    import dataclasses

    from sculptcam.pipeline.verify import verify_program

    job = dataclasses.replace(job, obstacles=())

    t0 = time.perf_counter()
    program, n_pass, w = raster_program(job)
    t_post = time.perf_counter() - t0
    t0, c0 = time.perf_counter(), time.process_time()
    v = verify_program(job, program)
    seconds, cpu = time.perf_counter() - t0, time.process_time() - c0
    r = v.report
    return {
        "program": f"one-way v-raster, {n_pass} passes at {w:.3f} mm, 10° lead",
        "blocks": r["blocks"],
        "post_s": round(t_post, 3),
        "verify_s": round(seconds, 3),
        "verify_cpu_s": round(cpu, 3),
        "verify_times_s": r["verify_times_s"],
        "blades": r["blades"],
        "blade_spacing_mm": round(r["blade_spacing_mm"], 4),
        "blade_spacing_required_mm": round(r["blade_spacing_required_mm"], 4),
        "fine_blades": r["fine_blades"],
        "poses": r["poses"],
        "cutting_poses": r["cutting_poses"],
        "collision_poses": r["collision_poses"],
        "substep_mm": round(r["substep_mm"], 4),
        "obstacle_points": r["obstacle_points"],
        "max_scallop_mm": round(r["max_scallop_mm"], 4),
        "max_gouge_mm": round(r["max_gouge_mm"], 4),
        "collisions": r["collisions"],
    }


def bench_run(job, both: bool):
    from sculptcam.pipeline.run import run_job

    strategies = [job.strategy]
    if both:
        strategies += [s for s in ("amap", "isoplanar") if s != job.strategy]
    with tempfile.TemporaryDirectory(prefix="sculptcam-bench-") as tmp:
        t0, c0 = time.perf_counter(), time.process_time()
        lines = []
        try:
            results = run_job(job, tmp, strategies=strategies, progress=lines.append)
            error = None
        except Exception as exc:  # noqa: BLE001 - a benchmark reports whatever stopped the run
            results, error = [], f"{type(exc).__name__}: {exc}"
        total, cpu = time.perf_counter() - t0, time.process_time() - c0
    # cpu_s: this process only (the A-map's worker processes are not included)
    out = {"run_s": round(total, 3), "cpu_s": round(cpu, 3), "progress": lines, "error": error}
    for res in results:
        r = res.report
        out[res.strategy] = {
            k: r[k]
            for k in (
                "safe",
                "max_scallop_mm",
                "p99_scallop_mm",
                "max_gouge_mm",
                "gouge_points",
                "uncut_area_pct",
                "collisions",
                "axis_limit_violations",
                "machining_time_min",
                "stage_times_s",
                "blades",
                "poses",
                "path_metrics",
            )
        }
    return out


def _tail_once(job, seed_dir, strategies, workers=None):
    import os
    import resource
    import shutil

    from sculptcam.pipeline.run import run_job

    seed = Path(seed_dir)
    with tempfile.TemporaryDirectory(prefix="sculptcam-tail-") as tmp:
        for name in ("samples.npz", "amap.npz", "paths.json", "paths.isoplanar.json"):
            if (seed / name).is_file() and (name != "paths.isoplanar.json" or len(strategies) > 1):
                shutil.copy(seed / name, Path(tmp) / name)
        kids0 = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0, c0 = time.perf_counter(), time.process_time()
        results = run_job(job, tmp, strategies=strategies, workers=workers)
        total, cpu = time.perf_counter() - t0, time.process_time() - c0
        kids1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    workers = (kids1.ru_utime + kids1.ru_stime) - (kids0.ru_utime + kids0.ru_stime)
    out = {
        "tail_s": round(total, 3),
        "cpu_s": round(cpu, 3),
        "workers_cpu_s": round(workers, 3),
        "load_avg_1min": round(os.getloadavg()[0], 2),
    }
    for res in results:
        r = res.report
        out[res.strategy] = {
            "stage_times_s": {k: v for k, v in r["stage_times_s"].items() if k not in ("amap",)},
            "verify_times_s": r["verify_times_s"],
        }
    return out


def bench_tail(job, seed_dir, both: bool, serial: bool, repeat: int):
    """The run with the A-map and the paths reused (module docstring), alternating
    forked and serial runs when ``serial``."""

    strategies = [job.strategy]
    if both:
        strategies += [s for s in ("amap", "isoplanar") if s != job.strategy]
    out = {"forked": []}
    if serial:
        out["serial"] = []
    for _ in range(repeat):
        out["forked"].append(_tail_once(job, seed_dir, strategies))
        if serial:
            out["serial"].append(_tail_once(job, seed_dir, strategies, workers=1))
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--job", default=str(ROOT / "samples" / "chair_seat" / "job.yaml"))
    ap.add_argument("--both", action="store_true", help="run both strategies")
    ap.add_argument("--verify-only", action="store_true")
    ap.add_argument("--tail", metavar="DIR", help="only the run's tail, seeded from DIR")
    ap.add_argument("--serial", action="store_true", help="with --tail: also with no workers")
    ap.add_argument("--repeat", type=int, default=1, help="with --tail: runs of each kind")
    args = ap.parse_args()
    from sculptcam.job import load_job

    job = load_job(args.job)
    if args.tail:
        result = {
            "job": job.name,
            "tail": bench_tail(job, args.tail, args.both, args.serial, args.repeat),
        }
        print(json.dumps(result, indent=2, sort_keys=True))
        return
    result = {"job": job.name, "verify": bench_verify(job)}
    if not args.verify_only:
        result["run"] = bench_run(job, args.both)
    print(json.dumps(result, indent=2, sort_keys=True))


if __name__ == "__main__":
    main()
