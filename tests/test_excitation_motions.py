"""The identification's excitations as motions an operator plays (kinds sine / sweep / noise):
validated requests naming the field, shapes against their definitions (a sine's exact amplitude,
a sweep and noise within the rig's velocity and travel, noise inside its band, rest to rest),
the same envelope check, the CLIs, and a compensated sine whose TRUE bed amplitude (the
simulator's) is what was asked."""

import json

import numpy as np
import pytest

from drivers.rigconfig import G, load_rig
from shakebot_tui import cli
from shakebot_tui.motion.excitation import excitation_motion
from shakebot_tui.motion.plan import merge_window_s, plan_motion
from shakebot_tui.motion.request import MotionRequest

CFG = load_rig()


@pytest.mark.parametrize("kw, named", [
    (dict(kind="sine", pga_g=0.3, duration_s=2.0), "freq_hz"),
    (dict(kind="sine", pga_g=0.3, freq_hz=5.0, freq_end_hz=9.0, duration_s=2.0), "freq_end_hz"),
    (dict(kind="sweep", pga_g=0.3, freq_hz=5.0, duration_s=2.0), "freq_end_hz"),
    (dict(kind="noise", pga_g=0.3, freq_hz=5.0, freq_end_hz=4.0, duration_s=2.0), "freq_end_hz"),
    (dict(kind="sweep", pga_g=0.3, freq_hz=1.0, freq_end_hz=9.0, duration_s=500.0), "duration_s"),
    (dict(kind="sine", pga_g=-1.0, freq_hz=5.0, duration_s=2.0), "pga_g"),
    (dict(kind="noise", pga_g=0.3, freq_hz=1.0, freq_end_hz=9.0, duration_s=2.0, seed=-3), "seed"),
    (dict(kind="sine", pga_g=0.3, freq_hz=5.0, duration_s=2.0, fit=True), "fit"),
    (dict(kind="pulse", pga_g=0.3, pgv_pga_s=0.1, freq_hz=5.0), "freq_hz"),
])
def test_bad_excitation_requests_name_the_field(kw, named):
    with pytest.raises(ValueError, match=named):
        MotionRequest(**kw)


def test_a_sine_has_the_amplitude_asked_and_ends_at_rest():
    tr = excitation_motion("sine", 0.3 * G, 5.0, None, 3.0, v_max_mps=0.45, x_max_m=0.17)
    mid = (tr.t > 1.0) & (tr.t < 2.0)                  # past the two-cycle fade
    assert np.max(np.abs(tr.a[mid])) == pytest.approx(0.3 * G, rel=2e-3)
    assert np.max(np.abs(tr.x[mid] - np.mean(tr.x[mid]))) == pytest.approx(0.3 * G / (2 * np.pi * 5) ** 2, rel=2e-3)
    assert tr.kind == "sine" and tr.duration_s == pytest.approx(3.0)
    assert abs(tr.x[0]) < 1e-12 and abs(tr.x[-1]) < 1e-6 and abs(tr.v[-1]) < 1e-4


@pytest.mark.parametrize("kind", ["sweep", "noise"])
def test_a_sweep_and_noise_stay_within_the_caps_and_the_band(kind):
    tr = excitation_motion(kind, 0.5 * G, 1.0, 20.0, 8.0, v_max_mps=0.3, x_max_m=0.05, seed=4)
    assert np.max(np.abs(tr.a)) <= 0.5 * G * 1.001
    assert np.max(np.abs(tr.v)) <= 0.3 * 1.001 and np.max(np.abs(tr.x)) <= 0.05 * 1.001
    assert abs(tr.x[0]) < 1e-12 and abs(tr.x[-1]) < 1e-5 and abs(tr.v[-1]) < 1e-3
    power = np.abs(np.fft.rfft(tr.a)) ** 2
    f = np.fft.rfftfreq(tr.a.size, tr.dt)
    assert power[(f >= 0.7) & (f <= 25.0)].sum() > 0.97 * power.sum()


def test_noise_is_reproducible_by_its_seed():
    a = excitation_motion("noise", 3.0, 2.0, 15.0, 4.0, v_max_mps=0.3, x_max_m=0.05, seed=1)
    b = excitation_motion("noise", 3.0, 2.0, 15.0, 4.0, v_max_mps=0.3, x_max_m=0.05, seed=1)
    c = excitation_motion("noise", 3.0, 2.0, 15.0, 4.0, v_max_mps=0.3, x_max_m=0.05, seed=2)
    assert np.array_equal(a.x, b.x) and not np.allclose(a.x, c.x)


