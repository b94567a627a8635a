"""The simulated Shakebot (digital twin): clock, belt/bed plant, step output, inputs, accelerometer
byte stream, fault injection (this package), camera renderer and rocking specimen (camera.py,
specimen.py; its physics is drivers.physics.rocking). `drivers.sim.build.build_sim_rig(cfg)` builds
the whole rig; the devices reach the world through the Protocols in links.py, never world.py.

Only this package reads the rig TOML's `[sim]` table: it holds the simulator's hidden truths.
"""
