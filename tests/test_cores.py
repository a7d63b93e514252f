"""Tests of the pure numerical cores (no FMI): observer, plant, controller.

Equation numbers refer to "Composite disturbance filtering and full actuation control for
fully observed systems"; conventions and errata are those of docs/paper-notes.md.

Every expected value is either printed in the paper or computed here independently of the
code under test (closed forms, scipy.integrate.solve_ivp, frequency response of the error
dynamics (24), coefficient matching of characteristic polynomials). Each tolerance is
justified next to the assertion.
"""
from __future__ import annotations

import functools
import math
import re
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.linalg import block_diag

from controller_fmu.fas_controller import FasControlLaw, Reference
from fascdf_common.manipulator import ManipulatorParameters
from observer_fmu.cdf_observer import (
    ManipulatorObserver,
    ObserverDesignError,
    SampledCdfObserver,
    ackermann_gain,
    augmented_system,
    check_assumption_1,
    design_observer,
    disturbance_observability_matrix,
    hold_discretisation,
    observability_matrix,
)
from plant_fmu.manipulator import BoundedDisturbance, ManipulatorPlant

# --- the paper's example (48) and Section 5 ---------------------------------------------
PAPER_W: list[list[float]] = [[0.0, 1.0], [-1.0, 0.0]]
PAPER_S: list[float] = [0.0, 1.0]
PARAMS = ManipulatorParameters()
KD = PARAMS.sigma / PARAMS.a                  # sigma / a, written out (not damping_ratio)
KG = PARAMS.M * PARAMS.g * PARAMS.l / PARAMS.a  # M g l / a
EPS = float(np.finfo(float).eps)


# --- independent helpers ----------------------------------------------------------------
def paper_d1(t: float) -> float:
    """d1(t) = sqrt(2) sin(t - 3 pi / 4) = -sin t - cos t (docs/paper-notes.md, mu(0) = [1, -1])."""
    return -math.sin(t) - math.cos(t)


def triangle_reference(t: float, amplitude: float = 2.0, frequency: float = 2.0) -> float:
    """Piecewise-linear triangle, 0 at t = 0 and rising, peak `amplitude` at t = 1/(4 f)."""
    phase = (frequency * t + 0.25) % 1.0
    return amplitude * (1.0 - 4.0 * abs(phase - 0.5))


