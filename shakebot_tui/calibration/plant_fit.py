"""Plant identification maths (pure): stepped command + accelerometer record -> frequency
response, coherence and a fitted motion.dynamics.PlantModel.

The input is the staircase the steps really made, not the smooth trajectory they approximate:
its Fourier transform is exact from the step times, A_u(w) = i w step sum_k d_k exp(-i w t_k)
(the transform of its acceleration), so step quantisation is part of the known input and not noise.
The output is the bed-axis acceleration (the accelerometer's principal axis of motion, mean
removed), transformed at its own sample times. Their ratio on the record's frequency grid is the
response the model is fitted to (least squares weighted by |A_u|, i.e. an output-error fit);
Welch-averaged coherence between the band-limited staircase acceleration and the measurement says
how much of the output the command explains.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
from scipy import optimize, signal

from shakebot_tui.calibration.errors import CalibrationError
from shakebot_tui.motion.dynamics import PlantModel

BAND_HZ = (2.0, 80.0)
MIN_COHERENCE = 0.9        # mean coherence where the model is used below this: refused
COHERENCE_TOP_HZ = 50.0    # ... judged up to here (the compensation's reach), or the band's top
MAX_RESIDUAL = 0.35        # relative RMS misfit of the response above this: refused
MIN_SAMPLES = 400
BAND_FLOOR = 0.5          # coherence below which the response is noise
MIN_BAND_HZ = 25.0        # the supported band must reach at least this far
_CHUNK = 4096


def staircase_acceleration_ft(times_s: np.ndarray, dirs: np.ndarray, step_m: float,
                              f_hz: np.ndarray) -> np.ndarray:
    """Fourier transform of the staircase's acceleration at f (Hz): i w step sum d_k e^(-i w t_k)."""
    w = 2.0 * np.pi * np.asarray(f_hz, dtype=float)
    t = np.asarray(times_s, dtype=float)
    d = np.asarray(dirs, dtype=float)
    acc = np.zeros(w.size, dtype=complex)
    for i in range(0, t.size, _CHUNK):
        acc += np.exp(-1j * np.outer(w, t[i:i + _CHUNK])) @ d[i:i + _CHUNK]
    out: np.ndarray = 1j * w * float(step_m) * acc
    return out


def sampled_ft(t_s: np.ndarray, y: np.ndarray, f_hz: np.ndarray) -> np.ndarray:
    """Fourier transform of samples y at (not quite uniform) times t, at f (Hz)."""
    t = np.asarray(t_s, dtype=float)
    wts = np.asarray(y, dtype=float) * np.gradient(t)
    f = np.asarray(f_hz, dtype=float)
    out = np.zeros(f.size, dtype=complex)
    for i in range(0, t.size, _CHUNK):
        out += np.exp(-2j * np.pi * np.outer(f, t[i:i + _CHUNK])) @ wts[i:i + _CHUNK]
    return out


def bed_axis(acc_xyz: np.ndarray) -> np.ndarray:
    """Unit vector of the sensor-frame direction the bed moved along (principal axis of the
    mean-removed acceleration); its sign is fixed later by the fitted gain."""
    a = np.asarray(acc_xyz, dtype=float)
    a = a - a.mean(axis=0)
    _, _, vt = np.linalg.svd(a, full_matrices=False)
    v: np.ndarray = vt[0] / np.linalg.norm(vt[0])
    return v if v[int(np.argmax(np.abs(v)))] > 0 else -v


@dataclass(frozen=True, eq=False)
class Response:
    """Measured response on the record's frequency grid (Hz) and its input weight |A_u|."""

    f_hz: np.ndarray
    H: np.ndarray
    weight: np.ndarray
    coherence_f_hz: np.ndarray
    coherence: np.ndarray


