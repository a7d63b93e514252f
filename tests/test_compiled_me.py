"""The compiled blocks' Model Exchange interface (FMI 2 and FMI 3), beside their Co-Simulation.

- run alone by fmpy with CVODE (`simulate_fmu(..., fmi_type="ModelExchange")`);
- the plant's ME trajectory against its CS one (RK4 at 1e-4 s), the controller's against its
  closed-form reference, the observer's against an independent SciPy integration of (23)
  with the gain the FMU reports;
- d2's time events where the kinks and jumps are;
- the directional derivatives (exact, analytic) against central finite differences of the
  derivatives and outputs, and every nonzero partial declared in ModelStructure;
- parameter checks, the state machine and the Co-Simulation refusal of the Jacobians.

The FMUs are the session's (conftest.compiled_dirs); each run is a few simulated seconds.
"""
from __future__ import annotations

import ctypes
import re
import zipfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from compiled_support import have_compiler
from fmpy import extract, read_model_description, simulate_fmu
from scipy.integrate import solve_ivp

VERSIONS = (2, 3)
BLOCKS = ("Manipulator", "CdfObserver", "FasController")
#: Inputs that make each block's dynamics non-trivial (the defaults are zero).
INPUTS = {"Manipulator": {"u": 0.3}, "CdfObserver": {"y": 0.5, "u": 0.1},
          "FasController": {"y": 0.2, "z2_hat": 0.1, "d1_hat": -0.3}}
TIGHT = 1e-12  # CVODE's relative tolerance in the comparisons

pytestmark = pytest.mark.skipif(not have_compiler(), reason="no C compiler ($CC or cc)")


def fmu_of(compiled_dirs: dict[int, Path], version: int, block: str) -> Path:
    return compiled_dirs[version] / f"{block}C.fmu"


def simulate_me(fmu: Path, stop: float, start_values: dict[str, Any], **options: Any) -> np.ndarray:
    return simulate_fmu(str(fmu), fmi_type="ModelExchange", solver="CVode", stop_time=stop, output_interval=1e-3,
                        relative_tolerance=TIGHT, start_values=start_values, **options)


def relative_deviation(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.max(np.abs(a - b)) / np.max(np.abs(b)))


# ======================================================================================
# Whole runs through fmpy
# ======================================================================================
@pytest.mark.parametrize("version", VERSIONS)
@pytest.mark.parametrize("block", BLOCKS)
def test_cvode_runs_each_block_alone(compiled_dirs: dict[int, Path], version: int, block: str) -> None:
    result = simulate_me(fmu_of(compiled_dirs, version, block), 2.0, INPUTS[block], record_events=False)
    assert result["time"][-1] == pytest.approx(2.0) and len(result) == 2001
    for name in result.dtype.names:
        assert np.all(np.isfinite(result[name])), name


# Measured (5 s, CVODE rtol 1e-12 against RK4 at 1e-4 s, FMI 2 and 3 alike): triangle 1.1e-10,
# sine 1.7e-10 (y_dot the worst); the bound leaves a factor of 3.
PLANT_ME_CS = 5e-10


@pytest.mark.parametrize("version", VERSIONS)
@pytest.mark.parametrize("shape", ["triangle", "sine"])
def test_plant_me_trajectory_equals_cs(compiled_dirs: dict[int, Path], version: int, shape: str) -> None:
    fmu = fmu_of(compiled_dirs, version, "Manipulator")
    start = {**INPUTS["Manipulator"], "d2_shape": shape}
    me = simulate_me(fmu, 5.0, start, record_events=False)
    cs = simulate_fmu(str(fmu), fmi_type="CoSimulation", stop_time=5.0, output_interval=1e-3, start_values=start)
    assert np.array_equal(me["time"], cs["time"])
    for name in ("y", "y_dot", "d1", "d2"):
        assert relative_deviation(me[name], cs[name]) <= PLANT_ME_CS, name


def test_plant_square_jumps_and_triangle_kinks_are_time_events(compiled_dirs: dict[int, Path]) -> None:
    """fmpy records an event as a repeated time: exactly at k/(2 f) (square) and (k + 1/2)/(2 f)
    (triangle), f = d2_frequency; d2 switches sign at a square jump."""
    fmu = fmu_of(compiled_dirs, 2, "Manipulator")
    f = 2.0
    for shape, offset in (("square", 0.0), ("triangle", 0.5)):
        result = simulate_me(fmu, 1.05, {"d2_shape": shape, "d2_frequency": f})
        t = result["time"]
        events = t[1:][np.diff(t) == 0.0]
        expected = (np.arange(1, 5) + offset - (1.0 if offset else 0.0)) / (2 * f)
        expected = expected[(expected > 0) & (expected < 1.05)]
        assert np.allclose(events, expected, rtol=0, atol=1e-12), (shape, events)
        if shape == "square":
            for event in events:
                before, after = result["d2"][t == event]
                assert before * after < 0 and abs(after) == 2.0
    assert not np.any(np.diff(simulate_me(fmu, 1.05, {"d2_shape": "sine"})["time"]) == 0.0)


