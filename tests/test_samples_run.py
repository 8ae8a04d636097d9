"""Every committed sample runs: `sculptcam run` on each job under ``samples/`` at a
coarse grid (31 × 31 samples, 24 θ bins, 3° λ steps) exits 0, or 3 where the table
below says so, with a message naming where.

The sphere cap's u = 0 edge is its pole (a collapsed edge, Su × Sv = 0): it runs,
the pole machined with the limit normal there. At this coarse grid the chair seat's
plan does not verify (a gouge and a cusp between the coarse A-map's samples; its
committed 201 × 201 job verifies safe): exit 3, naming the points.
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


def test_every_sample_has_a_job():
    surfaces = sorted((ROOT / "samples" / "analytic").glob("*.surface.yaml"))
    names = {p.name.removesuffix(".surface.yaml") for p in surfaces}
    assert names == {p.name.removesuffix(".job.yaml") for p in JOBS[1:]}


def _coarse(job: Path, folder: Path) -> tuple[Path, str]:
    data = yaml.safe_load(job.read_text())
    data["surface"]["file"] = str((job.parent / data["surface"]["file"]).resolve())
    data["obstacles"] = [str((job.parent / o).resolve()) for o in data.get("obstacles", [])]
    data["sampling"] = {"u": 31, "v": 31}
    data["amap"].update(theta_bins=24, lambda_step=3.0)
    data["output"] = "out"
    path = folder / "job.yaml"
    path.write_text(yaml.safe_dump(data))
    return path, data["name"]


@pytest.mark.slow
@pytest.mark.parametrize("job", JOBS, ids=[p.parent.name + "/" + p.name for p in JOBS])
def test_sample_runs(tmp_path, job):
    path, name = _coarse(job, tmp_path)
    p = subprocess.run(
        [sys.executable, "-m", "sculptcam", "run", str(path), "-q"],
        capture_output=True,
        text=True,
        timeout=1800,
    )
    assert "Traceback" not in p.stderr
    assert p.returncode == EXPECTED.get(name, 0), p.stderr
    out = tmp_path / "out"
    assert (out / "report.json").is_file()
    if p.returncode == 0:
        assert p.stderr == "" and (out / "program.ngc").is_file()
    else:
        lines = p.stderr.strip().splitlines()
        assert len(lines) == 1 and " at [" in lines[0], lines
        assert not (out / "program.ngc").exists()
