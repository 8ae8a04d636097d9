"""The post's settings from the job, and the tolerances they imply.

`ProgramSettings` are the post settings a job states and the program carries
out as they are; `PostOptions` adds what the post needs from the rest of the job
(`pipeline.post.post_options` builds it). `check_tolerances` refuses a
linearisation tolerance the output resolution or the profile tolerance cannot
honour; `blend_tolerance` is the controller's path blending (G64 P) that shares
the profile tolerance with it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

from sculptcam.errors import InputError
from sculptcam.machine.spec import Machine


@dataclass(frozen=True)
class ProgramSettings:
    """The post settings a job states and the program carries out as they are.

    A job's ``post`` section (`job.PostSettings`) is one of these plus the fields
    only the job has; `PostOptions` is one plus what the post derives from the
    rest of the job.

    Attributes
    ----------
    tcp : bool, tool-centre-point output (M428, G94); else joint coordinates (M429, G93)
    feed : float, mm/min, tip feed of cutting moves
    spindle : float, rev/min
    tool : int, tool number
    clearance : float, mm, retract distance along the tool axis for links
    coolant : str, 'flood' | 'mist' | 'off'
    part_origin : (3,) float, mm, or None: W, the part origin in the table frame
        at A = C = 0; None is 'auto' (`machine.setup.auto_part_origin`)
    """

    tcp: bool = False
    feed: float = 2000.0
    spindle: float = 12000.0
    tool: int = 1
    clearance: float = 20.0
    coolant: str = "flood"
    part_origin: tuple[float, float, float] | None = None

    def program_settings(self) -> dict:
        """The `ProgramSettings` fields of this object by name (of a subclass too)."""
        return {f.name: getattr(self, f.name) for f in fields(ProgramSettings)}


@dataclass(frozen=True)
class PostOptions(ProgramSettings):
    """What the post needs from the job (`pipeline.post.post_options`): the
    `ProgramSettings` and these.

    Attributes
    ----------
    linearize_tol : float, mm, tip deviation allowed under joint interpolation
    profile_tol : float, mm, the job's profile tolerance τ: linearisation plus the
        controller's blending (G64 P, `blend_tolerance`) stay within it
    job_file : str or None, the job file, named by errors in these settings
    tool_length : float, mm, the tool table's length of the tool (gauge line to
        tip): the post plans with the machine's limits for the tip of that tool
        (`Machine.for_tool`) and states it in the program's header
    """

    linearize_tol: float = 0.01
    profile_tol: float = 0.1
    job_file: str | None = None
    tool_length: float = 0.0


def check_tolerances(machine: Machine, options: PostOptions) -> None:
    """Check ``linearize_tol`` against the output resolution and the profile tolerance.

    Raises
    ------
    InputError
        Naming ``post.linearize_tol``: not above half the output resolution
        (rounding alone moves a coordinate that far), or not below
        ``tolerances.profile`` (no room left for the blending tolerance).
    """
    half = 0.5 * 10.0 ** (-machine.linear_decimals)
    tol = options.linearize_tol
    if not tol > half:
        raise InputError(
            f"must be > half the output resolution ({half:g} mm for "
            f"{machine.linear_decimals} decimals of machine {machine.name}), got {tol:g} "
            "(tolerances.profile / 10 when not set)",
            options.job_file,
            "post.linearize_tol",
        )
    if not blend_tolerance(machine, options) > 0.0:
        raise InputError(
            f"must leave at least one output step ({2 * half:g} mm) of tolerances.profile "
            f"({options.profile_tol:g} mm) for the controller's blending (G64 P), got {tol:g}",
            options.job_file,
            "post.linearize_tol",
        )


def blend_tolerance(machine: Machine, options: PostOptions) -> float:
    """G64 P, mm: the path blending tolerance.

    The blending's deviation adds to the linearisation's, so the two share the
    profile tolerance τ: P = min(linearize_tol, τ − linearize_tol), rounded down
    to the output resolution (0 when nothing is left; P0 would mean no limit).
    """
    step = 10.0 ** (-machine.linear_decimals)
    p = min(options.linearize_tol, options.profile_tol - options.linearize_tol)
    return max(0.0, math.floor(p / step + 1e-9) * step)
