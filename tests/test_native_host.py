"""Our Python FMUs in a native (non-Python) importer: a small C host stands for a vendor tool.

Without libpython3.X.so preloaded the FMU binary does not even load (its Python symbols are
unresolved); with it preloaded the FMU runs and gives the same numbers as in fmpy. pythonfmu
0.7.0 then aborts at process exit once numpy was imported by the FMU (interpreter
finalisation; upstream, also with a three-line numpy FMU) - after all results are out.
The C plant (ManipulatorC.fmu) needs no Python at all.
"""
from __future__ import annotations

import os
import shutil
import subprocess
import sysconfig
import zipfile
from pathlib import Path

import fmpy
import pytest
from fmpy import read_model_description

from plant_fmu.manipulator import ManipulatorPlant

HOST_SOURCE = Path(__file__).parent / "native" / "fmi2_host.c"
LIBPYTHON = Path(sysconfig.get_config_var("LIBDIR")) / sysconfig.get_config_var("LDLIBRARY")

pytestmark = pytest.mark.skipif(shutil.which("cc") is None or not LIBPYTHON.is_file(),
                                reason="needs a C compiler and a shared libpython")


@pytest.fixture(scope="module")
def host(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("host")
    binary = folder / "fmi2_host"
    headers = Path(fmpy.__file__).parent / "c-code"
    subprocess.run(["cc", "-std=c99", "-Wall", "-Wextra", "-Werror", "-O1", f"-I{headers}",
                    str(HOST_SOURCE), "-o", str(binary), "-ldl"], check=True)
    return binary


def unpack(fmu: Path, folder: Path) -> tuple[Path, str, str]:
    with zipfile.ZipFile(fmu) as archive:
        archive.extractall(folder)
    md = read_model_description(str(fmu))
    library = folder / "binaries" / "linux64" / f"{md.coSimulation.modelIdentifier}.so"
    return library, md.guid, (folder / "resources").as_uri()


def run_host(host: Path, fmu: Path, folder: Path, variable: str, preload: bool) -> subprocess.CompletedProcess:
    library, guid, resources = unpack(fmu, folder)
    vr = next(v.valueReference for v in read_model_description(str(fmu)).modelVariables if v.name == variable)
    env = {k: v for k, v in os.environ.items() if k not in ("LD_PRELOAD", "PYTHONPATH")}
    if preload:
        env["LD_PRELOAD"] = str(LIBPYTHON)
    return subprocess.run([str(host), str(library), guid, resources, str(vr)], capture_output=True, text=True,
                          env=env, cwd=folder, timeout=120)


def test_python_fmu_needs_libpython_preloaded(host: Path, fmu_dir: Path, tmp_path: Path) -> None:
    result = run_host(host, fmu_dir / "Manipulator.fmu", tmp_path, "y", preload=False)
    assert result.returncode != 0
    assert "dlopen failed" in result.stderr and "undefined symbol" in result.stderr


def test_python_fmu_runs_in_native_host_with_preload(host: Path, fmu_dir: Path, tmp_path: Path) -> None:
    result = run_host(host, fmu_dir / "Manipulator.fmu", tmp_path, "y", preload=True)
    lines = [line for line in result.stdout.splitlines() if line.startswith("value(0.1) = ")]
    assert lines, result.stdout + result.stderr
    plant = ManipulatorPlant()
    for k in range(100):
        plant.advance(k * 1e-3, 1e-3, 0.0)
    assert float(lines[0].split("=")[1]) == pytest.approx(plant.y, abs=1e-14)
    assert "freed" in result.stdout  # terminate and free returned; a crash, if any, is at process exit