def build_F_C_E(m: int, W: np.ndarray, S: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """F of (18) from its blocks [[shift, e_m S], [0, W]], C = e_1^T and E = e_m of (19)."""
    q = W.shape[0]
    n = m + q
    e_m = np.eye(m)[m - 1]
    F = np.block([[np.eye(m, k=1), np.outer(e_m, S)], [np.zeros((q, m)), W]])
    return F, np.eye(1, n), np.eye(n)[m - 1]


def gain_by_coefficient_matching(F: np.ndarray, C: np.ndarray, alpha: float) -> np.ndarray:
    """L with charpoly(F - L C) = (s + alpha)^n, without Ackermann's formula.

    charpoly(F - L C) = det(sI - F) (1 + C (sI - F)^-1 L) is affine in L, so its
    coefficients are c(0) + sum_i L_i (c(e_i) - c(0)); solve the n x n linear system.
    """
    n = F.shape[0]
    c0 = np.poly(F)
    J = np.column_stack([np.poly(F - np.outer(np.eye(n)[i], C[0])) - c0 for i in range(n)])
    target = np.array([math.comb(n, k) * alpha**k for k in range(n + 1)])
    return np.linalg.solve(J[1:], (target - c0)[1:])


def random_observable_model(rng: np.random.Generator, q: int) -> tuple[np.ndarray, np.ndarray]:
    """Random (W, S) in the paper's class (eigenvalues of W with real part <= 0), observable.

    W = G - G^T - D with D >= 0 diagonal has eig real parts <= 0; H1 is redrawn until it is
    reasonably conditioned so the test exercises the design, not rank decisions.
    """
    while True:
        G = rng.standard_normal((q, q))
        W = G - G.T - np.diag(rng.uniform(0.0, 1.0, q))
        S = rng.standard_normal(q)
        H1 = np.vstack([S @ np.linalg.matrix_power(W, k) for k in range(q)])
        if np.linalg.cond(H1) < 1e4:
            return W, S


def manipulator_phi(y: float) -> np.ndarray:
    """phi_1, phi_2 of (32): [-(sigma/a) y, -(Mgl/a) sin y]."""
    return np.array([-KD * y, -KG * math.sin(y)])


def manipulator_eta(y: float) -> float:
    """eta(y) = 1/a of (32)."""
    return 1.0 / PARAMS.a


def pendulum_rhs(u: float, d2: Callable[[float], float]) -> Callable[[float, np.ndarray], np.ndarray]:
    """Right-hand side of (30) with d1 = -sin t - cos t, as a first-order system."""
    def rhs(t: float, x: np.ndarray) -> np.ndarray:
        y, v = x
        acc = -KD * v - KG * math.sin(y) + u / PARAMS.a + paper_d1(t) + d2(t)
        return np.array([v, acc])
    return rhs


# ========================================================================================
# 1. Paper gains (Section 5)
# ========================================================================================
@pytest.mark.parametrize(
    ("alpha", "expected_L"),
    [(2.0, [8.0, 23.0, 7.0, 24.0]), (1.5, [6.0, 12.5, 7.4375, 7.5])],
    ids=["alpha=2", "alpha=1.5"],
)
def test_paper_gains(alpha: float, expected_L: list[float]) -> None:
    design = design_observer(2, PAPER_W, PAPER_S, alpha=alpha)
    # The paper's numbers are exact dyadic rationals (docs/paper-notes.md: they are exactly Ackermann's
    # formula); entries are <= 24 and (s+alpha)^4 has coefficients <= 32, so round-off is
    # ~1e-13. 1e-9 is far below the printed resolution (4 decimals, i.e. 5e-5).
    np.testing.assert_allclose(design.L, expected_L, rtol=0.0, atol=1e-9)
    # Same gains from an independent method (coefficient matching, no Ackermann).
    F, C, _ = build_F_C_E(2, np.array(PAPER_W), np.array(PAPER_S))
    np.testing.assert_allclose(gain_by_coefficient_matching(F, C, alpha), expected_L, rtol=0.0, atol=1e-9)
    # The manipulator specialisation uses the same design.
    obs = ManipulatorObserver(PARAMS, PAPER_W, PAPER_S, h=1e-3, alpha=alpha)
    np.testing.assert_allclose(obs.design.L, expected_L, rtol=0.0, atol=1e-9)


# ========================================================================================
# 2. Pole placement on random observable models
# ========================================================================================
@pytest.mark.parametrize("m", [1, 2, 3])
@pytest.mark.parametrize("q", [1, 2, 3, 4])
def test_pole_placement_random_models(q: int, m: int) -> None:
    rng = np.random.default_rng(1000 * q + m)
    for _ in range(3):
        W, S = random_observable_model(rng, q)
        alpha = float(rng.uniform(1.0, 3.0))
        design = design_observer(m, W, S, alpha=alpha)
        M = design.error_matrix
        n = m + q
        assert M.shape == (n, n)
        target = np.array([math.comb(n, k) * alpha**k for k in range(n + 1)])
        # Coefficients of a polynomial are well conditioned w.r.t. a matrix perturbation of
        # size eps ||M|| even when its roots are not; all target coefficients are positive,
        # so a relative comparison per coefficient is meaningful. 1e-8 >> eps ||M|| / |c|.
        np.testing.assert_allclose(np.poly(M), target, rtol=1e-8, atol=0.0)
        # An n-fold eigenvalue moves by ~ (eps ||M||)^(1/n) under round-off (for n = 4 this
        # is ~1e-4 alpha, cf. the 1e-3 alpha suggested for a quadruple root). A factor 10
        # leaves margin; a wrong gain moves the roots by O(1).
        eigenvalues = np.linalg.eigvals(M)
        tol = 10.0 * (EPS * np.linalg.norm(M, 2)) ** (1.0 / n) * alpha
        assert np.max(np.abs(eigenvalues + alpha)) < tol
        # The trace (sum of eigenvalues) is exact up to round-off: -n alpha.
        assert abs(np.trace(M) + n * alpha) < 1e-9 * n * alpha
        # The gain is that of the independent coefficient-matching construction.
        F, C, _ = build_F_C_E(m, W, S)
        L_ref = gain_by_coefficient_matching(F, C, alpha)
        np.testing.assert_allclose(design.L, L_ref, rtol=1e-7, atol=1e-9 * np.max(np.abs(L_ref)))
        # ackermann_gain on the code's own (F, C) agrees too.
        F_code, C_code, _ = augmented_system(m, W, S)
        np.testing.assert_allclose(ackermann_gain(F_code, C_code, alpha), design.L, rtol=1e-12, atol=1e-12)


# ========================================================================================
# 3. Assumption 1 and argument checks
# ========================================================================================
def test_unobservable_model_raises_with_h1_and_rank() -> None:
    W = [[-1.0, 0.0], [0.0, -2.0]]
    S = [1.0, 0.0]  # the mode e^{-2t} never shows in d1: H1 = [[1, 0], [-1, 0]], rank 1
    with pytest.raises(ObserverDesignError) as info:
        design_observer(2, W, S, alpha=2.0)
    message = str(info.value)
    assert "H1" in message
    assert re.search(r"rank\s*H1\s*=\s*1\b", message), message
    with pytest.raises(ObserverDesignError, match="H1"):
        check_assumption_1(W, S)
    with pytest.raises(ObserverDesignError, match="H1"):
        ManipulatorObserver(PARAMS, W, S, h=1e-3, alpha=2.0)
    # ObserverDesignError is a ValueError (callers may catch either).
    assert issubclass(ObserverDesignError, ValueError)


def test_observable_paper_model_passes_assumption_1() -> None:
    check_assumption_1(PAPER_W, PAPER_S)  # must not raise (Section 5: "It can be checked ...")


@pytest.mark.parametrize(
    ("W", "S"),
    [
        (PAPER_W, [0.0, 1.0, 0.0]),              # S longer than q
        (PAPER_W, [1.0]),                        # S shorter than q
        ([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]], [0.0, 1.0]),  # W not square
        ([[0.0, float("nan")], [-1.0, 0.0]], PAPER_S),     # not finite
    ],
    ids=["S-too-long", "S-too-short", "W-not-square", "W-nan"],
)
def test_wrong_model_sizes_raise(W: list[list[float]], S: list[float]) -> None:
    with pytest.raises(ObserverDesignError):
        design_observer(2, W, S, alpha=2.0)


