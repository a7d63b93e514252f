"""The three FMUs (Manipulator, CdfObserver, FasController) as an importer sees them.

Importers: fmpy (validation, model description, low-level FMI 2 calls, simulate_fmu)
and libcosimpy (libcosim's own fixed-step master).

Process isolation. pythonfmu runs every FMU inside the importer's Python interpreter.
Whenever a Python exception escapes a slave callback, pythonfmu 0.7.0 returns fmi2Fatal
and its clean-up later drops the references of the Python slave a second time (at
fmi2FreeInstance), which can corrupt the interpreter's heap (seen here as segfaults and
"corrupted double-linked list" aborts a few FMU calls later). libcosim, for its part,
aborts the whole process on fmi2Fatal. So every test that makes an FMU fail, and every
libcosimpy run, happens in a subprocess; the pytest process only runs FMUs that succeed.
"""
from __future__ import annotations

import itertools
import json
import math
import os
import re
import subprocess
import sys
import textwrap
import zipfile
from collections import defaultdict
from ctypes import byref
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from fmpy import calloc, extract, free, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)
from fmpy.logging import addLoggerProxy
from fmpy.validation import validate_fmu

# The pure numerical cores, imported from the working tree before any FMU is loaded.
from controller_fmu.fas_controller import FasControlLaw as CoreController
from controller_fmu.fas_controller import Reference
from fascdf_common.manipulator import ManipulatorParameters
from observer_fmu.cdf_observer import ManipulatorObserver, design_observer
from plant_fmu.manipulator import BoundedDisturbance, ManipulatorPlant

PROJECT_ROOT = Path(__file__).resolve().parent.parent
FMU_NAMES = ("Manipulator", "CdfObserver", "FasController")
PACKAGE_OF = {"Manipulator": "plant_fmu", "CdfObserver": "observer_fmu", "FasController": "controller_fmu"}
SUBPROCESS_TIMEOUT = 180

FMI_OK, FMI_WARNING, FMI_DISCARD, FMI_ERROR, FMI_FATAL = range(5)

PAPER_W = [[0.0, 1.0], [-1.0, 0.0]]
PAPER_S = [0.0, 1.0]
#: An observable q = 3 exosystem: a sinusoid (W block [[0, 1], [-1, 0]]) plus a decaying mode.
Q3_W = [[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, -1.0]]
Q3_S = [0.0, 1.0, 1.0]


def matrix_values(base: str, matrix: list[list[float]], size: int = 4) -> dict[str, float]:
    """FMI start values for the leading block of a size x size parameter array (rest 0)."""
    values = {f"{base}[{i},{j}]": 0.0 for i in range(1, size + 1) for j in range(1, size + 1)}
    for i, row in enumerate(matrix, start=1):
        for j, v in enumerate(row, start=1):
            values[f"{base}[{i},{j}]"] = float(v)
    return values


def vector_values(base: str, vector: list[float], size: int = 4) -> dict[str, float]:
    values = {f"{base}[{j}]": 0.0 for j in range(1, size + 1)}
    for j, v in enumerate(vector, start=1):
        values[f"{base}[{j}]"] = float(v)
    return values


Q3_PARAMETERS: dict[str, Any] = {"q": 3, **matrix_values("W", Q3_W), **vector_values("S", Q3_S)}


# --------------------------------------------------------------------------------------
# fmpy in this process: messages kept per instance name.
# fmpy's native logger proxy (fmpy.logging.addLoggerProxy) formats the variadic message and
# forwards it to ONE process-wide Python callback: the one registered last. Other code in
# the session (fascdf.fmi) registers its own, so every Instance re-registers ours with a
# fresh callback struct, and our dispatcher routes by the instanceName argument.
# --------------------------------------------------------------------------------------
_MESSAGES: dict[str, list[tuple[int, str, str]]] = defaultdict(list)


def _dispatch_log(env: Any, instance: bytes, status: int, category: bytes, message: bytes) -> None:
    name = instance.decode("utf-8", "replace") if instance else ""
    _MESSAGES[name].append((int(status), (category or b"").decode("utf-8", "replace"),
                            (message or b"").decode("utf-8", "replace")))


_LOGGER = fmi2CallbackLoggerTYPE(_dispatch_log)
_ALLOCATE = fmi2CallbackAllocateMemoryTYPE(calloc)
_FREE = fmi2CallbackFreeMemoryTYPE(free)
_KEEP_ALIVE: list[Any] = []  # callback structs may be used by the FMU until the process ends
_INSTANCE_COUNTER = itertools.count(1)


def _fresh_callbacks() -> fmi2CallbackFunctions:
    callbacks = fmi2CallbackFunctions()
    callbacks.logger = _LOGGER
    callbacks.allocateMemory = _ALLOCATE
    callbacks.freeMemory = _FREE
    addLoggerProxy(byref(callbacks))  # makes _dispatch_log the process-wide target again
    _KEEP_ALIVE.append(callbacks)
    return callbacks


class Instance:
    """One fmpy low-level FMI 2 Co-Simulation instance (FMU2Slave) with captured log."""

    def __init__(self, md: Any, unzipdir: str) -> None:
        self.md = md
        self.name = f"{md.modelName}_{next(_INSTANCE_COUNTER)}"
        self.variables = {v.name: v for v in md.modelVariables}
        self.fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzipdir,
                             modelIdentifier=md.coSimulation.modelIdentifier, instanceName=self.name)
        self.fmu.instantiate(callbacks=_fresh_callbacks(), loggingOn=True)
        self.initialised = False

    @property
    def messages(self) -> list[tuple[int, str, str]]:
        return _MESSAGES[self.name]

    def set(self, values: dict[str, Any]) -> None:
        for name, value in values.items():
            variable = self.variables[name]
            if variable.type == "Real":
                self.fmu.setReal([variable.valueReference], [float(value)])
            elif variable.type == "Integer":
                self.fmu.setInteger([variable.valueReference], [int(value)])
            elif variable.type == "String":
                self.fmu.setString([variable.valueReference], [str(value)])
            else:  # pragma: no cover - the blocks have no other types
                raise TypeError(f"{name}: type {variable.type}")

    def get(self, *names: str) -> list[float]:
        return self.fmu.getReal([self.variables[n].valueReference for n in names])

    def initialise(self, parameters: dict[str, Any] | None = None, start_time: float = 0.0) -> None:
        self.fmu.setupExperiment(startTime=start_time)
        self.fmu.enterInitializationMode()
        self.set(parameters or {})
        self.fmu.exitInitializationMode()
        self.initialised = True

    def close(self) -> None:
        if self.initialised:
            self.fmu.terminate()
        self.fmu.freeInstance()


@pytest.fixture(scope="session")
def model_descriptions(fmu_paths: dict[str, Path]) -> dict[str, Any]:
    return {name: read_model_description(str(path)) for name, path in fmu_paths.items()}


@pytest.fixture(scope="session")
def unzipped(fmu_paths: dict[str, Path], tmp_path_factory: pytest.TempPathFactory) -> dict[str, str]:
    """Each FMU extracted once for the in-process fmpy tests."""
    root = tmp_path_factory.mktemp("unzipped")
    return {name: str(extract(str(path), unzipdir=root / name)) for name, path in fmu_paths.items()}


