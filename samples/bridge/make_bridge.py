"""Build the bridge sample: a wavy surface under a bridge-shaped fixture that spans it.

Run from anywhere: ``python samples/bridge/make_bridge.py``. The outputs are
deterministic and committed (``tests/test_bridge_scene.py`` checks that they are
current).

Surface: a bicubic B-spline over x ∈ [0, 90], y ∈ [0, 60] mm whose control points
stand at the Greville abscissae of uniform clamped knots (so x(u) = u and y(v) = v
exactly) with heights

    z = 2 sin(2π x / 50) + 1.5 sin(2π y / 40 + 0.7)

at those abscissae: a wave along each axis, ±3.5 mm, concave radii down to about
25 mm (the spline smooths the heights a little; the surface is the spline).

Fixture: a bridge across the part along Y, made of one watertight mesh: a beam
16 mm wide over x ∈ [37, 53], its underside `BRIDGE_HEIGHT` above z = 0, 8 mm
thick, resting on two legs 10 mm thick that stand 15 mm outside the part's y
edges and reach down to z = −10. An upright tool under the beam meets it with its
holder (Ø18 from 25 mm above the tip), so there the tool must lean across the
beam, toward ±X, by about 30°.

Job: a fillet-end cutter R 5, r_f 1 with a Ø18 holder, the chair seat's
tolerances, 113 × 76 samples (0.8 mm apart, the spacing the
surface's curvature needs: docs/toolpaths.md, "Sampling").
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import trimesh

from sculptcam.geometry.surface import NurbsSurface, save_surface

HERE = Path(__file__).resolve().parent


def _make_samples():
    """``samples/make_samples.py`` as a module: the knots, the Greville abscissae and
    the job text the samples share."""
    spec = importlib.util.spec_from_file_location("make_samples", HERE.parent / "make_samples.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


_SAMPLES = _make_samples()
clamped_knots = _SAMPLES.clamped_knots
greville = _SAMPLES.greville

#: the part's extent, mm, and the spline's spans per axis (5 mm knot spacing)
SIZE_X, SIZE_Y = 90.0, 60.0
SPANS_X, SPANS_Y = 18, 12

#: the bridge, mm: beam over x ∈ [BEAM_X0, BEAM_X1], underside at BRIDGE_HEIGHT,
#: BEAM_THICK thick; legs LEG_THICK thick standing LEG_GAP outside the y edges,
#: down to LEG_FOOT
BEAM_X0, BEAM_X1 = 37.0, 53.0
BRIDGE_HEIGHT = 30.0
BEAM_THICK = 8.0
LEG_THICK = 10.0
LEG_GAP = 15.0
LEG_FOOT = -10.0


def wave_height(x, y):
    """The heights the control net is set to, mm."""
    return 2.0 * np.sin(2 * np.pi * x / 50.0) + 1.5 * np.sin(2 * np.pi * y / 40.0 + 0.7)


def wavy_surface() -> NurbsSurface:
    """The bicubic wave (module docstring)."""
    tx = clamped_knots(0.0, SIZE_X, SPANS_X)
    ty = clamped_knots(0.0, SIZE_Y, SPANS_Y)
    gx, gy = greville(tx), greville(ty)
    z = wave_height(gx[:, None], gy[None, :])
    ctrl = np.stack(np.broadcast_arrays(gx[:, None], gy[None, :], z), axis=-1)
    return NurbsSurface(3, 3, tx, ty, ctrl, np.ones(z.shape))


def bridge_mesh(height: float = BRIDGE_HEIGHT) -> trimesh.Trimesh:
    """The bridge: an inverted-U profile in the (y, z) plane extruded over the beam's
    x range; watertight, outward normals. ``height``: the beam's underside, mm."""
    y0, y1 = -LEG_GAP - LEG_THICK, -LEG_GAP
    y2, y3 = SIZE_Y + LEG_GAP, SIZE_Y + LEG_GAP + LEG_THICK
    zb, zh, zt = LEG_FOOT, height, height + BEAM_THICK
    # profile vertices (y, z); the beam's underside carries the legs' corners
    prof = np.array(
        [[y0, zb], [y1, zb], [y1, zh], [y2, zh], [y2, zb], [y3, zb], [y3, zh], [y3, zt],
         [y0, zt], [y0, zh]]
    )  # fmt: skip
    tris = np.array(
        [
            [0, 1, 2], [0, 2, 9],  # left leg
            [5, 6, 3], [5, 3, 4],  # right leg
            [9, 2, 8], [2, 3, 8], [3, 7, 8], [3, 6, 7],  # beam
        ]
    )  # fmt: skip
    mesh = trimesh.creation.extrude_triangulation(prof, tris, BEAM_X1 - BEAM_X0)
    # the extrusion's (a, b, c) is (y, z, x − BEAM_X0): a cyclic permutation (det +1)
    v = mesh.vertices
    verts = np.column_stack([v[:, 2] + BEAM_X0, v[:, 0], v[:, 1]])
    out = trimesh.Trimesh(verts, mesh.faces, process=True)
    out.fix_normals()
    return out


#: the bridge's cutter: R 5, r_f 1, 25 mm below a Ø18 holder
CUTTER = "{radius: 5.0, corner_radius: 1.0, length: 25.0, holder: [{radius: 9.0, length: 40.0}]}"


def job_text(sampling: tuple[int, int] = (113, 76), theta_bins: int = 72, lambda_step: float = 1.0):
    """The bridge's job file: the sample's own with the defaults, a coarser one for
    tests with a smaller grid (``sampling``, u × v) or A-map (``theta_bins``,
    ``lambda_step``, degrees)."""
    return _SAMPLES.job_yaml(
        "A wavy surface under a bridge that spans it (see samples/bridge/make_bridge.py):\n"
        "under the beam the holder must lean across it to clear it.",
        "bridge",
        "bridge.surface.yaml",
        CUTTER,
        sampling,
        obstacles=("bridge.stl",),
        theta_bins=theta_bins,
        lambda_step=lambda_step,
    )


JOB = job_text()


def build(root: Path = HERE) -> None:
    """Write the sample's surface, fixture mesh and job under ``root``."""
    root.mkdir(parents=True, exist_ok=True)
    save_surface(root / "bridge.surface.yaml", wavy_surface())
    bridge_mesh().export(root / "bridge.stl")
    (root / "job.yaml").write_text(JOB)


if __name__ == "__main__":
    build()
