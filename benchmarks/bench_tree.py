"""Benchmark: the cut simulation's own k-d tree against a cKDTree candidate search (JSON).

The verification's cut simulation of a chair-seat program (its blades and
poses, captured from `pipeline.verify.verify_program` on one worker) is cut
two ways, the poses in the same order (`simulate._simulate_compiled`: chunks
of 4096 poses, each coarse to fine):

* ``tree``: `cutsim._kernels.cut`, each pose walking the hand-written k-d
  tree (`_kernels.KdTree`: nodes and leaves the cutting part cannot reach
  skipped, then the per-blade screen and exact cut, `_kernels._cut_to`, for
  each blade of the other leaves);
* ``ckdtree``: scipy's cKDTree, ``query_ball_point`` over the reach of each
  batch of consecutive poses (motion within R, `simulate._candidates`: the
  blades within R + max(below, above) of any of the batch's axes), then the
  same compiled per-blade screen and exact cut (`cut_candidates`:
  `_kernels.cut_blades`, which `_kernels.cut` runs on each pose's leaves)
  for each pose and each of its batch's candidates.

Both must give the same heights, to the bit (``same_heights``). Prints the
wall and CPU seconds of each (tree or cKDTree build, candidate queries, the
compiled loops), the exact tests each made, blades, poses and the load
average (the machine may be shared).

    python benchmarks/bench_tree.py [--job samples/chair_seat/job.yaml]
        [--program FILE.ngc] [--repeat N]

``--program`` defaults to the job's ``out/program.ngc`` (`sculptcam run`
writes it); without one, the planner-free raster of `bench_run.raster_program`.
"""

from __future__ import annotations

import argparse
import inspect
import json
import os
import sys
import time
from pathlib import Path

import numpy as np
from numba import njit

from sculptcam.cutsim import _kernels as kn
from sculptcam.cutsim import simulate as sim

ROOT = Path(__file__).resolve().parent.parent
CHUNK = 4096  # poses per coarse-to-fine chunk, as `simulate._simulate_compiled`


class _Captured(Exception):
    """Raised by the patched `simulate.simulate` once it has the verification's inputs."""


def capture(job_path, program):
    """(cutter, blades, tips, axes, program name) of the verification's first cut simulation."""
    from sculptcam.job import load_job
    from sculptcam.pipeline.verify import verify_program

    job = load_job(job_path)
    if program is None:
        default = Path(job_path).parent / "out" / "program.ngc"
        program = default if default.exists() else None
    sys.path.insert(0, str(ROOT / "benchmarks"))
    from bench_verify import program_text

    text, what = program_text(job, program)
    got = {}
    real = sim.simulate

    def grab(cutter, blades, tips, axes, **_kwargs):
        got.update(cutter=cutter, blades=blades, tips=tips, axes=axes)
        raise _Captured

    sim.simulate = grab
    one = {"workers": 1} if "workers" in inspect.signature(verify_program).parameters else {}
    try:
        verify_program(job, text, **one)
    except _Captured:
        pass
    finally:
        sim.simulate = real
    tips = np.ascontiguousarray(got["tips"], dtype=float)
    axes = np.ascontiguousarray(got["axes"], dtype=float)
    return got["cutter"], got["blades"], tips, axes, what


def order_of(p):
    """The poses in the order `_simulate_compiled` cuts them (chunks, coarse to fine)."""
    parts = [
        c0 + sim._coarse_to_fine(min(c0 + CHUNK, p) - c0, sim._ORDER_LEVELS)
        for c0 in range(0, p, CHUNK)
    ]
    return np.concatenate(parts) if parts else np.zeros(0, np.int64)


def run_tree(cutter, blades, tips, axes):
    """The k-d tree kernel, as `_simulate_compiled`: heights, exact tests, seconds."""
    t0, c0 = time.perf_counter(), time.process_time()
    tree = kn.kd_tree(blades.points)
    state = sim.blade_state(tree, blades)
    build = (time.perf_counter() - t0, time.process_time() - c0)
    cut = cutter.record()
    order = order_of(tips.shape[0])
    t0, c0 = time.perf_counter(), time.process_time()
    n_exact = 0
    for c in range(0, order.size, CHUNK):
        o = order[c : c + CHUNK]
        n_exact += kn.cut(tips[o], axes[o], tree, state, cut)
    loop = (time.perf_counter() - t0, time.process_time() - c0)
    height = np.empty(blades.points.shape[0])
    height[tree.perm] = state.height
    return height, int(n_exact), {"build": build, "cut": loop}


@njit(cache=True, error_model="numpy")
def cut_candidates(tips, axes, order, batch, ptr, cand, pts, blades, cut):
    """Each pose ``order[i]`` against the candidates ``cand[ptr[b]:ptr[b + 1]]`` of its batch
    b = ``batch[order[i]]``: `_kernels.cut_blades`, the per-blade screen and exact cut
    `_kernels.cut` runs on the blades of each pose's leaves; returns the exact tests made."""
    nrm = blades.normals
    height = blades.height
    run = np.empty((1, 2), np.int64)
    lowered = np.empty(1, np.bool_)
    n_exact = 0
    for i in range(order.size):
        p = order[i]
        b = batch[p]
        run[0, 0] = ptr[b]
        run[0, 1] = ptr[b + 1]
        n_exact += kn.cut_blades(
            tips[p], axes[p], cand, run, 1, pts, nrm, height, blades.height_tol, blades.below,
            blades.above, cut, lowered,
        )  # fmt: skip
    return n_exact