@pytest.fixture
def open_instance(model_descriptions: dict[str, Any], unzipped: dict[str, str]):
    """Factory: instance = open_instance("Manipulator"); all are freed at teardown."""
    created: list[Instance] = []

    def factory(name: str) -> Instance:
        instance = Instance(model_descriptions[name], unzipped[name])
        created.append(instance)
        return instance

    yield factory
    for instance in reversed(created):
        instance.close()


# --------------------------------------------------------------------------------------
# Reference results from the pure cores
# --------------------------------------------------------------------------------------
def core_plant_trajectory(h: float, n: int, u: float = 0.0) -> list[tuple[float, float, float, float]]:
    """(y, y_dot, d1, d2) after each of n steps of length h with u held, as the FMU publishes."""
    plant = ManipulatorPlant()
    out = []
    for k in range(n):
        plant.advance(k * h, h, u)
        out.append((plant.y, plant.y_dot, plant.d1, plant.d2_at(plant.time)))
    return out


def observer_signal(k: int, h: float) -> tuple[float, float]:
    """A smooth test input (y, u) for the observer at step k."""
    t = k * h
    return 0.3 * math.sin(2.0 * t) + 0.1, 0.05 * math.cos(3.0 * t)


def core_observer_run(h: float, n: int, alpha: float = 2.0, W=PAPER_W, S=PAPER_S,
                      signal=observer_signal) -> ManipulatorObserver:
    core = ManipulatorObserver(ManipulatorParameters(), W, S, h, alpha=alpha, input_hold="extrapolate")
    core.reset(signal(0, h)[0])
    for k in range(n):
        core.step(*signal(k, h))
    return core


def assert_close(actual: float, expected: float, tol: float, what: str) -> None:
    assert math.isfinite(actual), f"{what}: {actual} is not finite"
    assert abs(actual - expected) <= tol, f"{what}: {actual!r} != {expected!r} (|diff| = {abs(actual - expected):.3g})"


# ======================================================================================
# 1. fmpy validation
# ======================================================================================
@pytest.mark.parametrize("name", FMU_NAMES)
def test_validate_fmu_reports_no_problem(fmu_paths: dict[str, Path], name: str) -> None:
    assert validate_fmu(str(fmu_paths[name])) == []


# ======================================================================================
# 2. modelDescription.xml: interface, units, ModelStructure, DefaultExperiment
# ======================================================================================
INTERFACE: dict[str, dict[str, str]] = {  # name -> causality, the interface contract
    "Manipulator": {
        "u": "input", "y": "output", "y_dot": "output", "d1": "output", "d2": "output",
        **{p: "parameter" for p in ("a", "sigma", "M", "g", "l", "y0", "y_dot0", "q", "W[1,2]", "S[2]",
                                    "mu0[1]", "d2_shape", "d2_amplitude", "d2_frequency")},
    },
    "CdfObserver": {
        "y": "input", "u": "input",
        **{o: "output" for o in ("z1_hat", "z2_hat", "mu_hat[1]", "d1_hat", "y_dot_hat")},
        **{p: "parameter" for p in ("alpha", "a", "sigma", "M", "g", "l", "q")},
        **{f"W[{i},{j}]": "parameter" for i in range(1, 5) for j in range(1, 5)},
        **{f"S[{j}]": "parameter" for j in range(1, 5)},
        **{f"L[{k}]": "calculatedParameter" for k in range(1, 7)},
    },
    "FasController": {
        "y": "input", "z2_hat": "input", "d1_hat": "input",
        **{o: "output" for o in ("u", "beta", "y_d", "y_d_dot", "y_d_ddot")},
        **{p: "parameter" for p in ("r", "a", "sigma", "M", "g", "l", "ref_amplitude", "ref_omega")},
    },
}

UNITS: dict[str, dict[str, str]] = {  # the interface table's units
    "Manipulator": {"u": "N.m", "y": "rad", "y_dot": "rad/s", "d1": "rad/s2", "d2": "rad/s2"},
    "CdfObserver": {"y": "rad", "u": "N.m", "z1_hat": "rad", "z2_hat": "rad/s", "d1_hat": "rad/s2",
                    "y_dot_hat": "rad/s"},
    "FasController": {"y": "rad", "z2_hat": "rad/s", "d1_hat": "rad/s2", "u": "N.m", "beta": "rad",
                      "y_d": "rad", "y_d_dot": "rad/s", "y_d_ddot": "rad/s2"},
}

#: Outputs (step mode) -> the inputs they depend on at the same communication point.
OUTPUT_DEPENDENCIES: dict[str, dict[str, set[str]]] = {
    "Manipulator": {"y": set(), "y_dot": set(), "d1": set(), "d2": set()},
    "CdfObserver": {**{f"mu_hat[{j}]": set() for j in range(1, 5)},
                    "z1_hat": set(), "z2_hat": set(), "d1_hat": set(), "y_dot_hat": set()},
    "FasController": {"u": {"y", "z2_hat", "d1_hat"}, "beta": {"y"}, "y_d": set(), "y_d_dot": set(),
                      "y_d_ddot": set()},
}
#: InitialUnknowns -> the inputs they depend on in initialisation mode (where different).
INITIAL_INPUT_DEPENDENCIES = {name: dict(deps) for name, deps in OUTPUT_DEPENDENCIES.items()}
INITIAL_INPUT_DEPENDENCIES["CdfObserver"]["y_dot_hat"] = {"y"}


@pytest.mark.parametrize("name", FMU_NAMES)
def test_interface_variables_exist_with_causality(model_descriptions: dict[str, Any], name: str) -> None:
    md = model_descriptions[name]
    assert md.modelName == name and md.coSimulation.modelIdentifier == name
    variables = {v.name: v for v in md.modelVariables}
    missing = sorted(set(INTERFACE[name]) - set(variables))
    assert not missing, f"{name} lacks {missing}"
    wrong = {n: variables[n].causality for n, c in INTERFACE[name].items() if variables[n].causality != c}
    assert not wrong, f"{name}: unexpected causality {wrong}"
    # no variable is an input or output that the contract does not list
    for v in md.modelVariables:
        if v.causality in ("input", "output") and not v.name.startswith("mu_hat["):
            assert INTERFACE[name].get(v.name) == v.causality, f"{name}: unlisted {v.causality} {v.name}"
    if "q" in variables:
        assert variables["q"].type == "Integer"
    if "d2_shape" in variables:
        assert variables["d2_shape"].type == "String" and variables["d2_shape"].start == "triangle"


@pytest.mark.parametrize("name", FMU_NAMES)
def test_interface_units(model_descriptions: dict[str, Any], name: str) -> None:
    md = model_descriptions[name]
    variables = {v.name: v for v in md.modelVariables}
    defined = {u.name for u in md.unitDefinitions}
    for variable_name, unit in UNITS[name].items():
        assert variables[variable_name].unit == unit, f"{name}.{variable_name}"
    for v in md.modelVariables:
        if v.unit is not None:
            assert v.unit in defined, f"{name}.{v.name}: unit {v.unit} not in UnitDefinitions"
    for v in md.modelVariables:
        if v.causality == "output" and v.type == "Real" and not v.name.startswith("mu_hat["):
            assert v.unit, f"{name}: output {v.name} has no unit"


