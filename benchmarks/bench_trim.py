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
    """`trim.choose` by brute force: every test recomputes all blades' heights."""
    base = np.full(n_blades, above)
    np.minimum.at(base, blade, height)
    limit = np.maximum(limit_h, base)
    alive = np.ones(len(spans), dtype=bool)

    def droppable(s):
        trial = alive.copy()
        trial[s] = False
        h = np.full(n_blades, above)
        m = trial[piece]
        np.minimum.at(h, blade[m], height[m])
        return bool(np.all(h <= limit))

    by_pass: dict[int, list[int]] = {}
    for s, (i, _, _) in enumerate(spans):
        by_pass.setdefault(i, []).append(s)
    changed = True
    while changed:
        changed = False
        for i, own in by_pass.items():
            if i in fixed:
                continue
            for end in (0, -1):
                live = [s for s in own if alive[s]]
                while live and droppable(live[end]):
                    alive[live[end]] = False
                    live.pop(end)
                    changed = True
    return alive


def main(argv=None) -> int:
    from sculptcam.job import load_job
    from sculptcam.toolpath import rest, trim
    from sculptcam.toolpath.adjacent import Coverage, both_sides, edge_passes
    from sculptcam.toolpath.initial import initial_path
    from sculptcam.toolpath.isoplanar import isoplanar_paths
    from sculptcam.toolpath.plan import written_pieces
    from sculptcam.toolpath.stage import job_context

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--job", default=str(ROOT / "samples" / "chair_seat" / "job.yaml"))
    ap.add_argument("--out", default="/tmp/sculptcam-bench-paths")
    ap.add_argument("--strategy", choices=["amap", "isoplanar"], default="isoplanar")
    args = ap.parse_args(argv)

    job = load_job(args.job)
    ctx = job_context(job, args.out)
    fixed: list[int] = []
    if args.strategy == "amap":
        uv0, _ = initial_path(ctx)
        cov = Coverage()
        cov.add(ctx, uv0, 0)
        right, left = both_sides(ctx, uv0, cov, 0)
        ordered = [uv for _, uv in reversed(left)] + [uv0] + [uv for _, uv in right]
        ordered = ordered + edge_passes(ctx, ordered)
        passes, owner = written_pieces(ctx, ordered, owners=True)
        fixed = [k for k, i in enumerate(owner) if i == len(left)]
    else:
        uvs, _ = isoplanar_paths(ctx)
        passes = written_pieces(ctx, uvs)
    h = rest.job_scallop(ctx)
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