@pytest.mark.parametrize("alpha", [0.5, 0.999, 0.0, -2.0, float("nan"), float("inf")])
def test_alpha_below_one_or_not_finite_raises(alpha: float) -> None:
    # Section 3: "a constant alpha >= 1 as a design parameter".
    with pytest.raises(ObserverDesignError, match="alpha"):
        design_observer(2, PAPER_W, PAPER_S, alpha=alpha)


def test_alpha_exactly_one_is_accepted() -> None:
    design = design_observer(2, PAPER_W, PAPER_S, alpha=1.0)
    # (s+1)^4 = s^4 + 4 s^3 + 6 s^2 + 4 s + 1; exact small integers -> tight tolerance.
    np.testing.assert_allclose(np.poly(design.error_matrix), [1, 4, 6, 4, 1], rtol=1e-10, atol=1e-10)


@pytest.mark.parametrize(
    "L",
    [
        [0.0, 0.0, 0.0, 0.0],          # F itself: eigenvalues 0, 0, +-i
        [-8.0, -23.0, -7.0, -24.0],    # minus the paper gain: unstable
        [8.0, 23.0, 7.0, -24.0],       # one sign flipped
    ],
    ids=["zero", "negated", "sign-flip"],
)
def test_explicit_non_hurwitz_gain_raises(L: list[float]) -> None:
    M = np.array(build_F_C_E(2, np.array(PAPER_W), np.array(PAPER_S))[0]) - np.outer(L, [1, 0, 0, 0])
    assert np.max(np.linalg.eigvals(M).real) >= 0.0  # the premise, checked independently
    with pytest.raises(ObserverDesignError, match="Hurwitz"):
        design_observer(2, PAPER_W, PAPER_S, L=L)


def test_explicit_ackermann_gain_is_accepted() -> None:
    reference = design_observer(2, PAPER_W, PAPER_S, alpha=2.0)
    explicit = design_observer(2, PAPER_W, PAPER_S, L=[8.0, 23.0, 7.0, 24.0])
    np.testing.assert_array_equal(explicit.L, [8.0, 23.0, 7.0, 24.0])
    np.testing.assert_allclose(explicit.error_matrix, reference.error_matrix, rtol=0.0, atol=1e-12)
    assert explicit.alpha is None


def test_other_design_argument_errors() -> None:
    with pytest.raises(ObserverDesignError):
        design_observer(2, PAPER_W, PAPER_S)  # neither alpha nor L
    with pytest.raises(ObserverDesignError):
        design_observer(2, PAPER_W, PAPER_S, alpha=2.0, L=[8, 23, 7, 24])  # both
    with pytest.raises(ObserverDesignError):
        design_observer(2, PAPER_W, PAPER_S, L=[8, 23, 7])  # wrong length
    with pytest.raises(ObserverDesignError):
        design_observer(0, PAPER_W, PAPER_S, alpha=2.0)  # order m < 1
    design = design_observer(2, PAPER_W, PAPER_S, alpha=2.0)
    with pytest.raises(ObserverDesignError):
        SampledCdfObserver(design, manipulator_phi, manipulator_eta, h=0.0)
    with pytest.raises(ObserverDesignError):
        SampledCdfObserver(design, manipulator_phi, manipulator_eta, h=1e-3, input_hold="foh")
    with pytest.raises(ObserverDesignError):
        ManipulatorObserver(PARAMS, PAPER_W, PAPER_S, h=-1e-3, alpha=2.0)


# ========================================================================================
# 4. Lemma 1 / eq. (21)
# ========================================================================================
@pytest.mark.parametrize("m", [1, 2, 3])
@pytest.mark.parametrize("q", [1, 2, 3, 4])
def test_lemma1_observability_matrix_is_blockdiag(q: int, m: int) -> None:
    rng = np.random.default_rng(7 + 31 * q + m)
    W, S = random_observable_model(rng, q)
    F_ref, C_ref, E_ref = build_F_C_E(m, W, S)
    F, C, E = augmented_system(m, W, S)
    # (18), (19): pure placement of given numbers, so exact equality.
    np.testing.assert_array_equal(F, F_ref)
    np.testing.assert_array_equal(C, C_ref)
    np.testing.assert_array_equal(E, E_ref)
    H1_ref = np.vstack([S @ np.linalg.matrix_power(W, k) for k in range(q)])
    H1 = disturbance_observability_matrix(W, S)
    H2 = observability_matrix(F, C)
    expected = block_diag(np.eye(m), H1_ref)
    # Products of at most n - 1 random O(1) matrices: round-off ~ n eps |W|^(q-1).
    scale = max(1.0, float(np.max(np.abs(H1_ref))))
    np.testing.assert_allclose(H1, H1_ref, rtol=0.0, atol=1e-12 * scale)
    np.testing.assert_allclose(H2, expected, rtol=0.0, atol=1e-12 * scale)
    assert np.linalg.matrix_rank(H2) == m + q


# ========================================================================================
# 5. hold_discretisation against solve_ivp
# ========================================================================================
def integrate_linear_forcing(A: np.ndarray, x0: np.ndarray, g0: np.ndarray, dg: np.ndarray,
                             h: float) -> np.ndarray:
    """x(h) for x' = A x + g0 + (t/h) dg, x(0) = x0, by an adaptive high-order integrator."""
    def rhs(t: float, x: np.ndarray) -> np.ndarray:
        return A @ x + g0 + (t / h) * dg
    sol = solve_ivp(rhs, (0.0, h), x0, method="DOP853", rtol=1e-12, atol=1e-14)
    assert sol.success
    return sol.y[:, -1]


