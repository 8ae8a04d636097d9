"""The pictures of the whole surface: the tilt map, the S-map field, the passes and the
remaining height, each a PNG whose numbers (its colour range, its counts, the max in its
title, kept in the PNG's ``sculptcam`` text chunk) come from the data it shows.

Small inputs: seeded synthetic arrays for the drawing functions, the tiny plane job
(13 × 11 samples) for `sculptcam run` and the commands' ``--plot``, and the same plane
under a bar for the obstacles' shadow.
"""

from __future__ import annotations

import json
import shutil
import sys

import numpy as np
import pytest
from helpers import write_tiny_job

from sculptcam.amap.plots import NARROW_SHARE, obstacle_shadow, tilt_map
from sculptcam.cli import main
from sculptcam.job import load_job
from sculptcam.pipeline.run import run_job
from sculptcam.pipeline.verify import verify_settings
from sculptcam.verify.plots import remaining_map

PNG = b"\x89PNG\r\n\x1a\n"


def facts(path) -> dict:
    """The numbers a picture states (its ``sculptcam`` PNG text chunk)."""
    from PIL import Image

    assert path.read_bytes()[:8] == PNG
    with Image.open(path) as image:
        return json.loads(image.text["sculptcam"])


def _grid(nu, nv, size=(20.0, 15.0)):
    x, y = np.meshgrid(np.linspace(0, size[0], nu), np.linspace(0, size[1], nv), indexing="ij")
    return np.stack([x.ravel(), y.ravel(), np.zeros(x.size)], axis=1)


def test_the_shadow_is_the_samples_under_an_obstacle_triangle():
    from matplotlib.path import Path

    rng = np.random.default_rng(25)
    points = _grid(41, 31)
    points[:, 2] = rng.uniform(-1.0, 1.0, len(points))
    above = np.array([[2.0, 1.0, 30.0], [17.0, 4.0, 30.0], [8.0, 13.0, 30.0]])
    below = np.array([[0.0, 0.0, -5.0], [20.0, 0.0, -5.0], [20.0, 15.0, -5.0]])
    # a tilted triangle through the samples' height: above some of them only
    tilted = np.array([[0.0, 8.0, -3.0], [20.0, 8.0, 3.0], [10.0, 15.0, 0.0]])
    got = obstacle_shadow(points, np.stack([above, below, tilted]))
    inside = Path(above[:, :2]).contains_points(points[:, :2])
    m = np.linalg.solve(np.c_[tilted[:, :2], np.ones(3)], tilted[:, 2])  # z = ax + by + c
    over = Path(tilted[:, :2]).contains_points(points[:, :2])
    over &= points @ np.array([m[0], m[1], 0.0]) + m[2] > points[:, 2]
    # points on an edge may go either way; away from the edges the sets agree
    expected = inside | over
    edge = Path(above[:, :2]).contains_points(points[:, :2], radius=0.05) != Path(
        above[:, :2]
    ).contains_points(points[:, :2], radius=-0.05)
    edge |= Path(tilted[:, :2]).contains_points(points[:, :2], radius=0.05) != Path(
        tilted[:, :2]
    ).contains_points(points[:, :2], radius=-0.05)
    assert expected[~edge].any() and (~expected[~edge]).any()
    np.testing.assert_array_equal(got[~edge], expected[~edge])
    assert not obstacle_shadow(points, below[None]).any()
    assert not obstacle_shadow(points, np.zeros((0, 3, 3))).any()


