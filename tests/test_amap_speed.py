"""The A-map kernel's shortcuts (arc boxes, θ windows, corner-band reject, compiled tilt
range) against brute-force twins: each may only skip work that finds nothing."""

import math

import numpy as np
import pytest

from sculptcam.amap import _kcells, _knear, _kprofile, _kturn  # numba is a dependency: no skip
from sculptcam.amap.collision import Rect, cell_ranges, rect_intervals
from sculptcam.amap.limits import ml_mask
from sculptcam.geometry._profile import cutter_sd, tool_sd
from sculptcam.geometry.cutter import Cutter, axis_from_posture

R, RF, L = 6.0, 0.5, 35.0
RP = R - RF
CUT = Cutter(R, RF, L).record()


def _numpy_tilt_range(frames, lam, theta, tilt_range_deg):
    """The tilt-range formula as written before the compiled path (the reference)."""
    axes = axis_from_posture(frames[:, None, None], lam[None, None, :], theta[None, :, None])
    angle = np.degrees(np.arccos(np.clip(axes[..., 2], -1.0, 1.0)))
    lo, hi = tilt_range_deg
    return (angle >= lo - 1e-9) & (angle <= hi + 1e-9)


def _frames_from_normals(normals, rng):
    """Orthonormal frames (rows X_L, Y_L, Z_L) with random X_L about each normal."""
    out = []
    for n in normals:
        n = n / np.linalg.norm(n)
        t = rng.normal(size=3)
        x = t - (t @ n) * n
        x /= np.linalg.norm(x)
        out.append([x, np.cross(n, x), n])
    return np.array(out)


@pytest.mark.parametrize("tilt_range", [(0.0, 100.0), (0.0, 60.0), (10.0, 100.0)])
def test_tilt_range_matches_the_numpy_formula_also_on_the_limit(tilt_range):
    rng = np.random.default_rng(7)
    normals = rng.normal(size=(40, 3))
    normals[:, 2] = np.abs(normals[:, 2]) + 0.2
    # Normals tilted exactly 10° about X with X_L in the tilt plane: the axis
    # at λ = 90° toward the tilt sits on 100° (the rounding-sized band goes
    # the numpy way), and at λ = 50° on 60°.
    edge = np.radians(10.0)
    limit = np.array(
        [[[1.0, 0.0, 0.0], [0.0, np.cos(edge), np.sin(edge)], [0.0, -np.sin(edge), np.cos(edge)]]]
    )
    frames = np.concatenate([_frames_from_normals(normals, rng), limit, limit[:, [1, 0, 2]]])
    lam = np.radians(np.arange(91.0))
    theta = np.radians(5.0 * np.arange(72))
    got = ml_mask(frames, lam, theta, tilt_range)
    ref = _numpy_tilt_range(frames, lam, theta, tilt_range)
    np.testing.assert_array_equal(got, ref)
    assert ref.any() and not ref.all()


def test_arc_box_holds_the_whole_arc_and_no_more():
    rng = np.random.default_rng(11)
    for _ in range(300):
        a, c = rng.uniform(-50, 50, 2)
        l0 = rng.uniform(0, np.pi / 2)
        l1 = l0 + rng.uniform(0, np.pi / 2)
        lam = np.linspace(l0, l1, 4001)
        x = a * np.cos(lam) - c * np.sin(lam)
        y = a * np.sin(lam) + c * np.cos(lam)
        box = _kturn.arc_box(a, c, np.cos(l0), np.sin(l0), np.cos(l1), np.sin(l1))
        xlo, xhi, ylo, yhi = box
        assert xlo <= x.min() and xhi >= x.max() and ylo <= y.min() and yhi >= y.max()
        # Tight: within the chord sagitta of the samples (plus the padding).
        sag = math.hypot(a, c) * (1 - np.cos(0.5 * (lam[1] - lam[0]))) + 1e-8
        assert xlo >= x.min() - sag and xhi <= x.max() + sag
        assert ylo >= y.min() - sag and yhi <= y.max() + sag


