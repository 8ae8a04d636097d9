"""LinuxCNC in the loop: headless xyzac-trt configuration, program slicing, log analysis.

Reusable parts of ``benchmarks/bench_linuxcnc.py`` (and of a future slow pytest
test). No sculptcam imports: the machine file is read with pyyaml and the
posted program is parsed here.

Do not add an ``__init__.py`` to this folder: as a regular package named
``linuxcnc`` it would shadow LinuxCNC's own ``linuxcnc`` Python module for any
code that puts ``benchmarks/`` on ``sys.path``. Import it as ``lcnc`` with
``benchmarks/linuxcnc`` on the path.

Frames and conventions (LinuxCNC ``xyzac-trt-kins``, this build, see
``src/emc/kinematics/trtfuncs.c``): ``r`` = rot_point, ``d = (0, y_offset,
z_offset)``, part = table frame at A = C = 0, ``W`` = part origin in the table
frame (the program's ``(PART_ORIGIN X.. Y.. Z..)`` comment).

- joints of the tip (tool length 0): ``J = r + d + Rx(A) (Rz(C) (p - r) - d)``
- tip from joints: ``p = r + Rz(-C) (Rx(-A) (J - r - d) + d)``
- tool axis (tip to spindle), part frame: ``v = (sin A sin C, sin A cos C, cos A)``
- the controller's joints are the gauge line: ``J_ctrl = J_tip + (0, 0, L)`` with
  L the active tool length offset, in identity *and* in TCP mode (the kins
  module adds ``tool-offset`` to ``z-offset``, and the sample HAL nets
  ``motion.tooloffset.z`` to ``xyzac-trt-kins.tool-offset``).
"""

from __future__ import annotations

import json
import os
import re
import shutil
import signal
import subprocess
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

SAMPLE_DIR = Path(
    "/usr/share/doc/linuxcnc/examples/sample-configs/sim/axis/vismach/5axis/table-rotary-tilting"
)
SAMPLE_INI = SAMPLE_DIR / "xyzac-trt.ini"
HERE = Path(__file__).resolve().parent
DISPLAY_PY = HERE / "display.py"
SYSTEM_PYTHON = "/usr/bin/python3"  # the Debian python that has `linuxcnc` and `hal`
LOCKFILE = Path("/tmp/linuxcnc.lock")
AXES = "XYZAC"

# Used when the sample INI is not installed (values of the 2.9 sample).
SAMPLE_FALLBACK = {
    "AXIS_ACCEL": {"X": 300.0, "Y": 300.0, "Z": 300.0, "A": 300.0, "C": 300.0},
    "TRAJ": {
        "DEFAULT_LINEAR_VELOCITY": 20.0,
        "MAX_LINEAR_VELOCITY": 35.0,
        "MAX_LINEAR_ACCELERATION": 400.0,
        "DEFAULT_LINEAR_ACCELERATION": 300.0,
    },
    "SERVO_PERIOD": 1000000,
    "TASK_CYCLE_TIME": 0.010,
}


# ----------------------------------------------------------------------------
# machine file and sample INI
# ----------------------------------------------------------------------------


def load_machine(path: str | os.PathLike) -> dict:
    """The machine YAML as a dict (pyyaml; no sculptcam import)."""
    import yaml

    with open(path) as f:
        m = yaml.safe_load(f)
    if m.get("kinematics") != "xyzac-trt":
        raise ValueError(f"{path}: kinematics {m.get('kinematics')!r}, expected 'xyzac-trt'")
    for ax in AXES:
        if ax not in m.get("axes", {}):
            raise ValueError(f"{path}: axes.{ax} missing")
        if m["axes"][ax].get("direction", 1) != 1:
            raise ValueError(
                f"{path}: axes.{ax}.direction {m['axes'][ax]['direction']}: only +1 (this "
                "LinuxCNC build's convention) is supported by the benchmark"
            )
    return m


def read_ini(path: str | os.PathLike) -> dict[str, dict[str, list[str]]]:
    """A tiny INI reader keeping repeated keys (LinuxCNC style): {section: {key: [values]}}."""
    out: dict[str, dict[str, list[str]]] = {}
    sec = None
    for raw in Path(path).read_text().splitlines():
        line = raw.strip()
        if not line or line.startswith(("#", ";")):
            continue
        if line.startswith("[") and line.endswith("]"):
            sec = line[1:-1]
            out.setdefault(sec, {})
            continue
        if sec is None or "=" not in line:
            continue
        k, v = line.split("=", 1)
        out[sec].setdefault(k.strip(), []).append(v.strip())
    return out


def sample_settings(sample_ini: Path = SAMPLE_INI) -> dict:
    """Accelerations, TRAJ velocities and periods of the sample INI (or its known values)."""
    if not sample_ini.exists():
        return dict(SAMPLE_FALLBACK, source="built-in copy of the 2.9 sample values")
    ini = read_ini(sample_ini)
    acc = {ax: float(ini[f"AXIS_{ax}"]["MAX_ACCELERATION"][0]) for ax in AXES}
    traj = {k: float(ini["TRAJ"][k][0]) for k in SAMPLE_FALLBACK["TRAJ"]}
    return {
        "AXIS_ACCEL": acc,
        "TRAJ": traj,
        "SERVO_PERIOD": int(ini["EMCMOT"]["SERVO_PERIOD"][0]),
        "TASK_CYCLE_TIME": float(ini["TASK"]["CYCLE_TIME"][0]),
        "source": str(sample_ini),
    }


# ----------------------------------------------------------------------------
# configuration writer
# ----------------------------------------------------------------------------

REMAP_SUB = """;M{code} by remap (copied from the LinuxCNC sample remap_subs/{code}remap.ngc):
; kinstype=={kt} ({what}); sparm=identityfirst
o<{code}remap>sub
  #<kinstype> = {kt}
  #<SWITCHKINS_PIN> = 3  ; motion.analog-out-03 -> motion.switchkins-type
o1 if [exists [#<_hal[motion.switchkins-type]>]]
o1 else
     (debug,M{code}:Missing [RS274NGC]HAL_PIN_VARS=1)
     (debug,STOP)
     M2
o1 endif
   M68  E#<SWITCHKINS_PIN> Q#<kinstype> ; set kinstype value
   M66  E0 L0                           ; force synch
o2 if [[#<_task> EQ 1] AND [#<_hal[motion.switchkins-type]> NE #<kinstype>]]
     (debug,M{code}: Wrong motion.switchkins-type)
     (debug,or missing hal net to analog-out-0x)
     (debug,STOP)
     M2
o2 else
o2 endif
o<{code}remap>endsub
"""


@dataclass
class Config:
    """A written configuration; ``settings`` says where every number came from."""

    workdir: Path
    ini: Path
    tool_table: Path
    display: Path
    settings: dict = field(default_factory=dict)