@pytest.mark.parametrize("name", FMU_NAMES)
def test_default_experiment(model_descriptions: dict[str, Any], name: str) -> None:
    experiment = model_descriptions[name].defaultExperiment
    assert experiment is not None
    assert float(experiment.startTime) == 0.0
    assert float(experiment.stopTime) == 30.0
    assert float(experiment.stepSize) == 1e-4


def _dependency_table(unknowns: list[Any]) -> dict[str, list[str] | None]:
    return {u.variable.name: (None if u.dependencies is None else [d.name for d in u.dependencies])
            for u in unknowns}


@pytest.mark.parametrize("name", FMU_NAMES)
def test_outputs_declare_true_dependencies(model_descriptions: dict[str, Any], name: str) -> None:
    """Every output is listed once, with a declared (possibly empty) dependency list."""
    md = model_descriptions[name]
    table = _dependency_table(md.outputs)
    outputs = [v.name for v in md.modelVariables if v.causality == "output"]
    assert list(table) == outputs  # complete and in ModelVariables order
    for output, expected in OUTPUT_DEPENDENCIES[name].items():
        declared = table[output]
        assert declared is not None, f"{name}.{output}: dependencies attribute missing (= depends on all)"
        assert set(declared) == expected and len(declared) == len(expected), f"{name}.{output}: {declared}"


def test_plant_outputs_have_no_direct_feedthrough(model_descriptions: dict[str, Any]) -> None:
    table = _dependency_table(model_descriptions["Manipulator"].outputs)
    for output in ("y", "y_dot", "d1", "d2"):
        assert table[output] == [], output


def test_observer_outputs_have_no_direct_feedthrough(model_descriptions: dict[str, Any]) -> None:
    md = model_descriptions["CdfObserver"]
    assert all(deps == [] for deps in _dependency_table(md.outputs).values())
    initial = _dependency_table(md.initialUnknowns)
    assert "y" in initial["y_dot_hat"]  # y'_hat(0) = z2_hat(0) - (sigma/a) y(0)


def test_controller_dependencies(model_descriptions: dict[str, Any]) -> None:
    md = model_descriptions["FasController"]
    table = _dependency_table(md.outputs)
    assert table["u"] == ["y", "z2_hat", "d1_hat"]
    assert table["beta"] == ["y"]
    assert table["y_d"] == table["y_d_dot"] == table["y_d_ddot"] == []


@pytest.mark.parametrize("name", FMU_NAMES)
def test_initial_unknowns_input_dependencies(model_descriptions: dict[str, Any], name: str) -> None:
    """InitialUnknowns: every output and calculatedParameter, with the right *input* dependencies."""
    md = model_descriptions[name]
    inputs = {v.name for v in md.modelVariables if v.causality == "input"}
    table = _dependency_table(md.initialUnknowns)
    expected_unknowns = [v.name for v in md.modelVariables if v.causality in ("output", "calculatedParameter")]
    assert list(table) == expected_unknowns
    for unknown, expected in INITIAL_INPUT_DEPENDENCIES[name].items():
        assert table[unknown] is not None
        assert set(table[unknown]) & inputs == expected, f"{name}.{unknown}: {table[unknown]}"


def _raw_unknowns(fmu_path: Path, section: str) -> dict[int, str | None]:
    from xml.etree import ElementTree

    with zipfile.ZipFile(fmu_path) as archive:
        root = ElementTree.fromstring(archive.read("modelDescription.xml"))
    return {int(u.get("index")): u.get("dependencies") for u in root.find(f"ModelStructure/{section}")}


@pytest.mark.parametrize("name", FMU_NAMES)
def test_dependencies_attribute_is_written_explicitly(fmu_paths: dict[str, Path], name: str) -> None:
    """An absent `dependencies` attribute would mean "depends on every known"."""
    for section in ("Outputs", "InitialUnknowns"):
        raw = _raw_unknowns(fmu_paths[name], section)
        assert raw and all(deps is not None for deps in raw.values()), (section, raw)


# In initialisation mode y = y0, d1 = S mu0, L = L(alpha, W, S, q) and u = u(r, a, sigma, ...):
# InitialUnknowns must list those parameters (the knowns there include initial=exact ones).
@pytest.mark.parametrize("name, unknown, parameter", [
    ("Manipulator", "y", "y0"),
    ("Manipulator", "d1", "mu0[2]"),
    ("CdfObserver", "L[1]", "alpha"),
    ("FasController", "u", "r"),
])
def test_initial_unknowns_list_parameter_dependencies(model_descriptions: dict[str, Any], name: str,
                                                      unknown: str, parameter: str) -> None:
    table = _dependency_table(model_descriptions[name].initialUnknowns)
    assert parameter in (table[unknown] or []), f"{name}.{unknown} InitialUnknown dependencies: {table[unknown]}"


# ======================================================================================
# 3. Stepping through fmpy's low-level API, compared with the pure cores
# ======================================================================================
def test_plant_matches_core_plant(open_instance) -> None:
    h, n = 1e-3, 1000
    plant = open_instance("Manipulator")
    plant.initialise()
    assert plant.get("y", "y_dot", "d1", "d2") == [0.5, -0.2, -1.0, 0.0]
    plant.set({"u": 0.0})
    expected = core_plant_trajectory(h, n)
    for k in range(n):
        plant.fmu.doStep(k * h, h)
        actual = plant.get("y", "y_dot", "d1", "d2")
        for what, a, e in zip(("y", "y_dot", "d1", "d2"), actual, expected[k], strict=True):
            assert_close(a, e, 1e-12, f"{what} at step {k + 1}")
    assert plant.messages == []


def test_plant_nonzero_input_and_start_time_match_core(open_instance) -> None:
    """u is held over the step and the time axis follows setupExperiment's start time."""
    h, n, t0 = 2e-3, 250, 1.25
    plant = open_instance("Manipulator")
    plant.initialise({"y0": 0.1, "y_dot0": 0.3, "d2_shape": "sine"}, start_time=t0)
    core = ManipulatorPlant(y0=0.1, y_dot0=0.3, d2=BoundedDisturbance("sine"), start_time=t0)
    for k in range(n):
        u = 0.2 * math.sin(k * h)
        plant.set({"u": u})
        plant.fmu.doStep(t0 + k * h, h)
        core.advance(t0 + k * h, h, u)
    y, y_dot, d1, d2 = plant.get("y", "y_dot", "d1", "d2")
    assert_close(y, core.y, 1e-12, "y")
    assert_close(y_dot, core.y_dot, 1e-12, "y_dot")
    assert_close(d1, core.d1, 1e-12, "d1")
    assert_close(d2, core.d2_at(t0 + n * h), 1e-12, "d2")


GAINS = [f"L[{k}]" for k in range(1, 7)]


