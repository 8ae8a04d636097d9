"""Fuzzing the input files: every mutated job, surface, machine, tool list or program
gives exit 0, 2 or 3 with at most one line on stderr, never a traceback, a hang or
unbounded memory.

The cases are mutations of valid files (a small plane job, its surface, the shipped
machine file, a tool list, a program the tiny job's run wrote): fields dropped,
duplicated under another name or retyped, numbers made extreme (0, negative, 1e308,
NaN, inf, 10⁴⁰⁰), lists emptied, grown to 2·10⁴ items or nested 100 deep, YAML aliases
added, the text truncated. Hypothesis draws them from a fixed seed
(``derandomize=True``). Each case runs `sculptcam.cli.main` in one long-lived worker
process whose address space is capped (`MEMORY_LIMIT`, ``RLIMIT_AS``) and whose every
case is cut off after `CASE_SECONDS` (SIGALRM); a worker that dies is restarted and the
case fails.
"""

from __future__ import annotations

import copy
import json
import math
import re
import select
import subprocess
import sys
from pathlib import Path

import pytest
import trimesh
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from sculptcam.geometry.analytic import plane
from sculptcam.geometry.surface import save_surface

pytestmark = pytest.mark.slow

#: seconds a case may take in the worker (SIGALRM), and the parent's extra margin
CASE_SECONDS = 20
#: bytes of address space the worker may map
MEMORY_LIMIT = 3 * 2**30

WORKER = r"""
import contextlib, io, json, os, resource, signal, sys, traceback

limit = int(sys.argv[1])
resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
from sculptcam.cli import main


class Hang(BaseException):
    pass


def expire(signum, frame):
    raise Hang()


signal.signal(signal.SIGALRM, expire)
replies = sys.stdout
sys.stdout = open(os.devnull, "w")
for line in sys.stdin:
    case = json.loads(line)
    os.chdir(case["cwd"])
    err = io.StringIO()
    signal.alarm(case["seconds"])
    try:
        with contextlib.redirect_stderr(err):
            reply = {"code": main(case["argv"])}
    except Hang:
        reply = {"hang": True}
    except BaseException:
        reply = {"crash": traceback.format_exc()}
    finally:
        signal.alarm(0)
    reply["stderr"] = err.getvalue()
    replies.write(json.dumps(reply) + "\n")
    replies.flush()
"""


class Worker:
    """The process the cases run in (module docstring)."""

    def __init__(self, log: Path):
        self.log = log
        self.proc = None
        self.start()

    def start(self) -> None:
        self.proc = subprocess.Popen(
            [sys.executable, "-c", WORKER, str(MEMORY_LIMIT)],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=self.log.open("a"),
            text=True,
        )

    def run(self, argv, cwd, seconds: int = CASE_SECONDS) -> dict:
        case = {"argv": [str(a) for a in argv], "cwd": str(cwd), "seconds": seconds}
        self.proc.stdin.write(json.dumps(case) + "\n")
        self.proc.stdin.flush()
        ready, _, _ = select.select([self.proc.stdout], [], [], seconds + 30)
        line = self.proc.stdout.readline() if ready else ""
        if line:
            return json.loads(line)
        self.proc.kill()
        code = self.proc.wait()
        self.start()
        return {"died": code, "log": self.log.read_text()[-2000:]}

    def close(self) -> None:
        self.proc.stdin.close()
        self.proc.wait(timeout=30)


@pytest.fixture(scope="module")
def worker(tmp_path_factory):
    w = Worker(tmp_path_factory.mktemp("worker") / "stderr.log")
    yield w
    w.close()


#: a warning that does not change the exit code (``-q`` silences progress, not this)
WARNING = re.compile(r"^sculptcam: .*: sampling: ")


