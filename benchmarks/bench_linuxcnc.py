"""LinuxCNC in the loop: run posted programs on the real xyzac-trt simulator, as JSON.

Usage:
  python benchmarks/bench_linuxcnc.py --program out/program.ngc [--program P2.ngc ...]
      [--machine configs/machines/xyzac-trt.yaml] [--job JOB.yaml | --tool-length MM]
      [--lines A:B [--lines A:B ...]] [--repeat N] [--timeout S] [--keep]

For every program (or its slice ``--lines A:B``, one per program or one for
all), writes a temporary headless LinuxCNC configuration (the sample
``xyzac-trt.ini`` with the machine file's limits and velocities, tool T1 of
the given length), runs ``linuxcnc`` with ``benchmarks/linuxcnc/display.py``
as its only UI, and reports: completion, every error-channel message (with
its line, mapped back to the original program), the controller's machine
time (servo-thread time) against the program's own estimate and against the
planner time model (``sculptcam.machine.timing``, run with the written
configuration's limits), and tracking:
polled tool tip (part frame) to the commanded CL polyline, polled tool axis
to the commanded axis (p50 / p99 / max). One JSON object on stdout, progress
on stderr. LinuxCNC runs one instance per machine: runs are sequential.

Tool length (the tool table's T1 length): ``--tool-length``, else the
program's ``(tool length: T1 N mm ...)`` header line, else the job's cutter
length plus holder stack or ``post.tool_length`` (``--job``). See
``benchmarks/linuxcnc/README.md`` for the environment LinuxCNC needs.
"""

from __future__ import annotations

import argparse
import json
import re
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "benchmarks" / "linuxcnc"))

import lcnc  # noqa: E402


def log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def parse_lines(spec: str) -> tuple[int, int]:
    m = re.fullmatch(r"\s*(\d+)\s*:\s*(\d+)\s*", spec)
    if not m:
        raise argparse.ArgumentTypeError(f"--lines {spec!r}: expected A:B (1-based, inclusive)")
    a, b = int(m.group(1)), int(m.group(2))
    if a > b:
        raise argparse.ArgumentTypeError(f"--lines {spec!r}: A must be <= B")
    return a, b


def tool_from(args, prog_path: Path) -> tuple[float, float, str]:
    """(length, diameter, source) of T1."""
    dia = args.tool_diameter
    if args.job:
        import yaml

        job = yaml.safe_load(Path(args.job).read_text())
        cut = job.get("cutter", {})
        if dia is None and "radius" in cut:
            dia = 2.0 * float(cut["radius"])
    if args.tool_length is not None:
        return args.tool_length, dia or 0.0, "--tool-length"
    text = prog_path.read_text(errors="replace")[:4000]
    m = re.search(r"\(tool length: T\d+ ([\d.]+) mm", text)
    d = re.search(r"\bD([\d.]+)\b", text)
    if dia is None and d:
        dia = float(d.group(1))
    if m:
        return float(m.group(1)), dia or 0.0, f"{prog_path.name}: 'tool length' header"
    if args.job:
        post = job.get("post") or {}
        if post.get("tool_length") is not None:
            return float(post["tool_length"]), dia or 0.0, f"{args.job}: post.tool_length"
        if "length" in cut:
            total = float(cut["length"]) + sum(float(h["length"]) for h in cut.get("holder", []))
            return total, dia or 0.0, f"{args.job}: cutter length + holder"
    raise SystemExit(f"{prog_path}: no tool length: give --tool-length or --job")


def model_limits(settings: dict) -> dict:
    """The limits of a written configuration (``Config.settings``), JSON-ready."""
    axes = settings["axes"]
    return {
        "velocity": [axes[ax]["max_velocity"] for ax in lcnc.AXES],
        "acceleration": [axes[ax]["max_acceleration"] for ax in lcnc.AXES],
        "linear_velocity": settings["traj"]["MAX_LINEAR_VELOCITY"],
        "cycle_time": settings["servo_period_ns"] * 1e-9,
        # the stand-still at a kinematics switch: two task cycles (measured, docs/machines.md)
        "sync_pause": 2.0 * settings["task_cycle_time_s"],
    }


