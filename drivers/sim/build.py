"""build_sim_rig(cfg) -> Rig: the simulated Shakebot assembled from a rig TOML.

The world (world.py: clock, plant, step output, inputs, faults) is made first; the accelerometer,
camera and rocking specimen attach to it. The camera (OpenCV) and the accelerometer (pyserial's
loop:// port) are imported only when the rig TOML enables them (a rig without them starts faster).
"""

from __future__ import annotations

from types import ModuleType
from typing import Any

from drivers.rigconfig import RigConfig
from drivers.rigtypes import Rig
from drivers.sim import specimen as spec_mod
from drivers.sim.config import parse_sim
from drivers.sim.world import SimWorld


def _sensor_modules(cfg: RigConfig) -> tuple[ModuleType | None, ModuleType | None]:
    """(camera, accelerometer) modules of drivers.sim this rig uses (None: disabled in the TOML)."""
    cam: ModuleType | None = None
    acc: ModuleType | None = None
    if cfg.camera.enabled:
        import drivers.sim.camera as cam
    if cfg.accelerometer.enabled:
        import drivers.sim.accelerometer as acc
    return cam, acc


def build_sim_rig(cfg: RigConfig, realtime: bool | None = None) -> Rig:
    """Build the simulated rig. `realtime` overrides `[sim] realtime` (False: fast virtual clock)."""
    sim = parse_sim(cfg.sim, cfg.source, realtime=realtime)
    cam_mod, acc_mod = _sensor_modules(cfg)
    cam_faults: Any = None
    if cam_mod is not None:
        cam_faults = cam_mod.CameraFaults()
        cam_faults.drop_rate = sim.faults.camera_drop_rate
        if sim.faults.occluded_tag is not None:
            cam_faults.occluded.add(sim.faults.occluded_tag)
    world = SimWorld(cfg, sim, cam_faults)
    accel = camera = specimen = None
    try:  # a bad [sim.camera] / [sim.specimen] table must not leave a ticking world behind
        if acc_mod is not None:
            accel = acc_mod.attach_accelerometer(world)
        if cam_mod is not None:
            camera = cam_mod.SimCamera(world.clock, world.true_position, cfg.camera, cfg.sim, faults=cam_faults,
                                       source=cfg.source)
        specimen = spec_mod.SimSpecimen(world.clock, world.true_acceleration, cfg.sim, source=cfg.source)
    except BaseException:
        if accel is not None:
            accel.close()
        world.close()
        raise
    return Rig(config=cfg, clock=world.clock, steps=world.steps, inputs=world.inputs, accel=accel,
               camera=camera, specimen=specimen, sim=world)
