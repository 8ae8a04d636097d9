"""The shipped Makefile (samples/chair_seat/Makefile) on the tiny plane job.

Its variables (JOB, INPUTS, OUT, SCULPTCAM) point it at a small job in a
temporary folder; make's own decisions are the oracle: which recipes it runs
(the command lines it echoes), its exit status, and the files left behind.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys

import pytest
from helpers import CHAIR, ROOT, write_tiny_job

# GNU make is installed by .ci/run; a machine without it fails here rather than skipping
pytestmark = pytest.mark.slow

MAKEFILE = CHAIR / "Makefile"
STAGES = ("sample", "amap", "paths", "post", "verify")


def make(folder, *args):
    """Run the shipped Makefile in ``folder`` on its tiny job; (exit status, the stage
    commands make ran in order, the output)."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    p = subprocess.run(
        ["make", "-f", str(MAKEFILE), "JOB=job.yaml", "INPUTS=plane.yaml", "OUT=out"]
        + [f"SCULPTCAM={sys.executable} -m sculptcam", *args],
        cwd=folder,
        capture_output=True,
        text=True,
        timeout=600,
        env=env,
    )
    ran = [
        m.group(1)
        for line in p.stdout.splitlines()
        if (m := re.search(r"-m sculptcam (\w+) ", line))
    ]
    return p.returncode, ran, p.stdout + p.stderr


def lower_program(path, dz=0.2):
    """Lower every cutting move's Z word by ``dz`` mm: the tool goes into the part."""
    lines = []
    for line in path.read_text().splitlines():
        if line.startswith("G1 "):
            line = re.sub(r"Z(-?\d+\.\d+)", lambda m: f"Z{float(m.group(1)) - dz:.4f}", line)
        lines.append(line)
    path.write_text("\n".join(lines) + "\n")


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    """A folder with the tiny job, built once by ``make -j 3`` from nothing."""
    folder = tmp_path_factory.mktemp("make")
    write_tiny_job(folder)
    code, ran, text = make(folder, "-j", "3")
    assert code == 0, text
    assert ran == list(STAGES), text
    return folder


def test_a_second_make_runs_nothing(built):
    code, ran, text = make(built)
    assert code == 0 and ran == [] and "Nothing to be done" in text


def test_a_touched_job_reruns_every_stage_which_reuses_its_artifact(built):
    out = built / "out"
    before = {n: (out / n).read_bytes() for n in ("paths.json", "program.ngc", "cl.apt")}
    (built / "job.yaml").touch()
    code, ran, text = make(built)
    assert code == 0 and ran == list(STAGES), text
    # every stage says it reused its artifact, and the artifacts are the same bytes
    assert len(re.findall(r"\breused\b", text)) >= len(STAGES), text
    for name, data in before.items():
        assert (out / name).read_bytes() == data, name
    code, ran, _ = make(built)
    assert code == 0 and ran == []


def test_a_touched_artifact_reruns_only_the_stages_after_it(built):
    (built / "out" / "amap.npz").touch()
    code, ran, text = make(built)
    assert code == 0 and ran == ["paths", "post", "verify"], text
    assert make(built)[1] == []


def test_an_edited_post_setting_recomputes_only_post_and_verify(built):
    out = built / "out"
    job = built / "job.yaml"
    kept = {n: (out / n).read_bytes() for n in ("samples.npz", "amap.npz", "paths.json")}
    program = (out / "program.ngc").read_text()
    original = job.read_text()
    try:
        job.write_text(original.replace("feed: 1500", "feed: 1500, spindle: 11000"))
        code, ran, text = make(built)
        assert code == 0 and ran == list(STAGES), text
        for name, data in kept.items():
            assert (out / name).read_bytes() == data, name
        assert (out / "program.ngc").read_text() != program
        assert "S11000" in (out / "program.ngc").read_text()
        assert re.search(r"verify: scallop max", text) and "verify: reused" not in text
    finally:
        job.write_text(original)
    code, ran, _ = make(built)
    assert code == 0 and (out / "program.ngc").read_text() == program


def test_a_program_that_fails_verify_fails_make_now_and_next_time(built):
    out = built / "out"
    lower_program(out / "program.ngc")
    for _attempt in range(2):
        code, ran, text = make(built)
        assert code != 0, text
        assert ran == ["verify"], text
        assert "unsafe" in text and "gouge" in text
        assert not (out / "program.report.json").exists()
        assert (out / "program.UNSAFE.report.json").is_file()
    # the second time the unsafe verdict of the same program was reused
    assert "verify: reused" in text
    # the program posted again from its paths verifies, and its report is the target
    (out / "program.ngc").unlink()
    code, ran, text = make(built)
    assert code == 0 and ran == ["post", "verify"], text
    assert (out / "program.report.json").is_file()
    assert not (out / "program.UNSAFE.report.json").exists()
