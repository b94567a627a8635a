"""The Housner specimen inside the simulated rig: a cosine pulse played through the real step
generator and plant topples the shipped block above its boundary and not below it."""

import dataclasses

from drivers.rig import build_rig
from drivers.rigconfig import load_rig
from drivers.physics.rocking import cosine_pulse_overturn_boundary
from shakebot_tui.motion import pulses as motion
from shakebot_tui.motion import stepgen


def _play(rig, pga_g, kappa):
    traj = motion.cosine_pulse(pga_g, kappa)
    sch = stepgen.generate_steps(traj, rig.config.mechanics.step_m)
    rig.specimen.reset()
    t0 = rig.clock.now() + 0.05
    rig.steps.queue(sch.times_s + t0, sch.dirs)
    rig.clock.sleep(traj.duration_s + 0.6)
    return rig.specimen.response()


def test_sim_rig_specimen_topples_above_the_housner_boundary_only():
    cfg = load_rig()  # the shipped sim rig, camera and accelerometer off (not needed here)
    cfg = dataclasses.replace(cfg, camera=dataclasses.replace(cfg.camera, enabled=False),
                              accelerometer=dataclasses.replace(cfg.accelerometer, enabled=False))
    rig = build_rig(cfg, realtime=False)
    try:
        assert rig.specimen is not None
        geo = rig.specimen.geometry
        (pt,) = cosine_pulse_overturn_boundary(geo.half_width_m, geo.half_height_m, [0.05],
                                               geo.restitution, pga_max_g=1.0)
        assert _play(rig, 0.8 * pt.pga_g, 0.05) == "balanced"
        assert rig.specimen.last_result.rocked  # it did rock: 0.8 x boundary > uplift 0.25 g
        assert _play(rig, 1.3 * pt.pga_g, 0.05) == "toppled"
    finally:
        rig.close()
