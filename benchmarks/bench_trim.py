"""Benchmark: trimming the pass ends other passes cut already (`toolpath.trim`).

Prints JSON for the chair seat's written passes (before the rest step) of one
strategy: pieces, entries, blades, seconds simulating the pieces
(`trim.piece_cuts`) and choosing (`trim.choose`), and the reference: a
brute-force greedy with the same rule and order that recomputes every blade's
height from all alive entries for each test; its seconds, the ratio and whether
it made the same choice. Samples and A-map are reused from ``--out`` when current
(computed there otherwise; the A-map takes minutes).

    python benchmarks/bench_trim.py --out /tmp/seat
    python benchmarks/bench_trim.py --out /tmp/seat --strategy amap
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def brute_choose(spans, blade, piece, height, n_blades, limit_h, above, fixed=()):
    """`trim.choose` by brute force: every test recomputes all blades' heights from
    the alive entries (the same greedy order, `trim.peel_ends`)."""
    from sculptcam.toolpath.trim import peel_ends

    base = np.full(n_blades, above)
    np.minimum.at(base, blade, height)
    limit = np.maximum(limit_h, base)

    def droppable(s, alive):
        trial = alive.copy()
        trial[s] = False
        h = np.full(n_blades, above)
        m = trial[piece]
        np.minimum.at(h, blade[m], height[m])
        return bool(np.all(h <= limit))

    return peel_ends(spans, droppable, fixed)


def main(argv=None) -> int:
    from sculptcam.job import load_job
    from sculptcam.pipeline.paths import job_context
    from sculptcam.toolpath import rest, trim
    from sculptcam.toolpath.isoplanar import isoplanar_paths
    from sculptcam.toolpath.plan import written_pieces
    from sculptcam.toolpath.planner import written_amap

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--job", default=str(ROOT / "samples" / "chair_seat" / "job.yaml"))
    ap.add_argument("--out", default="/tmp/sculptcam-bench-paths")
    ap.add_argument("--strategy", choices=["amap", "isoplanar"], default="isoplanar")
    args = ap.parse_args(argv)

    job = load_job(args.job)
    ctx = job_context(job, args.out)
    if args.strategy == "amap":
        passes, fixed, _ = written_amap(ctx)
    else:
        passes, fixed = written_pieces(ctx, isoplanar_paths(ctx)[0]), []
    h = ctx.scallop
    t0 = time.perf_counter()
    spans, blade, piece, height, n = trim.piece_cuts(ctx, passes, h)
    t1 = time.perf_counter()
    alive = trim.choose(spans, blade, piece, height, n, trim.KEEP * h, rest.ABOVE * h, fixed)
    t2 = time.perf_counter()
    ref = brute_choose(spans, blade, piece, height, n, trim.KEEP * h, rest.ABOVE * h, fixed)
    t3 = time.perf_counter()
    result = {
        "job": args.job,
        "strategy": args.strategy,
        "passes": len(passes),
        "pieces": len(spans),
        "entries": int(len(blade)),
        "blades": int(n),
        "pieces_dropped": int((~alive).sum()),
        "piece_cuts_seconds": round(t1 - t0, 3),
        "choose_seconds": round(t2 - t1, 3),
        "brute_choose_seconds": round(t3 - t2, 3),
        "choose_speedup": round((t3 - t2) / max(t2 - t1, 1e-9), 1),
        "same_choice": bool(np.array_equal(alive, ref)),
    }
    json.dump(result, sys.stdout, indent=2, sort_keys=True)
    sys.stdout.write("\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
