"""ManipulatorC.fmu: the compiled, Python-free plant FMU (plant_c/, fascdf/build_c.py).

Checks that the C FMU is a drop-in for the Python `Manipulator` FMU: the same interface
(modelDescription.xml), the same numbers to round-off, proper FMI 2 error handling, no
Python at run time, and reproducible builds. Everything is built into pytest tmp dirs.

Only the C FMU is ever made to fail here; the Python FMU (pythonfmu, in-process) only
runs successful simulations (see tests/test_fmus.py on why).
"""
from __future__ import annotations

import hashlib
import itertools
import math
import re
import shutil
import subprocess
import textwrap
import uuid
import zipfile
from collections import defaultdict
from collections.abc import Iterable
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
from fmpy.model_description import read_build_description
from fmpy.validation import validate_fmu
from scipy.linalg import expm

from fascdf.tools.build import compiled as build_c
from fascdf.tools.build.archive import FIXED_ZIP_TIME
from fascdf.tools.build.compiled import build_c_plant

FMI_OK, FMI_WARNING, FMI_DISCARD, FMI_ERROR, FMI_FATAL = range(5)
OUTPUTS = ("y", "y_dot", "d1", "d2")
D2_SHAPES = ("triangle", "square", "sine", "none")
TOLERANCE = 1e-12  # absolute agreement of the two FMUs' outputs
SUBPROCESS_TIMEOUT = 120

#: q = 3: W block diag([[0, 1], [-1, 0]], [[-0.5]]), S = [0, 1, 1], mu0 = [1, -1, 0.5].
Q3_PARAMETERS: dict[str, Any] = {
    "q": 3,
    **{f"W[{i},{j}]": 0.0 for i in range(1, 5) for j in range(1, 5)},
    "W[1,2]": 1.0, "W[2,1]": -1.0, "W[3,3]": -0.5,
    "S[1]": 0.0, "S[2]": 1.0, "S[3]": 1.0, "S[4]": 0.0,
    "mu0[1]": 1.0, "mu0[2]": -1.0, "mu0[3]": 0.5, "mu0[4]": 0.0,
}



def _have_compiler() -> bool:
    try:
        build_c.find_compiler()
    except RuntimeError:
        return False
    return True


pytestmark = pytest.mark.skipif(not _have_compiler(), reason="no C compiler ($CC or cc)")


# --------------------------------------------------------------------------------------
# Builds
# --------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def c_fmu(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = build_c_plant(tmp_path_factory.mktemp("c_fmu"))
    assert path.name == "ManipulatorC.fmu" and path.is_file()
    return path


@pytest.fixture(scope="module")
def py_fmu(fmu_dir: Path) -> Path:
    return fmu_dir / "Manipulator.fmu"


@pytest.fixture(scope="module")
def unzipped(c_fmu: Path, py_fmu: Path, tmp_path_factory: pytest.TempPathFactory) -> dict[str, str]:
    root = tmp_path_factory.mktemp("c_plant_unzipped")
    return {"C": str(extract(str(c_fmu), unzipdir=root / "C")),
            "Python": str(extract(str(py_fmu), unzipdir=root / "Python"))}


@pytest.fixture(scope="module")
def descriptions(c_fmu: Path, py_fmu: Path) -> dict[str, Any]:
    return {"C": read_model_description(str(c_fmu)), "Python": read_model_description(str(py_fmu))}


# --------------------------------------------------------------------------------------
# fmpy in this process, with the log kept per instance name (the same scheme as
# tests/test_fmus.py: fmpy's logger proxy forwards to the callback registered last, so
# every instance registers a fresh struct and the dispatcher routes by instance name).
# --------------------------------------------------------------------------------------
_MESSAGES: dict[str, list[tuple[int, str, str]]] = defaultdict(list)


def _dispatch_log(env: Any, instance: bytes, status: int, category: bytes, message: bytes) -> None:
    name = instance.decode("utf-8", "replace") if instance else ""
    _MESSAGES[name].append((int(status), (category or b"").decode("utf-8", "replace"),
                            (message or b"").decode("utf-8", "replace")))


_LOGGER = fmi2CallbackLoggerTYPE(_dispatch_log)
_ALLOCATE = fmi2CallbackAllocateMemoryTYPE(calloc)
_FREE = fmi2CallbackFreeMemoryTYPE(free)
_KEEP_ALIVE: list[Any] = []
_COUNTER = itertools.count(1)


def _callbacks() -> fmi2CallbackFunctions:
    callbacks = fmi2CallbackFunctions()
    callbacks.logger = _LOGGER
    callbacks.allocateMemory = _ALLOCATE
    callbacks.freeMemory = _FREE
    addLoggerProxy(byref(callbacks))
    _KEEP_ALIVE.append(callbacks)
    return callbacks


