"""Sampling stage: grid over the domain, artifact reuse and staleness, committed samples current."""

from __future__ import annotations

import importlib.util
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from sculptcam.cli import main
from sculptcam.errors import StaleArtifactError
from sculptcam.geometry.analytic import cylinder
from sculptcam.geometry.surface import load_surface
from sculptcam.job import load_job
from sculptcam.pipeline.artifacts import require_current, stage_keys
from sculptcam.pipeline.sample import samples_for
from sculptcam.samples import load_samples
from sculptcam.sampling import curvature_kinds, sample_surface

ROOT = Path(__file__).resolve().parents[1]
CHAIR = ROOT / "samples" / "chair_seat"


def _builder():
    spec = importlib.util.spec_from_file_location("make_samples", ROOT / "samples/make_samples.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.slow
def test_committed_samples_are_current(tmp_path):
    """`samples/make_samples.py` rebuilds the committed samples: every file to the byte
    but the chair seat's fitted surface, whose least-squares control points depend in
    their last digits on the BLAS build (1.7e-13 mm on one machine): those agree to
    1e-9 mm, its knots, degrees and weights exactly."""
    import yaml

    report = _builder().build(tmp_path)
    assert report["max_deviation_mm"] <= 0.005
    fitted = "chair_seat/chair_seat.surface.yaml"
    for rel in [
        "chair_seat/arch.stl",
        "chair_seat/fit.json",
        "chair_seat/job.yaml",
        *(f"analytic/{p.name}" for p in (ROOT / "samples/analytic").iterdir()),
    ]:
        assert (tmp_path / rel).read_bytes() == (ROOT / "samples" / rel).read_bytes(), rel
    new = yaml.safe_load((tmp_path / fitted).read_text())
    old = yaml.safe_load((ROOT / "samples" / fitted).read_text())
    assert {k: v for k, v in new.items() if k != "control_points"} == {
        k: v for k, v in old.items() if k != "control_points"
    }
    np.testing.assert_allclose(new["control_points"], old["control_points"], rtol=0, atol=1e-9)


def test_fit_report_is_honest():
    """The committed fit report matches an independent check on a random point set."""
    module = _builder()
    surface = load_surface(CHAIR / "chair_seat.surface.yaml")
    rng = np.random.default_rng(7)
    u, v = rng.uniform(0, 160, 20000), rng.uniform(0, 140, 20000)
    p = surface.evaluate(u, v)
    dev = np.abs(p[:, 2] - module.seat_height(p[:, 0], p[:, 1])).max()
    reported = json.loads((CHAIR / "fit.json").read_text())["max_deviation_mm"]
    assert dev <= reported * 1.05 + 1e-9
    assert np.allclose(p[:, 0], u, atol=1e-9) and np.allclose(p[:, 1], v, atol=1e-9)


def test_grid_covers_the_sub_domain_in_u_major_order():
    surf = cylinder(20.0, 50.0, 90.0)
    (u0, u1), (v0, v1) = surf.domain
    s = sample_surface(surf, ((0.25, 0.75), (0.0, 0.5)), 5, 3)
    assert s.shape == (5, 3) and s.m == 15
    assert np.isclose(s.uv[0, 0], u0 + 0.25 * (u1 - u0)) and np.isclose(s.uv[0, 1], v0)
    assert np.isclose(s.uv[-1, 0], u0 + 0.75 * (u1 - u0))
    assert np.isclose(s.uv[-1, 1], v0 + 0.5 * (v1 - v0))
    assert np.isclose(s.uv[1, 0], s.uv[0, 0]) and s.uv[1, 1] > s.uv[0, 1]  # v varies fastest
    # Concave trough: κ_max = 1/ρ, κ_min = 0 everywhere; normals toward the axis side.
    assert np.allclose(s.k_max, 1 / 20.0, atol=1e-9) and np.allclose(s.k_min, 0, atol=1e-9)
    assert np.allclose(np.einsum("mij,mkj->mik", s.frames, s.frames), np.eye(3), atol=1e-12)


def test_curvature_kinds():
    k_max = np.array([0.1, 0.0, 0.1, -0.1, 0.0])
    k_min = np.array([0.05, -0.1, -0.1, -0.2, 0.0])
    kinds = curvature_kinds(k_max, k_min)
    assert kinds == {"concave": 0.2, "convex": 0.4, "saddle": 0.2, "flat": 0.2}


def _chair_copy(tmp_path, sampling=(21, 19)) -> Path:
    for name in ("chair_seat.surface.yaml", "arch.stl"):
        shutil.copy(CHAIR / name, tmp_path / name)
    text = (
        (CHAIR / "job.yaml")
        .read_text()
        .replace("sampling: {u: 201, v: 201}", f"sampling: {{u: {sampling[0]}, v: {sampling[1]}}}")
    )
    (tmp_path / "job.yaml").write_text(text)
    return tmp_path / "job.yaml"


def test_samples_artifact_reuse_and_staleness(tmp_path):
    job = load_job(_chair_copy(tmp_path))
    out = tmp_path / "o"
    first, reused = samples_for(job, out)
    assert not reused and (out / "samples.npz").is_file()
    again, reused = samples_for(job, out)
    assert reused and np.array_equal(again.points, first.points)
    assert again.meta["key"] == stage_keys(job)["samples"]
    # A changed grid makes the artifact stale; a reader naming the old key refuses it.
    job2 = load_job(_chair_copy(tmp_path, (11, 11)))
    with pytest.raises(StaleArtifactError, match="samples.npz"):
        require_current(out / "samples.npz", stage_keys(job2)["samples"], "sample")
    third, reused = samples_for(job2, out)
    assert not reused and third.shape == (11, 11)
    assert load_samples(out / "samples.npz").shape == (11, 11)


def test_sample_command_json_shows_all_curvature_kinds(tmp_path, capsys):
    job = _chair_copy(tmp_path, (41, 41))
    assert main(["sample", str(job), "-o", str(tmp_path / "o"), "--json", "-q"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["points"] == 41 * 41
    kinds = summary["curvature_kinds"]
    assert kinds["concave"] > 0.1 and kinds["convex"] > 0.01 and kinds["saddle"] > 0.1
    assert sum(kinds.values()) == pytest.approx(1.0)
    with np.load(tmp_path / "o" / "samples.npz") as data:
        assert set(data.files) >= {
            "uv",
            "points",
            "normals",
            "k_max",
            "k_min",
            "frames",
            "shape",
            "meta",
        }
        assert data["frames"].shape == (41 * 41, 3, 3)
