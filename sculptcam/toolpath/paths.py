"""Tool paths in memory (`ToolPaths`, ragged) and on disk (``paths.json``).

In memory all passes' CC points stacked, ``offsets`` (passes + 1,)
giving pass i as rows ``offsets[i]:offsets[i + 1]``, in cutting order. Every
pass is cut from its first to its last point.

``paths.json`` (written by `write_paths`, read by `read_paths`)::

    {"units": "mm", "strategy": "amap", "cutter": {...}, "tolerances": {...},
     "metrics": {...}, "inputs_key": "…", "initial_pass": 12, "info": {...},
     "passes": [{"cc": [[x, y, z], ...], "normal": [...], "axis": [[i, j, k], ...],
                 "cl": [[x, y, z], ...], "uv": [[u, v], ...]}, ...]}

``cc`` contact points and ``cl`` tool tips (mm), ``normal`` and ``axis`` unit
vectors, all in the part frame; ``uv`` in the surface's own knot domain (as in
``samples.npz``). ``initial_pass`` is the index of the A-map method's initial
path (−1 for iso-planar). Floats are rounded to `DIGITS` decimals (mm values
to 1 nm, unit vectors to 1e-9), keys sorted, no timestamps: the same inputs
give the same bytes.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from sculptcam.errors import InputError
from sculptcam.fileio import write_json
from sculptcam.yamlsafe import show

DIGITS = 6
UNIT_DIGITS = 9


@dataclass(frozen=True)
class ToolPaths:
    """Ragged passes.

    Attributes
    ----------
    cc : (n, 3) float, mm, part frame, contact points
    normals : (n, 3) float, unit, part frame, surface normals toward the tool
    axes : (n, 3) float, unit, part frame, tool axes (tip → spindle)
    cl : (n, 3) float, mm, part frame, tool tips
    uv : (n, 2) float, surface knot domain
    offsets : (passes + 1,) int
    strategy : 'amap' | 'isoplanar'
    initial_pass : int, index of the initial path (−1 if none)
    info : dict, JSON-serialisable planner details
    """

    cc: np.ndarray
    normals: np.ndarray
    axes: np.ndarray
    cl: np.ndarray
    uv: np.ndarray
    offsets: np.ndarray
    strategy: str
    initial_pass: int = -1
    info: dict = field(default_factory=dict)

    @property
    def passes(self) -> int:
        return int(len(self.offsets) - 1)

    def pass_slice(self, i: int) -> slice:
        return slice(int(self.offsets[i]), int(self.offsets[i + 1]))

    @classmethod
    def from_passes(cls, passes: list[dict], strategy: str, initial_pass: int = -1, info=None):
        """Stack per-pass dicts with keys cc, normal, axis, cl, uv."""
        lengths = [len(p["cc"]) for p in passes]
        offsets = np.concatenate([[0], np.cumsum(lengths)]).astype(np.int64)

        def stack(key, width):
            if not passes:
                return np.empty((0, width))
            return np.concatenate([np.asarray(p[key], dtype=float) for p in passes])

        return cls(
            cc=stack("cc", 3),
            normals=stack("normal", 3),
            axes=stack("axis", 3),
            cl=stack("cl", 3),
            uv=stack("uv", 2),
            offsets=offsets,
            strategy=strategy,
            initial_pass=int(initial_pass),
            info=dict(info or {}),
        )

    def metrics(self) -> dict:
        from sculptcam.toolpath.metrics import metrics

        return metrics(self.cc, self.axes, self.cl, self.offsets)


def _rounded(a: np.ndarray, digits: int) -> list:
    r = np.round(np.asarray(a, dtype=float), digits) + 0.0  # + 0.0: no "-0.0"
    return r.tolist()


def round_floats(obj, digits: int = DIGITS):
    """``obj`` with every float rounded (dicts, lists, tuples; ints and str kept)."""
    if isinstance(obj, float):
        return round(obj, digits) + 0.0
    if isinstance(obj, dict):
        return {k: round_floats(v, digits) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [round_floats(v, digits) for v in obj]
    return obj


def rounded(paths: ToolPaths) -> ToolPaths:
    """``paths`` with its arrays rounded as ``paths.json`` stores them."""
    return dataclasses.replace(
        paths,
        cc=np.round(paths.cc, DIGITS) + 0.0,
        normals=np.round(paths.normals, UNIT_DIGITS) + 0.0,
        axes=np.round(paths.axes, UNIT_DIGITS) + 0.0,
        cl=np.round(paths.cl, DIGITS) + 0.0,
        uv=np.round(paths.uv, UNIT_DIGITS) + 0.0,
    )


def to_json(paths: ToolPaths, *, cutter: dict, tolerances: dict, inputs_key: str) -> dict:
    """The ``paths.json`` mapping (see the module docstring). Metrics are computed from
    the rounded arrays, so a file read back gives the same metrics."""
    paths = rounded(paths)
    passes = []
    for i in range(paths.passes):
        sl = paths.pass_slice(i)
        passes.append(
            {
                "cc": _rounded(paths.cc[sl], DIGITS),
                "normal": _rounded(paths.normals[sl], UNIT_DIGITS),
                "axis": _rounded(paths.axes[sl], UNIT_DIGITS),
                "cl": _rounded(paths.cl[sl], DIGITS),
                "uv": _rounded(paths.uv[sl], UNIT_DIGITS),
            }
        )
    return {
        "units": "mm",
        "strategy": paths.strategy,
        "cutter": round_floats(cutter),
        "tolerances": round_floats(tolerances),
        "metrics": round_floats(paths.metrics(), 9),
        "inputs_key": inputs_key,
        "initial_pass": int(paths.initial_pass),
        "info": round_floats(paths.info),
        "passes": passes,
    }


def write_paths(path, paths: ToolPaths, *, cutter: dict, tolerances: dict, inputs_key: str):
    """Write ``paths.json`` atomically and deterministically. Returns the path."""
    data = to_json(paths, cutter=cutter, tolerances=tolerances, inputs_key=inputs_key)
    return write_json(path, data)


def read_paths(path) -> ToolPaths:
    """Read a ``paths.json``; InputError naming the file and field when it is not one."""
    path = Path(path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise InputError(f"not a readable paths file ({exc})", path) from exc
    if not isinstance(data, dict) or not isinstance(data.get("passes"), list):
        raise InputError("expected a mapping with a list of passes", path, "passes")
    passes = []
    for i, p in enumerate(data["passes"]):
        if not isinstance(p, dict):
            raise InputError("expected a mapping", path, f"passes[{i}]")
        item = {}
        for key, width in (("cc", 3), ("normal", 3), ("axis", 3), ("cl", 3), ("uv", 2)):
            try:
                a = np.asarray(p[key], dtype=float)
            except (KeyError, ValueError, TypeError) as exc:
                raise InputError(
                    f"expected a list of {width}-vectors ({exc})", path, f"passes[{i}].{key}"
                ) from exc
            if a.size == 0:
                a = a.reshape(0, width)
            if a.ndim != 2 or a.shape[1] != width or not np.isfinite(a).all():
                raise InputError(
                    f"expected a list of finite {width}-vectors, got shape {a.shape}",
                    path,
                    f"passes[{i}].{key}",
                )
            item[key] = a
        n = len(item["cc"])
        if any(len(a) != n for a in item.values()):
            raise InputError("arrays of different lengths", path, f"passes[{i}]")
        passes.append(item)
    initial = data.get("initial_pass", -1)
    if isinstance(initial, bool) or not isinstance(initial, int) or not -1 <= initial < len(passes):
        raise InputError(f"expected a pass index, got {show(initial)}", path, "initial_pass")
    info = data.get("info", {})
    if not isinstance(info, dict):
        raise InputError("expected a mapping", path, "info")
    return ToolPaths.from_passes(passes, str(data.get("strategy", "")), initial, info)
