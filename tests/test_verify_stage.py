"""The verify stage against closed forms: scallop, gouge, holder in an obstacle, A limit.

Every program here is hand-made CL data on an analytic plane, posted by the
real post-processor and read back from its G-code, so nothing depends on the
planner.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import trimesh
from verify_plane import SIZE_X, R, W, program, write_job, zigzag

from sculptcam.cli import main
from sculptcam.pipeline.verify import verify_program, verify_settings


def exact_settings(job, **kw):
    """Blades every 0.05 mm (a blade row on every cusp line y = W/2 + kW) and pose
    sub-steps of exactly 0.05 mm on the 3 mm moves, so every blade has a pose
    right above it: the discrete minimum is the continuous sweep's, exactly."""
    ds = 0.05
    # simulate.substep_length for a ball over a plane with the cusp-flank rule:
    # Δs = 2 √(ε (2ρ − ε)), ρ = R − h (h = the job's scallop, 0.05)
    rho = R - 0.05
    eps = (rho - math.sqrt(rho * rho - ds * ds / 4.0)) * (1.0 + 1e-9)
    return verify_settings(job, spacing=0.05, substep_eps=eps, **kw)


@pytest.fixture
def job(tmp_path):
    return write_job(tmp_path)


def test_ball_end_zigzag_scallop_is_the_closed_form_within_1um(job):
    v = verify_program(job, program(job, zigzag()), settings=exact_settings(job))
    h = R - math.sqrt(R * R - (W / 2) ** 2)
    r = v.report
    assert abs(r["max_scallop_mm"] - h) < 1e-6
    assert r["max_gouge_mm"] < 1e-9 and r["gouge_points"] == 0
    assert r["collisions"] == 0 and r["axis_limit_violations"] == 0
    assert r["uncut_area_pct"] == 0.0 and v.safe
    # the cusp lines carry the maximum, the pass lines are cut to the surface
    y = v.blades.points[:, 1]
    on_cusp = np.isclose(np.mod(y - W / 2, W), 0.0, atol=1e-9)
    assert np.allclose(v.remaining[on_cusp], h, atol=1e-6)
    on_pass = np.isclose(np.mod(y, W), 0.0, atol=1e-9) | np.isclose(np.mod(y, W), W, atol=1e-9)
    assert np.abs(v.remaining[on_pass]).max() < 1e-9


def test_deliberate_gouge_is_found_with_its_depth_and_line(job):
    text = program(job, zigzag(dip=(3, 0.05)))
    v = verify_program(job, text, settings=exact_settings(job))
    r = v.report
    assert abs(r["max_gouge_mm"] - 0.05) < 1e-6
    assert r["gouge_points"] > 0 and not v.safe
    assert any("gouge" in p for p in r["problems"])
    ex = r["gouge_examples"][0]
    assert ex["depth_mm"] == pytest.approx(0.05, abs=1e-6)
    assert ex["point"][:2] == pytest.approx([SIZE_X / 2, 3 * W], abs=1e-9)
    # the block that cut deepest ends at the dipped CL point (X = 5 - 5 with W = -5)
    line = text.splitlines()[ex["line"] - 1]
    assert line.startswith("G1 ") and "Z-0.05" in line


def box_stl(folder, name, lo, hi):
    box = trimesh.creation.box(bounds=np.array([lo, hi], dtype=float))
    box.export(folder / name)
    return name


def test_holder_through_an_obstacle_is_found(tmp_path):
    # a small block over pass 3 (y = 3) at 32…34 mm: the holder (30…50 mm above the
    # tip) runs through it while cutting; the cutter body (0…30 mm) passes under it
    name = box_stl(tmp_path, "bar.stl", [4.0, 2.5, 32.0], [6.0, 3.5, 34.0])
    job = write_job(tmp_path, [name])
    text = program(job, zigzag())
    settings = verify_settings(job, max_blades=20_000, obstacle_spacing=1.0)
    v = verify_program(job, text, settings=settings)
    r = v.report
    assert r["collisions"] > 0 and not v.safe
    holder = [c for c in r["collision_examples"] if c["tool"] == "holder segment 0"]
    assert holder and all(c["object"] == "obstacle bar.stl" for c in holder)
    assert all(32.0 - 1e-9 <= c["point"][2] <= 34.0 + 1e-9 for c in holder)
    assert any(text.splitlines()[c["line"] - 1].startswith("G1 ") for c in holder)
    assert r["max_gouge_mm"] < 1e-6


