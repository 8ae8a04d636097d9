"""The verification report: ``report.json`` for programs, ``report.md`` for people.

``report.json`` keys (mm, degrees, minutes, seconds):

* verdict: ``safe`` (bool: every check holds), ``problems`` (one line per
  reason it is unsafe), ``program`` (file name written, or null when
  withheld), ``strategy``, ``job``, ``program_end`` (``code`` M2/M30/% or null,
  ``line``, ``spindle``, ``coolant`` when the program stops)
* ``simulated`` (false when the program leaves the axis limits: then
  ``skipped`` says why, and the keys of the cut simulation and the collision
  check are null)
* cut simulation: ``max_scallop_mm`` and ``max_scallop_at`` (point and uv of
  the highest blade), ``p99_scallop_mm`` (99th percentile of
  the coarse grid's remaining height), ``max_gouge_mm`` (≥ 0),
  ``gouge_points`` (blades deeper than ``settings.gouge_tol``),
  ``gouge_examples`` (point, uv, depth, program line of the pose that cut
  deepest), ``uncut_area_pct`` (share of the surface area whose remaining
  height exceeds h), ``uncut_blades`` (never touched at all)
* collisions: ``collisions`` (count of distinct (block, tool part, object)),
  ``collision_examples`` (block, line, tool, object, point, depth_mm)
* machine: ``axis_limit_violations`` (count), ``axis_limit_examples``,
  ``max_axis_step``, ``max_a_deg_per_mm``, ``max_c_deg_per_mm``,
  ``a_range_deg``, ``c_range_deg``, ``machining_time_min``,
  ``cutting_time_min``, ``rapid_time_min``, ``feed_length_mm``, ``blocks``,
  ``unknown_moves``
* ``path_metrics`` (the paths file's metrics: passes, path and link length,
  PCR, …) when the paths are known
* ``motion`` (from the post's plan, `MOTION_KEYS`, when the run posted the
  program): ``time_min`` (the controller's time model), ``cycle_min``
  (``cutting``, ``links``: retracts, traverses, approaches, ``reorientation``:
  every link move that turns A or C), ``link_travel_mm`` (X Y Z path length of
  the link moves), ``rotary_travel_deg`` (``A``, ``C`` over
  the program, ``A_cutting``, ``C_cutting``), ``rotary_rate_deg_s`` (per axis
  the ``max`` and ``p99`` rate the programmed feed asks for while cutting,
  beside its ``limit``), ``rotary_limited_min`` and ``rotary_limited_share``
  (the cutting time whose pace A or C, not the feed or X, Y, Z, sets)
* resolution: ``blades``, ``blade_grid``, ``blade_spacing_mm``,
  ``blade_spacing_required_mm``, ``fine_blades``, ``refined_patches``,
  ``poses``, ``substep_mm``, ``obstacle_points``, ``settings``
* ``stage_times_s`` (per stage of the run; ``verify_times_s`` inside verify),
  ``inputs_key``, ``pictures``
* for the setup sheet (`setup_facts`, `program_spots`, `check_results`):
  ``setup`` (what the machine needs: part origin, work offset, kinematics
  mode, tool number and length, cutter, holder, spindle, coolant, the stock
  allowance, obstacles), ``checks`` (per check of the verdict its ``value``,
  ``limit`` and ``pass``), ``worst_spots`` (where to look: part-frame point,
  program line and the program's comment above that line) and
  ``rotary_moves`` (the largest A and C move in one block and the last
  rotary move of the program)

Floats are rounded to 6 decimals and keys sorted; only the times differ
between two runs of the same job.

``report.md`` and ``report.html`` (`markdown`, `html`) say the same for a
machinist: the verdict first, then the setup, the cycle time split, the
checks with their limits, where the worst spots are, then the details. The
HTML is the Markdown's own text in HTML (`html` converts the subset
`markdown` writes), so the two never differ in a number; it shows the
pictures by their file names, next to it in the same folder.
"""

from __future__ import annotations

import bisect
import html as _html
import math
import re
from pathlib import Path

import numpy as np

from sculptcam.fileio import write_json, write_text

DIGITS = 6

#: Table-1 rows: (label, key in path_metrics or report, format)
TABLE_ROWS = (
    ("Passes", "passes", "{:d}"),
    ("Path length (mm)", "path_length_mm", "{:.1f}"),
    ("Link length (mm)", "link_length_mm", "{:.1f}"),
    ("Average PCR (1/mm)", "avg_pcr_per_mm", "{:.5f}"),
    ("Max PCR (1/mm)", "max_pcr_per_mm", "{:.4f}"),
    ("Max axis step (deg)", "max_axis_step_deg", "{:.3f}"),
    ("Machining time (min)", "machining_time_min", "{:.2f}"),
    ("Cycle time, controller model (min)", "controller_time_min", "{:.2f}"),
    ("Max scallop (mm)", "max_scallop_mm", "{:.4f}"),
    ("Max gouge (mm)", "max_gouge_mm", "{:.4f}"),
    ("Collisions", "collisions", "{:d}"),
)


#: the post summary's keys ``report.json`` carries under ``motion``
MOTION_KEYS = (
    "time_min",
    "cycle_min",
    "link_travel_mm",
    "rotary_travel_deg",
    "rotary_rate_deg_s",
    "rotary_limited_min",
    "rotary_limited_share",
    "cut_time_min",
    "link_time_min",
    "rapid_time_min",
)

#: the checks of the verdict as the report lists them: (key in ``checks``,
#: label with unit, format of the measured value and the limit)
CHECKS = (
    ("scallop", "Remaining height (scallop), mm", "{:.4f}"),
    ("gouge", "Gouge depth, mm", "{:.4f}"),
    ("collisions", "Collisions (holder and spindle vs part, tool vs obstacles)", "{:d}"),
    ("axis_limits", "Axis-limit violations", "{:d}"),
    ("program_end", "Program end", None),
)


