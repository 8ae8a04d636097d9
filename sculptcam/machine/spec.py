"""Machine files (`configs/machines/NAME.yaml`): kinematics, pivots, axis limits.

Schema (units: mm, degrees, mm/min, deg/min; unknown keys are an error)::

    name: xyzac-trt                 # optional, default: the file stem
    description: text               # optional
    kinematics: xyzac-trt           # the only type so far
    pivot:
      rot_point: [x, y, z]          # C-axis centre relative to machine zero
      y_offset: 20                  # A-axis centre relative to the C centre
      z_offset: 10
    axes:                           # all five: X Y Z A C
      X: {min: -200, max: 200, direction: 1, feed_velocity: 1200, rapid_velocity: 1200,
          acceleration: 300}          # acceleration optional: mm/s² (XYZ), deg/s² (A, C)
      ...
    limits_at: gauge_line           # where the X Y Z limits apply: gauge_line | tip
    retract_margin: 0.5             # mm, planned retracts stay this far inside the Z limit
    preferred_a_sign: negative      # negative | positive (solution at pass start)
    singularity_cone: 0.005         # deg around A = 0 where C is held; default and max 0.005
    controller:                     # optional
      tcp_on: M428                  # M-code switching to tool-centre-point kinematics
      tcp_off: M429                 # M-code switching to identity (joint) kinematics
      linear_decimals: 4            # output resolution
      angular_decimals: 4

``direction`` (+1 or -1) maps the formulas' coordinate onto the program word:
program value = direction × kinematic value. Limits are program values.

``limits_at`` says which point of the tool the X Y Z limits hold for.
``gauge_line`` (the default, as LinuxCNC applies them): the spindle's gauge
line, where the tool table's length is measured from; a program that applies
the tool length (``G43``) moves that point to the program position plus the
tool length in Z. ``tip``: the tool tip itself. Every check of a tool's poses
goes through `Machine.for_tool`, which turns the file's limits into the tip's
for a tool length. ``retract_margin`` keeps the heights the post plans for
retracts and links that far below the top of the Z travel, so that rounding
and the controller's own arithmetic never put them on the limit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from sculptcam.errors import InputError
from sculptcam.yamlsafe import kind, load_yaml, show

AXES = ("X", "Y", "Z", "A", "C")
LIMIT_POINTS = ("gauge_line", "tip")
#: mm, default margin of planned retract heights below the top of the Z travel
RETRACT_MARGIN = 0.5
#: degrees: most a programmed tool axis may differ from the CL axis
AXIS_TOL_DEG = 0.01
#: degrees: widest singularity cone. Inside it any axis is within the cone of the
#: vertical, so two of them are at most 2 × cone apart (held C: √2 × cone)
MAX_SINGULARITY_CONE = AXIS_TOL_DEG / 2.0
KINEMATICS = ("xyzac-trt",)
A_SIGNS = ("negative", "positive")


@dataclass(frozen=True)
class AxisSpec:
    """One machine axis (program units: mm or degrees; velocities per minute)."""

    name: str
    min: float
    max: float
    direction: int
    feed_velocity: float
    rapid_velocity: float
    #: mm/s² or deg/s², the controller's acceleration limit; None: not given
    acceleration: float | None = None


@dataclass(frozen=True)
class Machine:
    """A validated machine definition.

    Attributes
    ----------
    name, description : str
    kinematics : str, 'xyzac-trt'
    rot_point : (3,) tuple, mm, C-axis centre relative to machine zero
    y_offset, z_offset : float, mm, A-axis centre relative to the C centre
    axes : tuple of 5 AxisSpec, order X Y Z A C
    preferred_a_sign : 'negative' | 'positive'
    singularity_cone : float, degrees
    limits_at : 'gauge_line' | 'tip', the tool point the X Y Z limits hold for
    retract_margin : float, mm, planned retracts stay this far below the Z limit
    tool_length : float, mm, the tool length `for_tool` turned gauge-line limits
        into the tip's with (0 for a machine as read from its file)
    tcp_on, tcp_off : str, M-codes
    linear_decimals, angular_decimals : int
    path : Path or None, the file it came from
    """

    name: str
    kinematics: str
    rot_point: tuple[float, float, float]
    y_offset: float
    z_offset: float
    axes: tuple[AxisSpec, ...]
    preferred_a_sign: str = "negative"
    singularity_cone: float = 0.005
    tcp_on: str = "M428"
    tcp_off: str = "M429"
    linear_decimals: int = 4
    angular_decimals: int = 4
    description: str = ""
    path: Path | None = None
    limits_at: str = "gauge_line"
    retract_margin: float = RETRACT_MARGIN
    tool_length: float = 0.0

    def for_tool(self, tool_length: float) -> Machine:
        """This machine with its limits holding for the tip of a tool ``tool_length`` long.

        Limits at the gauge line (``limits_at: gauge_line``) hold for the program's
        Z plus the tool length (``G43``), so the tip's Z limits are the file's less
        the tool length; limits at the tip stay. The result has ``limits_at:
        tip`` and remembers ``tool_length`` for messages.
        """
        if self.limits_at == "tip":
            return self
        length = float(tool_length)
        z = self.axes[2]
        shifted = replace(z, min=z.min - length, max=z.max - length)
        return replace(
            self,
            axes=(*self.axes[:2], shifted, *self.axes[3:]),
            limits_at="tip",
            tool_length=length,
        )

    def limit_offset(self, tool_length: float) -> float:
        """mm added to the tip's program Z where the limits hold (0 for ``limits_at: tip``)."""
        return float(tool_length) if self.limits_at == "gauge_line" else 0.0

    def z_words(self) -> str:
        """The Z limits in words, with where they hold (for messages)."""
        z = self.axes[2]
        text = f"{z.min:g}…{z.max:g}"
        if self.tool_length:
            text += (
                f" (the tip's, for the limits {z.min + self.tool_length:g}…"
                f"{z.max + self.tool_length:g} at the gauge line and tool length "
                f"{self.tool_length:g} mm)"
            )
        return text

    def axis(self, name: str) -> AxisSpec:
        """The axis called ``name`` (X, Y, Z, A or C)."""
        return self.axes[AXES.index(name)]

    @property
    def directions(self) -> np.ndarray:
        """(5,) float, ±1 per axis X Y Z A C."""
        return np.array([a.direction for a in self.axes], dtype=float)

    @property
    def lower(self) -> np.ndarray:
        """(5,) float, program lower limits; A and C in radians."""
        lo = np.array([a.min for a in self.axes], dtype=float)
        lo[3:] = np.radians(lo[3:])
        return lo

    @property
    def upper(self) -> np.ndarray:
        """(5,) float, program upper limits; A and C in radians."""
        hi = np.array([a.max for a in self.axes], dtype=float)
        hi[3:] = np.radians(hi[3:])
        return hi

    @property
    def feed_velocity(self) -> np.ndarray:
        """(5,) float, mm/min and rad/min, the most each axis moves while feeding."""
        v = np.array([a.feed_velocity for a in self.axes], dtype=float)
        v[3:] = np.radians(v[3:])
        return v

    @property
    def rapid_velocity(self) -> np.ndarray:
        """(5,) float, mm/min and rad/min, each axis's rapid speed."""
        v = np.array([a.rapid_velocity for a in self.axes], dtype=float)
        v[3:] = np.radians(v[3:])
        return v

    def tool_tilt_range_deg(self) -> tuple[float, float]:
        """Range of angles between the tool axis and part +Z that some (A, C) within limits reaches.

        The tool axis in the part frame is (sin A sin C, sin A cos C, cos A), so its
        angle to +Z is |A| (folded into 0…180°) whatever C is.
        """
        a = self.axis("A")
        lo, hi = a.min, a.max
        fold = lambda x: abs((x + 180.0) % 360.0 - 180.0)  # noqa: E731
        if hi - lo >= 360.0:
            return (0.0, 180.0)
        # |A| folded is piecewise linear in A with kinks at multiples of 180: check them
        candidates = [lo, hi] + [
            k * 180.0 for k in range(math.ceil(lo / 180.0), math.floor(hi / 180.0) + 1)
        ]
        values = [fold(x) for x in candidates]
        return (float(min(values)), float(max(values)))


