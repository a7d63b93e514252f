"""The FMI contract, the same for every FMU the build writes: a scripted native host
(tests/native/fmi2_conformance.c, fmi3_conformance.c on the sequences of conformance_sequences.h) runs
the same call sequences on each of the 13 FMUs (the three blocks and RigInterface with
fascdf's pythonfmu runtime, FMI 2; the three blocks, FMI 3; the compiled twins, FMI 2 and 3)
and requires the status the standard gives each call (where it leaves a choice: the one
c/fmu/fmi_contract.h documents) and the same statuses, and values, from both twins.

The hosts dlopen the binaries (RTLD_NOW | RTLD_LOCAL) with no Python of their own, one
process per FMU, every sequence on fresh instances; a crash shows as missing sequences.
"""
from __future__ import annotations

import math
import os
import re
import shutil
import socket
import subprocess
import sys
import zipfile
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description

from fascdf.tools.build.blocks import PROJECT_ROOT

NATIVE = Path(__file__).parent / "native"
INCLUDE = PROJECT_ROOT / "c" / "include"
TIMEOUT = 300
OK, DISCARD, ERROR = 0, 2, 3
#: Per block: a Real input, a Real output, a fixed Real parameter and a value of it the block refuses.
PROBES = {"Manipulator": ("u", "y", "a", "0.0"), "CdfObserver": ("y", "d1_hat", "alpha", "0.5"),
          "FasController": ("y", "u", "r", "0.5"), "RigInterface": ("u", "y", "reply_timeout", "-1.0")}
BLOCKS = ("Manipulator", "CdfObserver", "FasController")

_I = [OK]                    # an instance
_INIT = [OK, OK, OK]         # enter, the start values, exit
#: What the standard requires of each sequence (conformance_sequences.h), both versions.
COMMON = {
    "normal_run": _I + _INIT + [OK, OK] * 3 + [OK, OK],
    "get_in_instantiated": _I + [ERROR],
    "step_in_instantiated": _I + [ERROR],
    "step_in_initialization": _I + [OK, ERROR],
    "enter_twice": _I + [OK, ERROR],
    "exit_twice": _I + _INIT + [ERROR],
    "terminate_in_instantiated": _I + [ERROR],
    "terminate_in_initialization": _I + [OK, ERROR],
    "after_terminate": _I + _INIT + [OK, OK, OK, ERROR] + _I + _INIT + [OK, ERROR] + _I + _INIT + [OK, ERROR],
    "null_arrays": _I + [OK, ERROR] + _I + [OK, ERROR] + _I + _INIT + [OK, OK, ERROR]
                   + (_I + _INIT + [ERROR]) * 3,
    "unknown_value_references": _I + _INIT + [ERROR] + _I + [OK, ERROR] + _I + _INIT + [ERROR],
    "wrong_types": _I + _INIT + [ERROR] + _I + [OK, ERROR],
    "set_what_cannot_be_set": _I + _INIT + [ERROR] + _I + [OK, ERROR] + _I + _INIT + [ERROR],
    "nan_input": _I + _INIT + [OK, OK, DISCARD, OK, OK, OK, OK] + _INIT + [OK]
                 + _I + _INIT + [OK, DISCARD, ERROR, ERROR],
    "bad_parameter": _I + [OK, OK, OK, ERROR, OK, ERROR, OK] + _INIT + [OK, OK] + _I + [OK, OK, OK, ERROR],
    "reset_and_reuse": _I + (_INIT + [OK, OK] * 3 + [OK, OK]) * 2,
    "communication_points": _I + _INIT + [OK, ERROR] + _I + _INIT + [OK, OK, ERROR] + _I + _INIT + [OK, OK, OK],
    "bad_steps": (_I + _INIT + [ERROR]) * 6,
    "huge_step": _I + _INIT + [OK],
    "wrong_token_and_fmu_state": [ERROR] + _I + _INIT + [ERROR],
    "free_in_every_state": _I + _I + [OK] + _I + _INIT + [OK],
    "instance_names": [ERROR, ERROR, ERROR, OK],  # NULL, "", " \t": no instance; " a name "
    "debug_logging": _I + [OK, OK, OK, ERROR, ERROR] + _I + [ERROR] + _I + [ERROR],
    "empty_requests": _I + _INIT + [OK, OK, ERROR, ERROR] + _I + [ERROR],
    "unsupported_call": _I + _INIT + [ERROR, ERROR, OK],
    "start_time": _I + _INIT + [ERROR] + _I + _INIT + [OK],
}
OWN = {
    2: {"setup_experiment": _I + [ERROR] + _I + _INIT + [ERROR],
        "status_queries": _I + [ERROR] + _I + _INIT + [OK, OK, OK, DISCARD, DISCARD, ERROR] + _I + _INIT + [ERROR]},
    3: {"values_and_time": _I + _INIT + [ERROR] + _I + _INIT + [ERROR] + _I + [ERROR],
        "step_results": _I + _INIT + [OK, ERROR]},
}
#: Where a block's numbers make the standard's answer differ: a plant step of 1e6 s would take
#: more internal steps than the cap (plant_fmu, c/manipulator), so it is refused at once.
EXCEPTIONS = {("Manipulator", "huge_step"): _I + _INIT + [ERROR]}
#: Values both twins must give alike (and these, where the standard fixes them).
FIXED_VALUES = {("nan_input", "terminated"): 1.0, ("nan_input", "last_successful_time"): 1e-3,
                ("reset_and_reuse", "difference"): 0.0, ("status_queries", "terminated"): 0.0,
                ("status_queries", "last_successful_time"): 1e-3, ("step_results", "terminate"): 0.0,
                ("step_results", "early_return"): 0.0, ("step_results", "last_successful_time"): 1e-3}

