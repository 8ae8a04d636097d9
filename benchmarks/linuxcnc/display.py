#!/usr/bin/python3
"""Headless LinuxCNC "display" for the benchmark: run one program and log everything.

LinuxCNC starts it as ``[DISPLAY]DISPLAY -ini INIFILE`` after task, io and the
realtime threads are up; when it exits, the ``linuxcnc`` script shuts
LinuxCNC down. Needs the Debian python (``/usr/bin/python3``, modules
``linuxcnc`` and ``hal``); stdlib only otherwise.

Environment:
  LCNC_BENCH_LOG      JSON-lines log to write (one record per poll, error, event)
  LCNC_BENCH_PROGRAM  the G-code file to run
  LCNC_BENCH_TIMEOUT  seconds from start until the run is aborted (default 600)
  LCNC_BENCH_POLL     poll interval in seconds (default 0.005)

Records: {"kind": "poll", "t": monotonic s, "servo_t": servo-thread seconds
(HAL integ ``bench-clock.out``), "phase", "joint" (stat.joint_actual_position
[:5]), "joint_cmd" (stat.joint_position[:5]), "world" (stat.actual_position),
"hal_joint" (joint.N.pos-fb, live), "current_line", "motion_line",
"read_line", "tool_offset", "tool_offset_z", "kinematics_type", "switchkins"
(HAL motion.switchkins-type), "motion_type", "exec_state", "interp_state",
"task_state", "queue", "current_vel"}; {"kind": "error", "type", "text"};
{"kind": "event", "name"}.
"""

import json
import os
import sys
import time
import traceback

import hal
import linuxcnc

ERROR_TYPES = {
    linuxcnc.NML_ERROR: "NML_ERROR",
    linuxcnc.OPERATOR_ERROR: "OPERATOR_ERROR",
    linuxcnc.NML_TEXT: "NML_TEXT",
    linuxcnc.OPERATOR_TEXT: "OPERATOR_TEXT",
    linuxcnc.NML_DISPLAY: "NML_DISPLAY",
    linuxcnc.OPERATOR_DISPLAY: "OPERATOR_DISPLAY",
}
NJ = 5


class Logger:
    def __init__(self, path):
        self.f = open(path, "w", buffering=1 << 16)
        self.h = None

    def servo_t(self):
        if self.h is None:
            return None
        try:
            return hal.get_value("bench-clock.out")
        except Exception:  # noqa: BLE001 - the pin may not exist; logging must go on
            return None

    def write(self, kind, **kw):
        kw["kind"] = kind
        kw.setdefault("t", time.monotonic())
        self.f.write(json.dumps(kw) + "\n")

    def event(self, name, **kw):
        self.write("event", name=name, servo_t=self.servo_t(), **kw)
        print(f"display: {name} {kw if kw else ''}", file=sys.stderr, flush=True)