def _kind(value: Any) -> str:
    return kind(value)


def _float(value) -> float:
    """A real number as a float; an integer beyond the float range is infinite."""
    try:
        return float(value)
    except OverflowError:
        return math.inf


def _number(data: dict, key: str, where: str, file, default=None, positive=False) -> float:
    if key not in data or data[key] is None:
        if default is None:
            raise InputError("missing required field", file, f"{where}{key}")
        return float(default)
    value = data[key]
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise InputError(f"expected a number, got {_kind(value)}", file, f"{where}{key}")
    value = _float(value)
    if not math.isfinite(value):
        raise InputError(f"expected a finite number, got {value}", file, f"{where}{key}")
    if positive and not value > 0:
        raise InputError(f"must be > 0, got {value:g}", file, f"{where}{key}")
    return value


def _mapping(value, file, field: str | None) -> dict:
    if not isinstance(value, dict):
        raise InputError(f"expected a mapping, got {_kind(value)}", file, field)
    return value


def _reject_unknown(data: dict, allowed: tuple[str, ...], file, where: str) -> None:
    for key in data:
        if key not in allowed:
            raise InputError(f"unknown key (allowed: {', '.join(allowed)})", file, f"{where}{key}")


def load_machine(path) -> Machine:
    """Read and validate a machine file.

    Raises
    ------
    InputError
        Naming the file and the field, for anything malformed or missing.
    """
    path = Path(path)
    if not path.is_file():
        raise InputError("machine file not found", path)
    data = _mapping(load_yaml(path), path, None)
    _reject_unknown(
        data,
        (
            "name",
            "description",
            "kinematics",
            "pivot",
            "axes",
            "preferred_a_sign",
            "singularity_cone",
            "controller",
            "limits_at",
            "retract_margin",
        ),
        path,
        "",
    )
    name = data.get("name", path.stem)
    if not isinstance(name, str) or not name:
        raise InputError(f"expected a non-empty string, got {show(name)}", path, "name")
    description = data.get("description", "")
    if not isinstance(description, str):
        raise InputError(f"expected a string, got {_kind(description)}", path, "description")
    kin = data.get("kinematics")
    if kin not in KINEMATICS:
        raise InputError(
            f"expected one of {', '.join(KINEMATICS)}, got {show(kin)}", path, "kinematics"
        )

    pivot = _mapping(data.get("pivot"), path, "pivot")
    _reject_unknown(pivot, ("rot_point", "y_offset", "z_offset"), path, "pivot.")
    rot = pivot.get("rot_point", [0, 0, 0])
    if (
        not isinstance(rot, list)
        or len(rot) != 3
        or any(isinstance(x, bool) or not isinstance(x, int | float) for x in rot)
        or not all(math.isfinite(_float(x)) for x in rot)
    ):
        raise InputError(
            f"expected [x, y, z] of finite numbers in mm, got {show(rot)}", path, "pivot.rot_point"
        )
    y_offset = _number(pivot, "y_offset", "pivot.", path)
    z_offset = _number(pivot, "z_offset", "pivot.", path)

    axes_raw = _mapping(data.get("axes"), path, "axes")
    _reject_unknown(axes_raw, AXES, path, "axes.")
    axes = []
    for ax in AXES:
        if ax not in axes_raw:
            raise InputError("missing required axis", path, f"axes.{ax}")
        a = _mapping(axes_raw[ax], path, f"axes.{ax}")
        where = f"axes.{ax}."
        _reject_unknown(
            a,
            ("min", "max", "direction", "feed_velocity", "rapid_velocity", "acceleration"),
            path,
            where,
        )
        lo = _number(a, "min", where, path)
        hi = _number(a, "max", where, path)
        if not lo < hi:
            raise InputError(f"must be < max ({hi:g}), got {lo:g}", path, f"{where}min")
        direction = a.get("direction", 1)
        if direction not in (1, -1) or isinstance(direction, bool):
            raise InputError(f"expected 1 or -1, got {show(direction)}", path, f"{where}direction")
        feed = _number(a, "feed_velocity", where, path, positive=True)
        rapid = _number(a, "rapid_velocity", where, path, default=feed, positive=True)
        accel = None
        if a.get("acceleration") is not None:
            accel = _number(a, "acceleration", where, path, positive=True)
        axes.append(AxisSpec(ax, lo, hi, int(direction), feed, rapid, accel))
    a_axis = axes[3]
    if not (a_axis.min <= 0.0 <= a_axis.max):
        raise InputError(
            f"the A range must contain 0 (the vertical tool), got {a_axis.min:g}…{a_axis.max:g}",
            path,
            "axes.A",
        )

    sign = data.get("preferred_a_sign", "negative")
    if sign not in A_SIGNS:
        raise InputError(
            f"expected one of {', '.join(A_SIGNS)}, got {show(sign)}", path, "preferred_a_sign"
        )
    cone = _number(data, "singularity_cone", "", path, default=0.005, positive=True)
    if cone > MAX_SINGULARITY_CONE:
        raise InputError(
            f"must be ≤ {MAX_SINGULARITY_CONE:g} degrees (inside the cone C is held, so the "
            f"tool axis may be off by up to 2 × cone; at most {AXIS_TOL_DEG:g}°), got {cone:g}",
            path,
            "singularity_cone",
        )

    limits_at = data.get("limits_at", "gauge_line")
    if limits_at not in LIMIT_POINTS:
        raise InputError(
            f"expected one of {', '.join(LIMIT_POINTS)}, got {show(limits_at)}", path, "limits_at"
        )
    margin = _number(data, "retract_margin", "", path, default=RETRACT_MARGIN)
    z_travel = axes[2].max - axes[2].min
    if not 0.0 <= margin < z_travel / 2.0:
        raise InputError(
            f"expected a number of mm from 0 to below half the Z travel ({z_travel / 2.0:g}), "
            f"got {margin:g}",
            path,
            "retract_margin",
        )

    ctrl = _mapping(data.get("controller", {}) or {}, path, "controller")
    _reject_unknown(
        ctrl, ("tcp_on", "tcp_off", "linear_decimals", "angular_decimals"), path, "controller."
    )
    codes = {}
    for key, default in (("tcp_on", "M428"), ("tcp_off", "M429")):
        value = ctrl.get(key, default)
        if not isinstance(value, str) or value[:1] not in ("M", "m") or not value[1:].isdigit():
            raise InputError(
                f"expected an M-code like M428, got {show(value)}", path, f"controller.{key}"
            )
        codes[key] = value.upper()
    decimals = {}
    for key in ("linear_decimals", "angular_decimals"):
        value = ctrl.get(key, 4)
        if isinstance(value, bool) or not isinstance(value, int) or not 1 <= value <= 6:
            raise InputError(
                f"expected an integer 1…6, got {show(value)}", path, f"controller.{key}"
            )
        decimals[key] = value

    return Machine(
        name=name,
        kinematics=kin,
        rot_point=tuple(float(x) for x in rot),
        y_offset=y_offset,
        z_offset=z_offset,
        axes=tuple(axes),
        preferred_a_sign=sign,
        singularity_cone=cone,
        tcp_on=codes["tcp_on"],
        tcp_off=codes["tcp_off"],
        linear_decimals=decimals["linear_decimals"],
        angular_decimals=decimals["angular_decimals"],
        description=description,
        path=path.resolve(),
        limits_at=limits_at,
        retract_margin=margin,
    )