def write_config(
    workdir: str | os.PathLike,
    machine: dict,
    tool_length: float,
    tool_diameter: float = 0.0,
    tool_number: int = 1,
    servo_period_ns: int | None = None,
    accel_scale: float = 1.0,
) -> Config:
    """Write a headless xyzac-trt configuration into ``workdir``.

    INI modelled on the LinuxCNC sample ``xyzac-trt.ini`` (switchkins with
    ``sparm=identityfirst``: type 0 identity = M429, type 1 xyzac-trt = M428),
    ``HALFILE = LIB:basic_sim.tcl -no_use_hal_manualtoolchange``, the machine
    file's limits and velocities (mm/min, deg/min -> units/s), the sample's
    accelerations (unless the machine file has ``acceleration`` keys, units/s^2),
    the pivots as ``setp xyzac-trt-kins.*`` and a servo-time clock
    (``integ`` named ``bench-clock``, ``out`` = seconds of servo time).
    """
    wd = Path(workdir).resolve()
    wd.mkdir(parents=True, exist_ok=True)
    sample = sample_settings()
    subs = wd / "remap_subs"
    subs.mkdir(exist_ok=True)
    for code, kt, what in (("428", 1, "xyzac-trt TCP"), ("429", 0, "identity")):
        src = SAMPLE_DIR / "remap_subs" / f"{code}remap.ngc"
        dst = subs / f"{code}remap.ngc"
        if src.exists():
            shutil.copy(src, dst)
        else:
            dst.write_text(REMAP_SUB.format(code=code, kt=kt, what=what))

    tbl = wd / "tool.tbl"
    tbl.write_text(
        f"T{tool_number} P{tool_number} Z{tool_length:.6f} D{tool_diameter:.6f} ;benchmark tool\n"
    )
    var = wd / "sim.var"
    var.write_text("")

    display = wd / "display.sh"
    display.write_text(f'#!/bin/sh\nexec {SYSTEM_PYTHON} -u "{DISPLAY_PY}" "$@"\n')
    display.chmod(0o755)

    axes_out = {}
    for ax in AXES:
        a = machine["axes"][ax]
        vel = max(float(a["feed_velocity"]), float(a.get("rapid_velocity", a["feed_velocity"])))
        acc = a.get("acceleration")
        axes_out[ax] = {
            "min": float(a["min"]),
            "max": float(a["max"]),
            "max_velocity": vel / 60.0,
            "max_acceleration": accel_scale
            * (float(acc) if acc is not None else sample["AXIS_ACCEL"][ax]),
            "acceleration_source": "machine file" if acc is not None else sample["source"],
        }
    piv = machine.get("pivot", {})
    rot = [float(v) for v in piv.get("rot_point", [0, 0, 0])]
    yoff = float(piv.get("y_offset", 0.0))
    zoff = float(piv.get("z_offset", 0.0))
    period = int(servo_period_ns or sample["SERVO_PERIOD"])
    traj = dict(sample["TRAJ"])
    for k in ("MAX_LINEAR_ACCELERATION", "DEFAULT_LINEAR_ACCELERATION"):
        traj[k] *= accel_scale
    # keep TRAJ's linear velocity at least the fastest linear axis
    lin_max = max(axes_out[a]["max_velocity"] for a in "XYZ")
    traj["MAX_LINEAR_VELOCITY"] = max(traj["MAX_LINEAR_VELOCITY"], lin_max)
    traj["DEFAULT_LINEAR_VELOCITY"] = min(traj["DEFAULT_LINEAR_VELOCITY"], lin_max)

    L = []
    L += ["[EMC]", "VERSION = 1.1", "MACHINE = sculptcam-bench-xyzac-trt", "DEBUG = 0", ""]
    L += [
        "[DISPLAY]",
        f"DISPLAY = {display}",
        f"PROGRAM_PREFIX = {wd}",
        "POSITION_OFFSET = RELATIVE",
        "POSITION_FEEDBACK = ACTUAL",
        "",
    ]
    L += [
        "[RS274NGC]",
        f"SUBROUTINE_PATH = {subs}",
        "HAL_PIN_VARS = 1",
        "REMAP = M428  modalgroup=10  ngc=428remap",
        "REMAP = M429  modalgroup=10  ngc=429remap",
        f"PARAMETER_FILE = {var}",
        "",
    ]
    L += ["[KINS]", "KINEMATICS = xyzac-trt-kins sparm=identityfirst", "JOINTS = 5", ""]
    L += [
        "[HAL]",
        "HALFILE = LIB:basic_sim.tcl -no_use_hal_manualtoolchange",
        "HALCMD = net :kinstype-select <= motion.analog-out-03 => motion.switchkins-type",
        "HALCMD = net :tool-offset motion.tooloffset.z => xyzac-trt-kins.tool-offset",
        f"HALCMD = setp xyzac-trt-kins.x-rot-point {rot[0]}",
        f"HALCMD = setp xyzac-trt-kins.y-rot-point {rot[1]}",
        f"HALCMD = setp xyzac-trt-kins.z-rot-point {rot[2]}",
        f"HALCMD = setp xyzac-trt-kins.y-offset {yoff}",
        f"HALCMD = setp xyzac-trt-kins.z-offset {zoff}",
        "HALCMD = loadrt integ names=bench-clock",
        "HALCMD = addf bench-clock servo-thread",
        "HALCMD = setp bench-clock.in 1.0",
        "",
    ]
    L += [
        "[TRAJ]",
        "COORDINATES = XYZAC",
        "LINEAR_UNITS = mm",
        "ANGULAR_UNITS = deg",
        *(f"{k} = {v:g}" for k, v in traj.items()),
        "",
    ]
    L += ["[EMCMOT]", "EMCMOT = motmod", f"SERVO_PERIOD = {period}", "COMM_TIMEOUT = 1", ""]
    L += ["[TASK]", "TASK = milltask", f"CYCLE_TIME = {sample['TASK_CYCLE_TIME']:g}", ""]
    L += ["[EMCIO]", "EMCIO = io", "CYCLE_TIME = 0.100", f"TOOL_TABLE = {tbl}", ""]
    for ax in AXES:
        a = axes_out[ax]
        L += [
            f"[AXIS_{ax}]",
            f"MIN_LIMIT = {a['min']:g}",
            f"MAX_LIMIT = {a['max']:g}",
            f"MAX_VELOCITY = {a['max_velocity']:g}",
            f"MAX_ACCELERATION = {a['max_acceleration']:g}",
            "",
        ]
    for j, ax in enumerate(AXES):
        a = axes_out[ax]
        L += [
            f"[JOINT_{j}]",
            f"TYPE = {'LINEAR' if ax in 'XYZ' else 'ANGULAR'}",
            "HOME = 0",
            f"MIN_LIMIT = {a['min']:g}",
            f"MAX_LIMIT = {a['max']:g}",
            f"MAX_VELOCITY = {a['max_velocity']:g}",
            f"MAX_ACCELERATION = {a['max_acceleration']:g}",
            "HOME_SEARCH_VEL = 0",
            "HOME_SEQUENCE = 0",
            "",
        ]
    ini = wd / "xyzac-trt.ini"
    ini.write_text("\n".join(L))
    settings = {
        "axes": axes_out,
        "traj": traj,
        "servo_period_ns": period,
        "task_cycle_time_s": sample["TASK_CYCLE_TIME"],
        "pivot": {"rot_point": rot, "y_offset": yoff, "z_offset": zoff},
        "tool": {"number": tool_number, "length": tool_length, "diameter": tool_diameter},
        "sample": sample["source"],
        "accel_scale": accel_scale,
    }
    return Config(workdir=wd, ini=ini, tool_table=tbl, display=display, settings=settings)


# ----------------------------------------------------------------------------
# running LinuxCNC
# ----------------------------------------------------------------------------


def environment(
    fifo_dir: Path, home: Path, log_path: Path, program: Path, timeout: float, poll: float = 0.005
) -> dict:
    """The environment LinuxCNC needs headless, as root in a container (see README.md)."""
    env = dict(os.environ)
    env.pop("DISPLAY", None)  # no X: the linuxcnc script then never tries Tk dialogs
    env.pop("WAYLAND_DISPLAY", None)
    try:
        import pwd

        uid = pwd.getpwnam("nobody").pw_uid
    except (ImportError, KeyError):
        uid = 65534
    if os.getuid() == 0:
        env["RTAPI_UID"] = str(uid)  # rtapi_app refuses to run as root without it
    env["RTAPI_FIFO_PATH"] = str(fifo_dir / "rtapi_fifo")
    env["HOME"] = str(home)  # linuxcnc copies its debug/print logs to $HOME on error
    env["LCNC_BENCH_LOG"] = str(log_path)
    env["LCNC_BENCH_PROGRAM"] = str(program)
    env["LCNC_BENCH_TIMEOUT"] = str(timeout)
    env["LCNC_BENCH_POLL"] = str(poll)
    env["PATH"] = "/usr/bin:/bin:/usr/sbin:/sbin:" + env.get("PATH", "")
    return env


