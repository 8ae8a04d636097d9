"""The sample grid every later stage reads (`samples.npz`).

A `Samples` holds m = nu × nv surface points in u-major order (index
``i * nv + j`` is the i-th u and j-th v value), each with its local frame
(docs/conventions.md).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from sculptcam.errors import InputError


@dataclass(frozen=True)
class Samples:
    """Surface samples with local frames.

    Attributes
    ----------
    uv : (m, 2) float, the surface's own knot domain
    points : (m, 3) float, mm, part frame
    normals : (m, 3) float, unit, toward the tool
    k_max, k_min : (m,) float, 1/mm, κ > 0 where the surface bends toward the tool
    frames : (m, 3, 3) float, rows X_L, Y_L, Z_L (Z_L = normal)
    shape : (nu, nv)
    meta : dict of str, JSON-serialisable (job hash, units, …)
    """

    uv: np.ndarray
    points: np.ndarray
    normals: np.ndarray
    k_max: np.ndarray
    k_min: np.ndarray
    frames: np.ndarray
    shape: tuple[int, int]
    meta: dict = field(default_factory=dict)

    @property
    def m(self) -> int:
        """Number of sample points."""
        return int(self.points.shape[0])

    def subset(self, index) -> Samples:
        """The samples at ``index`` (an index array or mask); shape becomes (len, 1)."""
        index = np.asarray(index)
        if index.dtype == bool:
            index = np.flatnonzero(index)
        return Samples(
            self.uv[index],
            self.points[index],
            self.normals[index],
            self.k_max[index],
            self.k_min[index],
            self.frames[index],
            (int(index.size), 1),
            dict(self.meta),
        )


ARRAYS = ("uv", "points", "normals", "k_max", "k_min", "frames")


def to_arrays(samples: Samples) -> dict:
    """The arrays stored in ``samples.npz`` (metadata as a JSON string)."""
    import json

    out = {name: getattr(samples, name) for name in ARRAYS}
    out["shape"] = np.asarray(samples.shape, dtype=np.int64)
    out["meta"] = np.asarray(json.dumps(samples.meta, sort_keys=True))
    return out


#: the trailing shape of each array (after the leading m)
_WIDTHS = {"uv": (2,), "points": (3,), "normals": (3,), "k_max": (), "k_min": (), "frames": (3, 3)}


def load_samples(path) -> Samples:
    """Read ``samples.npz``; InputError naming the file if it is not a whole one.

    Raises
    ------
    InputError
        When the file cannot be read (truncated, damaged: `fileio.read_npz`), or
        its arrays do not fit together: ``shape`` is (nu, nv) with every array
        holding m = nu·nv rows of its width, floats, and ``meta`` is a JSON
        mapping.
    """
    import json

    from sculptcam.fileio import read_npz

    path = Path(path)
    arrays = read_npz(path, (*ARRAYS, "shape", "meta"))
    shape = arrays["shape"]
    if shape.shape != (2,) or shape.dtype.kind not in "iu" or shape.min() < 1:
        raise InputError(f"not a sculptcam samples file (shape {shape.tolist()!r})", path)
    nu, nv = (int(x) for x in shape)
    for name, width in _WIDTHS.items():
        a = arrays[name]
        if a.shape != (nu * nv, *width) or a.dtype.kind != "f":
            raise InputError(
                f"{name} is {a.dtype} {a.shape}, expected float {(nu * nv, *width)} "
                f"for a {nu} × {nv} grid",
                path,
            )
    try:
        meta = json.loads(str(arrays["meta"]))
    except ValueError as exc:
        raise InputError(f"its metadata is not JSON ({exc})", path) from exc
    if not isinstance(meta, dict):
        raise InputError("its metadata is not a mapping", path)
    return Samples(**{name: arrays[name] for name in ARRAYS}, shape=(nu, nv), meta=meta)
