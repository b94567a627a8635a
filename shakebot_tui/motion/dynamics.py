"""The table's dynamics: an identified plant model and the compensated drive that makes the bed
follow a target motion through it (pure maths, SI units).

The plant maps the commanded (stepped) bed motion to the achieved one (displacement, velocity and
acceleration alike, as it is linear):

    P(s) = gain * exp(-s delay) * wn^2 / ((lag s + 1)(s^2 + 2 zeta wn s + wn^2))

(a carriage-on-belt resonance wn = 2 pi natural_freq_hz behind the driver's first-order lag).
`compensate` inverts it over a band: the drive is W(f) / S(f) applied to the target, with S the
model without gain and delay (positions are set by steps, so the DC gain is 1 by construction, and
a delay only shifts the motion) and W a raised-cosine low-pass from pass_hz to stop_hz (the inverse
grows as f^3 beyond the resonance and the lag: it is bounded and band-limited; 30-50 Hz keeps the
drive's peak acceleration within ~1.3x the target's for fast pulses while the bed's acceleration
through a 25 Hz zero-phase low-pass matches the target's within ~1 %). The bed then moves
as W applied to the target; its peak displacement and velocity are preserved exactly, and its
acceleration up to pass_hz.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any, Mapping

import numpy as np
from scipy import signal

from shakebot_tui.motion.trajectory import Trajectory

DRIVE_DT = 2.5e-4          # grid of a compensated drive, s (the inverse acts up to stop_hz)
KERNEL_S = 0.25            # half-length of the compensation kernel, s
REST_STEP_FRACTION = 1e-3  # the drive is trimmed where it differs from rest by less than this x step
NOTCH_DAMPING = 0.7        # beyond the compensation band the resonance is damped to this
COMPARE_LOWPASS_HZ = 25.0  # achieved and target accelerations are compared through this low-pass


@dataclass(frozen=True)
class PlantModel:
    """An identified plant (see the module doc). Quality of the identification that produced it:
    band_hz (fitted band), coherence (mean magnitude-squared coherence in the band, its minimum),
    residual (relative RMS misfit of the frequency response), samples (accelerometer samples used)."""

    natural_freq_hz: float
    damping_ratio: float
    lag_s: float
    delay_s: float = 0.0
    gain: float = 1.0
    backlash_m: float = 0.0          # total dead band of belt and pulley, m
    band_hz: tuple[float, float] = (2.0, 80.0)
    coherence: float = math.nan
    coherence_min: float = math.nan
    residual: float = math.nan
    samples: int = 0
    method: str = ""
    extra: dict[str, Any] = field(default_factory=dict, compare=False)

    def shape(self, f_hz: np.ndarray) -> np.ndarray:
        """Complex response without gain and delay at frequencies f (Hz)."""
        s = 2j * np.pi * np.asarray(f_hz, dtype=float)
        wn = 2.0 * np.pi * self.natural_freq_hz
        z = self.damping_ratio
        out: np.ndarray = wn * wn / ((self.lag_s * s + 1.0) * (s * s + 2.0 * z * wn * s + wn * wn))
        return out

    def response(self, f_hz: np.ndarray) -> np.ndarray:
        """Complex response achieved / commanded at frequencies f (Hz), gain and delay included."""
        f = np.asarray(f_hz, dtype=float)
        out: np.ndarray = self.gain * np.exp(-2j * np.pi * f * self.delay_s) * self.shape(f)
        return out

    def describe(self) -> str:
        return (f"resonance {self.natural_freq_hz:.2f} Hz, damping {self.damping_ratio:.3f}, "
                f"lag {self.lag_s * 1e3:.2f} ms, delay {self.delay_s * 1e3:.2f} ms, gain {self.gain:.4f}, "
                f"backlash {self.backlash_m * 1e6:.1f} um")

    def to_toml_dict(self) -> dict[str, Any]:
        d: dict[str, Any] = {
            "natural_freq_hz": self.natural_freq_hz, "damping_ratio": self.damping_ratio,
            "lag_s": self.lag_s, "delay_s": self.delay_s, "gain": self.gain, "backlash_m": self.backlash_m,
            "band_hz": [float(self.band_hz[0]), float(self.band_hz[1])],
            "coherence": self.coherence, "coherence_min": self.coherence_min,
            "residual": self.residual, "samples": int(self.samples), "method": self.method,
        }
        if self.extra:
            d["extra"] = dict(self.extra)
        return {k: v for k, v in d.items() if not (isinstance(v, float) and math.isnan(v))}

    @classmethod
    def from_mapping(cls, m: Mapping[str, Any]) -> "PlantModel":
        """From to_toml_dict's shape (values already validated by the caller)."""
        band = m.get("band_hz", (2.0, 80.0))
        return cls(natural_freq_hz=float(m["natural_freq_hz"]), damping_ratio=float(m["damping_ratio"]),
                   lag_s=float(m["lag_s"]), delay_s=float(m.get("delay_s", 0.0)), gain=float(m.get("gain", 1.0)),
                   backlash_m=float(m.get("backlash_m", 0.0)),
                   band_hz=(float(band[0]), float(band[1])), coherence=float(m.get("coherence", math.nan)),
                   coherence_min=float(m.get("coherence_min", math.nan)),
                   residual=float(m.get("residual", math.nan)), samples=int(m.get("samples", 0)),
                   method=str(m.get("method", "")), extra=dict(m.get("extra", {})))