def _procs_with_env(key: str, value: str) -> list[int]:
    """PIDs whose environment has key=value (our run's unique RTAPI_FIFO_PATH)."""
    needle = f"{key}={value}".encode()
    pids = []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit() or int(d.name) == os.getpid():
            continue
        try:
            envb = (d / "environ").read_bytes()
        except OSError:
            continue
        if needle in envb.split(b"\0"):
            pids.append(int(d.name))
    return pids


def cleanup_run(fifo_path: str, log=print) -> list[int]:
    """Kill every process of our run (found by its unique RTAPI_FIFO_PATH), then halrun -U.

    rtapi_app calls setsid(), so it leaves the linuxcnc script's process
    group; killing the group alone would leave it (and the HAL shared memory)
    behind.
    """
    killed = []
    for sig in (signal.SIGTERM, signal.SIGKILL):
        pids = _procs_with_env("RTAPI_FIFO_PATH", fifo_path)
        if not pids:
            break
        for pid in pids:
            try:
                os.kill(pid, sig)
                killed.append(pid)
            except ProcessLookupError:
                pass
        time.sleep(1.0)
    if killed:
        env = dict(os.environ, RTAPI_FIFO_PATH=fifo_path)
        if os.getuid() == 0:
            env.setdefault("RTAPI_UID", "65534")
        # halrun -U: unload everything and stop realtime (cleans HAL/RTAPI shared memory)
        subprocess.run(["halrun", "-U"], env=env, capture_output=True, timeout=60)
        log(f"cleanup: killed {sorted(set(killed))} and ran halrun -U")
    return sorted(set(killed))


@dataclass
class RunResult:
    returncode: int | None
    timed_out: bool
    wall_s: float
    log_path: Path
    stdout: str
    stderr: str
    killed: list[int]
    records: list[dict]


def run_linuxcnc(
    cfg: Config,
    program: Path,
    timeout: float = 600.0,
    keep: bool = False,
    log=print,
    lock_wait: float = 120.0,
    poll: float = 0.005,
) -> RunResult:
    """Run ``linuxcnc INI`` headless with our display; returns the parsed display log.

    The display (display.py) aborts and exits at ``timeout``; this function
    kills the whole run at ``timeout + 60`` s (process group, then every
    process with our RTAPI_FIFO_PATH, then ``halrun -U``).
    """
    t_lock = time.monotonic()
    while LOCKFILE.exists():
        if time.monotonic() - t_lock > lock_wait:
            raise RuntimeError(
                f"{LOCKFILE} exists: another LinuxCNC is running (only one per machine: HAL "
                "shared memory has a fixed key); not starting (linuxcnc would kill it)"
            )
        time.sleep(2.0)
    fifo_dir = Path(tempfile.mkdtemp(prefix="lcnc_fifo_"))
    fifo_dir.chmod(0o1777)  # rtapi_app binds the socket as the unprivileged RTAPI_UID
    log_path = cfg.workdir / "display.jsonl"
    env = environment(fifo_dir, cfg.workdir, log_path, Path(program).resolve(), timeout, poll)
    t0 = time.monotonic()
    proc = subprocess.Popen(
        ["linuxcnc", str(cfg.ini)],
        cwd=cfg.workdir,
        env=env,
        stdin=subprocess.DEVNULL,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        start_new_session=True,
        text=True,
    )
    timed_out = False
    try:
        out, err = proc.communicate(timeout=timeout + 60.0)
    except subprocess.TimeoutExpired:
        timed_out = True
        log(f"linuxcnc: hard timeout after {timeout + 60:.0f} s, killing the process group")
        for sig in (signal.SIGTERM, signal.SIGKILL):
            try:
                os.killpg(proc.pid, sig)
            except ProcessLookupError:
                break
            try:
                proc.wait(timeout=25)
                break
            except subprocess.TimeoutExpired:
                continue
        out, err = proc.communicate()
    wall = time.monotonic() - t0
    killed = cleanup_run(env["RTAPI_FIFO_PATH"], log=log)
    if killed and LOCKFILE.exists():
        LOCKFILE.unlink(missing_ok=True)  # ours: we only start when no lock exists
    # the linuxcnc script sends its own output to mktemp files when stdin is not a tty
    extra = ""
    for name in ("linuxcnc_debug.txt", "linuxcnc_print.txt"):
        p = cfg.workdir / name
        if p.exists():
            extra += f"\n--- {name}\n" + p.read_text(errors="replace")
    shutil.rmtree(fifo_dir, ignore_errors=True)  # only the (gone) socket; `keep` keeps workdir
    return RunResult(
        returncode=proc.returncode,
        timed_out=timed_out,
        wall_s=wall,
        log_path=log_path,
        stdout=out,
        stderr=err + extra,
        killed=killed,
        records=read_log(log_path),
    )


def read_log(path: Path) -> list[dict]:
    """The display's JSON-lines log (a truncated last line is dropped)."""
    recs = []
    if not Path(path).exists():
        return recs
    for line in Path(path).read_text().splitlines():
        try:
            recs.append(json.loads(line))
        except json.JSONDecodeError:
            pass
    return recs


# ----------------------------------------------------------------------------
# kinematics
# ----------------------------------------------------------------------------


def _rx(a):
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(a), np.zeros_like(a)
    return np.stack(
        [np.stack([o, z, z], -1), np.stack([z, c, -s], -1), np.stack([z, s, c], -1)], -2
    )


def _rz(c_):
    c, s = np.cos(c_), np.sin(c_)
    o, z = np.ones_like(c_), np.zeros_like(c_)
    return np.stack(
        [np.stack([c, -s, z], -1), np.stack([s, c, z], -1), np.stack([z, z, o], -1)], -2
    )


def tip_from_joints(joints, rot_point, y_offset, z_offset):
    """Tool tip in the table frame from tip joints.

    joints : (n, 5) float, X Y Z mm and A C deg, of the *tip* (tool length removed)
    returns : (n, 3) float, mm, table frame at A = C = 0
    """
    J = np.atleast_2d(np.asarray(joints, float))
    r = np.asarray(rot_point, float)
    d = np.array([0.0, y_offset, z_offset])
    a = np.radians(J[:, 3])
    c = np.radians(J[:, 4])
    q = np.einsum("nij,nj->ni", _rx(-a), J[:, :3] - r - d) + d
    return r + np.einsum("nij,nj->ni", _rz(-c), q)


def joints_from_tip(p, a_deg, c_deg, rot_point, y_offset, z_offset):
    """Tip joints XYZ (mm) for table-frame tips p (n, 3) at angles A, C (deg)."""
    p = np.atleast_2d(np.asarray(p, float))
    r = np.asarray(rot_point, float)
    d = np.array([0.0, y_offset, z_offset])
    a = np.radians(np.broadcast_to(a_deg, p.shape[:1]))
    c = np.radians(np.broadcast_to(c_deg, p.shape[:1]))
    q = np.einsum("nij,nj->ni", _rz(c), p - r) - d
    return r + d + np.einsum("nij,nj->ni", _rx(a), q)


def tool_axis(a_deg, c_deg):
    """Tool axis (tip to spindle), unit, part frame: (sin A sin C, sin A cos C, cos A)."""
    a = np.radians(np.asarray(a_deg, float))
    c = np.radians(np.asarray(c_deg, float))
    return np.stack([np.sin(a) * np.sin(c), np.sin(a) * np.cos(c), np.cos(a)], -1)


# ----------------------------------------------------------------------------
# G-code parsing (the posted program: G0/G1, G93/G94, M428/M429, G10 L2 P1, G43)
# ----------------------------------------------------------------------------

_WORD = re.compile(r"([A-Z])\s*([-+]?\d*\.?\d+)")
_COMMENT = re.compile(r"\([^)]*\)|;.*$")


