"""SSP export: the exported paper system runs in our master, in fmpy's SSP master and in OSP
libcosim, and the differences are the ones the masters' algorithms explain (docs/ssp.md)."""
from __future__ import annotations

import json
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from test_master import INDEX_KEYS, scenario_copy

from fascdf.cli import main
from fascdf.sim.master import run_system
from fascdf.sim.results import compute_indexes
from fascdf.sim.scenario import load_scenario
from fascdf.sim.system import assemble
from fascdf.tools.ssp import load_ssp

STOP, STEP = 2.0, 1e-4
LIBCOSIM_SCRIPT = r'''
import json, math, os, sys
from libcosimpy.CosimExecution import CosimExecution
from libcosimpy.CosimObserver import CosimObserver
from libcosimpy.CosimLogging import log_output_level, CosimLogLevel
log_output_level(CosimLogLevel.ERROR)
ssp, stop, h = sys.argv[1], float(sys.argv[2]), float(sys.argv[3])
execution = CosimExecution.from_ssp_file(ssp_path=ssp, step_size=int(round(h * 1e9)))
signals = ["controller.beta", "plant.y_dot", "observer.y_dot_hat", "plant.d1", "observer.d1_hat", "controller.u"]
observer = CosimObserver.create_last_value()
execution.add_observer(observer=observer)
where = []
for signal in signals:
    component, variable = signal.split(".", 1)
    index = execution.slave_index_from_instance_name(component)
    references = {v.name.decode(): v.reference for v in execution.slave_variables(index)}
    where.append((index, references[variable]))
rows = []
for k in range(int(round(stop / h))):
    if not execution.step(1):
        print(json.dumps({"error": f"step {k} failed"}), flush=True)
        os._exit(1)
    rows.append([observer.last_real_values(i, [vr])[0] for i, vr in where])
columns = list(zip(*rows))
rms = lambda xs: math.sqrt(sum(x * x for x in xs) / len(xs))
print(json.dumps({"rmse_beta": rms(columns[0]), "rmse_delta": rms([a - b for a, b in zip(columns[1], columns[2])]),
                  "rmse_d1": rms([a - b for a, b in zip(columns[3], columns[4])]),
                  "G_u": h * sum(u * u for u in columns[5])}), flush=True)
os._exit(0)  # pythonfmu may crash at interpreter exit (upstream issue), after the results are out
'''