def check(reply: dict, codes=(0, 2, 3)) -> None:
    """Exit 0, 2 or 3; one line on stderr for 2 and 3, none for 0 (``-q``) but the
    sampling warning (`WARNING`)."""
    assert "crash" not in reply, reply["crash"]
    assert "hang" not in reply, f"no answer within {CASE_SECONDS} s"
    assert "died" not in reply, reply
    code = reply["code"]
    lines = [s for s in reply["stderr"].strip().splitlines() if not WARNING.match(s)]
    assert code in codes, reply
    assert len(lines) == (0 if code == 0 else 1), lines
    assert "Traceback" not in reply["stderr"]


# ------------------------------------------------------------------- mutations

EXTREMES = [
    None, True, False, "", "x", "auto", 0, -1, 1, 3, 2**63, 10**400, -(10**400), 0.5, -0.5,
    1e-300, 1e308, -1e308, math.inf, -math.inf, math.nan, [], {}, [0], [1, 2], [1, 2, 3],
    {"a": 1}, "../../../etc/passwd", "\u00e9\u2603", "a\tb",
]  # fmt: skip


def _nodes(doc, path=()):
    """Every (path, value) of a nested dict/list tree."""
    yield path, doc
    if isinstance(doc, dict):
        for k, v in doc.items():
            yield from _nodes(v, (*path, k))
    elif isinstance(doc, list):
        for i, v in enumerate(doc[:8]):  # the first rows of long lists are enough
            yield from _nodes(v, (*path, i))


def _set(doc, path, value):
    if not path:
        return value
    node = doc
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value
    return doc


def _get(doc, path):
    for key in path:
        doc = doc[key]
    return doc


def _nest(depth: int):
    v = 1
    for _ in range(depth):
        v = [v]
    return v


def mutated_file(data, cases, name, base):
    """A new case folder holding ``base`` with mutations (`mutated`) as text (`text_of`) in
    the file ``name``; returns the folder."""
    folder = cases.folder()
    (folder / name).write_text(data.draw(text_of(data.draw(mutated(base)))))
    return folder


@st.composite
def mutated(draw, base):
    """``base`` with one to three mutations (module docstring)."""
    doc = copy.deepcopy(base)
    for _ in range(draw(st.integers(1, 3))):
        paths = [p for p, _ in _nodes(doc)]
        path = draw(st.sampled_from(paths))
        value = _get(doc, path)
        op = draw(st.sampled_from(["extreme", "drop", "rename", "scale", "grow", "nest", "empty"]))
        if op == "drop" and path:
            parent = _get(doc, path[:-1])
            del parent[path[-1]]
        elif op == "rename" and path and isinstance(path[-1], str):
            parent = _get(doc, path[:-1])
            parent[path[-1] + "_x"] = parent[path[-1]]
        elif op == "scale" and isinstance(value, int | float) and not isinstance(value, bool):
            factor = draw(st.sampled_from([0, -1, 1e-9, 1e6, 1e300, 1000]))
            doc = _set(doc, path, value * factor)
        elif op == "grow":
            doc = _set(doc, path, [value] * draw(st.sampled_from([2, 1000, 20_000])))
        elif op == "nest":
            doc = _set(doc, path, _nest(draw(st.sampled_from([3, 63, 100]))))
        elif op == "empty" and isinstance(value, list | dict):
            doc = _set(doc, path, type(value)())
        else:
            doc = _set(doc, path, draw(st.sampled_from(EXTREMES)))
    return doc


@st.composite
def text_of(draw, doc):
    """The YAML of ``doc``, sometimes truncated or with an alias bomb added."""
    text = yaml.safe_dump(doc, allow_unicode=True)
    how = draw(st.sampled_from(["plain", "plain", "truncated", "bomb", "garbage"]))
    if how == "truncated":
        text = text[: draw(st.integers(0, len(text)))]
    elif how == "bomb":
        text = (
            'zz: &a ["x", "x", "x", "x", "x", "x", "x", "x", "x", "x"]\n'
            + "".join(
                f"z{i}: &{c} [" + ", ".join([f"*{p}"] * 10) + "]\n"
                for i, (p, c) in enumerate(zip("abcdefg", "bcdefgh", strict=True))
            )
            + text
        )
    elif how == "garbage":
        at = draw(st.integers(0, len(text)))
        junk = draw(st.sampled_from(["\0", "\t", "{", "]", "&a ", "*a", "!!x "]))
        text = text[:at] + junk + text[at:]
    return text


