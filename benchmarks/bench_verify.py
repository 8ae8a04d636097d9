"""Benchmark: the cut simulation and holder checks, synthetic and on the chair seat.

Synthetic (always): a zig-zag raster with step-over w from the scallop rule on a 100 × 100 mm
surface (plane ``z = 0`` or a gentle wave), blades at ``grid_spacing(h)``,
poses sub-stepped with ``substeps(eps = h/10)``. Prints one JSON object:
blades, poses, seconds, blade-pose tests per second (exact line/cutter
intersections actually evaluated and, separately, blade-pose pairs covered —
blades × poses within R + stock of the axis, what a brute force would test),
wall and CPU seconds with the load average (the machine may be shared),
plus the worst scallop and the holder-check time; ``--numpy`` also times the
numpy reference kernels on the same input.

Chair seat (unless ``--no-job``): ``verify_program`` on a program for the job
(default the chair seat *with* its arch): ``--program FILE.ngc``, or by
default the planner-free one-way v-raster of ``bench_run.raster_program``,
whose links run the tool through the arch for thousands of blocks (the
many-hits case of the collision check; ``--no-obstacles`` verifies without
the arch). Prints the verify stage times (``read``,
``blades``, ``interpolate`` = the poses, ``simulate``, ``refine``,
``collide``, ``machine``), wall and CPU seconds, and the counts behind them.
On large jobs the collision check runs in a forked worker alongside the
simulation, so ``collide`` is the verification's wait for it; ``collide_alone``
times the check by itself in this process (wall and CPU seconds: the work the
worker does), and ``serial`` (``--serial``) the whole verify with no workers.
The compiled kernels are warmed up first (numba caches them on disk; a
fresh install compiles once, ``compile_s``).

    python benchmarks/bench_verify.py [--cutter ball|fillet] [--h 0.1] [--size 100]
        [--numpy] [--job JOB] [--program FILE.ngc] [--no-obstacles] [--no-job] [--serial]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

from sculptcam.cutsim import simulate as sim
from sculptcam.geometry.cutter import Cutter, HolderSegment
from sculptcam.pipeline.verify import verify_settings
from sculptcam.verify.collide import holder_collisions, segment_collisions

ROOT = Path(__file__).resolve().parent.parent


def raster(size, w):
    ys = np.arange(0.0, size + 1e-9, w)
    tips = []
    for k, y in enumerate(ys):
        xs = (0.0, size) if k % 2 == 0 else (size, 0.0)
        tips += [[xs[0], y, 0.0], [xs[1], y, 0.0]]
    return np.array(tips)


def warm_up():
    """Compile (or load from numba's cache) the kernels once; seconds taken."""
    cutter = Cutter(radius=2.0, corner_radius=0.5, length=5.0, holder=(HolderSegment(3.0, 5.0),))
    t0 = time.perf_counter()
    pts = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
    blades = sim.blade_grid(pts, np.tile([0.0, 0.0, 1.0], (2, 1)), below=0.5, above=0.5)
    tips, axes = np.zeros((2, 3)), np.tile([0.0, 0.0, 1.0], (2, 1))
    sim.simulate(cutter, blades, tips, axes)
    segment_collisions(cutter, tips, axes, pts + [0, 0, 6], tol=0.1, shank_from=0.0)
    return time.perf_counter() - t0


def synthetic(args):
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

    t0 = time.perf_counter()
    c0 = time.process_time()
    height, n_tests = sim._simulate_compiled(cutter, blades, tips, axes)
    t_sim = time.perf_counter() - t0
    c_sim = time.process_time() - c0

    # pairs covered: each pose's blades within R + stock of its tip (plane, vertical axis)
    per_pose = np.pi * (cutter.radius + 0.5) ** 2 / s**2
    covered = per_pose * tips.shape[0]
    edge = min(10.0, args.size / 4)  # away from the raster's ends and sides
    inner = (
        (pts[:, 0] > edge)
        & (pts[:, 0] < args.size - edge)
        & (pts[:, 1] > edge)
        & (pts[:, 1] < args.size - edge)
    )

    # holder checks against the part's own surface points (clear: holder is 30 mm up)
    t0 = time.perf_counter()
    hc = holder_collisions(cutter, tips, axes, pts)
    t_hold = time.perf_counter() - t0
    t0 = time.perf_counter()
    sc = segment_collisions(cutter, prog, axes0, pts, tol=0.5)
    t_seg = time.perf_counter() - t0
    out = {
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
        "exact_tests": int(n_tests),
        "exact_tests_per_s": round(n_tests / t_sim),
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
    if args.numpy:
        t0 = time.perf_counter()
        ref = sim.simulate(cutter, blades, tips, axes, kernel="numpy")
        out["numpy_seconds"] = round(time.perf_counter() - t0, 3)
        out["numpy_max_abs_diff_mm"] = float(np.abs(ref - height).max())
        t0 = time.perf_counter()
        holder_collisions(cutter, tips, axes, pts, kernel="numpy")
        out["numpy_holder_check_s"] = round(time.perf_counter() - t0, 3)
    return out


def _collide_alone(job, text):
    """The verification's collision check by itself, in this process (seconds)."""
    from sculptcam.machine.spec import load_machine
    from sculptcam.pipeline.verify import job_part
    from sculptcam.verify import judge

    machine = load_machine(job.machine)
    settings = verify_settings(job)
    part = job_part(job, machine)
    moves = judge.read_moves(text, machine, part.origin)
    blades = judge.design_blades(
        part.surface,
        part.domain,
        part.sign,
        sim.grid_spacing(job.cutter, settings.scallop),
        settings,
    )[0]
    t0, c0 = time.perf_counter(), time.process_time()
    collisions, _, n_poses, _, _ = judge._collide_stage(
        part, machine, moves, blades.points, settings
    )
    return {
        "seconds": round(time.perf_counter() - t0, 3),
        "cpu_seconds": round(time.process_time() - c0, 3),
        "collision_poses": n_poses,
        "collisions": len(collisions),
    }


def program_text(job, program):
    """(text, what it is) of the program to verify for ``job``.

    ``program``: a file, or None for the planner-free one-way v-raster of
    `bench_run.raster_program`.
    """
    if program is None:
        sys.path.insert(0, str(ROOT / "benchmarks"))
        from bench_run import raster_program

        text, n_pass, w = raster_program(job)
        return text, f"bench_run.raster_program: one-way v-raster, {n_pass} passes at {w:.3f} mm"
    return Path(program).read_text(encoding="utf-8"), str(program)


def chair_seat(job_path, program, obstacles=True, serial=False):
    import dataclasses

    from sculptcam.job import load_job
    from sculptcam.pipeline.verify import verify_program

    job = load_job(job_path)
    if not obstacles:
        job = dataclasses.replace(job, obstacles=())
    text, what = program_text(job, program)
    t0, c0 = time.perf_counter(), time.process_time()
    v = verify_program(job, text)
    seconds, cpu = time.perf_counter() - t0, time.process_time() - c0
    r = v.report
    out = {}
    if serial:
        t1, c1 = time.perf_counter(), time.process_time()
        again = verify_program(job, text, workers=1).report
        out["serial"] = {
            "verify_s": round(time.perf_counter() - t1, 3),
            "verify_cpu_s": round(time.process_time() - c1, 3),
            "verify_times_s": again["verify_times_s"],
            "same_report": {**again, "verify_times_s": None} == {**r, "verify_times_s": None},
        }
    out["collide_alone"] = _collide_alone(job, text)
    return {
        **out,
        "job": str(job_path),
        "program": what,
        "obstacles": [str(p) for p in job.obstacles],
        "blocks": r["blocks"],
        "verify_s": round(seconds, 3),
        "verify_cpu_s": round(cpu, 3),
        "verify_times_s": r["verify_times_s"],
        "blades": r["blades"],
        "fine_blades": r["fine_blades"],
        "poses": r["poses"],
        "cutting_poses": r["cutting_poses"],
        "collision_poses": r["collision_poses"],
        "obstacle_points": r["obstacle_points"],
        "collisions": r["collisions"],
        "max_scallop_mm": round(r["max_scallop_mm"], 4),
        "max_gouge_mm": round(r["max_gouge_mm"], 4),
        "safe": r["safe"],
    }


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cutter", choices=["ball", "fillet"], default="ball")
    ap.add_argument("--h", type=float, default=0.1, help="scallop height, mm")
    ap.add_argument("--size", type=float, default=100.0, help="side of the square, mm")
    ap.add_argument("--numpy", action="store_true", help="also time the numpy references")
    ap.add_argument("--job", default=str(ROOT / "samples" / "chair_seat" / "job.yaml"))
    ap.add_argument("--program", default=None, help="program to verify (default: a raster)")
    ap.add_argument("--no-job", action="store_true", help="synthetic benchmark only")
    ap.add_argument(
        "--no-obstacles", action="store_true", help="verify the job without its obstacles"
    )
    ap.add_argument("--serial", action="store_true", help="also verify with no forked workers")
    args = ap.parse_args()

    out = {"compile_s": round(warm_up(), 3), "load_avg_1min": round(os.getloadavg()[0], 2)}
    out["synthetic"] = synthetic(args)
    if not args.no_job:
        out["chair_seat"] = chair_seat(
            args.job, args.program, not args.no_obstacles, serial=args.serial
        )
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
