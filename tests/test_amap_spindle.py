"""The A-map stage's tool: the spindle above the holder (sculptcam.tool) and ML's travel."""

import numpy as np
import pytest
import trimesh
from helpers import plane_yaml

from sculptcam.job import load_job
from sculptcam.pipeline.amap import amap_for, job_inputs
from sculptcam.pipeline.sample import samples_for


def _job(tmp_path, machine=None):
    (tmp_path / "plane.yaml").write_text(plane_yaml(40, 40))
    # a roof over x, y in 15…25 at 40…42 mm: above the tool's top (20 + 10 mm)
    roof = trimesh.creation.box(bounds=np.array([[15.0, 15.0, 40.0], [25.0, 25.0, 42.0]]))
    roof.export(tmp_path / "roof.stl")
    extra = f"machine: {machine}\n" if machine else ""
    (tmp_path / "job.yaml").write_text(
        "name: roof\nsurface: {file: plane.yaml}\nobstacles: [roof.stl]\n"
        "cutter: {radius: 3, corner_radius: 3, length: 20, holder: [{radius: 5, length: 10}]}\n"
        "sampling: {u: 5, v: 5}\namap: {theta_bins: 12, lambda_step: 10, max_tilt: 60}\n"
        + extra
        + "output: out\n"
    )
    return load_job(tmp_path / "job.yaml")


def test_a_roof_above_the_holder_blocks_the_spindle_under_it(tmp_path):
    job = _job(tmp_path)
    amap, _ = amap_for(job, workers=1)
    samples, _ = samples_for(job, None)
    under = np.flatnonzero(np.all(np.abs(samples.points[:, :2] - 20.0) < 1e-9, axis=1))
    corner = np.flatnonzero(np.all(samples.points[:, :2] < 1e-9, axis=1))
    assert under.size == 1 and corner.size == 1
    gc = amap.bound_names.index("GC")
    # under the roof the upright tool's spindle runs into it; tilted 30° it clears
    assert not amap.feasible[under[0], :, 0].any()
    assert (amap.bound_min[under[0]] == gc).all()
    assert amap.feasible[under[0], :, 3].all()
    # the corner sees nothing above it
    assert amap.feasible[corner[0], :, 0].all()
    # the tool the stage used: the job's holder continued by the spindle, both
    # grown by the default holder clearance (1 mm)
    tool = job_inputs(job, samples)["cutter"]
    assert [h.radius for h in tool.holder] == [6.0, 6.0]
    assert tool.holder[0].length == 10.0
    assert amap.meta["cutter"]["holder"][-1]["length"] > 42.0


def test_travel_limits_reject_what_the_tilt_range_allows(tmp_path):
    # a short-travel copy of the reference machine: X ±25, so the plate's far corner
    # (auto setup: the plate centred on C, corners at ±20 in X and Y) is inside upright
    # but not tilted 60° outward, where the tip swings beyond X
    from pathlib import Path

    import yaml

    src = Path(__file__).resolve().parents[1] / "configs/machines/xyzac-trt.yaml"
    data = yaml.safe_load(src.read_text())
    data["axes"]["X"].update(min=-25, max=25)
    data["axes"]["Y"].update(min=-25, max=25)
    (tmp_path / "short.yaml").write_text(yaml.safe_dump(data))
    job = _job(tmp_path, "short.yaml")
    amap, _ = amap_for(job, workers=1)
    samples, _ = samples_for(job, None)
    reach = job_inputs(job, samples)["reach"]
    assert np.allclose(reach.part_origin[:2], (-20.0, -20.0))
    assert amap.feasible[:, :, 0].any()
    ml = amap.bound_names.index("ML")
    top = amap.lambda_max_deg
    # some bins stop short of max_tilt because of the travel, never of the tilt range
    assert np.nanmin(top) < 60.0 and (amap.bound_max == ml).any()


def _wall_job(tmp_path, clearance):
    (tmp_path / "plane.yaml").write_text(plane_yaml(40, 40))
    # a tall wall at x ≥ 46: the samples at x = 40 are 6 mm from it, at x = 30 16 mm
    wall = trimesh.creation.box(bounds=np.array([[46.0, -10.0, -5.0], [60.0, 50.0, 50.0]]))
    wall.export(tmp_path / "wall.stl")
    (tmp_path / "job.yaml").write_text(
        "name: wall\nsurface: {file: plane.yaml}\nobstacles: [wall.stl]\n"
        "cutter: {radius: 3, corner_radius: 3, length: 20, holder: [{radius: 5, length: 10}]}\n"
        "sampling: {u: 5, v: 5}\n"
        f"amap: {{theta_bins: 12, lambda_step: 10, max_tilt: 60, holder_clearance: {clearance}}}\n"
        "output: out\n"
    )
    return load_job(tmp_path / "job.yaml")


@pytest.mark.slow
def test_holder_clearance_keeps_the_holder_that_far_from_a_wall(tmp_path):
    # upright, the holder (radius 5) is 1 mm from the wall at x = 40: allowed with no
    # clearance, refused with 2 mm; 16 mm away (x = 30) both allow it
    near, far = [], []
    for c in (0.0, 2.0):
        folder = tmp_path / f"c{c:g}"
        folder.mkdir()
        job = _wall_job(folder, c)
        amap, _ = amap_for(job, workers=1)
        samples, _ = samples_for(job, None)
        x = samples.points[:, 0]
        near.append(amap.feasible[np.isclose(x, 40.0)][:, :, 0])
        far.append(amap.feasible[np.isclose(x, 30.0)][:, :, 0])
        tool = job_inputs(job, samples)["cutter"]
        assert [h.radius for h in tool.holder] == [5.0 + c, 5.0 + c]
        assert tool.radius == 3.0
    assert near[0].all() and not near[1].any()
    assert far[0].all() and far[1].all()
