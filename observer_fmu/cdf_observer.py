"""Composite-disturbance-filtering (CDF) observer, Section 3 of the paper.

Pure numerics (no FMI; numpy/scipy for the design and the discretisation, plain floats in
ManipulatorObserver's per-step work). Equation numbers refer to
"Composite disturbance filtering and full actuation control for fully observed
systems", Sections 3-4.

The system class (15): an m-th order chain z1' = z2 + phi_1(y), ..., zm' = eta(y) u
+ phi_m(y) + d1 + d2, y = z1, with d1 = S mu from the exosystem mu' = W mu (16).
Stacking Y = [z1..zm, mu] gives (19): Y' = F Y + phi_bar(y) + E [eta(y) u + d2],
y = C Y, with F from (18) and E the m-th unit vector of length m + q (docs/paper-notes.md erratum).

The observer (23): Yhat' = (F - L C) Yhat + phi_bar(y) + L y + E eta(y) u, with L
placed so that every eigenvalue of F - L C equals -alpha (Ackermann's formula).
It is discretised exactly over a sampling period h with a zero-order hold on the
forcing phi_bar(y) + L y + E eta(y) u, which is what a sampled observer sees.
"""
from __future__ import annotations

import functools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from math import sin

import numpy as np
from scipy.linalg import expm

from fascdf_common.manipulator import ManipulatorParameters
from fascdf_common.unrolled import compile_function, dot, names

ArrayLike = Sequence[float] | np.ndarray

#: Relative tolerance for rank decisions (singular values below tol * largest).
RANK_RTOL = 1e-9


class ObserverDesignError(ValueError):
    """The observer cannot be built from the given data (rank, size or sign)."""