@pytest.mark.parametrize("h", [1e-3, 0.37])
@pytest.mark.parametrize("n", [1, 2, 4, 5])
def test_hold_discretisation_matches_ode(n: int, h: float) -> None:
    rng = np.random.default_rng(int(100 * n + 1000 * h))
    A = rng.standard_normal((n, n)) * 2.0
    Ad, B0, B1 = hold_discretisation(A, h)
    x0, g0, dg = rng.standard_normal(n), rng.standard_normal(n), rng.standard_normal(n)
    zero = np.zeros(n)
    # Each term separately (B1 dg is O(h) smaller than Ad x0, so a combined check would hide
    # it), then combined. solve_ivp at rtol 1e-12 / atol 1e-14 is accurate to ~1e-11
    # relative; 1e-9 relative (+1e-13 absolute for the O(h) terms) leaves margin.
    cases = [
        (Ad @ x0, integrate_linear_forcing(A, x0, zero, zero, h)),
        (B0 @ g0, integrate_linear_forcing(A, zero, g0, zero, h)),
        (B1 @ dg, integrate_linear_forcing(A, zero, zero, dg, h)),
        (Ad @ x0 + B0 @ g0 + B1 @ dg, integrate_linear_forcing(A, x0, g0, dg, h)),
    ]
    for got, expected in cases:
        assert np.linalg.norm(got - expected) <= 1e-9 * np.linalg.norm(expected) + 1e-13


@pytest.mark.parametrize("a", [-3.0, -0.5, 0.0, 1.2])
def test_hold_discretisation_scalar_closed_form(a: float) -> None:
    h = 0.25
    Ad, B0, B1 = hold_discretisation(np.array([[a]]), h)
    if a == 0.0:
        expected = (1.0, h, h / 2.0)
    else:
        e = math.exp(a * h)
        # x(h) = e^{ah} x0 + int_0^h e^{a(h-s)} (g0 + s/h dg) ds
        expected = (e, (e - 1.0) / a, (e - 1.0 - a * h) / (a * a * h))
    # Closed forms evaluated in double precision; (e - 1 - a h) cancels to ~eps / (a h)^2
    # relative, i.e. < 1e-14 here, so 1e-12 is safe.
    np.testing.assert_allclose([Ad[0, 0], B0[0, 0], B1[0, 0]], expected, rtol=1e-12, atol=1e-15)


# ========================================================================================
# 6. Plant against solve_ivp
# ========================================================================================
def run_plant(plant: ManipulatorPlant, t_end: float, step: float, u: float) -> None:
    n = int(round(t_end / step))
    for k in range(n):
        plant.advance(k * step, step, u)


def reference_pendulum(t_end: float, u: float, d2: Callable[[float], float], y0: float, v0: float,
                       breakpoints: list[float] | None = None) -> np.ndarray:
    """solve_ivp of (30), restarted at kinks of d2 so the integrator never steps across one."""
    points = [0.0] + [b for b in (breakpoints or []) if 0.0 < b < t_end] + [t_end]
    x = np.array([y0, v0])
    rhs = pendulum_rhs(u, d2)
    for t0, t1 in zip(points[:-1], points[1:]):
        sol = solve_ivp(rhs, (t0, t1), x, method="DOP853", rtol=1e-12, atol=1e-12)
        assert sol.success
        x = sol.y[:, -1]
    return x


def test_plant_free_response_matches_solve_ivp() -> None:
    t_end = 2.0
    plant = ManipulatorPlant(d2=BoundedDisturbance(shape="none"))  # y0 = 0.5, y'(0) = -0.2
    assert plant.y == 0.5 and plant.y_dot == -0.2
    run_plant(plant, t_end, 1e-3, u=0.0)
    expected = reference_pendulum(t_end, 0.0, lambda t: 0.0, 0.5, -0.2)
    # RK4 at 1e-4: global error ~ C h^4 = C 1e-16 (C ~ (sigma/a)^4 ~ 300 over 2 s), the
    # reference is accurate to ~1e-11; 1e-8 is a safe, still sharp, bound.
    assert abs(plant.y - expected[0]) < 1e-8
    assert abs(plant.y_dot - expected[1]) < 1e-8
    assert math.isclose(plant.time, t_end, rel_tol=0.0, abs_tol=1e-15)
    # d1 from the exosystem, propagated with expm: only round-off (~2e4 sub-steps * eps).
    assert abs(plant.d1 - paper_d1(t_end)) < 1e-10


def test_plant_with_input_and_triangle_matches_solve_ivp() -> None:
    t_end, u = 1.0, 0.05
    d2 = BoundedDisturbance(shape="triangle")
    plant = ManipulatorPlant(d2=d2)
    run_plant(plant, t_end, 1e-3, u=u)
    # Kinks of the triangle at odd multiples of 1/(4 f) = 0.125 s fall on sub-step
    # boundaries, so RK4 keeps its 4th order; same 1e-8 bound as above.
    kinks = [0.125 + 0.25 * k for k in range(8)]
    expected = reference_pendulum(t_end, u, triangle_reference, 0.5, -0.2, kinks)
    assert abs(plant.y - expected[0]) < 1e-8
    assert abs(plant.y_dot - expected[1]) < 1e-8


