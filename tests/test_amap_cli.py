"""The amap stage and commands: artifact, reuse, one-point view, plot, inaccessible
points, cutter selection; and the chair seat against the brute-force twin."""

import json
from pathlib import Path

import numpy as np
import pytest

from sculptcam.cli import main
from sculptcam.errors import UnsafeError
from sculptcam.geometry.surface import NurbsSurface, save_surface

CUTTER = "{radius: 6.0, corner_radius: 0.5, length: 35.0, holder: [{radius: 10.0, length: 30.0}]}"


def ridge_surface() -> NurbsSurface:
    """A 60 × 30 mm sheet with a ridge near u ≈ 0.75: concave valleys of radius ≈ 10 mm."""
    n = 10
    x, y = np.meshgrid(np.linspace(0, 60, n), np.linspace(0, 30, 6), indexing="ij")
    z = np.zeros_like(x)
    z[7, :] = 6.0
    ku = np.concatenate([[0] * 4, np.linspace(0, 1, n - 2)[1:-1], [1] * 4])
    kv = np.concatenate([[0] * 4, np.linspace(0, 1, 4)[1:-1], [1] * 4])
    return NurbsSurface(3, 3, ku, kv, np.stack([x, y, z], -1), np.ones((n, 6)))


def write_job(folder: Path, cutter=CUTTER, domain="{u: [0, 1], v: [0, 1]}", name="ridge"):
    save_surface(folder / "ridge.yaml", ridge_surface())
    path = folder / f"{name}.job.yaml"
    path.write_text(
        f"name: {name}\n"
        f"surface: {{file: ridge.yaml, domain: {domain}}}\n"
        f"cutter: {cutter}\n"
        "sampling: {u: 31, v: 7}\n"
        "amap: {theta_bins: 24, lambda_step: 5.0}\n"
        f"output: out_{name}\n"
    )
    return path


def test_amap_command_writes_the_artifact_and_reuses_it(tmp_path, capsys):
    from sculptcam.job import load_job
    from sculptcam.pipeline.artifacts import stage_keys

    job = write_job(tmp_path)
    out = tmp_path / "out"
    assert main(["amap", str(job), "-o", str(out), "--json", "-q", "--workers", "1"]) == 0
    captured = capsys.readouterr()
    assert captured.err == ""
    info = json.loads(captured.out)
    assert info["reused"] is False and info["points"] == 31 * 7
    with np.load(out / "amap.npz") as data:
        meta = json.loads(str(data["meta"]))
        np.testing.assert_array_equal(data["theta_deg"], 15.0 * np.arange(24))
        np.testing.assert_array_equal(data["lambda_deg"], 5.0 * np.arange(19))
        assert data["feasible"].shape == (217, 24, 3) and data["feasible"].dtype == np.uint8
        assert data["lambda_min_deg"].shape == (217, 24)
        assert data["bound_min"].dtype == np.int8 and data["bound_max"].shape == (217, 24)
        assert meta["bound_names"] == ["none", "ML", "LG", "RG", "GC", "max_tilt"]
        assert meta["key"] == stage_keys(load_job(job))["amap"]
        feasible = np.unpackbits(data["feasible"], axis=-1, count=19).astype(bool)
        # λ_min is the first feasible λ of each bin.
        first = np.where(feasible.any(-1), 5.0 * np.argmax(feasible, -1), np.nan)
        np.testing.assert_array_equal(first, data["lambda_min_deg"])
    # Current: reused, nothing recomputed; the progress bar shows without -q.
    assert main(["amap", str(job), "-o", str(out), "--json", "--workers", "1"]) == 0
    captured = capsys.readouterr()
    assert json.loads(captured.out)["reused"] is True
    assert "reused" in captured.err
    assert main(["amap", str(job), "-o", str(out), "--force", "--workers", "1"]) == 0
    # not a terminal: the log form, a line per tenth, the last one complete
    assert "amap: 100% (" in capsys.readouterr().err


def test_amap_at_one_point_prints_json_and_plots(tmp_path, capsys):
    job = write_job(tmp_path)
    png = tmp_path / "a.png"
    args = ["amap", str(job), "--at", "0.2,0.5", "--json", "--plot", str(png), "-q"]
    assert main(args) == 0
    info = json.loads(capsys.readouterr().out)
    keys = {"u", "v", "point", "normal", "frame", "theta_deg", "lambda_deg", "feasible"}
    keys |= {"lambda_min_deg", "lambda_max_deg", "bound_min", "bound_max"}
    assert keys <= set(info)
    assert (info["u"], info["v"]) == (0.2, 0.5)
    assert len(info["feasible"]) == 24 and all(len(row) == 19 for row in info["feasible"])
    assert set(info["bound_min"]) <= {"none", "ML", "LG", "RG", "GC", "max_tilt"}
    surface = ridge_surface()
    u, v = surface.from_normalized(np.array([0.2]), np.array([0.5]))
    np.testing.assert_allclose(info["point"], surface.evaluate(u, v)[0], atol=1e-9)
    np.testing.assert_allclose(np.abs(info["normal"]), [0, 0, 1], atol=1e-9)  # the flat part
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # without --at, the whole surface's tilt map (a picture of its own)
    whole = tmp_path / "whole.png"
    assert main(["amap", str(job), "--plot", str(whole), "-q"]) == 0
    assert whole.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and whole.read_bytes() != png.read_bytes()
    assert main(["amap", str(job), "--at", "1.5,0.2"]) == 2