pytestmark = pytest.mark.skipif(shutil.which("cc") is None or not sys.platform.startswith("linux"),
                                reason="needs a C compiler on Linux")


@dataclass
class Run:
    statuses: dict[str, list[int]]
    values: dict[tuple[str, str], float]
    stderr: str


def expected(block: str, version: int) -> dict[str, list[int]]:
    table = {**COMMON, **OWN[version]}
    return {name: EXCEPTIONS.get((block, name), statuses) for name, statuses in table.items()}


def build_host(version: int, folder: Path, extra: tuple[str, ...] = ()) -> Path:
    binary = folder / f"fmi{version}_conformance"
    done = subprocess.run(["cc", "-std=c99", "-D_POSIX_C_SOURCE=200809L", "-Wall", "-Wextra", "-Werror", "-O1",
                           *extra, f"-I{INCLUDE / f'fmi{version}'}", str(NATIVE / f"fmi{version}_conformance.c"),
                           "-o", str(binary), "-ldl", "-lm"], capture_output=True, text=True, timeout=TIMEOUT)
    assert done.returncode == 0, done.stderr
    return binary


def host_arguments(fmu: Path, folder: Path, block: str, starts: dict[str, str] | None = None) -> list[str]:
    """LIBRARY TOKEN RESOURCES INPUT OUTPUT PARAMETER BAD [kind VR VALUE]... for the host."""
    with zipfile.ZipFile(fmu) as archive:
        archive.extractall(folder)
    md = read_model_description(str(fmu))
    version = int(md.fmiVersion[0])
    platform = "linux64" if version == 2 else "x86_64-linux"
    library = folder / "binaries" / platform / f"{md.coSimulation.modelIdentifier}.so"
    resources = (folder / "resources").as_uri() if version == 2 else str(folder / "resources") + "/"
    variables = {v.name: v for v in md.modelVariables}
    input_name, output_name, parameter, bad = PROBES[block]
    words = [str(library), md.guid, resources, *(str(variables[n].valueReference)
                                                 for n in (input_name, output_name, parameter)), bad]
    for name, value in (starts or {}).items():
        kind = {"Real": "real", "Float64": "real", "Integer": "integer", "Int32": "integer"}.get(
            variables[name].type, "string")
        words += [kind, str(variables[name].valueReference), value]
    return words


def run_conformance(host: Path, arguments: list[str], env: dict[str, str] | None = None,
                    only: tuple[str, ...] = ()) -> Run:
    done = subprocess.run([str(host), *arguments, *(("only", *only) if only else ())], capture_output=True,
                          text=True, timeout=TIMEOUT, env=env, check=False)
    statuses, values = {}, {}
    for line in done.stdout.splitlines():
        fields = line.split()
        if fields[:1] == ["SEQ"]:
            statuses[fields[1]] = [int(x) for x in fields[2:]]
        elif fields[:1] == ["VALUE"]:
            values[(fields[1], fields[2])] = float(fields[3])
    assert done.returncode == 0 and done.stdout.endswith("done\n"), (
        f"host exit status {done.returncode} after {list(statuses)}\n{done.stderr[-3000:]}")
    return Run(statuses, values, done.stderr)


