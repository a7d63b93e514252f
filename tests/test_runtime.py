"""fascdf's runtime for pythonfmu FMUs (c/pythonfmu_runtime) in Python hosts, and how it is built.

In a Python host (fmpy, the master, a sweep worker) the runtime joins the host's interpreter.
A Python exception in a slave is fmi2Error and the instance is freed, so failing FMUs now run
in the pytest process itself; `fascdf run` with an FMU failing at initialisation never aborts;
sweep workers no longer need their exit guard for these FMUs. The native (C) host is in
tests/test_native_host.py.
"""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
import zipfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest
from runtime_probe import build_probe

from fascdf.fmi.loader import open_instance, read_interface
from fascdf.fmi.status import FmiCallError
from fascdf.tools.build import runtime as runtime_build
from fascdf.tools.build.blocks import BLOCKS, PROJECT_ROOT
from fascdf.tools.build.pythonfmu2 import build_block
from fascdf.tools.build.runtime import RUNTIME_MARKER, carries_stock_pythonfmu_binary

FMI_ERROR = 3
#: this environment's dask commands (not whichever `dask` is first on PATH)
DASK = (sys.executable, "-m")
RUNS_IN_A_ROW = 50


def linux_binary(fmu: Path) -> bytes:
    with zipfile.ZipFile(fmu) as archive:
        return next(archive.read(n) for n in archive.namelist() if n.startswith("binaries/linux64/"))


def scenario_copy(fmu_dir: Path, folder: Path) -> Path:
    text = (PROJECT_ROOT / "scenarios" / "paper_sim_d2.toml").read_text()
    target = folder / "paper_sim_d2.toml"
    target.write_text(text.replace('"{fmus}/', f'"{fmu_dir.as_posix()}/'))
    return target


