"""Section marching: rows that all stopped early fill the rest at once, the same bits
as marching on (seeded starts on a rational patch)."""

import numpy as np

from sculptcam.geometry import analytic
from sculptcam.toolpath.surfwalk import Patch, trace_sections, unit


def test_stopped_rows_repeat_their_last_point_as_when_marched_to_the_end():
    surf = analytic.torus_patch(40.0, 15.0, 90.0, 120.0)
    (u0, u1), (v0, v1) = surf.domain
    du, dv = u1 - u0, v1 - v0
    patch = Patch(surf, np.array([[u0 + 0.1 * du, u1 - 0.2 * du], [v0 + 0.05 * dv, v1]]))
    rng = np.random.default_rng(67)
    uv0 = patch.lo + rng.uniform(0.2, 0.8, size=(5, 2)) * (patch.hi - patch.lo)
    plane_n = unit(rng.normal(size=(5, 3)))
    direction = unit(rng.normal(size=(5, 3)))
    step = 0.25
    long = trace_sections(patch, uv0, plane_n, direction, 2000.0, step)
    assert long.hit.all() and long.s.shape[1] == int(np.ceil(2000.0 / step)) + 2
    # the march to just past the longest row's end: no idle columns to fill
    k_end = int(np.ceil(long.end.max() / step)) + 1
    short = trace_sections(patch, uv0, plane_n, direction, long.end.max() + 0.5 * step, step)
    k = short.s.shape[1]
    assert k_end <= k < long.s.shape[1]
    for a, b in ((long.s, short.s), (long.uv, short.uv), (long.points, short.points)):
        assert np.array_equal(a[:, :k], b)
        # every column after a row stopped repeats its last point
        assert np.array_equal(a[:, k:], np.repeat(a[:, k - 1 : k], a.shape[1] - k, axis=1))
    assert np.array_equal(long.end, short.end) and np.array_equal(long.hit, short.hit)
    # and one row still marching leaves the others' tails to the march itself
    mixed = trace_sections(patch, uv0, plane_n, direction, [2000.0] * 4 + [1.0], step)
    assert np.array_equal(mixed.s[:4], long.s[:4]) and np.array_equal(mixed.uv[:4], long.uv[:4])
