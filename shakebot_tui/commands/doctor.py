"""`shakebot doctor`: check every device of a rig and say how to fix each failure.

Checks: the step output (pigpio daemon reachable / lgpio chip openable, STEP and DIR claimable),
the inputs (pins claimable; e-stop released, no driver alarm, at most one limit switch active),
the accelerometer (frames at the configured rate with no checksum error over ~2 s, gravity
magnitude plausible) and the camera (frames at a plausible rate, the bed's AprilTags visible).
Works on the simulated rig (default) and on the Pi rig. Exit 0 when every check passes.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import asdict, dataclass
from typing import Any, Callable

import numpy as np

NAME = "doctor"
HELP = "check the rig's devices (step output, switches, accelerometer, camera) and explain fixes"

PASS, WARN, FAIL, SKIP = "pass", "warn", "fail", "skip"


@dataclass(frozen=True)
class Check:
    device: str
    check: str
    status: str          # pass | warn | fail | skip
    detail: str = ""
    fix: str = ""

    @property
    def failed(self) -> bool:
        return self.status == FAIL


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--rig", metavar="FILE", default=None,
                   help="rig TOML (default: the simulated rig, profiles/rig-sim.toml)")
    p.add_argument("--json", action="store_true", help="print the checks as JSON instead of a table")
    p.add_argument("--configure-accelerometer", action="store_true",
                   help="first set the HWT905 to 115200 baud and 200 Hz output (saved in the sensor)")
    p.add_argument("--seconds", type=float, default=2.0, metavar="S",
                   help="how long to listen to the accelerometer (default 2 s; the camera gets half)")


def _split_fix(message: str) -> tuple[str, str]:
    """'what went wrong (fix: do this)' or 'what went wrong; fix: do this' -> (what, fix)."""
    i = message.find("fix: ")
    if i < 0:
        return message, ""
    before, fix = message[:i].rstrip(), message[i + 5:].strip()
    if before.endswith("("):
        before = before[:-1]
        if fix.endswith(")"):
            fix = fix[:-1]
    return before.rstrip(" ;,"), fix


def _failure(device: str, check: str, exc: BaseException, default_fix: str) -> Check:
    detail, fix = _split_fix(str(exc))
    return Check(device, check, FAIL, detail, fix or default_fix)


# ----------------------------------------------------------------------------- device checks


def check_steps(rig: Any) -> list[Check]:
    cfg = rig.config
    st = cfg.stepper
    steps = rig.steps
    what = f"{st.backend}: STEP GPIO{st.step_pin}, DIR GPIO{st.dir_pin}" if not rig.simulated else "simulated"
    out = [Check("step output", "driver ready", PASS, what)]
    try:
        out.append(Check("step output", "idle, nothing queued", PASS if steps.steps_emitted() >= 0 else FAIL,
                         f"position {steps.position_steps()} steps"))
        steps.stop()
    except Exception as exc:  # noqa: BLE001
        out.append(_failure("step output", "idle, nothing queued", exc, "restart the console"))
    err = getattr(steps, "error", None)
    if err is not None:
        out.append(Check("step output", "feeder thread", FAIL, str(err), "restart the console"))
    out.append(check_microsteps(cfg))
    return out


def check_microsteps(cfg: Any) -> Check:
    """The driver's pulses-per-revolution setting (the rig file's, which the driver's DIP switches
    must match): the step it makes and whether the step rate of the rig's top speed fits."""
    from shakebot_tui.motion.remedies import MICROSTEP_SETTINGS, max_step_rate_hz

    m = cfg.mechanics
    need = m.max_velocity_mps / m.step_m
    limit = max_step_rate_hz(cfg)
    detail = (f"{m.pulses_per_rev} pulses/rev: {m.step_m * 1e6:.1f} um steps; {m.max_velocity_mps:g} m/s needs "
              f"{need:,.0f} steps/s of the {limit:,.0f} the driver and step output give")
    if m.pulses_per_rev not in MICROSTEP_SETTINGS:
        return Check("step output", "microstep setting", WARN, detail + " (not a CL86T setting)",
                     f"set mechanics.pulses_per_rev to the driver's DIP-switch setting: one of "
                     f"{', '.join(map(str, MICROSTEP_SETTINGS))}")
    if need > limit:
        return Check("step output", "microstep setting", FAIL, detail,
                     "choose fewer pulses per revolution (mechanics.pulses_per_rev and the driver's switches)")
    return Check("step output", "microstep setting", PASS, detail)