@pytest.fixture(scope="module")
def exported(fmu_dir: Path, tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    folder = tmp_path_factory.mktemp("ssp")
    scenario = scenario_copy("paper_sim_d2", fmu_dir, folder)
    ssp = folder / "paper_sim_d2.ssp"
    assert main(["export-ssp", str(scenario), str(ssp)]) == 0
    return scenario, ssp


@pytest.fixture(scope="module")
def our_indexes(exported: tuple[Path, Path]) -> dict[str, float]:
    system = assemble(load_scenario(exported[0]), {}, STOP, STEP)
    return compute_indexes(system, run_system(system))


def test_archive_layout(exported: tuple[Path, Path]) -> None:
    with zipfile.ZipFile(exported[1]) as archive:
        names = set(archive.namelist())
    assert {"SystemStructure.ssd", "resources/Manipulator.fmu", "resources/CdfObserver.fmu",
            "resources/FasController.fmu", "resources/plant.ssv", "resources/observer.ssv",
            "resources/controller.ssv"} <= names


def test_ssd_validates_against_the_ssp_schema(exported: tuple[Path, Path]) -> None:
    from fmpy.ssp.ssd import read_ssd  # validates SystemStructure.ssd against the SSP 1.0 XSD

    ssd = read_ssd(str(exported[1]))
    assert {c.name for c in ssd.system.elements} == {"plant", "observer", "controller"}
    assert len(ssd.system.connections) == 6


def test_round_trip_runs_identically(exported: tuple[Path, Path], our_indexes: dict[str, float]) -> None:
    scenario = load_ssp(exported[1])
    assert scenario.components["observer"].parameters == {"alpha": 2.0}
    assert scenario.components["plant"].parameters["d2_shape"] == "triangle"
    system = assemble(scenario, {}, STOP, STEP)
    again = compute_indexes(system, run_system(system))
    assert again == our_indexes  # same FMUs, same parameters, same schedule: bit for bit


def test_fmpy_ssp_master_agrees_within_its_jacobi_delay(exported: tuple[Path, Path],
                                                        our_indexes: dict[str, float]) -> None:
    """fmpy's SSP master steps every FMU with the others' values from t_k (Jacobi), so the
    controller's u lags one step (1e-4 s) behind ours; it starts connectors at 0 and ignores
    parameter bindings (the paper's values are the FMUs' defaults, so nothing is lost)."""
    from fmpy.ssp.simulation import simulate_ssp

    result = simulate_ssp(str(exported[1]), stop_time=STOP, step_size=STEP)
    get = lambda name: np.asarray(result[name][1:])  # noqa: E731  samples t_i, i = 1..N
    rms = lambda x: float(np.sqrt(np.mean(np.square(x))))  # noqa: E731
    theirs = {"rmse_beta": rms(get("controller.beta")),
              "rmse_delta": rms(get("plant.y_dot") - get("observer.y_dot_hat")),
              "rmse_d1": rms(get("plant.d1") - get("observer.d1_hat")),
              "G_u": STEP * float(np.sum(np.square(get("controller.u"))))}
    # measured over 2 s: 2.1e-4, 5.2e-4, 3.8e-5 and 2.9e-3 relative (docs/ssp.md); bounds at twice that
    for key, bound in (("rmse_beta", 5e-4), ("rmse_delta", 1e-3), ("rmse_d1", 1e-4), ("G_u", 6e-3)):
        assert abs(theirs[key] - our_indexes[key]) / our_indexes[key] < bound, key
    assert theirs["rmse_beta"] != our_indexes["rmse_beta"]  # a different algorithm, not a copy of ours


def test_libcosim_runs_the_exported_system(exported: tuple[Path, Path], our_indexes: dict[str, float],
                                           tmp_path: Path) -> None:
    """OSP libcosim applies the .ssv parameter sets and initialises the connections, but steps
    Jacobi-style: beta and u see y one step later than ours. The observer's errors do not
    depend on u or on the trajectory (error dynamics (24)), so delta and d1 agree to
    round-off: an independent check of the observer FMU under another master."""
    script = tmp_path / "run_libcosim.py"
    script.write_text(LIBCOSIM_SCRIPT)
    completed = subprocess.run([sys.executable, str(script), str(exported[1]), str(STOP), str(STEP)],
                               capture_output=True, text=True, timeout=600)
    assert completed.returncode == 0, completed.stdout + completed.stderr
    theirs = json.loads(completed.stdout.strip().splitlines()[-1])
    assert theirs["rmse_delta"] == pytest.approx(our_indexes["rmse_delta"], rel=1e-9)
    assert theirs["rmse_d1"] == pytest.approx(our_indexes["rmse_d1"], rel=1e-9)
    # measured: 1.8e-4 (beta) and 6.8e-4 (G_u) relative; bounds at about twice that
    assert theirs["rmse_beta"] == pytest.approx(our_indexes["rmse_beta"], rel=4e-4)
    assert theirs["G_u"] == pytest.approx(our_indexes["G_u"], rel=1.5e-3)


def test_ssp_without_run_settings_needs_stop_time(exported: tuple[Path, Path], tmp_path: Path,
                                                  capsys: pytest.CaptureFixture) -> None:
    folder = tmp_path / "foreign"
    with zipfile.ZipFile(exported[1]) as archive:
        archive.extractall(folder)
    ssd = folder / "SystemStructure.ssd"
    text = ssd.read_text()
    start = text.index("<ssd:DefaultExperiment")
    end = text.index("</ssd:DefaultExperiment>") + len("</ssd:DefaultExperiment>")
    ssd.write_text(text[:start] + text[end:])
    assert main(["explain", str(folder)]) == 2
    err = capsys.readouterr().err
    assert "gives no stop time" in err and "--stop-time" in err
    assert main(["explain", str(folder), "--stop-time", "1", "--step", "1e-3"]) == 0


def test_run_accepts_ssp(exported: tuple[Path, Path], tmp_path: Path) -> None:
    out = tmp_path / "out"
    assert main(["run", str(exported[1]), "--stop-time", "0.2", "--quiet", "--no-figures", "--out", str(out)]) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    assert set(INDEX_KEYS) <= set(metrics) and metrics["run"]["completed"]
