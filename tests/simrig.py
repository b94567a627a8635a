"""Test helper: the shipped simulated rig powered on at a chosen bed position (short homing)."""

from __future__ import annotations

import tomllib

from drivers.rig import Rig, build_rig
from drivers.rigconfig import DEFAULT_RIG, parse_rig


def sim_rig(start_m: float = 0.03, *, realtime: bool = False, truth: dict | None = None,
            camera: bool | None = None, camera_truth: dict | None = None, fidelity: dict | None = None) -> Rig:
    """profiles/rig-sim.toml with [sim] start_position_m = start_m (m), fast clock unless realtime;
    truth / camera_truth update [sim.truth] / [sim.truth.camera] (hidden truths varied by a test),
    camera turns the camera on or off, fidelity sets the rig's [fidelity] keys."""
    with open(DEFAULT_RIG, "rb") as fh:
        data = tomllib.load(fh)
    data["sim"]["start_position_m"] = start_m
    data["sim"]["truth"].update(truth or {})
    data["sim"]["truth"]["camera"].update(camera_truth or {})
    if camera is not None:
        data["camera"]["enabled"] = camera
    if fidelity:
        data.setdefault("fidelity", {}).update(fidelity)
    return build_rig(parse_rig(data, DEFAULT_RIG), realtime=realtime)
