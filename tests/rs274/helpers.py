"""Hand-made CL cases and the rs274 round-trip check shared by the post-processor tests."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from sculptcam.machine.kinematics import forward, within_limits
from sculptcam.machine.spec import load_machine
from sculptcam.postproc.cldata import ClPath
from sculptcam.postproc.dialects import ProgramInfo
from sculptcam.postproc.linearize import point_segment_distance
from sculptcam.verify.reader import parse_rs274, read_program, run_rs274

HERE = Path(__file__).parent
INI = HERE / "xyzac-trt.ini"
ROOT = HERE.parent.parent
MACHINE_FILE = ROOT / "configs" / "machines" / "xyzac-trt.yaml"
INFO = ProgramInfo("golden", 3.0, 1.0, 30.0, 0.1, 0.1)
#: mm, the tool length the shipped machine's Z travel is made for (the chair seat's
#: 35 mm cutter in a 30 mm holder): its tip keeps the sample INI's Z -120…120
TOOL_LENGTH = 65.0


def machine_file():
    """The shipped machine as its file states it (Z limits at the gauge line)."""
    return load_machine(MACHINE_FILE)


def machine():
    """The shipped machine with its limits for the tip of a TOOL_LENGTH tool."""
    return machine_file().for_tool(TOOL_LENGTH)


def tilted(theta_deg, azimuth_deg):
    """Unit axes tilted theta from +Z toward the azimuth (from +X, counter-clockwise)."""
    t = np.radians(np.asarray(theta_deg, dtype=float))
    a = np.radians(np.broadcast_to(np.asarray(azimuth_deg, dtype=float), t.shape))
    return np.stack([np.sin(t) * np.cos(a), np.sin(t) * np.sin(a), np.cos(t)], -1)


def pole_crossing():
    """Straight cut along X, the axis tilting −20° → +20° in XZ: through the vertical."""
    theta = np.linspace(-20.0, 20.0, 9)
    tips = np.c_[np.linspace(-20.0, 20.0, 9), np.zeros(9), np.full(9, 5.0)]
    axes = np.c_[np.sin(np.radians(theta)), np.zeros(9), np.cos(np.radians(theta))]
    return ClPath.from_passes([(tips, axes)]), np.array([[-25.0, -10.0, 0.0], [25.0, 10.0, 5.0]])


def c_wrap():
    """A circle of radius 20 run 1.25 turns, the axis tilted 30° outward: C past 360°."""
    phi = np.radians(np.arange(0.0, 450.0 + 1e-9, 15.0))
    tips = np.c_[20 * np.cos(phi), 20 * np.sin(phi), np.full(phi.shape, 2.0)]
    axes = tilted(np.full(phi.shape, 30.0), np.degrees(phi))
    return ClPath.from_passes([(tips, axes)]), np.array([[-20.0, -20.0, 0.0], [20.0, 20.0, 2.0]])


def other_branch():
    """Tilted 45° toward −Y high at y = 88: branch N breaks the Y limit, P does not."""
    x = np.linspace(-10.0, 10.0, 5)
    tips = np.c_[x, np.full(5, 88.0), np.full(5, 60.0)]
    axes = tilted(np.full(5, 45.0), 270.0)
    return ClPath.from_passes([(tips, axes)]), np.array([[-12.0, 84.0, 56.0], [12.0, 92.0, 60.0]])


def must_split():
    """Through the vertical with 70° tilt on both sides: P cannot reach 70°, so split."""
    theta = np.linspace(-70.0, 70.0, 15)
    tips = np.c_[np.linspace(-14.0, 14.0, 15), np.zeros(15), np.full(15, 5.0)]
    axes = np.c_[np.sin(np.radians(theta)), np.zeros(15), np.cos(np.radians(theta))]
    return ClPath.from_passes([(tips, axes)]), np.array([[-15.0, -5.0, 0.0], [15.0, 5.0, 5.0]])


def beyond_limits():
    """Second pass tilts to 105°: beyond A −100…50 on both branches."""
    ok = (np.c_[np.linspace(-5, 5, 3), np.zeros(3), np.zeros(3)], tilted([10.0, 10, 10], 0.0))
    bad = (np.c_[np.zeros(3), np.linspace(-5, 5, 3), np.zeros(3)], tilted([95.0, 105, 100], 0.0))
    return ClPath.from_passes([ok, bad]), np.array([[-5.0, -5.0, -5.0], [5.0, 5.0, 0.0]])


def two_passes():
    """Two zig-zag passes on a gentle dome with the axis along its normal (links, TCP)."""
    passes = []
    for k, y in enumerate((-6.0, 6.0)):
        x = np.linspace(-30.0, 30.0, 13)
        if k % 2:
            x = x[::-1]
        z = 10.0 - (x**2 + y**2) / 200.0
        n = np.c_[x / 100.0, np.full(x.shape, y / 100.0), np.ones(x.shape)]
        passes.append((np.c_[x, np.full(x.shape, y), z], n / np.linalg.norm(n, axis=1)[:, None]))
    return ClPath.from_passes(passes), np.array([[-30.0, -6.0, 4.0], [30.0, 6.0, 10.0]])


CASES = {
    "pole_crossing": pole_crossing,
    "c_wrap": c_wrap,
    "other_branch": other_branch,
    "must_split": must_split,
    "two_passes": two_passes,
}


def _polyline_distance(points, cl: ClPath) -> np.ndarray:
    """Distance of points (k, 3) to the union of every pass's CL polyline."""
    best = np.full(len(points), np.inf)
    for k in range(cl.passes):
        p = cl.tips[cl.pass_slice(k)]
        d = point_segment_distance(points[:, None, :], p[None, :-1, :], p[None, 1:, :])
        best = np.minimum(best, d.min(axis=1))
    return best


