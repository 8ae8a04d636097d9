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

Floats are rounded to 6 decimals and keys sorted; only the times differ
between two runs of the same job.
"""

from __future__ import annotations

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

    ``motion``: the post's motion figures (`motion_figures`), or None.
    """
    out = dict(verification_report)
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
    """``report.md``: the same content as ``report.json``, for people.

    Parameters
    ----------
    report : the ``report.json`` mapping
    others : {strategy: report} of other strategies' reports of the same job, for
        the Table-1 comparison
    """
    h = report.get("settings", {}).get("scallop")
    tol = report.get("settings", {}).get("gouge_tol")
    verdict = "SAFE" if report.get("safe") else "UNSAFE — program withheld"
    if not report.get("safe") and report.get("program"):
        verdict = f"UNSAFE — written only as {report['program']} (--keep-unsafe)"
    lines = [
        f"# Verification report: {report.get('job')} ({report.get('strategy') or 'program'})",
        "",
        f"**Verdict: {verdict}**",
        "",
    ]
    for p in report.get("problems", []):
        lines.append(f"- {p}")
    if report.get("problems"):
        lines.append("")
    if report.get("simulated", True):
        lines += _simulation_lines(report, h, tol)
    else:
        lines += ["## Cut simulation and collisions", "", f"- Skipped: {report.get('skipped')}"]
    end = report.get("program_end")
    step = report["max_axis_step"]
    ra, rc = report["max_a_deg_per_mm"], report["max_c_deg_per_mm"]
    lines += [
        "",
        "## Machine",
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
        f"- Machining time {report['machining_time_min']:.2f} min (cutting "
        f"{report['cutting_time_min']:.2f}, rapids {report['rapid_time_min']:.2f}); "
        f"{report['blocks']} blocks, {report['feed_length_mm']:.0f} mm of feed moves",
    ]
    lines += _motion_lines(report.get("motion"))
    pm = report.get("path_metrics")
    if pm:
        lines += ["", "## Tool paths", ""]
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
        ]
    if report.get("pictures"):
        lines += ["", "## Pictures", ""]
        lines += [f"![{p}]({p})" for p in report["pictures"]]
    times = report.get("stage_times_s") or {}
    if times:
        lines += ["", "## Stage times (s)", ""]
        lines += [f"- {k}: {v:.2f}" for k, v in times.items()]
    return "\n".join(lines) + "\n"


def _motion_lines(motion) -> list:
    """The ``report.md`` section of the post's motion figures (none without them)."""
    if not motion or "cycle_min" not in motion:
        return []
    cycle, travel = motion["cycle_min"], motion["rotary_travel_deg"]
    lines = [
        "",
        "## Motion (the controller's time model)",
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
        "## Cut simulation",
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
        "## Collisions",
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


def write_report(folder, report: dict, *, json_name: str, md_name: str, others=None):
    """Write ``report.json`` and ``report.md`` atomically; returns both paths."""
    from pathlib import Path

    folder = Path(folder)
    j = write_json(folder / json_name, report)
    m = write_text(folder / md_name, markdown(report, others))
    return j, m
