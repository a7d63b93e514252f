"""Our Python FMUs in a native (non-Python) importer, with fascdf's runtime (c/pythonfmu_runtime).

tests/native/fmi2_host.c stands for a vendor tool: C only, each FMU binary loaded with
dlopen(RTLD_NOW | RTLD_LOCAL), nothing preloaded; FASCDF_PYTHON names the Python to run them
in (tests/test_relocatable.py tries the rest of the order, other Pythons and the errors). The
baseline at the end is the same host with pythonfmu's stock binary
(`fascdf build --runtime pythonfmu`), which needs LD_PRELOAD of libpython and aborts.

Every host runs with glibc's MALLOC_PERTURB_ set: freed memory is overwritten, so a use
after free (pythonfmu 0.7's at process exit) fails every time instead of now and then
(measured with the stock binary from a shell: 1 to 3 aborts in 3 runs without it, 12 in 12
with it; from the pytest process 2 to 4 in 5 with it).
"""
from __future__ import annotations

import math
import os
import shutil
import signal
import site
import subprocess
import sys
import sysconfig
import zipfile
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import pytest
from fmpy import read_model_description
from runtime_probe import build_probe

from fascdf.tools.build.blocks import PROJECT_ROOT

HOST_SOURCE = Path(__file__).parent / "native" / "fmi2_host.c"
FMI2_HEADERS = PROJECT_ROOT / "c" / "include" / "fmi2"
LIBPYTHON = Path(sysconfig.get_config_var("LIBDIR")) / sysconfig.get_config_var("LDLIBRARY")
SITE_PACKAGES = ":".join(site.getsitepackages())
BLOCKS = ("Manipulator", "CdfObserver", "FasController")
STEPS, STEP = 1000, 1e-3
RUNS_IN_A_ROW = 20
HOST_TIMEOUT = 120
#: Inputs the host applies to every Real input: 0.1 + 0.5 sin(3 t).
INPUT_SIGNAL = ("0.1", "0.5", "3")

pytestmark = pytest.mark.skipif(shutil.which("cc") is None or not LIBPYTHON.is_file(),
                                reason="needs a C compiler and a shared libpython")

@dataclass
class Unpacked:
    library: str
    guid: str
    uri: str
    vrs: dict[str, int]
    inputs: list[str]
    outputs: list[str]

    def group(self, copies: int = 1, outputs: list[str] | None = None, **starts: float | str) -> list[str]:
        words = ["fmu", self.library, self.guid, self.uri, str(copies)]
        for name, value in starts.items():
            kind = "real" if isinstance(value, float) else "integer" if isinstance(value, int) else "string"
            words += [kind, str(self.vrs[name]), str(value)]
        for name in self.inputs:
            words += ["input", str(self.vrs[name]), *INPUT_SIGNAL]
        for name in self.outputs if outputs is None else outputs:
            words += ["output", str(self.vrs[name])]
        return words


def unpack(fmu: Path, folder: Path) -> Unpacked:
    with zipfile.ZipFile(fmu) as archive:
        archive.extractall(folder)
    md = read_model_description(str(fmu))
    variables = md.modelVariables
    return Unpacked(str(folder / "binaries" / "linux64" / f"{md.coSimulation.modelIdentifier}.so"), md.guid,
                    (folder / "resources").as_uri(), {v.name: v.valueReference for v in variables},
                    [v.name for v in variables if v.causality == "input" and v.type == "Real"],
                    [v.name for v in variables if v.causality == "output" and v.type == "Real"])


def host_env(preload: bool = False, **variables: str) -> dict[str, str]:
    """This process's environment without anything that would help the FMU find Python."""
    env = {k: v for k, v in os.environ.items()
           if k not in ("LD_PRELOAD", "PYTHONPATH", "PYTHONHOME") and not k.startswith("FASCDF_")}
    env["FASCDF_PYTHON"] = sys.executable
    env["MALLOC_PERTURB_"] = "165"
    if preload:
        env["LD_PRELOAD"] = str(LIBPYTHON)
    env.update(variables)
    return {k: v for k, v in env.items() if v is not None}