@dataclass
class Block:
    line: int  # 1-based line number in the file (what LinuxCNC reports)
    motion: int  # 0 rapid, 1 feed
    tcp: bool  # under M428
    inverse_time: bool  # G93
    start: np.ndarray  # (5,) program XYZAC before the block
    end: np.ndarray  # (5,) program XYZAC after the block
    feed: float | None


@dataclass
class Program:
    path: Path
    lines: list[str]
    blocks: list[Block]
    part_origin: np.ndarray  # W (3,), table frame
    g54: np.ndarray  # (5,) from G10 L2 P1 (last one before the first motion)
    first_motion_line: int
    end_line: int | None  # line of M2/M30
    safe_z: float | None  # first G0 Z under M429 (the program's clearance height)
    time_comments: list[str]
    tool_number: int | None
    has_g43: bool
    blend_tolerance: float | None = 0.0  # first G64 P (0: G64 without P), None: G61/G61.1


def _strip(line: str) -> str:
    return _COMMENT.sub("", line).upper().strip()


def _pivot(machine: dict | None) -> tuple:
    piv = (machine or {}).get("pivot", {})
    return (
        [float(v) for v in piv.get("rot_point", [0, 0, 0])],
        float(piv.get("y_offset", 0.0)),
        float(piv.get("z_offset", 0.0)),
    )


def parse_program(path: str | os.PathLike, machine: dict | None = None) -> Program:
    """Parse the posted program into motion blocks with their modal state.

    Positions are program coordinates; ``machine`` (the pivots) converts the
    current position at M428 / M429 as the controller does (same joints).
    The start of the first motion assumes the machine homed at joint zero.
    """
    path = Path(path)
    lines = path.read_text().splitlines()
    W = np.zeros(3)
    g54 = np.zeros(5)
    pos = np.zeros(5)  # program coordinates after homing at machine zero (G54 applied below)
    have_pos = np.zeros(5, bool)
    motion, tcp, inv, feed = 0, False, False, None
    blocks: list[Block] = []
    first_motion = None
    end_line = None
    safe_z = None
    times = []
    tool = None
    g43 = False
    blend: float | None = 0.0
    mode_seen = False
    for i, raw in enumerate(lines, start=1):
        m = re.search(r"\(PART_ORIGIN\s+X\s*([-\d.]+)\s+Y\s*([-\d.]+)\s+Z\s*([-\d.]+)\)", raw)
        if m:
            W = np.array([float(m.group(k)) for k in (1, 2, 3)])
        for c in re.findall(r"\(([^)]*)\)", raw):
            if re.search(r"(?<!inverse-)\btime\b|\bmin\b|minutes", c, re.I):
                times.append(f"line {i}: ({c})")
        s = _strip(raw)
        if not s or s == "%":
            continue
        words = [(w, float(v)) for w, v in _WORD.findall(s)]
        gs = [v for w, v in words if w == "G"]
        ms = [v for w, v in words if w == "M"]
        if 10 in gs and any(w == "L" and v == 2 for w, v in words):
            vals = {w: v for w, v in words if w in AXES}
            if first_motion is None:
                for k, ax in enumerate(AXES):
                    if ax in vals:
                        g54[k] = vals[ax]
            continue
        if 43 in gs:
            g43 = True
        if not mode_seen and any(g in gs for g in (61, 61.1, 64)):
            mode_seen = True
            pw = [v for w, v in words if w == "P"]
            blend = (pw[-1] if pw else 0.0) if 64 in gs else None
        for w, v in words:
            if w == "T":
                tool = int(v)
        if (428 in ms and not tcp) or (429 in ms and tcp):
            # the remap's M66 re-reads the position: same joints, other coordinates
            piv = _pivot(machine)
            if 428 in ms:
                p_table = tip_from_joints((pos + g54)[None], *piv)[0]
                pos = np.r_[p_table - g54[:3], pos[3:]]
            else:
                J = joints_from_tip(pos[:3] + g54[:3], pos[3] + g54[3], pos[4] + g54[4], *piv)
                pos = np.r_[J[0] - g54[:3], pos[3:]]
            tcp = 428 in ms
        if 93 in gs:
            inv = True
        if 94 in gs:
            inv = False
        if 0 in gs:
            motion = 0
        if 1 in gs:
            motion = 1
        if 2 in ms or 30 in ms:
            end_line = i
        fw = [v for w, v in words if w == "F"]
        if fw:
            feed = fw[-1]
        ax_words = {w: v for w, v in words if w in AXES}
        if ax_words and not any(g in gs for g in (10, 53, 92, 28, 30)):
            if first_motion is None:
                first_motion = i
                # machine homed at joint 0 with tool length L: the program position
                # there is -g54 (XY, AC) - L in Z; only relative use matters below
                pos = -g54.copy()
            start = pos.copy()
            for k, ax in enumerate(AXES):
                if ax in ax_words:
                    pos[k] = ax_words[ax]
                    have_pos[k] = True
            if motion == 0 and not tcp and safe_z is None and "Z" in ax_words:
                safe_z = ax_words["Z"]
            blocks.append(Block(i, motion, tcp, inv, start, pos.copy(), feed if motion else None))
    return Program(
        path=path,
        lines=lines,
        blocks=blocks,
        part_origin=W,
        g54=g54,
        first_motion_line=first_motion or len(lines),
        end_line=end_line,
        safe_z=safe_z,
        time_comments=times,
        tool_number=tool,
        has_g43=g43,
        blend_tolerance=blend,
    )


def pass_starts(prog: Program) -> list[int]:
    """Line numbers of the ``(pass N ...)`` comments."""
    return [i for i, s in enumerate(prog.lines, start=1) if re.match(r"\s*\(pass\s+\d+", s)]


def nominal_time(blocks: list[Block], machine: dict) -> dict:
    """The program's own time (feeds as written; rapids at rapid_velocity; no accelerations).

    G93: 1/F minutes per block. G94: tip length / F (TCP) or XYZ length / F.
    G0: the slowest axis at its rapid_velocity (joint space; approximate under TCP).
    """
    rap = np.array([float(machine["axes"][a].get("rapid_velocity", 1.0)) for a in AXES])
    feed_min = rapid_min = 0.0
    for b in blocks:
        dj = np.abs(b.end - b.start)
        if b.motion == 0:
            rapid_min += float(np.max(dj / rap))
        elif b.inverse_time:
            feed_min += 1.0 / b.feed if b.feed else 0.0
        else:
            length = float(np.linalg.norm(dj[:3]))
            if length < 1e-7:
                length = float(np.linalg.norm(dj[3:]))
            feed_min += length / b.feed if b.feed else 0.0
    return {
        "feed_s": feed_min * 60,
        "rapid_s": rapid_min * 60,
        "total_s": (feed_min + rapid_min) * 60,
    }


# ----------------------------------------------------------------------------
# slicing
# ----------------------------------------------------------------------------


def _fmt(v: float, dec: int = 4) -> str:
    s = f"{v:.{dec}f}".rstrip("0").rstrip(".")
    return "0" if s in ("-0", "") else s