# Measured 5.6e-11 (y_d_ddot, 5 s); a factor of 4.
CONTROLLER_ME_CS = 2.5e-10


@pytest.mark.parametrize("version", VERSIONS)
def test_controller_reference_states_follow_the_closed_form(compiled_dirs: dict[int, Path], version: int) -> None:
    """The reference filter integrated by CVODE against the CS twin's closed form (u, beta
    algebraic in both)."""
    fmu = fmu_of(compiled_dirs, version, "FasController")
    start = INPUTS["FasController"]
    me = simulate_me(fmu, 5.0, start, record_events=False)
    cs = simulate_fmu(str(fmu), fmi_type="CoSimulation", stop_time=5.0, output_interval=1e-3, start_values=start)
    for name in ("u", "beta", "y_d", "y_d_dot", "y_d_ddot"):
        assert relative_deviation(me[name][1:], cs[name][1:]) <= CONTROLLER_ME_CS, name


# Measured 6.3e-11 of the largest estimate (mu_hat[2]; CVODE rtol 1e-12 against DOP853 rtol 1e-13);
# a factor of 3.
OBSERVER_ME_SCIPY = 2e-10


def observer_against_scipy(compiled_dirs: dict[int, Path]) -> dict[str, float]:
    """(23) with F of (18) for the default (q = 2) model and the L the FMU reports, integrated
    independently: Yhat' = (F - L C) Yhat + [-(sigma/a) y, -(Mgl/a) sin y + u/a, 0, 0] + L y.
    Estimate -> max |FMU - SciPy| / max |SciPy estimates|, over 3 s."""
    fmu = fmu_of(compiled_dirs, 2, "CdfObserver")
    inputs = INPUTS["CdfObserver"]
    me = simulate_me(fmu, 3.0, inputs, record_events=False,
                     output=["z1_hat", "z2_hat", "mu_hat[1]", "mu_hat[2]", "L[1]", "L[2]", "L[3]", "L[4]"])
    gain = np.array([me[f"L[{k}]"][0] for k in range(1, 5)])
    a, sigma, mass, g, length = 0.03, 0.12, 0.1, 9.8, 0.15
    F = np.zeros((4, 4))
    F[0, 1], F[1, 3], F[2, 3], F[3, 2] = 1.0, 1.0, 1.0, -1.0  # S = [0, 1], W = [[0, 1], [-1, 0]]
    A = F - np.outer(gain, [1.0, 0.0, 0.0, 0.0])
    assert np.allclose(np.poly(A), np.poly(-2.0 * np.eye(4)), rtol=1e-9)  # every eigenvalue at -alpha
    y, u = inputs["y"], inputs["u"]
    forcing = np.array([-sigma / a * y, -mass * g * length / a * np.sin(y) + u / a, 0.0, 0.0]) + gain * y
    reference = solve_ivp(lambda _t, x: A @ x + forcing, (0.0, 3.0), np.zeros(4), method="DOP853",
                          t_eval=me["time"], rtol=1e-13, atol=1e-15).y
    scale = np.max(np.abs(reference))
    return {name: float(np.max(np.abs(me[name] - reference[row])) / scale)
            for row, name in enumerate(("z1_hat", "z2_hat", "mu_hat[1]", "mu_hat[2]"))}


def test_observer_is_the_continuous_observer_of_the_paper(compiled_dirs: dict[int, Path]) -> None:
    deviations = observer_against_scipy(compiled_dirs)
    assert max(deviations.values()) <= OBSERVER_ME_SCIPY, deviations


