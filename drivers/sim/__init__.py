"""The simulated Shakebot (digital twin): clock, belt/bed plant, step output, inputs, accelerometer
byte stream, fault injection (this package), camera renderer and rocking specimen (camera.py,
specimen.py; its physics is drivers.physics.rocking). `drivers.sim.world.build_sim_rig(cfg)` builds the whole rig.

Only this package reads the rig TOML's `[sim]` table: it holds the simulator's hidden truths.
"""
