"""fascdf's runtime in the FMI 3 builds (`fascdf build --fmi 3`), in place of pythonfmu3's binary.

tests/native/fmi3_runtime_host.c is a C-only FMI 3 importer (dlopen(RTLD_NOW | RTLD_LOCAL), nothing
preloaded). The baseline is the same host with pythonfmu3's own binary.
"""
from __future__ import annotations

import math
import os
import shutil
import subprocess
import sys
import sysconfig
import zipfile
from dataclasses import dataclass
from pathlib import Path

import pytest
from fmpy import read_model_description

from fascdf.fmi.loader import open_instance, read_interface
from fascdf.fmi.status import FmiCallError
from fascdf.tools.build.blocks import PROJECT_ROOT
from fascdf.tools.build.pythonfmu3 import build_all_fmi3
from fascdf.tools.build.runtime import RUNTIME_MARKER

HOST_SOURCE = Path(__file__).parent / "native" / "fmi3_runtime_host.c"
FMI3_HEADERS = PROJECT_ROOT / "c" / "include" / "fmi3"
LIBPYTHON = Path(sysconfig.get_config_var("LIBDIR")) / sysconfig.get_config_var("LDLIBRARY")
BLOCKS = ("Manipulator", "CdfObserver", "FasController")
STEPS, STEP = 1000, 1e-3
RUNS_IN_A_ROW = 5

pytestmark = pytest.mark.skipif(shutil.which("cc") is None or not LIBPYTHON.is_file(),
                                reason="needs a C compiler and a shared libpython")


@dataclass
class Unpacked3:
    library: str
    token: str
    resources: str
    vrs: dict[str, int]
    inputs: list[str]
    outputs: list[str]

    def args(self, **starts: float) -> list[str]:
        words = [self.library, self.token, self.resources, str(STEPS), str(STEP)]
        for name, value in starts.items():
            words += ["real", str(self.vrs[name]), str(value)]
        for name in self.inputs:
            words += ["input", str(self.vrs[name])]
        for name in self.outputs:
            words += ["output", str(self.vrs[name])]
        return words


def unpack3(fmu: Path, folder: Path) -> Unpacked3:
    with zipfile.ZipFile(fmu) as archive:
        archive.extractall(folder)
    md = read_model_description(str(fmu))
    scalar = [v for v in md.modelVariables if v.type == "Float64" and not v.dimensions]
    return Unpacked3(str(folder / "binaries" / "x86_64-linux" / f"{md.coSimulation.modelIdentifier}.so"), md.guid,
                     f"{folder / 'resources'}/", {v.name: v.valueReference for v in md.modelVariables},
                     [v.name for v in scalar if v.causality == "input"],
                     [v.name for v in scalar if v.causality == "output"])


def host_env(preload: bool = False) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items()
           if k not in ("LD_PRELOAD", "PYTHONPATH", "PYTHONHOME") and not k.startswith("FASCDF_")}
    env["FASCDF_PYTHON"] = sys.executable
    env["MALLOC_PERTURB_"] = "165"  # freed memory overwritten: a use after free fails every time
    if preload:
        env["LD_PRELOAD"] = str(LIBPYTHON)
    return env


def run_host(host: Path, args: list[str], env: dict[str, str]) -> subprocess.CompletedProcess:
    return subprocess.run([str(host), *args], capture_output=True, text=True, env=env, timeout=120, check=False)


@pytest.fixture(scope="module")
def host(tmp_path_factory: pytest.TempPathFactory) -> Path:
    binary = tmp_path_factory.mktemp("host3") / "fmi3_runtime_host"
    subprocess.run(["cc", "-std=c99", "-Wall", "-Wextra", "-Werror", "-O1", f"-I{FMI3_HEADERS}", str(HOST_SOURCE),
                    "-o", str(binary), "-ldl", "-lm"], check=True)
    return binary