def model_time(blocks: list[lcnc.Block], limits: dict, tolerance: float | None) -> dict:
    """The planner model's seconds for blocks (program coordinates, as the planner sees them)."""
    import numpy as np

    from sculptcam.machine.timing import Limits, program_time

    if not blocks:
        return {"total_s": 0.0, "feed_s": 0.0, "rapid_s": 0.0}
    lim = Limits(
        np.asarray(limits["velocity"], float),
        np.asarray(limits["acceleration"], float),
        float(limits["linear_velocity"]),
        float(limits["cycle_time"]),
        sync_pause=float(limits.get("sync_pause", 0.02)),
    )
    rapid = np.array([bl.motion == 0 for bl in blocks])
    tcp = np.array([bl.tcp for bl in blocks])
    t = program_time(
        np.array([bl.start for bl in blocks]),
        np.array([bl.end for bl in blocks]),
        rapid,
        np.array([bl.inverse_time for bl in blocks]),
        np.array([bl.feed if bl.feed is not None else np.nan for bl in blocks]),
        lim,
        tolerance,
        stop_after=np.r_[tcp[1:] != tcp[:-1], False],  # M428 / M429 wait for motion to end
    )
    return {
        "total_s": t.total,
        "feed_s": float(t.seconds[~rapid].sum()),
        "rapid_s": float(t.seconds[rapid].sum()),
    }


def estimate(
    prog_path: Path, prog: lcnc.Program, machine: dict, a: int, b: int, limits: dict
) -> dict:
    """The program's own time statements, the nominal and the model time of lines a..b."""
    blocks = [bl for bl in prog.blocks if a <= bl.line <= b]
    out = {
        "program_comments": prog.time_comments,
        "nominal_lines": lcnc.nominal_time(blocks, machine),
        "nominal_whole_program": lcnc.nominal_time(prog.blocks, machine),
        "model_blend_tolerance_mm": prog.blend_tolerance,
        "model_limits": limits,
        "model_lines": model_time(blocks, limits, prog.blend_tolerance),
        "model_whole_program": model_time(prog.blocks, limits, prog.blend_tolerance),
    }
    rep = prog_path.with_name(
        "report" + prog_path.name[len("program") : -len(".ngc")] + ".json"
        if prog_path.name.startswith("program")
        else "report.json"
    )
    if rep.exists():
        try:
            r = json.loads(rep.read_text())
            out["report_json"] = {
                "file": str(rep),
                **{
                    k: r[k]
                    for k in ("machining_time_min", "cutting_time_min", "rapid_time_min")
                    if k in r
                },
            }
        except (OSError, json.JSONDecodeError):
            pass
    return out


