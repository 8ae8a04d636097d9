"""Work moved to forked workers gives the same results and the same errors.

`parallel.Background` against the plain call; the collision check run
alongside the cut simulation against the one run in-process; `run`'s pictures
drawn in a forked worker against those drawn in-process (byte for byte); a
picture worker that raises, or dies, surfaces as the clean error of the
in-process step (exit code and message), never hangs, and leaves no program,
no report and no staging folder behind.
"""

from __future__ import annotations

import json
import os

import numpy as np
import pytest
from verify_plane import program, write_job, zigzag

from sculptcam import parallel
from sculptcam.cli import main
from sculptcam.errors import InputError, SculptcamError, UnsafeError
from sculptcam.job import load_job
from sculptcam.parallel import Background
from sculptcam.pipeline.run import run_job
from sculptcam.pipeline.verify import verify_program, verify_settings
from sculptcam.verify import judge as vstage

pytestmark = pytest.mark.skipif(not parallel.can_fork(), reason="needs fork and two cores")


# --------------------------------------------------------------------------
# Background


def _square_sum(x, y):
    return float(np.sum(np.arange(x) ** 2)) + y


def _bad_input(name):
    raise InputError("no such thing", name, "cutter.radius")


def _bug():
    return {}["missing"]


def _die():
    os._exit(7)


@pytest.mark.parametrize("fork", [True, False])
def test_background_returns_the_value_of_the_plain_call(fork):
    job = Background(_square_sum, 1000, 0.5, fork=fork)
    assert job.forked is fork
    assert job.result() == _square_sum(1000, 0.5)
    assert job.result() == _square_sum(1000, 0.5)  # asked twice: the same value


@pytest.mark.parametrize("fork", [True, False])
def test_background_raises_the_error_of_the_plain_call(fork):
    with pytest.raises(InputError) as here:
        _bad_input("job.yaml")
    with pytest.raises(InputError) as there:
        Background(_bad_input, "job.yaml", fork=fork).result()
    assert str(there.value) == str(here.value) == "job.yaml: cutter.radius: no such thing"
    assert there.value.exit_code == 2
    with pytest.raises(KeyError, match="missing"):
        Background(_bug, fork=fork).result()


def test_a_worker_that_dies_is_a_clean_error_not_a_hang():
    job = Background(_die, what="test work", fork=True)
    with pytest.raises(SculptcamError, match=r"test work: .*without a result \(exit code 7\)"):
        job.result()


def test_cancel_stops_a_running_worker():
    import time

    job = Background(time.sleep, 600, fork=True)
    job.cancel()
    assert not job.proc.is_alive()
    with pytest.raises(SculptcamError, match="cancelled"):
        job.result()


# --------------------------------------------------------------------------
# the collision check alongside the simulation


def _verify_job(folder):
    """The verify tests' plane job with a bar the holder runs through over pass 3
    and one the spindle hits, and its zigzag program."""
    import trimesh

    for name, lo, hi in (("bar.stl", 32.0, 34.0), ("roof.stl", 55.0, 57.0)):
        box = trimesh.creation.box(bounds=np.array([[4.0, 2.5, lo], [6.0, 3.5, hi]]))
        box.export(folder / name)
    job = write_job(folder, ["bar.stl", "roof.stl"])
    return job, program(job, zigzag())


def test_the_collision_check_alongside_gives_the_in_process_report(tmp_path, monkeypatch):
    job, text = _verify_job(tmp_path)
    settings = verify_settings(job, max_blades=20_000, obstacle_spacing=1.0)
    forked = []
    real = Background.__init__

    def spy(self, fn, *args, **kw):
        real(self, fn, *args, **kw)
        forked.append(self.forked)

    monkeypatch.setattr(Background, "__init__", spy)
    reports = {}
    for label, threshold in (("alongside", 0), ("here", 10**9)):
        monkeypatch.setattr(vstage, "BACKGROUND_BLADES", threshold)
        said = []
        v = verify_program(job, text, settings=settings, progress=said.append)
        reports[label] = (dict(v.report), [s for s in said if s.startswith("collisions:")])
        reports[label][0].pop("verify_times_s")
    assert forked == [True, False]
    assert reports["alongside"] == reports["here"]
    report = reports["here"][0]
    assert report["collisions"] > 0 and not report["safe"]
    assert {c["tool"] for c in report["collision_examples"]} >= {"holder segment 0"}
    assert len(reports["here"][1]) == 3  # part and both obstacles, in order


def test_an_error_of_the_collision_check_alongside_is_the_same_error(tmp_path, monkeypatch):
    job, text = _verify_job(tmp_path)
    settings = verify_settings(job, max_blades=20_000, obstacle_spacing=1.0)

    def broken(*_args):
        raise InputError("cannot read the mesh", "bar.stl")

    monkeypatch.setattr(vstage, "_collide_stage", broken)
    for threshold in (0, 10**9):
        monkeypatch.setattr(vstage, "BACKGROUND_BLADES", threshold)
        with pytest.raises(InputError, match="^bar.stl: cannot read the mesh$"):
            verify_program(job, text, settings=settings)