# -------------------------------------------------------------------- the files

JOB = {
    "name": "fuzz",
    "surface": {"file": "part.surface.yaml", "index": 0, "normal": "auto",
                "domain": {"u": [0, 1], "v": [0, 1]}},
    "obstacles": ["box.stl"],
    "cutter": {"radius": 4.0, "corner_radius": 1.0, "length": 30.0,
               "holder": [{"radius": 8.0, "length": 20.0}]},
    "tolerances": {"profile": 0.1, "scallop": 0.3, "inward": 0.002},
    "sampling": {"u": 7, "v": 7},
    "amap": {"theta_bins": 8, "lambda_step": 15.0, "max_tilt": 90.0, "holder_clearance": 1.0},
    "strategy": "amap",
    "machine": "xyzac-trt",
    "post": {"tcp": False, "feed": 2000, "spindle": 12000, "tool": 1, "clearance": 20.0},
    "compute": {"memory_limit_gb": 0.25},
    "output": "out",
}  # fmt: skip
TOOLS = [
    {"name": "small", "radius": 3.0, "corner_radius": 0.5, "length": 25.0},
    {"radius": 4.0, "corner_radius": 1.0, "length": 30.0, "holder": [{"radius": 8, "length": 9}]},
]


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """The valid files every case starts from."""
    from importlib.resources import files as package_files

    root = tmp_path_factory.mktemp("base")
    save_surface(root / "part.surface.yaml", plane(30.0, 20.0))
    trimesh.creation.box(extents=(5, 5, 5)).apply_translation((40, 0, 0)).export(root / "box.stl")
    machine = package_files("sculptcam.configs").joinpath("machines", "xyzac-trt.yaml")
    return {
        "root": root,
        "job": JOB,
        "surface": yaml.safe_load((root / "part.surface.yaml").read_text()),
        "machine": yaml.safe_load(machine.read_text()),
        "tools": TOOLS,
    }


class Cases:
    """Fresh case folders with the valid files copied in."""

    def __init__(self, files):
        self.files = files
        self.count = 0

    def folder(self) -> Path:
        import shutil

        self.count += 1
        folder = self.files["root"].parent / f"case{self.count:04d}"
        shutil.rmtree(folder, ignore_errors=True)
        folder.mkdir()
        for name in ("part.surface.yaml", "box.stl"):
            shutil.copy(self.files["root"] / name, folder / name)
        (folder / "job.yaml").write_text(yaml.safe_dump(self.files["job"]))
        return folder


@pytest.fixture(scope="module")
def cases(files):
    return Cases(files)


FUZZ = settings(
    derandomize=True,
    deadline=None,
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)


@settings(FUZZ, max_examples=60)
@given(data=st.data())
def test_fuzz_job_files(worker, cases, files, data):
    folder = cases.folder()
    doc = data.draw(mutated(files["job"]))
    (folder / "job.yaml").write_text(data.draw(text_of(doc)))
    check(worker.run(["validate", "job.yaml", "-q"], folder))


@settings(FUZZ, max_examples=40)
@given(data=st.data())
def test_fuzz_surface_files(worker, cases, files, data):
    folder = cases.folder()
    doc = data.draw(mutated(files["surface"]))
    if data.draw(st.booleans()):
        (folder / "part.surface.yaml").write_text(data.draw(text_of(doc)))
    else:  # the same mapping as JSON
        (folder / "part.json").write_text(json.dumps(doc))
        job = copy.deepcopy(files["job"])
        job["surface"]["file"] = "part.json"
        (folder / "job.yaml").write_text(yaml.safe_dump(job))
    check(worker.run(["validate", "job.yaml", "-q"], folder))


