"""The FMI 3.0 Co-Simulation versions of the three blocks, and FMI 3 in the master.

The FMI 3 FMUs are built once per session (conftest.fmu3_dir, fascdf.tools.build.pythonfmu3), the FMI 2
ones come from conftest's `fmu_dir`. Checked: fmpy validation, the same variable names and
interface as FMI 2 (arrays exposed by the master element-wise as W[1,2]), reproducible
bytes, bit-for-bit the same outputs as FMI 2 when stepped through fmpy, and the paper
scenario in the master with all-FMI 2, all-FMI 3 and mixed components.

The master's instances are created through fascdf.fmi.loader.open_instance. Everything that makes an
FMU fail runs in a subprocess (pythonfmu and pythonfmu3 both turn a Python exception into
Fatal, after which the process must not call or free that instance again).
"""
from __future__ import annotations

import math
import subprocess
import sys
import textwrap
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
from fmpy.fmi3 import FMU3Slave
from fmpy.validation import validate_fmu

from fascdf.fmi.fmi2 import Fmi2Instance
from fascdf.fmi.fmi3 import Fmi3Instance
from fascdf.fmi.loader import open_instance, read_interface
from fascdf.sim.master import run_system
from fascdf.sim.results import compute_indexes
from fascdf.sim.scenario import load_scenario
from fascdf.sim.system import assemble

REPO = Path(__file__).resolve().parent.parent
FMU_NAMES = ("Manipulator", "CdfObserver", "FasController")
SLAVE_MODULES = {"Manipulator": "manipulator_slave3", "CdfObserver": "cdf_observer_slave3",
                 "FasController": "fas_controller_slave3"}
INDEX_KEYS = ("rmse_beta", "rmse_delta", "rmse_d1", "G_u")
ARRAYS = {"Manipulator": {"W": (4, 4), "S": (4,), "mu0": (4,)},
          "CdfObserver": {"W": (4, 4), "S": (4,), "mu_hat": (4,), "L": (6,)},
          "FasController": {}}

Q3_W = [[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, -1.0]]
Q3_S = [0.0, 1.0, 1.0]


# ======================================================================================
# The FMUs
# ======================================================================================
@pytest.mark.parametrize("name", FMU_NAMES)
def test_validate_fmu_reports_no_problem(fmu3_dir: Path, name: str) -> None:
    assert validate_fmu(str(fmu3_dir / f"{name}.fmu")) == []


@pytest.mark.parametrize("name", FMU_NAMES)
def test_fmi3_model_description(fmu3_dir: Path, name: str) -> None:
    md = read_model_description(str(fmu3_dir / f"{name}.fmu"))
    assert md.fmiVersion == "3.0" and md.modelName == name and md.coSimulation.modelIdentifier == name
    assert md.modelExchange is None
    assert md.coSimulation.canHandleVariableCommunicationStepSize
    assert not md.coSimulation.canBeInstantiatedOnlyOncePerProcess
    experiment = md.defaultExperiment
    assert (float(experiment.startTime), float(experiment.stopTime), float(experiment.stepSize)) == (0.0, 30.0, 1e-4)
    variables = {v.name: v for v in md.modelVariables}
    time = variables["time"]
    assert (time.causality, time.variability, time.type, time.start) == ("independent", "continuous", "Float64", None)
    arrays = {v.name: v.shape for v in md.modelVariables if v.dimensions}
    assert arrays == ARRAYS[name]
    assert not any("[" in v.name for v in md.modelVariables)  # no FMI 2 bracket scalars left
    if "q" in variables:
        assert variables["q"].type == "Int32"
    defined = {u.name for u in md.unitDefinitions}
    assert all(v.unit in defined for v in md.modelVariables if v.unit)
    outputs = [v for v in md.modelVariables if v.causality == "output"]
    assert [u.variable for u in md.outputs] == outputs
    assert all(u.dependencies is not None for u in md.outputs + md.initialUnknowns)  # declared, not "all"