def run_host(host: Path, groups: list[str], env: dict[str, str], rounds: int = 1,
             steps: int = STEPS) -> subprocess.CompletedProcess:
    return subprocess.run([str(host), str(rounds), str(steps), str(STEP), *groups], capture_output=True, text=True,
                          env=env, timeout=HOST_TIMEOUT, check=False)


def outputs_of(result: subprocess.CompletedProcess) -> dict[tuple[int, int, int], list[list[float]]]:
    """(round, group, copy) -> the printed outputs of every step."""
    rows: dict[tuple[int, int, int], list[list[float]]] = {}
    for line in result.stdout.splitlines():
        if line.startswith("out "):
            fields = line.split()
            rows.setdefault((int(fields[1]), int(fields[2]), int(fields[3])), []).append([float(x) for x in fields[5:]])
    return rows


def assert_clean_run(result: subprocess.CompletedProcess, freed: list[str]) -> None:
    assert result.returncode == 0, f"exit status {result.returncode}\n{result.stdout[-2000:]}\n{result.stderr[-3000:]}"
    lines = result.stdout.splitlines()
    assert lines[-1] == "done" and all(f"freed {f}" in lines for f in freed), lines[-10:]
    assert "corrupted" not in result.stderr and "status 4" not in result.stderr, result.stderr[-3000:]


@pytest.fixture(scope="module")
def host(tmp_path_factory: pytest.TempPathFactory) -> Path:
    binary = tmp_path_factory.mktemp("host") / "fmi2_host"
    subprocess.run(["cc", "-std=c99", "-Wall", "-Wextra", "-Werror", "-O1", f"-I{FMI2_HEADERS}", str(HOST_SOURCE),
                    "-o", str(binary), "-ldl", "-lm"], check=True)
    return binary


@pytest.fixture(scope="module")
def unpacked(fmu_dir: Path, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Unpacked]:
    root = tmp_path_factory.mktemp("native_unpacked")
    return {name: unpack(fmu_dir / f"{name}.fmu", root / name) for name in (*BLOCKS, "RigInterface")}


@pytest.fixture(scope="module")
def stock(stock_fmu_dir: Path, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Unpacked]:
    """The blocks built with pythonfmu's own binary (the baseline)."""
    out = tmp_path_factory.mktemp("stock_unpacked")
    return {name: unpack(stock_fmu_dir / f"{name}.fmu", out / name) for name in BLOCKS}


@pytest.fixture(scope="module")
def probe(tmp_path_factory: pytest.TempPathFactory) -> Unpacked:
    folder = tmp_path_factory.mktemp("probe")
    return unpack(build_probe(folder), folder / "unpacked")


# -- fascdf's runtime -----------------------------------------------------------------------------
@pytest.mark.parametrize("name", [*BLOCKS, "RigInterface"])
def test_block_runs_terminates_frees_and_exits_twenty_times_in_a_row(
        host: Path, unpacked: dict[str, Unpacked], request: pytest.FixtureRequest, name: str) -> None:
    starts = {"port": request.getfixturevalue("rig_port")} if name == "RigInterface" else {}
    groups = unpacked[name].group(**starts)
    env = host_env()
    # two at a time (two cores); each run is its own process, as a tool run would be
    with ThreadPoolExecutor(max_workers=1 if name == "RigInterface" else 2) as pool:
        results = list(pool.map(lambda _: run_host(host, groups, env), range(RUNS_IN_A_ROW)))
    for result in results:
        assert_clean_run(result, ["0 0 0"])
        rows = outputs_of(result)[(0, 0, 0)]
        assert len(rows) == STEPS and all(math.isfinite(v) for v in rows[-1])
    if name != "RigInterface":  # the rig's timing fields differ from run to run
        assert all(outputs_of(r) == outputs_of(results[0]) for r in results)