def main():
    log_path = os.environ.get("LCNC_BENCH_LOG", "display.jsonl")
    program = os.environ["LCNC_BENCH_PROGRAM"]
    timeout = float(os.environ.get("LCNC_BENCH_TIMEOUT", "600"))
    dt = float(os.environ.get("LCNC_BENCH_POLL", "0.005"))
    t_start = time.monotonic()
    lg = Logger(log_path)
    lg.event("display_start", argv=sys.argv, program=program)
    try:
        h = hal.component("benchdisplay")
        h.ready()
        lg.h = h
    except Exception as e:  # noqa: BLE001
        lg.event("hal_component_failed", error=repr(e))
    s = linuxcnc.stat()
    c = linuxcnc.command()
    e = linuxcnc.error_channel()
    phase = ["startup"]

    def hal_get(name, default=None):
        if lg.h is None:
            return default
        try:
            return hal.get_value(name)
        except Exception:  # noqa: BLE001
            return default

    def drain_errors():
        while True:
            err = e.poll()
            if not err:
                return
            kind, text = err
            lg.write(
                "error",
                type=ERROR_TYPES.get(kind, str(kind)),
                text=text,
                servo_t=lg.servo_t(),
                phase=phase[0],
            )
            print(f"display: {ERROR_TYPES.get(kind, kind)}: {text}", file=sys.stderr, flush=True)

    def poll():
        s.poll()
        lg.write(
            "poll",
            servo_t=lg.servo_t(),
            phase=phase[0],
            joint=list(s.joint_actual_position[:NJ]),
            joint_cmd=list(s.joint_position[:NJ]),
            world=list(s.actual_position),
            hal_joint=[hal_get(f"joint.{j}.pos-fb") for j in range(NJ)],
            current_line=s.current_line,
            motion_line=s.motion_line,
            read_line=s.read_line,
            tool_offset=list(s.tool_offset),
            tool_offset_z=s.tool_offset[2],
            tool_in_spindle=s.tool_in_spindle,
            kinematics_type=s.kinematics_type,
            switchkins=hal_get("motion.switchkins-type"),
            motion_type=s.motion_type,
            exec_state=s.exec_state,
            interp_state=s.interp_state,
            task_state=s.task_state,
            task_mode=s.task_mode,
            queue=s.queue,
            current_vel=s.current_vel,
        )
        drain_errors()

    def wait_for(pred, limit, what):
        t0 = time.monotonic()
        while time.monotonic() - t0 < limit:
            poll()
            if pred():
                return True
            time.sleep(dt)
        lg.event("wait_failed", what=what)
        return False

    def cmd(name, *args):
        getattr(c, name)(*args)
        r = c.wait_complete(10.0)
        lg.event("command", command=name, args=[str(a) for a in args], wait_complete=r)
        poll()

    reason = "error"
    try:
        # task may not answer the very first poll
        for _ in range(200):
            try:
                s.poll()
                break
            except linuxcnc.error:
                time.sleep(0.05)
        poll()
        lg.event(
            "ini",
            ini=s.ini_filename,
            joints=s.joints,
            cycle_time=s.cycle_time,
            kinematics_type=s.kinematics_type,
            tool_table=[list(t)[:4] for t in s.tool_table[:3]],
        )
        phase[0] = "setup"
        cmd("state", linuxcnc.STATE_ESTOP_RESET)
        cmd("state", linuxcnc.STATE_ON)
        if not wait_for(lambda: s.task_state == linuxcnc.STATE_ON, 10, "machine on"):
            raise RuntimeError("machine did not turn on")
        cmd("mode", linuxcnc.MODE_MANUAL)
        cmd("teleop_enable", 0)
        phase[0] = "home"
        cmd("home", -1)
        if not wait_for(lambda: all(s.homed[:NJ]), 30, "homed"):
            raise RuntimeError("joints did not home")
        lg.event("homed", homed=list(s.homed[:NJ]))
        phase[0] = "setup"
        cmd("mode", linuxcnc.MODE_AUTO)
        if not wait_for(lambda: s.task_mode == linuxcnc.MODE_AUTO, 10, "auto mode"):
            raise RuntimeError("no auto mode")
        cmd("program_open", program)
        lg.event("program_open", file=s.file)
        phase[0] = "run"
        poll()
        c.auto(linuxcnc.AUTO_RUN, 0)
        lg.event("run_sent")
        seen_running = False
        t_run = time.monotonic()
        reason = None
        while reason is None:
            poll()
            busy = s.interp_state != linuxcnc.INTERP_IDLE
            if busy:
                seen_running = True
            if s.task_state != linuxcnc.STATE_ON:
                reason = "machine_off"
            elif not busy and (seen_running or time.monotonic() - t_run > 3.0):
                reason = "idle"
            elif time.monotonic() - t_start > timeout:
                reason = "timeout"
                c.abort()
                c.wait_complete(5.0)
            else:
                time.sleep(dt)
        lg.event(
            "finished",
            reason=reason,
            seen_running=seen_running,
            current_line=s.current_line,
            motion_line=s.motion_line,
            read_line=s.read_line,
        )
        phase[0] = "after"
        t_end = time.monotonic()
        while time.monotonic() - t_end < 1.0:  # late error messages
            poll()
            time.sleep(0.02)
    except Exception as ex:  # noqa: BLE001 - record anything, then let LinuxCNC shut down
        lg.event("exception", error=repr(ex), tb=traceback.format_exc())
        reason = "exception"
        try:
            drain_errors()
        except Exception:  # noqa: BLE001
            pass
    finally:
        lg.event("display_exit", reason=reason)
        lg.f.close()
        if lg.h is not None:
            try:
                lg.h.exit()
            except Exception:  # noqa: BLE001
                pass
    return 0


if __name__ == "__main__":
    sys.exit(main())
