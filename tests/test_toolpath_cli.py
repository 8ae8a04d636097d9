"""The smap, paths and compare commands on a small flat job (A-map computed for real)."""

import json
from pathlib import Path

import numpy as np
import pytest

from sculptcam.cli import main
from sculptcam.cli.compare import MOTION_ROWS
from sculptcam.toolpath.metrics import KEYS

ROOT = Path(__file__).resolve().parents[1]

# the A-map and paths of a small flat job are computed for real, once per command
pytestmark = pytest.mark.slow

#: the central 40 % of the surface in u and v (the plate: x ∈ [−20, 20], y ∈ [−16, 16] mm)
JOB = """\
name: flat
surface: {{file: {surface}, domain: {{u: [0.3, 0.7], v: [0.3, 0.7]}}}}
cutter: {{radius: 6.0, corner_radius: 2.0, length: 30.0}}
tolerances: {{profile: 0.05, scallop: 0.05}}
sampling: {{u: 15, v: 13}}
amap: {{theta_bins: 12, lambda_step: 10.0, max_tilt: 30.0}}
output: out
"""


@pytest.fixture(scope="module")
def job(tmp_path_factory):
    folder = tmp_path_factory.mktemp("flatjob")
    path = folder / "job.yaml"
    path.write_text(JOB.format(surface=ROOT / "samples/analytic/plane.surface.yaml"))
    return path


def run_json(capsys, *args):
    capsys.readouterr()
    assert main(list(args)) == 0
    return json.loads(capsys.readouterr().out)


def test_paths_writes_keyed_file_reuses_it_and_reruns_byte_identical(job, capsys):
    from sculptcam.job import load_job
    from sculptcam.pipeline.artifacts import is_current, stage_keys

    out = run_json(capsys, "paths", str(job), "--json", "-q")
    path = Path(out["file"])
    assert path.name == "paths.json" and not out["reused"]
    data = json.loads(path.read_text())
    key = stage_keys(load_job(job))["paths"]
    assert data["inputs_key"] == key and is_current(path, key)
    assert data["strategy"] == "amap" and data["units"] == "mm"
    assert set(data["metrics"]) == set(KEYS)
    first = path.read_bytes()
    again = run_json(capsys, "paths", str(job), "--json", "-q")
    assert again["reused"]
    forced = run_json(capsys, "paths", str(job), "--json", "-q", "--force")
    assert not forced["reused"]
    assert path.read_bytes() == first
    # flat plate, tool led by one λ step (10°) along X: 40 mm passes along X; the
    # strips of a tilted tool do not reach the pass ends' corners, so at most two
    # edge passes run along the X = ±20 edges
    m = out["metrics"]
    assert m["avg_pcr_per_mm"] == 0.0
    lengths, edges = [], 0
    for p in data["passes"]:
        cc = np.asarray(p["cc"])
        if np.ptp(cc[:, 0]) < 1e-6:
            edges += 1
            assert abs(abs(cc[0, 0]) - 20.0) < 1e-6
        else:
            assert np.ptp(cc[:, 1]) < 1e-6
            lengths.append(np.linalg.norm(np.diff(cc, axis=0), axis=1).sum())
    assert edges <= 2 and np.allclose(lengths, 40.0, rtol=1e-5)


def test_strategy_override_writes_its_own_file(job, capsys):
    import dataclasses

    from sculptcam.job import load_job
    from sculptcam.pipeline.artifacts import stage_keys

    out = run_json(capsys, "paths", str(job), "--strategy", "isoplanar", "--json", "-q")
    path = Path(out["file"])
    assert path.name == "paths.isoplanar.json" and out["strategy"] == "isoplanar"
    other = dataclasses.replace(load_job(job), strategy="isoplanar")
    assert json.loads(path.read_text())["inputs_key"] == stage_keys(other)["paths"]


def test_compare_json_has_both_strategies_and_ratios(job, capsys):
    out = run_json(capsys, "compare", str(job), "--json", "-q")
    assert set(out) == {"amap", "isoplanar", "ratio"}
    for name in ("amap", "isoplanar"):
        # the plan's metrics and its posted program's motion rows
        assert set(out[name]) == set(KEYS) | {key for key, _, _ in MOTION_ROWS}
        assert out[name]["time_min"] == pytest.approx(
            out[name]["cutting_min"] + out[name]["links_min"] + out[name]["reorientation_min"],
            abs=3e-4,
        )
    ratio = out["amap"]["passes"] / out["isoplanar"]["passes"]
    assert out["ratio"]["passes"] == pytest.approx(ratio)


def test_smap_json_and_plot(job, capsys, tmp_path):
    png = tmp_path / "s.png"
    out = run_json(capsys, "smap", str(job), "--at", "0.5,0.5", "--json", "-q", "--plot", str(png))
    assert set(out) == {
        "beta_deg",
        "pcr_per_mm",
        "best_beta_deg",
        "best_pcr_per_mm",
        "worst_beta_deg",
        "worst_pcr_per_mm",
    }
    assert len(out["beta_deg"]) == 360 and max(out["pcr_per_mm"]) == 0.0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_smap_bad_point_is_one_line_exit_2(job, capsys):
    capsys.readouterr()
    assert main(["smap", str(job), "--at", "1.5,0.2"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--at" in err


def test_compare_text_prints_each_plans_normal_turn_floor(tmp_path, capsys):
    """On a saddle (|κ| > 0 in every direction but the asymptotic ones, where the normal
    still turns) each plan's floor is positive; the row is computed from the plans' own
    moves as written in their paths files."""
    from sculptcam.job import load_job
    from sculptcam.pipeline.sample import job_surface
    from sculptcam.toolpath.metrics import normal_turn_floor
    from sculptcam.toolpath.paths import read_paths

    path = tmp_path / "job.yaml"
    path.write_text(JOB.format(surface=ROOT / "samples/analytic/saddle.surface.yaml"))
    capsys.readouterr()
    assert main(["compare", str(path), "-q"]) == 0
    text = capsys.readouterr().out
    row = next(line for line in text.splitlines() if line.startswith("PCR floor (1/mm)"))
    job = load_job(path)
    out = path.parent / "out"
    floors = []
    for name in ("paths.json", "paths.isoplanar.json"):
        tp = read_paths(out / name)
        floors.append(normal_turn_floor(job_surface(job), tp.uv, tp.cc, tp.offsets))
    assert row.split()[3:5] == [f"{f:.4f}" for f in floors]
    assert min(floors) > 0
    assert "amap floor / isoplanar average PCR" in text
    line = next(x for x in text.splitlines() if x.startswith("length floor:"))
    floor = float(line.split("less than ")[1].split(" mm")[0])
    lengths = [
        read_paths(out / n).metrics()["path_length_mm"]
        for n in ("paths.json", "paths.isoplanar.json")
    ]
    assert 0 < floor <= min(lengths)