def test_plant_result_independent_of_communication_step() -> None:
    def make() -> ManipulatorPlant:
        return ManipulatorPlant(d2=BoundedDisturbance(shape="triangle"), start_time=0.3)
    one, ten = make(), make()
    t0, u = 0.3, 0.07
    one.advance(t0, 1e-2, u)
    for k in range(10):
        ten.advance(t0 + k * 1e-3, 1e-3, u)
    # Both use the same 100 RK4 sub-steps of 1e-4; only the rounding of the sub-step
    # instants differs (~1e-16), so agreement to 1e-9 is generous.
    assert one.substeps_for(1e-2) == 100 and one.substeps_for(1e-3) == 10
    assert abs(one.y - ten.y) < 1e-9
    assert abs(one.y_dot - ten.y_dot) < 1e-9
    assert abs(one.d1 - ten.d1) < 1e-9
    assert abs(one.time - ten.time) < 1e-12


def test_plant_rejects_bad_arguments() -> None:
    with pytest.raises(ValueError):
        ManipulatorPlant(mu0=(1.0, -1.0, 0.0))
    with pytest.raises(ValueError):
        ManipulatorPlant(max_substep=0.0)
    plant = ManipulatorPlant()
    with pytest.raises(ValueError):
        plant.advance(0.0, 0.0, 0.0)


# ========================================================================================
# 7. BoundedDisturbance
# ========================================================================================
def test_triangle_shape() -> None:
    d2 = BoundedDisturbance()  # triangle, amplitude 2, 2 Hz (docs/paper-notes.md)
    d2.validate()
    assert d2(0.0) == 0.0
    # Near the peaks asin(sin x) loses ~sqrt(eps) ~ 1e-8 (asin' is infinite at 1): use 1e-7.
    assert abs(d2(0.125) - 2.0) < 1e-7
    assert abs(d2(0.375) + 2.0) < 1e-7
    assert abs(d2(0.25)) < 1e-12
    # rising from zero with slope 4 A f = 16 per second
    assert 0.0 < d2(1e-3) < d2(2e-3) < d2(0.1)
    assert abs(d2(1e-3) - 16e-3) < 1e-12
    ts = np.linspace(0.0, 3.0, 1201)
    values = np.array([d2(t) for t in ts])
    expected = np.array([triangle_reference(t) for t in ts])
    np.testing.assert_allclose(values, expected, rtol=0.0, atol=1e-7)
    shifted = np.array([d2(t + 0.5) for t in ts])
    np.testing.assert_allclose(shifted, values, rtol=0.0, atol=1e-7)  # period 1/f = 0.5 s
    assert np.max(np.abs(values)) <= 2.0 + 1e-12


def test_square_and_sine_shapes() -> None:
    square = BoundedDisturbance(shape="square", amplitude=1.5, frequency=2.0)
    sine = BoundedDisturbance(shape="sine", amplitude=1.5, frequency=2.0)
    none = BoundedDisturbance(shape="none")
    for d in (square, sine, none):
        d.validate()
    assert square(0.0) == 0.0 and sine(0.0) == 0.0
    for t in (0.01, 0.1, 0.2, 0.51, 1.1):
        assert square(t) == 1.5
    for t in (0.26, 0.3, 0.49, 0.76):
        assert square(t) == -1.5
    for t in np.linspace(0.0, 2.0, 101):
        assert abs(sine(t) - 1.5 * math.sin(4.0 * math.pi * t)) < 1e-12
        assert none(t) == 0.0
    assert BoundedDisturbance(amplitude=0.0)(0.125) == 0.0


@pytest.mark.parametrize(
    "kwargs",
    [
        {"shape": "sawtooth"},
        {"shape": "Triangle"},
        {"amplitude": -1.0},
        {"amplitude": float("nan")},
        {"amplitude": float("inf")},
        {"frequency": 0.0},
        {"frequency": -2.0},
    ],
)
def test_bounded_disturbance_invalid(kwargs: dict[str, object]) -> None:
    d2 = BoundedDisturbance(**kwargs)  # type: ignore[arg-type]
    with pytest.raises(ValueError):
        d2.validate()
    with pytest.raises(ValueError):
        ManipulatorPlant(d2=d2)


# ========================================================================================
# 8. Reference filter
# ========================================================================================
@pytest.mark.parametrize(("amplitude", "omega"), [(1.5, 0.6), (1.0, 1.0), (2.0, 3.0), (0.7, 0.0)])
def test_reference_closed_form(amplitude: float, omega: float) -> None:
    ref = Reference(amplitude=amplitude, omega=omega)
    ref.validate()
    yd0, yd_dot0, yd_ddot0 = ref(0.0)
    # from rest: exact cancellation of p and h at t = 0, only round-off
    assert abs(yd0) < 1e-14 and abs(yd_dot0) < 1e-14 and abs(yd_ddot0) < 1e-14

    # (a) yd' and yd'' are the derivatives of yd and yd' (central differences, step 1e-4:
    # truncation ~ delta^2/6 |y'''| ~ 1e-8 (|y'''| <= A(1 + w)^3-ish), round-off ~ eps/delta
    # ~ 1e-12), so the identity below, built only from yd and finite differences, holds
    # to 1e-7.
    delta = 1e-4
    for t in np.linspace(0.5, 20.0, 40):
        yd, yd_dot, yd_ddot = ref(t)
        fd1 = (ref(t + delta)[0] - ref(t - delta)[0]) / (2 * delta)
        fd2 = (ref(t + delta)[0] - 2 * yd + ref(t - delta)[0]) / delta**2
        assert abs(fd1 - yd_dot) < 1e-7
        assert abs(fd2 - yd_ddot) < 1e-6  # second difference: round-off ~ 4 eps / delta^2 ~ 1e-7
        assert abs(fd2 + 2 * fd1 + yd - amplitude * math.sin(omega * t)) < 1e-6

    # (b) against the filter integrated from rest.
    def rhs(t: float, x: np.ndarray) -> np.ndarray:
        return np.array([x[1], amplitude * math.sin(omega * t) - 2 * x[1] - x[0]])
    ts = np.linspace(0.0, 30.0, 61)
    sol = solve_ivp(rhs, (0.0, 30.0), [0.0, 0.0], method="DOP853", rtol=1e-12, atol=1e-12, t_eval=ts)
    assert sol.success
    for t, y_ref, v_ref in zip(ts, sol.y[0], sol.y[1]):
        yd, yd_dot, yd_ddot = ref(float(t))
        # DOP853 at 1e-12 over 30 s of a well-damped filter: error ~1e-11; 1e-9 is safe.
        assert abs(yd - y_ref) < 1e-9
        assert abs(yd_dot - v_ref) < 1e-9
        assert abs(yd_ddot - (amplitude * math.sin(omega * t) - 2 * v_ref - y_ref)) < 1e-9


