"""The plain-float cores against the former numpy/sum()-based cores (tests/reference_cores.py).

The kernels compute everything constant once and write the q-dependent sums out, but do
each operation of the formulas in the original order. On CPython 3.11, whose built-in
sum() of floats adds left to right from 0.0 exactly as the written-out sums do, they
reproduce the reference bit for bit: every comparison below is exact equality (measured:
0 deviation in every signal over the full 30 s paper run at 1e-4 s, 300,001 samples).

CPython 3.12 made sum() of floats compensated (Neumaier), so there the reference's own
sums round differently. The bounds used on 3.12 and later were measured with Python 3.12.1
(numpy 2.5.5, scipy 1.18.1). The largest relative deviation over all signals was
1.495e-14 in the 1 s paper run and 5.281e-14 in the 30 s run (relative to each signal's
largest magnitude), and 5.66e-15 in the general cases below (relative to
max(1, |reference value|)); the bounds are these figures rounded up to two digits.
"""
from __future__ import annotations

import math
import sys
from collections.abc import Sequence
from typing import Any

import numpy as np
import pytest
from paper_loop import PAPER_STEP, closed_loop, relative_deviation
from reference_cores import (
    ReferenceBoundedDisturbance,
    ReferenceControlLaw,
    ReferenceObserver,
    ReferencePlant,
    ReferenceTrajectory,
)

from controller_fmu.fas_controller import FasControlLaw, Reference
from controller_fmu.fas_controller_slave import FasController
from fascdf_common.manipulator import ManipulatorParameters
from observer_fmu.cdf_observer import INPUT_HOLDS, ManipulatorObserver, ObserverDesignError
from observer_fmu.cdf_observer_slave import CdfObserver
from plant_fmu.manipulator import D2_SHAPES, MAX_CACHED_STEP_SIZES, BoundedDisturbance, ManipulatorPlant
from plant_fmu.manipulator_slave import Manipulator

#: CPython before 3.12: sum() of floats is plain left to right, so the cores agree bit for bit.
BIT_FOR_BIT = sys.version_info < (3, 12)
#: Largest relative deviations measured on Python 3.12.1 (module docstring), rounded up.
GENERAL_MEASURED_312 = 5.7e-15
PAPER_1S_MEASURED_312 = 1.5e-14
PAPER_30S_MEASURED_312 = 5.3e-14


def assert_agree(new: Sequence[float], reference: Sequence[float], what: str) -> None:
    """Exactly equal on CPython 3.11; within the 3.12 measurement relative to max(1, |reference|)."""
    assert len(new) == len(reference), what
    if BIT_FOR_BIT:
        assert list(new) == list(reference), f"{what}: {list(new)} != {list(reference)}"
        return
    for a, b in zip(new, reference):
        assert abs(a - b) <= GENERAL_MEASURED_312 * max(1.0, abs(b)), f"{what}: {a!r} vs {b!r}"


