"""Fillet-end cutter (R, r_f, L) with stacked holder cylinders.

Conventions (DESIGN.md §3): R is the outer radius, r_f the corner radius
(0 ≤ r_f ≤ R; r_f = R ball-end, r_f = 0 flat-end), L the gauge length from
the tool tip (centre of the bottom face, the CL point) to the holder. Holder
cylinders stack upward from height L along the tool axis.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class HolderSegment:
    """One holder cylinder: radius and axial length, mm."""

    radius: float
    length: float


@dataclass(frozen=True)
class Cutter:
    """A fillet-end cutter and its holder.

    Attributes
    ----------
    radius : float, mm
        Outer radius R (half the diameter).
    corner_radius : float, mm
        Corner (fillet) radius r_f, 0 ≤ r_f ≤ R.
    length : float, mm
        Gauge length L from the tip to the bottom of the holder.
    holder : tuple of HolderSegment
        Cylinders stacked upward from height L, bottom first.
    """

    radius: float
    corner_radius: float
    length: float
    holder: tuple[HolderSegment, ...] = ()

    def __post_init__(self):
        if not self.radius > 0:
            raise ValueError(f"radius must be > 0, got {self.radius}")
        if not 0 <= self.corner_radius <= self.radius:
            raise ValueError(
                f"corner_radius must be in [0, radius={self.radius}], got {self.corner_radius}"
            )
        if not self.length > self.corner_radius:
            raise ValueError(
                f"length must exceed corner_radius={self.corner_radius}, got {self.length}"
            )

    @property
    def torus_radius(self) -> float:
        """R' = R − r_f, the radius of the circle of tube centres, mm."""
        return self.radius - self.corner_radius

    @property
    def total_length(self) -> float:
        """Tip to the top of the last holder segment, mm."""
        return self.length + sum(h.length for h in self.holder)

    def as_dict(self) -> dict:
        """The job-file form (`cutter:`), mm."""
        return {
            "radius": self.radius,
            "corner_radius": self.corner_radius,
            "length": self.length,
            "holder": [{"radius": h.radius, "length": h.length} for h in self.holder],
        }