def one_run(args, machine: dict, prog_path: Path, lines: tuple[int, int] | None, rep: int) -> dict:
    prog = lcnc.parse_program(prog_path, machine)
    length, dia, src = tool_from(args, prog_path)
    work = Path(tempfile.mkdtemp(prefix="lcnc_bench_"))
    try:
        cfg = lcnc.write_config(
            work / "config",
            machine,
            tool_length=length,
            tool_diameter=dia,
            accel_scale=args.accel_scale,
        )
        if lines:
            a, b = lines
            b = min(b, len(prog.lines))
            run_path = work / f"slice_{a}_{b}.ngc"
            sl = lcnc.slice_program(prog, a, b, machine, run_path)
            line_map = sl["line_map"]
        else:
            a, b = 1, len(prog.lines)
            run_path = work / prog_path.name
            shutil.copy(prog_path, run_path)
            line_map = None
        (work / "run.json").write_text(
            json.dumps(
                {
                    "program": str(prog_path.resolve()),
                    "run_program": str(run_path),
                    "lines": [a, b],
                    "line_map": line_map,
                    "tool_length": length,
                    "machine": str(args.machine.resolve()),
                    "model_limits": model_limits(cfg.settings),
                }
            )
        )
        log(f"run: {prog_path.name} lines {a}:{b}, T1 length {length} mm ({src}), repeat {rep}")
        t0 = time.monotonic()
        rr = lcnc.run_linuxcnc(
            cfg, run_path, timeout=args.timeout, keep=args.keep, log=log, poll=args.poll
        )
        log(f"run: linuxcnc exit {rr.returncode} after {time.monotonic() - t0:.1f} s")
        run_prog = lcnc.parse_program(run_path, machine)
        res = lcnc.analyse(rr.records, run_prog, machine, line_map, _passes(args.paths))
        for e in res["errors"]:
            ol = e.get("original_line")
            if ol:
                e["original_text"] = prog.lines[ol - 1].strip()
            elif e.get("line"):
                e["slice_text"] = run_prog.lines[e["line"] - 1].strip()
        res.pop("events", None)
        out = {
            "program": str(prog_path),
            "lines": [a, b],
            "repeat": rep,
            "tool_length_mm": length,
            "tool_length_source": src,
            "tool_diameter_mm": dia,
            "accel_scale": args.accel_scale,
            "kind": "tcp" if any(bl.tcp for bl in prog.blocks) else "identity",
            "linuxcnc_exit": rr.returncode,
            "hard_timeout": rr.timed_out,
            "wall_s": rr.wall_s,
            "leftover_pids_killed": rr.killed,
            "estimate": estimate(prog_path, prog, machine, a, b, model_limits(cfg.settings)),
            "offline_limit_check": lcnc.limit_check(run_prog, machine, length),
            **res,
        }
        out.update(_ratios(out.get("time", {}), out["estimate"]))
        if not rr.records:
            out["linuxcnc_stdout"] = rr.stdout[-4000:]
            out["linuxcnc_stderr"] = rr.stderr[-4000:]
        if args.keep:
            out["workdir"] = str(work)
        return out
    finally:
        if not args.keep:
            shutil.rmtree(work, ignore_errors=True)


def _passes(path):
    """The ``passes`` of a paths file, or None."""
    return json.loads(Path(path).read_text())["passes"] if path else None


def _exact_stops(prog: lcnc.Program) -> set[int]:
    """Lines (1-based) of the blocks written under G61 / G61.1 (they end in a stop)."""
    out, exact = set(), False
    for i, raw in enumerate(prog.lines, start=1):
        for m in re.finditer(r"G6([14])(\.1)?(?![0-9])", lcnc._strip(raw).replace(" ", "")):
            exact = m.group(1) == "1"
        if exact:
            out.add(i)
    return out


