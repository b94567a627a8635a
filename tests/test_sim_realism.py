"""Issue 16 item 3 (in part): the simulator's realism effects against their own hidden settings
(varied), the position interlock at 60 ms camera latency with every effect on, and the realism
bench rows' structure."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from drivers.clock import ManualClock
from drivers.rigconfig import CameraConfig
from drivers.sim.camera import CameraFaults, SimCamera
from drivers.validate import ConfigError

_P = cv2.aruco.DetectorParameters()
_P.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
DETECTOR = cv2.aruco.ArucoDetector(cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_APRILTAG_36h11), _P)


def _cam(pos, **render):
    clock = ManualClock()
    return clock, SimCamera(clock, pos, CameraConfig(), {"camera": {"noise_std": 0.0, **render}}, CameraFaults())


def _centres(img) -> dict[int, np.ndarray]:
    c, ids, _ = DETECTOR.detectMarkers(img)
    return {int(i): q.reshape(4, 2).mean(0) for q, i in zip(c, ids.ravel())}


@pytest.mark.parametrize("readout_s,v", [(0.008, 0.5), (0.02, -0.3)])
def test_rolling_shutter_sees_each_row_at_its_read_out_instant(readout_s, v):
    """Each tag's centre moves by its image velocity x its row's read-out offset
    ((y / (H - 1) - 1/2) x read-out) from where a global shutter at the frame's instant puts it."""
    pos = lambda t: 0.19 + v * np.asarray(t, float)  # noqa: E731
    ck_g, glob = _cam(pos)
    ck_r, roll = _cam(pos, rolling_shutter_s=readout_s)
    ck_g.t = ck_r.t = 0.05
    g, r = glob.read()[-1], roll.read()[-1]
    dt = 0.004                                           # image velocity from two global frames
    ck2, later = _cam(lambda t: pos(np.asarray(t, float) + dt))
    ck2.t = 0.05
    g2 = later.read()[-1]
    cg, cr, c2 = _centres(g.image), _centres(r.image), _centres(g2.image)
    assert sorted(cr) == [0, 1, 2, 3]
    h = roll.height
    for i in cg:
        rate = (c2[i] - cg[i]) / dt                      # px/s
        expect = cg[i] + rate * (cg[i][1] / (h - 1) - 0.5) * readout_s
        assert np.abs(cr[i] - expect).max() < 0.15 + 0.05 * abs(v * readout_s) * 1700, (i, cr[i], expect)
    # and the rows really differ: top and bottom tags are displaced in opposite directions
    shift = {i: (cr[i] - cg[i])[0] for i in cg}
    assert np.sign(shift[0]) != np.sign(shift[3])


@pytest.mark.parametrize("jitter_s", [0.0005, 0.003])
def test_timestamp_jitter_moves_the_stamps_not_the_images(jitter_s):
    pos = lambda t: 0.1 + 0.4 * np.asarray(t, float)  # noqa: E731
    ck_a, exact = _cam(pos, max_queue=1000)
    ck_b, jittery = _cam(pos, max_queue=1000, timestamp_jitter_s=jitter_s)
    ck_a.t = ck_b.t = 2.0
    a, b = exact.read(), jittery.read()
    assert len(a) == len(b) == 201
    d = np.array([fb.t - fa.t for fa, fb in zip(a, b)])
    assert abs(np.std(d) / jitter_s - 1) < 0.15 and np.max(np.abs(d)) <= 3 * jitter_s + 1e-12
    assert all(np.array_equal(fa.image, fb.image) for fa, fb in zip(a[:3], b[:3]))  # same scene


def test_realism_keys_are_validated():
    for key, bad in (("rolling_shutter_s", 0.5), ("timestamp_jitter_s", -0.001), ("usb_burst_frames", 0),
                     ("usb_burst_frames", 2.5), ("exposure_slices", 2), ("exposure_slices", 4)):
        with pytest.raises(ConfigError, match=f"sim.camera.{key}"):
            _cam(lambda t: np.zeros_like(np.asarray(t, float)), **{key: bad})


