"""Single-link manipulator (30) with the heterogeneous disturbances of (15)-(16).

Pure numerics (numpy/scipy, no FMI).

    y'' + (sigma/a) y' + (Mgl/a) sin y = u/a + d1(t) + d2(t)            (30)
    mu' = W mu,  d1 = S mu                                               (16)

d1 comes from the exosystem; mu is propagated exactly with expm(W dt). d2 is a bounded
signal (the paper leaves it unknown; docs/paper-notes.md fixes the triangle used here). The
mechanical state [y, y'] is integrated with classical RK4 at fixed sub-steps of at
most `max_substep`, with u held over the communication step. Every time instant is
computed from an integer count (start + k * dt), never accumulated.
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm

from fascdf_common.manipulator import D2_SHAPES, ManipulatorParameters

#: Default RK4 sub-step: the paper's sampling period.
DEFAULT_MAX_SUBSTEP = 1e-4


@dataclass(frozen=True)
class BoundedDisturbance:
    """d2(t): a periodic bounded signal, zero at t = 0 (docs/paper-notes.md conventions).

    triangle: A (2/pi) asin(sin(2 pi f t)); square: A sign(sin(2 pi f t)); sine: A sin(2 pi f t).
    """

    shape: str = "triangle"
    amplitude: float = 2.0
    frequency: float = 2.0  # [Hz]

    def validate(self) -> None:
        if self.shape not in D2_SHAPES:
            raise ValueError(f"d2_shape must be one of {', '.join(D2_SHAPES)}, got {self.shape!r}")
        if not (math.isfinite(self.amplitude) and self.amplitude >= 0.0):
            raise ValueError(f"d2_amplitude must be finite and >= 0, got {self.amplitude}")
        if not (math.isfinite(self.frequency) and self.frequency > 0.0):
            raise ValueError(f"d2_frequency must be finite and > 0 [Hz], got {self.frequency}")

    def __call__(self, t: float) -> float:
        if self.shape == "none" or self.amplitude == 0.0:
            return 0.0
        s = math.sin(2.0 * math.pi * self.frequency * t)
        if self.shape == "triangle":
            return self.amplitude * (2.0 / math.pi) * math.asin(max(-1.0, min(1.0, s)))
        if self.shape == "square":
            return self.amplitude * (1.0 if s > 0.0 else -1.0 if s < 0.0 else 0.0)
        return self.amplitude * s


def check_exosystem(W: np.ndarray, S: np.ndarray, mu0: np.ndarray) -> None:
    q = W.shape[0]
    if W.shape != (q, q) or q < 1:
        raise ValueError(f"W must be square q x q, got shape {W.shape}")
    if S.shape != (q,) or mu0.shape != (q,):
        raise ValueError(f"S and mu0 must have q = {q} entries, got {S.size} and {mu0.size}")
    if not (np.all(np.isfinite(W)) and np.all(np.isfinite(S)) and np.all(np.isfinite(mu0))):
        raise ValueError("W, S and mu0 must be finite")


class ManipulatorPlant:
    """The plant (30) with d1 from (16) and d2 bounded; `advance` integrates one step."""

    def __init__(
        self,
        params: ManipulatorParameters = ManipulatorParameters(),
        y0: float = 0.5,
        y_dot0: float = -0.2,
        W: Sequence[Sequence[float]] = ((0.0, 1.0), (-1.0, 0.0)),
        S: Sequence[float] = (0.0, 1.0),
        mu0: Sequence[float] = (1.0, -1.0),
        d2: BoundedDisturbance = BoundedDisturbance(),
        max_substep: float = DEFAULT_MAX_SUBSTEP,
        start_time: float = 0.0,
    ) -> None:
        params.validate()
        d2.validate()
        W_arr = np.atleast_2d(np.asarray(W, dtype=float))
        S_arr = np.asarray(S, dtype=float).reshape(-1)
        mu0_arr = np.asarray(mu0, dtype=float).reshape(-1)
        check_exosystem(W_arr, S_arr, mu0_arr)
        if not (math.isfinite(y0) and math.isfinite(y_dot0)):
            raise ValueError("y0 and y_dot0 must be finite")
        if not (math.isfinite(max_substep) and max_substep > 0.0):
            raise ValueError(f"max_substep must be > 0, got {max_substep}")
        self.params = params
        self.d2 = d2
        self.W = W_arr
        self.S = S_arr
        self.max_substep = float(max_substep)
        self._kd = params.damping_ratio
        self._kg = params.gravity_gain
        self._inv_a = 1.0 / params.a
        self._S = [float(v) for v in S_arr]
        self._propagators: dict[float, tuple[list[list[float]], list[float], list[float]]] = {}
        self.start_time = float(start_time)
        self.y = float(y0)
        self.y_dot = float(y_dot0)
        self.mu = [float(v) for v in mu0_arr]
        self.time = self.start_time

    # -- exosystem ------------------------------------------------------------------
    def _exo_propagators(self, dt: float) -> tuple[list[list[float]], list[float], list[float]]:
        """expm(W dt), S expm(W dt/2) and S expm(W dt) as float lists, cached per sub-step."""
        cached = self._propagators.get(dt)
        if cached is None:
            full = expm(self.W * dt)
            cached = ([[float(v) for v in row] for row in full],
                      [float(v) for v in self.S @ expm(self.W * (0.5 * dt))],
                      [float(v) for v in self.S @ full])
            self._propagators[dt] = cached
        return cached

    @property
    def d1(self) -> float:
        return sum(s * m for s, m in zip(self._S, self.mu))

    def d2_at(self, t: float) -> float:
        return self.d2(t)

    def acceleration(self, y: float, y_dot: float, u: float, d: float) -> float:
        """y'' from (30)."""
        return u * self._inv_a - self._kd * y_dot - self._kg * math.sin(y) + d

    # -- integration ----------------------------------------------------------------
    def substeps_for(self, step: float) -> int:
        """Number of equal RK4 sub-steps so that none exceeds max_substep."""
        return max(1, math.ceil(step / self.max_substep * (1.0 - 1e-12)))

    def advance(self, current_time: float, step: float, u: float) -> None:
        """Integrate from current_time to current_time + step with u held."""
        if not (step > 0.0):
            raise ValueError(f"step must be > 0, got {step}")
        n = self.substeps_for(step)
        dt = step / n
        full, s_half, s_full = self._exo_propagators(dt)
        d2 = self.d2
        acceleration = self.acceleration
        y, v, mu = self.y, self.y_dot, self.mu
        d_start = sum(s * m for s, m in zip(self._S, mu)) + d2(current_time)
        for j in range(n):
            t0 = current_time + j * dt
            d_mid = sum(s * m for s, m in zip(s_half, mu)) + d2(t0 + 0.5 * dt)
            d_end = sum(s * m for s, m in zip(s_full, mu)) + d2(current_time + (j + 1) * dt)
            k1y, k1v = v, acceleration(y, v, u, d_start)
            y2, v2 = y + 0.5 * dt * k1y, v + 0.5 * dt * k1v
            k2y, k2v = v2, acceleration(y2, v2, u, d_mid)
            y3, v3 = y + 0.5 * dt * k2y, v + 0.5 * dt * k2v
            k3y, k3v = v3, acceleration(y3, v3, u, d_mid)
            y4, v4 = y + dt * k3y, v + dt * k3v
            k4y, k4v = v4, acceleration(y4, v4, u, d_end)
            y += dt / 6.0 * (k1y + 2.0 * k2y + 2.0 * k3y + k4y)
            v += dt / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v)
            mu = [sum(a * m for a, m in zip(row, mu)) for row in full]
            d_start = d_end
        self.y, self.y_dot, self.mu = y, v, mu
        self.time = current_time + step
