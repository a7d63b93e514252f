"""Today's numerical cores, kept as the reference for the plain-float kernels (tests and benchmarks only).

A verbatim copy of the per-step code of plant_fmu/manipulator.py (ManipulatorPlant,
BoundedDisturbance), observer_fmu/cdf_observer.py (ManipulatorObserver) and
controller_fmu/fas_controller.py (FasControlLaw, Reference, ControlOutput) as they were at
commit 44bde48, renamed so that nothing confuses them with the live cores. Only the class
and function names changed. The observer's design-time functions (design_observer,
hold_discretisation, check_input_hold) are imported from the live module: they run once at
initialisation, the kernels did not change them, and tests/test_cores.py checks them
against independent computations.

tests/test_fast_cores.py checks that the live cores give these cores' outputs to round-off;
benchmarks/core_speed.py times both in one run.
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm

from fascdf_common.manipulator import ManipulatorParameters
from observer_fmu.cdf_observer import (
    ArrayLike,
    ObserverDesignError,
    check_input_hold,
    design_observer,
    hold_discretisation,
)

# --- plant_fmu/manipulator.py ------------------------------------------------------------
REFERENCE_D2_SHAPES = ("triangle", "square", "sine", "none")

#: Default RK4 sub-step: the paper's sampling period.
REFERENCE_DEFAULT_MAX_SUBSTEP = 1e-4


@dataclass(frozen=True)
class ReferenceBoundedDisturbance:
    """d2(t): a periodic bounded signal, zero at t = 0 (docs/paper-notes.md conventions).

    triangle: A (2/pi) asin(sin(2 pi f t)); square: A sign(sin(2 pi f t)); sine: A sin(2 pi f t).
    """

    shape: str = "triangle"
    amplitude: float = 2.0
    frequency: float = 2.0  # [Hz]

    def validate(self) -> None:
        if self.shape not in REFERENCE_D2_SHAPES:
            raise ValueError(f"d2_shape must be one of {', '.join(REFERENCE_D2_SHAPES)}, got {self.shape!r}")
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


def reference_check_exosystem(W: np.ndarray, S: np.ndarray, mu0: np.ndarray) -> None:
    q = W.shape[0]
    if W.shape != (q, q) or q < 1:
        raise ValueError(f"W must be square q x q, got shape {W.shape}")
    if S.shape != (q,) or mu0.shape != (q,):
        raise ValueError(f"S and mu0 must have q = {q} entries, got {S.size} and {mu0.size}")
    if not (np.all(np.isfinite(W)) and np.all(np.isfinite(S)) and np.all(np.isfinite(mu0))):
        raise ValueError("W, S and mu0 must be finite")


class ReferencePlant:
    """The plant (30) with d1 from (16) and d2 bounded; `advance` integrates one step."""

    def __init__(
        self,
        params: ManipulatorParameters = ManipulatorParameters(),  # noqa: B008 (frozen dataclass, as in the original)
        y0: float = 0.5,
        y_dot0: float = -0.2,
        W: Sequence[Sequence[float]] = ((0.0, 1.0), (-1.0, 0.0)),
        S: Sequence[float] = (0.0, 1.0),
        mu0: Sequence[float] = (1.0, -1.0),
        d2: ReferenceBoundedDisturbance = ReferenceBoundedDisturbance(),
        max_substep: float = REFERENCE_DEFAULT_MAX_SUBSTEP,
        start_time: float = 0.0,
    ) -> None:
        params.validate()
        d2.validate()
        W_arr = np.atleast_2d(np.asarray(W, dtype=float))
        S_arr = np.asarray(S, dtype=float).reshape(-1)
        mu0_arr = np.asarray(mu0, dtype=float).reshape(-1)
        reference_check_exosystem(W_arr, S_arr, mu0_arr)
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


# --- observer_fmu/cdf_observer.py ---------------------------------------------------------
class ReferenceObserver:
    """The observer (33) for the manipulator (32), with the per-step work in plain floats.

    State order Y = [z1, z2, mu_1..mu_q]; z2 = y' + (sigma/a) y (31).
    The forcing is phi_bar(y) + L y + B u with phi_bar = [-(sigma/a) y, -(Mgl/a) sin y, 0..]
    and B = [0, 1/a, 0..], i.e. c_y * y + e2 * (u/a - (Mgl/a) sin y) with c_y = L - (sigma/a) e1.
    Same discretisation as SampledCdfObserver, with its matrices folded into vectors.
    """

    def __init__(self, params: ManipulatorParameters, W: ArrayLike, S: ArrayLike, h: float,
                 alpha: float | None = None, L: ArrayLike | None = None,
                 input_hold: str = "extrapolate") -> None:
        params.validate()
        self.params = params
        self.design = design_observer(2, W, S, alpha=alpha, L=L)
        if not (math.isfinite(h) and h > 0.0):
            raise ObserverDesignError(f"sampling period h must be positive, got {h}")
        self.h = float(h)
        self.input_hold = check_input_hold(input_hold)
        Ad, B0, B1 = hold_discretisation(self.design.error_matrix, self.h)
        c_y = self.design.L.copy()
        c_y[0] -= params.damping_ratio
        self._Ad = [[float(v) for v in row] for row in Ad]
        self._b0y = [float(v) for v in B0 @ c_y]
        self._b02 = [float(v) for v in B0[:, 1]]
        self._b1y = [float(v) for v in B1 @ c_y]
        self._b12 = [float(v) for v in B1[:, 1]]
        self._S = [float(v) for v in self.design.S]
        self._n = self.design.n
        self._inv_a = 1.0 / params.a
        self._kg = params.gravity_gain
        self._kd = params.damping_ratio
        self._extrapolate = self.input_hold == "extrapolate"
        self.state: list[float] = [0.0] * self._n
        self.previous_y: float | None = None
        self.y_end = 0.0

    def reset(self, y: float, initial_state: ArrayLike | None = None) -> None:
        """Start from Yhat(0) (zero by default) with the first sample y."""
        self.state = [0.0] * self._n if initial_state is None else [float(v) for v in initial_state]
        self.previous_y = None
        self.y_end = float(y)

    def step(self, y: float, u: float) -> None:
        """Advance one sampling period from the sample y with u held."""
        sin_y = math.sin(y)
        f0 = u * self._inv_a - self._kg * sin_y
        x = self.state
        new = [sum(a_ij * x_j for a_ij, x_j in zip(row, x)) + b0y * y + b02 * f0
               for row, b0y, b02 in zip(self._Ad, self._b0y, self._b02)]
        if self._extrapolate and self.previous_y is not None:
            dy = y - self.previous_y
            df = -self._kg * (math.sin(y + dy) - sin_y)
            new = [v + b1y * dy + b12 * df for v, b1y, b12 in zip(new, self._b1y, self._b12)]
            self.y_end = y + dy
        else:
            self.y_end = y
        self.previous_y = y
        self.state = new

    @property
    def z1_hat(self) -> float:
        return self.state[0]

    @property
    def z2_hat(self) -> float:
        return self.state[1]

    @property
    def mu_hat(self) -> list[float]:
        return self.state[2:]

    @property
    def d1_hat(self) -> float:
        """d1_hat = S mu_hat."""
        return sum(s * mu for s, mu in zip(self._S, self.state[2:]))

    @property
    def y_dot_hat(self) -> float:
        """y'_hat = z2_hat - (sigma/a) y (Section 4) at the end of the last step.

        y there is the held or extrapolated sample, the observer's own view of y at that
        instant, so the output does not depend on the input at the same instant.
        """
        return self.state[1] - self._kd * self.y_end


# --- controller_fmu/fas_controller.py -----------------------------------------------------
@dataclass(frozen=True)
class ReferenceTrajectory:
    """Closed-form solution of y_d'' + 2 y_d' + y_d = A sin(w t) from rest at t = 0."""

    amplitude: float = 1.5
    omega: float = 0.6  # [rad/s]

    def validate(self) -> None:
        if not (math.isfinite(self.amplitude) and math.isfinite(self.omega)):
            raise ValueError("ref_amplitude and ref_omega must be finite")
        if self.omega < 0.0:
            raise ValueError(f"ref_omega must be >= 0 [rad/s], got {self.omega}")

    def __call__(self, t: float) -> tuple[float, float, float]:
        """(y_d, y_d', y_d'') at time t >= 0."""
        A, w = self.amplitude, self.omega
        den = (1.0 - w * w) ** 2 + 4.0 * w * w
        # particular solution A [(1 - w^2) sin wt - 2 w cos wt] / den
        s, c = math.sin(w * t), math.cos(w * t)
        p = A * ((1.0 - w * w) * s - 2.0 * w * c) / den
        p_dot = A * w * ((1.0 - w * w) * c + 2.0 * w * s) / den
        # homogeneous (c1 + c2 t) e^-t matching y_d(0) = y_d'(0) = 0
        c1 = 2.0 * A * w / den
        c2 = c1 - A * w * (1.0 - w * w) / den
        e = math.exp(-t)
        h = (c1 + c2 * t) * e
        h_dot = (c2 - c1 - c2 * t) * e
        yd, yd_dot = p + h, p_dot + h_dot
        yd_ddot = A * s - 2.0 * yd_dot - yd
        return yd, yd_dot, yd_ddot


