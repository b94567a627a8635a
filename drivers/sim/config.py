"""The `[sim]` table of a sim rig TOML parsed into frozen dataclasses (hidden truths included).

Only the tables this module owns are validated here: `[sim]` scalars, `[sim.truth]` (plant),
`[sim.truth.accelerometer]`, `[sim.faults]`. `[sim.camera]`, `[sim.truth.camera]`,
`[sim.truth.out_of_plane]` and `[sim.specimen]` belong to drivers/sim/camera_model.py,
drivers/sim/bed_pose.py and drivers/sim/specimen.py and are passed through.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Mapping

from drivers.validate import ConfigError, Section

# sub-tables parsed by other modules of drivers/sim
_FOREIGN_SIM = ("camera", "specimen")
_FOREIGN_TRUTH = ("camera", "out_of_plane")
ACCEL_FRAMES = ("time", "acc", "gyro", "angle", "mag")


@dataclass(frozen=True)
class PlantTruth:
    """Hidden mechanical truths of the simulated table."""

    belt_factor: float = 1.0037          # true metres per step = step_m * belt_factor
    backlash_m: float = 0.0              # total dead band of the belt/pulley, m
    natural_freq_hz: float = 30.0        # carriage-on-belt resonance, Hz
    damping_ratio: float = 0.06
    driver_lag_s: float = 0.004          # first-order command smoothing of the driver, s
    right_switch_offset_m: float = 0.0   # true right trip point minus the nominal travel, m
    switch_hysteresis_m: float = 0.0005  # a tripped switch releases this far back inside, m
    end_stop_overtravel_m: float = 0.012 # hard stops this far beyond each switch, m
    lost_steps: bool = True              # steps commanded beyond the motor's torque are lost
    torque_capacity: float = 1.0         # true torque / nominal motor_torque_nm
    estop_cuts_motor: bool = True        # while the e-stop or a driver alarm is active no step moves
    input_latency_s: float = 0.0         # an input edge reaches the callbacks this much later (the
                                         # GPIO library's thread; gpiozero ~0.1-1 ms), with that time


@dataclass(frozen=True)
class AccelTruth:
    """Hidden truths of the simulated HWT905."""

    misalignment_deg: tuple[float, float, float] = (0.0, 0.0, 0.0)  # roll, pitch, yaw of the mount
    bias_mps2: tuple[float, float, float] = (0.0, 0.0, 0.0)
    noise_mps2: float = 0.0              # white noise, standard deviation per sample and axis
    chip_clock_offset_s: float = 0.0     # chip clock minus rig clock, s
    chip_clock_ppm: float = 0.0          # chip clock rate error, parts per million
    temperature_c: float = 24.5
    usb_flush_s: float = 0.0             # USB-serial adapter latency timer: bytes reach the host in
                                         # bursts every usb_flush_s (FTDI default 0.016); 0 = at once


@dataclass(frozen=True)
class FaultSchedule:
    """Faults injected at given rig-clock times (s; None = never)."""

    estop_at_s: float | None = None
    estop_release_at_s: float | None = None
    alarm_at_s: float | None = None
    left_limit_at_s: float | None = None
    right_limit_at_s: float | None = None
    accel_unplug_at_s: float | None = None
    accel_garbage_at_s: float | None = None
    camera_lost_at_s: float | None = None
    camera_drop_rate: float = 0.0
    occluded_tag: int | None = None


@dataclass(frozen=True)
class SimConfig:
    realtime: bool = False
    seed: int = 0
    start_position_m: float = 0.15       # bed x at power-on (unknown to the host until homed)
    plant_rate_hz: float = 5000.0        # plant integration rate (true_acceleration sample rate)
    history_s: float = 120.0             # how much true motion the world remembers
    tick_hz: float = 200.0               # realtime mode: background world advance rate
    accel_frames: tuple[str, ...] = ("time", "acc", "angle")  # what the sim HWT905 outputs
    accel_port: str = "chunked-loop"     # "loop": pyserial's serial_for_url("loop://") as is
    truth: PlantTruth = field(default_factory=PlantTruth)
    accel: AccelTruth = field(default_factory=AccelTruth)
    faults: FaultSchedule = field(default_factory=FaultSchedule)


def _vec3(s: Section, name: str, lo: float, hi: float, default: tuple) -> tuple[float, float, float]:
    v = s.raw(name, list(default))
    allowed = f"must be a list of 3 numbers in [{lo:g}, {hi:g}]"
    if (not isinstance(v, (list, tuple)) or len(v) != 3
            or not all(isinstance(e, (int, float)) and not isinstance(e, bool) and lo <= e <= hi for e in v)):
        raise ConfigError(s.source, s.key(name), v, allowed)
    return (float(v[0]), float(v[1]), float(v[2]))


def _opt_time(s: Section, name: str) -> float | None:
    if s.raw(name, None) is None:
        return None
    return s.number(name, 0.0, 1e7, unit="s")


def _plant(s: Section) -> PlantTruth:
    d = PlantTruth()
    t = PlantTruth(
        belt_factor=s.number("belt_factor", 0.8, 1.2, d.belt_factor),
        backlash_m=s.number("backlash_m", 0.0, 0.005, d.backlash_m, unit="m"),
        natural_freq_hz=s.number("natural_freq_hz", 2.0, 500.0, d.natural_freq_hz, unit="Hz"),
        damping_ratio=s.number("damping_ratio", 0.01, 5.0, d.damping_ratio),
        driver_lag_s=s.number("driver_lag_s", 1e-4, 0.05, d.driver_lag_s, unit="s"),
        right_switch_offset_m=s.number("right_switch_offset_m", -0.02, 0.02, d.right_switch_offset_m, unit="m"),
        switch_hysteresis_m=s.number("switch_hysteresis_m", 0.0, 0.01, d.switch_hysteresis_m, unit="m"),
        end_stop_overtravel_m=s.number("end_stop_overtravel_m", 0.001, 0.1, d.end_stop_overtravel_m, unit="m"),
        lost_steps=s.boolean("lost_steps", d.lost_steps),
        torque_capacity=s.number("torque_capacity", 0.1, 10.0, d.torque_capacity),
        estop_cuts_motor=s.boolean("estop_cuts_motor", d.estop_cuts_motor),
        input_latency_s=s.number("input_latency_s", 0.0, 0.1, d.input_latency_s, unit="s"),
    )
    return t


def _accel(s: Section) -> AccelTruth:
    d = AccelTruth()
    a = AccelTruth(
        misalignment_deg=_vec3(s, "misalignment_deg", -30.0, 30.0, d.misalignment_deg),
        bias_mps2=_vec3(s, "bias_mps2", -5.0, 5.0, d.bias_mps2),
        noise_mps2=s.number("noise_mps2", 0.0, 5.0, d.noise_mps2, unit="m/s^2"),
        chip_clock_offset_s=s.number("chip_clock_offset_s", -1e6, 1e6, d.chip_clock_offset_s, unit="s"),
        chip_clock_ppm=s.number("chip_clock_ppm", -1000.0, 1000.0, d.chip_clock_ppm, unit="ppm"),
        temperature_c=s.number("temperature_c", -40.0, 85.0, d.temperature_c, unit="degC"),
        usb_flush_s=s.number("usb_flush_s", 0.0, 0.1, d.usb_flush_s, unit="s"),
    )
    s.finish()
    return a


def _faults(s: Section) -> FaultSchedule:
    tag = s.raw("occluded_tag", None)
    if tag is not None and (isinstance(tag, bool) or not isinstance(tag, int) or not 0 <= tag < 587):
        raise ConfigError(s.source, s.key("occluded_tag"), tag, "must be a tag36h11 id in [0, 586]")
    f = FaultSchedule(
        estop_at_s=_opt_time(s, "estop_at_s"),
        estop_release_at_s=_opt_time(s, "estop_release_at_s"),
        alarm_at_s=_opt_time(s, "alarm_at_s"),
        left_limit_at_s=_opt_time(s, "left_limit_at_s"),
        right_limit_at_s=_opt_time(s, "right_limit_at_s"),
        accel_unplug_at_s=_opt_time(s, "accel_unplug_at_s"),
        accel_garbage_at_s=_opt_time(s, "accel_garbage_at_s"),
        camera_lost_at_s=_opt_time(s, "camera_lost_at_s"),
        camera_drop_rate=s.number("camera_drop_rate", 0.0, 1.0, 0.0),
        occluded_tag=tag,
    )
    s.finish()
    return f


def parse_sim(sim: Mapping[str, Any], source: str = "<rig>", *, realtime: bool | None = None) -> SimConfig:
    """Validate cfg.sim (the raw `[sim]` table). `realtime` overrides the TOML's choice."""
    root = Section(source, dict(sim), "sim")
    d = SimConfig()
    rt = root.boolean("realtime", d.realtime)
    frames = root.raw("accel_frames", list(d.accel_frames))
    if (not isinstance(frames, list) or "acc" not in frames
            or not all(f in ACCEL_FRAMES for f in frames) or len(set(frames)) != len(frames)):
        raise ConfigError(source, "sim.accel_frames", frames,
                          f"must be a list of distinct names from {', '.join(ACCEL_FRAMES)} including \"acc\"")
    truth_s = root.sub("truth")
    plant = _plant(truth_s)
    accel = _accel(truth_s.sub("accelerometer"))
    for name in _FOREIGN_TRUTH:
        truth_s.raw(name)
    truth_s.finish()
    cfg = SimConfig(
        realtime=rt if realtime is None else bool(realtime),
        seed=root.integer("seed", 0, 2**32 - 1, d.seed),
        start_position_m=root.number("start_position_m", -0.1, 5.0, d.start_position_m, unit="m"),
        plant_rate_hz=root.number("plant_rate_hz", 1000.0, 50000.0, d.plant_rate_hz, unit="Hz"),
        history_s=root.number("history_s", 1.0, 3600.0, d.history_s, unit="s"),
        tick_hz=root.number("tick_hz", 10.0, 2000.0, d.tick_hz, unit="Hz"),
        accel_frames=tuple(sorted(frames, key=ACCEL_FRAMES.index)),
        accel_port=root.string("accel_port", d.accel_port, choices=("chunked-loop", "loop")),
        truth=plant,
        accel=accel,
        faults=_faults(root.sub("faults")),
    )
    for name in _FOREIGN_SIM:
        root.raw(name)
    root.finish()
    return cfg
