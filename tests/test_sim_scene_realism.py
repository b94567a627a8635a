"""Issue 16 item 3 (in part): the simulator's MJPEG artefacts, lighting drift and out-of-plane bed
motion against their own hidden settings (varied), and the displacement through SimCamera +
TagTracker + DisplacementEstimator against the sim's true bed position under each of them
(targets RMS <= 0.1 mm, max <= 0.3 mm; virtual SimClock, no wall clock)."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from drivers.clock import ManualClock
from drivers.rigconfig import CameraConfig
from drivers.sim.bed_pose import G, bed_pose, out_of_plane_truth
from drivers.sim.camera import CameraFaults, SimCamera
from drivers.sim.camera_model import rot_x, rot_y
from drivers.sim.clock import SimClock
from drivers.sim.config import parse_sim
from drivers.validate import ConfigError
from shakebot_tui.benchmarks.detection import _bed
from shakebot_tui.benchmarks.realism import errors
from shakebot_tui.perception.displacement import DisplacementEstimator
from shakebot_tui.perception.intrinsics import CameraIntrinsics
from shakebot_tui.perception.tags import TagTracker

_P = cv2.aruco.DetectorParameters()
_P.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
DETECTOR = cv2.aruco.ArucoDetector(cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_APRILTAG_36h11), _P)
PULSE_S = 1.2     # the bench's trial (holds, then a 0.28 m cosine stroke), shortened: peak 0.39 g


def _still(x: float):
    return lambda t: np.full_like(np.asarray(t, float), x)


def _frame(pos, render: dict | None = None, oop: dict | None = None, t: float = 0.05) -> tuple[SimCamera, np.ndarray]:
    clock = ManualClock()
    sim = {"camera": {"noise_std": 0.0, **(render or {})}, "truth": {"out_of_plane": oop or {}}}
    cam = SimCamera(clock, pos, CameraConfig(), sim, CameraFaults())
    clock.t = t
    return cam, cam.read()[-1].image


def _centres(img: np.ndarray) -> dict[int, np.ndarray]:
    c, ids, _ = DETECTOR.detectMarkers(img)
    return {int(i): q.reshape(4, 2).mean(0) for q, i in zip(c, ids.ravel())} if ids is not None else {}


# -- the effects' keys ---------------------------------------------------------------------------

@pytest.mark.parametrize("table,key,bad", [
    ("camera", "jpeg_quality", 101), ("camera", "jpeg_quality", 50.5), ("camera", "gain_drift", -0.1),
    ("camera", "gain_period_s", 0.0), ("camera", "light_gradient", 2.0),
    ("out_of_plane", "heave_m", 0.01), ("out_of_plane", "pitch_deg", 5.0), ("out_of_plane", "wavelength_m", 0.0),
    ("out_of_plane", "roll_per_g_deg", 3.0), ("out_of_plane", "tilt_deg", 0.1)])
def test_the_new_keys_are_validated(table, key, bad):
    sim = {"camera": {key: bad}} if table == "camera" else {"truth": {"out_of_plane": {key: bad}}}
    path = "sim.camera" if table == "camera" else "sim.truth.out_of_plane"
    with pytest.raises(ConfigError, match=f"{path}.{key}"):
        SimCamera(ManualClock(), _still(0.19), CameraConfig(), sim, CameraFaults())


def test_the_effects_are_off_by_default_and_the_rig_parser_passes_the_new_table_through():
    cam, _ = _frame(_still(0.19))
    r = cam.render_cfg
    assert (r.jpeg_quality, r.gain_drift, r.light_gradient) == (0, 0.0, 0.0)
    assert not cam.out_of_plane.enabled
    parse_sim({"truth": {"out_of_plane": {"heave_m": 0.0002}}})        # owned by drivers.sim.bed_pose


# -- the effects change the frames as their hidden settings say ------------------------------------

@pytest.mark.parametrize("quality", [40, 75, 95])
def test_mjpeg_leaves_8x8_block_artefacts_growing_as_the_quality_drops(quality):
    _, raw = _frame(_still(0.19))
    _, jpg = _frame(_still(0.19), {"jpeg_quality": quality})
    _, worse = _frame(_still(0.19), {"jpeg_quality": quality - 30})
    err = np.abs(jpg.astype(int) - raw)
    assert 0.01 < err.mean() < np.abs(worse.astype(int) - raw).mean()
    # the error steps across the 8x8 block boundaries more than inside the blocks
    step = np.abs(np.diff(jpg.astype(int) - raw.astype(int), axis=1)).mean(0)
    at_edges, inside = step[7::8].mean(), np.delete(step, np.s_[7::8]).mean()
    assert at_edges > 1.1 * inside, (at_edges, inside)


@pytest.mark.parametrize("drift,period_s,t", [(0.2, 0.4, 0.1), (0.1, 1.6, 1.2), (0.3, 0.8, 0.4)])
def test_lighting_drift_scales_the_grey_levels_with_the_hidden_gain(drift, period_s, t):
    """The bed's grey level at instant t is (1 + drift sin(2 pi t / period)) x the steady one (no
    gradient, noise off, levels below saturation)."""
    _, ref = _frame(_still(0.19), {"bed_level": 120, "background_level": 40}, t=t)
    _, lit = _frame(_still(0.19), {"bed_level": 120, "background_level": 40, "gain_drift": drift,
                                   "gain_period_s": period_s}, t=t)
    gain = 1 + drift * math.sin(2 * math.pi * t / period_s)
    bed = (ref > 60) & (ref < 150)
    assert lit[bed].astype(float).mean() / ref[bed].mean() == pytest.approx(gain, abs=0.01)


@pytest.mark.parametrize("gradient", [0.2, 0.6])
def test_the_illumination_gradient_brightens_one_side_of_the_image(gradient):
    """Over the bed (the lit region: the flat background around it is never measured) the grey
    levels grow across the image by the gradient: 1 - g/2 at the left edge to 1 + g/2 at the right."""
    cam, ref = _frame(_still(0.19), {"bed_level": 120, "background_level": 40})
    _, lit = _frame(_still(0.19), {"bed_level": 120, "background_level": 40, "light_gradient": gradient})
    w = ref.shape[1]
    y0, y1, x0, x1 = cam.scene.bed_box(0.19 - cam.truth.centre_position_m)
    ratio = lit.astype(float)[y0:y1, x0:x1] / np.maximum(ref[y0:y1, x0:x1], 1)
    bed = ref[y0:y1, x0:x1] > 60
    keep = bed.sum(0) >= 20                       # columns that cross the bed plate
    mean = np.array([ratio[:, j][bed[:, j]].mean() for j in np.flatnonzero(keep)])
    slope = np.polyfit(np.arange(x0, x1)[keep], mean, 1)[0]
    assert slope * (w - 1) == pytest.approx(gradient, abs=0.03)
    assert np.array_equal(lit[:, :max(x0 - 8, 1)], ref[:, :max(x0 - 8, 1)])   # outside the bed: untouched


def _projected_centres(cam: SimCamera, x_m: float, pose: tuple[float, float, float]) -> dict[int, np.ndarray]:
    """Tag centres projected through the true camera for the bed at offset x_m and pose."""
    tr, heave, pitch, roll = cam.truth, *pose
    R = tr.R @ rot_x(roll) @ rot_y(pitch)
    t = tr.t + tr.R @ np.array([x_m, 0.0, heave])
    out = {}
    for i in cam.cfg.tag_ids:
        obj = np.column_stack([cam.scene.tag_corners_bed(i), np.zeros(4)])
        p, _ = cv2.projectPoints(obj, cv2.Rodrigues(R)[0], t, tr.K, tr.dist)
        out[i] = p.reshape(4, 2).mean(0)
    return out


@pytest.mark.parametrize("oop,x", [({"heave_m": 0.004}, 0.26), ({"pitch_deg": 1.5, "wavelength_m": 10.0}, 0.19),
                                   ({"roll_deg": 1.5, "heave_m": -0.003, "wavelength_m": 0.7}, 0.12)])
def test_the_bed_is_rendered_at_its_out_of_plane_pose(oop, x):
    """The tags move (several px at these exaggerated poses) where the true camera projects the
    tilted, heaved bed: detected shift = projected shift within 0.1 px."""
    cam, flat = _frame(_still(x))
    _, moved = _frame(_still(x), oop=oop)
    off = x - cam.truth.centre_position_m
    pose = tuple(float(v[0]) for v in bed_pose(out_of_plane_truth({"truth": {"out_of_plane": oop}}), np.array([off])))
    p_flat, p_moved = _projected_centres(cam, off, (0.0, 0.0, 0.0)), _projected_centres(cam, off, pose)
    d_flat, d_moved = _centres(flat), _centres(moved)
    shifts = []
    for i in cam.cfg.tag_ids:
        expect, got = p_moved[i] - p_flat[i], d_moved[i] - d_flat[i]
        assert np.abs(got - expect).max() < 0.1, (i, got, expect)
        shifts.append(float(np.linalg.norm(expect)))
    assert max(shifts) > 1.0


def test_carriage_rocking_follows_the_bed_acceleration():
    """pitch = k a with a from the bed position (x = 0.19 + A sin(w t)): at the trough of the
    motion a = +A w^2, at the crest -A w^2 (to the 4 ms backward difference's lag)."""
    A, w, k = 0.05, 2 * math.pi * 1.5, 0.8          # m, rad/s, deg/g
    pos = lambda t: 0.19 + A * np.sin(w * np.asarray(t, float))  # noqa: E731
    clock = SimClock()
    cam = SimCamera(clock, pos, CameraConfig(), {"truth": {"out_of_plane": {"pitch_per_g_deg": k}}}, CameraFaults())
    seen = np.array([0.75 / 1.5, 0.25 / 1.5])       # sin = -1 (a = +A w^2), +1 (a = -A w^2)
    poses = cam._poses(seen)
    assert poses is not None and poses.shape == (2, 1, 3)
    expect = math.radians(k) * A * w ** 2 / G
    assert poses[:, 0, 1] == pytest.approx([expect, -expect], rel=0.02)
    assert np.all(poses[:, 0, [0, 2]] == 0.0)


# -- perception under the effects ---------------------------------------------------------------

def _trial(render: dict | None = None, oop: dict | None = None, fps: float = 100.0):
    """The bench's trial through SimCamera + TagTracker: (detections, stamps, camera, bed)."""
    clock = SimClock()
    bed = _bed(PULSE_S)
    sim = {"camera": {"max_queue": 10_000, **(render or {})},
           "truth": {"camera": {"latency_s": 0.0}, "out_of_plane": oop or {}}}
    cam = SimCamera(clock, bed, CameraConfig(fps=fps), sim, CameraFaults())
    clock.advance_to(0.4 + PULSE_S)
    frames = cam.read()
    tracker = TagTracker(cam.cfg.tag_ids)
    return [tracker.detect(f.image, f.t) for f in frames], np.array([f.t for f in frames]), cam, bed


def _accuracy(trial, method: str = "plane") -> tuple[float, float]:
    """(RMS, max) displacement error, m, against the sim's true bed (sigma fitted on the holds)."""
    dets, t, cam, bed = trial
    tr = cam.truth
    est = DisplacementEstimator(CameraIntrinsics(K=tr.K, dist=tr.dist, width=tr.width, height=tr.height),
                                cam.cfg.tag_size_m, method=method)
    est.set_reference(dets[:8])
    meas = [est.measure(d) for d in dets]
    d = np.array([m[0] if m is not None else np.nan for m in meas])
    rms, mx, _ = errors(d, t, bed, tr.latency_s)
    return rms, mx


def _meets(rms: float, mx: float) -> bool:
    return rms <= 1e-4 and mx <= 3e-4


@pytest.mark.parametrize("render", [
    {"jpeg_quality": 50}, {"jpeg_quality": 80, "noise_std": 4.0}, {"jpeg_quality": 95},
    {"gain_drift": 0.15, "gain_period_s": 0.5},
    {"gain_drift": 0.3, "gain_period_s": 1.3, "light_gradient": 0.3},
    {"light_gradient": 0.6, "bed_level": 150},
    {"jpeg_quality": 70, "gain_drift": 0.25, "gain_period_s": 0.7, "light_gradient": 0.4}])
def test_displacement_meets_the_targets_under_mjpeg_and_lighting_drift(render):
    """The default in-plane solve, no tag lost in any frame."""
    trial = _trial(render)
    assert all(len(d) == 4 for d in trial[0]), "a tag dropped out"
    rms, mx = _accuracy(trial)
    assert _meets(rms, mx), (rms, mx)


@pytest.mark.parametrize("oop", [
    {"heave_m": 0.0001, "pitch_deg": 0.02, "wavelength_m": 0.5},
    {"heave_m": 0.0003, "pitch_deg": 0.1, "roll_deg": 0.1, "wavelength_m": 0.3},
    {"heave_m": -0.0002, "pitch_per_g_deg": 0.3, "roll_per_g_deg": 0.1},
    {"heave_m": 0.0003, "pitch_deg": 0.08, "roll_deg": 0.05, "wavelength_m": 0.2, "pitch_per_g_deg": 0.1}])
def test_displacement_meets_the_targets_under_out_of_plane_motion(oop):
    """Both solves at the amplitudes a rail and a carriage plausibly have; plane_tilt well within."""
    trial = _trial(oop=oop)
    plane, tilt = _accuracy(trial, "plane"), _accuracy(trial, "plane_tilt")
    assert _meets(*plane), plane
    assert tilt[0] <= 0.03e-3 and tilt[1] <= 0.1e-3, tilt


def test_the_in_plane_solve_misses_under_a_badly_bent_rail_and_plane_tilt_meets():
    """0.5 deg pitch, 0.2 deg roll and 0.3 mm heave along the rail: the old solver takes the
    perspective of the tilted tags for displacement; the 5-unknown solve does not."""
    trial = _trial(oop={"heave_m": 0.0003, "pitch_deg": 0.5, "roll_deg": 0.2, "wavelength_m": 0.3})
    assert not _meets(*_accuracy(trial, "plane"))
    assert _meets(*_accuracy(trial, "plane_tilt"))


def test_everything_together_with_plane_tilt():
    rms, mx = _accuracy(_trial({"jpeg_quality": 60, "gain_drift": 0.2, "gain_period_s": 0.9, "light_gradient": 0.3},
                               {"heave_m": 0.0003, "pitch_deg": 0.1, "roll_deg": 0.1, "pitch_per_g_deg": 0.2}),
                        "plane_tilt")
    assert _meets(rms, mx), (rms, mx)


@pytest.mark.parametrize("tilt", [False, True])
def test_plane_solve_recovers_a_known_motion_from_exact_projections(tilt):
    """Pure maths: corners of a plane 0.62 m away shifted (12 mm, -3 mm) in-plane, and with tilt
    also heaved 0.4 mm and tilted 0.2 / -0.3 deg: the in-plane solve is exact without out-of-plane
    motion, plane_tilt recovers all five unknowns with it (in-plane linearisation error < 1 um)."""
    from shakebot_tui.perception.displacement import plane_linearisation, plane_solve

    R = rot_x(math.radians(0.6)) @ rot_y(math.radians(-0.4))
    t = np.array([0.004, -0.003, 0.62])
    P = np.array([[a + da, b + db] for a in (-0.13, 0.13) for b in (-0.1, 0.1)
                  for da, db in ((-0.025, -0.025), (0.025, -0.025), (0.025, 0.025), (-0.025, 0.025))])
    q_true = np.array([0.012, -0.003, 0.0004, math.radians(0.2), math.radians(-0.3)]) if tilt else \
        np.array([0.012, -0.003])
    heave, tx, ty = (q_true[2], q_true[3], q_true[4]) if tilt else (0.0, 0.0, 0.0)
    Rb = R @ rot_x(tx) @ rot_y(ty)                    # bed rotated about the plane origin
    X = np.column_stack([P, np.zeros(len(P))]) @ Rb.T + t + R @ np.array([q_true[0], q_true[1], heave])
    n = X[:, :2] / X[:, 2:3]
    q = plane_solve(plane_linearisation(R, t, P, tilt=tilt), n)
    assert np.abs(q[:2] - q_true[:2]).max() < 1e-6
    if tilt:
        # the tilts' second-order in-plane shrink (a ty^2 / 2, ~2 um) looks like a few um of heave
        assert q[2] == pytest.approx(heave, abs=1e-5) and q[3:] == pytest.approx(q_true[3:], abs=2e-5)
        assert np.abs(plane_solve(plane_linearisation(R, t, P), n)[:2] - q_true[:2]).max() > 2e-5  # the old solve