@pytest.mark.parametrize("name", FMU_NAMES)
def test_bundled_packages(fmu3_dir: Path, name: str) -> None:
    """pythonfmu3 bundles itself as `pythonfmu3`: no clash with the FMI 2 FMUs' `pythonfmu`
    (carried too, pure Python, because the reused FMI 2 glue imports it)."""
    with zipfile.ZipFile(fmu3_dir / f"{name}.fmu") as archive:
        names = set(archive.namelist())
        assert archive.read("resources/slavemodule.txt").decode().strip() == SLAVE_MODULES[name]
        timestamps = {info.date_time for info in archive.infolist()}
    assert f"resources/{SLAVE_MODULES[name]}.py" in names
    assert f"resources/{SLAVE_MODULES[name][:-1]}.py" in names  # the FMI 2 script it wraps, top level
    assert "resources/pythonfmu3/fmi3slave.py" in names and "resources/pythonfmu/fmi2slave.py" in names
    assert {"resources/fascdf_common/fmi3_slave.py", "resources/fascdf_common/fmi2_slave.py",
            "resources/fascdf_common/block_glue.py"} <= set(names)
    assert f"binaries/x86_64-linux/{name}.so" in names
    assert not any("__pycache__" in n for n in names)
    assert timestamps == {(2020, 1, 1, 0, 0, 0)}


def test_build_is_reproducible(fmu3_dir: Path, tmp_path: Path) -> None:
    from fascdf.tools.build.pythonfmu3 import build_all_fmi3

    for path in build_all_fmi3(tmp_path / "again"):
        assert path.read_bytes() == (fmu3_dir / path.name).read_bytes(), path.name


@pytest.mark.parametrize("name", FMU_NAMES)
def test_same_interface_as_fmi2(fmu_dir: Path, fmu3_dir: Path, name: str) -> None:
    """Same variable names in the same order (plus FMI 3's `time`), and as the master sees
    them the same types, causalities, units, start values and dependencies."""
    two = read_interface(fmu_dir / f"{name}.fmu", "test", name)
    three = read_interface(fmu3_dir / f"{name}.fmu", "test", name)
    assert two.fmi_version == "2.0" and three.fmi_version == "3.0"
    assert [n for n in three.variables if n != "time"] == list(two.variables)
    assert three.variables["time"].causality == "independent"
    for key, v2 in two.variables.items():
        v3 = three.variables[key]
        assert (v3.type, v3.causality, v3.variability, v3.unit) == (v2.type, v2.causality, v2.variability, v2.unit), key
        if v2.type == "Real" and v2.start is not None:
            assert float(v3.start) == pytest.approx(float(v2.start), rel=1e-15, abs=0.0), key
        else:
            assert v3.start == v2.start, key
        assert (v3.element is not None) == ("[" in key), key
    assert three.inputs() == two.inputs() and three.outputs() == two.outputs()
    assert three.output_dependencies == two.output_dependencies
    assert three.initial_dependencies == two.initial_dependencies


def test_open_instance_dispatch_and_same_api(fmu_dir: Path, fmu3_dir: Path, tmp_path: Path) -> None:
    public = {n for n in dir(Fmi2Instance) if not n.startswith("_")}
    assert public <= {n for n in dir(Fmi3Instance) if not n.startswith("_")}
    made = []
    try:
        for folder, kind in ((fmu_dir, Fmi2Instance), (fmu3_dir, Fmi3Instance)):
            interface = read_interface(folder / "FasController.fmu", "test", "x")
            instance = open_instance(interface, f"c{len(made)}", tmp_path)
            made.append(instance)
            assert type(instance) is kind
            for attribute in ("interface", "name", "messages", "worst_status", "freed", "unzip_dir"):
                assert hasattr(instance, attribute), (kind.__name__, attribute)
    finally:
        for instance in made:
            instance.free()