@pytest.fixture(scope="module")
def built3(fmu3_dir: Path, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """runtime -> folder of the three FMI 3 FMUs (fascdf's runtime: the session's build)."""
    stock = tmp_path_factory.mktemp("fmi3_stock")
    build_all_fmi3(stock, runtime="pythonfmu")
    return {"fascdf": fmu3_dir, "pythonfmu": stock}


@pytest.fixture(scope="module")
def unpacked3(built3: dict[str, Path], tmp_path_factory: pytest.TempPathFactory) -> dict[tuple[str, str], Unpacked3]:
    root = tmp_path_factory.mktemp("fmi3_unpacked")
    return {(runtime, name): unpack3(built3[runtime] / f"{name}.fmu", root / runtime / name)
            for runtime in built3 for name in BLOCKS}


def test_fmi3_build_carries_the_runtime(built3: dict[str, Path]) -> None:
    for name in BLOCKS:
        with zipfile.ZipFile(built3["fascdf"] / f"{name}.fmu") as ours, \
                zipfile.ZipFile(built3["pythonfmu"] / f"{name}.fmu") as theirs:
            entry = f"binaries/x86_64-linux/{name}.so"
            assert RUNTIME_MARKER in ours.read(entry) and RUNTIME_MARKER not in theirs.read(entry)
            assert [n for n in ours.namelist() if ours.read(n) != theirs.read(n)] == [entry]


@pytest.mark.parametrize("name", BLOCKS)
def test_fmi3_block_runs_in_the_native_host_several_times(host: Path, unpacked3: dict, name: str) -> None:
    runs = [run_host(host, unpacked3[("fascdf", name)].args(), host_env()) for _ in range(RUNS_IN_A_ROW)]
    for result in runs:
        assert result.returncode == 0, result.stderr[-3000:]
        lines = result.stdout.splitlines()
        assert lines[0] == "init status 0" and lines[-2:] == ["freed", "done"]
        rows = [line for line in lines if line.startswith("out ")]
        assert len(rows) == STEPS and all(math.isfinite(float(v)) for v in rows[-1].split()[2:])
        assert "corrupted" not in result.stderr
    assert all(r.stdout == runs[0].stdout for r in runs)


def test_fmi3_plant_in_the_native_host_equals_the_fmi2_plant(host: Path, unpacked3: dict, fmu_dir: Path,
                                                             tmp_path: Path) -> None:
    """The FMI 3 plant stepped by the C host matches the FMI 2 plant stepped through fmpy."""
    plant3 = unpacked3[("fascdf", "Manipulator")]
    result = run_host(host, plant3.args(), host_env())
    assert result.returncode == 0, result.stderr[-2000:]
    rows3 = [[float(v) for v in line.split()[2:]] for line in result.stdout.splitlines() if line.startswith("out ")]
    plant2 = open_instance(read_interface(fmu_dir / "Manipulator.fmu", "test", "fmu"), "plant2", tmp_path)
    plant2.call("setupExperiment", None, 0.0)
    plant2.call("enterInitializationMode")
    plant2.call("exitInitializationMode")
    uvrs, u, m = plant2.real_buffers(["u"])
    vrs, values, n = plant2.real_buffers(plant3.outputs)
    worst = 0.0
    for k in range(STEPS):
        u[0] = 0.1 + 0.5 * math.sin(3.0 * (k * STEP))  # as the host computes it
        plant2.set_reals(uvrs, u, m)
        plant2.do_step(k * STEP, STEP)
        plant2.get_reals(vrs, values, n)
        worst = max(worst, max(abs(a - b) for a, b in zip(values, rows3[k], strict=True)))
    plant2.free()
    print(f"max |FMI 3 (native host) - FMI 2 (fmpy)| over {STEPS} steps: {worst:.3e}")
    assert worst == 0.0  # the same Python code computes both


@pytest.mark.parametrize("name, parameter, value", [("CdfObserver", "alpha", 0.5), ("FasController", "r", 0.5)])
def test_fmi3_invalid_parameter_is_fmi3error_and_the_host_carries_on(host: Path, unpacked3: dict, name: str,
                                                                     parameter: str, value: float) -> None:
    result = run_host(host, unpacked3[("fascdf", name)].args(**{parameter: value}) + ["expect-init", "3"],
                      host_env())
    assert result.returncode == 0 and result.stdout.splitlines() == ["init status 3", "freed", "done"], result.stderr
    assert f"{name}: invalid parameters: {parameter} must be" in result.stderr
    assert "fmi3ExitInitializationMode: ParameterError: " in result.stderr


def test_fmi3_error_in_process_is_fmi3error(built3: dict[str, Path], tmp_path: Path) -> None:
    observer = open_instance(read_interface(built3["fascdf"] / "CdfObserver.fmu", "test", "fmu"), "obs3", tmp_path)
    observer.call("enterInitializationMode")
    observer.set_value("alpha", 0.5)
    with pytest.raises(FmiCallError) as failure:
        observer.call("exitInitializationMode")
    assert failure.value.status == 3
    assert any("alpha must be" in m for m in observer.messages)
    observer.free()


def test_fmi3_baseline_stock_binary(host: Path, unpacked3: dict) -> None:
    unloadable = run_host(host, unpacked3[("pythonfmu", "CdfObserver")].args(), host_env())
    assert unloadable.returncode == 1 and "undefined symbol" in unloadable.stderr
    fatal = run_host(host, unpacked3[("pythonfmu", "CdfObserver")].args(alpha=0.5) + ["expect-init", "3"],
                     host_env(preload=True))
    print(f"stock pythonfmu3, alpha = 0.5, LD_PRELOAD: exit {fatal.returncode}, {fatal.stdout.splitlines()[:1]}")
    assert fatal.stdout.splitlines()[0] == "init status 4"  # Fatal, not Error
