"""Every committed sample runs: `sculptcam run` on each job under ``samples/`` at a
coarse grid (31 × 31 samples, 24 θ bins, 3° λ steps; the chair seat 51 × 51) exits
0, or 3 where the table below says so, with a message naming where.

The sphere cap's u = 0 edge is its pole (a collapsed edge, Su × Sv = 0): it runs,
the pole machined with the limit normal there. At a coarse grid the chair seat's
plan does not verify (a gouge between the coarse A-map's samples; its committed
201 × 201 job verifies safe): exit 3, naming the point. At 31 × 31 its plan falls
apart into 385 passes and takes twice as long as at 51 × 51 to be refused.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
JOBS = [ROOT / "samples" / "chair_seat" / "job.yaml",
        *sorted((ROOT / "samples" / "analytic").glob("*.job.yaml"))]  # fmt: skip
#: exit code of each sample at the coarse grid (0 when not listed)
EXPECTED = {"chair-seat": 3}
#: the coarse grid of each sample (31 × 31 when not listed)
GRID = {"chair-seat": 51}


def test_every_sample_has_a_job():
    surfaces = sorted((ROOT / "samples" / "analytic").glob("*.surface.yaml"))
    names = {p.name.removesuffix(".surface.yaml") for p in surfaces}
    assert names == {p.name.removesuffix(".job.yaml") for p in JOBS[1:]}


def _coarse(job: Path, folder: Path) -> tuple[Path, str]:
    data = yaml.safe_load(job.read_text())
    data["surface"]["file"] = str((job.parent / data["surface"]["file"]).resolve())
    data["obstacles"] = [str((job.parent / o).resolve()) for o in data.get("obstacles", [])]
    n = GRID.get(data["name"], 31)
    data["sampling"] = {"u": n, "v": n}
    data["amap"].update(theta_bins=24, lambda_step=3.0)
    data["output"] = "out"
    path = folder / "job.yaml"
    path.write_text(yaml.safe_dump(data))
    return path, data["name"]


#: how many sample runs go at once: each is a process of its own, mostly on one core
AT_ONCE = 2


@pytest.fixture(scope="module")
def runs(request, tmp_path_factory):
    """The coarse run of every sample selected, `AT_ONCE` at a time, all started when
    the first test asks: {job file: future of (output folder, completed process)}."""
    from concurrent.futures import ThreadPoolExecutor

    def run(job):
        path, _ = _coarse(job, tmp_path_factory.mktemp(job.parent.name))
        p = subprocess.run(
            [sys.executable, "-m", "sculptcam", "run", str(path), "-q"],
            capture_output=True,
            text=True,
            timeout=1800,
        )
        return path.parent / "out", p

    chosen = {item.callspec.params["job"] for item in request.session.items
              if getattr(item, "originalname", None) == "test_sample_runs"}  # fmt: skip
    pool = ThreadPoolExecutor(AT_ONCE)
    # in JOBS' order: the chair seat, the longest, first
    yield {job: pool.submit(run, job) for job in JOBS if job in chosen}
    pool.shutdown(wait=True)


@pytest.mark.slow
@pytest.mark.parametrize("job", JOBS, ids=[p.parent.name + "/" + p.name for p in JOBS])
def test_sample_runs(runs, job):
    out, p = runs[job].result()
    name = yaml.safe_load(job.read_text())["name"]
    assert "Traceback" not in p.stderr
    assert p.returncode == EXPECTED.get(name, 0), p.stderr
    assert (out / "report.json").is_file()
    if p.returncode == 0:
        assert p.stderr == "" and (out / "program.ngc").is_file()
    else:
        lines = p.stderr.strip().splitlines()
        assert len(lines) == 1 and " at [" in lines[0], lines
        assert not (out / "program.ngc").exists()