def test_three_instances_of_each_block_in_one_process(host: Path, unpacked: dict[str, Unpacked]) -> None:
    """Nine instances of three FMUs side by side, twice: after the first round the host frees
    everything and dlcloses the libraries, then loads them again."""
    groups = [word for name in BLOCKS for word in unpacked[name].group(copies=3)]
    result = run_host(host, groups, host_env(), rounds=2)
    assert_clean_run(result, [f"{r} {g} {c}" for r in range(2) for g in range(3) for c in range(3)])
    rows = outputs_of(result)
    single = outputs_of(run_host(host, unpacked["Manipulator"].group(), host_env()))[(0, 0, 0)]
    for g in range(3):
        assert all(rows[(r, g, c)] == rows[(0, g, 0)] for r in range(2) for c in range(3))
    assert rows[(0, 0, 0)] == single  # three copies in a process compute what one alone does


def test_plant_outputs_equal_the_c_plant_in_the_native_host(host: Path, unpacked: dict[str, Unpacked],
                                                             compiled_dirs: dict[int, Path], tmp_path: Path) -> None:
    c_plant = unpack(compiled_dirs[2] / "ManipulatorC.fmu", tmp_path / "c_plant")
    names = ["y", "y_dot", "d1", "d2"]
    groups = unpacked["Manipulator"].group(outputs=names) + c_plant.group(outputs=names)
    result = run_host(host, groups, host_env())
    assert_clean_run(result, ["0 0 0", "0 1 0"])
    rows = outputs_of(result)
    python, compiled = rows[(0, 0, 0)], rows[(0, 1, 0)]
    assert len(python) == len(compiled) == STEPS
    worst = max(abs(a - b) for p, c in zip(python, compiled) for a, b in zip(p, c))
    print(f"max |Manipulator - ManipulatorC| over {STEPS} steps: {worst:.3e}")
    assert worst <= 1e-12


@pytest.mark.parametrize("name, parameter, value", [
    ("CdfObserver", "alpha", 0.5), ("FasController", "r", 0.5), ("Manipulator", "a", -1.0)])
def test_invalid_parameter_gives_fmi2error_and_the_host_carries_on(
        host: Path, unpacked: dict[str, Unpacked], name: str, parameter: str, value: float) -> None:
    groups = unpacked[name].group(**{parameter: value}) + ["expect-init", "3"]
    result = run_host(host, groups, host_env())
    assert_clean_run(result, ["0 0 0"])
    assert "init 0 0 0 status 3" in result.stdout.splitlines()
    errors = [line for line in result.stderr.splitlines() if " status 3 " in line]
    assert any(f"{name}: invalid parameters: " in e and f"{parameter} " in e and f"got {value}" in e
               for e in errors), errors
    assert any("fmi2ExitInitializationMode: ParameterError: " in e for e in errors), errors


def test_exception_in_do_step_gives_fmi2error_not_a_crash(host: Path, probe: Unpacked) -> None:
    groups = probe.group(fail_at_step=4) + ["expect-step", "4", "3"]
    result = run_host(host, groups, host_env(), steps=10)
    assert_clean_run(result, ["0 0 0"])
    assert "step 0 0 0 4 status 3" in result.stdout.splitlines()
    assert len(outputs_of(result)[(0, 0, 0)]) == 4
    assert any(" status 3 " in e and "fmi2DoStep: RuntimeError: probe failure at step 4" in e
               for e in result.stderr.splitlines()), result.stderr


def test_slave_sees_one_blas_thread_its_resources_first_and_the_environment(host: Path, probe: Unpacked) -> None:
    result = run_host(host, probe.group(outputs=["y", "blas_threads", "resources_first", "in_venv"]), host_env(),
                      steps=3)
    assert_clean_run(result, ["0 0 0"])
    y, blas_threads, resources_first, in_venv = outputs_of(result)[(0, 0, 0)][-1]
    assert y == pytest.approx(0.1 + 0.5 * math.sin(3 * 2 * STEP), abs=1e-15)
    assert (blas_threads, resources_first) == (1.0, 1.0)
    assert in_venv == float(sys.prefix != sys.base_prefix)  # the environment FASCDF_PYTHON names, venv or not
    chosen = outputs_of(run_host(host, probe.group(outputs=["blas_threads"]), host_env(OPENBLAS_NUM_THREADS="2"),
                                 steps=1))[(0, 0, 0)]
    assert chosen == [[2.0]]  # a value the user set is kept