def measure_response(times_s: np.ndarray, dirs: np.ndarray, step_m: float, t_acc: np.ndarray,
                     y: np.ndarray, band_hz: tuple[float, float] = BAND_HZ) -> Response:
    """The response achieved / stepped over band_hz from one record (see the module doc)."""
    t = np.asarray(t_acc, dtype=float)
    if t.size < MIN_SAMPLES:
        raise CalibrationError(f"identify: {t.size} accelerometer samples, at least {MIN_SAMPLES} are needed "
                               f"(is the accelerometer plugged in and sending?)")
    span = float(t[-1] - t[0])
    rate = (t.size - 1) / span
    hi = min(band_hz[1], 0.45 * rate)
    f = np.arange(math.ceil(band_hz[0] * span), math.floor(hi * span) + 1) / span
    yy = np.asarray(y, dtype=float) - float(np.mean(y))
    Y = sampled_ft(t - t[0], yy, f)
    U = staircase_acceleration_ft(np.asarray(times_s) - t[0], dirs, step_m, f)
    # coherence: the staircase acceleration band-limited to the sampled band, on the samples' grid
    n = t.size
    fg = np.fft.rfftfreq(n, 1.0 / rate)
    keep = (fg > 0) & (fg < 0.45 * rate)
    Ug = np.zeros(fg.size, dtype=complex)
    Ug[keep] = staircase_acceleration_ft(np.asarray(times_s) - t[0], dirs, step_m, fg[keep])
    u_bl = np.fft.irfft(Ug * rate, n)
    nper = int(min(256, max(32, n // 8)))
    fc, coh = signal.coherence(u_bl, yy, fs=rate, nperseg=nper)
    return Response(f, Y / np.where(np.abs(U) > 0, U, np.inf), np.abs(U), fc, coh)


def _model(p: np.ndarray, band: tuple[float, float]) -> PlantModel:
    return PlantModel(natural_freq_hz=float(p[0]), damping_ratio=float(p[1]), lag_s=float(p[2]),
                      delay_s=float(p[3]), gain=float(p[4]), band_hz=band)


def usable_band(r: Response, lo_hz: float, floor: float = BAND_FLOOR) -> float:
    """Upper edge (Hz) of the band the measurement supports: where the coherence first stays below
    `floor` for three Welch bins in a row (the response has sunk into the noise)."""
    fc, c = r.coherence_f_hz, r.coherence
    idx = np.nonzero(fc >= lo_hz)[0]
    low = c[idx] < floor
    for j in range(idx.size - 2):
        if low[j] and low[j + 1] and low[j + 2]:
            return float(fc[idx[j]])
    return float(r.f_hz[-1])


def band_coherence(fc: np.ndarray, c: np.ndarray, lo: float, hi: float) -> tuple[float, float]:
    """(mean, min) of a coherence estimate over [lo, hi] Hz (0, 0 when it holds no bin)."""
    sel = (fc >= lo) & (fc <= hi)
    return (float(np.mean(c[sel])), float(np.min(c[sel]))) if sel.any() else (0.0, 0.0)


def fit_plant(r: Response, *, min_coherence: float = MIN_COHERENCE, max_residual: float = MAX_RESIDUAL,
              min_band_hz: float = MIN_BAND_HZ, samples: int = 0, gate: bool = True) -> PlantModel:
    """Fit the PlantModel to a measured response (multi-start least squares) over the band the
    coherence supports (at least to min_band_hz); CalibrationError when that band is too narrow or
    its mean coherence up to COHERENCE_TOP_HZ too low (gate=False: the caller judges, see judged),
    or the residual is out of tolerance (the caller saves nothing)."""
    supported = usable_band(r, float(r.f_hz[0]))
    top = supported if gate else max(supported, min(min_band_hz, float(r.f_hz[-1])))
    band = (float(r.f_hz[0]), top)
    coh_mean, coh_min = band_coherence(r.coherence_f_hz, r.coherence, band[0], min(top, COHERENCE_TOP_HZ))
    if gate and not (coh_mean >= min_coherence and top >= min_band_hz):
        raise CalibrationError(coherence_text(coh_mean, top, min_coherence, min_band_hz))
    keep = r.f_hz <= top
    r = Response(r.f_hz[keep], r.H[keep], r.weight[keep], r.coherence_f_hz, r.coherence)
    w = r.weight / np.max(r.weight)
    f = r.f_hz

    def res(p: np.ndarray) -> np.ndarray:
        e = (_model(p, band).response(f) - r.H) * w
        return np.concatenate([e.real, e.imag])

    lo = [5.0, 0.005, 0.0, -0.02, 0.2]
    hi = [150.0, 2.0, 0.05, 0.05, 5.0]
    best = None
    for fn0 in (15.0, 25.0, 40.0, 60.0, 90.0):
        for z0 in (0.03, 0.2, 0.8):
            sol = optimize.least_squares(res, [fn0, z0, 0.004, 0.0, 1.0], bounds=(lo, hi), x_scale=[10, 0.1, 0.003, 0.002, 0.1])
            if best is None or sol.cost < best.cost:
                best = sol
    assert best is not None
    m = _model(best.x, band)
    resid = float(np.sqrt(np.sum(np.abs(m.response(f) - r.H) ** 2 * w * w) / np.sum(np.abs(r.H) ** 2 * w * w)))
    if not resid <= max_residual:
        raise CalibrationError(f"identify: the fitted model misses the measured response by {resid:.0%} RMS "
                               f"(at most {max_residual:.0%} allowed): the table does not behave like one "
                               f"resonance behind a lag (loose belt, backlash, a second mode?); nothing saved")
    return PlantModel(m.natural_freq_hz, m.damping_ratio, m.lag_s, m.delay_s, m.gain, band_hz=band,
                      coherence=coh_mean, coherence_min=coh_min, residual=resid, samples=int(samples),
                      method="exponential sweep; staircase input; weighted output-error fit")


def coherence_text(coh: float, top: float, min_coherence: float = MIN_COHERENCE,
                   min_band_hz: float = MIN_BAND_HZ) -> str:
    return (f"identify: the accelerometer does not follow the command (mean coherence {coh:.2f} up to "
            f"{min(top, COHERENCE_TOP_HZ):.0f} Hz; at least {min_coherence:.2f} up to {min_band_hz:.0f} Hz is "
            f"needed): check its mounting and cable; nothing saved")


def predicted_acceleration(model: PlantModel, times_s: np.ndarray, dirs: np.ndarray, step_m: float,
                           t_acc: np.ndarray) -> np.ndarray:
    """The bed-axis acceleration `model` predicts at the accelerometer's times for the staircase
    (through its dead band, gain and delay; mean removed)."""
    from shakebot_tui.motion.achievable import staircase_response
    from shakebot_tui.motion.stepgen import StepSchedule

    t = np.asarray(t_acc, dtype=float)
    sched = StepSchedule(np.asarray(times_s, dtype=float) - t[0], np.asarray(dirs, dtype=np.int8), step_m)
    span = float(t[-1] - t[0])
    tg, _, _, a = staircase_response(sched, model, gamma=1.0, duration_s=span + 0.05, tail_s=0.0)
    out: np.ndarray = model.gain * np.interp(t - t[0] - model.delay_s, tg, a)
    return out - float(np.mean(out))


def judged(model: PlantModel, r: Response, times_s: np.ndarray, dirs: np.ndarray, step_m: float,
           t_acc: np.ndarray, y: np.ndarray, *, gate: bool = True, min_coherence: float = MIN_COHERENCE,
           min_band_hz: float = MIN_BAND_HZ) -> PlantModel:
    """The model with its coherence where it is used: the linear coherence of the measurement, and
    the coherence between the model's own prediction (dead band included) and the measurement,
    each over [band, COHERENCE_TOP_HZ]. A belt's dead band eats the sweep's small high-frequency
    strokes, so the linear coherence can fall where the model still explains what happened.
    CalibrationError (gate) unless one of them reaches min_coherence up to min_band_hz at least."""
    t = np.asarray(t_acc, dtype=float)
    rate = (t.size - 1) / float(t[-1] - t[0])
    pred = predicted_acceleration(model, times_s, dirs, step_m, t)
    yy = np.asarray(y, dtype=float) - float(np.mean(y))
    nper = int(min(256, max(32, t.size // 8)))
    fc, coh = signal.coherence(pred, yy, fs=rate, nperseg=nper)
    lo = float(r.f_hz[0])
    m_top = usable_band(Response(r.f_hz, r.H, r.weight, fc, coh), lo)
    m_mean, m_min = band_coherence(fc, coh, lo, min(m_top, COHERENCE_TOP_HZ))
    l_top = usable_band(r, lo)
    l_mean, l_min = band_coherence(r.coherence_f_hz, r.coherence, lo, min(l_top, COHERENCE_TOP_HZ))
    linear_ok = l_mean >= min_coherence and l_top >= min_band_hz
    model_ok = m_mean >= min_coherence and m_top >= min_band_hz
    if gate and not (linear_ok or model_ok):
        best_top, best = (m_top, m_mean) if m_mean >= l_mean else (l_top, l_mean)
        raise CalibrationError(coherence_text(best, best_top, min_coherence, min_band_hz))
    use_model = model_ok and not linear_ok
    band = (model.band_hz[0], m_top if use_model else l_top)
    return replace(model, band_hz=band, coherence=m_mean if use_model else l_mean,
                   coherence_min=m_min if use_model else l_min,
                   extra={**model.extra, "model_coherence": m_mean, "linear_coherence": l_mean,
                          "judged_by": "model" if use_model else "linear"})


def refine_in_time(model: PlantModel, times_s: np.ndarray, dirs: np.ndarray, step_m: float,
                   t_acc: np.ndarray, y: np.ndarray, *, max_residual: float = MAX_RESIDUAL) -> PlantModel:
    """Refine the frequency-domain fit, and identify the belt's backlash, by fitting the measured
    acceleration in time: the model (through its dead band) driven by the exact staircase,
    sampled at the accelerometer's own times. The sweep's small high-frequency strokes make the
    dead band plain. CalibrationError when the relative RMS misfit exceeds max_residual."""
    t = np.asarray(t_acc, dtype=float)
    yy = np.asarray(y, dtype=float) - float(np.mean(y))

    def predicted(p: np.ndarray) -> np.ndarray:
        m = PlantModel(float(p[0]), float(p[1]), float(p[2]), float(p[3]), float(p[4]), float(p[5]))
        return predicted_acceleration(m, times_s, dirs, step_m, t)

    p0 = np.array([model.natural_freq_hz, model.damping_ratio, model.lag_s, model.delay_s, model.gain, 1e-5])
    lo = [5.0, 0.005, 0.0, -0.02, 0.2, 0.0]
    hi = [150.0, 2.0, 0.05, 0.05, 5.0, 0.002]
    p0 = np.clip(p0, np.array(lo) + 1e-9, np.array(hi) - 1e-9)
    def misfit(p: np.ndarray) -> np.ndarray:
        out: np.ndarray = predicted(p) - yy
        return out

    sol = optimize.least_squares(misfit, p0, bounds=(lo, hi), x_scale=[1.0, 0.01, 0.001, 0.001, 0.01, 1e-5],
                                 diff_step=[1e-3] * 6, max_nfev=200)
    resid = float(np.sqrt(np.mean(sol.fun ** 2)) / max(float(np.sqrt(np.mean(yy ** 2))), 1e-12))
    if not resid <= max_residual:
        raise CalibrationError(f"identify: the fitted model misses the measured acceleration by {resid:.0%} RMS "
                               f"(at most {max_residual:.0%} allowed): the table does not behave like one "
                               f"resonance behind a lag and a dead band; nothing saved")
    p = sol.x
    return PlantModel(float(p[0]), float(p[1]), float(p[2]), float(p[3]), float(p[4]), backlash_m=float(p[5]),
                      band_hz=model.band_hz, coherence=model.coherence, coherence_min=model.coherence_min,
                      residual=resid, samples=model.samples,
                      method="exponential sweep; frequency-response fit refined in time with the belt's dead band",
                      extra={"frequency_residual": model.residual})
