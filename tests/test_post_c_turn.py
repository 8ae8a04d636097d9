"""The whole turn of C a pass starts on: the nearest, or one nearer C = 0 when that is quicker.

A pass winding C by −270° (a helix about the C axis) is followed by a short
pass whose axis points the other way round: the link turns C by about 180°
either way. Going the way that unwinds costs the link nothing more and saves a
whole turn of the end's unwinding; the oracle is the same program planned with
the nearest turn only (`_Builder.c_turn` switched off).
"""

import math
import sys
from pathlib import Path

import numpy as np
import pytest

from sculptcam.postproc import plan
from sculptcam.postproc.cldata import ClPath
from sculptcam.postproc.motion import Cut
from sculptcam.postproc.options import PostOptions
from sculptcam.postproc.process import post_process

sys.path.insert(0, str(Path(__file__).parent))
from rs274.helpers import INFO, machine, tilted  # noqa: E402

M = machine()
OPT = PostOptions(part_origin=(0.0, 0.0, 0.0), profile_tol=0.1)


def _passes(offset_deg):
    t = np.radians(np.linspace(0.0, -270.0, 55))
    r = 20.0
    tips = np.c_[r * np.cos(t), r * np.sin(t), np.full(len(t), 5.0)]
    lean = math.radians(60.0)  # beyond branch P's reach (A ≤ 50°): branch N only
    axes = np.c_[
        np.sin(lean) * np.cos(t), np.sin(lean) * np.sin(t), np.full(len(t), math.cos(lean))
    ]
    # the second pass near the first one's end, its axis turned about 180° from it
    end = math.degrees(t[-1])
    p1 = tips[-1] + np.c_[np.linspace(0.0, 4.0, 5), np.zeros(5), np.zeros(5)]
    a1 = tilted(np.full(5, 60.0), end + 180.0 + offset_deg)
    return ClPath.from_passes([(tips, axes), (p1, a1)])


def _post(cl, turns=True, monkeypatch=None):
    if not turns:
        monkeypatch.setattr(plan._Builder, "c_turn", lambda self, *args: 0.0)
    box = np.array([[-25.0, -25.0, 0.0], [25.0, 25.0, 10.0]])
    res = post_process(M, cl, OPT, box, INFO)
    cuts = [step for step in res.motion.steps if isinstance(step, Cut)]
    return res, math.degrees(cuts[-1].joints[-1, 4])


def test_the_link_turns_c_the_way_that_unwinds_when_that_is_quicker(monkeypatch):
    # the nearest turn is 178° on, away from C = 0; the other way is 182°
    cl = _passes(2.0)
    res, c_end = _post(cl)
    plain, c_plain = _post(cl, turns=False, monkeypatch=monkeypatch)
    # the same cut, a whole turn apart at the end; the end's unwinding is shorter
    assert c_end - c_plain == pytest.approx(360.0 if c_plain < 0 else -360.0, abs=1e-6)
    assert abs(c_end) < abs(c_plain)
    assert res.summary["time_min"] < plain.summary["time_min"]
    assert res.summary["rotary_travel_deg"]["C"] < plain.summary["rotary_travel_deg"]["C"]
    # the cutting runs are the same poses (C a whole turn apart)
    for a, b in zip(
        [s for s in res.motion.steps if isinstance(s, Cut)],
        [s for s in plain.motion.steps if isinstance(s, Cut)],
        strict=True,
    ):
        np.testing.assert_allclose(a.tips, b.tips, atol=1e-9)
        turns = (a.joints[:, 4] - b.joints[:, 4]) / (2.0 * math.pi)
        np.testing.assert_allclose(turns, np.round(turns), atol=1e-9)
        np.testing.assert_allclose(a.joints[:, :4], b.joints[:, :4], atol=1e-9)


@pytest.mark.parametrize("offset", [-2.0, -90.0])
def test_the_nearest_turn_is_kept_when_it_unwinds_or_the_long_way_costs_more(offset, monkeypatch):
    # −2°: the nearest turn (178° back) unwinds already; −90°: the long way is 270° of C
    cl = _passes(offset)
    res, c_end = _post(cl)
    plain, c_plain = _post(cl, turns=False, monkeypatch=monkeypatch)
    assert c_end == pytest.approx(c_plain)
    assert res.summary["time_min"] == pytest.approx(plain.summary["time_min"])
