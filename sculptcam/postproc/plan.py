"""CL data → machine motion: branches, linearisation, links, limits, time.

`plan_motion` turns passes of CL points into a `motion.Motion`: every pass on
an inverse-kinematics branch (`machine.kinematics.plan_pass`), linearised for
joint output (`linearize.py`) or subdivided and checked between points for TCP
output (`tcp.py`), linked to the next (`links.py`; in joint coordinates in
either mode), every target checked against the machine's limits. The dialect
(`dialects.py`) only formats it. The method and its choices are
`docs/machines.md`'s.
"""

from __future__ import annotations

import math

import numpy as np

from sculptcam.errors import UnsafeError
from sculptcam.machine.kinematics import (
    bridge_branches,
    forward,
    limit_violation,
    plan_pass,
    within_limits,
)
from sculptcam.machine.setup import ClearancePoints, auto_part_origin
from sculptcam.machine.spec import AXIS_TOL_DEG, Machine
from sculptcam.machine.timing import FUZZ, controller_limits, program_time
from sculptcam.postproc.cldata import ClPath
from sculptcam.postproc.dialects import corner_stops
from sculptcam.postproc.linearize import linearize
from sculptcam.postproc.links import (
    LinkError,
    LinkSetup,
    link_height,
    path_seconds,
    plan_link,
    with_z,
)
from sculptcam.postproc.motion import (
    Cut,
    Motion,
    Move,
    Note,
    Stop,
    Switch,
    block_time,
    rotary_demand,
)
from sculptcam.postproc.options import PostOptions, blend_tolerance, check_tolerances
from sculptcam.postproc.sweeps import box_corners, formula_z
from sculptcam.postproc.tcp import check_tcp, subdivide_tcp, world_violation

#: passes after an unreachable one tried before it (`plan_motion`)
REORDER_TRIES = 8

TWO_PI = 2.0 * math.pi


