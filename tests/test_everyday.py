"""The everyday path (issue 11): from any folder, the scenario list, `fascdf check` with JUnit
XML, `fascdf plot` in PNG, PDF and SVG, the console when piped."""
from __future__ import annotations

import io
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path
from xml.etree import ElementTree

import pytest
from test_master import REPO, scenario_copy

from fascdf import __version__
from fascdf.cli import main
from fascdf.cli.console import progress_reporter, realtime_summary

PAPER = ("paper_sim_d2", "paper_sim_no_d2", "paper_exp_case1", "paper_exp_case2")


def cli(args: list[str], cwd: Path, env: dict[str, str] | None = None,
        timeout: float = 300) -> subprocess.CompletedProcess:
    environment = {k: v for k, v in os.environ.items() if k not in ("FASCDF_FMU_DIR", "FASCDF_SCENARIO_PATH")}
    return subprocess.run([sys.executable, "-m", "fascdf", *args], cwd=cwd, capture_output=True, text=True,
                          timeout=timeout, env={**environment, **(env or {})})


# -- from any folder -----------------------------------------------------------------------------
def test_run_by_name_from_another_folder(fmu_dir: Path, tmp_path: Path) -> None:
    """`fascdf run paper_sim_d2` in a folder that is not the project: the name resolves in the
    project's scenarios/, {fmus}/ in FASCDF_FMU_DIR (here the test build), results land here."""
    done = cli(["run", "paper_sim_d2", "--stop-time", "0.05", "--quiet", "--no-figures"], tmp_path,
               {"FASCDF_FMU_DIR": str(fmu_dir)})
    assert done.returncode == 0, done.stderr
    metrics = json.loads((tmp_path / "results" / "paper_sim_d2" / "metrics.json").read_text())
    assert metrics["run"]["scenario_file"] == str(REPO / "scenarios" / "paper_sim_d2.toml")
    assert metrics["run"]["fmus"]["plant"]["path"] == str(fmu_dir / "Manipulator.fmu")


def test_a_copied_scenario_runs_anywhere(fmu_dir: Path, tmp_path: Path) -> None:
    """scenarios/paper_exp_case2.toml copied alone into another folder, run from a third one:
    its base (extends = "paper_sim_d2.toml") is found by name, its FMUs through {fmus}/."""
    mine = tmp_path / "my_cases"
    mine.mkdir()
    shutil.copy(REPO / "scenarios" / "paper_exp_case2.toml", mine / "faster_case.toml")
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    done = cli(["run", str(mine / "faster_case.toml"), "--stop-time", "0.05", "--quiet", "--no-figures",
                "--out", "out"], elsewhere, {"FASCDF_FMU_DIR": str(fmu_dir)})
    assert done.returncode == 0, done.stderr
    run = json.loads((elsewhere / "out" / "metrics.json").read_text())["run"]
    assert run["scenario"] == "paper_exp_case2" and run["parameters"]["observer"]["alpha"] == 1.5
    assert run["steps_done"] == 500


def test_scenarios_lists_the_search_path_with_descriptions(tmp_path: Path, fmu_dir: Path) -> None:
    mine = tmp_path / "mine"
    mine.mkdir()
    text = (REPO / "scenarios" / "paper_sim_no_d2.toml").read_text()
    (mine / "slow_observer.toml").write_text(text.replace('name = "paper_sim_no_d2"', 'name = "slow_observer"')
                                             .replace('description = "Section 5.1 simulation without d2',
                                                      'description = "My slow observer'))
    (mine / "rig_lockstep.toml").write_text('description = "mine hides the project\'s"\n')
    env = {"FASCDF_SCENARIO_PATH": str(mine), "FASCDF_FMU_DIR": str(fmu_dir)}
    done = cli(["scenarios"], tmp_path, env)
    assert done.returncode == 0, done.stderr
    lines = done.stdout.splitlines()
    assert f"{mine}:" in lines and f"{REPO / 'scenarios'}:" in lines
    assert any(line.split()[:2] == ["slow_observer", "My"] for line in lines)
    for name in PAPER + ("rig_lockstep",):
        assert any(line.strip().startswith(name) for line in lines), name
    assert any("rig_lockstep" in line and f"(hidden by {mine / 'rig_lockstep.toml'})" in line for line in lines)
    ran = cli(["run", "slow_observer", "--stop-time", "0.05", "--quiet", "--no-figures"], tmp_path, env)
    assert ran.returncode == 0, ran.stderr
    assert (tmp_path / "results" / "slow_observer" / "metrics.json").is_file()


