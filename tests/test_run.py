"""`sculptcam run` on a small plane: every artifact, reuse, and the unsafe path (exit 3)."""

from __future__ import annotations

import dataclasses
import json

import pytest

from sculptcam.cli import main
from sculptcam.errors import UnsafeError
from sculptcam.job import load_job
from sculptcam.pipeline.run import run_job
from sculptcam.pipeline.verify import verify_settings

ARTIFACTS = ("samples.npz", "amap.npz", "paths.json", "cl.apt", "program.ngc")
REPORTS = ("report.json", "report.md", "report.html")
PICTURES = ("remaining.png", "paths.png", "amap.png", "smap.png", "angles.png")

pytestmark = pytest.mark.slow  # every test runs, or reruns, the tiny job end to end


@pytest.fixture(scope="module")
def folder(tiny_job):
    """The tiny job's folder (conftest.tiny_job: a 20 × 15 mm plane, 13 × 11 samples)."""
    return tiny_job.parent


def seeded(first_folder, out):
    """An output folder holding the first run's samples, A-map, paths and maps (reused)."""
    import shutil

    out.mkdir(parents=True)
    for name in ("samples.npz", "amap.npz", "paths.json", "amap.png", "smap.png"):
        shutil.copy(first_folder / "out" / name, out / name)
    return out


def small(job, **kw):
    return verify_settings(job, max_blades=20_000, **kw)


@pytest.fixture(scope="module")
def first(folder):
    job = load_job(folder / "job.yaml")
    lines = []
    results = run_job(job, settings=small(job), progress=lines.append)
    return job, results, lines


def test_run_writes_every_artifact_report_and_picture(first, folder):
    job, results, lines = first
    out = folder / "out"
    for name in ARTIFACTS + REPORTS + PICTURES:
        assert (out / name).is_file(), name
    for name in PICTURES:
        assert (out / name).read_bytes()[:4] == b"\x89PNG"
    # one progress line per stage, in order
    assert [s.split(":")[0] for s in lines] == ["sample", "amap", "paths", "cl", "post", "verify"]
    (res,) = results
    report = json.loads((out / "report.json").read_text())
    assert report == res.report and res.safe and report["safe"]
    assert report["program"] == "program.ngc" and report["strategy"] == "amap"
    assert report["max_scallop_mm"] <= 0.1 + 1e-3 and report["max_gouge_mm"] <= 0.005
    assert report["collisions"] == 0 and report["axis_limit_violations"] == 0
    assert report["path_metrics"]["passes"] >= 2
    assert set(report["stage_times_s"]) >= {"sample", "amap", "paths", "post", "verify"}
    assert report["machining_time_min"] > 0
    assert sorted(report["pictures"]) == sorted(PICTURES)
    # the program written is the one that was verified
    from sculptcam.pipeline.verify import verify_file

    again = verify_file(job, out / "program.ngc", settings=small(job))
    assert again.report["max_scallop_mm"] == pytest.approx(report["max_scallop_mm"], abs=1e-6)


def test_second_run_reuses_every_stage(first, folder):
    job, _, _ = first
    before = (folder / "out" / "report.json").read_text()
    lines = []
    (res,) = run_job(job, settings=small(job), progress=lines.append)
    assert res.reused == {"sample": True, "amap": True, "paths": True, "verify": True}
    assert any(s.startswith("verify: reused report.json") for s in lines)
    assert (folder / "out" / "report.json").read_text() == before


def test_an_edited_report_is_verified_again_not_reused(first, folder, tmp_path):
    """A report a person edited (its digest no longer matches) is never trusted: the
    next run derives the verdict from the program again and writes the real numbers."""
    job, _, _ = first
    out = seeded(folder, tmp_path / "edited")
    run_job(job, out, settings=small(job))
    path = out / "report.json"
    report = json.loads(path.read_text())
    real = report["max_gouge_mm"]
    report["max_gouge_mm"] = 123.0
    path.write_text(json.dumps(report, indent=2, sort_keys=True) + "\n")
    lines = []
    (res,) = run_job(job, out, settings=small(job), progress=lines.append)
    assert res.reused["verify"] is False
    assert not any(s.startswith("verify: reused") for s in lines)
    again = json.loads(path.read_text())
    assert again["max_gouge_mm"] == pytest.approx(real) and again["safe"]
    assert "123" not in (out / "report.md").read_text()
    # and an intact report is still reused
    (res,) = run_job(job, out, settings=small(job))
    assert res.reused["verify"] is True
    # but not without its html page
    (out / "report.html").unlink()
    (res,) = run_job(job, out, settings=small(job))
    assert res.reused["verify"] is False and (out / "report.html").is_file()