# ======================================================================================
# Stepped through fmpy: the same numbers as FMI 2
# ======================================================================================
def _matrix(base: str, rows: list[list[float]], size: int = 4) -> dict[str, float]:
    values = {f"{base}[{i},{j}]": 0.0 for i in range(1, size + 1) for j in range(1, size + 1)}
    values.update({f"{base}[{i},{j}]": v for i, row in enumerate(rows, 1) for j, v in enumerate(row, 1)})
    return values


def _vector(base: str, entries: list[float], size: int = 4) -> dict[str, float]:
    return {f"{base}[{j}]": (entries[j - 1] if j <= len(entries) else 0.0) for j in range(1, size + 1)}


#: block -> (parameters, inputs(k, h) -> {name: value}); non-default values, arrays included
CASES: dict[str, tuple[dict[str, Any], Any]] = {
    "Manipulator": ({"y0": 0.3, "y_dot0": 0.1, "d2_shape": "sine", "q": 3, **_matrix("W", Q3_W),
                     **_vector("S", Q3_S), **_vector("mu0", [1.0, -1.0, 0.5])},
                    lambda k, h: {"u": 0.1 * math.sin(3.0 * k * h)}),
    "CdfObserver": ({"alpha": 2.5, "q": 3, **_matrix("W", Q3_W), **_vector("S", Q3_S)},
                    lambda k, h: {"y": 0.3 * math.sin(2.0 * k * h) + 0.1, "u": 0.05 * math.cos(3.0 * k * h)}),
    "FasController": ({"r": 10.0, "ref_omega": 0.8},
                      lambda k, h: {"y": 0.2 * math.sin(k * h), "z2_hat": 0.1, "d1_hat": -0.3 * k * h}),
}


class _Fmpy2:
    def __init__(self, path: Path, unzipdir: Path) -> None:
        self.md = read_model_description(str(path))
        self.vars = {v.name: v for v in self.md.modelVariables}
        self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=str(extract(str(path), unzipdir=str(unzipdir))),
                             modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName=f"{self.md.modelName}2")
        self.fmu.instantiate()

    def set(self, values: dict[str, Any]) -> None:
        for name, value in values.items():
            v = self.vars[name]
            {"Real": self.fmu.setReal, "Integer": self.fmu.setInteger, "String": self.fmu.setString}[v.type](
                [v.valueReference], [value])

    def get(self, names: list[str]) -> list[float]:
        return self.fmu.getReal([self.vars[n].valueReference for n in names])


class _Fmpy3:
    """fmpy's own FMU3Slave: arrays are set whole (fmi3SetFloat64 with nValues = size)."""

    def __init__(self, path: Path, unzipdir: Path) -> None:
        self.md = read_model_description(str(path))
        self.vars = {v.name: v for v in self.md.modelVariables}
        self.log: list[tuple[int, str]] = []
        self.fmu = FMU3Slave(guid=self.md.guid, unzipDirectory=str(extract(str(path), unzipdir=str(unzipdir))),
                             modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName=f"{self.md.modelName}3")
        self.fmu.instantiate(loggingOn=True, logMessage=lambda env, status, category, message:
                             self.log.append((status, message.decode())))

    def set(self, values: dict[str, Any]) -> None:
        arrays: dict[str, list[float]] = {}
        for name, value in values.items():
            base = name.split("[")[0]
            v = self.vars[base]
            if v.dimensions:
                if base not in arrays:
                    arrays[base] = [float(x) for x in v.start.split()]
                index = [int(i) - 1 for i in name[len(base) + 1:-1].split(",")]
                arrays[base][int(np.ravel_multi_index(index, v.shape))] = value
            else:
                {"Float64": self.fmu.setFloat64, "Int32": self.fmu.setInt32, "String": self.fmu.setString}[v.type](
                    [v.valueReference], [value])
        for base, array in arrays.items():
            self.fmu.setFloat64([self.vars[base].valueReference], array)

    def get(self, names: list[str]) -> list[float]:
        """Outputs by FMI 2 name (array elements read from the whole array)."""
        out = []
        for name in names:
            base = name.split("[")[0]
            v = self.vars[base]
            if v.dimensions:
                values = self.fmu.getFloat64([v.valueReference], nValues=int(np.prod(v.shape)))
                index = [int(i) - 1 for i in name[len(base) + 1:-1].split(",")]
                out.append(values[int(np.ravel_multi_index(index, v.shape))])
            else:
                out.append(self.fmu.getFloat64([v.valueReference])[0])
        return out


