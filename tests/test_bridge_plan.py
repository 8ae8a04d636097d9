"""The planner on a fixture-spanning scene: a wavy surface under a bridge whose beam
the holder must lean across to clear (`scenes.write_bridge_job`, the bridge sample on
a coarse grid).

The oracle is the planned motion itself, judged without the planner's A-maps: the
tool moves straight from tip to tip while its axis turns on the great circle between
two written points (what the post-processor reproduces within its linearisation
tolerance), densified and cut in the point-vector simulation on a fine blade grid
(the gouge), and swept against the fixture and the part by the verification's
collision engine (`verify.collide.segment_collisions`: the whole tool against the
fixture, the holder and spindle against the part).
"""

from __future__ import annotations

import numpy as np
import pytest
from scenes import bridge_module, write_bridge_job

from sculptcam.cutsim.simulate import blade_grid, densify, simulate
from sculptcam.geometry.frames import local_geometry, normal_sign
from sculptcam.geometry.scene import load_obstacle
from sculptcam.job import load_job
from sculptcam.pipeline.paths import job_context
from sculptcam.pipeline.sample import job_surface
from sculptcam.pipeline.setup import job_boxes, job_tool
from sculptcam.toolpath.planner import plan
from sculptcam.verify.collide import mesh_surface_points, point_tree, segment_collisions
from sculptcam.verify.judge import GOUGE_TOL

#: blade grid of the oracle's cut simulation (0.25 mm on the 90 × 60 mm part)
BLADES = (361, 241)


def motion_faults(job, tp) -> dict:
    """The deepest gouge (mm) of the planned motion of ``tp`` and its collisions.

    Returns {"gouge": mm, "gouge_pass": index, "collisions": [(pass, move, object,
    depth mm), ...]}.
    """
    surface = job_surface(job)
    sign = normal_sign(surface, job.surface.normal)
    s, t = np.meshgrid(np.linspace(0, 1, BLADES[0]), np.linspace(0, 1, BLADES[1]), indexing="ij")
    u, v = surface.from_normalized(s.ravel(), t.ravel())
    geo = local_geometry(surface, u, v, sign)
    blades = blade_grid(geo.points, geo.normals, 1.0, 0.5)
    tool = job_tool(job, job_boxes(job)[1])
    fixture = np.vstack([mesh_surface_points(load_obstacle(p), 0.5) for p in job.obstacles])
    objects = [("fixture", fixture, point_tree(fixture), 0.0),
               ("part", geo.points, point_tree(geo.points), None)]  # fmt: skip
    worst, where, hits = 0.0, -1, []
    for i in range(tp.passes):
        sl = tp.pass_slice(i)
        tips, axes = tp.cl[sl], tp.axes[sl]
        if len(tips) < 2:
            continue
        for name, points, tree, shank_from in objects:
            for h in segment_collisions(
                tool, tips, axes, points, tol=0.05, shank_from=shank_from, tree=tree
            ):
                hits.append((i, h["move"], name, round(h["depth"], 4)))
        dense_tips, dense_axes = densify(tips, axes, 0.02, 0.2)
        height = simulate(job.cutter, blades, dense_tips, dense_axes, workers=1)
        if -height.min() > worst:
            worst, where = float(-height.min()), i
    return {"gouge": worst, "gouge_pass": where, "collisions": hits}


@pytest.fixture(scope="module")
def bridge_plan(tmp_path_factory):
    """(job, A-map plan) of the small bridge scene with the beam 30 mm up."""
    job = load_job(write_bridge_job(tmp_path_factory.mktemp("bridge")))
    ctx = job_context(job, workers=1)
    return job, ctx, plan(ctx, "amap")


@pytest.mark.slow
def test_bridge_needs_the_lean(bridge_plan):
    """The scene exercises the lean: under the beam no posture within 20° of the
    normal is free, and the plan leans there."""
    job, ctx, tp = bridge_plan
    mb = bridge_module()
    field = ctx.field
    pts = field.samples.points
    under = (pts[:, 0] > mb.BEAM_X0 + 2) & (pts[:, 0] < mb.BEAM_X1 - 2)
    lam = np.asarray(field.lam_grid)
    free_low = field.usable[:, :, lam <= np.radians(20.0)].any(axis=(1, 2))
    assert under.any() and not free_low[under].any()
    cc_under = (tp.cc[:, 0] > mb.BEAM_X0 + 2) & (tp.cc[:, 0] < mb.BEAM_X1 - 2)
    lean = np.degrees(np.arccos(np.clip(np.sum(tp.axes * tp.normals, axis=1), -1, 1)))
    assert cc_under.any() and lean[cc_under].min() > 20.0


@pytest.mark.slow
def test_bridge_plan_is_free(bridge_plan):
    """Every move the planner writes keeps the tool off the fixture and the holder off
    the part, and cuts no deeper than the verification's gouge limit."""
    job, _, tp = bridge_plan
    faults = motion_faults(job, tp)
    assert not faults["collisions"], faults["collisions"][:5]
    assert faults["gouge"] <= GOUGE_TOL, faults