@pytest.mark.parametrize("how", ["FASCDF_PYTHON_SITE_PACKAGES", "PYTHONPATH"])
def test_packages_from_extra_folders_for_a_python_that_lacks_them(host: Path, unpacked: dict[str, Unpacked],
                                                                  how: str) -> None:
    """The base interpreter of this environment (no numpy of its own) with this environment's
    site-packages added by either variable."""
    base = Path(sys.base_prefix) / "bin" / f"python{sys.version_info[0]}.{sys.version_info[1]}"
    env = host_env(FASCDF_PYTHON=str(base), **{how: SITE_PACKAGES})
    assert_clean_run(run_host(host, unpacked["CdfObserver"].group(), env, steps=10), ["0 0 0"])


def test_missing_package_no_python_or_wrong_guid_is_a_clear_instantiation_error(host: Path, probe: Unpacked,
                                                                                unpacked: dict[str, Unpacked]) -> None:
    missing = run_host(host, probe.group(), host_env(PROBE_IMPORT="fascdf_not_installed"), steps=1)
    assert missing.returncode == 1 and "fmi2Instantiate failed" in missing.stderr
    assert "ModuleNotFoundError: No module named 'fascdf_not_installed'" in missing.stderr
    assert (f"[the FMU runs in {sys.executable} (found as FASCDF_PYTHON): install fascdf_not_installed there "
            f"({sys.executable} -m pip install fascdf_not_installed)") in missing.stderr
    no_python = run_host(host, unpacked["CdfObserver"].group(), host_env(FASCDF_PYTHON="/nonexistent/python3"),
                         steps=1)
    assert no_python.returncode == 1 and "fmi2Instantiate failed" in no_python.stderr
    assert "FASCDF_PYTHON=/nonexistent/python3 cannot be run (No such file or directory)" in no_python.stderr
    wrong = unpacked["CdfObserver"].group()
    wrong[2] = "{00000000-0000-0000-0000-000000000000}"
    mismatch = run_host(host, wrong, host_env(), steps=1)
    assert mismatch.returncode == 1 and "fmi2Instantiate: guid {00000000-" in mismatch.stderr
    assert "does not match this FMU's modelDescription.xml" in mismatch.stderr


# -- baseline: the same host with pythonfmu's stock binary ----------------------------------------
def test_baseline_stock_binary_needs_preload_aborts_at_exit_and_is_fatal(host: Path,
                                                                         stock: dict[str, Unpacked]) -> None:
    unloadable = run_host(host, stock["Manipulator"].group(), host_env(), steps=1)
    assert unloadable.returncode == 1 and "undefined symbol: _Py_NoneStruct" in unloadable.stderr
    # heap corruption is detected by chance: 2 to 4 of 5 runs abort here, so 8 runs, at least one
    preloaded = [run_host(host, stock["CdfObserver"].group(), host_env(preload=True)) for _ in range(8)]
    aborted = [r for r in preloaded if r.returncode == -signal.SIGABRT and "corrupted" in r.stderr]
    print(f"stock CdfObserver with LD_PRELOAD: {len(aborted)} of {len(preloaded)} runs aborted after 'done' "
          f"(exit statuses {[r.returncode for r in preloaded]})")
    assert aborted and all(r.stdout.splitlines()[-1] == "done" for r in preloaded)
    fatal = run_host(host, stock["CdfObserver"].group(alpha=0.5) + ["expect-init", "3"], host_env(preload=True))
    assert "init 0 0 0 status 4" in fatal.stdout.splitlines() and fatal.returncode != 0
