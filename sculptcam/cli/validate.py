"""`sculptcam validate`: check a job and every file it names, computing nothing."""

from __future__ import annotations

import click

from sculptcam.cli.options import echo_json, job_argument, json_option, quiet_option


@click.command("validate")
@job_argument
@json_option
@quiet_option
def command(job_file, as_json, quiet):
    """Check a job file and the surface, obstacle and machine files it names.

    Also checks what every command would refuse before computing: the memory
    the job's grids need (compute.memory_limit_gb), the obstacle meshes' sample
    counts, and that the output folder can be written (nothing is created).
    Exits 0 and prints "ok" when everything reads; otherwise one line naming the
    file and field, exit code 2. A sampling grid too coarse for the surface's
    curvature is named on stderr with the spacing it needs (docs/toolpaths.md,
    "Sampling"); the exit code does not change.

    Example: sculptcam validate samples/chair_seat/job.yaml
    """
    from sculptcam.cli.paths import warn_sampling
    from sculptcam.fileio import check_folder
    from sculptcam.geometry.scene import check_obstacle_size, load_obstacle, obstacle_spacing
    from sculptcam.job import load_job
    from sculptcam.machine.spec import load_machine
    from sculptcam.pipeline.sample import job_surface, sample_job

    job = load_job(job_file)
    surface = job_surface(job)
    meshes = [load_obstacle(p) for p in job.obstacles]
    spacing = obstacle_spacing(job.cutter.radius, job.cutter.length, job.amap.lambda_step)
    for path, mesh in zip(job.obstacles, meshes, strict=True):
        check_obstacle_size(mesh, spacing, path)
    machine = load_machine(job.machine)
    check_folder(job.output, create=False)
    warn_sampling(job, sample_job(job))
    info = {
        "job": str(job.path),
        "name": job.name,
        "surface": {
            "file": str(job.surface.file),
            "index": job.surface.index,
            "degree": [surface.degree_u, surface.degree_v],
            "control_points": list(surface.control_points.shape[:2]),
        },
        "obstacles": [
            {"file": str(p), "triangles": int(len(m.faces))}
            for p, m in zip(job.obstacles, meshes, strict=True)
        ],
        "machine": str(job.machine),
        "machine_kinematics": getattr(machine, "kinematics", None),
    }
    if as_json:
        echo_json({"ok": True, **info})
    elif not quiet:
        click.echo(f"ok: {job.path.name}")


COMMAND = command