@pytest.mark.parametrize("name", FMU_NAMES)
def test_stepping_matches_fmi2(fmu_dir: Path, fmu3_dir: Path, tmp_path: Path, name: str) -> None:
    parameters, inputs = CASES[name]
    interface = read_interface(fmu_dir / f"{name}.fmu", "test", name)
    watched = interface.outputs() + [n for n, v in interface.variables.items() if v.causality == "calculatedParameter"]
    h, steps = 1e-3, 300
    two, three = _Fmpy2(fmu_dir / f"{name}.fmu", tmp_path / "2"), _Fmpy3(fmu3_dir / f"{name}.fmu", tmp_path / "3")
    try:
        two.fmu.setupExperiment(startTime=0.0)
        two.set(parameters)
        two.fmu.enterInitializationMode()
        three.set(parameters)
        three.fmu.enterInitializationMode(startTime=0.0, stopTime=steps * h)
        two.set(inputs(0, h))
        three.set(inputs(0, h))
        assert three.get(watched) == pytest.approx(two.get(watched), rel=0.0, abs=1e-12)  # initialisation mode
        two.fmu.exitInitializationMode()
        three.fmu.exitInitializationMode()
        assert three.get(watched) == pytest.approx(two.get(watched), rel=0.0, abs=1e-12)
        worst = 0.0
        for k in range(steps):
            two.set(inputs(k, h))
            three.set(inputs(k, h))
            two.fmu.doStep(k * h, h)
            event, terminate, early, last = three.fmu.doStep(k * h, h)
            assert not (event or terminate or early) and last == pytest.approx((k + 1) * h, abs=1e-15)
            a, b = np.array(two.get(watched)), np.array(three.get(watched))
            assert np.all(np.isfinite(b))
            worst = max(worst, float(np.max(np.abs(a - b))))
        assert worst <= 1e-12, f"{name}: largest output difference {worst:.3g}"
        assert [s for s, _ in three.log if s > 0] == []  # no warning, no error logged
    finally:
        for side in (two, three):
            side.fmu.terminate()
            side.fmu.freeInstance()


# ======================================================================================
# The master
# ======================================================================================
def scenario_copy(folder: Path, plant_dir: Path, others_dir: Path, name: str = "paper_sim_d2") -> Path:
    """The repo's scenario with the plant's FMU from plant_dir and the others from others_dir."""
    text = (REPO / "scenarios" / f"{name}.toml").read_text()
    text = text.replace('"../fmus/Manipulator.fmu"', f'"{plant_dir.as_posix()}/Manipulator.fmu"')
    text = text.replace('"../fmus/', f'"{others_dir.as_posix()}/')
    folder.mkdir(parents=True, exist_ok=True)
    target = folder / f"{name}.toml"
    target.write_text(text)
    return target


def run(path: Path, overrides: dict[str, str] | None = None, stop_time: float = 0.5) -> tuple[Any, Any, dict]:
    system = assemble(load_scenario(path), overrides or {}, stop_time, None)
    result = run_system(system)
    assert result.completed, result.error
    return system, result, compute_indexes(system, result)