# --------------------------------------------------------------------------
# run: the pictures drawn alongside

PICTURES = ("remaining.png", "paths.png", "angles.png", "amap.png", "smap.png")
BOTH = PICTURES[:3] + tuple(n.replace(".png", ".isoplanar.png") for n in PICTURES[:3])


@pytest.fixture(scope="module")
def first(tiny_job):
    """A run of the tiny job (its samples, A-map and paths are reused by the tests)."""
    job = load_job(tiny_job)
    run_job(job, strategies=["amap", "isoplanar"], settings=_small(job))
    return job, tiny_job.parent / "out"


def _small(job):
    return verify_settings(job, max_blades=20_000)


def _seeded(first, out):
    import shutil

    out.mkdir(parents=True)
    for name in ("samples.npz", "amap.npz", "paths.json", "paths.isoplanar.json"):
        shutil.copy(first / name, out / name)
    return out


def _small_settings(monkeypatch):
    from sculptcam.pipeline import verify as pverify

    real = pverify.verify_settings
    monkeypatch.setattr(
        pverify, "verify_settings", lambda j, **kw: real(j, **{"max_blades": 20_000, **kw})
    )


def _left_over(out):
    """Hidden files a run left in its folder, besides the folder's lock file (kept)."""
    return sorted(
        p.name for p in out.iterdir() if p.name.startswith(".") and p.name != ".sculptcam.lock"
    )


@pytest.mark.slow
def test_pictures_drawn_alongside_are_the_pictures_drawn_here(first, tmp_path, monkeypatch):
    import sculptcam.pipeline.run as run

    job, folder = first
    files, reports, started = {}, {}, []
    real = run._ForkedPictures.__init__

    def spy(self, *args):
        real(self, *args)
        started.append(self.worker.forked)

    monkeypatch.setattr(run._ForkedPictures, "__init__", spy)
    for label in ("forked", "here"):
        if label == "here":
            monkeypatch.setattr(parallel, "can_fork", lambda *_: False)
        out = _seeded(folder, tmp_path / label)
        results = run_job(job, out, strategies=["amap", "isoplanar"], settings=_small(job))
        files[label] = {n: (out / n).read_bytes() for n in PICTURES + BOTH[3:]}
        files[label].update({n: (out / n).read_bytes() for n in ("program.ngc", "cl.apt")})
        reports[label] = [
            # the times differ from run to run, and so does the seal over them
            {**r.report, "stage_times_s": None, "verify_times_s": None, "digest": None}
            for r in results
        ]
        assert _left_over(out) == []
    # the maps' worker, one per strategy; none when fork is refused
    assert started == [True, True, True]
    assert files["forked"] == files["here"]
    assert reports["forked"] == reports["here"]
    assert reports["here"][0]["pictures"] == list(PICTURES)
    assert reports["here"][1]["pictures"] == [
        "remaining.isoplanar.png",
        "paths.isoplanar.png",
        "angles.isoplanar.png",
        "amap.png",
        "smap.png",
    ]


def _picture_failure(monkeypatch, how):
    from sculptcam.verify import plots

    def paths_picture(path, *args, **kwargs):
        if how == "raise":
            raise InputError("cannot draw", "paths.png")
        os._exit(9)

    monkeypatch.setattr(plots, "paths_picture", paths_picture)


@pytest.mark.parametrize(
    ("how", "code", "message"),
    [
        ("raise", 2, "sculptcam: paths.png: cannot draw"),
        ("die", 1, "sculptcam: pictures: the worker process ended without a result (exit code 9)"),
    ],
)
@pytest.mark.slow
def test_a_failing_picture_worker_is_a_clean_error(
    first, tmp_path, capsys, monkeypatch, how, code, message
):
    job, folder = first
    _small_settings(monkeypatch)
    _picture_failure(monkeypatch, how)
    out = _seeded(folder, tmp_path / how)
    assert main(["run", str(job.path), "-o", str(out), "-q"]) == code
    assert capsys.readouterr().err.strip() == message
    # the picture step fails before the program and the reports are written
    assert not (out / "program.ngc").exists() and not (out / "report.json").exists()
    assert not (out / "paths.png").exists()
    assert _left_over(out) == []


@pytest.mark.slow
def test_the_same_failure_drawn_here_is_the_same_error(first, tmp_path, capsys, monkeypatch):

    job, folder = first
    _small_settings(monkeypatch)
    _picture_failure(monkeypatch, "raise")
    monkeypatch.setattr(parallel, "can_fork", lambda *_: False)
    out = _seeded(folder, tmp_path / "here")
    assert main(["run", str(job.path), "-o", str(out), "-q"]) == 2
    assert capsys.readouterr().err.strip() == "sculptcam: paths.png: cannot draw"
    assert not (out / "program.ngc").exists() and not (out / "report.json").exists()