def test_reference_and_controller_validation() -> None:
    with pytest.raises(ValueError):
        Reference(omega=-1.0).validate()
    with pytest.raises(ValueError):
        Reference(amplitude=float("nan")).validate()
    with pytest.raises(ValueError):
        FasControlLaw(r=0.5)  # Section 4: r >= 1


def test_controller_law_matches_equations_37_38() -> None:
    controller = FasControlLaw(PARAMS, r=12.0)
    r = 12.0
    for t, y, z2_hat, d1_hat in [(0.0, 0.5, 1.8, 0.0), (3.7, -0.2, 0.4, 1.1), (11.0, 1.3, -2.0, -0.6)]:
        out = controller.control(t, y, z2_hat, d1_hat)
        yd, yd_dot, yd_ddot = Reference()(t)
        beta = y - yd
        tau = (r**2 * beta - KG * math.sin(y) - yd_ddot - 2 * r * yd_dot - KD * (2 * r - KD) * y)  # (37) corrected
        u = -PARAMS.a * (tau + (2 * r - KD) * z2_hat + d1_hat)  # (38)
        # Same formula in a different order: round-off only (|terms| <= ~300).
        assert abs(out.u - u) < 1e-12 * 300
        assert out.beta == pytest.approx(beta, abs=1e-15)


# ========================================================================================
# 9. ManipulatorObserver == SampledCdfObserver
# ========================================================================================
@pytest.mark.parametrize("input_hold", ["extrapolate", "zoh"])
def test_manipulator_observer_matches_general_observer(input_hold: str) -> None:
    rng = np.random.default_rng(99)
    h, n_steps = 1e-3, 400
    y_seq = np.cumsum(rng.normal(0.0, 0.02, n_steps)) + 0.5
    u_seq = rng.uniform(-0.1, 0.1, n_steps)
    initial = rng.normal(0.0, 1.0, 4)

    design = design_observer(2, PAPER_W, PAPER_S, alpha=2.0)
    general = SampledCdfObserver(design, manipulator_phi, manipulator_eta, h, input_hold=input_hold,
                                 initial_state=initial)
    special = ManipulatorObserver(PARAMS, PAPER_W, PAPER_S, h, alpha=2.0, input_hold=input_hold)
    special.reset(float(y_seq[0]), initial_state=initial)
    previous: float | None = None
    for y, u in zip(y_seq, u_seq):
        general.step(float(y), float(u))
        special.step(float(y), float(u))
        state = np.asarray(special.state)
        # Same linear algebra, associated differently: round-off relative to the state size.
        scale = max(1.0, float(np.max(np.abs(general.state))))
        assert np.max(np.abs(state - general.state)) < 1e-12 * scale
        assert abs(special.d1_hat - general.d1_hat()) < 1e-12 * scale
        assert special.z2_hat == state[1] and special.z1_hat == state[0]
        # y'_hat = z2_hat - (sigma/a) y at the end of the step, y being the observer's
        # held or extrapolated sample (docstring of y_dot_hat).
        y_end = float(y) if (input_hold == "zoh" or previous is None) else 2.0 * float(y) - previous
        assert abs(special.y_dot_hat - (general.state[1] - KD * y_end)) < 1e-12 * scale
        previous = float(y)


# ========================================================================================
# 10. Theorem 1: observer alone on the plant, open loop
# ========================================================================================
@dataclass(frozen=True)
class ObserverRun:
    t: np.ndarray          # instants t_{k+1} at which the errors are sampled
    z2_error: np.ndarray   # z2 - z2_hat, z2 = y' + (sigma/a) y (31)
    d1_error: np.ndarray   # d1 - d1_hat


def open_loop_input(t: float) -> float:
    return 0.05 * math.sin(2.0 * t)


@functools.cache
def observer_run(alpha: float, d2_shape: str, t_end: float, h: float) -> ObserverRun:
    """Plant and observer side by side; the observer sees y_k and the held u_k."""
    plant = ManipulatorPlant(d2=BoundedDisturbance(shape=d2_shape))
    observer = ManipulatorObserver(PARAMS, PAPER_W, PAPER_S, h, alpha=alpha)
    observer.reset(plant.y)
    n = int(round(t_end / h))
    t = np.empty(n)
    ez = np.empty(n)
    ed = np.empty(n)
    for k in range(n):
        tk = k * h
        y, u = plant.y, open_loop_input(tk)
        plant.advance(tk, h, u)
        observer.step(y, u)
        t[k] = (k + 1) * h
        ez[k] = plant.y_dot + KD * plant.y - observer.z2_hat
        ed[k] = plant.d1 - observer.d1_hat
    return ObserverRun(t, ez, ed)


