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
                f"lag {self.lag_s * 1e3:.2f} ms, delay {self.delay_s * 1e3:.2f} ms, gain {self.gain:.4f}")

    def to_toml_dict(self) -> dict[str, Any]:
        d: dict[str, Any] = {
            "natural_freq_hz": self.natural_freq_hz, "damping_ratio": self.damping_ratio,
            "lag_s": self.lag_s, "delay_s": self.delay_s, "gain": self.gain,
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
                   band_hz=(float(band[0]), float(band[1])), coherence=float(m.get("coherence", math.nan)),
                   coherence_min=float(m.get("coherence_min", math.nan)),
                   residual=float(m.get("residual", math.nan)), samples=int(m.get("samples", 0)),
                   method=str(m.get("method", "")), extra=dict(m.get("extra", {})))


@dataclass(frozen=True)
class Compensation:
    """How far the inverse reaches: flat to pass_hz, raised-cosine to zero at stop_hz (Hz)."""

    pass_hz: float = 30.0
    stop_hz: float = 50.0

    def window(self, f_hz: np.ndarray) -> np.ndarray:
        f = np.abs(np.asarray(f_hz, dtype=float))
        w: np.ndarray = np.ones(f.shape)
        band = (f > self.pass_hz) & (f < self.stop_hz)
        w[band] = 0.5 * (1.0 + np.cos(np.pi * (f[band] - self.pass_hz) / (self.stop_hz - self.pass_hz)))
        w[f >= self.stop_hz] = 0.0
        return w


def _kernels(model: PlantModel, comp: Compensation, dt: float, half: int) -> np.ndarray:
    """(3, 2 half + 1) zero-phase FIR kernels giving the drive's x, v and a from the target's x."""
    n = 1 << int(math.ceil(math.log2(8 * half + 8)))
    f = np.fft.rfftfreq(n, dt)
    g = comp.window(f) / model.shape(f)
    out = np.empty((3, 2 * half + 1))
    taper = np.hanning(2 * half + 3)[1:-1]          # tails of the band-limited inverse, tapered
    for k in range(3):
        h = np.fft.irfft(g * (2j * np.pi * f) ** k, n)
        h = np.roll(h, half)[:2 * half + 1] * taper
        out[k] = h
    out[0] /= out[0].sum()                           # exact DC gain 1 (a rest stays where it is)
    return out


def compensate(target: Trajectory, model: PlantModel, comp: Compensation | None = None, *,
               step_m: float | None = None, dt: float = DRIVE_DT) -> Trajectory:
    """The drive whose bed motion through `model` is the (band-limited) target.

    Returns a trajectory of the same kind that starts at rest meta['lead_s'] seconds before the
    target does (the inverse is non-causal: the drive moves a little ahead) and ends at the target's
    final position. step_m (m) sets how closely the lead-in and tail are trimmed."""
    comp = comp or Compensation()
    if not (0.0 < comp.pass_hz < comp.stop_hz):
        raise ValueError(f"compensation band {comp.pass_hz}..{comp.stop_hz} Hz: need 0 < pass < stop")
    half = int(round(KERNEL_S / dt))
    t = np.arange(0.0, target.duration_s + 0.5 * dt, dt)
    x = target.position(t)
    xp = np.concatenate([np.zeros(2 * half), x, np.full(2 * half, x[-1])])
    ker = _kernels(model, comp, dt, half)
    out = [signal.fftconvolve(xp, k, mode="valid") for k in ker]   # 2 half samples of lead-in remain
    xs, vs, as_ = (np.asarray(o) for o in out)
    tol = REST_STEP_FRACTION * (step_m if step_m is not None else 1e-4)
    moving = np.nonzero((np.abs(xs - xs[0]) > tol) | (np.abs(xs - x[-1]) > tol))[0]
    lo = max(0, int(moving[0]) - 1) if moving.size else half
    lo = min(lo, half)                               # the drive never starts after the target
    hi = min(xs.size, max(int(moving[-1]) + 2 if moving.size else 0, half + x.size))
    xs, vs, as_ = xs[lo:hi], vs[lo:hi], as_[lo:hi]
    # the lead-in begins at rest at 0 (within `tol`; exactly, after this shift)
    xs = xs - xs[0]
    tt = np.arange(xs.size) * dt
    meta = dict(target.meta)
    meta.update(lead_s=(half - lo) * dt, compensated=True, compensation_band_hz=[comp.pass_hz, comp.stop_hz])
    return Trajectory(tt, xs, vs, as_, target.kind, meta)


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


def predict(drive: Trajectory, model: PlantModel, *, tail_s: float = 0.5, dt: float = DRIVE_DT) -> Predicted:
    """The bed motion `model` (without its delay) predicts for `drive`: exact for the continuous
    drive, step quantisation aside."""
    t = np.arange(0.0, drive.duration_s + tail_s, dt)
    x = drive.position(np.minimum(t, drive.duration_s))
    wn = 2.0 * np.pi * model.natural_freq_hz
    den = np.polymul([model.lag_s, 1.0], [1.0, 2.0 * model.damping_ratio * wn, wn * wn])
    b, a = signal.bilinear(np.array([wn * wn]), np.asarray(den, dtype=float), fs=1.0 / dt)
    zi = signal.lfilter_zi(b, a) * x[0]
    y, _ = signal.lfilter(b, a, x, zi=zi)
    v = np.gradient(y, dt)
    acc = np.gradient(v, dt)
    return Predicted(t - lead_s(drive), y, v, acc)