@dataclass(frozen=True)
class Compensation:
    """How far the inverse reaches: flat to pass_hz, raised-cosine to zero at stop_hz (Hz)."""

    pass_hz: float = 30.0
    stop_hz: float = 50.0

    @classmethod
    def for_model(cls, model: PlantModel) -> "Compensation":
        """The band for an identified table: 30-50 Hz, reaching up to its resonance on a stiff
        one (pass = the resonance up to 50 Hz, stop 30 Hz above): below the resonance the inverse
        stays gentle, and a 0.01 s pulse's end jumps on a 48 Hz table were 3 % off in PGV with
        the soft table's 30-50 Hz (benchmarks.coverage)."""
        p = min(50.0, max(30.0, float(model.natural_freq_hz)))
        return cls(p, p + (20.0 if p <= 30.0 else 30.0))

    def window(self, f_hz: np.ndarray) -> np.ndarray:
        f = np.abs(np.asarray(f_hz, dtype=float))
        w: np.ndarray = np.ones(f.shape)
        band = (f > self.pass_hz) & (f < self.stop_hz)
        w[band] = 0.5 * (1.0 + np.cos(np.pi * (f[band] - self.pass_hz) / (self.stop_hz - self.pass_hz)))
        w[f >= self.stop_hz] = 0.0
        return w


def _kernels(comp: Compensation, dt: float, half: int) -> np.ndarray:
    """(4, 2 half + 1) zero-phase FIR kernels: the window W and its first three time derivatives."""
    n = 1 << int(math.ceil(math.log2(8 * half + 8)))
    f = np.fft.rfftfreq(n, dt)
    w = comp.window(f)
    out = np.empty((4, 2 * half + 1))
    taper = np.hanning(2 * half + 3)[1:-1]          # tails of the band-limited kernels, tapered
    for k in range(4):
        h = np.fft.irfft(w * (2j * np.pi * f) ** k, n) / dt
        out[k] = np.roll(h, half)[:2 * half + 1] * taper * dt
    out[0] /= out[0].sum()                           # exact unit gain at DC
    return out


def _notch(model: PlantModel, dt: float, y: np.ndarray) -> np.ndarray:
    """y through N(s) = (s^2 + 2 zeta wn s + wn^2) / (s^2 + 2 zeta' wn s + wn^2), zeta' =
    max(zeta, NOTCH_DAMPING), from rest (bilinear, causal; N(0) = 1)."""
    wn = 2.0 * np.pi * model.natural_freq_hz
    z = model.damping_ratio
    zd = max(z, NOTCH_DAMPING)
    b, a = signal.bilinear(np.array([1.0, 2.0 * z * wn, wn * wn]), np.array([1.0, 2.0 * zd * wn, wn * wn]),
                           fs=1.0 / dt)
    out: np.ndarray = signal.lfilter(b, a, y, zi=signal.lfilter_zi(b, a) * y[0])[0]
    return out