class Slave:
    """A low-level fmpy FMU2Slave with name-based access and the captured log."""

    def __init__(self, md: Any, unzipdir: str, guid: str | None = None, instantiate: bool = True,
                 logging_on: bool = True) -> None:
        self.md = md
        self.name = f"{md.modelName}_c_plant_{next(_COUNTER)}"
        self.vars = {v.name: v for v in md.modelVariables}
        self.fmu = FMU2Slave(guid=guid or md.guid, unzipDirectory=unzipdir,
                             modelIdentifier=md.coSimulation.modelIdentifier, instanceName=self.name)
        self.freed = False
        if instantiate:
            self.fmu.instantiate(callbacks=_callbacks(), loggingOn=logging_on)

    @property
    def messages(self) -> list[tuple[int, str, str]]:
        return _MESSAGES[self.name]

    def vr(self, name: str) -> int:
        return self.vars[name].valueReference

    def set(self, values: dict[str, Any]) -> None:
        for name, value in values.items():
            variable = self.vars[name]
            setter = {"Real": self.fmu.setReal, "Integer": self.fmu.setInteger,
                      "String": self.fmu.setString}[variable.type]
            setter([variable.valueReference], [value])

    def get(self, *names: str) -> list[float]:
        return self.fmu.getReal([self.vr(n) for n in names])

    def initialise(self, parameters: dict[str, Any] | None = None, start_time: float = 0.0) -> None:
        self.fmu.setupExperiment(startTime=start_time)
        self.fmu.enterInitializationMode()
        self.set(parameters or {})
        self.fmu.exitInitializationMode()

    def free(self) -> None:
        if not self.freed:
            self.fmu.freeInstance()
            self.freed = True


@pytest.fixture
def open_slave(descriptions: dict[str, Any], unzipped: dict[str, str]):
    """Factory: slave = open_slave("C"); every slave is freed at teardown."""
    created: list[Slave] = []

    def factory(kind: str, **kwargs: Any) -> Slave:
        slave = Slave(descriptions[kind], unzipped[kind], **kwargs)
        created.append(slave)
        return slave

    yield factory
    for slave in reversed(created):
        slave.free()


def uniform_steps(h: float, n: int, start_time: float = 0.0) -> list[tuple[float, float]]:
    """(t_k, h) with t_k = start + k h from the integer count, as the project's master does."""
    return [(start_time + k * h, h) for k in range(n)]


def variable_steps(sizes: Iterable[float], start_time: float = 0.0) -> list[tuple[float, float]]:
    sizes = list(sizes)
    starts = start_time + np.concatenate(([0.0], np.cumsum(sizes)[:-1]))
    return [(float(t), h) for t, h in zip(starts, sizes)]


def simulate(slave: Slave, parameters: dict[str, Any], steps: list[tuple[float, float]],
             start_time: float = 0.0) -> np.ndarray:
    """Step with u = 0.3 sin(t_k) held over each step (t_k, h_k); the outputs after every step."""
    slave.initialise(parameters, start_time)
    u_vr, outputs = slave.vr("u"), [slave.vr(n) for n in OUTPUTS]
    rows = []
    for t, h in steps:
        slave.fmu.setReal([u_vr], [0.3 * math.sin(t)])
        slave.fmu.doStep(t, h)
        rows.append(slave.fmu.getReal(outputs))
    slave.fmu.terminate()
    return np.array(rows)


def error_status(call, *args: Any) -> int:
    """Call an fmpy wrapper and return the FMI status (fmpy raises above fmi2Warning)."""
    try:
        result = call(*args)
    except FMICallException as error:
        return error.status
    return FMI_OK if result is None else result


# ======================================================================================
# 1. Validation
# ======================================================================================
def test_validate_fmu_reports_no_problem(c_fmu: Path) -> None:
    assert validate_fmu(str(c_fmu)) == []


def test_build_description_validates(c_fmu: Path) -> None:
    configurations = read_build_description(str(c_fmu), validate=True)  # FMI 3.0 schema, per FMI 2.0.4
    assert [c.modelIdentifier for c in configurations] == ["ManipulatorC"]
    with zipfile.ZipFile(c_fmu) as archive:
        names = set(archive.namelist())
    listed = configurations[0].sourceFileSets[0].sourceFiles
    assert listed and all(f"sources/{name}" in names for name in listed)


def test_archive_layout(c_fmu: Path) -> None:
    with zipfile.ZipFile(c_fmu) as archive:
        infos = archive.infolist()
    names = [i.filename for i in infos]
    assert names == sorted(names)
    assert {"modelDescription.xml", "binaries/linux64/ManipulatorC.so", "sources/buildDescription.xml",
            "sources/fmi2Functions.h", "sources/fmi2FunctionTypes.h", "sources/fmi2TypesPlatform.h",
            "sources/manipulator_guid.h"} <= set(names)
    expected_sources = {f"sources/{p.name}" for p in [*build_c.library_sources(), *build_c.library_headers()]}
    assert expected_sources <= set(names)
    assert all(i.date_time == FIXED_ZIP_TIME for i in infos)
    assert not any("python" in n.lower() or n.startswith("resources/") for n in names)


# ======================================================================================
# 2. Interface identical to the Python Manipulator's
# ======================================================================================
def _variable_rows(md: Any) -> list[tuple]:
    return [(v.name, v.causality, v.variability, v.initial, v.type, v.unit, v.start, v.description)
            for v in md.modelVariables]


def test_interface_matches_python_manipulator(descriptions: dict[str, Any]) -> None:
    c, py = descriptions["C"], descriptions["Python"]
    assert _variable_rows(c) == _variable_rows(py)
    assert len(c.modelVariables) == 41
    # Same order of value references (here they are even equal).
    assert [v.valueReference for v in c.modelVariables] == [v.valueReference for v in py.modelVariables]
    for md in (c, py):  # value references unique per type
        per_type = defaultdict(list)
        for v in md.modelVariables:
            per_type[v.type].append(v.valueReference)
        assert all(len(set(vrs)) == len(vrs) for vrs in per_type.values())


