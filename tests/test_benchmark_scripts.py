"""The other benchmark scripts run end to end on tiny settings and write their JSON: structure
and the numbers' sanity only, never timings (the machine the tests run on is shared). A
script that nobody can rerun is not a benchmark; bench.py and loop_speed.py have their own
test files."""
from __future__ import annotations

import json
import statistics
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

ROOT = Path(__file__).resolve().parent.parent


def run_script(name: str, out: Path, *arguments: str, timeout: float = 600) -> dict[str, Any]:
    done = subprocess.run([sys.executable, str(ROOT / "benchmarks" / name), *arguments, "--out", str(out)],
                          capture_output=True, text=True, timeout=timeout, cwd=str(ROOT), check=False)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    return json.loads(out.read_text())


def test_rig_links_measures_both_links(tmp_path: Path) -> None:
    document = run_script("rig_links.py", tmp_path / "rig.json", "--repeats", "1", "--steps", "50",
                          "--seconds", "0.1", "--rates", "50")
    assert set(document["results"]) == {"udp", "opcua"}
    for link, result in document["results"].items():
        lockstep = result["lockstep"]
        assert lockstep["round_trip_median_ms"] > 0 and lockstep["unpaced_steps_per_s"] > 0, link
        assert len(lockstep["runs"]) == 1 and lockstep["runs"][0]["round_trip"]["count"] == 50, link
        free = result["free"]["50"]
        assert free["failures"] == 0 and free["runs"][0]["steps"] == 5, (link, free)
        assert 0.0 <= free["on_time_fraction_median"] <= 1.0, link


def test_runtime_calls_times_both_runtimes(tmp_path: Path) -> None:
    document = run_script("runtime_calls.py", tmp_path / "calls.json", "--repeats", "1", "--calls", "200")
    runtimes = {row["runtime"] for row in document["rows"]}
    assert {"fascdf", "pythonfmu"} <= runtimes
    for row in document["rows"]:
        assert set(row["median_us"]) >= {"set", "doStep", "get", "step"}, row["fmu"]
        assert all(value == value for value in row["median_us"].values()), row  # no NaN
    assert document["table"].startswith("| FMU (sizes of) | runtime |")
    threads = {(row["fmu"], row["fmi"]) for row in document["thread_rows"]}
    blocks = ("Manipulator", "CdfObserver", "FasController")
    assert threads == {(block, version) for block in blocks for version in (2, 3)}
    for row in document["thread_rows"]:
        assert row["median_us"]["main"] > 0 and row["median_us"]["other"] > 0, row
        assert row["ratio"] == statistics.median(sample["ratio"] for sample in row["samples_us"]) > 0


def test_core_speed_times_the_three_cores(tmp_path: Path) -> None:
    document = run_script("core_speed.py", tmp_path / "cores.json", "--stop-time", "0.05", "--repeats", "1")
    assert document["steps"] == 500 and document["table_markdown"].startswith("|")


@pytest.mark.slow
def test_sweep_throughput_runs_both_kinds_of_blocks(tmp_path: Path) -> None:
    document = run_script("sweep_throughput.py", tmp_path / "sweep.json", "--runs", "2", "--compiled-runs", "2",
                          "--step", "1e-2")
    assert [(r["blocks"], r["workers"]) for r in document["rows"]] == [
        ("pythonfmu", 1), ("pythonfmu", 2), ("compiled", 1), ("compiled", 2)]
    assert all(r["runs"] == 2 and r["runs_per_minute"] > 0 for r in document["rows"])


def test_write_speed_runs_before_and_after(tmp_path: Path) -> None:
    """The tree before issue 23 (git archive of its commit) and this one, each format."""
    document = run_script("write_speed.py", tmp_path / "write.json", "--stop-time", "0.01", "--repeats", "1")
    rows = document["rows"]
    assert set(rows) == {"process: before", "process: csv", "process: mat", "process: parquet", "writers"}
    assert rows["process: before"]["write_s"] is None and rows["process: before"]["file"] == "signals.csv"
    for fmt in ("csv", "mat", "parquet"):
        row = rows[f"process: {fmt}"]
        assert row["file"] == f"signals.{fmt}" and row["write_s"] > 0 and row["process_s"] > row["simulation_s"]
    assert rows["process: csv"]["writer"] in ("compiled", "pyarrow")
    assert set(rows["writers"]["times"]) == {"numpy.savetxt %.12g (before)", "csv, pyarrow fallback",
                                             "csv (compiled)", "mat (dsres)", "parquet (pyarrow)"}
    assert {t["result"] for t in document["targets"]} <= {"PASS", "FAIL"} and len(document["targets"]) == 3


@pytest.mark.slow
def test_ecos_ssp_runs_both_sets_in_both_modes_or_says_ecospy_is_missing(tmp_path: Path) -> None:
    """The suite does not need ecos: without ecospy the script says so and writes nothing."""
    import importlib.util

    out = tmp_path / "ecos.json"
    arguments = ["--repeats", "1", "--stop-time", "0.5", "--agreement-time", "0.01"]
    if importlib.util.find_spec("ecospy") is None:
        done = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "ecos_ssp.py"), *arguments, "--out", str(out)],
                              capture_output=True, text=True, timeout=600, cwd=str(ROOT), check=False)
        assert done.returncode == 0 and "ecospy is not installed" in done.stdout and not out.exists()
        return
    document = run_script("ecos_ssp.py", out, *arguments)
    assert [(r["fmus"], len(r["samples"])) for r in document["rows"]] == [("python", 1)] * 2 + [("compiled", 1)] * 2
    assert all(r["median"]["rtf"] > 0 and r["median"]["cpu_s"] > 0 for r in document["rows"])
    assert set(document["agreement"]["relative_difference"]) == {"rmse_beta", "rmse_delta", "rmse_d1", "G_u"}


@pytest.mark.slow
def test_me_plant_writes_its_rows(tmp_path: Path) -> None:
    document = run_script("me_plant.py", tmp_path / "me.json", "--repeats", "1", "--stop-time", "0.01")
    assert set(document["median_wall_s"]) == {"pythonfmu_plant", "pythonfmu_plant_python_loop", "vendor_me_plant"}
    assert all(run["completed"] for runs in document["runs"].values() for run in runs)
    assert document["runs"]["vendor_me_plant"][0]["loop"] == "native"   # the compiled loop integrates it
    assert document["ratio_vendor_to_pythonfmu_plant"] > 0


def test_continuous_loop_times_both_loops(tmp_path: Path, compiled_dirs: dict[int, Path]) -> None:
    document = run_script("continuous_loop.py", tmp_path / "continuous.json", "--stop-time", "0.01", "--repeats", "1",
                          "--fmu-dir", str(compiled_dirs[2]))
    runs = document["runs"]
    assert [(r[0]["mode"], r[0]["loop"]) for r in (runs["sampled"], runs["continuous"])] == [
        ("cosimulation", "native"), ("continuous", "native")]
    assert runs["continuous"][0]["solver"]["steps"] == 100 and runs["sampled"][0]["solver"] is None
    assert document["real_time_factor"]["continuous"] > 0 and "relative_to_reference" not in document
