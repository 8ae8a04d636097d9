"""The sample stage for a job: its surface, its sample grid, ``samples.npz``."""

from __future__ import annotations

from sculptcam.errors import InputError
from sculptcam.geometry.surface import NurbsSurface, check_machinable, load_surface
from sculptcam.job import Job
from sculptcam.pipeline.artifacts import ARTIFACTS, output_dir, reuse, stage_keys
from sculptcam.samples import Samples
from sculptcam.sampling import sample_surface


def job_surface(job: Job) -> NurbsSurface:
    """The job's NURBS surface (InputError naming the surface file when malformed, or
    beyond what a machine can cut: `surface.check_machinable`).

    A STEP face (``surface.face``) that is out of range, trimmed, or converted with an
    error beyond `io_step.CONVERSION_TOL` is an InputError naming the job file and
    ``surface.face``.
    """
    if job.surface.face is not None:
        surface = _step_face_surface(job)
    else:
        surface = load_surface(job.surface.file, job.surface.index)
    check_machinable(surface, job.surface.file)
    return surface


def _step_face_surface(job: Job) -> NurbsSurface:
    from sculptcam.geometry.io_step import count_step_faces, load_step_face, machinable_face
    from sculptcam.geometry.surface import check_area

    file, k = job.surface.file, job.surface.face
    n = count_step_faces(file)
    if k >= n:
        raise InputError(
            f"out of range: {file.name} has {n} face{'s' if n != 1 else ''} (0 to {n - 1}), "
            f"got {k}",
            job.path,
            "surface.face",
        )
    surface = machinable_face(load_step_face(file, k), job.path, "surface.face", file.name)
    check_area(surface, file)
    return surface


def sample_job(job: Job, key: str = "") -> Samples:
    """Sample the job's surface on its grid; metadata records the input key."""
    surface = job_surface(job)
    return sample_surface(
        surface,
        job.surface.domain,
        job.sampling.u,
        job.sampling.v,
        job.surface.normal,
        meta={
            "key": key,
            "job": job.name,
            "surface_file": job.surface.file.name,
            "surface_index": job.surface.index,
        },
    )


def samples_for(job: Job, out_dir=None, *, force: bool = False, write: bool = True):
    """The job's samples: reuse ``samples.npz`` when current, else compute (and write).

    Returns
    -------
    (Samples, bool)
        The samples and whether they were reused from disk.
    """
    from sculptcam.fileio import write_npz
    from sculptcam.pipeline.sample import sample_job
    from sculptcam.samples import load_samples, to_arrays

    key = stage_keys(job)["samples"]
    path = output_dir(job, out_dir) / ARTIFACTS["samples"]
    grid = (job.sampling.u, job.sampling.v)

    def fits(s):
        return None if s.shape == grid else f"its grid is {s.shape}, the job's {grid}"

    found = None if force else reuse(path, key, load_samples, fits)
    if found is not None:
        return found, True
    samples = sample_job(job, key=key)
    if write:
        write_npz(path, **to_arrays(samples))
    return samples, False
