"""Job files: YAML → validated, frozen dataclasses with paths resolved.

Every field is documented in the README (the one place the job format is
described). Unknown keys are an error: they are usually typos. Every error is an
`InputError` naming the job file and the dotted field.
"""

from __future__ import annotations

import hashlib
import importlib.resources
import json
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from sculptcam.errors import InputError
from sculptcam.geometry.check_surfaces import (
    DEFAULT_TOLERANCE,
    IGES_SUFFIXES,
    REST,
    STEP_SUFFIXES,
    CheckSurfaces,
)
from sculptcam.geometry.cutter import Cutter, HolderSegment
from sculptcam.postproc.options import ProgramSettings
from sculptcam.yamlsafe import describe, kind, load_yaml, show

STRATEGIES = ("amap", "isoplanar")
NORMAL_POLICIES = ("auto", "keep", "flip")
DIALECTS = ("linuxcnc",)
COOLANTS = ("flood", "mist", "off")
POSTURES = ("rule", "smooth")


@dataclass(frozen=True)
class SurfaceSpec:
    """Which surface to machine and how.

    file : resolved path of the surface file (.yaml/.json/.igs/.iges/.step/.stp)
    index : which entity-128 surface of an IGES file (file order), which
        surface of a multi-surface YAML/JSON file (0 for a single one), or which
        face of a STEP file (the same number as ``face``)
    normal : 'auto' | 'keep' | 'flip'
    domain : ((u0, u1), (v0, v1)) normalised sub-rectangle of [0, 1]²
    face : the STEP face (``surface.face``; `sculptcam faces` numbers them), or None
    """

    file: Path
    index: int = 0
    normal: str = "auto"
    domain: tuple[tuple[float, float], tuple[float, float]] = ((0.0, 1.0), (0.0, 1.0))
    face: int | None = None


@dataclass(frozen=True)
class Tolerances:
    """profile : τ, chord (step-forward) deviation outward (material left), mm;
    inward : how far a chord may pass below the surface (convex stretches), mm;
    scallop : h, the most material left anywhere, mm;
    outward : how far the written tool may stand off the surface between two
    written points (the chords over concave stretches), mm; None means
    min(τ, h / 5). The strips between passes are planned for h − outward, so
    scallop plus stand-off stays within h."""

    profile: float = 0.1
    scallop: float = 0.1
    inward: float = 0.002
    outward: float | None = None

    @property
    def outward_resolved(self) -> float:
        """The written chords' outward bound, mm (``outward`` or its default)."""
        if self.outward is not None:
            return float(self.outward)
        return min(float(self.profile), float(self.scallop) / 5.0)


@dataclass(frozen=True)
class Sampling:
    """Sample grid size over surface.domain: u × v points."""

    u: int = 201
    v: int = 201


@dataclass(frozen=True)
class AmapSettings:
    """theta_bins : k; lambda_step : degrees; max_tilt : degrees from the normal;
    holder_clearance : mm, the gap global collision (GC) keeps between the holder
    (and the spindle above it) and everything else."""

    theta_bins: int = 72
    lambda_step: float = 1.0
    max_tilt: float = 90.0
    holder_clearance: float = 1.0


@dataclass(frozen=True)
class ComputeSettings:
    """memory_limit_gb : GiB, the most memory the job's arrays may need
    (`memory_estimate`); a larger job is refused when it is read."""

    memory_limit_gb: float = 8.0


@dataclass(frozen=True)
class PathSettings:
    """postures : how the paths stage chooses the written postures: ``rule`` (§4.1,
    point by point) or ``smooth`` (each pass's postures together, docs/toolpaths.md)."""

    postures: str = "rule"


@dataclass(frozen=True)
class PostSettings(ProgramSettings):
    """Post-processor settings: the `ProgramSettings` the program carries out
    as stated (tcp, feed, spindle, tool, clearance, coolant, part_origin) and
    these, which the pipeline resolves against the rest of the job.

    dialect : the output dialect ('linuxcnc').
    linearize_tol : mm; None means min(tolerances.profile / 10, tolerances.inward).
    tool_length : mm, the tool table's length of the tool (spindle gauge line to
        tip); None means the cutter's length plus its holder stack
        (``Cutter.total_length``). Machine limits at the gauge line hold for the
        tip's Z plus this length.

    ``part_origin`` None is 'auto' (centre the part's bounding box on the C axis,
    lowest point on the table), else (x, y, z) of the part origin in the table
    frame at A = C = 0, mm.
    """

    dialect: str = "linuxcnc"
    linearize_tol: float | None = None
    tool_length: float | None = None