def tail(values: np.ndarray, t: np.ndarray, seconds: float) -> np.ndarray:
    return values[t > t[-1] - seconds + 1e-9]


def test_theorem1_no_d2_errors_vanish() -> None:
    coarse = observer_run(2.0, "none", 20.0, 1e-3)
    fine = observer_run(2.0, "none", 20.0, 5e-4)
    # The initial error is O(1): Yhat(0) = 0 while z2(0) = -0.2 + 4 * 0.5, mu(0) = [1, -1].
    assert abs(coarse.z2_error[0]) > 0.5 and abs(coarse.d1_error[0]) > 0.5
    for run in (coarse, fine):
        # d2 = 0: the continuous-time error of (24) decays like t^3 e^{-2 t} (~1e-13 at
        # 20 s). What is left is the sampled observer's discretisation residual: y is
        # extrapolated linearly over a step, a forcing error ~ y'' h^2, i.e. O(1e-6) times
        # the gains at h = 1e-3. Measured: 2.0e-6 (z2) and 2.5e-6 (d1) at h = 1e-3; the bound
        # is a quarter above, 5 orders below the initial error.
        assert np.max(np.abs(tail(run.z2_error, run.t, 5.0))) < 3.2e-6
        assert np.max(np.abs(tail(run.d1_error, run.t, 5.0))) < 3.2e-6
    # The residual is second order in h (halving h divides it by ~4) ...
    for name in ("z2_error", "d1_error"):
        e_coarse = np.max(np.abs(tail(getattr(coarse, name), coarse.t, 5.0)))
        e_fine = np.max(np.abs(tail(getattr(fine, name), fine.t, 5.0)))
        assert 3.0 < e_coarse / e_fine < 5.0, (name, e_coarse, e_fine)
    # ... so its Richardson extrapolation h -> 0, (4 e_{h/2} - e_h) / 3 on the common grid
    # t = k * 1e-3, estimates the continuous-time error of Theorem 1, which must vanish:
    # the O(h^3) remainder is what is left by t = 15..20 s (measured: 2.0e-9 and 3.5e-9).
    for name in ("z2_error", "d1_error"):
        extrapolated = (4.0 * getattr(fine, name)[1::2] - getattr(coarse, name)) / 3.0
        np.testing.assert_allclose(fine.t[1::2], coarse.t, rtol=0.0, atol=1e-12)
        assert np.max(np.abs(tail(extrapolated, coarse.t, 5.0))) < 4.5e-9


def error_dynamics_prediction(alpha: float, amplitude: float = 2.0, frequency: float = 2.0,
                              harmonics: int = 400) -> tuple[float, float, float, float]:
    """Periodic steady state of (24), Ytilde' = (F - L C) Ytilde + E d2, for the triangle d2.

    Triangle = A (8/pi^2) sum_{k odd} (-1)^((k-1)/2) sin(k w t) / k^2. Returns the RMS (by
    Parseval) and a sup bound (sum of harmonic amplitudes) for z2_tilde and d1_tilde.
    Built from the independent F and coefficient-matching gain, not from the code.
    """
    W, S = np.array(PAPER_W), np.array(PAPER_S)
    F, C, E = build_F_C_E(2, W, S)
    M = F - np.outer(gain_by_coefficient_matching(F, C, alpha), C[0])
    w0 = 2.0 * math.pi * frequency
    power_z = power_d = sup_z = sup_d = 0.0
    for k in range(1, 2 * harmonics, 2):
        ck = amplitude * 8.0 / math.pi**2 / k**2
        G = np.linalg.solve(1j * k * w0 * np.eye(4) - M, E.astype(complex))
        gz, gd = abs(G[1]) * ck, abs(S @ G[2:]) * ck
        power_z += gz**2 / 2.0
        power_d += gd**2 / 2.0
        sup_z += gz
        sup_d += gd
    return math.sqrt(power_z), math.sqrt(power_d), sup_z, sup_d


def rms(values: np.ndarray) -> float:
    return float(np.sqrt(np.mean(values**2)))


TRIANGLE_RUNS: dict[float, float] = {2.0: 20.0, 4.0: 20.0, 8.0: 10.0, 32.0: 10.0}  # alpha -> T


@pytest.mark.parametrize("alpha", sorted(TRIANGLE_RUNS))
def test_theorem1_triangle_tail_bounded_and_matches_error_dynamics(alpha: float) -> None:
    run = observer_run(alpha, "triangle", TRIANGLE_RUNS[alpha], 1e-3)
    rms_z, rms_d, sup_z, sup_d = error_dynamics_prediction(alpha)
    ez, ed = tail(run.z2_error, run.t, 5.0), tail(run.d1_error, run.t, 5.0)
    assert ez.size == 5000
    # Bounded (Theorem 1): below the sup of the periodic steady state of (24) (measured: at
    # most 0.9999 of it, d1 at alpha = 4).
    assert np.max(np.abs(ez)) <= sup_z
    assert np.max(np.abs(ed)) <= sup_d
    # The last 5 s are 10 whole periods of d2 and the transient (~t^3 e^{-alpha t}) is gone
    # (< 1e-9 at t = 15 s for alpha = 2, t = 5 s for alpha >= 8), so the RMS of the samples
    # is the steady-state RMS of (24). The sampled observer deviates from the continuous
    # one by O((w h)^2) with w = max(alpha, 3 * 2 pi f) <= 38 rad/s at h = 1e-3 (the harmonic
    # truncation is ~1e-8). Measured: 4.5e-4 at worst (z2, alpha = 32), else below 7e-5.
    assert rms(ez) == pytest.approx(rms_z, rel=5.6e-4)
    assert rms(ed) == pytest.approx(rms_d, rel=5.6e-4)


