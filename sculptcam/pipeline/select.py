"""Cutter selection (the paper's "optimal cutter", §3): the largest cutter whose
A-map is non-empty at every sample point."""

from __future__ import annotations

from pathlib import Path

from sculptcam.errors import InputError
from sculptcam.geometry.cutter import Cutter, HolderSegment
from sculptcam.job import finite_float
from sculptcam.yamlsafe import load_yaml, show

#: most cutters a tool list may hold
MAX_TOOLS = 100


def _number(value, file, field, *, minimum=None, positive=False) -> float:
    number = finite_float(value)
    if number is None:
        raise InputError(f"expected a finite number, got {show(value)}", file, field)
    value = number
    if positive and not value > 0:
        raise InputError(f"must be > 0, got {value:g}", file, field)
    if minimum is not None and value < minimum:
        raise InputError(f"must be ≥ {minimum:g}, got {value:g}", file, field)
    return value


def load_tools(path) -> list[tuple[str, Cutter]]:
    """Read a tool list: a YAML list (or ``{tools: [...]}``) of at most `MAX_TOOLS`
    cutters with the fields of a job's ``cutter:`` (radius, corner_radius, length,
    holder) and an optional ``name``.

    Raises
    ------
    InputError naming the file and the field.
    """
    path = Path(path)
    if not path.is_file():
        raise InputError("tool list not found", path)
    data = load_yaml(path)
    if isinstance(data, dict) and set(data) == {"tools"}:
        data = data["tools"]
    if not isinstance(data, list) or not data:
        raise InputError("expected a non-empty list of cutters (or {tools: [...]})", path)
    if len(data) > MAX_TOOLS:
        raise InputError(
            f"{len(data)} cutters, more than the {MAX_TOOLS} a list may have (each costs an A-map)",
            path,
        )
    tools = []
    for i, item in enumerate(data):
        where = f"tools[{i}]"
        if not isinstance(item, dict):
            raise InputError("expected a mapping with radius, corner_radius, length", path, where)
        unknown = set(item) - {"name", "radius", "corner_radius", "length", "holder"}
        if unknown:
            key = sorted(unknown)[0]
            raise InputError(
                "unknown key (allowed: name, radius, corner_radius, length, holder)",
                path,
                f"{where}.{key}",
            )
        for key in ("radius", "corner_radius", "length"):
            if key not in item:
                raise InputError("missing required field", path, f"{where}.{key}")
        radius = _number(item["radius"], path, f"{where}.radius", positive=True)
        corner = _number(item["corner_radius"], path, f"{where}.corner_radius", minimum=0.0)
        if corner > radius:
            raise InputError(
                f"must be ≤ radius ({radius:g}), got {corner:g}", path, f"{where}.corner_radius"
            )
        length = _number(item["length"], path, f"{where}.length", positive=True)
        if length <= corner:
            raise InputError(
                f"must exceed corner_radius ({corner:g}), got {length:g}", path, f"{where}.length"
            )
        holder = []
        raw = item.get("holder") or []
        if not isinstance(raw, list):
            raise InputError("expected a list of {radius, length}", path, f"{where}.holder")
        for h, seg in enumerate(raw):
            hw = f"{where}.holder[{h}]"
            if not isinstance(seg, dict) or set(seg) - {"radius", "length"}:
                raise InputError("expected {radius, length}", path, hw)
            holder.append(
                HolderSegment(
                    _number(seg.get("radius"), path, f"{hw}.radius", positive=True),
                    _number(seg.get("length"), path, f"{hw}.length", positive=True),
                )
            )
        name = item.get("name")
        if name is not None and not isinstance(name, str):
            raise InputError(f"expected a string, got {show(name)}", path, f"{where}.name")
        name = name or f"R{radius:g} r{corner:g} L{length:g}"
        tools.append((str(name), Cutter(radius, corner, length, tuple(holder))))
    return tools


def size_key(cutter: Cutter) -> tuple:
    """Larger first: outer radius, then corner radius, then shorter gauge length."""
    return (-cutter.radius, -cutter.corner_radius, cutter.length)


def select_cutter(job, tools, *, workers: int | None = None, progress=None) -> dict:
    """Evaluate each cutter's A-maps on the job's samples; the largest with none empty wins.

    Returns
    -------
    dict
        ``selected`` (name or None), ``cutter`` (its fields), and ``tools``:
        one entry per cutter, largest first, with ``accessible`` and, for a
        rejected cutter, the inaccessible ``count``, ``regions`` and
        ``bounds`` (`amap.regions.inaccessible_report`).
    """
    from sculptcam.amap.regions import inaccessible_report
    from sculptcam.machine.spec import load_machine
    from sculptcam.pipeline.amap import amap_of, job_inputs
    from sculptcam.pipeline.sample import samples_for
    from sculptcam.pipeline.setup import gc_tool

    samples, _ = samples_for(job, None)
    machine = load_machine(job.machine)
    order = sorted(tools, key=lambda nt: size_key(nt[1]))
    results, selected = [], None
    base = job_inputs(job, samples)
    for name, cutter in order:
        # Obstacle sampling depends on the cutter: redo it for this one.
        from dataclasses import replace

        inputs = job_inputs(replace(job, cutter=cutter), samples) if job.obstacles else base
        tool = gc_tool(replace(job, cutter=cutter))
        amap = amap_of(
            samples,
            # the reach for this cutter's tool length (the machine's limits hold at the
            # gauge line: a longer tool has less Z travel for its tip)
            {
                **inputs,
                "cutter": tool,
                "refine": base["refine"],
                "reach": replace(
                    base["reach"], machine=machine.for_tool(replace(job, cutter=cutter).tool_length)
                ),
            },
            job.amap,
            workers=workers,
            progress=None if progress is None else progress(name),
        )
        report = inaccessible_report(amap, samples)
        entry = {"name": name, "cutter": cutter.as_dict(), "accessible": report["count"] == 0}
        if report["count"]:
            entry.update(count=report["count"], regions=report["regions"], bounds=report["bounds"])
        results.append(entry)
        if selected is None and report["count"] == 0:
            selected = entry
    return {
        "selected": None if selected is None else selected["name"],
        "cutter": None if selected is None else selected["cutter"],
        "points": samples.m,
        "tools": results,
    }