def test_the_position_interlock_does_not_trip_at_60_ms_latency_with_every_effect(tmp_path):
    """0.5 g / 0.1 s (0.49 m/s: 60 ms of latency puts the frames ~30 mm behind the command), with
    motion blur, rolling shutter and stamp jitter on: the trial completes (no position_deviation)."""
    import tomllib

    from drivers.rig import build_rig
    from drivers.rigconfig import DEFAULT_RIG, parse_rig
    from shakebot_tui.engine.api import Engine, Home, MotionRequest, RunTrial, TrialCompleted
    from shakebot_tui.engine.states import State

    with open(DEFAULT_RIG, "rb") as fh:
        data = tomllib.load(fh)
    data["sim"]["start_position_m"] = 0.03
    data["sim"]["truth"]["camera"]["latency_s"] = 0.06
    data["sim"]["camera"].update(exposure_s=0.01, rolling_shutter_s=0.01, timestamp_jitter_s=0.001)
    rig = build_rig(parse_rig(data, DEFAULT_RIG), realtime=False)
    eng = Engine(rig, data_dir=tmp_path, session_name="cam", use_camera=True)
    eng.start()
    try:
        eng.submit(Home())
        assert eng.wait_idle(60) and eng.state is State.READY
        eng.submit(RunTrial(MotionRequest("pulse", pga_g=0.5, pgv_pga_s=0.1), accept_nominal=True))
        assert eng.wait_idle(240)
        row = [e for e in eng.poll_events() if isinstance(e, TrialCompleted)][0].row
    finally:
        eng.shutdown()
        rig.close()
    assert row["outcome"] == "completed", row["reason"]


def test_realism_bench_rows(capsys, monkeypatch):
    """The rows' structure (a stand-in for the rendering keeps it quick): one per effect and all
    together, each the new pipeline against the one before it (cornerSubPix) under the same effect."""
    from shakebot_tui import cli
    from shakebot_tui.benchmarks import MODULES, realism

    assert "realism" in MODULES
    names = list(realism.EFFECTS)
    new = {n: (5e-6 * (k + 1), 2e-5 * (k + 1), 4e-6) for k, n in enumerate(names)}
    new["motion_blur"] = (1e-4, 4e-4, 1e-4)
    old = {n: (3e-5 * (k + 1), 2e-4 * (k + 1), 3e-5) for k, n in enumerate(names)}
    monkeypatch.setattr(realism, "accuracy", lambda name, refine="edges", **kw: (new if refine == "edges" else old)[name])
    assert cli.main(["bench", "--quick", "--json", "--only", "realism"]) == 0
    rows = {r["name"]: r for r in json.loads(capsys.readouterr().out)["benchmarks"]}
    assert set(rows) == {f"realism.{n}_rms_mm" for n in names} and {"clean", "all"} <= set(names)
    for n in names:
        r = rows[f"realism.{n}_rms_mm"]
        assert r["value"] == pytest.approx(new[n][0] * 1e3) and r["baseline_value"] == pytest.approx(old[n][0] * 1e3)
        assert r["ratio"] == pytest.approx(old[n][0] / new[n][0])
        assert f"max {new[n][1] * 1e3:.3f} mm" in r["note"] and f"max {old[n][1] * 1e3:.3f}" in r["note"]
    assert "misses" in rows["realism.motion_blur_rms_mm"]["note"]
    assert "meets" in rows["realism.rolling_shutter_rms_mm"]["note"]


def test_errors_metric_against_a_known_answer():
    """realism.errors on synthetic displacements: a pure 40 ms delay is 0 after alignment and
    v x 40 ms before it; a scale error is removed by the sigma fit."""
    from shakebot_tui.benchmarks.detection import _bed
    from shakebot_tui.benchmarks.realism import errors

    bed = _bed(2.0)
    t = np.arange(0.0, 2.4, 0.01)
    ref = float(bed(np.array([0.0]))[0])
    d = (bed(t - 0.04) - ref) / 1.006            # raw tags: delayed and 0.6 % small
    rms, mx, aligned = errors(d, t, bed, 0.04)
    assert aligned < 1e-6
    v = np.abs(np.gradient(bed(t), t))
    assert mx == pytest.approx(np.max(v[t >= 0.45]) * 0.04, rel=0.1)


