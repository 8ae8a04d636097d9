"""The sampling warning (`toolpath.spacing`): a grid whose chord error κ⁺ s² / 8 exceeds
the budget somewhere, or whose cells are wider than the holder clearance covers, is
named by `validate` and `paths` on stderr, exit code unchanged.

Oracles: surfaces of known curvature. A cylinder trough of radius ρ (concave across,
straight along) needs s* = √(8 b ρ) across and nothing along; the inside of a sphere
of radius ρ the same both ways; the outside of a sphere (convex) and a plane never
warn.
"""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest
from helpers import ANALYTIC

from sculptcam.geometry import analytic
from sculptcam.sampling import sample_surface
from sculptcam.toolpath.spacing import chord_budget, sampling_check

BUDGET = chord_budget(0.005, 0.002)


def _max_edge(samples, axis):
    pts = samples.points.reshape(*samples.shape, 3)
    return float(np.linalg.norm(np.diff(pts, axis=axis), axis=-1).max())


def test_budget():
    assert BUDGET == pytest.approx(0.003)
    assert chord_budget(0.005, 0.005) == pytest.approx(0.001)  # at least a fifth


@pytest.mark.parametrize("rho", [20.0, 40.0])
def test_cylinder_trough_threshold(rho):
    """Across a trough of radius ρ the warning appears exactly when the largest chord
    between neighbouring samples exceeds √(8 b ρ); along it, never."""
    surface = analytic.cylinder(rho, 40.0, 120.0)  # u along the axis, v around
    need = math.sqrt(8.0 * BUDGET * rho)
    seen = []
    for nv in range(5, 200, 3):
        smp = sample_surface(surface, ((0, 1), (0, 1)), 5, nv)
        chord = _max_edge(smp, 1)
        if abs(chord - need) < 0.02 * need:
            continue  # too near the threshold for the curvature read at the samples
        check = sampling_check(smp, BUDGET)
        assert check.coarse == (chord > need), (nv, chord, need)
        assert check.curvature == pytest.approx(1.0 / rho, rel=1e-6)
        if check.coarse:
            assert check.needed == pytest.approx(need, rel=1e-6)
            assert check.chord_error == pytest.approx(chord**2 / (8 * rho), rel=1e-6)
            # the counts it names are enough
            finer = sample_surface(surface, ((0, 1), (0, 1)), 5, check.counts[1])
            assert not sampling_check(finer, BUDGET).coarse
            assert check.counts[0] == 5  # nothing needed along the axis
        seen.append(check.coarse)
    assert any(seen) and not all(seen)


def test_bowl_warns_convex_cap_does_not():
    """The inside of a sphere (its normal flipped: concave, κ = 1/ρ) warns above
    √(8 b ρ) and not below; the outside (convex) never does."""
    rho = 50.0
    cap = analytic.sphere_cap(rho, 60.0)
    need = math.sqrt(8.0 * BUDGET * rho)
    for n in (21, 41, 81, 161):
        bowl = sample_surface(cap, ((0, 1), (0, 1)), n, n, normal="flip")
        chord = max(_max_edge(bowl, 0), _max_edge(bowl, 1))
        assert sampling_check(bowl, BUDGET).coarse == (chord > need), (n, chord, need)
        dome = sample_surface(cap, ((0, 1), (0, 1)), n, n, normal="auto")
        assert not sampling_check(dome, BUDGET).coarse
    plane = sample_surface(analytic.plane(100.0, 80.0), ((0, 1), (0, 1)), 5, 5)
    assert sampling_check(plane, BUDGET).chord_error == 0.0


def test_holder_clearance_rule():
    """With a clearance, a grid whose cells' half diagonal exceeds it warns, and the
    counts named bring the half diagonal within it."""
    plane = analytic.plane(100.0, 80.0)
    coarse = sample_surface(plane, ((0, 1), (0, 1)), 41, 41)  # 2.5 × 2 mm cells
    check = sampling_check(coarse, BUDGET, clearance=1.0)
    assert check.half_diagonal == pytest.approx(0.5 * math.hypot(2.5, 2.0))
    assert check.coarse and not sampling_check(coarse, BUDGET).coarse
    fine = sample_surface(plane, ((0, 1), (0, 1)), *check.counts)
    assert sampling_check(fine, BUDGET, clearance=1.0).half_diagonal <= 1.0


def _job(tmp_path, n):
    text = (ANALYTIC / "saddle.job.yaml").read_text()
    text = text.replace("file: saddle.surface.yaml", f"file: {ANALYTIC / 'saddle.surface.yaml'}")
    text = text.replace("sampling: {u: 101, v: 101}", f"sampling: {{u: {n}, v: {n}}}")
    assert f"u: {n}" in text
    path = tmp_path / f"saddle{n}.yaml"
    path.write_text(text.replace("output: out/saddle", f"output: {tmp_path / 'out'}"))
    return path


@pytest.mark.parametrize("n, warns", [(31, True), (101, False)])
def test_validate_names_a_coarse_grid(tmp_path, n, warns):
    """The saddle z = 0.005 (x² − y²) (κ = 0.01 along x): 31 × 31 (3.3 mm) warns with
    the spacing it needs, 101 × 101 (1 mm) does not; exit 0 either way."""
    p = subprocess.run(
        [sys.executable, "-m", "sculptcam", "validate", str(_job(tmp_path, n))],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert p.returncode == 0 and p.stdout.startswith("ok")
    lines = p.stderr.strip().splitlines()
    if warns:
        assert len(lines) == 1 and "sampling: 31 × 31 samples are too coarse" in lines[0]
        assert "it needs 1.55 mm" in lines[0] and "{u: 69, v: 31}" in lines[0]
    else:
        assert lines == []