def check_program(path, text, m, cl: ClPath, tol: float, tcp: bool) -> dict:
    """Run rs274 -g and check the program against its CL data; returns numbers measured.

    - rs274 exits 0 (run_rs274 raises otherwise) and its moves equal our own reader's;
    - every CL point and axis is reproduced by a feed move (1e-3 mm, 0.01°);
    - identity output: the joint-interpolated tip of each cutting block stays within
      tol (+ output rounding) of the CL polyline; no G93 block is hit by the rate clamp;
    - every move, A in particular, is inside the machine's limits.
    """
    out = run_rs274(path, m, INI)
    origin = read_program(text, m).part_origin
    moves = parse_rs274(out, m, origin)
    own = read_program(text, m)
    assert len(moves.kind) == len(own.kind) > 0
    assert np.array_equal(moves.kind, own.kind)
    assert np.array_equal(moves.tcp, own.tcp)
    known = np.isfinite(own.joints)  # the safe start commands some axes only
    assert np.abs(moves.joints - own.joints)[known].max() < 2e-4
    assert within_limits(m, moves.joints).all(), "a move outside the limits"
    a_deg = np.degrees(moves.joints[:, 3])
    assert a_deg.min() >= m.axis("A").min - 1e-9 and a_deg.max() <= m.axis("A").max + 1e-9

    feed = moves.kind == 1
    ftips, faxes = moves.tips[feed], moves.axes[feed]
    d = np.linalg.norm(cl.tips[:, None, :] - ftips[None, :, :], axis=2)
    ang = np.degrees(np.arccos(np.clip(np.einsum("ik,jk->ij", cl.axes, faxes), -1.0, 1.0)))
    nearest = (d + ang).argmin(axis=1)  # the feed move that reproduces tip and axis best
    rows = np.arange(len(cl.tips))
    tip_err, axis_err = d[rows, nearest], ang[rows, nearest]
    assert tip_err.max() <= 1e-3, f"CL point missed by {tip_err.max():.2e} mm"
    assert axis_err.max() <= 0.01, f"CL axis missed by {axis_err.max():.2e}°"

    dev = 0.0
    if not tcp:
        on_path = _polyline_distance(moves.tips, cl) <= 1e-3
        i = np.flatnonzero(feed[1:] & feed[:-1] & on_path[:-1]) + 1
        s = np.linspace(0.0, 1.0, 21)[None, :, None]
        q = own.joints[i - 1, None, :] + s * (own.joints[i] - own.joints[i - 1])[:, None, :]
        tips, _ = forward(m, q, origin)
        dist = _polyline_distance(tips.reshape(-1, 3), cl)
        dev = float(dist.max())
        assert dev <= tol * 1.02 + 1e-4, f"joint-interpolated tip {dev:.4f} mm off the CL path"
        # G93: rate = max(0.1, XYZ length × F) must not clamp a block with an XYZ change
        g93 = own.inverse_time & feed
        j = np.flatnonzero(g93[1:]) + 1
        length = np.linalg.norm(own.words[j, :3] - own.words[j - 1, :3], axis=1)
        clamped = (length > 1e-7) & (length * own.feed[j] < 0.1)
        assert not clamped.any(), "a G93 block the interpreter's rate clamp would speed up"
        assert np.all(np.isfinite(own.feed[feed])), "a G1 without F under G93"
    return {
        "moves": int(len(moves.kind)),
        "tip_err": float(tip_err.max()),
        "axis_err": float(axis_err.max()),
        "deviation": dev,
    }


def tilt_of(axes) -> np.ndarray:
    return np.degrees(np.arccos(np.clip(np.asarray(axes)[..., 2], -1.0, 1.0)))


def deg(x) -> float:
    return math.degrees(float(x))


def commanded_axes(program: str) -> np.ndarray:
    """Which axes the program has commanded by each of its motion blocks.

    The readers start every axis at 0 (LinuxCNC's start state); the post's
    programs assume A0 C0 but leave X, Y and Z unknown until they command them,
    so a test that replays the air moves must leave out what came before.

    Returns
    -------
    (b, 5) bool: X Y Z A C commanded on some G0/G1 line up to block b
    """
    seen, rows = set(), []
    for line in program.splitlines():
        words = line.split()
        if words and words[0] in ("G0", "G1"):
            seen.update(w[0] for w in words[1:] if w[0] in "XYZAC")
            rows.append([axis in seen for axis in "XYZAC"])
    return np.array(rows, dtype=bool).reshape(-1, 5)