def test_units_experiment_and_structure_match(descriptions: dict[str, Any]) -> None:
    c, py = descriptions["C"], descriptions["Python"]

    def units(md: Any) -> dict[str, tuple]:
        result = {}
        for unit in md.unitDefinitions:
            b = unit.baseUnit
            result[unit.name] = tuple(getattr(b, k) for k in ("kg", "m", "s", "A", "K", "mol", "cd", "rad",
                                                               "factor", "offset"))
        return result

    assert units(c) == units(py) and len(units(c)) == 11
    experiment = lambda md: (md.defaultExperiment.startTime, md.defaultExperiment.stopTime,  # noqa: E731
                             md.defaultExperiment.stepSize, md.defaultExperiment.tolerance)
    assert experiment(c) == experiment(py) == ("0.0", "30.0", "0.0001", None)

    def structure(unknowns: list[Any]) -> list[tuple[str, list[str]]]:
        return [(u.variable.name, [d.name for d in u.dependencies]) for u in unknowns]

    assert structure(c.outputs) == structure(py.outputs) == [(n, []) for n in OUTPUTS]  # no feedthrough
    assert structure(c.initialUnknowns) == structure(py.initialUnknowns)
    assert [n for n, _ in structure(c.initialUnknowns)] == list(OUTPUTS)
    assert structure(c.derivatives) == structure(py.derivatives) == []
    assert c.description == py.description and c.author == py.author
    assert c.variableNamingConvention == py.variableNamingConvention == "structured"


def _section(xml: str, tag: str) -> str:
    return xml[xml.index(f"<{tag}"):xml.index(f"</{tag}>")]


def test_model_description_text_matches_python(c_fmu: Path, py_fmu: Path) -> None:
    """Beyond what fmpy parses: the XML sections are the same text (dependency lists included)."""
    with zipfile.ZipFile(c_fmu) as archive:
        c_xml = archive.read("modelDescription.xml").decode()
    with zipfile.ZipFile(py_fmu) as archive:
        py_xml = archive.read("modelDescription.xml").decode()
    for tag in ("ModelVariables", "ModelStructure", "LogCategories"):
        assert _section(c_xml, tag) == _section(py_xml, tag), tag
    assert re.search(r"<DefaultExperiment[^>]*>", c_xml).group() == re.search(r"<DefaultExperiment[^>]*>",
                                                                               py_xml).group()
    for flag in ('needsExecutionTool="false"', 'canHandleVariableCommunicationStepSize="true"',
                 'modelName="ManipulatorC"', 'modelIdentifier="ManipulatorC"'):
        assert flag in c_xml
    assert _section(c_xml, "Outputs").count('dependencies=""') == 4
    assert "generationDateAndTime" not in c_xml


def test_guid_is_fixed_and_compiled_in(c_fmu: Path, descriptions: dict[str, Any]) -> None:
    guid = descriptions["C"].guid
    assert str(uuid.UUID(guid)) == guid == build_c.model_guid()
    with zipfile.ZipFile(c_fmu) as archive:
        assert f'"{guid}"'.encode() in archive.read("sources/manipulator_guid.h")
        assert guid.encode() in archive.read("binaries/linux64/ManipulatorC.so")


# ======================================================================================
# 3. Same numbers as the Python FMU
# ======================================================================================
CASES = {"default": {}, **{f"q3-{shape}": {**Q3_PARAMETERS, "d2_shape": shape} for shape in D2_SHAPES}}


@pytest.mark.parametrize("h", [1e-3, 1e-4])
@pytest.mark.parametrize("case", list(CASES))
def test_outputs_agree_with_python_fmu(open_slave, case: str, h: float) -> None:
    steps = uniform_steps(h, round(1.0 / h))
    c = simulate(open_slave("C"), CASES[case], steps)
    py = simulate(open_slave("Python"), CASES[case], steps)
    assert c.shape == py.shape == (len(steps), 4)
    assert np.all(np.isfinite(c))
    difference = np.abs(c - py).max(axis=0)
    assert np.all(difference <= TOLERANCE), dict(zip(OUTPUTS, difference))
    assert np.abs(py).max() > 0.1  # a non-trivial trajectory


def test_variable_steps_and_start_time_agree(open_slave) -> None:
    """Variable communication steps (non-integer sub-step counts, cached propagators) and t0 != 0."""
    steps = variable_steps([1e-3, 2.5e-4, 7.3e-4, 1e-3, 3e-5] * 150, start_time=0.25)
    parameters = {**Q3_PARAMETERS, "d2_shape": "square", "max_substep": 2e-4}
    c = simulate(open_slave("C"), parameters, steps, start_time=0.25)
    py = simulate(open_slave("Python"), parameters, steps, start_time=0.25)
    assert np.abs(c - py).max() <= TOLERANCE


def test_initialisation_mode_outputs_follow_parameters(open_slave) -> None:
    c, py = open_slave("C"), open_slave("Python")
    for slave in (c, py):
        slave.fmu.setupExperiment(startTime=0.0)
        slave.fmu.enterInitializationMode()
    # Before any set: the C FMU already reports y0, y_dot0, S mu0 = -1 and 0.
    assert c.get(*OUTPUTS) == [0.5, -0.2, -1.0, 0.0]
    values = {**Q3_PARAMETERS, "y0": 0.1, "y_dot0": 0.7, "mu0[2]": -2.0}
    for slave in (c, py):
        slave.set(values)
    assert c.get(*OUTPUTS) == py.get(*OUTPUTS) == [0.1, 0.7, -1.5, 0.0]
    for slave in (c, py):
        slave.fmu.exitInitializationMode()
    assert c.get(*OUTPUTS) == py.get(*OUTPUTS) == [0.1, 0.7, -1.5, 0.0]


