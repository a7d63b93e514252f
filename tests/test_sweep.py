"""`fascdf sweep` / `fascdf sweep-plot` (fascdf.sweep, fascdf.sweep_plot): grids and Monte Carlo on
dask.distributed, FMUs shipped by hash, error rows, resume, the stale-module guard.

Clusters listen on 127.0.0.1 with ephemeral ports and are shut down in `finally`. The FMU cache
of the workers is pointed at a temporary folder (FASCDF_FMU_CACHE).
"""
from __future__ import annotations

import argparse
import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from test_master import scenario_copy

from fascdf.errors import UserError
from fascdf.files import file_sha256
from fascdf.sim.master import run_system
from fascdf.sim.results import compute_indexes
from fascdf.sim.scenario import load_scenario
from fascdf.sim.system import assemble
from fascdf.tools.sweep.cli import add_sweep_commands
from fascdf.tools.sweep.plan import SweepSpec, draw_sample, parse_dist, parse_grid, plan_runs, sample_seeds
from fascdf.tools.sweep.runner import run_sweep
from fascdf.tools.sweep.table import read_table

GRID = ["--grid", "observer.alpha=1.5,2,3", "--grid", "controller.r=10,12"]
SHORT = ["--stop-time", "0.5"]
INDEXES = ("rmse_beta", "rmse_delta", "rmse_d1", "G_u")

TOY_SOURCE = '''
import os

from fascdf_common.block_glue import VariableSpec
from fascdf_common.fmi2_slave import BlockSlave

LEVEL = {level!r}


class SweepToy(BlockSlave):
    """y = LEVEL * gain + offset; do_step ends the whole process when die > 0 (a killed worker)."""

    output_dependencies = {{"y": ()}}

    @classmethod
    def variables(cls):
        return [
            VariableSpec("y", "output", 0.0, "LEVEL * gain + offset"),
            VariableSpec("gain", "parameter", 1.0, "gain"),
            VariableSpec("offset", "parameter", 0.0, "offset"),
            VariableSpec("die", "parameter", 0.0, "os._exit(1) in do_step when > 0"),
        ]

    def on_initialization_input(self):
        self.values["y"] = LEVEL * self.values["gain"] + self.values["offset"]

    def do_step(self, current_time, step_size):
        if self.values["die"] > 0:
            os._exit(1)
        self.values["y"] = LEVEL * self.values["gain"] + self.values["offset"]
        return True
'''

TOY_SCENARIO = '''name = "toy"
[experiment]
start_time = 0.0
stop_time = 0.01
step = 0.001

[components.toy]
fmu = "{fmu}"

[record]
signals = ["*"]

[indexes]
y_mean = "mean(toy.y)"
'''


# -- helpers ---------------------------------------------------------------------------
def sweep_cli(argv: list[str]) -> int:
    """What fascdf.cli.main does, with only the sweep commands."""
    top = argparse.ArgumentParser(prog="fascdf")
    add_sweep_commands(top.add_subparsers(dest="command", required=True))
    args = top.parse_args(argv)
    try:
        return args.func(args)
    except UserError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2


def table(path: Path) -> dict[int, dict[str, str]]:
    header, rows = read_table(path / "runs.csv" if path.is_dir() else path)
    out = {int(r[0]): dict(zip(header, r)) for r in rows}
    assert len(out) == len(rows), "a run_id appears twice"
    return out


def build_toy(folder: Path, level: float) -> Path:
    """The toy FMU (module sweep_toy_slave, FMU SweepToy.fmu) with output constant LEVEL."""
    from pythonfmu.builder import FmuBuilder

    from fascdf.tools.build.blocks import COMMON_PACKAGE

    folder.mkdir(parents=True, exist_ok=True)
    script = folder / "sweep_toy_slave.py"
    script.write_text(TOY_SOURCE.format(level=float(level)))
    sys.modules.pop("sweep_toy_slave", None)
    try:
        return Path(FmuBuilder.build_FMU(script, dest=folder, project_files=[COMMON_PACKAGE]))
    finally:
        sys.modules.pop("sweep_toy_slave", None)  # the builder imported the script here


def toy_scenario(folder: Path, fmu: Path) -> Path:
    path = folder / "toy.toml"
    path.write_text(TOY_SCENARIO.format(fmu=fmu.as_posix()))
    return path