@dataclass(frozen=True)
class Job:
    """A validated job. Paths are absolute."""

    name: str
    path: Path
    surface: SurfaceSpec
    cutter: Cutter
    obstacles: tuple[Path | CheckSurfaces, ...] = ()  # mesh files, CAD faces
    tolerances: Tolerances = field(default_factory=Tolerances)
    sampling: Sampling = field(default_factory=Sampling)
    amap: AmapSettings = field(default_factory=AmapSettings)
    strategy: str = "amap"
    machine: Path = Path()
    post: PostSettings = field(default_factory=PostSettings)
    output: Path = Path()
    compute: ComputeSettings = field(default_factory=ComputeSettings)
    paths: PathSettings = field(default_factory=PathSettings)
    raw: dict = field(default_factory=dict, repr=False, compare=False)

    @property
    def linearize_tol(self) -> float:
        """The effective linearisation tolerance, mm."""
        if self.post.linearize_tol is not None:
            return self.post.linearize_tol
        # a joint move may stray to either side: no further than the inward tolerance
        return min(self.tolerances.profile / 10.0, self.tolerances.inward)

    @property
    def tool_length(self) -> float:
        """The tool length (spindle gauge line to tip, mm): ``post.tool_length`` or
        the cutter and its holder stack."""
        if self.post.tool_length is not None:
            return self.post.tool_length
        return self.cutter.total_length


# ---------------------------------------------------------------------------
# Field readers: each raises InputError(problem, file, field).


class _Reader:
    """Reads typed fields out of one mapping, naming the job file and field path."""

    def __init__(self, data: Any, file: Path, prefix: str):
        self.file = file
        self.prefix = prefix
        if not isinstance(data, dict):
            raise InputError(f"expected a mapping, got {_kind(data)}", file, prefix or None)
        self.data = data

    def name(self, key: str) -> str:
        return f"{self.prefix}.{key}" if self.prefix else key

    def error(self, key: str, problem: str) -> InputError:
        return InputError(problem, self.file, self.name(key))

    def reject_unknown(self, allowed: tuple[str, ...]) -> None:
        for key in self.data:
            if key not in allowed:
                hint = ", ".join(allowed)
                raise InputError(f"unknown key (allowed: {hint})", self.file, self.name(str(key)))

    def has(self, key: str) -> bool:
        return key in self.data and self.data[key] is not None

    def get(self, key: str, default: Any = None, required: bool = False) -> Any:
        if key not in self.data or self.data[key] is None:
            if required:
                raise self.error(key, "missing required field")
            return default
        return self.data[key]

    def number(self, key, default=None, *, required=False, minimum=None, positive=False):
        value = self.get(key, default, required)
        if value is None:
            return None
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise self.error(key, f"expected a number, got {describe(value)}")
        if finite_float(value) is None:
            raise self.error(key, f"expected a finite number, got {show(value)}")
        value = float(value)
        if positive and not value > 0:
            raise self.error(key, f"must be > 0, got {value:g}")
        if minimum is not None and value < minimum:
            raise self.error(key, f"must be ≥ {minimum:g}, got {value:g}")
        return value

    def integer(self, key, default=None, *, minimum=None):
        value = self.get(key, default)
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.error(key, f"expected an integer, got {describe(value)}")
        if minimum is not None and value < minimum:
            raise self.error(key, f"must be ≥ {minimum}, got {show(value)}")
        return value

    def boolean(self, key, default):
        value = self.get(key, default)
        if not isinstance(value, bool):
            raise self.error(key, f"expected true or false, got {describe(value)}")
        return value

    def choice(self, key, options, default):
        value = self.get(key, default)
        if value not in options:
            raise self.error(key, f"expected one of {', '.join(options)}, got {show(value)}")
        return value

    def string(self, key, default=None, *, required=False):
        value = self.get(key, default, required)
        if value is not None and not isinstance(value, str):
            raise self.error(key, f"expected a string, got {describe(value)}")
        return value

    def sub(self, key) -> _Reader:
        return _Reader(self.get(key, {}), self.file, self.name(key))

    def existing_file(self, key, value=None) -> Path:
        raw = self.string(key, required=True) if value is None else value
        if "\0" in raw or not raw:
            raise self.error(key, f"expected a file name, got {show(raw)}")
        path = (self.file.parent / raw).resolve()
        if not path.is_file():
            raise self.error(key, f"file not found: {raw} (looked at {path})")
        return path