def gouging_post(monkeypatch, depth=0.05):
    """Make the post-processor's program plunge ``depth`` mm into the part once: the
    first feed move with a Z word ends ``depth`` lower (a post or planner bug)."""
    import re

    import sculptcam.postproc.process as process

    real = process.post_process

    def post(*args, **kwargs):
        res = real(*args, **kwargs)
        lines = res.program.splitlines()
        i = next(k for k, s in enumerate(lines) if re.match(r"G1 .*Z-?[0-9.]+", s))
        z = float(re.search(r"Z(-?[0-9.]+)", lines[i]).group(1))
        lines[i] = re.sub(r"Z-?[0-9.]+", f"Z{z - depth:.4f}", lines[i], count=1)
        return dataclasses.replace(res, program="\n".join(lines) + "\n")

    monkeypatch.setattr(process, "post_process", post)


def test_unsafe_program_is_withheld_and_kept_only_on_request(first, folder, tmp_path, monkeypatch):
    job, _, _ = first
    out = seeded(folder, tmp_path / "unsafe")
    gouging_post(monkeypatch)
    # the tool leans 1° (one λ step): the 0.05 mm Z plunge reads 0.0498–0.05 deep
    with pytest.raises(UnsafeError, match=r"program not written.*gouge 0\.0(49|50)"):
        run_job(job, out, settings=small(job))
    assert not (out / "program.ngc").exists()
    report = json.loads((out / "report.json").read_text())
    assert not report["safe"] and report["program"] is None
    assert report["max_gouge_mm"] == pytest.approx(0.05, abs=2e-3)
    ex = report["gouge_examples"][0]
    assert ex["line"] > 0 and ex["depth_mm"] > 0.04
    assert "UNSAFE — program withheld" in (out / "report.md").read_text()
    with pytest.raises(UnsafeError, match="kept as program.UNSAFE.ngc"):
        run_job(job, out, settings=small(job), keep_unsafe=True)
    assert (out / "program.UNSAFE.ngc").is_file() and not (out / "program.ngc").exists()
    # the real post again: a safe program is written, the unsafe copy removed
    monkeypatch.undo()
    run_job(job, out, settings=small(job))
    assert (out / "program.ngc").is_file() and not (out / "program.UNSAFE.ngc").exists()


def test_cli_run_both_strategies_and_exit_3(first, folder, tmp_path, capsys, monkeypatch):
    job, _, _ = first
    out = seeded(folder, tmp_path / "both")
    from sculptcam.pipeline import verify as pverify

    real = pverify.verify_settings
    monkeypatch.setattr(
        pverify, "verify_settings", lambda j, **kw: real(j, **{"max_blades": 20_000, **kw})
    )
    code = main(["run", str(job.path), "-o", str(out), "--strategy", "both", "--json", "-q"])
    assert code == 0
    summary = json.loads(capsys.readouterr().out)
    assert set(summary) == {"amap", "isoplanar"}
    assert "program.isoplanar.ngc" in summary["isoplanar"]["files"]
    md = (out / "report.md").read_text()
    assert "## Table 1: strategies compared" in md and "| | amap | isoplanar | ratio |" in md
    gouging_post(monkeypatch)
    assert main(["run", str(job.path), "-o", str(out), "-q"]) == 3
    err = capsys.readouterr().err
    assert "program not written" in err and "report.md" in err
    assert not (out / "program.ngc").exists()


def test_the_plan_made_alongside_is_the_plan_made_here(first, folder, tmp_path, monkeypatch):
    """`run` plans the second strategy in a forked process: the same file as planning
    it in this process (fork refused), byte for byte."""
    import multiprocessing

    job, _, _ = first
    files = {}
    for label in ("forked", "here"):
        out = seeded(folder, tmp_path / label)
        (out / "paths.json").unlink()  # both plans to make
        if label == "here":
            monkeypatch.setattr(multiprocessing, "get_all_start_methods", lambda: ["spawn"])
        said = []
        run_job(
            job, out, strategies=["amap", "isoplanar"], settings=small(job), progress=said.append
        )
        alongside = [m for m in said if "planned alongside" in m]
        assert len(alongside) == (1 if label == "forked" else 0)
        files[label] = [(out / n).read_bytes() for n in ("paths.json", "paths.isoplanar.json")]
    assert files["forked"] == files["here"]