# ======================================================================================
# One instance driven by hand: Jacobians, checks, states
# ======================================================================================
class MeInstance:
    """A Model Exchange instance through fmpy's low-level classes (FMI 2 or 3), with its log."""

    def __init__(self, fmu: Path, version: int, folder: Path) -> None:
        self.version = version
        self.description = read_model_description(str(fmu))
        self.variables = {v.name: v for v in self.description.modelVariables}
        self.log: list[str] = []
        unzipped = extract(str(fmu), unzipdir=str(folder / f"fmi{version}_{fmu.stem}"))
        common = dict(guid=self.description.guid, unzipDirectory=unzipped,
                      modelIdentifier=self.description.modelExchange.modelIdentifier, instanceName="me")
        if version == 2:
            from fmpy.fmi2 import FMU2Model, addLoggerProxy, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE

            self.fmu = FMU2Model(**common)
            self._logger = fmi2CallbackLoggerTYPE(lambda env, name, status, category, text:
                                                  self.log.append(text.decode()))
            self._callbacks = fmi2CallbackFunctions()
            self._callbacks.logger = self._logger  # no allocateMemory: the FMU takes calloc/free
            addLoggerProxy(ctypes.byref(self._callbacks))  # fmpy formats the message ("%s", text)
            self.fmu.instantiate(callbacks=self._callbacks)
        else:
            from fmpy.fmi3 import FMU3Model, fmi3LogMessageCallback

            self.fmu = FMU3Model(**common)
            self._logger = fmi3LogMessageCallback(lambda env, status, category, text:
                                                  self.log.append(text.decode()))
            self.fmu.instantiate(logMessage=self._logger)
        self.n = sum(self.size(u.variable.name) for u in self.description.derivatives)

    def reference(self, name: str) -> int:
        return self.variables[name].valueReference

    def set(self, values: dict[str, float]) -> None:
        for name, value in values.items():
            if self.version == 2:
                self.fmu.setReal([self.reference(name)], [value])
            else:
                self.fmu.setFloat64([self.reference(name)], [value])

    def initialise(self, parameters: dict[str, Any], in_initialization: Any = None) -> int:
        """Parameters set, initialisation done (in_initialization(self) called in
        InitializationMode); the status of ExitInitializationMode."""
        for name, value in parameters.items():
            if self.version == 2:
                setter = self.fmu.setString if isinstance(value, str) else self.fmu.setReal
            else:
                setter = self.fmu.setString if isinstance(value, str) else self.fmu.setFloat64
            setter([self.reference(name)], [value])
        if self.version == 2:
            self.fmu.setupExperiment(startTime=0.0)
            self.fmu.enterInitializationMode()
        else:
            self.fmu.enterInitializationMode(startTime=0.0)
        if in_initialization is not None:
            in_initialization(self)
        return self.raw(f"fmi{self.version}ExitInitializationMode")

    def raw(self, function: str, *arguments: Any) -> int:
        """The status of a call made directly (fmpy raises on Error)."""
        call = self.fmu.dll[function]
        call.restype = ctypes.c_int
        return call(ctypes.c_void_p(self.fmu.component), *arguments)

    def start_continuous_time(self) -> None:
        if self.version == 2:
            self.fmu.newDiscreteStates()
        else:
            self.fmu.updateDiscreteStates()
        self.fmu.enterContinuousTimeMode()

    def states(self, x: np.ndarray | None = None) -> np.ndarray:
        if x is not None:
            self.fmu.setContinuousStates(np.ascontiguousarray(x, dtype=float).ctypes.data_as(
                ctypes.POINTER(ctypes.c_double)), self.n)
        buffer = (ctypes.c_double * self.n)()
        self.fmu.getContinuousStates(buffer, self.n)
        return np.array(buffer[:])

    def derivatives(self) -> np.ndarray:
        buffer = (ctypes.c_double * self.n)()
        if self.version == 2:
            self.fmu.getDerivatives(buffer, self.n)
        else:
            self.fmu.getContinuousStateDerivatives(buffer, self.n)
        return np.array(buffer[:])

    def size(self, name: str) -> int:
        """Values of a variable: 1, or an FMI 3 array's elements."""
        return int(np.prod([int(d.start) for d in self.variables[name].dimensions])) if self.version == 3 else 1

    def outputs(self, names: list[str]) -> np.ndarray:
        references = [self.reference(n) for n in names]
        if self.version == 2:
            return np.array(self.fmu.getReal(references))
        return np.array(self.fmu.getFloat64(references, sum(self.size(n) for n in names)))

    def free(self) -> None:
        self.fmu.freeInstance()


@contextmanager
def me_instance(compiled_dirs: dict[int, Path], version: int, block: str, folder: Path) -> Iterator[MeInstance]:
    instance = MeInstance(fmu_of(compiled_dirs, version, block), version, folder)
    try:
        yield instance
    finally:
        instance.free()


#: A state away from the defaults' zeros (so sin, cos and the gains all matter).
def probe_state(n: int) -> np.ndarray:
    return 0.3 + 0.1 * np.arange(n) * (-1.0) ** np.arange(n)


# Measured worst |analytic - central difference| / (1 + |partial|): 7e-11 (h = 1e-6: the
# differences' round-off); a factor of 4.
JACOBIAN_FD = 3e-10


