"""The rig TOML loaded into frozen dataclasses (SI units). The `[sim]` table stays raw: only
`drivers/sim` may interpret it (it holds the simulator's hidden truths)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any, Mapping, overload

from drivers.units import G as G  # re-exported: the rig's users take g from here
from drivers.validate import ConfigError, Section, load_toml

PROFILES_DIR = Path(__file__).resolve().parent.parent / "profiles"
DEFAULT_RIG = PROFILES_DIR / "rig-sim.toml"


@dataclass(frozen=True)
class Mechanics:
    """Mechanical limits of the table."""

    pulley_radius_m: float = 0.02591
    pulses_per_rev: int = 2000
    travel_between_switches_m: float = 0.385
    travel_margin_m: float = 0.01
    max_velocity_mps: float = 0.5
    max_acceleration_mps2: float = 11.8
    motor_torque_nm: float = 1.56
    torque_margin: float = 1.25
    carriage_mass_kg: float = 2.0
    max_specimen_mass_kg: float = 2.0
    min_step_interval_s: float = 5e-6
    dir_setup_s: float = 5e-6

    @property
    def step_m(self) -> float:
        """Nominal bed travel per motor pulse, m."""
        return 2.0 * math.pi * self.pulley_radius_m / self.pulses_per_rev

    def torque_acceleration_for(self, specimen_mass_kg: float) -> float:
        """What the motor can give carriage + specimen: tau / (r (m_carriage + m_specimen)) / margin, m/s^2."""
        force = self.motor_torque_nm / self.pulley_radius_m
        return force / (self.carriage_mass_kg + specimen_mass_kg) / self.torque_margin

    def max_acceleration_for(self, specimen_mass_kg: float) -> float:
        """The bed's limit: torque_acceleration_for, capped by the design maximum, m/s^2."""
        return min(self.torque_acceleration_for(specimen_mass_kg), self.max_acceleration_mps2)


@dataclass(frozen=True)
class StepperConfig:
    backend: str = "sim"  # sim | pigpio | lgpio
    step_pin: int = 18
    dir_pin: int = 20
    enable_pin: int | None = None
    pulse_width_s: float = 5e-6
    lookahead_s: float = 0.3
    invert_dir: bool = False


@dataclass(frozen=True)
class InputsConfig:
    backend: str = "sim"  # sim | gpiozero
    left_limit_pin: int = 27
    right_limit_pin: int = 17
    estop_pin: int | None = None
    alarm_pin: int | None = None
    active_low: bool = True
    debounce_s: float = 0.005
    # inputs wired normally closed: tripped = contact OPEN, so a broken wire reads as tripped
    normally_closed: tuple[str, ...] = ()


@dataclass(frozen=True)
class AccelerometerConfig:
    enabled: bool = True
    port: str = "/dev/ttyUSB0"
    baud: int = 115200
    rate_hz: float = 200.0


@dataclass(frozen=True)
class CameraConfig:
    enabled: bool = True
    source: str = "0"  # device index, /dev path or video file
    allow_stream: bool = False  # also open a URL or a GStreamer pipeline as camera.source
    width: int = 1280
    height: int = 1024
    fps: float = 100.0
    tag_size_m: float = 0.05
    tag_ids: tuple[int, ...] = (0, 1, 2, 3)
    latency_s: float = 0.0  # frame stamp minus the instant the scene was seen (measured), s
    rolling_shutter_s: float = 0.0  # sensor read-out, first row to last (the sensor's datasheet), s; 0 = global


@dataclass(frozen=True)
class FidelityConfig:
    """How closely a trial must follow its target (fractions of the target's PGA like for like
    at 25 Hz, PGV, PGD), and what the console does with a motion predicted to miss it: offer it
    for the operator to accept (default), or refuse it (strict = true, for labs that want that);
    shaping: with an identified plant, place the steps against it (the default) or round them."""

    pga: float = 0.03
    pgv: float = 0.02
    pgd: float = 0.02
    strict: bool = False
    shaping: bool = True   # steps shaped against the identified plant (false: rounded to the nearest)


@dataclass(frozen=True)
class RigConfig:
    kind: str
    name: str
    source: str
    mechanics: Mechanics
    stepper: StepperConfig
    inputs: InputsConfig
    accelerometer: AccelerometerConfig
    camera: CameraConfig
    sim: Mapping[str, Any] = field(default_factory=lambda: MappingProxyType({}))
    fidelity: FidelityConfig = field(default_factory=FidelityConfig)

    @property
    def simulated(self) -> bool:
        return self.kind == "sim"


