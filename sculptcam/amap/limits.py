"""ML — machine axis limits and the job's tilt limit, over the (θ, λ) grid."""

from __future__ import annotations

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
    axes = axis_from_posture(frames[:, None, None], lam[None, None, :], theta[None, :, None])
    angle = np.degrees(np.arccos(np.clip(axes[..., 2], -1.0, 1.0)))
    lo, hi = tilt_range_deg
    # 1e-9°: keep grid postures that sit exactly on a limit (e.g. a vertical axis at 0°).
    return (angle >= lo - 1e-9) & (angle <= hi + 1e-9)


def lambda_grid(lambda_step_deg: float, max_tilt_deg: float) -> np.ndarray:
    """λ_i = i · step (degrees) up to min(max_tilt, 90°).

    Beyond 90° the contact would leave the torus for the flank, where the CL
    formula of DESIGN.md §3 no longer holds; the grid stops there and that
    limit is reported as ``max_tilt``.
    """
    top = min(float(max_tilt_deg), 90.0)
    count = int(np.floor(top / lambda_step_deg + 1e-9)) + 1
    return lambda_step_deg * np.arange(count)


def theta_grid(bins: int) -> np.ndarray:
    """θ_j = 360° · j / k, degrees."""
    return 360.0 * np.arange(bins) / bins