def check_inputs(rig: Any) -> list[Check]:
    try:
        s = rig.inputs.state()
    except Exception as exc:  # noqa: BLE001
        return [_failure("inputs", "read switches", exc, "check the input pins in the rig TOML")]
    cfg = rig.config.inputs
    out = [Check("inputs", "read switches", PASS,
                 "simulated" if rig.simulated else f"left GPIO{cfg.left_limit_pin}, right GPIO{cfg.right_limit_pin}")]
    if s.left_limit and s.right_limit:
        out.append(Check("inputs", "limit switches", FAIL, "both limit switches read active",
                         "check the switch wiring and inputs.active_low in the rig TOML"))
    elif s.left_limit or s.right_limit:
        side = "left" if s.left_limit else "right"
        out.append(Check("inputs", "limit switches", WARN, f"the bed is on the {side} switch",
                         "jog the bed off the switch (homing will do it)"))
    else:
        out.append(Check("inputs", "limit switches", PASS, "both released"))
    # a real rig without an e-stop / alarm input reads them as 'released' forever: say so
    if not rig.simulated and cfg.estop_pin is None:
        out.append(Check("inputs", "e-stop", WARN, "no e-stop input configured: the software cannot see it",
                         "wire the e-stop to a GPIO and set inputs.estop_pin in the rig TOML"))
    else:
        out.append(Check("inputs", "e-stop", FAIL if s.estop else PASS, "pressed" if s.estop else "released",
                         "release the e-stop" if s.estop else ""))
    if not rig.simulated and cfg.alarm_pin is None:
        out.append(Check("inputs", "driver alarm", WARN, "no alarm input configured: a stalled motor goes unseen",
                         "wire the CL86T ALM output to a GPIO and set inputs.alarm_pin in the rig TOML"))
    else:
        out.append(Check("inputs", "driver alarm", FAIL if s.alarm else PASS, "alarm" if s.alarm else "no alarm",
                         "power-cycle the CL86T driver and check the motor cables" if s.alarm else ""))
    return out


def check_accelerometer(rig: Any, seconds: float) -> list[Check]:
    acc = rig.accel
    cfg = rig.config.accelerometer
    if acc is None:
        return [Check("accelerometer", "enabled", SKIP, "accelerometer.enabled = false")]
    h0 = acc.health()
    acc.read()  # discard the backlog
    t0 = rig.clock.now()
    samples = []
    while rig.clock.now() - t0 < seconds:
        rig.clock.sleep(0.05)
        samples += acc.read()
    h1 = acc.health()
    span = rig.clock.now() - t0
    rate = len(samples) / span if span > 0 else 0.0
    errors = h1.errors - h0.errors
    dropped = h1.dropped - h0.dropped
    out = []
    if not samples:
        out.append(Check("accelerometer", "frames arriving", FAIL, f"no acceleration frame in {span:.1f} s",
                         f"check the cable and accelerometer.port ({cfg.port}); if the sensor is new it "
                         "sends at 9600 baud: run `shakebot doctor --configure-accelerometer`"))
        return out
    ok_rate = rate >= 0.9 * cfg.rate_hz
    out.append(Check("accelerometer", "frame rate", PASS if ok_rate else FAIL,
                     f"{rate:.0f} Hz (expected {cfg.rate_hz:.0f} Hz at {cfg.baud} baud)",
                     "" if ok_rate else "set 115200 baud and 200 Hz: shakebot doctor --configure-accelerometer"))
    out.append(Check("accelerometer", "checksum errors", PASS if errors == 0 else FAIL,
                     f"{errors} bad frames, {dropped} bytes skipped in {span:.1f} s",
                     "" if errors == 0 else "check the baud rate, cable length and ground"))
    a = np.array([[s.ax, s.ay, s.az] for s in samples])
    g = float(np.linalg.norm(a.mean(axis=0)))
    ok_g = 9.0 <= g <= 10.6
    out.append(Check("accelerometer", "gravity", PASS if ok_g else FAIL, f"|a| = {g:.2f} m/s^2 at rest",
                     "" if ok_g else "sensor not at rest, or a wrong scale: check the HWT905 and its mounting"))
    return out