class _Builder:
    """Accumulates steps; tracks the current joints and kinematics mode.

    Parameters
    ----------
    machine : Machine
    options : PostOptions
    origin : (3,) float, mm, W: the part origin in the table frame at A = C = 0
    corners : (8, 3) float, mm, part frame: the clearance box's corners
    scene : `machine.setup.ClearancePoints` or None (`links.LinkSetup`)
    """

    def __init__(self, machine: Machine, options: PostOptions, origin, corners, scene=None):
        self.m = machine
        self.o = options
        self.origin = origin
        self.links = LinkSetup(machine, origin, corners, options.clearance, scene)
        self.steps: list = []
        self.q = None  # current joints (unknown at program start)
        self.tcp = False
        self._planned = {}  # (from, to, where) → plan_link's answer, for `c_turn` and `link`

    def plan(self, q_from, q_to, where: str, low: bool = True):
        """`links.plan_link` from ``q_from`` to ``q_to``, each answer computed once."""
        key = (np.asarray(q_from, dtype=float).tobytes(), np.asarray(q_to).tobytes(), where, low)
        if key not in self._planned:
            if len(self._planned) > 3:
                self._planned.clear()
            self._planned[key] = plan_link(self.links, q_from, q_to, where, low=low)
        return self._planned[key]

    def c_turn(self, q_start, c_end: float, where: str) -> float:
        """A whole turn of C (program value, rad: 0 or ±2π) to add to the next cutting run.

        The turn that brings the run's end ``c_end`` nearer C = 0, where that
        costs less than it saves: the link's rapids with the turn (their own
        route, `links.plan_link` without a low link: a whole turn more at a low
        lift would sweep the part under the tool) plus C's way home from the
        run's end at its rapid velocity (the end unwinds C to 0), against the
        same for the nearest turn. A link that is low with the nearest turn keeps
        it, and so does one whose turned start leaves the limits or finds no
        route.
        """
        turn = -TWO_PI * math.copysign(1.0, c_end) if c_end else 0.0
        if self.q is None or abs(c_end + turn) >= abs(c_end):
            return 0.0
        zl, route = self.plan(self.q, q_start, where)
        if not math.isfinite(zl):
            return 0.0
        alt = np.array(q_start, dtype=float)
        alt[4] += turn
        if not within_limits(self.m, alt):
            return 0.0
        try:
            zl_alt, route_alt = self.plan(self.q, alt, where, low=False)
        except LinkError:
            return 0.0
        v = float(self.m.rapid_velocity[4]) / 60.0  # rad/s
        clear = self.o.clearance
        keep = path_seconds(self.m, self.q, q_start, zl, route, clear) + abs(c_end) / v
        turned = path_seconds(self.m, self.q, alt, zl_alt, route_alt, clear)
        return turn if turned + abs(c_end + turn) / v < keep else 0.0

    def switch(self, tcp: bool) -> None:
        """Switch the kinematics mode when it changes (a `motion.Switch` step)."""
        if tcp != self.tcp:
            self.steps.append(Switch(tcp))
            self.tcp = tcp

    def switch_back(self) -> None:
        """Back to the program's kinematics mode before an approach, where the controller can.

        A TCP program's links move in joint coordinates; it switches back to TCP
        before the approach feed when the pose there has its world position (the
        tip in the table frame) inside the limits, else at the approach's end.
        """
        if self.o.tcp and self.q is not None:
            tip, _ = forward(self.m, self.q, self.origin)
            if world_violation(self.m, tip, self.origin) is not None:
                return
        self.switch(self.o.tcp)

    def move(self, kind: str, q, feed_length: float = 0.0) -> None:
        """Append a move to ``q`` (5,) program joints (NaN: axis not commanded).

        ``kind`` is 'rapid' or 'feed'; ``feed_length`` (mm) the tip travel a
        feed's time counts.

        Raises
        ------
        UnsafeError
            When a commanded axis is beyond its limit, or under TCP the world
            position (``link move: ...``).
        """
        q = np.asarray(q, dtype=float)
        known = np.isfinite(q)
        # axes not commanded stand in at mid-range, so only the commanded ones are judged
        judged = np.where(known, q, 0.5 * (self.m.lower + self.m.upper))
        if not within_limits(self.m, judged):
            raise UnsafeError(f"link move: {limit_violation(self.m, judged)}")
        tip, axis = forward(self.m, q, self.origin)
        if self.tcp:
            outside = world_violation(self.m, tip, self.origin)
            if outside is not None:
                raise UnsafeError(f"link move: {outside[1]}")
        if self.q is None:
            t = 0.0
        else:
            prev = np.where(np.isfinite(self.q), self.q, q)
            here = np.where(known, q, prev)
            here = np.where(np.isfinite(here), here, 0.0)
            prev = np.where(np.isfinite(prev), prev, here)
            if kind == "rapid":
                t = float(block_time(self.m, prev, here, 0.0, None, rapid=True))
            else:
                t = float(block_time(self.m, prev, here, feed_length, self.o.feed))
            q = np.where(known, q, self.q)
        self.steps.append(Move(kind, q, tip, axis, t, self.tcp))
        self.q = q

    def link(self, q_start, where: str, first: bool) -> None:
        """Retract, reorient when clear, rapid at the clearance height, approach.

        ``q_start`` (5,) program joints of the next cutting run's first point;
        ``where`` names the link in messages; ``first``: the program's first link.
        """
        m, clear, links = self.m, self.o.clearance, self.links
        if first and links.scene is not None:
            # XY unknown at the start: Z up over everything at A0 C0, X and Y over the
            # start (still A0 C0), then orient there or where it is clear (`plan_link`)
            home = np.zeros(5)
            z_all = link_height(links, home, home, where, known_xy=False)
            here = np.r_[q_start[:3], 0.0, 0.0]
            z_turn, route = plan_link(links, here, q_start, where, low=False)
            zl = max(z_all, z_turn)
            self.steps.append(Note("safe start from A0 C0: Z up, then X and Y, then A and C"))
            self.move("rapid", with_z(m, np.full(5, np.nan), zl))
            self.move("rapid", with_z(m, here, zl))
            for q in route[:-1]:  # the last waypoint: over the start, below
                self.move("rapid", with_z(m, q, zl))
        elif first:
            # from A0 C0 (the program's assumed start): Z to the height that clears the
            # part's sweep to the first orientation, then orient, then over the start
            zl = link_height(links, np.zeros(5), q_start, where)
            self.steps.append(Note("safe start from A0 C0: Z up, then A and C, then X and Y"))
            self.move("rapid", with_z(m, np.full(5, np.nan), zl))
            self.move("rapid", with_z(m, np.r_[np.nan, np.nan, 0.0, q_start[3:]], zl))
        else:
            q_end = self.q
            zl, route = self.plan(q_end, q_start, where)
            if not math.isfinite(zl):
                # the low link: along the axis, one joint move, along the new axis
                lift = float(formula_z(m, route[1]) - formula_z(m, q_start))
                self.steps.append(Note(f"{where}: low link, {lift:.4g} mm along the tool axis"))
                self.switch(False)  # under TCP the world position could leave the limits
                self.move("rapid", route[0])
                self.move("rapid", route[1])
                self.switch_back()
                self.move("feed", q_start, feed_length=lift)
                self.switch(self.o.tcp)
                return
            # retract along the tool axis, in joint coordinates also in a TCP program (the
            # same straight move; under TCP the controller checks its world position too)
            self.switch(False)
            self.move("rapid", with_z(m, q_end, zl))
            if len(route) > 2 or not np.allclose(route[0][:2], q_end[:2]):
                self.steps.append(Note(f"{where}: reorient clear of the scene"))
            for q in route[:-1]:  # reorient (the last waypoint: over the start, below)
                self.move("rapid", q)
        self.move("rapid", with_z(m, q_start, zl))  # over the start at the clearance height
        z0 = formula_z(m, q_start)
        if zl > z0 + clear + 1e-9:
            self.move("rapid", with_z(m, q_start, z0 + clear))
        self.switch_back()
        length = min(zl - z0, clear)
        self.move("feed", q_start, feed_length=length)
        self.switch(self.o.tcp)

    def retract_home(self) -> None:
        """Retract along the axis, spindle and coolant off, rotaries back to A0 C0 (C unwound).

        The rotaries turn over the last point, or at a parking place when the
        scene swept there is too high (`links.plan_link`; no low link).
        """
        m = self.m
        home = np.r_[self.q[:3], 0.0, 0.0]
        zl, route = plan_link(self.links, self.q, home, "end", final_traverse=False)
        self.switch(False)
        self.move("rapid", with_z(m, self.q, zl))
        self.steps.append(Stop())
        if len(route) > 1:
            self.steps.append(Note("end: rotaries home clear of the scene"))
        for q in route:
            self.move("rapid", q)