def python_env() -> dict[str, str]:
    """No help for the FMU to find Python but the site-packages it was built with."""
    import site

    env = {k: v for k, v in os.environ.items()
           if k not in ("LD_PRELOAD", "PYTHONPATH", "PYTHONHOME") and not k.startswith("FASCDF_")}
    env["FASCDF_PYTHON_SITE_PACKAGES"] = ":".join(site.getsitepackages())
    return env


@pytest.fixture(scope="module")
def hosts(tmp_path_factory: pytest.TempPathFactory) -> dict[int, Path]:
    folder = tmp_path_factory.mktemp("conformance_hosts")
    return {version: build_host(version, folder) for version in (2, 3)}


@pytest.fixture(scope="module")
def runs(hosts: dict[int, Path], python_dirs: dict[int, Path], compiled_dirs: dict[int, Path],
         tmp_path_factory: pytest.TempPathFactory) -> dict[tuple[str, int, str], Run]:
    """(block, FMI version, "python" or "compiled") -> the sequences' results; the 12 block FMUs."""
    root = tmp_path_factory.mktemp("conformance")
    results = {}
    for version in (2, 3):
        for block in BLOCKS:
            for kind, fmu in (("python", python_dirs[version] / f"{block}.fmu"),
                              ("compiled", compiled_dirs[version] / f"{block}C.fmu")):
                arguments = host_arguments(fmu, root / f"{kind}{version}" / block, block)
                results[(block, version, kind)] = run_conformance(
                    hosts[version], arguments, python_env() if kind == "python" else {"PATH": "/usr/bin:/bin"})
    return results


@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("block", BLOCKS)
def test_both_twins_return_the_standards_statuses(runs: dict[tuple[str, int, str], Run], block: str,
                                                   version: int) -> None:
    python, compiled = runs[(block, version, "python")], runs[(block, version, "compiled")]
    want = expected(block, version)
    for kind, run in (("python", python), ("compiled", compiled)):
        wrong = {name: run.statuses.get(name) for name, statuses in want.items() if run.statuses.get(name) != statuses}
        assert not wrong, f"{kind} twin: {wrong}\nexpected {[want[n] for n in wrong]}\n{run.stderr[-3000:]}"
    assert python.statuses == compiled.statuses
    assert python.values.keys() == compiled.values.keys()
    for key, value in python.values.items():
        assert value == compiled.values[key] or (key[1] == "output" and math.isclose(value, compiled.values[key],
                                                                                     rel_tol=1e-12)), key
        if key in FIXED_VALUES:
            assert value == FIXED_VALUES[key], key


@pytest.mark.parametrize("version", [2, 3])
def test_every_error_is_logged_with_the_function_named(runs: dict[tuple[str, int, str], Run], version: int) -> None:
    for (block, v, kind), run in runs.items():
        if v != version:
            continue
        for message in ("currentCommunicationPoint", "communicationStepSize", "stop time"):
            assert message in run.stderr, (block, kind, message)


def test_rig_interface_follows_the_same_contract(hosts: dict[int, Path], fmu_dir: Path, rig_port: int,
                                                 tmp_path: Path) -> None:
    arguments = host_arguments(fmu_dir / "RigInterface.fmu", tmp_path / "rig", "RigInterface",
                               {"port": str(rig_port), "dead_timeout": "2.0"})
    run = run_conformance(hosts[2], arguments, python_env(),
                          only=tuple(n for n in expected("RigInterface", 2) if n != "huge_step"))
    want = expected("RigInterface", 2)
    wrong = {name: statuses for name, statuses in run.statuses.items() if statuses != want[name]}
    assert not wrong, f"{wrong}\n{run.stderr[-3000:]}"


@pytest.mark.parametrize("version", [2, 3])
def test_a_gain_that_overflows_fails_initialisation_in_both_twins(hosts: dict[int, Path], python_dirs: dict[int, Path],
                                                                   compiled_dirs: dict[int, Path], tmp_path: Path,
                                                                   version: int) -> None:
    """alpha = 1e300 passes alpha >= 1, but (s + alpha)^n overflows: the gain is not finite."""
    for kind, fmu in (("python", python_dirs[version] / "CdfObserver.fmu"),
                      ("compiled", compiled_dirs[version] / "CdfObserverC.fmu")):
        arguments = host_arguments(fmu, tmp_path / kind, "CdfObserver")
        arguments[6] = "1e300"
        run = run_conformance(hosts[version], arguments, python_env() if kind == "python" else None,
                              only=("bad_parameter",))
        assert run.statuses["bad_parameter"] == COMMON["bad_parameter"], (kind, run.stderr[-2000:])
        assert "alpha = 1e+300 gives a non-finite observer gain L; choose a smaller alpha" in run.stderr, kind