@pytest.fixture(scope="module")
def probe_fmu(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return build_probe(tmp_path_factory.mktemp("probe"))


# -- building -------------------------------------------------------------------------------------
def test_build_puts_the_runtime_in_place_of_pythonfmus_binary_reproducibly(fmu_dir: Path, stock_fmu_dir: Path,
                                                                           tmp_path: Path,
                                                                           monkeypatch: pytest.MonkeyPatch) -> None:
    import pythonfmu

    plant = next(b for b in BLOCKS if b.fmu_name == "Manipulator")
    monkeypatch.setattr(runtime_build, "_COMPILED", {})  # compile again: the bytes must not change
    again = build_block(plant, tmp_path / "again")
    assert again.read_bytes() == (fmu_dir / "Manipulator.fmu").read_bytes()
    assert RUNTIME_MARKER in linux_binary(again) and not carries_stock_pythonfmu_binary(again)
    stock = stock_fmu_dir / "Manipulator.fmu"  # build_block(plant, ..., runtime="pythonfmu"), in conftest
    shipped = Path(pythonfmu.__file__).parent / "resources" / "binaries" / "linux64" / "libpythonfmu-export.so"
    assert linux_binary(stock) == shipped.read_bytes() and carries_stock_pythonfmu_binary(stock)
    with zipfile.ZipFile(again) as ours, zipfile.ZipFile(stock) as theirs:  # only the Linux binary differs
        untested = [n for n in theirs.namelist() if n.startswith("binaries/") and not n.startswith("binaries/linux64/")]
        assert "binaries/win64/Manipulator.dll" in untested  # pythonfmu's, never run here: not in ours
        assert ours.namelist() == [n for n in theirs.namelist() if n not in untested]
        assert [n for n in ours.namelist() if ours.read(n) != theirs.read(n)] == ["binaries/linux64/Manipulator.so"]


def test_python_fmus_carry_only_the_runtime_binary(fmu_dir: Path, fmu3_dir: Path) -> None:
    for fmu in [*sorted(fmu_dir.glob("*.fmu")), *sorted(fmu3_dir.glob("*.fmu"))]:
        if not carries_runtime(fmu):
            continue  # a compiled block's FMU
        with zipfile.ZipFile(fmu) as archive:
            binaries = [n for n in archive.namelist() if n.startswith("binaries/")]
        folder = "linux64" if fmu.parent == fmu_dir else "x86_64-linux"
        assert binaries == [f"binaries/{folder}/{fmu.stem}.so"], fmu


def carries_runtime(fmu: Path) -> bool:
    with zipfile.ZipFile(fmu) as archive:
        return "resources/slavemodule.txt" in archive.namelist()


def test_missing_compiler_is_one_clear_line(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                            capsys: pytest.CaptureFixture) -> None:
    from fascdf.cli import main

    monkeypatch.setattr(runtime_build, "_COMPILED", {})
    monkeypatch.setenv("CC", "/nonexistent/cc")
    assert main(["build", "--out", str(tmp_path / "out"), "--no-c"]) == 2
    error = capsys.readouterr().err.strip()
    assert error.startswith("error: ") and "C compiler not found" in error and "--runtime pythonfmu" in error
    assert "\n" not in error and not (tmp_path / "out" / "Manipulator.fmu").exists()


# -- in a Python host: errors are fmi2Error and the process carries on ----------------------------
def test_python_exceptions_are_fmi2error_in_process_and_instances_are_freed(fmu_paths: dict[str, Path],
                                                                             probe_fmu: Path, tmp_path: Path) -> None:
    observer = open_instance(read_interface(fmu_paths["CdfObserver"], "test", "fmu"), "observer", tmp_path)
    observer.call("setupExperiment", None, 0.0)
    observer.call("enterInitializationMode")
    observer.set_value("alpha", 0.5)
    with pytest.raises(FmiCallError) as failure:
        observer.call("exitInitializationMode")
    assert failure.value.status == FMI_ERROR
    assert any("fmi2ExitInitializationMode: ParameterError: alpha must be" in m for m in observer.messages)
    observer.free()

    probe = open_instance(read_interface(probe_fmu, "test", "fmu"), "probe", tmp_path)
    probe.call("setupExperiment", None, 0.0)
    probe.call("enterInitializationMode")
    probe.set_value("fail_at_step", 2)
    probe.call("exitInitializationMode")
    probe.do_step(0.0, 1e-3)
    probe.do_step(1e-3, 1e-3)
    with pytest.raises(FmiCallError) as failure:
        probe.do_step(2e-3, 1e-3)
    assert failure.value.status == FMI_ERROR
    assert any("fmi2DoStep: RuntimeError: probe failure at step 2" in m for m in probe.messages), probe.messages
    probe.free()

    # the same process goes on running FMUs, from another thread too (as a dask worker does)
    def run_plant() -> float:
        plant = open_instance(read_interface(fmu_paths["Manipulator"], "test", "fmu"), "plant", tmp_path)
        plant.call("setupExperiment", None, 0.0)
        plant.call("enterInitializationMode")
        plant.call("exitInitializationMode")
        vrs, values, n = plant.real_buffers(["y"])
        for k in range(10):
            plant.do_step(k * 1e-3, 1e-3)
        plant.get_reals(vrs, values, n)
        plant.free()
        return values[0]

    with ThreadPoolExecutor(max_workers=1) as pool:
        assert pool.submit(run_plant).result() == run_plant()


@pytest.mark.slow
def test_fascdf_run_with_an_fmu_failing_at_initialisation_never_aborts(fmu_dir: Path, tmp_path: Path) -> None:
    """50 `fascdf run`s in a row (two at a time); with pythonfmu's binary 3 of 31 aborted. The
    FMU fails its own check at initialisation (S = 0: Assumption 1), a value the master cannot
    refuse from the declared ranges."""
    scenario = scenario_copy(fmu_dir, tmp_path)
    command = [sys.executable, "-m", "fascdf", "run", str(scenario), "--set", "observer.S[2]=0",
               "--stop-time", "0.01", "--quiet", "--no-figures"]

    def run(k: int) -> subprocess.CompletedProcess:
        return subprocess.run([*command, "--out", str(tmp_path / f"run{k}")], capture_output=True, text=True,
                              timeout=300, check=False)

    with ThreadPoolExecutor(max_workers=2) as pool:
        results = list(pool.map(run, range(RUNS_IN_A_ROW)))
    codes = [r.returncode for r in results]
    print(f"exit codes of {RUNS_IN_A_ROW} runs: {sorted(set(codes))}")
    # a parameter the FMU refuses at initialisation is bad input: exit 2, no folder (issue 22.3)
    assert codes == [2] * RUNS_IN_A_ROW, [(r.returncode, r.stderr[-500:]) for r in results if r.returncode != 2]
    for result in results:
        assert "Assumption 1 violated" in result.stderr and "corrupted" not in result.stderr
        assert not Path(result.args[-1]).exists() and not Path(result.args[-1] + ".incomplete").exists()


# -- sweep workers --------------------------------------------------------------------------------
@pytest.mark.slow
def test_sweep_worker_closes_cleanly_without_the_exit_guard(fmu_dir: Path, tmp_path: Path) -> None:
    """A dask worker that ran our FMUs (failing runs included) closes without the guard, which
    is installed only for pythonfmu's stock binary (with it and no guard the worker logged
    "free(): corrupted unsorted chunks" at close, 3 of 3 times)."""
    from distributed import Client

    env = dict(os.environ, FASCDF_FMU_CACHE=str(tmp_path / "cache"), DASK_DISTRIBUTED__SCHEDULER__ALLOWED_FAILURES="0")
    scheduler_file = tmp_path / "scheduler.json"
    with open(tmp_path / "scheduler.log", "w") as scheduler_log, open(tmp_path / "worker.log", "w") as worker_log:
        processes = [subprocess.Popen([*DASK, "distributed.cli.dask_scheduler", "--host", "127.0.0.1", "--port", "0",
                                       "--no-dashboard", "--scheduler-file", str(scheduler_file)], cwd=tmp_path,
                                      env=env, stdout=scheduler_log, stderr=subprocess.STDOUT, start_new_session=True)]
        try:
            deadline = time.monotonic() + 60
            while not (scheduler_file.is_file() and scheduler_file.stat().st_size) and time.monotonic() < deadline:
                time.sleep(0.1)
            address = json.loads(scheduler_file.read_text())["address"]
            processes.append(subprocess.Popen([*DASK, "distributed.cli.dask_worker", address, "--nthreads", "1",
                                               "--nworkers", "1", "--host", "127.0.0.1", "--no-dashboard"],
                                              cwd=tmp_path, env=env, stdout=worker_log, stderr=subprocess.STDOUT,
                                              start_new_session=True))
            with Client(address, timeout="30s") as client:
                client.wait_for_workers(1, timeout=60)
            sweep = subprocess.run([sys.executable, "-m", "fascdf", "sweep", str(scenario_copy(fmu_dir, tmp_path)),
                                    "--grid", "observer.S[2]=0,1,2", "--stop-time", "0.01", "--scheduler",
                                    address, "--out", str(tmp_path / "sweep"), "--quiet"], capture_output=True,
                                   text=True, env=env, timeout=300, check=False)
            rows = (tmp_path / "sweep" / "runs.csv").read_text().splitlines()[1:]
            assert sweep.returncode == 1 and len(rows) == 3, sweep.stderr  # S = 0 fails by design
            assert sum(",error," in row for row in rows) == 1 and sum(",ok," in row for row in rows) == 2
            with Client(address, timeout="30s") as client:
                guards = client.run(lambda: len(sys.modules["fascdf.tools.sweep.worker"]._EXIT_GUARD))
            assert list(guards.values()) == [0]
            worker = processes.pop()
            worker.send_signal(signal.SIGTERM)
            assert worker.wait(timeout=60) == 0
        finally:
            for process in processes:
                process.send_signal(signal.SIGTERM)
                process.wait(timeout=30)
    text = (tmp_path / "worker.log").read_text()
    assert "End worker" in text and "corrupted" not in text and "Traceback" not in text, text[-3000:]


def test_exit_guard_is_only_for_pythonfmus_stock_binary(fmu_dir: Path, stock_fmu_dir: Path) -> None:
    from fascdf.tools.sweep.worker import _needs_exit_guard

    stock = stock_fmu_dir / "FasController.fmu"
    ours = [fmu_dir / f"{name}.fmu" for name in ("Manipulator", "CdfObserver", "FasController")]
    assert not _needs_exit_guard(ours)
    assert _needs_exit_guard([*ours, stock])


def test_runtime_is_thread_safe_across_instances(fmu_paths: dict[str, Path], tmp_path: Path) -> None:
    """Two instances stepped from two threads at once (each call takes the GIL itself). They
    are loaded and freed in this thread: fmpy changes the process's working directory while
    it loads a binary, which is not safe to do from two threads."""
    def opened(name: str):
        instance = open_instance(read_interface(fmu_paths["Manipulator"], "test", "fmu"), name, tmp_path)
        instance.call("setupExperiment", None, 0.0)
        instance.call("enterInitializationMode")
        instance.call("exitInitializationMode")
        return instance

    barrier = threading.Barrier(2)

    def run(instance, wait: bool) -> list[float]:
        vrs, values, n = instance.real_buffers(["y", "y_dot"])
        uvrs, u, m = instance.real_buffers(["u"])
        if wait:
            barrier.wait()
        out = []
        for k in range(2000):
            u[0] = 0.3
            instance.set_reals(uvrs, u, m)
            instance.do_step(k * 1e-4, 1e-4)
            instance.get_reals(vrs, values, n)
            out.append(values[0])
        return out

    instances = [opened(name) for name in ("a", "b", "c")]
    with ThreadPoolExecutor(max_workers=2) as pool:
        first, second = pool.map(run, instances[:2], [True, True])
    alone = run(instances[2], False)
    for instance in instances:
        instance.free()
    assert first == second == alone



@pytest.mark.parametrize("version", (2, 3))
def test_fmu_states_are_refused_with_an_error_not_saved_half(fmu_paths: dict[str, Path], fmu3_dir: Path,
                                                             tmp_path: Path, version: int) -> None:
    """The blocks declare canGetAndSetFMUstate = false: pythonfmu's default state would hold
    the variables without the core's state. A host that asks anyway gets Error and a message,
    and can free the instance."""
    from compiled_support import initialise, open_block
    from fmpy import read_model_description
    from fmpy.fmi1 import FMICallException

    for name in ("Manipulator", "CdfObserver", "FasController"):
        path = fmu_paths[name] if version == 2 else fmu3_dir / f"{name}.fmu"
        assert read_model_description(str(path)).coSimulation.canGetAndSetFMUstate is False
        instance = open_block(path, tmp_path, name)
        try:
            initialise(instance, {})
            with pytest.raises(FMICallException) as failure:
                instance._fmu.getFMUstate() if version == 2 else instance._fmu.getFMUState()
            assert failure.value.status == FMI_ERROR
            assert any("RuntimeError: " + name + " has no FMU states (canGetAndSetFMUstate is false)" in m
                       for m in instance.messages), instance.messages
        finally:
            instance.free()