@pytest.mark.parametrize("alpha, expected", [
    (2.0, [8.0, 23.0, 7.0, 24.0, 0.0, 0.0]),
    (1.5, [6.0, 12.5, 7.4375, 7.5, 0.0, 0.0]),
])
def test_observer_gain_after_initialisation(open_instance, alpha: float, expected: list[float]) -> None:
    observer = open_instance("CdfObserver")
    observer.initialise({"alpha": alpha})
    assert observer.get(*GAINS) == pytest.approx(expected, abs=1e-9)
    assert observer.get(*GAINS)[4:] == [0.0, 0.0]


def test_observer_q3_gain(open_instance) -> None:
    observer = open_instance("CdfObserver")
    observer.initialise(Q3_PARAMETERS)
    gains = observer.get(*GAINS)
    assert all(abs(g) > 1e-9 for g in gains[:5]), gains
    assert gains[5] == 0.0
    design = design_observer(2, Q3_W, Q3_S, alpha=2.0)
    assert gains[:5] == pytest.approx(list(design.L), abs=1e-9)
    # every eigenvalue of F - L C at -alpha
    eigenvalues = np.linalg.eigvals(design.F - np.outer(gains[:5], design.C[0]))
    assert np.allclose(eigenvalues.real, -2.0, atol=1e-2) and np.allclose(eigenvalues.imag, 0.0, atol=1e-2)
    # it also steps, with mu_hat[3] live and mu_hat[4] unused
    h = 1e-3
    for k in range(200):
        y, u = observer_signal(k, h)
        observer.set({"y": y, "u": u})
        observer.fmu.doStep(k * h, h)
    core = core_observer_run(h, 200, W=Q3_W, S=Q3_S)
    z = observer.get("z1_hat", "z2_hat", "mu_hat[1]", "mu_hat[2]", "mu_hat[3]", "mu_hat[4]", "d1_hat")
    assert z[:5] == pytest.approx(core.state, abs=1e-12)
    assert z[5] == 0.0
    assert_close(z[6], core.d1_hat, 1e-12, "d1_hat")


def test_observer_matches_core_observer(open_instance) -> None:
    h, n = 1e-3, 1000
    observer = open_instance("CdfObserver")
    observer.initialise()
    y0 = observer_signal(0, h)[0]
    observer.set({"y": y0})  # outside initialisation mode: y_dot_hat follows at the first step
    for k in range(n):
        y, u = observer_signal(k, h)
        observer.set({"y": y, "u": u})
        observer.fmu.doStep(k * h, h)
    core = core_observer_run(h, n)
    names = ("z1_hat", "z2_hat", "mu_hat[1]", "mu_hat[2]", "d1_hat", "y_dot_hat")
    actual = dict(zip(names, observer.get(*names), strict=True))
    expected = dict(zip(names, [*core.state, core.d1_hat, core.y_dot_hat], strict=True))
    for name in names:
        assert_close(actual[name], expected[name], 1e-12, name)


def test_observer_initial_velocity_estimate_follows_y(open_instance) -> None:
    """In initialisation mode y_dot_hat = -(sigma/a) y (its declared dependency on y)."""
    observer = open_instance("CdfObserver")
    observer.fmu.setupExperiment(startTime=0.0)
    observer.fmu.enterInitializationMode()
    observer.set({"y": 0.5})
    assert_close(observer.get("y_dot_hat")[0], -0.12 / 0.03 * 0.5, 1e-12, "y_dot_hat in init mode")
    observer.fmu.exitInitializationMode()
    observer.initialised = True
    assert_close(observer.get("y_dot_hat")[0], -2.0, 1e-12, "y_dot_hat after init")


def test_controller_matches_core_controller(open_instance) -> None:
    h, n = 1e-3, 500
    controller = open_instance("FasController")
    controller.fmu.setupExperiment(startTime=0.0)
    controller.fmu.enterInitializationMode()
    controller.set({"r": 10.0, "y": 0.4, "z2_hat": 0.2, "d1_hat": -0.3})
    core = CoreController(r=10.0)
    out0 = core.control(0.0, 0.4, 0.2, -0.3)
    # get-after-set in initialisation mode: u(0) follows the inputs (u depends on y, z2_hat, d1_hat)
    assert controller.get("u", "beta") == pytest.approx([out0.u, out0.beta], abs=1e-12)
    controller.fmu.exitInitializationMode()
    controller.initialised = True
    for k in range(n):
        y, z2, d1 = 0.4 * math.cos(k * h), 0.2 + k * h, -0.3 * math.sin(k * h)
        controller.set({"y": y, "z2_hat": z2, "d1_hat": d1})
        controller.fmu.doStep(k * h, h)
        if k % 50 == 0 or k == n - 1:
            expected = core.control((k + 1) * h, y, z2, d1)
            actual = controller.get("u", "beta", "y_d", "y_d_dot", "y_d_ddot")
            assert actual == pytest.approx([expected.u, expected.beta, expected.y_d, expected.y_d_dot,
                                            expected.y_d_ddot], abs=1e-12), k


@pytest.mark.parametrize("name, inputs, text", [
    ("Manipulator", {"u": float("nan")}, "input u is non-finite (nan)"),
    ("CdfObserver", {"y": float("nan")}, "input y is non-finite (nan)"),
    ("FasController", {"y": float("nan")}, "input y is non-finite (nan)"),
])
def test_non_finite_step_is_discarded_with_message(open_instance, name: str, inputs: dict[str, float],
                                                   text: str) -> None:
    """do_step returns False (no Python exception, so safe in this process): fmi2Discard and a logged error."""
    instance = open_instance(name)
    instance.initialise()
    instance.fmu.doStep(0.0, 1e-3)
    instance.set(inputs)
    with pytest.raises(FMICallException) as failure:
        instance.fmu.doStep(1e-3, 1e-3)
    assert failure.value.function == "fmi2DoStep" and failure.value.status == FMI_DISCARD
    # the input is refused before it reaches the numerics (t is the start of the refused step)
    assert [(s, m) for s, _, m in instance.messages] == [(FMI_ERROR, f"{name}: {text} at t = 0.001")]


# Outputs and calculated parameters read in initialisation mode follow values set before
# fmi2EnterInitializationMode (allowed for parameters), or the start values.
@pytest.mark.parametrize("case", ["plant_y_after_y0_set_before_init", "plant_d1_with_defaults",
                                  "observer_gain_in_init_mode"])
def test_initialisation_mode_values_follow_parameters(open_instance, case: str) -> None:
    if case.startswith("plant"):
        instance = open_instance("Manipulator")
        instance.fmu.setupExperiment(startTime=0.0)
        if case == "plant_y_after_y0_set_before_init":
            instance.set({"y0": 1.0})
            expected_name, expected = "y", 1.0
        else:
            expected_name, expected = "d1", -1.0  # S mu0 = [0, 1] . [1, -1]
        instance.fmu.enterInitializationMode()
    else:
        instance = open_instance("CdfObserver")
        instance.fmu.setupExperiment(startTime=0.0)
        instance.fmu.enterInitializationMode()
        instance.set({"alpha": 1.5})
        expected_name, expected = "L[1]", 6.0
    value = instance.get(expected_name)[0]
    instance.fmu.exitInitializationMode()
    instance.initialised = True
    assert instance.get(expected_name)[0] == pytest.approx(expected)  # correct after exit ...
    assert value == pytest.approx(expected), f"{case}: {expected_name} = {value} in initialisation mode"