def test_run_test_passes_wherever_one_bin_of_the_run_would():
    # `arcs_may_hit` over a range of a (a run of θ bins) must be true whenever
    # `arc_may_hit` is for some a in the range, any b, any envelope inside.
    rng = np.random.default_rng(12)
    rects = np.array([[R, 0.0, L - RF], [11.0, L - RF, 348.0]])
    lam = np.radians(np.arange(91.0))
    cosl, sinl = np.cos(lam), np.sin(lam)
    met = rejected = 0
    for _ in range(4000):
        a0 = rng.uniform(-80, 80) * rng.choice([0.05, 0.3, 1.0])
        a1 = a0 + rng.uniform(0, 20) * rng.choice([0.01, 0.2, 1.0])
        c = rng.uniform(-20, 60) * rng.choice([0.05, 0.3, 1.0])
        grow = rng.uniform(-0.5, 6.0)
        first = int(rng.integers(0, 2))
        E0 = int(rng.integers(1, 91))
        E1 = int(rng.integers(E0, 91))
        run = _kturn.arcs_may_hit(
            a0, a1, c, grow, first, rects, RP, cosl[E0], sinl[E0], cosl[E1], sinl[E1]
        )
        rejected += not run
        for a in np.concatenate([[a0, a1], rng.uniform(a0, a1, 6)]):
            b = rng.uniform(-17, 17) * rng.choice([0.01, 1.0])
            e0 = int(rng.integers(E0, E1 + 1))
            e1 = int(rng.integers(e0, E1 + 1))
            one = _kturn.arc_may_hit(
                a, c, b, grow, first, rects, RP, cosl[e0], sinl[e0], cosl[e1], sinl[e1]
            )
            met += one
            assert run or not one
    assert met > 1000 and rejected > 1000


def test_theta_window_covers_every_bin_with_a_small_lateral_offset():
    rng = np.random.default_rng(3)
    k = 72
    theta = np.radians(360.0 * np.arange(k) / k)
    ct, st = np.cos(theta), np.sin(theta)
    segs = np.empty((4, 2), np.int64)
    partial = 0
    for _ in range(2000):
        x, y = rng.uniform(-300, 300, 2) * rng.choice([0.02, 0.2, 1.0])
        W = rng.uniform(0.5, 25.0)
        count = _kcells.bins(x, y, W, k, True, segs)
        got = np.zeros(k, bool)
        for u in range(count):
            assert 0 <= segs[u, 0] <= segs[u, 1] < k
            if u:
                assert segs[u, 0] > segs[u - 1, 1] + 1  # sorted, apart
            got[segs[u, 0] : segs[u, 1] + 1] = True
        need = np.abs(-x * st + y * ct) <= W
        assert not (need & ~got).any()
        partial += not got.all()
        if math.hypot(x, y) > 4 * W:
            assert not got.all()
    assert partial > 500
    assert _kcells.bins(100.0, 0.0, 1.0, k, False, segs) == 1 and tuple(segs[0]) == (0, k - 1)


@pytest.mark.parametrize("shrink", [1e-3, -0.35])
def test_corner_band_reject_never_skips_a_point_the_exact_distance_cuts(shrink):
    rng = np.random.default_rng(5)
    rr = RF - shrink + 1e-9
    rr2 = rr * rr
    skipped = 0
    for _ in range(200000):
        dr = rng.uniform(-R - 1, R + 1)
        qb = rng.uniform(-R - 1, R + 1)
        cp = rng.uniform(-RF - 1, RF + 1)
        if _kprofile.corner_miss(dr, qb, cp, RP, rr2):
            skipped += 1
            assert cutter_sd(math.hypot(dr, qb), cp + RF, CUT) >= -shrink
    assert skipped > 1000
    # Points right at the boundary of the reject, both sides.
    for ang in np.linspace(-np.pi, -0.01, 50):
        for eps in (-1e-7, 1e-7):
            dx, cp = (rr + eps) * np.cos(ang), (rr + eps) * np.sin(ang)
            if dx <= 0:
                continue
            hit = cutter_sd(RP + dx, cp + RF, CUT) < -shrink
            assert not (_kprofile.corner_miss(RP + dx, 0.0, cp, RP, rr2) and hit)