def _mechanics(s: Section) -> Mechanics:
    d = Mechanics()
    m = Mechanics(
        pulley_radius_m=s.number("pulley_radius_m", 0.001, 0.5, d.pulley_radius_m, lo_open=True, unit="m"),
        pulses_per_rev=s.integer("pulses_per_rev", 200, 100_000, d.pulses_per_rev),
        travel_between_switches_m=s.number("travel_between_switches_m", 0.01, 5.0,
                                           d.travel_between_switches_m, unit="m"),
        travel_margin_m=s.number("travel_margin_m", 0.0, 0.2, d.travel_margin_m, unit="m"),
        max_velocity_mps=s.number("max_velocity_mps", 0.0, 5.0, d.max_velocity_mps, lo_open=True, unit="m/s"),
        max_acceleration_mps2=s.number("max_acceleration_mps2", 0.0, 100.0, d.max_acceleration_mps2,
                                       lo_open=True, unit="m/s^2"),
        motor_torque_nm=s.number("motor_torque_nm", 0.0, 100.0, d.motor_torque_nm, lo_open=True, unit="N m"),
        torque_margin=s.number("torque_margin", 1.0, 10.0, d.torque_margin),
        carriage_mass_kg=s.number("carriage_mass_kg", 0.0, 500.0, d.carriage_mass_kg, lo_open=True, unit="kg"),
        max_specimen_mass_kg=s.number("max_specimen_mass_kg", 0.0, 500.0, d.max_specimen_mass_kg, unit="kg"),
        min_step_interval_s=s.number("min_step_interval_s", 1e-7, 1e-2, d.min_step_interval_s, unit="s"),
        dir_setup_s=s.number("dir_setup_s", 0.0, 1e-3, d.dir_setup_s, unit="s"),
    )
    s.finish()
    if 2 * m.travel_margin_m >= m.travel_between_switches_m:
        raise ConfigError(s.source, s.key("travel_margin_m"), m.travel_margin_m,
                          "twice the margin must be less than travel_between_switches_m")
    return m


@overload
def _pin(s: Section, name: str, default: int) -> int: ...
@overload
def _pin(s: Section, name: str, default: None) -> int | None: ...
def _pin(s: Section, name: str, default: int | None) -> int | None:
    """The BCM pin `name` (TOML has no null: with an int default the result is an int)."""
    v = s.raw(name, default)
    if v is None:
        return None
    if isinstance(v, bool) or not isinstance(v, int) or not 0 <= v <= 53:
        raise ConfigError(s.source, s.key(name), v, "must be a BCM GPIO number in [0, 53]")
    return v


def _stepper(s: Section, kind: str) -> StepperConfig:
    d = StepperConfig()
    backends = ("sim",) if kind == "sim" else ("pigpio", "lgpio")
    c = StepperConfig(
        backend=s.string("backend", backends[0], choices=backends),
        step_pin=_pin(s, "step_pin", d.step_pin),
        dir_pin=_pin(s, "dir_pin", d.dir_pin),
        enable_pin=_pin(s, "enable_pin", None),
        pulse_width_s=s.number("pulse_width_s", 1e-6, 1e-3, d.pulse_width_s, unit="s"),
        lookahead_s=s.number("lookahead_s", 0.02, 5.0, d.lookahead_s, unit="s"),
        invert_dir=s.boolean("invert_dir", False),
    )
    s.finish()
    return c


def _inputs(s: Section, kind: str) -> InputsConfig:
    d = InputsConfig()
    backends = ("sim",) if kind == "sim" else ("gpiozero",)
    c = InputsConfig(
        backend=s.string("backend", backends[0], choices=backends),
        left_limit_pin=_pin(s, "left_limit_pin", d.left_limit_pin),
        right_limit_pin=_pin(s, "right_limit_pin", d.right_limit_pin),
        estop_pin=_pin(s, "estop_pin", None),
        alarm_pin=_pin(s, "alarm_pin", None),
        active_low=s.boolean("active_low", d.active_low),
        debounce_s=s.number("debounce_s", 0.0, 0.5, d.debounce_s, unit="s"),
        normally_closed=_input_names(s, "normally_closed"),
    )
    s.finish()
    return c


INPUT_NAMES = ("left_limit", "right_limit", "estop", "alarm")