def test_the_tilt_map_states_the_a_maps_numbers(tmp_path):
    rng = np.random.default_rng(7)
    nu, nv, k, n = 9, 7, 12, 10
    m = nu * nv
    lam = rng.uniform(2.0, 40.0, (m, k))
    lam[rng.random((m, k)) < 0.3] = np.nan
    lam[[5, 17]] = np.nan  # two inaccessible samples
    lam[3] = np.nan
    lam[3, 4] = 1.5  # and one with a single free bin
    grid = np.arange(n) * 5.0
    feasible = grid[None, None, :] >= np.nan_to_num(lam, nan=1e9)[..., None]
    bound = rng.integers(1, 5, (m, k)).astype(np.int8)
    names = ("none", "ML", "LG", "RG", "GC", "max_tilt")
    shadow = np.zeros(m, dtype=bool)
    shadow[20:30] = True
    out = tmp_path / "tilt.png"
    drawn = tilt_map(
        out, _grid(nu, nv), (nu, nv), lam, bound, feasible, names, shadow=shadow, title="t"
    )
    assert facts(out) == json.loads(json.dumps(drawn))
    lowest = np.nanmin(np.where(np.isnan(lam), np.inf, lam), axis=1)
    accessible = np.isfinite(lowest)
    assert drawn["lambda_min_deg"] == [
        round(float(lowest[accessible].min()), 6),
        round(float(lowest[accessible].max()), 6),
    ]
    assert drawn["inaccessible"] == 2
    share = feasible.reshape(m, -1).mean(axis=1)
    assert drawn["narrow"] == int(np.count_nonzero(accessible & (share < NARROW_SHARE))) > 0
    assert drawn["shadowed"] == 10
    # the bound at each accessible sample's smallest λ_min bin, bin 0's elsewhere
    best = np.argmin(np.where(np.isnan(lam), np.inf, lam), axis=1)
    codes = bound[np.arange(m), best]
    assert drawn["bounds"] == {name: int(np.count_nonzero(codes == c)) for c, name in
                               enumerate(names)}  # fmt: skip


def test_the_remaining_map_states_the_refined_max(tmp_path):
    rng = np.random.default_rng(3)
    nu, nv = 30, 20
    points = _grid(nu, nv)
    coarse = rng.uniform(-0.001, 0.05, nu * nv)
    fine_points = points[:5] + 0.1
    fine = np.array([0.01, 0.0712346, 0.02, -0.003, 0.0])
    out = tmp_path / "remaining.png"
    drawn = remaining_map(
        out, points, coarse, (nu, nv), h=0.1, gouge_tol=0.005, fine_points=fine_points,
        fine_remaining=fine,
    )  # fmt: skip
    assert facts(out) == json.loads(json.dumps(drawn))
    assert drawn["max"] == "0.0712" and drawn["max_mm"] == 0.071235
    assert drawn["colour_mm"][1] == drawn["max_mm"]
    assert drawn["max_at"] == [round(float(c), 4) for c in fine_points[1]]
    # without refined blades the coarse max is the max
    drawn = remaining_map(out, points, coarse, (nu, nv), h=0.1, gouge_tol=0.005)
    assert drawn["max_mm"] == round(float(coarse.max()), 6)
    assert drawn["colour_mm"] == [-0.02, drawn["max_mm"]]


# --------------------------------------------------------------------------
# the tiny job end to end


@pytest.fixture(scope="module")
def tiny(tiny_job):
    """The tiny job run once (`run_job`, small verification): (job, its output folder)."""
    job = load_job(tiny_job)
    run_job(job, settings=verify_settings(job, max_blades=20_000))
    return job, tiny_job.parent / "out"


@pytest.mark.slow
def test_run_writes_pictures_whose_numbers_are_the_datas(tiny):
    from sculptcam.amap.amap import load_amap
    from sculptcam.pipeline.paths import job_context
    from sculptcam.toolpath.paths import read_paths
    from sculptcam.toolpath.plots import field_samples
    from sculptcam.toolpath.smap import smap_at

    job, out = tiny
    report = json.loads((out / "report.json").read_text())
    for name in ("amap.png", "smap.png", "paths.png", "remaining.png", "angles.png"):
        assert (out / name).read_bytes()[:8] == PNG, name
    # the remaining height: the report's max, formatted as the report formats it
    remaining = facts(out / "remaining.png")
    assert report["fine_blades"] > 0
    assert remaining["max"] == f"{report['max_scallop_mm']:.4f}"
    assert remaining["colour_mm"][1] == report["max_scallop_mm"]
    assert remaining["gouge_mm"] == report["max_gouge_mm"]
    # the tilt map's colour range: the A-map's smallest and largest λ_min
    amap = load_amap(out / "amap.npz")
    lowest = np.nanmin(amap.lambda_min_deg, axis=1)
    tilt = facts(out / "amap.png")
    assert tilt["lambda_min_deg"] == [float(lowest.min()), float(lowest.max())]
    assert tilt["inaccessible"] == 0 and tilt["shadowed"] == 0
    # the S-map field's colour range: the least PCR of each sample's own S-map
    ctx = job_context(job, out)
    smp = ctx.field.samples
    idx = field_samples(smp.shape, 25)
    least = [
        smap_at(ctx.field, smp.points[i], smp.normals[i], job.cutter.radius).best()[1] for i in idx
    ]
    field = facts(out / "smap.png")
    assert field["strokes"] == idx.size == smp.m
    assert field["pcr_per_mm"] == [round(min(least), 9), round(max(least), 9)]
    # the passes
    tp = read_paths(out / "paths.json")
    drawn = facts(out / "paths.png")
    assert drawn["passes"] == tp.passes == report["path_metrics"]["passes"]
    assert drawn["needles"] == len(range(0, len(tp.cc), drawn["every"]))