def test_rect_cells_shortcuts_keep_the_numpy_closed_form_cells():
    rng = np.random.default_rng(9)
    n = 91
    step = np.radians(1.0)
    lam_hi = step * (n - 1)
    out = np.empty((8, 2), np.int64)
    rects = [Rect(R, -RF, L - RF), Rect(R, 0.0, L - RF), Rect(11.0, L - RF, 350.0)]
    same = 0
    total = 0
    for rect in rects:
        s = rng.uniform(0.01, 400.0, 3000) * rng.choice([0.03, 0.3, 1.0], 3000)
        phi = rng.uniform(-np.pi, np.pi, 3000)
        b = rng.uniform(-15, 15, 3000)
        grow = rng.uniform(-0.5, 6.0, 3000)
        lo, hi = rect_intervals(s, phi, b, rect, RP, grow, lam_hi)
        i0, i1 = cell_ranges(lo, hi, step, n)
        for q in range(s.size):
            ref = {i for u in range(4) for i in range(i0[q, u], i1[q, u] + 1)}
            m = _kturn.rect_cells(
                s[q], phi[q], b[q], grow[q], rect.radius, rect.c0, rect.c1, RP, lam_hi, step, n,
                out, 0,
            )  # fmt: skip
            got = {i for u in range(m) for i in range(out[u, 0], out[u, 1] + 1)}
            assert ref <= got
            same += ref == got
            total += bool(ref)
    assert total > 1000 and same >= 0.99 * 3 * 3000


def _near_stage(scene, P, F, boxed):
    """`_knear.near_stage` alone at (P, F), every cell open: settled, rg, gc, who, stats."""
    from sculptcam.amap._records import Cells, Work
    from sculptcam.amap.collision import clusters_in_reach, kernel_record

    kr = kernel_record(scene)
    P, F = np.asarray(P, float), np.asarray(F, float)
    near1, _ = clusters_in_reach(kr, P, F)
    k, n = scene.theta.size, scene.lam.size
    cells = Cells(np.zeros((k, n), bool), np.zeros((k, n), bool), np.zeros((k, n), bool),
                  np.full((k, n), -1, np.int64))  # fmt: skip
    work = Work(np.empty(k, np.int64), np.empty(k, np.int64),
                np.empty((8 * (kr.rects.shape[0] + 1), 2), np.int64), np.empty((4, 2), np.int64),
                np.empty(n, np.int64), np.empty(n, np.int64))  # fmt: skip
    before = kr.stats.copy()
    lam = scene.lam
    _knear.near_stage(kr, P, F, np.cos(lam), np.sin(lam), True, near1, cells, work, boxed)
    return (*cells, kr.stats - before)


def test_turned_range_holds_the_turned_point_and_is_tight():
    """`_kturn.turned_range` (the near stage's halving bound) against dense λ samples."""
    rng = np.random.default_rng(12)
    for _ in range(2000):
        a, c = rng.normal(0.0, 6.0, 2)
        s = math.hypot(a, c)
        l0 = rng.uniform(0.0, 0.5 * math.pi)
        l1 = min(l0 + rng.choice([1e-3, 0.05, 0.5, 1.6]) * rng.random(), 0.5 * math.pi)
        lam = np.linspace(l0, l1, 4001)
        cp = a * np.sin(lam) + c * np.cos(lam)
        ap = a * np.cos(lam) - c * np.sin(lam)
        cp_lo, cp_hi, ap_lo, ap_hi = _kturn.turned_range(
            a, c, s, math.cos(l0), math.sin(l0), math.cos(l1), math.sin(l1)
        )
        pad = 1e-12 * s + 1e-12
        assert cp_lo - pad <= cp.min() and cp.max() <= cp_hi + pad
        assert ap_lo - pad <= ap.min() and ap.max() <= ap_hi + pad
        # tight: no looser than the samples' spacing allows
        slack = s * (1.0 - math.cos(0.5 * (l1 - l0) / 4000)) + 1e-9
        assert cp_hi - cp.max() <= slack and cp.min() - cp_lo <= slack
        assert ap_hi - ap.max() <= slack and ap.min() - ap_lo <= slack