def slice_program(prog: Program, a: int, b: int, machine: dict, out: Path) -> dict:
    """Write a program of the header, a safe entry, lines a..b and a safe footer.

    The header is every line before the first motion (units, M429, G10 L2 P1,
    G54, T M6, G43, spindle, coolant). The entry moves like the post's own
    safe start, under M429 in G94: up to the program's clearance Z, A and C of
    the state before line a, then XY, then (identity) down to Z, or (TCP)
    M428 and a G0 to the tip. Then the modal state before line a is restored
    (G93 / G94, F). The footer retracts (identity: G0 to clearance Z; TCP: 10 mm
    along the tool axis, M429, clearance Z) and ends with M5 M9 G94 M2.
    Returns a map of the slice's line numbers to the original's.
    """
    if not (1 <= a <= b <= len(prog.lines)):
        raise ValueError(f"--lines {a}:{b}: expected 1 <= A <= B <= {len(prog.lines)}")
    before = [bl for bl in prog.blocks if bl.line < a]
    inside = [bl for bl in prog.blocks if a <= bl.line <= b]
    if not inside:
        raise ValueError(f"--lines {a}:{b}: no motion in the slice")
    piv = machine.get("pivot", {})
    rot = piv.get("rot_point", [0, 0, 0])
    dy, dz = float(piv.get("y_offset", 0)), float(piv.get("z_offset", 0))
    # modal state before a
    tcp = inv = False
    feed = None
    for i in range(prog.first_motion_line, a):
        s = _strip(prog.lines[i - 1])
        words = [(w, float(v)) for w, v in _WORD.findall(s)]
        gs = [v for w, v in words if w == "G"]
        ms = [v for w, v in words if w == "M"]
        tcp = True if 428 in ms else (False if 429 in ms else tcp)
        inv = True if 93 in gs else (False if 94 in gs else inv)
        for w, v in words:
            if w == "F":
                feed = v
    pos = before[-1].end if before else inside[0].start
    safe_z = prog.safe_z if prog.safe_z is not None else 100.0
    head = prog.lines[: min(a, prog.first_motion_line) - 1]
    while head and head[-1].strip().startswith("(") and a > prog.first_motion_line:
        head = head[:-1]  # the first pass's comments belong to the first pass
    if head and head[0].strip() == "%":
        head = head[1:]
    L = ["%", f"(sculptcam bench_linuxcnc slice: {prog.path.name} lines {a}-{b})"]
    L += [h for h in head if h.strip() != "%"]
    if not before:
        L.append("(slice starts before the first motion: the program's own safe start follows)")
    else:
        L += ["(slice entry: clearance Z, A C, X Y, as the post's safe start)", "G94 M429"]
        L.append(f"G0 Z{_fmt(safe_z)}")
        L.append(f"G0 A{_fmt(pos[3])} C{_fmt(pos[4])}")
    if not before:
        pass
    elif not tcp:
        L.append(f"G0 X{_fmt(pos[0])} Y{_fmt(pos[1])}")
        L.append(f"G0 Z{_fmt(pos[2])}")
    else:
        # program (M429) coords = tip joints - G54, tip in the table frame = tip + G54
        p_table = pos[:3] + prog.g54[:3]
        J = joints_from_tip(p_table, pos[3], pos[4], rot, dy, dz)[0] - prog.g54[:3]
        L.append(f"G0 X{_fmt(J[0])} Y{_fmt(J[1])}")
        v = tool_axis(pos[3], pos[4])
        up = pos[:3] + 10.0 * v
        L.append("M428")
        L.append(f"G0 X{_fmt(up[0])} Y{_fmt(up[1])} Z{_fmt(up[2])} A{_fmt(pos[3])} C{_fmt(pos[4])}")
        L.append(f"G0 X{_fmt(pos[0])} Y{_fmt(pos[1])} Z{_fmt(pos[2])}")
    if not before:
        pass
    elif inv:
        L.append("G93")
    elif feed is not None:
        L.append(f"F{_fmt(feed, 3)}")
    L.append(f"(slice: original lines {a}-{b})")
    first_new = len(L) + 1
    line_map = {}
    for i in range(a, b + 1):
        t = prog.lines[i - 1]
        if _strip(t) in ("%",) or re.search(r"\bM0*(2|30)\b", _strip(t)):
            continue
        line_map[len(L) + 1] = i
        L.append(t)
    last = inside[-1]
    end = last.end
    L.append("(slice footer: retract, stop)")
    if last.tcp:
        v = tool_axis(end[3], end[4])
        up = end[:3] + 10.0 * v
        L.append("G94")
        L.append(f"G0 X{_fmt(up[0])} Y{_fmt(up[1])} Z{_fmt(up[2])}")
        L.append("M429")
    else:
        L.append("G94")
    L.append(f"G0 Z{_fmt(safe_z)}")
    L += ["M5", "M9", "M2", "%"]
    out.write_text("\n".join(L) + "\n")
    return {"first_slice_line": first_new, "line_map": line_map}


# ----------------------------------------------------------------------------
# log analysis
# ----------------------------------------------------------------------------


def _pct(x: np.ndarray) -> dict:
    if x.size == 0:
        return {"n": 0, "p50": None, "p99": None, "max": None}
    return {
        "n": int(x.size),
        "p50": float(np.percentile(x, 50)),
        "p99": float(np.percentile(x, 99)),
        "max": float(np.max(x)),
    }


def commanded_path(prog: Program, machine: dict, feed_only: bool = True):
    """Commanded tips (part frame) and A, C at the ends of the program's blocks.

    Returns a list of polylines, each (tips (k, 3), ac (k, 2), lines (k,)):
    consecutive feed blocks join into one polyline; identity blocks are joints
    (tip = FK(program + G54) - W); TCP blocks are tips in the work frame
    (program + G54 - W, with G54 = W in the posted TCP program).
    """
    piv = machine.get("pivot", {})
    rot = piv.get("rot_point", [0, 0, 0])
    dy, dz = float(piv.get("y_offset", 0)), float(piv.get("z_offset", 0))
    W = prog.part_origin
    polys = []
    cur: list[tuple[np.ndarray, np.ndarray, int]] = []

    def tip(q, tcp):
        if tcp:
            return q[:3] + prog.g54[:3] - W
        J = q + prog.g54
        return tip_from_joints(J[None], rot, dy, dz)[0] - W

    for bl in prog.blocks:
        if feed_only and bl.motion == 0:
            if len(cur) > 1:
                polys.append(cur)
            cur = []
            continue
        if not cur:
            cur.append((tip(bl.start, bl.tcp), bl.start[3:] + prog.g54[3:], bl.line))
        cur.append((tip(bl.end, bl.tcp), bl.end[3:] + prog.g54[3:], bl.line))
    if len(cur) > 1:
        polys.append(cur)
    out = []
    for p in polys:
        out.append(
            (
                np.array([q[0] for q in p]),
                np.array([q[1] for q in p]),
                np.array([q[2] for q in p]),
            )
        )
    return out