def inverse_coefficients(model: PlantModel) -> tuple[float, float, float]:
    """(c1, c2, c3) of 1/S(s) = 1 + c1 s + c2 s^2 + c3 s^3 (s, s^2, s^3)."""
    wn = 2.0 * np.pi * model.natural_freq_hz
    z, tau = model.damping_ratio, model.lag_s
    return tau + 2.0 * z / wn, (1.0 + 2.0 * z * wn * tau) / (wn * wn), tau / (wn * wn)


def compensate(target: Trajectory, model: PlantModel, comp: Compensation | None = None, *,
               step_m: float | None = None, dt: float = DRIVE_DT) -> Trajectory:
    """The drive whose bed motion through `model` is the (band-limited) target.

    drive = N x + W (x - N x + c1 v + c2 a + c3 a'), with 1/S = 1 + c1 s + c2 s^2 + c3 s^3 (the
    model's exact polynomial inverse), W the band window (module doc) and N a notch that damps the
    resonance: the bed then moves as W x + (1 - W) S N x (the target in the band, a well-damped
    table beyond it).
    Only the target's velocity and acceleration (zero before and after the motion) are filtered, so
    a long stroke is never multiplied by a kernel's truncation error. Returns a trajectory of the
    same kind that starts at rest meta['lead_s'] seconds before the target does (W is non-causal)
    and ends at the target's final position; step_m (m) sets how closely lead-in and tail are trimmed."""
    comp = comp or Compensation.for_model(model)
    if not (0.0 < comp.pass_hz < comp.stop_hz):
        raise ValueError(f"compensation band {comp.pass_hz}..{comp.stop_hz} Hz: need 0 < pass < stop")
    half = int(round(KERNEL_S / dt))
    t = np.arange(0.0, target.duration_s + 0.5 * dt, dt)
    x, v = target.position(t), target.velocity(t)
    a = np.interp(t, target.t, target.a)
    pad = np.zeros(half)
    xp = np.concatenate([pad, x, np.full(half, x[-1])])
    vp, ap = np.concatenate([pad, v, pad]), np.concatenate([pad, a, pad])
    g = _kernels(comp, dt, half)
    c1, c2, c3 = inverse_coefficients(model)

    def conv(k: int, y: np.ndarray) -> np.ndarray:
        out: np.ndarray = signal.fftconvolve(y, g[k], mode="same")
        return out

    # beyond the band: the target through a notch N = (resonance) / (the same, damped to
    # NOTCH_DAMPING), so the bed there moves as S N x, never rung up by the resonance
    nx, nv, na = (_notch(model, dt, y) for y in (xp, vp, ap))
    xs = nx + conv(0, xp - nx) + c1 * conv(0, vp) + c2 * conv(0, ap) + c3 * conv(1, ap)
    vs = nv + conv(0, vp - nv) + c1 * conv(0, ap) + c2 * conv(1, ap) + c3 * conv(2, ap)
    as_ = na + conv(0, ap - na) + c1 * conv(1, ap) + c2 * conv(2, ap) + c3 * conv(3, ap)
    tol = REST_STEP_FRACTION * (step_m if step_m is not None else 1e-4)
    head = np.nonzero(np.abs(xs) > tol)[0]
    lo = max(0, min(int(head[0]) - 1 if head.size else half, half))   # never after the target starts
    tail = np.nonzero(np.abs(xs - x[-1]) > tol)[0]
    hi = min(xs.size, max(int(tail[-1]) + 2 if tail.size else 0, half + x.size))
    xs, vs, as_ = xs[lo:hi] - xs[lo], vs[lo:hi], as_[lo:hi]
    meta = dict(target.meta)
    meta.update(lead_s=(half - lo) * dt, compensated=True, compensation_band_hz=[comp.pass_hz, comp.stop_hz])
    return Trajectory(np.arange(xs.size) * dt, xs, vs, as_, target.kind, meta)


def uncompensated(target: Trajectory) -> Trajectory:
    """The target itself as the drive (no identified model): lead 0."""
    meta = dict(target.meta)
    meta.update(lead_s=0.0, compensated=False)
    return replace(target, meta=meta)