# --- the matrix exponential, read back through d1 --------------------------------------
def _expm_cases() -> list[tuple[str, np.ndarray, float]]:
    rng = np.random.default_rng(20240611)
    cases = [
        ("rotation, dt=1e-4", np.array([[0.0, 1.0], [-1.0, 0.0]]), 1e-4),
        ("rotation, dt=0.5e-4", np.array([[0.0, 1.0], [-1.0, 0.0]]), 5e-5),
        ("q3 block, dt=1e-3", np.array([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, -0.5]]), 1e-3),
        ("scalar", np.array([[-0.7]]), 0.3),
        ("nilpotent", np.array([[0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0],
                                [0.0, 0.0, 0.0, 0.0]]), 2.0),
        ("fast rotation (squaring)", np.array([[0.0, 30.0], [-30.0, 0.0]]), 0.1),
    ]
    for norm in (0.01, 0.4, 3.0, 12.0):
        A = rng.standard_normal((4, 4))
        cases.append((f"random 4x4, ||W dt|| = {norm}", A * (norm / np.linalg.norm(A, 1)), 1.0))
    return cases


@pytest.mark.parametrize("label, W, dt", _expm_cases(), ids=[c[0] for c in _expm_cases()])
def test_expm_matches_scipy(open_slave, label: str, W: np.ndarray, dt: float) -> None:
    """One step with max_substep >= dt, S = e_i, mu0 = e_j: then d1 = expm(W dt)[i, j] exactly."""
    q = W.shape[0]
    slave = open_slave("C")
    E = np.empty((q, q))
    for i, j in itertools.product(range(q), repeat=2):
        parameters = {"q": q, "max_substep": 10.0 * dt, "d2_shape": "none",
                      **{f"W[{a + 1},{b + 1}]": float(W[a, b]) for a in range(q) for b in range(q)},
                      **{f"S[{k + 1}]": float(k == i) for k in range(q)},
                      **{f"mu0[{k + 1}]": float(k == j) for k in range(q)}}
        slave.fmu.reset()
        slave.initialise(parameters)
        slave.fmu.doStep(0.0, dt)
        E[i, j] = slave.get("d1")[0]
    reference = expm(W * dt)
    relative = np.abs(E - reference).max() / np.abs(reference).max()
    assert relative <= 4e-15, (label, relative)
    if q <= 3 and dt <= 1e-3:  # the sub-step propagators of the plant: at most one ulp apart
        assert np.all(np.abs(E - reference) <= np.spacing(np.abs(reference))), (label, E - reference)


def test_expm_against_high_precision(open_slave) -> None:
    """mc_expm against a 200-bit reference: within an ulp everywhere (SciPy is up to ~2e-15 off)."""
    mpmath = pytest.importorskip("mpmath")
    mpmath.mp.prec = 200
    for label, W, dt in _expm_cases():
        q = W.shape[0]
        exact_mp = mpmath.expm(mpmath.matrix((W * dt).tolist()))
        exact = np.array([[float(exact_mp[i, j]) for j in range(q)] for i in range(q)])
        slave = open_slave("C")
        E = np.empty((q, q))
        for i, j in itertools.product(range(q), repeat=2):
            slave.fmu.reset()
            slave.initialise({"q": q, "max_substep": 10.0 * dt, "d2_shape": "none",
                              **{f"W[{a + 1},{b + 1}]": float(W[a, b]) for a in range(q) for b in range(q)},
                              **{f"S[{k + 1}]": float(k == i) for k in range(q)},
                              **{f"mu0[{k + 1}]": float(k == j) for k in range(q)}})
            slave.fmu.doStep(0.0, dt)
            E[i, j] = slave.get("d1")[0]
        # within one ulp of the exact value in every entry (in practice correctly rounded)
        assert np.all(np.abs(E - exact) <= np.spacing(np.abs(exact))), (label, E - exact)
        slave.free()