@pytest.mark.parametrize("latency_s", [0.025, 0.055])
def test_a_known_camera_latency_is_removed_from_the_displacement_stamps(latency_s):
    """The rig file's camera.latency_s: PerceptionReader stamps each displacement at the instant the
    frame saw (its stamp minus the latency), so a moving bed's track matches the truth at those
    stamps (hidden latency varied); without it the track trails by v x latency."""
    from drivers.sim.camera_model import camera_truth
    from shakebot_tui.perception.intrinsics import CameraIntrinsics
    from shakebot_tui.perception.reader import PerceptionReader

    v = 0.3
    pos = lambda t: 0.12 + v * np.clip(np.asarray(t, float) - 0.1, 0.0, None)  # noqa: E731
    clock = ManualClock()
    sim = {"camera": {"max_queue": 1000}, "truth": {"camera": {"latency_s": latency_s}}}
    cam = SimCamera(clock, pos, CameraConfig(), sim, CameraFaults())
    clock.t = 0.4
    frames = cam.read()
    tr = camera_truth(CameraConfig(), sim)
    intr = CameraIntrinsics(K=tr.K, dist=tr.dist, width=tr.width, height=tr.height)
    out = {}
    for known in (0.0, latency_s):
        reader = PerceptionReader(cam, intr, 0.05, (0, 1, 2, 3), sigma=tr.tag_size_m / 0.05,
                                  x_ref_m=0.12, latency_s=known)
        ds = reader.process(frames)
        t = np.array([d.t for d in ds])
        x = np.array([d.x_m for d in ds])
        d, truth = x - 0.12, pos(t) - 0.12
        scale = float(d @ truth / (truth @ truth))     # the detector's corner bias: sigma's job
        out[known] = np.abs(d / scale - truth)[t > 0.15]
    assert np.median(out[latency_s]) < 1e-4, np.median(out[latency_s])
    assert np.median(out[0.0]) > 0.3 * v * latency_s, np.median(out[0.0])


@pytest.mark.parametrize("v, exposure_s", [(0.45, 0.004), (-0.8, 0.01)])
def test_the_smeared_render_is_the_exposure_s_time_average(v, exposure_s):
    """exposure_slices = 1 smears one render by the bed's travel over the exposure: against the
    true motion blur (the average of 25 renders spread over the exposure) it is within 1 grey level
    on the bed, where the unblurred render is off by several (and three renders are coarser)."""
    from drivers.sim.image_effects import box_kernel

    pos = lambda t: 0.19 + v * (np.asarray(t, float) - 0.05)     # noqa: E731 - a steady speed
    frames = {}
    for slices in (1, 3):
        clock, cam = _cam(pos, exposure_s=exposure_s, exposure_slices=slices)
        cam.truth = type(cam.truth)(**{**cam.truth.__dict__, "latency_s": 0.0})
        clock.t = 0.05
        frames[slices] = cam.read()[-1].image.astype(float)
    c = cam.truth.centre_position_m
    ts = 0.05 + (np.arange(25) + 0.5) / 25 * exposure_s - exposure_s / 2
    truth = np.mean([cam.scene.render(float(pos(np.array([t]))[0]) - c).astype(float) for t in ts], axis=0)
    sharp = cam.scene.render(float(pos(np.array([0.05]))[0]) - c).astype(float)
    box = cam.scene.bed_box(float(pos(np.array([0.05]))[0]) - c)
    y0, y1, x0, x1 = box
    err = {k: float(np.abs(f - truth)[y0:y1, x0:x1].mean()) for k, f in frames.items()}
    err_sharp = float(np.abs(sharp - truth)[y0:y1, x0:x1].mean())
    assert err[1] < 1.0 and err_sharp > 3 * err[1] and err[3] > err[1], (err, err_sharp)
    k = box_kernel(3.4)      # 3 whole taps and 0.2 at each end, symmetric
    assert k.sum() == pytest.approx(1.0) and np.allclose(k, k[::-1]) and k * 3.4 == pytest.approx([0.2, 1, 1, 1, 0.2])