def lead_s(drive: Trajectory) -> float:
    """How long before the target's t = 0 the drive starts, s."""
    return float(drive.meta.get("lead_s", 0.0))


@dataclass(frozen=True)
class Predicted:
    """Bed motion a model predicts for a drive (no step quantisation), on the drive's time base
    shifted so t = 0 is the target's start; peaks in SI and g-free units."""

    t: np.ndarray
    x: np.ndarray
    v: np.ndarray
    a: np.ndarray

    def peaks(self, lowpass_hz: float | None = COMPARE_LOWPASS_HZ) -> dict[str, float]:
        a = self.a if lowpass_hz is None else zero_phase_lowpass(self.a, 1.0 / float(self.t[1] - self.t[0]), lowpass_hz)
        return {"pga_mps2": float(np.max(np.abs(a))), "pgv_mps": float(np.max(np.abs(self.v))),
                "pgd_m": float(np.max(np.abs(self.x)))}


RING_DOWN_MAX_S = 3.0       # a ring-down wait is never longer than this, s


def ring_down_s(model: PlantModel | None, fraction: float = 0.002) -> float:
    """How long the table rings after a move until its resonance has decayed to `fraction`
    (ln(1 / fraction) / (zeta wn), s; 0 without a model; at most RING_DOWN_MAX_S). A motion started
    sooner carries the last move's ringing into its own peak: 0.3 s after a positioning move a
    17 Hz / 0.04 table still rings at a quarter of it, and at 5 % (0.7 s) it still added 3-4 % to
    a 0.1 g pulse's PGA on the simulator's true bed (benchmarks.coverage); at 0.2 % (1.45 s) 0.5 %."""
    if model is None or not (model.damping_ratio > 0 and model.natural_freq_hz > 0):
        return 0.0
    t = math.log(1.0 / fraction) / (model.damping_ratio * 2.0 * math.pi * model.natural_freq_hz)
    return float(min(RING_DOWN_MAX_S, t))


def target_acceleration_on(t: np.ndarray, target: Trajectory) -> np.ndarray:
    """The target's acceleration at times t (s from its start), at rest outside it: a filter must
    see the rest before and after a pulse, or it misses the overshoot at the pulse's end jumps."""
    out: np.ndarray = np.interp(t, target.t, target.a, left=0.0, right=0.0)
    return out


def zero_phase_lowpass(y: np.ndarray, fs_hz: float, fc_hz: float, order: int = 4) -> np.ndarray:
    """Butterworth low-pass run forwards and backwards (no lag; what every fidelity figure uses,
    so a cosine pulse's end jumps count the same in target and achieved motion)."""
    if fc_hz >= 0.5 * fs_hz:
        return np.asarray(y, dtype=float)
    sos = signal.butter(order, fc_hz, fs=fs_hz, output="sos")
    out: np.ndarray = signal.sosfiltfilt(sos, np.asarray(y, dtype=float))
    return out


def discrete_filter(model: PlantModel, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """(b, a) of the model's shape S (no gain, no delay) discretised at dt s (bilinear)."""
    wn = 2.0 * np.pi * model.natural_freq_hz
    den = np.polymul([model.lag_s, 1.0], [1.0, 2.0 * model.damping_ratio * wn, wn * wn])
    b, a = signal.bilinear(np.array([wn * wn]), np.asarray(den, dtype=float), fs=1.0 / dt)
    return np.asarray(b, dtype=float), np.asarray(a, dtype=float)


def predict(drive: Trajectory, model: PlantModel, *, tail_s: float = 0.5, dt: float = DRIVE_DT) -> Predicted:
    """The bed motion `model` (without its delay) predicts for `drive`: exact for the continuous
    drive, step quantisation aside."""
    t = np.arange(0.0, drive.duration_s + tail_s, dt)
    x = drive.position(np.minimum(t, drive.duration_s))
    b, a = discrete_filter(model, dt)
    zi = signal.lfilter_zi(b, a) * x[0]
    y, _ = signal.lfilter(b, a, x, zi=zi)
    v = np.gradient(y, dt)
    acc = np.gradient(v, dt)
    return Predicted(t - lead_s(drive), y, v, acc)