# ======================================================================================
# 5. Module uniqueness: three FMUs in one process, each running its own code
# ======================================================================================
def _resources(fmu_path: Path) -> dict[str, bytes]:
    with zipfile.ZipFile(fmu_path) as archive:
        return {n[len("resources/"):]: archive.read(n) for n in archive.namelist() if n.startswith("resources/")}


def test_bundled_modules_are_unique(fmu_paths: dict[str, Path]) -> None:
    resources = {name: _resources(path) for name, path in fmu_paths.items()}
    slave_modules = {name: res["slavemodule.txt"].decode().strip() for name, res in resources.items()}
    assert len(set(slave_modules.values())) == 3, slave_modules
    for name, module in slave_modules.items():
        assert f"{module}.py" in resources[name], (name, module)
    packages = {name: {p.split("/")[0] for p in res if "/" in p} - {"fascdf_common", "pythonfmu"}
                for name, res in resources.items()}
    assert packages == {name: {PACKAGE_OF[name]} for name in FMU_NAMES}
    # the shared package has the same name in every FMU, so it must be byte-identical
    common = [{p: d for p, d in res.items() if p.startswith("fascdf_common/")} for res in resources.values()]
    assert common[0] and common[0] == common[1] == common[2]
    # ... and equal to the working tree (the FMUs were built from it)
    for path, data in common[0].items():
        assert (PROJECT_ROOT / path).read_bytes() == data, path
    for name, res in resources.items():
        for path, data in res.items():
            if path.startswith(PACKAGE_OF[name] + "/"):
                assert (PROJECT_ROOT / path).read_bytes() == data, path


def test_three_fmus_in_one_process_run_their_own_code(open_instance, fmu_paths: dict[str, Path]) -> None:
    h, n = 1e-3, 1000
    plant, observer, controller = (open_instance(name) for name in FMU_NAMES)
    for instance in (plant, observer, controller):
        instance.initialise()
    # Each slave module was imported from an extracted FMU's resources folder, one folder per
    # block. (pythonfmu imports by module name, so in a process where an earlier test or
    # fascdf's master already loaded these FMUs, sys.modules holds that extraction's copy.)
    slave_folders = set()
    for name in FMU_NAMES:
        module_name = _resources(fmu_paths[name])["slavemodule.txt"].decode().strip()
        module = sys.modules[module_name]
        file = Path(module.__file__)
        assert file.name == f"{module_name}.py" and file.parent.name == "resources", file
        assert PROJECT_ROOT not in file.parents, file
        assert hasattr(module, name)  # the class pythonfmu instantiated
        package = sys.modules[PACKAGE_OF[name]]
        assert PROJECT_ROOT / PACKAGE_OF[name] / "__init__.py" == Path(package.__file__) or \
            Path(package.__file__).parent.parent == file.parent, package.__file__
        slave_folders.add(file.parent)
    assert len(slave_folders) == 3
    plant.set({"u": 0.0})
    controller.set({"y": 0.2, "z2_hat": 0.1, "d1_hat": -0.5})
    for k in range(n):  # interleaved, independent inputs
        plant.fmu.doStep(k * h, h)
        y, u = observer_signal(k, h)
        observer.set({"y": y, "u": u})
        observer.fmu.doStep(k * h, h)
        controller.fmu.doStep(k * h, h)
    y_core = core_plant_trajectory(h, n)[-1]
    assert plant.get("y", "y_dot", "d1", "d2") == pytest.approx(list(y_core), abs=1e-12)
    core = core_observer_run(h, n)
    assert observer.get("z1_hat", "z2_hat", "mu_hat[1]", "mu_hat[2]") == pytest.approx(core.state, abs=1e-12)
    assert observer.get(*GAINS) == [8.0, 23.0, 7.0, 24.0, 0.0, 0.0]
    y_d = Reference()(1.0)
    assert controller.get("y_d", "y_d_dot", "y_d_ddot") == pytest.approx(list(y_d), abs=1e-12)
    expected = CoreController().control(1.0, 0.2, 0.1, -0.5)
    assert controller.get("u", "beta") == pytest.approx([expected.u, expected.beta], abs=1e-12)
    for instance in (plant, observer, controller):
        assert all(status < FMI_ERROR for status, _, _ in instance.messages), instance.messages


# ======================================================================================
# Subprocess helpers
# ======================================================================================
def run_python(script: Path, *args: str, cwd: Path, env: dict[str, str] | None = None,
               flags: tuple[str, ...] = ()) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, *flags, str(script), *args], cwd=cwd, env=env, capture_output=True,
                          text=True, timeout=SUBPROCESS_TIMEOUT)


def parse_result(completed: subprocess.CompletedProcess) -> Any:
    lines = [line for line in completed.stdout.splitlines() if line.startswith("RESULT ")]
    assert completed.returncode == 0 and len(lines) == 1, (
        f"returncode {completed.returncode}\n--- stdout\n{completed.stdout[-4000:]}\n"
        f"--- stderr\n{completed.stderr[-4000:]}")
    return json.loads(lines[0][len("RESULT "):])


def clean_env(home: Path) -> dict[str, str]:
    env = {"PATH": os.environ.get("PATH", "/usr/bin:/bin"), "HOME": str(home), "PYTHONNOUSERSITE": "1",
           "LANG": "C.UTF-8"}
    return env


# ======================================================================================
# 4. Invalid parameters and non-finite signals (each in its own process)
# ======================================================================================
FMPY_CASE_SCRIPT = textwrap.dedent(r'''
    """One FMU instance through fmpy's low-level API; prints RESULT <json>."""
    import json, os, sys
    from ctypes import byref
    from fmpy import calloc, extract, free, read_model_description
    from fmpy.fmi1 import FMICallException
    from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                           fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)
    from fmpy.logging import addLoggerProxy

    spec = json.load(open(sys.argv[1]))
    messages = []

    def logger(env, instance, status, category, message):
        messages.append({"status": int(status), "category": (category or b"").decode(errors="replace"),
                         "message": (message or b"").decode(errors="replace")})

    callbacks = fmi2CallbackFunctions()
    callbacks.logger = fmi2CallbackLoggerTYPE(logger)
    callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    addLoggerProxy(byref(callbacks))

    md = read_model_description(spec["fmu"])
    unzipdir = extract(spec["fmu"], unzipdir=spec["unzipdir"])
    variables = {v.name: v for v in md.modelVariables}
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzipdir, modelIdentifier=md.coSimulation.modelIdentifier,
                    instanceName="case")

    def set_values(values):
        for name, value in values.items():
            v = variables[name]
            if v.type == "Real":
                fmu.setReal([v.valueReference], [float(value)])
            elif v.type == "Integer":
                fmu.setInteger([v.valueReference], [int(value)])
            else:
                fmu.setString([v.valueReference], [str(value)])

    result = {"failed_in": None, "status": None, "completed_steps": 0}
    fmu.instantiate(callbacks=callbacks, loggingOn=True)
    try:
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        set_values(spec.get("parameters", {}))
        fmu.exitInitializationMode()
        set_values(spec.get("inputs", {}))
        h = spec.get("step", 1e-3)
        for k in range(spec.get("steps", 0)):
            fmu.doStep(k * h, h)
            result["completed_steps"] = k + 1
        fmu.terminate()
    except FMICallException as error:
        result["failed_in"], result["status"] = error.function, error.status
    fmu.freeInstance()
    result["messages"] = messages
    print("RESULT " + json.dumps(result), flush=True)
    # Skip interpreter finalisation: pythonfmu 0.7.0's library teardown races with it and
    # sporadically aborts the process after everything above succeeded ("corrupted
    # double-linked list", SIGABRT), even for FMUs that never failed.
    sys.stdout.flush()
    os._exit(0)
''')