@pytest.mark.parametrize("shrink", [1e-3, -0.35])
def test_corner_band_run_only_where_no_cell_of_the_run_is_cut(shrink):
    """`_kprofile.corner_band_run` (a near member's run skipped whole) against dense λ samples.

    Members near the tube centre (inside and outside the tube), ahead of it
    and behind the axis, turned over random runs: where it says the run is in
    the corner band, the exact distance cuts the member at no sampled λ and
    `corner_miss` holds at each.
    """
    rng = np.random.default_rng(21)
    rr = RF - shrink + 1e-9
    rr2 = rr * rr if rr > 0.0 else math.inf
    said = {"ahead": 0, "behind": 0}
    for _ in range(6000):
        scale = rng.choice([0.6, 2.0, 12.0])
        qa, qc = rng.uniform(-scale, scale), rng.uniform(-scale, 0.3)
        if rng.random() < 0.3:  # by the heel's tube, behind the axis
            qa, qc = -2.0 * RP + rng.uniform(-1.5, 1.5), rng.uniform(-1.5, 0.3)
            if rng.random() < 0.5:  # just around its surface
                ang = rng.uniform(-math.pi, 0.0)
                rad = rr * (1.0 + rng.choice([-0.3, -1e-3, 1e-3, 0.3]))
                qa, qc = -2.0 * RP + rad * math.cos(ang), rad * math.sin(ang)
        elif rng.random() < 0.3:  # just around the tube's surface
            ang = rng.uniform(-math.pi, 0.0)
            rad = rr * (1.0 + rng.choice([-1e-3, -1e-7, 1e-7, 1e-3]))
            qa, qc = rad * math.cos(ang), rad * math.sin(ang)
        qb = rng.uniform(-R, R) * rng.choice([0.05, 1.0])
        l0 = rng.uniform(0.0, 0.5 * math.pi)
        l1 = min(l0 + rng.choice([0.02, 0.15, 1.6]) * rng.random(), 0.5 * math.pi)
        if qa < -RP and rng.random() < 0.5:
            l0, l1 = 0.0, rng.uniform(0.0, 0.02)  # the heel is behind the axis at low tilts
        qs = math.hypot(qa, qc)
        cp_lo, cp_hi, ap_lo, ap_hi = _kturn.turned_range(
            qa, qc, qs, math.cos(l0), math.sin(l0), math.cos(l1), math.sin(l1)
        )
        gq = 1e-9 + 1e-12 * qs
        far = qs * qs > rr2 + 1e-9
        if not _kprofile.corner_band_run(ap_lo - gq, ap_hi + gq, cp_hi + gq, far, rr2, RP):
            continue
        said["ahead" if ap_lo > 0.0 else "behind"] += 1
        for lam in np.linspace(l0, l1, 200):
            ap = qa * math.cos(lam) - qc * math.sin(lam)
            cp = qa * math.sin(lam) + qc * math.cos(lam)
            assert cutter_sd(math.hypot(ap + RP, qb), cp + RF, CUT) >= -shrink
            assert _kprofile.corner_miss(ap + RP, qb, cp, RP, rr2)
    assert said["ahead"] > 300 and said["behind"] > 50


def test_reach_radius_drops_only_cylinders_with_no_cell():
    """`_kturn.reach_radius` (pass 1's θ bins): the bins it leaves out have no closed-form cell.

    Balls around the tube centre, some reaching the holder's start only by
    their radius and growth: wherever |b| is beyond the radius it gives,
    `rect_cells` finds no cell in any cylinder from ``first`` on.
    """
    rng = np.random.default_rng(22)
    rects = np.array([[R, 0.0, L - RF], [12.0, L - RF, 350.0]])
    n = 91
    step = np.radians(1.0)
    lam_hi = step * (n - 1)
    out = np.empty((8, 2), np.int64)
    theta = np.radians(np.arange(72) * 5.0)
    narrow = dropped = 0
    for _ in range(4000):
        d = rng.uniform(0.0, 45.0)
        u = rng.normal(size=3)
        x, y, c = d * u / np.linalg.norm(u)
        grow = rng.uniform(-0.2, 6.0)
        first = int(rng.integers(0, 2))
        rho = _kturn.reach_radius(x, y, c, grow, first, rects)
        narrow += 0.0 < rho < 12.0
        for th in theta:
            b = -x * math.sin(th) + y * math.cos(th)
            if abs(b) - max(grow, 0.0) <= rho:
                continue
            a = x * math.cos(th) + y * math.sin(th)
            s, phi = math.hypot(a, c), math.atan2(c, a)
            for t in range(first, 2):
                m = _kturn.rect_cells(
                    s, phi, b, grow, rects[t, 0], rects[t, 1], rects[t, 2], RP, lam_hi, step, n,
                    out, 0,
                )  # fmt: skip
                assert m == 0, (x, y, c, grow, first, th, t)
            dropped += 1
    assert narrow > 1000 and dropped > 20000


