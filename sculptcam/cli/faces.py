"""`sculptcam faces`: the faces of a STEP or IGES file, so that a job can pick one."""

from __future__ import annotations

import click

from sculptcam.cli.options import echo_json, json_option


def _number(x: float) -> str:
    return f"{x:.6g}"


def _row_text(row: dict) -> str:
    if "error" in row:
        return f"{row['index']:>5}  {row['kind']:<10}  not read: {row['error']}"
    lo, hi = row["bbox"]
    box = f"[{', '.join(map(_number, lo))}] .. [{', '.join(map(_number, hi))}]"
    extra = []
    if row.get("surface_index") is not None:
        extra.append(f"index {row['surface_index']}")
    if row.get("reversed"):
        extra.append("reversed")
    if row["kind"] != "bspline":
        extra.append(f"converted ±{row['conversion_error']:.2g} mm")
    if row.get("name"):
        extra.append(f"name {row['name']!r}")
    if row.get("colour"):
        extra.append("colour " + ",".join(f"{c:.3g}" for c in row["colour"]))
    trimmed = "trimmed" if row["trimmed"] else "untrimmed"
    return (
        f"{row['index']:>5}  {row['kind']:<10}  {row['area']:>12.3f}  {row['loops']:>5}  "
        f"{trimmed:<9}  {box}{'  ' + '; '.join(extra) if extra else ''}"
    )


@click.command("faces")
@click.argument("cad_file", metavar="FILE", type=click.Path(dir_okay=False, path_type=str))
@json_option
def command(cad_file, as_json):
    """List the faces of a STEP (.step, .stp) or IGES (.igs, .iges) file.

    Each face: its index (what a job's surface.face takes for a STEP file), its
    surface type, area (mm²), bounding box (mm), number of trim loops, whether
    it is trimmed (only an untrimmed face can be machined today), and where
    present the conversion error of its NURBS form, its STEP name and colour,
    or the entity-128 index of an IGES face's surface (what surface.index
    takes). With --json, one object with the file and a list of rows.

    Example: sculptcam faces samples/step_face/part.step
    """
    from pathlib import Path

    from sculptcam.errors import InputError
    from sculptcam.geometry.cad import list_faces

    path = Path(cad_file)
    if not path.is_file():
        raise InputError("file not found", path, "(file)")
    rows = list_faces(path)
    if as_json:
        echo_json({"file": str(path), "count": len(rows), "faces": rows})
        return
    click.echo(f"{path.name}: {len(rows)} face{'s' if len(rows) != 1 else ''}")
    click.echo(f"{'face':>5}  {'kind':<10}  {'area mm²':>12}  {'loops':>5}  {'trim':<9}  box (mm)")
    for row in rows:
        click.echo(_row_text(row))


COMMAND = command