def check_camera(rig: Any, seconds: float) -> list[Check]:
    cam = rig.camera
    cfg = rig.config.camera
    if cam is None:
        return [Check("camera", "enabled", SKIP, "camera.enabled = false")]
    import cv2  # noqa: PLC0415

    cam.read()
    t0 = rig.clock.now()
    frames = []
    while rig.clock.now() - t0 < seconds:
        rig.clock.sleep(0.05)
        frames += cam.read()
    span = rig.clock.now() - t0
    if not frames:
        h = cam.health()
        return [Check("camera", "frames arriving", FAIL, f"no frame in {span:.1f} s ({h.message})",
                      "check the camera cable and camera.source in the rig TOML")]
    fps = len(frames) / span if span > 0 else 0.0
    ok_fps = fps >= 0.7 * cfg.fps
    out = [Check("camera", "frame rate", PASS if ok_fps else WARN,
                 f"{fps:.0f} fps of {cfg.fps:.0f} requested, {frames[-1].image.shape[1]}x{frames[-1].image.shape[0]}",
                 "" if ok_fps else "lower camera.width/height or the exposure time, or use a USB 3 port")]
    det = cv2.aruco.ArucoDetector(cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_APRILTAG_36h11),
                                  cv2.aruco.DetectorParameters())
    _, ids, _ = det.detectMarkers(frames[-1].image)
    seen = set() if ids is None else {int(i) for i in ids.ravel()}
    missing = [i for i in cfg.tag_ids if i not in seen]
    out.append(Check("camera", "bed tags visible", FAIL if missing else PASS,
                     f"seen {sorted(seen) or 'none'}" + (f", missing {missing}" if missing else ""),
                     "clear the view of the missing tags; check focus and lighting" if missing else ""))
    return out


# ----------------------------------------------------------------------------- the rig


def _open_pi_devices(cfg: Any) -> tuple[Any, list[Check]]:
    """Open each device of a real rig separately, so each failure is its own row."""
    from drivers import pi  # noqa: PLC0415
    from drivers.clock import MonotonicClock  # noqa: PLC0415
    from drivers.rigtypes import Rig  # noqa: PLC0415

    clock = MonotonicClock()
    checks: list[Check] = []
    opened: dict[str, Any] = {}
    fixes = {"steps": ("step output", "sudo systemctl enable --now pigpiod"
                       if cfg.stepper.backend == "pigpio" else "check /dev/gpiochip* and the gpio group"),
             "inputs": ("inputs", "pip install -e \".[pi]\"; check the input pins"),
             "accel": ("accelerometer", "sudo usermod -aG dialout $USER, then log in again"),
             "camera": ("camera", "check the camera cable and camera.source")}
    openers: dict[str, Callable] = {"steps": pi.open_steps, "inputs": pi.open_inputs,
                                    "accel": pi.open_accelerometer, "camera": pi.open_camera}
    for key, opener in openers.items():
        device, fix = fixes[key]
        try:
            opened[key] = opener(cfg, clock)
        except Exception as exc:  # noqa: BLE001 - every failure becomes a row, never a traceback
            checks.append(_failure(device, "open", exc, fix))
            opened[key] = None
    rig = Rig(config=cfg, clock=clock, steps=opened["steps"], inputs=opened["inputs"],
              accel=opened["accel"], camera=opened["camera"])
    return rig, checks


def configure_accelerometer(cfg: Any) -> Check:
    """Set the HWT905 to 115200 baud and 200 Hz (the sensor's factory setting is 9600 baud)."""
    if cfg.simulated:
        return Check("accelerometer", "configure 115200 baud, 200 Hz", SKIP,
                     "the simulated HWT905 takes its baud and rate from the rig TOML")
    from drivers import hwt905  # noqa: PLC0415

    port = cfg.accelerometer.port
    try:
        current = detect_baud(port)
        hwt905.configure(port, rate_hz=200.0, baud=115200, current_baud=current or 9600)
    except Exception as exc:  # noqa: BLE001
        return _failure("accelerometer", "configure 115200 baud, 200 Hz", exc,
                        "check the cable; sudo usermod -aG dialout $USER")
    note = f"was {current} baud" if current else "current baud not detected, sent at 9600"
    ok = cfg.accelerometer.baud == 115200
    return Check("accelerometer", "configure 115200 baud, 200 Hz", PASS if ok else WARN, note,
                 "" if ok else "set accelerometer.baud = 115200 in the rig TOML")


