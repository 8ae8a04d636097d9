"""Benchmark: the chair-seat A-map (201 × 201 samples, 72 θ bins, 1° λ steps, the arch).

Prints JSON: seconds for the whole-surface A-map (processes over chunks of
points), points per second, the bounds it found, and on a small subset of
points the speed ratio against the brute-force twin (both on one core) with
their cell-by-cell agreement. ``--compare REF.npz`` counts the cells where the
map differs from an earlier ``amap.npz`` (same job, same tool; with
``--subset``, at the subset's points).
``--gc-source N`` tells, on N random points, which GC bounds of λ_max the part
itself makes (they stay when the obstacles are removed) and which the
obstacles make.

    python benchmarks/bench_amap.py                    # full run + 2 brute-force points
    python benchmarks/bench_amap.py --subset 400       # quicker: fast map on 400 points only
    python benchmarks/bench_amap.py --brute 1 --compare /tmp/amap_ref/amap.npz
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import resource
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))  # the brute-force twin lives with the tests


def main(argv=None) -> int:
    from twins.amap_brute import brute_reasons

    from sculptcam.amap.amap import BOUND_NAMES, _reasons, compute_amap, make_scene
    from sculptcam.amap.collision import have_compiled
    from sculptcam.amap.gouge import curvature_tolerance
    from sculptcam.job import load_job
    from sculptcam.pipeline.amap import job_inputs
    from sculptcam.pipeline.sample import samples_for

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--job", default=str(ROOT / "samples" / "chair_seat" / "job.yaml"))
    ap.add_argument("--subset", type=int, default=0, help="fast map on this many points only")
    ap.add_argument(
        "--runs",
        type=int,
        default=0,
        help="with --subset: that many contiguous runs of grid points (neighbours stay "
        "neighbours, as in the whole map) instead of random points",
    )
    ap.add_argument(
        "--no-hint",
        action="store_true",
        help="with --subset: each point from scratch (no neighbour's blockers first)",
    )
    ap.add_argument("--brute", type=int, default=2, help="points for the brute-force ratio")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", default="/tmp/sculptcam-bench-amap")
    ap.add_argument("--compare", help="an earlier amap.npz of the same job: count differing cells")
    ap.add_argument("--save", help="write the whole-surface map here (amap.npz layout)")
    ap.add_argument("--gc-source", type=int, default=200, help="points for the GC-source split")
    ap.add_argument(
        "--as-before",
        action="store_true",
        help="the job's cutter and holder only, ML without axis travel (the A-map before "
        "the spindle, holder clearance and travel joined it: to --compare with old maps)",
    )
    args = ap.parse_args(argv)

    job = load_job(args.job)
    samples, _ = samples_for(job, args.out)
    t0 = time.perf_counter()
    inputs = job_inputs(job, samples)
    t_inputs = time.perf_counter() - t0
    # The stage's tool (spindle, holder clearance: `pipeline.setup.gc_tool`) and travel
    # (`limits.MachineReach`), or the job's cutter alone with --as-before.
    if args.as_before:
        inputs = {**inputs, "cutter": job.cutter, "reach": None}
    else:
        inputs = {"cutter": job.cutter, "reach": None, **inputs}
    job = dataclasses.replace(job, cutter=inputs["cutter"])
    rng = np.random.default_rng(2026)
    run = samples
    run_idx = np.arange(samples.m)
    if args.subset:
        if args.runs:
            per = max(1, args.subset // args.runs)
            starts = np.sort(rng.choice(max(1, samples.m - per), args.runs, replace=False))
            run_idx = np.unique(np.concatenate([np.arange(s0, s0 + per) for s0 in starts]))
        else:
            run_idx = np.sort(rng.choice(samples.m, args.subset, replace=False))
        run = samples.subset(run_idx)
    t0 = time.perf_counter()
    cpu0 = _cpu_seconds()
    amap = compute_amap_whole(
        samples,
        run,
        job,
        inputs,
        args.workers,
        compute_amap,
        make_scene,
        not args.no_hint,
        run_idx,
    )
    t_amap = time.perf_counter() - t0
    cpu_amap = _cpu_seconds() - cpu0
    names = list(BOUND_NAMES)
    feasible_bins = ~np.isnan(amap["lambda_min_deg"])
    bmin, bmax = amap["bound_min"], amap["bound_max"]
    gc_points = int(((bmin == 4) | (bmax == 4)).any(axis=1).sum())
    limits = [0, 1, 2, 5]  # none, ML, LG, max_tilt
    only_ml_lg = int((np.isin(bmin, limits) & np.isin(bmax, limits)).all(axis=1).sum())
    result = {
        "job": args.job,
        "points": int(run.m),
        "whole_surface": not args.subset,
        "theta_bins": int(job.amap.theta_bins),
        "lambda_count": int(amap["lambda_count"]),
        "workers": args.workers,
        "tool": job.cutter.as_dict(),
        "ml_axis_travel": inputs["reach"] is not None,
        "compiled_kernel": have_compiled(),
        "part_points": int(samples.m),
        "refine_points": int(len(inputs["refine"])),
        "obstacle_points": int(len(inputs["obstacle_points"])),
        "inputs_seconds": round(t_inputs, 2),
        "amap_seconds": round(t_amap, 2),
        # CPU of this process and its (finished) worker processes: on a busy
        # machine the wall time says little, CPU / workers is what an idle one takes.
        "amap_cpu_seconds": round(cpu_amap, 2),
        "load_average_1min": round(os.getloadavg()[0], 2),
        "points_per_second": round(run.m / t_amap, 1),
        "inaccessible_points": int((~feasible_bins).all(axis=1).sum()),
        "bound_min": {names[c]: int((amap["bound_min"] == c).sum()) for c in range(len(names))},
        "bound_max": {names[c]: int((amap["bound_max"] == c).sum()) for c in range(len(names))},
        "points_bounded_by_gc": gc_points,
        "points_bounded_only_by_ml_lg_or_limits": only_ml_lg,
    }
    if args.compare:
        from sculptcam.amap.amap import load_amap

        # With --subset, the reference's rows at the subset's points.
        ref = load_amap(args.compare).subset(run_idx)
        mine = amap["feasible"]
        ok_r = ref.feasible
        edge = np.zeros_like(ok_r)
        edge[..., 1:] |= ok_r[..., 1:] != ok_r[..., :-1]
        edge[..., :-1] |= ok_r[..., 1:] != ok_r[..., :-1]
        result["compare"] = {
            "reference": args.compare,
            "cells": int(ok_r.size),
            "cells_differing": int((mine != ok_r).sum()),
            "allows_reference_rejected": int((mine & ~ok_r).sum()),
            "differing_beyond_one_step": int(((mine != ok_r) & ~edge).sum()),
            "bound_min_differing": int((amap["bound_min"] != ref.bound_min).sum()),
            "bound_max_differing": int((amap["bound_max"] != ref.bound_max).sum()),
            "lambda_min_differing": int(_nan_differ(amap["lambda_min_deg"], ref.lambda_min_deg)),
            "lambda_max_differing": int(_nan_differ(amap["lambda_max_deg"], ref.lambda_max_deg)),
        }
    if args.save and not args.subset:
        from sculptcam.amap.amap import save_amap

        save_amap(args.save, amap["_map"])
    if args.gc_source:
        result["gc_source"] = gc_source(job, samples, inputs, args.gc_source, rng)
    if args.brute:
        # Brute force against the fast kernel on one core, same points, same grid
        # (ML by the tilt range on both sides: the twin has no axis-travel test,
        # a closed form shared by both anyway).
        scene = make_scene(job.cutter, job.amap, samples.points, inputs["obstacle_points"],
                           tol=inputs["tol"], margin=inputs["margin"],
                           refine_points=inputs["refine"])  # fmt: skip
        nu, nv = samples.shape
        under_arch = int(round(0.5 * (nu - 1))) * nv + int(round(0.75 * (nv - 1)))
        idx = [under_arch] + list(rng.choice(samples.m, args.brute - 1, replace=False))
        sub = samples.subset(np.asarray(idx))
        kt = curvature_tolerance(job.cutter, inputs["tol"])
        _reasons(
            scene,
            sub.points[:1],
            sub.frames[:1],
            sub.k_max[:1],
            sub.k_min[:1],
            inputs["tilt_range_deg"],
            kt,
        )  # fmt: skip  (compile / warm up)
        t0 = time.perf_counter()
        fast = _reasons(scene, sub.points, sub.frames, sub.k_max, sub.k_min,
                        inputs["tilt_range_deg"], kt)  # fmt: skip
        t_fast = (time.perf_counter() - t0) / sub.m
        t0 = time.perf_counter()
        brute = np.concatenate([
            brute_reasons(sub.subset([i]), job.cutter, scene.theta_deg, scene.lam_deg,
                          inputs["tilt_range_deg"], samples.points, inputs["obstacle_points"],
                          tol=inputs["tol"], margin=inputs["margin"],
                          refine_points=inputs["refine"])
            for i in range(sub.m)
        ])  # fmt: skip
        t_brute = (time.perf_counter() - t0) / sub.m
        ok_f, ok_b = fast == 0, brute == 0
        edge = np.zeros_like(ok_b)
        edge[..., 1:] |= ok_b[..., 1:] != ok_b[..., :-1]
        edge[..., :-1] |= ok_b[..., 1:] != ok_b[..., :-1]
        result["brute"] = {
            "points": int(sub.m),
            "fast_seconds_per_point_one_core": round(t_fast, 4),
            "brute_seconds_per_point_one_core": round(t_brute, 2),
            "speed_ratio": round(t_brute / t_fast, 1),
            "cells": int(fast.size),
            "cells_differing": int((ok_f != ok_b).sum()),
            "fast_allows_rejected": int((ok_f & ~ok_b).sum()),
            "differing_beyond_one_step": int(((ok_f != ok_b) & ~edge).sum()),
        }
    json.dump(result, sys.stdout, indent=2, sort_keys=True)
    sys.stdout.write("\n")
    return 0


def _nan_differ(a, b) -> int:
    """Entries where two float arrays differ (NaN equal to NaN)."""
    a, b = np.asarray(a), np.asarray(b)
    return int((~((a == b) | (np.isnan(a) & np.isnan(b)))).sum())


def _cpu_seconds() -> float:
    """User + system CPU seconds of this process and its waited-for children."""
    total = 0.0
    for who in (resource.RUSAGE_SELF, resource.RUSAGE_CHILDREN):
        use = resource.getrusage(who)
        total += use.ru_utime + use.ru_stime
    return total


def compute_amap_whole(
    samples, run, job, inputs, workers, compute_amap, make_scene, hinted=True, index=None
):
    """The A-map of ``run`` points (``index`` in ``samples``) against the whole part — as a dict."""
    if run is samples:
        amap = compute_amap(
            samples, job.cutter, job.amap, inputs["tilt_range_deg"],
            obstacle_points=inputs["obstacle_points"], refine=inputs["refine"],
            tol=inputs["tol"], margin=inputs["margin"], workers=workers, reach=inputs["reach"],
        )  # fmt: skip
        arrays = {**amap.__dict__, "_map": amap}
    else:
        from sculptcam.amap.amap import _reasons, bounds
        from sculptcam.amap.gouge import curvature_tolerance

        scene = make_scene(job.cutter, job.amap, samples.points, inputs["obstacle_points"],
                           tol=inputs["tol"], margin=inputs["margin"],
                           refine_points=inputs["refine"], grid_shape=samples.shape)  # fmt: skip
        kt = curvature_tolerance(job.cutter, inputs["tol"])
        reason = _reasons(scene, run.points, run.frames, run.k_max, run.k_min,
                          inputs["tilt_range_deg"], kt, inputs["reach"], hinted,
                          index=index)  # fmt: skip
        lmin, lmax, bmin, bmax = bounds(reason, scene.lam_deg)
        arrays = {"lambda_min_deg": lmin, "lambda_max_deg": lmax, "bound_min": bmin,
                  "bound_max": bmax, "lambda_deg": scene.lam_deg,
                  "feasible": reason == 0}  # fmt: skip
    return {**arrays, "lambda_count": len(arrays["lambda_deg"])}


def gc_source(job, samples, inputs, count, rng):
    """Which λ_max bounds GC are the part's own, on ``count`` random points.

    The map is computed with and without the obstacles: a bin whose λ_max is
    bounded by GC and lower with the obstacles than without is bounded by an
    obstacle (the arch); one with the same λ_max without them is bounded by
    the part itself (the flank or holder meets the seat).
    """
    from sculptcam.amap.amap import GC, _reasons, bounds, make_scene
    from sculptcam.amap.gouge import curvature_tolerance

    idx = np.sort(rng.choice(samples.m, min(count, samples.m), replace=False))
    sub = samples.subset(idx)
    kt = curvature_tolerance(job.cutter, inputs["tol"])
    out = {}
    for name, obst, margin in (("with", inputs["obstacle_points"], inputs["margin"]),
                               ("without", None, 0.0)):  # fmt: skip
        scene = make_scene(job.cutter, job.amap, samples.points, obst, tol=inputs["tol"],
                           margin=margin, refine_points=inputs["refine"])  # fmt: skip
        reason = _reasons(scene, sub.points, sub.frames, sub.k_max, sub.k_min,
                          inputs["tilt_range_deg"], kt, inputs["reach"])  # fmt: skip
        out[name] = bounds(reason, scene.lam_deg)
    gc_max = out["with"][3] == GC
    by_obstacle = gc_max & (out["with"][1] < out["without"][1])
    by_part = gc_max & ~by_obstacle
    uv = sub.uv if sub.uv is not None else np.zeros((sub.m, 2))
    span = np.maximum(samples.uv.max(axis=0) - samples.uv.min(axis=0), 1e-300)
    uvn = (uv - samples.uv.min(axis=0)) / span
    hit = by_obstacle.any(axis=1)
    return {
        "points": int(sub.m),
        "bins": int(gc_max.size),
        "bins_lambda_max_gc": int(gc_max.sum()),
        "bins_lambda_max_gc_by_part": int(by_part.sum()),
        "bins_lambda_max_gc_by_obstacle": int(by_obstacle.sum()),
        "points_with_obstacle_gc": int(hit.sum()),
        "points_with_only_part_gc_or_none": int((~hit).sum()),
        "obstacle_gc_points_uv_box": None if not hit.any() else [
            [round(float(uvn[hit, 0].min()), 3), round(float(uvn[hit, 0].max()), 3)],
            [round(float(uvn[hit, 1].min()), 3), round(float(uvn[hit, 1].max()), 3)],
        ],
    }  # fmt: skip


if __name__ == "__main__":
    sys.exit(main())
