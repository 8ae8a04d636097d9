"""Hostile inputs: each is exit 2 (or 0 where it is fine) with one line on stderr naming
the file and the problem, in bounded time, never a traceback or a hang.

Every case starts from a small valid job (a 50 × 40 mm plane on a 7 × 7 grid, 8 θ bins,
15° λ steps), breaks one thing and runs the CLI in-process (`sculptcam.cli.main`), so an
exception that is not a `SculptcamError` fails the test with its traceback; each case is
stopped after `CASE_SECONDS` by SIGALRM.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import trimesh
import yaml
from helpers import write_probe_job

from sculptcam.cli import main
from sculptcam.fileio import FolderLock

CASE_SECONDS = 60


class CaseTimeout(Exception):
    """A case ran longer than CASE_SECONDS (a hang)."""


@pytest.fixture(autouse=True)
def bounded():
    def expire(signum, frame):
        raise CaseTimeout(f"no answer within {CASE_SECONDS} s")

    old = signal.signal(signal.SIGALRM, expire)
    signal.alarm(CASE_SECONDS)
    yield
    signal.alarm(0)
    signal.signal(signal.SIGALRM, old)


def scene(folder: Path, **changes) -> Path:
    """A valid job in ``folder`` (`helpers.PROBE_JOB` on the shipped machine) with top-level
    ``changes``; returns the job file."""
    return write_probe_job(folder, **{"machine": "xyzac-trt", **changes})


def one_line(capsys, argv, code):
    """Run the CLI; assert its exit code and one line on stderr; return that line."""
    got = main([*argv, "-q"])
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert got == code, (got, err)
    assert len(lines) == 1, lines
    assert "Traceback" not in err
    return lines[0]


def laughs(levels: int = 9) -> str:
    """A billion-laughs tree: 9 lists of 9 aliases each, 9⁹ values."""
    text = 'a: &a ["lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol"]\n'
    names = "abcdefghijk"
    for p, c in zip(names[: levels - 1], names[1:levels], strict=True):
        text += f"{c}: &{c} [" + ", ".join([f"*{p}"] * 9) + "]\n"
    return text


# ---------------------------------------------------------------- bounded YAML and JSON


def test_billion_laughs_in_the_job_name(tmp_path, capsys):
    path = scene(tmp_path)
    text = path.read_text()
    bomb = laughs().replace("\n", "\n  ")  # under a `name:` mapping
    path.write_text(text.replace("name: probe", "name:\n  " + bomb.rstrip()))
    line = one_line(capsys, ["validate", str(path)], 2)
    assert "job.yaml: line " in line and "expands to more than 1000000 values" in line


def test_alias_bomb_surface_grid(tmp_path, capsys):
    """An 80 kB surface file whose aliases expand to a 10⁴ × 10⁴ control grid."""
    path = scene(tmp_path)
    point = "p: &p [1.5, 2.5, 3.5]\n"
    row = "row: &r [" + ", ".join(["*p"] * 10_000) + "]\n"
    grid = "control_points: [" + ", ".join(["*r"] * 10_000) + "]\n"
    surface = tmp_path / "part.surface.yaml"
    surface.write_text(point + row + grid)
    assert 75_000 < surface.stat().st_size < 85_000
    line = one_line(capsys, ["validate", str(path)], 2)
    assert "part.surface.yaml: line 3: the document expands to more than" in line


@pytest.mark.parametrize("which", ["job", "surface"])
def test_nested_100000_deep(tmp_path, capsys, which):
    path = scene(tmp_path)
    deep = "[" * 100_000 + "]" * 100_000
    if which == "job":
        path.write_text(path.read_text().replace("name: probe", f"name: {deep}"))
    else:
        (tmp_path / "part.surface.yaml").write_text(f"knots_u: {deep}\n")
    line = one_line(capsys, ["validate", str(path)], 2)
    name = "job.yaml" if which == "job" else "part.surface.yaml"
    assert f"{name}: line " in line and ": lists and mappings nested deeper than 64 levels" in line


def test_json_surface_nested_deep(tmp_path, capsys):
    path = scene(tmp_path, surface={"file": "part.json"})
    (tmp_path / "part.json").write_text('{"knots_u": ' + "[" * 100_000 + "]" * 100_000 + "}")
    line = one_line(capsys, ["validate", str(path)], 2)
    assert "part.json" in line and "nested deeper than 64 levels" in line


def test_recursive_alias_is_refused(tmp_path, capsys):
    path = scene(tmp_path)
    path.write_text(path.read_text() + "obstacles: &o [x.stl, *o]\n")
    line = one_line(capsys, ["validate", str(path)], 2)
    assert "job.yaml: line " in line and "recursive structure" in line


def test_aliases_pyyaml_writes_for_shared_lists_are_fine(tmp_path, capsys):
    """`yaml.safe_dump` writes an anchor and aliases for a list that appears twice."""
    holder = {"radius": 8.0, "length": 10.0}
    path = scene(tmp_path)
    job = yaml.safe_load(path.read_text())
    job["cutter"]["holder"] = [holder, holder]
    path.write_text(yaml.safe_dump(job))
    assert "*id001" in path.read_text()
    assert main(["validate", str(path), "-q"]) == 0


def test_machine_file_syntax_error_is_one_line(tmp_path, capsys):
    path = scene(tmp_path, machine="./m.yaml")
    (tmp_path / "m.yaml").write_text("name: m\naxes: {X: [1, 2\nkinematics: xyzac-trt\n")
    line = one_line(capsys, ["validate", str(path)], 2)
    assert "m.yaml: line 3: not valid YAML" in line


def test_tool_list_alias_bomb(tmp_path, capsys):
    path = scene(tmp_path)
    (tmp_path / "tools.yaml").write_text(laughs())
    line = one_line(
        capsys, ["select-cutter", str(path), "--tools", str(tmp_path / "tools.yaml")], 2
    )
    assert "tools.yaml: line " in line and "expands to" in line


@pytest.mark.parametrize(
    "text, fragment",
    [
        ("name: 2001-02-30\n", "day is out of range for month"),
        ("name: " + "9" * 5000 + "\n", "an integer with more than 4300 digits"),
        ("name: !!python/object:os.system x\n", "could not determine a constructor"),
        ("name: a\n---\nname: b\n", "expected a single document"),
        (b"name: \xff\xfe\n", "not UTF-8 text"),
    ],
    ids=["bad-date", "long-integer", "python-tag", "two-documents", "not-utf8"],
)
def test_yaml_values_the_safe_loader_cannot_build(tmp_path, capsys, text, fragment):
    path = tmp_path / "job.yaml"
    path.write_bytes(text if isinstance(text, bytes) else text.encode())
    line = one_line(capsys, ["validate", str(path)], 2)
    assert "job.yaml" in line and fragment in line


def test_huge_integer_in_a_number_field(tmp_path, capsys):
    path = scene(tmp_path)
    job = yaml.safe_load(path.read_text())
    job["cutter"]["radius"] = 10**400
    path.write_text(yaml.safe_dump(job))
    line = one_line(capsys, ["validate", str(path)], 2)
    assert "cutter.radius: expected a finite number, got an integer of more than 50 digits" in line


# ----------------------------------------------------------------------- sizes


@pytest.mark.parametrize(
    "sampling, amap, field, need",
    [
        ({"u": 100_000, "v": 100_000}, {}, "sampling", "TiB"),
        ({"u": 3000, "v": 3000}, {}, "sampling", "GiB"),
        ({}, {"theta_bins": 10_000_000}, "amap.theta_bins", "TiB"),
        ({}, {"lambda_step": 1e-7}, "amap.lambda_step", "TiB"),
        # an integer count far beyond the float range: no float arithmetic overflows
        ({"u": 10**400, "v": 5}, {}, "sampling", "10^"),
    ],
    ids=["sampling-1e5", "sampling-3000", "theta-bins-1e7", "lambda-step-1e-7", "sampling-1e400"],
)
def test_sizes_beyond_the_memory_limit(tmp_path, capsys, sampling, amap, field, need):
    path = scene(tmp_path, sampling=sampling, amap=amap)
    line = one_line(capsys, ["validate", str(path)], 2)
    assert f"job.yaml: {field}: sampling " in line
    assert need in line and "above the 8 GiB limit (compute.memory_limit_gb)" in line
    # every command reads the job the same way: refused before computing
    assert one_line(capsys, ["sample", str(path)], 2) == line
    assert not (tmp_path / "out").exists()


def test_the_memory_limit_is_a_job_field(tmp_path, capsys):
    # 2·10⁶ θ bins on the 7 × 7 grid: ~16 GiB by the estimate, above the default 8 GiB,
    # while validate samples only the small grid
    big = {"theta_bins": 2_000_000, "lambda_step": 15.0}
    line = one_line(capsys, ["validate", str(scene(tmp_path, amap=big))], 2)
    assert "amap.theta_bins" in line and "8 GiB limit (compute.memory_limit_gb)" in line
    path = scene(tmp_path, amap=big, compute={"memory_limit_gb": 1000})
    assert main(["validate", str(path), "-q"]) == 0
    path = scene(tmp_path, compute={"memory_limit_gb": 0})
    line = one_line(capsys, ["validate", str(path)], 2)
    assert "compute.memory_limit_gb: must be > 0" in line


def test_the_estimate_counts_the_lambda_grid_without_building_it():
    from sculptcam.amap.limits import lambda_grid
    from sculptcam.job import lambda_count

    for step, top in [(1.0, 90.0), (3.0, 90.0), (7.0, 60.0), (0.3, 120.0), (15.0, 15.0)]:
        assert lambda_count(step, top) == lambda_grid(step, top).size


# -------------------------------------------------------------------- geometry


def _surface_with(folder: Path, edit) -> None:
    path = folder / "part.surface.yaml"
    data = yaml.safe_load(path.read_text())
    edit(data)
    path.write_text(yaml.safe_dump(data))


def _all_equal(d):
    d["control_points"] = [[[5.0, 5.0, 5.0] for _ in row] for row in d["control_points"]]


def _collinear(d):
    d["control_points"] = [[[p[0], 0.0, 0.0] for p in row] for row in d["control_points"]]


def _far(d):
    d["control_points"][0][0] = [2.0e5, 0.0, 0.0]


@pytest.mark.parametrize(
    "edit, fragment",
    [
        (_all_equal, "control_points: the surface has no area"),
        (_collinear, "control_points: the surface has no area"),
        (_far, "control_points[0][0]: coordinate 200000.0 mm is beyond ±100000 mm"),
    ],
    ids=["all-control-points-equal", "collinear", "far-away"],
)
def test_degenerate_surfaces_at_validate(tmp_path, capsys, edit, fragment):
    path = scene(tmp_path)
    _surface_with(tmp_path, edit)
    line = one_line(capsys, ["validate", str(path)], 2)
    assert "part.surface.yaml: " + fragment in line


def _triangle(folder: Path, size: float, z: float) -> None:
    v = np.array([[-size, -size, z], [size, -size, z], [0.0, size, z]])
    trimesh.Trimesh(v, [[0, 1, 2]], process=False).export(folder / "tri.stl")


def test_huge_obstacle_triangle_far_below(tmp_path, capsys):
    """A 10⁵ mm triangle 50 m below the part: trimesh's subdivision gave up
    ("max_iter exceeded!") after 10 halvings; it would need ~10¹⁰ samples."""
    path = scene(tmp_path, obstacles=["tri.stl"])
    _triangle(tmp_path, 1.0e5, -5.0e4)
    for command in ("validate", "amap"):
        line = one_line(capsys, [command, str(path)], 2)
        assert "tri.stl: obstacle mesh" in line and "sample points" in line


def test_large_obstacle_subdivides_beyond_ten_halvings(tmp_path):
    """Faces longer than 2¹⁰ × spacing: trimesh's default max_iter refused them."""
    from sculptcam.geometry.scene import sample_count, sample_mesh

    v = np.array([[0.0, 0.0, 0.0], [3000.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    mesh = trimesh.Trimesh(v, [[0, 1, 2]], process=False)
    points = sample_mesh(mesh, 1.5)
    assert len(points) <= sample_count(mesh, 1.5)
    assert np.ptp(points[:, 0]) == 3000.0


@pytest.mark.parametrize(
    "content, fragment",
    [
        (b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n", "cannot read obstacle mesh (IndexError"),
        (b"v 0 0 0\nv 1 0 0\nv 0 1 1e7\nf 1 2 3\n", "vertex coordinate of 1e+07 mm, beyond"),
        (b"v 0 0 nan\nv 1 0 0\nv 0 1 0\nf 1 2 3\n", "non-finite vertex coordinates"),
    ],
    ids=["face-index", "far-vertex", "nan-vertex"],
)
def test_bad_obstacle_meshes(tmp_path, capsys, content, fragment):
    path = scene(tmp_path, obstacles=["o.obj"])
    (tmp_path / "o.obj").write_bytes(content)
    line = one_line(capsys, ["validate", str(path)], 2)
    assert "o.obj: " in line and fragment in line


def test_garbage_stl_without_charset_normalizer(tmp_path, capsys, monkeypatch):
    """trimesh guesses the encoding of text that is not UTF-8 with charset_normalizer;
    without it the ImportError is named as what it is."""
    monkeypatch.setitem(sys.modules, "charset_normalizer", None)
    path = scene(tmp_path, obstacles=["g.stl"])
    (tmp_path / "g.stl").write_bytes(b"\xff" * 90)
    line = one_line(capsys, ["validate", str(path)], 2)
    assert "g.stl: cannot read obstacle mesh: it is neither a well-formed binary mesh" in line
    assert "'charset_normalizer', which is not installed" in line


def test_nul_in_a_file_name(tmp_path, capsys):
    path = scene(tmp_path, surface={"file": "part\0.yaml"})
    line = one_line(capsys, ["validate", str(path)], 2)
    assert "job.yaml: surface.file: expected a file name" in line


# --------------------------------------------------------------------- machines


def test_machine_path_outside_without_yaml_suffix(tmp_path, capsys):
    path = scene(tmp_path, machine="../../../etc/passwd")
    line = one_line(capsys, ["validate", str(path)], 2)
    assert "job.yaml: machine: a machine file must end in .yaml or .yml" in line


def test_bare_machine_names_stay_under_configs(tmp_path, capsys):
    """A bare name never reads a file next to the job, even one of that name."""
    from importlib.resources import files

    shipped = files("sculptcam.configs").joinpath("machines", "xyzac-trt.yaml").read_text()
    (tmp_path / "mine.yaml").write_text(shipped)
    (tmp_path / "mine").write_text(shipped)
    path = scene(tmp_path, machine="mine")
    line = one_line(capsys, ["validate", str(path)], 2)
    assert "job.yaml: machine: unknown machine 'mine' (known: " in line
    for given in ("./mine.yaml", "mine.yaml", str(tmp_path / "mine.yaml")):
        assert main(["validate", str(scene(tmp_path, machine=given)), "-q"]) == 0
    for bad in ("..", ".hidden", "a b"):
        line = one_line(capsys, ["validate", str(scene(tmp_path, machine=bad))], 2)
        assert "unknown machine" in line


# ------------------------------------------------------------------ output paths


def test_output_under_a_regular_file(tmp_path, capsys):
    (tmp_path / "afile").write_text("x")
    path = scene(tmp_path, output="afile/out")
    for command in ("sample", "run"):
        line = one_line(capsys, [command, str(path)], 2)
        assert "afile/out: cannot create the output folder: Not a directory" in line
    line = one_line(capsys, ["validate", str(path)], 2)
    assert "afile/out: cannot use the output folder: a file is in its path" in line


def test_output_is_an_existing_file(tmp_path, capsys):
    (tmp_path / "out").write_text("x")
    path = scene(tmp_path)
    line = one_line(capsys, ["amap", str(path)], 2)
    assert "out: cannot create the output folder: a file is in its place" in line


def test_plot_and_program_under_a_file(tmp_path, capsys):
    (tmp_path / "afile").write_text("x")
    path = scene(tmp_path)
    plot = str(tmp_path / "afile" / "a.png")
    line = one_line(capsys, ["amap", str(path), "--at", "0.5,0.5", "--plot", plot], 2)
    assert "afile/a.png: cannot create its folder: a file is in its place" in line
    (tmp_path / "p.json").write_text('{"passes": []}')
    program = str(tmp_path / "afile" / "p.ngc")
    argv = ["post", str(tmp_path / "p.json"), "--job", str(path), "-o", program]
    line = one_line(capsys, argv, 2)
    assert "afile/p.ngc: cannot create its folder: a file is in its place" in line
    assert not (tmp_path / "out").exists()  # refused before anything was computed


@pytest.fixture
def immutable(tmp_path):
    folder = tmp_path / "frozen"
    folder.mkdir()
    if shutil.which("chattr") is None:
        pytest.skip("no chattr")
    if subprocess.run(["chattr", "+i", str(folder)], capture_output=True).returncode:
        pytest.skip("chattr +i not permitted here")
    yield folder
    subprocess.run(["chattr", "-i", str(folder)], check=True)


def test_immutable_output_folder(tmp_path, capsys, immutable):
    path = scene(tmp_path, output="frozen")
    line = one_line(capsys, ["sample", str(path)], 2)
    assert "frozen: cannot write into the output folder: Operation not permitted" in line
    line = one_line(capsys, ["validate", str(path)], 2)
    assert "frozen: cannot write into the output folder" in line


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into a read-only folder")
def test_read_only_output_folder(tmp_path, capsys):
    (tmp_path / "ro").mkdir(mode=0o555)
    path = scene(tmp_path, output="ro")
    line = one_line(capsys, ["sample", str(path)], 2)
    assert "ro: cannot write into the output folder: Permission denied" in line


def test_a_held_lock_refuses_a_second_writer(tmp_path, capsys):
    path = scene(tmp_path)
    out = tmp_path / "out"
    out.mkdir()
    with FolderLock(out):
        line = one_line(capsys, ["sample", str(path)], 2)
    assert f"out/.sculptcam.lock: another sculptcam command (pid {os.getpid()})" in line
    assert "is writing into" in line and "give another output folder" in line
    assert main(["sample", str(path), "-q"]) == 0  # free again
    assert main(["sample", str(path), "-q"]) == 0  # a command lets it go when it ends


def test_a_file_system_without_locks_goes_on_unlocked(tmp_path, capsys, monkeypatch):
    import errno
    import fcntl

    def no_locks(fd, op):
        raise OSError(errno.ENOLCK, "No locks available")

    monkeypatch.setattr(fcntl, "flock", no_locks)
    line = one_line(capsys, ["sample", str(scene(tmp_path))], 0)
    assert "out/.sculptcam.lock: cannot lock (No locks available); going on without" in line
    assert (tmp_path / "out" / "samples.npz").is_file()


# -------------------------------------------------------------------- artifacts


def _damage(path: Path, how: str) -> None:
    data = bytearray(path.read_bytes())
    if how == "truncated":
        path.write_bytes(bytes(data[: len(data) // 2]))
    elif how == "empty":
        path.write_bytes(b"")
    elif how == "bit-flip":
        for offset in range(200, len(data) - 200, 97):
            data[offset] ^= 0x10
        path.write_bytes(bytes(data))


@pytest.mark.parametrize("how", ["truncated", "empty", "bit-flip"])
@pytest.mark.parametrize("name", ["samples.npz", "amap.npz"])
def test_damaged_artifact_is_recomputed_and_said(tmp_path, capsys, name, how):
    path = scene(tmp_path)
    assert main(["amap", str(path), "-q"]) == 0
    artifact = tmp_path / "out" / name
    good = artifact.read_bytes()
    _damage(artifact, how)
    line = one_line(capsys, ["amap", str(path)], 0)
    assert f"out/{name}: stale artifact: " in line and "recomputing it" in line
    assert artifact.read_bytes() == good  # recomputed, the same bytes


def _replace_member(path: Path, name: str, value) -> None:
    with np.load(path) as data:
        arrays = {k: data[k] for k in data.files}
    arrays[name] = value
    from sculptcam.fileio import write_npz

    write_npz(path, **arrays)


@pytest.mark.parametrize(
    "artifact, member, value, fragment",
    [
        ("amap.npz", "lambda_min_deg", np.zeros((3, 8)), "lambda_min_deg is float64 (3, 8)"),
        ("amap.npz", "bound_max", np.full((49, 8), 77, np.int8), "bound_max has unknown codes"),
        ("samples.npz", "frames", np.zeros((49, 3)), "frames is float64 (49, 3)"),
        ("samples.npz", "shape", np.array([5, 5]), "uv is float64 (49, 2), expected float (25, 2)"),
    ],
    ids=["amap-lambda-bounds", "amap-codes", "samples-frames", "samples-shape"],
)
def test_member_of_another_shape_under_an_intact_key(
    tmp_path, capsys, artifact, member, value, fragment
):
    path = scene(tmp_path)
    assert main(["amap", str(path), "-q"]) == 0
    target = tmp_path / "out" / artifact
    good = target.read_bytes()
    _replace_member(target, member, value)
    line = one_line(capsys, ["amap", str(path)], 0)
    assert "stale artifact" in line and fragment in line
    assert target.read_bytes() == good


def test_amap_of_another_grid_under_an_intact_key(tmp_path, capsys):
    """An A-map whose arrays fit together but not the job's θ grid."""
    path = scene(tmp_path)
    assert main(["amap", str(path), "-q"]) == 0
    target = tmp_path / "out" / "amap.npz"
    with np.load(target) as data:
        arrays = {k: data[k] for k in data.files}
    keep = slice(0, 4)
    arrays.update(
        theta_deg=arrays["theta_deg"][keep],
        **{k: arrays[k][:, keep] for k in ("feasible", "lambda_min_deg", "lambda_max_deg")},
        **{k: arrays[k][:, keep] for k in ("bound_min", "bound_max")},
    )
    from sculptcam.fileio import write_npz

    write_npz(target, **arrays)
    line = one_line(capsys, ["amap", str(path)], 0)
    assert "stale artifact: it has 49 points × 4 θ bins, the job 49 × 8" in line


@pytest.mark.parametrize(
    "text, fragment",
    [
        ('{"passes": [{"cl": [[0, 0, 0]', "line 1: not valid JSON"),
        ('{"passes": ' + "[" * 5000 + "]" * 5000 + "}", "nested deeper than 64 levels"),
        ("", "not valid JSON"),
    ],
    ids=["truncated", "deep", "empty"],
)
def test_post_of_a_corrupt_paths_file(tmp_path, capsys, text, fragment):
    path = scene(tmp_path)
    paths = tmp_path / "given.json"
    paths.write_text(text)
    line = one_line(capsys, ["post", str(paths), "--job", str(path)], 2)
    assert "given.json" in line and fragment in line


def test_read_paths_refuses_flat_or_ragged_rows(tmp_path):
    from sculptcam.errors import InputError
    from sculptcam.toolpath.paths import read_paths

    p = {k: [[0.0, 0.0, 1.0]] * 2 for k in ("cc", "normal", "axis", "cl")}
    p["uv"] = [[0.0, 0.0]] * 2
    for key, bad in (("cc", [0.0] * 6), ("uv", [[0, 0, 0]] * 2), ("cl", [[0, 0, float("nan")]])):
        path = tmp_path / "p.json"
        path.write_text(json.dumps({"passes": [{**p, key: bad}]}))
        with pytest.raises(InputError, match=rf"passes\[0\]\.{key}"):
            read_paths(path)


@pytest.mark.slow
def test_run_over_deeply_nested_paths_and_report(tmp_path, capsys):
    """JSON artifacts nested 100 000 deep (Python's json recursion limit) are stale."""
    path = scene(tmp_path)
    assert main(["run", str(path), "-q", "--workers", "1"]) == 0
    out = tmp_path / "out"
    program = (out / "program.ngc").read_bytes()
    deep = '{"inputs_key": ' + "[" * 100_000 + "]" * 100_000 + "}"
    for name in ("paths.json", "report.json"):
        (out / name).write_text(deep)
    line = one_line(capsys, ["run", str(path), "--workers", "1"], 0)
    assert "out/paths.json: stale artifact: cannot read (RecursionError)" in line
    assert (out / "program.ngc").read_bytes() == program
    assert json.loads((out / "report.json").read_text())["safe"] is True
