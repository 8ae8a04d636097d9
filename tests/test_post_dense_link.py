"""The low link's second look on dense samples, against a wall whose gap is known.

A vertical wall y = R + gap beside a vertical tool of radius R that moves 2 mm
along it: the true clearance is ``gap`` at every pose (closed form). The coarse
samples (4.5 mm apart) cannot tell a 1 mm gap from contact; the cells around the
samples that came near, sampled densely (`cldata.SurfaceGrid.refine`), can. A wall
that cuts into the tool is refused whatever the sampling.
"""

import sys
from pathlib import Path

import numpy as np
import pytest

from sculptcam.machine.kinematics import joints_from_angles
from sculptcam.machine.setup import ClearancePoints, clearance_points
from sculptcam.postproc import lowlink

sys.path.insert(0, str(Path(__file__).parent))
from helpers import UnitSquareSurface  # noqa: E402
from rs274.helpers import machine  # noqa: E402

M = machine()
R = 3.0


class Wall(UnitSquareSurface):
    """x ∈ [−10, 10], z ∈ [0, 40] at y = y0."""

    def __init__(self, y0):
        self.y0 = y0

    def point(self, u, v):
        return np.stack([-10.0 + 20.0 * u, np.full(u.shape, self.y0), 40.0 * v], axis=-1)


class Cutter:
    radius, length, holder = R, 30.0, ()


def _link(gap, refine=True):
    scene = clearance_points(Cutter, Wall(R + gap), [], 1.0, 11, None)
    if not refine:
        scene = ClearancePoints(scene.points, scene.radius, scene.spacing, None, scene.profile)
    origin = np.zeros(3)
    a = joints_from_angles(M, np.array([[0.0, 0.0, 5.0]]), 0.0, 0.0, origin)[0]
    b = joints_from_angles(M, np.array([[2.0, 0.0, 5.0]]), 0.0, 0.0, origin)[0]
    return scene, lowlink.low_link_clear(M, scene, origin, a, b, 1.0)


def test_the_coarse_samples_alone_refuse_a_one_millimetre_gap():
    scene, ok = _link(1.0, refine=False)
    assert scene.spacing > 4.0 and not ok


def test_dense_samples_accept_the_gap_they_can_resolve():
    scene, ok = _link(1.0)
    assert ok
    # the refined cells' spacing plus the pose step is what the gap must beat
    pts, sigma = scene.grid.refine(np.arange(scene.grid.n**2))
    assert sigma + lowlink.LOW_LINK_FINE_STEP < 1.0 < scene.spacing


@pytest.mark.parametrize("gap", [-0.5, -0.05, 0.0])
def test_a_wall_in_the_tool_is_refused(gap):
    _, ok = _link(gap)
    assert not ok


def test_a_gap_below_the_dense_resolution_is_refused_conservatively():
    _, ok = _link(0.3)
    assert not ok


def _mesh_link(gap, refine=True):
    import trimesh

    box = trimesh.creation.box(extents=(20.0, 4.0, 40.0))
    box.apply_translation([0.0, R + gap + 2.0, 20.0])  # its face at y = R + gap
    scene = clearance_points(Cutter, Wall(100.0), [box], 1.0, 11, None)
    if not refine:
        scene = ClearancePoints(scene.points, scene.radius, scene.spacing, None, scene.profile)
    origin = np.zeros(3)
    a = joints_from_angles(M, np.array([[0.0, 0.0, 5.0]]), 0.0, 0.0, origin)[0]
    b = joints_from_angles(M, np.array([[2.0, 0.0, 5.0]]), 0.0, 0.0, origin)[0]
    return lowlink.low_link_clear(M, scene, origin, a, b, 1.0)


@pytest.mark.slow
def test_an_obstacle_face_half_a_millimetre_away():
    # mesh samples 1 mm apart (margin 0.58 mm) refuse it; its faces cut to 0.1 mm do not
    assert not _mesh_link(0.5, refine=False)
    assert _mesh_link(0.5)
    assert not _mesh_link(-0.1)