#: alpha whose gain L is finite (its largest entry ~ alpha^4 = 1e160) while exp((F - L C) h) of the
#: step comes out non-finite in both twins' matrix exponentials (measured on the paper's model, q = 2:
#: SciPy's expm gives finite ones up to alpha ~ 1e30 at h = 1e-3, the compiled la_expm up to ~3e6)
HUGE_GAIN_ALPHA = "1e40"
PROPAGATOR_MESSAGE = ("alpha = 1e+40 with the step h = 0.001 s gives a non-finite propagator exp((F - L C) h); "
                      "choose a smaller alpha or a shorter step")


def test_the_observer_core_refuses_a_non_finite_propagator() -> None:
    """The pure module: the gain is finite, the discretisation of the step is not."""
    from paper_loop import PAPER_S as S
    from paper_loop import PAPER_W as W

    from fascdf_common.manipulator import ManipulatorParameters
    from observer_fmu.cdf_observer import (
        ManipulatorObserver,
        ObserverDesignError,
        SampledCdfObserver,
        check_propagator,
        design_observer,
    )

    design = design_observer(2, W, S, alpha=float(HUGE_GAIN_ALPHA))
    assert np.all(np.isfinite(design.L)) and np.max(np.abs(design.L)) > 1e150
    with pytest.raises(ObserverDesignError, match=re.escape(PROPAGATOR_MESSAGE)):
        ManipulatorObserver(ManipulatorParameters(), W, S, h=1e-3, alpha=float(HUGE_GAIN_ALPHA))
    with pytest.raises(ObserverDesignError, match="non-finite propagator"):
        SampledCdfObserver(design, lambda y: np.zeros(2), lambda y: 1.0, h=1e-3)
    check_propagator(2.0, 1e-3, (np.eye(2), np.zeros((2, 2))))  # finite: no error
    with pytest.raises(ObserverDesignError, match="^the gain L with the step h = 0.5 s"):
        check_propagator(None, 0.5, (np.eye(2), np.array([[0.0, np.inf]])))


@pytest.mark.parametrize("version", [2, 3])
def test_a_propagator_that_overflows_is_an_error_of_the_first_step_in_both_twins(
        hosts: dict[int, Path], python_dirs: dict[int, Path], compiled_dirs: dict[int, Path], tmp_path: Path,
        version: int) -> None:
    """The step size is known only at the first doStep, so that is where the propagator is
    checked: an Error naming alpha, the step and the fix, the instance then in the Error state
    (before: a Discard of NaN estimates from the compiled twin, an exception from the Python one)."""
    for kind, fmu in (("python", python_dirs[version] / "CdfObserver.fmu"),
                      ("compiled", compiled_dirs[version] / "CdfObserverC.fmu")):
        arguments = host_arguments(fmu, tmp_path / kind, "CdfObserver", {"alpha": HUGE_GAIN_ALPHA})
        run = run_conformance(hosts[version], arguments, python_env() if kind == "python" else None,
                              only=("normal_run",))
        assert run.statuses["normal_run"] == _I + _INIT + [OK, ERROR] + [ERROR, ERROR] * 2 + [OK, ERROR], (
            kind, run.stderr[-2000:])
        assert PROPAGATOR_MESSAGE in run.stderr, (kind, run.stderr[-2000:])