def test_master_paper_scenario_fmi2_fmi3_mixed(fmu_dir: Path, fmu3_dir: Path, tmp_path: Path) -> None:
    """(a) all FMI 2, (b) all FMI 3, (c) plant FMI 3 with the others FMI 2: 0.5 s at 1e-4 s."""
    runs = {label: run(scenario_copy(tmp_path / label, plant, others))
            for label, plant, others in (("fmi2", fmu_dir, fmu_dir), ("fmi3", fmu3_dir, fmu3_dir),
                                         ("mixed", fmu3_dir, fmu_dir))}
    versions = {label: {c: i.fmi_version for c, i in system.interfaces.items()}
                for label, (system, _, _) in runs.items()}
    assert versions == {"fmi2": dict.fromkeys(("plant", "observer", "controller"), "2.0"),
                        "fmi3": dict.fromkeys(("plant", "observer", "controller"), "3.0"),
                        "mixed": {"plant": "3.0", "observer": "2.0", "controller": "2.0"}}
    reference_system, reference, indexes = runs["fmi2"]
    assert reference.steps_done == 5000 and reference_system.step == 1e-4
    for label in ("fmi3", "mixed"):
        _, result, other = runs[label]
        assert result.steps_done == 5000
        assert list(result.signals) == list(reference.signals)  # same recorded columns, mu_hat[1..4] included
        for key in INDEX_KEYS:
            assert indexes[key] is not None and other[key] == pytest.approx(indexes[key], rel=1e-9), (label, key)
        for signal, values in reference.signals.items():
            assert np.allclose(result.signals[signal], values, rtol=0.0, atol=1e-12), (label, signal)


def test_master_sets_array_elements(fmu_dir: Path, fmu3_dir: Path, tmp_path: Path) -> None:
    """--set on elements of FMI 3 arrays (read-modify-write of the whole array) acts as on
    FMI 2's scalars: here an exosystem with q = 3 and a changed mu(0)."""
    overrides = {"plant.q": "3", "observer.q": "3", "plant.mu0[3]": "0.5", "plant.mu0[1]": "0.8",
                 **{f"{c}.W[3,3]": "-1.0" for c in ("plant", "observer")},
                 **{f"{c}.S[3]": "1.0" for c in ("plant", "observer")}}
    _, two, i2 = run(scenario_copy(tmp_path / "a", fmu_dir, fmu_dir), overrides, stop_time=0.2)
    _, three, i3 = run(scenario_copy(tmp_path / "b", fmu3_dir, fmu3_dir), overrides, stop_time=0.2)
    _, default, i0 = run(scenario_copy(tmp_path / "c", fmu3_dir, fmu3_dir), {}, stop_time=0.2)
    assert np.max(np.abs(three.signals["observer.mu_hat[3]"])) > 1e-3  # the third mode is estimated
    assert i3["rmse_d1"] != pytest.approx(i0["rmse_d1"], rel=1e-3)
    for key in INDEX_KEYS:
        assert i3[key] == pytest.approx(i2[key], rel=1e-9), key