def random_exosystem(rng: np.random.Generator, q: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(W, S, mu0) in the paper's class (eig(W) with real part <= 0), (W, S) well observable."""
    while True:
        G = rng.standard_normal((q, q))
        W = G - G.T - np.diag(rng.uniform(0.0, 0.5, q))
        S = rng.standard_normal(q)
        H1 = np.vstack([S @ np.linalg.matrix_power(W, k) for k in range(q)])
        if np.linalg.cond(H1) < 1e3:
            return W, S, rng.standard_normal(q)


PARAMS = ManipulatorParameters(a=0.045, sigma=0.21, M=0.13, g=9.81, l=0.2)


# ========================================================================================
# 1. The paper run (paper_sim_d2): all three cores in the closed loop
# ========================================================================================
@pytest.mark.parametrize(("stop_time", "measured_312"), [
    (1.0, PAPER_1S_MEASURED_312),
    pytest.param(30.0, PAPER_30S_MEASURED_312, marks=pytest.mark.slow),
], ids=["1s", "30s"])
def test_paper_run_matches_reference_cores(stop_time: float, measured_312: float) -> None:
    steps = round(stop_time / PAPER_STEP)
    new, _ = closed_loop("new", steps)
    reference, _ = closed_loop("reference", steps)
    assert len(new) == steps + 1
    deviation = relative_deviation(new, reference)
    if BIT_FOR_BIT:
        assert new == reference, {name: d for name, d in deviation.items() if d}
    else:
        assert max(deviation.values()) <= measured_312, deviation


# ========================================================================================
# 2. Plant: every q, every d2 shape, the max_substep rule, variable and discontinuous steps
# ========================================================================================
#: (current_time offset from the previous end, step): sub-step counts 1, 10, 3 (n dt != step
#: in floating point), 1 with dt < max_substep, and two jumps in time (the start values recomputed).
PLANT_SCHEDULE = ([(0.0, 1e-4)] * 30 + [(0.0, 1e-3)] * 8 + [(0.0, 2.5e-4)] * 12 + [(0.0, 3.3e-5)] * 7
                  + [(0.013, 1e-4)] + [(0.0, 1e-4)] * 5 + [(-0.002, 7e-4)] + [(0.0, 1e-4)] * 5)


@pytest.mark.parametrize("shape", D2_SHAPES)
@pytest.mark.parametrize("q", [1, 2, 3, 4])
def test_plant_matches_reference(q: int, shape: str) -> None:
    rng = np.random.default_rng(100 * q + D2_SHAPES.index(shape))
    W, S, mu0 = random_exosystem(rng, q)
    common: dict[str, Any] = dict(params=PARAMS, y0=0.4, y_dot0=0.7, W=W, S=S, mu0=mu0, max_substep=1e-4,
                                  start_time=0.25)
    new = ManipulatorPlant(d2=BoundedDisturbance(shape, 1.3, 3.1), **common)
    reference = ReferencePlant(d2=ReferenceBoundedDisturbance(shape, 1.3, 3.1), **common)
    assert_agree([new.y, new.y_dot, new.d1, new.d2_value, *new.mu],
                 [reference.y, reference.y_dot, reference.d1, reference.d2_at(reference.time), *reference.mu],
                 "initial values")
    substeps = set()
    for k, (offset, step) in enumerate(PLANT_SCHEDULE):
        t = new.time + offset
        u = float(rng.uniform(-0.5, 0.5))
        substeps.add(new.substeps_for(step))
        new.advance(t, step, u)
        reference.advance(t, step, u)
        assert new.time == reference.time
        assert_agree([new.y, new.y_dot, new.d1, new.d2_value, new.d2_at(new.time), *new.mu],
                     [reference.y, reference.y_dot, reference.d1, reference.d2_at(reference.time),
                      reference.d2_at(reference.time), *reference.mu], f"step {k} (t = {t}, h = {step})")
    assert substeps == {1, 3, 7, 10}


def test_plant_many_step_sizes_match_reference() -> None:
    """More distinct step sizes than the plan cache holds (MAX_CACHED_STEP_SIZES): same numbers."""
    new, reference = ManipulatorPlant(), ReferencePlant()
    steps = [1e-4 * (1.0 + 0.37 * k) for k in range(MAX_CACHED_STEP_SIZES + 16)] * 2
    for k, step in enumerate(steps):
        t = new.time
        new.advance(t, step, 0.01 * k)
        reference.advance(t, step, 0.01 * k)
        assert_agree([new.y, new.y_dot, new.d1, new.d2_value, *new.mu],
                     [reference.y, reference.y_dot, reference.d1, reference.d2_at(reference.time), *reference.mu],
                     f"step {k} (h = {step})")
    assert len(new._plans) <= MAX_CACHED_STEP_SIZES


@pytest.mark.parametrize("shape", D2_SHAPES)
def test_bounded_disturbance_matches_reference(shape: str) -> None:
    new, reference = BoundedDisturbance(shape, 1.7, 2.3), ReferenceBoundedDisturbance(shape, 1.7, 2.3)
    times = [float(t) for t in np.linspace(-1.0, 40.0, 4001)] + [0.0, 1.0 / (4 * 2.3), 1e300]
    assert_agree([new(t) for t in times], [reference(t) for t in times], shape)
    assert_agree([new.as_function()(t) for t in times], [reference(t) for t in times], shape)
    # sin(NaN) is NaN: the triangle clamps it to asin(1) as before, the square gives 0
    nan_new, nan_ref = new(math.nan), reference(math.nan)
    assert (nan_new == nan_ref) or (math.isnan(nan_new) and math.isnan(nan_ref))
    assert BoundedDisturbance(shape, 0.0, 2.3)(0.1) == ReferenceBoundedDisturbance(shape, 0.0, 2.3)(0.1) == 0.0


# ========================================================================================
# 3. Observer: every q, both input holds, and a step size that changes between calls
# ========================================================================================
def observer_pair(q: int, hold: str, h: float, seed: int) -> tuple[ManipulatorObserver, ReferenceObserver, Any]:
    rng = np.random.default_rng(seed)
    W, S, _ = random_exosystem(rng, q)
    alpha = float(rng.uniform(1.0, 3.0))
    new = ManipulatorObserver(PARAMS, W, S, h, alpha=alpha, input_hold=hold)
    reference = ReferenceObserver(PARAMS, W, S, h, alpha=alpha, input_hold=hold)
    initial = rng.standard_normal(2 + q)
    new.reset(0.3, initial_state=initial)
    reference.reset(0.3, initial_state=initial)
    return new, reference, rng


def observer_outputs(core: Any) -> list[float]:
    return [*core.state, core.z1_hat, core.z2_hat, *core.mu_hat, core.d1_hat, core.y_dot_hat, core.y_end]


@pytest.mark.parametrize("hold", INPUT_HOLDS)
@pytest.mark.parametrize("q", [1, 2, 3, 4])
def test_observer_matches_reference(q: int, hold: str) -> None:
    new, reference, rng = observer_pair(q, hold, 1e-3, 10 * q + INPUT_HOLDS.index(hold))
    y = 0.3
    for k in range(300):
        y += float(rng.normal(0.0, 0.01))
        u = float(rng.uniform(-0.2, 0.2))
        new.step(y, u)
        reference.step(y, u)
        assert_agree(observer_outputs(new), observer_outputs(reference), f"step {k}")


@pytest.mark.parametrize("hold", INPUT_HOLDS)
def test_observer_step_size_change_matches_reference(hold: str) -> None:
    """set_sampling_period keeps the estimate and the last sample, as a fresh core given them did."""
    new, reference, rng = observer_pair(3, hold, 1e-3, 77)
    y = 0.3
    for k, h in enumerate([1e-3] * 20 + [5e-4] * 20 + [2e-3] * 10 + [1e-4] * 30 + [1e-3] * 10):
        if h != new.h:
            new.set_sampling_period(h)
            fresh = ReferenceObserver(PARAMS, reference.design.W, reference.design.S, h,
                                      alpha=reference.design.alpha, input_hold=hold)
            fresh.state, fresh.previous_y, fresh.y_end = reference.state, reference.previous_y, reference.y_end
            reference = fresh
        assert new.h == reference.h == h
        y += float(rng.normal(0.0, 0.01))
        u = float(rng.uniform(-0.2, 0.2))
        new.step(y, u)
        reference.step(y, u)
        assert_agree(observer_outputs(new), observer_outputs(reference), f"step {k} (h = {h})")


def test_observer_reset_checks_the_state_size() -> None:
    observer = ManipulatorObserver(PARAMS, [[0.0, 1.0], [-1.0, 0.0]], [0.0, 1.0], 1e-3, alpha=2.0)
    with pytest.raises(ObserverDesignError, match="initial state must have m \\+ q = 4 entries, got 3"):
        observer.reset(0.0, initial_state=[0.0, 0.0, 0.0])


# ========================================================================================
# 4. Controller and its reference trajectory
# ========================================================================================
@pytest.mark.parametrize(("amplitude", "omega", "r"), [(1.5, 0.6, 12.0), (1.0, 1.0, 1.0), (2.0, 3.0, 5.5),
                                                       (0.7, 0.0, 30.0), (-0.4, 0.25, 2.0)])
def test_controller_matches_reference(amplitude: float, omega: float, r: float) -> None:
    new = FasControlLaw(PARAMS, r, Reference(amplitude, omega))
    reference = ReferenceControlLaw(PARAMS, r, ReferenceTrajectory(amplitude, omega))
    rng = np.random.default_rng(int(100 * omega + r))
    for t in [0.0, 1e-4, *(float(t) for t in np.linspace(0.0, 60.0, 601)), 745.0, 800.0]:
        y, z2_hat, d1_hat = (float(v) for v in rng.normal(0.0, 1.0, 3))
        out, expected = new.control(t, y, z2_hat, d1_hat), reference.control(t, y, z2_hat, d1_hat)
        assert_agree(list(out), [expected.u, expected.beta, expected.y_d, expected.y_d_dot, expected.y_d_ddot],
                     f"control at t = {t}")
        assert (out.u, out.beta, out.y_d, out.y_d_dot, out.y_d_ddot) == tuple(out)
        assert_agree(Reference(amplitude, omega)(t), ReferenceTrajectory(amplitude, omega)(t), f"y_d at t = {t}")


def test_controller_subclass_tau_is_used() -> None:
    """control() writes tau out, but a subclass that redefines tau() (as tests/test_cores.py's
    printed-erratum form does) gets its own tau."""
    class ZeroTau(FasControlLaw):
        def tau(self, y: float, beta: float, yd_dot: float, yd_ddot: float) -> float:
            return 0.0

    out = ZeroTau(PARAMS, 7.0).control(2.0, 0.3, 0.4, -0.1)
    kd = PARAMS.sigma / PARAMS.a
    assert out.u == -PARAMS.a * (0.0 + (2.0 * 7.0 - kd) * 0.4 + -0.1)
    assert FasControlLaw(PARAMS, 7.0).control(2.0, 0.3, 0.4, -0.1).u != out.u


# ========================================================================================
# 5. The same parameter checks and messages
# ========================================================================================
def error_of(build: Any) -> tuple[str, str]:
    """(exception class name, message) of the ValueError that build() raises."""
    try:
        build()
    except ValueError as error:
        return type(error).__name__, str(error)
    raise AssertionError("no error raised")


NAN = float("nan")
BAD_PLANTS: list[dict[str, Any]] = [
    dict(mu0=(1.0, -1.0, 0.0)), dict(S=(1.0,)), dict(W=((0.0, 1.0, 0.0), (1.0, 0.0, 0.0))),
    dict(W=((0.0, NAN), (1.0, 0.0))), dict(y0=NAN), dict(y_dot0=math.inf), dict(max_substep=0.0),
    dict(max_substep=NAN), dict(params=ManipulatorParameters(a=0.0)), dict(params=ManipulatorParameters(sigma=-1.0)),
    dict(d2=("sawtooth", 2.0, 2.0)), dict(d2=("triangle", -1.0, 2.0)), dict(d2=("square", 2.0, 0.0)),
]


@pytest.mark.parametrize("kwargs", BAD_PLANTS)
def test_plant_errors_match_reference(kwargs: dict[str, Any]) -> None:
    new_kwargs, reference_kwargs = dict(kwargs), dict(kwargs)
    if "d2" in kwargs:
        new_kwargs["d2"], reference_kwargs["d2"] = BoundedDisturbance(*kwargs["d2"]), ReferenceBoundedDisturbance(
            *kwargs["d2"])
    assert error_of(lambda: ManipulatorPlant(**new_kwargs)) == error_of(lambda: ReferencePlant(**reference_kwargs))


@pytest.mark.parametrize("step", [0.0, -1e-3, NAN])
def test_plant_step_errors_match_reference(step: float) -> None:
    assert error_of(lambda: ManipulatorPlant().advance(0.0, step, 0.0)) == error_of(
        lambda: ReferencePlant().advance(0.0, step, 0.0))


BAD_OBSERVERS: list[dict[str, Any]] = [
    dict(h=0.0), dict(h=NAN), dict(h=-1e-3), dict(input_hold="foh"), dict(alpha=0.5), dict(alpha=NAN),
    dict(W=[[-1.0, 0.0], [0.0, -2.0]], S=[1.0, 0.0]), dict(S=[0.0, 1.0, 0.0]), dict(alpha=None, L=[0.0] * 4),
    dict(params=ManipulatorParameters(a=-1.0)),
]


@pytest.mark.parametrize("kwargs", BAD_OBSERVERS)
def test_observer_errors_match_reference(kwargs: dict[str, Any]) -> None:
    arguments: dict[str, Any] = dict(params=ManipulatorParameters(), W=[[0.0, 1.0], [-1.0, 0.0]], S=[0.0, 1.0],
                                     h=1e-3, alpha=2.0, input_hold="extrapolate")
    arguments.update(kwargs)
    assert error_of(lambda: ManipulatorObserver(**arguments)) == error_of(lambda: ReferenceObserver(**arguments))
    observer = ManipulatorObserver(ManipulatorParameters(), [[0.0, 1.0], [-1.0, 0.0]], [0.0, 1.0], 1e-3, alpha=2.0)
    if "h" in kwargs:  # the same check when the step size changes
        assert error_of(lambda: observer.set_sampling_period(kwargs["h"])) == error_of(
            lambda: ReferenceObserver(**arguments))


BAD_CONTROLLERS: list[dict[str, Any]] = [
    dict(r=0.5), dict(r=NAN), dict(omega=-1.0), dict(amplitude=NAN), dict(params=ManipulatorParameters(l=-0.1)),
]


@pytest.mark.parametrize("kwargs", BAD_CONTROLLERS)
def test_controller_errors_match_reference(kwargs: dict[str, Any]) -> None:
    params, r = kwargs.get("params", ManipulatorParameters()), kwargs.get("r", 12.0)
    shape = (kwargs.get("amplitude", 1.5), kwargs.get("omega", 0.6))
    assert error_of(lambda: FasControlLaw(params, r, Reference(*shape))) == error_of(
        lambda: ReferenceControlLaw(params, r, ReferenceTrajectory(*shape)))


# ========================================================================================
# 6. Through the FMU classes (set_real, do_step, get_real as pythonfmu calls them, no FMI)
# ========================================================================================
def initialised(slave: Any, parameters: dict[str, Any], start_time: float = 0.0) -> Any:
    slave.setup_experiment(start_time, None, None)
    slave.enter_initialization_mode()
    slave.values.update(parameters)
    slave.exit_initialization_mode()
    return slave


def value_references(slave: Any, names: Sequence[str]) -> list[int]:
    by_name = {v.name: v.value_reference for v in slave.vars.values()}
    return [by_name[name] for name in names]


PLANT_OUTPUTS = ("y", "y_dot", "d1", "d2")


def test_plant_slave_matches_reference_core() -> None:
    W, S, mu0 = [[0.0, 0.5, 0.0], [-0.5, 0.0, 1.0], [0.0, -1.0, -0.1]], [0.3, 0.0, 1.0], [0.2, 0.0, -1.0]
    parameters = {"q": 3, "d2_shape": "square", "max_substep": 2e-4,
                  **{f"W[{i + 1},{j + 1}]": W[i][j] for i in range(3) for j in range(3)},
                  **{f"S[{j + 1}]": S[j] for j in range(3)}, **{f"mu0[{j + 1}]": mu0[j] for j in range(3)}}
    slave = initialised(Manipulator(instance_name="plant"), parameters, start_time=0.5)
    reference = ReferencePlant(ManipulatorParameters(), 0.5, -0.2, W, S, mu0, ReferenceBoundedDisturbance("square"),
                               2e-4, 0.5)
    out_vrs, in_vrs = value_references(slave, PLANT_OUTPUTS), value_references(slave, ["u"])
    t = 0.5
    for k, step in enumerate([1e-4] * 10 + [1e-3] * 10 + [3e-4] * 10):
        u = 0.1 * math.sin(7.0 * t)
        slave.set_real(in_vrs, [u])
        assert slave.do_step(t, step)
        reference.advance(t, step, u)
        t += step
        assert_agree(slave.get_real(out_vrs), [reference.y, reference.y_dot, reference.d1,
                                               reference.d2_at(reference.time)], f"step {k}")


OBSERVER_OUTPUTS = ("z1_hat", "z2_hat", "mu_hat[1]", "mu_hat[2]", "mu_hat[3]", "mu_hat[4]", "d1_hat", "y_dot_hat")


@pytest.mark.parametrize("hold", INPUT_HOLDS)
def test_observer_slave_matches_reference_core(hold: str) -> None:
    W, S = [[-0.1, 1.0, 0.0], [-1.0, 0.0, 0.5], [0.0, -0.5, -0.2]], [1.0, 0.5, 0.2]
    parameters = {"q": 3, "input_hold": hold, "alpha": 3.0, "y": 0.4,
                  **{f"W[{i + 1},{j + 1}]": W[i][j] for i in range(3) for j in range(3)},
                  **{f"S[{j + 1}]": S[j] for j in range(3)}}
    slave = initialised(CdfObserver(instance_name="observer"), parameters)
    params = ManipulatorParameters()
    reference: ReferenceObserver | None = None
    out_vrs, in_vrs = value_references(slave, OBSERVER_OUTPUTS), value_references(slave, ["y", "u"])
    y, t = 0.4, 0.0
    # a step size equal to 1e-12 relative keeps the discretisation, as before
    schedule = [1e-3] * 10 + [1e-3 * (1.0 + 1e-13)] * 3 + [5e-4] * 10 + [2e-3] * 5 + [1e-3] * 5
    for k, h in enumerate(schedule):
        u = 0.05 * math.cos(3.0 * t)
        slave.set_real(in_vrs, [y, u])
        assert slave.do_step(t, h)
        # today's CdfObserver._core_for, on the reference core
        if reference is None or not math.isclose(reference.h, h, rel_tol=1e-12):
            fresh = ReferenceObserver(params, W, S, h, alpha=3.0, input_hold=hold)
            if reference is None:
                fresh.reset(0.4)
            else:
                fresh.state, fresh.previous_y, fresh.y_end = reference.state, reference.previous_y, reference.y_end
            reference = fresh
        reference.step(y, u)
        assert slave.core.h == reference.h
        assert_agree(slave.get_real(out_vrs), [*reference.state, 0.0, reference.d1_hat, reference.y_dot_hat],
                     f"step {k} (h = {h})")
        t += h
        y += 0.01 * math.sin(5.0 * t)


def test_controller_slave_matches_reference_core() -> None:
    slave = initialised(FasController(instance_name="controller"), {"r": 9.0, "ref_omega": 0.8})
    reference = ReferenceControlLaw(ManipulatorParameters(), 9.0, ReferenceTrajectory(1.5, 0.8))
    out_vrs = value_references(slave, ("u", "beta", "y_d", "y_d_dot", "y_d_ddot"))
    in_vrs = value_references(slave, ("y", "z2_hat", "d1_hat"))
    for k in range(200):
        t, h = k * 1e-3, 1e-3
        inputs = [0.5 * math.sin(t), 0.3 * math.cos(2.0 * t), -0.2 * math.sin(3.0 * t)]
        slave.set_real(in_vrs, inputs)
        assert slave.do_step(t, h)
        expected = reference.control(t + h, *inputs)
        assert_agree(slave.get_real(out_vrs), [expected.u, expected.beta, expected.y_d, expected.y_d_dot,
                                               expected.y_d_ddot], f"step {k}")