def finite_float(value: Any) -> float | None:
    """``value`` as a float if it is a finite real number (not a boolean), else None
    (an integer beyond the float range is not finite)."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        return None
    try:
        value = float(value)
    except OverflowError:
        return None
    return value if math.isfinite(value) else None


def _kind(value: Any) -> str:
    return kind(value)


#: a machine name: letters, digits, '_', '-' and inner dots (a file stem under configs/machines/)
_MACHINE_NAME = re.compile(r"[A-Za-z0-9_-][A-Za-z0-9._-]*")
MACHINE_SUFFIXES = (".yaml", ".yml")


def machine_path(name: str, job_file: Path, field_name: str = "machine") -> Path:
    """Resolve ``machine``: a bare name is a shipped machine file, anything else a path.

    A bare name (no ``/`` and no ``.yaml``/``.yml`` suffix: ``xyzac-trt``) is
    looked up only under the shipped ``configs/machines/`` (package data
    ``sculptcam.configs``). A path (``./my.yaml``, ``machines/big.yaml``,
    ``/abs/m.yml``; relative to the job file) must name a ``.yaml``/``.yml``
    file, so no other file is read as a machine.

    Raises
    ------
    InputError
        Naming the job file and ``field_name``: an unknown name (with the known
        ones), a path without the suffix, a missing file.
    """
    if "\0" in name:
        raise InputError(
            "expected a machine name or path, got a NUL character", job_file, field_name
        )
    if name.endswith(MACHINE_SUFFIXES) or "/" in name:
        if not name.endswith(MACHINE_SUFFIXES):
            raise InputError(
                f"a machine file must end in .yaml or .yml, got {show(name)} (a name without '/' "
                "is a machine under configs/machines/)",
                job_file,
                field_name,
            )
        path = (job_file.parent / name).resolve()
        if not path.is_file():
            raise InputError(
                f"machine file not found: {name} (looked at {path})", job_file, field_name
            )
        return path
    folder = importlib.resources.files("sculptcam.configs").joinpath("machines")
    known = sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".yaml"))
    if not _MACHINE_NAME.fullmatch(name) or name not in known:
        raise InputError(
            f"unknown machine {show(name)} (known: {', '.join(known) or 'none'}; or give a path "
            "to a .yaml file)",
            job_file,
            field_name,
        )
    return Path(str(folder.joinpath(f"{name}.yaml")))


def _range01(r: _Reader, key: str) -> tuple[float, float]:
    value = r.get(key, [0.0, 1.0])
    if (
        not isinstance(value, list)
        or len(value) != 2
        or any(finite_float(x) is None for x in value)
    ):
        raise r.error(key, f"expected [start, end] with two numbers, got {show(value)}")
    a, b = finite_float(value[0]), finite_float(value[1])
    if not (0.0 <= a < b <= 1.0):
        raise r.error(key, f"expected 0 ≤ start < end ≤ 1 (normalised), got [{a:g}, {b:g}]")
    return (a, b)


def _read_surface(r: _Reader) -> SurfaceSpec:
    s = r.sub("surface")
    s.reject_unknown(("file", "index", "face", "faces", "normal", "domain"))
    path = s.existing_file("file")
    step = path.suffix.lower() in (".step", ".stp")
    if s.has("faces"):
        raise s.error(
            "faces",
            "machining several faces as one region is not implemented; name one face by "
            "surface.face",
        )
    if step:
        if s.has("index"):
            raise s.error("index", "a STEP file's faces are picked by surface.face, not index")
        if not s.has("face"):
            raise s.error("face", "missing required field for a STEP file (`sculptcam faces "
                          "FILE` lists its faces)")  # fmt: skip
        face = s.integer("face", minimum=0)
        index = face
    else:
        if s.has("face"):
            raise s.error(
                "face",
                "surface.face picks a face of a STEP file (.step, .stp); an IGES surface is "
                "picked by surface.index (`sculptcam faces FILE` gives each IGES face's "
                "entity-128 index)",
            )
        face = None
        index = s.integer("index", 0, minimum=0)
    normal = s.choice("normal", NORMAL_POLICIES, "auto")
    d = s.sub("domain")
    d.reject_unknown(("u", "v"))
    return SurfaceSpec(path, index, normal, (_range01(d, "u"), _range01(d, "v")), face)


def _read_obstacles(r: _Reader, surface: SurfaceSpec) -> list[Path | CheckSurfaces]:
    """``obstacles``: mesh files, and faces of STEP/IGES files (`_read_check_surfaces`)."""
    raw = r.get("obstacles", [])
    if not isinstance(raw, list):
        raise r.error("obstacles", f"expected a list of mesh files, got {_kind(raw)}")
    obstacles = []
    for i, item in enumerate(raw):
        if isinstance(item, dict):
            entry = _Reader(item, r.file, f"obstacles[{i}]")
            obstacles.append(_read_check_surfaces(entry, surface))
            continue
        if not isinstance(item, str):
            raise r.error(
                f"obstacles[{i}]",
                f"expected a mesh file name or {{file: CAD file, faces: ...}}, got {_kind(item)}",
            )
        obstacles.append(r.existing_file(f"obstacles[{i}]", item))
    return obstacles


def _read_check_surfaces(c: _Reader, surface: SurfaceSpec) -> CheckSurfaces:
    """One ``obstacles[i]: {file, faces, tolerance}`` entry: faces of a STEP or IGES file.

    ``faces: rest`` is every face but the machined one(s) when the job's surface is
    in the same file (a STEP face, or the IGES faces standing on ``surface.index``);
    indices out of range are found when the file is read (`check_surfaces`)."""
    c.reject_unknown(("file", "faces", "tolerance"))
    path = c.existing_file("file")
    suffix = path.suffix.lower()
    if suffix not in STEP_SUFFIXES + IGES_SUFFIXES:
        raise c.error(
            "file",
            f"check surfaces come from a STEP or IGES file (.step, .stp, .igs, .iges), got "
            f"{suffix or 'no suffix'!r}; a mesh is named by its file alone (obstacles: [x.stl])",
        )
    faces = c.get("faces", required=True)
    if faces == REST:
        selection = REST
    elif (
        isinstance(faces, list)
        and faces
        and all(isinstance(x, int) and not isinstance(x, bool) and x >= 0 for x in faces)
    ):
        twice = next((x for k, x in enumerate(faces) if x in faces[:k]), None)
        if twice is not None:
            raise c.error("faces", f"face {twice} is listed twice")
        selection = tuple(faces)
    else:
        raise c.error(
            "faces",
            f"expected rest or a non-empty list of face indices (integers ≥ 0, as "
            f"`sculptcam faces` lists them), got {describe(faces)}",
        )
    tolerance = c.number("tolerance", DEFAULT_TOLERANCE, positive=True)
    machined = None
    if path == surface.file:
        machined = surface.face if suffix in STEP_SUFFIXES else surface.index
    return CheckSurfaces(path, selection, tolerance, machined, c.file, c.prefix)


def _read_cutter(r: _Reader) -> Cutter:
    c = r.sub("cutter")
    c.reject_unknown(("radius", "corner_radius", "length", "holder"))
    radius = c.number("radius", required=True, positive=True)
    corner = c.number("corner_radius", required=True, minimum=0.0)
    if corner > radius:
        raise c.error("corner_radius", f"must be ≤ radius ({radius:g}), got {corner:g}")
    length = c.number("length", required=True, positive=True)
    if length <= corner:
        raise c.error("length", f"must exceed corner_radius ({corner:g}), got {length:g}")
    holder_raw = c.get("holder", [])
    if not isinstance(holder_raw, list):
        raise c.error("holder", f"expected a list of {{radius, length}}, got {_kind(holder_raw)}")
    holder = []
    for i, seg in enumerate(holder_raw):
        h = _Reader(seg, r.file, c.name(f"holder[{i}]"))
        h.reject_unknown(("radius", "length"))
        holder.append(
            HolderSegment(
                h.number("radius", required=True, positive=True),
                h.number("length", required=True, positive=True),
            )
        )
    return Cutter(radius, corner, length, tuple(holder))


def _read_post(r: _Reader) -> PostSettings:
    p = r.sub("post")
    p.reject_unknown(
        (
            "dialect",
            "tcp",
            "feed",
            "spindle",
            "tool",
            "clearance",
            "coolant",
            "part_origin",
            "linearize_tol",
            "tool_length",
        )
    )
    origin = p.get("part_origin", "auto")
    if origin == "auto":
        part_origin = None
    elif (
        isinstance(origin, list)
        and len(origin) == 3
        and all(finite_float(x) is not None for x in origin)
    ):
        part_origin = tuple(finite_float(x) for x in origin)
    else:
        raise p.error(
            "part_origin",
            f"expected auto or [x, y, z] of finite numbers in mm, got {show(origin)}",
        )
    return PostSettings(
        dialect=p.choice("dialect", DIALECTS, "linuxcnc"),
        tcp=p.boolean("tcp", False),
        feed=p.number("feed", 2000.0, positive=True),
        spindle=p.number("spindle", 12000.0, positive=True),
        tool=p.integer("tool", 1, minimum=1),
        clearance=p.number("clearance", 20.0, positive=True),
        coolant=p.choice("coolant", COOLANTS, "flood"),
        part_origin=part_origin,
        linearize_tol=p.number("linearize_tol", None, positive=True),
        tool_length=p.number("tool_length", None, positive=True),
    )


TOP_KEYS = (
    "name",
    "surface",
    "obstacles",
    "cutter",
    "tolerances",
    "sampling",
    "amap",
    "strategy",
    "machine",
    "post",
    "output",
    "compute",
    "paths",
)

#: memory a job needs, bytes: per sample point (samples, frames, the refine grid, the
#: planner's per-point arrays), per point and θ bin (λ bounds, posture field), and per
#: A-map cell (point × θ bin × λ step: the feasibility mask, its packed and unpacked
#: copies, the planner's usable cells); measured on `sculptcam run` (`memory_estimate`)
BYTES_PER_POINT = 4096
BYTES_PER_BIN = 64
BYTES_PER_CELL = 16
GIB = 2**30


def lambda_count(lambda_step: float, max_tilt: float) -> int:
    """How many tilts the A-map's λ grid has (`amap.limits.lambda_grid`, not built)."""
    steps = min(max_tilt, 90.0) / lambda_step
    return int(math.floor(steps + 1e-9)) + 1 if steps < 1e18 else 10**18


