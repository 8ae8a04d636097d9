"""CL data the post-processor reads: the paths file's ``passes[].cl`` and ``passes[].axis``.

In memory the passes of a tool path are one ragged array: ``tips (n, 3)``,
``axes (n, 3)`` and ``offsets (passes + 1,)``; pass k is
``tips[offsets[k]:offsets[k + 1]]``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from sculptcam.errors import ArgumentError, InputError
from sculptcam.yamlsafe import load_json

#: how far from 1 an axis length may be before it is an error
UNIT_TOL = 1e-6


@dataclass(frozen=True)
class ClPath:
    """Cutter-location data of several passes.

    Attributes
    ----------
    tips : (n, 3) float, mm, tool tip (CL point), part frame
    axes : (n, 3) float, unit, tool axis tip → spindle, part frame
    offsets : (passes + 1,) int, pass k is rows offsets[k]:offsets[k+1]

    Raises
    ------
    ArgumentError
        When tips and axes are not both (n, 3), offsets do not run from 0 to n,
        or a pass has fewer than 2 points.
    """

    tips: np.ndarray
    axes: np.ndarray
    offsets: np.ndarray

    def __post_init__(self):
        tips, axes, offsets = self.tips, self.axes, self.offsets
        if tips.shape != axes.shape or tips.ndim != 2 or tips.shape[1] != 3:
            raise ArgumentError(
                f"ClPath: tips and axes must both be (n, 3), got {tips.shape} and {axes.shape}"
            )
        if offsets[0] != 0 or offsets[-1] != len(tips):
            raise ArgumentError(
                f"ClPath: offsets must run from 0 to n = {len(tips)}, "
                f"got {offsets[0]}…{offsets[-1]}"
            )
        short = np.flatnonzero(np.diff(offsets) < 2)
        if short.size:
            k = int(short[0])
            raise ArgumentError(
                f"ClPath: pass {k} has {int(offsets[k + 1] - offsets[k])} CL points, "
                "expected at least 2"
            )

    @property
    def passes(self) -> int:
        """The number of passes."""
        return len(self.offsets) - 1

    def pass_slice(self, k: int) -> slice:
        """The rows of pass ``k``."""
        return slice(int(self.offsets[k]), int(self.offsets[k + 1]))

    @classmethod
    def from_passes(cls, passes) -> ClPath:
        """From a list of (tips (m, 3), axes (m, 3)) pairs; axes are normalised."""
        tips = np.concatenate([np.asarray(t, dtype=float).reshape(-1, 3) for t, _ in passes])
        axes = np.concatenate([np.asarray(a, dtype=float).reshape(-1, 3) for _, a in passes])
        axes = axes / np.linalg.norm(axes, axis=1, keepdims=True)
        sizes = [len(np.asarray(t).reshape(-1, 3)) for t, _ in passes]
        return cls(tips, axes, np.concatenate([[0], np.cumsum(sizes)]).astype(int))


def _vectors(value, file, field: str, unit: bool) -> np.ndarray:
    if not isinstance(value, list) or not value:
        raise InputError("expected a non-empty list of [x, y, z]", file, field)
    for i, row in enumerate(value):
        if (
            not isinstance(row, list)
            or len(row) != 3
            or any(isinstance(x, bool) or not isinstance(x, int | float) for x in row)
        ):
            raise InputError(f"expected [x, y, z] numbers, got {row!r}", file, f"{field}[{i}]")
        if not all(math.isfinite(x) for x in row):
            raise InputError(f"expected finite numbers, got {row!r}", file, f"{field}[{i}]")
    arr = np.asarray(value, dtype=float)
    if unit:
        length = np.linalg.norm(arr, axis=1)
        bad = np.flatnonzero(np.abs(length - 1.0) > UNIT_TOL)
        if bad.size:
            i = int(bad[0])
            raise InputError(f"not a unit vector (|v| = {length[i]:.9g})", file, f"{field}[{i}]")
        arr = arr / length[:, None]
    return arr


def read_paths(path, cutter=None) -> ClPath:
    """Read a paths file (JSON), validating what the post needs.

    Parameters
    ----------
    path : the paths file
    cutter : Cutter or None; when given and the file records its ``cutter``, the two
        must agree (CL points made for another cutter would gouge or leave stock)

    Raises
    ------
    InputError
        Naming the file and the field (``passes[3].axis[7]: not a unit vector``).
    """
    path = Path(path)
    if not path.is_file():
        raise InputError("paths file not found", path)
    data = load_json(path)  # bounded: nothing nested deeper than yamlsafe.MAX_DEPTH
    if not isinstance(data, dict):
        raise InputError("expected a JSON object", path)
    units = data.get("units", "mm")
    if units != "mm":
        raise InputError(f"expected 'mm', got {units!r}", path, "units")
    recorded = data.get("cutter")
    if cutter is not None and isinstance(recorded, dict):
        for key in ("radius", "corner_radius", "length"):
            got = recorded.get(key)
            want = getattr(cutter, key)
            if isinstance(got, int | float) and not math.isclose(got, want, abs_tol=1e-9):
                raise InputError(
                    f"the paths were made for {key} {got:g} mm but the job's cutter has "
                    f"{want:g} mm",
                    path,
                    f"cutter.{key}",
                )
    passes = data.get("passes")
    if not isinstance(passes, list) or not passes:
        raise InputError("expected a non-empty list of passes", path, "passes")
    pairs = []
    for k, item in enumerate(passes):
        if not isinstance(item, dict):
            raise InputError("expected an object", path, f"passes[{k}]")
        for key in ("cl", "axis"):
            if key not in item:
                raise InputError("missing required field", path, f"passes[{k}].{key}")
        cl = _vectors(item["cl"], path, f"passes[{k}].cl", unit=False)
        ax = _vectors(item["axis"], path, f"passes[{k}].axis", unit=True)
        if len(cl) != len(ax):
            raise InputError(
                f"expected as many axes as CL points ({len(cl)}), got {len(ax)}",
                path,
                f"passes[{k}].axis",
            )
        if len(cl) < 2:
            raise InputError("a pass needs at least 2 CL points, got 1", path, f"passes[{k}].cl")
        pairs.append((cl, ax))
    return ClPath.from_passes(pairs)
