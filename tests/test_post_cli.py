"""`sculptcam post`: summary JSON, outputs, one-line errors with exit codes 2 and 3."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from sculptcam.cli import main

sys.path.insert(0, str(Path(__file__).parent))
from rs274.helpers import beyond_limits, two_passes  # noqa: E402

SURFACE = """type: nurbs
degree_u: 1
degree_v: 1
knots_u: [0, 0, 1, 1]
knots_v: [0, 0, 1, 1]
control_points:
  - [[-30, -6, 4], [-30, 6, 4]]
  - [[30, -6, 10], [30, 6, 10]]
"""


def paths_json(cl):
    passes = []
    for k in range(cl.passes):
        sl = cl.pass_slice(k)
        passes.append({"cl": cl.tips[sl].tolist(), "axis": cl.axes[sl].tolist()})
    cutter = {"radius": 3.0, "corner_radius": 1.0, "length": 30.0, "holder": []}
    return {"units": "mm", "strategy": "amap", "cutter": cutter, "passes": passes}


@pytest.fixture
def job(tmp_path):
    (tmp_path / "plane.yaml").write_text(SURFACE)
    path = tmp_path / "job.yaml"
    path.write_text(
        "name: dome\nsurface: {file: plane.yaml}\n"
        "cutter: {radius: 3, corner_radius: 1, length: 30}\n"
        "post: {feed: 1500, clearance: 15}\n"
    )
    return path


def write_paths(tmp_path, cl, name="paths.json"):
    path = tmp_path / name
    path.write_text(json.dumps(paths_json(cl)))
    return path


def test_post_writes_program_and_apt_and_prints_summary(tmp_path, job, capsys):
    cl, _ = two_passes()
    paths = write_paths(tmp_path, cl)
    out, apt = tmp_path / "o" / "dome.ngc", tmp_path / "o" / "dome.apt"
    code = main(
        ["post", str(paths), "--job", str(job), "-o", str(out), "--apt", str(apt), "--json", "-q"]
    )
    assert code == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["passes"] == 2 and summary["segments"] == 2
    assert summary["blocks"] == sum(
        1 for line in out.read_text().splitlines() if line.startswith(("G0 ", "G1 "))
    )
    assert summary["a_range"][0] < -15 and summary["a_range"][1] == 0
    assert summary["time_min"] > summary["cut_time_min"] > 0
    # auto setup from the surface's bounding box: centred on C, lowest point z = 4 on the table
    assert summary["part_origin"] == [0.0, 0.0, -4.0]
    assert summary["part_bbox"] == [[-30.0, -6.0, 4.0], [30.0, 6.0, 10.0]]
    text = out.read_text()
    assert "(job: dome)" in text and "(PART_ORIGIN X0 Y0 Z-4)" in text
    assert apt.read_text().startswith("PARTNO/DOME\nUNITS/MM\n")
    assert "FEDRAT/1500,MMPM" in apt.read_text()


def test_default_outputs_go_to_the_job_output_folder(tmp_path, job):
    cl, _ = two_passes()
    assert main(["post", str(write_paths(tmp_path, cl)), "--job", str(job), "-q"]) == 0
    assert (tmp_path / "out" / "dome" / "program.ngc").is_file()
    assert (tmp_path / "out" / "dome" / "cl.apt").is_file()


def test_beyond_limits_exits_3_names_the_pass_and_writes_nothing(tmp_path, job):
    cl, _ = beyond_limits()
    out = tmp_path / "never.ngc"
    p = subprocess.run(
        [
            sys.executable,
            "-m",
            "sculptcam",
            "post",
            str(write_paths(tmp_path, cl)),
            "--job",
            str(job),
            "-o",
            str(out),
            "-q",
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert p.returncode == 3
    assert p.stderr.strip() == (
        "sculptcam: pass 1, point 1: A = -105.000° beyond the A limit -100…50 on both branches"
    )
    assert not out.exists() and not (tmp_path / "cl.apt").exists()


@pytest.mark.parametrize(
    "edit, message",
    [
        (
            lambda d: d["passes"][0]["axis"].__setitem__(1, [0, 0, 0.8]),
            "passes[0].axis[1]: not a unit vector (|v| = 0.8)",
        ),
        (lambda d: d["passes"][1].pop("cl"), "passes[1].cl: missing required field"),
        (lambda d: d["passes"][0]["cl"].pop(), "passes[0].axis: expected as many axes"),
        (lambda d: d.update(units="inch"), "units: expected 'mm'"),
        (
            lambda d: d.update(cutter={"radius": 4, "corner_radius": 1, "length": 30}),
            "cutter.radius: the paths were made for radius 4 mm but the job's cutter has 3 mm",
        ),
        (
            lambda d: d["passes"][0]["cl"].__setitem__(2, [1, 2]),
            "passes[0].cl[2]: expected [x, y, z]",
        ),
    ],
)
def test_bad_paths_file_exit_2_names_file_and_field(tmp_path, job, capsys, edit, message):
    cl, _ = two_passes()
    data = paths_json(cl)
    edit(data)
    path = tmp_path / "paths.json"
    path.write_text(json.dumps(data))
    assert main(["post", str(path), "--job", str(job), "-q"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"sculptcam: {path}: {message}")
    assert "\n" not in err


def test_help_has_an_example():
    p = subprocess.run(
        [sys.executable, "-m", "sculptcam", "post", "--help"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert p.returncode == 0 and "Example: sculptcam post" in p.stdout


def test_tcp_job_setting_reaches_the_program(tmp_path, job):
    job.write_text(
        job.read_text().replace(
            "clearance: 15}", "clearance: 15, tcp: true, part_origin: [1, 2, 3]}"
        )
    )
    cl, _ = two_passes()
    out = tmp_path / "tcp.ngc"
    assert (
        main(["post", str(write_paths(tmp_path, cl)), "--job", str(job), "-o", str(out), "-q"]) == 0
    )
    text = out.read_text()
    assert "M428" in text and "G10 L2 P1 X1 Y2 Z3 A0 C0" in text
    assert "given by the job" in text
    assert np.isclose(float(text.split("(PART_ORIGIN X")[1].split()[0]), 1.0)


def _link_sweep_clearance(text, box):
    """Least height of the tip above the box's corners over the program's level rapids.

    Every rapid at constant joint Z (the link traverses and reorientations) is
    followed joint-linearly, 1 sample per 0.25° of A or C, as the control moves it.
    """
    from sculptcam.machine.kinematics import joints_from_angles
    from sculptcam.machine.spec import load_machine
    from sculptcam.verify.reader import read_program

    m = load_machine(Path(__file__).parent.parent / "configs" / "machines" / "xyzac-trt.yaml")
    moves = read_program(text, m)
    corners = np.array(
        [[box[i][0], box[j][1], box[k][2]] for i in (0, 1) for j in (0, 1) for k in (0, 1)]
    )
    worst = np.inf
    for i in range(1, len(moves.kind)):
        q0, q1 = moves.joints[i - 1], moves.joints[i]
        if moves.kind[i] != 0 or not np.isfinite(q0[2:]).all() or not np.isfinite(q1[2:]).all():
            continue
        if abs(q1[2] - q0[2]) > 1e-9:
            continue
        n = int(np.degrees(np.abs(q1[3:] - q0[3:]).max()) * 4) + 2
        s = np.linspace(0.0, 1.0, n)[:, None]
        a, c = q0[3] + s * (q1[3] - q0[3]), q0[4] + s * (q1[4] - q0[4])
        z = joints_from_angles(m, corners[None], a, c, moves.part_origin)[..., 2]
        worst = min(worst, float(q0[2] - z.max()))
    return worst


def test_links_clear_the_whole_surface_and_the_obstacles(tmp_path, job):
    # only a strip of the surface is machined, and a clamp stands beside the part:
    # the links must clear both the whole surface and the clamp, not just the strip
    import trimesh

    clamp = trimesh.creation.box(extents=(8.0, 8.0, 30.0))
    clamp.apply_translation((36.0, 0.0, 15.0))
    clamp.export(tmp_path / "clamp.stl")
    job.write_text(
        job.read_text()
        .replace("{file: plane.yaml}", "{file: plane.yaml, domain: {u: [0, 0.2]}}")
        .replace("post:", "obstacles: [clamp.stl]\npost:")
    )
    cl, _ = two_passes()
    out = tmp_path / "o.ngc"
    args = ["post", str(write_paths(tmp_path, cl)), "--job", str(job), "-o", str(out)]
    assert main([*args, "-q"]) == 0
    clamp_box = [[32.0, -4.0, 0.0], [40.0, 4.0, 30.0]]
    whole_surface = [[-30.0, -6.0, 4.0], [30.0, 6.0, 10.0]]
    assert _link_sweep_clearance(out.read_text(), clamp_box) >= 15.0 / 2 - 1e-6
    assert _link_sweep_clearance(out.read_text(), whole_surface) >= 15.0 / 2 - 1e-6
    # the setup is the whole surface's box (not the strip's): centred, lowest point z = 4
    assert "(PART_ORIGIN X0 Y0 Z-4)" in out.read_text()


def test_the_same_path_for_program_and_apt_is_refused(tmp_path, job, capsys):
    cl, _ = two_passes()
    same = tmp_path / "same.apt"
    code = main(
        ["post", str(write_paths(tmp_path, cl)), "--job", str(job), "-o", str(same)]
        + ["--apt", str(tmp_path / "." / "same.apt"), "-q"]
    )
    assert code == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("sculptcam: --apt: the APT file would overwrite the program")
    assert not same.exists()


@pytest.mark.parametrize("which", ["-o", "--apt"])
def test_an_unwritable_output_exits_2_naming_it_and_writes_neither(tmp_path, job, capsys, which):
    cl, _ = two_passes()
    paths = write_paths(tmp_path, cl)
    good = {"-o": tmp_path / "p.ngc", "--apt": tmp_path / "p.apt"}
    good[which] = Path("/proc/nope") / f"x{which.strip('-')}"
    args = [
        "post",
        str(paths),
        "--job",
        str(job),
        "-o",
        str(good["-o"]),
        "--apt",
        str(good["--apt"]),
    ]
    assert main([*args, "-q"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"sculptcam: {good[which]}: cannot") and "\n" not in err
    assert not (tmp_path / "p.ngc").exists() and not (tmp_path / "p.apt").exists()


def test_a_linearize_tol_below_the_resolution_names_the_job_and_field(tmp_path, job, capsys):
    job.write_text(
        job.read_text().replace("clearance: 15}", "clearance: 15, linearize_tol: 0.00001}")
    )
    cl, _ = two_passes()
    assert main(["post", str(write_paths(tmp_path, cl)), "--job", str(job), "-q"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"sculptcam: {job}: post.linearize_tol: must be > half the output")
