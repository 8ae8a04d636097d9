"""Atomic output: write to a temporary file in the same folder, then rename.

A failed run therefore never leaves a half-written artifact or program.
"""

from __future__ import annotations

import io
import json
import os
import tempfile
import zipfile
from pathlib import Path

import numpy as np


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def write_bytes(path, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (parents created). Returns the path.

    The file gets the usual permissions (0666 less the umask), not mkstemp's 0600.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def write_text(path, text: str) -> Path:
    """Write UTF-8 text atomically, with Unix newlines."""
    return write_bytes(path, text.encode("utf-8"))


def write_json(path, data) -> Path:
    """Write JSON atomically: sorted keys, 2-space indent, trailing newline (deterministic)."""
    return write_text(path, json.dumps(data, indent=2, sort_keys=True) + "\n")


#: zlib level of the ``.npz`` artifacts (`write_npz`)
COMPRESS_LEVEL = 1


def write_npz(path, **arrays) -> Path:
    """Write a compressed ``.npz`` atomically, byte-identical for equal arrays.

    ``numpy.savez_compressed`` stamps the current time into each zip member, so
    the members are written here with a fixed timestamp instead; ``numpy.load``
    reads the result as usual.
    """
    buffer = io.BytesIO()
    # Level 1 (each member's, `writestr`: a ZipInfo member ignores the archive's):
    # the chair seat's amap.npz deflates in 0.5 s to 9.8 MB instead of 1.6 s to
    # 5.6 MB (level 6), on the run's critical path.
    with zipfile.ZipFile(buffer, "w", compression=zipfile.ZIP_DEFLATED) as archive:
        for name, value in arrays.items():
            info = zipfile.ZipInfo(f"{name}.npy", date_time=(1980, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            member = io.BytesIO()
            np.lib.format.write_array(member, np.asanyarray(value), allow_pickle=False)
            archive.writestr(info, member.getvalue(), compresslevel=COMPRESS_LEVEL)
    return write_bytes(path, buffer.getvalue())
