"""Tool-path metrics by hand."""

import numpy as np
import pytest

from sculptcam.toolpath.metrics import KEYS, metrics, pcr, ratios


def test_metrics_by_hand():
    cc = np.array([[0, 0, 0], [3, 4, 0], [6, 8, 0], [0, 10, 0], [0, 12, 0]], float)
    up = np.array([0, 0, 1.0])
    tilt = np.array([np.sin(0.1), 0, np.cos(0.1)])
    axes = np.array([up, up, tilt, up, up])
    cl = cc + np.array([0, 0, 1.0])
    offsets = np.array([0, 3, 5])
    m = metrics(cc, axes, cl, offsets)
    assert set(m) == set(KEYS)
    assert m["passes"] == 2 and m["cc_points"] == 5
    assert m["path_length_mm"] == pytest.approx(5 + 5 + 2)
    assert m["link_length_mm"] == pytest.approx(np.hypot(6, 2))
    dv = 2 * np.sin(0.05)
    assert m["avg_pcr_per_mm"] == pytest.approx(dv / 12)
    assert m["max_pcr_per_mm"] == pytest.approx(dv / 5)
    assert m["max_axis_step_deg"] == pytest.approx(np.degrees(0.1))


def test_constant_posture_path_has_zero_pcr():
    rng = np.random.default_rng(2)
    cc = np.cumsum(rng.uniform(0.1, 1.0, (30, 3)), axis=0)
    axes = np.tile(np.array([0.3, 0.1, 0.9]) / np.linalg.norm([0.3, 0.1, 0.9]), (30, 1))
    m = metrics(cc, axes, cc, np.array([0, 12, 30]))
    assert m["avg_pcr_per_mm"] == 0.0 and m["max_pcr_per_mm"] == 0.0
    assert m["max_axis_step_deg"] == pytest.approx(0.0, abs=1e-6)
    assert np.all(pcr(cc, axes) == 0.0)


def test_ratios():
    a = {k: 2.0 for k in KEYS}
    b = {k: 4.0 for k in KEYS}
    b["link_length_mm"] = 0.0
    r = ratios(a, b)
    assert r["passes"] == 0.5 and r["link_length_mm"] is None
