"""The faces of a CAD file, STEP or IGES, by one interface.

`load_cad_face` and `count_cad_faces` dispatch on the file's suffix to
`sculptcam.geometry.io_step` (``.step``, ``.stp``) or
`sculptcam.geometry.io_iges` (``.igs``, ``.iges``); `list_faces` gives the
rows that ``sculptcam faces`` prints.
"""

from __future__ import annotations

from pathlib import Path

from sculptcam.errors import InputError
from sculptcam.geometry.faces import CadFace, measure

STEP_SUFFIXES = (".step", ".stp")
IGES_SUFFIXES = (".igs", ".iges")


def _kind(path: Path) -> str:
    suffix = path.suffix.lower()
    if suffix in STEP_SUFFIXES:
        return "step"
    if suffix in IGES_SUFFIXES:
        return "iges"
    raise InputError(
        f"not a CAD file: expected .step, .stp, .igs or .iges, got {path.suffix or 'no suffix'!r}",
        path,
        "(file)",
    )


def count_cad_faces(path) -> int:
    """Number of faces in a STEP or IGES file."""
    path = Path(path)
    if _kind(path) == "step":
        from sculptcam.geometry.io_step import count_step_faces

        return count_step_faces(path)
    from sculptcam.geometry.io_iges import count_iges_faces

    return count_iges_faces(path)


def load_cad_face(path, index: int) -> CadFace:
    """Face ``index`` of a STEP or IGES file with its trim loops."""
    path = Path(path)
    if _kind(path) == "step":
        from sculptcam.geometry.io_step import load_step_face

        return load_step_face(path, index)
    from sculptcam.geometry.io_iges import load_iges_face

    return load_iges_face(path, index)


def _box(bbox) -> list[list[float]]:
    return [[round(float(x), 6) + 0.0 for x in corner] for corner in bbox]  # no -0


def list_faces(path) -> list[dict]:
    """One row per face: what a job needs to pick one.

    Every row has ``index``, ``kind``, ``area`` (mm²), ``bbox`` (min and max
    corners, mm), ``loops``, ``trimmed``, ``conversion_error`` (mm) and
    ``normal_error`` (rad). The area is the face's own surface integrated inside
    its loops (`faces.measure`; OpenCascade's default integration is off by up
    to 1e-5 of it on the sample). STEP rows add ``reversed``, ``name`` and
    ``colour``, with OpenCascade's box; IGES rows add ``entity`` (the directory
    sequence number) and ``surface_index`` (the base surface's index among the
    file's entity-128 surfaces, what ``surface.index`` takes), with the box of
    `faces.measure`. An IGES face whose
    base surface cannot be read has ``kind`` its type, ``error`` the reason and
    no measures.
    """
    path = Path(path)
    rows = []
    if _kind(path) == "step":
        from sculptcam.geometry.io_step import count_step_faces, face_info, load_step_face

        for i in range(count_step_faces(path)):
            info = face_info(path, i)
            face = load_step_face(path, i)
            rows.append({
                "index": i,
                "kind": info.kind,
                "area": round(measure(face)[0], 6),
                "bbox": _box(info.bbox),
                "loops": info.loops,
                "trimmed": face.trimmed,
                "conversion_error": face.conversion_error,
                "normal_error": face.normal_error,
                "reversed": info.reversed,
                "name": info.name,
                "colour": None if info.colour is None else list(info.colour),
            })  # fmt: skip
        return rows
    from sculptcam.geometry.io_iges import count_iges_faces, iges_face_entity, load_iges_face

    for i in range(count_iges_faces(path)):
        seq, surface_index, kind = iges_face_entity(path, i)
        row = {"index": i, "kind": kind, "entity": seq, "surface_index": surface_index}
        try:
            face = load_iges_face(path, i)
        except InputError as exc:
            rows.append({**row, "error": exc.problem})
            continue
        area, bbox = measure(face)
        rows.append({
            **row,
            "area": round(area, 6),
            "bbox": _box(bbox),
            "loops": len(face.loops),
            "trimmed": face.trimmed,
            "conversion_error": 0.0,
            "normal_error": 0.0,
        })  # fmt: skip
    return rows