def test_sine_below_only_when_the_whole_range_is_below():
    """`_kturn.sine_below` (the near stage's envelope checks) against dense λ samples."""
    rng = np.random.default_rng(13)
    said = 0
    for _ in range(3000):
        A, B = rng.normal(0.0, 3.0, 2)
        C = rng.normal(0.0, 3.0)
        l0 = rng.uniform(0.0, 0.5 * math.pi)
        l1 = min(l0 + rng.random() * 1.6, 0.5 * math.pi)
        lam = np.linspace(l0, l1, 2001)
        f = A * np.sin(lam) + B * np.cos(lam)
        below = _kturn.sine_below(A, B, C, math.cos(l0), math.sin(l0), math.cos(l1), math.sin(l1))
        if below:
            said += 1
            assert f.max() < C
        elif f.max() < C - 1e-6 and f.max() - max(f[0], f[-1]) < 1e-12:
            # below everywhere with its largest value at an end: it must say so
            raise AssertionError((A, B, C, l0, l1))
    assert said > 300


def test_collect_gives_the_unsettled_cells_of_the_ranges_sorted_once():
    """`_kcells.collect` (sorts the ranges, sweeps without branches) against sets.

    Ranges as the closed forms give them (up to 12, unsorted, overlapping,
    some outside the envelope, some empty) and the sorted disjoint runs pass 2
    stores; a random settled pattern.
    """
    rng = np.random.default_rng(11)
    k, n = 3, 91
    for trial in range(3000):
        settled = rng.random((k, n)) < rng.choice([0.0, 0.3, 0.9])
        j = int(rng.integers(k))
        e0, e1 = sorted(int(x) for x in rng.integers(1, n, 2))
        m = int(rng.integers(1, 13))
        if trial % 3 == 0:  # pass 2's runs: sorted, disjoint, not touching
            cuts = np.sort(rng.choice(np.arange(1, n), 2 * m, replace=False))
            ranges = cuts.reshape(m, 2)
            ranges[:, 1] -= 1
            ranges = ranges[ranges[:, 0] <= ranges[:, 1]]
            m = ranges.shape[0]
            if m == 0:
                continue
        else:
            lo = rng.integers(0, n, m)
            ranges = np.stack([lo, lo + rng.integers(-2, 40, m)], axis=1)
        buf = np.zeros((m + 3, 2), np.int64)
        r0 = int(rng.integers(0, 3))
        buf[r0 : r0 + m] = ranges
        cells = np.full(n, -1, np.int64)
        count = _kcells.collect(buf, r0, m, settled, j, e0, e1, cells)
        want = sorted(
            {i for a, b in ranges for i in range(max(a, e0), min(b, e1) + 1) if not settled[j, i]}
        )
        assert cells[:count].tolist() == want
        # the rows are only reordered
        assert sorted(map(tuple, buf[r0 : r0 + m].tolist())) == sorted(map(tuple, ranges.tolist()))


@pytest.mark.parametrize("scene_kind", ["trough", "random"])
def test_member_box_drops_only_cells_no_member_reaches(scene_kind):
    """The near stage with the members' box bound finds the same cells, labels and blockers."""
    from scenes import CUTTER, TOL, random_scene, trough_samples

    from sculptcam.amap.amap import make_scene
    from sculptcam.job import AmapSettings

    if scene_kind == "trough":
        # Concave: near points above the tangent plane, heel (rear) gouges at low tilt.
        smp = trough_samples(20.0, 30.0, 100.0, 11, 9)
        fine = trough_samples(20.0, 30.0, 100.0, 31, 25)
        cutter, obst, margin, refine = CUTTER, None, 0.0, fine.points
        index = range(smp.m)
    else:
        smp, cutter, obst, margin = random_scene(1)
        refine = None
        index = np.random.default_rng(7).choice(smp.m, 40, replace=False)
    scene = make_scene(cutter, AmapSettings(24, 1.0, 90.0), smp.points, obst, tol=TOL,
                       margin=margin, refine_points=refine, compiled=True)  # fmt: skip
    hits = 0
    pairs = {True: 0, False: 0}
    for i in index:
        got = {}
        for boxed in (False, True):
            *cells, stats = _near_stage(scene, smp.points[i], smp.frames[i], boxed)
            got[boxed] = cells
            pairs[boxed] += int(stats[6])
        for plain, boxed in zip(got[False], got[True], strict=True):
            np.testing.assert_array_equal(plain, boxed)
        hits += int(got[True][1].sum())
    assert hits > 0  # the near stage blocks cells here (RG), so the test can tell
    # and the box drops cluster pairs before their closed forms
    assert pairs[True] < (0.8 if scene_kind == "trough" else 0.9) * pairs[False]


