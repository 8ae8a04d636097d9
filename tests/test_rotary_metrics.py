"""The rotary-rate metric against a closed form on a helix about the C axis.

A tip on the helix (r cos t, r sin t, z0 + p t) with the tool axis leaning λ(t)
= λ0 + k t toward the helix's outward radius has the C azimuth t + const and A =
−λ: between two points Δt apart, C turns Δt and A k Δt while the tip goes the
chord L = √((2 r sin(Δt/2))² + (p Δt)²). At a feed F (mm/min) the feed asks C
for Δt F / (60 L) rad/s, which tends to F / (60 √(r² + p²)) as Δt → 0; and the
table turning under the tool undoes the circle, so X and Y stand still and C
alone sets the pace where that rate is beyond its limit.
"""

import math
import sys
from pathlib import Path

import numpy as np
import pytest

from sculptcam.machine.kinematics import plan_pass
from sculptcam.postproc.cldata import ClPath
from sculptcam.postproc.motion import Cut, Move, rotary_demand
from sculptcam.postproc.options import PostOptions
from sculptcam.postproc.process import post_process

sys.path.insert(0, str(Path(__file__).parent))
from rs274.helpers import INFO, machine  # noqa: E402

M = machine()
FEED = 2000.0


def _helix(r, p, k, n=181, turn=math.pi, lean0=20.0):
    t = np.linspace(0.0, turn, n)
    tips = np.c_[r * np.cos(t), r * np.sin(t), 5.0 + p * t]
    lean = np.radians(lean0) + k * t
    axes = np.c_[np.sin(lean) * np.cos(t), np.sin(lean) * np.sin(t), np.cos(lean)]
    return t, tips, axes


@pytest.mark.parametrize("r, p, k", [(10.0, 1.0, 0.0), (40.0, 3.0, 0.05), (100.0, 0.5, -0.02)])
def test_the_rates_the_feed_asks_for_are_the_helix_closed_form(r, p, k):
    t, tips, axes = _helix(r, p, k)
    (seg,) = plan_pass(M, tips, axes)
    rates, limited = rotary_demand(M, seg.joints, tips, FEED)
    dt = np.diff(t)
    chord = np.hypot(2.0 * r * np.sin(dt / 2.0), p * dt)
    c_rate = np.degrees(dt) * FEED / (60.0 * chord)
    np.testing.assert_allclose(rates[:, 1], c_rate, rtol=1e-9)
    np.testing.assert_allclose(rates[:, 0], abs(k) * c_rate, rtol=1e-6, atol=1e-9)
    # the limit Δt → 0
    smooth = math.degrees(FEED / (60.0 * math.hypot(r, p)))
    assert rates[:, 1] == pytest.approx(np.full(len(dt), smooth), rel=1e-4)
    # C alone sets the pace exactly where its rate is beyond its limit (X, Y stand still)
    limit = math.degrees(M.feed_velocity[4]) / 60.0
    np.testing.assert_array_equal(limited, c_rate > limit)
    assert np.ptp(seg.joints[:, 0]) < 1e-9  # the circle undone: X stands still


def test_a_turn_on_the_spot_asks_for_no_finite_rate():
    q = np.array([[0.0, 0.0, 5.0, 0.0, 0.0], [0.0, 0.0, 5.0, 0.0, 0.3]])
    rates, limited = rotary_demand(M, q, np.zeros((2, 3)), FEED)
    assert np.isnan(rates).all() and limited.all()


@pytest.mark.parametrize("r, slow", [(10.0, True), (100.0, False)])
def test_the_post_summary_reports_the_helix_rates_travel_and_rotary_limited_time(r, slow):
    p = 1.0
    t, tips, axes = _helix(r, p, 0.0, n=91)
    options = PostOptions(feed=FEED, part_origin=(0.0, 0.0, 0.0), profile_tol=0.1)
    box = np.array([[-r, -r, 0.0], [r, r, 10.0]])
    res = post_process(M, ClPath.from_passes([(tips, axes)]), options, box, INFO)
    s = res.summary
    smooth = math.degrees(FEED / (60.0 * math.hypot(r, p)))
    rate = s["rotary_rate_deg_s"]
    # the written blocks are the CL chords (or pieces of them): the closed form to 1 %
    assert rate["C"]["max"] == pytest.approx(smooth, rel=0.01)
    assert rate["C"]["p99"] == pytest.approx(smooth, rel=0.01)
    assert rate["A"]["max"] < 0.02 * smooth  # the lean is constant
    assert rate["C"]["limit"] == pytest.approx(math.degrees(M.feed_velocity[4]) / 60.0)
    travel = s["rotary_travel_deg"]
    assert travel["C_cutting"] == pytest.approx(math.degrees(t[-1]), rel=1e-6)
    # the inserted points' axes are on the CL chords' slerp, a little nearer the pole
    assert travel["A_cutting"] < 0.01 * travel["C_cutting"]
    assert travel["C"] >= travel["C_cutting"] and travel["A"] >= travel["A_cutting"]
    # the link moves' X Y Z travel, step by step (an axis not commanded yet moves nowhere)
    here, travel_xyz = None, 0.0
    for step in res.motion.steps:
        if isinstance(step, Move):
            if here is not None:
                d = step.joints[:3] - here
                travel_xyz += float(np.linalg.norm(np.where(np.isfinite(d), d, 0.0)))
            here = step.joints[:3]
        elif isinstance(step, Cut):
            here = step.joints[-1, :3]
    assert s["link_travel_mm"] == pytest.approx(travel_xyz, abs=1e-3) and travel_xyz > 0.0
    cycle = s["cycle_min"]
    assert sum(cycle.values()) == pytest.approx(s["time_min"], abs=3e-4)
    assert cycle["cutting"] == pytest.approx(s["cut_time_min"], abs=1e-4)
    if slow:
        assert s["rotary_limited_share"] == pytest.approx(1.0)
        assert s["rotary_limited_min"] == pytest.approx(s["cut_time_min"], abs=1e-4)
    else:
        assert s["rotary_limited_min"] == 0.0