def jacobians(fmu: MeInstance, block: str) -> tuple[np.ndarray, np.ndarray, list[str], list[str]]:
    """(analytic, central differences, row names, column names) of the Jacobian of [derivatives,
    outputs] with respect to [states, inputs] at probe_state and INPUTS[block], column by column
    (FMI 2: scalars; FMI 3: a reference stands for its array, seeded one element at a time)."""
    fmu.start_continuous_time()
    x0 = probe_state(fmu.n)
    fmu.states(x0)
    inputs = INPUTS[block]
    fmu.set(inputs)
    description = fmu.description
    input_names = [v.name for v in description.modelVariables if v.causality == "input"]
    output_names = [u.variable.name for u in description.outputs]
    derivative_names = [u.variable.name for u in description.derivatives]
    state_names = [u.variable.derivative.name for u in description.derivatives]
    unknown_refs = [fmu.reference(name) for name in (*derivative_names, *output_names)]
    columns: list[tuple[str, int, int | None]] = []  # known, element, index in the state vector
    for name in state_names:
        for k in range(fmu.size(name)):
            columns.append((name, k, len(columns)))
    columns += [(name, 0, None) for name in input_names]

    def evaluate() -> np.ndarray:
        return np.concatenate([fmu.derivatives(), fmu.outputs(output_names)])

    rows = len(evaluate())
    analytic, finite = [], []
    for name, k, at in columns:
        seed = [0.0] * fmu.size(name)
        seed[k] = 1.0
        arguments = (unknown_refs, [fmu.reference(name)], seed) + ((rows,) if fmu.version == 3 else ())
        analytic.append(np.array(fmu.fmu.getDirectionalDerivative(*arguments)))
        h, values = 1e-6, []
        for delta in (h, -h, 0.0):
            if at is None:
                fmu.set({name: inputs.get(name, 0.0) + delta})
            else:
                x = x0.copy()
                x[at] += delta
                fmu.states(x)
            values.append(evaluate())
        finite.append((values[0] - values[1]) / (2 * h))
    return np.array(analytic).T, np.array(finite).T, derivative_names + output_names, [c[0] for c in columns]


def jacobian_error(jacobian: np.ndarray, differences: np.ndarray) -> float:
    """max |analytic - central difference| / (1 + |partial|)."""
    return float(np.max(np.abs(jacobian - differences) / (1.0 + np.abs(jacobian))))


@pytest.mark.parametrize("version", VERSIONS)
@pytest.mark.parametrize("block", BLOCKS)
def test_directional_derivatives_are_the_exact_jacobian(compiled_dirs: dict[int, Path], tmp_path: Path,
                                                        version: int, block: str) -> None:
    """The exact Jacobian against central differences; every partial that is not zero is
    declared in ModelStructure (FMI 2's scalar lists)."""
    with me_instance(compiled_dirs, version, block, tmp_path) as fmu:
        assert fmu.initialise({}) == 0
        jacobian, differences, rows, columns = jacobians(fmu, block)
        assert jacobian.shape == differences.shape and jacobian.shape[1] == len(columns)
        assert len(columns) == fmu.n + len(INPUTS[block])
        assert jacobian_error(jacobian, differences) <= JACOBIAN_FD
        assert np.count_nonzero(jacobian) > len(columns) // 2
        if version == 2:
            declared = declared_pairs(fmu.description)
            for i, j in zip(*np.nonzero(jacobian)):
                assert (rows[i], columns[j]) in declared, (rows[i], columns[j])


def declared_pairs(description: Any) -> set[tuple[str, str]]:
    """(unknown, known) of ModelStructure's Outputs and Derivatives (FMI 2 scalar names)."""
    pairs = set()
    for unknown in (*description.outputs, *description.derivatives):
        for known in unknown.dependencies or ():
            pairs.add((unknown.variable.name, known.name))
    return pairs


# ======================================================================================
# Checks and the state machine
# ======================================================================================
@pytest.mark.parametrize("version", VERSIONS)
def test_model_exchange_checks_parameters_like_co_simulation(compiled_dirs: dict[int, Path], tmp_path: Path,
                                                              version: int) -> None:
    with me_instance(compiled_dirs, version, "CdfObserver", tmp_path) as fmu:
        assert fmu.initialise({"alpha": 0.5}) == 3  # Error
        assert any("CdfObserverC: invalid parameters: alpha must be a finite number >= 1 (Section 3), got 0.5" in m
                   for m in fmu.log), fmu.log


