"""Benchmark: the paths stage on the chair seat (A-map method and iso-planar baseline).

Prints JSON: seconds per part of the A-map plan (initial path with its start
candidates, right side, left side, edge passes, the written passes, trimming
their ends, rest passes, pass order; how many passes the sides' worker wrote
meanwhile), seconds of the iso-planar plan (direction search, passes, trimming,
rest passes), the metrics of both (as the paths stage writes them), each
plan's normal-turn floor (`metrics.normal_turn_floor`), the surface's
strip-length floor (`metrics.strip_length_floor`) and their ratios, next to the
paper's Table 1.
Samples and A-maps are reused from ``--out`` when current (computed there
otherwise; the A-map takes minutes).

    python benchmarks/bench_paths.py
    python benchmarks/bench_paths.py --out /tmp/seat --strategy amap
    python benchmarks/bench_paths.py --out /tmp/paths_work --any-amap
    python benchmarks/bench_paths.py --out /tmp/seat --strategy amap --sides-apart

``--any-amap`` plans on ``DIR/amap.npz`` even when its key is not the job's
(another A-map version; the output names the key used).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

PAPER = {
    "amap": {"passes": 57, "cc_points": 1524, "path_length_mm": 3528.2, "avg_pcr_per_mm": 0.0108},
    "isoplanar": {
        "passes": 62,
        "cc_points": 3106,
        "path_length_mm": 6415.7,
        "avg_pcr_per_mm": 0.0459,
    },
}


def _cpu() -> float:
    """CPU seconds of this process and of its finished workers (user + system)."""
    import resource

    own = resource.getrusage(resource.RUSAGE_SELF)
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


def main(argv=None) -> int:
    from sculptcam.job import load_job
    from sculptcam.pipeline.paths import job_context
    from sculptcam.pipeline.sample import job_surface
    from sculptcam.toolpath.adjacent import Coverage, both_sides, edge_passes, propagate
    from sculptcam.toolpath.initial import initial_path
    from sculptcam.toolpath.isoplanar import best_direction, isoplanar_paths
    from sculptcam.toolpath.metrics import KEYS, normal_turn_floor, ratios, strip_length_floor
    from sculptcam.toolpath.paths import ToolPaths
    from sculptcam.toolpath.plan import remember_pieces, written_pieces
    from sculptcam.toolpath.planner import make_context, nearest_end_order
    from sculptcam.toolpath.rest import rest_passes
    from sculptcam.toolpath.trim import trim_passes

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--job", default=str(ROOT / "samples" / "chair_seat" / "job.yaml"))
    ap.add_argument("--out", default="/tmp/sculptcam-bench-paths")
    ap.add_argument("--strategy", choices=["amap", "isoplanar", "both"], default="both")
    ap.add_argument(
        "--any-amap",
        action="store_true",
        help="use OUT/amap.npz (and OUT/samples.npz) even when not current for the job",
    )
    ap.add_argument(
        "--sides-apart",
        action="store_true",
        help="plan the right side, then the left, timing each (default: both at once, "
        "adjacent.both_sides, as the paths stage does)",
    )
    args = ap.parse_args(argv)

    job = load_job(args.job)
    surface = job_surface(job)
    t0 = time.perf_counter()
    amap_key = None
    if args.any_amap:
        from sculptcam.amap.amap import load_amap
        from sculptcam.amap.regions import require_accessible
        from sculptcam.pipeline.sample import samples_for

        samples, _ = samples_for(job, args.out)
        amap = load_amap(Path(args.out) / "amap.npz")
        require_accessible(amap, samples)
        amap_key = amap.meta.get("key")
        ctx = make_context(surface, samples, amap, job.cutter, job.tolerances)
    else:
        ctx = job_context(job, args.out)
    result = {"job": args.job, "context_seconds": round(time.perf_counter() - t0, 2)}
    if amap_key is not None:
        result["amap_key"] = amap_key
    result["samples"] = int(ctx.field.samples.m)
    t0 = time.perf_counter()
    # no plan with the rule's postures cuts the surface with scallop h in less
    result["strip_length_floor_mm"] = strip_length_floor(ctx, job.tolerances.scallop)
    result["strip_length_floor_seconds"] = round(time.perf_counter() - t0, 2)
    metrics = {}
    if args.strategy in ("amap", "both"):
        t = {}
        cpu0 = _cpu()
        t0 = time.perf_counter()
        uv0, info = initial_path(ctx)
        t["initial_seconds"] = time.perf_counter() - t0
        cov = Coverage()
        cov.add(ctx, uv0, 0)
        t0 = time.perf_counter()
        if args.sides_apart:
            right = propagate(ctx, uv0, -1, cov, 0)
            t["right_seconds"] = time.perf_counter() - t0
            t0 = time.perf_counter()
            left = propagate(ctx, uv0, +1, cov, 0)
            t["left_seconds"] = time.perf_counter() - t0
        else:
            right, left = both_sides(
                ctx, uv0, cov, 0, meanwhile=lambda uv: remember_pieces(ctx, uv)
            )
            t["sides_seconds"] = time.perf_counter() - t0
        # passes the sides' worker wrote while the right side was planned (both_sides)
        ahead = sum(1 for k in ctx.memo if k[0] == "written_pieces")
        t0 = time.perf_counter()
        ordered = [uv for _, uv in reversed(left)] + [uv0] + [uv for _, uv in right]
        edges = edge_passes(ctx, ordered)
        t["edges_seconds"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        ordered = ordered + edges
        written, owner = written_pieces(ctx, ordered, owners=True)
        first = [k for k, i in enumerate(owner) if i == len(left)]  # the initial path
        t["finish_seconds"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        written, index, trim_info = trim_passes(ctx, written, fixed=first)
        t["trim_seconds"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        rest, rest_info = rest_passes(ctx, written)
        t["rest_seconds"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        passes, order = nearest_end_order(written + rest)
        tp = ToolPaths.from_passes(passes, "amap", order.index(index[first[0]]) if first else -1)
        t["order_seconds"] = time.perf_counter() - t0
        t["total_seconds"] = sum(t.values())
        t["total_cpu_seconds"] = _cpu() - cpu0
        metrics["amap"] = {k: tp.metrics()[k] for k in KEYS}
        result["amap"] = {
            **{k: round(v, 2) for k, v in t.items()},
            "start_uv": info["start_uv"],
            "start_candidates": info["candidates"],
            "edge_passes": len(edges),
            "written_ahead": ahead,
            "trim": trim_info,
            "rest_passes": rest_info["rest_passes"],
            "rest_rounds": rest_info["rounds"],
            "metrics": metrics["amap"],
            "normal_turn_floor_per_mm": normal_turn_floor(surface, tp.uv, tp.cc, tp.offsets),
        }
    if args.strategy in ("isoplanar", "both"):
        t0 = time.perf_counter()
        beta, _ = best_direction(ctx)
        t_dir = time.perf_counter() - t0
        t0 = time.perf_counter()
        uvs, info = isoplanar_paths(ctx, beta)
        written = written_pieces(ctx, uvs)
        t_pass = time.perf_counter() - t0
        t0 = time.perf_counter()
        written, _, trim_info = trim_passes(ctx, written)
        t_trim = time.perf_counter() - t0
        t0 = time.perf_counter()
        rest, rest_info = rest_passes(ctx, written)
        t_rest = time.perf_counter() - t0
        passes, _ = nearest_end_order(written + rest)
        tp = ToolPaths.from_passes(passes, "isoplanar")
        metrics["isoplanar"] = {k: tp.metrics()[k] for k in KEYS}
        result["isoplanar"] = {
            "direction_seconds": round(t_dir, 2),
            "passes_seconds": round(t_pass, 2),
            "trim_seconds": round(t_trim, 2),
            "rest_seconds": round(t_rest, 2),
            "total_seconds": round(t_dir + t_pass + t_trim + t_rest, 2),
            "beta_deg": info["beta_deg"],
            "edge_passes": info["edge_passes"],
            "trim": trim_info,
            "rest_passes": rest_info["rest_passes"],
            "metrics": metrics["isoplanar"],
            "normal_turn_floor_per_mm": normal_turn_floor(surface, tp.uv, tp.cc, tp.offsets),
        }
    if len(metrics) == 2:
        result["ratio"] = ratios(metrics["amap"], metrics["isoplanar"])
        # the best average-PCR ratio any plan over the A-map plan's ground could reach
        # against this baseline where the lean is small (metrics.normal_turn_floor)
        result["ratio"]["amap_floor_over_isoplanar_pcr"] = (
            result["amap"]["normal_turn_floor_per_mm"] / metrics["isoplanar"]["avg_pcr_per_mm"]
        )
        result["ratio"]["length_floor_over_isoplanar"] = (
            result["strip_length_floor_mm"] / metrics["isoplanar"]["path_length_mm"]
        )
    result["paper_table_1"] = PAPER
    json.dump(result, sys.stdout, indent=2, sort_keys=True)
    sys.stdout.write("\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