def _transaction(b: _Builder, fn, *args) -> None:
    """``fn(*args)`` on the builder, undone (steps, joints, mode) if it raises."""
    n, q, tcp = len(b.steps), b.q, b.tcp
    try:
        fn(*args)
    except BaseException:
        del b.steps[n:]
        b.q, b.tcp = q, tcp
        raise


def plan_motion(
    machine: Machine,
    cl: ClPath,
    options: PostOptions,
    part_bbox,
    clearance_bbox=None,
    clearance_points: ClearancePoints | None = None,
) -> Motion:
    """Plan the whole program's motion.

    Parameters
    ----------
    machine : Machine
    cl : ClPath, part frame
    options : PostOptions
    part_bbox : (2, 3) float, mm, part frame: the part's bounding box (the setup
        for ``part_origin`` 'auto')
    clearance_bbox : (2, 3) float, mm, part frame, or None: everything links must
        clear (the whole part ∪ the obstacles, `pipeline.setup.job_boxes`); None:
        ``part_bbox``
    clearance_points : `machine.setup.ClearancePoints` or None: samples (part
        frame) of the whole part and the obstacles with the tool's radius; when
        given, link heights count only the points under the tool's footprint
        (`links.plan_link`) instead of the clearance box's corners

    Returns
    -------
    Motion

    Raises
    ------
    InputError
        For a linearize_tol the output resolution or the profile tolerance
        cannot honour (`options.check_tolerances`).
    UnsafeError
        Naming the pass and point (or link) when something cannot stay inside
        the machine's limits.
    """
    check_tolerances(machine, options)
    box = np.asarray(part_bbox, dtype=float).reshape(2, 3)
    clear_box = box if clearance_bbox is None else np.asarray(clearance_bbox, dtype=float)
    clear_box = clear_box.reshape(2, 3)
    if options.part_origin is None:
        origin = auto_part_origin(box, machine.rot_point)
    else:
        origin = np.asarray(options.part_origin, dtype=float)
    b = _Builder(machine, options, origin, box_corners(clear_box), clearance_points)

    def emit(k: int) -> None:
        """Link to pass k and cut it (all its segments)."""
        sl = cl.pass_slice(k)
        tips, axes = cl.tips[sl], cl.axes[sl]
        c_now = 0.0 if b.q is None else float(b.q[4])
        # points where the pass can change A branch, if it has to (kinematics)
        tips, axes, source = bridge_branches(machine, tips, axes, origin)
        segments = plan_pass(machine, tips, axes, origin, c_now, k, q_from=b.q)
        c_shift = 0.0  # whole turns of C this pass's runs start away from the nearest
        for si, seg in enumerate(segments):
            st, sp = seg.start, seg.stop
            where = f"link to pass {k}" + (f" (segment {si})" if si else "")
            q = seg.joints.copy()
            q[:, 4] += c_shift
            if b.q is not None:
                turn = b.c_turn(q[0], float(q[-1, 4]), where)
                q[:, 4] += turn
                c_shift += turn
            p, v = tips[st : sp + 1], axes[st : sp + 1]
            if options.tcp:
                # the controller's A/C interpolation kept to the CL path's axis
                p, v, q, src = subdivide_tcp(machine, p, v, q, origin, pass_index=k, first_index=st)
            else:
                p, v, q, src = linearize(
                    machine, p, v, q, options.linearize_tol, origin, pass_index=k, first_index=st
                )
            src = src + st
            # back to the pass's own CL point numbering (bridging points are fractional)
            src = np.interp(src, np.arange(len(source), dtype=float), source)
            _check_axes(machine, q, v, k, src)
            if options.tcp:
                check_tcp(machine, p, q, origin, k, src)
            else:
                ok = within_limits(machine, q)
                if not ok.all():
                    i = int(np.argmin(ok))
                    raise UnsafeError(
                        f"pass {k}, point {int(src[i])}: {limit_violation(machine, q[i])} "
                        "between CL points (linearised block)"
                    )
            if si == 0:
                b.steps.append(Note(f"pass {k}: CL points 0-{int(source[-1])}"))
            else:
                at = f"{source[st]:g}"
                b.steps.append(Note(f"pass {k} split at CL point {at}: other A branch"))
            b.link(q[0], where, first=b.q is None)
            length = np.r_[0.0, np.linalg.norm(np.diff(p, axis=0), axis=1)]
            times = np.r_[0.0, block_time(machine, q[:-1], q[1:], length[1:], options.feed)]
            stops = corner_stops(machine, q, p, origin, b.tcp, options)
            b.steps.append(Cut(q, p, v, times, src, k, si, b.tcp, stops))
            b.q = q[-1]

    # passes in their order; where the link to one is impossible, the next few
    # passes after it are tried first (the impossible one comes right after them)
    todo = list(range(cl.passes))
    while todo:
        k = todo[0]
        try:
            _transaction(b, emit, k)
            todo.pop(0)
            continue
        except LinkError as err:
            if len(todo) < 2:
                raise
            first_error = err
        for pos in range(1, min(len(todo), 1 + REORDER_TRIES)):
            n0 = len(b.steps)
            b.steps.append(
                Note(f"pass {todo[pos]} cut before pass {k}: no link to pass {k} from here")
            )
            try:
                _transaction(b, emit, todo[pos])
            except LinkError:
                del b.steps[n0:]
                continue
            todo.pop(pos)
            break
        else:
            raise first_error
    n_segments = sum(isinstance(step, Cut) for step in b.steps)
    cl_points = len(cl.tips)
    b.retract_home()
    motion = Motion(b.steps, origin, box, options, clear_box)
    motion.summary.update(_summary(motion, cl.passes, n_segments, cl_points))
    motion.summary.update(_controller_time(machine, motion))
    return motion