@pytest.mark.parametrize("version", VERSIONS)
def test_model_exchange_state_machine(compiled_dirs: dict[int, Path], tmp_path: Path, version: int) -> None:
    with me_instance(compiled_dirs, version, "Manipulator", tmp_path) as fmu:
        assert fmu.initialise({}) == 0
        x = (ctypes.c_double * fmu.n)()
        status = fmu.raw(f"fmi{version}SetContinuousStates", x, ctypes.c_size_t(fmu.n))
        assert status == 3 and fmu.log[-1].endswith(
            f"fmi{version}SetContinuousStates: illegal call in state EventMode")
    with me_instance(compiled_dirs, version, "Manipulator", tmp_path) as fmu:
        assert fmu.initialise({}) == 0
        fmu.start_continuous_time()
        assert np.array_equal(fmu.states()[:4], [0.5, -0.2, 1.0, -1.0])  # y0, y_dot0, mu0
        getter = f"fmi{version}GetDerivatives" if version == 2 else "fmi3GetContinuousStateDerivatives"
        status = fmu.raw(getter, (ctypes.c_double * 3)(), ctypes.c_size_t(3))
        assert status == 3 and fmu.log[-1].endswith(f"{getter}: the FMU has 6 continuous states, got 3")


@pytest.mark.parametrize("version", VERSIONS)
@pytest.mark.parametrize("block", BLOCKS)
def test_initial_states_and_derivatives_in_initialization_mode(compiled_dirs: dict[int, Path], tmp_path: Path,
                                                               version: int, block: str) -> None:
    """The states and derivatives are initial unknowns: got in InitializationMode they are the
    ones the instance starts from after it."""
    seen: dict[str, np.ndarray] = {}

    def look(fmu: MeInstance) -> None:
        fmu.set(INPUTS[block])
        seen["states"], seen["derivatives"] = fmu.states(), fmu.derivatives()

    with me_instance(compiled_dirs, version, block, tmp_path) as fmu:
        assert fmu.initialise({}, look) == 0
        fmu.start_continuous_time()
        assert np.array_equal(seen["states"], fmu.states())
        assert np.allclose(seen["derivatives"], fmu.derivatives(), rtol=1e-15, atol=0)
        if block != "FasController":  # the reference filter starts at rest, with y_d'' = A sin 0 = 0
            assert np.any(seen["derivatives"] != 0.0)


@pytest.mark.parametrize("version", VERSIONS)
def test_co_simulation_still_refuses_directional_derivatives(compiled_dirs: dict[int, Path], version: int) -> None:
    fmu = fmu_of(compiled_dirs, version, "Manipulator")
    with zipfile.ZipFile(fmu) as archive:
        xml = archive.read("modelDescription.xml").decode()
    co_simulation = re.search(r"<CoSimulation[^>]*>", xml).group()
    model_exchange = re.search(r"<ModelExchange[^>]*>", xml).group()
    flag = "providesDirectionalDerivative" + ("s" if version == 3 else "")
    # FMI 2 says false; FMI 3 leaves it out (false by default)
    assert (f'{flag}="false"' in co_simulation) == (version == 2) and f'{flag}="true"' not in co_simulation
    assert f'{flag}="true"' in model_exchange


@pytest.mark.parametrize("version", VERSIONS)
@pytest.mark.parametrize("block", BLOCKS)
def test_the_masters_schedule_sees_the_twins_dependencies(compiled_dirs: dict[int, Path],
                                                          python_dirs: dict[int, Path], version: int,
                                                          block: str) -> None:
    """The Model Exchange dependencies add continuous states to the outputs and one input, the
    observer's y_dot_hat = z2_hat - (sigma/a) y (docs/paper-notes.md C7), which fascdf's
    <CoSimulationDependencies> annotation takes back for the Co-Simulation side: so a
    Co-Simulation master orders and holds the compiled blocks as it does their twins, and the
    continuous mode (their Model Exchange side) sees the feedthrough; the locals' initial
    dependencies do not order components."""
    from fascdf.fmi.loader import read_interface
    from fascdf.fmi.model import model_exchange_side

    compiled = read_interface(fmu_of(compiled_dirs, version, block), "test", block)
    twin = read_interface(python_dirs[version] / f"{block}.fmu", "test", block)
    assert compiled.output_dependencies == twin.output_dependencies
    expected = dict(twin.output_dependencies)
    if block == "CdfObserver":
        assert expected["y_dot_hat"] == ()
        expected["y_dot_hat"] = ("y",)
    assert model_exchange_side(compiled).output_dependencies == expected
    assert compiled.initial_dependencies == {n: d for n, d in twin.initial_dependencies.items()
                                             if twin.variables[n].causality == "output"}
