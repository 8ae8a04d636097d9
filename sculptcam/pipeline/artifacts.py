"""Stage order, artifact keys and staleness.

Every artifact records the key of the inputs it came from (a hash over the job
fields and input files that stage reads, plus the key of the stage before it).
A stage reuses its artifact when the key matches and the file reads whole with
arrays that fit the job (`reuse`; otherwise it says so on stderr and
recomputes it), recomputes it when told to (`force`), and a reader handed an
artifact of other inputs refuses it with a `StaleArtifactError` naming the file.
A command that writes into an output folder first claims it (`claim_output`).

Make: a command that reuses its artifact refreshes the artifact's timestamp
(`refresh`), so a Makefile rule whose inputs were touched but not changed is
up to date after the command, and the rules after it see their input as new
only when it was recomputed or refreshed (docs/pipeline.md, "Make").
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
from dataclasses import asdict
from pathlib import Path

from sculptcam.errors import InputError, StaleArtifactError
from sculptcam.fileio import FolderLock, check_file, check_folder, read_npz
from sculptcam.job import Job, digest, file_digest

log = logging.getLogger("sculptcam")

ARTIFACTS = {
    "samples": "samples.npz",
    "amap": "amap.npz",
    "paths": "paths.json",
    "program": "program.ngc",
    "apt": "cl.apt",
    "report": "report.json",
}


def stage_keys(job: Job) -> dict[str, str]:
    """Input keys per stage: each covers what the stage reads and the stage before it.

    Returns
    -------
    dict
        ``{"samples": key, "amap": key, "paths": key, "post": key}``, 16 hex chars each.
    """
    surface = job.surface
    samples = digest(
        "samples/1",
        file_digest(surface.file),
        surface.index,
        surface.normal,
        surface.domain,
        asdict(job.sampling),
    )
    # the A-map's spindle above the holder and ML's axis travel, which depends on the
    # part setup (post.part_origin), the tool length (the machine's limits hold at the
    # gauge line) and leaves room to retract (post.clearance)
    amap = digest(
        "amap/6",
        samples,
        job.cutter.as_dict(),
        asdict(job.amap),
        [file_digest(p) for p in job.obstacles],
        file_digest(job.machine),
        job.post.part_origin,
        job.post.clearance,
        job.tolerances.inward,
        job.tool_length,
    )
    # paths/6: pass ends that other passes cut already are trimmed (toolpath.trim)
    # the written postures' rule (paths.postures) only when it is not the default, so
    # the keys of the jobs that do not set it stay what they were
    smooth = () if job.paths.postures == "rule" else ({"postures": job.paths.postures},)
    paths = digest("paths/6", amap, asdict(job.tolerances), job.strategy, *smooth)
    post = digest("post/1", paths, asdict(job.post), job.linearize_tol, file_digest(job.machine))
    return {"samples": samples, "amap": amap, "paths": paths, "post": post}


def post_file_key(job: Job, paths_text: bytes) -> str:
    """Inputs key of a program posted from a paths file (`sculptcam post`): the post
    stage's key (paths, post settings, machine, and through them every input before),
    the job's name (the program's header states it) and the paths file's bytes."""
    return digest(
        "post-file/1", stage_keys(job)["post"], job.name, hashlib.sha256(paths_text).hexdigest()
    )


def file_sha256(path) -> str | None:
    """sha256 of a file's bytes, hex, or None when it cannot be read."""
    try:
        return hashlib.sha256(Path(path).read_bytes()).hexdigest()
    except OSError:
        return None


def refresh(*paths) -> None:
    """Set the modification time of reused artifacts to now, in the order given
    (upstream first), so make takes each as no older than what it came from. Files
    that are missing are skipped; a file that cannot be touched is left as it is
    (with a line on stderr; the next make runs its rule again, which reuses it again)."""
    for path in paths:
        try:
            os.utime(path)
        except FileNotFoundError:
            continue
        except OSError as exc:  # read-only, not ours: make runs the rule again next time
            log.warning("%s: cannot refresh its timestamp (%s)", path, exc.strerror or exc)


def output_dir(job: Job, override=None) -> Path:
    """The folder a stage writes into: ``-o`` if given, else the job's ``output``."""
    return Path(override).resolve() if override else job.output


def claim_output(folder, files=()) -> FolderLock:
    """Ready an output folder before any computation; returns its lock, held.

    The folder is created if needed and checked writable (`fileio.check_folder`),
    so are ``files`` (extra outputs such as ``--plot`` pictures, anywhere:
    `fileio.check_file`), and the folder's lock (`fileio.FolderLock`) is taken,
    which also clears what a killed run left there. The caller releases it when
    its command ends.

    Raises
    ------
    InputError
        Naming the folder or file that cannot be written, or the lock another
        command holds.
    """
    for path in files:
        if path is not None:
            check_file(path)
    return FolderLock(check_folder(folder)).acquire()


def _stored_key(path: Path) -> tuple[str | None, str | None]:
    """(key, None) from an artifact that reads, or (None, why it does not)."""
    if path.suffix == ".npz":
        try:
            meta = json.loads(str(read_npz(path, ("meta",))["meta"]))
        except InputError as exc:
            return None, exc.problem
        except ValueError as exc:
            return None, f"its metadata is not JSON ({exc})"
    else:
        try:
            meta = json.loads(Path(path).read_text(encoding="utf-8"))
        except (OSError, ValueError, RecursionError) as exc:
            return None, f"cannot read ({type(exc).__name__})"
    if not isinstance(meta, dict):
        return None, "its metadata is not a mapping"
    key = meta.get("key") if path.suffix == ".npz" else meta.get("inputs_key")
    return (key, None) if isinstance(key, str) else (None, "it records no input key")


def npz_key(path: Path) -> str | None:
    """The input key stored in an ``.npz`` artifact's metadata, or None if unreadable."""
    return _stored_key(Path(path))[0]


def json_key(path: Path) -> str | None:
    """The input key stored in a JSON artifact (``"inputs_key"``), or None."""
    return _stored_key(Path(path))[0]


def is_current(path: Path, key: str) -> bool:
    """True if the artifact at ``path`` exists and was made from inputs with ``key``."""
    path = Path(path)
    if not path.is_file():
        return False
    return _stored_key(path)[0] == key


def reuse(path, key: str, load, check=None):
    """The artifact at ``path``, loaded, if it is current and whole; else None.

    ``load(path)`` reads it (an `InputError` when it cannot) and ``check(artifact)``
    returns a problem (str) when its arrays do not fit the job, or None. An
    artifact that is missing or was made from other inputs is None quietly (its
    stage computes it); one that cannot be read, or reads but does not fit, is
    stale: None, and a line on stderr says so (logger ``sculptcam``) before the
    stage recomputes and overwrites it.
    """
    path = Path(path)
    if not path.is_file():
        return None
    found, problem = _stored_key(path)
    if problem is None and found != key:
        return None
    if problem is None:
        try:
            artifact = load(path)
            problem = None if check is None else check(artifact)
        except InputError as exc:
            problem = exc.problem
        if problem is None:
            return artifact
    log.warning("%s: stale artifact: %s; recomputing it", path, problem)
    return None


def require_current(path: Path, key: str, stage: str) -> None:
    """Raise StaleArtifactError unless ``path`` is the current artifact of ``stage``."""
    if not is_current(path, key):
        raise StaleArtifactError(
            f"{stage} artifact is missing or was made from other inputs "
            f"(expected key {key}); rerun `sculptcam {stage}` or pass --force",
            path,
        )
