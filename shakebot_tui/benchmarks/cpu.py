"""CPU budget of the host pipeline for a Raspberry Pi 4 (issue 16 item 5).

Everything runs in one Python process on the Pi: the tag tracker at the camera rate, the HWT905
parser at 200 Hz, the worker's step generation and telemetry, the UI's telemetry polls and the
post-trial perception (fusion, peaks, spectra). This benchmark feeds that host code one simulated
trial at 100 fps / 200 Hz and measures the process CPU time spent in it, per second of trial. The
simulator's own work is excluded: the frames are rendered and the accelerometer's byte frames
encoded BEFORE the clock starts, and only the host-side calls sit inside ``time.process_time()``.
OpenCV runs on one thread (one core's cost). Textual's own rendering is not included (the ui
benchmark measures it).

The Pi 4 estimate scales this machine's per-core CPU by PI4_CORE_FACTOR (a Cortex-A72 at 1.5 GHz
is ~4-5x slower per core than a desktop x86 core on this kind of numpy/OpenCV work; 4.5 assumed):
the target is at most 0.5 of one Pi 4 core for the host pipeline (of its four). The last row asks
the reader's CPU budget (perception.budget, DEFAULT_BUDGET_CORES of a core) what it would do on the
Pi 4 with this tracker cost: the highest frame rate that fits, and the decimation the console
chooses for the 100 fps camera.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from types import SimpleNamespace

import numpy as np

from shakebot_tui.benchmarks import BenchResult, one_cv_thread
from shakebot_tui.perception.budget import BudgetPolicy, BudgetState, decide

PI4_CORE_FACTOR = 4.5     # Pi 4 CPU seconds per CPU second of this machine (stated, not measured)
TARGET_PI4_CORES = 0.5    # the host pipeline's budget on the Pi 4, core-equivalents
CAMERA_FPS = 100.0
ACCEL_HZ = 200.0
CHUNK_S = 0.01            # the worker reads the sensors about this often
UI_POLL_HZ = 20.0
STILL_S = 0.3             # still before and after the motion


@dataclass
class _Inputs:
    """One trial's pre-made sensor data (simulator work, outside the timed region)."""

    duration_s: float
    traj: object = None
    frames: list = field(default_factory=list)
    accel_bytes: list[tuple[float, bytes]] = field(default_factory=list)   # (arrival time, bytes)


def _make_inputs(pga_g: float, pgv_pga_s: float) -> _Inputs:
    from drivers import hwt905_protocol as wit
    from drivers.rigconfig import CameraConfig
    from drivers.sim.camera import CameraFaults, SimCamera
    from drivers.sim.clock import SimClock
    from shakebot_tui.motion.pulses import cosine_pulse

    traj = cosine_pulse(pga_g, pgv_pga_s)
    dur = STILL_S + traj.duration_s + STILL_S
    x0 = 0.19

    def bed(t: np.ndarray) -> np.ndarray:
        rel = np.clip(np.asarray(t, float) - STILL_S, 0.0, traj.duration_s)
        return x0 + traj.position(rel)

    clock = SimClock()
    cam = SimCamera(clock, bed, CameraConfig(fps=CAMERA_FPS), {"camera": {"max_queue": 10_000}}, CameraFaults())
    clock.advance_to(dur)
    frames = cam.read()
    t_acc = np.arange(int(dur * ACCEL_HZ)) / ACCEL_HZ
    a = np.interp(np.clip(t_acc - STILL_S, 0.0, traj.duration_s), traj.t, traj.a)
    chunks: list[tuple[float, bytes]] = []
    buf = bytearray()
    next_flush = CHUNK_S
    for ti, ai in zip(t_acc, a):
        buf += wit.encode_time(1000.0 + ti) + wit.encode_acceleration(ai, 0.0, 9.80665) + wit.encode_angle(0, 0, 0)
        if ti + 1e-9 >= next_flush:
            chunks.append((float(ti), bytes(buf)))
            buf.clear()
            next_flush += CHUNK_S
    return _Inputs(dur, traj, frames, chunks)


def _time(fn) -> tuple[float, object]:
    c0 = time.process_time()
    out = fn()
    return time.process_time() - c0, out


def _tracker(inp: _Inputs) -> tuple[float, tuple[np.ndarray, np.ndarray], float]:
    """(CPU s of the reader over the frames, its track (t, x), CPU s of its focus measurement,
    which the engine asks for after the motion)."""
    from drivers.rigconfig import CameraConfig
    from drivers.sim.camera_model import camera_truth
    from shakebot_tui.perception.intrinsics import CameraIntrinsics
    from shakebot_tui.perception.reader import PerceptionReader

    cfg = CameraConfig(fps=CAMERA_FPS)
    tr = camera_truth(cfg, {})
    intr = CameraIntrinsics(K=tr.K, dist=tr.dist, width=tr.width, height=tr.height)
    reader = PerceptionReader(SimpleNamespace(), intr, cfg.tag_size_m, cfg.tag_ids, budget=None)   # type: ignore[arg-type]
    cpu, out = _time(lambda: reader.process(inp.frames))
    ds = list(out)  # type: ignore[call-overload]
    focus_cpu, _ = _time(lambda: reader.focus)
    return cpu, (np.array([d.t for d in ds]), np.array([d.x_m for d in ds])), focus_cpu


