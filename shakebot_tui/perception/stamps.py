"""Frame-stamp regularisation: the host's frame stamps put back on the camera's own frame grid.

A camera exposes frame k at t0 + k*T (its own oscillator: T close to, but not exactly, 1/nominal
fps). The host's stamp of that frame carries two kinds of error, and each needs its own estimator:

- symmetric jitter (scheduling, clock reads; ~0.3-2 ms): zero-mean, so it AVERAGES out: a least-
  squares line through many frames;
- one-sided delays (USB bursts: several frames arrive together and are stamped on arrival, the early
  ones of a burst late by whole frame periods): a stamp is never EARLY, so delays must be REJECTED,
  not averaged: the grid follows the lower envelope of the stamps.

``fit_grid`` does both: it picks the lowest cluster of residuals (the frames that arrived on time:
stamps within half a period of the lower envelope), then fits the line by least squares on that
cluster only, trimming it symmetrically (+/- 3 robust sigma) so the jitter still averages. The slope
is fitted too (a 99.97 fps camera drifts 0.3 ms per 100 frames against a 100 fps grid), with a
100 ppm prior on the nominal rate so a handful of frames cannot tilt it.

``FrameStampFilter`` runs it online: ``stamp(t, index)`` -> the regularised stamp of that frame (s,
rig clock), the period from a long history (30 s), the phase from a shorter window (5 s). The first
frame is its raw stamp; until the first on-time frame of a burst arrives, a burst's stamps stay late
(nothing earlier is known). Steady state at 100 fps: 1 ms jitter -> ~0.07 ms; about 0.1 ms of CPU
per frame on a desktop core (the fits are refitted every few frames). Frame numbers k come from
the camera's index (gaps = dropped frames; V4L2 sequence numbers and the simulator's index are true sequence numbers; drivers.cv_camera's
index counts host grabs, so a frame lost inside the device is invisible to it) or, with
``index=None``, by rounding the stamp to the fitted grid (right for drops, wrong for bursts: without an
index the frames of a burst are indistinguishable). A frame lost where its index cannot show it makes
every later frame look late by a whole period; a run of such frames longer than any a burst made
(``late_threshold``) shifts k by the periods they are late. An index going backwards, a jump or a
silence longer than ``max_gap_s`` (a camera restart) resets the fit. Outputs never go backwards: each is at least MIN_STEP_S after the
previous one (np.gradient downstream divides by the stamp differences).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

MIN_STEP_S = 1e-6   # the least step between two output stamps, s (strictly increasing)


@dataclass(frozen=True)
class GridFit:
    """A frame grid t = t_ref + period_s * (k - k_ref): t_ref (s) is the fitted instant of frame
    k_ref; spread_s the robust sigma of the on-time stamps about it; on_time how many frames it used."""

    k_ref: int
    t_ref: float
    period_s: float
    spread_s: float
    on_time: int

    def at(self, k: int) -> float:
        """The fitted instant of frame k, s."""
        return self.t_ref + self.period_s * (k - self.k_ref)


def fit_grid(k: np.ndarray, t: np.ndarray, period_s: float, *, fit_period: bool = True,
             prior: tuple[float, float] | None = None, iterations: int = 4) -> GridFit:
    """Fit t ~ t_ref + T*(k - k[-1]) to the on-time frames (k: frame numbers, t: stamps, s; period_s:
    the period guess, s, used to detrend and to bound the on-time cluster at half a period).

    The on-time cluster starts as the stamps within T/2 above the 5th percentile of the detrended
    stamps (the lower envelope; the minimum when there are fewer than 20), then alternates a least-
    squares line on the cluster with a symmetric +/- 3 sigma trim around it (sigma from the median
    absolute residual), so symmetric jitter averages and late (burst) stamps stay out.
    prior = (nominal period, its standard deviation), s: the fitted period is pulled toward it as
    far as the data cannot tell it apart (a ridge on T: decisive over the first frames, negligible
    after a few seconds). With fit_period False (or fewer than 3 on-time frames) T stays period_s."""
    k_ref = int(k[-1])
    x = (k - k_ref).astype(float)
    r = t - period_s * x
    lo = float(np.quantile(r, 0.05)) if r.size >= 20 else float(r.min())
    sel = r <= lo + 0.5 * period_s
    T, a = period_s, float(np.mean(r[sel]))
    s = max(1.4826 * float(np.median(np.abs(r[sel] - a))), 1e-6)
    for _ in range(iterations):
        xs, ts = x[sel], t[sel]
        if fit_period and xs.size >= 3 and np.ptp(xs) > 0:
            xm, tm = float(xs.mean()), float(ts.mean())
            sxx, sxt = float(np.sum((xs - xm) ** 2)), float(np.sum((xs - xm) * (ts - tm)))
            if prior is not None:
                w = (s / prior[1]) ** 2            # the prior as that many frames' worth of sxx
                T = (sxt + w * prior[0]) / (sxx + w)
            else:
                T = sxt / sxx
            a = tm - T * xm
        else:
            a = float(np.mean(ts - T * xs))
        res = t - (a + T * x)
        s = max(1.4826 * float(np.median(np.abs(res[sel]))), 1e-6)
        new = (np.abs(res) <= 3.0 * s) & (res < 0.5 * T)
        if not new.any() or np.array_equal(new, sel):
            break
        sel = new
    return GridFit(k_ref=k_ref, t_ref=a, period_s=T, spread_s=s, on_time=int(sel.sum()))


@dataclass
class FrameStampFilter:
    """Online regulariser of one camera's frame stamps (all times in s on the rig clock).

    nominal_fps: the camera's configured rate (frames/s), or None to take the period from the first
    frames. The period is fitted on the last ``history`` frames (3000 = 30 s at 100 fps; refitted every
    ``period_every`` frames), the phase on the last ``window`` frames with that period (refitted every
    ``refit_every`` frames; extrapolated between): a long baseline makes the period precise, so the
    newest frame's stamp is nearly as good as the window's mean (1 ms jitter -> ~0.07 ms) and
    a short window follows a slowly drifting oscillator. min_period_fit: frames before the period is
    fitted at all (until then the nominal one); max_gap_s: a silence (or an index jump) longer than
    this is a camera restart; late_run: frames in a row late by more than half a period that mean a
    frame was lost without an index gap (long enough that bursts with dropped frames do not fake it),
    for the first ``learn_frames`` frames; after them 2 x the longest late run seen + 1 (at least 3,
    at most late_run), so a camera without bursts recovers from an invisible drop in 3 frames;
    rate_sd: the relative standard deviation of the true rate around nominal_fps (1e-4: a crystal's
    100 ppm) that the period fit starts from (a camera further off, e.g. 29.97 against 30 fps, should
    have its real rate in the rig file; the fit still finds it, after a few seconds more)."""

    nominal_fps: float | None = None
    window: int = 500
    history: int = 3000
    refit_every: int = 4
    period_every: int = 50
    min_period_fit: int = 10
    max_gap_s: float = 1.0
    late_run: int = 25
    learn_frames: int = 200
    rate_sd: float = 1e-4
    fit: GridFit | None = field(default=None, init=False)
    resets: int = field(default=0, init=False)
    shifts: int = field(default=0, init=False)

    def __post_init__(self) -> None:
        if (self.window < 2 or self.history < self.window or min(self.refit_every, self.period_every) < 1
                or self.late_run < 2 or self.max_gap_s <= 0 or self.rate_sd <= 0):
            raise ValueError(f"FrameStampFilter: needs window >= 2, history >= window, refit_every >= 1, "
                             f"period_every >= 1, late_run >= 2, max_gap_s > 0, rate_sd > 0 (got {self!r})")
        self._kb = np.zeros(2 * self.history, dtype=np.int64)
        self._tb = np.zeros(2 * self.history)
        self._period: float | None = None
        self._prior = (1.0 / self.nominal_fps, self.rate_sd / self.nominal_fps) if self.nominal_fps else None
        self._since_period = 0
        self._i0 = self._n = 0
        self._index: int | None = None
        self._late = 0
        self._longest_late = 0   # the longest late run that ended on an on-time frame (bursts)
        self._seen = 0
        self._since_fit = 0
        self._last_out = -np.inf

    def reset(self) -> None:
        """Forget the grid (the camera restarted); the output stays monotonic and what the bursts
        taught (the longest late run) is kept: it is the same USB path."""
        self._i0 = self._n = 0
        self._index, self._late, self.fit, self._period = None, 0, None, None

    @property
    def period_s(self) -> float | None:
        """The current period estimate, s (the fit's, else the nominal one)."""
        if self.fit is not None:
            return self.fit.period_s
        return 1.0 / self.nominal_fps if self.nominal_fps else None

    def _ks(self) -> np.ndarray:
        return self._kb[self._i0:self._i0 + self._n]

    def _ts(self) -> np.ndarray:
        return self._tb[self._i0:self._i0 + self._n]

    def _push(self, k: int, t: float) -> None:
        if self._n == self.history:
            self._i0 += 1
            self._n -= 1
        if self._i0 + self._n == self._kb.size:      # compact: the window back to the front
            self._kb[:self._n] = self._ks().copy()
            self._tb[:self._n] = self._ts().copy()
            self._i0 = 0
        self._kb[self._i0 + self._n] = k
        self._tb[self._i0 + self._n] = t
        self._n += 1

    def stamp(self, t: float, index: int | None = None) -> float:
        """The regularised stamp of the frame stamped t (s) by the host, with camera index `index`
        (None: no trustworthy index). At least MIN_STEP_S after the previous output."""
        t = float(t)
        self._seen += 1
        k = self._frame_number(t, index)
        self._push(k, t)
        out = max(self._grid_stamp(t, k), self._last_out + MIN_STEP_S)
        self._last_out = out
        return out

    def _restarted(self, t: float, index: int | None) -> bool:
        if not self._n:
            return False
        if t - float(self._tb[self._i0 + self._n - 1]) > self.max_gap_s:
            return True
        if index is None or self._index is None:
            return False
        T = self.period_s
        return index <= self._index or (T is not None and (index - self._index) * T > self.max_gap_s)

    def _frame_number(self, t: float, index: int | None) -> int:
        """k of this frame; resets on a restart."""
        if self._restarted(t, index):
            self.resets += 1
            self.reset()
        if not self._n:
            self._index = index
            return 0
        k_last = int(self._kb[self._i0 + self._n - 1])
        if index is not None and self._index is not None:
            k = k_last + (index - self._index)
            self._index = index
        elif self.fit is not None:   # no index: round to the grid (equal k when jitter says so)
            k = max(k_last, int(round((t - self.fit.t_ref) / self.fit.period_s)) + self.fit.k_ref)
            return k
        else:
            T = self.period_s
            dt = t - float(self._tb[self._i0 + self._n - 1])
            k = k_last + (max(1, int(round(dt / T))) if T else 1)
        return self._check_late(t, k)

    @property
    def late_threshold(self) -> int:
        """Late frames in a row that mean an invisible drop (see late_run, learn_frames)."""
        if self._seen < self.learn_frames:
            return self.late_run
        return min(self.late_run, max(3, 2 * self._longest_late + 1))

    def _check_late(self, t: float, k: int) -> int:
        """Shift k (and the run's frames already in the window) when the last late_threshold frames
        were all late by more than half a period AND their lower envelope is flat (a lost frame: all
        later frames late by the same whole periods), not a staircase (a burst, or a host stall whose
        backlog arrives 30, 20, 10 ms late and then on time)."""
        if self.fit is None:
            return k
        T = self.fit.period_s
        late = t - self.fit.at(k)
        if late <= 0.5 * T:
            self._longest_late = max(self._longest_late, self._late)
            self._late = 0
            return k
        self._late += 1
        need = self.late_threshold
        if self._late < need:
            return k
        n = min(need - 1, self._n)
        ks, ts = self._ks()[self._n - n:], self._ts()[self._n - n:]
        lates = np.append(ts - (self.fit.t_ref + T * (ks - self.fit.k_ref)), late)
        w = min(self._longest_late + 1, lates.size)
        envelope = np.lib.stride_tricks.sliding_window_view(lates, w).min(axis=1)
        if float(np.ptp(envelope)) >= 0.5 * T:
            return k                             # a staircase: keep counting, no shift
        m = int(round(float(lates.min()) / T))
        if m >= 1:
            self._kb[self._i0 + self._n - n:self._i0 + self._n] += m
            k += m
            self.shifts += 1
            self._since_fit = self.refit_every   # refit now
        self._late = 0
        return k

    def _grid_stamp(self, t: float, k: int) -> float:
        """The grid instant of the newest frame, k (refitting the window when due)."""
        if self.period_s is None:   # no nominal rate: the period from the first frames' span
            span = int(self._ks()[-1] - self._ks()[0])
            dt = float(self._ts()[-1] - self._ts()[0])
            if span < 1 or dt <= 0:
                return t
            self.nominal_fps = span / dt
        if self._n < 2:
            return t
        self._since_fit += 1
        self._since_period += 1
        if self.fit is None or self._n < self.min_period_fit or self._since_fit >= self.refit_every:
            guess = self.period_s
            assert guess is not None
            ks, ts = self._ks(), self._ts()
            if self._n >= self.min_period_fit and (
                    self._period is None or self._since_period >= min(self.period_every, self._n // 10)):
                self._period = fit_grid(ks, ts, guess, prior=self._prior).period_s
                self._since_period = 0
            period = self._period if self._period is not None else guess
            self.fit = fit_grid(ks[-self.window:], ts[-self.window:], period, fit_period=False)
            self._since_fit = 0
        return self.fit.at(k)


def filter_for(fps: float | None, *, enabled: bool = True) -> FrameStampFilter | None:
    """The stamp filter PerceptionReader and the realism bench apply (None when disabled), for a
    camera of nominal rate fps (frames/s; None or 0 when unknown)."""
    if not enabled:
        return None
    return FrameStampFilter(nominal_fps=float(fps) if fps else None)


def regularised(flt: FrameStampFilter | None, t: float, index: int | None) -> float:
    """The stamp of one frame as perception uses it: filtered, or the raw t when there is no filter."""
    return t if flt is None else flt.stamp(t, index)
