"""A hand-moved target and an optical-tracker-like sensor (60 Hz, sub-millimetre noise)."""

from __future__ import annotations

import math

import numpy as np

from ..validation import positive


class HandTarget:
    """Smooth seeded random motion inside a box, like an object moved slowly by hand.

    Each axis is a sum of ``n_waves`` sinusoids with random phases and frequencies in
    ``[f_min, f_max]`` Hz, scaled so that the motion never leaves the box
    ``centre ± extent / 2`` and never moves faster than ``speed_max`` per axis. With
    ``ramp > 0`` the motion is blended in from the centre over the first ``ramp`` seconds
    (the blend's own speed is included in the bound); by default the hand is already moving.

    Parameters
    ----------
    centre : array, shape (3,)
        Box centre (m, robot base frame).
    extent : array, shape (3,)
        Box size (m); the paper: 1.0 x 0.3 x 0.3 m.
    seed : int
    f_min, f_max : float
        Frequency band (Hz) of the motion.
    speed_max : float
        The amplitudes are scaled down further so that the speed stays below this (m/s).
    """

    def __init__(
        self,
        centre,
        extent=(1.0, 0.3, 0.3),
        seed: int = 0,
        f_min: float = 0.01,
        f_max: float = 0.06,
        n_waves: int = 3,
        speed_max: float = 0.05,
        ramp: float = 0.0,
    ):
        self.centre = np.array(centre, float)
        self.extent = np.array(extent, float)
        if self.centre.shape != (3,) or self.extent.shape != (3,) or np.any(self.extent <= 0):
            raise ValueError(f"centre and extent must be 3-vectors with extent > 0, got {centre!r}, {extent!r}")
        positive("f_max", f_max)
        positive("speed_max", speed_max)
        rng = np.random.default_rng(seed)
        self.freq = 2 * np.pi * rng.uniform(f_min, f_max, size=(3, n_waves))
        self.phase = rng.uniform(0, 2 * np.pi, size=(3, n_waves))
        w = rng.uniform(0.5, 1.0, size=(3, n_waves))
        w /= w.sum(axis=1, keepdims=True)
        amp = w * (self.extent[:, None] / 2.0)
        # speed bound per axis, start-up blend b(t) included: |b raw' + b' raw| <=
        # sum |a_k w_k| + max(b') sum |a_k|, with max(b') = 1.5 / ramp for the smoothstep
        self.ramp = float(ramp)
        blend_rate = 1.5 / self.ramp if self.ramp > 0 else 0.0
        speed = np.sum(np.abs(amp * self.freq), axis=1) + blend_rate * np.sum(np.abs(amp), axis=1)
        scale = np.minimum(1.0, speed_max / np.maximum(speed, 1e-12))
        self.amp = amp * scale[:, None]

    def _raw(self, t):
        return np.sum(self.amp * np.sin(self.freq * t + self.phase), axis=1)

    def _raw_d(self, t):
        return np.sum(self.amp * self.freq * np.cos(self.freq * t + self.phase), axis=1)

    def _blend(self, t):
        if t >= self.ramp or self.ramp <= 0.0:
            return 1.0, 0.0
        x = t / self.ramp
        return x * x * (3 - 2 * x), 6 * x * (1 - x) / self.ramp

    def position(self, t: float) -> np.ndarray:
        """Target position at time t (m), shape (3,)."""
        b, _ = self._blend(t)
        return self.centre + b * self._raw(t)

    def velocity(self, t: float) -> np.ndarray:
        """Target velocity at time t (m/s), shape (3,)."""
        b, bd = self._blend(t)
        return b * self._raw_d(t) + bd * self._raw(t)

    def positions(self, t: np.ndarray) -> np.ndarray:
        """Target positions at many times at once (m), shape (n, 3) for ``t`` of shape (n,)."""
        t = np.asarray(t, dtype=float)
        raw = np.einsum("ak,nak->na", self.amp, np.sin(self.freq[None] * t[:, None, None] + self.phase[None]))
        x = np.clip(t / self.ramp, 0.0, 1.0) if self.ramp > 0 else np.ones_like(t)
        b = x * x * (3 - 2 * x)
        return self.centre + b[:, None] * raw


class StaticTarget:
    """A target that does not move: ``position`` (3,) m, robot base frame."""

    def __init__(self, position):
        try:
            p = np.array(position, float)
        except (TypeError, ValueError):
            p = np.full(0, math.nan)
        if p.shape != (3,) or not np.all(np.isfinite(p)):
            raise ValueError(f"position must be a finite 3-vector (m), got {position!r}")
        self.p = p

    def position(self, t):
        return self.p.copy()

    def velocity(self, t):
        return np.zeros_like(self.p)

    def positions(self, t):
        return np.tile(self.p, (len(t), 1))