def test_disc_keeps_every_cell_a_point_of_the_disc_enters():
    # Thin patches (a surface's clusters) and fat blobs (a mesh corner): wherever
    # `inside` finds one of the cluster's points in a grown cylinder, the disc
    # bound keeps the cell; and for thin patches it drops cells the ball keeps.
    from sculptcam.amap.collision import disc_bounds

    rng = np.random.default_rng(21)
    rects = np.array([[R, 0.0, L - RF], [11.0, L - RF, 348.0]])
    lam = np.radians(np.arange(91.0))
    cosl, sinl = np.cos(lam), np.sin(lam)
    hw = np.empty(2)
    entered = dropped = ball_kept = 0
    for trial in range(300):
        thin = trial % 3 != 2
        centre = rng.uniform(-40, 40, 3) * rng.choice([0.1, 0.5, 1.0])
        centre[2] = rng.uniform(-5, 60) * rng.choice([0.1, 1.0])
        u, v, w = np.linalg.qr(rng.normal(size=(3, 3)))[0].T
        q = rng.uniform(-3, 3, (12, 2))
        pts = centre + q[:, :1] * u + q[:, 1:] * v
        pts += w * (rng.uniform(-0.05, 0.05, (12, 1)) if thin else rng.uniform(-2, 2, (12, 1)))
        ctr = pts.mean(axis=0)
        normal, radius, half = disc_bounds(pts, np.zeros(12, np.int64), ctr[None])
        grow = rng.choice([-1e-3, 0.35])
        ball = np.linalg.norm(pts - ctr, axis=1).max() + max(grow, 0.0)
        first = int(rng.integers(0, 2))
        a, b, c = ctr[0], ctr[1], ctr[2] - RF
        cells = np.arange(1, 91, dtype=np.int64)
        keep = cells.copy()
        count = _kturn.disc_cells(
            keep, keep.size, a, b, c, *normal[0], radius[0], half[0], grow, first, rects, RP,
            cosl, sinl,
        )  # fmt: skip
        kept = set(keep[:count].tolist())
        for i in cells:
            inside = False
            for p in pts:
                if _kturn.half_widths(rects, grow, p[1], first, hw):
                    inside |= _kturn.inside(p[0], p[2] - RF, grow, cosl[i], sinl[i], rects, hw, RP)
            entered += inside
            assert kept or not inside
            assert i in kept or not inside
            # the ball around the centre, grown the same way, as a cylinder test
            x = a * cosl[i] - c * sinl[i] + RP
            cp = a * sinl[i] + c * cosl[i]
            near = any(
                math.hypot(x, b) <= rects[t, 0] + ball
                and rects[t, 1] - ball <= cp <= rects[t, 2] + ball
                for t in range(first, 2)
            )
            if thin and near:
                ball_kept += 1
                dropped += i not in kept
    assert entered > 200
    assert dropped > 0.05 * ball_kept and ball_kept > 1000  # (294 of 3 096 here)


def test_upright_bound_never_exceeds_the_tools_signed_distance():
    # `upright_far` lets the λ = 0 test skip `tool_sd`: it must be a lower bound,
    # inside the tool and out, and skip most far points.
    rng = np.random.default_rng(8)
    holders = np.array([[11.0, L, 348.0], [8.0, 348.0, 400.0]])
    cut = Cutter(R, RF, L).record()
    skipped = 0
    for _ in range(20000):
        rho = rng.uniform(0, 60) * rng.choice([0.1, 1.0])
        h = rng.uniform(-20, 420) * rng.choice([0.05, 1.0])
        low = _kprofile.upright_far(rho, h, cut, holders)
        sd = tool_sd(rho, h, cut, holders)
        assert low <= sd + 1e-12
        skipped += low >= 1.0
    assert skipped > 5000
