"""Model Exchange components in the master (issue 20): our own ME FMUs (tests/me_c_fmus.py,
FMI 2 and 3) with a time event, a state event (a bouncing ball), a step event and a
terminateSimulation, checked two ways: against fmpy.simulate_fmu on the same FMU and against
the closed-form solution. Then wiring, scaling, explaining and swapping ME components, and
their bad input.

Tolerances are the agreement measured here (printed by each test) plus about a quarter.
"""
from __future__ import annotations

import math
from pathlib import Path

import fmpy
import numpy as np
import pytest
from me_c_fmus import EVENTS, build_me_fmu

from fascdf.cli import main
from fascdf.sim.master import run_system
from fascdf.sim.scenario import load_scenario
from fascdf.sim.system import assemble

STOP, STEP = 2.0, 0.01
SIGNALS = ("x", "h", "v", "c1", "c2", "y")
#: largest |ours - fmpy| over the samples (CVODE at rtol 1e-8 both), measured (FMI 2, FMI 3):
#: x, y 2.2e-15, 1.3e-15 (the time event is hit exactly); h 3.4e-7, 4.4e-7; v 1.4e-6, 2.7e-6;
#: c1 2.4e-7, 3.7e-7; c2 1.4e-7, 4.0e-7; plus about a quarter
FMPY_TOLERANCE = {"x": 3e-15, "h": 5.5e-7, "v": 3.4e-6, "c1": 4.6e-7, "c2": 5e-7, "y": 3e-15}
#: largest |ours - closed form|, measured (both versions alike): x, y 1.6e-15; h 5.5e-7; v 3.5e-6;
#: c1 5.7e-8; c2 9.7e-8; plus about a quarter
EXACT_TOLERANCE = {"x": 2e-15, "h": 7e-7, "v": 4.4e-6, "c1": 7.2e-8, "c2": 1.2e-7, "y": 2e-15}