def test_an_obstacle_over_the_holder_hits_the_spindle(tmp_path):
    # a bar over pass 3 at 55…57 mm, above the holder's top (50 mm): the job's tool
    # misses it, the spindle above the holder (sculptcam.tool) does not
    name = box_stl(tmp_path, "roof.stl", [4.0, 2.5, 55.0], [6.0, 3.5, 57.0])
    job = write_job(tmp_path, [name])
    text = program(job, zigzag())
    settings = verify_settings(job, max_blades=20_000, obstacle_spacing=1.0)
    r = verify_program(job, text, settings=settings).report
    spindle = [c for c in r["collision_examples"] if c["tool"] == "spindle"]
    assert spindle and all(55.0 - 1e-9 <= c["point"][2] <= 57.0 + 1e-9 for c in spindle)
    assert any(text.splitlines()[c["line"] - 1].startswith("G1 ") for c in spindle)


def test_obstacle_out_of_reach_is_no_collision(tmp_path):
    name = box_stl(tmp_path, "far.stl", [60.0, 60.0, 0.0], [70.0, 70.0, 10.0])
    job = write_job(tmp_path, [name])
    v = verify_program(
        job, program(job, zigzag()), settings=verify_settings(job, max_blades=20_000)
    )
    assert v.report["collisions"] == 0 and v.report["obstacle_points"] > 0 and v.safe


def test_a_beyond_its_limit_is_found_with_its_line(job):
    lines = program(job, zigzag()).splitlines()
    at = next(i for i, s in enumerate(lines) if s.startswith("G0 Z15") and i > 30)
    lines[at + 1 : at + 1] = ["G0 A-120", "G0 A0"]
    text = "\n".join(lines) + "\n"
    v = verify_program(job, text, settings=verify_settings(job, max_blades=20_000))
    r = v.report
    assert r["axis_limit_violations"] == 1 and not v.safe
    ex = r["axis_limit_examples"][0]
    assert ex["line"] == at + 2 and ex["what"].startswith("A = -120.0") and "A limit" in ex["what"]
    assert r["a_range_deg"][0] == pytest.approx(-120.0)


def test_program_without_part_origin_uses_the_job_setup(job):
    text = program(job, zigzag())
    stripped = "\n".join(s for s in text.splitlines() if not s.startswith("(PART_ORIGIN"))
    a = verify_program(job, text, settings=verify_settings(job, max_blades=20_000))
    b = verify_program(job, stripped, settings=verify_settings(job, max_blades=20_000))
    assert a.report["max_scallop_mm"] == b.report["max_scallop_mm"]
    assert np.array_equal(a.remaining, b.remaining)


def test_arcs_are_refused_with_their_line(job):
    from sculptcam.errors import InputError

    text = program(job, zigzag()).replace("G1 X0", "G2 X0 I1 J0", 1)
    line = next(i for i, s in enumerate(text.splitlines(), 1) if s.startswith("G2 "))
    with pytest.raises(InputError, match=f"line {line}: G2 is not supported"):
        verify_program(job, text)


@pytest.mark.slow
def test_verify_cli_writes_the_report_and_exits_3_on_a_gouge(job, tmp_path, capsys):
    import json

    good = tmp_path / "good.ngc"
    bad = tmp_path / "bad.ngc"
    good.write_text(program(job, zigzag()))
    bad.write_text(program(job, zigzag(dip=(2, 0.05))))
    out = tmp_path / "rep"
    args = ["verify", str(job.path), "-o", str(out), "-q", "--max-blades", "5000"]
    assert main([*args, "--program", str(good), "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["safe"] and report["program"] == "good.ngc"
    assert (out / "good.report.json").is_file() and (out / "good.report.md").is_file()
    assert (out / "good.remaining.png").read_bytes()[:4] == b"\x89PNG"
    assert main([*args, "--program", str(bad)]) == 3
    err = capsys.readouterr().err
    assert "gouge" in err and "unsafe" in err
    # an unsafe report is written under a name make does not take for the target
    assert not (out / "bad.report.json").exists()
    assert json.loads((out / "bad.UNSAFE.report.json").read_text())["max_gouge_mm"] > 0.04


def test_rs274_parser_reads_the_same_motion(job, tmp_path):
    """LinuxCNC's interpreter as the G-code reader: the same poses, the same heights.

    rs274 must be installed (as for the post-processor's tests): a missing rs274
    fails here instead of skipping."""
    path = tmp_path / "p.ngc"
    path.write_text(program(job, zigzag(dip=(1, 0.02))))
    settings = verify_settings(job, max_blades=5_000)
    own = verify_program(job, path.read_text(), settings=settings, path=path)
    ref = verify_program(job, path.read_text(), settings=settings, path=path, parser="rs274")
    # rs274 starts from all axes at 0, our reader from "unknown" until each is named
    known = np.all(np.isfinite(own.moves.joints), axis=1)
    assert np.allclose(ref.moves.joints[known], own.moves.joints[known], atol=1e-9)
    assert np.allclose(ref.remaining, own.remaining, atol=1e-9)
    assert ref.report["max_gouge_mm"] == pytest.approx(0.02, abs=1e-3)
    assert ref.report["parser"] == "rs274"