def test_rig_interface_without_a_rig_is_an_error_and_says_so(hosts: dict[int, Path], fmu_dir: Path,
                                                             tmp_path: Path) -> None:
    """No rig on the port: the first step is an Error (not a Discard), logged as one; the
    instance is then in the Error state (only gets, reset and free)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:  # a port nobody listens on
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    arguments = host_arguments(fmu_dir / "RigInterface.fmu", tmp_path / "rig", "RigInterface",
                               {"port": str(port), "dead_timeout": "0.2", "reply_timeout": "0.05"})
    run = run_conformance(hosts[2], arguments, python_env(), only=("normal_run",))
    assert run.statuses["normal_run"] == _I + _INIT + [OK, ERROR] + [ERROR, ERROR] * 2 + [OK, ERROR], run.stderr[-3000:]
    assert re.search(r"status 3 logStatusError\] RigInterface: configuration failed: ", run.stderr), run.stderr[-3000:]


# -- the same sequences under AddressSanitizer and UndefinedBehaviorSanitizer -----------------------------
SANITIZE = ("-fsanitize=address,undefined", "-fno-sanitize-recover=all", "-fno-omit-frame-pointer", "-g", "-O1")


def sanitized_compiled(fmu: Path, folder: Path, block: str) -> list[str]:
    """Host arguments for the FMU's shipped sources/ compiled with the sanitizers."""
    arguments = host_arguments(fmu, folder, block)
    library = folder / "sanitized.so"
    done = subprocess.run(["cc", *SANITIZE, "-fPIC", "-shared", "-std=c99", "-ffp-contract=off",
                           *sorted(str(p) for p in (folder / "sources").glob("*.c")), "-o", str(library), "-lm"],
                          capture_output=True, text=True, timeout=TIMEOUT)
    assert done.returncode == 0, done.stderr
    return [str(library), *arguments[1:]]


def sanitized_runtime(version: int, folder: Path) -> Path:
    """fascdf's pythonfmu runtime compiled with the sanitizers (one library serves every block)."""
    from fascdf.tools.build import runtime

    folder.mkdir(parents=True, exist_ok=True)
    library = folder / f"runtime{version}.so"
    done = subprocess.run(["cc", *SANITIZE, "-fPIC", "-shared", "-std=c99", f"-I{runtime.RUNTIME_SOURCE_DIR}",
                           f"-I{runtime.HEADERS[version]}", f"-I{runtime.SHARED_HEADER_DIR}",
                           *(str(runtime.RUNTIME_SOURCE_DIR / n) for n in runtime.SOURCES[version]),
                           *(str(p) for p in runtime.SHARED_SOURCES),
                           "-o", str(library), "-ldl", "-lpthread"], capture_output=True, text=True, timeout=TIMEOUT)
    assert done.returncode == 0, done.stderr
    return library


def sanitized_runs(host: Path, runtime_library: Path, python_fmu: Path, compiled_fmu: Path, folder: Path,
                   block: str) -> tuple[Run, Run]:
    """Both twins of a block under the sanitizers: (compiled, python)."""
    compiled = run_conformance(host, sanitized_compiled(compiled_fmu, folder / "compiled", block),
                               {"PATH": "/usr/bin:/bin", "ASAN_OPTIONS": "detect_leaks=1:abort_on_error=1",
                                "UBSAN_OPTIONS": "print_stacktrace=1"})
    arguments = host_arguments(python_fmu, folder / "python", block)
    shutil.copyfile(runtime_library, arguments[0])
    python = run_conformance(host, arguments, {**python_env(), "ASAN_OPTIONS": "detect_leaks=0:abort_on_error=1",
                                               "UBSAN_OPTIONS": "print_stacktrace=1"})
    return compiled, python


@pytest.mark.slow
@pytest.mark.parametrize("version", [2, 3])
def test_the_sequences_run_clean_under_the_sanitizers(python_dirs: dict[int, Path], compiled_dirs: dict[int, Path],
                                                      tmp_path: Path, version: int) -> None:
    """Every sequence on both twins of every block, host and FMU built with
    -fsanitize=address,undefined: no report (a report aborts the host), the same statuses.
    Leaks are checked for the compiled twins; the runtime never finalises Python (by design),
    so its interpreter's memory is left to the process exit."""
    host = build_host(version, tmp_path, SANITIZE)
    runtime_library = sanitized_runtime(version, tmp_path / "runtime")
    with ThreadPoolExecutor(max_workers=2) as pool:  # two cores
        runs = dict(zip(BLOCKS, pool.map(
            lambda block: sanitized_runs(host, runtime_library, python_dirs[version] / f"{block}.fmu",
                                         compiled_dirs[version] / f"{block}C.fmu", tmp_path / block, block), BLOCKS)))
    for block, (compiled, python) in runs.items():
        for run in (compiled, python):
            assert "Sanitizer" not in run.stderr and "runtime error" not in run.stderr, run.stderr[-3000:]
        assert compiled.statuses == python.statuses == expected(block, version), block