def memory_estimate(sampling: Sampling, amap: AmapSettings) -> int:
    """Bytes the job's largest arrays need: sample points × (per point + θ bins ×
    (per bin + λ steps × per cell)), with the constants above."""
    m = sampling.u * sampling.v
    n = lambda_count(amap.lambda_step, amap.max_tilt)
    return m * (BYTES_PER_POINT + amap.theta_bins * (BYTES_PER_BIN + n * BYTES_PER_CELL))


def _size(nbytes: float) -> str:
    if nbytes >= 2**40 * 1e6:
        return f"10^{math.log10(nbytes) - 12 * math.log10(2):.0f} TiB"
    for unit, scale in (("TiB", 2**40), ("GiB", GIB), ("MiB", 2**20)):
        if nbytes >= scale:
            return f"{nbytes / scale:.3g} {unit}"
    return f"{nbytes / 2**20:.2g} MiB"


def _check_memory(r: _Reader, sampling: Sampling, amap: AmapSettings, limit_gb: float) -> None:
    """InputError naming the field furthest above its default when the job would need
    more than ``limit_gb`` GiB (`memory_estimate`)."""
    need = memory_estimate(sampling, amap)
    if need <= limit_gb * GIB:
        return
    n = lambda_count(amap.lambda_step, amap.max_tilt)
    default = Sampling(), AmapSettings()
    # logarithms: an integer field may be far beyond the float range
    growth = {
        "sampling": math.log(sampling.u)
        + math.log(sampling.v)
        - math.log(default[0].u * default[0].v),
        "amap.theta_bins": math.log(amap.theta_bins) - math.log(default[1].theta_bins),
        "amap.lambda_step": math.log(n)
        - math.log(lambda_count(default[1].lambda_step, default[1].max_tilt)),
    }
    culprit = max(growth, key=growth.get)
    raise InputError(
        f"sampling {show(sampling.u)} × {show(sampling.v)} with {show(amap.theta_bins)} "
        f"θ bins × {show(n)} λ steps "
        f"needs ~{_size(need)} for the samples, the A-map and the plans, above the "
        f"{limit_gb:g} GiB limit (compute.memory_limit_gb)",
        r.file,
        culprit,
    )


