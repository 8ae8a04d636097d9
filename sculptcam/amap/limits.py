"""ML — machine axis limits and the job's tilt limit, over the (θ, λ) grid."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sculptcam.geometry.cutter import axis_from_posture


def ml_mask(frames, lam, theta, tilt_range_deg: tuple[float, float]) -> np.ndarray:
    """Postures whose tool axis the machine reaches.

    For a table-tilting A/C machine (xyzac-trt) an axis is reachable when its
    angle from the part +Z lies within the machine's tilt range, for some C
    (C is continuous, so any azimuth is reachable).

    Parameters
    ----------
    frames : (m, 3, 3) float, rows X_L, Y_L, Z_L
    lam : (n,) float, radians; theta : (k,) float, radians
    tilt_range_deg : (lo, hi), degrees, angle between the axis and part +Z

    Returns
    -------
    ok : (m, k, n) bool
    """
    frames = np.asarray(frames, dtype=float).reshape(-1, 3, 3)
    lam = np.asarray(lam, dtype=float)
    theta = np.asarray(theta, dtype=float)
    lo, hi = tilt_range_deg
    ok = np.zeros((frames.shape[0], theta.size, lam.size), bool)
    rest = np.ones(frames.shape[0], bool)
    try:
        from sculptcam.amap._travel import tilt_kernel
    except ImportError:
        tilt_kernel = None
    if tilt_kernel is not None and frames.shape[0]:
        # Compiled where the decision is certain (the axis' Z component more
        # than 1e-12 from either limit's cosine: far beyond rounding), the
        # numpy formula below for points with a posture closer than that.
        c_hi = np.cos(np.radians(hi + 1e-9))
        c_lo = np.cos(np.radians(lo - 1e-9)) if lo - 1e-9 > 0.0 else np.inf
        rest[:] = False
        tilt_kernel(
            np.ascontiguousarray(frames), np.cos(lam), np.sin(lam), np.cos(theta),
            np.sin(theta), c_hi + 1e-12, c_lo - 1e-12, c_hi - 1e-12, c_lo + 1e-12, ok, rest,
        )  # fmt: skip
    if rest.any():
        axes = axis_from_posture(
            frames[rest][:, None, None], lam[None, None, :], theta[None, :, None]
        )
        angle = np.degrees(np.arccos(np.clip(axes[..., 2], -1.0, 1.0)))
        # 1e-9°: keep grid postures that sit exactly on a limit (e.g. a vertical axis at 0°).
        ok[rest] = (angle >= lo - 1e-9) & (angle <= hi + 1e-9)
    return ok


def lambda_grid(lambda_step_deg: float, max_tilt_deg: float) -> np.ndarray:
    """λ_i = i · step (degrees) up to min(max_tilt, 90°).

    Beyond 90° the contact would leave the torus for the flank, where the CL
    formula of docs/conventions.md no longer holds; the grid stops there and that
    limit is reported as ``max_tilt``.
    """
    top = min(float(max_tilt_deg), 90.0)
    count = int(np.floor(top / lambda_step_deg + 1e-9)) + 1
    return lambda_step_deg * np.arange(count)


def theta_grid(bins: int) -> np.ndarray:
    """θ_j = 360° · j / k, degrees."""
    return 360.0 * np.arange(bins) / bins


@dataclass(frozen=True)
class MachineReach:
    """The machine's linear and rotary travel for one part setup (the ML check's second half).

    machine : `sculptcam.machine.spec.Machine`
    part_origin : (3,) float, mm: the part frame's origin in the table frame
        (`post.part_origin`, or the automatic setup: `machine.setup.auto_part_origin`)
    z_room : float, mm: the tip must stay this far below the top of the Z travel,
        so the post-processor can retract along the tool axis (`post.clearance`)
    margin : float, mm: X, Y and Z must also stay this far inside their travel,
        so that postures interpolated between sample points (paths) stay inside
    """

    machine: object
    part_origin: tuple[float, float, float]
    z_room: float = 0.0
    margin: float = 0.0

    def limits(self):
        """(lower, upper) program limits less the margin, the Z room off the top of Z."""
        lo = np.array(self.machine.lower, dtype=float)
        hi = np.array(self.machine.upper, dtype=float)
        lo[:3] += self.margin
        hi[:3] -= self.margin
        if self.machine.directions[2] > 0:
            hi[2] -= self.z_room
        else:
            lo[2] += self.z_room
        return lo, hi

    def reachable(self, tips, axes) -> np.ndarray:
        """(...,) bool: some inverse solution of (tip, axis) lies inside every axis limit.

        tips, axes : (..., 3) float, part frame (tool tip = CL point, unit tool axis)
        """
        from sculptcam.machine.kinematics import LIMIT_EPS, inverse

        lo, hi = self.limits()
        ok = []
        for j in inverse(self.machine, tips, axes, self.part_origin):
            inside = np.all(
                (j[..., :4] >= lo[:4] - LIMIT_EPS) & (j[..., :4] <= hi[:4] + LIMIT_EPS), -1
            )
            # C: some turn C + 2πk inside its limits (the post-processor unwinds C)
            c = j[..., 4]
            first = c + 2.0 * np.pi * np.ceil((lo[4] - LIMIT_EPS - c) / (2.0 * np.pi))
            ok.append(inside & (first <= hi[4] + LIMIT_EPS))
        return ok[0] | ok[1]


def travel_mask(
    reach: MachineReach, cutter, points, frames, lam, theta, where=None, compiled=None
) -> np.ndarray:
    """Postures whose CL point and axis the machine reaches within all its axis limits.

    The tilt range alone (`ml_mask`) says an axis direction is reachable for
    some C; a point far from the C axis tilted far may still need X, Y or Z
    beyond their travel on both A branches (the post-processor would refuse it).

    Parameters
    ----------
    reach : MachineReach
    cutter : `geometry.cutter.Cutter`
    points : (m, 3) float, contact points; frames : (m, 3, 3) float, rows X_L, Y_L, Z_L
    lam : (n,) float, radians; theta : (k,) float, radians
    where : (m, k, n) bool or None: only these postures are tested (the others
        come back False)
    compiled : bool or None: the numba twin (`_travel`: its decisions, the
        points it cannot decide computed the numpy way); None: when available

    Returns
    -------
    ok : (m, k, n) bool
    """
    from sculptcam.geometry.cutter import cl_point

    if compiled is None:
        try:
            import sculptcam.amap._travel  # noqa: F401

            compiled = True
        except ImportError:
            compiled = False
    if compiled:
        from sculptcam.amap._travel import travel_compiled

        ok, unsure = travel_compiled(reach, cutter, points, frames, lam, theta, where)
        if unsure.any():
            # Postures too close to a limit for the kernel: these points the
            # numpy way (the same decisions, bit for bit)
            rest = travel_mask(
                reach, cutter, np.asarray(points, dtype=float)[unsure],
                np.asarray(frames, dtype=float)[unsure], lam, theta, compiled=False,
            )  # fmt: skip
            ok[unsure] = rest if where is None else rest & np.asarray(where, dtype=bool)[unsure]
        return ok

    frames = np.asarray(frames, dtype=float)
    axes = axis_from_posture(frames[:, None, None], lam[None, None, :], theta[None, :, None])
    cc = np.broadcast_to(np.asarray(points, dtype=float)[:, None, None, :], axes.shape)
    normals = np.broadcast_to(frames[:, None, None, 2, :], axes.shape)
    tips = cl_point(cutter, cc, normals, axes)
    ok = reach.reachable(tips, axes)
    return ok if where is None else ok & np.asarray(where, dtype=bool)