def test_theorem1_z2_residual_shrinks_for_large_alpha() -> None:
    """High-gain regime (alpha well above the 2 Hz of d2): the z2 residual drops with alpha."""
    run_8 = observer_run(8.0, "triangle", TRIANGLE_RUNS[8.0], 1e-3)
    run_32 = observer_run(32.0, "triangle", TRIANGLE_RUNS[32.0], 1e-3)
    rms_8 = rms(tail(run_8.z2_error, run_8.t, 5.0))
    rms_32 = rms(tail(run_32.z2_error, run_32.t, 5.0))
    # (24) predicts a factor ~7 between alpha = 8 and 32; require at least 3.
    assert rms_32 < rms_8 / 3.0


@pytest.mark.xfail(
    strict=True,
    reason=(
        "Paper claim vs. the linear error dynamics (24): with d2 a 2 Hz triangle, the tail "
        "RMS of z2_tilde and d1_tilde INCREASES from alpha = 2 to alpha = 4 (frequency "
        "response of (24): z2 0.1023 -> 0.1210, d1 0.0132 -> 0.1145), matching the simulation "
        "to < 1e-4 relative. d1 and d2 enter the same channel, so a faster observer attributes "
        "more of d2 to d1_hat (d1_tilde tends to -d2 as alpha -> inf); in (22)-(29) P, hence "
        "theta = 2 p_mm sup d2^2, depends on alpha. Not a code bug."
    ),
)
def test_theorem1_paper_claim_residual_shrinks_from_alpha_2_to_4() -> None:
    run_2 = observer_run(2.0, "triangle", 20.0, 1e-3)
    run_4 = observer_run(4.0, "triangle", 20.0, 1e-3)
    assert rms(tail(run_4.z2_error, run_4.t, 5.0)) < rms(tail(run_2.z2_error, run_2.t, 5.0))
    assert rms(tail(run_4.d1_error, run_4.t, 5.0)) < rms(tail(run_2.d1_error, run_2.t, 5.0))


# ========================================================================================
# 11. Theorem 2: closed loop plant + observer + controller (no FMI)
# ========================================================================================
class PrintedErratumController(FasControlLaw):
    """tau as printed in (37): y_d' where the derivation gives y_d'' (docs/paper-notes.md erratum)."""

    def tau(self, y: float, beta: float, yd_dot: float, yd_ddot: float) -> float:
        return super().tau(y, beta, yd_dot, yd_dot)


@functools.cache
def closed_loop_beta(controller_class: type[FasControlLaw], d2_shape: str, t_end: float,
                     h: float) -> tuple[np.ndarray, np.ndarray]:
    """Loop k: u = control(t_k, y_k, z2_hat, d1_hat); plant.advance; observer.step(y_k, u)."""
    plant = ManipulatorPlant(d2=BoundedDisturbance(shape=d2_shape))
    observer = ManipulatorObserver(PARAMS, PAPER_W, PAPER_S, h, alpha=2.0)
    observer.reset(plant.y)
    controller = controller_class(PARAMS, r=12.0)
    n = int(round(t_end / h))
    t = np.arange(n) * h
    beta = np.empty(n)
    for k in range(n):
        y = plant.y
        out = controller.control(t[k], y, observer.z2_hat, observer.d1_hat)
        beta[k] = out.beta
        plant.advance(t[k], h, out.u)
        observer.step(y, out.u)
    assert np.all(np.isfinite(beta))
    return t, beta


def test_theorem2_tracking_error_vanishes_without_d2() -> None:
    t, beta = closed_loop_beta(FasControlLaw, "none", 25.0, 1e-3)
    assert abs(beta[0]) == pytest.approx(0.5)  # y(0) = 0.5, y_d(0) = 0
    # In continuous time beta -> 0 (Theorem 2 with the corrected (37)). The sampled loop
    # holds u over h = 1e-3, an acceleration error ~ (h/2) |du*/dt| / a filtered by
    # 1/(s + r)^2 with r = 12: O(1e-5). Measured: 1.04e-5; the bound is a quarter above.
    assert np.max(np.abs(tail(beta, t, 5.0))) < 1.3e-5


def test_theorem2_printed_erratum_form_does_not_converge() -> None:
    t, beta_ok = closed_loop_beta(FasControlLaw, "none", 25.0, 1e-3)
    _, beta_bad = closed_loop_beta(PrintedErratumController, "none", 25.0, 1e-3)
    tail_ok = np.max(np.abs(tail(beta_ok, t, 5.0)))
    tail_bad = np.max(np.abs(tail(beta_bad, t, 5.0)))
    # With y_d' in place of y_d'' the loop (39) gets the extra forcing y_d'' - y_d' = O(1),
    # seen through 1/(s + r)^2: |beta| ~ 1/r^2 ~ 7e-3, not 0 (measured: 5.34e-3, 500 times the
    # corrected tail). Require 100x the corrected tail and a level sampling cannot explain.
    assert tail_bad > 100.0 * tail_ok
    assert tail_bad > 4e-3
