"""Stage order, artifact keys and staleness.

Every artifact records the key of the inputs it came from (a hash over the job
fields and input files that stage reads, plus the key of the stage before it).
A stage reuses its artifact when the key matches, recomputes it when told to
(`force`), and a reader handed an artifact of other inputs refuses it with a
`StaleArtifactError` naming the file.
"""

from __future__ import annotations

import json
from dataclasses import asdict
from pathlib import Path

import numpy as np

from sculptcam.errors import StaleArtifactError
from sculptcam.job import Job, digest, file_digest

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
    # amap/4: the spindle above the holder (sculptcam.tool) and ML's axis travel,
    # which depends on the part setup (post.part_origin) and leaves room to
    # retract (post.clearance)
    amap = digest(
        "amap/5",  # 5: its gouge tolerance (tolerances.inward / 2) in the key
        samples,
        job.cutter.as_dict(),
        asdict(job.amap),
        [file_digest(p) for p in job.obstacles],
        file_digest(job.machine),
        job.post.part_origin,
        job.post.clearance,
        job.tolerances.inward,
    )
    # paths/6: pass ends that other passes cut already are trimmed (toolpath.trim)
    paths = digest("paths/6", amap, asdict(job.tolerances), job.strategy)
    post = digest("post/1", paths, asdict(job.post), job.linearize_tol, file_digest(job.machine))
    return {"samples": samples, "amap": amap, "paths": paths, "post": post}


def output_dir(job: Job, override=None) -> Path:
    """The folder a stage writes into: ``-o`` if given, else the job's ``output``."""
    return Path(override).resolve() if override else job.output


def npz_key(path: Path) -> str | None:
    """The input key stored in an ``.npz`` artifact's metadata, or None if unreadable."""
    try:
        with np.load(path, allow_pickle=False) as data:
            return json.loads(str(data["meta"])).get("key")
    except (OSError, KeyError, ValueError):
        return None


def json_key(path: Path) -> str | None:
    """The input key stored in a JSON artifact (``"inputs_key"``), or None."""
    try:
        return json.loads(Path(path).read_text(encoding="utf-8")).get("inputs_key")
    except (OSError, ValueError, AttributeError):
        return None


def is_current(path: Path, key: str) -> bool:
    """True if the artifact at ``path`` exists and was made from inputs with ``key``."""
    path = Path(path)
    if not path.is_file():
        return False
    found = npz_key(path) if path.suffix == ".npz" else json_key(path)
    return found == key


def require_current(path: Path, key: str, stage: str) -> None:
    """Raise StaleArtifactError unless ``path`` is the current artifact of ``stage``."""
    if not is_current(path, key):
        raise StaleArtifactError(
            f"{stage} artifact is missing or was made from other inputs "
            f"(expected key {key}); rerun `sculptcam {stage}` or pass --force",
            path,
        )