@pytest.fixture(scope="module")
def me_fmus(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    folder = tmp_path_factory.mktemp("me")
    return {"Events2": build_me_fmu(folder, EVENTS, 2, "Events2"),
            "Events3": build_me_fmu(folder, EVENTS, 3, "Events3"),
            "Broken2": build_me_fmu(folder, EVENTS, 2, "Broken2", omit_derivatives=True)}


def events_scenario(folder: Path, fmu: Path, settings: str = "rtol = 1e-8\natol = 1e-10",
                    parameters: str = "renorm_tol = 1e-7", extra: str = "") -> Path:
    path = folder / "events.toml"
    path.write_text(f"""name = "events"
[experiment]
stop_time = {STOP}
step = {STEP}
[components.ball]
fmu = "{fmu.as_posix()}"
{settings}
parameters = {{ {parameters} }}
{extra}
[record]
signals = ["*"]
""")
    return path


def exact(times: np.ndarray) -> dict[str, np.ndarray]:
    """The closed-form solution: ramp with its switch, the bouncing ball, the unit circle."""
    g, e, switch = 9.81, 0.7, 0.35
    x = np.where(times < switch, times, switch - 2.0 * (times - switch))
    h, v = np.empty_like(times), np.empty_like(times)
    for i, t in enumerate(times):
        t_bounce, speed = math.sqrt(2.0 / g), 0.0
        if t < t_bounce:
            h[i], v[i] = 1.0 - 0.5 * g * t * t, -g * t
            continue
        speed = e * g * t_bounce
        while t_bounce + 2.0 * speed / g <= t:
            t_bounce += 2.0 * speed / g
            speed *= e
        s = t - t_bounce
        h[i], v[i] = speed * s - 0.5 * g * s * s, speed - g * s
    return {"x": x, "h": h, "v": v, "c1": np.cos(times), "c2": np.sin(times), "y": x}


def fmpy_samples(fmu: Path, times: np.ndarray, **options: float) -> dict[str, np.ndarray]:
    """fmpy's result at our communication points (after the event where it gives two rows)."""
    result = fmpy.simulate_fmu(str(fmu), stop_time=STOP, output_interval=STEP, solver="CVode",
                               relative_tolerance=1e-8, output=[*SIGNALS, "bounces"], start_values=options)
    rows = [np.flatnonzero(np.abs(result["time"] - t) < 1e-9)[-1] for t in times]
    return {name: result[name][rows] for name in (*SIGNALS, "bounces")}


@pytest.mark.parametrize("version", [2, 3])
def test_events_agree_with_fmpy_and_the_closed_form(version: int, me_fmus: dict[str, Path], tmp_path: Path) -> None:
    fmu = me_fmus[f"Events{version}"]
    result = run_system(assemble(load_scenario(events_scenario(tmp_path, fmu))))
    assert result.completed, result.error
    ours = {name: result.signals[f"ball.{name}"] for name in (*SIGNALS, "bounces", "renormalisations")}
    theirs = fmpy_samples(fmu, result.times, renorm_tol=1e-7)
    truth = exact(result.times)
    for name in SIGNALS:
        against_fmpy = float(np.max(np.abs(ours[name] - theirs[name])))
        against_truth = float(np.max(np.abs(ours[name] - truth[name])))
        print(f"FMI {version} {name}: |ours - fmpy| {against_fmpy:.3g}, |ours - exact| {against_truth:.3g}")
        assert against_fmpy <= FMPY_TOLERANCE[name]
        assert against_truth <= EXACT_TOLERANCE[name]
    np.testing.assert_array_equal(ours["bounces"], theirs["bounces"])   # the same state events, at the same steps
    assert ours["bounces"][-1] == 4
    assert ours["renormalisations"][-1] > 0                              # step events happened


#: largest |ours - closed form| with RK4 at max_substep 1e-3 (the ball's bounces located by
#: regula falsi), measured (FMI 2 and 3 alike): x, y 3.1e-15; h 3.8e-12; v 3.0e-11; c1 1.4e-14;
#: c2 7.0e-15; plus about a quarter
RK4_TOLERANCE = {"x": 4e-15, "h": 4.8e-12, "v": 3.8e-11, "c1": 1.8e-14, "c2": 8.8e-15, "y": 4e-15}


@pytest.mark.parametrize("version", [2, 3])
def test_rk4_agrees_with_the_closed_form(version: int, me_fmus: dict[str, Path], tmp_path: Path) -> None:
    path = events_scenario(tmp_path, me_fmus[f"Events{version}"], 'solver = "rk4"\nmax_substep = 1e-3',
                           "renorm_tol = 1e-15")
    result = run_system(assemble(load_scenario(path)))
    assert result.completed, result.error
    truth = exact(result.times)
    for name in SIGNALS:
        error = float(np.max(np.abs(result.signals[f"ball.{name}"] - truth[name])))
        print(f"FMI {version} rk4 {name}: |ours - exact| {error:.3g}")
        assert error <= RK4_TOLERANCE[name]
    assert result.signals["ball.bounces"][-1] == 4
    assert result.signals["ball.renormalisations"][-1] > 0


@pytest.mark.parametrize("version", [2, 3])
def test_terminate_simulation_ends_the_run_like_an_error(version: int, me_fmus: dict[str, Path],
                                                         tmp_path: Path) -> None:
    fmu = me_fmus[f"Events{version}"]
    result = run_system(assemble(load_scenario(events_scenario(tmp_path, fmu, parameters="terminate_time = 1.234"))))
    assert not result.completed and result.status == "failed"
    assert result.error.startswith("ball at t = 1.23 s:")   # the step in which it happened
    assert "at t = 1.234: the FMU set terminateSimulation" in result.error
    assert result.times[-1] == pytest.approx(1.23)
    fmpy_result = fmpy.simulate_fmu(str(fmu), stop_time=STOP, output_interval=STEP,
                                    start_values={"terminate_time": 1.234})
    assert fmpy_result["time"][-1] == pytest.approx(1.234)    # fmpy stops at the same event


def test_me_components_wired_scaled_and_explained(me_fmus: dict[str, Path], tmp_path: Path,
                                                  capsys: pytest.CaptureFixture) -> None:
    """Two ME components, FMI 2 into FMI 3: ball.y feeds second.u through a scale; second.y
    depends on u at the same instant, so second is stepped after ball and holds y(t_k+1)."""
    path = events_scenario(tmp_path, me_fmus["Events2"], extra=f"""
[components.second]
fmu = "{me_fmus['Events3'].as_posix()}"
solver = "rk4"
max_substep = 1e-3
""")
    path.write_text(path.read_text().replace('name = "events"', 'name = "events"\nconnections = ['
                                             '{ connect = "ball.y -> second.u", scale = 0.5 }]'))
    assert main(["explain", str(path)]) == 0
    out = capsys.readouterr().out
    assert "second: set direct inputs (values at t_k+1): u" in out
    result = run_system(assemble(load_scenario(path)))
    assert result.completed, result.error
    y_ball, x_second = result.signals["ball.y"], result.signals["second.x"]
    # second.x' = rate + u with u = 0.5 ball.y(t_k+1) held over [t_k, t_k+1]
    rate_integral = exact(result.times)["x"]
    expected = rate_integral + np.concatenate([[0.0], np.cumsum(0.5 * y_ball[1:] * STEP)])
    error = float(np.max(np.abs(x_second - expected)))
    print(f"held scaled input: |second.x - expected| {error:.3g}")
    assert error <= 9e-15   # measured 7.1e-15: RK4 is exact on a ramp; the sum's round-off
    np.testing.assert_allclose(result.signals["second.y"], 2.0 * 0.5 * y_ball + x_second, rtol=0, atol=1e-15)


def test_swap_in_an_me_fmu(me_fmus: dict[str, Path], tmp_path: Path) -> None:
    path = events_scenario(tmp_path, me_fmus["Events2"])
    out = tmp_path / "swapped"
    assert main(["run", str(path), "--swap", f"ball={me_fmus['Events3']}", "--out", str(out)]) == 0
    assert (out / "signals.csv").is_file()


@pytest.mark.parametrize(("settings", "field", "words"), [
    ('solver = "rk4"', "components.ball.max_substep", 'uses solver = "rk4" without a step'),
    ('solver = "rk4"\nmax_substep = 0.0', "components.ball.max_substep", "is not a positive finite number"),
    ("rtol = 0.0", "components.ball.rtol", "rtol = 0.0 for ball is not a positive finite number"),
    ("atol = -1e-8", "components.ball.atol", "is not a positive finite number"),
    ('solver = "euler"', "components.ball.solver", "unknown solver 'euler' for ball"),
    ("max_substep = 1e-3", "components.ball.max_substep", 'max_substep is for solver = "rk4"'),
])
def test_bad_solver_settings_exit_2_before_running(settings: str, field: str, words: str, me_fmus: dict[str, Path],
                                                   tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    path = events_scenario(tmp_path, me_fmus["Events2"], settings)
    out = tmp_path / "never"
    assert main(["run", str(path), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert field in err and words in err and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1
    assert not out.exists()


def test_an_me_fmu_missing_functions_exits_2(me_fmus: dict[str, Path], tmp_path: Path,
                                             capsys: pytest.CaptureFixture) -> None:
    path = events_scenario(tmp_path, me_fmus["Broken2"])
    assert main(["run", str(path), "--out", str(tmp_path / "never")]) == 2
    err = capsys.readouterr().err
    assert "components.ball.fmu" in err and "does not export fmi2GetDerivatives" in err
    assert "re-export it" in err


def test_solver_settings_on_a_co_simulation_fmu_exit_2(fmu_dir: Path, tmp_path: Path,
                                                       capsys: pytest.CaptureFixture) -> None:
    path = events_scenario(tmp_path, fmu_dir / "Manipulator.fmu", 'solver = "rk4"\nmax_substep = 1e-3', "")
    assert main(["explain", str(path)]) == 2
    err = capsys.readouterr().err
    assert "components.ball.solver" in err and "is a Co-Simulation FMU" in err


#: the 30 s paper run with the vendor-style ME plant against the monolithic reference, relative,
#: measured (FMI 2, RK4 at 1e-4 s; benchmarks/results/me_plant-*.json): rmse_beta 3.6e-5, rmse_delta
#: 1.6e-7, rmse_d1 7.3e-9, G_u 5.2e-5, as the pythonfmu plant's; plus about a quarter (the issue's
#: bound is 3e-4 on every index)
VENDOR_REFERENCE_TOLERANCE = {"rmse_beta": 4.5e-5, "rmse_delta": 2e-7, "rmse_d1": 9.1e-9, "G_u": 6.5e-5}
#: |vendor - pythonfmu plant| over the first second, measured (FMI 2 and 3 alike): beta 1.8e-14 rad,
#: u 1.3e-14 N m (the same equations in degrees, the exosystem by RK4 instead of expm); plus a quarter
QUICK_TOLERANCE = {"controller.beta": 2.2e-14, "controller.u": 1.7e-14}


def vendor_system(version: int, fmu_dir: Path, folder: Path, stop_time: float) -> tuple:
    from me_c_fmus import VENDOR_ARM, vendor_arm_scenario
    from test_master import scenario_copy

    vendor = build_me_fmu(folder, VENDOR_ARM, version, f"VendorArm{version}")
    paper = scenario_copy("paper_sim_d2", fmu_dir, folder)
    path = vendor_arm_scenario(paper, vendor, folder / "vendor.toml", 'solver = "rk4"\nmax_substep = 1e-4')
    return assemble(load_scenario(path), {}, stop_time), assemble(load_scenario(paper), {}, stop_time)


@pytest.mark.parametrize("version", [2, 3])
def test_vendor_me_plant_runs_the_paper_loop_like_the_pythonfmu_plant(version: int, fmu_dir: Path,
                                                                     tmp_path: Path) -> None:
    vendor_system_, paper_system = vendor_system(version, fmu_dir, tmp_path, 1.0)
    vendor, paper = run_system(vendor_system_), run_system(paper_system)
    assert vendor.completed, vendor.error
    for name, tolerance in QUICK_TOLERANCE.items():
        difference = float(np.max(np.abs(vendor.signals[name] - paper.signals[name])))
        print(f"FMI {version} {name}: |vendor - pythonfmu plant| {difference:.3g}")
        assert difference <= tolerance


@pytest.mark.slow
def test_vendor_me_plant_agrees_with_the_monolithic_reference(fmu_dir: Path, tmp_path: Path) -> None:
    import json

    from fascdf.sim.results import compute_indexes

    system, _ = vendor_system(2, fmu_dir, tmp_path, None)
    result = run_system(system)
    assert result.completed, result.error
    indexes = compute_indexes(system, result)
    reference = json.loads((Path(__file__).parent / "reference" / "indexes.json").read_text())
    for key, expected in reference["scenarios"]["paper_sim_d2"]["indexes"].items():
        relative = abs(indexes[key] - expected) / abs(expected)
        print(f"{key}: relative to the reference {relative:.3g}")
        assert relative <= VENDOR_REFERENCE_TOLERANCE[key]


def two_components(me_fmus: dict[str, Path], folder: Path, settings: str = "") -> Path:
    """ball.y (= its ramp x, u unconnected) feeds second.u with a scale of 0.5."""
    path = events_scenario(folder, me_fmus["Events2"], settings="", extra=f"""
[components.second]
fmu = "{me_fmus['Events3'].as_posix()}"
""")
    text = path.read_text().replace('name = "events"', 'name = "events"\nconnections = ['
                                    '{ connect = "ball.y -> second.u", scale = 0.5 }]')
    path.write_text(text.replace("step = 0.01", f"step = 0.01\n{settings}"))
    return path


def ramp_integral(t: np.ndarray) -> np.ndarray:
    """The integral of the ramp x(t) (rate 1, then -2 from 0.35 s)."""
    s = 0.35
    return np.where(t < s, 0.5 * t * t, 0.5 * s * s + s * (t - s) - (t - s) ** 2)


#: continuous mode, CVODE at rtol 1e-10, atol 1e-12: |second.x - closed form|, measured 2.0e-11 (the
#: input is the source's value at every instant, not held); plus about a quarter
CONTINUOUS_TOLERANCE = 2.5e-11


def test_continuous_mode_integrates_the_components_together(me_fmus: dict[str, Path], tmp_path: Path) -> None:
    import json

    path = two_components(me_fmus, tmp_path, 'mode = "continuous"\nrtol = 1e-10\natol = 1e-12')
    out = tmp_path / "run"
    assert main(["run", str(path), "--out", str(out), "--no-figures", "--quiet"]) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["run"]["mode"] == "continuous"
    solver = metrics["run"]["solvers"]["system"]
    assert solver["solver"] == "cvode" and solver["rtol"] == 1e-10 and solver["states"] == 10
    assert solver["steps"] > 0 and solver["rhs_evaluations"] > solver["steps"]
    # the two balls bounce together: 4 zero crossings of two indicators; one time event (0.35 s) for both
    assert solver["state_events"] == 4 and solver["time_events"] == 1
    data = np.genfromtxt(out / "signals.csv", delimiter=",", names=True)
    times = data["time"]
    expected = exact(times)["x"] + 0.5 * ramp_integral(times)
    assert data["ballbounces"][-1] == 4 and data["secondbounces"][-1] == 4
    error = float(np.max(np.abs(data["secondx"] - expected)))
    print(f"continuous: |second.x - closed form| {error:.3g}; solver {solver}")
    assert error <= CONTINUOUS_TOLERANCE


def test_continuous_flag_and_co_simulation_components(me_fmus: dict[str, Path], fmu_dir: Path, tmp_path: Path,
                                                      capsys: pytest.CaptureFixture) -> None:
    path = two_components(me_fmus, tmp_path)
    system = assemble(load_scenario(path), continuous=True)
    assert system.mode == "continuous" and system.continuous_solver.solver == "cvode"
    text = path.read_text().replace(me_fmus["Events3"].as_posix(), (fmu_dir / "Manipulator.fmu").as_posix())
    path.write_text(text.replace('connections = [{ connect = "ball.y -> second.u", scale = 0.5 }]', ""))
    assert main(["run", str(path), "--continuous", "--out", str(tmp_path / "never")]) == 2
    err = capsys.readouterr().err
    assert "--continuous" in err and "second (Manipulator.fmu) is Co-Simulation" in err
    assert not (tmp_path / "never").exists()


@pytest.mark.parametrize("version", [2, 3])
def test_compiled_loop_runs_the_vendor_me_plant_with_the_same_bits(version: int, fmu_dir: Path,
                                                                  tmp_path: Path) -> None:
    vendor, _ = vendor_system(version, fmu_dir, tmp_path, 0.2)
    python_run, native_run = run_system(vendor, loop="python"), run_system(vendor, loop="native")
    assert python_run.completed and native_run.completed, (python_run.error, native_run.error)
    assert native_run.loop == "native" and python_run.loop == "python"
    for name, values in python_run.signals.items():
        np.testing.assert_array_equal(native_run.signals[name], values, err_msg=name)
    assert native_run.solvers["plant"]["steps"] == python_run.solvers["plant"]["steps"] == 2000


def same_runs(system: object) -> tuple:
    """The system run by both loops: (python, native)."""
    python_run, native_run = run_system(system, loop="python"), run_system(system, loop="native")
    assert native_run.loop == "native" and python_run.loop == "python"
    return python_run, native_run


def assert_same_bits(python_run: object, native_run: object) -> None:
    assert native_run.times.shape == python_run.times.shape
    np.testing.assert_array_equal(native_run.times, python_run.times)
    for name, values in python_run.signals.items():
        np.testing.assert_array_equal(native_run.signals[name], values, err_msg=name)
    assert native_run.solvers == python_run.solvers   # the same steps, evaluations and events


#: the compiled loop with every kind of event: (solver settings, parameters); RK4 at 1e-3 s with
#: tight renormalisation makes step events often, CVODE locates the bounces by its root finding
EVENT_CASES = {"rk4": ('solver = "rk4"\nmax_substep = 1e-3', "renorm_tol = 1e-15"),
               "cvode": ("rtol = 1e-8\natol = 1e-10", "renorm_tol = 1e-7")}
#: the state events each solver handles over the 4 bounces (both loops alike): RK4 also counts the
#: indicator's change from 0 (h put at 0 by the bounce) to positive in the sub-step after each
STATE_EVENTS = {"rk4": 8, "cvode": 4}


@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("solver", ["rk4", "cvode"])
def test_compiled_loop_runs_events_with_the_same_bits(version: int, solver: str, me_fmus: dict[str, Path],
                                                      tmp_path: Path) -> None:
    settings, parameters = EVENT_CASES[solver]
    system = assemble(load_scenario(events_scenario(tmp_path, me_fmus[f"Events{version}"], settings, parameters)))
    python_run, native_run = same_runs(system)
    assert python_run.completed and native_run.completed, (python_run.error, native_run.error)
    assert_same_bits(python_run, native_run)
    statistics = native_run.solvers["ball"]
    print(f"FMI {version} {solver}: {statistics}")
    assert statistics["state_events"] == STATE_EVENTS[solver] and statistics["time_events"] == 1
    assert statistics["step_events"] > 0
    assert native_run.signals["ball.bounces"][-1] == 4


@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("solver", ["rk4", "cvode"])
def test_compiled_loop_ends_at_terminate_like_the_python_loop(version: int, solver: str, me_fmus: dict[str, Path],
                                                              tmp_path: Path) -> None:
    settings, parameters = EVENT_CASES[solver]
    path = events_scenario(tmp_path, me_fmus[f"Events{version}"], settings, f"{parameters}, terminate_time = 1.234")
    python_run, native_run = same_runs(assemble(load_scenario(path)))
    assert not native_run.completed and native_run.status == python_run.status == "failed"
    assert native_run.error == python_run.error
    assert "at t = 1.234: the FMU set terminateSimulation" in native_run.error
    assert native_run.steps_done == python_run.steps_done == 123
    assert_same_bits(python_run, native_run)


#: (FMI version, solver, the failure's parameter, words of the error, steps done): a failure at
#: t = 0.5 s in the step that ends there (49 done); NaN derivatives from 0.5 s make RK4's last stage
#: of that step NaN, while CVODE (its last evaluation there before 0.5 s) fails in the step after
FAILURES = [
    (2, "rk4", "fail_time = 0.5", "fmi2GetDerivatives failed", 49),
    (3, "cvode", "fail_time = 0.5", "fmi3GetContinuousStateDerivatives failed", 49),
    (2, "cvode", "chatter_time = 0.5", "more than 100 event iterations at t = 0.5", 49),
    (3, "rk4", "chatter_time = 0.5", "more than 100 event iterations at t = 0.5", 49),
    (2, "cvode", "nan_time = 0.5", "cvode integration failed ([Error] cvode: CVODE failed at t = 0.5", 50),
    (3, "rk4", "nan_time = 0.5", "ball.x at t = 0.5 s: became nan", 49),
]


@pytest.mark.parametrize(("version", "solver", "parameter", "words", "steps"), FAILURES)
def test_compiled_loop_fails_like_the_python_loop(version: int, solver: str, parameter: str, words: str, steps: int,
                                                  me_fmus: dict[str, Path], tmp_path: Path) -> None:
    """A failed FMI call, an event iteration that never settles, a solver failure (CVODE) or a
    NaN state (RK4): the same error at the same step, the same bits before it."""
    settings, parameters = EVENT_CASES[solver]
    path = events_scenario(tmp_path, me_fmus[f"Events{version}"], settings, f"{parameters}, {parameter}")
    python_run, native_run = same_runs(assemble(load_scenario(path)))
    print(f"FMI {version} {solver} {parameter}: {native_run.error}")
    assert not python_run.completed and native_run.error == python_run.error
    assert words in native_run.error
    assert native_run.steps_done == python_run.steps_done == steps
    assert_same_bits(python_run, native_run)


def test_two_me_components_wired_in_the_compiled_loop(me_fmus: dict[str, Path], tmp_path: Path) -> None:
    """ball (FMI 2, CVODE) feeds second (FMI 3, RK4) through a scale: the inputs change every
    step, so second restarts every step in both loops."""
    path = two_components(me_fmus, tmp_path)
    path.write_text(path.read_text().replace(f'fmu = "{me_fmus["Events3"].as_posix()}"',
                                             f'fmu = "{me_fmus["Events3"].as_posix()}"\nsolver = "rk4"\n'
                                             'max_substep = 2e-3'))
    system = assemble(load_scenario(path))
    assert system.solvers["second"].solver == "rk4" and system.solvers["ball"].solver == "cvode"
    python_run, native_run = same_runs(system)
    assert python_run.completed and native_run.completed, (python_run.error, native_run.error)
    assert_same_bits(python_run, native_run)


def test_me_component_without_states_keeps_the_python_loop(me_fmus: dict[str, Path], tmp_path: Path) -> None:
    from fascdf.sim.native_loop import load_library
    from fascdf.sim.native_model_exchange import native_problem

    class Stateless:
        name, nx = "ball", 0

    assert native_problem(Stateless(), load_library()) == "ball: no continuous states"


def test_solver_settings_round_trip_through_ssp(me_fmus: dict[str, Path], tmp_path: Path) -> None:
    from fmpy.ssp.ssd import read_ssd  # validates SystemStructure.ssd against the SSP 1.0 XSD

    from fascdf.tools.ssp import export_ssp, load_ssp

    path = two_components(me_fmus, tmp_path)
    path.write_text(path.read_text().replace('fmu = "', 'method = "adams"\nrtol = 1e-7\natol = 1e-9\nfmu = "', 1)
                    .replace(f'fmu = "{me_fmus["Events3"].as_posix()}"',
                             f'fmu = "{me_fmus["Events3"].as_posix()}"\nsolver = "rk4"\nmax_substep = 2.5e-3'))
    system = assemble(load_scenario(path))
    assert system.solvers["ball"].method == "adams" and system.solvers["second"].max_substep == 2.5e-3
    ssp = export_ssp(system, tmp_path / "events.ssp")
    assert {c.name for c in read_ssd(str(ssp)).system.elements} == {"ball", "second"}
    again = assemble(load_ssp(ssp, tmp_path / "unpacked"), {}, STOP, STEP)
    assert again.solvers == system.solvers
