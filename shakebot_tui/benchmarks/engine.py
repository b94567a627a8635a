"""Engine benchmark: does the chunk loop keep the step queue fed, in REAL time, while a UI-like
thread polls telemetry at 20 Hz? And how much faster than real time does a fast-clock session run?

Measured in this process on the simulated rig:
- realtime: one trial on the real-time sim clock (quick: a 0.63 s cosine pulse; full: a 15 s
  synthetic record). `min_queued` is the smallest lookahead still queued when the worker came back
  to refill (the margin against Python scheduling jitter), as a fraction of the configured
  lookahead; `late_refills` / `underruns` must be 0. `poll_max` is the slowest snapshot()+traces()
  call seen by the 20 Hz reader, against the 50 ms frame budget of a 20 Hz UI (idle time in the note).
- realtime_camera: the same with the tag perception running on its reader thread (rendering +
  detecting every frame competes with the worker for the CPU and the GIL) - the console's load.
- fast clock: a synthetic record (quick 20 s, full 60 s) on the virtual clock; virtual seconds per
  wall second (ratio against real time = 1).
"""

from __future__ import annotations

import tempfile
import threading
import time
import tomllib
from pathlib import Path

import numpy as np

from shakebot_tui.benchmarks import BenchResult


def synthetic_accelerogram(path: Path, duration_s: float, *, pga_g: float = 0.2, dt: float = 0.01,
                           seed: int = 3) -> Path:
    """A deterministic broadband (0.5-8 Hz) accelerogram with a sin^2 envelope, two columns t_s, a_g."""
    rng = np.random.default_rng(seed)
    t = np.arange(int(round(duration_s / dt)) + 1) * dt
    a = np.zeros_like(t)
    for f in rng.uniform(0.5, 8.0, 30):
        a += np.sin(2 * np.pi * f * t + rng.uniform(0, 2 * np.pi))
    a *= np.sin(np.pi * t / t[-1]) ** 2
    a *= pga_g / np.max(np.abs(a))
    path.write_text("t_s,a_g\n" + "".join(f"{ti:.4f},{ai:.6f}\n" for ti, ai in zip(t, a)))
    return path


def _rig(realtime: bool):
    from drivers.rig import build_rig
    from drivers.rigconfig import DEFAULT_RIG, parse_rig

    with open(DEFAULT_RIG, "rb") as fh:
        data = tomllib.load(fh)
    data.setdefault("sim", {})["start_position_m"] = 0.02   # short homing
    return build_rig(parse_rig(data, DEFAULT_RIG), realtime=realtime)


def _session(realtime: bool, motion, data_dir: Path, use_camera: bool = False) -> dict:
    from shakebot_tui.engine.api import Engine, Home, RunTrial, TrialCompleted

    rig = _rig(realtime)
    eng = Engine(rig, data_dir=data_dir, session_name="bench", use_camera=use_camera)
    eng.start()
    polls: list[float] = []
    stop = threading.Event()

    def ui() -> None:
        while not stop.is_set():
            t0 = time.perf_counter()
            eng.telemetry.snapshot()
            eng.telemetry.traces()
            polls.append(time.perf_counter() - t0)
            stop.wait(0.05)
    try:
        eng.submit(Home())
        eng.wait_idle(120)
        idle = []
        for _ in range(20):
            t0 = time.perf_counter()
            eng.telemetry.snapshot()
            eng.telemetry.traces()
            idle.append(time.perf_counter() - t0)
        th = threading.Thread(target=ui, daemon=True)
        th.start()
        w0 = time.perf_counter()
        v0 = rig.clock.now()
        eng.submit(RunTrial(motion, accept_nominal=True))
        eng.wait_idle(600)
        wall = time.perf_counter() - w0
        virt = rig.clock.now() - v0
        stop.set()
        th.join(2)
        done = [e for e in eng.poll_events() if isinstance(e, TrialCompleted)]
    finally:
        stop.set()
        eng.shutdown()
        rig.close()
    if not done or done[-1].row["outcome"] != "completed" or done[-1].report is None:
        raise RuntimeError(f"benchmark trial did not complete: {done[-1].row if done else 'no row'}")
    return {"row": done[-1].row, "stream": done[-1].report["stream"], "wall": wall, "virtual": virt,
            "polls": polls, "idle": idle, "lookahead": rig.config.stepper.lookahead_s}


def run(quick: bool = False) -> list[BenchResult]:
    from shakebot_tui.engine.api import MotionRequest

    out: list[BenchResult] = []
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        if quick:
            rt_motion = MotionRequest("pulse", pga_g=0.3, pgv_pga_s=0.1)
        else:
            rt_motion = MotionRequest("record", record_path=str(synthetic_accelerogram(d / "rt.csv", 15.0)),
                                      units="g")
        r = _session(True, rt_motion, d)
        s, la = r["stream"], r["lookahead"]
        out.append(BenchResult("engine.realtime.min_queued", s["min_queued_s"] * 1e3, "ms",
                               baseline="configured lookahead", baseline_value=la * 1e3,
                               ratio=s["min_queued_s"] / la,
                               note=f"{s['chunks']} chunks, {r['row']['duration_s']:.1f} s motion in real time, "
                                    f"20 Hz telemetry reader"))
        out.append(BenchResult("engine.realtime.underruns", float(s["underruns"] + s["late_chunks"]), "count",
                               baseline="no underrun", baseline_value=0.0,
                               note=f"driver underruns {s['underruns']}, late refills {s['late_chunks']}"))
        busy = max(r["polls"]) if r["polls"] else float("nan")
        idle = max(r["idle"])
        out.append(BenchResult("engine.telemetry.poll_max", busy * 1e3, "ms", baseline="20 Hz UI frame budget",
                               baseline_value=50.0, ratio=0.05 / busy if busy > 0 else None,
                               note=f"slowest of {len(r['polls'])} snapshot()+traces() calls while streaming "
                                    f"(worker idle: {idle * 1e3:.3f} ms)"))
        c = _session(True, MotionRequest("pulse", pga_g=0.3, pgv_pga_s=0.1), d, use_camera=True)
        cs = c["stream"]
        rep = c["row"]
        out.append(BenchResult("engine.realtime_camera.min_queued", cs["min_queued_s"] * 1e3, "ms",
                               baseline="configured lookahead", baseline_value=la * 1e3,
                               ratio=cs["min_queued_s"] / la,
                               note=f"with the tag perception thread at the camera's rate: underruns "
                                    f"{cs['underruns']}, late refills {cs['late_chunks']}, achieved PGD "
                                    f"{(rep['achieved_pgd_m'] or float('nan')) * 1e3:.1f} mm vs desired "
                                    f"{rep['desired_pgd_m'] * 1e3:.1f} mm"))
        dur = 20.0 if quick else 60.0
        fast = MotionRequest("record", record_path=str(synthetic_accelerogram(d / "fast.csv", dur)), units="g")
        f = _session(False, fast, d)
        speed = f["virtual"] / f["wall"]
        out.append(BenchResult("engine.fast_clock.speed", speed, "x real time", baseline="real time",
                               baseline_value=1.0, ratio=speed,
                               note=f"{f['row']['duration_s']:.0f} s record trial (move, baseline, motion, settle, "
                                    f"return) in {f['wall']:.1f} s wall; underruns {f['stream']['underruns']}"))
    return out


if __name__ == "__main__":  # pragma: no cover
    for res in run(quick=True):
        print(res)