def nearest_on_polylines(points: np.ndarray, polys, spacing: float = 0.25):
    """Distance from each point to the nearest commanded segment, and A C interpolated there.

    points : (n, 3) float, part frame. Exact point-segment distances on the
    candidate segments found through a KD-tree (scipy) or brute force.
    Returns dist (n,), ac (n, 2), seg_line (n,) (the block's line number).
    """
    P0, P1, AC0, AC1, LN = [], [], [], [], []
    for tips, ac, lines in polys:
        P0.append(tips[:-1])
        P1.append(tips[1:])
        AC0.append(ac[:-1])
        AC1.append(ac[1:])
        LN.append(lines[1:])
    P0, P1 = np.concatenate(P0), np.concatenate(P1)
    AC0, AC1, LN = np.concatenate(AC0), np.concatenate(AC1), np.concatenate(LN)
    n = len(points)
    best = np.full(n, np.inf)
    best_seg = np.zeros(n, int)
    best_t = np.zeros(n)

    def exact(pi, si):
        d = P1[si] - P0[si]
        dd = np.einsum("ij,ij->i", d, d)
        t = np.where(
            dd > 0, np.einsum("ij,ij->i", points[pi] - P0[si], d) / np.where(dd > 0, dd, 1), 0
        )
        t = np.clip(t, 0, 1)
        q = P0[si] + t[:, None] * d
        return np.linalg.norm(points[pi] - q, axis=1), t

    try:
        from scipy.spatial import cKDTree
    except ImportError:
        cKDTree = None
    if cKDTree is not None and len(P0) > 2000:
        best_seg, best_t, best = nearest_segments(points, P0, P1, spacing)
    else:
        chunk = max(1, 2_000_000 // max(1, len(P0)))
        for s in range(0, n, chunk):
            pi = np.arange(s, min(n, s + chunk))
            PI = np.repeat(pi, len(P0))
            SI = np.tile(np.arange(len(P0)), len(pi))
            dist, t = exact(PI, SI)
            dist = dist.reshape(len(pi), len(P0))
            t = t.reshape(len(pi), len(P0))
            j = np.argmin(dist, axis=1)
            best[pi] = dist[np.arange(len(pi)), j]
            best_seg[pi] = j
            best_t[pi] = t[np.arange(len(pi)), j]
    ac = AC0[best_seg] + best_t[:, None] * (AC1[best_seg] - AC0[best_seg])
    return best, ac, LN[best_seg]


def _segments(polys):
    P0 = np.concatenate([t[:-1] for t, _, _ in polys])
    P1 = np.concatenate([t[1:] for t, _, _ in polys])
    AC0 = np.concatenate([a[:-1] for _, a, _ in polys])
    AC1 = np.concatenate([a[1:] for _, a, _ in polys])
    LN = np.concatenate([ln[1:] for _, _, ln in polys])
    return P0, P1, AC0, AC1, LN


def nearest_local(points, lines, polys, window: int = 3):
    """As ``nearest_on_polylines`` but only among the segments within ``window`` blocks
    of the block being executed (``stat.motion_line``): where the path doubles back
    (reversals), the global nearest point can lie on the other branch, with another
    tool axis.
    """
    P0, P1, AC0, AC1, LN = _segments(polys)
    order = {int(ln): i for i, ln in enumerate(LN)}
    idx = np.array([order.get(int(ln), -1) for ln in lines])
    ok = idx >= 0
    best = np.full(len(points), np.inf)
    bseg = np.zeros(len(points), int)
    bt = np.zeros(len(points))
    for off in range(-window, window + 1):
        si = np.clip(idx + off, 0, len(P0) - 1)
        d = P1[si] - P0[si]
        dd = np.einsum("ij,ij->i", d, d)
        t = np.einsum("ij,ij->i", points - P0[si], d) / np.where(dd > 0, dd, 1.0)
        t = np.clip(np.where(dd > 0, t, 0.0), 0.0, 1.0)
        dist = np.linalg.norm(points - (P0[si] + t[:, None] * d), axis=1)
        better = ok & (dist < best)
        best[better], bseg[better], bt[better] = dist[better], si[better], t[better]
    ac = AC0[bseg] + bt[:, None] * (AC1[bseg] - AC0[bseg])
    return best, ac, ok


def reversals(prog: Program, machine: dict) -> dict:
    """Feed blocks whose commanded tip direction turns by more than 90 degrees."""
    polys = commanded_path(prog, machine, feed_only=True)
    n = 0
    lines = []
    for tips, _, ln in polys:
        d = np.diff(tips, axis=0)
        nrm = np.linalg.norm(d, axis=1)
        keep = nrm > 1e-6
        d, ln2 = d[keep], ln[1:][keep]
        cos = np.einsum("ij,ij->i", d[:-1], d[1:]) / (
            np.linalg.norm(d[:-1], axis=1) * np.linalg.norm(d[1:], axis=1)
        )
        r = np.nonzero(cos < 0)[0]
        n += r.size
        lines += [int(x) for x in ln2[r]]
    return {"count": n, "first_lines": lines[:10]}


#: mm and degrees: polled tips this close to the CL path, with the tool axis this close
#: to the CL axis there, count as cutting (`analyse`): an approach passing near another
#: pass's path with another axis does not
CUT_BAND = 0.05
#: mm: a poll whose world position and joints disagree by more than this mixes two servo
#: cycles (LinuxCNC copies its motion status without a lock while the servo thread
#: writes it); tracking leaves it out (`analyse`)
TORN_MM = 1e-6
CUT_AXIS_DEG = 0.5


def nearest_segments(points, P0, P1, spacing: float):
    """Exact nearest segment (P0[i], P1[i]) of each point: (segment (n,), t (n,), dist (n,)).

    Candidates come from a k-d tree (scipy) of samples at most ``spacing`` apart
    on every segment: the nearest segment lies within d₀ of a point, d₀ its
    nearest sample's distance, and has a sample within d₀ + spacing / 2, so
    every segment with a sample in that ball is tested exactly (dense clusters
    of tiny segments, where a fixed number of neighbours misses the long
    segment beside them, included).
    """
    from scipy.spatial import cKDTree

    points = np.asarray(points, dtype=float)
    seglen = np.linalg.norm(P1 - P0, axis=1)
    k = np.maximum(1, np.ceil(seglen / spacing).astype(int))
    si = np.repeat(np.arange(len(P0)), k)
    frac = (np.arange(si.size) - np.repeat(np.cumsum(k) - k, k) + 0.5) / np.repeat(k, k)
    tree = cKDTree(P0[si] + frac[:, None] * (P1[si] - P0[si]))
    d0, _ = tree.query(points, k=1)
    balls = tree.query_ball_point(points, d0 + 0.5 * spacing + 1e-9)
    counts = np.array([len(b) for b in balls])
    pi = np.repeat(np.arange(len(points)), counts)
    seg = si[np.concatenate([np.asarray(b, dtype=int) for b in balls])] if counts.sum() else si[:0]
    pair = np.unique(np.c_[pi, seg], axis=0)
    pi, seg = pair[:, 0], pair[:, 1]
    d = P1[seg] - P0[seg]
    dd = np.einsum("ij,ij->i", d, d)
    t = np.einsum("ij,ij->i", points[pi] - P0[seg], d) / np.where(dd > 0, dd, 1.0)
    t = np.clip(np.where(dd > 0, t, 0.0), 0.0, 1.0)
    dist = np.linalg.norm(points[pi] - (P0[seg] + t[:, None] * d), axis=1)
    order = np.lexsort((dist, pi))
    first = order[np.r_[True, pi[order][1:] != pi[order][:-1]]]
    best_seg = np.zeros(len(points), dtype=int)
    best_t = np.zeros(len(points))
    best = np.full(len(points), np.inf)
    best_seg[pi[first]], best_t[pi[first]], best[pi[first]] = seg[first], t[first], dist[first]
    return best_seg, best_t, best


def normal_deviation(points: np.ndarray, passes: list[dict], spacing: float = 0.1, axes=None):
    """Signed distance of ``points`` from the CL polylines along the surface normal.

    ``passes``: a paths file's ``passes`` (``cl`` tips and ``normal`` surface
    normals per CL point, part frame). Each point is matched to its nearest
    point on a CL segment (`nearest_segments`, samples every ``spacing`` mm);
    the normal there is the normalised lerp of the segment's end
    normals. Returns (deviation (n,) mm, + away from the material, − into it;
    distance to the polyline (n,) mm; with ``axes`` (n, 3), the angle (n,) in
    degrees between each and the CL axis there, the lerp of the segment's ends').
    """
    P0 = np.concatenate([np.asarray(p["cl"], float)[:-1] for p in passes if len(p["cl"]) > 1])
    P1 = np.concatenate([np.asarray(p["cl"], float)[1:] for p in passes if len(p["cl"]) > 1])
    N0 = np.concatenate([np.asarray(p["normal"], float)[:-1] for p in passes if len(p["cl"]) > 1])
    N1 = np.concatenate([np.asarray(p["normal"], float)[1:] for p in passes if len(p["cl"]) > 1])
    V0 = np.concatenate([np.asarray(p["axis"], float)[:-1] for p in passes if len(p["cl"]) > 1])
    V1 = np.concatenate([np.asarray(p["axis"], float)[1:] for p in passes if len(p["cl"]) > 1])
    s, t, best = nearest_segments(points, P0, P1, spacing)
    foot = P0[s] + t[:, None] * (P1[s] - P0[s])
    n = N0[s] + t[:, None] * (N1[s] - N0[s])
    n /= np.linalg.norm(n, axis=1)[:, None]
    dev = np.einsum("ij,ij->i", points - foot, n)
    angle = np.zeros(len(points))
    if axes is not None:
        v = V0[s] + t[:, None] * (V1[s] - V0[s])
        v /= np.linalg.norm(v, axis=1)[:, None]
        cos = np.clip(np.einsum("ij,ij->i", v, axes), -1.0, 1.0)
        angle = np.degrees(np.arccos(cos))
    if axes is not None:
        return dev, best, angle
    return dev, best


def analyse(
    records: list[dict],
    prog: Program,
    machine: dict,
    line_map: dict | None = None,
    passes: list[dict] | None = None,
    states: dict | None = None,
) -> dict:
    """Completion, errors, controller time and tracking from the display's log.

    ``passes`` (a paths file's, optional): the tip's deviation from the CL path
    along the surface normal too (`normal_deviation`). ``states`` (a dict,
    optional) receives the tracked polls: ``tips`` (n, 3) part frame, ``axes``
    (n, 3), ``lines`` (n,) the executed program's line of each.
    """
    polls = [r for r in records if r.get("kind") == "poll"]
    errors = [r for r in records if r.get("kind") == "error"]
    events = [r for r in records if r.get("kind") == "event"]
    lm = {int(k): v for k, v in (line_map or {}).items()}

    def orig(line):
        return lm.get(int(line), None) if lm else int(line)

    errs = []
    for e in errors:
        m = re.search(r"line (\d+)", e.get("text", ""))
        ln = int(m.group(1)) if m else None
        errs.append(
            {
                "type": e.get("type"),
                "text": e.get("text"),
                "line": ln,
                "original_line": orig(ln) if ln is not None else None,
                "t": e.get("t"),
            }
        )
    ev = {e["name"]: e for e in events}
    run = [p for p in polls if p.get("phase") == "run"]
    res: dict = {"n_polls": len(polls), "n_run_polls": len(run), "errors": errs}
    fin = ev.get("finished", {})
    res["finish_reason"] = fin.get("reason")
    res["events"] = [{k: e[k] for k in ("name", "t", "servo_t") if k in e} for e in events]
    last_motion_line = prog.blocks[-1].line if prog.blocks else None
    max_line = max((p.get("motion_line", 0) for p in run), default=0)
    max_cur = max((p.get("current_line", 0) for p in run), default=0)
    res["max_motion_line"] = max_line
    res["max_current_line"] = max_cur
    res["last_motion_line"] = last_motion_line
    res["end_line"] = prog.end_line
    hard_err = [e for e in errs if e["type"] in ("NML_ERROR", "OPERATOR_ERROR")]
    res["completed"] = bool(
        fin.get("reason") == "idle"
        and not hard_err
        and last_motion_line is not None
        and max(max_line, max_cur) >= last_motion_line
    )
    if not run:
        return res
    t = np.array([p["t"] for p in run])
    st = np.array([p.get("servo_t", np.nan) for p in run], float)
    Jh = np.array([p["joint"][:5] for p in run], float)
    moving = np.r_[False, np.any(np.abs(np.diff(Jh, axis=0)) > 1e-9, axis=1)]
    started = ev.get("run_sent", {})
    t0 = started.get("t", t[0])
    s0 = started.get("servo_t", st[0])
    res["time"] = {
        "wall_run_s": float(fin.get("t", t[-1]) - t0),
        "servo_run_s": float(fin.get("servo_t", st[-1]) - s0),
    }
    if moving.any():
        i0 = int(np.argmax(moving)) - 1
        i1 = len(moving) - 1 - int(np.argmax(moving[::-1]))
        res["time"]["wall_motion_s"] = float(t[i1] - t[max(i0, 0)])
        res["time"]["servo_motion_s"] = float(st[i1] - st[max(i0, 0)])
        res["time"]["wall_over_servo"] = (
            float((t[-1] - t[0]) / (st[-1] - st[0])) if st[-1] > st[0] else None
        )
    # servo time by the motion type of the polled state (1 traverse, 2 feed, 0 none)
    mt = np.array([p.get("motion_type", 0) for p in run])
    dst = np.diff(st)
    res["time"]["servo_by_motion_type_s"] = {
        name: float(np.nansum(dst[mt[:-1] == k]))
        for k, name in ((1, "traverse"), (2, "feed"), (0, "none"))
    }
    res["time"]["blocks"] = block_times(run, prog, machine)
    if lm:
        # machine time of the original lines only: from the first poll executing a
        # slice line to the first poll executing a footer line
        ml = np.array([p.get("motion_line", 0) for p in run])
        lo, hi = min(lm), max(lm)
        ins = np.nonzero((ml >= lo) & (ml <= hi))[0]
        after = np.nonzero(ml > hi)[0]
        if ins.size:
            i_end = after[0] if after.size else len(run) - 1
            res["time"]["servo_slice_lines_s"] = float(st[i_end] - st[ins[0]])
            res["time"]["slice_lines_reached_end"] = bool(after.size)
    # tracking
    piv = machine.get("pivot", {})
    rot = piv.get("rot_point", [0, 0, 0])
    dy, dz = float(piv.get("y_offset", 0)), float(piv.get("z_offset", 0))
    toolz = np.array([p.get("tool_offset_z", 0.0) for p in run], float)
    Jtip = Jh.copy()
    Jtip[:, 2] -= toolz
    tips = tip_from_joints(Jtip, rot, dy, dz) - prog.part_origin
    axes = tool_axis(Jh[:, 3], Jh[:, 4])
    mtype = np.array([p.get("motion_type", 0) for p in run])
    kins = np.array([p.get("switchkins", -1) for p in run])
    # consistency of the controller's world position with our FK
    world = np.array([p["world"][:6] for p in run], float)
    # the HAL switchkins pin is read live, stat is a task-cycle snapshot: skip polls
    # near a switch
    steady = np.ones(len(kins), bool)
    for k in range(1, 4):
        steady[k:] &= kins[k:] == kins[:-k]
        steady[:-k] &= kins[:-k] == kins[k:]
    tcp_mask = (kins == 1) & steady
    idm = (kins == 0) & steady
    chk = {}
    if idm.any():
        chk["identity_world_minus_joints_max"] = float(
            np.max(np.abs(world[idm][:, [0, 1, 2, 3, 5]] - Jh[idm]))
        )
    if tcp_mask.any():
        ptab = tips[tcp_mask] + prog.part_origin
        ptab_world = world[tcp_mask][:, :3].copy()
        ptab_world[:, 2] -= toolz[tcp_mask]
        chk["tcp_world_minus_tool_vs_fk_tip_max"] = float(np.max(np.abs(ptab_world - ptab)))
    # a torn poll: world position and joints from different servo cycles (status copied
    # while the servo thread writes it); its tip and axis are no state the machine had
    torn = np.zeros(len(run), dtype=bool)
    if idm.any():
        torn[idm] = np.max(np.abs(world[idm][:, [0, 1, 2, 3, 5]] - Jh[idm]), axis=1) > TORN_MM
    if tcp_mask.any():
        torn[tcp_mask] = np.max(np.abs(ptab_world - ptab), axis=1) > TORN_MM
    chk["torn_polls"] = int(torn.sum())
    res["fk_check"] = chk
    polys = commanded_path(prog, machine, feed_only=True)
    if polys:
        # polled states inside the slice's feed moves (motion_type 2 = FEED)
        sel = (mtype == 2) & moving & ~torn
        # the executed program's own lines (a slice's: `prog` is the program run)
        lines = np.array([p.get("motion_line", 0) for p in run])
        feed_lines = {bl.line for bl in prog.blocks if bl.motion == 1}
        sel &= np.isin(lines, list(feed_lines))
        if states is not None:
            states.update(tips=tips[sel], axes=axes[sel], lines=lines[sel])
        if sel.any():
            dist, ac, segl = nearest_on_polylines(tips[sel], polys)
            vcmd = tool_axis(ac[:, 0], ac[:, 1])
            cosang = np.clip(np.einsum("ij,ij->i", vcmd, axes[sel]), -1, 1)
            ang = np.degrees(np.arccos(cosang))
            res["tracking"] = {
                "n": int(sel.sum()),
                "tip_distance_mm": _pct(dist),
                "axis_angle_deg": _pct(ang),
                "worst_tip_line": int(segl[int(np.argmax(dist))]),
                "worst_axis_line": int(segl[int(np.argmax(ang))]),
            }
            if passes:
                # cutting only: polls within CUT_BAND of the CL path (a link's feed
                # approaches along the tool axis from far above it)
                dev, near, off = normal_deviation(tips[sel], passes, axes=axes[sel])
                cut = (near <= CUT_BAND) & (off <= CUT_AXIS_DEG)
                into = np.maximum(-dev[cut], 0.0)
                res["tracking"]["normal_polls"] = int(cut.sum())
                res["tracking"]["normal_into_surface_mm"] = _pct(into)
                res["tracking"]["normal_away_mm"] = _pct(np.maximum(dev[cut], 0.0))
                # the polled axis against the CL path's (the paths file's axes, not the
                # program's A and C): what the cut sees
                res["tracking"]["axis_to_cl_deg"] = _pct(off[cut])
                if cut.any():
                    res["tracking"]["worst_axis_to_cl_line"] = int(
                        np.array([p.get("motion_line", 0) for p in run])[sel][cut][
                            int(np.argmax(off[cut]))
                        ]
                    )
                if cut.any():
                    ml = np.array([p.get("motion_line", 0) for p in run])[sel][cut]
                    res["tracking"]["worst_normal_line"] = int(ml[int(np.argmax(into))])
            # the same against the executing block's neighbourhood only
            ml_sel = np.array([p.get("motion_line", 0) for p in run])[sel]
            dl, acl, okl = nearest_local(tips[sel], ml_sel, polys)
            vl = tool_axis(acl[:, 0], acl[:, 1])
            angl = np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", vl, axes[sel]), -1, 1)))
            res["tracking_local"] = {
                "window_blocks": 3,
                "n": int(okl.sum()),
                "tip_distance_mm": _pct(dl[okl]),
                "axis_angle_deg": _pct(angl[okl]),
                "worst_tip_line": int(ml_sel[okl][int(np.argmax(dl[okl]))]) if okl.any() else None,
                "worst_axis_line": int(ml_sel[okl][int(np.argmax(angl[okl]))])
                if okl.any()
                else None,
            }
            if lm:
                for key in ("worst_tip_line", "worst_axis_line"):
                    for tr in (res["tracking"], res["tracking_local"]):
                        if tr.get(key) is not None:
                            tr[key + "_original"] = lm.get(tr[key])
    res["path_reversals"] = reversals(prog, machine)
    return res


def limit_check(prog: Program, machine: dict, tool_length: float) -> dict:
    """Offline twin of motion's inRange(): block endpoints against world and joint limits.

    World (AXIS_*) position = program + G54 + (0, 0, L): the joints in identity
    mode, the table-frame tip plus L under M428. Joints = world (identity) or
    tip joints + (0, 0, L) (TCP). Returns counts and the first offending lines.
    """
    rot, dy, dz = _pivot(machine)
    lo = np.array([float(machine["axes"][a]["min"]) for a in AXES])
    hi = np.array([float(machine["axes"][a]["max"]) for a in AXES])
    Lz = np.array([0, 0, tool_length, 0, 0], float)
    out = {"world": {}, "joint": {}}
    first: dict[str, list] = {"world": [], "joint": []}
    for bl in prog.blocks:
        world = bl.end + prog.g54 + Lz
        if bl.tcp:
            J = joints_from_tip((bl.end + prog.g54)[None, :3], world[3], world[4], rot, dy, dz)[0]
            joints = np.r_[J + Lz[:3], world[3:]]
        else:
            joints = world
        for kind, q in (("world", world), ("joint", joints)):
            for k, ax in enumerate(AXES):
                side = (
                    "positive"
                    if q[k] > hi[k] + 1e-9
                    else ("negative" if q[k] < lo[k] - 1e-9 else None)
                )
                if side:
                    key = f"{ax} {side}"
                    out[kind][key] = out[kind].get(key, 0) + 1
                    if len(first[kind]) < 5:
                        first[kind].append(
                            {
                                "line": bl.line,
                                "axis": ax,
                                "side": side,
                                "value": float(q[k]),
                                "tcp": bl.tcp,
                            }
                        )
    wz = [bl.end[2] + prog.g54[2] for bl in prog.blocks if not bl.tcp]
    return {
        "tool_length": tool_length,
        "violations": out,
        "first": first,
        "max_identity_program_z_plus_g54": float(max(wz)) if wz else None,
    }


def block_time_nominal(bl: Block, machine: dict) -> float:
    """Nominal seconds of one block (as ``nominal_time``)."""
    rap = np.array([float(machine["axes"][a].get("rapid_velocity", 1.0)) for a in AXES])
    dj = np.abs(bl.end - bl.start)
    if bl.motion == 0:
        return float(np.max(dj / rap)) * 60
    if not bl.feed:
        return 0.0
    if bl.inverse_time:
        return 60.0 / bl.feed
    length = float(np.linalg.norm(dj[:3]))
    if length < 1e-7:
        length = float(np.linalg.norm(dj[3:]))
    return 60.0 * length / bl.feed


def block_times(run: list[dict], prog: Program, machine: dict) -> dict:
    """Controller vs nominal time per block, binned by the nominal block duration.

    Controller time of a line = servo time of the polls whose ``motion_line``
    is that line (10 ms task-cycle resolution; blending moves time between
    neighbours, the sums per bin are what counts). ``axis_limited``: blocks
    whose nominal time implies some joint at >= 99 % of its velocity limit.
    """
    st = np.array([p.get("servo_t", np.nan) for p in run], float)
    ml = np.array([p.get("motion_line", 0) for p in run])
    dt = np.diff(st)
    ctrl: dict[int, float] = {}
    for line, d in zip(ml[:-1], dt, strict=True):
        ctrl[int(line)] = ctrl.get(int(line), 0.0) + float(d)
    vmax = np.array([float(machine["axes"][a]["feed_velocity"]) for a in AXES]) / 60.0
    edges = [0.0, 0.01, 0.02, 0.05, 0.1, 0.5, np.inf]
    out = {}
    for kind, motion in (("feed", 1), ("traverse", 0)):
        bls = [b for b in prog.blocks if b.motion == motion]
        if not bls:
            continue
        nom = np.array([block_time_nominal(b, machine) for b in bls])
        con = np.array([ctrl.get(b.line, 0.0) for b in bls])
        lim = np.array(
            [
                bool(np.any(np.abs(b.end - b.start) / max(t, 1e-12) >= 0.99 * vmax))
                for b, t in zip(bls, nom, strict=True)
            ]
        )
        bins = []
        for lo, hi in zip(edges[:-1], edges[1:], strict=True):
            m = (nom >= lo) & (nom < hi)
            if m.any():
                bins.append(
                    {
                        "nominal_block_s": [lo, None if np.isinf(hi) else hi],
                        "blocks": int(m.sum()),
                        "nominal_s": float(nom[m].sum()),
                        "controller_s": float(con[m].sum()),
                    }
                )
        out[kind] = {
            "blocks": len(bls),
            "nominal_s": float(nom.sum()),
            "controller_s": float(con.sum()),
            "axis_limited_blocks": int(lim.sum()),
            "axis_limited_nominal_s": float(nom[lim].sum()),
            "axis_limited_controller_s": float(con[lim].sum()),
            "by_nominal_duration": bins,
        }
    return out