def corner_check(prog: lcnc.Program, machine: dict, machine_file, states: dict) -> dict:
    """The controller's axis deviation at each blended TCP corner against `tcp.blend_deviation`.

    Runs are the program's consecutive TCP feed blocks, after the first when that
    one stops (the approach); a corner is the end of a block not written under G61
    with a block after it. Measured: the largest angle between a polled axis and
    the commanded one (A, C interpolated at the tip's nearest commanded point)
    over the polls nearest that corner (the commanded segment's nearer end).
    Computed: `blend_deviation` for the next block ending in a blend or a stop
    (inf, counted apart, where a block does not move the tip as written).
    """
    from sculptcam.machine.spec import load_machine
    from sculptcam.postproc.tcp import blend_deviation

    m = load_machine(machine_file)
    stops = _exact_stops(prog)
    computed: dict[int, float] = {}
    run: list[lcnc.Block] = []

    def flush(blocks):
        if blocks and blocks[0].line in stops:
            blocks = blocks[1:]
        if len(blocks) < 2:
            return
        ends = np.array([b.end for b in blocks])
        tips = np.r_[blocks[0].start[None, :3], ends[:, :3]] + prog.g54[:3] - prog.part_origin
        ac = np.radians(np.r_[blocks[0].start[None, 3:], ends[:, 3:]])
        tol = prog.blend_tolerance or 0.0
        axis, _ = blend_deviation(m, tips, np.c_[tips, ac], blocks[0].feed, tol)
        for i in range(len(blocks) - 1):
            if blocks[i].line not in stops:
                computed[blocks[i].line] = float(axis[i + 1, int(blocks[i + 1].line in stops)])

    for bl in prog.blocks:
        if bl.tcp and bl.motion == 1 and not bl.inverse_time:
            run.append(bl)
        else:
            flush(run)
            run = []
    flush(run)
    polys = lcnc.commanded_path(prog, machine, feed_only=True)
    P0, P1, AC0, AC1, LN = lcnc._segments(polys)
    seg, t, _ = lcnc.nearest_segments(states["tips"], P0, P1, 0.1)
    ac = AC0[seg] + t[:, None] * (AC1[seg] - AC0[seg])
    cos = np.einsum("ij,ij->i", lcnc.tool_axis(ac[:, 0], ac[:, 1]), states["axes"])
    ang = np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))
    corner = np.where(t > 0.5, LN[seg], LN[np.maximum(seg - 1, 0)])
    measured: dict[int, float] = {}
    for line, a in zip(corner.tolist(), ang.tolist(), strict=True):
        if line in computed:
            measured[line] = max(measured.get(line, 0.0), a)
    keys = sorted(measured)
    if not keys:
        return {"corners": 0}
    meas = np.array([measured[k] for k in keys])
    comp = np.array([computed[k] for k in keys])
    big = comp > 0.01
    ratio = meas[big] / comp[big]
    worst = int(np.argmax(meas))
    return {
        "corners": len(keys),
        "measured_max_deg": float(meas.max()),
        "computed_at_measured_max_deg": float(comp[worst]),
        "worst_line": keys[worst],
        "computed_max_deg": float(comp[np.isfinite(comp)].max(initial=0.0)),
        "turns_on_the_spot": int((~np.isfinite(comp)).sum()),
        "measured_over_computed": {
            "corners": int(big.sum()),
            "p50": float(np.percentile(ratio, 50)) if big.any() else None,
            "p99": float(np.percentile(ratio, 99)) if big.any() else None,
            "max": float(ratio.max()) if big.any() else None,
        },
    }


def reanalyse(work: Path, paths=None, corners: bool = False) -> dict:
    """Analyse a kept run folder again (``--keep``; ``run.json`` + ``config/display.jsonl``)."""
    info = json.loads((work / "run.json").read_text())
    machine = lcnc.load_machine(info["machine"])
    prog = lcnc.parse_program(info["program"], machine)
    run_prog = lcnc.parse_program(info["run_program"], machine)
    lm = {int(k): v for k, v in (info["line_map"] or {}).items()} or None
    states: dict = {}
    res = lcnc.analyse(
        lcnc.read_log(work / "config" / "display.jsonl"),
        run_prog,
        machine,
        lm,
        _passes(paths),
        states,
    )
    res.pop("events", None)
    if corners and states:
        res["corners"] = corner_check(run_prog, machine, info["machine"], states)
    a, b = info["lines"]
    limits = info.get("model_limits")
    if limits is None:  # a folder kept before the limits were stored: the config as now
        cfg = lcnc.write_config(tempfile.mkdtemp(prefix="lcnc_cfginfo_"), machine, 0.0)
        shutil.rmtree(cfg.workdir, ignore_errors=True)
        limits = model_limits(cfg.settings)
    est = estimate(Path(info["program"]), prog, machine, a, b, limits)
    out = {"workdir": str(work), **info, "line_map": None, "estimate": est, **res}
    out.update(_ratios(res.get("time", {}), est))
    return out