def _accelerometer(inp: _Inputs) -> tuple[float, tuple[np.ndarray, np.ndarray]]:
    from drivers.hwt905 import HWT905Accelerometer
    from drivers.sim.clock import SimClock

    acc = HWT905Accelerometer(SimpleNamespace(baudrate=115200), SimClock(), baud=115200, reader_thread=False)
    got: list = []

    def run() -> None:
        for t, data in inp.accel_bytes:
            acc.ingest(data, [(t, len(data))])
            got.extend(acc.read())
    cpu, _ = _time(run)
    return cpu, (np.array([s.t for s in got]), np.array([(s.ax, s.ay, s.az) for s in got]))


def _worker(inp: _Inputs) -> float:
    """Step generation of the motion plus the per-chunk telemetry the worker publishes and the
    UI's 20 Hz reads of it."""
    from drivers.rigconfig import Mechanics
    from shakebot_tui.engine.telemetry import Telemetry
    from shakebot_tui.motion.stepgen import generate_steps

    traj = inp.traj
    tel = Telemetry()
    n = max(1, int(round(ACCEL_HZ * CHUNK_S)))

    def run() -> None:
        generate_steps(traj, Mechanics().step_m)   # type: ignore[arg-type]
        every = int(round(1.0 / (UI_POLL_HZ * CHUNK_S)))
        for k in range(int(inp.duration_s / CHUNK_S)):
            tt = k * CHUNK_S + np.arange(n) / ACCEL_HZ
            z = np.zeros(n)
            tel.push(t=tt, commanded=z, measured=z, velocity=z, acceleration=z)
            tel.update(t=float(tt[-1]), position_m=0.1, commanded_m=0.1, velocity_mps=0.0, acceleration_mps2=0.0)
            if k % every == 0:
                tel.snapshot()
                tel.traces()
    cpu, _ = _time(run)
    return cpu


def _post(inp: _Inputs, cam: tuple[np.ndarray, np.ndarray], acc: tuple[np.ndarray, np.ndarray]) -> float:
    from shakebot_tui.perception.report import achieved_report

    tr = inp.traj
    cpu, _ = _time(lambda: achieved_report(tr.t, tr.x, tr.v, tr.a, camera=cam, accel=acc,   # type: ignore[attr-defined]
                                           t0=STILL_S, spectra=True))
    return cpu


def tracker_comparison(inp: _Inputs) -> tuple[float, float]:
    """CPU s per frame of the reader with the edge tracker and with cornerSubPix ROI detection in
    every frame (the pipeline before it), on the same frames, in the same process."""
    from drivers.rigconfig import CameraConfig
    from drivers.sim.camera_model import camera_truth
    from shakebot_tui.perception.intrinsics import CameraIntrinsics
    from shakebot_tui.perception.reader import PerceptionReader
    from shakebot_tui.perception.tags import TagTracker

    cfg = CameraConfig(fps=CAMERA_FPS)
    tr = camera_truth(cfg, {})
    intr = CameraIntrinsics(K=tr.K, dist=tr.dist, width=tr.width, height=tr.height)
    out = []
    for refine in ("edges", "subpix"):
        reader = PerceptionReader(SimpleNamespace(), intr, cfg.tag_size_m, cfg.tag_ids)   # type: ignore[arg-type]
        reader.tracker = TagTracker(cfg.tag_ids, refine=refine, intrinsics=intr)
        cpu, _ = _time(lambda: reader.process(inp.frames))
        out.append(cpu / max(len(inp.frames), 1))
    return out[0], out[1]


def measure(quick: bool = False) -> dict[str, float]:
    """CPU seconds of each host stage over one trial, and the trial's length (s)."""
    inp = _make_inputs(0.4, 0.08) if quick else _make_inputs(0.25, 0.2)
    with one_cv_thread():
        cam_cpu, cam, focus_cpu = _tracker(inp)
        edges, subpix = tracker_comparison(inp)
    acc_cpu, acc = _accelerometer(inp)
    return {"duration_s": inp.duration_s, "frames": float(len(inp.frames)), "tracker": cam_cpu,
            "reader_edges": edges, "reader_subpix": subpix,
            "accelerometer": acc_cpu, "worker": _worker(inp), "post": _post(inp, cam, acc) + focus_cpu}