@settings(FUZZ, max_examples=30)
@given(data=st.data())
def test_fuzz_machine_files(worker, cases, files, data):
    folder = mutated_file(data, cases, "m.yaml", files["machine"])
    (folder / "job.yaml").write_text(yaml.safe_dump({**files["job"], "machine": "./m.yaml"}))
    check(worker.run(["validate", "job.yaml", "-q"], folder))


@settings(FUZZ, max_examples=15)
@given(data=st.data())
def test_fuzz_tool_lists(worker, cases, files, data):
    """select-cutter refuses a bad list before computing anything (exit 2), or runs."""
    folder = mutated_file(data, cases, "tools.yaml", files["tools"])
    reply = worker.run(["select-cutter", "job.yaml", "--tools", "tools.yaml", "-q",
                        "--workers", "1"], folder)  # fmt: skip
    assert "crash" not in reply, reply["crash"]
    assert "hang" not in reply and "died" not in reply, reply
    assert reply["code"] in (0, 2, 3), reply
    if reply["code"]:
        assert len(reply["stderr"].strip().splitlines()) == 1, reply


@settings(FUZZ, max_examples=12)
@given(data=st.data())
def test_fuzz_jobs_through_the_amap(worker, cases, files, data):
    """Valid-looking numbers that reach the sampling and the A-map (within the job's
    0.25 GiB memory limit)."""
    folder = cases.folder()
    job = copy.deepcopy(files["job"])
    for section, key, values in [
        ("sampling", "u", [3, 4, 9]),
        ("amap", "theta_bins", [4, 5, 13]),
        ("amap", "lambda_step", [0.7, 13.0, 45.0, 90.0]),
        ("amap", "max_tilt", [1.0, 30.0, 90.0, 180.0]),
        ("cutter", "corner_radius", [0.0, 4.0]),
        ("cutter", "length", [1.01, 5.0, 300.0]),
        ("amap", "holder_clearance", [0.0, 50.0]),
        ("surface", "domain", [{"u": [0, 1e-9]}, {"u": [0.999, 1]}, {"v": [0.2, 0.3]}]),
    ]:
        if data.draw(st.booleans()):
            job[section][key] = data.draw(st.sampled_from(values))
    (folder / "job.yaml").write_text(yaml.safe_dump(job))
    check(worker.run(["amap", "job.yaml", "-q", "--workers", "1"], folder))


@pytest.fixture(scope="module")
def program(worker, cases):
    """A program the tiny job's run writes (its folder)."""
    folder = cases.folder()
    reply = worker.run(["run", "job.yaml", "-q", "--workers", "1"], folder, seconds=600)
    assert reply.get("code") == 0, reply
    return folder


@settings(FUZZ, max_examples=10)
@given(data=st.data())
def test_fuzz_program_files(worker, program, data):
    """`verify --parser own` on a mutated program: exit 0, 2 or 3 with one line."""
    lines = (program / "out" / "program.ngc").read_text().splitlines()
    for _ in range(data.draw(st.integers(1, 4))):
        i = data.draw(st.integers(0, len(lines) - 1))
        op = data.draw(st.sampled_from(["drop", "double", "garbage", "number", "truncate"]))
        if op == "drop":
            del lines[i]
        elif op == "double":
            lines.insert(i, lines[i])
        elif op == "garbage":
            lines[i] = data.draw(
                st.sampled_from(["G0 X", "M2", "G93 F", "(", "X1e999", "G10 L2 P1 X", "%", "\0"])
            )
        elif op == "number":
            word = data.draw(st.sampled_from(["X", "Y", "Z", "A", "C", "F"]))
            value = data.draw(st.sampled_from(["1e300", "-1e300", "nan", "0", "-0.0001", "9" * 40]))
            lines[i] = f"{lines[i]} {word}{value}"
        else:
            lines = lines[:i]
        if not lines:
            lines = [""]
    (program / "fuzz.ngc").write_text("\n".join(lines) + "\n")
    argv = ["verify", "job.yaml", "--program", "fuzz.ngc", "--parser", "own", "-q",
            "--workers", "1", "-o", "verify-out"]  # fmt: skip
    check(worker.run(argv, program))