def run_ckdtree(cutter, blades, tips, axes, span=1.0):
    """cKDTree candidates per batch of poses, the same per-blade test: heights, tests, seconds.

    A batch is a run of consecutive poses whose motion stays within ``span`` R.
    """
    from scipy.spatial import cKDTree

    t0, c0 = time.perf_counter(), time.process_time()
    pts = blades.points
    tree = cKDTree(pts)
    build = (time.perf_counter() - t0, time.process_time() - c0)
    # every blade the screen can pass lies within R + max(below, above) of an axis
    reach = cutter.radius + max(blades.below, blades.above) + 1e-6
    t0, c0 = time.perf_counter(), time.process_time()
    mask = np.zeros(pts.shape[0], dtype=bool)
    batch = np.empty(tips.shape[0], np.int64)
    lists = []
    for s0 in range(0, tips.shape[0], CHUNK):
        s1 = min(s0 + CHUNK, tips.shape[0])
        for b0, b1 in sim._batches(cutter, tips[s0:s1], axes[s0:s1], span * cutter.radius, 1024):
            batch[s0 + b0 : s0 + b1] = len(lists)
            bt, ba = tips[s0 + b0 : s0 + b1], axes[s0 + b0 : s0 + b1]
            lists.append(sim._candidates(tree, mask, cutter, bt, ba, reach))
    ptr = np.concatenate([[0], np.cumsum([len(c) for c in lists])]).astype(np.int64)
    cand = np.concatenate(lists).astype(np.int64) if lists else np.zeros(0, np.int64)
    query = (time.perf_counter() - t0, time.process_time() - c0)
    normals = np.ascontiguousarray(blades.normals)
    state = kn.Blades(
        normals,
        np.full(pts.shape[0], float(blades.above)),
        np.zeros((0, 3)),
        np.zeros(0),
        np.zeros(0),
        float(blades.below),
        float(blades.above),
        sim._HEIGHT_TOL,
    )
    order = order_of(tips.shape[0])
    t0, c0 = time.perf_counter(), time.process_time()
    n_exact = cut_candidates(tips, axes, order, batch, ptr, cand, pts, state, cutter.record())
    loop = (time.perf_counter() - t0, time.process_time() - c0)
    sizes = np.diff(ptr)
    info = {
        "build": build,
        "query": query,
        "cut": loop,
        "batch_span_R": span,
        "batches": len(lists),
        "candidates_per_batch_mean": round(float(sizes.mean()), 1) if sizes.size else 0.0,
        "candidate_pose_pairs": int(np.sum(sizes[batch])),
    }
    return state.height, int(n_exact), info


STAGES = ("build", "query", "cut")


def _wall(timings) -> float:
    """Wall seconds of a run's stages."""
    return sum(timings[k][0] for k in STAGES if k in timings)


def _seconds(timings):
    """{stage: {"wall": s, "cpu": s}} with the totals."""
    out = {k: {"wall": round(w, 3), "cpu": round(c, 3)} for k, (w, c) in timings.items()}
    out["total"] = {
        "wall": round(sum(w for w, _ in timings.values()), 3),
        "cpu": round(sum(c for _, c in timings.values()), 3),
    }
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--job", default=str(ROOT / "samples" / "chair_seat" / "job.yaml"))
    ap.add_argument("--program", default=None, help="program to verify (see the module notes)")
    ap.add_argument("--repeat", type=int, default=1, help="time each way this many times")
    ap.add_argument(
        "--spans",
        default="0.25,0.5,1",
        help="batch spans of the cKDTree search, in R (the fastest is reported, each in spans)",
    )
    args = ap.parse_args(argv)

    cutter, blades, tips, axes, what = capture(args.job, args.program)
    # compile (or load from numba's cache) both loops on a few poses first
    run_tree(cutter, blades, tips[:8], axes[:8])
    run_ckdtree(cutter, blades, tips[:8], axes[:8])
    spans = [float(x) for x in args.spans.split(",")]
    trees, kds = [], {span: [] for span in spans}
    for _ in range(max(1, args.repeat)):
        trees.append(run_tree(cutter, blades, tips, axes))
        for span in spans:
            kds[span].append(run_ckdtree(cutter, blades, tips, axes, span))
    # the fastest of the repeats (the machine may be shared), and of the spans
    h_tree, n_tree, t_tree = min(trees, key=lambda r: _wall(r[2]))
    by_span = {span: min(runs, key=lambda r: _wall(r[2])) for span, runs in kds.items()}
    h_kd, n_kd, t_kd = min(by_span.values(), key=lambda r: _wall(r[2]))
    same = all(np.array_equal(h_tree, r[0]) for runs in kds.values() for r in runs)
    info_kd = {k: v for k, v in t_kd.items() if k not in STAGES}
    out = {
        "job": args.job,
        "program": what,
        "cpu_count": os.cpu_count(),
        "load_average_1min": round(os.getloadavg()[0], 2),
        "blades": int(blades.points.shape[0]),
        "poses": int(tips.shape[0]),
        "cutter": cutter.as_dict(),
        "below_mm": blades.below,
        "above_mm": blades.above,
        "repeat": max(1, args.repeat),
        "tree": {"seconds": _seconds(t_tree), "exact_tests": n_tree},
        "ckdtree": {
            "seconds": _seconds({k: t_kd[k] for k in STAGES}),
            "exact_tests": n_kd,
            **info_kd,
            "wall_seconds_by_span": {str(k): round(_wall(v[2]), 3) for k, v in by_span.items()},
        },
        "same_heights": bool(same and n_kd == n_tree),
        "max_abs_height_diff_mm": float(np.max(np.abs(h_tree - h_kd))) if h_tree.size else 0.0,
    }
    tt = out["tree"]["seconds"]["total"]["wall"]
    tk = out["ckdtree"]["seconds"]["total"]["wall"]
    out["ckdtree_over_tree_wall"] = round(tk / tt, 2) if tt > 0 else None
    print(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