def _input_names(s: Section, name: str) -> tuple[str, ...]:
    v = s.raw(name, [])
    if (not isinstance(v, list) or not all(isinstance(x, str) and x in INPUT_NAMES for x in v)
            or len(set(v)) != len(v)):
        raise ConfigError(s.source, s.key(name), v, f"must be a list of distinct input names from "
                                                    f"{', '.join(INPUT_NAMES)}")
    return tuple(v)


_BAUDS = (2400, 4800, 9600, 19200, 38400, 57600, 115200, 230400, 460800, 921600)


def _accel(s: Section) -> AccelerometerConfig:
    d = AccelerometerConfig()
    baud = s.raw("baud", d.baud)
    if baud not in _BAUDS:
        raise ConfigError(s.source, s.key("baud"), baud, f"must be one of {', '.join(map(str, _BAUDS))}")
    c = AccelerometerConfig(
        enabled=s.boolean("enabled", d.enabled),
        port=s.string("port", d.port),
        baud=int(baud),
        rate_hz=s.number("rate_hz", 0.1, 1000.0, d.rate_hz, unit="Hz"),
    )
    s.finish()
    return c


def _camera(s: Section) -> CameraConfig:
    d = CameraConfig()
    src = s.raw("source", d.source)
    if isinstance(src, bool) or not isinstance(src, (str, int)):
        raise ConfigError(s.source, s.key("source"), src, "must be a device index, a /dev path or a video file")
    allow_stream = s.boolean("allow_stream", d.allow_stream)
    if isinstance(src, str) and not allow_stream and ("://" in src or "!" in src or "\n" in src):
        raise ConfigError(s.source, s.key("source"), src,
                          "looks like a URL or a GStreamer pipeline, which is not opened: give a device index, "
                          "a /dev/video path or a video file (or set camera.allow_stream = true to open it)")
    ids = s.raw("tag_ids", list(d.tag_ids))
    if (not isinstance(ids, list) or not ids or len(ids) > 16
            or not all(isinstance(i, int) and not isinstance(i, bool) and 0 <= i < 587 for i in ids)
            or len(set(ids)) != len(ids)):
        raise ConfigError(s.source, s.key("tag_ids"), ids, "must be 1-16 distinct tag36h11 ids in [0, 586]")
    c = CameraConfig(
        enabled=s.boolean("enabled", d.enabled),
        source=str(src),
        allow_stream=allow_stream,
        width=s.integer("width", 64, 8192, d.width),
        height=s.integer("height", 64, 8192, d.height),
        fps=s.number("fps", 1.0, 1000.0, d.fps, unit="frames/s"),
        tag_size_m=s.number("tag_size_m", 0.001, 1.0, d.tag_size_m, unit="m"),
        tag_ids=tuple(ids),
        latency_s=s.number("latency_s", 0.0, 0.5, d.latency_s, unit="s"),
        rolling_shutter_s=s.number("rolling_shutter_s", 0.0, 0.1, d.rolling_shutter_s, unit="s"),
    )
    s.finish()
    return c


def _fidelity(s: Section) -> FidelityConfig:
    d = FidelityConfig()
    f = FidelityConfig(pga=s.number("pga", 0.001, 1.0, d.pga), pgv=s.number("pgv", 0.001, 1.0, d.pgv),
                       pgd=s.number("pgd", 0.001, 1.0, d.pgd), strict=s.boolean("strict", d.strict),
                       shaping=s.boolean("shaping", d.shaping))
    s.finish()
    return f


def parse_rig(data: Mapping[str, Any], source: str | Path = "<rig>") -> RigConfig:
    """Validate a parsed rig TOML document."""
    root = Section(source, data)
    kind = root.string("kind", choices=("sim", "pi"))
    cfg = RigConfig(
        kind=kind,
        name=root.string("name", "Shakebot"),
        source=str(source),
        mechanics=_mechanics(root.sub("mechanics")),
        stepper=_stepper(root.sub("stepper"), kind),
        inputs=_inputs(root.sub("inputs"), kind),
        accelerometer=_accel(root.sub("accelerometer")),
        camera=_camera(root.sub("camera")),
        sim=MappingProxyType(dict(root.sub("sim").data)),
        fidelity=_fidelity(root.sub("fidelity")),
    )
    if kind != "sim" and "sim" in data:
        raise ConfigError(source, "sim", "{...}", "a [sim] table is only allowed when kind = \"sim\"")
    root.finish()
    return cfg


def load_rig(path: str | Path | None = None) -> RigConfig:
    """Load and validate a rig TOML file (default: profiles/rig-sim.toml)."""
    p = Path(path) if path is not None else DEFAULT_RIG
    return parse_rig(load_toml(p, "file"), p)