def direct_indexes(scenario: Path, overrides: dict[str, object], stop_time: float) -> dict[str, float]:
    system = assemble(load_scenario(scenario), overrides, stop_time, None)
    result = run_system(system)
    assert result.completed, result.error
    return compute_indexes(system, result)


# -- fixtures ----------------------------------------------------------------------------
@pytest.fixture(autouse=True)
def fmu_cache(tmp_path_factory: pytest.TempPathFactory, monkeypatch: pytest.MonkeyPatch) -> Path:
    """Workers (LocalCluster processes inherit the environment) cache FMUs in a test folder."""
    folder = tmp_path_factory.getbasetemp() / "fmu-cache"
    monkeypatch.setenv("FASCDF_FMU_CACHE", str(folder))
    return folder


@pytest.fixture(scope="module")
def sweep_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("sweep")


@pytest.fixture(scope="module")
def paper(fmu_dir: Path, sweep_dir: Path) -> Path:
    return scenario_copy("paper_sim_d2", fmu_dir, sweep_dir)


@pytest.fixture(scope="module")
def toy_v1(sweep_dir: Path) -> Path:
    return build_toy(sweep_dir / "toy_v1", 1.0)


@pytest.fixture(scope="module")
def local_grid(paper: Path, sweep_dir: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The 3 x 2 grid of 0.5 s runs on a local cluster of 2 worker processes (run once)."""
    out = sweep_dir / "local_grid"
    old = os.environ.get("FASCDF_FMU_CACHE")
    os.environ["FASCDF_FMU_CACHE"] = str(tmp_path_factory.getbasetemp() / "fmu-cache")
    try:
        started = time.perf_counter()
        assert sweep_cli(["sweep", str(paper), *GRID, *SHORT, "--workers", "2", "--out", str(out), "--quiet"]) == 0
        print(f"local 3 x 2 grid: {time.perf_counter() - started:.1f} s")
    finally:
        if old is None:
            os.environ.pop("FASCDF_FMU_CACHE", None)
        else:
            os.environ["FASCDF_FMU_CACHE"] = old
    return out


@pytest.fixture(scope="module")
def external_cluster(sweep_dir: Path, tmp_path_factory: pytest.TempPathFactory):
    """`dask scheduler` and one `dask worker --nthreads 1` as subprocesses; yields the address."""
    folder = sweep_dir / "cluster"
    folder.mkdir()
    scheduler_file = folder / "scheduler.json"
    env = dict(os.environ, FASCDF_FMU_CACHE=str(tmp_path_factory.getbasetemp() / "fmu-cache"),
               DASK_DISTRIBUTED__SCHEDULER__ALLOWED_FAILURES="0",
               DASK_DISTRIBUTED__SCHEDULER__WORKER_SATURATION="1.0")
    processes: list[subprocess.Popen] = []
    logs = []
    try:
        log = open(folder / "scheduler.log", "w")
        logs.append(log)
        processes.append(subprocess.Popen(
            ["dask", "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
             "--scheduler-file", str(scheduler_file)], cwd=folder, env=env, stdout=log, stderr=subprocess.STDOUT,
            start_new_session=True))
        deadline = time.monotonic() + 60
        while not (scheduler_file.is_file() and scheduler_file.stat().st_size):
            assert processes[0].poll() is None, (folder / "scheduler.log").read_text()
            assert time.monotonic() < deadline, "the scheduler did not start"
            time.sleep(0.1)
        address = json.loads(scheduler_file.read_text())["address"]
        assert address.startswith("tcp://127.0.0.1:")
        log = open(folder / "worker.log", "w")
        logs.append(log)
        processes.append(subprocess.Popen(
            ["dask", "worker", address, "--nthreads", "1", "--nworkers", "1", "--host", "127.0.0.1",
             "--no-dashboard"], cwd=folder, env=env, stdout=log, stderr=subprocess.STDOUT,
            start_new_session=True))
        from distributed import Client

        with Client(address, timeout="30s") as client:
            client.wait_for_workers(1, timeout=60)
        yield address
    finally:
        for process in reversed(processes):  # the worker first, then the scheduler
            if process.poll() is None:
                process.send_signal(signal.SIGTERM)
            try:
                process.wait(timeout=20)
            except subprocess.TimeoutExpired:
                os.killpg(process.pid, signal.SIGKILL)
                process.wait(timeout=10)
        for log in logs:
            log.close()


def worker_pid(address: str) -> int:
    from distributed import Client

    with Client(address, timeout="30s") as client:
        pids = list(client.run(os.getpid).values())
    assert len(pids) == 1
    return pids[0]


# -- the spec, without a cluster -----------------------------------------------------------
def test_grid_and_dist_parsing() -> None:
    axis = parse_grid("observer.alpha=1:4:13")
    assert axis.name == "observer.alpha" and len(axis.values) == 13
    assert axis.values[0] == 1.0 and axis.values[-1] == 4.0 and axis.values[1] == 1.25
    assert parse_grid("controller.r=10, 12,15").values == (10.0, 12.0, 15.0)
    assert parse_grid("plant.d2_shape=triangle,none").values == ("triangle", "none")
    assert parse_grid("plant.mu0[1]=0.5").values == (0.5,)
    for bad in ("observer.alpha", "observer.alpha=1:4", "observer.alpha=1:4:0", "alpha=1,2", "observer.alpha=1,,2",
                "observer.alpha=1,1"):
        with pytest.raises(UserError):
            parse_grid(bad)
    assert parse_dist("plant.mu0[1]=normal(1,0.2)").args == (1.0, 0.2)
    assert parse_dist("observer.alpha=uniform(1, 3)").kind == "uniform"
    assert parse_dist("plant.d2_shape=choice(triangle,none)").args == ("triangle", "none")
    for bad in ("plant.mu0[1]=gauss(1,2)", "plant.mu0[1]=normal(1)", "plant.mu0[1]=normal(1,-1)",
                "observer.alpha=uniform(3,1)", "plant.d2_shape=choice()", "plant.mu0[1]=normal(a,b)"):
        with pytest.raises(UserError):
            parse_dist(bad)


def test_plan_grid_order_and_monte_carlo_seeds() -> None:
    grid = [parse_grid("observer.alpha=1,2"), parse_grid("controller.r=10,12,14")]
    runs = plan_runs(grid)
    assert [r.run_id for r in runs] == list(range(6))
    assert [tuple(r.values.values()) for r in runs][:4] == [(1.0, 10.0), (1.0, 12.0), (1.0, 14.0), (2.0, 10.0)]
    assert all(r.seed is None for r in runs)
    dists = [parse_dist("plant.mu0[1]=normal(1,0.2)"), parse_dist("observer.alpha=uniform(1,3)"),
             parse_dist("controller.r=lognormal(2.4,0.1)"), parse_dist("plant.d2_shape=choice(triangle,none)")]
    a, b = plan_runs([], 50, 7, dists), plan_runs([], 50, 7, dists)
    assert [(r.seed, r.values) for r in a] == [(r.seed, r.values) for r in b]
    assert [r.values for r in plan_runs([], 50, 8, dists)] != [r.values for r in a]
    assert len({r.seed for r in a}) == 50
    # the seeds come from SeedSequence(root).spawn(n); each sample is reproducible from its seed alone
    assert [r.seed for r in a] == sample_seeds(7, 50)
    assert all(draw_sample(r.seed, dists) == r.values for r in a)
    assert all(1 <= r.values["observer.alpha"] <= 3 and r.values["plant.d2_shape"] in ("triangle", "none") for r in a)
    # the first samples do not change when more are drawn; grid x Monte Carlo uses common random numbers
    assert [r.values for r in plan_runs([], 10, 7, dists)] == [r.values for r in a[:10]]
    both = plan_runs([parse_grid("controller.r=10,12")], 3, 7, dists[:1])
    assert [r.values["plant.mu0[1]"] for r in both[:3]] == [r.values["plant.mu0[1]"] for r in both[3:]]


def test_bad_input_is_one_line_exit_2(paper: Path, tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    cases = [
        (["--grid", "observer.alpha=1:4"], "START:STOP:COUNT"),
        (["--grid", "observer.nope=1,2"], "has no variable 'nope'"),
        (["--grid", "controller.u=1,2"], "is an output"),
        (["--grid", "observer.alpha=1,x"], "not a valid Real"),
        (["--grid", "nosuch.alpha=1,2"], "unknown component"),
        (["--dist", "observer.alpha=normal(2,0.1)"], "needs --random"),
        (["--random", "3", "--dist", "plant.d2_shape=normal(1,1)"], "need a Real variable"),
        (["--random", "3"], "no --dist"),
        ([], "nothing to sweep"),
        (["--grid", "observer.alpha=1,2", "--set", "observer.alpha=3"], "also fixed with --set"),
        (["--grid", "observer.alpha=1,2", "--workers", "0"], "--workers"),
        (["--grid", "observer.alpha=1,2", "--stop-time", "0.33333"], "whole number"),
    ]
    for extra, needle in cases:
        code = sweep_cli(["sweep", str(paper), *extra, "--out", str(tmp_path / "bad"), "--quiet"])
        err = capsys.readouterr().err
        lines = [line for line in err.splitlines() if line.startswith("error:")]
        assert code == 2 and len(lines) == 1 and needle in lines[0], (extra, err)
        assert "Traceback" not in err
    assert not (tmp_path / "bad" / "runs.csv").exists()


def test_run_task_never_raises(paper: Path) -> None:
    """Whatever goes wrong inside a task comes back as a plain-string error row (picklable)."""
    import pickle

    from fascdf.tools.sweep.worker import run_task

    task = {"run_id": 3, "scenario": load_scenario(paper), "fmus": {"plant": "0" * 64}, "overrides": {},
            "stop_time": 0.01, "step": None, "plugin": None, "values": {}, "seed": None}
    row = run_task(task)
    assert row["status"] == "error" and "not in this worker's cache" in row["error"] and row["run_id"] == 3
    assert pickle.loads(pickle.dumps(row)) == row


# -- on clusters ----------------------------------------------------------------------------
def test_local_grid_matches_direct_runs(local_grid: Path, paper: Path, fmu_dir: Path, fmu_cache: Path) -> None:
    rows = table(local_grid)
    assert sorted(rows) == list(range(6))
    assert all(r["status"] == "ok" and r["error"] == "" and r["seed"] == "" for r in rows.values())
    assert len({r["worker"] for r in rows.values()}) == 2, "both worker processes ran runs"
    assert list(rows[0])[:3] == ["run_id", "observer.alpha", "controller.r"]
    for row in rows.values():
        overrides = {"observer.alpha": float(row["observer.alpha"]), "controller.r": float(row["controller.r"])}
        expected = direct_indexes(paper, overrides, 0.5)
        for key in INDEXES:
            assert float(row[key]) == pytest.approx(expected[key], rel=1e-12, abs=0), (row["run_id"], key)
        assert float(row["wall_time_s"]) > 0
    sidecar = json.loads((local_grid / "sweep.json").read_text())
    assert sidecar["state"] == "complete" and sidecar["counts"] == {"runs": 6, "in_table": 6, "ok": 6, "error": 0}
    # the FMUs reached the workers by content: the worker cache holds them under their SHA-256
    for fmu in sidecar["spec"]["fmus"].values():
        cached = fmu_cache / f"{fmu['sha256']}.fmu"
        assert cached.is_file() and file_sha256(cached) == fmu["sha256"]
    assert set(sidecar["versions"]) >= {"fascdf", "fmpy", "pythonfmu", "numpy", "dask"}
    for component, name in (("plant", "Manipulator"), ("observer", "CdfObserver"), ("controller", "FasController")):
        assert sidecar["spec"]["fmus"][component]["sha256"] == file_sha256(fmu_dir / f"{name}.fmu")
    assert sidecar["spec"]["grid"] == {"observer.alpha": [1.5, 2.0, 3.0], "controller.r": [10.0, 12.0]}
    assert sidecar["spec"]["stop_time"] == 0.5
    try:
        import pyarrow  # noqa: F401
    except ImportError:
        assert not (local_grid / "runs.parquet").exists()
    else:
        assert (local_grid / "runs.parquet").is_file()


def test_existing_scheduler_gives_the_same_table(local_grid: Path, paper: Path, external_cluster: str,
                                                 tmp_path: Path) -> None:
    out = tmp_path / "remote"
    assert sweep_cli(["sweep", str(paper), *GRID, *SHORT, "--scheduler", external_cluster, "--out", str(out),
                      "--quiet"]) == 0
    remote, local = table(out), table(local_grid)
    assert sorted(remote) == sorted(local)
    for run_id, row in remote.items():
        for key in ("observer.alpha", "controller.r", "status", *INDEXES):
            assert row[key] == local[run_id][key], (run_id, key)
    assert len({r["worker"] for r in remote.values()}) == 1
    assert json.loads((out / "sweep.json").read_text())["cluster"]["address"] == external_cluster


def test_failed_run_and_killed_worker_become_error_rows(paper: Path, toy_v1: Path, tmp_path: Path) -> None:
    scenario = tmp_path / "paper_and_toy.toml"
    scenario.write_text(paper.read_text() + f'\n[components.toy]\nfmu = "{toy_v1.as_posix()}"\n')
    out = tmp_path / "failures"
    code = sweep_cli(["sweep", str(scenario), "--grid", "observer.alpha=0.5,2,3", "--grid", "toy.die=0,1",
                      "--stop-time", "0.2", "--workers", "2", "--out", str(out), "--quiet"])
    assert code == 1  # some runs failed; the table is complete
    rows = table(out)
    assert sorted(rows) == list(range(6))
    by_values = {(float(r["observer.alpha"]), float(r["toy.die"])): r for r in rows.values()}
    for die in (0.0, 1.0):   # the observer rejects alpha < 1 at initialisation, before any step
        row = by_values[(0.5, die)]
        assert row["status"] == "error" and "alpha must be a finite number >= 1" in row["error"], row
    for alpha in (2.0, 3.0):
        killed = by_values[(alpha, 1.0)]
        assert killed["status"] == "error" and "KilledWorker" in killed["error"], killed
        assert killed["rmse_beta"] == ""
        ok = by_values[(alpha, 0.0)]
        assert ok["status"] == "ok" and ok["error"] == "" and float(ok["rmse_beta"]) > 0, ok
    assert json.loads((out / "sweep.json").read_text())["counts"]["error"] == 4


def test_resume_skips_completed_runs(toy_v1: Path, external_cluster: str, tmp_path: Path,
                                     capsys: pytest.CaptureFixture) -> None:
    scenario = toy_scenario(tmp_path, toy_v1)
    out = tmp_path / "resume"
    args = ["sweep", str(scenario), "--grid", "toy.gain=1:6:6", "--scheduler", external_cluster,
            "--out", str(out), "--quiet"]
    assert sweep_cli(args) == 0
    full = (out / "runs.csv").read_text().splitlines(keepends=True)
    assert len(full) == 7
    # an interrupted sweep: three complete rows and a row cut off mid-write
    (out / "runs.csv").write_text("".join(full[:4]) + full[4][:5])
    kept = {int(line.split(",")[0]): line for line in full[1:4]}
    spec = SweepSpec(scenario=scenario, grid=[parse_grid("toy.gain=1:6:6")])
    summary = run_sweep(spec, out, scheduler=external_cluster, resume=True)
    assert (summary.skipped, summary.ok, summary.failed) == (3, 3, 0)
    rows = table(out)
    assert sorted(rows) == list(range(6)) and all(r["status"] == "ok" for r in rows.values())
    text = (out / "runs.csv").read_text()
    assert all(line in text for line in kept.values())   # kept rows untouched (same wall time, worker)
    for run_id, row in rows.items():
        assert float(row["y_mean"]) == pytest.approx(1.0 + run_id, rel=1e-12)
    # complete: nothing left to run
    summary = run_sweep(spec, out, scheduler=external_cluster, resume=True)
    assert (summary.skipped, summary.ok) == (6, 0)
    # --retry-failed runs the error rows again
    lines = (out / "runs.csv").read_text().splitlines(keepends=True)
    lines[2] = lines[2].replace(",ok,", ",error,", 1)
    (out / "runs.csv").write_text("".join(lines))
    summary = run_sweep(spec, out, scheduler=external_cluster, resume=True, retry_failed=True)
    assert (summary.skipped, summary.ok) == (5, 1)
    assert all(r["status"] == "ok" for r in table(out).values())
    # a different sweep in the same folder is refused, with the differing fields named
    capsys.readouterr()
    code = sweep_cli(["sweep", str(scenario), "--grid", "toy.gain=1:6:7", "--scheduler", external_cluster,
                      "--out", str(out), "--quiet", "--resume"])
    err = capsys.readouterr().err
    assert code == 2 and "differs" in err and "grid" in err, err
    # and without --resume an existing table is never overwritten
    assert sweep_cli(args) == 2
    assert "already holds a sweep" in capsys.readouterr().err


def test_monte_carlo_values_do_not_depend_on_worker_count(toy_v1: Path, tmp_path: Path) -> None:
    scenario = toy_scenario(tmp_path, toy_v1)
    dists = ["--dist", "toy.gain=normal(1,0.2)", "--dist", "toy.offset=uniform(-1,1)"]
    tables = {}
    for workers in (1, 2):
        out = tmp_path / f"mc{workers}"
        assert sweep_cli(["sweep", str(scenario), "--random", "8", "--seed", "2024", *dists,
                          "--workers", str(workers), "--out", str(out), "--quiet"]) == 0
        tables[workers] = table(out)
    one, two = tables[1], tables[2]
    assert sorted(one) == sorted(two) == list(range(8))
    assert len({r["worker"] for r in two.values()}) == 2
    expected = plan_runs([], 8, 2024, [parse_dist("toy.gain=normal(1,0.2)"), parse_dist("toy.offset=uniform(-1,1)")])
    for run in expected:
        for rows in (one, two):
            row = rows[run.run_id]
            assert int(row["seed"]) == run.seed
            assert float(row["toy.gain"]) == run.values["toy.gain"]
            assert float(row["toy.offset"]) == run.values["toy.offset"]
            # the FMU really ran with the sampled values
            assert float(row["y_mean"]) == pytest.approx(run.values["toy.gain"] + run.values["toy.offset"],
                                                         rel=1e-12, abs=1e-15)
        assert one[run.run_id]["y_mean"] == two[run.run_id]["y_mean"]
    sidecar = json.loads((tmp_path / "mc2" / "sweep.json").read_text())
    assert sidecar["spec"]["random"] == {"samples": 8, "root_seed": 2024,
                                         "dists": {"toy.gain": "normal(1,0.2)", "toy.offset": "uniform(-1,1)"}}


def test_rebuilt_fmu_runs_new_code_on_a_long_lived_worker(sweep_dir: Path, tmp_path: Path,
                                                          external_cluster: str) -> None:
    """The stale-code trap: a worker that imported sweep_toy_slave keeps it in sys.modules; the guard
    purges the FMU's bundled modules before each run, so a rebuilt FMU runs its own code."""
    pid = worker_pid(external_cluster)
    grid = [parse_grid("toy.gain=1,2")]

    def y_means(level: float, purge: bool = True) -> list[float]:
        fmu = build_toy(tmp_path / f"toy_{level}", level)
        scenario = toy_scenario(tmp_path / f"toy_{level}", fmu)
        out = tmp_path / f"stale_{level}_{purge}"
        summary = run_sweep(SweepSpec(scenario=scenario, grid=grid), out, scheduler=external_cluster, purge=purge)
        assert summary.ok == 2, table(out)
        return [float(r["y_mean"]) for _, r in sorted(table(out).items())]

    assert y_means(10.0) == [10.0, 20.0]
    assert y_means(20.0) == [20.0, 40.0]            # rebuilt, same module name: the new code runs
    assert y_means(30.0, purge=False) == [20.0, 40.0]   # without the guard: the old module is reused
    assert y_means(30.0) == [30.0, 60.0]
    assert worker_pid(external_cluster) == pid      # all in the same worker process


def test_sweep_plot(local_grid: Path, tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    from fascdf.tools.sweep.plot import Table, paper_case_rows, pareto_front

    capsys.readouterr()
    assert sweep_cli(["sweep-plot", str(local_grid / "runs.csv"), "--out", str(tmp_path / "figs")]) == 0
    names = sorted(p.name for p in (tmp_path / "figs").iterdir())
    assert names == sorted([f"heatmap_{k}.png" for k in INDEXES] + ["pareto_rmse_beta_G_u.png", "pareto.csv"])
    assert all((tmp_path / "figs" / n).stat().st_size > 10000 for n in names if n.endswith(".png"))
    grid = Table(local_grid)
    marks = {label: (grid.rows[row], exact) for label, row, exact in paper_case_rows(grid)}
    assert marks["case 1"][1] and marks["case 2"][1]   # both paper cases are grid points
    assert (marks["case 1"][0][1], marks["case 1"][0][2]) == ("2.0", "12.0")
    assert (marks["case 2"][0][1], marks["case 2"][0][2]) == ("1.5", "10.0")
    assert pareto_front([1, 2, 3, 2.5], [3, 2, 1, 2.5]) == [0, 1, 2]
    with open(tmp_path / "figs" / "pareto.csv") as handle:
        front = list(csv.DictReader(handle))
    assert front and all(r["run_id"] for r in front)
    assert sweep_cli(["sweep-plot", str(tmp_path / "nope.csv")]) == 2