def _spy_pictures(monkeypatch) -> list:
    """The `run._ForkedPictures` made from now on, in order."""
    import sculptcam.pipeline.run as run

    started = []
    real = run._ForkedPictures.__init__

    def spy(self, *args):
        real(self, *args)
        started.append(self)

    monkeypatch.setattr(run._ForkedPictures, "__init__", spy)
    return started


def _run_broken(first, tmp_path, monkeypatch, module, attr, message):
    """`run_job` with ``module.attr`` raising InputError(message): the picture workers
    started (`_spy_pictures`) and the output folder."""
    job, folder = first
    started = _spy_pictures(monkeypatch)

    def broken(*_args, **_kwargs):
        raise InputError(message, "input")

    monkeypatch.setattr(module, attr, broken)
    out = _seeded(folder, tmp_path / "broken")
    with pytest.raises(InputError, match=message):
        run_job(job, out, settings=_small(job))
    return started, out


@pytest.mark.slow
def test_a_failed_verification_stops_the_picture_worker(first, tmp_path, monkeypatch):
    import sculptcam.pipeline.verify as stage

    started, out = _run_broken(
        first, tmp_path, monkeypatch, stage, "verify_program", "line 3: G2 is not supported"
    )
    assert len(started) == 2  # the maps' worker and the strategy's
    assert not any(pictures.worker.proc.is_alive() for pictures in started)
    assert _left_over(out) == [] and not any(out.glob("*.png"))


@pytest.mark.slow
def test_an_unsafe_program_is_withheld_with_pictures_drawn_alongside(first, tmp_path, monkeypatch):
    import dataclasses
    import re

    import sculptcam.postproc.process as process

    job, folder = first
    real = process.post_process

    def gouging(*args, **kwargs):
        res = real(*args, **kwargs)
        lines = res.program.splitlines()
        i = next(k for k, s in enumerate(lines) if re.match(r"G1 .*Z-?[0-9.]+", s))
        z = float(re.search(r"Z(-?[0-9.]+)", lines[i]).group(1))
        lines[i] = re.sub(r"Z-?[0-9.]+", f"Z{z - 0.05:.4f}", lines[i], count=1)
        return dataclasses.replace(res, program="\n".join(lines) + "\n")

    monkeypatch.setattr(process, "post_process", gouging)
    out = _seeded(folder, tmp_path / "unsafe")
    with pytest.raises(UnsafeError, match="program not written"):
        run_job(job, out, settings=_small(job))
    report = json.loads((out / "report.json").read_text())
    assert not report["safe"] and report["program"] is None
    assert not (out / "program.ngc").exists()
    assert report["pictures"] == list(PICTURES)
    assert all((out / n).read_bytes()[:4] == b"\x89PNG" for n in PICTURES)
    with pytest.raises(UnsafeError, match="kept as program.UNSAFE.ngc"):
        run_job(job, out, settings=_small(job), keep_unsafe=True)
    assert (out / "program.UNSAFE.ngc").is_file() and not (out / "program.ngc").exists()
    assert _left_over(out) == []


# --------------------------------------------------------------------------
# the collision check's samples shared between objects


@pytest.mark.slow
def test_shared_samples_give_the_records_of_samples_made_per_object():
    from sculptcam.geometry.cutter import Cutter, HolderSegment
    from sculptcam.verify.collide import segment_collisions, segment_samples

    cutter = Cutter(4.0, 1.0, 25.0, holder=(HolderSegment(6.0, 8.0), HolderSegment(12.0, 30.0)))
    rng = np.random.default_rng(17)
    tips = np.cumsum(rng.normal(scale=1.5, size=(60, 3)), axis=0) + [0.0, 0.0, 10.0]
    axes = rng.normal(size=(60, 3)) * 0.4 + [0.0, 0.0, 1.0]
    axes /= np.linalg.norm(axes, axis=1)[:, None]
    objects = [
        rng.uniform([-30, -30, 20], [30, 30, 70], (4000, 3)),  # through the holder
        rng.uniform([-30, -30, 0], [30, 30, 40], (3000, 3)),  # the tool body's reach
    ]
    samples = segment_samples(cutter, tips, axes, tol=0.05)
    for array in samples:  # shared by the objects: a check that wrote into them would raise
        array.flags.writeable = False
    n_hits = 0
    for points, shank_from in zip(objects, (None, 0.0), strict=True):
        own = segment_collisions(cutter, tips, axes, points, tol=0.05, shank_from=shank_from)
        shared = segment_collisions(
            cutter, tips, axes, points, tol=0.05, shank_from=shank_from, samples=samples
        )
        assert shared == own
        n_hits += len(own)
    assert n_hits > 20
    assert segment_samples(cutter, tips[:1], axes[:1], tol=0.05) is None


@pytest.mark.slow
def test_a_failed_paths_stage_stops_the_maps_worker(first, tmp_path, monkeypatch):
    from sculptcam.pipeline import paths as tp_stage

    started, out = _run_broken(first, tmp_path, monkeypatch, tp_stage, "paths_for", "no passes")
    (maps,) = started
    assert not maps.worker.proc.is_alive()
    assert _left_over(out) == [] and not any(out.glob("*.png"))
