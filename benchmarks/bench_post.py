"""Post-processor timings as JSON: planning + linearisation + formatting, and rs274 -g.

Usage: python benchmarks/bench_post.py [--passes 40] [--points 500] [--tcp]
       python benchmarks/bench_post.py --paths PATHS.json --job JOB [--ref PROGRAM.ngc]

The second form posts a real paths file with the job's scene (link planning
with clearance points, as ``sculptcam post``) and splits the time: reading the
inputs, the clearance points, link planning, the rest of the planning, the
dialect and the APT text. With ``--ref``, whether the program equals that file.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))

from rs274.helpers import INFO, machine  # noqa: E402

from sculptcam.pipeline.post import post_options  # noqa: E402
from sculptcam.postproc.cldata import ClPath  # noqa: E402
from sculptcam.postproc.options import PostOptions  # noqa: E402
from sculptcam.postproc.process import post_process  # noqa: E402
from sculptcam.verify.reader import parse_rs274, run_rs274  # noqa: E402


def wavy(passes: int, points: int) -> tuple[ClPath, np.ndarray]:
    rng = np.random.default_rng(0)
    out = []
    for k in range(passes):
        x = np.linspace(-50.0, 50.0, points)
        if k % 2:
            x = x[::-1]
        y = np.full(points, -40.0 + 80.0 * k / max(passes - 1, 1))
        z = 10.0 + 4.0 * np.sin(x / 11.0) * np.cos(y / 17.0)
        tilt = np.radians(25.0 + 15.0 * np.sin(x / 13.0 + rng.uniform(0, 6.28)))
        az = np.radians(30.0 * k) + x / 40.0
        axes = np.c_[np.sin(tilt) * np.cos(az), np.sin(tilt) * np.sin(az), np.cos(tilt)]
        out.append((np.c_[x, y, z], axes))
    return ClPath.from_passes(out), np.array([[-50.0, -40.0, 6.0], [50.0, 40.0, 14.0]])


def job_case(paths: str, job_file: str, ref: str | None) -> dict:
    """Time `sculptcam post`'s work on a paths file, link planning apart."""
    import sculptcam.postproc.plan as plan
    from sculptcam.job import load_job
    from sculptcam.machine.spec import load_machine
    from sculptcam.pipeline.post import program_info
    from sculptcam.pipeline.setup import job_boxes, job_clearance_points
    from sculptcam.postproc.apt import apt_text
    from sculptcam.postproc.cldata import read_paths
    from sculptcam.postproc.dialects import linuxcnc

    t0 = time.perf_counter()
    job = load_job(job_file)
    m = load_machine(job.machine)
    cl = read_paths(paths, job.cutter)
    box, clear_box = job_boxes(job)
    t1 = time.perf_counter()
    scene = job_clearance_points(job)
    t2 = time.perf_counter()
    links = [0, 0.0]
    plan_link = plan.plan_link

    def timed(*a, **k):
        t = time.perf_counter()
        try:
            return plan_link(*a, **k)
        finally:
            links[0] += 1
            links[1] += time.perf_counter() - t

    plan.plan_link = timed
    try:
        motion = plan.plan_motion(m, cl, post_options(job), box, clear_box, scene)
    finally:
        plan.plan_link = plan_link
    t3 = time.perf_counter()
    info = program_info(job)
    program = linuxcnc(m, motion, info)
    t4 = time.perf_counter()
    apt_text(m, motion, info)
    t5 = time.perf_counter()
    report = {
        "paths": paths,
        "cl_points": int(len(cl.tips)),
        "links": links[0],
        "scene_points": [len(scene.points), len(scene.fine.points) if scene.fine else 0],
        "read_s": round(t1 - t0, 3),
        "clearance_points_s": round(t2 - t1, 3),
        "link_planning_s": round(links[1], 3),
        "plan_rest_s": round(t3 - t2 - links[1], 3),
        "linuxcnc_s": round(t4 - t3, 3),
        "apt_s": round(t5 - t4, 3),
        "total_s": round(t5 - t0, 3),
    }
    if ref:
        report["identical"] = program == Path(ref).read_text()
    return report


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--passes", type=int, default=40)
    ap.add_argument("--points", type=int, default=500)
    ap.add_argument("--tcp", action="store_true")
    ap.add_argument("--tol", type=float, default=0.01)
    ap.add_argument("--paths", help="a paths file to post with --job's scene")
    ap.add_argument("--job", help="the job file for --paths")
    ap.add_argument("--ref", help="a program --paths must reproduce")
    args = ap.parse_args()
    if args.paths:
        if not args.job:
            ap.error("--paths needs --job")
        print(json.dumps(job_case(args.paths, args.job, args.ref), indent=2, sort_keys=True))
        return
    m = machine()
    cl, box = wavy(args.passes, args.points)
    options = PostOptions(tcp=args.tcp, linearize_tol=args.tol)
    t0 = time.perf_counter()
    result = post_process(m, cl, options, box, INFO)
    t_post = time.perf_counter() - t0
    report = {
        "cl_points": int(len(cl.tips)),
        "blocks": result.summary["blocks"],
        "tcp": args.tcp,
        "linearize_tol": args.tol,
        "post_s": round(t_post, 3),
        "cl_points_per_s": round(len(cl.tips) / t_post),
        "blocks_per_s": round(result.summary["blocks"] / t_post),
        "program_bytes": len(result.program),
    }
    if shutil.which("rs274"):
        with tempfile.TemporaryDirectory() as tmp:
            path = Path(tmp) / "bench.ngc"
            path.write_text(result.program)
            t0 = time.perf_counter()
            out = run_rs274(path, m)
            report["rs274_s"] = round(time.perf_counter() - t0, 3)
            t0 = time.perf_counter()
            parse_rs274(out, m, result.motion.part_origin)
            report["parse_rs274_s"] = round(time.perf_counter() - t0, 3)
    print(json.dumps(report, indent=2, sort_keys=True))


if __name__ == "__main__":
    main()
