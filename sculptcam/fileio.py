"""Atomic output: write to a temporary file in the same folder, then rename.

A failed run therefore never leaves a half-written artifact or program.
"""

from __future__ import annotations

import io
import json
import os
import tempfile
from pathlib import Path

import numpy as np


def write_bytes(path, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (parents created). Returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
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


def write_npz(path, **arrays) -> Path:
    """Write a compressed ``.npz`` atomically (deterministic bytes for equal arrays)."""
    buffer = io.BytesIO()
    np.savez_compressed(buffer, **arrays)
    return write_bytes(path, buffer.getvalue())
