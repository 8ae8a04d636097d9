"""Job files: defaults, path resolution, frozen results, input keys."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest
import yaml

from sculptcam.errors import InputError
from sculptcam.job import load_job, machine_path
from sculptcam.pipeline.artifacts import stage_keys

MINIMAL = {
    "surface": {"file": "s.yaml"},
    "cutter": {"radius": 3.0, "corner_radius": 0.0, "length": 20.0},
}


def write(folder: Path, job: dict, name="job.yaml") -> Path:
    (folder / "s.yaml").write_text("placeholder surface bytes\n")
    path = folder / name
    path.write_text(yaml.safe_dump(job))
    return path


def test_defaults(tmp_path):
    job = load_job(write(tmp_path, MINIMAL))
    assert job.name == "job"
    assert job.surface.file == (tmp_path / "s.yaml").resolve()
    assert job.surface.index == 0 and job.surface.normal == "auto"
    assert job.surface.domain == ((0.0, 1.0), (0.0, 1.0))
    assert job.tolerances.profile == 0.1 and job.tolerances.scallop == 0.1
    assert job.tolerances.inward == 0.002
    assert job.tolerances.outward is None
    assert job.tolerances.outward_resolved == pytest.approx(0.02)  # min(τ, h / 5)
    assert (job.sampling.u, job.sampling.v) == (201, 201)
    assert (job.amap.theta_bins, job.amap.lambda_step, job.amap.max_tilt) == (72, 1.0, 90.0)
    assert job.strategy == "amap"
    assert job.machine.name == "xyzac-trt.yaml" and job.machine.is_file()
    assert job.post.part_origin is None and job.post.tcp is False
    assert job.linearize_tol == pytest.approx(0.002)  # min(τ/10, inward)
    assert job.output == (tmp_path / "out" / "job").resolve()
    assert job.obstacles == () and job.cutter.holder == ()


def test_paths_resolve_relative_to_job_file(tmp_path, monkeypatch):
    sub = tmp_path / "jobs"
    sub.mkdir()
    (sub / "m.stl").write_text("solid x\nendsolid x\n")
    job = dict(MINIMAL, obstacles=["m.stl"], output="result", name="seat")
    path = write(sub, job)
    monkeypatch.chdir(tmp_path)  # the working directory must not matter
    loaded = load_job(Path("jobs") / "job.yaml")
    assert loaded.path == path.resolve()
    assert loaded.obstacles == ((sub / "m.stl").resolve(),)
    assert loaded.output == (sub / "result").resolve()
    assert loaded.name == "seat"


def test_fields_read_and_frozen(tmp_path):
    job = dict(MINIMAL)
    job["post"] = {"part_origin": [1, 2.5, 3], "tcp": True, "linearize_tol": 0.002}
    job["cutter"] = {
        "radius": 5,
        "corner_radius": 5,
        "length": 30,
        "holder": [{"radius": 8, "length": 10}, {"radius": 12, "length": 40}],
    }
    loaded = load_job(write(tmp_path, job))
    assert loaded.post.part_origin == (1.0, 2.5, 3.0)
    assert loaded.linearize_tol == 0.002
    assert loaded.cutter.torus_radius == 0.0  # ball-end
    assert loaded.cutter.total_length == 80.0
    with pytest.raises(dataclasses.FrozenInstanceError):
        loaded.name = "other"


def test_integer_where_number_expected_is_fine_but_bool_is_not(tmp_path):
    job = dict(MINIMAL, tolerances={"scallop": 1})
    assert load_job(write(tmp_path, job)).tolerances.scallop == 1.0
    job = dict(MINIMAL, tolerances={"scallop": True})
    with pytest.raises(InputError, match="tolerances.scallop: expected a number"):
        load_job(write(tmp_path, job))


def test_machine_path_by_file(tmp_path):
    (tmp_path / "m.yaml").write_text("x: 1\n")
    assert machine_path("m.yaml", tmp_path / "job.yaml") == (tmp_path / "m.yaml").resolve()
    with pytest.raises(InputError, match="unknown machine 'nope'.*xyzac-trt"):
        machine_path("nope", tmp_path / "job.yaml")


def test_stage_keys_follow_their_inputs(tmp_path):
    base = load_job(write(tmp_path, MINIMAL))
    keys = stage_keys(base)
    assert stage_keys(load_job(base.path)) == keys  # deterministic
    # A post setting changes only the post key.
    changed = load_job(write(tmp_path, dict(MINIMAL, post={"feed": 1000})))
    k2 = stage_keys(changed)
    assert k2["samples"] == keys["samples"] and k2["amap"] == keys["amap"]
    assert k2["paths"] == keys["paths"] and k2["post"] != keys["post"]
    # A cutter change invalidates the A-map and everything after it, not the samples.
    changed = load_job(write(tmp_path, dict(MINIMAL, cutter=dict(MINIMAL["cutter"], radius=4))))
    k3 = stage_keys(changed)
    assert k3["samples"] == keys["samples"] and k3["amap"] != keys["amap"]
    assert k3["paths"] != keys["paths"] and k3["post"] != keys["post"]
    # Editing the surface file invalidates everything.
    (tmp_path / "s.yaml").write_text("other bytes\n")
    k4 = stage_keys(load_job(base.path))
    assert all(k4[s] != keys[s] for s in keys)


def test_outward_is_given_or_the_smaller_of_tau_and_a_fifth_of_h(tmp_path):
    job = dict(MINIMAL, tolerances={"profile": 0.01, "scallop": 0.1})
    assert load_job(write(tmp_path, job)).tolerances.outward_resolved == pytest.approx(0.01)
    job = dict(MINIMAL, tolerances={"profile": 0.1, "scallop": 0.1, "outward": 0.03})
    loaded = load_job(write(tmp_path, job))
    assert loaded.tolerances.outward_resolved == pytest.approx(0.03)
    # a changed stand-off re-plans the paths
    from sculptcam.pipeline.artifacts import stage_keys

    assert stage_keys(loaded)["paths"] != stage_keys(load_job(write(tmp_path, MINIMAL)))["paths"]