@pytest.mark.slow
def test_the_commands_draw_the_pictures_run_draws(tiny, tmp_path, capsys):
    job, out = tiny
    folder = tmp_path / "again"
    folder.mkdir()
    for name in ("samples.npz", "amap.npz", "paths.json"):
        shutil.copy(out / name, folder / name)
    job_file = str(job.path)
    assert main(["paths", job_file, "-o", str(folder), "--plot", str(folder / "p.png"), "-q"]) == 0
    assert (folder / "p.png").read_bytes() == (out / "paths.png").read_bytes()
    assert main(["amap", job_file, "-o", str(folder), "--plot", str(folder / "a.png"), "-q"]) == 0
    assert (folder / "a.png").read_bytes() == (out / "amap.png").read_bytes()
    assert main(["smap", job_file, "-o", str(folder), "--plot", str(folder / "s.png"), "-q"]) == 0
    assert (folder / "s.png").read_bytes() == (out / "smap.png").read_bytes()
    capsys.readouterr()
    # one point: the per-point plots
    args = ["-o", str(folder), "--at", "0.5,0.5", "-q", "--plot"]
    assert main(["amap", job_file, *args, str(folder / "a1.png")]) == 0
    assert main(["smap", job_file, *args, str(folder / "s1.png")]) == 0
    for name in ("a1.png", "s1.png"):
        assert (folder / name).read_bytes()[:8] == PNG
    capsys.readouterr()
    assert main(["smap", job_file, "-o", str(folder)]) == 2
    assert "--at" in capsys.readouterr().err


def test_amap_plot_without_at_draws_the_whole_surface_with_the_shadow(tmp_path, capsys):
    import trimesh

    job_file = write_tiny_job(tmp_path)
    bar = trimesh.creation.box(extents=(40.0, 3.0, 3.0))
    bar.apply_translation((10.0, 8.25, 40.0))
    bar.export(tmp_path / "bar.stl")
    text = job_file.read_text().replace("output: out\n", "obstacles: [bar.stl]\noutput: out\n")
    job_file.write_text(text)
    picture = tmp_path / "tilt.png"
    assert main(["amap", str(job_file), "--plot", str(picture), "--json", "-q"]) == 0
    printed = json.loads(capsys.readouterr().out)
    drawn = facts(picture)
    assert printed["plot"] == {"file": str(picture), **drawn}
    # the samples under the bar: its y from 6.75 to 9.75 mm over the plane's 11 rows
    y = np.linspace(0.0, 15.0, 11)
    assert drawn["shadowed"] == 13 * int(np.count_nonzero((y > 6.75) & (y < 9.75))) == 26
    from sculptcam.amap.amap import load_amap

    amap = load_amap(tmp_path / "out" / "amap.npz")
    lowest = np.nanmin(amap.lambda_min_deg, axis=1)
    assert drawn["lambda_min_deg"] == [float(lowest.min()), float(lowest.max())]
    assert drawn["lambda_min_deg"][1] > drawn["lambda_min_deg"][0]  # the bar makes it lean


if __name__ == "__main__":  # pragma: no cover
    sys.exit(pytest.main([__file__, "-q"]))
