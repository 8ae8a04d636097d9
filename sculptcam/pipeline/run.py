"""The whole run in one process: sample → A-map → paths → CL → post → verify.

``run_job(job)`` drives every stage for one or both strategies and writes,
into the output folder, ``samples.npz``, ``amap.npz``, ``paths.json``,
``cl.apt``, ``program.ngc``, ``report.json``, ``report.md`` and the pictures
(`sculptcam.pipeline.pictures`, `sculptcam.verify.plots`). A strategy other than
the job's own gets its name in every file it owns (``paths.isoplanar.json``,
``program.isoplanar.ngc``, ``report.isoplanar.json``, ``remaining.isoplanar.png``,
…), as the paths stage already does, so both plans live side by side and
``report.md`` carries the Table-1 comparison when both have run.

Safety: the program text is verified in memory before it is written. If the
verification finds a gouge beyond 0.005 mm, a collision or an axis-limit
violation, ``program.ngc`` is not written (an older one in the folder is
removed, so no stale program sits next to a report that says "unsafe"), the
report says where, and `UnsafeError` (exit 3) is raised after the report is
written. ``keep_unsafe`` writes the program as ``program.UNSAFE.ngc``.

Reuse: samples, A-map and paths are reused by their stages when current, and
every file the run reused or wrote gets its timestamp refreshed at the end,
upstream first (`artifacts.refresh`), so a Makefile rule around ``run`` is up to
date after it. The post always runs (deterministic, about a second) and the verification is
reused when ``report.json`` is intact (its ``digest``, `report_digest`, matches
its content: an edited report is never trusted), records the same
``inputs_key`` — a hash of the post stage's key, the program text and the
verify settings — and every file it lists is present. ``force`` recomputes
every stage.

Progress: ``progress`` hears one line per stage; ``detail`` (the command line's
`cli.options.Progress`, or any object with its ``bar(label, unit)``,
``steps(label)`` and ``stage(text)``) the long stages' own: the A-map's points,
the planner's and the verification's steps, the post's start. Neither changes
a result.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from sculptcam.errors import SculptcamError, UnsafeError

STAGES = ("sample", "amap", "paths", "cl", "post", "verify")
#: niceness added to the forked picture workers (`_picture_worker`)
PICTURE_NICENESS = 10
UNSAFE_TAG = "UNSAFE"


@dataclass(frozen=True)
class RunResult:
    """What one strategy's run produced.

    strategy : str; report : the report.json mapping; files : names written
    (in the output folder); safe : bool; reused : {stage: bool}
    """

    strategy: str
    report: dict
    files: list
    safe: bool
    reused: dict = field(default_factory=dict)


def names_for(job, strategy: str) -> dict:
    """File names of one strategy's outputs (the job's own strategy: the plain names)."""
    tag = "" if strategy == job.strategy else f".{strategy}"
    return {
        "program": f"program{tag}.ngc",
        "unsafe": f"program{tag}.{UNSAFE_TAG}.ngc",
        "apt": f"cl{tag}.apt",
        "report": f"report{tag}.json",
        "report_md": f"report{tag}.md",
        "report_html": f"report{tag}.html",
        "remaining": f"remaining{tag}.png",
        "paths_png": f"paths{tag}.png",
        "angles": f"angles{tag}.png",
        "amap_png": "amap.png",
        "smap_png": "smap.png",
    }


def verify_key(post_key: str, program: str, settings) -> str:
    """Inputs key of a verification: post key, program text and settings."""
    from sculptcam.job import digest

    text = hashlib.sha256(program.encode("utf-8")).hexdigest()
    return digest("verify/1", post_key, text, dataclasses.asdict(settings))


def _read_json(path: Path):
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError, RecursionError):  # unreadable, or nested too deep
        return None


def report_digest(report: dict) -> str:
    """The seal of a report: sha256 of its JSON text (as `fileio.write_json` writes it)
    without the ``digest`` field. A report is reused only when its ``digest`` is this:
    a hand-edited report (a verdict, a number) no longer matches and is derived again
    from the program instead of being trusted."""
    body = {k: v for k, v in report.items() if k != "digest"}
    return hashlib.sha256(json.dumps(body, indent=2, sort_keys=True).encode("utf-8")).hexdigest()


def _sealed(report) -> bool:
    """Whether ``report`` (a report.json's content, or None) is intact (`report_digest`)."""
    return isinstance(report, dict) and report.get("digest") == report_digest(report)


class _PlanAhead:
    """One strategy's paths planned in a forked process (`run_job`): its artifact is
    written by the same `pipeline.paths.paths_for` call, so the result is the same
    file. Where the worker fails, `wait` returns None and the run plans it itself
    (and reports any error the usual way)."""

    def __init__(self, job, out, strategy, force, context):
        from sculptcam.parallel import Background

        self.strategy = strategy
        self.worker = Background(
            _plan_ahead, job, out, strategy, force, context, what=f"paths: {strategy}"
        )

    def wait(self):
        """Seconds the worker took, or None when it did not write the plan."""
        if not self.worker.forked:
            self.worker.cancel()
            return None
        try:
            return self.worker.result()
        except SculptcamError:  # the run plans it again and reports the error itself
            return None


def _plan_ahead(job, out, strategy, force, context):
    from sculptcam.pipeline.paths import paths_for

    t0 = time.perf_counter()
    paths_for(job, out, strategy=strategy, force=force, context=context)
    return time.perf_counter() - t0


class _Clock:
    def __init__(self, say):
        self.say = say
        self.times = {}

    def stage(self, name, fn):
        t0 = time.perf_counter()
        value, note = fn()
        self.times[name] = time.perf_counter() - t0
        self.say(f"{name}: {note} ({self.times[name]:.1f} s)")
        return value


def _early_pictures(job, out, names, samples, amap, context, tp, write_maps) -> dict:
    """{file name: draw(path)} of one strategy's pictures that need no verification:
    the paths, and (``write_maps``) the A-map and S-map over the surface."""
    from sculptcam.pipeline import pictures

    def paths_png(path):
        pictures.draw_paths(job, path, tp, samples)

    draw = {names["paths_png"]: paths_png}
    if write_maps:
        draw.update(_map_pictures(job, out, names, samples, amap, context))
    return draw


def _map_pictures(job, out, names, samples, amap, context) -> dict:
    """{file name: draw(path)} of the whole surface's A-map (tilt map) and S-map
    (best cutting directions) pictures: they need the samples and the A-map only
    (`pipeline.pictures`)."""
    from sculptcam.pipeline import pictures

    def amap_png(path):
        pictures.draw_tilt_map(job, path, samples, amap)

    def smap_png(path):
        field = context.field if context is not None else None
        pictures.draw_smap_field(job, path, samples, amap, field)

    return {names["amap_png"]: amap_png, names["smap_png"]: smap_png}


def _late_pictures(
    job, names, tp, settings, machine, points, remaining, grid, joints, kind,
    fine_points=None, fine_remaining=None,
):  # fmt: skip
    """{file name: draw(path)} of the pictures of the verification's arrays: the
    remaining height (coarse blades, and the refined ones the report's max
    includes) and the program's A and C."""
    from sculptcam.verify import plots

    def remaining_png(path):
        plots.remaining_map(
            path,
            points,
            remaining,
            grid,
            h=settings.scallop,
            gouge_tol=settings.gouge_tol,
            fine_points=fine_points,
            fine_remaining=fine_remaining,
            title=f"{job.name} ({tp.strategy}): remaining height",
        )

    def angles_png(path):
        plots.angles_picture(
            path,
            np.degrees(joints[:, 3]),
            np.degrees(joints[:, 4]),
            kind == 1,
            a_limits=(machine.axis("A").min, machine.axis("A").max),
            title=f"{job.name} ({tp.strategy})",
        )

    return {names["remaining"]: remaining_png, names["angles"]: angles_png}


def _picture_order(names, write_maps) -> list:
    """The pictures' names in the order report.json lists them."""
    order = [names["remaining"], names["paths_png"], names["angles"]]
    return order + ([names["amap_png"], names["smap_png"]] if write_maps else [])


def _pictures(job, out, names, samples, amap, context, tp, ver, settings, machine, write_maps):
    """Draw every picture of one strategy here; returns the file names.

    The A-map and S-map pictures depend on the samples and A-map only: they are
    drawn when ``write_maps`` (the A-map was recomputed, or a picture is missing)
    and listed whenever they exist.
    """
    draw = _early_pictures(job, out, names, samples, amap, context, tp, write_maps)
    draw.update(
        _late_pictures(
            job,
            names,
            tp,
            settings,
            machine,
            ver.blades.points,
            ver.remaining,
            ver.grid,
            ver.moves.joints,
            ver.moves.kind,
            ver.fine_points,
            ver.fine_remaining,
        )
    )
    files = []
    for name in _picture_order(names, write_maps):
        draw[name](out / name)
        files.append(name)
    return files + _existing_maps(out, names, write_maps)


def _existing_maps(out, names, write_maps) -> list:
    if write_maps:
        return []
    return [n for n in (names["amap_png"], names["smap_png"]) if (out / n).is_file()]


def _picture_worker(staging, early, late, recv, send):
    """Forked: draw ``early`` into ``staging``, then (unless ``late`` is None)
    ``late(*coarse, *fine)`` once the run has sent the verification's coarse arrays
    and then its refined blades (received by a thread meanwhile)."""
    import os
    import threading

    # behind the run's own process on a busy machine: the pictures are needed
    # only at the end, the post and the verification are the critical path
    os.nice(PICTURE_NICENESS)
    got = {}
    reader = None
    if late is not None:
        send.close()  # the run's end: a run that is gone then reads as EOF here

        def receive():
            try:
                coarse = recv.recv()
                got["data"] = coarse + recv.recv()
            except EOFError:
                pass

        reader = threading.Thread(target=receive, daemon=True)
        reader.start()
    for name, draw in early.items():
        draw(staging / name)
    if reader is None:
        return True
    reader.join()
    if "data" not in got:
        raise SculptcamError("pictures: the verification's arrays never arrived")
    for name, draw in late(*got["data"]).items():
        draw(staging / name)
    return True


class _ForkedPictures:
    """One strategy's pictures drawn in a forked worker while the post and the
    verification run here (`_picture_worker`): into a hidden staging folder of
    the output folder, then moved into place by `commit` at the point of the run
    where they are drawn in-process, so a run that fails or withholds leaves the
    same files as one that draws them in-process. The same functions on the same
    arrays draw them."""

    def __init__(self, out, early, late=None):
        import multiprocessing as mp
        import tempfile

        from sculptcam.parallel import Background

        self.staging = Path(tempfile.mkdtemp(prefix=".pictures-", dir=out))
        recv = self.send = None
        if late is not None:  # the verification's arrays travel through a pipe
            recv, self.send = mp.get_context("fork").Pipe(duplex=False)
        self.worker = Background(
            _picture_worker,
            self.staging,
            early,
            late,
            recv,
            self.send,
            what="pictures",
        )
        if recv is not None:
            recv.close()

    def heights(self, blades, remaining, grid, moves):
        """`verify_program`'s ``on_heights``: the coarse arrays of the late pictures."""
        try:
            self.send.send((blades.points, remaining, grid, moves.joints, moves.kind))
        except OSError:  # the worker is gone: commit reports why
            self.send.close()

    def commit(self, out, names, ver=None) -> None:
        """Send the refined blades of ``ver`` (the Verification, when the late pictures
        are drawn here), wait for the worker and move its pictures ``names`` into
        ``out``, in order."""
        import os

        try:
            if self.send is not None and not self.send.closed:
                try:
                    self.send.send((ver.fine_points, ver.fine_remaining))
                except OSError:  # the worker is gone: its result says why
                    pass
                finally:
                    self.send.close()
            self.worker.result()
            for name in names:
                os.replace(self.staging / name, out / name)
        finally:
            self.discard()

    def discard(self) -> None:
        """Stop the worker if it runs and remove the staging folder."""
        import shutil

        self.worker.cancel()
        if self.send is not None and not self.send.closed:
            self.send.close()
        shutil.rmtree(self.staging, ignore_errors=True)


@dataclass
class _Run:
    """What every strategy of one `run_job` shares: the job, the output folder, the
    settings, what was loaded once, and the failures so far."""

    job: object
    out: Path
    settings: object
    machine: object
    boxes: tuple
    surface: object
    tool: object
    samples: object
    amap: object
    clock: _Clock
    say: object
    force: bool
    keep_unsafe: bool
    workers: int | None
    context: object = None
    failures: list = field(default_factory=list)
    detail: object = None


@dataclass
class _Plan:
    """One strategy's paths on their way to a program (`_post_and_verify`).

    ``pictures_ahead``: the `_ForkedPictures` drawing this strategy's pictures
    alongside, or None (drawn here after the verification); ``maps_ahead``: the one
    drawing the A-map and S-map pictures (when ``write_maps``), or None
    (``pictures_ahead`` draws them).
    """

    strategy: str
    names: dict
    keys: dict
    old: object
    tp: object
    cl: object
    paths_path: Path
    write_maps: bool
    reused: dict
    pictures_ahead: object = None
    maps_ahead: object = None


def _post_and_verify(run: _Run, plan: _Plan):
    """One strategy from the post on (`run_job`): its RunResult, or None when the
    post refused (the reason appended to ``run.failures``)."""
    job, out, machine, boxes = run.job, run.out, run.machine, run.boxes
    clock, say = run.clock, run.say
    names, strategy, old, tp, cl = plan.names, plan.strategy, plan.old, plan.tp, plan.cl
    settings, force, keys = run.settings, run.force, plan.keys
    pictures_ahead, maps_ahead, write_maps = plan.pictures_ahead, plan.maps_ahead, plan.write_maps
    from sculptcam.fileio import write_text
    from sculptcam.pipeline.post import post_job
    from sculptcam.pipeline.verify import verify_program
    from sculptcam.verify.report import build_report, motion_figures

    def do_post():
        if run.detail is not None:
            run.detail.stage(
                f"post {strategy}: {cl.passes} passes, {len(cl.tips)} CL points → {machine.name}"
            )
        steps = run.detail.steps(f"post {strategy}") if run.detail is not None else None
        res = post_job(job, machine, cl, boxes, progress=steps)
        write_text(out / names["apt"], res.apt)
        s = res.summary
        return res, f"{s['blocks']} blocks, ~{s['time_min']:.2f} min; wrote {names['apt']}"

    try:
        post = clock.stage("post", do_post)
    except UnsafeError as exc:
        # the post refuses (limits): no program to verify; go on with the next plan
        say(f"post: {strategy}: refused: {exc}")
        (out / names["program"]).unlink(missing_ok=True)  # never leave a stale one
        run.failures.append(f"{strategy}: post-processor refused: {exc}")
        return None
    program = post.program
    vkey = verify_key(keys["post"], program, settings)
    reuse = (
        not force
        and _sealed(old)
        and old.get("inputs_key") == vkey
        and all((out / f).is_file() for f in old.get("pictures", []))
        and all((out / names[k]).is_file() for k in ("report_md", "report_html"))
    )
    if reuse:
        # the files a fresh run would leave: the program, or only on request its unsafe copy
        expected = names["program"] if old.get("safe") else None
        if not old.get("safe") and run.keep_unsafe:
            expected = names["unsafe"]
        reuse = old.get("program") == expected and (
            expected is None
            or (
                (out / expected).is_file()
                and (out / expected).read_text(encoding="utf-8") == program
            )
        )
    if reuse:
        clock.stage("verify", lambda: (None, f"reused {names['report']}"))
        report = old
        safe = bool(old.get("safe"))
        if not safe:
            (out / names["program"]).unlink(missing_ok=True)
        files = [names["apt"], *(names[k] for k in ("report", "report_md", "report_html"))]
        files += old.get("pictures", [])
        if old.get("program"):
            files.append(old["program"])
        return RunResult(strategy, report, files, safe, {**plan.reused, "verify": True})

    def do_verify():
        v = verify_program(
            job,
            program,
            settings=settings,
            machine=machine,
            progress=None if run.detail is None else run.detail.steps(f"verify {strategy}"),
            surface=run.surface,
            tool=run.tool,
            on_heights=pictures_ahead.heights if pictures_ahead is not None else None,
            workers=run.workers,
        )
        r = v.report
        verdict = "SAFE" if v.safe else "UNSAFE"
        if not r.get("simulated", True):  # a block beyond the limits: nothing was cut
            return v, (
                f"{verdict}: {r['axis_limit_violations']} limit violations "
                f"({r.get('skipped', 'cut simulation skipped')})"
            )
        note = (
            f"{verdict}: scallop max {r['max_scallop_mm']:.4f} mm, "
            f"gouge max {r['max_gouge_mm']:.4f} mm, {r['collisions']} collisions, "
            f"{r['axis_limit_violations']} limit violations; {r['blades']} blades, "
            f"{r['poses']} poses"
        )
        return v, note

    ver = clock.stage("verify", do_verify)
    t0 = time.perf_counter()
    if maps_ahead is not None:
        maps_ahead.commit(out, [names["amap_png"], names["smap_png"]])
    draw_maps = write_maps and maps_ahead is None  # drawn by this strategy's pictures
    if pictures_ahead is not None:
        order = _picture_order(names, draw_maps)
        pictures_ahead.commit(out, order, ver)
        pictures = order + _existing_maps(out, names, draw_maps)
    else:
        pictures = _pictures(
            job,
            out,
            names,
            run.samples,
            run.amap,
            run.context,
            tp,
            ver,
            settings,
            machine,
            draw_maps,
        )
    clock.times["pictures"] = time.perf_counter() - t0
    files = [names["apt"], *pictures]
    stale = out / names["program"]
    if ver.safe:
        write_text(stale, program)
        (out / names["unsafe"]).unlink(missing_ok=True)
        written = names["program"]
    else:
        stale.unlink(missing_ok=True)
        written = None
        if run.keep_unsafe:
            write_text(out / names["unsafe"], program)
            written = names["unsafe"]
    if written:
        files.append(written)
    report = build_report(
        ver.report,
        job_name=job.name,
        strategy=strategy,
        program=written,
        path_metrics=tp.metrics(),
        stage_times=clock.times,
        inputs_key=vkey,
        pictures=pictures,
        motion=motion_figures(post.summary),
    )
    report["paths_file"] = plan.paths_path.name
    report["paths_key"] = keys["paths"]
    return RunResult(strategy, report, files, ver.safe, {**plan.reused, "verify": False})


def run_job(
    job,
    out_dir=None,
    *,
    strategies=None,
    force: bool = False,
    keep_unsafe: bool = False,
    progress=None,
    settings=None,
    workers: int | None = None,
    detail=None,
) -> list[RunResult]:
    """Run every stage for the job and write all outputs (module docstring).

    Parameters
    ----------
    job : Job
    out_dir : output folder (default: the job's ``output``)
    strategies : list of 'amap' | 'isoplanar' (default: the job's own)
    force : recompute every stage
    keep_unsafe : write an unsafe program as ``program.UNSAFE.ngc``
    progress : callable(str), one line per stage
    detail : the long stages' progress (module docstring), or None
    settings : VerifySettings, default from the job
    workers : int or None, processes the stages may use (None: every core); the
        outputs do not depend on it

    Returns
    -------
    list of RunResult, one per strategy

    Raises
    ------
    UnsafeError
        After writing the reports, when a strategy's program is unsafe (or its
        points are inaccessible); its ``results`` attribute then holds the list of
        RunResult of the strategies that were verified.
    """
    from sculptcam.amap.regions import require_accessible
    from sculptcam.machine.spec import load_machine
    from sculptcam.parallel import can_fork
    from sculptcam.pipeline.amap import amap_for
    from sculptcam.pipeline.artifacts import ARTIFACTS, is_current, output_dir, refresh, stage_keys
    from sculptcam.pipeline.paths import artifact, paths_for
    from sculptcam.pipeline.sample import job_surface, samples_for
    from sculptcam.pipeline.setup import job_boxes, job_tool
    from sculptcam.pipeline.verify import verify_settings
    from sculptcam.postproc.cldata import ClPath
    from sculptcam.toolpath.planner import STRATEGIES, make_context
    from sculptcam.verify.report import write_report

    say = progress or (lambda _m: None)
    strategies = list(strategies or [job.strategy])
    for s in strategies:
        if s not in STRATEGIES:
            raise SculptcamError(f"unknown strategy {s!r} (expected {', '.join(STRATEGIES)})")
    out = output_dir(job, out_dir)
    out.mkdir(parents=True, exist_ok=True)
    settings = settings or verify_settings(job)
    machine = load_machine(job.machine)
    clock = _Clock(say)
    reused = {}
    boxes = job_boxes(job)
    surface = job_surface(job)  # loaded once: the planning context and verify use it
    tool = job_tool(job, boxes[1])

    def do_samples():
        s, r = samples_for(job, out, force=force)
        reused["sample"] = r
        return s, f"{'reused' if r else 'wrote'} samples.npz ({s.m} points, grid {s.shape})"

    samples = clock.stage("sample", do_samples)

    def do_amap():
        bar = None if detail is None else detail.bar("amap", "points")
        a, r = amap_for(job, out, force=force, progress=bar, surface=surface, workers=workers)
        reused["amap"] = r
        return a, f"{'reused' if r else 'wrote'} amap.npz ({a.m} points)"

    amap = clock.stage("amap", do_amap)
    require_accessible(amap, samples)
    base_times = dict(clock.times)
    first = names_for(job, job.strategy)
    maps = not reused["amap"] or not all(
        (out / first[n]).is_file() for n in ("amap_png", "smap_png")
    )

    results = []
    run = _Run(
        job, out, settings, machine, boxes, surface, tool, samples, amap, clock, say, force,
        keep_unsafe, workers, detail=detail,
    )  # fmt: skip
    context = None
    # plans still to make: with two, the second is planned in a second process
    # while this one plans the first (much of the paths stage is one process)
    artifacts = {s: artifact(job, s) for s in strategies}
    todo = [s for s, (name, key) in artifacts.items() if force or not is_current(out / name, key)]
    ahead = None
    paths_files = []  # of the strategies verified, in order
    if todo:  # the planning context (made once; the S-map picture reads its posture field)
        context = make_context(
            surface, samples, amap, job.cutter, job.tolerances, workers,
            postures=job.paths.postures,
        )  # fmt: skip
        run.context = context
    # the A-map and S-map pictures need only the samples and the A-map: drawn
    # alongside from here on (the paths stage has long stretches on one core)
    maps_ahead = None
    if maps and can_fork(workers):
        maps_ahead = _ForkedPictures(out, _map_pictures(job, out, first, samples, amap, context))
    if len(todo) >= 2 and can_fork(workers):
        ahead = _PlanAhead(job, out, todo[1], force, context)

    try:
        for n_strategy, strategy in enumerate(strategies):
            clock.times = dict(base_times)
            names = names_for(job, strategy)
            run_reused = {k: v for k, v in reused.items()}

            def do_paths(strategy=strategy, run_reused=run_reused):
                force_here, note = force, ""
                if ahead is not None and strategy == ahead.strategy:
                    seconds = ahead.wait()
                    if seconds is not None:  # planned and written by the second process
                        force_here, note = False, f", planned alongside in {seconds:.1f} s"
                # (context is None only when every plan was current; `paths_for`
                # makes its own if a file changed since)
                steps = None if detail is None or note else detail.steps(f"paths {strategy}")
                tp, r, path = paths_for(
                    job, out, strategy=strategy, force=force_here, context=context,
                    workers=workers, progress=steps,
                )  # fmt: skip
                run_reused["paths"] = r and not note
                verb = "reused" if r and not note else "wrote"
                return (tp, path), f"{verb} {path.name} ({tp.passes} passes{note})"

            tp, paths_path = clock.stage("paths", do_paths)

            def do_cl(tp=tp):
                passes = [
                    (tp.cl[tp.pass_slice(k)], tp.axes[tp.pass_slice(k)]) for k in range(tp.passes)
                ]
                cl = ClPath.from_passes(passes)
                return cl, f"{cl.passes} passes, {len(cl.tips)} CL points"

            cl = clock.stage("cl", do_cl)
            keys = stage_keys(dataclasses.replace(job, strategy=strategy))
            write_maps = maps and not n_strategy
            old = _read_json(out / names["report"])
            # the pictures that need no verification are drawn alongside the post and
            # the verification (unless this strategy's report is likely to be reused)
            maps_here = maps_ahead if write_maps else None
            pictures_ahead = None
            if can_fork(workers) and not (
                not force
                and isinstance(old, dict)
                and old.get("paths_key") == keys["paths"]
                and all((out / f).is_file() for f in old.get("pictures", []))
            ):
                pictures_ahead = _ForkedPictures(
                    out,
                    _early_pictures(
                        job,
                        out,
                        names,
                        samples,
                        amap,
                        context,
                        tp,
                        write_maps and maps_here is None,
                    ),
                    functools.partial(_late_pictures, job, names, tp, settings, machine),
                )
            try:
                plan = _Plan(
                    strategy, names, keys, old, tp, cl, paths_path, write_maps, run_reused,
                    pictures_ahead, maps_here,
                )  # fmt: skip
                result = _post_and_verify(run, plan)
            finally:
                # whatever was not committed is dropped: nothing left behind
                for worker in (pictures_ahead, maps_here):
                    if worker is not None:
                        worker.discard()
            if result is not None:
                results.append(result)
                paths_files.append(paths_path)
    finally:
        if maps_ahead is not None:
            maps_ahead.discard()  # a no-op once committed

    # reports (with the Table-1 comparison when another strategy's current report exists)
    for res in results:
        names = names_for(job, res.strategy)
        others = {}
        for other in STRATEGIES:
            if other == res.strategy:
                continue
            found = next((r.report for r in results if r.strategy == other), None)
            if found is None:
                cand = _read_json(out / names_for(job, other)["report"])
                if _sealed(cand) and cand.get("paths_key") == artifact(job, other)[1]:
                    found = cand
            if found is not None:
                others[other] = found
        res.report["digest"] = report_digest(res.report)
        write_report(
            out, res.report, json_name=names["report"], md_name=names["report_md"], others=others
        )
        if names["report"] not in res.files:
            res.files.extend([names["report"], names["report_md"], names["report_html"]])
    upstream = [out / ARTIFACTS["samples"], out / ARTIFACTS["amap"], *paths_files]
    refresh(*upstream, *(out / f for r in results for f in sorted(r.files)))
    unsafe = [r for r in results if not r.safe]
    if unsafe or run.failures:
        lines = [
            f"{r.strategy}: program not written"
            + (f" (kept as {r.report['program']})" if r.report.get("program") else "")
            + ": "
            + "; ".join(r.report.get("problems", []))
            + f" — see {names_for(job, r.strategy)['report_md']}"
            for r in unsafe
        ]
        error = UnsafeError(" | ".join(run.failures + lines))
        error.results = results
        raise error
    return results
