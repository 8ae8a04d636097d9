"""The committed bridge sample (`samples/bridge/`): `make_bridge.py` rebuilds it to the
byte, its fixture is one closed solid that spans the part, and its job validates
without a sampling warning."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import trimesh
from scenes import bridge_module

BRIDGE = Path(__file__).resolve().parents[1] / "samples" / "bridge"


def test_rebuilds_to_the_byte(tmp_path):
    bridge_module().build(tmp_path)
    for name in ("bridge.surface.yaml", "bridge.stl", "job.yaml"):
        assert (tmp_path / name).read_bytes() == (BRIDGE / name).read_bytes(), name


def test_fixture_spans_the_part():
    """A watertight inverted U: the beam's volume plus two legs', its legs outside the
    part's y range and the beam above the whole surface."""
    mb = bridge_module()
    mesh = trimesh.load(BRIDGE / "bridge.stl")
    assert mesh.is_watertight
    width = mb.BEAM_X1 - mb.BEAM_X0
    span = mb.SIZE_Y + 2 * (mb.LEG_GAP + mb.LEG_THICK)
    legs = 2 * width * mb.LEG_THICK * (mb.BRIDGE_HEIGHT - mb.LEG_FOOT)
    assert np.isclose(mesh.volume, width * span * mb.BEAM_THICK + legs)
    lo, hi = mesh.bounds
    assert lo[1] < 0 and hi[1] > mb.SIZE_Y
    surface = mb.wavy_surface()
    z = surface.control_points[..., 2]
    assert z.max() < mb.BRIDGE_HEIGHT - 20  # the holder (above 25 mm) is what must clear


def test_validates_without_a_warning():
    p = subprocess.run(
        [sys.executable, "-m", "sculptcam", "validate", str(BRIDGE / "job.yaml")],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert p.returncode == 0 and p.stderr == "", p.stderr