@dataclass(frozen=True)
class ReferenceControlOutput:
    u: float
    beta: float
    y_d: float
    y_d_dot: float
    y_d_ddot: float


class ReferenceControlLaw:
    """The law (38) with tau of the corrected (37) and the built-in reference."""

    def __init__(self, params: ManipulatorParameters = ManipulatorParameters(), r: float = 12.0,  # noqa: B008
                 reference: ReferenceTrajectory = ReferenceTrajectory()) -> None:
        params.validate()
        reference.validate()
        if not (math.isfinite(r) and r >= 1.0):
            raise ValueError(f"r must be a finite number >= 1 (Section 4), got {r}")
        self.params = params
        self.r = float(r)
        self.reference = reference
        self._a = params.a
        self._kd = params.damping_ratio
        self._kg = params.gravity_gain

    def tau(self, y: float, beta: float, yd_dot: float, yd_ddot: float) -> float:
        """tau of (37), corrected per docs/paper-notes.md."""
        r, kd = self.r, self._kd
        return (r * r * beta - self._kg * math.sin(y) - yd_ddot - 2.0 * r * yd_dot
                - kd * (2.0 * r - kd) * y)

    def control(self, t: float, y: float, z2_hat: float, d1_hat: float) -> ReferenceControlOutput:
        """u of (38) at time t from the measured y and the observer's z2_hat, d1_hat."""
        yd, yd_dot, yd_ddot = self.reference(t)
        beta = y - yd
        tau = self.tau(y, beta, yd_dot, yd_ddot)
        u = -self._a * (tau + (2.0 * self.r - self._kd) * z2_hat + d1_hat)
        return ReferenceControlOutput(u=u, beta=beta, y_d=yd, y_d_dot=yd_dot, y_d_ddot=yd_ddot)
