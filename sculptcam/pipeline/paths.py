"""The paths stage for a job: plan with a strategy (`toolpath.planner`), write
``paths.json``, reuse it when current.

The job's own strategy writes ``DIR/paths.json`` with
``inputs_key = artifacts.stage_keys(job)["paths"]``. A strategy given on the
command line that differs from the job's writes ``DIR/paths.<strategy>.json``
with the key of the job *as if* it named that strategy (so each file is reused
exactly when current, and ``paths.json`` always means the job's own plan).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

from sculptcam.toolpath.paths import ToolPaths, read_paths, write_paths
from sculptcam.toolpath.plan import PlanContext
from sculptcam.toolpath.planner import make_context, plan


def artifact(job, strategy: str | None = None) -> tuple[str, str]:
    """(file name, inputs key) of the paths artifact for ``strategy`` (default: the job's)."""
    from sculptcam.pipeline.artifacts import ARTIFACTS, stage_keys

    strategy = strategy or job.strategy
    if strategy == job.strategy:
        return ARTIFACTS["paths"], stage_keys(job)["paths"]
    other = dataclasses.replace(job, strategy=strategy)
    stem, dot, ext = ARTIFACTS["paths"].rpartition(".")
    return f"{stem}.{strategy}{dot}{ext}", stage_keys(other)["paths"]


def job_context(job, out_dir=None, *, progress=None, workers=None) -> PlanContext:
    """The planning context of the job: its samples and A-map (reused when current,
    computed otherwise), checked accessible. ``workers``: processes the A-map and the
    planner may use (None: every core)."""
    from sculptcam.amap.regions import require_accessible
    from sculptcam.pipeline.amap import amap_for
    from sculptcam.pipeline.artifacts import output_dir
    from sculptcam.pipeline.sample import job_surface, samples_for

    out = output_dir(job, out_dir)
    samples, _ = samples_for(job, out)
    amap, _ = amap_for(job, out, force=False, progress=progress, workers=workers)
    require_accessible(amap, samples)
    return make_context(
        job_surface(job), samples, amap, job.cutter, job.tolerances, workers,
        postures=job.paths.postures,
    )  # fmt: skip


def paths_for(
    job,
    out_dir=None,
    *,
    strategy: str | None = None,
    force: bool = False,
    progress=None,
    context: PlanContext | None = None,
    workers: int | None = None,
    amap_progress=None,
) -> tuple[ToolPaths, bool, Path]:
    """The job's tool paths: reuse the artifact when current, else plan and write it.

    ``context``: the planning context if the caller has it (`job_context` otherwise);
    ``workers``: processes it may use (None: every core; the plan does not depend on it);
    ``progress``: callable(str), the planner's steps; ``amap_progress``: callable(done,
    total), the A-map's points when `job_context` has to compute it.

    Returns
    -------
    (ToolPaths, reused, path)
    """
    from sculptcam.pipeline.artifacts import output_dir, reuse

    strategy = strategy or job.strategy
    name, key = artifact(job, strategy)
    path = output_dir(job, out_dir) / name
    found = None if force else reuse(path, key, read_paths)
    if found is not None:
        return found, True, path
    if context is None:
        context = job_context(job, out_dir, progress=amap_progress, workers=workers)
    ctx = context
    tp = plan(ctx, strategy, progress)
    write_paths(
        path,
        tp,
        cutter=job.cutter.as_dict(),
        tolerances=dataclasses.asdict(job.tolerances),
        inputs_key=key,
    )
    return read_paths(path), False, path