def _ratios(t: dict, est: dict) -> dict:
    """Controller time over the nominal and over the model estimate of the same lines."""
    ctrl = t.get("servo_slice_lines_s") or t.get("servo_motion_s")
    out = {}
    for key, name in (("nominal_lines", "nominal"), ("model_lines", "model")):
        value = est[key]["total_s"]
        if ctrl and value:
            out[f"controller_over_{name}"] = ctrl / value
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--program", action="append", type=Path, help="G-code file")
    ap.add_argument("--reanalyse", type=Path, nargs="+", help="kept run folders (--keep)")
    ap.add_argument("--machine", type=Path, default=ROOT / "configs/machines/xyzac-trt.yaml")
    ap.add_argument("--job", type=Path, help="job YAML: T1 length = cutter + holder")
    ap.add_argument(
        "--paths",
        type=Path,
        help="the programs' paths file: also track the tip along the surface normal",
    )
    ap.add_argument("--tool-length", type=float, help="T1 length in the tool table, mm")
    ap.add_argument("--tool-diameter", type=float, help="T1 diameter, mm (default 2 x radius)")
    ap.add_argument(
        "--lines", action="append", type=parse_lines, help="A:B, one for all or one per program"
    )
    ap.add_argument(
        "--passes",
        action="append",
        type=parse_lines,
        help="I:J, passes I..J (the '(pass N' comments) as a line slice",
    )
    ap.add_argument("--repeat", type=int, default=1, help="run each program N times")
    ap.add_argument("--timeout", type=float, default=600.0, help="seconds per run")
    ap.add_argument(
        "--poll",
        type=float,
        default=0.005,
        help="display poll interval, s (stat updates every 10 ms task cycle)",
    )
    ap.add_argument(
        "--accel-scale",
        type=float,
        default=1.0,
        help="multiply every acceleration (experiment: is the time acceleration-bound?)",
    )
    ap.add_argument("--keep", action="store_true", help="keep the temporary folders")
    ap.add_argument(
        "--corners",
        action="store_true",
        help="with --reanalyse: each blended TCP corner's axis deviation against "
        "sculptcam.postproc.tcp.blend_deviation",
    )
    args = ap.parse_args(argv)
    if args.reanalyse:
        out = [reanalyse(w, args.paths, args.corners) for w in args.reanalyse]
        json.dump({"reanalysed": out}, sys.stdout, indent=1)
        print()
        return 0
    if not args.program:
        ap.error("--program is required")
    if args.passes and args.lines:
        ap.error("give --lines or --passes, not both")
    if args.passes:
        args.lines = []
        progs = args.program if len(args.passes) > 1 else args.program[:1] * len(args.passes)
        for p, (i, j) in zip(progs, args.passes, strict=True):
            starts = lcnc.pass_starts(lcnc.parse_program(p))
            if j >= len(starts):
                ap.error(f"--passes {i}:{j}: {p} has {len(starts)} passes")
            end = starts[j + 1] - 1 if j + 1 < len(starts) else len(lcnc.parse_program(p).lines)
            args.lines.append((starts[i], end))
    lines = args.lines or [None]
    if len(lines) == 1:
        lines = lines * len(args.program)
    if len(lines) != len(args.program):
        ap.error(f"--lines given {len(args.lines)} times for {len(args.program)} programs")
    machine = lcnc.load_machine(args.machine)
    cfg_info = lcnc.write_config(
        tempfile.mkdtemp(prefix="lcnc_cfginfo_"), machine, 0.0, accel_scale=args.accel_scale
    )
    shutil.rmtree(cfg_info.workdir, ignore_errors=True)
    runs = []
    for p, ln in zip(args.program, lines, strict=True):
        for k in range(args.repeat):
            runs.append(one_run(args, machine, p, ln, k))
    out = {
        "benchmark": "linuxcnc",
        "linuxcnc": _version(),
        "machine": str(args.machine),
        "config": {k: v for k, v in cfg_info.settings.items() if k != "tool"},
        "runs": runs,
    }
    json.dump(out, sys.stdout, indent=1)
    print()
    return 0


def _version() -> str | None:
    import subprocess

    try:
        r = subprocess.run(
            ["dpkg-query", "-W", "-f", "${Version}", "linuxcnc-uspace"],
            capture_output=True,
            text=True,
            timeout=10,
        )
        return r.stdout.strip() or None
    except (OSError, subprocess.TimeoutExpired):
        return None


if __name__ == "__main__":
    sys.exit(main())
