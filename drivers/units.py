"""Physical constants shared by the rig config, the drivers and the pure physics (SI units)."""

G = 9.80665  # standard gravity, m/s^2
