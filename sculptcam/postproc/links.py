"""Links between passes: the route the tool takes and the height it takes it at.

A high link retracts along the tool axis, rises to a height clear of what the
tool could touch, turns and traverses there (a route, `_routes`), and approaches
along the new axis. A low link lifts a little along the axis, makes one joint
move and comes down along the new axis (`lowlink.low_link_clear`). `plan_link`
chooses, in the order `docs/machines.md` (Links) gives; what the tool could
touch is the clearance box's corners or, with scene samples, the footprint
sweeps of `sweeps.py`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sculptcam.errors import UnsafeError
from sculptcam.machine.setup import ClearancePoints
from sculptcam.machine.spec import Machine
from sculptcam.machine.timing import controller_limits, program_time
from sculptcam.postproc.lowlink import low_link_clear
from sculptcam.postproc.sweeps import box_sweep, formula_z, rotation_sweep, traverse_sweep

#: the least fraction of ``post.clearance`` a link keeps where the Z travel ends
MIN_CLEARANCE = 0.5

#: the least lift (mm) of a low link where the Z travel leaves less than
#: MIN_CLEARANCE of the clearance: with the table tilted far, neighbouring passes
#: under an overhang end near the top of Z; a short joint move between them, lifted
#: this much and checked against the dense scene with the tool's radius profile,
#: is still a safe link (chair seat, A-map plan: pass 32 → 33, 4 mm and 12° apart)
SHORT_LIFT = 2.0

#: mm: the gap to the scene (the tool's radius profile grown by it on every side, on
#: top of the sampling margins) of a low link taken before the high routes. Over
#: surface still to be cut the finishing allowance stands above the design surface
#: the scene samples, and a rapid must stay out of it
LOW_AIR = 1.0


@dataclass(frozen=True)
class LinkSetup:
    """What every link of one program clears, and how far it lifts.

    Attributes
    ----------
    machine : Machine
    origin : (3,) float, mm, W: the part origin in the table frame at A = C = 0
    box_corners : (8, 3) float, mm, part frame, or None: the clearance box's
        corners (`sweeps.box_corners`), what links clear without ``scene``
    clearance : float, mm, ``post.clearance``: the lift along the tool axis and
        the height kept over what the tool could touch
    scene : `machine.setup.ClearancePoints` or None: scene samples; when given,
        links clear only what comes under the tool's footprint
    """

    machine: Machine
    origin: np.ndarray
    box_corners: np.ndarray | None
    clearance: float
    scene: ClearancePoints | None = None


class LinkError(UnsafeError):
    """No way to link to a pass from where the tool is.

    `plan.plan_motion` may cut another pass first; exit 3 like every `UnsafeError`.
    """


def _top(machine) -> float:
    """Formula Z (mm) of the highest tip position a link is planned at.

    The top of the Z travel less the machine's ``retract_margin``: a link planned
    exactly on the limit could leave it by a rounding step (or, under TCP, by the
    controller's own arithmetic from the rounded words).
    """
    z_axis = machine.axis("Z")
    margin = machine.retract_margin
    return z_axis.max - margin if machine.directions[2] > 0 else -(z_axis.min + margin)


def _least_clearance(clearance: float) -> float:
    """The least lift (mm) over the swept scene a link keeps where the Z travel ends."""
    return min(MIN_CLEARANCE * clearance, SHORT_LIFT)


def _fit_height(machine, sweep, clearance):
    """Link height (formula Z, mm) for a swept scene top ``sweep`` (mm).

    ``sweep`` + ``clearance``, down to MIN_CLEARANCE of the clearance (or
    SHORT_LIFT mm, if that is less) where the Z travel ends; None when even
    that is beyond the Z limit.
    """
    top = _top(machine)
    if sweep + clearance <= top:
        return sweep + clearance
    if top >= sweep + _least_clearance(clearance):
        return top
    return None


def _height_error(machine, where, sweep, what, clearance) -> LinkError:
    """The error for a link whose swept ``what`` (mm) leaves no height below the Z limit."""
    least = _least_clearance(clearance)
    margin = machine.retract_margin
    margin = f" less the retract margin {margin:g} mm" if margin else ""
    return LinkError(
        f"{where}: reorienting needs the tip at Z ≥ {sweep + least:.1f} "
        f"({what} swept to {sweep:.1f} plus {least:g} mm), "
        f"beyond the Z limit {machine.z_words()}{margin}"
    )


def link_height(setup: LinkSetup, q_from, q_to, where: str, known_xy: bool = True) -> float:
    """Formula Z (mm) at which the tool clears the part while it turns over ``q_from``.

    Without ``setup.scene``: the highest corner of the clearance box swept
    through the reorientation (`sweeps.box_sweep`). With it: the highest scene
    point under the tool's footprint during the reorientation
    (`sweeps.rotation_sweep`; routes with traverses are `plan_link`'s). Plus
    the clearance; down to MIN_CLEARANCE of it near the Z limit.

    Parameters
    ----------
    setup : LinkSetup
    q_from, q_to : (5,) float, program joints whose A, C the turn goes between
    where : str, the link, for messages (``link to pass 3``)
    known_xy : bool, False where XY is unknown (the program's first link)

    Raises
    ------
    LinkError
        When no height clears below the Z limit (named by ``where``).
    """
    machine = setup.machine
    if setup.scene is None:
        sweep = box_sweep(machine, setup.box_corners, setup.origin, q_from, q_to)
        what = "part"
    else:
        sweep = rotation_sweep(
            machine, setup.scene, setup.origin, q_from[:2], q_from, q_to, known_xy
        )
        what = "scene under the tool"
    sweep = float(max(sweep, formula_z(machine, q_from), formula_z(machine, q_to)))
    z = _fit_height(machine, sweep, setup.clearance)
    if z is None:
        raise _height_error(machine, where, sweep, what, setup.clearance)
    return z


def _routes(machine, q_from, q_to, final_traverse: bool):
    """Candidate XY routes for a reorientation from ``q_from`` to ``q_to``, best first.

    Each is a list of waypoints (program XY (2,), angles A, C (2,) from q_from or
    q_to) the tool visits at the link height after its retract at q_from's XY:
    turn here, then go over q_to ('here'); go over q_to, then turn ('there'); or
    go to a parking place at an X or Y travel limit, turn there, then go over
    q_to ('park'), nearest parking first. Last, the same through the level
    table (A = 0, C kept), where a steeply tilted part stands high: level it
    here, go over q_to (or to a parking place), turn to q_to's angles there.
    Without ``final_traverse`` (going home) the route ends where the turn ends.
    """
    xy0, xy1 = np.asarray(q_from[:2], dtype=float), np.asarray(q_to[:2], dtype=float)
    a0, a1 = np.asarray(q_from[3:], dtype=float), np.asarray(q_to[3:], dtype=float)
    tail = [(xy1, a1)] if final_traverse else []
    routes = [[(xy0, a1), *tail]]
    if final_traverse and not np.allclose(xy0, xy1):
        routes.append([(xy1, a0), (xy1, a1)])
    parks = []
    lo, hi = machine.lower, machine.upper
    for k in (0, 1):
        for edge in (lo[k], hi[k]):
            p = xy0.copy()
            p[k] = edge
            cost = float(np.linalg.norm(p - xy0) + (np.linalg.norm(xy1 - p) if tail else 0.0))
            parks.append((cost, k, edge, p))
    parks = [p for _, _, _, p in sorted(parks, key=lambda t: (t[0], t[1], t[2]))]
    for p in parks:
        routes.append([(p, a0), (p, a1), *tail])
    if final_traverse:
        level = np.array([0.0, a0[1]])
        routes.append([(xy0, level), (xy1, level), (xy1, a1)])
        for p in parks:
            routes.append([(xy0, level), (p, level), (p, a1), (xy1, a1)])
    return routes


def _route_sweep(machine, scene, origin, q_from, route) -> float:
    """Formula Z (mm) of the highest scene point under the tool along a route (`_routes`)."""
    best = -np.inf
    xy, ang = np.asarray(q_from[:2], dtype=float), np.asarray(q_from[3:], dtype=float)
    for nxy, nang in route:
        q0 = np.r_[xy, 0.0, ang]
        q1 = np.r_[nxy, 0.0, nang]
        if not np.array_equal(nang, ang):
            best = max(best, rotation_sweep(machine, scene, origin, xy, q0, q1))
        if not np.array_equal(nxy, xy):
            best = max(best, traverse_sweep(machine, scene, origin, q1, xy, nxy))
        xy, ang = nxy, nang
    return best


def plan_link(
    setup: LinkSetup, q_from, q_to, where: str, *, final_traverse: bool = True, low: bool = True
):
    """How a link goes from ``q_from`` to ``q_to`` (program joints).

    With ``setup.scene`` the high routes of `_routes` are tried in order:
    retract along the tool axis to the link height, turn and traverse there,
    approach along the new axis. The first whose swept scene clears with the
    whole clearance below the Z limit wins; next the low link
    (`lowlink.low_link_clear`: the clearance along the tool axis, one joint
    move, the clearance back along the new axis), where ``low`` (lifting less
    where the Z travel ends, but at least MIN_CLEARANCE of it, or SHORT_LIFT mm
    when that is less; lower lifts too); else the lowest high route if it
    clears with MIN_CLEARANCE of the clearance. Retracting along the tool axis
    is always free at a feasible posture: the spindle continues the tool upward
    (`machine.setup.ClearancePoints`). Without ``setup.scene``: the box rule,
    turning over ``q_from`` (`link_height`).

    Parameters
    ----------
    setup : LinkSetup
    q_from, q_to : (5,) float, program joints (mm, rad) where the link starts and ends
    where : str, the link, for messages (``link to pass 3``)
    final_traverse : bool, keyword: the link ends over ``q_to``'s XY; False
        going home (the route ends where the turn ends, no low link)
    low : bool, keyword: a low link may be taken

    Returns
    -------
    zl : float, mm, formula Z of the link height (nan for the low link)
    waypoints : list of (5,) float program joints: at zl after the retract (the
        last one over ``q_to``); for the low link ``q_from`` and ``q_to`` each
        lifted by the low link's lift

    Raises
    ------
    LinkError
        When no route clears the scene within the Z limit (named by ``where``).
    """
    machine, scene, origin, clearance = setup.machine, setup.scene, setup.origin, setup.clearance
    ends = float(max(formula_z(machine, q_from), formula_z(machine, q_to)))
    if scene is None:
        route = _routes(machine, q_from, q_to, final_traverse)[0]
        zl = link_height(setup, q_from, q_to, where)
        return zl, _at(machine, route, zl)
    top = _top(machine)
    # the lift along the axis the Z travel leaves at both ends, at most the clearance
    lift = min(
        clearance, top - float(formula_z(machine, q_from)), top - float(formula_z(machine, q_to))
    )
    least = _least_clearance(clearance)
    if low and final_traverse:
        # first the low link with the least lift that keeps LOW_AIR to the surface
        for h in sorted({SHORT_LIFT, 0.25 * lift, 0.5 * lift, lift}):
            if least <= h <= lift and low_link_clear(
                machine, scene, origin, q_from, q_to, h, air=LOW_AIR
            ):
                return math.nan, _lifted(machine, q_from, q_to, h)
    # the high routes that clear with the whole clearance: the quickest wins. Each
    # route's time at the lowest height it could take (its ends plus the clearance)
    # bounds it from below; routes are swept in that order until the bound passes
    # the quickest found
    routes = _routes(machine, q_from, q_to, final_traverse)
    bounds = [_route_seconds(machine, q_from, q_to, r, ends + clearance, clearance) for r in routes]
    best, quickest = None, None
    for i in sorted(range(len(routes)), key=lambda i: (bounds[i], i)):
        if quickest is not None and bounds[i] >= quickest[0]:
            break
        route = routes[i]
        sweep = max(ends, _route_sweep(machine, scene, origin, q_from, route))
        if sweep + clearance <= top:
            t = _route_seconds(machine, q_from, q_to, route, sweep + clearance, clearance)
            if quickest is None or t < quickest[0]:
                quickest = (t, sweep + clearance, route)
        elif best is None or sweep < best[0]:
            best = (sweep, route)
    if quickest is not None:
        return quickest[1], _at(machine, quickest[2], quickest[1])
    # the low link without the air gap, lifting by the clearance or as much as the Z
    # travel leaves (under an overhang a full lift can put the spindle where the turn
    # swings the overhang into it: lower lifts, down to SHORT_LIFT, are tried next)
    if low and final_traverse:
        for h in sorted({lift, 0.5 * lift, 0.25 * lift, SHORT_LIFT}, reverse=True):
            if least <= h <= lift and low_link_clear(machine, scene, origin, q_from, q_to, h):
                return math.nan, _lifted(machine, q_from, q_to, h)
    if best is None:
        raise LinkError(f"{where}: no route for the link")
    zl = _fit_height(machine, best[0], clearance)
    if zl is None:
        raise _height_error(machine, where, best[0], "scene under the tool", clearance)
    return zl, _at(machine, best[1], zl)


def _route_seconds(machine, q_from, q_to, route, zl: float, clearance: float) -> float:
    """s: the controller's time (`machine.timing`) for a high route's rapids at height ``zl``.

    The retract over ``q_from``, the route's waypoints (`_routes`) and, when the
    route ends over ``q_to``, the rapid down to the clearance over it; the
    approach feed that follows is the same for every route and not counted.
    """
    return path_seconds(machine, q_from, q_to, zl, _at(machine, route, zl), clearance)


def path_seconds(machine, q_from, q_to, zl: float, waypoints, clearance: float) -> float:
    """s: the controller's time for a link's rapids (`plan_link`'s ``zl`` and ``waypoints``).

    A high link (finite ``zl``): the retract to ``zl`` over ``q_from``, the
    waypoints and, when they end over ``q_to`` higher than the clearance, the
    rapid down to it. A low link (``zl`` NaN): its two lifted waypoints. The
    approach feed is not counted.
    """
    path = [np.asarray(q_from, dtype=float)]
    if math.isfinite(zl):
        path.append(with_z(machine, q_from, zl))
    path += [np.asarray(q, dtype=float) for q in waypoints]
    z0 = float(formula_z(machine, q_to))
    last = path[-1]
    if math.isfinite(zl) and np.allclose(last[:2], np.asarray(q_to, dtype=float)[:2]):
        if zl > z0 + clearance:
            path.append(with_z(machine, q_to, z0 + clearance))
    q = np.array(path)
    q[:, 3:] = np.degrees(q[:, 3:])
    n = len(q) - 1
    rapid, g93 = np.ones(n, dtype=bool), np.zeros(n, dtype=bool)
    return program_time(q[:-1], q[1:], rapid, g93, np.zeros(n), controller_limits(machine)).total


def _lifted(machine, q_from, q_to, h):
    """The low link's two waypoints: ``q_from`` and ``q_to`` lifted by ``h`` mm along the axis."""
    up = np.r_[0.0, 0.0, h * machine.directions[2], 0.0, 0.0]
    return [np.asarray(q_from, dtype=float) + up, np.asarray(q_to, dtype=float) + up]


def _at(machine, route, zl):
    """A route's waypoints as (5,) program joints at formula Z ``zl`` (mm)."""
    return [with_z(machine, np.r_[xy, 0.0, ang], zl) for xy, ang in route]


def with_z(machine: Machine, q, zk: float) -> np.ndarray:
    """(5,) float: program joints ``q`` with the tip at formula Z ``zk`` (mm)."""
    out = np.array(q, dtype=float)
    out[2] = zk * machine.directions[2]
    return out