def as_disturbance_model(W: ArrayLike, S: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """Check and normalise the exosystem (16): W is q x q, S is 1 x q (returned as a row)."""
    W = np.atleast_2d(np.asarray(W, dtype=float))
    S = np.asarray(S, dtype=float).reshape(-1)
    q = W.shape[0]
    if W.shape != (q, q) or q < 1:
        raise ObserverDesignError(f"W must be a square q x q matrix with q >= 1, got shape {W.shape}")
    if S.shape != (q,):
        raise ObserverDesignError(f"S must have q = {q} entries to match W, got {S.size}")
    if not (np.all(np.isfinite(W)) and np.all(np.isfinite(S))):
        raise ObserverDesignError("W and S must be finite")
    return W, S


def disturbance_observability_matrix(W: ArrayLike, S: ArrayLike) -> np.ndarray:
    """H1 of (17): rows S, S W, ..., S W^(q-1)."""
    W, S = as_disturbance_model(W, S)
    rows = [S]
    for _ in range(W.shape[0] - 1):
        rows.append(rows[-1] @ W)
    return np.vstack(rows)


def numerical_rank(matrix: np.ndarray) -> int:
    singular_values = np.linalg.svd(matrix, compute_uv=False)
    if singular_values.size == 0 or singular_values[0] == 0.0:
        return 0
    return int(np.sum(singular_values > RANK_RTOL * singular_values[0]))


def check_assumption_1(W: ArrayLike, S: ArrayLike) -> None:
    """Assumption 1: rank H1 = q. Raises ObserverDesignError naming H1 and its rank."""
    H1 = disturbance_observability_matrix(W, S)
    q = H1.shape[0]
    rank = numerical_rank(H1)
    if rank != q:
        raise ObserverDesignError(
            f"Assumption 1 violated: the disturbance model (W, S) is not observable, "
            f"rank H1 = {rank} < q = {q} (H1 = [S; S W; ...; S W^{q - 1}] of eq. (17)); "
            f"choose S so that every mode of W shows in d1 = S mu, or reduce q"
        )


def augmented_system(m: int, W: ArrayLike, S: ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """F of (18), C = [1, 0, ..., 0] and E = e_m (the m-th unit vector) of (19)."""
    if int(m) != m or m < 1:
        raise ObserverDesignError(f"order m must be an integer >= 1, got {m}")
    m = int(m)
    W, S = as_disturbance_model(W, S)
    q = W.shape[0]
    n = m + q
    F = np.zeros((n, n))
    for i in range(m - 1):
        F[i, i + 1] = 1.0
    F[m - 1, m:] = S
    F[m:, m:] = W
    C = np.zeros((1, n))
    C[0, 0] = 1.0
    E = np.zeros(n)
    E[m - 1] = 1.0
    return F, C, E


def observability_matrix(F: np.ndarray, C: np.ndarray) -> np.ndarray:
    """H2 of (20): rows C, C F, ..., C F^(n-1)."""
    rows = [C.reshape(-1)]
    for _ in range(F.shape[0] - 1):
        rows.append(rows[-1] @ F)
    return np.vstack(rows)


def ackermann_gain(F: np.ndarray, C: np.ndarray, alpha: float) -> np.ndarray:
    """L such that every eigenvalue of F - L C equals -alpha (Ackermann's formula).

    L = p(F) H2^{-1} e_n with p(s) = (s + alpha)^n the desired characteristic polynomial.
    """
    H2 = observability_matrix(F, C)
    n = F.shape[0]
    rank = numerical_rank(H2)
    if rank != n:
        raise ObserverDesignError(
            f"(F, C) is not observable: rank H2 = {rank} < m + q = {n} (eq. (20)); "
            f"the disturbance model must satisfy Assumption 1"
        )
    coefficients = np.poly(np.full(n, -float(alpha)))  # (s + alpha)^n, highest power first
    p_of_F = np.zeros_like(F)
    for c in coefficients:
        p_of_F = p_of_F @ F + c * np.eye(n)
    e_n = np.zeros(n)
    e_n[-1] = 1.0
    return p_of_F @ np.linalg.solve(H2, e_n)


def hold_discretisation(A: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Exact step of x' = A x + g(tau) over [0, h] for a forcing linear in time.

    With g(tau) = g0 + (tau / h) dg:  x(h) = Ad x(0) + B0 g0 + B1 dg.
    dg = 0 is the zero-order hold; Ad, B0 are the usual ZOH matrices.
    """
    n = A.shape[0]
    block = np.zeros((3 * n, 3 * n))
    block[:n, :n] = A * h
    block[:n, n:2 * n] = np.eye(n) * h
    block[n:2 * n, 2 * n:] = np.eye(n)
    exp_block = expm(block)
    return exp_block[:n, :n], exp_block[:n, n:2 * n], exp_block[:n, 2 * n:]


def check_propagator(alpha: float | None, h: float, matrices: tuple[np.ndarray, ...]) -> None:
    """A range guard on the discretisation (Ad, B0, B1) of one period h: every entry finite.

    A gain that is finite can still make (F - L C) h overflow for a long period (L grows as
    alpha^n); the estimates would then be NaN from the first step on.
    """
    if all(np.all(np.isfinite(m)) for m in matrices):
        return
    what = "the gain L" if alpha is None else f"alpha = {alpha!r}"
    raise ObserverDesignError(f"{what} with the step h = {h!r} s gives a non-finite propagator exp((F - L C) h); "
                              f"choose a smaller alpha or a shorter step")


@dataclass(frozen=True)
class ObserverDesign:
    """The continuous-time observer (23) for one system (m, W, S) and one gain L."""

    m: int
    W: np.ndarray
    S: np.ndarray
    F: np.ndarray
    C: np.ndarray
    E: np.ndarray
    L: np.ndarray
    alpha: float | None

    @property
    def n(self) -> int:
        return self.F.shape[0]

    @property
    def q(self) -> int:
        return self.W.shape[0]

    @property
    def error_matrix(self) -> np.ndarray:
        """F - L C, the matrix of the error dynamics (24)."""
        return self.F - np.outer(self.L, self.C[0])


def design_observer(
    m: int,
    W: ArrayLike,
    S: ArrayLike,
    alpha: float | None = None,
    L: ArrayLike | None = None,
) -> ObserverDesign:
    """Build the observer (23): give alpha >= 1 (gain by pole placement) or an explicit L.

    Checks Assumption 1 and that F - L C is Hurwitz; raises ObserverDesignError otherwise.
    """
    W, S = as_disturbance_model(W, S)
    check_assumption_1(W, S)
    F, C, E = augmented_system(m, W, S)
    n = F.shape[0]
    if (alpha is None) == (L is None):
        raise ObserverDesignError("give exactly one of alpha (pole placement) or L (explicit gain)")
    if L is None:
        if not (math.isfinite(alpha) and alpha >= 1.0):
            raise ObserverDesignError(f"alpha must be a finite number >= 1 (Section 3), got {alpha}")
        gain = ackermann_gain(F, C, alpha)
        if not np.all(np.isfinite(gain)):  # a range guard: (s + alpha)^n overflows for a huge alpha
            raise ObserverDesignError(f"alpha = {alpha!r} gives a non-finite observer gain L; choose a smaller alpha")
    else:
        gain = np.asarray(L, dtype=float).reshape(-1)
        if gain.shape != (n,):
            raise ObserverDesignError(f"L must have m + q = {n} entries, got {gain.size}")
    design = ObserverDesign(m=int(m), W=W, S=S, F=F, C=C, E=E, L=gain, alpha=alpha)
    eigenvalues = np.linalg.eigvals(design.error_matrix)
    if not np.all(eigenvalues.real < 0.0):
        raise ObserverDesignError(
            f"F - L C is not Hurwitz (eigenvalues {np.round(eigenvalues, 6).tolist()}); "
            f"choose L so that every eigenvalue has a negative real part"
        )
    return design


PhiFunction = Callable[[float], np.ndarray]
EtaFunction = Callable[[float], float]

#: How the sampled observer holds y over a step. "extrapolate": linear in time through
#: the last two samples (second-order accurate, see the README); "zoh": held constant.
INPUT_HOLDS = ("extrapolate", "zoh")


def check_input_hold(input_hold: str) -> str:
    if input_hold not in INPUT_HOLDS:
        raise ObserverDesignError(f"input_hold must be one of {', '.join(INPUT_HOLDS)}, got {input_hold!r}")
    return input_hold


class SampledCdfObserver:
    """The observer (23) sampled at period h, exact for a forcing linear over each step.

    General class (15): phi(y) returns the m entries phi_1..phi_m, eta(y) the input gain.
    u is held over the step (it is, in a sampled loop). y is sampled at the start of the
    step and either held ("zoh") or extrapolated through the previous sample
    ("extrapolate"), which removes the O(h) bias a held y leaves in the estimates.
    For speed-critical use (the FMU) see ManipulatorObserver, which specialises this.
    """

    def __init__(self, design: ObserverDesign, phi: PhiFunction, eta: EtaFunction, h: float,
                 input_hold: str = "extrapolate", initial_state: ArrayLike | None = None) -> None:
        if not (math.isfinite(h) and h > 0.0):
            raise ObserverDesignError(f"sampling period h must be positive, got {h}")
        self.design = design
        self.phi = phi
        self.eta = eta
        self.h = float(h)
        self.input_hold = check_input_hold(input_hold)
        self.Ad, self.B0, self.B1 = hold_discretisation(design.error_matrix, self.h)
        check_propagator(design.alpha, self.h, (self.Ad, self.B0, self.B1))
        self.state = np.zeros(design.n) if initial_state is None else np.asarray(initial_state, float).copy()
        if self.state.shape != (design.n,):
            raise ObserverDesignError(f"initial state must have {design.n} entries")
        self.previous_y: float | None = None

    def forcing(self, y: float, u: float) -> np.ndarray:
        """phi_bar(y) + L y + E eta(y) u of (23)."""
        d = self.design
        g = d.L * y
        g[: d.m] += np.asarray(self.phi(y), dtype=float)
        g += d.E * (self.eta(y) * u)
        return g

    def step(self, y: float, u: float) -> np.ndarray:
        """Advance one period from the sample y (and u held); returns Yhat at the end."""
        g0 = self.forcing(y, u)
        self.state = self.Ad @ self.state + self.B0 @ g0
        if self.input_hold == "extrapolate" and self.previous_y is not None:
            y_end = 2.0 * y - self.previous_y
            self.state += self.B1 @ (self.forcing(y_end, u) - g0)
        self.previous_y = y
        return self.state

    def d1_hat(self) -> float:
        """d1_hat = S mu_hat."""
        d = self.design
        return float(d.S @ self.state[d.m:])


# --- the manipulator case (33): m = 2 --------------------------------------------------

#: One sampling period of the observer, written out for its size n = 2 + q:
#: held(state, y, f0) -> next state; extrapolated(state, y, f0, dy, df) -> next state.
HeldStep = Callable[[list[float], float, float], list[float]]
ExtrapolatedStep = Callable[[list[float], float, float, float, float], list[float]]


@functools.cache
def observer_kernels(n: int) -> Callable[..., tuple[HeldStep, ExtrapolatedStep, Callable[[list[float]], float]]]:
    """make_kernels(Ad, b0y, b02, b1y, b12, S) -> (held, extrapolated, d1_of) for n = 2 + q states.

    Row i of the next state, left to right:
        held:          0.0 + sum_j Ad[i][j] x_j + b0y[i] y + b02[i] f0
        extrapolated:  the same + b1y[i] dy + b12[i] df
    and d1_of(x) = 0.0 + sum_j S[j] x_(2+j). See ManipulatorObserver.step for y, f0, dy, df.
    """
    x = names("x", n)
    unpack = ", ".join(x)
    held_rows = [f"{dot([f'a{i}_{j}' for j in range(n)], x)} + p{i} * y + g{i} * f0" for i in range(n)]
    extrapolated_rows = [f"{row} + r{i} * dy + k{i} * df" for i, row in enumerate(held_rows)]
    source = "\n".join([
        "def make_kernels(Ad, b0y, b02, b1y, b12, S):",
        *(f"    a{i}_{j} = Ad[{i}][{j}]" for i in range(n) for j in range(n)),
        *(f"    p{i}, g{i}, r{i}, k{i} = b0y[{i}], b02[{i}], b1y[{i}], b12[{i}]" for i in range(n)),
        *(f"    s{j} = S[{j}]" for j in range(n - 2)),
        "    def held(state, y, f0):",
        f"        {unpack} = state",
        f"        return [{', '.join(held_rows)}]",
        "    def extrapolated(state, y, f0, dy, df):",
        f"        {unpack} = state",
        f"        return [{', '.join(extrapolated_rows)}]",
        "    def d1_of(state):",
        f"        {unpack} = state",
        f"        return {dot(names('s', n - 2), x[2:])}",
        "    return held, extrapolated, d1_of",
    ])
    return compile_function("make_kernels", source)


class ManipulatorObserver:
    """The observer (33) for the manipulator (32), with the per-step work in plain floats.

    State order Y = [z1, z2, mu_1..mu_q]; z2 = y' + (sigma/a) y (31).
    The forcing is phi_bar(y) + L y + B u with phi_bar = [-(sigma/a) y, -(Mgl/a) sin y, 0..]
    and B = [0, 1/a, 0..], i.e. c_y * y + e2 * (u/a - (Mgl/a) sin y) with c_y = L - (sigma/a) e1.
    Same discretisation as SampledCdfObserver, with its matrices folded into vectors,
    computed once per sampling period (set_sampling_period) and bound into written-out
    kernels for n = 2 + q (observer_kernels).
    """

    def __init__(self, params: ManipulatorParameters, W: ArrayLike, S: ArrayLike, h: float,
                 alpha: float | None = None, L: ArrayLike | None = None,
                 input_hold: str = "extrapolate") -> None:
        params.validate()
        self.params = params
        self.design = design_observer(2, W, S, alpha=alpha, L=L)
        self.input_hold = check_input_hold(input_hold)
        self._n = self.design.n
        self._make_kernels = observer_kernels(self._n)
        self._inv_a = 1.0 / params.a
        self._kg = params.gravity_gain
        self._neg_kg = -self._kg
        self._kd = params.damping_ratio
        self._extrapolate = self.input_hold == "extrapolate"
        self.set_sampling_period(h)
        self.state: list[float] = [0.0] * self._n
        self.previous_y: float | None = None
        self.y_end = 0.0

    def set_sampling_period(self, h: float) -> None:
        """Discretise for the period h (exactly, see hold_discretisation); the state is kept."""
        if not (math.isfinite(h) and h > 0.0):
            raise ObserverDesignError(f"sampling period h must be positive, got {h}")
        matrices = hold_discretisation(self.design.error_matrix, float(h))
        check_propagator(self.design.alpha, float(h), matrices)  # before anything changes
        self.h = float(h)
        self.bind_discretisation(*matrices)

    def bind_discretisation(self, Ad: np.ndarray, B0: np.ndarray, B1: np.ndarray) -> None:
        """Fold (Ad, B0, B1) of one sampling period into the kernels (tests pass other ones)."""
        c_y = self.design.L.copy()
        c_y[0] -= self.params.damping_ratio
        self._held, self._extrapolated, self._d1_of = self._make_kernels(
            [[float(v) for v in row] for row in Ad],
            [float(v) for v in B0 @ c_y], [float(v) for v in B0[:, 1]],
            [float(v) for v in B1 @ c_y], [float(v) for v in B1[:, 1]],
            [float(v) for v in self.design.S])

    def reset(self, y: float, initial_state: ArrayLike | None = None) -> None:
        """Start from Yhat(0) (zero by default) with the first sample y."""
        state = [0.0] * self._n if initial_state is None else [float(v) for v in initial_state]
        if len(state) != self._n:
            raise ObserverDesignError(f"initial state must have m + q = {self._n} entries, got {len(state)}")
        self.state = state
        self.previous_y = None
        self.y_end = float(y)

    def step(self, y: float, u: float) -> None:
        """Advance one sampling period from the sample y with u held.

        f0 = u/a - (Mgl/a) sin y; extrapolating, y_end = y + dy with dy = y - y_previous
        and df = (-(Mgl/a)) (sin(y + dy) - sin y), the change of the forcing over the step.
        """
        sin_y = sin(y)
        f0 = u * self._inv_a - self._kg * sin_y
        previous = self.previous_y
        if previous is None or not self._extrapolate:
            self.state = self._held(self.state, y, f0)
            self.y_end = y
        else:
            dy = y - previous
            self.state = self._extrapolated(self.state, y, f0, dy, self._neg_kg * (sin(y + dy) - sin_y))
            self.y_end = y + dy
        self.previous_y = y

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
        return self._d1_of(self.state)

    @property
    def y_dot_hat(self) -> float:
        """y'_hat = z2_hat - (sigma/a) y (Section 4) at the end of the last step.

        y there is the held or extrapolated sample, the observer's own view of y at that
        instant, so the output does not depend on the input at the same instant.
        """
        return self.state[1] - self._kd * self.y_end