def detect_baud(port: str, bauds: tuple[int, ...] = (115200, 9600, 230400, 57600, 38400, 19200),
                listen_s: float = 0.4) -> int | None:
    """The baud at which valid HWT905 frames arrive on port, or None."""
    from drivers import hwt905_protocol  # noqa: PLC0415
    from drivers.pi import open_serial  # noqa: PLC0415

    for b in bauds:
        ser = open_serial(port, b, timeout_s=0.05)
        try:
            parser = hwt905_protocol.HWT905Parser()
            frames = 0
            end = time.monotonic() + listen_s
            while time.monotonic() < end and frames < 3:
                frames += len(parser.feed(ser.read(256)))
            if frames >= 3:
                return b
        finally:
            ser.close()
    return None


def diagnose(cfg: Any, *, seconds: float = 2.0, configure: bool = False,
             build: Callable[[Any], Any] | None = None) -> list[Check]:
    """Run every check on the rig described by cfg and return the rows (never raises)."""
    checks: list[Check] = []
    if configure:
        checks.append(configure_accelerometer(cfg))
    rig = None
    try:
        if build is not None:
            rig = build(cfg)
        elif cfg.simulated:
            from drivers.rig import build_rig  # noqa: PLC0415

            rig = build_rig(cfg, realtime=False)
        else:
            rig, opened = _open_pi_devices(cfg)
            checks += opened
    except Exception as exc:  # noqa: BLE001
        checks.append(_failure("rig", "build", exc, "see the message"))
        return checks
    try:
        runners = [("step output", rig.steps, lambda: check_steps(rig)),
                   ("inputs", rig.inputs, lambda: check_inputs(rig)),
                   ("accelerometer", rig.accel if rig.accel is not None or cfg.accelerometer.enabled is False
                    else None, lambda: check_accelerometer(rig, seconds)),
                   ("camera", rig.camera if rig.camera is not None or cfg.camera.enabled is False
                    else None, lambda: check_camera(rig, seconds / 2))]
        failed_open = {c.device for c in checks if c.check == "open"}
        for device, dev, run in runners:
            if device in failed_open:
                continue
            if dev is None and device in ("step output", "inputs"):
                checks.append(Check(device, "open", FAIL, "device missing", ""))
                continue
            try:
                checks += run()
            except Exception as exc:  # noqa: BLE001
                checks.append(_failure(device, "check", exc, ""))
    finally:
        try:
            if rig.steps is not None:
                rig.close()
            else:
                for dev in (rig.camera, rig.accel, rig.inputs):
                    if dev is not None:
                        dev.close()
        except Exception:  # noqa: BLE001
            pass
    return checks


def render(checks: list[Check], rig_name: str, source: str) -> None:
    from rich.console import Console  # noqa: PLC0415 - commands may use rich for tables
    from rich.markup import escape  # noqa: PLC0415
    from rich.table import Table  # noqa: PLC0415

    style = {PASS: "green", WARN: "yellow", FAIL: "bold red", SKIP: "dim"}
    t = Table(title=f"shakebot doctor: {rig_name} ({source})")
    for col in ("Device", "Check", "Status", "Detail", "Fix"):
        t.add_column(col, overflow="fold")
    for c in checks:
        t.add_row(escape(c.device), escape(c.check), f"[{style[c.status]}]{c.status.upper()}[/]",
                  escape(c.detail), escape(c.fix))
    console = Console()
    console.print(t)
    n_fail = sum(c.failed for c in checks)
    console.print("[green]All checks passed.[/]" if not n_fail else f"[bold red]{n_fail} check(s) failed.[/]")


def run(args: argparse.Namespace) -> int:
    from drivers.rigconfig import load_rig  # noqa: PLC0415
    from drivers.validate import ConfigError  # noqa: PLC0415

    try:
        cfg = load_rig(args.rig)
    except ConfigError as exc:
        print(f"shakebot doctor: {exc}", file=sys.stderr)
        return 1
    if not (args.seconds > 0 and args.seconds <= 60):
        print(f"shakebot doctor: --seconds = {args.seconds}: must be in (0, 60]", file=sys.stderr)
        return 1
    checks = diagnose(cfg, seconds=args.seconds, configure=args.configure_accelerometer)
    ok = not any(c.failed for c in checks)
    if args.json:
        print(json.dumps({"rig": cfg.name, "source": cfg.source, "ok": ok,
                          "checks": [asdict(c) for c in checks]}, indent=2))
    else:
        render(checks, cfg.name, cfg.source)
    return 0 if ok else 1