class RecordedTarget:
    """A recorded target path: positions ``X`` (n, 3) m at times ``t`` (n,) s, replayed from the run's start.

    ``t`` is shifted so that its first sample is at t = 0 of the run; between samples the position is
    interpolated linearly (the velocity is that segment's slope); before the first sample and after the
    last one the end positions hold (velocity 0). ``t`` must be finite and strictly increasing, ``X``
    finite (:func:`wbc_dmp.dmp.demo_file.read_target` reads and checks a file of them).
    """

    def __init__(self, t, X):
        t = np.asarray(t, float)
        X = np.asarray(X, float)
        if t.ndim != 1 or t.size < 1 or not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0.0):
            raise ValueError(f"t must be finite, strictly increasing times (s), shape (n,), got shape {t.shape}")
        if X.shape != (t.size, 3) or not np.all(np.isfinite(X)):
            raise ValueError(f"X must be finite positions (m) of shape ({t.size}, 3), got shape {X.shape}")
        self.t = t - t[0]
        self.X = np.ascontiguousarray(X)

    def position(self, t: float) -> np.ndarray:
        """Target position at time t (m), shape (3,)."""
        return self.positions(np.array([t]))[0]

    def velocity(self, t: float) -> np.ndarray:
        """Target velocity at time t (m/s), shape (3,): the slope of the segment holding t."""
        tt = self.t
        if tt.size < 2 or t < tt[0] or t >= tt[-1]:
            return np.zeros(3)
        i = int(np.searchsorted(tt, t, side="right")) - 1
        return (self.X[i + 1] - self.X[i]) / (tt[i + 1] - tt[i])

    def positions(self, t: np.ndarray) -> np.ndarray:
        """Target positions at many times at once (m), shape (n, 3) for ``t`` of shape (n,)."""
        t = np.asarray(t, float)
        return np.stack([np.interp(t, self.t, self.X[:, i]) for i in range(3)], axis=1)


class AcceleratingTarget:
    """A target starting at rest at ``start`` and accelerating at the constant ``accel`` (m/s²)."""

    def __init__(self, start, accel):
        self.start = np.array(start, float)
        self.accel = np.array(accel, float)

    def position(self, t: float) -> np.ndarray:
        return self.start + 0.5 * t * t * self.accel

    def velocity(self, t: float) -> np.ndarray:
        return t * self.accel

    def positions(self, t: np.ndarray) -> np.ndarray:
        t = np.asarray(t, float)
        return self.start[None, :] + 0.5 * (t * t)[:, None] * self.accel[None, :]


class JumpTarget:
    """Another target displaced by ``offset`` (m) from time ``t_jump`` on: a teleport, or the
    object put down elsewhere (combine with a sensor ``blackout`` for "reappears elsewhere")."""

    def __init__(self, base, t_jump: float, offset):
        self.base = base
        self.t_jump = float(t_jump)
        self.offset = np.array(offset, float)
        if self.offset.shape != (3,) or not np.all(np.isfinite(self.offset)):
            raise ValueError(f"offset must be a finite 3-vector, got {offset!r}")

    def position(self, t: float) -> np.ndarray:
        return self.base.position(t) + (self.offset if t >= self.t_jump else 0.0)

    def velocity(self, t: float) -> np.ndarray:
        return self.base.velocity(t)

    def positions(self, t: np.ndarray) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        return self.base.positions(t) + (t >= self.t_jump)[:, None] * self.offset


class TrackerSensor:
    """Samples a target at ``rate_hz`` with Gaussian noise (optical tracker, ~0.25 mm RMS).

    ``dropout`` is the probability that a sample is lost (returned as None); ``nan_rate``
    that it arrives as NaN; ``jump_rate`` that it is an outlier displaced by ``jump_size`` m.
    ``blackouts`` is a sequence of ``(t0, t1)`` intervals (s) in which every sample is lost
    (the object occluded, or the tracker off; ``t1 = inf`` for good).
    """

    def __init__(
        self,
        target,
        rate_hz: float = 60.0,
        noise_std: float = 0.00025,
        seed: int = 0,
        dropout: float = 0.0,
        nan_rate: float = 0.0,
        jump_rate: float = 0.0,
        jump_size: float = 0.2,
        blackouts=(),
    ):
        self.target = target
        self.period = 1.0 / positive("rate_hz", rate_hz)
        self.noise_std = float(noise_std)
        self._seed = seed
        self.rng = np.random.default_rng(seed + 1000)
        self.dropout, self.nan_rate, self.jump_rate, self.jump_size = dropout, nan_rate, jump_rate, jump_size
        self.blackouts = tuple((float(a), float(b)) for a, b in blackouts)
        for a, b in self.blackouts:
            if not (a <= b):
                raise ValueError(f"blackouts: each interval must be (t0, t1) with t0 <= t1, got {(a, b)!r}")
        self.next_time = 0.0

    def reset(self) -> None:
        """Start sampling again from t = 0 with the same noise sequence."""
        self.rng = np.random.default_rng(self._seed + 1000)
        self.next_time = 0.0

    def poll(self, t: float):
        """Return ``(t_sample, sample)`` when a sample is due at or before ``t``, else None."""
        if t + 1e-12 < self.next_time:
            return None
        ts = self.next_time
        self.next_time += self.period
        x = self.target.position(ts) + self.rng.normal(0.0, self.noise_std, 3)
        u = self.rng.random()
        if any(a <= ts < b for a, b in self.blackouts):
            return ts, None
        if u < self.dropout:
            return ts, None
        if u < self.dropout + self.nan_rate:
            return ts, np.full(3, math.nan)
        if u < self.dropout + self.nan_rate + self.jump_rate:
            return ts, x + self.jump_size * self.rng.normal(size=3)
        return ts, x