def test_instance3_element_access(fmu3_dir: Path, tmp_path: Path) -> None:
    """Buffers over arbitrary elements (not whole arrays in order) and by-name access agree."""
    interface = read_interface(fmu3_dir / "CdfObserver.fmu", "test", "observer")
    instance = Fmi3Instance(interface, "observer", tmp_path)
    try:
        instance.call("setupExperiment", None, 0.0, 1.0)
        instance.set_value("q", 3)
        instance.set_value("W[1,2]", 1.0)    # the paper's values: already the start values
        instance.set_value("W[2,1]", -1.0)
        instance.call("enterInitializationMode")
        parameters = instance.real_buffers(["S[3]", "W[3,3]"])  # parts of two arrays: read-modify-write
        assert not parameters[0].direct
        parameters[1][0], parameters[1][1] = 1.0, -1.0
        instance.set_reals(*parameters)             # allowed in Initialization Mode (initial = exact)
        instance.call("exitInitializationMode")
        assert [instance.get_value(f"W[{i},{j}]") for i in range(1, 5) for j in range(1, 5)] == \
            [v for row in ([0, 1, 0, 0], [-1, 0, 0, 0], [0, 0, -1, 0], [0, 0, 0, 0]) for v in row]
        assert [instance.get_value(f"S[{j}]") for j in range(1, 5)] == [0.0, 1.0, 1.0, 0.0]
        gains = [instance.get_value(f"L[{k}]") for k in range(1, 7)]
        assert all(g != 0.0 for g in gains[:5]) and gains[5] == 0.0  # n = m + q = 5 entries
        inputs = instance.real_buffers(["u", "y"])  # distinct scalars, any order: direct
        names = ["mu_hat[3]", "z1_hat", "mu_hat[1]", "L[2]"]
        outputs = instance.real_buffers(names)
        assert inputs[0].direct and not outputs[0].direct
        whole = instance.real_buffers(interface.outputs())  # what the master asks for: direct
        assert whole[0].direct
        for k in range(50):
            inputs[1][0], inputs[1][1] = 0.01 * math.cos(k * 0.01), 0.2 + 0.1 * math.sin(k * 0.01)
            instance.set_reals(*inputs)
            instance.do_step(k * 1e-2, 1e-2)
        instance.get_reals(*outputs)
        assert list(outputs[1]) == [instance.get_value(n) for n in names]
        instance.get_reals(*whole)
        assert list(whole[1]) == [instance.get_value(n) for n in interface.outputs()]
        assert instance.get_value("y") == pytest.approx(0.2 + 0.1 * math.sin(0.49))
        assert instance.get_value("W[3,3]") == -1.0 and instance.get_value("W[1,2]") == 1.0
        assert instance.worst_status == 0 and not any(m.startswith(("[Error]", "[Fatal]")) for m in instance.messages)
    finally:
        instance.free()


def test_nonzero_start_is_reinitialised_with_a_warning(fmu3_dir: Path, tmp_path: Path) -> None:
    """pythonfmu3 0.3.4 drops fmi3EnterInitializationMode's startTime: the block re-initialises
    at the first step's time and says so (a known limitation, see fascdf_common.fmi3_slave)."""
    interface = read_interface(fmu3_dir / "Manipulator.fmu", "test", "plant")
    instance = Fmi3Instance(interface, "plant", tmp_path)
    try:
        instance.call("setupExperiment", None, 2.0, 3.0)
        instance.call("enterInitializationMode")
        instance.call("exitInitializationMode")
        instance.do_step(2.0, 1e-3)
        assert any(m.startswith("[Warning]") and "re-initialised at t = 2.0" in m for m in instance.messages)
        assert instance.get_value("time") == pytest.approx(2.001)
    finally:
        instance.free()


def test_fmu_error_reaches_the_master_with_its_message(fmu3_dir: Path, tmp_path: Path) -> None:
    """An invalid parameter: the FMU's own message (FMI 3 logger callback) in the run's error.
    In a subprocess: pythonfmu3 reports the failure as Fatal."""
    scenario = scenario_copy(tmp_path, fmu3_dir, fmu3_dir)
    code = textwrap.dedent(f"""
        from pathlib import Path
        import fascdf.sim.master
        from fascdf.sim.scenario import load_scenario
        from fascdf.sim.system import assemble
        system = assemble(load_scenario(Path({str(scenario)!r})), {{"observer.alpha": "0.5"}}, 0.01, None)
        result = fascdf.sim.master.run_system(system)
        print(result.completed, result.steps_done)
        print(result.error)
    """)
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=180, cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    completed, error = done.stdout.strip().splitlines()[-2:]
    assert completed == "False 0"
    assert error.startswith("observer at t = 0 s: exitInitializationMode failed")
    assert "CdfObserver: invalid parameters: alpha must be" in error and "0.5" in error