# ======================================================================================
# 4. Invalid parameters: fmi2Error at fmi2ExitInitializationMode, with a named message
# ======================================================================================
INVALID = [
    ({"a": 0.0}, "a (rotational inertia) must be > 0, got 0"),
    ({"a": -0.03}, "a (rotational inertia) must be > 0, got -0.03"),
    ({"a": math.nan}, "a must be finite, got nan"),
    ({"sigma": -0.1}, "sigma (damping coefficient) must be >= 0, got -0.1"),
    ({"M": -1.0}, "M (link mass) must be >= 0, got -1"),
    ({"g": -9.8}, "g (gravitational acceleration) must be >= 0, got -9.8"),
    ({"l": -0.15}, "l (distance from the joint axis to the centre of mass) must be >= 0, got -0.15"),
    ({"g": math.inf}, "g must be finite, got inf"),
    ({"y0": math.inf}, "y0 must be finite, got inf"),
    ({"y_dot0": -math.inf}, "y_dot0 must be finite, got -inf"),
    ({"q": 0}, "q must be an integer from 1 to 4, got 0"),
    ({"q": 5}, "q must be an integer from 1 to 4, got 5"),
    ({"W[1,2]": math.nan}, "W[1,2] must be finite, got nan"),
    ({"q": 3, "W[3,3]": math.inf}, "W[3,3] must be finite, got inf"),
    ({"S[2]": math.inf}, "S[2] must be finite, got inf"),
    ({"mu0[1]": math.nan}, "mu0[1] must be finite, got nan"),
    ({"d2_shape": "sawtooth"}, "d2_shape must be one of triangle, square, sine, none, got 'sawtooth'"),
    ({"d2_shape": ""}, "d2_shape must be one of triangle, square, sine, none, got ''"),
    ({"d2_amplitude": -1.0}, "d2_amplitude must be >= 0, got -1"),
    ({"d2_amplitude": math.nan}, "d2_amplitude must be finite, got nan"),
    ({"d2_frequency": 0.0}, "d2_frequency must be > 0 [Hz], got 0"),
    ({"d2_frequency": -2.0}, "d2_frequency must be > 0 [Hz], got -2"),
    ({"max_substep": 0.0}, "max_substep must be > 0 [s], got 0"),
    ({"max_substep": -1e-4}, "max_substep must be > 0 [s], got -0.0001"),
    ({"max_substep": math.nan}, "max_substep must be finite, got nan"),
]


@pytest.mark.parametrize("parameters, expected", INVALID, ids=[e.split(" ")[0] + "-" + str(i)
                                                               for i, (_, e) in enumerate(INVALID)])
def test_invalid_parameters_give_fmi2error(open_slave, parameters: dict[str, Any], expected: str) -> None:
    slave = open_slave("C")
    slave.fmu.setupExperiment(startTime=0.0)
    slave.fmu.enterInitializationMode()
    slave.set(parameters)
    assert error_status(slave.fmu.exitInitializationMode) == FMI_ERROR  # not fmi2Fatal
    errors = [m for s, cat, m in slave.messages if s == FMI_ERROR]
    assert errors and errors[-1].startswith("ManipulatorC: invalid parameters: "), slave.messages
    assert expected in errors[-1], errors[-1]
    assert all(cat == "logStatusError" for s, cat, _ in slave.messages if s == FMI_ERROR)
    # The instance is in the Error state: no stepping, but get, reset and free work.
    assert error_status(slave.fmu.doStep, 0.0, 1e-3) == FMI_ERROR
    assert len(slave.get(*OUTPUTS)) == 4
    slave.fmu.reset()
    slave.initialise({})
    slave.fmu.doStep(0.0, 1e-3)


def test_all_problems_reported_at_once(open_slave) -> None:
    slave = open_slave("C")
    slave.fmu.enterInitializationMode()
    slave.set({"a": 0.0, "q": 9, "d2_shape": "saw"})
    assert error_status(slave.fmu.exitInitializationMode) == FMI_ERROR
    message = slave.messages[-1][2]
    assert message == ("ManipulatorC: invalid parameters: a (rotational inertia) must be > 0, got 0; "
                       "q must be an integer from 1 to 4, got 9; "
                       "d2_shape must be one of triangle, square, sine, none, got 'saw'")


def test_errors_are_logged_even_with_debug_logging_off(open_slave) -> None:
    slave = open_slave("C", logging_on=False)
    slave.fmu.enterInitializationMode()
    slave.set({"max_substep": 0.0})
    assert error_status(slave.fmu.exitInitializationMode) == FMI_ERROR
    assert [m for _, _, m in slave.messages] == [
        "ManipulatorC: invalid parameters: max_substep must be > 0 [s], got 0"]


def test_set_debug_logging_categories(open_slave) -> None:
    slave = open_slave("C", logging_on=False)
    slave.fmu.setDebugLogging(True, ["logStatusDiscard", "logStatusError"])
    slave.fmu.setDebugLogging(False, [])
    assert error_status(slave.fmu.setDebugLogging, True, ["logNoSuchCategory"]) == FMI_ERROR
    assert "unknown log category 'logNoSuchCategory'" in slave.messages[-1][2]


def test_entries_outside_the_q_block_are_not_checked(open_slave) -> None:
    slave = open_slave("C")
    slave.initialise({"q": 2, "W[3,3]": math.nan, "S[4]": math.inf, "mu0[3]": math.nan})
    slave.fmu.doStep(0.0, 1e-3)
    assert all(math.isfinite(v) for v in slave.get(*OUTPUTS))


