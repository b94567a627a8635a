"""The bed/belt plant: emitted motor steps -> true bed motion (hidden belt factor, backlash,
lost steps, hard end stops) through a continuous carriage/belt response.

Motor side: each step moves the pulley by step_m * belt_factor (the hidden truth). Through the
belt's dead band (backlash) and the hard end stops that gives the bed-side reference u(t), a
staircase. The bed follows u through a first-order driver lag and a second-order carriage/belt
resonance, H(s) = wn^2 / ((tau s + 1)(s^2 + 2 zeta wn s + wn^2)), so the true acceleration
(s^2 H, strictly proper) is continuous. x, v and a come from the exact zero-order-hold
discretisation of H on a uniform grid (a 3-state recursion run in blocks, see _BlockLTI); the held
input of every grid interval is the time-average of the staircase over it, so step timing finer
than the grid still counts.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm

from drivers.sim.config import PlantTruth


@dataclass(frozen=True)
class PlantLimits:
    """Where things are, in the bed coordinate (x = 0 at the left switch trip point), m."""

    left_trip_m: float
    right_trip_m: float
    hysteresis_m: float
    left_stop_m: float
    right_stop_m: float


@dataclass(frozen=True)
class Advance:
    """A simulated (not yet committed) stretch of plant samples."""

    k: np.ndarray        # grid indices of the new samples
    x: np.ndarray        # bed position, m
    v: np.ndarray        # m/s
    a: np.ndarray        # m/s^2
    U: np.ndarray        # held bed-side reference per interval, m
    pend_t: np.ndarray   # steps known to the plant (used ones first)
    pend_d: np.ndarray
    n_use: int           # steps executed in this stretch
    state: dict


class _Series:
    """Uniformly sampled history (x, v, a) at t_k = k * dt, k >= k0, pruned to a maximum length."""

    def __init__(self, dt: float, k0: int, x0: float, max_len: int) -> None:
        self.dt = dt
        self.k0 = k0
        self.max_len = max(int(max_len), 16)
        cap = 4096
        self._buf = np.zeros((3, cap))
        self._buf[:, 0] = (x0, 0.0, 0.0)
        self.n = 1

    @property
    def k_end(self) -> int:
        """Grid index of the newest sample."""
        return self.k0 + self.n - 1

    def append(self, x: np.ndarray, v: np.ndarray, a: np.ndarray) -> None:
        m = len(x)
        if self.n + m > self._buf.shape[1]:
            keep = min(self.n, self.max_len)
            drop = self.n - keep
            cap = max(self._buf.shape[1], 2 * (keep + m))
            nb = np.zeros((3, cap))
            nb[:, :keep] = self._buf[:, drop:self.n]
            self._buf = nb
            self.k0 += drop
            self.n = keep
        self._buf[0, self.n:self.n + m] = x
        self._buf[1, self.n:self.n + m] = v
        self._buf[2, self.n:self.n + m] = a
        self.n += m

    def last(self, count: int) -> np.ndarray:
        """The newest `count` samples as a (3, count) array, oldest first (padded with the first)."""
        if self.n >= count:
            return self._buf[:, self.n - count:self.n]
        pad = np.repeat(self._buf[:, :1], count - self.n, axis=1)
        return np.concatenate([pad, self._buf[:, :self.n]], axis=1)

    def interp(self, row: int, t: np.ndarray) -> np.ndarray:
        """Linear interpolation of one row at times t (clamped to the stored span)."""
        f = np.asarray(t, dtype=float) / self.dt - self.k0
        f = np.clip(f, 0.0, self.n - 1)
        i = np.minimum(np.floor(f).astype(np.int64), max(self.n - 2, 0))
        w = f - i
        y = self._buf[row]
        if self.n == 1:
            return np.full_like(f, y[0])
        return y[i] * (1.0 - w) + y[i + 1] * w

    def window(self, k_lo: int, k_hi: int) -> tuple[np.ndarray, np.ndarray]:
        """Grid indices and rows for k in [k_lo, k_hi] (clipped to what is stored)."""
        lo = max(k_lo - self.k0, 0)
        hi = min(k_hi - self.k0, self.n - 1)
        if hi < lo:
            return np.zeros(0, dtype=np.int64), np.zeros((3, 0))
        return np.arange(lo, hi + 1) + self.k0, self._buf[:, lo:hi + 1]


class _BlockLTI:
    """Exact zero-order-hold discretisation of H(s) = wn^2 / ((tau s + 1)(s^2 + 2 zeta wn s + wn^2))
    as a 3-state recursion s[k+1] = Ad s[k] + Bd u[k], with outputs (x, v, a) = C s.

    Runs in blocks of B samples with precomputed powers of Ad, so a chunk costs a few numpy
    products whatever its length (no Python loop per sample, no filter set-up per call)."""

    B = 64

    def __init__(self, truth: PlantTruth, dt: float) -> None:
        wn = 2.0 * np.pi * truth.natural_freq_hz
        z = truth.damping_ratio
        tau = truth.driver_lag_s
        # companion form of 1 / den(s), den = (tau s + 1)(s^2 + 2 z wn s + wn^2) (monic: / tau)
        den = np.polymul([tau, 1.0], [1.0, 2.0 * z * wn, wn * wn]) / tau
        A = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [-den[3], -den[2], -den[1]]])
        Bc = np.array([0.0, 0.0, 1.0])
        g = wn * wn / tau
        # y = g * q; the state is (q, q', q''), so x = g q, v = g q', a = g q''
        self.C = np.diag([g, g, g])
        M = np.zeros((4, 4))
        M[:3, :3] = A * dt
        M[:3, 3] = Bc * dt
        E = expm(M)
        self.Ad = E[:3, :3]
        self.Bd = E[:3, 3]
        self.A = A
        self.Bc = Bc
        P = np.empty((self.B + 1, 3, 3))
        P[0] = np.eye(3)
        for k in range(self.B):
            P[k + 1] = self.Ad @ P[k]
        self.P = P
        G = P[:self.B] @ self.Bd                          # G[i] = Ad^i Bd
        T = np.zeros((self.B, self.B, 3))
        for k in range(self.B):
            T[k, :k + 1] = G[k::-1]                       # T[k, j] = Ad^(k-j) Bd, j <= k
        self.CP = np.einsum("os,ksr->kor", self.C, P[1:])  # C Ad^(k+1)
        self.CT = np.einsum("os,kjs->kjo", self.C, T)      # C Ad^(k-j) Bd
        self.G_rev = G[::-1].copy()                        # for the state at a block's end

    def rest_state(self, x: float) -> np.ndarray:
        """State at rest at position x (input held at x)."""
        return np.linalg.solve(self.A, -self.Bc * x)

    def run(self, s0: np.ndarray, U: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Outputs (m, 3) = (x, v, a) at the end of each held interval, and the final state."""
        m = len(U)
        Bk = self.B
        nb, rem = divmod(m, Bk)
        out = np.empty((m, 3))
        s = s0
        if nb:
            Ub = U[:nb * Bk].reshape(nb, Bk)
            forced = np.einsum("kjo,bj->bko", self.CT, Ub)
            ends = Ub @ self.G_rev                         # forced state at each block's end
            starts = np.empty((nb, 3))
            PB = self.P[Bk]
            for b in range(nb):
                starts[b] = s
                s = PB @ s + ends[b]
            free = np.einsum("kor,br->bko", self.CP, starts)
            out[:nb * Bk] = (forced + free).reshape(nb * Bk, 3)
        if rem:
            u = U[nb * Bk:]
            out[nb * Bk:] = self.CP[:rem] @ s + np.einsum("kjo,j->ko", self.CT[:rem, :rem], u)
            s = self.P[rem] @ s + self.G_rev[Bk - rem:].T @ u
        return out, s