def motion_figures(summary: dict) -> dict:
    """The post summary's (`postproc.plan.plan_motion`) motion figures, `MOTION_KEYS`."""
    return {k: summary[k] for k in MOTION_KEYS if k in summary}


def round_floats(obj, digits: int = DIGITS):
    """``obj`` with every float rounded (dicts, lists, tuples)."""
    if isinstance(obj, float):
        return round(obj, digits) + 0.0
    if isinstance(obj, dict):
        return {str(k): round_floats(v, digits) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [round_floats(v, digits) for v in obj]
    return obj


def check_results(report: dict) -> dict:
    """Each check of the verdict: its measured ``value``, its ``limit`` and ``pass``.

    The same rules as the verdict (`verify.judge`): remaining height at most
    h, gouge at most ``gouge_tol``, no collision, no axis-limit violation, and
    the program ends (M2, M30 or ``%``). ``pass`` is None for a check that did
    not run (the cut simulation and the collision check of a program that
    leaves the limits; the program end where the reader does not know it).

    Parameters
    ----------
    report : dict, a verification's report (``verify.judge``) or ``report.json``

    Returns
    -------
    dict, by key of `CHECKS`; ``program_end`` also has ``line``
    """
    settings = report.get("settings") or {}
    h, tol = settings.get("scallop"), settings.get("gouge_tol")

    def upper(value, limit):
        ok = None if value is None or limit is None else bool(value <= limit)
        return {"value": value, "limit": limit, "pass": ok}

    def none(value):
        return {"value": value, "limit": 0, "pass": None if value is None else value == 0}

    end = report.get("program_end")
    return {
        "scallop": upper(report.get("max_scallop_mm"), h),
        "gouge": upper(report.get("max_gouge_mm"), tol),
        "collisions": none(report.get("collisions")),
        "axis_limits": none(report.get("axis_limit_violations")),
        "program_end": {
            "value": end.get("code") if end else None,
            "line": end.get("line") if end else None,
            "limit": "M2, M30 or %",
            "pass": bool(end.get("code")) if end else None,
        },
    }


# --------------------------------------------------------------------------
# what the program says: setup, sections, worst spots

_COMMENT = re.compile(r"\([^)]*\)")
_WORD = re.compile(r"([A-Z])([-+]?(?:\d+\.?\d*|\.\d+))")


def _blocks(text: str):
    """(line number, the line without comments, its words) of every non-empty line.

    Words are (letter, value) of the line with comments and spaces removed,
    upper case; a word whose value is a parameter or an expression is left out.
    """
    for number, raw in enumerate(text.splitlines(), start=1):
        body = _COMMENT.sub("", raw).split(";", 1)[0]
        squeezed = re.sub(r"\s+", "", body).upper()
        if squeezed:
            words = [(k, float(v)) for k, v in _WORD.findall(squeezed)]
            yield number, " ".join(body.split()), words


def _code(code: str):
    """('M', 428.0) of a code such as ``M428`` (None when it is not one)."""
    m = re.fullmatch(r"\s*([A-Za-z])\s*([-+]?\d+\.?\d*)\s*", code or "")
    return (m.group(1).upper(), float(m.group(2))) if m else None


def setup_facts(
    text: str,
    *,
    part_origin,
    origin_from_program: bool,
    cutter,
    tool_length: float,
    stock: float,
    machine_name: str,
    tcp_codes: tuple = ("M428", "M429"),
    obstacles: tuple = (),
) -> dict:
    """The setup sheet's facts: what the program states and what it was verified with.

    Parameters
    ----------
    text : the program's G-code
    part_origin : (3,) float, mm, W, the part origin in the table frame at A0 C0
        that the program was read with
    origin_from_program : bool, W comes from the program's ``(PART_ORIGIN …)``
        line (else from the job's setup)
    cutter : Cutter, the cutter and holder as the job names them
    tool_length : float, mm, gauge line to tip, the length the verification
        put the Z limits at
    stock : float, mm, the stock allowance of the cut simulation
    machine_name : str
    tcp_codes : (on, off), the machine's M-codes of TCP and identity kinematics
    obstacles : names of the obstacle meshes checked for collisions

    Returns
    -------
    dict, JSON-ready; the program's words are its first of each kind (None
    when it has none): ``work_offset`` (G54…G59.3) and ``work_offset_set``
    (the ``G10 L2`` line and its ``work_offset_line``), ``kinematics`` (the
    TCP code seen first), ``tcp``, ``feed_mode`` (G93 when the program uses
    inverse time), ``tool`` and ``tool_line`` (T), ``length_offset`` (G43's
    H), ``tool_table_length_mm`` (a ``G10 L1`` Z), ``spindle_rpm``,
    ``spindle`` (M3/M4), ``coolant`` (M7/M8)
    """
    on, off = _code(tcp_codes[0]), _code(tcp_codes[1])
    facts = {
        "machine": machine_name,
        "program_lines": len(text.splitlines()),
        "part_origin_mm": [round(float(x), 6) for x in part_origin],
        "part_origin_from": "program" if origin_from_program else "job",
        "work_offset": None,
        "work_offset_set": None,
        "work_offset_line": None,
        "kinematics": None,
        "tcp": None,
        "feed_mode": "G94",
        "tool": None,
        "tool_line": None,
        "length_offset": None,
        "tool_length_mm": float(tool_length),
        "tool_table_length_mm": None,
        "spindle_rpm": None,
        "spindle": None,
        "coolant": None,
        "cutter": {
            "kind": _cutter_kind(cutter),
            "radius_mm": float(cutter.radius),
            "corner_radius_mm": float(cutter.corner_radius),
            "length_mm": float(cutter.length),
        },
        "holder": [
            {"radius_mm": float(h.radius), "length_mm": float(h.length)} for h in cutter.holder
        ],
        "stock_mm": float(stock),
        "obstacles": [str(n) for n in obstacles],
    }
    for number, body, words in _blocks(text):
        g = [v for k, v in words if k == "G"]
        m = [v for k, v in words if k == "M"]
        value = {k: v for k, v in reversed(words)}  # the first of each letter
        if 10 in g and value.get("L") == 2 and facts["work_offset_set"] is None:
            facts["work_offset_set"], facts["work_offset_line"] = body, number
        if 10 in g and value.get("L") == 1 and "Z" in value:
            if facts["tool_table_length_mm"] is None:
                facts["tool_table_length_mm"] = value["Z"]
        offsets = [v for v in g if 54 <= v <= 59.3 + 1e-9]
        if offsets and facts["work_offset"] is None:
            facts["work_offset"] = f"G{offsets[0]:g}"
        if 93 in g:
            facts["feed_mode"] = "G93"
        if "T" in value and facts["tool"] is None:
            facts["tool"], facts["tool_line"] = int(value["T"]), number
        if 43 in g and "H" in value and facts["length_offset"] is None:
            facts["length_offset"] = f"H{int(value['H'])}"
        if "S" in value and facts["spindle_rpm"] is None:
            facts["spindle_rpm"] = value["S"]
        for code in m:
            if code in (3, 4) and facts["spindle"] is None:
                facts["spindle"] = f"M{code:g}"
            if code in (7, 8) and facts["coolant"] is None:
                facts["coolant"] = f"M{code:g}"
            if facts["kinematics"] is None and ("M", code) in (on, off):
                facts["kinematics"] = f"M{code:g}"
                facts["tcp"] = ("M", code) == on
    return facts


def _cutter_kind(cutter) -> str:
    """'ball-end', 'flat-end' or 'fillet-end' (the program header's words)."""
    if cutter.corner_radius >= cutter.radius:
        return "ball-end"
    return "flat-end" if cutter.corner_radius == 0 else "fillet-end"


def program_sections(text: str):
    """A function: program line → the last comment-only line above it (None if none).

    The post writes such a comment before every pass and link (``(pass 3: …)``,
    ``(link to pass 4: …)``), so it names where in the program a line is.
    """
    numbers, comments = [], []
    for number, raw in enumerate(text.splitlines(), start=1):
        stripped = raw.strip()
        if stripped.startswith("(") and stripped.endswith(")") and _COMMENT.fullmatch(stripped):
            numbers.append(number)
            comments.append(stripped[1:-1].strip())

    def section(line):
        if line is None:
            return None
        k = bisect.bisect_left(numbers, int(line)) - 1
        return comments[k] if k >= 0 else None

    return section


def program_spots(report: dict, text: str, moves, poses) -> dict:
    """Where a machinist should look, with program lines: ``worst_spots``, ``rotary_moves``.

    Parameters
    ----------
    report : dict, the verification's report (`verify.judge.verify_program`)
    text : the program's G-code
    moves : ProgramMoves, the program read back
    poses : check.Poses, the dense poses of the verification

    Returns
    -------
    dict with
        ``worst_spots``: list, failing ones first, each ``check``, ``what``,
        ``value`` (mm, or None), ``point`` (part frame, mm, or None),
        ``line``, ``section`` (`program_sections`; None under the rs274
        reader, whose lines are its call numbers) and ``fails``: the
        axis-limit examples (the point: the block's tip), the deepest gouges,
        the collisions and the highest remaining height (its line: the
        cutting move whose tip passes nearest);
        ``rotary_moves``: the largest A and the largest C move of one block
        and the last block that turns A or C (``axis``, ``from_deg``,
        ``to_deg``, ``turn_deg``, ``line``, ``rapid``, ``section``, ``what``).
    """
    own = report.get("parser", "own") == "own"
    section = program_sections(text) if own else (lambda _line: None)
    settings = report.get("settings") or {}
    lines = np.asarray(moves.line)

    def tip_at(line):
        hit = np.flatnonzero(lines == line)
        return [round(float(x), 4) for x in moves.tips[hit[-1]]] if hit.size else None

    spots = []
    for e in report.get("axis_limit_examples") or []:
        spots.append(
            _spot(
                "axis_limit",
                f"axis limit: {e['what']}",
                None,
                tip_at(e["line"]),
                e["line"],
                section,
                True,
            )
        )
    tol = settings.get("gouge_tol", math.inf)
    for g in report.get("gouge_examples") or []:
        spots.append(
            _spot(
                "gouge", "gouge", g["depth_mm"], g["point"], g["line"], section, g["depth_mm"] > tol
            )
        )
    for c in report.get("collision_examples") or []:
        what = f"collision: {c['tool']} touches the {c['object']}"
        spots.append(_spot("collision", what, c["depth_mm"], c["point"], c["line"], section, True))
    at = report.get("max_scallop_at")
    if report.get("simulated", True) and at and at.get("point") is not None:
        feed = np.flatnonzero(poses.feed)
        line = None
        if feed.size:
            d = np.linalg.norm(poses.tips[feed] - np.asarray(at["point"], dtype=float), axis=1)
            line = int(lines[poses.block[feed[int(np.argmin(d))]]])
        value = report["max_scallop_mm"]
        fails = value > settings.get("scallop", math.inf)
        what = "highest remaining height (line: the cutting move nearest it)"
        spots.append(_spot("scallop", what, value, at["point"], line, section, fails))
    spots.sort(key=lambda s: not s["fails"])  # stable: failing ones first
    return {"worst_spots": spots, "rotary_moves": _rotary_moves(moves, section)}


def _spot(check, what, value, point, line, section, fails) -> dict:
    return {
        "check": check,
        "what": what,
        "value": None if value is None else float(value),
        "point": None if point is None else [float(x) for x in point],
        "line": None if line is None else int(line),
        "section": section(line),
        "fails": bool(fails),
    }


def _rotary_moves(moves, section) -> list:
    """The largest A and C turn of one block, and the program's last rotary move."""
    words = np.degrees(np.asarray(moves.words, dtype=float)[:, 3:])
    if words.shape[0] < 2:
        return []
    turn = np.where(np.isfinite(np.diff(words, axis=0)), np.diff(words, axis=0), 0.0)
    out = []

    def move(k, axis, what):
        i = k + 1  # the block that makes the move
        j = 0 if axis == "A" else 1
        line = int(moves.line[i])
        return {
            "what": what,
            "axis": axis,
            "from_deg": float(words[k, j]),
            "to_deg": float(words[i, j]),
            "turn_deg": float(turn[k, j]),
            "line": line,
            "rapid": bool(moves.kind[i] == 0),
            "section": section(line),
        }

    for j, axis in enumerate("AC"):
        if np.abs(turn[:, j]).max() > 0.0:
            k = int(np.argmax(np.abs(turn[:, j])))
            out.append(move(k, axis, f"largest {axis} move"))
    turning = np.flatnonzero(np.abs(turn).max(axis=1) > 0.0)
    if turning.size:
        k = int(turning[-1])
        for j, axis in enumerate("AC"):
            if turn[k, j] != 0.0:
                out.append(move(k, axis, "last rotary move"))
    return out


def build_report(
    verification_report: dict,
    *,
    job_name: str,
    strategy: str | None,
    program: str | None,
    path_metrics: dict | None = None,
    stage_times: dict | None = None,
    inputs_key: str | None = None,
    pictures: list | None = None,
    motion: dict | None = None,
) -> dict:
    """The ``report.json`` mapping from a verification's report dict and run context.

    ``motion``: the post's motion figures (`motion_figures`), or None. The
    ``checks`` are judged here, on the unrounded values (`check_results`).
    """
    out = dict(verification_report)
    out["checks"] = check_results(verification_report)
    if motion:
        out["motion"] = dict(motion)
    out["job"] = job_name
    out["strategy"] = strategy
    out["program"] = program
    out["path_metrics"] = dict(path_metrics) if path_metrics else None
    out["stage_times_s"] = {k: round(float(v), 3) for k, v in (stage_times or {}).items()}
    out["inputs_key"] = inputs_key
    out["pictures"] = list(pictures or [])
    return round_floats(out)


def _value(report: dict, key: str):
    pm = report.get("path_metrics") or {}
    if key in pm:
        return pm[key]
    return report.get(key)


def _fmt(value, fmt: str) -> str:
    if value is None:
        return "—"
    if fmt == "{:d}":
        return str(int(value))
    return fmt.format(float(value))


def comparison_table(reports: dict) -> str:
    """Table 1 (markdown) of reports by strategy name, with the ratio amap/isoplanar."""
    names = list(reports)
    head = "| | " + " | ".join(names) + (" | ratio |" if len(names) == 2 else " |")
    sep = "|---" * (len(names) + 1 + (len(names) == 2)) + "|"
    lines = [head, sep]
    for label, key, fmt in TABLE_ROWS:
        vals = [_value(reports[n], key) for n in names]
        row = [_fmt(v, fmt) for v in vals]
        if len(names) == 2:
            a, b = vals
            ratio = (
                f"{float(a) / float(b):.3f}"
                if isinstance(a, int | float) and isinstance(b, int | float) and float(b) != 0
                else "—"
            )
            row.append(ratio)
        lines.append(f"| {label} | " + " | ".join(row) + " |")
    return "\n".join(lines)


def markdown(report: dict, others: dict | None = None) -> str:
    """``report.md``: the report for the machinist, then every detail of ``report.json``.

    In order: the verdict (and for an unsafe program its problems and the
    first place to look), the setup, the cycle time split, the checks with
    their limits, where the worst spots are, the large rotary moves, then the
    details (cut simulation, collisions, machine, motion, tool paths), the
    Table-1 comparison, the pictures and the stage times. A fact the report
    does not hold (a report of an older version, a program verify alone read)
    is left out, never made up.

    Parameters
    ----------
    report : the ``report.json`` mapping
    others : {strategy: report} of other strategies' reports of the same job, for
        the Table-1 comparison
    """
    h = report.get("settings", {}).get("scallop")
    tol = report.get("settings", {}).get("gouge_tol")
    lines = _verdict_lines(report)
    lines += _setup_lines(report)
    lines += _time_lines(report)
    lines += _check_lines(report)
    lines += _spot_lines(report)
    lines += _rotary_lines(report)
    lines += ["", "## Details", ""]
    if report.get("simulated", True):
        lines += _simulation_lines(report, h, tol)
    else:
        lines += ["### Cut simulation and collisions", "", f"- Skipped: {report.get('skipped')}"]
    lines += _machine_lines(report)
    lines += _motion_lines(report.get("motion"))
    pm = report.get("path_metrics")
    if pm:
        lines += ["", "### Tool paths", ""]
        for k in sorted(pm):
            lines.append(f"- {k}: {pm[k]}")
    if others:
        table = {report.get("strategy") or "this": report, **others}
        order = sorted(table, key=lambda n: (n != "amap", n))
        lines += [
            "",
            "## Table 1: strategies compared",
            "",
            comparison_table({n: table[n] for n in order}),
            "",
            "Machining time: at the programmed feeds and the axes' velocity limits, without "
            "accelerations. Cycle time: the controller's time model read back from the "
            "program, with accelerations and blending (the time to plan with).",
        ]
    if report.get("pictures"):
        lines += ["", "## Pictures", ""]
        for p in report["pictures"]:
            lines += [f"![{_caption(p)}]({p})", ""]
        lines.pop()
    times = report.get("stage_times_s") or {}
    if times:
        lines += ["", "## Stage times (s)", ""]
        lines += [f"- {k}: {v:.2f}" for k, v in times.items()]
    # one blank line between blocks, however the sections end
    text = "\n".join(lines)
    while "\n\n\n" in text:
        text = text.replace("\n\n\n", "\n\n")
    return text.strip("\n") + "\n"


#: what each picture shows, by the start of its file name
_CAPTIONS = (
    ("remaining", "remaining height seen from +Z: scallop above 0, gouges below, h as a contour"),
    ("paths", "the passes over the surface with the tool axis"),
    ("angles", "A and C along the program, with the A limits"),
    ("amap", "the A-map: the tool postures free of interference"),
    ("smap", "the S-map: the best cutting directions by posture change rate"),
)


def _caption(name: str) -> str:
    """The picture's file name and, for the pictures the run draws, what it shows."""
    stem = Path(name).name.split(".")[0]
    words = next((c for k, c in _CAPTIONS if stem == k), None)
    return f"{name}: {words}" if words else name


def _num(x, digits: int = 4) -> str:
    """A length as the program writes it: at most ``digits`` decimals, no trailing zeros."""
    text = f"{float(x):.{digits}f}".rstrip("0").rstrip(".")
    return "0" if text in ("-0", "") else text


def _xyz(point) -> str:
    return " ".join(f"{a}{_num(v)}" for a, v in zip("XYZ", point, strict=True))


def _line_ref(line, section) -> str:
    if line is None:
        return "—"
    return f"{line} ({section})" if section else str(line)


def _verdict_lines(report: dict) -> list:
    """The first lines: the verdict, for an unsafe program its problems and where to look."""
    safe = bool(report.get("safe"))
    program = report.get("program")
    name = f"{report.get('job')} ({report.get('strategy') or 'program'})"
    if safe:
        head = f"# SAFE: {program or 'the program'} for {name}"
        verdict = "SAFE"
    elif program:
        head = f"# UNSAFE: {name}, written only as {program}"
        verdict = f"UNSAFE — written only as {program} (--keep-unsafe)"
    else:
        head = f"# UNSAFE: {name}, program withheld"
        verdict = "UNSAFE — program withheld"
    lines = [head, "", f"**Verdict: {verdict}**", ""]
    if safe:
        lines += [
            "Every check below holds: remaining height, gouges, collisions, axis limits and "
            "the program end.",
            "",
        ]
    for p in report.get("problems", []):
        lines.append(f"- {p}")
    if report.get("problems"):
        lines.append("")
    first = next((s for s in report.get("worst_spots") or [] if s["fails"]), None)
    if first is not None and not safe:
        where = f" at {_xyz(first['point'])}" if first.get("point") else ""
        value = f" {first['value']:.4f} mm" if first.get("value") is not None else ""
        lines += [
            f"**Worst spot: line {_line_ref(first['line'], first.get('section'))}: "
            f"{first['what']}{value}{where}**",
            "",
        ]
    return lines


def _setup_lines(report: dict) -> list:
    """The setup sheet (none for a report without ``setup``)."""
    s = report.get("setup")
    if not s:
        return []
    rows = []
    blocks = report.get("blocks")
    program = report.get("program") or "(not written)"
    rows.append(
        (
            "Program",
            f"{program}: {s['program_lines']} lines"
            + (f", {blocks} motion blocks" if blocks is not None else "")
            + f", for the {s['machine']} machine",
        )
    )
    origin = (
        "the program's (PART_ORIGIN) line"
        if s["part_origin_from"] == "program"
        else ("the job's setup (the program states none)")
    )
    rows.append(
        (
            "Part origin",
            f"{_xyz(s['part_origin_mm'])} mm in the table frame at A0 C0 (where "
            f"the surface file's zero sits on the table), from {origin}",
        )
    )
    if s.get("work_offset"):
        set_by = (
            f", set at line {s['work_offset_line']} by `{s['work_offset_set']}`"
            if s.get("work_offset_set")
            else ", not set by the program: as the controller has it"
        )
        rows.append(("Work offset", f"{s['work_offset']}{set_by}"))
    else:
        rows.append(("Work offset", "none selected: the controller's active one"))
    if s.get("kinematics"):
        how = (
            "TCP: X Y Z are the tool tip in the part frame"
            if s["tcp"]
            else "identity kinematics: X Y Z are the tool tip's joint coordinates, the setup "
            "is in them"
        )
        feed = "G93 inverse-time feed" if s["feed_mode"] == "G93" else "G94 feed in mm/min"
        rows.append(("Kinematics", f"{s['kinematics']} ({how}), {feed}"))
    tool = f"T{s['tool']} (line {s['tool_line']})" if s.get("tool") is not None else "no T word"
    length = f"length {_num(s['tool_length_mm'])} mm from the spindle gauge line to the tip"
    if s.get("tool_table_length_mm") is not None:
        length += f" (the program sets {_num(s['tool_table_length_mm'])} mm with G10 L1)"
    else:
        length += " (enter it in the tool table)"
    if s.get("length_offset"):
        length += f", applied by G43 {s['length_offset']}"
    rows.append(("Tool", f"{tool}, {length}"))
    c = s["cutter"]
    rows.append(
        (
            "Cutter",
            f"{c['kind']} Ø{_num(2 * c['radius_mm'])} mm, corner R"
            f"{_num(c['corner_radius_mm'])} mm, {_num(c['length_mm'])} mm below the holder",
        )
    )
    if s["holder"]:
        rows.append(
            (
                "Holder",
                ", then ".join(
                    f"Ø{_num(2 * h['radius_mm'])} × {_num(h['length_mm'])} mm" for h in s["holder"]
                )
                + " (from the cutter up); the spindle above it is taken as wide as its top",
            )
        )
    spindle = (
        f"S{_num(s['spindle_rpm'])} {s['spindle'] or ''}".strip()
        if s.get("spindle_rpm") is not None
        else "no S word"
    )
    coolant = {"M8": "M8 (flood)", "M7": "M7 (mist)"}.get(s.get("coolant"), "no coolant")
    rows.append(("Spindle, coolant", f"{spindle}; {coolant}"))
    rows.append(
        (
            "Stock",
            f"at most {_num(s['stock_mm'])} mm above the design surface (the finishing "
            "allowance the cut simulation starts from); the holder and spindle are checked "
            "against the design surface and the obstacles, not against stock",
        )
    )
    obstacles = ", ".join(s["obstacles"]) if s["obstacles"] else "none"
    rows.append(("Obstacles checked", f"{obstacles} (clamps and fixtures count only if listed)"))
    lines = ["## Setup", "", "| Item | Setting |", "|---|---|"]
    lines += [f"| {k} | {v} |" for k, v in rows]
    return lines + [""]


def _time_lines(report: dict) -> list:
    """The cycle time and its split; from the post's plan when the run posted the
    program, else as read back from the program."""
    motion = report.get("motion") or {}
    cycle = motion.get("cycle_min")
    lines = ["## Cycle time", ""]
    if cycle:
        total = motion["time_min"]
        rows = [
            ("Cutting", cycle["cutting"]),
            ("Links: retracts, traverses, approaches (A and C still)", cycle["links"]),
            ("Reorientation: link moves that turn A or C", cycle["reorientation"]),
        ]
        lines += [
            f"Estimated cycle time **{total:.2f} min** (the controller's time model of the "
            "posted plan: feeds, rapids, accelerations and G64 blending).",
            "",
        ]
    elif report.get("controller_time_min") is not None:
        total = report["controller_time_min"]
        rows = [
            ("Feed moves (G1: cutting and link feeds)", report["controller_feed_time_min"]),
            ("Rapids (G0)", report["controller_rapid_time_min"]),
        ]
        lines += [
            f"Estimated cycle time **{total:.2f} min** (the controller's time model, read back "
            "from the program; the split into cutting, links and reorientation is known where "
            "sculptcam posted the program).",
            "",
        ]
    elif report.get("machining_time_min") is not None:
        total = report["machining_time_min"]
        rows = [
            ("Feed moves (G1)", report["cutting_time_min"]),
            ("Rapids (G0)", report["rapid_time_min"]),
        ]
        lines += [
            f"Estimated time **{total:.2f} min** at the programmed feeds and the axes' velocity "
            "limits, without accelerations.",
            "",
        ]
    else:
        return []
    lines += ["| Time | min | share |", "|---|---|---|"]
    for label, minutes in rows:
        share = 100.0 * minutes / total if total > 0 else 0.0
        lines.append(f"| {label} | {minutes:.2f} | {share:.1f} % |")
    lines += [f"| **Total** | **{total:.2f}** | 100 % |", ""]
    lines.append("Each time is rounded to 0.01 min, so the parts may miss the total by 0.01.")
    if cycle and "rapid_time_min" in motion:
        other = cycle["links"] + cycle["reorientation"]
        lines.append(
            f"Of the {other:.2f} min of links and reorientation, rapids (G0) take "
            f"{motion['rapid_time_min']:.2f} min and link feeds (G1: approaches and low "
            f"links) {motion['link_time_min']:.2f} min."
        )
    if cycle and report.get("controller_time_min") is not None:
        lines.append(
            f"The same model on the program as read back: {report['controller_time_min']:.2f} "
            f"min (feeds {report['controller_feed_time_min']:.2f}, rapids "
            f"{report['controller_rapid_time_min']:.2f})."
        )
    return lines + [""]


def _check_cells(key: str, check: dict, fmt) -> tuple:
    """(measured, limit, result) cells of a check row."""
    result = {True: "PASS", False: "FAIL", None: "NOT RUN"}[check["pass"]]
    if key == "program_end":
        if check["pass"] is None:
            return "—", check["limit"], "NOT KNOWN"
        value = (
            f"{check['value']} at line {check['line']}"
            if check["value"]
            else (f"none: the text stops at line {check['line']}")
        )
        return value, check["limit"], result
    value = "—" if check["value"] is None else _fmt(check["value"], fmt)
    limit = (
        _fmt(check["limit"], fmt)
        if key in ("collisions", "axis_limits")
        else (f"≤ {check['limit']:g}" if check["limit"] is not None else "—")
    )
    return value, limit, result


def _check_lines(report: dict) -> list:
    """The checks table: measured value, limit, PASS / FAIL."""
    checks = report.get("checks") or check_results(report)
    lines = ["## Checks", "", "| Check | Measured | Limit | Result |", "|---|---|---|---|"]
    for key, label, fmt in CHECKS:
        if key in checks:
            lines.append(f"| {label} | " + " | ".join(_check_cells(key, checks[key], fmt)) + " |")
    lines += [
        "",
        "Measured values are report.json's `checks` (the same as its `max_scallop_mm`, "
        "`max_gouge_mm`, `collisions`, `axis_limit_violations`), lengths rounded to 4 "
        "decimals.",
        "",
    ]
    return lines


def _spot_lines(report: dict) -> list:
    """Where the worst spots are: point, program line, the program's comment above it."""
    spots = report.get("worst_spots")
    if not spots:
        return []
    lines = [
        "## Where to look",
        "",
        "Points in the part frame (the surface file's coordinates), mm; lines of the program. "
        "A gouge's value is that blade's depth; the checks' maxima include the refined blades "
        "too.",
        "",
        "| What | Value, mm | X | Y | Z | Line | In the program |",
        "|---|---|---|---|---|---|---|",
    ]
    for s in spots:
        p = s.get("point") or [None] * 3
        xyz = ["—" if v is None else _num(v) for v in p]
        value = "—" if s["value"] is None else f"{s['value']:.4f}"
        what = ("**FAIL** " if s["fails"] else "") + s["what"]
        line = "—" if s["line"] is None else str(s["line"])
        lines.append(
            f"| {what} | {value} | {' | '.join(xyz)} | {line} | {s.get('section') or '—'} |"
        )
    return lines + [""]


def _rotary_lines(report: dict) -> list:
    """The large rotary moves in words: how far, where, in what kind of move."""
    moves = report.get("rotary_moves")
    if not moves:
        return []
    lines = ["## Large rotary moves", ""]
    for m in moves:
        kind = "a rapid (G0)" if m["rapid"] else "a feed move (G1)"
        where = f" in “{m['section']}”" if m.get("section") else ""
        lines.append(
            f"- {m['what'][0].upper()}{m['what'][1:]}: {m['axis']} turns {m['turn_deg']:+.3f}° "
            f"({m['from_deg']:.3f}° → {m['to_deg']:.3f}°) at line {m['line']}, "
            f"{kind}{where}"
        )
    lines += [
        "",
        "Every move, links and rapids included, is checked for collisions and axis limits "
        "(the checks above). C counts whole turns (it does not wrap at 360°): a C beyond "
        "±360° is the table wound round more than once, and a long C move turns the table "
        "that far; the comment above a move's line says what the move is for.",
        "",
    ]
    return lines


def _machine_lines(report: dict) -> list:
    """The details' machine section."""
    end = report.get("program_end")
    step = report["max_axis_step"]
    ra, rc = report["max_a_deg_per_mm"], report["max_c_deg_per_mm"]
    lines = [
        "",
        "### Machine",
        "",
        f"- Axis-limit violations: {report['axis_limit_violations']}",
    ]
    for e in report.get("axis_limit_examples", []):
        lines.append(f"  - line {e['line']}: {e['what']}")
    if end and end["code"]:
        lines.append(f"- Program end: {end['code']} at line {end['line']}")
    elif end:
        lines.append(
            f"- Program end: none (no M2/M30/%): the text stops at line {end['line']}, "
            f"spindle {end['spindle']}, coolant {end['coolant']}"
        )
    lines += [
        f"- A range {report['a_range_deg'][0]:.2f}…{report['a_range_deg'][1]:.2f}°, "
        f"C range {report['c_range_deg'][0]:.2f}…{report['c_range_deg'][1]:.2f}°",
        "- Largest step per move: "
        + ", ".join(f"{k} {v['value']:.3f}{'°' if k in 'AC' else ' mm'}" for k, v in step.items()),
        f"- Largest A change per mm of cutting: {ra['value']:.3f} °/mm (line {ra['line']}); "
        f"C: {rc['value']:.3f} °/mm (line {rc['line']})",
        f"- Machining time at the programmed feeds and velocity limits, without accelerations: "
        f"{report['machining_time_min']:.2f} min (feed moves {report['cutting_time_min']:.2f}, "
        f"rapids {report['rapid_time_min']:.2f}); {report['blocks']} blocks, "
        f"{report['feed_length_mm']:.0f} mm of feed moves",
    ]
    return lines


def _motion_lines(motion) -> list:
    """The ``report.md`` section of the post's motion figures (none without them)."""
    if not motion or "cycle_min" not in motion:
        return []
    cycle, travel = motion["cycle_min"], motion["rotary_travel_deg"]
    lines = [
        "",
        "### Motion (the controller's time model)",
        "",
        f"- Cycle {motion['time_min']:.2f} min: cutting {cycle['cutting']:.2f}, links "
        f"{cycle['links']:.2f} (retracts, traverses, approaches), reorientation "
        f"{cycle['reorientation']:.2f} (link moves that turn A or C); link moves "
        f"{motion.get('link_travel_mm', 0.0):.0f} mm of X Y Z travel",
        f"- Rotary travel: A {travel['A']:.0f}°, C {travel['C']:.0f}° "
        f"(cutting: A {travel['A_cutting']:.0f}°, C {travel['C_cutting']:.0f}°)",
    ]
    rate = motion.get("rotary_rate_deg_s")
    if rate:
        lines.append(
            "- Rates the feed asks for while cutting: "
            + "; ".join(
                f"{k} max {v['max']:.1f} °/s, 99th percentile {v['p99']:.1f} °/s "
                f"(limit {v['limit']:.1f} °/s)"
                for k, v in rate.items()
            )
        )
        lines.append(
            f"- Cutting time whose pace A or C sets: {motion['rotary_limited_min']:.2f} min "
            f"({100.0 * motion['rotary_limited_share']:.1f} % of the cutting time)"
        )
    return lines


def _simulation_lines(report: dict, h, tol) -> list:
    """The cut simulation and collision sections of ``report.md``."""
    at = report.get("max_scallop_at") or {}
    where = f" at {at.get('point')} (uv {at.get('uv')})" if at else ""
    lines = [
        "### Cut simulation",
        "",
        f"- Max scallop: {report['max_scallop_mm']:.4f} mm{where} (tolerance h = {h:g} mm); "
        f"99th percentile {report['p99_scallop_mm']:.4f} mm",
        f"- Area left higher than h: {report['uncut_area_pct']:.3f} % of "
        f"{report['surface_area_mm2']:.0f} mm²; blades never touched: {report['uncut_blades']}",
        f"- Max gouge: {report['max_gouge_mm']:.4f} mm (allowed {tol:g} mm); "
        f"blades deeper than that: {report['gouge_points']}",
    ]
    for g in report.get("gouge_examples", []):
        lines.append(
            f"  - {g['depth_mm']:.4f} mm at {g['point']} (uv {g.get('uv')}), "
            f"cut by line {g['line']}"
        )
    lines += [
        f"- Resolution: {report['blades']} blades on a {report['blade_grid'][0]} × "
        f"{report['blade_grid'][1]} grid at {report['blade_spacing_mm']:.4f} mm "
        f"(required for h/10: {report['blade_spacing_required_mm']:.4f} mm; "
        f"{report['fine_blades']} fine blades in {report['refined_patches']} refined patches "
        f"around the extremes), {report['poses']} tool poses at ≤ {report['substep_mm']:.3f} mm",
        "",
        "### Collisions",
        "",
        f"- Collisions: {report['collisions']} (holder vs part; cutter body and holder vs "
        f"obstacles, {report['obstacle_points']} obstacle points; all moves, links and rapids)",
    ]
    for c in report.get("collision_examples", []):
        lines.append(
            f"  - line {c['line']}: {c['tool']} touches the {c['object']} at {c['point']} "
            f"(depth {c['depth_mm']:.3f} mm)"
        )
    return lines


_CSS = """
body { font-family: sans-serif; max-width: 72em; margin: 1em auto; padding: 0 1em;
       color: #111; line-height: 1.4; }
h1 { padding: 0.4em 0.6em; border-radius: 4px; color: #fff; }
h1.safe { background: #1b7f3b; } h1.unsafe { background: #b3261e; }
table { border-collapse: collapse; margin: 0.5em 0; }
th, td { border: 1px solid #bbb; padding: 0.2em 0.5em; text-align: left;
         vertical-align: top; }
th { background: #eee; }
td.pass { background: #d7f0dc; font-weight: bold; }
td.fail { background: #f8d3d0; font-weight: bold; }
code { background: #f3f3f3; padding: 0 0.2em; }
figure { margin: 1em 0; } img { max-width: 100%; border: 1px solid #ccc; }
@media print { h1 { color: #000; background: none !important; border: 2px solid #000; } }
"""


def _inline(text: str) -> str:
    """HTML of one line of `markdown`'s text: escaped, ``**bold**`` and ```code```."""
    out = _html.escape(text, quote=False)
    out = re.sub(r"\*\*(.+?)\*\*", r"<strong>\1</strong>", out)
    return re.sub(r"`([^`]+)`", r"<code>\1</code>", out)


def _html_list(items: list) -> str:
    """``<ul>`` of ``- `` lines, ``  - `` lines nested under the item before them."""
    out, open_inner = ["<ul>"], False
    for k, line in enumerate(items):
        inner = line.startswith("  - ")
        text = _inline(line[4:] if inner else line[2:])
        if inner and not open_inner:
            out.append("<ul>")
            open_inner = True
        elif not inner and open_inner:
            out.append("</ul></li>")
            open_inner = False
        elif not inner and k:
            out.append("</li>")
        out.append(f"<li>{text}</li>" if inner else f"<li>{text}")
    out.append("</ul></li></ul>" if open_inner else "</li></ul>")
    return "\n".join(out)


def _html_table(rows: list) -> str:
    """``<table>`` of ``| … |`` lines: the first the head, a ``|---`` line skipped."""
    cells = [[c.strip() for c in r.strip().strip("|").split("|")] for r in rows]
    out = ["<table>", "<tr>" + "".join(f"<th>{_inline(c)}</th>" for c in cells[0]) + "</tr>"]
    for row in cells[1:]:
        if all(set(c) <= set("-:") and c for c in row):
            continue
        tds = []
        for c in row:
            cls = {"PASS": ' class="pass"', "FAIL": ' class="fail"'}.get(c, "")
            tds.append(f"<td{cls}>{_inline(c)}</td>")
        out.append("<tr>" + "".join(tds) + "</tr>")
    out.append("</table>")
    return "\n".join(out)


_IMAGE = re.compile(r"!\[([^\]]*)\]\(([^)]+)\)")


def html(report: dict, others: dict | None = None) -> str:
    """``report.html``: `markdown`'s text as an HTML page a browser shows.

    The same lines in the same order (headings, lists, tables, paragraphs),
    so every number is the Markdown's; the verdict heading is green or red,
    PASS and FAIL cells too. The pictures are ``<img>`` of the PNG files by
    name, next to the page in the output folder (the folder holds the
    program, its report and its pictures together; the page stays a few kB,
    and a picture redrawn in place shows at once).

    Parameters
    ----------
    report, others : as `markdown`
    """
    lines = markdown(report, others).splitlines()
    title = lines[0].lstrip("# ") if lines else "report"
    body, k = [], 0

    def kind(line):
        if line.startswith("#"):
            return "heading"
        if line.startswith(("- ", "  - ")):
            return "list"
        if line.startswith("|"):
            return "table"
        if _IMAGE.fullmatch(line):
            return "image"
        return "blank" if not line.strip() else "text"

    while k < len(lines):
        line, what = lines[k], kind(lines[k])
        group = [line]
        if what in ("list", "table", "text"):
            while k + 1 < len(lines) and kind(lines[k + 1]) == what:
                k += 1
                group.append(lines[k])
        k += 1
        if what == "heading":
            level = len(line) - len(line.lstrip("#"))
            text = line[level:].strip()
            cls = ""
            if level == 1:
                cls = ' class="unsafe"' if text.startswith("UNSAFE") else ' class="safe"'
            body.append(f"<h{level}{cls}>{_inline(text)}</h{level}>")
        elif what == "list":
            body.append(_html_list(group))
        elif what == "table":
            body.append(_html_table(group))
        elif what == "image":
            alt, src = _IMAGE.fullmatch(line).groups()
            src = _html.escape(src, quote=True)
            body.append(
                f'<figure><img src="{src}" alt="{_html.escape(alt, quote=True)}">'
                f"<figcaption>{_inline(alt)}</figcaption></figure>"
            )
        elif what == "text":
            body.append(f"<p>{_inline(' '.join(group))}</p>")
    return (
        '<!DOCTYPE html>\n<html lang="en">\n<head>\n<meta charset="utf-8">\n'
        f"<title>{_inline(title)}</title>\n<style>{_CSS}</style>\n</head>\n<body>\n"
        + "\n".join(body)
        + "\n</body>\n</html>\n"
    )


def html_name(md_name: str) -> str:
    """The HTML report's file name beside ``md_name`` (``report.md`` → ``report.html``)."""
    return md_name[: -len(".md")] + ".html" if md_name.endswith(".md") else md_name + ".html"


def write_report(folder, report: dict, *, json_name: str, md_name: str, others=None):
    """Write ``report.json``, ``report.md`` and ``report.html`` (`html_name` of
    ``md_name``) atomically; returns the JSON and Markdown paths."""
    folder = Path(folder)
    j = write_json(folder / json_name, report)
    m = write_text(folder / md_name, markdown(report, others))
    write_text(folder / html_name(md_name), html(report, others))
    return j, m
