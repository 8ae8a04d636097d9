"""Progress on stderr: a bar on a terminal, bounded lines in a log, nothing with -q;
the failure object of --json; the shipped tool list."""

from __future__ import annotations

import io
import json
import re

import pytest
from helpers import ROOT, run_cli, write_tiny_job

from sculptcam.cli.options import Progress


class Terminal(io.StringIO):
    """A text stream that says it is a terminal (click draws its bar into it)."""

    def isatty(self):
        return True


def sculptcam(folder, *args):
    return run_cli(*args, cwd=folder, timeout=600)


def test_the_log_form_writes_a_line_per_tenth():
    log = io.StringIO()
    bar = Progress(False, stream=log, tty=False).bar("amap", "points")
    for done in range(1, 1001):
        bar(done, 1000)
    lines = log.getvalue().splitlines()
    # the start, then one line each time another tenth is done: 1000 updates, 11 lines
    assert [int(re.match(r"amap: +(\d+)%", s).group(1)) for s in lines] == list(range(0, 101, 10))
    assert lines[-1].startswith("amap: 100% (1000/1000 points, ") and "ETA" not in lines[-1]
    assert all("points/s" in s and "ETA" in s for s in lines[:-1])


def test_a_first_update_below_a_tenth_is_the_start_line():
    log = io.StringIO()
    bar = Progress(False, stream=log, tty=False).bar("amap", "points")
    for done in (3, 50, 99, 100, 350, 1000):
        bar(done, 1000)
    lines = log.getvalue().splitlines()
    assert [int(re.match(r"amap: +(\d+)%", s).group(1)) for s in lines] == [0, 10, 35, 100]


def test_the_terminal_form_is_a_click_bar_with_percentage_rate_and_eta(monkeypatch):
    term = Terminal()
    progress = Progress(False, stream=term)
    assert progress.tty
    clock = iter(range(0, 10_000, 2))  # two seconds a step: the ETA is known
    monkeypatch.setattr("time.time", lambda: float(next(clock)))
    bar = progress.bar("amap", "points")
    for done in range(0, 101, 10):
        bar(done, 100)
    text = term.getvalue()
    frames = [f for f in text.split("\r") if f.strip()]
    assert len(frames) >= 5  # redrawn in place, not one line per update
    assert any(re.search(r"amap +\[#+-*\] +\d+/100 +\d+% +\d\d:\d\d:\d\d", f) for f in frames)
    assert "points/s" in text and text.endswith("\n")


def test_quiet_writes_nothing():
    log = io.StringIO()
    progress = Progress(True, stream=log, tty=False)
    progress.bar("amap", "points")(5, 10)
    progress.steps("paths")("initial path")
    progress.stage("done")
    assert log.getvalue() == ""


def test_a_line_ends_the_bar_being_drawn():
    term = Terminal()
    progress = Progress(False, stream=term)
    progress.bar("amap", "points")(5, 10)
    progress.stage("amap: stopped")
    assert term.getvalue().endswith("\namap: stopped\n")


@pytest.mark.slow
def test_run_logs_bounded_lines_per_stage_and_quiet_is_silent_with_the_same_bytes(tmp_path):
    job = write_tiny_job(tmp_path)
    loud = sculptcam(tmp_path, "run", str(job), "-o", "loud")
    assert loud.returncode == 0, loud.stderr
    lines = loud.stderr.splitlines()
    labels = [re.match(r"([\w ]+?):", s).group(1) for s in lines]
    for stage in ("sample", "amap", "paths", "cl", "post", "verify"):
        assert stage in labels, loud.stderr
    for label in set(labels):  # a stage's count at most eleven lines, its steps a few
        assert sum(lb == label and "%" in s for lb, s in zip(labels, lines, strict=True)) <= 11
        assert labels.count(label) <= 12, (label, loud.stderr)
    assert any(re.match(r"amap: 100% \(143/143 points, [\d.]+ points/s\)", s) for s in lines)
    assert any(s.startswith("paths amap: initial path:") for s in lines)
    assert any(s.startswith("verify amap: cut simulation:") for s in lines)
    quiet = sculptcam(tmp_path, "run", str(job), "-o", "quiet", "-q")
    assert quiet.returncode == 0 and quiet.stderr == ""
    for name in ("samples.npz", "paths.json", "program.ngc", "cl.apt"):
        assert (tmp_path / "loud" / name).read_bytes() == (tmp_path / "quiet" / name).read_bytes()
    # reused: one line per stage, no bar
    again = sculptcam(tmp_path, "run", str(job), "-o", "loud")
    assert again.returncode == 0 and "%" not in again.stderr
    assert "amap: reused amap.npz" in again.stderr


def test_json_prints_one_failure_object_on_bad_input(tmp_path):
    job = write_tiny_job(tmp_path)
    p = sculptcam(tmp_path, "verify", str(job), "--program", "missing.ngc", "--json")
    assert p.returncode == 2
    data = json.loads(p.stdout)
    assert data["exit_code"] == 2 and data["reason"] == "bad input"
    assert data["file"] == "missing.ngc" and "cannot read the program" in data["error"]
    assert p.stderr.strip() == f"sculptcam: {data['error']}"
    usage = sculptcam(tmp_path, "paths", str(job), "--strategy", "spiral", "--json")
    assert usage.returncode == 2
    assert json.loads(usage.stdout)["reason"] == "bad input"


@pytest.mark.slow
def test_select_cutter_reads_the_shipped_tool_list(tmp_path):
    job = write_tiny_job(tmp_path)
    tools = ROOT / "samples" / "tools.yaml"
    p = sculptcam(tmp_path, "select-cutter", str(job), "--tools", str(tools), "--json")
    assert p.returncode in (0, 3), p.stderr
    result = json.loads(p.stdout)
    names = [t["name"] for t in result["tools"]]
    assert len(names) >= 3
    # a bar per cutter in the log: at most eleven lines each
    for name in names:
        assert sum(s.startswith(f"amap {name}:") for s in p.stderr.splitlines()) <= 11
