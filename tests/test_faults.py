"""Faults: a run killed or stopped mid-way leaves no worker process and no temporary
folder behind; two commands writing one output folder do not mix their files.

Each test runs `sculptcam` as a real process (signals, forked workers, the output
folder's lock) and watches its process tree through ``/proc``.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml
from helpers import write_probe_job

from sculptcam.cli import main
from sculptcam.fileio import LOCK_NAME, FolderLock

ROOT = Path(__file__).resolve().parents[1]
SEAT = ROOT / "samples" / "chair_seat"
#: seconds a worker may outlive its parent
GRACE_S = 2.0


def _tiny(folder: Path, name: str = "tiny", **changes) -> Path:
    """`helpers.PROBE_JOB` named ``name`` with ``changes``, as ``folder / NAME.yaml``."""
    return write_probe_job(folder, f"{name}.yaml", name=name, **changes)


def _seat(folder: Path) -> Path:
    """The chair seat on an 81 × 81 grid: an A-map of several seconds on two workers."""
    job = {
        "name": "seat",
        "surface": {"file": str(SEAT / "chair_seat.surface.yaml")},
        "obstacles": [str(SEAT / "arch.stl")],
        "cutter": {"radius": 6.0, "corner_radius": 0.5, "length": 35.0,
                   "holder": [{"radius": 10.0, "length": 30.0}]},
        "sampling": {"u": 81, "v": 81},
        "amap": {"theta_bins": 36, "lambda_step": 2.0},
        "output": "out",
    }  # fmt: skip
    path = folder / "seat.yaml"
    path.write_text(yaml.safe_dump(job))
    return path


def _default_signals() -> None:
    # a process started with SIGINT ignored keeps ignoring it (Python installs its
    # Ctrl-C handler only where SIGINT is not ignored), and pytest itself may have
    # been: a shell without job control starts a background job (`cmd &`, as CI
    # scripts and nohup do) with SIGINT and SIGQUIT ignored. The command under test
    # starts as from a terminal; no test changes the handlers (conftest.py checks)
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


def _start(args, cwd, **kw) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "sculptcam", *args],
        cwd=cwd,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=_default_signals,
        **kw,
    )


def _children(pid: int) -> list[int]:
    """Every descendant of ``pid`` (from /proc/PID/task/*/children)."""
    found = []
    for task in Path(f"/proc/{pid}/task").glob("*"):
        try:
            kids = (task / "children").read_text().split()
        except OSError:
            continue
        for kid in map(int, kids):
            found += [kid, *_children(kid)]
    return found


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (OSError, IndexError):
        return False
    return state not in ("Z", "X")


def _workers_of(proc: subprocess.Popen, timeout: float = 120.0) -> list[int]:
    """Wait until ``proc`` has forked its A-map workers; return them."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        kids = _children(proc.pid)
        if len(kids) >= 2:
            time.sleep(0.3)  # well inside the A-map
            return _children(proc.pid)
        if proc.poll() is not None:
            break
        time.sleep(0.05)
    pytest.fail(f"no workers appeared (exit {proc.poll()}): {proc.stderr.read()}")


def _gone_within(pids, seconds: float) -> list[int]:
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        pids = [p for p in pids if _alive(p)]
        if not pids:
            return []
        time.sleep(0.02)
    return [p for p in pids if _alive(p)]


pytestmark = pytest.mark.skipif(not Path("/proc/self/task").is_dir(), reason="needs /proc")


@pytest.mark.slow
def test_sigkill_mid_amap_leaves_no_worker(tmp_path):
    proc = _start(["run", str(_seat(tmp_path)), "--workers", "2"], tmp_path)
    workers = _workers_of(proc)
    os.kill(proc.pid, signal.SIGKILL)
    assert proc.wait(timeout=30) == -signal.SIGKILL
    assert _gone_within(workers, GRACE_S) == [], "workers outlived a SIGKILLed run"
    assert not (tmp_path / "out" / "amap.npz").exists()  # it was killed mid-A-map


@pytest.mark.slow
@pytest.mark.parametrize(
    "sig, group, code, line",
    [
        (signal.SIGTERM, False, 143, "sculptcam: terminated (SIGTERM)"),
        (signal.SIGTERM, True, 143, "sculptcam: terminated (SIGTERM)"),
        (signal.SIGINT, True, 130, "sculptcam: interrupted"),
    ],
    ids=["sigterm", "sigterm-to-the-group", "ctrl-c"],
)
def test_stopped_mid_amap_exits_cleanly(tmp_path, sig, group, code, line):
    """SIGTERM is handled like Ctrl-C: one line, no traceback (no BrokenPipeError from a
    worker), the workers stopped, no staging folder left, the folder's lock let go."""
    proc = _start(["run", str(_seat(tmp_path)), "--workers", "2", "-q"], tmp_path,
                  start_new_session=True)  # fmt: skip
    workers = _workers_of(proc)
    (os.killpg if group else os.kill)(proc.pid, sig)
    assert proc.wait(timeout=300) == code  # a hang detector: generous on a loaded machine
    assert proc.stderr.read().strip().splitlines() == [line]
    assert _gone_within(workers, GRACE_S) == []
    out = tmp_path / "out"
    assert not (out / "amap.npz").exists()  # it was stopped mid-A-map
    assert not [p.name for p in out.iterdir() if p.name.startswith(".pictures-")]
    with FolderLock(out):  # free
        pass


def test_the_next_command_removes_what_a_killed_run_left(tmp_path):
    """A SIGKILLed process cannot clean up; the next command that locks the folder does."""
    path = _tiny(tmp_path)
    out = tmp_path / "out"
    (out / ".pictures-k1ll3d00").mkdir(parents=True)
    (out / ".pictures-k1ll3d00" / "amap.png").write_bytes(b"half")
    (out / ".samples.npz.ab12cd34.tmp").write_bytes(b"half")
    (out / ".mine.tmp").write_text("a user's file: not ours")
    assert main(["sample", str(path), "-q"]) == 0
    assert sorted(q.name for q in out.iterdir()) == [".mine.tmp", LOCK_NAME, "samples.npz"]


@pytest.mark.slow
def test_two_runs_into_one_folder(tmp_path):
    """Jobs that differ only in post.feed, started together into one folder: the second
    refuses at once, the first writes a consistent set of files."""
    first = _tiny(tmp_path, name="first")
    second = _tiny(tmp_path, name="second", post={"feed": 1500})
    a = _start(["run", str(first), "-q"], tmp_path)
    lock = tmp_path / "out" / LOCK_NAME
    end = time.monotonic() + 60
    while not (lock.is_file() and lock.read_text().strip() == str(a.pid)):
        assert a.poll() is None and time.monotonic() < end, a.stderr.read()
        time.sleep(0.01)
    b = _start(["run", str(second), "-q"], tmp_path)
    assert b.wait(timeout=60) == 2
    err = b.stderr.read().strip().splitlines()
    assert len(err) == 1 and f"another sculptcam command (pid {a.pid})" in err[0], err
    assert a.wait(timeout=300) == 0, a.stderr.read()
    out = tmp_path / "out"
    apt = (out / "cl.apt").read_text()
    assert "FEDRAT/2000" in apt and "FEDRAT/1500" not in apt
    report = yaml.safe_load((out / "report.json").read_text())
    assert report["job"] == "first" and report["program"] == "program.ngc"