def test_inaccessible_points_are_reported_and_refused(tmp_path, capsys):
    from sculptcam.amap.regions import inaccessible_report, require_accessible
    from sculptcam.job import load_job
    from sculptcam.pipeline.amap import amap_for
    from sculptcam.pipeline.sample import samples_for

    ball = "{radius: 12.0, corner_radius: 12.0, length: 40.0}"  # 1/12 < κ of the valleys
    job_path = write_job(tmp_path, cutter=ball, name="ball")
    assert main(["amap", str(job_path), "--json", "-q", "--workers", "1"]) == 0
    report = json.loads(capsys.readouterr().out)["inaccessible"]
    assert report["count"] > 0 and report["bounds"].get("LG", 0) > 0
    region = report["regions"][0]
    assert 0.55 <= region["u"][0] <= region["u"][1] <= 0.8 and region["bound"] == "LG"
    job = load_job(job_path)
    amap, reused = amap_for(job, workers=1)
    samples, _ = samples_for(job)
    assert reused and inaccessible_report(amap, samples) == report
    with pytest.raises(UnsafeError) as err:
        require_accessible(amap, samples)
    assert "u 0." in str(err.value) and "LG" in str(err.value)
    # Restricting the domain away from the valleys makes every point accessible.
    job = load_job(write_job(tmp_path, cutter=ball, domain="{u: [0, 0.45], v: [0, 1]}", name="b2"))
    amap, _ = amap_for(job, workers=1)
    samples, _ = samples_for(job)
    require_accessible(amap, samples)


def test_select_cutter_reports_the_largest_accessible_and_why_others_fail(tmp_path, capsys):
    job = write_job(tmp_path)
    tools = tmp_path / "tools.yaml"
    tools.write_text(
        "- {name: ball 12, radius: 12, corner_radius: 12, length: 40}\n"
        "- {name: small, radius: 3, corner_radius: 0.5, length: 20}\n"
        "- {name: bull 6, radius: 6, corner_radius: 0.5, length: 35}\n"
    )
    assert main(["select-cutter", str(job), "--tools", str(tools), "--json", "-q",
                 "--workers", "1"]) == 0  # fmt: skip
    result = json.loads(capsys.readouterr().out)
    assert result["selected"] == "bull 6"
    assert [t["name"] for t in result["tools"]] == ["ball 12", "bull 6", "small"]
    rejected = result["tools"][0]
    assert not rejected["accessible"] and rejected["count"] > 0
    assert rejected["regions"][0]["bound"] == "LG"
    bad = tmp_path / "bad.yaml"
    bad.write_text("- {radius: 3, corner_radius: 4, length: 20}\n")
    assert main(["select-cutter", str(job), "--tools", str(bad)]) == 2
    assert "tools[0].corner_radius" in capsys.readouterr().err


@pytest.fixture(scope="module")
def seat(chair_seat_41_inputs):
    """The chair seat on a 41 × 41 grid, 24 θ bins, 3° steps (a subset of the benchmark)."""
    from sculptcam.amap.amap import make_scene

    job, samples, inputs = chair_seat_41_inputs
    scene = make_scene(job.cutter, job.amap, samples.points, inputs["obstacle_points"],
                       tol=inputs["tol"], margin=inputs["margin"],
                       refine_points=inputs["refine"])  # fmt: skip
    return job, samples, inputs, scene


@pytest.mark.slow
def test_chair_seat_against_the_twin_gc_under_the_arch(seat):
    from twins.amap_brute import brute_reasons

    from sculptcam.amap.amap import BOUND_NAMES, _reasons, bounds, make_scene
    from sculptcam.amap.gouge import curvature_tolerance

    job, samples, inputs, scene = seat
    # (u, v) = (0.5, 0.75): under the arch's crown; (0.5, 0.2): the front of the seat.
    index = [20 * 41 + 30, 20 * 41 + 8]
    sub = samples.subset(index)
    kt = curvature_tolerance(job.cutter, inputs["tol"])
    fast = _reasons(scene, sub.points, sub.frames, sub.k_max, sub.k_min,
                    inputs["tilt_range_deg"], kt)  # fmt: skip
    brute = brute_reasons(sub, job.cutter, scene.theta_deg, scene.lam_deg,
                          inputs["tilt_range_deg"], samples.points, inputs["obstacle_points"],
                          tol=inputs["tol"], margin=inputs["margin"],
                          refine_points=inputs["refine"])  # fmt: skip
    assert not ((fast == 0) & (brute != 0)).any()
    assert (fast != brute).sum() <= 0.01 * fast.size
    _, _, bmin, bmax = bounds(fast, scene.lam_deg)
    under = {BOUND_NAMES[c] for c in np.concatenate([bmin[0], bmax[0]])}
    assert "GC" in under
    assert (fast[0] == 4).sum() > (fast[1] == 4).sum()
    # Without the arch: under it, λ_max rises in some bins (the arch bounded
    # them); at the front nothing changes, though GC bounds λ_max there too:
    # the seat's own (tilted far, the flank or holder meets the seat).
    bare = make_scene(job.cutter, job.amap, samples.points, None, tol=inputs["tol"],
                      margin=0.0, refine_points=inputs["refine"])  # fmt: skip
    alone = _reasons(bare, sub.points, sub.frames, sub.k_max, sub.k_min,
                     inputs["tilt_range_deg"], kt)  # fmt: skip
    _, lmax, _, _ = bounds(fast, scene.lam_deg)
    _, lmax_alone, _, bmax_alone = bounds(alone, scene.lam_deg)
    arch_made = (bmax == 4) & (lmax < lmax_alone)
    assert arch_made[0].any()
    assert not arch_made[1].any() and (bmax[1] == 4).any()
    np.testing.assert_array_equal(fast[1], alone[1])
    np.testing.assert_array_equal(bmax[1], bmax_alone[1])
    # The arch only ever removes postures.
    assert not ((fast == 0) & (alone != 0)).any()