INVALID_PARAMETER_CASES: dict[str, tuple[str, dict[str, Any], list[str]]] = {
    # case: (FMU, parameters set in initialisation mode, regexes the error message must match)
    "plant_a_zero": ("Manipulator", {"a": 0.0}, [r"\ba\b[^,]*must be > 0", r"got 0\.0"]),
    "observer_alpha_below_1": ("CdfObserver", {"alpha": 0.5}, [r"\balpha\b", r"0\.5"]),
    "controller_r_below_1": ("FasController", {"r": 0.5}, [r"\br must be", r"0\.5"]),
    "observer_q_too_large": ("CdfObserver", {"q": 5}, [r"\bq must be", r"\b5\b"]),
    "observer_unobservable": ("CdfObserver", {"q": 2, **matrix_values("W", [[-1.0, 0.0], [0.0, -2.0]]),
                                              **vector_values("S", [1.0, 0.0])}, [r"\bH1\b", r"\brank\b"]),
    "plant_d2_shape_unknown": ("Manipulator", {"d2_shape": "sawtooth"}, [r"\bd2_shape\b", r"sawtooth"]),
}

STEP_FAILURE_CASES: dict[str, tuple[str, dict[str, float]]] = {
    "plant_u_nan": ("Manipulator", {"u": float("nan")}),
    "observer_y_nan": ("CdfObserver", {"y": float("nan")}),
    "controller_y_nan": ("FasController", {"y": float("nan")}),
    "plant_u_inf": ("Manipulator", {"u": float("inf")}),
    "observer_y_inf": ("CdfObserver", {"y": float("inf")}),
    "controller_y_inf": ("FasController", {"y": float("inf")}),
}