def test_unknown_scenario_name_is_one_line(tmp_path: Path) -> None:
    done = cli(["run", "paper_sim_d3"], tmp_path)
    assert done.returncode == 2
    assert done.stderr.startswith("error: paper_sim_d3: no such file, and no scenario of that name (searched ")
    assert "`fascdf scenarios` lists the scenarios" in done.stderr and len(done.stderr.splitlines()) == 1


def test_version(tmp_path: Path) -> None:
    done = cli(["--version"], tmp_path)
    assert done.returncode == 0 and done.stdout.strip() == f"fascdf {__version__}"


def test_help_texts_give_units(capsys: pytest.CaptureFixture) -> None:
    with pytest.raises(SystemExit):
        main(["run", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    for phrase in ("--stop-time SECONDS stop time [s]", "--step SECONDS communication step [s]",
                   "FACTOR simulated seconds per second", "prints the lateness summary", "skip the figures"):
        assert phrase in text, phrase


# -- fascdf check ---------------------------------------------------------------------------------
def short_copy(name: str, fmu_dir: Path, folder: Path, stop_time: str = "0.5") -> Path:
    path = scenario_copy(name, fmu_dir, folder)
    text = path.read_text()
    if "stop_time = 30.0" in text:
        path.write_text(text.replace("stop_time = 30.0", f"stop_time = {stop_time}"))
    else:  # a case: its experiment comes from the base
        path.write_text(text + f"\n[experiment]\nstop_time = {stop_time}\n")
    return path


def test_check_fails_an_impossible_expectation_with_a_junit_failure(fmu_dir: Path, tmp_path: Path,
                                                                     capsys: pytest.CaptureFixture) -> None:
    path = short_copy("paper_sim_d2", fmu_dir, tmp_path)
    text = path.read_text()
    start, end = text.index("[expect]"), text.index("# Figures")
    path.write_text(text[:start] + '[expect]\ncompleted = true\nrmse_beta = "< 1e-9"\nG_u = "> 0"\n' + text[end:])
    report = tmp_path / "junit.xml"
    assert main(["check", str(path), "--junit", str(report), "--quiet"]) == 1
    out = capsys.readouterr().out
    assert "PASS  completed = true" in out and "FAIL  rmse_beta < 1e-9" in out and "PASS  G_u > 0" in out
    assert "2 of 3 expectations passed in 1 scenario(s)" in out
    root = ElementTree.parse(report).getroot()
    assert (root.tag, root.get("tests"), root.get("failures")) == ("testsuites", "3", "1")
    suite = root.find("testsuite")
    assert suite.get("name") == "paper_sim_d2" and suite.get("failures") == "1"
    failed = [case for case in suite.findall("testcase") if case.find("failure") is not None]
    assert [case.get("name") for case in failed] == ["rmse_beta < 1e-9"]
    assert "expected rmse_beta < 1e-9, got 0.26" in failed[0].find("failure").get("message")


def test_check_can_expect_a_divergence(fmu_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    path = short_copy("paper_sim_d2", fmu_dir, tmp_path, "5.0")
    text = path.read_text().replace("step = 1e-4", "step = 1e-2").replace("r = 12.0", "r = 2000.0")
    start, end = text.index("[expect]"), text.index("# Figures")
    path.write_text(text[:start] + '[expect]\nstatus = "diverged"\n' + text[end:])
    assert main(["check", str(path), "--quiet"]) == 0
    out = capsys.readouterr().out
    assert "run: diverged: controller.u" in out and "PASS  status = diverged" in out


def test_check_refuses_bad_scenarios_before_running_any(fmu_dir: Path, tmp_path: Path,
                                                        capsys: pytest.CaptureFixture) -> None:
    good = short_copy("paper_sim_d2", fmu_dir, tmp_path)
    bad = tmp_path / "bad.toml"
    bad.write_text(good.read_text().replace('rmse_d1 = "0.4569134244', 'rmse_d2 = "0.4569134244'))
    assert main(["check", str(good), str(bad)]) == 2
    captured = capsys.readouterr()
    assert "expect.rmse_d2" in captured.err and "check paper_sim_d2" not in captured.out


@pytest.mark.slow
def test_check_passes_on_the_paper_scenarios(fmu_dir: Path, tmp_path: Path) -> None:
    """The four paper scenarios' [expect] tables (Theorems 1-2 and the measured indexes) hold."""
    report = tmp_path / "paper.xml"
    done = cli(["check", *PAPER, "--junit", str(report), "--quiet"], tmp_path, {"FASCDF_FMU_DIR": str(fmu_dir)},
               timeout=900)
    assert done.returncode == 0, done.stdout + done.stderr
    root = ElementTree.parse(report).getroot()
    assert [s.get("name") for s in root.findall("testsuite")] == list(PAPER)
    assert root.get("failures") == "0" and int(root.get("tests")) == 4 * 8
    assert "32 of 32 expectations passed in 4 scenario(s)" in done.stdout


# -- fascdf plot ------------------------------------------------------------------------------------
def test_plot_overlays_runs_in_png_pdf_and_svg(fmu_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    path = short_copy("paper_sim_d2", fmu_dir, tmp_path, "1.0")
    path.write_text(path.read_text().replace("zoom = 5.0", "zoom = 0.2"))
    runs = [tmp_path / "with", tmp_path / "without"]
    assert main(["run", str(path), "--out", str(runs[0]), "--quiet"]) == 0
    assert main(["run", str(path), "--out", str(runs[1]), "--quiet", "--set", "plant.d2_shape=none"]) == 0
    magic = {"png": b"\x89PNG", "pdf": b"%PDF", "svg": b"<?xml"}
    for fmt in ("png", "pdf", "svg"):
        out = tmp_path / f"plots_{fmt}"
        assert main(["plot", *map(str, runs), "--out", str(out), "--format", fmt, "--label", "with $d_2$",
                     "--label", "without $d_2$"]) == 0
        files = sorted(p.name for p in out.iterdir())
        assert files == sorted(f"fig{n}.{fmt}" for n in ("2_link_angle", "3_tracking_error", "4_control_torque",
                                                           "5_velocity", "6_velocity_error", "7_disturbance_error"))
        for name in files:
            assert (out / name).read_bytes().startswith(magic[fmt]), name
    svg = (tmp_path / "plots_svg" / "fig3_tracking_error.svg").read_text()
    assert "last 0.2 s" in svg                                  # the zoomed panel of the residual set
    assert "with" in svg and "without" in svg                  # the legend names both runs
    png = (tmp_path / "plots_png" / "fig4_control_torque.png").read_bytes()
    width = int.from_bytes(png[16:20], "big")
    assert width > 1800                                         # 7 in at 300 dpi (tight bounding box)
    capsys.readouterr()
    assert main(["plot", str(runs[0]), "--out", str(tmp_path / "low"), "--dpi", "100"]) == 0
    low = (tmp_path / "low" / "fig4_control_torque.png").read_bytes()
    assert int.from_bytes(low[16:20], "big") < width / 2


def test_plot_refuses_an_incomplete_run(fmu_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    path = scenario_copy("paper_sim_d2", fmu_dir, tmp_path)
    assert main(["run", str(path), "--out", str(tmp_path / "x"), "--quiet", "--step", "1e-2", "--stop-time", "5",
                 "--set", "controller.r=2000"]) == 1
    capsys.readouterr()
    assert main(["plot", str(tmp_path / "x.incomplete"), "--out", str(tmp_path / "p")]) == 2
    assert "did not complete (diverged)" in capsys.readouterr().err


def test_plot_of_a_missing_or_a_sweep_folder_says_which(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    assert main(["plot", str(tmp_path / "nosuch")]) == 2
    assert f"{tmp_path / 'nosuch'}: no such folder" in capsys.readouterr().err
    sweep = tmp_path / "a_sweep"
    sweep.mkdir()
    (sweep / "runs.csv").write_text("run_id,status\n")
    assert main(["plot", str(sweep)]) == 2
    err = capsys.readouterr().err
    assert "is a sweep's folder (runs.csv)" in err and "fascdf sweep-plot" in err


# -- the console ------------------------------------------------------------------------------------
def test_progress_is_a_plain_line_when_piped() -> None:
    stream = io.StringIO()  # not a terminal
    update, close = progress_reporter(1000, quiet=False, stream=stream, every=0.0)
    update(250, 1000)
    update(1000, 1000)
    close()
    assert stream.getvalue().startswith("progress: 250/1000 steps (25 %), ")
    assert stream.getvalue().count("\n") == 1 and "\r" not in stream.getvalue()


def test_realtime_run_prints_its_lateness_summary(fmu_dir: Path, tmp_path: Path) -> None:
    path = scenario_copy("paper_sim_d2", fmu_dir, tmp_path)
    done = cli(["run", str(path), "--stop-time", "0.2", "--step", "1e-3", "--realtime", "1", "--no-figures",
                "--out", "out"], tmp_path)
    assert done.returncode == 0, done.stderr
    line = next(line for line in done.stdout.splitlines() if line.startswith("real time x1: "))
    assert "on time" in line and "steps late" in line and "lateness p99" in line and "of 1000 Hz" in line
    stats = json.loads((tmp_path / "out" / "metrics.json").read_text())["run"]["realtime"]
    assert line == realtime_summary(stats)