# --- the FMI 2 state machine and argument checks -----------------------------------------
def test_illegal_calls_are_refused_with_a_message(open_slave) -> None:
    def expect_error(slave: Slave, call, *args: Any, text: str) -> None:
        assert error_status(call, *args) == FMI_ERROR
        assert slave.messages and slave.messages[-1][0] == FMI_ERROR and text in slave.messages[-1][2], \
            slave.messages

    s = open_slave("C")
    expect_error(s, s.fmu.doStep, 0.0, 1e-3, text="fmi2DoStep: illegal call in state Instantiated")
    s = open_slave("C")
    expect_error(s, s.fmu.getReal, [s.vr("y")], text="fmi2GetReal: illegal call in state Instantiated")
    s = open_slave("C")
    expect_error(s, s.fmu.exitInitializationMode, text="illegal call in state Instantiated")
    s = open_slave("C")
    expect_error(s, s.fmu.setReal, [s.vr("y")], [1.0], text="variable y (valueReference 1) is an output")
    s = open_slave("C")
    expect_error(s, s.fmu.setReal, [s.vr("q")], [1.0], text="is of type Integer, not Real")
    s = open_slave("C")
    expect_error(s, s.fmu.setReal, [999], [1.0], text="unknown value reference 999")
    s = open_slave("C")
    expect_error(s, s.fmu.getFMUstate, text="fmi2GetFMUstate is not supported")

    s = open_slave("C")
    s.initialise({})
    expect_error(s, s.fmu.setReal, [s.vr("a")], [0.05], text='parameter a (valueReference 5) has variability '
                                                              '"fixed" and cannot be changed')
    s = open_slave("C")
    s.initialise({})
    expect_error(s, s.fmu.setupExperiment, text="fmi2SetupExperiment: illegal call in state StepComplete")
    s = open_slave("C")
    s.initialise({})
    expect_error(s, s.fmu.doStep, 0.0, 0.0, text="communicationStepSize must be finite and > 0, got 0")
    s = open_slave("C")
    s.initialise({})
    expect_error(s, s.fmu.cancelStep, text="fmi2CancelStep: illegal call in state StepComplete")
    s = open_slave("C")
    s.initialise({})
    s.fmu.terminate()
    expect_error(s, s.fmu.doStep, 0.0, 1e-3, text="fmi2DoStep: illegal call in state Terminated")


def test_inputs_settable_after_initialisation_and_status_queries(open_slave) -> None:
    s = open_slave("C")
    s.initialise({})
    s.fmu.setReal([s.vr("u")], [0.2])
    for k in range(4):
        s.fmu.doStep(k * 1e-3, 1e-3)
    assert s.fmu.getRealStatus(2) == 3e-3 + 1e-3  # fmi2LastSuccessfulTime
    assert s.fmu.getBooleanStatus(3) is False or s.fmu.getBooleanStatus(3) == 0  # fmi2Terminated
    assert s.fmu.getString([s.vr("d2_shape")]) == [b"triangle"]
    assert s.fmu.getInteger([s.vr("q")]) == [2]
    # Status kinds the FMU cannot report: fmi2Discard, and the instance goes on.
    assert error_status(s.fmu.getStatus, 0) == FMI_DISCARD  # fmi2DoStepStatus
    s.fmu.doStep(4e-3, 1e-3)
    s.fmu.terminate()
    assert all(math.isfinite(v) for v in s.get(*OUTPUTS))


@pytest.mark.parametrize("kind", ["C", "Python"])
def test_non_finite_input_is_discarded_like_the_python_fmu(open_slave, kind: str) -> None:
    s = open_slave(kind)
    s.initialise({})
    s.fmu.doStep(0.0, 1e-3)
    before = s.get(*OUTPUTS)
    s.set({"u": math.nan})
    assert error_status(s.fmu.doStep, 1e-3, 1e-3) == FMI_DISCARD
    name = s.md.modelName
    assert [(st, m) for st, _, m in s.messages] == [(FMI_ERROR, f"{name}: input u is non-finite (nan) at t = 0.001")]
    assert s.get(*OUTPUTS) == before  # refused before the numerics
    if kind == "C":  # StepFailed: where the step ended, a request to stop, no further steps
        assert s.fmu.getRealStatus(2) == 1e-3
        assert s.fmu.getBooleanStatus(3) == 1
        s.fmu.terminate()
        assert error_status(s.fmu.doStep, 1e-3, 1e-3) == FMI_ERROR
        assert "fmi2DoStep: illegal call in state Terminated" in s.messages[-1][2]
    else:
        s.fmu.terminate()


def test_non_finite_state_is_discarded(open_slave) -> None:
    s = open_slave("C")
    s.initialise({})
    s.set({"u": 1e308})
    assert error_status(s.fmu.doStep, 0.0, 1e-3) == FMI_DISCARD
    assert s.messages[-1][:1] == (FMI_ERROR,)
    assert s.messages[-1][2] == "ManipulatorC: state became non-finite at t = 0.001 (u = 1e+308)"
    assert s.fmu.getRealStatus(2) == 0.0
    s.fmu.terminate()


def test_instantiate_refuses_wrong_guid_and_model_exchange(descriptions, unzipped) -> None:
    slave = Slave(descriptions["C"], unzipped["C"], guid="{00000000-0000-0000-0000-000000000000}",
                  instantiate=False)
    with pytest.raises(Exception, match="Failed to instantiate"):
        slave.fmu.instantiate(callbacks=_callbacks())
    assert "does not match" in slave.messages[-1][2]
    slave.fmu.freeLibrary()
    slave.freed = True
    slave = Slave(descriptions["C"], unzipped["C"], instantiate=False)
    callbacks = _callbacks()
    component = slave.fmu.fmi2Instantiate(slave.name.encode(), 0, descriptions["C"].guid.encode(), b"",
                                          byref(callbacks), 0, 0)  # fmi2ModelExchange
    assert not component
    assert "only Co-Simulation is supported" in slave.messages[-1][2]
    slave.fmu.freeLibrary()
    slave.freed = True