@pytest.fixture(scope="module")
def fmpy_case_results(fmu_paths: dict[str, Path], tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """Run every failure case (plus valid baselines) in its own process, in parallel."""
    root = tmp_path_factory.mktemp("fmpy_cases")
    script = root / "fmpy_case.py"
    script.write_text(FMPY_CASE_SCRIPT)
    specs: dict[str, dict[str, Any]] = {}
    for case, (fmu, parameters, _) in INVALID_PARAMETER_CASES.items():
        specs[case] = {"fmu": fmu, "parameters": parameters, "steps": 1}
    for case, (fmu, inputs) in STEP_FAILURE_CASES.items():
        specs[case] = {"fmu": fmu, "inputs": inputs, "steps": 3}
    for fmu in FMU_NAMES:
        specs[f"baseline_{fmu}"] = {"fmu": fmu, "steps": 3}
    specs["baseline_observer_q3"] = {"fmu": "CdfObserver", "parameters": Q3_PARAMETERS, "steps": 3}
    results = {}
    cases = list(specs)
    for first in range(0, len(cases), 4):  # a few processes at a time
        processes = {}
        for case in cases[first:first + 4]:
            spec = dict(specs[case], fmu=str(fmu_paths[specs[case]["fmu"]]), unzipdir=str(root / f"unzip_{case}"))
            spec_path = root / f"{case}.json"
            spec_path.write_text(json.dumps(spec))
            processes[case] = subprocess.Popen([sys.executable, str(script), str(spec_path)], cwd=root,
                                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        for case, process in processes.items():
            stdout, stderr = process.communicate(timeout=SUBPROCESS_TIMEOUT)
            results[case] = subprocess.CompletedProcess(process.args, process.returncode, stdout, stderr)
    return results


@pytest.mark.parametrize("fmu", [*FMU_NAMES, "observer_q3"])
def test_failure_harness_baseline_succeeds(fmpy_case_results: dict[str, Any], fmu: str) -> None:
    result = parse_result(fmpy_case_results[f"baseline_{fmu}"])
    assert result["failed_in"] is None and result["completed_steps"] == 3, result
    assert all(m["status"] < FMI_ERROR for m in result["messages"]), result["messages"]


@pytest.mark.parametrize("case", list(INVALID_PARAMETER_CASES))
def test_invalid_parameters_fail_initialisation_with_message(fmpy_case_results: dict[str, Any], case: str) -> None:
    fmu, parameters, patterns = INVALID_PARAMETER_CASES[case]
    result = parse_result(fmpy_case_results[case])
    assert result["failed_in"] == "fmi2ExitInitializationMode", result
    # pythonfmu turns the re-raised ParameterError into fmi2Fatal (the glue's docstring says fmi2Error)
    assert result["status"] in (FMI_ERROR, FMI_FATAL), result
    errors = [m["message"] for m in result["messages"] if m["status"] >= FMI_ERROR]
    naming = [m for m in errors if m.startswith(f"{fmu}: invalid parameters:")
              and all(re.search(p, m) for p in patterns)]
    assert naming, f"no error message matching {patterns}: {errors}"


def _step_failure_params():
    for case in STEP_FAILURE_CASES:
        yield pytest.param(case)


@pytest.mark.parametrize("case", list(_step_failure_params()))
def test_non_finite_signal_is_reported_not_fatal(fmpy_case_results: dict[str, Any], case: str) -> None:
    fmu, _ = STEP_FAILURE_CASES[case]
    result = parse_result(fmpy_case_results[case])
    assert result["failed_in"] == "fmi2DoStep" and result["completed_steps"] == 0, result
    # doStep returning False: pythonfmu reports fmi2Discard; a clear message says why
    assert result["status"] in (FMI_DISCARD, FMI_ERROR), result
    assert any(m["status"] >= FMI_ERROR and m["message"].startswith(f"{fmu}: ") and "non-finite" in m["message"]
               for m in result["messages"]), result["messages"]


# ======================================================================================
# 6. Self-contained: the FMUs run in a process that cannot import the project
# ======================================================================================
SELF_CONTAINED_SCRIPT = textwrap.dedent(r'''
    import importlib, importlib.util, json, math, os, sys
    project_root = sys.argv[1]
    fmus = json.loads(sys.argv[2])

    def editable(obj):
        return "__editable__" in (getattr(obj, "__module__", "") or "") or "__editable__" in repr(obj)

    def in_project(entry):  # by path components: /tmp/fresh must not match /tmp/freshvenv
        entry = os.path.abspath(entry or ".")
        return entry == project_root or entry.startswith(project_root.rstrip(os.sep) + os.sep)

    sys.path[:] = [p for p in sys.path if not in_project(p) and "__editable__" not in p]
    sys.meta_path[:] = [f for f in sys.meta_path if not editable(f)]
    sys.path_hooks[:] = [h for h in sys.path_hooks if not editable(h)]
    sys.path_importer_cache.clear()
    importlib.invalidate_caches()
    project_packages = ("fascdf", "fascdf_common", "plant_fmu", "observer_fmu", "controller_fmu",
                        "manipulator_slave", "cdf_observer_slave", "fas_controller_slave")
    loaded_before = [m for m in project_packages if m in sys.modules]
    assert not loaded_before, loaded_before
    for package in project_packages:
        assert importlib.util.find_spec(package) is None, (package, importlib.util.find_spec(package))

    import fmpy
    result = {"runs": {}, "modules": {}}
    outputs = {"Manipulator": ["y", "y_dot", "d1", "d2"],
               "CdfObserver": ["z1_hat", "z2_hat", "d1_hat", "y_dot_hat", "L[1]", "L[4]"],
               "FasController": ["u", "beta", "y_d", "y_d_dot", "y_d_ddot"]}
    for name, path in fmus.items():
        res = fmpy.simulate_fmu(path, stop_time=0.01, step_size=1e-3, output=outputs[name])
        result["runs"][name] = {"time": [float(t) for t in res["time"]],
                                **{o: [float(v) for v in res[o]] for o in outputs[name]}}
    for module in project_packages[1:]:
        m = sys.modules.get(module)
        result["modules"][module] = getattr(m, "__file__", None)
    print("RESULT " + json.dumps(result), flush=True)
    # Skip interpreter finalisation: pythonfmu 0.7.0's library teardown races with it and
    # sporadically aborts the process after everything above succeeded ("corrupted
    # double-linked list", SIGABRT), even for FMUs that never failed.
    sys.stdout.flush()
    os._exit(0)
''')


def test_fmus_are_self_contained(fmu_paths: dict[str, Path], tmp_path: Path) -> None:
    script = tmp_path / "self_contained.py"
    script.write_text(SELF_CONTAINED_SCRIPT)
    completed = run_python(script, str(PROJECT_ROOT), json.dumps({n: str(p) for n, p in fmu_paths.items()}),
                           cwd=tmp_path, env=clean_env(tmp_path), flags=("-I",))
    result = parse_result(completed)
    # every project module that ran came from an extracted FMU, never from the working tree
    for module, file in result["modules"].items():
        assert file is not None, f"{module} was not loaded"
        assert str(PROJECT_ROOT) not in file, (module, file)
        assert "/resources/" in file, (module, file)
    # each block's package came from its own FMU's extraction directory (fascdf_common is
    # shared by name: the first FMU's copy serves all three, which is why it must be identical)
    folder = {m: Path(result["modules"][m]).parent.parent  # <resources>/<package>/__init__.py
              for m in ("fascdf_common", "plant_fmu", "observer_fmu", "controller_fmu")}
    slave_dirs = {m: Path(result["modules"][m]).parent  # <resources>/<module>.py
                  for m in ("manipulator_slave", "cdf_observer_slave", "fas_controller_slave")}
    assert folder["plant_fmu"] == slave_dirs["manipulator_slave"]
    assert folder["observer_fmu"] == slave_dirs["cdf_observer_slave"]
    assert folder["controller_fmu"] == slave_dirs["fas_controller_slave"]
    assert len(set(slave_dirs.values())) == 3
    assert folder["fascdf_common"] == slave_dirs["manipulator_slave"]  # loaded first, then reused
    # and the results are the blocks' own
    plant = result["runs"]["Manipulator"]
    assert plant["time"][-1] == pytest.approx(0.01)
    expected = core_plant_trajectory(1e-3, 10)[-1]
    assert [plant[o][-1] for o in ("y", "y_dot", "d1", "d2")] == pytest.approx(list(expected), abs=1e-12)
    observer = result["runs"]["CdfObserver"]
    assert observer["L[1]"][-1] == 8.0 and observer["L[4]"][-1] == 24.0
    assert all(v == 0.0 for o in ("z1_hat", "z2_hat", "d1_hat", "y_dot_hat") for v in observer[o])
    controller = result["runs"]["FasController"]
    assert [controller[o][-1] for o in ("y_d", "y_d_dot", "y_d_ddot")] == pytest.approx(list(Reference()(0.01)),
                                                                                       abs=1e-12)


# ======================================================================================
# 7. libcosimpy (second importer), in subprocesses
# ======================================================================================
LIBCOSIM_SCRIPT = textwrap.dedent(r'''
    """Run libcosim executions described in a JSON file; prints RESULT <json>."""
    import json, os, sys
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave

    log_output_level(CosimLogLevel.WARNING)
    REAL, INTEGER, STRING = 0, 1, 2

    def run(case):
        ex = CosimExecution.from_step_size(step_size=case["step_ns"])
        slaves, index, variables = {}, {}, {}
        for instance, path in case["slaves"].items():
            slave = CosimLocalSlave(fmu_path=path, instance_name=instance)
            assert slave.ptr(), f"cannot load {path}"
            slaves[instance] = slave
            index[instance] = ex.add_local_slave(local_slave=slave)
            assert index[instance] >= 0, instance
            variables[instance] = {v.name.decode(): (v.reference, v.type) for v in ex.slave_variables(index[instance])}
        for instance, values in case.get("initial", {}).items():
            for name, value in values.items():
                reference, kind = variables[instance][name]
                setter = {REAL: ex.real_initial_value, INTEGER: ex.integer_initial_value,
                          STRING: ex.string_initial_value}[kind]
                assert setter(index[instance], reference, value), (instance, name)
        for source, source_var, target, target_var in case.get("connections", []):
            code = ex.connect_real_variables(index[source], variables[source][source_var][0],
                                             index[target], variables[target][target_var][0])
            assert code == 0, (source, source_var, target, target_var, code)
        last = CosimObserver.create_last_value()
        ex.add_observer(observer=last)
        series = None
        if case.get("series"):
            series = CosimObserver.create_time_series()
            ex.add_observer(observer=series)
            for instance, name in case["series"]:
                assert series.start_time_series(index[instance], variables[instance][name][0], CosimVariableType.REAL)
        ok = ex.simulate_until(target_time=case["stop_ns"])
        out = {"ok": bool(ok), "time_ns": int(ex.status().current_time), "values": {}, "series": {}}
        for instance in index:
            names = [n for n, (r, kind) in variables[instance].items() if kind == REAL]
            values = last.last_real_values(index[instance], [variables[instance][n][0] for n in names])
            out["values"][instance] = dict(zip(names, values))
        for instance, name in case.get("series", []):
            count = case["stop_ns"] // case["step_ns"] + 2
            times, steps, samples = series.time_series_real_samples(index[instance], variables[instance][name][0],
                                                                    from_step=0, sample_count=count)
            out["series"][f"{instance}.{name}"] = list(samples)
        del ex  # the execution must go before its slaves and observers
        del last, series
        slaves.clear()
        return out

    spec = json.load(open(sys.argv[1]))
    results = {name: run(case) for name, case in spec.items()}
    print("RESULT " + json.dumps(results), flush=True)
    # Skip interpreter finalisation: pythonfmu 0.7.0's library teardown races with it and
    # sporadically aborts the process after everything above succeeded ("corrupted
    # double-linked list", SIGABRT), even for FMUs that never failed.
    sys.stdout.flush()
    os._exit(0)
''')

SYSTEM_CONNECTIONS = [
    ("plant", "y", "observer", "y"),
    ("controller", "u", "observer", "u"),
    ("plant", "y", "controller", "y"),
    ("observer", "z2_hat", "controller", "z2_hat"),
    ("observer", "d1_hat", "controller", "d1_hat"),
    ("controller", "u", "plant", "u"),
]


def run_libcosim(spec: dict[str, Any], tmp_path: Path) -> dict[str, Any]:
    script = tmp_path / "libcosim_run.py"
    script.write_text(LIBCOSIM_SCRIPT)
    spec_path = tmp_path / "libcosim_spec.json"
    spec_path.write_text(json.dumps(spec))
    return parse_result(run_python(script, str(spec_path), cwd=tmp_path))


@pytest.fixture(scope="module")
def libcosim_single_results(fmu_paths: dict[str, Path], tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """Each FMU alone under libcosim: 1 s at h = 1e-3 (unconnected inputs keep their initial value)."""
    step_ns, stop_ns = 1_000_000, 1_000_000_000
    spec = {
        "plant": {"slaves": {"plant": str(fmu_paths["Manipulator"])}, "step_ns": step_ns, "stop_ns": stop_ns},
        "observer": {"slaves": {"observer": str(fmu_paths["CdfObserver"])}, "step_ns": step_ns, "stop_ns": stop_ns,
                     "initial": {"observer": {"alpha": 1.5, **Q3_PARAMETERS, "y": 0.3, "u": 0.1}}},
        "controller": {"slaves": {"controller": str(fmu_paths["FasController"])}, "step_ns": step_ns,
                       "stop_ns": stop_ns,
                       "initial": {"controller": {"r": 10.0, "y": 0.2, "z2_hat": 0.1, "d1_hat": -0.5}}},
    }
    return run_libcosim(spec, tmp_path_factory.mktemp("libcosim_single"))


@pytest.fixture(scope="module")
def libcosim_system_result(fmu_paths: dict[str, Path], tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """The closed loop plant -> observer -> controller -> plant, 1 s at 1e-4 with libcosim's master."""
    spec = {"system": {
        "slaves": {"plant": str(fmu_paths["Manipulator"]), "observer": str(fmu_paths["CdfObserver"]),
                   "controller": str(fmu_paths["FasController"])},
        "step_ns": 100_000, "stop_ns": 1_000_000_000,
        "connections": SYSTEM_CONNECTIONS,
        "series": [("controller", "beta"), ("plant", "y")],
    }}
    return run_libcosim(spec, tmp_path_factory.mktemp("libcosim_system"))["system"]


def test_libcosim_plant_alone_matches_core(libcosim_single_results: dict[str, Any]) -> None:
    run = libcosim_single_results["plant"]
    assert run["ok"] and run["time_ns"] == 1_000_000_000
    values = run["values"]["plant"]
    expected = core_plant_trajectory(1e-3, 1000)[-1]
    for name, e in zip(("y", "y_dot", "d1", "d2"), expected, strict=True):
        assert_close(values[name], e, 1e-9, name)


def test_libcosim_observer_alone_q3_alpha_1_5(libcosim_single_results: dict[str, Any]) -> None:
    run = libcosim_single_results["observer"]
    assert run["ok"] and run["time_ns"] == 1_000_000_000
    values = run["values"]["observer"]
    design = design_observer(2, Q3_W, Q3_S, alpha=1.5)
    assert [values[g] for g in GAINS] == pytest.approx([*design.L, 0.0], abs=1e-9)
    assert values["L[6]"] == 0.0
    core = core_observer_run(1e-3, 1000, alpha=1.5, W=Q3_W, S=Q3_S, signal=lambda k, h: (0.3, 0.1))
    actual = [values[n] for n in ("z1_hat", "z2_hat", "mu_hat[1]", "mu_hat[2]", "mu_hat[3]")]
    assert actual == pytest.approx(core.state, abs=1e-9)
    assert_close(values["d1_hat"], core.d1_hat, 1e-9, "d1_hat")
    assert values["mu_hat[4]"] == 0.0


def test_libcosim_controller_alone_matches_core(libcosim_single_results: dict[str, Any]) -> None:
    run = libcosim_single_results["controller"]
    assert run["ok"] and run["time_ns"] == 1_000_000_000
    values = run["values"]["controller"]
    expected = CoreController(r=10.0).control(1.0, 0.2, 0.1, -0.5)
    for name in ("u", "beta", "y_d", "y_d_dot", "y_d_ddot"):
        assert_close(values[name], getattr(expected, name), 1e-9, name)
    assert_close(values["y_d"], Reference()(1.0)[0], 1e-9, "y_d")


def test_libcosim_closed_loop_system(libcosim_system_result: dict[str, Any]) -> None:
    run = libcosim_system_result
    assert run["ok"] and run["time_ns"] == 1_000_000_000
    values = run["values"]
    for instance, table in values.items():
        bad = {n: v for n, v in table.items() if not math.isfinite(v)}
        assert not bad, f"{instance}: non-finite {bad}"
    # the connections carry the values (inputs hold their source's last transferred value)
    assert values["plant"]["u"] == values["observer"]["u"]
    assert values["observer"]["y"] == values["controller"]["y"]
    assert abs(values["observer"]["y"] - values["plant"]["y"]) < 1e-3  # one 1e-4 step apart
    # blocks keep their own behaviour inside the loop
    assert [values["observer"][g] for g in GAINS] == [8.0, 23.0, 7.0, 24.0, 0.0, 0.0]
    assert_close(values["controller"]["y_d"], Reference()(1.0)[0], 1e-9, "y_d")
    assert_close(values["controller"]["beta"], values["controller"]["y"] - values["controller"]["y_d"], 1e-12,
                 "beta = y - y_d")
    assert_close(values["plant"]["d1"], core_plant_trajectory(1e-3, 1000)[-1][2], 1e-9, "d1 (exosystem)")
    # the loop is stable and tracks: |beta| < 0.6 over the whole second
    beta = run["series"]["controller.beta"]
    assert len(beta) >= 9000, len(beta)
    assert all(math.isfinite(b) for b in beta)
    assert max(abs(b) for b in beta) < 0.6
    assert abs(beta[-1]) < 0.3
    y = run["series"]["plant.y"]
    assert all(math.isfinite(v) and abs(v) < math.pi for v in y)