def load_job(path) -> Job:
    """Read and validate a job file.

    Raises
    ------
    InputError
        Naming the file and field, for any malformed or missing input.
    """
    path = Path(path).resolve()
    if not path.is_file():
        raise InputError("job file not found", path)
    data = load_yaml(path)
    r = _Reader(data, path, "")
    r.reject_unknown(TOP_KEYS)

    name = r.string("name", path.stem.removesuffix(".job") or "job")
    surface = _read_surface(r)

    obstacles = _read_obstacles(r, surface)

    cutter = _read_cutter(r)

    t = r.sub("tolerances")
    t.reject_unknown(("profile", "scallop", "inward", "outward"))
    tolerances = Tolerances(
        t.number("profile", 0.1, positive=True),
        t.number("scallop", 0.1, positive=True),
        t.number("inward", 0.002, positive=True),
        t.number("outward", None, positive=True),
    )
    if tolerances.outward_resolved >= tolerances.scallop:
        raise t.error(
            "outward",
            f"must be less than tolerances.scallop ({tolerances.scallop:g}): the strips "
            "between passes are planned for scallop − outward",
        )

    s = r.sub("sampling")
    s.reject_unknown(("u", "v"))
    sampling = Sampling(s.integer("u", 201, minimum=3), s.integer("v", 201, minimum=3))

    a = r.sub("amap")
    a.reject_unknown(("theta_bins", "lambda_step", "max_tilt", "holder_clearance"))
    amap = AmapSettings(
        theta_bins=a.integer("theta_bins", 72, minimum=4),
        lambda_step=a.number("lambda_step", 1.0, positive=True),
        max_tilt=a.number("max_tilt", 90.0, positive=True),
        holder_clearance=a.number("holder_clearance", 1.0, minimum=0.0),
    )
    if amap.max_tilt > 180.0:
        raise a.error("max_tilt", f"must be ≤ 180 degrees, got {amap.max_tilt:g}")
    if amap.lambda_step > amap.max_tilt:
        raise a.error(
            "lambda_step", f"must be ≤ max_tilt ({amap.max_tilt:g}), got {amap.lambda_step:g}"
        )

    c = r.sub("compute")
    c.reject_unknown(("memory_limit_gb",))
    compute = ComputeSettings(c.number("memory_limit_gb", 8.0, positive=True))
    _check_memory(r, sampling, amap, compute.memory_limit_gb)

    strategy = r.choice("strategy", STRATEGIES, "amap")
    ps = r.sub("paths")
    ps.reject_unknown(("postures",))
    paths = PathSettings(ps.choice("postures", POSTURES, "rule"))
    machine = machine_path(r.string("machine", "xyzac-trt"), path)
    post = _read_post(r)
    if post.tool_length is not None and post.tool_length < cutter.total_length - 1e-9:
        raise r.sub("post").error(
            "tool_length",
            f"must be ≥ the cutter's length plus its holder stack ({cutter.total_length:g} mm; "
            f"the spindle starts where the holder ends), got {post.tool_length:g}",
        )
    output_raw = r.string("output", f"out/{name}")
    if "\0" in output_raw or not output_raw.strip():
        raise r.error("output", f"expected a folder name, got {show(output_raw)}")
    output = (path.parent / output_raw).resolve()

    return Job(
        name=name,
        path=path,
        surface=surface,
        cutter=cutter,
        obstacles=tuple(obstacles),
        tolerances=tolerances,
        sampling=sampling,
        amap=amap,
        strategy=strategy,
        machine=machine,
        post=post,
        output=output,
        compute=compute,
        paths=paths,
        raw=data,
    )


def file_digest(path: Path) -> str:
    """sha256 of a file's bytes, hex (of a `CheckSurfaces` obstacle: of its file and
    selection, `CheckSurfaces.digest`)."""
    if isinstance(path, CheckSurfaces):
        return path.digest()
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def digest(*parts: Any) -> str:
    """sha256 of a canonical JSON rendering of ``parts``, hex (16 chars)."""
    text = json.dumps(parts, sort_keys=True, default=str, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]