# ======================================================================================
# 5. No Python at run time
# ======================================================================================
PROBE_SOURCE = r"""
/* Load ManipulatorC.so with dlopen() and run 10 steps: no Python anywhere. */
#include <dlfcn.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2FunctionTypes.h"

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                   fmi2String message, ...)
{
    va_list args;
    (void)env;
    fprintf(stderr, "[%s|%d|%s] ", name, (int)status, category);
    va_start(args, message);
    vfprintf(stderr, message, args);
    va_end(args);
    fputc('\n', stderr);
}

static void *symbol(void *library, const char *name)
{
    void *address = dlsym(library, name);
    if (address == NULL) {
        fprintf(stderr, "missing symbol %s\n", name);
        exit(3);
    }
    return address;
}

#define LOAD(type, name) type *name = (type *)symbol(library, #name)
#define CHECK(call) do { if ((call) != fmi2OK) { fprintf(stderr, "failed: %s\n", #call); return 5; } } while (0)

int main(int argc, char **argv)
{
    void *library;
    fmi2Component c;
    fmi2CallbackFunctions callbacks = { logger, calloc, free, NULL, NULL };
    fmi2ValueReference u_vr, out_vr[4];
    fmi2Real out[4], h = 1e-3;
    char line[4096];
    int k, python_mapped = 0;
    FILE *maps;

    if (argc != 8) {
        fprintf(stderr, "usage: probe LIBRARY GUID VR_U VR_Y VR_Y_DOT VR_D1 VR_D2\n");
        return 2;
    }
    library = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (library == NULL) {
        fprintf(stderr, "dlopen: %s\n", dlerror());
        return 3;
    }
    u_vr = (fmi2ValueReference)atoi(argv[3]);
    for (k = 0; k < 4; ++k) {
        out_vr[k] = (fmi2ValueReference)atoi(argv[4 + k]);
    }
    {
        LOAD(fmi2InstantiateTYPE, fmi2Instantiate);
        LOAD(fmi2SetupExperimentTYPE, fmi2SetupExperiment);
        LOAD(fmi2EnterInitializationModeTYPE, fmi2EnterInitializationMode);
        LOAD(fmi2ExitInitializationModeTYPE, fmi2ExitInitializationMode);
        LOAD(fmi2SetRealTYPE, fmi2SetReal);
        LOAD(fmi2DoStepTYPE, fmi2DoStep);
        LOAD(fmi2GetRealTYPE, fmi2GetReal);
        LOAD(fmi2TerminateTYPE, fmi2Terminate);
        LOAD(fmi2FreeInstanceTYPE, fmi2FreeInstance);

        c = fmi2Instantiate("probe", fmi2CoSimulation, argv[2], "", &callbacks, fmi2False, fmi2False);
        if (c == NULL) {
            fprintf(stderr, "fmi2Instantiate failed\n");
            return 4;
        }
        CHECK(fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0));
        CHECK(fmi2EnterInitializationMode(c));
        CHECK(fmi2ExitInitializationMode(c));
        for (k = 0; k < 10; ++k) {
            fmi2Real u = 0.3 * sin(k * h);
            CHECK(fmi2SetReal(c, &u_vr, 1, &u));
            CHECK(fmi2DoStep(c, k * h, h, fmi2True));
        }
        CHECK(fmi2GetReal(c, out_vr, 4, out));
        CHECK(fmi2Terminate(c));
        fmi2FreeInstance(c);
    }
    maps = fopen("/proc/self/maps", "r");
    if (maps != NULL) {
        while (fgets(line, sizeof line, maps) != NULL) {
            if (strstr(line, "libpython") != NULL) {
                python_mapped = 1;
            }
        }
        fclose(maps);
    }
    printf("y=%.17g y_dot=%.17g d1=%.17g d2=%.17g python_mapped=%d\n", out[0], out[1], out[2], out[3],
           python_mapped);
    dlclose(library);
    return 0;
}
"""


def test_runs_without_python(tmp_path: Path, c_fmu: Path, descriptions: dict[str, Any], open_slave) -> None:
    compiler = build_c.find_compiler()
    unzipdir = Path(extract(str(c_fmu), unzipdir=tmp_path / "fmu"))
    library = unzipdir / "binaries" / "linux64" / "ManipulatorC.so"
    (tmp_path / "probe.c").write_text(textwrap.dedent(PROBE_SOURCE))
    build = subprocess.run([*compiler, "-std=c99", "-D_POSIX_C_SOURCE=200809L", "-O2", "-Wall", "-Wextra",
                            "-Werror", f"-I{unzipdir / 'sources'}", "probe.c", "-o", "probe", "-ldl", "-lm"],
                           cwd=tmp_path, capture_output=True, text=True, timeout=SUBPROCESS_TIMEOUT)
    assert build.returncode == 0, build.stderr

    md = descriptions["C"]
    vr = {v.name: v.valueReference for v in md.modelVariables}
    run = subprocess.run([str(tmp_path / "probe"), str(library), md.guid, str(vr["u"]),
                          *(str(vr[n]) for n in OUTPUTS)],
                         env={"PATH": "/usr/bin:/bin"}, capture_output=True, text=True,
                         timeout=SUBPROCESS_TIMEOUT)
    assert run.returncode == 0, run.stderr
    match = re.fullmatch(r"y=(\S+) y_dot=(\S+) d1=(\S+) d2=(\S+) python_mapped=(\d)\n", run.stdout)
    assert match, run.stdout
    probe = [float(match.group(k)) for k in range(1, 5)]
    assert match.group(5) == "0"  # no libpython mapped into the process

    # The same 10 steps through fmpy: the C FMU bit for bit, the Python FMU to round-off.
    steps = uniform_steps(1e-3, 10)
    assert simulate(open_slave("C"), {}, steps)[-1].tolist() == probe
    python_result = simulate(open_slave("Python"), {}, steps)[-1]
    assert np.abs(python_result - probe).max() <= TOLERANCE
    print(f"probe: y(0.01) = {probe[0]!r}")

    for binary in (library, tmp_path / "probe"):
        if shutil.which("ldd"):
            ldd = subprocess.run(["ldd", str(binary)], capture_output=True, text=True, timeout=SUBPROCESS_TIMEOUT)
            assert ldd.returncode == 0 and "python" not in ldd.stdout.lower(), ldd.stdout
    if shutil.which("readelf"):
        dynamic = subprocess.run(["readelf", "-d", str(library)], capture_output=True, text=True,
                                 timeout=SUBPROCESS_TIMEOUT).stdout
        needed = set(re.findall(r"\(NEEDED\)\s+Shared library: \[([^\]]+)\]", dynamic))
        assert needed <= {"libm.so.6", "libc.so.6"}, needed