def test_the_envelope_judges_an_excitation_like_any_motion():
    ok = plan_motion(MotionRequest("sine", pga_g=0.3, freq_hz=5.0, duration_s=3.0), CFG, gamma=1.0)
    far = plan_motion(MotionRequest("sine", pga_g=0.3, freq_hz=0.5, duration_s=6.0), CFG, gamma=1.0)
    assert ok.ok and not far.ok and far.refusal.startswith("the motion does not fit the rig")
    sweep = plan_motion(MotionRequest("sweep", pga_g=1.0, freq_hz=1.0, freq_end_hz=30.0, duration_s=10.0), CFG,
                        gamma=1.02)
    assert sweep.ok                                     # kept inside velocity and travel by construction


def test_the_clis_plan_and_name_the_flag(capsys):
    assert cli.main(["plan", "sweep", "--pga", "0.3", "--f0", "1", "--f1", "20", "--duration", "10", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["kind"] == "sweep" and out["freq_end_hz"] == 20.0 and out["envelope"]["ok"]
    assert cli.main(["plan", "noise", "--pga", "0.3", "--f0", "20", "--f1", "5", "--duration", "3"]) == 1
    assert "--f1" in capsys.readouterr().err
    assert cli.main(["plan", "sine", "--pga", "0.3", "--freq", "0.5", "--duration", "6"]) == 2
    capsys.readouterr()


def test_a_compensated_sine_puts_the_amplitude_asked_on_the_true_bed(tmp_path):
    """On the default simulated table (30 Hz, damping 0.06) with its model identified, the true
    bed's amplitude of a 5 Hz, 0.6 g sine is within 2 % of what was asked; stepped raw, the
    resonance and the driver's lag lift it by more (faster sines have too few steps per peak:
    the planner refuses them, naming the resolution)."""
    import dataclasses

    from shakebot_tui.calibration.record import CalibrationRecord, Fit
    from shakebot_tui.engine.api import Engine, Home, RunTrial, SpecimenInfo, TrialCompleted
    from shakebot_tui.motion.dynamics import COMPARE_LOWPASS_HZ, PlantModel, zero_phase_lowpass
    from simrig import sim_rig

    rig = sim_rig(0.03)
    model = PlantModel(30.0, 0.06, 0.004, backlash_m=3e-5)
    base = CalibrationRecord.nominal_for(rig.config)
    step = Fit(value=rig.sim.true_step_m, residuals=(0.0,) * 3, samples=3, tolerance_m=5e-4)
    amps = {}
    try:
        for name, dyn in (("compensated", model), ("raw", None)):
            cal = dataclasses.replace(base.updated(step=step), dynamics=dyn)
            eng = Engine(rig, data_dir=tmp_path / name, session_name="sine", calibration=cal, use_camera=False,
                         homed=name == "raw")
            eng.start()
            if name == "compensated":
                eng.submit(Home())
                assert eng.wait_idle(60)
            t0 = rig.clock.now()
            eng.submit(RunTrial(MotionRequest("sine", pga_g=0.6, freq_hz=5.0, duration_s=2.0), SpecimenInfo("dummy"),
                                accept_nominal=True))
            assert eng.wait_idle(120)
            rows = [e.row for e in eng.poll_events() if isinstance(e, TrialCompleted)]
            eng.shutdown()
            assert rows and rows[0]["outcome"] == "completed" and rows[0]["motion_kind"] == "sine"
            ts, a = rig.sim.true_acceleration(t0, rig.clock.now())
            # like for like (the bench's 25 Hz zero-phase low-pass: each step's ringing is not the sine);
            # the largest amplitude over the trial is the sine's (the moves around it are gentler)
            lp = zero_phase_lowpass(a, 1.0 / (ts[1] - ts[0]), COMPARE_LOWPASS_HZ)
            amps[name] = float(np.max(np.abs(lp))) / (0.6 * G)
    finally:
        rig.close()
    assert amps["compensated"] == pytest.approx(1.0, abs=0.02), amps
    assert abs(amps["raw"] - 1.0) > abs(amps["compensated"] - 1.0) + 0.01, amps