def _check_axes(machine, joints, axes, pass_index, src) -> None:
    """Every pose's tool axis within AXIS_TOL_DEG of the wanted one (held C in the cone).

    Parameters
    ----------
    joints : (k, 5) float, program joints (mm, rad)
    axes : (k, 3) float, unit, the CL axes, part frame
    pass_index : int; src : (k,) float, CL point numbers, for messages

    Raises
    ------
    UnsafeError
        Naming the pass and point (or the CL points it lies between) and the error.
    """
    _, got = forward(machine, joints)
    cos = np.clip(np.einsum("ij,ij->i", got, axes), -1.0, 1.0)
    err = np.degrees(np.arccos(cos))
    if err.max() > AXIS_TOL_DEG:
        i = int(np.argmax(err))
        where = (
            f"point {src[i]:g}" if src[i] == int(src[i]) else f"between CL points near {src[i]:.2f}"
        )
        raise UnsafeError(
            f"pass {pass_index}, {where}: the tool axis is {err[i]:.3f}° off the CL axis "
            f"(at most {AXIS_TOL_DEG:g}°; singularity cone {machine.singularity_cone:g}°)"
        )


def _summary(motion: Motion, passes: int, segments: int, cl_points: int) -> dict:
    """The plan's JSON-ready facts: counts, A/C ranges (deg), times (min), setup."""
    a_all, c_all, t_total, t_cut = [], [], 0.0, 0.0
    for step in motion.steps:
        if isinstance(step, Cut):
            a_all.append(step.joints[:, 3])
            c_all.append(step.joints[:, 4])
            t_cut += float(step.times.sum())
        elif isinstance(step, Move):
            t_total += step.time
            if step.joints is not None and np.isfinite(step.joints[3]):
                a_all.append(step.joints[3:4])
                c_all.append(step.joints[4:5])
    a = np.degrees(np.concatenate(a_all))
    c = np.degrees(np.concatenate(c_all))
    return {
        "passes": passes,
        "segments": segments,
        "links": segments - 1,
        "cl_points": cl_points,
        "a_range": [round(float(a.min()), 4), round(float(a.max()), 4)],
        "c_range": [round(float(c.min()), 4), round(float(c.max()), 4)],
        "nominal_time_min": round(t_total + t_cut, 4),
        "nominal_cut_time_min": round(t_cut, 4),
        "part_origin": [round(float(x), 4) + 0.0 for x in motion.part_origin],
        "tcp": motion.options.tcp,
    }