def pi4_choice(per_frame_host_s: float, policy: BudgetPolicy | None = None) -> tuple[float, BudgetState]:
    """What the reader's budget does on a Pi 4 with this machine's per-frame tracker CPU (s):
    (the highest frame rate that fits the budget, frames/s; the state it settles in at CAMERA_FPS
    from every frame tracked: one 1 s window, the stamp filter counted in the per-frame cost)."""
    pol = policy or BudgetPolicy()
    per = per_frame_host_s * PI4_CORE_FACTOR
    fits = pol.budget_cores / per if per > 0 else float("inf")
    n = int(CAMERA_FPS)
    state = decide(pol, BudgetState(budget_cores=pol.budget_cores), fixed_s=0.0, tracked_s=per * n,
                   tracked=n, frames=n, span_s=n / CAMERA_FPS)
    return fits, state


def _budget_row(per_frame: float) -> BenchResult:
    fits, st = pi4_choice(per_frame)
    floor = "; even the 20 fps floor is over budget" if st.short else ""
    return BenchResult(
        "cpu.pi4_tracked_fps", st.processed_fps, "fps", f"the camera's {CAMERA_FPS:.0f} fps", CAMERA_FPS,
        st.processed_fps / CAMERA_FPS,
        f"a Pi 4 tracker at {per_frame * PI4_CORE_FACTOR * 1e3:.1f} ms/frame ({per_frame * 1e3:.2f} here x "
        f"{PI4_CORE_FACTOR}): the reader's {st.budget_cores:.2f}-core budget (perception.budget) holds up to "
        f"~{fits:.0f} fps; at {CAMERA_FPS:.0f} fps the console tracks 1 frame in {st.decimation} "
        f"({st.processed_fps:.0f} fps, {st.per_frame_s * st.processed_fps:.2f} core){floor}")


def run(quick: bool = False) -> list[BenchResult]:
    m = measure(quick)
    dur = m["duration_s"]
    live = ("tracker", "accelerometer", "worker")
    per_s = {k: m[k] / dur for k in (*live, "post")}
    total = sum(per_s[k] for k in live)
    pi4 = total * PI4_CORE_FACTOR
    split = ", ".join(f"{k} {per_s[k]:.3f}" for k in live)
    per_frame = m["tracker"] / max(m["frames"], 1.0)
    budget = TARGET_PI4_CORES / PI4_CORE_FACTOR - per_s["accelerometer"] - per_s["worker"]
    fits_fps = max(budget, 0.0) / per_frame if per_frame > 0 else float("inf")
    return [
        BenchResult("cpu.host_s_per_trial_s", total, "CPU s / trial s", "one core of this machine", 1.0,
                    1.0 / total if total > 0 else None,
                    f"live host pipeline during a {dur:.2f} s trial, {int(m['frames'])} frames at {CAMERA_FPS:.0f} "
                    f"fps, accelerometer {ACCEL_HZ:.0f} Hz; per stage: {split}; simulator rendering excluded "
                    f"(pre-rendered), OpenCV on one thread"),
        BenchResult("cpu.pi4_core_equivalent", pi4, "Pi 4 cores", "target", TARGET_PI4_CORES,
                    TARGET_PI4_CORES / pi4 if pi4 > 0 else None,
                    f"this machine's CPU x {PI4_CORE_FACTOR} (stated per-core factor, Cortex-A72 vs this core); "
                    f"target <= {TARGET_PI4_CORES} of the Pi 4's 4 cores; the tracker alone "
                    f"{per_s['tracker'] * PI4_CORE_FACTOR:.2f} ({per_frame * 1e3:.2f} ms/frame here): the budget "
                    f"holds up to ~{fits_fps:.0f} fps; Textual rendering not included"),
        BenchResult("cpu.reader_ms_per_frame", m["reader_edges"] * 1e3, "ms / frame",
                    "cornerSubPix ROI detection every frame", m["reader_subpix"] * 1e3,
                    m["reader_subpix"] / m["reader_edges"] if m["reader_edges"] > 0 else None,
                    "the perception reader (tags, displacement) per 1280x1024 frame, same frames, same "
                    "process: edge tracking (each tag decoded every 0.5 s) against decoding every tag in its "
                    "ROI every frame (the tracker before it)"),
        BenchResult("cpu.post_trial_s_per_trial_s", per_s["post"], "CPU s / trial s", "one core of this machine",
                    1.0, 1.0 / per_s["post"] if per_s["post"] > 0 else None,
                    f"after the motion (not live): fusion, peaks, spectra and the focus check of the trial; "
                    f"x {PI4_CORE_FACTOR} = "
                    f"{per_s['post'] * PI4_CORE_FACTOR * dur:.2f} Pi 4 CPU s for this trial"),
        _budget_row(per_frame),
    ]