class Plant:
    """The true mechanics. Not thread-safe: SimWorld serialises every call under its lock."""

    def __init__(self, truth: PlantTruth, *, step_m: float, travel_m: float, start_m: float,
                 rate_hz: float, history_s: float, torque_force_n: float, carriage_mass_kg: float) -> None:
        self.truth = truth
        self.step_nominal_m = step_m
        self.step_true_m = step_m * truth.belt_factor
        self.dt = 1.0 / rate_hz
        right = travel_m + truth.right_switch_offset_m
        self.limits = PlantLimits(0.0, right, truth.switch_hysteresis_m,
                                  -truth.end_stop_overtravel_m, right + truth.end_stop_overtravel_m)
        if not self.limits.left_stop_m <= start_m <= self.limits.right_stop_m:
            raise ValueError(f"sim start_position_m = {start_m} m is outside the hard end stops "
                             f"[{self.limits.left_stop_m:.4f}, {self.limits.right_stop_m:.4f}] m")
        self._lti = _BlockLTI(truth, self.dt)
        self._state = self._lti.rest_state(start_m)
        self.series = _Series(self.dt, 0, start_m, int(history_s * rate_hz))
        self.u = start_m              # bed-side reference (after backlash and end stops), m
        self.gap = 0.0                # motor minus bed-side reference inside the dead band, m
        self.torque_force_n = torque_force_n
        self.carriage_mass_kg = carriage_mass_kg
        self.payload_kg = 0.0
        self.motor_enabled = True
        self.lost_steps = 0
        self.end_stop_hits = 0
        self._hist_t = np.zeros(0)            # the last commanded steps (torque check)
        self._hist_d = np.zeros(0, dtype=np.int8)
        self._pend_t = np.zeros(0)
        self._pend_d = np.zeros(0, dtype=np.int8)

    # ------------------------------------------------------------------ time
    @property
    def t(self) -> float:
        """Time of the newest simulated sample, s."""
        return self.series.k_end * self.dt

    def a_max_true(self) -> float:
        """Largest acceleration the motor can give the payload, m/s^2 (no margin)."""
        return self.truth.torque_capacity * self.torque_force_n / (self.carriage_mass_kg + self.payload_kg)

    # -------------------------------------------------------- step processing
    _ACC_WINDOW = 16  # steps per velocity estimate of the torque check

    def _overload(self, t: np.ndarray, d: np.ndarray) -> np.ndarray:
        """Steps whose commanded acceleration exceeds what the motor can give the payload.

        Velocity is estimated over windows of N steps (robust at reversals), acceleration from two
        consecutive windows."""
        n_w = self._ACC_WINDOW
        tt = np.concatenate([self._hist_t, t])
        pos = np.cumsum(np.concatenate([self._hist_d, d]).astype(float)) * self.step_nominal_m
        h = len(self._hist_t)
        i = np.arange(h, h + len(t))
        ok = i >= 2 * n_w
        bad = np.zeros(len(t), dtype=bool)
        if ok.any():
            j = i[ok]
            v1 = (pos[j] - pos[j - n_w]) / np.maximum(tt[j] - tt[j - n_w], 1e-9)
            v0 = (pos[j - n_w] - pos[j - 2 * n_w]) / np.maximum(tt[j - n_w] - tt[j - 2 * n_w], 1e-9)
            span = (tt[j] - tt[j - 2 * n_w]) / 2.0
            acc = (v1 - v0) / np.maximum(span, 1e-9)
            # a window that spans a rest is not an acceleration demand
            acc[span > 0.05] = 0.0
            bad[ok] = np.abs(acc) > self.a_max_true()
        return bad

    def _weights(self, t: np.ndarray, d: np.ndarray) -> tuple[np.ndarray, dict]:
        """Bed-side reference after each step (m) and the plant state after them."""
        n = len(t)
        s = self.step_true_m
        moved = d.astype(float) * s
        lost = 0
        if not self.motor_enabled and self.truth.estop_cuts_motor:
            moved[:] = 0.0
            lost = n
        elif self.truth.lost_steps and n:
            bad = self._overload(t, d)
            moved[bad] = 0.0
            lost = int(bad.sum())
        gap = self.gap
        h = self.truth.backlash_m / 2.0
        if h > 0 and n:
            nz = np.nonzero(moved)[0]
            if len(nz):
                sgn = np.sign(moved[nz])
                starts = np.concatenate([[0], np.nonzero(np.diff(sgn))[0] + 1])
                ends = np.concatenate([starts[1:], [len(nz)]])
                for a0, a1 in zip(starts, ends):
                    idx = nz[a0:a1]
                    dirn = sgn[a0]
                    slack = h - dirn * gap           # motor travel before the belt engages
                    cum = np.cumsum(np.abs(moved[idx]))
                    bed = np.clip(cum - slack, 0.0, None)
                    if bed[-1] > 0.0:
                        gap = dirn * h
                    else:
                        gap = gap + dirn * cum[-1]
                    moved[idx] = dirn * np.diff(np.concatenate([[0.0], bed]))
        # hard end stops on the bed-side reference
        lo, hi = self.limits.left_stop_m, self.limits.right_stop_m
        u_steps = self.u + np.cumsum(moved)
        hits = 0
        if n and (u_steps.min() < lo or u_steps.max() > hi):
            u = self.u
            out = np.empty(n)
            for i in range(n):
                nu = u + moved[i]
                if nu < lo or nu > hi:
                    nu = min(max(nu, lo), hi)
                    lost += 1
                    hits += 1
                out[i] = nu
                u = nu
            u_steps = out
        state = {"gap": gap, "lost": lost, "hits": hits,
                 "u": float(u_steps[-1]) if n else self.u}
        return u_steps, state

    # ---------------------------------------------------------------- advance
    def simulate(self, t_end: float, steps_t: np.ndarray, steps_d: np.ndarray) -> "Advance":
        """Simulate the grid samples up to t_end with the plant's pending steps plus the given
        newly emitted ones (absolute times, increasing). Nothing changes until commit()."""
        if len(steps_t):
            pend_t = np.concatenate([self._pend_t, np.maximum(steps_t, self.t)])
            pend_d = np.concatenate([self._pend_d, steps_d.astype(np.int8)])
        else:
            pend_t, pend_d = self._pend_t, self._pend_d
        k_start = self.series.k_end
        m = int(np.floor(t_end / self.dt + 1e-9)) - k_start
        if m <= 0:
            e = np.zeros(0)
            return Advance(np.zeros(0, dtype=np.int64), e, e, e, e, pend_t, pend_d, 0, {})
        t_hi = (k_start + m) * self.dt
        n_use = int(np.searchsorted(pend_t, t_hi, side="right"))
        st, sd = pend_t[:n_use], pend_d[:n_use]
        u_after, state = self._weights(st, sd)
        # held input per interval: average of the staircase over the interval
        u_prev = self.u
        U = np.full(m, u_prev)
        if n_use:
            rel = st / self.dt - k_start              # fractional grid position of each step
            j = np.clip(np.floor(rel).astype(np.int64), 0, m - 1)
            du = np.diff(np.concatenate([[u_prev], u_after]))
            frac = np.clip((j + 1) - rel, 0.0, 1.0)    # share of its interval after the step
            inc = np.bincount(j, weights=du * frac, minlength=m)
            full = np.bincount(j, weights=du, minlength=m)
            U = U + np.concatenate([[0.0], np.cumsum(full)[:-1]]) + inc
        Y, s_end = self._lti.run(self._state, U)
        x = np.clip(Y[:, 0], self.limits.left_stop_m, self.limits.right_stop_m)
        k = np.arange(k_start + 1, k_start + m + 1)
        state["s_end"] = s_end
        return Advance(k, x, Y[:, 1].copy(), Y[:, 2].copy(), U, pend_t, pend_d, n_use, state)

    def commit(self, r: "Advance") -> None:
        """Make a simulated advance the truth."""
        if len(r.k) == 0:
            self._pend_t, self._pend_d = r.pend_t, r.pend_d
            return
        assert r.k[0] == self.series.k_end + 1, "plant advance out of order"
        n_use = r.n_use
        self.series.append(r.x, r.v, r.a)
        st = r.state
        self._state = st["s_end"]
        self.u = st["u"]
        self.gap = st["gap"]
        self.lost_steps += st["lost"]
        self.end_stop_hits += st["hits"]
        keep = 2 * self._ACC_WINDOW
        self._hist_t = np.concatenate([self._hist_t, r.pend_t[:n_use]])[-keep:]
        self._hist_d = np.concatenate([self._hist_d, r.pend_d[:n_use]])[-keep:]
        self._pend_t = r.pend_t[n_use:]
        self._pend_d = r.pend_d[n_use:]

    # ------------------------------------------------------------------ truth
    def position(self, t: np.ndarray) -> np.ndarray:
        return self.series.interp(0, t)

    def velocity(self, t: np.ndarray) -> np.ndarray:
        return self.series.interp(1, t)

    def acceleration(self, t: np.ndarray) -> np.ndarray:
        return self.series.interp(2, t)