def _controller_time(machine: Machine, motion: Motion) -> dict:
    """The controller's time for the plan (`machine.timing`), in minutes, and its rotary motion.

    Every target becomes a block in the coordinates the controller plans in:
    joints under identity kinematics, the tool tip (part frame) under TCP, A and
    C in degrees; cutting and link feeds run at their G93 times (identity) or the
    feed (TCP, G94), blended at the program's ``G64 P``. A kinematics switch
    stops the machine (the remapped M-code waits for motion to end).

    Returns
    -------
    dict with
        ``time_min`` (the whole program), by block kind ``cut_time_min`` (the
        cutting runs), ``link_time_min`` (the links' feed moves) and
        ``rapid_time_min``;
        ``cycle_min``: the same time as ``cutting`` (the cutting runs),
        ``links`` (every other block in which A and C stand still: retracts,
        traverses, approaches) and ``reorientation`` (every other block that
        turns A or C: the links' turns, low links' joint moves, the start and
        the end);
        ``link_travel_mm``: the X Y Z path length of those other blocks (the
        planner's coordinates: joints, or the tip under TCP);
        ``rotary_travel_deg``: |ΔA| and |ΔC| summed over the program (``A``,
        ``C``) and over the cutting runs (``A_cutting``, ``C_cutting``);
        ``rotary_rate_deg_s``: for A and C, the largest rate and the 99th
        percentile over the cutting blocks that the programmed feed asks for
        (`motion.rotary_demand`) beside the axis's ``limit`` (its feed
        velocity);
        ``rotary_limited_min``: the controller's time of the cutting blocks whose
        rate A or C, not the feed or X, Y, Z, sets, and ``rotary_limited_share``
        of the cutting time.
    """
    o = motion.options
    start, end, rapid, inverse, feed, kinds, waits = [], [], [], [], [], [], []
    rates, limited = [], []
    here = None  # (identity words, TCP words) of the last target

    def words(joints, tip):
        ac = np.degrees(np.asarray(joints, dtype=float)[3:])
        return np.r_[np.asarray(joints, dtype=float)[:3], ac], np.r_[np.asarray(tip), ac]

    def block(target, tcp, is_rapid, minutes, kind):
        nonlocal here
        if here is not None:
            start.append(here[1] if tcp else here[0])
            end.append(target[1] if tcp else target[0])
            rapid.append(is_rapid)
            inverse.append(not o.tcp)
            feed.append(o.feed if o.tcp else 1.0 / max(minutes, 1e-12))
            kinds.append(kind)
            waits.append(False)
        here = target

    for step in motion.steps:
        if isinstance(step, Switch) and waits:
            waits[-1] = True  # the remapped M-code waits for motion to end
        elif isinstance(step, Move):
            kind = "rapid" if step.kind == "rapid" else "link"
            block(words(step.joints, step.tip), step.tcp, kind == "rapid", step.time, kind)
            if kind == "link" and waits:
                waits[-1] = True  # an approach feed ends in an exact stop (G61)
        elif isinstance(step, Cut):
            here = words(step.joints[0], step.tips[0])
            stops = step.stops
            for i in range(1, len(step.joints)):
                target = words(step.joints[i], step.tips[i])
                block(target, step.tcp, False, float(step.times[i]), "cut")
                if stops[i]:
                    waits[-1] = True  # G61 at a corner and the run's end
            r, lim = rotary_demand(machine, step.joints, step.tips, o.feed)
            rates.append(r)
            limited.append(lim)
    if not start:
        return {"time_min": 0.0, "cut_time_min": 0.0, "link_time_min": 0.0, "rapid_time_min": 0.0}
    start, end = np.array(start), np.array(end)
    timing = program_time(
        start,
        end,
        np.array(rapid),
        np.array(inverse),
        np.array(feed),
        controller_limits(machine),
        blend_tolerance(machine, o),
        stop_after=np.array(waits),
    )
    kinds = np.array(kinds)
    minutes = timing.seconds / 60.0
    step = np.where(np.isfinite(end - start), end - start, 0.0)
    turn = np.abs(step[:, 3:])
    cut = kinds == "cut"
    turns = turn.max(axis=1) > FUZZ
    out = {
        "time_min": round(float(minutes.sum()), 4),
        **{
            f"{k}_time_min": round(float(minutes[kinds == k].sum()), 4)
            for k in ("cut", "link", "rapid")
        },
        "cycle_min": {
            "cutting": round(float(minutes[cut].sum()), 4),
            "links": round(float(minutes[~cut & ~turns].sum()), 4),
            "reorientation": round(float(minutes[~cut & turns].sum()), 4),
        },
        "link_travel_mm": round(float(np.linalg.norm(step[~cut, :3], axis=1).sum()), 3),
        "rotary_travel_deg": {
            "A": round(float(turn[:, 0].sum()), 3),
            "C": round(float(turn[:, 1].sum()), 3),
            "A_cutting": round(float(turn[cut, 0].sum()), 3),
            "C_cutting": round(float(turn[cut, 1].sum()), 3),
        },
    }
    if rates:
        r = np.concatenate(rates)
        limit = np.degrees(machine.feed_velocity[3:]) / 60.0
        out["rotary_rate_deg_s"] = {
            name: {
                "max": round(float(np.nanmax(r[:, k])), 3) if np.isfinite(r[:, k]).any() else 0.0,
                "p99": round(float(np.nanpercentile(r[:, k], 99)), 3)
                if np.isfinite(r[:, k]).any()
                else 0.0,
                "limit": round(float(limit[k]), 3),
            }
            for k, name in enumerate(("A", "C"))
        }
        cut_minutes = minutes[cut]
        slow = float(cut_minutes[np.concatenate(limited)].sum())
        out["rotary_limited_min"] = round(slow, 4)
        total = float(cut_minutes.sum())
        out["rotary_limited_share"] = round(slow / total, 4) if total > 0 else 0.0
    return out
