"""Pure physics shared by the simulated rig and the analysis (no I/O, no devices, no sim state).

`rocking`: the Housner rigid rocking block (the simulated specimen plays it; the analysis predicts
with it); `rocking_ode`: its numerical integrator.
"""