def test_exports_exactly_the_fmi2_cs_api(c_fmu: Path, unzipped: dict[str, str]) -> None:
    if shutil.which("nm") is None:
        pytest.skip("nm not available")
    library = Path(unzipped["C"]) / "binaries" / "linux64" / "ManipulatorC.so"
    listing = subprocess.run(["nm", "-D", "--defined-only", str(library)], capture_output=True, text=True,
                             timeout=SUBPROCESS_TIMEOUT).stdout
    exported = {line.split()[-1] for line in listing.splitlines() if " T " in line}
    common = {"GetTypesPlatform", "GetVersion", "SetDebugLogging", "Instantiate", "FreeInstance",
              "SetupExperiment", "EnterInitializationMode", "ExitInitializationMode", "Terminate", "Reset",
              "GetReal", "GetInteger", "GetBoolean", "GetString", "SetReal", "SetInteger", "SetBoolean",
              "SetString", "GetFMUstate", "SetFMUstate", "FreeFMUstate", "SerializedFMUstateSize",
              "SerializeFMUstate", "DeSerializeFMUstate", "GetDirectionalDerivative"}
    cosim = {"SetRealInputDerivatives", "GetRealOutputDerivatives", "DoStep", "CancelStep", "GetStatus",
             "GetRealStatus", "GetIntegerStatus", "GetBooleanStatus", "GetStringStatus"}
    assert exported == {f"fmi2{name}" for name in common | cosim}


# ======================================================================================
# 6. Reproducible builds, atomic writes, clear build errors
# ======================================================================================
def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def test_builds_are_byte_reproducible(tmp_path: Path, c_fmu: Path) -> None:
    first = build_c_plant(tmp_path / "one")
    second = build_c_plant(tmp_path / "two")
    assert _sha256(first) == _sha256(second) == _sha256(c_fmu)
    again = build_c_plant(tmp_path / "one")  # overwrite in place, atomically
    assert again == first and _sha256(again) == _sha256(c_fmu)
    assert sorted(p.name for p in (tmp_path / "one").iterdir()) == ["ManipulatorC.fmu"]  # no temp left


def test_sources_rebuild_the_same_binary(tmp_path: Path, c_fmu: Path) -> None:
    """sources/ is self-contained: compiling it as buildDescription.xml says gives the shipped .so."""
    with zipfile.ZipFile(c_fmu) as archive:
        archive.extractall(tmp_path)
        shipped = archive.read("binaries/linux64/ManipulatorC.so")
    sources = read_build_description(str(c_fmu))[0].sourceFileSets[0].sourceFiles
    rebuilt = tmp_path / "rebuilt.so"
    result = subprocess.run([*build_c.find_compiler(), *build_c.LIBRARY_FLAGS, *sources, "-o", str(rebuilt),
                             *build_c.LIBRARY_LIBS], cwd=tmp_path / "sources", capture_output=True, text=True,
                            timeout=SUBPROCESS_TIMEOUT)
    assert result.returncode == 0, result.stderr
    assert rebuilt.read_bytes() == shipped


def test_missing_compiler_is_a_clear_error(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("CC", str(tmp_path / "no-such-cc"))
    with pytest.raises(RuntimeError, match="C compiler not found"):
        build_c_plant(tmp_path / "out")
    assert not (tmp_path / "out" / "ManipulatorC.fmu").exists()


def test_compile_error_reports_compiler_stderr(tmp_path: Path, c_fmu: Path, monkeypatch: pytest.MonkeyPatch
                                               ) -> None:
    broken = tmp_path / "plant_c"
    shutil.copytree(build_c.C_SOURCE_DIR, broken)
    core = broken / "manipulator_core.c"
    core.write_text(core.read_text() + "\nint unused_and_broken(void) { return undeclared_symbol; }\n")
    monkeypatch.setattr(build_c, "C_SOURCE_DIR", broken)
    out = tmp_path / "out"
    out.mkdir()
    shutil.copy(c_fmu, out / "ManipulatorC.fmu")
    with pytest.raises(RuntimeError, match=r"(?s)compiling ManipulatorC\.so failed.*undeclared_symbol"):
        build_c_plant(out)
    assert _sha256(out / "ManipulatorC.fmu") == _sha256(c_fmu)  # the previous FMU is untouched
    assert sorted(p.name for p in out.iterdir()) == ["ManipulatorC.fmu"]
